"""Per-subject presets: a subject's parameter values per game, with their history.

The store keeps every version of a preset (``SessionStore.save_preset``,
``preset_history``). A session of a subject applies the computer's saved
settings, then the subject's preset over them, then a ``--config`` file and
``--set`` values (``game.runtime.session.load_config``): the subject's own settings
win over the computer's, explicit values over both.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any  # Any: parameter values

from game.runtime.settings import override_text, validate_values
from levels.base import LevelSpec

if TYPE_CHECKING:
    from game.store import SessionStore


def subject_values(store: SessionStore, subject: str, spec: LevelSpec) -> dict[str, Any]:
    """The subject's current preset for ``spec``'s game, parsed and validated.

    A stored preset that no longer passes the game's table (a range changed)
    raises :class:`~game.runtime.settings.SettingsError` naming it; none of it is used.
    """

    values = store.preset(subject, spec.name)
    if not values:
        return {}
    return validate_values(spec, values, f"preset of {subject} for {spec.name}")


def save_subject_preset(
    store: SessionStore,
    subject: str,
    spec: LevelSpec,
    changes: Mapping[str, Any],
    source: str = "therapist",
) -> int:
    """Merge ``changes`` into the subject's preset, validate the whole, store it.

    Values equal to the game's default are dropped (the default applies).
    Returns the preset's version; nothing is stored when validation fails.
    """

    rows = spec.parameters()
    merged = {**store.preset(subject, spec.name), **dict(changes)}
    parsed = validate_values(spec, merged, f"preset of {subject} for {spec.name}")
    kept = {k: v for k, v in parsed.items() if v != rows[k].default}
    return store.save_preset(subject, spec.name, kept, source=source)


def as_overrides(values: Mapping[str, Any]) -> dict[str, str]:
    """Parsed values as ``--set`` strings (booleans as true/false)."""

    return {k: override_text(v) for k, v in values.items()}
