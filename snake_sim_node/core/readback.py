"""Read back from PyBullet every setting of a World that PyBullet reports, and compare it with the config.

PyBullet drops some arguments without a word (issue 31: `changeDynamics` with `activationState` or the
damping setters applied the friction of every child link to the base instead), so a World is only built
when what PyBullet runs is what `config/robot.yaml` and `config/physics.yaml` say. What PyBullet does not
report (friction anchors, anisotropic friction, the motors' gains, sleeping) is tested by behaviour in
tests/test_physics_config.py."""
from __future__ import annotations

from typing import Any

World = Any   # a snake_sim_node.core.world.World (not imported: world.py imports this module)

# PyBullet stores these values as doubles; a setting it applied reads back to within rounding.
TOLERANCE = 1e-9


class ConfigurationNotApplied(RuntimeError):
    """PyBullet runs a value other than the configured one (the list of differences in the message)."""


def _differs(reported: float, configured: float) -> bool:
    return abs(float(reported) - float(configured)) > TOLERANCE * max(1.0, abs(float(configured)))


def expected_link_dynamics(world: World) -> dict[int, dict[str, float]]:
    """{link index: {setting: configured value}} for the snake's base (-1) and all its links."""
    robot, c = world.robot, world.client
    contact = {"lateral_friction": robot.lateral_friction, "rolling_friction": robot.rolling_friction,
               "spinning_friction": robot.spinning_friction, "restitution": robot.restitution}
    body_links = set(world.body_links)
    return {link: {"mass": robot.body_mass if link in body_links else robot.bracket_mass, **contact}
            for link in [-1] + list(range(c.getNumJoints(world.snake)))}


def reported_link_dynamics(world: World, link: int) -> dict[str, float]:
    """What getDynamicsInfo reports for one link of the snake, under expected_link_dynamics' names."""
    info = world.client.getDynamicsInfo(world.snake, link)
    return {"mass": info[0], "lateral_friction": info[1], "restitution": info[5],
            "rolling_friction": info[6], "spinning_friction": info[7]}


def mismatches(world: World) -> list[str]:
    """Every reported setting that differs from its configured value, one line each ('' list: all applied)."""
    c, robot, physics = world.client, world.robot, world.spec.physics
    found: list[str] = []
    for link, expected in expected_link_dynamics(world).items():
        reported = reported_link_dynamics(world, link)
        for key, value in expected.items():
            if _differs(reported[key], value):
                found.append(f"snake link {link}: {key} is {reported[key]:g}, configured {value:g}")
    for joint in world.joint_ids:
        info = c.getJointInfo(world.snake, joint)
        name = info[1].decode()
        for key, got, want in (("damping", info[6], robot.joint_damping), ("lower limit", info[8], -robot.joint_limit),
                               ("upper limit", info[9], robot.joint_limit), ("max force", info[10], robot.max_torque),
                               ("max velocity", info[11], robot.max_velocity)):
            if _differs(got, want):
                found.append(f"joint {name}: {key} is {got:g}, configured {want:g}")
    for what, body in [("ground", world.ground)] + [(f"rock {i}", r) for i, r in enumerate(world.rocks)]:
        friction = c.getDynamicsInfo(body, -1)[1]
        if _differs(friction, robot.lateral_friction):
            found.append(f"{what}: lateral_friction is {friction:g}, configured {robot.lateral_friction:g}")
    engine = c.getPhysicsEngineParameters()
    for key, got, want in (("time_step", engine["fixedTimeStep"], physics.time_step),
                           ("solver_iterations", engine["numSolverIterations"], physics.solver_iterations),
                           ("gravity", engine["gravityAccelerationZ"], physics.gravity)):
        if _differs(got, want):
            found.append(f"physics: {key} is {got:g}, configured {want:g}")
    return found


def check_applied(world: World) -> None:
    """Raise ConfigurationNotApplied when PyBullet reports any setting other than the configured one."""
    found = mismatches(world)
    if found:
        raise ConfigurationNotApplied(f"PyBullet does not run the configured physics ({len(found)} settings): "
                                      + "; ".join(found[:5]) + ("; ..." if len(found) > 5 else ""))
