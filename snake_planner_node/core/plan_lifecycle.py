"""The plan lifecycle of planner_node, without ROS: which plan is current, whether a plan request is
accepted or refused (and with which message), what a cancel answers, when a plan counts as ended.

Plans are numbered 1, 2, ... in the order they are accepted; each runs in a thread of its own. Three
marks, each "every plan up to this id", say where they are: cancelled (planner/cancel, or a wind-down),
ended (the plan has published its end: done, failed or cancelled) and finished (its thread has returned:
after its end it may still be resuming the simulator). A plan accepted while the previous plan's thread
still runs (that plan cancelled or ended) waits for that thread before it starts.

The one `cancel` event is the running plan's: the search, the driver and the execution waits watch it. It
is set by a cancel or a wind-down and cleared only when a plan starts with no plan thread before it.
Thread-safe: the service callbacks, the plan threads and the wind-down call it concurrently."""
from __future__ import annotations

import threading
from dataclasses import dataclass

# the states of `PlanLifecycle.state()`
IDLE = "idle"           # no plan thread runs (none yet, or the last one has returned)
RUNNING = "running"     # the current plan runs (searching, executing)
CANCELLING = "cancelling"   # the current plan was cancelled and has not said how it ended yet
ENDING = "ending"       # the current plan has said how it ended; its thread is still winding down
WAITING = "waiting"     # the current plan was accepted and waits for the previous plan's thread


@dataclass(frozen=True)
class Answer:
    """The answer to a plan request (`ok`: accepted) or a cancel (`ok`: a plan was running or waiting, the
    executor is to be stopped), the message for the service's response, and the plan it is about."""

    ok: bool
    message: str
    plan_id: int
    after: int | None = None   # an accepted plan waits for this plan's thread before it starts


class PlanLifecycle:
    """The plan requests, cancels and ends of a planner as a state machine (see the module docstring)."""

    def __init__(self, cancel: threading.Event | None = None) -> None:
        self.cancel = cancel if cancel is not None else threading.Event()
        self._lock = threading.Lock()
        self._plan_id = 0          # the current plan (the last one accepted)
        self._cancelled_upto = 0   # plans up to this id were cancelled (a waiting plan checks it before it starts)
        self._ended_upto = 0       # plans up to this id have published their end
        self._finished_upto = 0    # plans up to this id have returned from their thread
        self._waiting: int | None = None   # the plan that waits for the previous plan's thread

    @property
    def plan_id(self) -> int:
        """The current plan's id (0 before the first request is accepted)."""
        return self._plan_id

    def state(self) -> str:
        """One of IDLE, RUNNING, CANCELLING, ENDING, WAITING (the current plan's)."""
        with self._lock:
            return self._state()

    def _state(self) -> str:
        if self._finished_upto >= self._plan_id:
            return IDLE
        if self._waiting is not None:
            return WAITING
        if self._ended_upto >= self._plan_id:
            return ENDING
        return CANCELLING if self.cancel.is_set() else RUNNING

    def request(self, describe: str, refusal: str | None = None) -> Answer:
        """A plan request: refused while a plan runs (not cancelled, not ended) or waits; else refused with
        `refusal` when there is one (bad settings); else accepted as the next plan, `describe` (its
        settings) in the message. A plan thread that has said how its plan ended (or was cancelled) may
        still be resuming the simulator: the new plan waits for it (`after`)."""
        with self._lock:
            busy = self._finished_upto < self._plan_id
            if busy and self._state() in (RUNNING, WAITING):
                return Answer(False, f"already planning (plan {self._plan_id}); call planner/cancel first", self._plan_id)
            if refusal is not None:
                return Answer(False, refusal, self._plan_id)
            self._plan_id += 1
            after = self._plan_id - 1 if busy else None
            if after is None:
                self.cancel.clear()
            else:
                self._waiting = self._plan_id
            wound = f", after plan {after} has wound down" if after is not None else ""
            return Answer(True, f"plan {self._plan_id} started ({describe}{wound})", self._plan_id, after)

    def begin(self, plan_id: int) -> bool:
        """Plan `plan_id`, which waited for the previous plan's thread, starts now: whether it runs (False:
        it was cancelled while it waited; it is to say so, an end)."""
        with self._lock:
            if self._waiting == plan_id:
                self._waiting = None
            if self._cancelled_upto >= plan_id:
                return False
            self.cancel.clear()
            return True

    def cancel_plan(self) -> Answer:
        """A cancel: the current plan (and any plan before it) is cancelled and the event set; `ok` when a
        plan was running or waiting (the executor is then to be stopped). A plan that has published its
        end is not cancelled again: "nothing to cancel (plan N has ended)"."""
        with self._lock:
            running = self._finished_upto < self._plan_id and self._ended_upto < self._plan_id
            self.cancel.set()
            self._cancelled_upto = self._plan_id
            n = self._plan_id
        message = (f"plan {n} cancelled" if running else
                   f"nothing to cancel (plan {n} has ended)" if n else "nothing to cancel")
        return Answer(running, message, n)

    def ended(self, plan_id: int) -> None:
        """Plan `plan_id` is about to publish its end (done, failed, cancelled): before it is sent, since a
        client that sees the end may plan again at once."""
        with self._lock:
            self._ended_upto = max(self._ended_upto, plan_id)

    def finished(self, plan_id: int) -> None:
        """Plan `plan_id`'s thread returns (the last thing it does)."""
        with self._lock:
            self._finished_upto = max(self._finished_upto, plan_id)
            self._ended_upto = max(self._ended_upto, plan_id)

    def close(self) -> None:
        """The node winds down: the running plan is stopped (its cancel event set)."""
        self.cancel.set()
