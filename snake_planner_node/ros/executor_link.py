"""The planner's side of the executor and the simulator's state topics: atomic_action out (one id at a
time), action_status, joint_states and body_poses in, fed to the core's ExecutionMonitor that measures each
executed action at its `done`; executor/stop on a cancel."""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, Sequence

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Int32, String
from std_srvs.srv import Trigger

import snake_msgs_json
from snake_ros import graph_names, messages
from snake_sim_node.core.reward import Metrics

from snake_planner_node.core.execution import ExecutionMonitor
from snake_planner_node.core.receding import PlanCancelled, PlanFailed
from snake_planner_node.ros.sim_client import answered

SUBSCRIBED = ("action_status", "joint_states", "body_poses")   # the topics this link takes


class ExecutorLink:
    """The executor's topics and service for the plan thread (its waits end on `cancel`)."""

    STOP_S = 2.0   # s: what the plan thread waits for executor/stop's answer

    def __init__(self, node: Node, cancel: threading.Event) -> None:
        self.log, self.cancel = node.get_logger(), cancel
        # action_status events, joint states and poses, and the execution protocol's waits on them
        self.monitor = ExecutionMonitor(cancel)
        self.joint_names: list[str] | None = None   # the snapshot's (joint states are decoded by name)
        self.action_pub = node.create_publisher(Int32, "atomic_action", graph_names.QOS["atomic_action"])
        node.create_subscription(String, "action_status", self.on_status, graph_names.QOS["action_status"])
        node.create_subscription(JointState, "joint_states", self.on_joint_state, graph_names.QOS["joint_states"])
        node.create_subscription(PoseArray, "body_poses", self.on_poses, graph_names.QOS["body_poses"])
        self.stop_client = node.create_client(Trigger, "executor/stop")

    def on_status(self, msg: String) -> None:
        """An action_status event of the executor (a foreign payload is logged and ignored)."""
        try:
            event = snake_msgs_json.decode(msg.data, "action_status")
        except snake_msgs_json.PayloadError as exc:
            self.log.warning(f"action_status ignored: {exc}", throttle_duration_sec=5.0)
            return
        self.monitor.add_event(event)

    def on_joint_state(self, msg: JointState) -> None:
        """The simulator's joint angles, kept by stamp to measure executed actions."""
        if self.joint_names is None:
            return
        q = messages.joint_state_positions(msg, self.joint_names)
        if q is not None:
            self.monitor.add_joint_state(messages.from_time(msg.header.stamp), q)

    def on_poses(self, msg: PoseArray) -> None:
        """The simulator's body positions, kept by stamp to measure executed actions."""
        positions = messages.pose_array_positions(msg)
        if len(positions) and np.all(np.isfinite(positions)):
            self.monitor.add_poses(messages.from_time(msg.header.stamp), positions)

    def set_reference(self, spec: Any, start_positions: np.ndarray) -> None:
        """Measure what follows against a round's snapshot: its joints, episode start and reward settings."""
        self.joint_names = spec.robot.joint_names
        self.monitor.set_reference(np.asarray(start_positions, dtype=float), spec.reward)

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
                             lookahead, on_done, on_started, stop=self.stop_and_wait)

    def wait_idle(self, timeout: float) -> None:
        """Until the executor runs and holds no action (ExecutionMonitor.wait_idle)."""
        self.monitor.wait_idle(timeout)

    def stop(self) -> None:
        """Have the executor drop what it was given (when its service is there; never waited for)."""
        if self.stop_client.service_is_ready():
            self.stop_client.call_async(Trigger.Request())

    def stop_and_wait(self) -> None:
        """executor/stop from the plan thread, answered within STOP_S (a warning when it is not)."""
        if not self.stop_client.service_is_ready():
            self.log.warning("executor/stop is not available: the ids this plan sent may still run")
            return
        future = self.stop_client.call_async(Trigger.Request())
        deadline = time.monotonic() + self.STOP_S
        if not answered(self.stop_client, future, lambda: deadline):
            self.log.warning(f"executor/stop did not answer in {self.STOP_S:g} s: the ids this plan sent may still run")

    def wake(self) -> None:
        """Wake the execution waits at once (after the cancel event was set)."""
        self.monitor.wake()


def wait_for_node(node: Node, publishers: Sequence[Any], name: str, timeout: float, cancel: threading.Event) -> None:
    """Until node `name` subscribes to every topic of `publishers` and every SUBSCRIBED topic that has a
    publisher (the recorder discovers topics every half second; under load a plan started at once had its
    first ids missing from the bag), and `publishers` are matched with every subscription the graph shows
    (the DDS matching completes after the graph shows it). PlanFailed after `timeout` s."""
    if not name:
        return
    own = {pub.topic_name: pub for pub in publishers}
    topics = list(own) + [node.resolve_topic_name(t) for t in SUBSCRIBED]
    deadline, seen = time.monotonic() + timeout, None
    while True:
        missing = [t for t in topics if (t in own or node.get_publishers_info_by_topic(t)) and not any(
            i.node_name == name for i in node.get_subscriptions_info_by_topic(t))]
        unmatched = [t for t, pub in own.items() if pub.get_subscription_count() < node.count_subscribers(t)]
        seen = seen or (time.monotonic() if not missing else None)
        # (a subscriber with an incompatible QoS is never matched: the matching is waited for 2 s at most)
        if not missing and (not unmatched or time.monotonic() > seen + 2.0):
            return
        if cancel.is_set():
            raise PlanCancelled()
        if time.monotonic() > deadline:
            raise PlanFailed(f"{name} did not subscribe to {', '.join(missing or unmatched)} within {timeout:g} s "
                             "(parameter wait_for_node): no id sent that it would not see")
        time.sleep(0.05)
