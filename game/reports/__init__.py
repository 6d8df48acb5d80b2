"""Documents made from recorded sessions: the printable PDF report and the session video.

:mod:`~game.reports.pdf` (a subject's progress report, matplotlib, no display)
and :mod:`~game.reports.video` (a recorded session replayed through the game's
own view into a video file, off-screen).
"""
