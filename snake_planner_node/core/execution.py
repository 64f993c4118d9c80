"""The execution protocol of a plan's actions, without ROS: send the ids one at a time, follow the
executor's action_status events (started, done; a rejection, drop, halt or loss fails the plan), and
measure each action's result from the joint state and body poses the simulator stamped at its `done`.

planner_node feeds an `ExecutionMonitor` from its subscriptions and gives it the publisher of
atomic_action; the tests feed it by hand."""
from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any, Callable, Sequence

import numpy as np

from snake_sim_node.core.reward import Metrics, RewardSettings, measure

from snake_planner_node.core.receding import PlanCancelled, PlanFailed

STAMP_EPS = 1e-6   # s: a joint state and a pose "at" an event's stamp


class ExecutionMonitor:
    """What a planner hears of the executor (numbered action_status events) and of the simulator (joint
    states and body poses by stamp), with the waits of the execution protocol on them. Thread-safe: the
    add_* methods come from the subscription callbacks, the waits from the plan thread; `cancel` wakes
    every wait within 0.1 s (call `wake()` after setting it to wake them at once)."""

    def __init__(self, cancel: threading.Event, events: int = 1000, states: int = 600) -> None:
        self.cancel = cancel
        self.lock = threading.Condition()
        self.events: deque[tuple[int, dict[str, Any]]] = deque(maxlen=events)   # (count, event)
        self.event_count = 0
        self.joint_states: deque[tuple[float, np.ndarray]] = deque(maxlen=states)   # ~10 s at 60 Hz
        self.poses: deque[tuple[float, np.ndarray]] = deque(maxlen=states)
        self.start_positions: np.ndarray | None = None   # the episode's, from the round's snapshot
        self.reward_settings: RewardSettings | None = None

    # --- inputs (any thread) ------------------------------------------------------------------------
    def add_event(self, event: dict[str, Any]) -> None:
        """One decoded action_status event."""
        with self.lock:
            self.event_count += 1
            self.events.append((self.event_count, event))
            self.lock.notify_all()

    def add_joint_state(self, stamp: float, angles: np.ndarray) -> None:
        """The joint angles the simulator published at `stamp` (s)."""
        with self.lock:
            self.joint_states.append((stamp, angles))
            self.lock.notify_all()

    def add_poses(self, stamp: float, positions: np.ndarray) -> None:
        """The body positions the simulator published at `stamp` (s)."""
        with self.lock:
            self.poses.append((stamp, positions))
            self.lock.notify_all()

    def set_reference(self, start_positions: np.ndarray, reward_settings: RewardSettings) -> None:
        """What the executed results are measured against (the snapshot's episode start and reward settings)."""
        with self.lock:
            self.start_positions = np.asarray(start_positions, dtype=float)
            self.reward_settings = reward_settings

    def wake(self) -> None:
        """Wake every wait now (after `cancel` was set)."""
        with self.lock:
            self.lock.notify_all()

    # --- the protocol (the plan thread) -------------------------------------------------------------
    def cursor(self) -> int:
        """The number of the latest event: the waits look at the events after it."""
        with self.lock:
            return self.event_count

    def wait_event(self, action_id: int, kind: str, since: int, deadline: float) -> tuple[int, dict[str, Any]]:
        """The first `kind` event of `action_id` after event number `since`, with its number (a rejection,
        drop, halt or loss fails; `deadline` is a time.monotonic() value)."""
        with self.lock:
            while True:
                for n, event in self.events:
                    if n <= since:
                        continue
                    if event["event"] == "lost":   # (counted only while this planner is the one publisher of ids)
                        raise PlanFailed(f"the executor lost ids before it took them: {event['reason']}")
                    if event["id"] != action_id and event["event"] != "halted":
                        continue
                    if event["event"] == kind:
                        return n, event
                    if event["event"] in ("rejected", "dropped", "halted"):
                        raise PlanFailed(f"action {action_id} {event['event']} by the executor: {event['reason']}")
                if self.cancel.is_set():
                    raise PlanCancelled()
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise PlanFailed(f"action {action_id} not {kind} after the action timeout (is executor_node running?)")
                self.lock.wait(timeout=min(remaining, 0.1))

    def measured_at(self, stamp: float, deadline: float) -> Metrics:
        """The metrics of the joint angles and body positions stamped `stamp` (waits for both)."""
        with self.lock:
            while True:
                q = next((v for t, v in reversed(self.joint_states) if abs(t - stamp) < STAMP_EPS), None)
                x = next((v for t, v in reversed(self.poses) if abs(t - stamp) < STAMP_EPS), None)
                if q is not None and x is not None and self.reward_settings is not None:
                    return measure(x, self.start_positions, q, self.reward_settings)
                if time.monotonic() > deadline:
                    raise PlanFailed(f"no joint_states / body_poses stamped {stamp:.3f} s to measure the executed result")
                self.lock.wait(timeout=0.05)

    def execute(self, actions: Sequence[int], send: Callable[[int], None], timeout: float, lookahead: bool,
                on_done: Callable[[Metrics], None], on_started: Callable[[], None] | None = None) -> None:
        """Send the ids one at a time (`send`), each action given `timeout` s to start and end. With lookahead
        the next id is sent as soon as the previous one has started, so that it waits in the executor's
        queue and starts on the very tick the previous one ends, as the search simulated it (without it,
        each id is sent after the previous `done`). `on_started` after the first action started, `on_done`
        with each action's measured metrics."""
        cursor = self.cursor()
        sent = 0
        for k, action_id in enumerate(actions):
            if sent == k:
                send(int(action_id))
                sent += 1
            deadline = time.monotonic() + timeout
            started, _ = self.wait_event(action_id, "started", cursor, deadline)
            if k == 0 and on_started is not None:
                on_started()
            if lookahead and sent < len(actions):
                send(int(actions[sent]))
                sent += 1
            cursor, done = self.wait_event(action_id, "done", started, deadline)
            on_done(self.measured_at(done["stamp"], deadline))
