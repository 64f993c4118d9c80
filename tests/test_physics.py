"""Physics claims, on the real simulator (PyBullet, DIRECT mode)."""
import numpy as np
import pytest

from snake_sim_node.core.expansion import expand
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import PhysicsBlowup, World


def test_snake_rests_on_flat_ground_without_drifting(flat_world):
    start = flat_world.body_positions()
    for _ in range(20):                      # 20 relax actions of 0.5 s: 10 s
        flat_world.run_action(0)
    assert flat_world.sim_time == pytest.approx(10.0)
    assert np.max(np.abs(flat_world.body_positions() - start)) < 1e-3
    assert np.all(np.abs(flat_world.body_positions()[:, 2] - flat_world.robot.body_half_width) < 2e-3)


def test_relax_shrinks_every_bent_joint_geometrically_in_simulation(flat_world):
    for name in ("bend_left", "bend_left", "head_lift", "tail_lift", "s_bend"):
        flat_world.run_action(flat_world.spec.actions.by_name(name).id)
    flat_world.hold(0.5)
    relax = flat_world.spec.actions.by_name("relax")
    start = flat_world.joint_angles()
    bent = np.abs(start) > 0.15
    assert bent.sum() >= 6
    stream = expand(start, relax, flat_world.robot, flat_world.spec.actions, flat_world.spec.physics.control_rate)
    samples = []
    for k, row in enumerate(stream, start=1):
        flat_world.tick(row)
        if k % 5 == 0:
            samples.append(np.abs(flat_world.joint_angles()))
    samples = np.array(samples[:4])[:, bent]          # ticks 5, 10, 15, 20, while angles are well above noise
    assert np.all(np.diff(samples, axis=0) < 0)       # every bent joint shrinks ...
    ratios = samples[1:] / samples[:-1]
    expected = (1 - relax.params["rate"]) ** 5        # ... by the commanded factor per 5 ticks
    assert np.all(np.abs(ratios - expected) < 0.15), (ratios, expected)


@pytest.mark.parametrize("name", ["head_lift", "tail_lift", "bend_left", "head_turn_left", "arch_center"])
def test_simulated_joints_follow_the_expansion(flat_world, name):
    action = flat_world.spec.actions.by_name(name)
    start = flat_world.joint_angles()
    planned = expand(start, action, flat_world.robot, flat_world.spec.actions, flat_world.spec.physics.control_rate)[-1]
    flat_world.run_action(action.id)
    flat_world.hold(0.3)
    moved = planned - start
    reached = flat_world.joint_angles() - start
    named = np.abs(moved) > 1e-6
    assert np.all(np.abs(reached[named] - moved[named]) < 0.25 * np.abs(moved[named]) + 0.02)
    assert np.all(np.abs(reached[~named]) < 0.05)


def test_head_lift_raises_the_head_and_tail_lift_raises_the_tail(flat_spec):
    with World(flat_spec) as world:
        z0 = world.body_positions()[:, 2]
        world.run_action(world.spec.actions.by_name("head_lift").id)
        assert world.body_positions()[0, 2] > z0[0] + 0.02
        world.reset()
        world.run_action(world.spec.actions.by_name("tail_lift").id)
        assert world.body_positions()[9, 2] > z0[9] + 0.02
        world.reset()
        world.run_action(world.spec.actions.by_name("head_turn_left").id)   # the yaw sign: +y is left
        assert world.body_positions()[0, 1] > 0.01


def test_no_joint_ever_goes_past_its_limit_under_random_actions(flat_spec):
    rng = np.random.default_rng(11)
    with World(flat_spec) as world:
        for action_id in rng.integers(0, 35, size=60):
            world.run_action(int(action_id))
            assert np.all(np.abs(world.joint_angles()) <= world.robot.joint_limit + 0.02)
        world.check_health()


def test_repeated_sidewinding_moves_y_min_one_body_length_on_flat_ground(flat_world):
    left = [flat_world.spec.actions.by_name(f"sidewind_left_{k}").id for k in range(4)]
    for step in range(30):
        metrics = flat_world.run_action(left[step % 4])
        if metrics.y_min >= flat_world.robot.body_length:
            break
    assert metrics.y_min >= flat_world.robot.body_length, metrics
    assert step < 30


def test_sidewinding_right_goes_the_other_way(flat_world):
    right = [flat_world.spec.actions.by_name(f"sidewind_right_{k}").id for k in range(4)]
    for step in range(12):
        flat_world.run_action(right[step % 4])
    assert flat_world.metrics().mean_y < -flat_world.robot.body_length


def test_rubble_field_world_runs_and_stays_healthy():
    with World(WorldSpec.load("rubble", 3)) as world:
        assert len(world.rocks) > 10
        for action_id in [15, 16, 17, 18] * 3:
            world.run_action(action_id)
        world.check_health()
        assert world.metrics().y_min > 0


@pytest.mark.reliability("fault: physics blow-up", "PhysicsBlowup raised, reset recovers")
def test_blowup_is_detected(flat_world):
    flat_world.client.resetBaseVelocity(flat_world.snake, linearVelocity=[0, 0, 500])
    with pytest.raises(PhysicsBlowup, match="m/s"):
        flat_world.check_health()
    flat_world.reset()
    flat_world.check_health()
