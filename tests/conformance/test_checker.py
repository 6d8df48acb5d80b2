"""The level checker (levels/checker.py) and ``python main.py check GAME``.

Every registered game (and the test-only probe) passes it; every check is
shown to fail on a fake level that breaks exactly that promise
(broken_levels.py), with a message that says what broke.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import broken_levels as bl
import probe_level
import pytest

from game import cli
from game.runtime.checking import SessionRunner, check_game
from levels import base as levels_base
from levels.checker import CHECKS, Problem, check_level

ROOT = Path(__file__).resolve().parents[2]
GAMES = sorted(levels_base.registered(include_test_only=True))

def only(spec, check: str, runner=None) -> list[Problem]:
    """The problems of one check (plus ``spec``, which always runs)."""
    return check_level(spec, runner, checks=[check])


def single(problems: list[Problem], check: str, *fragments: str) -> Problem:
    """The one problem of ``check``; its message holds every fragment."""
    assert len(problems) == 1, problems
    (problem,) = problems
    assert problem.check == check and not problem.skipped, problem
    for fragment in fragments:
        assert fragment in problem.message, problem
    assert "\n" not in str(problem)
    return problem


# -- the shipped games -----------------------------------------------------------
def test_the_probe_and_the_games_are_all_checked() -> None:
    assert probe_level.NAME in GAMES
    assert set(levels_base.registered()) <= set(GAMES)
    assert "tunnels" in GAMES and "mirror-square" in GAMES


@pytest.mark.parametrize("name", GAMES)
def test_every_registered_game_passes_the_checker(name: str) -> None:
    problems = check_game(name)
    assert not problems, [str(p) for p in problems]


def test_without_a_runner_the_replay_check_says_it_was_skipped() -> None:
    problems = only(probe_level.SPEC, "replay")
    assert problems == [Problem("replay", problems[0].message, skipped=True)]
    assert "runner" in problems[0].message
    assert str(problems[0]).startswith("replay: skipped: ")


def test_an_unknown_check_name_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown check"):
        check_level(probe_level.SPEC, checks=["nope"])


def test_check_names_are_the_documented_ones() -> None:
    text = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    for check in CHECKS:
        assert f"`{check}`" in text, f"docs/cli.md does not describe the {check} check"


# -- each check fails on a level that breaks it ----------------------------------------
def test_a_level_that_cannot_be_built_stops_at_spec() -> None:
    problems = check_level(bl.fake("unbuildable", make_model=bl.UnbuildableLevel))
    single(problems, "spec", "RuntimeError", "no model today", "broken_levels.py")


def test_spec_entries_the_session_would_refuse() -> None:
    spec = bl.fake("rates", control_hz=250, input_help=())
    problems = only(spec, "spec")
    assert [p.check for p in problems] == ["spec", "spec"], problems
    assert "control_hz 250 is not a multiple of 60 Hz" in problems[0].message
    assert "input_help" in problems[1].message


def test_a_protocol_that_cannot_be_built() -> None:
    spec = bl.fake("protocol", make_laws=bl.training_only_laws)
    problems = only(spec, "spec")
    single(problems, "spec", "building protocol 'evaluation'", "no laws for protocol")


def test_a_model_that_imports_pygame() -> None:
    single(only(bl.fake("pygame", make_model=bl.PygameLevel), "pygame"), "pygame", "pygame")


def test_a_factory_that_cannot_be_imported_by_name_skips_the_pygame_check() -> None:
    spec = bl.fake("lambda", make_model=lambda config, protocol="training": bl.ProbeLevel(config))
    (problem,) = only(spec, "pygame")
    assert problem.skipped and "make_model" in problem.message


def test_the_probe_passes_the_pygame_check_in_a_fresh_interpreter() -> None:
    assert "pygame" in sys.modules  # this process has it; the fresh interpreter must not
    assert only(probe_level.SPEC, "pygame") == []


def test_randomness_outside_the_seed() -> None:
    problems = only(bl.fake("global-random", make_model=bl.GlobalRandomLevel), "determinism")
    single(problems, "determinism", "two runs with seed", "differ", "tick 1")


def test_a_reset_that_forgets_state() -> None:
    problems = only(bl.fake("leaky-reset", make_model=bl.LeakyResetLevel), "determinism")
    single(problems, "determinism", "reset", "lifetime_steps", "after reset")


@pytest.mark.parametrize(
    ("model", "fragments"),
    [
        (bl.ObjectSnapshotLevel, ("after reset", "snapshot()['rng']", "Generator")),
        (bl.ObjectMetricsLevel, ("metrics()['outcomes']['seen']", "object")),
        (bl.ObjectEventLevel, ("event 'trial_end' data['level']",)),
    ],
)
def test_data_that_is_not_json(model, fragments) -> None:
    single(only(bl.fake("json", make_model=model), "json"), "json", *fragments)


def test_a_default_outside_its_range() -> None:
    problems = only(bl.fake("default", config_cls=bl.OutOfRangeDefaultConfig), "parameters")
    single(problems, "parameters", "noise", "default is refused")


def test_a_parameter_without_help() -> None:
    problems = only(bl.fake("help", config_cls=bl.NoHelpConfig), "parameters")
    single(problems, "parameters", "law_step has no help text")


def test_a_live_parameter_the_level_refuses() -> None:
    problems = only(bl.fake("live", config_cls=bl.UnknownLiveConfig), "parameters")
    single(problems, "parameters", "key_force is marked live", "refuses")


def test_a_table_that_does_not_refuse_bad_values() -> None:
    problems = only(bl.lax_spec(bl.LaxParameter), "parameters")
    assert problems and all(p.check == "parameters" for p in problems)
    messages = [p.message for p in problems]
    assert any(m.startswith("amplitude: 'abc' is accepted") for m in messages), messages
    assert any(m.startswith("session_s: 'abc' is accepted") for m in messages), messages


def test_a_table_that_forgets_its_range() -> None:
    problems = only(bl.lax_spec(bl.RangelessParameter), "parameters")
    messages = [p.message for p in problems]
    # the float just below amplitude's minimum 0 must be refused
    assert any(m.startswith("amplitude: '-5e-324' is accepted") for m in messages), messages
    # and the float just below period_s's minimum 0.2
    assert any(m.startswith("period_s: '0.19999999999999998' is accepted") for m in messages)


@pytest.mark.parametrize(
    ("model", "fragments"),
    [
        (bl.NoneIntolerantLevel, ("after no sample (None)", "AttributeError")),
        (bl.NaNCommandLevel, ("after an all-NaN sample", "force is not finite")),
        (bl.WrongLengthCommandLevel, ("force has shape (3,)", "1 DOF")),
        (bl.NaNEffortLevel, ("all-NaN player action",)),
    ],
)
def test_missing_and_invalid_samples(model, fragments) -> None:
    problems = only(bl.fake("nan", make_model=model), "missing-data")
    single(problems, "missing-data", *fragments)


def test_a_level_that_wants_batches_is_stepped_as_the_session_steps_it() -> None:
    """step_batch with every sample of a Batched device; its plain step() is never called."""
    spec = bl.fake("batched", make_model=bl.BatchMeanLevel, make_device=bl.BatchedProbeDevice)
    checks = [c for c in CHECKS if c != "replay"]
    assert check_level(spec, checks=checks) == []


def test_a_batched_level_replays_its_batches() -> None:
    """The replay check records every sample of each batch and gives the batches back."""
    spec = bl.fake("batched", make_model=bl.BatchMeanLevel, make_device=bl.BatchedProbeDevice)
    assert only(spec, "replay", SessionRunner()) == []


def test_an_empty_batch_is_missing_data() -> None:
    spec = bl.fake(
        "batched", make_model=bl.EmptyBatchIntolerantLevel, make_device=bl.BatchedProbeDevice
    )
    problems = only(spec, "missing-data")
    single(problems, "missing-data", "after no sample (None)", "IndexError")


@pytest.mark.parametrize(
    ("view", "fragments"),
    [
        (bl.SmallWindowView, ("640x360", "ValueError", "font size")),
        (bl.BlankView, ("drew nothing",)),
        (bl.PausedView, ("as the session frames it", "paused must be a bool")),
    ],
)
def test_views_that_fail_headless(view, fragments) -> None:
    single(only(bl.fake("view", make_view=view), "view"), "view", *fragments)


@pytest.mark.parametrize(
    ("player", "fragments"),
    [
        (bl.WrongLengthPlayer, ("shape (2,)", "1 DOF")),
        (bl.InfPlayer, ("returned inf",)),
        (bl.FlickeringNaNPlayer, ("NaN ('not mine')", "a DOF is the player's or not")),
        (bl.GlobalRandomPlayer, ("same rng differ", "tick 1")),
        (bl.LaxOptionsPlayer, ("unknown option",)),
        (bl.ObjectStatePlayer, ("persistent_state()['rng']",)),
        (bl.ForgetfulPlayer, ("does not restore it", "['skill']")),
    ],
)
def test_players_that_break_their_contract(player, fragments) -> None:
    single(only(bl.fake("player", make_player=player), "player"), "player", *fragments)


def test_a_level_without_a_player_has_no_player_problem() -> None:
    assert only(bl.fake("no-player", make_player=None), "player") == []


def test_outputs_that_a_replay_cannot_reproduce() -> None:
    spec = bl.fake("replay", make_model=bl.EffortOutputLevel)
    problems = only(spec, "replay", SessionRunner())
    single(problems, "replay", "outputs['effort']", "on replay")
    assert spec.name not in levels_base.registered(include_test_only=True)  # unregistered after


def test_the_runner_refuses_a_spec_that_shadows_another() -> None:
    impostor = dataclasses.replace(probe_level.SPEC, title="impostor")
    single(only(impostor, "replay", SessionRunner()), "replay", "another level")


# -- python main.py check -------------------------------------------------------------
def test_cli_check_prints_nothing_for_a_clean_game(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["check", probe_level.NAME]) == cli.EXIT_OK
    assert capsys.readouterr() == ("", "")


def test_cli_check_prints_one_problem_per_line(capsys: pytest.CaptureFixture[str]) -> None:
    spec = levels_base.register(bl.fake("cli", make_player=bl.WrongLengthPlayer))
    try:
        code = cli.main(["check", spec.name])
    finally:
        levels_base.unregister(spec.name)
    out, err = capsys.readouterr()
    assert code == cli.EXIT_FAILED and err == ""
    lines = out.splitlines()
    assert lines and any(line.startswith("player: act() at tick 1") for line in lines), lines
    assert all(line.split(":")[0] in CHECKS for line in lines), lines


def test_cli_check_of_an_unknown_game_is_a_usage_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert cli.main(["check", "no-such-game"]) == cli.EXIT_USAGE
    out, err = capsys.readouterr()
    assert out == ""
    assert err.strip().count("\n") == 0
    assert "unknown game 'no-such-game'" in err and "valid games" in err


def test_main_py_check_end_to_end() -> None:
    """A real process: SDL's dummy driver is chosen by the checker itself."""
    env = {k: v for k, v in __import__("os").environ.items() if not k.startswith("SDL_")}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), "check", "tunnels"],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=300,
    )
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, "", "")


def test_the_checker_does_not_import_game() -> None:
    """levels/ never imports game/: the session runner is injected, not imported."""
    code = (
        "import sys, levels.checker; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'game'))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
