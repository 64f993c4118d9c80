"""The ROS 2 client of `snake traverse` (through the graph): it reads the start state from the simulator
clone, waits until the recorder subscribes to every topic of the run, starts a plan on planner/plan and
follows planner_status and plan until the plan ends; after Ctrl-C, `cancel()` cancels the plan on
planner/cancel and gives back what was executed so far. Foreign payloads are logged and ignored."""
from __future__ import annotations

import os
import time
from collections import Counter
from typing import Any, Callable, Sequence

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from std_srvs.srv import Trigger

import snake_msgs_json
from snake_ros import graph_names, node_runner
from snake_ros import shutdown
from snake_planner_node.core.plan_record import ENDED_STATES

RECORDER_IO_NODE = "recorder_node_io"   # the recorder's subscriptions live on this helper node
RECORDED_TOPICS = ["/snake/atomic_action", "/snake/action_status", "/snake/joint_commands", "/snake/joint_states",
                   "/snake/body_poses", "/snake/plan", "/snake/planner_status", "/clock"]
# The nodes of a traversal's graph: one of each on a domain, or another graph answers this one's services.
GRAPH_NODES = ("sim_node", "executor_node", "planner_node")


class TraverseError(Exception):
    """The traversal cannot go on (a node exited, a service did not answer, a refusal): one clear line."""


