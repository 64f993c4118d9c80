"""planner_node: on `planner/plan`, fetch the simulator clone (`sim/snapshot`), search from it in a
background thread (snake_planner_node.core.search.Planner), publish the plan (`plan`, transient local), then
execute it through the executor one id at a time, each after the previous one is `done`. The executed
metrics are computed with the core's reward functions from the joint state and body poses the simulator
published at the very stamp of each `done`; the plan carries predicted vs executed reward.

Receding-horizon mode: search one tier, execute it, take a fresh snapshot, search again, so the robot's
real outcome, not the clone's prediction, seeds every tier. `planner/cancel` stops searching and sending
within a second (and stops the executor).

This node is the wiring: the plan lifecycle is core.plan_lifecycle's state machine, the simulator's
services are ros.sim_client's, the executor's topics ros.executor_link's, the driver's world on the graph
ros.graph_robot's and a plan's thread ros.plan_run's."""
from __future__ import annotations

import sys

from snake_ros import shutdown

# First, before the imports below (rclpy, PyBullet: seconds): run as the node itself (its console script,
# `ros2 run`), a Ctrl-C or SIGTERM during them sets the stop flag, and the node exits 0 before it starts.
shutdown.install_if_entry(__name__, "planner_node")

import threading
import time
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

import snake_msgs_json
from snake_config.loader import ConfigError, data_path
from snake_ros import graph_names, node_runner, parameters
from snake_sim_node.core.actions import ActionSet

from snake_planner_node.core.plan_lifecycle import PlanLifecycle
from snake_planner_node.core.plan_record import ENDED_STATES, Plan
from snake_planner_node.core.search import SearchError, SearchSettings
from snake_planner_node.ros.executor_link import ExecutorLink, wait_for_node
from snake_planner_node.ros.graph_robot import GraphRobot, SearchPool
from snake_planner_node.ros.plan_run import RunParams, run_plan
from snake_planner_node.ros.sim_client import SimClient

STATUS_SCHEMA = "snake_atomic/planner_status@1"


