"""A subject's training programme: plans across days, per-subject presets, progress.

:mod:`~game.programs.plans` (session plans in TOML: steps, rests, days, adherence),
:mod:`~game.programs.presets` (a subject's parameter values per game, with their
history), :mod:`~game.programs.progress` (key metrics and series across sessions,
as data for the screens and the PDF), and :mod:`~game.programs.mirror_square`
(mirror-square's pre-train sweep and default-model training, which need sessions).
"""
