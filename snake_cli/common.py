"""Shared pieces of the `snake` subcommands: one-line errors (exit 2), JSON output, progress bars."""
from __future__ import annotations

import argparse
import json
import sys
import threading
from typing import Any, Iterable, Iterator, TypeVar

T = TypeVar("T")
USAGE_ERROR = 2


class CommandError(Exception):
    """A user error: printed as one line on stderr, exit code 2."""


class Parser(argparse.ArgumentParser):
    """argparse with the project's error convention: one line on stderr, exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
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
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {value}")
    return value


def positive_int(text: str) -> int:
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
    return _float_arg(text, zero_ok=False)


def non_negative_float(text: str) -> float:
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


def emit_json(payload: dict[str, Any]) -> None:
    """One JSON object on stdout."""
    sys.stdout.write(json.dumps(payload, allow_nan=False) + "\n")
    sys.stdout.flush()


def progress(items: Iterable[T], total: int | None = None, desc: str = "", enabled: bool = True) -> Iterator[T]:
    """A tqdm progress bar on stderr (quiet when stderr is not a terminal unless forced)."""
    from tqdm import tqdm

    yield from tqdm(items, total=total, desc=desc, file=sys.stderr, disable=not enabled or None,
                    dynamic_ncols=True, leave=False)


def default_model(model: str | None, ranker: str) -> str | None:
    """The SVM model file a command uses: the one given, else (ranker svm) the shipped models/default.npz.
    Every command that takes --model defaults the same way (planner_node's '' means the same)."""
    if model is not None or ranker != "svm":
        return model
    from snake_sim_node.core.config import ConfigError, data_path

    try:
        return str(data_path("models", "default.npz"))
    except ConfigError as exc:
        raise CommandError(f"no SVM model given and none shipped: {exc}") from None


# --- what a search will cost, before it starts ------------------------------------------------------------
def cost_guard_config(path: str | None = None) -> dict[str, float]:
    """`cost_guard` of config/planner.yaml (the one source of these defaults), or of the planner.yaml at `path`."""
    from snake_planner_node.core.search.settings import load_planner_config

    section = load_planner_config(path).get("cost_guard") or {}
    return {"max_simulations": int(section.get("max_simulations", 200_000)),
            "simulations_per_second": float(section.get("simulations_per_second", 20.0)),
            "progress_interval_s": float(section.get("progress_interval_s", 10.0))}


def search_cost(settings: Any, searches: int = 1, config: str | None = None) -> tuple[int, float]:
    """(simulations without pruning, estimated seconds) of `searches` searches of `settings` (SearchSettings).
    The estimate uses the configured simulations per second per worker, scaled down by the machine's load
    when it is above its core count (each worker then gets about cores / load of a core); pruning only
    lowers the count."""
    from snake_planner_node.core.search import tree_size

    if settings.search == "gait":
        return 0, 0.0
    sims = searches * tree_size(len(settings.candidates), settings.depth, settings.tier, settings.beam)
    rate = cost_guard_config(config)["simulations_per_second"] * settings.worker_count() * cpu_share()
    return sims, sims / rate


def cpu_share() -> float:
    """The share of a core a new process can expect: 1, or cores / (1-minute load) on a loaded machine."""
    import os

    try:
        load = os.getloadavg()[0]
    except OSError:
        return 1.0
    cores = os.cpu_count() or 1
    return 1.0 if load <= cores else cores / load


def duration(seconds: float) -> str:
    """12 s, 4.2 min, 3.1 h, 2.5 days: a human-readable estimate."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:,.1f} days"


def check_cost(command: str, settings: Any, force: bool, searches: int = 1,
               config: str | None = None) -> tuple[int, float]:
    """Print the tree size and the estimated time on stderr before a search; refuse (CommandError, exit 2,
    before anything is written) above cost_guard.max_simulations unless `force`."""
    sims, seconds = search_cost(settings, searches, config)
    if not sims:
        return sims, seconds
    guard = cost_guard_config(config)
    bound, rate = guard["max_simulations"], guard["simulations_per_second"]
    share = cpu_share()
    loaded = f", machine load {1 / share:.1f}x its cores" if share < 1 else ""
    what = (f"{settings.search} search, depth {settings.depth}: at most {sims:,} simulations (fewer when pruned), "
            f"estimated {duration(seconds)} with {settings.worker_count()} worker(s) at {rate * share:.3g} "
            f"simulations/s each ({rate:g} on an idle core{loaded})")
    if sims > bound and not force:
        raise CommandError(f"refused: {what}; above the bound of {bound:,} simulations (config/planner.yaml "
                           f"cost_guard.max_simulations): use a smaller depth, tier or beam, or --force")
    sys.stderr.write(f"snake {command}: {what}\n")
    return sims, seconds


class LiveLine:
    """A progress line on stderr. On a terminal one line rewritten in place (refreshed every second); when
    stderr is a file or a pipe a full line every `interval` seconds (so a log gets a handful of lines, not
    one per update) and the last state at close. `render()` gives the current text."""

    def __init__(self, render: Any, interval: float | None = None, tty: bool | None = None):
        self.render = render
        self.tty = sys.stderr.isatty() if tty is None else tty
        self.interval = 1.0 if self.tty else (cost_guard_config()["progress_interval_s"] if interval is None else interval)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._written = ""
        self._thread = threading.Thread(target=self._run, name="progress-line", daemon=True)
        self._thread.start()

    def _write(self, final: bool = False) -> None:
        with self._lock:
            text = self.render()
            if not text or (final and text == self._written and not self.tty):
                return
            if self.tty:
                sys.stderr.write("\r" + text + "\033[K" + ("\n" if final else ""))
            else:
                sys.stderr.write(text + "\n")
            sys.stderr.flush()
            self._written = text

    def update(self) -> None:
        """The state changed: on a terminal show it now (elsewhere it waits for the next tick)."""
        if self.tty:
            self._write()

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self._write()

    def close(self) -> None:
        """Stop the ticks and leave the last state on its own line."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=5)
        self._write(final=True)
