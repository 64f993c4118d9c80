"""sim_node: the PyBullet world (snake_sim_node.core.world) stepped at the control rate, paced to real time or
free-running; owns /clock; publishes joint states, body poses, body markers, the terrain markers (once,
latched) and the robot description; follows joint_commands like ros2_control's joint_trajectory_controller;
serves the simulator-clone snapshot.

Topics, services and QoS: snake_ros/graph_names.py and docs/ros_graph.md."""
from __future__ import annotations

import sys

from snake_ros import shutdown

# First, before the imports below (rclpy, PyBullet: seconds): run as the node itself (its console script,
# `ros2 run`), a Ctrl-C or SIGTERM during them sets the stop flag, and the node exits 0 before it starts.
shutdown.install_if_entry(__name__, "sim_node")

import json
import threading
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from snake_ros import graph_names, messages, node_runner, parameters
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray
from geometry_msgs.msg import PoseArray
from snake_sim_node.core.clone import snapshot
from snake_sim_node.core.limits import make_feasible
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.gaps import GapNoise, RealityGap
from snake_sim_node.core.trajectory import MAX_POINTS, Trajectory, TrajectoryError, TrajectoryFollower, validate
from snake_sim_node.core.world import PhysicsBlowup, World


class SimNode(Node):
    """The simulator as a ROS 2 node."""

    def __init__(self, **kwargs) -> None:
        super().__init__("sim_node", namespace=graph_names.NAMESPACE, **kwargs)
        # Defaults, ranges, read-only flags: config/snake_params.yaml and its schema (the one source).
        parameters.declare_parameters(self, "sim_node")
        p = self.get_parameter
        terrain, seed = p("terrain").value, p("seed").value
        self.spec = WorldSpec.load(terrain, seed, p("config_dir").value or None)   # ConfigError: reported by main()
        self.world = World(self.spec)
        self.robot = self.spec.robot
        self.names = self.robot.joint_names
        self.control_rate = self.spec.physics.control_rate
        self.dt = 1.0 / self.control_rate
        self.late_commands = 0   # trajectories that arrived after their start stamp (their first set-points missed)
        self.rtf = float(p("real_time_factor").value)
        self.pause_lease = float(p("pause_lease").value)
        self.pause_until = 0.0       # monotonic time the current pause expires
        # A robot that is not the model (`snake traverse --gap`, config/reality_gaps.yaml): each trajectory
        # reaches the robot late, the published measurements are noisy; the state (sim/snapshot) stays exact.
        self.gap = GapNoise(RealityGap("sim_node", latency_ticks=tuple(int(v) for v in p("command_latency_ticks").value),
                                       joint_noise=float(p("joint_state_noise").value),
                                       pose_noise=float(p("body_pose_noise").value), seed=int(p("gap_seed").value)))
        self.delayed: list[tuple[int, Trajectory]] = []   # (the tick it arrives, trajectory): the command latency
        self.delayed_commands = 0

        def every(rate: float) -> int:   # publish every n ticks (0 = never)
            return 0 if rate <= 0 else max(1, int(round(self.control_rate / rate)))
        self.js_every, self.pose_every = every(p("joint_state_rate").value), every(p("body_pose_rate").value)
        self.marker_every = every(p("marker_rate").value)
        self.follower = TrajectoryFollower(self.robot.joint_count)
        self.clock_base = 0.0        # /clock never goes back: episode time plus the time of earlier episodes
        self.ticks = 0
        self.resetting = False
        self.blowups = 0
        self._poses_msg: PoseArray | None = None     # re-used messages (constructors are slow)
        self._markers_msg: MarkerArray | None = None
        self._js_msg: JointState | None = None
        self._clock_msg = Clock()
        self.lock = threading.Lock()   # the world: ticks on the main thread, callbacks on the spinner

        self.clock_pub = self.create_publisher(Clock, "/clock", graph_names.QOS["/clock"])
        self.js_pub = self.create_publisher(JointState, "joint_states", graph_names.QOS["joint_states"])
        self.pose_pub = self.create_publisher(PoseArray, "body_poses", graph_names.QOS["body_poses"])
        self.marker_pub = self.create_publisher(MarkerArray, "markers", graph_names.QOS["markers"])
        self.terrain_pub = self.create_publisher(MarkerArray, "terrain_markers", graph_names.QOS["terrain_markers"])
        self.description_pub = self.create_publisher(String, "robot_description", graph_names.QOS["robot_description"])
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", graph_names.QOS["/diagnostics"])
        # Raw: the size is checked before rclpy builds a Python object per point (1,000,000 points cost ~50 s
        # and 1 GB, stalling the loop through the GIL); a command is deserialised only when it can be valid.
        self.create_subscription(JointTrajectory, "joint_commands", self.on_command_bytes, graph_names.QOS["joint_commands"],
                                 raw=True)
        self.create_service(Trigger, "sim/snapshot", self.on_snapshot)
        self.create_service(Trigger, "sim/reset", self.on_reset)
        self.create_service(SetBool, "sim/pause", self.on_pause)
        self.paused = False

        self.description_pub.publish(String(data=self.robot.to_urdf()))
        self.terrain_pub.publish(messages.terrain_markers(self.spec.terrain, 0.0))
        self.publish_state(force=True)
        self.get_logger().info(f"terrain {terrain} (seed {seed}), {self.control_rate:g} Hz control, "
                               f"real_time_factor {self.rtf:g}" + self.gap_text())

    def gap_text(self) -> str:
        """The reality gap this robot runs, for the log ('' when none)."""
        gap = self.gap.gap
        parts = ([f"commands {gap.latency_ticks[0]}-{gap.latency_ticks[1]} control ticks late"] if gap.has_latency else []) + \
                ([f"measurement noise {gap.joint_noise:g} rad, {gap.pose_noise:g} m"] if gap.has_noise else [])
        return f"; reality gap: {', '.join(parts)} (seed {gap.seed})" if parts else ""

    # --- time ---------------------------------------------------------------------------------------
    @property
    def now(self) -> float:
        """Clock time (s) of the current state."""
        return self.clock_base + self.world.sim_time

    # --- callbacks ----------------------------------------------------------------------------------
    def on_command_bytes(self, data: bytes) -> None:
        """Raw joint_commands: refuse an oversized message before decoding, else on_command."""
        if len(data) > graph_names.MAX_COMMAND_BYTES:
            self.get_logger().warning(f"joint_commands rejected before decoding, keeping the previous command: "
                                      f"{len(data)} bytes exceed the limit of {graph_names.MAX_COMMAND_BYTES} bytes",
                                      throttle_duration_sec=1.0)
            return
        self.on_command(deserialize_message(data, JointTrajectory))

    def on_command(self, msg: JointTrajectory) -> None:
        """A joint trajectory: validated, then followed from its start (a bad one is logged and the previous kept)."""
        if len(msg.points) > MAX_POINTS:   # before converting every point
            self.get_logger().warning(f"joint_commands rejected, keeping the previous command: {len(msg.points)} "
                                      f"points exceed the limit of {MAX_POINTS}")
            return
        names, times, positions, velocities, start = messages.trajectory_fields(msg)
        try:
            trajectory = validate(names, times, positions, velocities, self.robot, start,
                                  accelerations=[p.accelerations for p in msg.points],
                                  efforts=[p.effort for p in msg.points])
        except TrajectoryError as exc:
            self.get_logger().warning(f"joint_commands rejected, keeping the previous command: {exc}")
            return
        delay = self.gap.latency()
        with self.lock:
            if delay or self.delayed:   # the robot gets it `delay` ticks from now (tick() applies it), in order
                self.delayed.append((max(self.ticks + delay, self.delayed[-1][0] if self.delayed else 0), trajectory))
                self.delayed_commands += 1
                return
            self.follow(trajectory)

    def follow(self, trajectory: Trajectory) -> None:
        """The robot follows `trajectory` from now (the world lock held); one that arrived after its start stamp
        skips the set-points before now, holding the previous target (a late command, counted and logged)."""
        self.follower.replace(trajectory, self.world.targets, self.now)
        late = self.now - trajectory.start if trajectory.start is not None else 0.0
        if late > 0.5 * self.dt:   # stamped in the past: the ticks since its start held the previous target
            self.late_commands += 1
            self.publish_diagnostic(DiagnosticStatus.WARN, f"joint_commands arrived {late:.4f} s late",
                                    event=graph_names.SIM_LATE_EVENT, late_commands=str(self.late_commands),
                                    late_s=f"{late:.4f}")
            self.get_logger().warning(f"joint_commands arrived {late:.4f} s ({late * self.control_rate:.0f} control "
                                      f"tick(s)) after their start stamp: those set-points were skipped "
                                      f"({self.late_commands} late so far)", throttle_duration_sec=1.0)

    def on_snapshot(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """sim/snapshot: the world's state as JSON in the response message (refused while resetting)."""
        if self.resetting:
            response.success, response.message = False, "the simulator is resetting; ask again"
            return response
        try:
            with self.lock:
                state = snapshot(self.world)
            response.message = json.dumps(state, allow_nan=False)
            response.success = True
        except (ValueError, OSError) as exc:   # a non-finite state cannot be a snapshot
            response.success, response.message = False, f"snapshot failed: {exc}"
        return response

    def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """sim/reset: back to the episode start, the clock running on."""
        with self.lock:
            self.reset("requested on sim/reset")
        response.success, response.message = True, f"reset to the episode start at clock {self.now:.3f} s"
        return response

    def on_pause(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        """Stop (true) or resume (false) stepping: a planner searching from a snapshot keeps the world as it
        was. While paused the frozen state is re-published (same stamp) so that listeners know it is alive.
        A pause is a lease of `pause_lease` s, renewed by calling pause(true) again: if its client dies, it ends."""
        with self.lock:
            self.paused = bool(request.data)
            self.pause_until = time.monotonic() + self.pause_lease
        response.success = True
        response.message = (f"paused at clock {self.now:.3f} s for {self.pause_lease:g} s unless renewed" if self.paused
                            else f"running at clock {self.now:.3f} s")
        return response

    def reset(self, why: str) -> None:
        """Reset the world (announced on diagnostics first), the clock running on; `why` is logged."""
        self.resetting = True
        # Said before the first state of the new episode: whoever was executing on the old one (the executor)
        # reports its work as interrupted, not done.
        self.publish_diagnostic(DiagnosticStatus.WARN, f"world reset ({why})", event="reset")
        try:
            # One tick later than the last state: a stamp names one state, and the clock never goes back.
            self.clock_base += self.world.sim_time + self.dt
            self.follower.cancel()
            self.delayed.clear()   # commands still on their way belonged to the old episode
            self.world.reset()
            self.publish_state(force=True)
        finally:
            self.resetting = False
        self.get_logger().info(f"reset ({why})")

    # --- stepping -----------------------------------------------------------------------------------
    def tick(self) -> None:
        """One control tick: the command for the tick's end time, the physics, health, then publish."""
        while self.delayed and self.delayed[0][0] <= self.ticks:   # commands whose latency is over, in order
            self.follow(self.delayed.pop(0)[1])
        end = self.now + self.dt
        targets = make_feasible(self.follower.targets(self.world.targets, end), self.robot)   # the final guard
        self.world.tick(targets)
        self.ticks += 1
        try:
            poses = self.world.check_health()
        except PhysicsBlowup as exc:
            self.on_blowup(str(exc))
            return
        self.publish_state(poses=poses)

    def publish_diagnostic(self, level: bytes, message: str, **values: str) -> None:
        """Publish one status of the simulator on /diagnostics (extra key-values from `values`)."""
        diag = DiagnosticArray()
        diag.header.stamp = messages.to_time(self.now)
        diag.status = [DiagnosticStatus(level=level, name=graph_names.SIM_DIAGNOSTIC_NAME, message=message, hardware_id="pybullet",
                                        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])]
        self.diag_pub.publish(diag)

    def on_blowup(self, reason: str) -> None:
        """A physics blow-up: count it, report it on /diagnostics and reset the world."""
        self.blowups += 1
        self.get_logger().error(f"physics blow-up ({reason}): resetting the world")
        diag = DiagnosticArray()
        diag.header.stamp = messages.to_time(self.now)
        diag.status = [DiagnosticStatus(level=DiagnosticStatus.ERROR, name="snake/sim_node", message=f"physics blow-up: {reason}; world reset",
                                        hardware_id="pybullet", values=[KeyValue(key="blowups", value=str(self.blowups))])]
        self.diag_pub.publish(diag)
        self.reset("physics blow-up")

    def publish_state(self, force: bool = False, poses: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """/clock, and what is due this tick (or everything, `force`); `poses`: the body poses of this state
        if already read (check_health's), so that a tick reads the simulator once."""
        stamp = self.now
        self._clock_msg.clock = messages.to_time(stamp)
        self.clock_pub.publish(self._clock_msg)
        n = self.ticks
        if force or (self.js_every and n % self.js_every == 0):
            q, v = self.world.joint_state()
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):   # never publish NaN
                self.on_blowup("non-finite joint state")
                return
            self._js_msg = messages.joint_state(self.names, self.gap.joint_angles(q), v, stamp, self._js_msg)
            self.js_pub.publish(self._js_msg)
        want_pose = force or (self.pose_every and n % self.pose_every == 0)
        want_markers = force or (self.marker_every and n % self.marker_every == 0)
        if want_pose or want_markers:
            positions, quats = self.world.body_poses() if poses is None else poses   # finite: check_health passed
            if want_pose:
                self._poses_msg = messages.pose_array(self.gap.positions(positions), quats, stamp, self._poses_msg)
                self.pose_pub.publish(self._poses_msg)
            if want_markers:
                self._markers_msg = messages.body_markers(positions, quats, self.robot.body_length,
                                                    self.robot.body_half_width, stamp, self._markers_msg,
                                                    self.robot.body_shape)
                self.marker_pub.publish(self._markers_msg)

    def run(self) -> None:
        """Step until shutdown: paced (sleep to each tick's wall time) or free-running (no waiting). Callbacks
        are served by a second thread blocked in rcl's wait (no cost while idle), under the world lock:
        a spin_once(timeout 0) between ticks cost as much as the physics (bench/graph.py)."""
        stop = threading.Event()
        executor = SingleThreadedExecutor()
        executor.add_node(self)

        def spin() -> None:
            while not stop.is_set() and rclpy.ok():
                try:
                    executor.spin_once(timeout_sec=0.05)
                except (ExternalShutdownException, RuntimeError):
                    if not rclpy.ok():   # shut down while waiting
                        return
                    raise
        spinner = threading.Thread(target=spin, name="sim_node_callbacks", daemon=True)
        spinner.start()
        period = self.dt / self.rtf if self.rtf > 0 else 0.0
        next_tick = time.monotonic()
        try:
            while rclpy.ok() and not shutdown.requested():   # SIGINT / SIGTERM: this loop's end, then main()'s clean-up
                if period:
                    wait = next_tick - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)
                    next_tick += period
                    if time.monotonic() - next_tick > 0.25:   # fell far behind (machine busy): do not burst
                        next_tick = time.monotonic()
                with self.lock:
                    if self.paused and time.monotonic() > self.pause_until:
                        self.paused = False
                        self.get_logger().warning(f"sim/pause lease expired (not renewed within {self.pause_lease:g} s; "
                                                  "did the pausing client die?): running again")
                    paused = self.paused
                    if not paused:
                        self.tick()
                if paused:   # heartbeat of the frozen state (same stamp), ~10 Hz of wall time
                    time.sleep(0.1)
                    with self.lock:
                        self.publish_state(force=True)
                    next_tick = time.monotonic()
        finally:
            stop.set()
            spinner.join(timeout=2.0)
            executor.shutdown(timeout_sec=0)

    def destroy_node(self) -> None:
        """Close the PyBullet world, then destroy the node."""
        self.world.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run sim_node until Ctrl-C / SIGTERM (exit 0), 2 with one line when it cannot start."""
    return node_runner.run_node(SimNode, "sim_node", args, run=SimNode.run)


if __name__ == "__main__":   # `python -m snake_sim_node.ros.sim_node`: what `ros2 run snake_atomic sim_node` starts
    sys.exit(main())
