"""Per-subject presets: a subject's parameter values per game, with their history.

The store keeps every version of a preset (``SessionStore.save_preset``,
``preset_history``). A session of a subject applies the computer's saved
settings, then the subject's preset over them, then a ``--config`` file and
``--set`` values (``game.runtime.session.load_config``): the subject's own settings
win over the computer's, explicit values over both.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def subject_values(store: Any, subject: str, spec: Any) -> dict[str, Any]:
    """The subject's current preset for ``spec``'s game, parsed and validated.

    A stored preset that no longer passes the game's table (a range changed)
    raises :class:`~game.runtime.settings.SettingsError` naming it; none of it is used.
    """
    from game.runtime.settings import validate_values

    values = store.preset(subject, spec.name)
    if not values:
        return {}
    return validate_values(spec, values, f"preset of {subject} for {spec.name}")


def save_subject_preset(
    store: Any, subject: str, spec: Any, changes: Mapping[str, Any], source: str = "therapist"
) -> int:
    """Merge ``changes`` into the subject's preset, validate the whole, store it.

    Values equal to the game's default are dropped (the default applies).
    Returns the preset's version; nothing is stored when validation fails.
    """
    from game.runtime.settings import validate_values

    rows = spec.parameters()
    merged = {**store.preset(subject, spec.name), **dict(changes)}
    parsed = validate_values(spec, merged, f"preset of {subject} for {spec.name}")
    kept = {k: v for k, v in parsed.items() if v != rows[k].default}
    return store.save_preset(subject, spec.name, kept, source=source)


def as_overrides(values: Mapping[str, Any]) -> dict[str, str]:
    """Parsed values as ``--set`` strings (booleans as true/false)."""
    return {
        k: ("true" if v is True else "false" if v is False else str(v)) for k, v in values.items()
    }


def save_menu_changes(menu: Any, changes: Mapping[str, str]) -> bool:
    """The settings menu's Save for a chosen subject: the changes go into the subject's
    preset (a new version), all or nothing; the menu shows what happened."""
    from game.runtime.settings import SettingsError
    from game.store import StoreError
    from game.ui.screens.settings_menu import show_value
    from levels.params import ParameterError

    try:
        version = save_subject_preset(
            menu.app.store, menu.subject, menu.spec, changes, source="settings menu"
        )
    except (ParameterError, SettingsError) as exc:
        bad = next((n for n in changes if n in str(exc)), None)
        if bad is not None:
            menu.entries[bad].set_text(show_value(menu.values[bad]))
        menu.say(f"Not saved: {exc}", error=True)
        return False
    except (StoreError, OSError) as exc:
        menu.say(f"Not saved: {exc}", error=True)
        return False
    menu._load_values()  # the computer's values with the new preset over them
    for name in menu.rows:
        menu.entries[name].set_text(show_value(menu.values[name]))
    menu.say(
        f"Saved {len(changes)} change(s) for {menu.subject} in {menu.spec.title} "
        f"(preset version {version})."
    )
    return True
