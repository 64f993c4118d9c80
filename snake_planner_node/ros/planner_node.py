"""planner_node: on `planner/plan`, fetch the simulator clone (`sim/snapshot`), search from it in a
background thread (snake_planner_node.core.search.Planner), publish the plan (`plan`, transient local), then
execute it through the executor one id at a time, each after the previous one is `done`. The executed
metrics are computed with the core's reward functions from the joint state and body poses the simulator
published at the very stamp of each `done`; the plan carries predicted vs executed reward.

Receding-horizon mode: search one tier, execute it, take a fresh snapshot, search again, so the robot's
real outcome, not the clone's prediction, seeds every tier. `planner/cancel` stops searching and sending
within a second (and stops the executor)."""
from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Int32, String
from std_srvs.srv import SetBool, Trigger

import snake_msgs_json
from snake_sim_node.ros import ros_interface as ri
from snake_sim_node.ros import shutdown
from snake_sim_node.core.actions import ActionSet
from snake_sim_node.core.clone import SnapshotError, spec_from_dict
from snake_sim_node.core.config import ConfigError, data_path
from snake_sim_node.core.reward import Metrics

from snake_planner_node.core.execution import ExecutionMonitor
from snake_planner_node.core.plan_record import ENDED_STATES, Plan
from snake_planner_node.core.receding import EXECUTED, EXECUTING, ROUND, PlanCancelled, PlanFailed, drive
from snake_planner_node.core.search import Planner, SearchError, SearchResult, SearchSettings

STATUS_SCHEMA = "snake_atomic/planner_status@1"


