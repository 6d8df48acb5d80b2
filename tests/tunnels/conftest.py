"""Shared fixtures for the tunnels tests."""

from __future__ import annotations

import pytest

from levels.tunnels.config import TunnelsConfig
from levels.tunnels.learning import torque_task


@pytest.fixture(scope="session")
def config() -> TunnelsConfig:
    return TunnelsConfig()


@pytest.fixture(scope="session")
def bundle(config):
    return torque_task(config)
