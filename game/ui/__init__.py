"""The window: the app shell, its screens and the toolkit they share.

The toolkit (what every screen may use): :mod:`~game.ui.scenes` (scenes, the
scene stack, and the :class:`~game.ui.scenes.Host` and
:class:`~game.ui.scenes.Navigation` protocols a screen reaches the app through),
:mod:`~game.ui.layout` (scaling and layout checks), :mod:`~game.ui.theme`
(font, palette, high contrast), :mod:`~game.ui.format` (numbers and times as
text), :mod:`~game.ui.charts`, :mod:`~game.ui.hud`, :mod:`~game.ui.instructions`,
:mod:`~game.ui.therapist_controls`, :mod:`~game.ui.choice` (what screens pass each
other) and :mod:`~game.ui.frame_stats`. The screens are in :mod:`game.ui.screens`,
one file each; :mod:`~game.ui.navigation` is the only code that constructs them,
and :mod:`~game.ui.app` owns the window, the clock and the loop.
"""
