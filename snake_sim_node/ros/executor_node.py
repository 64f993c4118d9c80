"""executor_node: atomic-action ids in (`atomic_action`), joint commands out (`joint_commands`), with every
id's fate on `action_status`. A thin shell over snake_sim_node.core.executor.ActionExecutor; it knows nothing of
PyBullet: pointed at a robot's command topic (remap joint_commands) it is the robot's driver-side half.

Its time is the clock of the joint states it receives (sim time under use_sim_time); a wall-clock watchdog
stops and holds when they stop arriving."""
from __future__ import annotations

from snake_ros import shutdown

# First, before the imports below (rclpy, PyBullet: seconds): run as the node itself (its console script,
# `ros2 run`), a Ctrl-C or SIGTERM during them sets the stop flag, and the node exits 0 before it starts.
shutdown.install_if_entry(__name__, "executor_node")

import collections
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Int32, String
from std_srvs.srv import Trigger

import snake_msgs_json

from snake_ros import graph_names, messages, node_runner, parameters
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from snake_sim_node.core.actions import ActionSet
from snake_config.loader import ConfigError
from snake_sim_node.core.executor import MODES, ActionExecutor, Command, SequenceGaps
from snake_sim_node.core.physics import PhysicsSettings
from snake_sim_node.core.robot import RobotModel


