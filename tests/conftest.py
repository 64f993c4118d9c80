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


# --- ROS graphs in tests --------------------------------------------------------------------------------
# Every test that starts a ROS graph gets its own DDS domain and localhost-only discovery, so two test
# runs (or two tests) on one machine never see each other; every process it starts is stopped by its id.

import random
import signal
import time
from typing import Iterator

_used_domains: set[int] = set()


def fresh_ros_env() -> dict[str, str]:
    """os.environ plus an unused ROS_DOMAIN_ID (1..100) and localhost-only discovery."""
    rng = random.Random(os.getpid() * 7919 + time.monotonic_ns())
    while True:
        domain = rng.randint(1, 100)
        if domain not in _used_domains:
            _used_domains.add(domain)
            break
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               RMW_IMPLEMENTATION="rmw_fastrtps_cpp", PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


class Processes:
    """Processes started by one test; all are stopped (SIGINT, then SIGKILL) by their pid at teardown."""

    def __init__(self, env: dict[str, str]):
        self.env = env
        self.started: list[subprocess.Popen] = []

    def start(self, *args: str, cwd: Path = REPO, **kwargs) -> subprocess.Popen:
        proc = subprocess.Popen(list(args), cwd=cwd, env=kwargs.pop("env", self.env), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True, **kwargs)
        self.started.append(proc)
        return proc

    def snake(self, *args: str, **kwargs) -> subprocess.Popen:
        """Start `snake ARGS` (from the source tree, same interpreter)."""
        return self.start(sys.executable, "-m", "snake_cli.main", *args, **kwargs)

    @staticmethod
    def stop(proc: subprocess.Popen, timeout: float = 10.0) -> int:
        """Ctrl-C (SIGINT) by pid, then SIGKILL if it does not exit in time; returns the exit code."""
        if proc.poll() is None:
            try:
                os.kill(proc.pid, signal.SIGINT)
                proc.wait(timeout=timeout)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait(timeout=timeout)
        return proc.returncode

    def stop_all(self) -> None:
        for proc in reversed(self.started):
            self.stop(proc)
            try:   # children of the process group, if any survived
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            for stream in (proc.stdout, proc.stderr):
                if stream:
                    stream.close()


@pytest.fixture
def ros_env() -> dict[str, str]:
    return fresh_ros_env()


@pytest.fixture
def processes(ros_env) -> Iterator[Processes]:
    procs = Processes(ros_env)
    try:
        yield procs
    finally:
        procs.stop_all()


def wait_for(predicate, timeout: float, interval: float = 0.05, message: str = "condition"):
    """Poll predicate() until it returns a truthy value or `timeout` seconds pass (then AssertionError)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout:.1f} s waiting for {message}")
