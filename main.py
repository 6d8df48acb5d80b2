"""Entry point: ``python main.py [COMMAND ...]``; all logic lives in :mod:`game.cli`."""

import os

# One BLAS thread, set before numpy/scipy load their OpenBLAS (see docs/ARCHITECTURE.md).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # keep --json output and logs clean

from game.cli import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
