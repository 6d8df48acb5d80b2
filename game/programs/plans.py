"""Session plans: a list of games, conditions, durations and rests that can span days.

A plan is a TOML file (the shipped ones are in ``assets/plans/``)::

    name = "tunnels-week"
    title = "Tunnels: pre-test, four days of training, post-test"
    source = "docs/tunnels.md, Protocols"

    [[step]]
    day = 1                      # plan day, 1-based; days never go back
    game = "tunnels"
    protocol = "evaluation"      # one of the game's protocols
    label = "Pre-test"           # optional; what the menu shows
    set = { eval_trials = 10 }   # parameter values, validated like --set
    duration_s = 900             # optional: session time cap (--seconds)
    rest_s = 120                 # rest before the next step, s

A plan is *assigned* to a subject (``SessionStore.assign_plan``; its JSON is
kept as assigned, so editing a file later does not rewrite history). Each
attempt at a step is a row of ``plan_steps`` pointing at its session, and the
session's status is the one source of truth: a step is done when one of its
sessions is ``complete``. A crashed attempt is marked ``aborted`` when the
store is next opened (its writer is gone), so the plan resumes at that step
and never repeats a done one. "Today's plan" is the first plan day with a
step not done.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any  # Any: values of plan files and stored rows (JSON)

from game.programs.progress import format_local, local_time
from game.runtime.build import build_session, run_session
from game.runtime.options import SessionOptions
from game.runtime.settings import dumps_toml, open_store, override_text
from game.runtime.textfiles import TextFileError, parse_toml, read_text_file

if TYPE_CHECKING:
    from game.runtime.options import SessionOptions
    from game.store import SessionStore

PLANS_DIR = Path(__file__).resolve().parents[2] / "assets" / "plans"

DONE, INTERRUPTED, RUNNING, PENDING = "done", "interrupted", "running", "pending"


class PlanError(ValueError):
    """A plan file or an assignment that cannot be used (one line, names the step)."""


@dataclass(frozen=True)
class PlanStep:
    """One session of a plan.

    Attributes:
        day: plan day, >= 1.
        game: registered game name.
        protocol: one of the game's protocols.
        label: what the menu and the report call it.
        set: parameter values (name -> value), validated against the game's table.
        duration_s: session time cap, s (None: until the protocol ends).
        rest_s: rest after this step before the next one, s (>= 0).
    """

    day: int
    game: str
    protocol: str = "training"
    label: str = ""
    set: Mapping[str, Any] = field(default_factory=dict)
    duration_s: float | None = None
    rest_s: float = 0.0

    def title(self) -> str:
        if self.label:
            return self.label
        extra = ", ".join(f"{k}={v}" for k, v in self.set.items())
        return f"{self.game} {self.protocol}" + (f" ({extra})" if extra else "")


@dataclass(frozen=True)
class Plan:
    name: str
    title: str
    steps: tuple[PlanStep, ...]
    source: str = ""

    @property
    def days(self) -> int:
        return max((s.day for s in self.steps), default=0)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "title": self.title,
            "source": self.source,
            "step": [
                {
                    "day": s.day,
                    "game": s.game,
                    "protocol": s.protocol,
                    "label": s.label,
                    "set": dict(s.set),
                    **({"duration_s": s.duration_s} if s.duration_s is not None else {}),
                    "rest_s": s.rest_s,
                }
                for s in self.steps
            ],
        }


def plan_from_dict(data: Mapping[str, Any], where: str = "plan") -> Plan:
    """Validate a plan's data (games, protocols, parameters, days, durations)."""
    from levels.base import registered
    from levels.params import ParameterError, apply_overrides

    if not isinstance(data, Mapping):
        raise PlanError(f"{where}: not a table")
    name = data.get("name")
    if not isinstance(name, str) or not name.strip():
        raise PlanError(f"{where}: 'name' must be a non-empty string")
    raw_steps = data.get("step")
    if not isinstance(raw_steps, list) or not raw_steps:
        raise PlanError(f"{where}: a plan needs at least one [[step]]")
    games = registered(include_test_only=True)
    steps: list[PlanStep] = []
    last_day = 1
    known = {"day", "game", "protocol", "label", "set", "duration_s", "rest_s"}
    for i, raw in enumerate(raw_steps, start=1):
        at = f"{where}: step {i}"
        if not isinstance(raw, Mapping):
            raise PlanError(f"{at}: not a table")
        unknown = sorted(set(raw) - known)
        if unknown:
            raise PlanError(
                f"{at}: unknown key(s) {', '.join(unknown)}; keys: {', '.join(sorted(known))}"
            )  # noqa: E501
        day = raw.get("day", last_day)
        if not isinstance(day, int) or isinstance(day, bool) or day < 1:
            raise PlanError(f"{at}: day must be an integer >= 1, got {day!r}")
        if day < last_day:
            raise PlanError(f"{at}: day {day} comes after day {last_day}; days never go back")
        last_day = day
        game = raw.get("game")
        spec = games.get(str(game))
        if spec is None:
            raise PlanError(f"{at}: unknown game {game!r}; games: {', '.join(sorted(games))}")
        protocol = raw.get("protocol", "training")
        if protocol not in spec.protocols:
            raise PlanError(
                f"{at}: {game} has no protocol {protocol!r}; protocols: {', '.join(spec.protocols)}"
            )
        values = raw.get("set", {})
        if not isinstance(values, Mapping):
            raise PlanError(f"{at}: 'set' must be a table of parameter values")
        rows = spec.parameters()
        try:
            parsed = {}
            for key, value in values.items():
                if key not in rows:
                    raise ParameterError(
                        f"unknown parameter {key!r}; known parameters: {', '.join(sorted(rows))}"
                    )
                parsed[key] = rows[key].parse(value if isinstance(value, str) else str(value))
            apply_overrides(spec.default_config(), parsed)
        except (ParameterError, ValueError) as exc:
            raise PlanError(f"{at}: {exc}") from None
        duration = raw.get("duration_s")
        if duration is not None and (
            isinstance(duration, bool)
            or not isinstance(duration, (int, float))
            or not math.isfinite(duration)
            or duration <= 0
        ):
            raise PlanError(f"{at}: duration_s must be a positive number of seconds")
        rest = raw.get("rest_s", 0.0)
        if isinstance(rest, bool) or not isinstance(rest, (int, float)) or not 0 <= rest <= 3600:
            raise PlanError(f"{at}: rest_s must be a number of seconds in [0, 3600]")
        label = raw.get("label", "")
        if not isinstance(label, str):
            raise PlanError(f"{at}: label must be text")
        steps.append(
            PlanStep(
                day=day,
                game=str(game),
                protocol=str(protocol),
                label=label,
                set={k: values[k] for k in values},
                duration_s=None if duration is None else float(duration),
                rest_s=float(rest),
            )
        )
    return Plan(
        name=name.strip(),
        title=str(data.get("title") or name),
        steps=tuple(steps),
        source=str(data.get("source") or ""),
    )


