"""Shared pieces of the `snake` subcommands: one-line errors (exit 2), argument types, JSON output, progress
bars. Every command imports this module, so it stays light (no rclpy, PyBullet, scikit-learn, matplotlib, nor
the search package: the search-cost guard and the live progress line are in search_commands.py)."""
from __future__ import annotations

import argparse
import fcntl
import json
import os
import random
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Iterator, TypeVar

from tqdm import tqdm

from snake_config.loader import ConfigError, data_path

T = TypeVar("T")
USAGE_ERROR = 2


class CommandError(Exception):
    """A user error: printed as one line on stderr, exit code 2."""


class Parser(argparse.ArgumentParser):
    """argparse with the project's error convention: one line on stderr, exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print the usage error as one line on stderr and exit 2."""
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(USAGE_ERROR)


def id_list(text: str) -> list[int]:
    """'3,3,7' -> [3, 3, 7] (argparse type)."""
    try:
        values = [int(part) for part in text.split(",") if part.strip() != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one id")
    return values


def non_negative_int(text: str) -> int:
    """An integer >= 0 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {value}")
    return value


def positive_int(text: str) -> int:
    """An integer > 0 (argparse type)."""
    value = non_negative_int(text)
    if value == 0:
        raise argparse.ArgumentTypeError("expected a positive integer, got 0")
    return value


def _float_arg(text: str, zero_ok: bool) -> float:
    """A finite float > 0 (or >= 0 when zero_ok), as an argparse type."""
    what = "a number >= 0" if zero_ok else "a positive number"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if not (value >= 0 if zero_ok else value > 0) or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (argparse type)."""
    return _float_arg(text, zero_ok=False)


def non_negative_float(text: str) -> float:
    """A finite number >= 0 (argparse type)."""
    return _float_arg(text, zero_ok=True)


def fraction(text: str) -> float:
    """A number in [0, 1] (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}")
    return value


def share_list(text: str) -> list[float]:
    """'0.5,0.5' -> [0.5, 0.5]: numbers >= 0, at least one of them positive (argparse type)."""
    try:
        values = [non_negative_float(part) for part in text.split(",")]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers >= 0, got {text!r}") from None
    if not any(v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected at least one positive share, got {text!r}")
    return values


def emit_json(payload: dict[str, Any]) -> None:
    """One JSON object on stdout."""
    sys.stdout.write(json.dumps(payload, allow_nan=False) + "\n")
    sys.stdout.flush()


def progress(items: Iterable[T], total: int | None = None, desc: str = "", enabled: bool = True) -> Iterator[T]:
    """A tqdm progress bar on stderr (quiet when stderr is not a terminal unless forced)."""
    yield from tqdm(items, total=total, desc=desc, file=sys.stderr, disable=not enabled or None,
                    dynamic_ncols=True, leave=False)


def default_model(model: str | None, ranker: str) -> str | None:
    """The SVM model file a command uses: the one given, else (ranker svm) the shipped models/default.npz.
    Every command that takes --model defaults the same way (planner_node's '' means the same)."""
    if model is not None or ranker != "svm":
        return model
    try:
        return str(data_path("models", "default.npz"))
    except ConfigError as exc:
        raise CommandError(f"no SVM model given and none shipped: {exc}") from None


def duration(seconds: float) -> str:
    """12 s, 4.2 min, 3.1 h, 2.5 days: a human-readable estimate."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:,.1f} days"


# RTPS well-known ports: a DDS participant of domain d binds UDP ports PB + DG * d + (offsets below DG)
DDS_PORT_BASE, DDS_DOMAIN_GAIN = 7400, 250
ISOLATED_DOMAINS = range(1, 101)


def bound_udp_ports() -> set[int]:
    """The local UDP ports bound on this machine, any process's (Linux /proc/net; empty where it is missing)."""
    ports: set[int] = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(table) as f:
                lines = f.read().splitlines()[1:]
        except OSError:
            continue
        ports.update(int(line.split()[1].rsplit(":", 1)[1], 16) for line in lines if line.strip())
    return ports


def domains_in_use() -> set[int]:
    """The DDS domains with a participant on this machine now (one bound UDP port of theirs is enough)."""
    return {(port - DDS_PORT_BASE) // DDS_DOMAIN_GAIN for port in bound_udp_ports() if port >= DDS_PORT_BASE}


def isolated_ros_env(used: set[int] | None = None) -> dict[str, str]:
    """os.environ plus a ROS_DOMAIN_ID of 1..100 that no participant on this machine uses now, and
    localhost-only discovery: a graph that sees no other one on this machine or network (the tests' and the
    benchmarks'; two test runs side by side once shared a random domain).

    `used` holds the domains this process gave out before (it gets the new one): they are avoided while any
    other domain is free, so a just-stopped graph's late packets never reach the next one. Once every free
    domain has been given out (a session of more than 100 graphs), the record starts over among the domains
    no participant uses now - the suite once failed its 101st graph here."""
    used = used if used is not None else set()
    in_use = domains_in_use()
    free = sorted(set(ISOLATED_DOMAINS) - used - in_use)
    if not free:
        free = sorted(set(ISOLATED_DOMAINS) - in_use)
        if not free:
            raise RuntimeError(f"no free ROS domain in {ISOLATED_DOMAINS.start}..{ISOLATED_DOMAINS.stop - 1}: "
                               f"every one has a DDS participant on this machine")
        used.clear()
    domain = random.Random(os.getpid() * 7919 + time.monotonic_ns()).choice(free)
    used.add(domain)
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               RMW_IMPLEMENTATION="rmw_fastrtps_cpp", PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


RUN_LOCK = ".snake_run.lock"


class RunFolder:
    """A run folder claimed by this process for as long as it is open: created if missing, refused when it
    holds anything but the lock or another process holds the lock (two runs into one --out each thought the
    folder theirs and one run's files were lost). The lock is an flock(2): the kernel drops it when the
    process ends, however it ends; close() removes the lock file."""

    def __init__(self, path: Path):
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            raise CommandError(f"run folder {self.path} is a file")
        self.path.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path / RUN_LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(self._fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(self._fd)
            raise CommandError(f"run folder {self.path} is in use by another run (pid {owner})") from None
        others = [p.name for p in self.path.iterdir() if p.name != RUN_LOCK]
        if others:
            self.close(remove=False)
            raise CommandError(f"run folder {self.path} exists and is not empty ({len(others)} entries)")
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)

    def close(self, remove: bool = True) -> None:
        """Release the folder (the lock file removed first, while still held)."""
        if self._fd is None:
            return
        if remove:
            try:
                (self.path / RUN_LOCK).unlink()
            except FileNotFoundError:
                pass
        os.close(self._fd)
        self._fd = None
