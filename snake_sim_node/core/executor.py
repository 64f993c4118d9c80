"""The action executor's core, without ROS: a bounded queue of atomic-action ids, their expansion from the
latest measured joint angles, the command to send at each observed state, and the status events.

Time is the clock of the joint states (the simulator's, or a robot's): an action expanded from the state
stamped T has row k as the target for T + (k + 1) / control_rate and is done once a state stamped
T + ticks / control_rate is seen. Everything it commands passes limits.make_feasible."""
from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from snake_sim_node.core.actions import ActionSet
from snake_sim_node.core.expansion import expand
from snake_sim_node.core.limits import make_feasible
from snake_sim_node.core.robot import RobotModel

STATUS_SCHEMA = "snake_atomic/action_status@1"
MODES = ("stream", "trajectory")
EPS = 1e-6


@dataclass
class Command:
    """What to send: `positions` (P, 18) at `times` s after `start` (clock time of the state expanded from)."""

    positions: np.ndarray
    times: np.ndarray
    start: float | None      # None: a set-point now


@dataclass
class _Active:
    id: int
    name: str
    start: float
    rows: np.ndarray
    sent: int = -1           # last streamed row


@dataclass
class ActionExecutor:
    """Queue, expand and stream atomic actions; every method returns the status events it caused."""

    robot: RobotModel
    actions: ActionSet
    control_rate: float
    queue_size: int = 32
    mode: str = "stream"
    queue: deque = field(default_factory=deque)
    active: _Active | None = None
    last_target: np.ndarray | None = None
    halted: bool = False
    totals: Counter = field(default_factory=Counter)   # events by kind since the start (lost: ids, by count)
    _seq: int = 0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {self.queue_size}")

    # --- events ---------------------------------------------------------------------------------------
    def event(self, kind: str, action_id: int | None, now: float, reason: str = "", name: str | None = None,
              **extra: Any) -> dict[str, Any]:
        """One action_status payload (schema snake_atomic/action_status@1)."""
        if name is None and action_id is not None and 0 <= action_id < len(self.actions):
            name = self.actions[action_id].name
        self._seq += 1
        self.totals[kind] += int(extra.get("count", 1))
        return {"schema": STATUS_SCHEMA, "event": kind, "id": action_id, "name": name or "", "reason": reason,
                "queue_length": len(self.queue), "active": self.active.id if self.active else None,
                "stamp": float(now), "seq": self._seq, **extra}

    # --- inputs ---------------------------------------------------------------------------------------
    def submit(self, action_id: int, now: float) -> list[dict[str, Any]]:
        """An id arrived: queued, rejected (unknown id) or dropped (queue full)."""
        n = len(self.actions)
        if isinstance(action_id, bool) or not isinstance(action_id, (int, np.integer)) or not 0 <= action_id < n:
            return [self.event("rejected", int(action_id) if isinstance(action_id, (int, np.integer)) else None, now,
                               f"unknown atomic action id {action_id!r}: ids are 0..{n - 1}")]
        action_id = int(action_id)
        if len(self.queue) >= self.queue_size:
            return [self.event("dropped", action_id, now, f"queue full ({self.queue_size} waiting)")]
        self.queue.append(action_id)
        return [self.event("queued", action_id, now)]

    def lost(self, count: int, now: float, reason: str) -> list[dict[str, Any]]:
        """`count` ids that never reached the executor (overwritten in transport before they were taken): one
        `lost` event with the count, so that sent = done + dropped + rejected + lost holds."""
        return [self.event("lost", None, now, reason, count=int(count))] if count > 0 else []

    def stop(self, now: float, reason: str = "stopped") -> list[dict[str, Any]]:
        """Empty the queue and abort the running action; the caller sends hold()."""
        events = []
        if self.active is not None:
            aborted, self.active = self.active, None
            events.append(self.event("dropped", aborted.id, now, f"{reason} while running"))
        while self.queue:
            action_id = self.queue.popleft()
            events.append(self.event("dropped", action_id, now, reason))
        return events

    def hold(self, measured: np.ndarray | None) -> Command:
        """A set-point that keeps the robot where it is (the last target sent, else the measured angles)."""
        base = self.last_target if self.last_target is not None else measured
        if base is None:
            base = np.zeros(self.robot.joint_count)
        target = make_feasible(base, self.robot)
        self.last_target = target
        return Command(target[None, :], np.zeros(1), None)

    def on_state(self, angles: np.ndarray, stamp: float) -> tuple[Command | None, list[dict[str, Any]]]:
        """A joint state stamped `stamp` (clock time) arrived: what to send now, and the events."""
        events: list[dict[str, Any]] = []
        if self.halted:
            self.halted = False
            events.append(self.event("resumed", None, stamp, "joint_states arrive again"))
        dt = 1.0 / self.control_rate
        if self.active is not None:
            ticks = len(self.active.rows)
            if stamp >= self.active.start + ticks * dt - EPS:
                done, self.active = self.active, None
                events.append(self.event("done", done.id, stamp))
        if self.active is None and self.queue:
            action_id = self.queue.popleft()
            action = self.actions[action_id]
            rows = expand(np.asarray(angles, dtype=float), action, self.robot, self.actions, self.control_rate)
            rows = np.stack([make_feasible(r, self.robot) for r in rows])   # the final guard, whatever expand did
            self.active = _Active(action_id, action.name, float(stamp), rows)
            events.append(self.event("started", action_id, stamp))
            if self.mode == "trajectory":
                self.active.sent = len(rows) - 1
                self.last_target = rows[-1]
                times = np.arange(1, len(rows) + 1) * dt
                return Command(rows, times, float(stamp)), events
        if self.active is not None and self.mode == "stream":
            # Row k is the target of the tick ending at start + (k + 1) dt: follow the clock, skip if late.
            k = int(round((stamp - self.active.start) * self.control_rate))
            k = min(max(k, 0), len(self.active.rows) - 1)
            if k > self.active.sent:
                self.active.sent = k
                self.last_target = self.active.rows[k]
                return Command(self.active.rows[k][None, :], np.zeros(1), None), events
        return None, events

    def fates(self) -> str:
        """Every id's fate since the start, one line: sent = done + dropped + rejected + lost (+ waiting)."""
        t = self.totals
        waiting = len(self.queue) + (self.active is not None)
        return (f"ids: {t['done']} done, {t['dropped']} dropped, {t['rejected']} rejected, {t['lost']} lost before "
                f"they were taken, {waiting} waiting or running ({t['queued']} were queued)")

    def lost_states(self, now: float, silence: float) -> list[dict[str, Any]]:
        """Joint states stopped arriving: abort everything, hold, say so (once)."""
        if self.halted:
            return []
        self.halted = True
        events = self.stop(now, f"joint_states lost ({silence:.1f} s without one)")
        events.append(self.event("halted", None, now, f"no joint_states for {silence:.1f} s: holding position"))
        return events


