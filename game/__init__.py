"""The app shell above the games: sessions, their records, the screens and the command line.

Subpackages by concern, each importing only those below it
(``tests/core/test_layers.py``): :mod:`game.store` (the session database),
:mod:`game.runtime` (one session, tick by tick), :mod:`game.programs` (plans,
presets, progress) and :mod:`game.study` (in-silico studies), :mod:`game.reports`
(PDF and video), :mod:`game.ui` (the window and its screens) and :mod:`game.cli`
(``python main.py``). See docs/ARCHITECTURE.md.
"""