class PlannerNode(Node):
    """The planner as a ROS 2 node (searches and executes in a background thread)."""

    WIND_DOWN_S = 10.0   # s: the plan thread's last calls (the simulator's resume) after a signal

    def __init__(self, **kwargs) -> None:
        super().__init__("planner_node", namespace=graph_names.NAMESPACE, **kwargs)
        # Defaults, ranges, read-only flags: config/snake_params.yaml and its schema (the one source).
        parameters.declare_parameters(self, "planner_node")
        # `ros2 param set` of a bad search setting is refused at once, with the reason a plan request would give.
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.n_actions = len(ActionSet.load())
        self.lifecycle = PlanLifecycle()   # its cancel event is the running plan's, watched by every wait
        self.local = threading.local()     # plan_id of the plan a thread runs (its status messages carry it)
        self.worker: threading.Thread | None = None   # the last plan's thread

        self.plan_pub = self.create_publisher(String, "plan", graph_names.QOS["plan"])
        self.status_pub = self.create_publisher(String, "planner_status", graph_names.QOS["planner_status"])
        self.link = ExecutorLink(self, self.lifecycle.cancel)
        # The round's root: sim/snapshot (the robot's own simulator, exact) or a twin's (twin/snapshot: the
        # package's model at the robot's measured state). sim/pause stays the robot's (parameter pause_sim).
        self.sim = SimClient(self, str(self.get_parameter("snapshot_service").value), self.lifecycle.cancel)
        self.create_service(Trigger, "planner/plan", self.on_plan)
        self.create_service(Trigger, "planner/cancel", self.on_cancel)
        self.pool = SearchPool(lambda: self.settings()[0], self.lifecycle.cancel, self.get_logger())
        self.publish_status("idle")

    # --- services -----------------------------------------------------------------------------------
    def on_plan(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """planner/plan: start a plan in a background thread (refused while one runs, not cancelled and not
        ended; a plan thread that has said how its plan ended may still be resuming the simulator)."""
        # Never wait here for the plan thread: it needs this executor to finish (its sim/pause call).
        settings, receding, refusal = None, False, None
        try:
            settings, receding = self.settings()
        except (SearchError, ConfigError, ValueError) as exc:
            refusal = f"bad planner parameters: {exc}"
        describe = f"{settings.search}, depth {settings.depth}" if settings is not None else ""
        answer = self.lifecycle.request(describe, refusal)
        if answer.ok:
            previous = self.worker if answer.after is not None else None
            self.worker = threading.Thread(target=self._plan_thread, args=(previous, answer.plan_id, settings, receding),
                                           daemon=True)
            self.worker.start()
        response.success, response.message = answer.ok, answer.message
        return response

    def _plan_thread(self, previous: threading.Thread | None, plan_id: int, settings: SearchSettings,
                     receding: bool) -> None:
        """Run plan `plan_id` once the `previous` plan's thread has ended (it resumes the simulator)."""
        self.local.plan_id = plan_id
        try:
            if previous is not None:
                previous.join()
                if not self.lifecycle.begin(plan_id):   # cancelled while it waited
                    self.publish_status("cancelled", reason="cancelled on planner/cancel before it started")
                    self.get_logger().info(f"plan {plan_id} cancelled before it started")
                    return
            params = RunParams.read(lambda name: self.get_parameter(name).value)
            robot = GraphRobot(self.sim, self.link, self.pool, self, params.snapshot_timeout, params.action_timeout,
                               params.lookahead, params.pause_sim)
            run_plan(plan_id, settings, receding, params, robot, self, self.wait_for_node, self.lifecycle.cancel,
                     self.get_logger())
        finally:
            self.lifecycle.finished(plan_id)

    def on_cancel(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """planner/cancel: stop searching and sending, and stop the executor. A plan that has published its
        end (done, failed, cancelled) is not cancelled again: its thread may still be resuming the simulator."""
        answer = self.lifecycle.cancel_plan()
        self.link.wake()
        if answer.ok:
            self.link.stop()   # the executor drops what it was given
        response.success, response.message = True, answer.message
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
        # every search setting a user sets is a parameter of the same name as SearchSettings' (and `snake plan`'s)
        settings = SearchSettings.from_config(
            n_actions=self.n_actions, search=p("search"), depth=int(p("depth")), tier=int(p("tier")),
            beam=int(p("beam")), explore=int(p("explore")), explore_pool=int(p("explore_pool")),
            root_beam=int(p("root_beam")) or None, leaf_beam=int(p("leaf_beam")) or None, stall_root_beam=int(p("stall_root_beam")),
            stall_gain=float(p("stall_gain")), backtrack_fallback=bool(p("backtrack_fallback")),
            by_category=bool(p("by_category")), ranker=p("ranker"),
            ranker_seed=int(p("ranker_seed")), oracle_lookahead=int(p("oracle_lookahead")), model=model, workers=int(p("workers")), backend=p("backend"),
            prune=bool(p("prune")), candidates=None if candidates == [-1] else candidates)
        return settings, bool(p("receding_horizon"))

    # --- outputs (ros.plan_run.PlanOutputs) ---------------------------------------------------------
    def publish_status(self, state: str, reason: str = "", **extra: Any) -> None:
        """Publish planner_status (the plan id of the calling thread's plan)."""
        plan_id = getattr(self.local, "plan_id", self.lifecycle.plan_id)
        if state in ENDED_STATES:   # before it is sent: a client that sees the end may plan again at once
            self.lifecycle.ended(plan_id)
        payload = {"schema": STATUS_SCHEMA, "state": state, "plan_id": plan_id, "reason": reason,
                   "stamp": self.get_clock().now().nanoseconds * 1e-9, **extra}
        self.status_pub.publish(String(data=snake_msgs_json.encode(payload, "planner_status")))

    def publish_plan(self, plan: Plan) -> None:
        """Publish the plan record on plan (transient local)."""
        self.plan_pub.publish(String(data=snake_msgs_json.encode(plan.to_dict(), "plan")))

    def wait_for_node(self, name: str, timeout: float) -> None:
        """Until node `name` takes every topic of this planner (executor_link.wait_for_node)."""
        wait_for_node(self, (self.plan_pub, self.status_pub, self.link.action_pub), name, timeout,
                      self.lifecycle.cancel)

    # --- the wind-down ------------------------------------------------------------------------------
    def begin_closing(self) -> None:
        """The node winds down: cancel the plan; service calls in flight get SimClient.CLOSING_CALL_S more."""
        self.sim.begin_closing()
        self.lifecycle.close()

    def wind_down(self) -> None:
        """After SIGINT / SIGTERM: cancel the plan and keep serving callbacks until its thread has ended
        (it resumes the simulator through this executor), WIND_DOWN_S at most."""
        self.begin_closing()
        self.link.wake()
        worker = self.worker
        if worker is not None and worker.is_alive():
            deadline = time.monotonic() + self.WIND_DOWN_S
            node_runner.spin(self, until=lambda: not worker.is_alive() or time.monotonic() > deadline, stoppable=False)

    def destroy_node(self) -> None:
        """Cancel the plan, wait for its thread and close the search pool."""
        self.begin_closing()
        self.pool.wait(timeout=30.0)
        if self.worker is not None:
            self.worker.join(timeout=5.0)
        self.pool.close()
        if self.worker is not None and self.worker.is_alive():
            # Destroying the rclpy node under a thread still inside one of its calls is a use-after-free
            # (planner_node once died of SIGSEGV so). Leave it to the process's exit.
            self.get_logger().warning("the plan thread is still running: the node is left to the process's exit")
            return
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """planner_node's entry point: spin until SIGINT/SIGTERM, exit 0."""
    # its own wind-down (the simulator resumed, the pool closed) may take WIND_DOWN_S before the usual bound;
    # the plan thread's service calls are answered by the spin, until SIGINT / SIGTERM
    return node_runner.run_node(PlannerNode, "planner_node", args, wind_down=PlannerNode.wind_down,
                                stop_bound=PlannerNode.WIND_DOWN_S + shutdown.STOP_BOUND_S)


if __name__ == "__main__":   # `python -m snake_planner_node.ros.planner_node`: what `ros2 run snake_atomic planner_node` starts
    sys.exit(main())
