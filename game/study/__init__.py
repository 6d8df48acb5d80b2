"""In-silico studies: a cohort of virtual subjects through a source's protocol, on Dask.

:mod:`~game.study.spec` reads and validates a study spec (TOML, docs/studies.md),
:mod:`~game.study.runner` runs one task per subject (its sessions in order, its
state carried between them) on a Dask cluster or in process, and
:mod:`~game.study.report` writes the CSV, statistics, figures and report beside
the source's published result.
"""
