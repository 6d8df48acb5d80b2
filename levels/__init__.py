"""The games. Importing this package registers every game that is present."""

from importlib import import_module

GAME_PACKAGES = ("tunnels", "ring_wire", "mirror_square", "emg_trigger")

for _pkg in GAME_PACKAGES:
    try:
        import_module(f"levels.{_pkg}")
    except ModuleNotFoundError as _exc:  # a game not written yet; anything else is a bug
        if _exc.name != f"levels.{_pkg}":
            raise
