"""Shared fixtures. Worlds are real PyBullet worlds (DIRECT mode); nothing physical is mocked."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture
def flat_spec():
    from snake_sim_node.spec import WorldSpec
    return WorldSpec.load("flat", 0)


@pytest.fixture
def flat_world(flat_spec):
    from snake_sim_node.world import World
    with World(flat_spec) as world:
        yield world


def run_snake(*args: str, timeout: float = 120, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run the `snake` command as a user would (same interpreter, from the source tree)."""
    full_env = dict(os.environ, **(env or {}))
    return subprocess.run([sys.executable, "-m", "snake_cli.main", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout, env=full_env)
