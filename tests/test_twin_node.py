"""twin_node through a real ROS 2 graph: built from a running sim_node's own topics its snapshot is within
5 mm of sim_node's; planner_node plans from it (parameter snapshot_service); hostile measurements make it
refuse with the one-line reason, the plan fails with it, nothing hangs, every node exits 0 on a signal."""
from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from conftest import Processes, wait_for  # noqa: E402
from tools.probe import Probe  # noqa: E402
from geometry_msgs.msg import Pose  # noqa: E402
from std_msgs.msg import Int32, String  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from snake_ros import graph_names, messages
from geometry_msgs.msg import PoseArray  # noqa: E402
from snake_sim_node.core.clone import world_from_snapshot  # noqa: E402

START = 60.0   # s: bound on a node process coming up on a busy 2-core machine


def _answer(probe: Probe, service: str) -> tuple[bool, str]:
    answer = probe.call(service, Trigger, timeout=START)
    return answer.success, answer.message


def _stop_ok(proc, sig=signal.SIGINT) -> str:
    if proc.poll() is None:
        os.kill(proc.pid, sig)
    try:
        code = proc.wait(timeout=15)
    except Exception:
        code = Processes.stop(proc)
    err = proc.stderr.read()
    assert code == 0, err[-2000:]
    assert "Traceback" not in err, err[-2000:]
    return err


def test_twin_from_a_running_sim_nodes_topics_is_within_5_mm_and_the_planner_plans_from_it(processes, probe):
    sim = processes.snake("sim_node", "--ros-args", "-p", "real_time_factor:=1.0")
    executor = processes.snake("executor_node")
    twin = processes.snake("twin_node")
    probe.subscribe("action_status", String, graph_names.QOS["action_status"])
    probe.subscribe("plan", String, graph_names.QOS["plan"])
    probe.publish("atomic_action", Int32(data=15), graph_names.QOS["atomic_action"])
    probe.wait_for_subscriber("atomic_action", START)
    probe.wait_for_publisher("action_status", START)
    for action_id in (15, 16):
        probe.publish("atomic_action", Int32(data=action_id), graph_names.QOS["atomic_action"])
    wait_for(lambda: len([s for s in probe.statuses() if s["event"] == "done"]) >= 2, 60, message="two actions done")
    assert probe.call("sim/pause", SetBool, request=SetBool.Request(data=True)).success
    ok, text = _answer(probe, "sim/snapshot")
    assert ok, text
    exact = json.loads(text)
    # the frozen state's heartbeat (10 Hz) reaches the twin: on a busy machine that can take longer than any
    # fixed sleep, and a twin still holding a measurement from before the pause is rightly an action behind
    frozen = exact["state"]["sim_time"]   # this graph never resets, so its clock is the world's time

    def twin_of_the_frozen_state() -> dict | None:
        ok, text = _answer(probe, "twin/snapshot")
        if not ok and "received yet" in text:   # its subscriptions not matched yet (CI beside a burner: 1.7 s in)
            return None
        assert ok, text
        data = json.loads(text)
        stamps = (data["twin"]["joint_stamp"], data["twin"]["pose_stamp"])
        return data if min(stamps) >= frozen - 1e-6 else None
    measured = wait_for(twin_of_the_frozen_state, 20, interval=0.2, message="the twin holding the frozen state")
    assert measured["twin"]["source"] == "measured" and "twin" not in exact
    assert measured["spec"] == exact["spec"]           # the same (package) model, here
    with world_from_snapshot(measured) as twin_world:
        error = np.linalg.norm(twin_world.body_positions() - np.asarray(exact["observed"]["body_positions"]), axis=1).max()
        print(f"twin_node snapshot: {error * 1000:.3f} mm from sim_node's bodies")
        assert error < 0.005, f"twin {error * 1000:.2f} mm from sim_node's bodies"
        assert np.allclose(twin_world.joint_angles(), exact["observed"]["joint_angles"], atol=1e-6)
    # the episode start the twin keeps is the sim's (both at rest before the first action)
    assert np.allclose(measured["state"]["start_positions"], exact["state"]["start_positions"], atol=0.005)
    assert probe.call("sim/pause", SetBool, request=SetBool.Request(data=False)).success

    # planner_node with its snapshot service set to the twin: a receding plan of 2 rounds completes
    planner = processes.snake("planner_node", "--ros-args", "-p", "snapshot_service:=twin/snapshot",
                              "-p", "search:=greedy", "-p", "depth:=2", "-p", "receding_horizon:=true",
                              "-p", "ranker:=all", "-p", "backend:=inline", "-p", "candidates:=[15,16,17,18]",
                              "-p", "snapshot_timeout:=10.0")
    ok, text = _answer(probe, "planner/plan")
    assert ok, text
    plan = wait_for(lambda: next((json.loads(m.data) for m in reversed(probe.received("plan"))
                                  if json.loads(m.data)["state"] in ("done", "failed", "cancelled")), None),
                    180, message="the plan's end")
    assert plan["state"] == "done", plan["reason"]
    assert len(plan["executed"]) == 2 and plan["replans"] == 1
    for proc in (planner, twin, executor, sim):
        _stop_ok(proc)


