"""One session, tick by tick, for every runner: the app, the CLI, benches, studies, tests.

:mod:`~game.runtime.options` says what to run (:class:`SessionOptions`, seeds);
:mod:`~game.runtime.build` turns options into a :class:`~game.runtime.session.Session`
(level, device behind the safety wrapper, engine, player, recorder, script) and
runs one headless; :mod:`~game.runtime.loop` is the fixed-step loop and the real
clock; :mod:`~game.runtime.script` reads scripted playthroughs;
:mod:`~game.runtime.settings` reads config files and the per-user settings (and
opens the store with the lab's privacy policy); :mod:`~game.runtime.textfiles`
reads any user-supplied text file defensively; :mod:`~game.runtime.checking` gives
the level checker real sessions. Nothing here imports the UI.
"""
