"""The app's screens, one file each: main menu, settings, plan, play, pause, therapist
panel, console window, results and history.

A screen imports the UI toolkit (:mod:`game.ui`) and the layers below it, never
another screen: it asks ``self.app.nav`` (:mod:`game.ui.navigation`) to go
somewhere, and gets what it needs from the screen before it as arguments.
"""