def shipped_plans() -> dict[str, Path]:
    """Name -> file of the plans in ``assets/plans/``."""
    if not PLANS_DIR.is_dir():
        return {}
    return {p.stem: p for p in sorted(PLANS_DIR.glob("*.toml"))}


def load_plan(name_or_path: str | Path) -> Plan:
    """A shipped plan by name, or a plan file; raises :class:`PlanError`.

    A plan file is read like every other user-supplied TOML file
    (:mod:`game.runtime.textfiles`): a regular file of at most 1 MiB, UTF-8,
    and any parser failure (deep nesting, an integer of thousands of digits)
    is one line naming the file.
    """
    path = shipped_plans().get(str(name_or_path)) or Path(name_or_path)
    if not os.path.lexists(path):  # lexists: a name too long for the system is "missing" too
        names = ", ".join(shipped_plans()) or "(none)"
        raise PlanError(
            f"no plan {str(name_or_path)!r}: not a file and not a shipped plan ({names})"
        )
    try:
        data = parse_toml(read_text_file(path), path.name)
    except TextFileError as exc:
        raise PlanError(str(exc).replace(str(path), path.name, 1)) from None
    return plan_from_dict(data, path.name)


# -- progress of an assignment ----------------------------------------------------------
@dataclass(frozen=True)
class StepState:
    """A plan step with what happened to it.

    Attributes:
        index: 0-based position in the plan.
        step: the step.
        status: ``done``, ``interrupted`` (its last attempt ended without
            completing: a crash, or ended early), ``running`` or ``pending``.
        attempts: the attempts (store rows, oldest first).
        session_id: the complete session, else the last attempt's, else None.
        done_at: local date of the complete session's end, or None.
    """

    index: int
    step: PlanStep
    status: str
    attempts: tuple[Mapping[str, Any], ...]
    session_id: int | None
    done_at: _dt.date | None