class ExecutorNode(Node):
    """The action executor as a ROS 2 node."""

    def __init__(self, **kwargs) -> None:
        super().__init__("executor_node", namespace=graph_names.NAMESPACE, **kwargs)
        parameters.declare_parameters(self, "executor_node")   # config/snake_params.yaml and its schema (the one source)
        p = self.get_parameter
        config_dir = p("config_dir").value or None
        mode = p("mode").value
        if mode not in MODES:
            raise ConfigError(f"parameter mode must be one of {MODES}, got {mode!r}")
        path = (lambda name: f"{config_dir}/{name}") if config_dir else (lambda name: None)
        robot = RobotModel.load(path("robot.yaml"))
        self.core = ActionExecutor(robot, ActionSet.load(path("atomic_actions.yaml"), robot.pair_count),
                                   PhysicsSettings.load(path("physics.yaml")).control_rate,
                                   queue_size=p("queue_size").value, mode=mode)
        self.names = robot.joint_names
        self.timeout = float(p("joint_state_timeout").value)
        self.angles = None
        self.last_state_wall: float | None = None

        self.command_pub = self.create_publisher(JointTrajectory, "joint_commands", graph_names.QOS["joint_commands"])
        self.status_pub = self.create_publisher(String, "action_status", graph_names.QOS["action_status"])
        self.action_sub = self.create_subscription(Int32, "atomic_action", self.on_action, graph_names.QOS["atomic_action"])
        self.gaps = SequenceGaps()
        self.refused: collections.Counter[str] = collections.Counter()   # rejected / dropped / lost since the last log line
        self.next_refusal_log = 0.0
        self.create_subscription(JointState, "joint_states", self.on_state, graph_names.QOS["joint_states"])
        self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, graph_names.QOS["/diagnostics"])
        self.create_service(Trigger, "executor/stop", self.on_stop)
        # Wall clock on purpose: when the simulator dies, its /clock stops too.
        self.create_timer(min(0.1, self.timeout / 2), self.watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"{mode} mode, queue of {self.core.queue_size}, {len(self.core.actions)} actions")

    def stamp(self) -> float:
        """The node clock's time in seconds (sim time under /clock)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def publish_events(self, events: list[dict]) -> None:
        """Publish the executor's events on action_status and log halts and refusals."""
        for event in events:
            # Built in one place (ActionExecutor.event), every kind validated against the schema by the tests
            # (tests/test_node_inputs.py); validating each again costs ~0.1 ms, most of an id's cost in a flood.
            self.status_pub.publish(String(data=snake_msgs_json.encode(event, "action_status", validate_first=False)))
            if event["event"] == "halted":
                self.get_logger().warning(f"halted: {event['reason']}")
            elif event["event"] in ("rejected", "dropped", "lost"):
                self._log_refusal(event)

    def _log_refusal(self, event: dict) -> None:
        """A flood of ids must not become a flood of log lines: the first refusal at once, then at most one
        line a second with the counts since the last. (Not rclpy's throttle_duration_sec: it inspects the
        caller's stack on every call, throttled or not, ~0.4 ms: most of the cost of an id in a flood.)"""
        kind = event["event"]
        self.refused[kind] += event.get("count", 1)
        now = time.monotonic()
        if now < self.next_refusal_log:
            return
        counts = ", ".join(f"{n} {k}" for k, n in sorted(self.refused.items()))
        what = kind if event["id"] is None else f"{kind} {event['id']}"
        self.get_logger().warning(f"{what}: {event['reason']} ({counts} since the last such line; every one is on "
                                  "action_status)")
        self.refused.clear()
        self.next_refusal_log = now + 1.0

    def send(self, command: Command | None) -> None:
        """Publish a joint command (nothing for None)."""
        if command is not None:
            self.command_pub.publish(messages.joint_trajectory(self.names, command.positions, command.times, command.start))

    # --- callbacks ----------------------------------------------------------------------------------
    def on_action(self, msg: Int32, info: dict) -> None:
        """An id, and every other id already waiting in the subscription (one executor callback per id
        could not keep up with a burst: the subscription's keep-last queue would overwrite the oldest).
        What was overwritten before it was taken is counted from the sequence numbers: a `lost` event."""
        now = self.stamp()
        publishers = self.action_sub.get_publisher_count()
        events: list[dict] = []
        # At most one subscription queue's worth per callback: executor/stop is answered between two batches.
        waiting = self._waiting_ids(self.action_sub.qos_profile.depth)
        for data, sequence in [(msg.data, info.get("publication_sequence_number")), *waiting]:
            if sequence is not None and sequence >= 2 ** 63:   # RMW_MESSAGE_INFO_SEQUENCE_NUMBER_UNSUPPORTED
                sequence = None
            missing = self.gaps.gap(sequence, publishers)
            if missing:
                events += self.core.lost(missing, now, f"{missing} id(s) overwritten in the atomic_action subscription's "
                                                      f"DDS queue (keep last {self.action_sub.qos_profile.depth}) before "
                                                      f"the executor took them (publisher sequence numbers "
                                                      f"{sequence - missing}..{sequence - 1})")
            taken = self.core.submit(int(data), now)
            if self.gaps.note:   # what the numbers cannot count, said on this id's own event (and logged once)
                taken[0]["reason"] = f"{taken[0]['reason']}; {self.gaps.note}" if taken[0]["reason"] else self.gaps.note
                self.get_logger().warning(f"atomic_action: {self.gaps.note}")
            events += taken
        self.publish_events(events)

    def _waiting_ids(self, limit: int) -> list[tuple[int, int | None]]:
        """Take up to `limit` ids waiting in the atomic_action subscription: (id, publisher sequence number)."""
        out = []
        with self.action_sub.handle:   # rclpy's own take, as its executor does for one message
            while len(out) < limit:
                taken = self.action_sub.handle.take_message(Int32, False)
                if taken is None:
                    return out
                msg, info = taken
                out.append((msg.data, info.get("publication_sequence_number")))
        return out

    def on_state(self, msg: JointState) -> None:
        """A joint state: feed the executor and send the command and events it returns (bad states logged, ignored)."""
        angles = messages.joint_state_positions(msg, self.names)
        if angles is None:
            self.get_logger().warning("joint_states ignored: a joint is missing or not finite", throttle_duration_sec=5.0)
            return
        self.angles = angles
        self.last_state_wall = time.monotonic()
        command, events = self.core.on_state(angles, messages.from_time(msg.header.stamp))
        self.send(command)   # the command first: a listener reacting to `started` finds it already sent
        self.publish_events(events)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """A simulator reset ends the running and queued actions as dropped (the state they ran on is gone);
        no hold is sent: the simulator already holds its reset pose."""
        for status in msg.status:
            if status.name == graph_names.SIM_DIAGNOSTIC_NAME and any(kv.key == "event" and kv.value == "reset" for kv in status.values):
                events = self.core.stop(self.stamp(), f"interrupted: the simulator reported {status.message}")
                self.core.last_target = None   # a later hold must not pull the robot back to the old episode
                self.publish_events(events)

    def on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """executor/stop: drop the running and queued actions and hold the current position."""
        events = self.core.stop(self.stamp(), "stopped on executor/stop")
        self.send(self.core.hold(self.angles))
        self.publish_events(events)
        response.success, response.message = True, f"stopped: {len(events)} action(s) dropped, holding position"
        return response

    def watchdog(self) -> None:
        """No joint state for longer than joint_state_timeout: end the actions as lost and hold position."""
        if self.last_state_wall is None or self.core.halted:
            return
        silence = time.monotonic() - self.last_state_wall
        if silence > self.timeout:
            events = self.core.lost_states(self.stamp(), silence)
            self.send(self.core.hold(self.angles))
            self.publish_events(events)

    def report_fates(self) -> None:
        """The closing line: every id's counted fate and the late set-points (stderr: /rosout may be gone
        after a signal)."""
        sys.stderr.write(f"executor_node: {self.core.fates()}; {self.gaps.summary()}\n")


def main(args: list[str] | None = None) -> int:
    """Run executor_node until Ctrl-C / SIGTERM (exit 0), 2 with one line when it cannot start."""
    return node_runner.run_node(ExecutorNode, "executor_node", args, wind_down=ExecutorNode.report_fates)


if __name__ == "__main__":   # `python -m snake_sim_node.ros.executor_node`: what `ros2 run snake_atomic executor_node` starts
    sys.exit(main())
