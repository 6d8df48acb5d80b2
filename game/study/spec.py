"""In-silico study specs: what to run, validated like any config (docs/studies.md).

A spec is a TOML file::

    [study]      name, game, seed, description
    [params]     game parameters for every session (like --set)
    [player]     fixed virtual-player options
    [cohort]     per-subject parameter distributions (levels.human.cohort), n_per_group
    [[groups]]   name, params, player, cohort, pins (channel -> held values)
    [[schedule]] label, protocol, minutes, day, time ("HH:MM"), pins, unscaled_s
    [outcomes]   session (metric names), subject (derived per-subject outcomes)
    [[statistics]] name, test, outcome, sessions | session, groups
    [[published]] statistic, source, expect, direction

Every statistic judges the groups it names, and its estimate has a direction
in words (:meth:`Statistic.direction`): ``paired_t`` is the second session
minus the first, within each group; ``welch_t`` and ``mann_whitney`` the second
group minus the first; ``kruskal`` the last group minus the first. A
published row may repeat that direction (``direction = "adaptive minus pd"``),
and the spec is refused when it does not match.

Every error is one line naming the file and the entry; nothing runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any  # Any: values of study files and metrics (JSON)

from levels.human.cohort import Cohort

MAX_SPEC_BYTES = 1 << 20
TESTS = ("paired_t", "welch_t", "mann_whitney", "kruskal")
EXPECT = ("increase", "decrease", "difference", "no difference")
SUBJECT_RULES = ("first_session_at_or_below", "value_at", "change")
CHANNELS = ("difficulty", "transparency", "assistance", "damping")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_TIME = re.compile(r"^([01]\d|2[0-3]):([0-5]\d)$")


class StudySpecError(ValueError):
    """The spec is invalid; the message is one line and names the entry."""


@dataclass(frozen=True)
class Group:
    name: str
    params: Mapping[str, str] = field(default_factory=dict)
    player: Mapping[str, str] = field(default_factory=dict)
    cohort: Cohort = field(default_factory=lambda: Cohort({}))
    #: channel -> held values, or "initial" (the channel's value at session start);
    #: held through the group's training sessions (evaluations are the same for all)
    pins: Mapping[str, tuple[float, ...] | str] = field(default_factory=dict)


Pins = Mapping[str, "tuple[float, ...] | str"]


@dataclass(frozen=True)
class Visit:
    """One session of the schedule. ``start_h``: hours from day 1, 00:00.

    ``pins``: channel -> held values, ``"initial"`` or ``"free"`` for this
    session only, over the group's (a retention or transfer test); ``None``:
    the group's pins (training sessions only). ``unscaled_s``: the first
    seconds of the session that ``--duration-scale`` never shortens (a
    calibration the game needs before it plays), s >= 0.
    """

    label: str
    protocol: str
    minutes: float
    day: int
    time: str
    pins: Pins | None = None
    unscaled_s: float = 0.0

    def seconds(self, duration_scale: float = 1.0) -> float:
        """The session's length under ``duration_scale``, s: ``unscaled_s`` kept whole,
        the rest scaled (never longer than the design's)."""
        full = self.minutes * 60.0
        fixed = min(self.unscaled_s, full)
        return fixed + (full - fixed) * duration_scale

    @property
    def start_h(self) -> float:
        hh, mm = self.time.split(":")
        return (self.day - 1) * 24.0 + int(hh) + int(mm) / 60.0


@dataclass(frozen=True)
class SubjectOutcome:
    """A per-subject outcome derived from its sessions.

    ``first_session_at_or_below``: the 1-based index of the first visit whose
    ``metric`` is <= ``threshold`` (the visit count + 1 when none is);
    ``value_at``: ``metric`` at visit ``at``; ``change``: ``metric`` at ``to``
    minus at ``from_``.
    """

    name: str
    rule: str
    metric: str
    threshold: float = 0.0
    at: str = ""
    from_: str = ""
    to: str = ""


@dataclass(frozen=True)
class Statistic:
    """One test. ``groups``: the groups it judges (a paired test: one row per group).

    The estimate's sign follows :meth:`direction`: a paired test's is the
    second session minus the first, a two-group test's the second group minus
    the first, Kruskal-Wallis' the last group minus the first.
    """

    name: str
    test: str
    outcome: str
    sessions: tuple[str, ...] = ()
    groups: tuple[str, ...] = ()

    def direction(self) -> str:
        """The estimate's direction in words, e.g. ``"adaptive minus pd"``."""
        if self.test == "paired_t":
            return f"{self.sessions[1]} minus {self.sessions[0]}"
        return f"{self.groups[-1]} minus {self.groups[0]}"


@dataclass(frozen=True)
class Published:
    statistic: str
    source: str
    expect: str
    direction: str = ""


@dataclass(frozen=True)
class StudySpec:
    path_name: str
    digest: str
    name: str
    game: str
    seed: int
    description: str
    params: Mapping[str, str]
    player: Mapping[str, str]
    cohort: Cohort
    n_per_group: int
    groups: tuple[Group, ...]
    schedule: tuple[Visit, ...]
    session_outcomes: tuple[str, ...]
    subject_outcomes: tuple[SubjectOutcome, ...]
    statistics: tuple[Statistic, ...]
    published: tuple[Published, ...]

    def visit(self, label: str) -> int:
        for i, v in enumerate(self.schedule):
            if v.label == label:
                return i
        raise KeyError(label)

    def gaps_h(self) -> list[float]:
        """Hours of rest before each visit (0 before the first)."""
        out = [0.0]
        for prev, nxt in zip(self.schedule, self.schedule[1:], strict=False):
            out.append(nxt.start_h - (prev.start_h + prev.minutes / 60.0))
        return out


def _str_map(where: str, value: Any) -> dict[str, str]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise StudySpecError(f"{where}: expected a table of name = value")
    out = {}
    for k, v in value.items():
        if isinstance(v, Mapping | list):
            raise StudySpecError(f"{where}.{k}: expected a single value")
        out[str(k)] = str(v).lower() if isinstance(v, bool) else str(v)
    return out


def _cohort(where: str, value: Any) -> Cohort:
    if value is None:
        return Cohort({})
    if not isinstance(value, Mapping):
        raise StudySpecError(f"{where}: expected a table of distributions")
    try:
        return Cohort.parse({k: v for k, v in value.items() if k != "n_per_group"})
    except ValueError as exc:
        raise StudySpecError(f"{where}.{exc}") from None


def _pins(where: str, value: Any, *, allow_free: bool) -> dict[str, tuple[float, ...] | str]:
    """Channel -> held values, ``"initial"`` (and ``"free"`` for a session's own pins)."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise StudySpecError(f"{where}: expected a table of channel = values")
    words = ("initial", "free") if allow_free else ("initial",)
    pins: dict[str, tuple[float, ...] | str] = {}
    for ch, val in value.items():
        if ch not in CHANNELS:
            raise StudySpecError(f"{where}: unknown channel {ch!r}")
        if isinstance(val, str) and val in words:
            pins[ch] = val
            continue
        vals = val if isinstance(val, list) else [val]
        try:
            if any(isinstance(v, bool | str) for v in vals):
                raise TypeError
            floats = tuple(float(v) for v in vals)
        except (TypeError, ValueError):
            said = " or ".join(f'"{w}"' for w in words)
            raise StudySpecError(f"{where}.{ch}: expected numbers or {said}") from None
        if not floats or not all(math.isfinite(v) for v in floats):
            raise StudySpecError(f"{where}.{ch}: expected finite numbers")
        pins[ch] = floats
    return pins


def _name(where: str, value: Any) -> str:
    if not isinstance(value, str) or not _NAME.match(value):
        raise StudySpecError(f"{where}: {value!r} is not a name (letters, digits, _ . -)")
    return value


def _known(where: str, table: Mapping[str, Any], keys: Sequence[str]) -> None:
    unknown = sorted(set(table) - set(keys))
    if unknown:
        raise StudySpecError(
            f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(keys)}"
        )


def parse_spec(data: Mapping[str, Any], path_name: str = "spec", digest: str = "") -> StudySpec:
    """Validate a loaded TOML spec; raises :class:`StudySpecError` (one line)."""
    p = path_name

    def fail(msg: str) -> StudySpecError:
        return StudySpecError(f"{p}: {msg}")

    try:
        _known(
            "top level",
            data,
            (
                "study",
                "params",
                "player",
                "cohort",
                "groups",
                "schedule",
                "outcomes",
                "statistics",
                "published",
            ),
        )
        study = data.get("study")
        if not isinstance(study, Mapping):
            raise StudySpecError("[study]: missing (name, game, seed)")
        _known("[study]", study, ("name", "game", "seed", "description"))
        name = _name("[study].name", study.get("name"))
        game = study.get("game")
        from levels import base as levels_base

        try:
            spec = levels_base.get(str(game))
        except KeyError as exc:
            raise StudySpecError(f"[study].game: {exc.args[0]}") from None
        seed = study.get("seed", 0)
        if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**63:
            raise StudySpecError(f"[study].seed: {seed!r} is not an integer >= 0")
        params = _str_map("[params]", data.get("params"))
        player = _str_map("[player]", data.get("player"))
        cohort_t = data.get("cohort") or {}
        cohort = _cohort("[cohort]", cohort_t)
        n = cohort_t.get("n_per_group", 8) if isinstance(cohort_t, Mapping) else 8
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 10_000:
            raise StudySpecError(f"[cohort].n_per_group: {n!r} is not an integer in [1, 10000]")

        groups_t = data.get("groups") or [{"name": "all"}]
        if not isinstance(groups_t, list) or not groups_t:
            raise StudySpecError("[[groups]]: expected one or more groups")
        groups = []
        for i, g in enumerate(groups_t, 1):
            w = f"group #{i}"
            if not isinstance(g, Mapping):
                raise StudySpecError(f"{w}: expected a table")
            _known(w, g, ("name", "params", "player", "cohort", "pins"))
            gname = _name(f"{w}.name", g.get("name"))
            pins = _pins(f"{w}.pins", g.get("pins"), allow_free=False)
            groups.append(
                Group(
                    name=gname,
                    params=_str_map(f"{w}.params", g.get("params")),
                    player=_str_map(f"{w}.player", g.get("player")),
                    cohort=_cohort(f"{w}.cohort", g.get("cohort")),
                    pins=pins,
                )
            )
        if len({g.name for g in groups}) != len(groups):
            raise StudySpecError("[[groups]]: group names must be unique")

        sched_t = data.get("schedule")
        if not isinstance(sched_t, list) or not sched_t:
            raise StudySpecError("[[schedule]]: expected one or more sessions")
        visits = []
        for i, v in enumerate(sched_t, 1):
            w = f"schedule #{i}"
            if not isinstance(v, Mapping):
                raise StudySpecError(f"{w}: expected a table")
            _known(w, v, ("label", "protocol", "minutes", "day", "time", "pins", "unscaled_s"))
            label = _name(f"{w}.label", v.get("label", f"s{i}"))
            protocol = v.get("protocol", "training")
            if protocol not in spec.protocols:
                raise StudySpecError(
                    f"{w}.protocol: {protocol!r}; {spec.name} has {', '.join(spec.protocols)}"
                )
            minutes = v.get("minutes")
            if (
                not isinstance(minutes, int | float)
                or isinstance(minutes, bool)
                or not (0 < minutes <= 24 * 60)
            ):
                raise StudySpecError(f"{w}.minutes: {minutes!r} is not in (0, 1440]")
            day = v.get("day", 1)
            if not isinstance(day, int) or isinstance(day, bool) or not 1 <= day <= 3650:
                raise StudySpecError(f"{w}.day: {day!r} is not an integer in [1, 3650]")
            time_s = v.get("time", "09:00")
            if not isinstance(time_s, str) or not _TIME.match(time_s):
                raise StudySpecError(f"{w}.time: {time_s!r} is not HH:MM")
            vpins = None
            if "pins" in v:
                vpins = _pins(f"{w}.pins", v["pins"], allow_free=True)
            unscaled = v.get("unscaled_s", 0.0)
            if (
                not isinstance(unscaled, int | float)
                or isinstance(unscaled, bool)
                or not (0.0 <= unscaled <= minutes * 60.0)
            ):
                raise StudySpecError(
                    f"{w}.unscaled_s: {unscaled!r} is not in [0, the session's {minutes * 60:g} s]"
                )
            visits.append(
                Visit(label, str(protocol), float(minutes), day, time_s, vpins, float(unscaled))
            )
        if len({v.label for v in visits}) != len(visits):
            raise StudySpecError("[[schedule]]: labels must be unique")
        for a, b in zip(visits, visits[1:], strict=False):
            if b.start_h < a.start_h + a.minutes / 60.0:
                raise StudySpecError(f"[[schedule]]: {b.label} starts before {a.label} has ended")
        labels = {v.label for v in visits}

        out_t = data.get("outcomes") or {}
        if not isinstance(out_t, Mapping):
            raise StudySpecError("[outcomes]: expected a table")
        _known("[outcomes]", out_t, ("session", "subject"))
        session_outcomes = out_t.get("session", ["score"])
        if not isinstance(session_outcomes, list) or not all(
            isinstance(s, str) and s for s in session_outcomes
        ):
            raise StudySpecError("[outcomes].session: expected a list of metric names")
        subject_outcomes = []
        for i, so in enumerate(out_t.get("subject", []) or [], 1):
            w = f"[outcomes].subject #{i}"
            if not isinstance(so, Mapping):
                raise StudySpecError(f"{w}: expected a table")
            _known(w, so, ("name", "rule", "metric", "threshold", "at", "from", "to"))
            rule = so.get("rule")
            if rule not in SUBJECT_RULES:
                raise StudySpecError(f"{w}.rule: {rule!r}; choose {', '.join(SUBJECT_RULES)}")
            metric = so.get("metric")
            if metric not in session_outcomes:
                raise StudySpecError(f"{w}.metric: {metric!r} is not a session outcome")
            for key in ("at", "from", "to"):
                if key in so and so[key] not in labels:
                    raise StudySpecError(f"{w}.{key}: no session labelled {so[key]!r}")
            if rule == "value_at" and "at" not in so:
                raise StudySpecError(f"{w}: value_at needs 'at'")
            if rule == "change" and not ("from" in so and "to" in so):
                raise StudySpecError(f"{w}: change needs 'from' and 'to'")
            subject_outcomes.append(
                SubjectOutcome(
                    name=_name(f"{w}.name", so.get("name")),
                    rule=str(rule),
                    metric=str(metric),
                    threshold=float(so.get("threshold", 0.0)),
                    at=str(so.get("at", "")),
                    from_=str(so.get("from", "")),
                    to=str(so.get("to", "")),
                )
            )
        outcome_names = set(session_outcomes) | {s.name for s in subject_outcomes}

        stats = []
        gnames = {g.name for g in groups}
        for i, st in enumerate(data.get("statistics", []) or [], 1):
            w = f"statistic #{i}"
            if not isinstance(st, Mapping):
                raise StudySpecError(f"{w}: expected a table")
            _known(w, st, ("name", "test", "outcome", "sessions", "session", "groups"))
            test = st.get("test")
            if test not in TESTS:
                raise StudySpecError(f"{w}.test: {test!r}; choose {', '.join(TESTS)}")
            outcome = st.get("outcome")
            if outcome not in outcome_names:
                raise StudySpecError(f"{w}.outcome: {outcome!r} is not an outcome")
            sessions = st.get("sessions", [st["session"]] if "session" in st else [])
            if isinstance(sessions, str):
                sessions = [sessions]
            for s in sessions:
                if s not in labels:
                    raise StudySpecError(f"{w}: no session labelled {s!r}")
            is_subject = outcome in {s.name for s in subject_outcomes}
            if test == "paired_t" and len(sessions) != 2:
                raise StudySpecError(f"{w}: paired_t compares two sessions within a group")
            if test != "paired_t" and not is_subject and len(sessions) != 1:
                raise StudySpecError(f"{w}: {test} compares groups at one session")
            # the groups judged, in the spec's order unless named (the order gives the sign)
            sgroups = st.get("groups", [g.name for g in groups])
            if not isinstance(sgroups, list) or not all(isinstance(g, str) for g in sgroups):
                raise StudySpecError(f"{w}.groups: expected a list of group names")
            if len(set(sgroups)) != len(sgroups):
                raise StudySpecError(f"{w}.groups: a group is named twice")
            if not sgroups:
                raise StudySpecError(f"{w}.groups: names no group")
            for g in sgroups:
                if g not in gnames:
                    raise StudySpecError(f"{w}.groups: no group {g!r}")
            if test in ("welch_t", "mann_whitney") and len(sgroups) != 2:
                raise StudySpecError(f"{w}: {test} compares exactly two groups")
            if test == "kruskal" and len(sgroups) < 2:
                raise StudySpecError(f"{w}: kruskal compares two or more groups")
            stats.append(
                Statistic(
                    name=_name(f"{w}.name", st.get("name", f"stat{i}")),
                    test=str(test),
                    outcome=str(outcome),
                    sessions=tuple(sessions),
                    groups=tuple(sgroups),
                )
            )
        published = []
        snames = {s.name for s in stats}
        for i, pub in enumerate(data.get("published", []) or [], 1):
            w = f"published #{i}"
            if not isinstance(pub, Mapping):
                raise StudySpecError(f"{w}: expected a table")
            _known(w, pub, ("statistic", "source", "expect", "direction"))
            if pub.get("statistic") not in snames:
                raise StudySpecError(f"{w}.statistic: no statistic {pub.get('statistic')!r}")
            if pub.get("expect") not in EXPECT:
                raise StudySpecError(f"{w}.expect: choose {', '.join(EXPECT)}")
            judged = next(s for s in stats if s.name == pub["statistic"])
            direction = str(pub.get("direction", ""))
            if direction and direction != judged.direction():
                raise StudySpecError(
                    f"{w}.direction: {direction!r}, but {judged.name} estimates "
                    f"{judged.direction()!r} (list its groups the other way round)"
                )
            published.append(
                Published(
                    str(pub["statistic"]),
                    str(pub.get("source", "")),
                    str(pub["expect"]),
                    direction or judged.direction(),
                )
            )
        # every game parameter must exist and be in range (nothing partly applied)
        from levels.params import ParameterError, apply_overrides

        for g in groups:
            try:
                apply_overrides(spec.default_config(), {**params, **g.params})
            except ParameterError as exc:
                raise StudySpecError(f"group {g.name}: {exc}") from None
    except StudySpecError as exc:
        raise fail(str(exc)) from None
    return StudySpec(
        path_name=path_name,
        digest=digest,
        name=name,
        game=spec.name,
        seed=int(seed),
        description=str(study.get("description", "")),
        params=params,
        player=player,
        cohort=cohort,
        n_per_group=int(n),
        groups=tuple(groups),
        schedule=tuple(visits),
        session_outcomes=tuple(session_outcomes),
        subject_outcomes=tuple(subject_outcomes),
        statistics=tuple(stats),
        published=tuple(published),
    )


def load_spec(path: Path) -> StudySpec:
    """Read and validate a spec file (regular file, at most 1 MiB, TOML).

    Read like every other user-supplied TOML file (:mod:`game.runtime.textfiles`):
    any failure, deep nesting or an integer of thousands of digits included,
    is one :class:`StudySpecError` line naming the file.
    """
    from game.runtime.textfiles import TextFileError, parse_toml, read_text_file

    name = path.name
    try:
        text = read_text_file(path, MAX_SPEC_BYTES)
        data = parse_toml(text, name)
    except TextFileError as exc:
        raise StudySpecError(str(exc).replace(str(path), name, 1)) from None
    # the digest of the file's bytes: valid UTF-8 encodes back to exactly those bytes
    return parse_spec(data, name, hashlib.sha256(text.encode("utf-8")).hexdigest())


def design(spec: StudySpec) -> dict[str, Any]:
    """What the subjects' sessions depend on: game, seed, parameters, cohort, groups, schedule.

    Not the outcomes, statistics or published rows, which are computed from
    the sessions afterwards (a report can be written again with other ones).
    """

    def cohort(c: Cohort) -> dict[str, Any]:
        return {k: dataclasses.asdict(v) for k, v in sorted(c.params.items())}

    def pins(p: Pins | None) -> Any:
        return None if p is None else {k: list(v) if isinstance(v, tuple) else v
                                       for k, v in sorted(p.items())}  # fmt: skip

    return {
        "game": spec.game,
        "seed": spec.seed,
        "params": dict(sorted(spec.params.items())),
        "player": dict(sorted(spec.player.items())),
        "cohort": cohort(spec.cohort),
        "groups": [
            {
                "name": g.name,
                "params": dict(sorted(g.params.items())),
                "player": dict(sorted(g.player.items())),
                "cohort": cohort(g.cohort),
                "pins": pins(g.pins),
            }
            for g in spec.groups
        ],
        "schedule": [{**dataclasses.asdict(v), "pins": pins(v.pins)} for v in spec.schedule],
    }


def spec_key(spec: StudySpec, n_per_group: int, duration_scale: float) -> str:
    """Identifies a study run for resume: the spec's design and the quick-look options.

    Two specs that differ only in outcomes, statistics or published rows share
    a key: resuming a finished study with them writes its report again.
    """
    text = json.dumps(design(spec), sort_keys=True)  # unbounded draws: Infinity
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return json.dumps(["design", digest, n_per_group, duration_scale])