@dataclass(frozen=True)
class PlanProgress:
    assignment_id: int
    subject: str
    plan: Plan
    assigned_at: str
    steps: tuple[StepState, ...]

    @property
    def finished(self) -> bool:
        return all(s.status == DONE for s in self.steps)

    def today(self) -> list[StepState]:
        """The steps of the first plan day with a step not done (empty when finished)."""
        for s in self.steps:
            if s.status != DONE:
                return [t for t in self.steps if t.step.day == s.step.day]
        return []

    def next_step(self) -> StepState | None:
        """The first step not done, None when the plan is finished."""
        return next((s for s in self.steps if s.status != DONE), None)

    @property
    def current_day(self) -> int | None:
        nxt = self.next_step()
        return None if nxt is None else nxt.step.day

    def scheduled_date(self, day: int) -> _dt.date | None:
        """The calendar date plan day ``day`` was meant for: assignment date + day - 1."""

        start = local_time(self.assigned_at)
        return None if start is None else start.date() + _dt.timedelta(days=day - 1)

    def adherence(self) -> dict[str, Any]:
        """Steps done, attempts, interrupted attempts, and days done on their date."""
        done = [s for s in self.steps if s.status == DONE]
        attempts = sum(len(s.attempts) for s in self.steps)
        failed = sum(
            1 for s in self.steps for a in s.attempts if a.get("status") in ("aborted", None)
        )
        days_on_time = 0
        days_done = 0
        for day in sorted({s.step.day for s in self.steps}):
            ss = [s for s in self.steps if s.step.day == day]
            if all(s.status == DONE for s in ss):
                days_done += 1
                last = max(s.done_at for s in ss if s.done_at is not None)
                if last == self.scheduled_date(day):
                    days_on_time += 1
        return {
            "steps": len(self.steps),
            "steps_done": len(done),
            "fraction_done": len(done) / len(self.steps) if self.steps else 0.0,
            "attempts": attempts,
            "attempts_not_completed": failed,
            "days": self.plan.days,
            "days_done": days_done,
            "days_on_schedule": days_on_time,
        }


# -- the plan by weeks -------------------------------------------------------------------
@dataclass(frozen=True)
class PlanDay:
    """One plan day in the week view.

    Attributes:
        day: plan day, from 1.
        scheduled: the calendar date it was meant for (None: no assignment date).
        steps: its steps with their status (empty: a rest day).
    """

    day: int
    scheduled: _dt.date | None
    steps: tuple[StepState, ...]

    def adherence(self, today: _dt.date | None = None) -> str:
        """``rest`` (no steps), ``done`` (every step done, the last on the scheduled date
        or before), ``done late``, ``missed`` (its date has passed with a step not done),
        ``today``, ``upcoming`` (``today``: the local date, by default today's)."""
        if not self.steps:
            return "rest"
        today = today or _dt.date.today()
        if all(s.status == DONE for s in self.steps):
            last = max((s.done_at for s in self.steps if s.done_at is not None), default=None)
            late = self.scheduled is not None and last is not None and last > self.scheduled
            return "done late" if late else "done"
        if self.scheduled is None:
            return "upcoming"
        if self.scheduled < today:
            return "missed"
        return "today" if self.scheduled == today else "upcoming"


