"""What tests and benchmarks share: stub devices and levels, the shared real data.

Imported as ``tests.support`` (the project root is on ``sys.path`` under pytest
and in every ``bench/`` script), so one copy serves both.
"""
