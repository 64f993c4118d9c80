"""Hostile sizes in the configs and on the command topic (issue 28, item 9): a robot of 1,000 bodies and a
rubble field of 10^8 rocks are refused by their schemas' upper bounds, a rubble field whose rocks do not
all fit is refused instead of silently smaller, and a JointTrajectory point with 100,000 efforts is rejected
by the simulator like any other length mismatch (the real sim_node, its previous command kept)."""
from __future__ import annotations

import re
import shutil
import time

import numpy as np
import pytest

from conftest import REPO, run_snake, wait_for

pytestmark = pytest.mark.timeout(300)


def _config_copy(tmp_path, name: str, edit) -> str:
    folder = tmp_path / "config"
    shutil.copytree(REPO / "config", folder)
    path = folder / f"{name}.yaml"
    path.write_text(edit(path.read_text()))
    return str(folder)


@pytest.mark.reliability("config: sizes", "a robot of 1,000 bodies, a rubble count of 10^8 (or more rocks than fit): "
                                          "refused at once naming the key, nothing simulated")
@pytest.mark.parametrize("case", ["bodies_1000", "rubble_1e8", "rubble_does_not_fit"])
def test_huge_robot_and_rubble_configs_are_refused_at_once(tmp_path, case):
    if case == "bodies_1000":
        folder = _config_copy(tmp_path, "robot", lambda t: re.sub(r"pairs: 9\b", "pairs: 999",
                                                                   re.sub(r"count: 10\b", "count: 1000", t)))
        terrain, expected = "flat", "robot.yaml: "
    elif case == "rubble_1e8":
        folder = _config_copy(tmp_path, "terrains", lambda t: t.replace("count: 40 ", "count: 100000000 "))
        terrain, expected = "rubble", "terrains.rubble.count: 100000000 is greater than the maximum of 1000"
    else:
        folder = _config_copy(tmp_path, "terrains", lambda t: t.replace("count: 40 ", "count: 1000 "))
        terrain, expected = "rubble", "terrain 'rubble': only "
    start = time.monotonic()
    result = run_snake("simulate", "--terrain", terrain, "--actions", "15", "--config-dir", folder, "--json", timeout=60)
    assert result.returncode == 2 and result.stdout == "", result.stderr[-2000:]
    assert expected in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr[-2000:]
    assert time.monotonic() - start < 30
    if case == "bodies_1000":   # (the schema names one of the two keys over their bound)
        assert ("bodies.count: 1000 is greater than the maximum of 50" in result.stderr
                or "joints.pairs: 999 is greater than the maximum of 49" in result.stderr), result.stderr
    if case == "rubble_does_not_fit":
        assert "of count 1000 rocks fit within max_tries 2000 draws" in result.stderr


def test_the_shipped_rubble_fields_are_whole():
    """The refusal above never hits the shipped field: every seed in use places all its rocks."""
    from snake_sim_node.core.terrain import TerrainLibrary
    library = TerrainLibrary.load()
    for seed in list(range(0, 50)) + list(range(1000, 1200)) + list(range(9000, 9100)) + [4242]:   # the README's, the learning fields
        assert len(library.make("rubble", seed).rocks) == 40


rclpy = pytest.importorskip("rclpy")
from snake_ros import graph_names
from sensor_msgs.msg import JointState  # noqa: E402
from tools.probe import Probe  # noqa: E402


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