class PlannerNode(Node):
    """The planner as a ROS 2 node (searches and executes in a background thread)."""

    def __init__(self, **kwargs) -> None:
        super().__init__("planner_node", namespace=ri.NAMESPACE, **kwargs)

        # Defaults, ranges, read-only flags: config/snake_params.yaml and its schema (the one source).
        ri.declare_parameters(self, "planner_node")

        # `ros2 param set` of a bad search setting is refused at once, with the reason a plan request would give.
        self.add_on_set_parameters_callback(self.on_set_parameters)

        self.plan_pub = self.create_publisher(String, "plan", ri.QOS["plan"])
        self.status_pub = self.create_publisher(String, "planner_status", ri.QOS["planner_status"])
        self.action_pub = self.create_publisher(Int32, "atomic_action", ri.QOS["atomic_action"])
        self.create_subscription(String, "action_status", self.on_status, ri.QOS["action_status"])
        self.create_subscription(ri.JointState, "joint_states", self.on_joint_state, ri.QOS["joint_states"])
        self.create_subscription(ri.PoseArray, "body_poses", self.on_poses, ri.QOS["body_poses"])
        self.snapshot_client = self.create_client(Trigger, "sim/snapshot")
        self.stop_client = self.create_client(Trigger, "executor/stop")
        self.pause_client = self.create_client(SetBool, "sim/pause")
        self.sim_paused = False
        self.pause_lock = threading.Lock()
        # sim/pause is a lease (sim_node's pause_lease, 5 s): renew it every second while we hold it.
        self.create_timer(1.0, self.renew_pause, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_service(Trigger, "planner/plan", self.on_plan)
        self.create_service(Trigger, "planner/cancel", self.on_cancel)

        self.cancel = threading.Event()
        self.closing_at: float | None = None   # time.monotonic() when the node began to wind down (a signal)
        # action_status events, joint states and poses, and the execution protocol's waits on them
        self.monitor = ExecutionMonitor(self.cancel)
        self.lock = self.monitor.lock
        self.n_actions = len(ActionSet.load())
        self.waiting_plan: int | None = None   # a plan that waits for the cancelled one before it to end
        self.local = threading.local()          # plan_id of the plan a thread runs (its status messages carry it)
        self.cancelled_upto = 0   # plans up to this id were cancelled (a queued plan checks it before it starts)
        self.ended_upto = 0       # plans up to this id have published their end (done / failed / cancelled)
        self.worker: threading.Thread | None = None
        self.planner: Planner | None = None
        self.plan_id = 0
        self.joint_names: list[str] | None = None
        self._last_progress = 0.0
        # Start the search pool now (worker processes take seconds to import the simulator), not on the first plan.
        self._pool_ready = threading.Thread(target=self._start_pool, daemon=True)
        self._pool_ready.start()
        self.publish_status("idle")

    def _start_pool(self) -> None:
        try:
            self.planner = Planner.for_settings(self.settings()[0])
        except Exception as exc:   # reported again, with the reason, by the first plan request
            self.get_logger().warning(f"search pool not started yet: {exc}")

    # --- inputs -------------------------------------------------------------------------------------
    def on_status(self, msg: String) -> None:
        """An action_status event of the executor (a foreign payload is logged and ignored)."""
        try:
            event = snake_msgs_json.decode(msg.data, "action_status")
        except snake_msgs_json.PayloadError as exc:
            self.get_logger().warning(f"action_status ignored: {exc}", throttle_duration_sec=5.0)
            return
        self.monitor.add_event(event)

    def on_joint_state(self, msg: ri.JointState) -> None:
        """The simulator's joint angles, kept by stamp to measure executed actions."""
        if self.joint_names is None:
            return
        q = ri.joint_state_positions(msg, self.joint_names)
        if q is not None:
            self.monitor.add_joint_state(ri.from_time(msg.header.stamp), q)

    def on_poses(self, msg: ri.PoseArray) -> None:
        """The simulator's body positions, kept by stamp to measure executed actions."""
        positions = ri.pose_array_positions(msg)
        if len(positions) and np.all(np.isfinite(positions)):
            self.monitor.add_poses(ri.from_time(msg.header.stamp), positions)

    def on_plan(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """planner/plan: start a plan in a background thread (refused while one runs, not cancelled and not
        ended; a plan thread that has said how its plan ended may still be resuming the simulator)."""
        # Never wait here for the plan thread: it needs this executor to finish (its sim/pause call).
        previous = self.worker if self.worker is not None and self.worker.is_alive() else None
        ended = self.cancel.is_set() or self.ended_upto >= self.plan_id
        if previous is not None and (not ended or self.waiting_plan is not None):
            response.success, response.message = False, f"already planning (plan {self.plan_id}); call planner/cancel first"
            return response
        try:
            settings, receding = self.settings()
        except (SearchError, ConfigError, ValueError) as exc:
            response.success, response.message = False, f"bad planner parameters: {exc}"
            return response
        self.plan_id += 1
        if previous is None:
            self.cancel.clear()
        self.worker = threading.Thread(target=self._after, args=(previous, self.plan_id, settings, receding), daemon=True)
        self.worker.start()
        after = f", after plan {self.plan_id - 1} has wound down" if previous is not None else ""
        response.success, response.message = True, f"plan {self.plan_id} started ({settings.search}, depth {settings.depth}{after})"
        return response

    def _after(self, previous: threading.Thread | None, plan_id: int, settings: SearchSettings, receding: bool) -> None:
        """Run plan `plan_id` once the cancelled `previous` plan thread has ended (it resumes the simulator)."""
        self.local.plan_id = plan_id
        if previous is not None:
            self.waiting_plan = plan_id
            previous.join()
            with self.lock:
                self.waiting_plan = None
                cancelled = self.cancelled_upto >= plan_id   # cancelled while it waited
                if not cancelled:
                    self.cancel.clear()
            if cancelled:
                self.publish_status("cancelled", reason="cancelled on planner/cancel before it started")
                self.get_logger().info(f"plan {plan_id} cancelled before it started")
                return
        self.run_plan(plan_id, settings, receding)

    def on_cancel(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """planner/cancel: stop searching and sending, and stop the executor."""
        running = self.worker is not None and self.worker.is_alive()
        with self.lock:
            self.cancel.set()
            self.cancelled_upto = self.plan_id
            self.lock.notify_all()
        if running and self.stop_client.service_is_ready():
            self.stop_client.call_async(Trigger.Request())   # the executor drops what it was given
        response.success = True
        response.message = f"plan {self.plan_id} cancelled" if running else "nothing to cancel"
        return response

    # --- settings -----------------------------------------------------------------------------------
    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse a parameter set that would make bad search settings, with the reason."""
        try:
            self.settings({param.name: param.value for param in params})
        except (SearchError, ConfigError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=f"bad planner parameters: {exc}")
        return SetParametersResult(successful=True)

    def settings(self, changes: dict[str, Any] | None = None) -> tuple[SearchSettings, bool]:
        """The search settings of the current parameters (with `changes` applied: a proposed set), resolved
        once here against the action set; the plan uses them as they are."""
        changes = changes or {}
        p = lambda name: changes[name] if name in changes else self.get_parameter(name).value   # noqa: E731
        model = p("model") or None
        if p("ranker") == "svm" and model is None:
            model = str(data_path("models", "default.npz"))   # ConfigError when not shipped
        if model is not None and not Path(model).is_file():
            raise ConfigError(f"no such model file: {model}")
        candidates = [int(c) for c in p("candidates")]
        # (parameter `algorithm` is the search's name: SearchSettings.search)
        settings = SearchSettings.from_config(
            n_actions=self.n_actions, search=p("algorithm"), depth=int(p("depth")), tier=int(p("tier")),
            beam=int(p("beam")), explore=int(p("explore")), ranker=p("ranker"), model=model,
            workers=int(p("workers")), backend=p("backend"), prune=bool(p("prune")),
            candidates=None if candidates == [-1] else candidates)
        return settings, bool(p("receding_horizon"))

    # --- outputs ------------------------------------------------------------------------------------
    def publish_status(self, state: str, reason: str = "", **extra: Any) -> None:
        """Publish planner_status (the plan id of the calling thread's plan)."""
        plan_id = getattr(self.local, "plan_id", self.plan_id)
        if state in ENDED_STATES:   # before it is sent: a client that sees the end may plan again at once
            with self.lock:
                self.ended_upto = max(self.ended_upto, plan_id)
        payload = {"schema": STATUS_SCHEMA, "state": state, "plan_id": plan_id, "reason": reason,
                   "stamp": self.get_clock().now().nanoseconds * 1e-9, **extra}
        self.status_pub.publish(String(data=snake_msgs_json.encode(payload, "planner_status")))

    def publish_plan(self, plan: Plan) -> None:
        """Publish the plan record on plan (transient local)."""
        self.plan_pub.publish(String(data=snake_msgs_json.encode(plan.to_dict(), "plan")))

    # --- the background job -------------------------------------------------------------------------
    def snapshot(self, timeout: float) -> dict[str, Any]:
        """The simulator clone from sim/snapshot (PlanFailed with the reason when there is none)."""
        if not self._wait_for_service(self.snapshot_client, min(timeout, 5.0), cancellable=True):
            raise PlanFailed("the simulator-clone service sim/snapshot is not available (is sim_node running?)")
        answer = self._call(self.snapshot_client, Trigger.Request(), timeout, "sim/snapshot", cancellable=True)
        if not answer.success:
            raise PlanFailed(f"sim/snapshot refused: {answer.message}")
        try:
            return snake_msgs_json.decode(answer.message, "snapshot")
        except snake_msgs_json.PayloadError as exc:
            raise PlanFailed(f"bad snapshot: {exc}") from None

    def pause_sim(self, paused: bool, timeout: float) -> None:
        """Pause / resume the simulator on sim/pause, waiting up to `timeout` s for the service to be
        discovered (a restarted sim takes seconds); PlanFailed when it does not appear: a plan never searches
        against a sim that moves on. A robot without sim/pause (a physical one) runs with pause_sim false."""
        if paused == self.sim_paused:
            return
        if not self._wait_for_service(self.pause_client, timeout, cancellable=paused):
            raise PlanFailed(f"sim/pause is not available after {timeout:g} s (is sim_node running?); for a robot "
                             "without sim/pause set the parameter pause_sim to false")
        with self.pause_lock:   # a renewal is never sent after the resume
            if not paused:
                self.sim_paused = False
        self._call(self.pause_client, SetBool.Request(data=paused), timeout, "sim/pause")
        self.sim_paused = paused

    def _wait_for_service(self, client: Any, timeout: float, cancellable: bool = False) -> bool:
        """Whether `client`'s service is discovered within `timeout` s (PlanCancelled on planner/cancel when
        `cancellable`: a resume after a cancel still waits)."""
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            if cancellable and self.cancel.is_set():
                raise PlanCancelled()
            if time.monotonic() >= self._closing_deadline(deadline) or not self.context.ok():
                return False
            time.sleep(0.05)
        return True

    CLOSING_CALL_S = 1.0   # s: what a service wait or call still gets once the node winds down

    @property
    def closing(self) -> bool:
        """The node winds down (a signal): a resume of the simulator is tried briefly."""
        return self.closing_at is not None

    def _closing_deadline(self, deadline: float) -> float:
        """`deadline`, cut to CLOSING_CALL_S after the wind-down began: a call that was waiting for a dead
        simulator when the signal came must not outlive the wind-down (the node is destroyed after it)."""
        return deadline if self.closing_at is None else min(deadline, self.closing_at + self.CLOSING_CALL_S)

    def begin_closing(self) -> None:
        """The node winds down: cancel the plan; service calls in flight get CLOSING_CALL_S more."""
        if self.closing_at is None:
            self.closing_at = time.monotonic()
        self.cancel.set()

    CALL_ATTEMPTS = 3

    def _call(self, client: Any, request: Any, timeout: float, name: str, cancellable: bool = False) -> Any:
        """A service call answered within `timeout`, sent again (up to CALL_ATTEMPTS times) when it is not: a
        restarted sim_node's service is discovered beside its killed predecessor's until that one's DDS lease
        ends, and a request that went to the dead server is never answered."""
        for attempt in range(self.CALL_ATTEMPTS):
            if attempt and self.closing:
                break
            future = client.call_async(request)
            deadline = time.monotonic() + timeout
            while not future.done():
                if cancellable and self.cancel.is_set():
                    client.remove_pending_request(future)
                    raise PlanCancelled()
                if time.monotonic() > self._closing_deadline(deadline):
                    break
                time.sleep(0.005)
            if future.done():
                return future.result()
            client.remove_pending_request(future)
        waited = "before the node wound down" if self.closing else f"in {self.CALL_ATTEMPTS} x {timeout:g} s"
        raise PlanFailed(f"{name} did not answer {waited} (is sim_node running?)")

    def renew_pause(self) -> None:
        """Keep the simulator's pause lease while paused (a dead planner's pause expires by itself)."""
        with self.pause_lock:
            if self.sim_paused and self.pause_client.service_is_ready():
                self.pause_client.call_async(SetBool.Request(data=True))

    def search(self, root: dict[str, Any], settings: SearchSettings, tier_offset: int) -> SearchResult:
        """One search from `root` with this node's planner, its progress on planner_status."""
        self._pool_ready.join()
        if self.planner is None:
            self.planner = Planner.for_settings(settings)

        def progress(fraction: float, tier: int, evaluations: int) -> None:
            now = time.monotonic()
            if now - self._last_progress > 0.1:
                self._last_progress = now
                self.publish_status("searching", progress={"fraction": fraction, "tier": tier + tier_offset,
                                                           "evaluations": evaluations})
        self.publish_status("searching", progress={"fraction": 0.0, "tier": tier_offset, "evaluations": 0})
        try:
            result = self.planner.plan(root, settings, progress=progress, cancel=self.cancel)
        except (SearchError, SnapshotError, ValueError) as exc:
            raise PlanFailed(f"search failed: {exc}") from None
        return result   # (a cancelled search ends the plan in the driver)

    def wait_for_node(self, node: str, timeout: float) -> None:
        """Until `node` subscribes to every topic this planner publishes or takes that has a publisher (the
        recorder discovers topics every half second; under load a plan started at once had its first ids
        missing from the bag), and this planner's publishers are matched with every subscription the graph
        shows (the DDS matching completes after the graph shows it). PlanFailed after `timeout` s."""
        if not node:
            return
        own = {pub.topic_name: pub for pub in (self.plan_pub, self.status_pub, self.action_pub)}
        topics = list(own) + [self.resolve_topic_name(t) for t in ("action_status", "joint_states", "body_poses")]
        deadline, seen = time.monotonic() + timeout, None
        while True:
            missing = [t for t in topics if (t in own or self.get_publishers_info_by_topic(t)) and not any(
                i.node_name == node for i in self.get_subscriptions_info_by_topic(t))]
            unmatched = [t for t, pub in own.items() if pub.get_subscription_count() < self.count_subscribers(t)]
            seen = seen or (time.monotonic() if not missing else None)
            # (a subscriber with an incompatible QoS is never matched: the matching is waited for 2 s at most)
            if not missing and (not unmatched or time.monotonic() > seen + 2.0):
                return
            if self.cancel.is_set():
                raise PlanCancelled()
            if time.monotonic() > deadline:
                raise PlanFailed(f"{node} did not subscribe to {', '.join(missing or unmatched)} within {timeout:g} s "
                                 "(parameter wait_for_node): no id sent that it would not see")
            time.sleep(0.05)

    def execute(self, actions: list[int], timeout: float, lookahead: bool, on_done: Callable[[Metrics], None],
                on_started: Callable[[], None] | None = None) -> None:
        """Send the ids to the executor once it subscribes, one at a time (ExecutionMonitor.execute)."""
        deadline = time.monotonic() + timeout
        while self.action_pub.get_subscription_count() == 0:   # an id sent before discovery matched is lost
            if self.cancel.is_set():
                raise PlanCancelled()
            if time.monotonic() > deadline:
                raise PlanFailed(f"nobody subscribes to atomic_action after {timeout:g} s (is executor_node running?)")
            time.sleep(0.02)
        self.monitor.execute(actions, lambda action_id: self.action_pub.publish(Int32(data=action_id)), timeout,
                             lookahead, on_done, on_started)

    def run_plan(self, plan_id: int, settings: SearchSettings, receding: bool) -> None:
        """Plan `plan_id` with the receding-horizon driver on the graph (GraphRobot), then say how it ended."""
        p = self.get_parameter
        snap_timeout = float(p("snapshot_timeout").value)
        robot = GraphRobot(self, snap_timeout, float(p("action_timeout").value), bool(p("lookahead").value),
                           bool(p("pause_sim").value))
        plan = Plan.new(plan_id, settings, receding)
        self.local.plan_id = plan_id
        total = settings.depth
        log = self.get_logger()
        log.info(f"plan {plan_id} started: {settings.search} depth {settings.depth} tier {settings.tier} beam {settings.beam}, "
                 f"ranker {settings.ranker}{', receding horizon' if receding else ''}")

        def progress(plan: Plan, event: str) -> None:
            if event == ROUND:
                r = plan.rounds[-1]
                predicted = f", predicted reward {r.predicted[-1]['reward']:+.4f}" if r.predicted else ""
                log.info(f"plan {plan_id} round {len(plan.rounds)} from step {r.start}: "
                         f"{r.evaluations} simulations in {r.wall_time_s:.1f} s -> actions {list(r.actions)}{predicted}")
                self.publish_plan(plan)
            elif event == EXECUTED:
                self.publish_plan(plan)
            if event in (EXECUTING, EXECUTED):
                self.publish_status("executing", step=len(plan.executed), total=total)
        try:
            try:
                self.wait_for_node(str(p("wait_for_node").value), float(p("wait_for_node_timeout").value))
            except PlanCancelled:
                plan.end("cancelled", "cancelled on planner/cancel")
            except PlanFailed as exc:
                plan.end("failed", str(exc))
            else:
                drive(plan, robot, settings, receding, cancel=self.cancel, progress=progress,
                      cancel_reason="cancelled on planner/cancel")
            self.publish_plan(plan)
            final = plan.final()
            if plan.state == "done":
                self.publish_status("done", reason=plan.reason, step=len(plan.executed), total=total, final=final)
                result_line = (f", executed reward {final['executed_reward']:+.4f} vs predicted {final['predicted_reward']:+.4f}"
                               if final else "")
                log.info(f"plan {plan_id} done: {len(plan.executed)} of {total} actions executed{result_line}, "
                         f"{plan.evaluations} simulations, {plan.replans} replans"
                         f"{' (' + plan.reason + ')' if plan.reason else ''}")
            else:
                self.publish_status(plan.state, reason=plan.reason, step=len(plan.executed), total=total)
                # one call site per severity: rclpy refuses a call site whose severity changes between calls
                # ("Logger severity cannot be changed between calls": a failed plan, then a cancelled one)
                if plan.state == "cancelled":
                    log.info(f"plan {plan_id} {plan.state}: {plan.reason}")
                else:
                    log.error(f"plan {plan_id} {plan.state}: {plan.reason}")
        except Exception as exc:   # the node must survive whatever the search does; say what happened
            plan.end("failed", f"{type(exc).__name__}: {exc}")
            self.publish_plan(plan)
            self.publish_status("failed", reason=plan.reason)
            log.error(f"plan {plan_id} failed: {plan.reason}")
        finally:
            if self.sim_paused:   # never leave the simulator frozen
                try:
                    # Winding down after a signal: briefly (a sim stopped with us is gone; its lease ends anyway).
                    self.pause_sim(False, min(snap_timeout, 1.0) if self.closing else snap_timeout)
                except PlanFailed as exc:
                    if self.closing:   # one call site per severity (rclpy refuses a changing one)
                        log.info(f"could not resume the simulator: {exc}")
                    else:
                        log.error(f"could not resume the simulator: {exc}")

    WIND_DOWN_S = 10.0   # s: the plan thread's last calls (the simulator's resume) after a signal

    def wind_down(self) -> None:
        """After SIGINT / SIGTERM: cancel the plan and keep serving callbacks until its thread has ended
        (it resumes the simulator through this executor), WIND_DOWN_S at most."""
        self.begin_closing()
        self.monitor.wake()
        worker = self.worker
        if worker is not None and worker.is_alive():
            deadline = time.monotonic() + self.WIND_DOWN_S
            ri.spin(self, until=lambda: not worker.is_alive() or time.monotonic() > deadline, stoppable=False)

    def destroy_node(self) -> None:
        """Cancel the plan, wait for its thread and close the search pool."""
        self.begin_closing()
        self._pool_ready.join(timeout=30.0)
        if self.worker is not None:
            self.worker.join(timeout=5.0)
        if self.planner is not None:
            self.planner.close()
        if self.worker is not None and self.worker.is_alive():
            # Destroying the rclpy node under a thread still inside one of its calls is a use-after-free
            # (planner_node once died of SIGSEGV so). Leave it to the process's exit.
            self.get_logger().warning("the plan thread is still running: the node is left to the process's exit")
            return
        super().destroy_node()


class GraphRobot:
    """The driver's world through the graph (RecedingWorld): a round's root is the sim/snapshot answer
    (the simulator paused from it until the round's first action starts), its actions go to the executor
    one id at a time, each measured from the joint state and body poses stamped at its `done`."""

    def __init__(self, node: PlannerNode, snapshot_timeout: float, action_timeout: float, lookahead: bool,
                 pause: bool) -> None:
        self.node, self.snapshot_timeout, self.action_timeout = node, snapshot_timeout, action_timeout
        self.lookahead, self.pause = lookahead, pause
        self.spec: Any = None

    def take_snapshot(self) -> dict[str, Any]:
        """Pause the simulator (when asked) and take the round's root from sim/snapshot."""
        node = self.node
        node.publish_status("snapshot")
        if self.pause:
            node.pause_sim(True, self.snapshot_timeout)
        root = node.snapshot(self.snapshot_timeout)
        self.spec = spec_from_dict(root["spec"])
        node.joint_names = self.spec.robot.joint_names
        node.monitor.set_reference(np.asarray(root["state"]["start_positions"], dtype=float), self.spec.reward)
        return root

    def search(self, root: Any, settings: SearchSettings, tier_offset: int, cancel: threading.Event) -> SearchResult:
        """One search with the node's planner (its progress on planner_status)."""
        return self.node.search(root, settings, tier_offset)   # (node.search watches node.cancel, the same event)

    def action_name(self, action_id: int) -> str:
        """The name of an action of the snapshot's action set."""
        return self.spec.actions[action_id].name

    def execute(self, actions: Sequence[int], on_done: Callable[[Metrics], None], cancel: threading.Event) -> None:
        """Send the actions to the executor; the simulator resumes when the first one starts."""
        # The first action starts on the frozen state the search started from; then the sim runs on.
        self.node.execute(list(actions), self.action_timeout, self.lookahead, on_done,
                          on_started=lambda: self.node.pause_sim(False, self.snapshot_timeout))


def main(args: list[str] | None = None) -> int:
    """planner_node's entry point: spin until SIGINT/SIGTERM, exit 0."""
    # its own wind-down (the simulator resumed, the pool closed) may take WIND_DOWN_S before the usual bound
    node = ri.start_node(PlannerNode, "planner_node", args, stop_bound=PlannerNode.WIND_DOWN_S + shutdown.STOP_BOUND_S)
    if isinstance(node, int):   # it could not start: the exit code
        return node
    try:
        ri.spin(node)   # the plan thread's service calls are answered here, until SIGINT / SIGTERM
        node.wind_down()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
