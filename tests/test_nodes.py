"""The ROS 2 graph across real processes over real DDS (a fresh domain, localhost-only discovery per test):
sim_node, executor_node, planner_node and `snake launch`, observed by a probe node in the test process."""

from __future__ import annotations

import json
import subprocess
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from conftest import REPO, Processes, wait_for  # noqa: E402
from tools.probe import Probe  # noqa: E402
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Int32, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from snake_ros import graph_names, messages  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from snake_sim_node.core.clone import world_from_snapshot  # noqa: E402
from snake_sim_node.core.expansion import expand  # noqa: E402


pytestmark = pytest.mark.timeout(180)


START = 60.0   # s: bound on a node process coming up on a busy 2-core machine


def snapshot(probe: Probe) -> dict:
    answer = probe.call("sim/snapshot", Trigger, timeout=START)
    assert answer.success, answer.message
    return json.loads(answer.message)


def events(probe: Probe, kind: str) -> list[dict]:
    return [s for s in probe.statuses() if s["event"] == kind]


def stop_ok(proc: subprocess.Popen) -> str:
    """Ctrl-C the process; it must exit 0. Returns its stderr."""
    code = Processes.stop(proc)
    err = proc.stderr.read()
    assert code == 0, err[-2000:]
    return err


@pytest.mark.parametrize("mode", ["trajectory", "stream"])
def test_an_action_moves_the_joints_as_the_expansion_says_and_ends_done(processes, probe, mode):
    # Paced, at half real time: the stream mode needs a paced sim, and 33 ms per tick leave each set-point
    # time to arrive on a busy 2-core machine.
    sim = processes.snake("sim_node", "--ros-args", "-p", "real_time_factor:=0.5")
    executor = processes.snake("executor_node", "--ros-args", "-p", f"mode:={mode}")
    probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
    probe.subscribe("action_status", String, graph_names.QOS["action_status"])
    before = snapshot(probe)
    probe.publish("atomic_action", Int32(data=-1), graph_names.QOS["atomic_action"])
    probe.wait_for_subscriber("atomic_action", START)
    probe.wait_for_publisher("action_status", START)   # the rejections come at once: be matched before
    for action_id in (3, -1, 35, 1000):
        probe.publish("atomic_action", Int32(data=action_id), graph_names.QOS["atomic_action"])
    done = wait_for(lambda: events(probe, "done"), 30, message="done")[0]
    rejected = events(probe, "rejected")
    assert {e["id"] for e in rejected} == {-1, 35, 1000}   # the first -1 may go before discovery matched
    assert all("ids are 0..34" in e["reason"] for e in rejected)
    started = events(probe, "started")[0]
    assert started["id"] == done["id"] == 3 and done["name"] == "head_turn_left"
    assert done["stamp"] == pytest.approx(started["stamp"] + 0.5, abs=1e-6)   # 30 ticks of sim time

    # The expansion from the joint state it started from is what the simulator was commanded ...
    by_stamp = {round(messages.from_time(m.header.stamp), 6): m for m in probe.received("joint_states")}
    q_start = messages.joint_state_positions(by_stamp[round(started["stamp"], 6)], before["observed"]["joint_names"])
    world = world_from_snapshot(before)
    rows = expand(q_start, world.spec.actions[3], world.robot, world.spec.actions, 60.0)
    after = snapshot(probe)
    assert np.allclose(after["state"]["targets"], rows[-1], atol=1e-9)
    # ... and the joints moved there: joint_1_yaw by -0.5 rad, as a clone running the action says.
    q_done = messages.joint_state_positions(by_stamp[round(done["stamp"], 6)], world.robot.joint_names)
    world.hold(started["stamp"] - before["state"]["sim_time"])
    world.run_action(3)
    yaw = world.robot.joint_names.index("joint_1_yaw")
    assert q_done[yaw] - q_start[yaw] == pytest.approx(-0.5, abs=0.05)
    assert np.allclose(q_done, world.joint_angles(), atol=0.05)   # a set-point a tick late lags a little
    world.close()

    # The simulator dies: the executor stops, holds and says so.
    stop_ok(sim)
    halted = wait_for(lambda: events(probe, "halted"), 10, message="halted")[0]
    assert "joint_states" in halted["reason"]
    stop_ok(executor)