class TraverseClient:
    """One traversal's client node; use as a context manager (rclpy is initialised for it and shut down after).

    `processes`: the graph's (name, Popen) pairs, checked while waiting (one that exited ends the run);
    `on_plan(plan, state)`: called with each plan payload of this run and the planner's latest state."""

    def __init__(self, processes: Sequence[tuple[str, Any]], on_plan: Callable[[dict[str, Any], str], None]) -> None:
        self.processes, self.on_plan = processes, on_plan
        shutdown.install()   # Ctrl-C / SIGTERM: the stop flag; the loops below raise Interrupted when they see it
        rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.node = Node("traverse", namespace=graph_names.NAMESPACE)
        except BaseException:
            rclpy.try_shutdown()
            raise
        self.latest: dict[str, Any] = {"plan": None, "status": None}
        self.node.create_subscription(String, "plan", self._keep("plan", "plan"), graph_names.QOS["plan"])
        self.node.create_subscription(String, "planner_status", self._keep("status", "planner_status"),
                                      graph_names.QOS["planner_status"])
        self.plan_client = self.node.create_client(Trigger, "planner/plan")
        self.cancel_client = self.node.create_client(Trigger, "planner/cancel")
        self.snapshot_client = self.node.create_client(Trigger, "sim/snapshot")
        # Its own executor, spun through node_runner.spin in short waits (as the nodes are).
        self.executor = SingleThreadedExecutor(context=self.node.context)
        self.executor.add_node(self.node)
        self.start_mean_y = 0.0
        self.started = time.monotonic()
        self.interruptible = True   # the loops stop on a signal (Interrupted); not while cancel() winds down
        self.plan_started = False   # planner/plan accepted this run's request: plan payloads are its own

    def __enter__(self) -> "TraverseClient":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown()

    def _keep(self, key: str, schema: str) -> Callable[[String], None]:
        """A subscription callback keeping the latest valid `schema` payload under `key`."""
        def on_message(msg: String) -> None:   # a foreign payload is logged and ignored, never a crash
            try:
                self.latest[key] = snake_msgs_json.decode(msg.data, schema)
            except snake_msgs_json.PayloadError as exc:
                self.node.get_logger().warning(f"{schema} ignored: {exc}", throttle_duration_sec=5.0)
        return on_message

    def spin(self) -> None:
        """Take what arrived (one short wait, through node_runner.spin); shutdown.Interrupted when SIGINT / SIGTERM
        asked to stop (checked here, between two waits: never raised inside rclpy)."""
        passes = iter((False, True))
        node_runner.spin(self.node, self.executor, until=lambda: next(passes), stoppable=False)
        if self.interruptible:
            shutdown.check()

    def check_alive(self) -> None:
        """TraverseError when a process of the graph has exited or another graph shares its domain
        (shutdown.Interrupted on a signal)."""
        if self.interruptible:
            shutdown.check()
        for name, proc in self.processes:
            if proc.poll() is not None:
                raise TraverseError(f"{name} exited with code {proc.returncode} (see its log in the run folder)")
        self.check_alone()

    def check_alone(self) -> None:
        """TraverseError when the domain has a second node of one of this graph's names: another snake graph,
        whose planner, simulator and plan topic would answer and overwrite this run's."""
        names = Counter(name for name, namespace in self.node.get_node_names_and_namespaces()
                        if namespace == "/" + graph_names.NAMESPACE and name in GRAPH_NODES)
        twice = sorted(name for name, count in names.items() if count > 1)
        if twice:
            raise TraverseError(f"another snake graph runs on ROS domain {os.environ.get('ROS_DOMAIN_ID', '0')} "
                                f"({', '.join(twice)} twice): its results would be taken for this run's; stop it "
                                "or run on another domain (--domain-id)")

    def call(self, client: Any, what: str, wait: float = 120.0) -> Any:
        """A Trigger call once the service is there, answered within `wait` s (TraverseError otherwise)."""
        end = time.monotonic() + wait
        while not client.wait_for_service(timeout_sec=0.5):
            self.check_alive()
            if time.monotonic() > end:
                raise TraverseError(f"{what} did not appear within {wait:.0f} s")
        future = client.call_async(Trigger.Request())
        while not future.done():
            self.spin()
            self.check_alive()
            if time.monotonic() > end:
                raise TraverseError(f"{what} did not answer within {wait:.0f} s")
        return future.result()

    def read_start(self) -> float:
        """The snake's mean lateral position at the episode start, from the simulator clone."""
        snap = self.call(self.snapshot_client, "the simulator-clone service sim/snapshot")
        if not snap.success:
            raise TraverseError(f"sim/snapshot failed: {snap.message}")
        try:
            state = snake_msgs_json.decode(snap.message, "snapshot")["state"]
        except snake_msgs_json.PayloadError as exc:
            raise TraverseError(f"sim/snapshot answered a bad snapshot: {exc}") from None
        self.start_mean_y = float(np.mean(np.asarray(state["start_positions"])[:, 1]))
        return self.start_mean_y

    def wait_for_recorder(self, wait: float = 120.0) -> None:
        """Until the recorder subscribes to every topic of the run that has a publisher (it discovers
        topics every 0.5 s; under load a plan started at once lost its first tier's ids in the bag)."""
        end = time.monotonic() + wait
        node = self.node
        while True:
            missing = [t for t in RECORDED_TOPICS if node.get_publishers_info_by_topic(t) and not any(
                i.node_name == RECORDER_IO_NODE for i in node.get_subscriptions_info_by_topic(t))]
            if not missing:
                break
            self.check_alive()
            if time.monotonic() > end:
                raise TraverseError(f"the recorder did not subscribe to {', '.join(missing)} within {wait:.0f} s")
            self.spin()
        settle = time.monotonic() + 0.5   # the matching of each publisher with the new subscription completes
        while time.monotonic() < settle:
            self.spin()

    def start_plan(self) -> None:
        """Ask planner/plan for a plan (TraverseError when it refuses)."""
        answer = self.call(self.plan_client, "the planner service planner/plan")
        if not answer.success:
            raise TraverseError(f"planner/plan refused: {answer.message}")
        self.plan_started = True

    def _wait_for_plan_state(self, state: str, wait: float) -> None:
        """Up to `wait` s for a plan payload in `state` (the last plan message may trail the status)."""
        end = time.monotonic() + wait
        while time.monotonic() < end and not (self.latest["plan"] and self.latest["plan"].get("state") == state):
            self.spin()

    def follow(self, timeout: float) -> dict[str, Any]:
        """Follow the started plan until its status ends it: its last plan payload (TraverseError when it has
        not ended `timeout` s after run() started)."""
        plan_id = None
        while True:
            self.spin()
            self.check_alive()
            status, plan = self.latest["status"], self.latest["plan"]
            if status and plan_id is None and status["state"] != "idle":
                plan_id = status["plan_id"]
            if plan and plan.get("plan_id") == plan_id:
                self.on_plan(plan, status["state"] if status else "")
            if status and status.get("plan_id") == plan_id and status["state"] in ENDED_STATES:
                self._wait_for_plan_state(status["state"], 5.0)
                return self.latest["plan"] or {"state": status["state"], "reason": status.get("reason", ""),
                                               "executed": [], "actions": []}
            if time.monotonic() > self.started + timeout:
                raise TraverseError(f"the traversal did not finish within {timeout:.0f} s")

    def cancel(self) -> dict[str, Any]:
        """After Ctrl-C: cancel the plan (planner/cancel, 3 s at most) and return the partial plan, cancelled."""
        self.interruptible = False   # the signal that brought us here must not stop the cancel itself
        try:
            self.call(self.cancel_client, "planner/cancel", wait=3.0)
            self._wait_for_plan_state("cancelled", 3.0)
        except TraverseError:
            pass
        return self.ended("cancelled", "interrupted (Ctrl-C)")

    def ended(self, state: str, reason: str) -> dict[str, Any]:
        """The latest plan payload (what was executed so far), ended in `state` with `reason`; nothing executed
        when no plan of this run was started (a latched payload then is another run's)."""
        own = self.latest["plan"] if self.plan_started else None
        plan = dict(own or {"executed": [], "actions": []})
        plan["state"], plan["reason"] = state, reason
        return plan

    def run(self, timeout: float) -> tuple[dict[str, Any], float]:
        """The whole traversal: (the plan's last payload, the start mean y). shutdown.Interrupted (Ctrl-C,
        SIGTERM) propagates: the caller says so and calls cancel()."""
        self.started = time.monotonic()
        self.read_start()
        self.wait_for_recorder()   # "everything is logged": the first id too
        self.start_plan()
        return self.follow(timeout), self.start_mean_y
