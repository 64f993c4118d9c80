"""twin_node: the planner's model at the robot's measured state. Subscribes to what a robot driver publishes
(`joint_states`, `body_poses`) and serves `twin/snapshot` (std_srvs/Trigger): the clone snapshot JSON of the
package's model (not the robot's simulator) set to the latest measurement (snake_sim_node.core.twin), or
success false with the one-line reason (stale, missing, NaN, wrong sizes, inconsistent). `twin/begin_episode`
makes the latest measurement the episode start (y_min is measured from it; until then, the first measurement).

Topics, services and QoS: snake_ros/graph_names.py and docs/ros_graph.md."""
from __future__ import annotations

import sys

from snake_ros import shutdown

# First, before the imports below (rclpy, PyBullet: seconds): run as the node itself (its console script,
# `ros2 run`), a Ctrl-C or SIGTERM during them sets the stop flag, and the node exits 0 before it starts.
shutdown.install_if_entry(__name__, "twin_node")

import json
import threading

import numpy as np
from rclpy.node import Node
from std_srvs.srv import Trigger

from snake_ros import graph_names, messages, node_runner, parameters
from sensor_msgs.msg import JointState
from geometry_msgs.msg import PoseArray
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.twin import (JointReading, Measurement, MeasurementError, PoseReading, TwinSettings,
                                      check_measurement, twin_snapshot)

# A message with more entries than this is kept as its first entries only (the check then names the misfit);
# converting a hostile million-entry message would stall the node.
MAX_ENTRIES = 1000


class TwinNode(Node):
    """The twin as a ROS 2 node."""

    def __init__(self, **kwargs) -> None:
        super().__init__("twin_node", namespace=graph_names.NAMESPACE, **kwargs)
        # Defaults, ranges, read-only flags: config/snake_params.yaml and its schema (the one source).
        parameters.declare_parameters(self, "twin_node")
        p = self.get_parameter
        self.spec = WorldSpec.load(p("terrain").value, p("seed").value, p("config_dir").value or None)
        self.settings = TwinSettings(max_age_s=float(p("max_age").value), tolerance_m=float(p("tolerance").value),
                                     velocities=str(p("velocities").value))
        self.lock = threading.Lock()
        self.joints: JointReading | None = None
        self.poses: PoseReading | None = None
        self.previous = Measurement(None, None)        # the readings before the latest (velocity estimates)
        self.start_positions: np.ndarray | None = None  # the episode start: the first measurement that passed
        self.create_subscription(JointState, "joint_states", self.on_joint_state, graph_names.QOS["joint_states"])
        self.create_subscription(PoseArray, "body_poses", self.on_poses, graph_names.QOS["body_poses"])
        self.create_service(Trigger, "twin/snapshot", self.on_snapshot)
        self.create_service(Trigger, "twin/begin_episode", self.on_begin_episode)
        self.get_logger().info(f"twin of the model {p('config_dir').value or 'config/'} on terrain {self.spec.terrain.name} "
                               f"(seed {self.spec.terrain.seed}); max_age {self.settings.max_age_s:g} s, "
                               f"tolerance {self.settings.tolerance_m * 1000:g} mm, velocities {self.settings.velocities}")

    # --- inputs -------------------------------------------------------------------------------------
    def on_joint_state(self, msg: JointState) -> None:
        """The robot's joint angles (any order, checked when a snapshot is asked)."""
        reading = JointReading(messages.from_time(msg.header.stamp), tuple(msg.name[:MAX_ENTRIES]),
                               tuple(msg.position[:MAX_ENTRIES]))
        with self.lock:
            self.previous = Measurement(self.joints, self.previous.poses)
            self.joints = reading
        self._first_start()

    def on_poses(self, msg: PoseArray) -> None:
        """The robot's body poses, head first."""
        poses = msg.poses[:MAX_ENTRIES]
        reading = PoseReading(messages.from_time(msg.header.stamp),
                              tuple((p.position.x, p.position.y, p.position.z) for p in poses),
                              tuple((p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w) for p in poses))
        with self.lock:
            self.previous = Measurement(self.previous.joints, self.poses)
            self.poses = reading
        self._first_start()

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _checked_positions(self) -> np.ndarray:
        """The latest measurement's body positions if it passes the checks (MeasurementError otherwise)."""
        with self.lock:
            measurement = Measurement(self.joints, self.poses)
        return check_measurement(measurement, self.spec.robot, self._now(), self.settings).positions

    def _first_start(self) -> None:
        if self.start_positions is None and self.joints is not None and self.poses is not None:
            try:
                self.start_positions = self._checked_positions()
            except MeasurementError:
                return
            self.get_logger().info("episode start: the first measurement that passed the checks")

    # --- services -----------------------------------------------------------------------------------
    def on_snapshot(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """twin/snapshot: the model at the latest measurement (snapshot JSON), or the reason it cannot be."""
        with self.lock:
            measurement, previous = Measurement(self.joints, self.poses), self.previous
            start = self.start_positions
        try:
            data = twin_snapshot(self.spec, measurement, self._now(), self.settings, start_positions=start,
                                 previous=previous)
            response.message = json.dumps(data, allow_nan=False)
            response.success = True
        except MeasurementError as exc:
            response.success, response.message = False, str(exc)
        except Exception as exc:   # the node answers whatever the measurement made PyBullet do
            response.success, response.message = False, f"twin failed: {type(exc).__name__}: {exc}"
        if not response.success:
            self.get_logger().warning(f"twin/snapshot refused: {response.message}", throttle_duration_sec=1.0)
        return response

    def on_begin_episode(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """twin/begin_episode: the latest measurement (if it passes the checks) becomes the episode start."""
        try:
            self.start_positions = self._checked_positions()
        except MeasurementError as exc:
            response.success, response.message = False, f"episode start unchanged: {exc}"
            return response
        response.success = True
        response.message = f"episode start at mean y {float(np.mean(self.start_positions[:, 1])):+.4f} m"
        return response


def main(args: list[str] | None = None) -> int:
    """Run twin_node until Ctrl-C / SIGTERM (exit 0), 2 with one line when it cannot start."""
    return node_runner.run_node(TwinNode, "twin_node", args)


if __name__ == "__main__":   # `python -m snake_sim_node.ros.twin_node`: what `ros2 run snake_atomic twin_node` starts
    sys.exit(main())
