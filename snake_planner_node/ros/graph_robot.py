"""The receding driver's world through the ROS graph (core.receding.RecedingWorld): `GraphRobot` takes a
round's root from the simulator client, searches it with the node's search pool and runs its actions on
the executor link, each measured at its `done`. It talks to the planner node only through these parts and
the `StatusOut` it is given (planner_status), never through the node's fields."""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from snake_sim_node.core.clone import SnapshotError, predict_from_snapshot, snapshot_positions, spec_from_dict
from snake_sim_node.core.reward import Metrics

from snake_planner_node.core.receding import PlanFailed
from snake_planner_node.core.search import Planner, SearchError, SearchResult, SearchSettings
from snake_planner_node.ros.executor_link import ExecutorLink
from snake_planner_node.ros.sim_client import SimClient


class StatusOut(Protocol):
    """Where a plan's progress goes (planner_status, the calling thread's plan)."""

    def publish_status(self, state: str, reason: str = "", **extra: Any) -> None:
        """Publish one planner_status event."""


class SearchPool:
    """The node's search Planner (its worker pool), started at once in the background: worker processes
    take seconds to import the simulator, so not on the first plan."""

    PROGRESS_S = 0.1   # s: searching progress on planner_status at most this often

    def __init__(self, first_settings: Callable[[], SearchSettings], cancel: threading.Event, log: Any) -> None:
        self.cancel, self.log = cancel, log
        self.planner: Planner | None = None
        self._last_progress = 0.0
        self._ready = threading.Thread(target=self._start, args=(first_settings,), daemon=True)
        self._ready.start()

    def _start(self, first_settings: Callable[[], SearchSettings]) -> None:
        try:
            self.planner = Planner.for_settings(first_settings())
        except Exception as exc:   # reported again, with the reason, by the first plan request
            self.log.warning(f"search pool not started yet: {exc}")

    def search(self, root: dict[str, Any], settings: SearchSettings, tier_offset: int, out: StatusOut) -> SearchResult:
        """One search from `root`, its progress on `out` (a cancelled search ends the plan in the driver)."""
        self._ready.join()
        if self.planner is None:
            self.planner = Planner.for_settings(settings)

        def progress(fraction: float, tier: int, evaluations: int) -> None:
            now = time.monotonic()
            if now - self._last_progress > self.PROGRESS_S:
                self._last_progress = now
                out.publish_status("searching", progress={"fraction": fraction, "tier": tier + tier_offset,
                                                          "evaluations": evaluations})
        out.publish_status("searching", progress={"fraction": 0.0, "tier": tier_offset, "evaluations": 0})
        try:
            return self.planner.plan(root, settings, progress=progress, cancel=self.cancel)
        except (SearchError, SnapshotError, ValueError) as exc:
            raise PlanFailed(f"search failed: {exc}") from None

    def wait(self, timeout: float) -> None:
        """Until the pool has started (or failed to), `timeout` s at most."""
        self._ready.join(timeout=timeout)

    def close(self) -> None:
        """Close the worker pool (a pool still starting is left to the process's exit)."""
        if self.planner is not None:
            self.planner.close()


class GraphRobot:
    """The driver's world through the graph (RecedingWorld): a round's root is the snapshot service's answer
    (the simulator paused from it until the round's first action starts), its actions go to the executor
    one id at a time, each measured from the joint state and body poses stamped at its `done`."""

    def __init__(self, sim: SimClient, link: ExecutorLink, pool: SearchPool, out: StatusOut,
                 snapshot_timeout: float, action_timeout: float, lookahead: bool, pause: bool) -> None:
        self.sim, self.link, self.pool, self.out = sim, link, pool, out
        self.snapshot_timeout, self.action_timeout = snapshot_timeout, action_timeout
        self.lookahead, self.pause = lookahead, pause
        self.spec: Any = None

    def take_snapshot(self) -> dict[str, Any]:
        """Once the executor is idle, pause the simulator (when asked) and take the round's root from the
        snapshot service."""
        self.out.publish_status("snapshot")
        self.link.wait_idle(self.action_timeout)
        if self.pause:
            self.sim.pause(True, self.snapshot_timeout)
        root = self.sim.snapshot(self.snapshot_timeout)
        self.spec = spec_from_dict(root["spec"])
        self.link.set_reference(self.spec, root["state"]["start_positions"])
        return root

    def search(self, root: Any, settings: SearchSettings, tier_offset: int, cancel: threading.Event) -> SearchResult:
        """One search with the node's pool (its progress on planner_status)."""
        return self.pool.search(root, settings, tier_offset, self.out)   # (the pool watches the same cancel event)

    def action_name(self, action_id: int) -> str:
        """The name of an action of the snapshot's action set."""
        return self.spec.actions[action_id].name

    def predict(self, root: dict[str, Any], actions: Sequence[int]) -> tuple[dict[str, Any], np.ndarray]:
        """The model's prediction of a round (receding.PredictingWorld): the driver measures each round's
        prediction error against the next snapshot (the robot's or the twin's)."""
        try:
            return predict_from_snapshot(root, list(actions))
        except (SnapshotError, ValueError) as exc:
            raise PlanFailed(f"cannot predict the round: {exc}") from None

    def positions(self, root: dict[str, Any]) -> np.ndarray:
        """The body positions of a snapshot (a twin's: its fit of the measured bodies)."""
        return snapshot_positions(root)

    def execute(self, actions: Sequence[int], on_done: Callable[[Metrics], None], cancel: threading.Event) -> None:
        """Send the actions to the executor; the simulator resumes when the first one starts."""
        # The first action starts on the frozen state the search started from; then the sim runs on.
        self.link.execute(list(actions), self.action_timeout, self.lookahead, on_done,
                          on_started=lambda: self.sim.pause(False, self.snapshot_timeout))
