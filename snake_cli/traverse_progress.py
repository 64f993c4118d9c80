"""What a `snake traverse` run has so far and how it shows while it runs: the Outcome (kept when Ctrl-C
ends the run early), the Interrupt that turns Ctrl-C and SIGTERM into a stop event, the live progress
line on stderr and the mean action duration its estimates use."""
from __future__ import annotations

import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from snake_planner_node.core.traverse import Recording
from snake_ros import shutdown
from snake_sim_node.core.spec import WorldSpec

from .common import duration
from .search_commands import LiveLine


INTERRUPTED = "interrupted (Ctrl-C)"


@dataclass
class Outcome:
    """What a traversal has so far (kept when Ctrl-C ends it early): the plan's JSON, the start position, the
    bag or the in-process recording, the graph's node exit codes, the baselines and pictures done, and the
    stage a Ctrl-C interrupted after the plan ended (None when none did)."""

    plan: dict[str, Any] = field(default_factory=lambda: {"state": "failed", "reason": "the plan did not start",
                                                           "executed": [], "actions": []})
    start_mean_y: float = 0.0
    bag: Path | None = None
    recording: Recording | None = None
    nodes: dict[str, int] = field(default_factory=dict)
    baselines: dict[str, Any] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    interrupted: str | None = None
    late_commands: int | None = None   # commands that reached the robot late (the sim's count; None: unknown)

    def failed_nodes(self) -> dict[str, int]:
        """The graph's nodes that did not exit 0 (a traceback, an unhandled signal, killed after the stop)."""
        return {name: code for name, code in self.nodes.items() if code != 0}


class Interrupt:
    """While entered, Ctrl-C, SIGTERM and SIGHUP (a closed terminal) set `event` instead of raising: the work in progress (a search, an
    action, a baseline, a picture) checks it and stops cleanly, and nothing is cut in the middle (a
    KeyboardInterrupt inside PyBullet's client constructor left a traceback from its __del__). `at` is the
    `stage` the first signal came in; `message` is written on stderr then."""

    def __init__(self, message: str = "") -> None:
        self.event, self.message = threading.Event(), message
        self.stage: str | None = None
        self.at: str | None = None

    def __enter__(self) -> "Interrupt":
        self.previous = {s: signal.signal(s, self._on_signal) for s in shutdown.SIGNALS}
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, handler in self.previous.items():
            signal.signal(s, handler)

    def _on_signal(self, signum: int, frame: object) -> None:
        if not self.event.is_set():
            self.at = self.stage
            if self.message:
                sys.stderr.write(self.message)
        self.event.set()


def _mean_duration(spec: WorldSpec) -> float:
    """The mean duration (s) of the field's atomic actions."""
    return sum(a.duration for a in spec.actions.actions) / len(spec.actions.actions)


class ProgressLine:
    """The live line on stderr (common.LiveLine: in place on a terminal, every few seconds in a log): tier,
    actions done, y_min, reward, elapsed and ETA (the up-front estimate until the first action is done)."""

    def __init__(self, total: int, tier: int, start: float, estimate_s: float = 0.0):
        self.total, self.tier, self.start, self.estimate_s = total, tier, start, estimate_s
        self.plan: dict[str, Any] = {}
        self.state = "starting"
        self.line = LiveLine(self.text)

    def update(self, plan: dict[str, Any], state: str = "executing") -> None:
        """A new plan payload (and the planner's state): the line is redrawn when it is due."""
        self.plan, self.state = plan, state or self.state
        self.line.update()

    def text(self) -> str:
        """The line as it reads now."""
        executed = list(self.plan.get("executed", []))
        done = len(executed)
        last = executed[-1] if done else {"y_min": 0.0, "reward": 0.0}
        elapsed = time.monotonic() - self.start
        eta = (duration(elapsed / done * (self.total - done)) if done
               else "~" + duration(max(self.estimate_s - elapsed, 0.0)) if self.estimate_s else "?")
        tiers = -(-self.total // self.tier)
        return (f"[{self.state}] tier {min(done // self.tier + 1, tiers)}/{tiers}  "
                f"actions {done}/{self.total}  y_min {last['y_min']:+.3f} m  reward {last['reward']:+.4f}  "
                f"elapsed {duration(elapsed)}  ETA {eta}")

    def close(self) -> None:
        """End the live line (what follows on stderr starts on a new line)."""
        self.line.close()
