"""The planner's client of the simulator: the round's root from the snapshot service (sim/snapshot, or a
twin's twin/snapshot), the pause lease on sim/pause and its renewal, service calls sent again when they go
unanswered and given up on a cancel, and the closing deadline that bounds them once the node winds down."""
from __future__ import annotations

import threading
import time
from typing import Any, Callable

from rclpy.clock import Clock, ClockType
from rclpy.exceptions import NameValidationException
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

import snake_msgs_json

from snake_planner_node.core.receding import PlanCancelled, PlanFailed


def answered(client: Any, future: Any, deadline: Callable[[], float], stop: Callable[[], bool] = lambda: False) -> bool:
    """Whether `client`'s call `future` (of call_async) is answered before time.monotonic() passes `deadline()`
    and `stop()` turns true (both asked again every 5 ms); when it is not, its pending request is removed (an
    answer that comes later is dropped)."""
    while not future.done():
        if stop() or time.monotonic() > deadline():
            client.remove_pending_request(future)
            return False
        time.sleep(0.005)
    return True


class SimClient:
    """The simulator's services as the plan thread calls them (PlanFailed with the reason when they fail,
    PlanCancelled when `cancel` is set during a cancellable wait)."""

    CALL_ATTEMPTS = 3
    CLOSING_CALL_S = 1.0   # s: what a service wait or call still gets once the node winds down
    LEASE_RENEWAL_S = 1.0  # s: sim/pause is a lease (sim_node's pause_lease, 5 s), renewed this often

    def __init__(self, node: Node, snapshot_service: str, cancel: threading.Event) -> None:
        self.node, self.cancel = node, cancel
        self.snapshot_service = snapshot_service
        try:
            self.snapshot_client = node.create_client(Trigger, snapshot_service)
        except NameValidationException as exc:
            raise ValueError(f"parameter snapshot_service: {snapshot_service!r} is not a service name "
                             f"({str(exc).splitlines()[0]})") from None
        self.pause_client = node.create_client(SetBool, "sim/pause")
        self.paused = False
        self.pause_lock = threading.Lock()
        self.closing_at: float | None = None   # time.monotonic() when the node began to wind down (a signal)
        node.create_timer(self.LEASE_RENEWAL_S, self.renew_pause, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def snapshot(self, timeout: float) -> dict[str, Any]:
        """The round's root from the snapshot service (parameter snapshot_service: sim/snapshot, the simulator
        clone, or a twin's); PlanFailed with the reason when there is none (a twin's refusal says why: stale,
        NaN, inconsistent measurement...)."""
        name = self.snapshot_service
        if not self._wait_for_service(self.snapshot_client, min(timeout, 5.0), cancellable=True):
            server = "twin_node" if "twin" in name else "sim_node"
            raise PlanFailed(f"the snapshot service {name} is not available (is {server} running?)")
        answer = self.call(self.snapshot_client, Trigger.Request(), timeout, name, cancellable=True)
        if not answer.success:
            raise PlanFailed(f"{name} refused: {answer.message}")
        try:
            return snake_msgs_json.decode(answer.message, "snapshot")
        except snake_msgs_json.PayloadError as exc:
            raise PlanFailed(f"bad snapshot: {exc}") from None

    def pause(self, paused: bool, timeout: float) -> None:
        """Pause / resume the simulator on sim/pause, waiting up to `timeout` s for the service to be
        discovered (a restarted sim takes seconds); PlanFailed when it does not appear: a plan never searches
        against a sim that moves on. A robot without sim/pause (a physical one) runs with pause_sim false."""
        if paused == self.paused:
            return
        if not self._wait_for_service(self.pause_client, timeout, cancellable=paused):
            raise PlanFailed(f"sim/pause is not available after {timeout:g} s (is sim_node running?); for a robot "
                             "without sim/pause set the parameter pause_sim to false")
        with self.pause_lock:   # a renewal is never sent after the resume
            if not paused:
                self.paused = False
        self.call(self.pause_client, SetBool.Request(data=paused), timeout, "sim/pause")
        self.paused = paused

    def renew_pause(self) -> None:
        """Keep the simulator's pause lease while paused (a dead planner's pause expires by itself)."""
        with self.pause_lock:
            if self.paused and self.pause_client.service_is_ready():
                self.pause_client.call_async(SetBool.Request(data=True))

    def _wait_for_service(self, client: Any, timeout: float, cancellable: bool = False) -> bool:
        """Whether `client`'s service is discovered within `timeout` s (PlanCancelled on planner/cancel when
        `cancellable`: a resume after a cancel still waits)."""
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            if cancellable and self.cancel.is_set():
                raise PlanCancelled()
            if time.monotonic() >= self._closing_deadline(deadline) or not self.node.context.ok():
                return False
            time.sleep(0.05)
        return True

    def call(self, client: Any, request: Any, timeout: float, name: str, cancellable: bool = False) -> Any:
        """A service call answered within `timeout`, sent again (up to CALL_ATTEMPTS times) when it is not: a
        restarted sim_node's service is discovered beside its killed predecessor's until that one's DDS lease
        ends, and a request that went to the dead server is never answered."""
        for attempt in range(self.CALL_ATTEMPTS):
            if attempt and self.closing:
                break
            future = client.call_async(request)
            deadline = time.monotonic() + timeout
            if answered(client, future, lambda: self._closing_deadline(deadline),
                        lambda: cancellable and self.cancel.is_set()):
                return future.result()
            if cancellable and self.cancel.is_set():
                raise PlanCancelled()
        waited = "before the node wound down" if self.closing else f"in {self.CALL_ATTEMPTS} x {timeout:g} s"
        raise PlanFailed(f"{name} did not answer {waited} (is sim_node running?)")

    @property
    def closing(self) -> bool:
        """The node winds down (a signal): a resume of the simulator is tried briefly."""
        return self.closing_at is not None

    def _closing_deadline(self, deadline: float) -> float:
        """`deadline`, cut to CLOSING_CALL_S after the wind-down began: a call that was waiting for a dead
        simulator when the signal came must not outlive the wind-down (the node is destroyed after it)."""
        return deadline if self.closing_at is None else min(deadline, self.closing_at + self.CLOSING_CALL_S)

    def begin_closing(self) -> None:
        """The node winds down: service calls in flight get CLOSING_CALL_S more."""
        if self.closing_at is None:
            self.closing_at = time.monotonic()

    def resume(self, timeout: float, log: Any) -> None:
        """At a plan's end: never leave the simulator frozen (winding down after a signal: briefly, since a sim
        stopped with us is gone and its lease ends anyway); a failure is logged, not raised."""
        if not self.paused:
            return
        try:
            self.pause(False, min(timeout, 1.0) if self.closing else timeout)
        except PlanFailed as exc:
            if self.closing:   # one call site per severity (rclpy refuses a changing one)
                log.info(f"could not resume the simulator: {exc}")
            else:
                log.error(f"could not resume the simulator: {exc}")
