"""Where the real recordings of ``shared/data`` are: beside the checkout, or named by a variable.

The steering repository's ``shared/data`` sits next to the project's checkout
(``../shared/data``). Set :data:`DATA_ENV` to the folder that holds the data
sets (``emg-myo-wrist/`` ...) to use another copy. A test that needs a data set
that is not there is skipped with a reason naming where it looked and the variable.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: the folder holding the shared data sets, when not at ``../shared/data``
DATA_ENV = "MOTORTRAIN_SHARED_DATA"
EMG = "emg-myo-wrist"


def data_root() -> Path:
    """The folder of the shared data sets: ``$MOTORTRAIN_SHARED_DATA``, else ``../shared/data``."""
    env = os.environ.get(DATA_ENV, "").strip()
    return Path(env).expanduser() if env else (ROOT.parent / "shared" / "data").resolve()


def data_set(name: str) -> Path:
    """The folder of data set ``name`` (it may not exist: see :func:`needs`)."""
    return data_root() / name


def missing_reason(name: str) -> str:
    return (
        f"shared data set {name!r} not found at {data_set(name)} "
        f"(set {DATA_ENV} to the folder that holds {name}/)"
    )


def needs(name: str) -> pytest.MarkDecorator:
    """A mark that skips a test, saying where it looked, when data set ``name`` is absent."""
    return pytest.mark.skipif(not data_set(name).is_dir(), reason=missing_reason(name))
