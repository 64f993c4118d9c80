"""The execution protocol of a plan's actions, without ROS: send the ids one at a time, follow the
executor's action_status events (started, done; a rejection, drop, halt or loss fails the plan), and
measure each action's result from the joint state and body poses the simulator stamped at its `done`.

planner_node feeds an `ExecutionMonitor` from its subscriptions and gives it the publisher of
atomic_action; the tests feed it by hand."""
from __future__ import annotations

import threading
import time
from collections import Counter, deque
from typing import Any, Callable, Sequence

import numpy as np

from snake_sim_node.core.reward import Metrics, RewardSettings, measure

from snake_planner_node.core.receding import PlanCancelled, PlanFailed

STAMP_EPS = 1e-6   # s: a joint state and a pose "at" an event's stamp
SETTLE_S = 2.0     # s: how long an execution that ended early waits for the executor to take the ids it sent
QUIET_S = 5.0      # s: an executor silent this long says nothing of its queue (killed and restarted, say)


def _queue_of(event: dict[str, Any]) -> str:
    """The executor's queue as an action_status event reports it, for a reason."""
    return f"action {event.get('active')} running, {event.get('queue_length')} queued"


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
        self.last_event_at = 0.0   # time.monotonic() of the latest event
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
            self.last_event_at = time.monotonic()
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

    def wait_event(self, action_id: int, kind: str, since: int, deadline: float,
                   first: bool = False) -> tuple[int, dict[str, Any]]:
        """The first `kind` event of `action_id` after event number `since`, with its number (a rejection,
        drop, halt or loss fails; `deadline` is a time.monotonic() value). `first`: the id is a round's first,
        sent to an idle executor, so queued behind a running action it fails at once (another client's action
        started after the round's snapshot: the snapshot is stale, and a paused simulator would freeze it)."""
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
                    if first and event["event"] == "queued" and event.get("active") is not None:
                        raise PlanFailed(f"action {action_id} was queued behind action {event['active']}, which another "
                                         "client's id started after the round's snapshot (the snapshot is stale)")
                    if event["event"] in ("rejected", "dropped", "halted"):
                        raise PlanFailed(f"action {action_id} {event['event']} by the executor: {event['reason']}")
                if self.cancel.is_set():
                    raise PlanCancelled()
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise PlanFailed(f"action {action_id} not {kind} after the action timeout {self._last_heard(since)}")
                self.lock.wait(timeout=min(remaining, 0.1))

    def _last_heard(self, since: int) -> str:
        """What the executor said last after event `since`, for a timeout's reason (the lock held)."""
        later = [event for n, event in self.events if n > since]
        if not later:
            return "(no action_status event since: is executor_node running?)"
        last = later[-1]
        return f"(the executor's last event, {last['event']} of {last['id']}, had {_queue_of(last)}: is executor_node running?)"

    def wait_idle(self, timeout: float) -> None:
        """Until the executor's latest event says no action runs or waits (none heard yet, or none for QUIET_S:
        nothing to go by), `timeout` s at most (at least QUIET_S; PlanFailed). A round's snapshot is of a robot
        at rest: taken while another client's action runs, it is stale, and the simulator paused for the
        search would freeze that action until the plan's action timeout."""
        timeout = max(timeout, QUIET_S + 0.5)
        deadline = time.monotonic() + timeout
        with self.lock:
            while True:
                last = self.events[-1][1] if self.events else None
                # (a busy executor says something every action, 0.5 s; silence is a killed one, or a frozen clock)
                if (last is None or (last.get("active") is None and not last.get("queue_length"))
                        or time.monotonic() - self.last_event_at > QUIET_S):
                    return
                if self.cancel.is_set():
                    raise PlanCancelled()
                if time.monotonic() > deadline:
                    raise PlanFailed(f"the executor is still busy after {timeout:g} s ({_queue_of(last)}: another "
                                     "client's ids?); a round starts on a robot at rest")
                self.lock.wait(timeout=0.1)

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
                on_done: Callable[[Metrics], None], on_started: Callable[[], None] | None = None,
                stop: Callable[[], None] | None = None) -> None:
        """Send the ids one at a time (`send`), each action given `timeout` s to start and end. With lookahead
        the next id is sent as soon as the previous one has started, so that it waits in the executor's
        queue and starts on the very tick the previous one ends, as the search simulated it (without it,
        each id is sent after the previous `done`). `on_started` after the first action started, `on_done`
        with each action's measured metrics. Ended early (a failure, a cancel), the ids sent and not ended
        are stopped (`stop`: executor/stop) once the executor has taken them (stop_unfinished)."""
        first = cursor = self.cursor()
        sent = 0
        try:
            for k, action_id in enumerate(actions):
                if sent == k:
                    send(int(action_id))
                    sent += 1
                deadline = time.monotonic() + timeout
                started, _ = self.wait_event(action_id, "started", cursor, deadline, first=k == 0)
                if k == 0 and on_started is not None:
                    on_started()
                if lookahead and sent < len(actions):
                    send(int(actions[sent]))
                    sent += 1
                cursor, done = self.wait_event(action_id, "done", started, deadline)
                on_done(self.measured_at(done["stamp"], deadline))
        except PlanFailed:   # (PlanCancelled too)
            if stop is not None and sent:
                self.stop_unfinished(first, sent, stop)
            raise

    def stop_unfinished(self, since: int, sent: int, stop: Callable[[], None]) -> None:
        """After an execution that ended early: wait (SETTLE_S at most, whatever the cancel) until the executor
        has taken the `sent` ids sent after event `since` (queued or rejected), then call `stop` if any of them
        has not ended. Why: an id still in transit when a cancel's executor/stop arrived
        is queued after it and runs after the plan, and the next plan's first id waits behind it (for ever
        when that plan has paused the simulator for its search)."""
        deadline = time.monotonic() + SETTLE_S
        with self.lock:
            while True:
                kinds = Counter(event["event"] for n, event in self.events if n > since)
                if kinds["queued"] + kinds["rejected"] >= sent or time.monotonic() > deadline:
                    break
                self.lock.wait(timeout=0.05)
        if sent > kinds["done"] + kinds["dropped"] + kinds["rejected"]:
            stop()