def test_states_flow_at_the_configured_rate_and_latched_topics_reach_a_late_subscriber(processes, probe):
    sim = processes.snake("sim_node", "--ros-args", "-p", "body_pose_rate:=30.0", "-p", "terrain:=rubble", "-p", "seed:=3")
    probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
    probe.subscribe("body_poses", PoseArray, graph_names.QOS["body_poses"])
    probe.subscribe("/clock", Clock, graph_names.QOS["/clock"])
    wait_for(lambda: len(probe.received("body_poses")) > 5, START, message="body poses")
    t0, n_js, n_bp = time.monotonic(), len(probe.received("joint_states")), len(probe.received("body_poses"))
    time.sleep(3.0)
    wall = time.monotonic() - t0
    js, bp = probe.received("joint_states"), probe.received("body_poses")
    assert (len(js) - n_js) / wall == pytest.approx(60.0, rel=0.2)   # paced: 60 Hz of sim time = wall time
    assert (len(bp) - n_bp) / wall == pytest.approx(30.0, rel=0.2)
    # Every tick, none lost (reliable), in the 3 s window once the subscription is up: in the first moments of a
    # subscription on a loaded machine a stalled reader lost 6 states (0.1 s) to the keep-last-10 history (run 2 of
    # 5 beside a scoreboard run).
    stamps = np.array([messages.from_time(m.header.stamp) for m in js[max(n_js - 1, 0):]])
    assert np.allclose(np.diff(stamps), 1 / 60, atol=1e-6)
    assert np.allclose(np.diff([messages.from_time(m.header.stamp) for m in bp[max(n_bp - 1, 0):]]), 1 / 30, atol=1e-6)
    m = js[-1]
    assert len(m.name) == len(m.position) == len(m.velocity) == 18 and np.all(np.isfinite(m.position))
    assert bp[-1].header.frame_id == "world" and len(bp[-1].poses) == 10
    assert probe.received("/clock")

    # The terrain has its own latched topic with one publisher (the sim node), offered transient local.
    offered = wait_for(lambda: probe.node.get_publishers_info_by_topic("/snake/terrain_markers"), 10,
                       message="a terrain_markers publisher")
    assert [i.node_name for i in offered] == ["sim_node"]
    assert offered[0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert offered[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE
    assert [i.node_name for i in probe.node.get_publishers_info_by_topic("/snake/markers")] == ["sim_node"]
    # A subscriber that joins now (seconds after the one-off publication) still gets the URDF and the
    # terrain (transient local), with the default subscriber QoS of each topic.
    probe.subscribe("robot_description", String, graph_names.QOS["robot_description"])
    probe.subscribe("terrain_markers", MarkerArray, graph_names.QOS["terrain_markers"])
    probe.subscribe("markers", MarkerArray, graph_names.QOS["markers"])
    urdf = wait_for(lambda: probe.received("robot_description"), 10, message="robot_description")[0].data
    assert "<robot" in urdf and "joint_9_yaw" in urdf
    terrain = wait_for(lambda: probe.received("terrain_markers"), 10, message="terrain markers")
    assert len(terrain) == 1                                      # published once
    rocks = snapshot(probe)["spec"]["terrain"]["rocks"]
    assert len(terrain[0].markers) == 1 + len(rocks) > 1          # the ground and every rock
    assert {m.ns for m in terrain[0].markers} == {"terrain"}
    assert {m.header.frame_id for m in terrain[0].markers} == {"world"}
    # /snake/markers: the snake bodies only, the 10 of them in every message, never the terrain.
    bodies = wait_for(lambda: probe.received("markers")[2:], 10, message="body markers")
    for array in bodies:
        assert [m.ns for m in array.markers] == ["bodies"] * 10
        assert [m.id for m in array.markers] == list(range(10))
    time.sleep(0.5)
    assert len(probe.received("terrain_markers")) == 1            # nothing more on the terrain topic
    stop_ok(sim)


@pytest.mark.reliability("topic: joint_commands", "malformed trajectories over DDS: logged, dropped, previous command kept")
def test_malformed_trajectories_are_rejected_and_the_sim_keeps_its_command(processes, probe):
    sim = processes.snake("sim_node", "--ros-args", "-p", "real_time_factor:=0.0")
    probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
    wait_for(lambda: probe.received("joint_states"), START, message="joint states")
    names = ["joint_1_pitch", "joint_2_pitch"]
    good = messages.joint_trajectory(names, np.array([[0.2, -0.1]]), np.zeros(1), None)
    probe.publish("joint_commands", good, graph_names.QOS["joint_commands"])
    probe.wait_for_subscriber("joint_commands")
    probe.publish("joint_commands", good, graph_names.QOS["joint_commands"])
    wait_for(lambda: snapshot(probe)["state"]["targets"][0] == pytest.approx(0.2), 10, message="set-point applied")
    bad = []
    wrong = messages.joint_trajectory(["joint_1_pitch", "tail_wag"], np.array([[0.1, 0.1]]), np.zeros(1), None)
    bad.append(wrong)
    bad.append(messages.joint_trajectory(names, np.array([[np.nan, 0.1]]), np.zeros(1), None))
    unequal = messages.joint_trajectory(names, np.array([[0.1, 0.1]]), np.zeros(1), None)
    unequal.points[0].positions = [0.1]
    bad.append(unequal)
    bad.append(messages.joint_trajectory(names, np.array([[3.0, 0.1]]), np.zeros(1), None))
    bad.append(messages.joint_trajectory(names, np.array([[0.1, 0.1], [0.0, 0.0]]), np.array([0.2, 0.1]), None))
    for msg in bad:
        probe.publish("joint_commands", msg, graph_names.QOS["joint_commands"])
    time.sleep(1.0)
    state = snapshot(probe)
    assert state["state"]["targets"][0] == pytest.approx(0.2) and state["state"]["targets"][2] == pytest.approx(-0.1)
    n = len(probe.received("joint_states"))
    wait_for(lambda: len(probe.received("joint_states")) > n + 10, 10, message="sim still running")
    # sim/reset: back to the episode start; /clock and the stamps keep running forward.
    # sim/pause freezes it (free-running, it would be seconds further by the time a snapshot answers).
    from std_srvs.srv import SetBool
    assert probe.call("sim/pause", SetBool, request=SetBool.Request(data=True)).success
    clock_before = messages.from_time(probe.received("joint_states")[-1].header.stamp)
    assert probe.call("sim/reset", Trigger).success
    state = snapshot(probe)
    assert state["state"]["sim_time"] == 0.0 and not any(state["state"]["targets"])
    assert probe.call("sim/pause", SetBool, request=SetBool.Request(data=False)).success
    n = len(probe.received("joint_states"))
    wait_for(lambda: len(probe.received("joint_states")) > n + 5, 10, message="states after the reset")
    stamps = [messages.from_time(m.header.stamp) for m in probe.received("joint_states")]
    # (while paused, the frozen state is re-published with its own stamp: equal, never earlier)
    assert stamps[-1] > clock_before and np.all(np.diff(stamps) >= 0)
    err = stop_ok(sim)
    for reason in ("unknown joint name", "non-finite", "1 positions for 2 joints", "beyond the joint limit", "strictly increasing"):
        assert reason in err, reason


@pytest.mark.reliability("fault: physics blow-up", "forced blow-up: error log, /diagnostics ERROR, reset, no NaN published")
def test_a_physics_blow_up_is_reported_reset_and_the_sim_goes_on(processes, probe, tmp_path):
    """A world whose bodies move faster than the configured bound has blown up: here the bound is set
    so low that a head turn trips it, on the real simulator."""
    from diagnostic_msgs.msg import DiagnosticArray

    for f in (REPO / "config").glob("*.yaml"):
        (tmp_path / f.name).write_text(f.read_text())
    physics = tmp_path / "physics.yaml"
    physics.write_text(physics.read_text().replace("max_speed: 20.0", "max_speed: 0.05"))
    sim = processes.snake("sim_node", "--ros-args", "-p", f"config_dir:={tmp_path}")
    probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
    probe.subscribe("/diagnostics", DiagnosticArray, graph_names.QOS["/diagnostics"])
    wait_for(lambda: probe.received("joint_states"), START, message="joint states")
    turn = messages.joint_trajectory(["joint_1_yaw", "joint_2_yaw"], np.array([[-1.0, -1.0]]), np.zeros(1), None)
    probe.publish("joint_commands", turn, graph_names.QOS["joint_commands"])
    probe.wait_for_subscriber("joint_commands")
    probe.publish("joint_commands", turn, graph_names.QOS["joint_commands"])
    diag = wait_for(lambda: probe.received("/diagnostics"), 20, message="a blow-up diagnostic")[0].status[0]
    assert diag.level == diag.ERROR and "blow-up" in diag.message
    n = len(probe.received("joint_states"))
    wait_for(lambda: len(probe.received("joint_states")) > n + 20, 10, message="states after the reset")
    assert all(np.all(np.isfinite(m.position)) for m in probe.received("joint_states"))
    state = snapshot(probe)
    assert not any(state["state"]["targets"])          # back at the episode start, the command dropped
    assert "physics blow-up" in stop_ok(sim)


@pytest.mark.reliability("reality gap", "sim_node as a robot that is not the model: each command reaches it 3 control ticks "
                                        "late (its first set-points missed, logged as late), its published joint angles "
                                        "and body positions noisy with the configured sigma, its state exact")
def test_sim_node_runs_a_reality_gap_late_commands_and_noisy_measurements(processes, probe):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    sim = processes.snake("sim_node", "--ros-args", "-p", "command_latency_ticks:=[3, 3]", "-p", "joint_state_noise:=0.01",
                          "-p", "body_pose_noise:=0.005", "-p", "gap_seed:=7")
    probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
    probe.subscribe("body_poses", PoseArray, graph_names.QOS["body_poses"])
    probe.subscribe("/diagnostics", DiagnosticArray, graph_names.QOS["/diagnostics"])
    wait_for(lambda: len(probe.received("joint_states")) > 90 and len(probe.received("body_poses")) > 90, START,
             message="joint states and body poses")
    exact = snapshot(probe)["observed"]
    # At rest on flat ground (a relaxed snake lies still: 0.3 mm): the spread of the measurements is the noise.
    q = np.array([m.position for m in probe.received("joint_states")[-90:]])
    xyz = np.array([[[p.position.x, p.position.y, p.position.z] for p in m.poses] for m in probe.received("body_poses")[-90:]])
    assert 0.008 < float(np.std(q - q.mean(axis=0))) < 0.012
    assert 0.004 < float(np.std(xyz - xyz.mean(axis=0))) < 0.006
    assert np.abs(q.mean(axis=0) - np.array(exact["joint_angles"])).max() < 0.005   # the state itself is exact
    # Latency: paused, a trajectory stamped at the frozen clock; once running it reaches the robot 3 ticks late.
    from std_srvs.srv import SetBool
    assert probe.call("sim/pause", SetBool, request=SetBool.Request(data=True)).success
    time.sleep(0.3)
    frozen = messages.from_time(probe.received("joint_states")[-1].header.stamp)
    command = messages.joint_trajectory(["joint_1_pitch"], np.array([[0.2]]), np.array([0.5]), frozen)
    probe.publish("joint_commands", command, graph_names.QOS["joint_commands"])   # (makes the publisher)
    probe.wait_for_subscriber("joint_commands")
    probe.publish("joint_commands", command, graph_names.QOS["joint_commands"])
    time.sleep(0.5)
    assert probe.call("sim/pause", SetBool, request=SetBool.Request(data=False)).success
    wait_for(lambda: snapshot(probe)["state"]["targets"][0] > 0.1, 10, message="the late command followed")
    # ... and counted on /diagnostics (what `snake traverse` reads back from the bag): each late command with the
    # count so far (the command was published twice above, the first one maybe before the subscription matched)
    late = wait_for(lambda: [s for m in probe.received("/diagnostics") for s in m.status
                             if {kv.key: kv.value for kv in s.values}.get("event") == graph_names.SIM_LATE_EVENT],
                    10, message="the late command's diagnostic")
    assert len(late) in (1, 2) and all(s.name == graph_names.SIM_DIAGNOSTIC_NAME and s.level == DiagnosticStatus.WARN for s in late)
    assert [{kv.key: kv.value for kv in s.values} for s in late] == [
        {"event": "late_command", "late_commands": str(n + 1), "late_s": "0.0500"} for n in range(len(late))]
    err = stop_ok(sim)
    assert "reality gap: commands 3-3 control ticks late, measurement noise 0.01 rad, 0.005 m (seed 7)" in err, err[-2000:]
    assert "joint_commands arrived 0.0500 s (3 control tick(s)) after their start stamp" in err, err[-2000:]
