"""What the sim, executor and planner nodes do with bad input at start-up and at run time: bad parameters
(exit 2, one line), bad topics and ill-timed service calls (refused, nothing changed), oversize commands."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import time

import pytest
import numpy as np

rclpy = pytest.importorskip("rclpy")

from conftest import REPO, fresh_ros_env, plan_once, run_snake, wait_for  # noqa: E402
from tools.probe import Probe  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
from std_msgs.msg import Int32, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from snake_ros import graph_names, messages  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402


pytestmark = pytest.mark.timeout(300)


START = 90.0


# --- oversize JointTrajectory (item 6) --------------------------------------------------------------------
def _rss_mb(pid: int) -> float:
    for line in open(f"/proc/{pid}/status").read().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return 0.0


# --- bounded JSON / YAML at every entry point (item 4) ----------------------------------------------------
DEEP_YAML = "[" * 100_000                                          # yaml recursed: RecursionError traceback


DEEP_BLOCK_YAML = "a:\n" + "".join(" " * (i + 1) + "- \n" for i in range(3000))


# --- node parameter files (item 9) ------------------------------------------------------------------------
@pytest.mark.reliability("node start-up", "--params file that is not valid YAML: one line on stderr, exit 2, no traceback")
@pytest.mark.parametrize("node", ["sim_node", "executor_node", "planner_node"])
def test_node_params_file_not_yaml_is_one_line(tmp_path, ros_env, node):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/snake/sim_node:\n  ros__parameters: [unclosed\n  : : :\n")
    result = run_snake(node, "--params", str(bad), timeout=120, env=ros_env)
    assert result.returncode == 2, result.stderr[-2000:]
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip() and not line.startswith("pybullet build")]
    assert len(lines) == 1 and f"{node}: error: parameter file {bad} is not valid YAML (line" in lines[0], result.stderr


@pytest.mark.reliability("topics: huge command", "a 200,000-point JointTrajectory: refused before it is decoded (a log "
                                                 "line with the size), joint_states gaps < 1 s, sim RSS + < 150 MB")
def test_oversize_trajectory_refused_before_decoding(processes, ros_env):
    import numpy as np
    from tools.probe import Probe

    from snake_ros import graph_names, messages
    from sensor_msgs.msg import JointState

    sim = processes.snake("sim_node")
    probe = Probe(ros_env)
    try:
        probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
        wait_for(lambda: len(probe.received("joint_states")) > 30, START, message="joint_states")
        names = [f"joint_{i}_{a}" for i in range(1, 10) for a in ("pitch", "yaw")]
        n = 200_000
        huge = messages.joint_trajectory(names, np.zeros((n, 18)), np.arange(1, n + 1) / 60.0, None)
        rss_before = _rss_mb(sim.pid)
        probe.publish("joint_commands", huge, graph_names.QOS["joint_commands"])
        t0 = time.monotonic()
        time.sleep(8.0)
        rss_after = _rss_mb(sim.pid)
        times = [t for t, _ in probe.timed("joint_states") if t > t0 - 0.5]
        gaps = np.diff(times)
        assert len(times) > 100 and gaps.max() < 1.0, f"joint_states gap {gaps.max():.2f} s after the huge command"
        assert rss_after - rss_before < 150, f"sim RSS {rss_before:.0f} -> {rss_after:.0f} MB"
    finally:
        probe.close()
    os.kill(sim.pid, signal.SIGINT)
    assert sim.wait(timeout=30) == 0
    err = sim.stderr.read()
    assert "joint_commands rejected before decoding" in err and "exceed the limit of 2097152 bytes" in err, err[-2000:]


# --- sim/reset during an action and during a plan (item 13) -----------------------------------------------
@pytest.mark.reliability("services", "sim/reset while an action runs: it is reported dropped ('interrupted: the "
                                     "simulator reported world reset'), never done; a plan it interrupts ends failed "
                                     "with that reason")
def test_reset_during_an_action_is_reported_interrupted(processes, ros_env):
    from tools.probe import Probe
    from std_msgs.msg import Int32, String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    processes.snake("sim_node")
    processes.snake("executor_node")
    processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline", "-p", "search:=greedy",
                    "-p", "candidates:=[3,4]", "-p", "depth:=6", "-p", "receding_horizon:=true")
    probe = Probe(ros_env)
    try:
        probe.subscribe("action_status", String, graph_names.QOS["action_status"])
        probe.subscribe("plan", String, graph_names.QOS["plan"])
        probe.call("executor/stop", Trigger, timeout=START)
        probe.call("sim/reset", Trigger, timeout=START)
        probe.call("planner/cancel", Trigger, timeout=START)
        events = lambda: [json.loads(m.data) for m in probe.received("action_status")]   # noqa: E731
        # 1. an id sent by hand
        probe.publish("atomic_action", Int32(data=3), graph_names.QOS["atomic_action"])
        probe.wait_for_subscriber("atomic_action")
        probe.publish("atomic_action", Int32(data=3), graph_names.QOS["atomic_action"])
        wait_for(lambda: any(e["event"] == "started" for e in events()), 30, message="the action started")
        assert probe.call("sim/reset", Trigger, timeout=20).success
        end = wait_for(lambda: next((e for e in events() if e["event"] in ("done", "dropped")), None), 30,
                       message="the action's end")
        assert end["event"] == "dropped" and "world reset" in end["reason"], end
        time.sleep(2.0)
        assert not any(e["event"] == "done" for e in events()), events()   # every id sent ended dropped
        assert sum(e["event"] == "queued" for e in events()) == sum(e["event"] == "dropped" for e in events())
        # 2. a plan
        n = len(events())
        assert probe.call("planner/plan", Trigger, timeout=20).success
        wait_for(lambda: any(e["event"] == "started" for e in events()[n:]), 120, message="the plan's first action")
        assert probe.call("sim/reset", Trigger, timeout=20).success
        plans = lambda: [json.loads(m.data) for m in probe.received("plan")]   # noqa: E731
        final = wait_for(lambda: next((p for p in plans() if p["state"] in ("done", "failed", "cancelled")), None), 60,
                         message="the plan's end")
        assert final["state"] == "failed" and "world reset" in final["reason"], final
    finally:
        probe.close()


@pytest.mark.reliability("node start-up", "--params file or a config_dir YAML nested 100,000 deep (flow or block): one "
                                          "line naming the file, exit 2, no RecursionError traceback; snake launch "
                                          "refuses it before starting a node")
@pytest.mark.parametrize("node", ["sim_node", "executor_node", "planner_node", "recorder_node", "launch"])
def test_node_parameter_and_config_files_nested_deep_are_one_line(tmp_path, ros_env, node):
    deep = tmp_path / "deep.yaml"
    deep.write_text("/snake/sim_node:\n  ros__parameters:\n    terrain: " + DEEP_YAML)
    if node == "recorder_node":
        args = ["recorder_node", "--ros-args", "--params-file", str(deep)]
    elif node == "launch":
        args = ["launch", "--params", str(deep), "--bag", str(tmp_path / "bag")]
    else:
        args = [node, "--params", str(deep)]
    result = run_snake(*args, timeout=120, env=ros_env)
    assert result.returncode == 2, result.stderr[-2000:]
    lines = [line for line in result.stderr.splitlines() if line.strip() and not line.startswith("pybullet build")]
    assert "Traceback" not in result.stderr and len(lines) == 1, result.stderr[-2000:]
    assert f"parameter file {deep} nests more than 32 levels deep" in lines[0], lines
    assert not (tmp_path / "bag").exists()
    if node in ("sim_node", "executor_node"):   # a config_dir whose robot.yaml is a block-nesting bomb
        config = tmp_path / "config"
        shutil.copytree(REPO / "config", config)
        (config / "robot.yaml").write_text(DEEP_BLOCK_YAML)
        result = run_snake(node, "--ros-args", "-p", f"config_dir:={config}", timeout=120, env=ros_env)
        lines = [line for line in result.stderr.splitlines() if line.strip() and not line.startswith("pybullet build")]
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr[-2000:]
        assert len(lines) == 1 and "robot.yaml nests more than 32 levels deep" in lines[0], lines


def _value(v) -> ParameterValue:
    if isinstance(v, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
    if isinstance(v, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)


def set_param(probe: Probe, node: str, name: str, value):
    request = SetParameters.Request(parameters=[Parameter(name=name, value=_value(value))])
    return probe.call(f"{node}/set_parameters", SetParameters, timeout=START, request=request).results[0]


def get_param(probe: Probe, node: str, name: str):
    v = probe.call(f"{node}/get_parameters", GetParameters, timeout=START,
                   request=GetParameters.Request(names=[name])).values[0]
    return {1: v.bool_value, 2: v.integer_value, 3: v.double_value, 4: v.string_value}.get(v.type)


def planner_cmd(*extra: str) -> list[str]:
    return ["planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline", "-p", "search:=greedy",
            "-p", "depth:=1", "-p", "candidates:=[3,4]", "-p", "snapshot_timeout:=2.0", *extra]


def status_events(probe: Probe) -> list[dict]:
    out = []
    for m in probe.received("action_status"):
        try:
            out.append(json.loads(m.data))
        except ValueError:
            pass   # the garbage this test itself published
    return [e for e in out if isinstance(e, dict) and e.get("schema") == "snake_atomic/action_status@1"]


# --- start-up parameters ---------------------------------------------------------------------------------
@pytest.mark.reliability("parameters at start-up", "wrong type / out of range / a robot of 0 joints: one line naming it, exit 2")
@pytest.mark.parametrize("node, args, match", [
    ("planner_node", ["-p", "depth:=six"], "expecting type 'INTEGER'"),
    ("planner_node", ["-p", "depth:=0"], "depth out of range"),
    ("sim_node", ["-p", "pause_lease:=0.0"], "pause_lease out of range"),
    ("executor_node", ["-p", "joint_state_timeout:=soon"], "expecting type 'DOUBLE'"),
    ("sim_node", ["-p", "config_dir:={zero}"], "robot.yaml: joints.pairs: 0 is less than the minimum of 1"),
    ("executor_node", ["-p", "config_dir:={zero}"], "robot.yaml: joints.pairs: 0 is less than the minimum of 1"),
])
def test_bad_start_up_parameters_say_why_and_exit_2(tmp_path, node, args, match):
    zero = tmp_path / "config"
    shutil.copytree(REPO / "config", zero)
    robot = zero / "robot.yaml"
    robot.write_text(re.sub(r"pairs: 9", "pairs: 0", robot.read_text()))   # a robot with 0 joints
    args = [a.replace("{zero}", str(zero)) for a in args]
    out = run_snake(node, "--ros-args", *args, timeout=60, env=fresh_ros_env())
    assert out.returncode == 2, out.stderr[-2000:]
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith(f"{node}: error:") and match in last, last


@pytest.mark.reliability("parameters at run time",
                         "set_parameters read-only / out of range / wrong type: rejected with the reason, value unchanged, "
                         "node runs on; a bad search is refused at set time, and a good one set at run time plans")
def test_set_parameters_on_running_nodes_is_refused_with_a_reason(processes, probe):
    sim = processes.snake("sim_node")
    executor = processes.snake("executor_node")
    # (snapshot_timeout 20 s, not the 2 s of planner_cmd: beside a collection the planner once had not yet
    # discovered sim/pause 2 s into its plan)
    planner = processes.snake(*planner_cmd("-p", "snapshot_timeout:=20.0"))
    probe.subscribe("plan", String, graph_names.QOS["plan"])
    cases = [("sim_node", "real_time_factor", 5.0, "read-only"), ("executor_node", "queue_size", 5, "read-only"),
             ("planner_node", "depth", 0, "out of range"), ("planner_node", "depth", "six", "type"),
             ("planner_node", "snapshot_timeout", 1e9, "out of range"), ("planner_node", "workers", 4, "read-only")]
    for node, name, value, reason in cases:
        before = get_param(probe, node, name)
        result = set_param(probe, node, name, value)
        assert not result.successful and reason in result.reason.lower() + " " + result.reason, (node, name, result.reason)
        assert get_param(probe, node, name) == before
    # A bad search setting is refused at set time (issue 15 item 11), with the reason planner/plan would give.
    result = set_param(probe, "planner_node", "search", "teleport")
    assert not result.successful and "bad planner parameters" in result.reason and "teleport" in result.reason
    assert get_param(probe, "planner_node", "search") == "greedy"
    assert set_param(probe, "planner_node", "search", "greedy").successful
    plan = plan_once(probe)
    assert plan["state"] == "done" and len(plan["executed"]) == 1, plan["reason"]
    assert all(p.poll() is None for p in (sim, executor, planner))


@pytest.mark.reliability("topics and services: wrong type, huge, non-finite, bad JSON, wrong time",
                         "String on atomic_action never matches (no effect); 100,001-point / NaN trajectories rejected, "
                         "sim keeps its command, no NaN published; garbage action_status ignored by the planner; "
                         "stop / cancel while idle answered; snapshot during resets is whole or refused")
def test_bad_topics_and_ill_timed_services_change_nothing(processes, probe):
    sim = processes.snake("sim_node")
    executor = processes.snake("executor_node")
    planner = processes.snake(*planner_cmd())
    for topic, kind in (("joint_states", JointState), ("body_poses", PoseArray), ("action_status", String),
                        ("plan", String)):
        probe.subscribe(topic, kind, graph_names.QOS[topic])
    assert probe.call("sim/snapshot", Trigger, timeout=START).success

    # An id of the wrong type (from another participant: one cannot hold two types on one topic): DDS does
    # not match a String publisher with the executor's Int32 subscription, so the executor never sees it.
    other = Probe(processes.env, "wrong_type")
    try:
        wrong = other.node.create_publisher(String, "atomic_action", graph_names.QOS["atomic_action"])
        time.sleep(2.0)
        assert wrong.get_subscription_count() == 0
        for _ in range(20):
            wrong.publish(String(data="3"))
        time.sleep(0.5)
    finally:
        other.close()
    assert status_events(probe) == []
    right = probe.node.create_publisher(Int32, "atomic_action", graph_names.QOS["atomic_action"])
    wait_for(lambda: right.get_subscription_count() > 0, START, message="the executor's Int32 subscription")
    right.publish(Int32(data=3))
    wait_for(lambda: any(e["event"] == "done" and e["id"] == 3 for e in status_events(probe)), 30, message="id 3 done")

    # Huge and non-finite trajectories: rejected whole; the sim keeps stepping and never publishes NaN.
    names = [f"joint_{i}_{a}" for i in range(1, 10) for a in ("pitch", "yaw")]
    n = 100_001
    huge = messages.joint_trajectory(names, np.zeros((n, 18)), np.arange(1, n + 1) / 60.0, None)
    nan = np.zeros((30, 18))
    nan[17, 4] = np.nan
    bad = [huge, messages.joint_trajectory(names, nan, np.arange(1, 31) / 60.0, None),
           messages.joint_trajectory(names, np.full((1, 18), np.inf), np.zeros(1), None)]
    for msg in bad:
        probe.publish("joint_commands", msg, graph_names.QOS["joint_commands"])
    count = len(probe.received("joint_states"))
    wait_for(lambda: len(probe.received("joint_states")) > count + 120, 30, message="the sim stepping on")

    # Garbage where the planner reads JSON (action_status): ignored with a log line; the planner still plans.
    garbage = ["{not json", "x" * (4 * 1024 * 1024 + 10), '{"schema": "snake_atomic/action_status@2"}',
               '{"schema": "snake_atomic/action_status@1", "event": "done", "id": "three"}', "NaN"]
    for text in garbage:
        probe.publish("action_status", String(data=text), graph_names.QOS["action_status"])

    # Services at the wrong time.
    assert probe.call("planner/cancel", Trigger).message == "nothing to cancel"
    stop = probe.call("executor/stop", Trigger)
    assert stop.success and "0 action(s) dropped" in stop.message
    snap_client = probe.node.create_client(Trigger, "sim/snapshot")
    reset_client = probe.node.create_client(Trigger, "sim/reset")
    assert snap_client.wait_for_service(timeout_sec=10) and reset_client.wait_for_service(timeout_sec=10)
    import snake_msgs_json
    futures = []
    for _ in range(10):
        futures.append(("reset", reset_client.call_async(Trigger.Request())))
        futures.append(("snapshot", snap_client.call_async(Trigger.Request())))
    wait_for(lambda: all(f.done() for _, f in futures), 60, message="the snapshot / reset answers")
    whole = 0
    for kind, f in futures:
        answer = f.result()
        if kind == "snapshot" and answer.success:
            snake_msgs_json.decode(answer.message, "snapshot")   # whole, valid
            whole += 1
        elif kind == "snapshot":
            assert "resetting" in answer.message
        else:
            assert answer.success
    assert whole > 0
    plan = plan_once(probe)
    assert plan["state"] == "done", plan["reason"]

    assert all(p.poll() is None for p in (sim, executor, planner))
    for msg in probe.received("joint_states"):
        assert np.all(np.isfinite(np.asarray(msg.position))) and np.all(np.isfinite(np.asarray(msg.velocity)))
    for msg in probe.received("body_poses"):
        assert np.all(np.isfinite(messages.pose_array_positions(msg)))
    from conftest import Processes
    Processes.stop(sim)
    Processes.stop(planner)
    sim_err, planner_err = sim.stderr.read(), planner.stderr.read()
    # 100,001 points (16 MB serialized): refused by size before decoding (issue 15 item 6)
    assert "joint_commands rejected before decoding" in sim_err and "non-finite" in sim_err
    assert "action_status ignored" in planner_err


CASES = [   # (node, arguments after --ros-args, what the last line says)
    ("planner_node", ["-p", "search:=nonsense"], "parameter search: 'nonsense' is not one of exhaustive, greedy"),
    ("planner_node", ["-p", "ranker:=psychic"], "parameter ranker: 'psychic' is not one of"),
    ("executor_node", ["-p", "mode:=burst"], "parameter mode: 'burst' is not one of stream, trajectory"),
    ("recorder_node", ["-p", "drain_period:=-1.0"], "parameter drain_period: -1.0 is less than or equal to the minimum of 0"),
    ("recorder_node", ["-p", "discovery_period:=-1.0"], "parameter discovery_period: -1.0 is less than or equal to the minimum of 0"),
    ("recorder_node", ["-p", "subscription_depth:=-3"], "parameter subscription_depth: -3 is less than the minimum of 1"),
    ("recorder_node", ["-p", "drain_period:=abc"], "expecting type 'DOUBLE'"),
    ("replay_node", ["-p", "bag:={bag}", "-p", "default_depth:=0"], "parameter default_depth: 0 is less than the minimum of 1"),
    ("sim_node", ["-p", "bogus_key:=3"], "unknown parameter(s) bogus_key for /snake/sim_node"),
    ("sim_node", ["--params-file", "{params}"], "unknown parameter(s) bogus_key for /snake/sim_node"),
    ("executor_node", ["-p", "bogus_key:=3"], "unknown parameter(s) bogus_key for /snake/executor_node"),
    ("planner_node", ["-p", "depht:=6"], "unknown parameter(s) depht for /snake/planner_node"),
    ("recorder_node", ["-p", "bogus_key:=3"], "unknown parameter(s) bogus_key for /recorder_node"),
    ("replay_node", ["-p", "bag:={bag}", "-p", "bogus_key:=3"], "unknown parameter(s) bogus_key for /replay_node"),
]


@pytest.mark.reliability("parameters at start-up", "every node: a value outside its schema (a choice, a negative timer "
                         "period, a depth < 1) or an unknown parameter (-p or --params-file): one line naming it, exit 2")
@pytest.mark.parametrize("node, args, match", CASES, ids=[f"{c[0]}:{' '.join(c[1])[:40]}" for c in CASES])
def test_every_node_refuses_a_bad_or_unknown_parameter_with_exit_2(tmp_path, node, args, match):
    bag = tmp_path / "bag"
    if "{bag}" in " ".join(args):
        from snake_bag.core import qos as qos_io
        from snake_bag.core.writer import BagWriter
        with BagWriter(bag) as w:
            w.add_topic("/chatter", "std_msgs/msg/String", [qos_io.profile()])
            w.write("/chatter", b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00", 1_800_000_000_000_000_000)
    params = tmp_path / "params.yaml"
    params.write_text("/snake/sim_node:\n  ros__parameters:\n    seed: 3\n    bogus_key: 3\n")
    args = [a.replace("{bag}", str(bag)).replace("{params}", str(params)) for a in args]
    out = run_snake(node, "--ros-args", *args, timeout=90, env=fresh_ros_env())
    assert out.returncode == 2, out.stderr[-2000:]
    assert "Traceback" not in out.stderr, out.stderr[-2000:]
    last = out.stderr.strip().splitlines()[-1]
    assert last.split(": error: ")[0].endswith(node) and match in last, last


@pytest.mark.reliability("topics: joint_commands", "a JointTrajectory point with 100,000 efforts (or accelerations): "
                         "rejected with the reason, the sim keeps its previous command")
def test_a_trajectory_with_the_wrong_number_of_efforts_is_rejected(processes, ros_env):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    probe = Probe(ros_env)
    try:
        probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
        sim = processes.snake("sim_node")
        wait_for(lambda: probe.received("joint_states"), 90, message="the simulator's joint states")
        names = [f"joint_{i}_{a}" for i in range(1, 10) for a in ("pitch", "yaw")]
        target = [0.0] * 18
        target[1] = 0.5                                    # joint_1_yaw to 0.5 rad, were the command applied
        for field in ("effort", "accelerations"):
            msg = JointTrajectory(joint_names=names)
            point = JointTrajectoryPoint(positions=target)
            setattr(point, field, [0.0] * 100_000)
            msg.points = [point]
            probe.publish("joint_commands", msg, graph_names.QOS["joint_commands"])
        count = len(probe.received("joint_states"))
        wait_for(lambda: len(probe.received("joint_states")) > count + 120, 60, message="two s of joint states")
        yaw = [m.position[list(m.name).index("joint_1_yaw")] for m in probe.received("joint_states")[count:]]
        assert np.max(np.abs(yaw)) < 0.05, "the commands were not applied"
        assert sim.poll() is None
    finally:
        probe.close()
    from conftest import Processes
    Processes.stop(sim)
    err = sim.stderr.read()
    assert "joint_commands rejected, keeping the previous command: point 0: 100000 efforts for 18 joints" in err, err[-3000:]
    assert "point 0: 100000 accelerations for 18 joints" in err, err[-3000:]