@dataclass(frozen=True)
class PlanWeek:
    """Seven plan days (the last week may be shorter)."""

    number: int
    days: tuple[PlanDay, ...]


def week_view(state: PlanProgress) -> list[PlanWeek]:
    """The plan a week per row: plan days 1-7, 8-14, ...; days without steps are rest days."""
    days = [
        PlanDay(d, state.scheduled_date(d), tuple(s for s in state.steps if s.step.day == d))
        for d in range(1, state.plan.days + 1)
    ]
    return [PlanWeek(i // 7 + 1, tuple(days[i : i + 7])) for i in range(0, len(days), 7)]


def progress(store: SessionStore, subject: str) -> PlanProgress | None:
    """The subject's active plan and what was done of it; None without a plan."""

    assignment = store.active_plan(subject)
    if assignment is None:
        return None
    plan = plan_from_dict(assignment["plan"], f"plan {assignment['plan_name']!r}")
    by_step: dict[int, list[dict[str, Any]]] = {}
    for row in store.plan_attempts(assignment["id"]):
        by_step.setdefault(int(row["step"]), []).append(row)
    states = []
    for i, step in enumerate(plan.steps):
        attempts = tuple(by_step.get(i, []))
        complete = [a for a in attempts if a.get("status") == "complete"]
        if complete:
            status, sid = DONE, complete[-1]["session_id"]
            when = local_time(complete[-1].get("ended_at"))
            done_at = when.date() if when is not None else None
        elif attempts:
            last = attempts[-1]
            status = RUNNING if last.get("status") == "running" else INTERRUPTED
            sid, done_at = last["session_id"], None
        else:
            status, sid, done_at = PENDING, None, None
        states.append(StepState(i, step, status, attempts, sid, done_at))
    return PlanProgress(assignment["id"], subject, plan, assignment["assigned_at"], tuple(states))


def unchanged_steps(old: Plan, new: Plan) -> int:
    """How many leading steps ``new`` shares with ``old`` unchanged (day, game, protocol,
    label, settings, duration and rest all equal)."""
    a, b = old.to_dict()["step"], new.to_dict()["step"]
    n = 0
    for x, y in zip(a, b, strict=False):
        if x != y:
            break
        n += 1
    return n


def save_plan(store: SessionStore, subject: str, plan: Plan) -> tuple[int, int]:
    """Assign ``plan`` to ``subject``; when it revises the active plan, the leading steps
    it keeps unchanged keep their attempts (a done step stays done). Returns
    (assignment id, steps carried over)."""
    current = store.active_plan(subject)
    carried = 0
    if current is not None:
        try:
            old = plan_from_dict(current["plan"], f"plan {current['plan_name']!r}")
        except PlanError:
            old = None
        if old is not None:
            carried = unchanged_steps(old, plan)
    aid = store.revise_plan(subject, plan.name, plan.to_dict(), carried)
    return aid, carried


def plan_to_toml(plan: Plan) -> str:
    """The plan as a plan file (the module docstring's format); :func:`load_plan` reads
    it back to an equal plan."""

    def value(v: Any) -> str:
        return dumps_toml({"v": v}).split(" = ", 1)[1].strip()

    lines = [f"name = {value(plan.name)}", f"title = {value(plan.title)}"]
    if plan.source:
        lines.append(f"source = {value(plan.source)}")
    for step in plan.to_dict()["step"]:
        lines += ["", "[[step]]"]
        for key in ("day", "game", "protocol", "label"):
            lines.append(f"{key} = {value(step[key])}")
        if step["set"]:
            pairs = ", ".join(f"{k} = {value(v)}" for k, v in step["set"].items())
            lines.append(f"set = {{ {pairs} }}")
        if "duration_s" in step:
            lines.append(f"duration_s = {value(step['duration_s'])}")
        lines.append(f"rest_s = {value(step['rest_s'])}")
    return "\n".join(lines) + "\n"


def step_options(
    step: PlanStep,
    subject: str,
    *,
    db: Path | None = None,
    player: str | None = None,
    seed: int | None = None,
    device: str = "sim",
    base_overrides: Mapping[str, str] | None = None,
) -> SessionOptions:
    """The :class:`~game.runtime.session.SessionOptions` of a plan step for ``subject``.

    ``base_overrides`` (the subject's preset, as ``--set`` strings) go under the
    step's own values: the plan decides its conditions and durations.
    """

    overrides = {**dict(base_overrides or {}), **{k: override_text(v) for k, v in step.set.items()}}
    return SessionOptions(
        game=step.game,
        device=device,
        subject=subject,
        protocol=step.protocol,
        seed=seed,
        db=db,
        overrides=overrides,
        player=player,
        seconds=step.duration_s,
    )


def run_today(
    db: Path | None,
    subject: str,
    *,
    player: str | None = "virtual",
    seed: int | None = None,
    all_days: bool = False,
    on_step: Callable[[StepState, dict[str, Any]], None] | None = None,
    rest: Callable[[float], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the subject's plan headless from its next step: today's steps, or every
    remaining day with ``all_days``. Returns the summaries of the sessions run.

    A step whose attempt crashed (its session is ``aborted`` once the store is
    opened again) runs again in full; done steps are never repeated. Each
    attempt is recorded against its session before the session's first tick.
    ``rest(seconds)`` is called between steps (headless: None, no waiting).
    ``seed`` seeds step k with ``seed + k``.
    """

    summaries: list[dict[str, Any]] = []
    with open_store(db) as store:  # opening marks crashed attempts aborted
        state = progress(store, subject)
        if state is None:
            raise PlanError(f"subject {subject} has no plan; assign one with 'plan assign'")
        if state.finished:
            return []
        day = state.current_day
        for s in state.steps:
            if s.status == DONE or (not all_days and s.step.day != day):
                continue
            preset = {k: override_text(v) for k, v in store.preset(subject, s.step.game).items()}
            options = step_options(
                s.step,
                subject,
                db=db,
                player=player,
                seed=None if seed is None else seed + s.index,
                base_overrides=preset,
            )
            session = build_session(options)
            assert session.session_id is not None  # step options record the session
            store.start_plan_step(state.assignment_id, s.index, session.session_id)
            summary = run_session(session)
            summaries.append(summary)
            if on_step is not None:
                on_step(s, summary)
            if summary.get("status") != "complete":
                break  # an interrupted step stops the plan; it resumes there
            if rest is not None and s.step.rest_s > 0:
                rest(s.step.rest_s)
    return summaries


def describe(state: PlanProgress) -> list[str]:
    """Lines for the CLI and the report: each step with its day and status."""
    lines = [f"{state.plan.title} ({state.plan.name}), assigned {_date(state.assigned_at)}"]
    for s in state.steps:
        sid = f"  session {s.session_id}" if s.session_id is not None else ""
        lines.append(f"  day {s.step.day}  {s.index + 1:>2}. {s.step.title():<40} {s.status}{sid}")
    a = state.adherence()
    lines.append(
        f"  {a['steps_done']}/{a['steps']} steps done, {a['days_done']}/{a['days']} days, "
        f"{a['attempts_not_completed']} attempt(s) not completed"
    )
    return lines


def _date(text: str) -> str:

    return format_local(text, "%Y-%m-%d") or str(text)
