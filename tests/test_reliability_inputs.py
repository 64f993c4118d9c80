"""Bad input where it enters the running graph (issue 8): parameters at start-up and at run time, a topic of
the wrong type, huge and non-finite trajectories, JSON payloads that are malformed / too large / of another
schema or version, services called at the wrong time. Each: a clear, specific answer; the node keeps
running; nothing half-changed. Plus containment: no pickle, no shell, payload size limits."""
from __future__ import annotations

import json
import re
import shutil
import time

import numpy as np
import pytest

from conftest import REPO, fresh_ros_env, plan_end, plans, run_snake, wait_for

pytestmark = pytest.mark.timeout(180)
START = 60.0


# --- containment (no ROS) ---------------------------------------------------------------------------------
def _sources() -> list:
    skip = {".venv", "build", "dist", ".git", "runs", "node_modules"}
    return [p for p in REPO.rglob("*.py") if not (set(p.relative_to(REPO).parts) & skip)
            and p.parent.name != "tests"]


@pytest.mark.reliability("containment: code", "no pickle, no shell=True, no unsafe YAML; every np.load refuses pickles")
def test_no_pickle_no_shell_no_unsafe_yaml_in_the_code():
    offenders = []
    for path in _sources():
        text = path.read_text()
        rel = path.relative_to(REPO)
        for pattern in (r"shell\s*=\s*True", r"^\s*import pickle", r"^\s*from pickle", r"allow_pickle\s*=\s*True",
                        r"yaml\.load\(", r"\beval\(", r"os\.system\("):
            for m in re.finditer(pattern, text, re.M):
                offenders.append(f"{rel}:{text[:m.start()].count(chr(10)) + 1}: {m.group(0).strip()}")
        for m in re.finditer(r"np\.load\(([^)]*)\)", text):
            if "allow_pickle=False" not in m.group(1):
                offenders.append(f"{rel}: np.load without allow_pickle=False")
    assert not offenders, offenders
    assert len(_sources()) > 30   # the scan saw the code


@pytest.mark.reliability("payload: JSON", "malformed / too large / NaN / wrong schema / future version / invalid: PayloadError with the reason")
@pytest.mark.parametrize("text, message", [
    ("{not json", "not valid JSON"),
    ('{"schema": "snake_atomic/action_status@1", "event": "done", "stamp": NaN}', "NaN"),
    ("x" * (4 * 1024 * 1024 + 1), "exceeds the"),
    ('["a list"]', "must be a JSON object"),
    ('{"schema": "someone/else@1"}', "expected 'snake_atomic/action_status@1'"),
    ('{"schema": "snake_atomic/action_status@2", "event": "done"}', "has schema 'snake_atomic/action_status@2'"),
    ('{"schema": "snake_atomic/action_status@1", "event": "exploded", "id": 1, "name": "", "reason": "", '
     '"queue_length": 0, "stamp": 0.0}', "invalid at event"),
])
def test_bad_json_payloads_are_refused_with_the_reason(text, message):
    import snake_msgs_json
    with pytest.raises(snake_msgs_json.PayloadError, match=re.escape(message)):
        snake_msgs_json.decode(text, "action_status")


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


# --- the running graph -----------------------------------------------------------------------------------
rclpy = pytest.importorskip("rclpy")
from tools.probe import Probe  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
from std_msgs.msg import Int32, String  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from snake_ros import graph_names, messages
from sensor_msgs.msg import JointState
from geometry_msgs.msg import PoseArray  # noqa: E402


@pytest.fixture
def probe(ros_env):
    p = Probe(ros_env)
    yield p
    p.close()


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


def plan_once(probe: Probe, timeout: float = 60.0) -> dict:
    n = len(plans(probe))
    answer = wait_for(lambda: (a := probe.call("planner/plan", Trigger, timeout=START)).success
                      or "already planning" not in a.message and a, 10, interval=0.2,
                      message="planner/plan (a failed plan winds down)")
    assert answer is True or answer.success, answer.message
    return plan_end(probe, n, timeout)


def status_events(probe: Probe) -> list[dict]:
    out = []
    for m in probe.received("action_status"):
        try:
            out.append(json.loads(m.data))
        except ValueError:
            pass   # the garbage this test itself published
    return [e for e in out if isinstance(e, dict) and e.get("schema") == "snake_atomic/action_status@1"]


@pytest.mark.reliability("parameters at run time",
                         "set_parameters read-only / out of range / wrong type: rejected with the reason, value unchanged, "
                         "node runs on; a bad search is refused at set time, and a good one set at run time plans")
def test_set_parameters_on_running_nodes_is_refused_with_a_reason(processes, probe):
    sim = processes.snake("sim_node")
    executor = processes.snake("executor_node")
    planner = processes.snake(*planner_cmd())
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


@pytest.mark.reliability("payload: snapshot over ROS",
                         "a sim/snapshot answer that is malformed / too large / of a future version: the plan fails "
                         "with 'bad snapshot: <reason>', the planner runs on")
def test_bad_snapshot_payloads_fail_the_plan_with_the_reason(processes, probe):
    answers = iter(["{truncated", "x" * (4 * 1024 * 1024 + 1), json.dumps({"schema": "snake_atomic/snapshot@9"})])
    reasons = ["not valid JSON", "exceeds the", "snapshot@9"]

    def fake_snapshot(request, response):   # a broken simulator
        response.success, response.message = True, next(answers)
        return response
    def fake_pause(request, response):      # its pause works (the planner pauses the sim before a snapshot)
        response.success, response.message = True, "paused" if request.data else "running"
        return response
    probe.node.create_service(Trigger, "sim/snapshot", fake_snapshot)
    probe.node.create_service(SetBool, "sim/pause", fake_pause)
    planner = processes.snake(*planner_cmd())
    probe.subscribe("plan", String, graph_names.QOS["plan"])
    for reason in reasons:
        plan = plan_once(probe, 30)
        assert plan["state"] == "failed" and plan["reason"].startswith("bad snapshot:") and reason in plan["reason"], plan
    assert planner.poll() is None