@dataclass
class SequenceGaps:
    """Ids lost before the executor took them, from the publisher's sequence numbers (DDS numbers each
    writer's samples 1, 2, 3, ...; a keep-last subscription that overflows skips some).

    Counted while the topic has at most one publisher (none: the last one left, its ids still waiting):
    several writers' numbers interleave and the message does not say which writer sent it. The first id of
    a new publisher (its number not above the last one seen) starts the count again. What cannot be counted
    as lost is counted apart and said (`note`, for the status event of the id that shows it; `summary()`, in
    the executor's exit line), so that sent = done + dropped + rejected + lost + before_first holds for one
    publisher, exactly:
    - `before_first`: the numbers below the first one taken from a publisher (1 .. n-1): sent before this
      subscription matched it (to an executor that ran before this one, say), or overwritten before the first
      take; which, the numbers do not tell, so they are not `lost` events (a planner fails its plan on one);
    - `unattributed`: ids taken while several publishers were matched (their losses in the queue unknown)."""

    last: int | None = None
    total: int = 0
    before_first: int = 0
    unattributed: int = 0
    mixed: bool = False   # the last id came while several publishers were matched
    note: str = ""        # what the last gap() could not count, for that id's status event ("" when nothing)

    @property
    def uncounted(self) -> bool:
        """Whether some ids' fates could not be counted (several publishers at once)."""
        return self.unattributed > 0

    def gap(self, sequence: int | None, publishers: int) -> int:
        """The number of ids missing just before the one numbered `sequence` (0 when none or not known)."""
        self.note = ""
        if sequence is None or sequence <= 0:
            self.last = None
            return 0
        if publishers > 1:
            if not self.mixed:
                self.note = (f"taken while {publishers} publishers were matched: ids overwritten before they were "
                             "taken are not counted from here on (their sequence numbers interleave)")
            self.mixed, self.last = True, None
            self.unattributed += 1
            return 0
        if self.last is not None and sequence > self.last:
            missing = sequence - self.last - 1
        else:
            missing = 0
            if not self.mixed and sequence > 1:   # a new publisher whose first numbers were not taken here
                self.before_first += sequence - 1
                self.note = (f"the first id taken from this publisher is its number {sequence}: its {sequence - 1} "
                             "earlier id(s) were not taken here (sent before this subscription matched it, or "
                             "overwritten before the first take); not counted as lost")
        self.mixed = False
        self.last = sequence
        self.total += missing
        return missing

    def summary(self) -> str:
        """The exit line's part for what was not counted as lost."""
        return (f"not counted: {self.before_first} numbered before the first id taken from a publisher, "
                f"{self.unattributed} taken while several publishers were matched")