def _poses_msg(positions, quats, stamp):
    msg = PoseArray(poses=[Pose() for _ in positions])
    return messages.pose_array(np.asarray(positions), np.asarray(quats), stamp, msg)


@pytest.mark.reliability("topics: twin_node", "stale, NaN, short, inconsistent measurements: twin/snapshot refuses with "
                         "the reason, the plan fails with it, SIGTERM exits 0")
def test_hostile_measurements_are_refused_with_the_reason_and_the_plan_fails_with_it(processes, probe):
    from snake_sim_node.core.spec import WorldSpec
    from snake_sim_node.core.world import World
    # a namespace of its own, no simulator, wall-clock stamps (a physical robot's)
    ns = ["-r", "__ns:=/hostile", "-p", "use_sim_time:=false"]
    twin = processes.snake("twin_node", "--ros-args", *ns, "-p", "max_age:=5.0")
    planner = processes.snake("planner_node", "--ros-args", *ns, "-p", "snapshot_service:=twin/snapshot",
                              "-p", "pause_sim:=false", "-p", "search:=greedy", "-p", "depth:=1",
                              "-p", "ranker:=all", "-p", "backend:=inline", "-p", "snapshot_timeout:=5.0")
    probe.subscribe("/hostile/plan", String, graph_names.QOS["plan"])
    ok, reason = _answer(probe, "/hostile/twin/snapshot")
    assert not ok and reason == "no joint_states received yet"
    with World(WorldSpec.load("flat", 0)) as world:
        names, q = world.robot.joint_names, world.joint_angles()
        positions, quats = world.body_poses()

    def send(angles=q, pos=positions, age=0.0):
        stamp = time.time() - age
        probe.publish("/hostile/joint_states", messages.joint_state(names, np.asarray(angles), np.zeros(18), stamp),
                      graph_names.QOS["joint_states"])
        probe.publish("/hostile/body_poses", _poses_msg(pos, quats, stamp), graph_names.QOS["body_poses"])
    send()
    probe.wait_for_subscriber("/hostile/joint_states", START)
    probe.wait_for_subscriber("/hostile/body_poses", START)
    nan = q.copy()
    nan[5] = np.nan
    moved = positions.copy()
    moved[7, 1] += 0.06
    cases = [({"angles": nan}, "joint_states positions has a NaN or infinite value"),
             ({"age": 30.0}, "joint_states is stale"),
             ({"pos": positions[:9]}, "body_poses positions has shape (9, 3)"),
             ({"pos": moved}, "inconsistent measurement: body_7 is")]
    for kwargs, expected in cases:
        send(**kwargs)
        time.sleep(0.3)
        ok, reason = _answer(probe, "/hostile/twin/snapshot")
        assert not ok and expected in reason and "\n" not in reason, (expected, reason)
    # the planner asks the twin, which refuses: the plan fails with the twin's reason, at once
    send(pos=moved)   # (fresh: a loaded machine may take seconds to get here)
    time.sleep(0.3)
    started = time.monotonic()
    ok, text = _answer(probe, "/hostile/planner/plan")
    assert ok, text
    plan = wait_for(lambda: next((json.loads(m.data) for m in reversed(probe.received("/hostile/plan"))
                                  if json.loads(m.data)["state"] in ("done", "failed", "cancelled")), None),
                    60, message="the plan's end")
    assert plan["state"] == "failed" and "twin/snapshot refused: inconsistent measurement: body_7" in plan["reason"], plan["reason"]
    assert time.monotonic() - started < 30
    # a good measurement again: the twin serves it
    send()
    time.sleep(0.3)
    ok, text = _answer(probe, "/hostile/twin/snapshot")
    assert ok, text
    assert json.loads(text)["twin"]["max_residual_m"] < 1e-6
    _stop_ok(planner)
    _stop_ok(twin, signal.SIGTERM)
