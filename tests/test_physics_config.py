"""Issue 31: the physics PyBullet runs is the physics configured, for the base and every link of the snake,
the ground and the rocks - read back where PyBullet reports a value, tested by behaviour where it does not
(friction anchors, anisotropic friction, motor force). On the real simulator."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from snake_sim_node.core import clone
from snake_sim_node.core.readback import ConfigurationNotApplied, check_applied, mismatches
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import World


def _with_robot(spec: WorldSpec, **changes) -> WorldSpec:
    return dataclasses.replace(spec, robot=dataclasses.replace(spec.robot, **changes))


def _contact_dynamics(world: World, body: int, link: int) -> tuple[float, float, float, float]:
    """(lateral, rolling, spinning friction, restitution) as getDynamicsInfo reports them."""
    info = world.client.getDynamicsInfo(body, link)
    return info[1], info[6], info[7], info[5]


def _assert_configured(world: World) -> None:
    robot = world.robot
    want = (robot.lateral_friction, robot.rolling_friction, robot.spinning_friction, robot.restitution)
    links = [-1] + list(range(world.client.getNumJoints(world.snake)))
    reported = {link: _contact_dynamics(world, world.snake, link) for link in links}
    assert reported == {link: pytest.approx(want) for link in links}
    for body in [world.ground, *world.rocks]:
        assert world.client.getDynamicsInfo(body, -1)[1] == pytest.approx(robot.lateral_friction)
    assert mismatches(world) == []


# Not the shipped values, so a setting that falls back to PyBullet's default (0.5, 0, 0, 0) shows.
OTHER_CONTACT = dict(lateral_friction=0.65, rolling_friction=0.001, spinning_friction=0.002, restitution=0.1)


@pytest.mark.parametrize("terrain", ["flat", "rubble"])
def test_every_link_runs_the_configured_friction_and_restitution(terrain):
    spec = WorldSpec.load(terrain, 1)
    with World(spec) as world:
        _assert_configured(world)
    with World(_with_robot(spec, **OTHER_CONTACT)) as world:
        _assert_configured(world)


def test_a_world_rebuilt_from_a_snapshot_runs_the_configured_physics():
    spec = _with_robot(WorldSpec.load("rubble", 2), **OTHER_CONTACT)
    with World(spec) as world:
        world.run_sequence([15, 16])
        data = clone.snapshot(world)
    with clone.world_from_snapshot(data) as rebuilt:
        _assert_configured(rebuilt)
        assert rebuilt.robot.lateral_friction == OTHER_CONTACT["lateral_friction"]


def test_a_setting_pybullet_did_not_apply_is_named(flat_world):
    flat_world.client.changeDynamics(flat_world.snake, 5, lateralFriction=0.5)
    assert mismatches(flat_world) == ["snake link 5: lateral_friction is 0.5, configured 0.8"]
    with pytest.raises(ConfigurationNotApplied, match="snake link 5: lateral_friction"):
        check_applied(flat_world)


def _slide(spec: WorldSpec, velocity: list[float], seconds: float = 1.0) -> np.ndarray:
    """Each body's displacement after the whole snake is thrown at `velocity` (m/s) and left alone."""
    with World(spec) as world:
        world.client.resetBaseVelocity(world.snake, linearVelocity=velocity, angularVelocity=[0, 0, 0])
        start = world.body_positions()
        world.hold(seconds)
        return world.body_positions() - start


def test_anisotropic_friction_lets_every_body_slide_sideways(flat_spec):
    """[1, 0.01, 0.01]: little friction across the body. Thrown sideways at 1 m/s, every body glides most
    of a metre; with isotropic friction each stops within about 10 cm (before issue 31 only the head was
    anisotropic, and every body stopped within 17 cm)."""
    gliding = _slide(_with_robot(flat_spec, anisotropic_friction=(1.0, 0.01, 0.01)), [0.0, 1.0, 0.0])[:, 1]
    isotropic = _slide(flat_spec, [0.0, 1.0, 0.0])[:, 1]
    assert (gliding > 0.8).all(), gliding
    assert (isotropic < 0.12).all(), isotropic


def test_friction_anchors_hold_every_body_on_a_slope(flat_spec):
    """Gravity tilted by 17 degrees (inside the friction cone of 0.8): with anchors no body creeps 0.1 mm in
    5 s; without, every body creeps over a millimetre (before issue 31, with anchors on the head only, each
    crept 1.4 mm)."""
    def creep(spec: WorldSpec) -> np.ndarray:
        with World(spec) as world:
            world.client.setGravity(-3.0, 0.0, -9.32)
            start = world.body_positions()
            world.hold(5.0)
            return np.linalg.norm(world.body_positions() - start, axis=1)
    anchored = creep(flat_spec)
    free = creep(_with_robot(flat_spec, friction_anchor=False))
    assert (anchored < 1e-4).all(), anchored
    assert (free > 1e-3).all(), free


def test_every_motor_pushes_with_the_configured_max_torque(flat_world):
    """A target far away (past the servo's rate limit, set directly): each motor saturates at max_torque
    (PyBullet does not report motor settings)."""
    robot = flat_world.robot
    flat_world.targets = np.full(robot.joint_count, robot.joint_limit)
    flat_world.apply_targets()
    flat_world.step(1)
    torques = np.array([s[3] for s in flat_world.client.getJointStates(flat_world.snake, flat_world.joint_ids)])
    assert np.abs(torques) == pytest.approx(np.full(robot.joint_count, robot.max_torque), rel=1e-6)
