"""The robot is data: config/robot.yaml -> RobotModel -> URDF, with clear errors for bad config."""
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from snake_config.loader import ConfigError, load_yaml, config_file
from snake_sim_node.core.robot import RobotModel


def test_robot_has_ten_bodies_and_eighteen_named_joints():
    robot = RobotModel.load()
    assert robot.body_count == 10 and robot.joint_count == 18
    assert robot.joint_names[:3] == ["joint_1_pitch", "joint_1_yaw", "joint_2_pitch"]
    assert robot.joint_names[-1] == "joint_9_yaw"
    assert robot.body_names == [f"body_{i}" for i in range(10)]


def test_urdf_is_generated_from_the_yaml():
    robot = RobotModel.load()
    root = ET.fromstring(robot.to_urdf())
    joints = root.findall("joint")
    assert [j.get("name") for j in joints] == robot.joint_names
    for joint in joints:
        assert joint.get("type") == "revolute"
        limit = joint.find("limit")
        assert float(limit.get("upper")) == pytest.approx(robot.joint_limit)
        assert float(limit.get("effort")) == pytest.approx(robot.max_torque)
        axis = joint.find("axis").get("xyz")
        assert axis == ("0 1 0" if joint.get("name").endswith("pitch") else "0 0 1")
    bodies = [l for l in root.findall("link") if l.get("name").startswith("body_")]
    assert len(bodies) == 10
    masses = [float(b.find("inertial/mass").get("value")) for b in bodies]
    assert masses == [robot.body_mass] * 10


def test_start_pose_is_straight_along_x_head_first():
    robot = RobotModel.load()
    xyz = robot.start_positions()
    assert np.all(np.diff(xyz[:, 0]) == pytest.approx(-robot.body_length))
    assert np.all(xyz[:, 1] == robot.start_y)


def _robot_dict():
    return load_yaml(config_file("robot.yaml"))


@pytest.mark.reliability("config: robot.yaml", "ConfigError naming the key; nothing built")
@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["bodies"].__setitem__("count", 1), "bodies.count: 1 is less than the minimum of 2"),
    (lambda d: d["joints"].__setitem__("pairs", 5), "joints.pairs: 10 bodies need 9 joint pairs, got 5"),
    (lambda d: d["joints"].pop("limit"), "joints: 'limit' is a required property"),
    (lambda d: d["joints"].__setitem__("max_torque", "strong"), "joints.max_torque: 'strong' is not of type 'number'"),
    (lambda d: d["bodies"].__setitem__("mass", -1.0), "bodies.mass: -1.0 is less than or equal to the minimum of 0"),
    (lambda d: d["contact"].__setitem__("anisotropic_friction", [1, 2]), "contact.anisotropic_friction: [1, 2] is too short"),
    (lambda d: d["joints"].__setitem__("infeasible_fraction", 1.5), "joints.infeasible_fraction: 1.5 is greater than the maximum of 1"),
    (lambda d: d["bodies"].__setitem__("shape", "sphere"), "bodies.shape: 'sphere' is not one of ['box', 'capsule']"),
    (lambda d: d["bodies"].__setitem__("colour", "red"), "bodies: Additional properties are not allowed ('colour' was unexpected)"),
])
def test_bad_robot_config_is_refused_with_a_specific_error(mutate, message):
    data = _robot_dict()
    mutate(data)
    with pytest.raises(ConfigError, match=re.escape(f"robot: {message}")):
        RobotModel.from_dict(data)


@pytest.mark.reliability("config: robot.yaml", "a file of another schema is refused")
def test_wrong_schema_file_is_refused(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text("schema: snake_atomic/terrains@1\n")
    with pytest.raises(ConfigError, match="expected snake_atomic/robot"):
        RobotModel.load(path)
