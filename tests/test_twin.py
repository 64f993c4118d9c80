"""The twin (snake_sim_node.core.twin): a World of the planner's model set to a measured state. Built from a
simulator's own body poses and joint angles it matches that simulator's bodies; a first round planned from
it is the round planned from the exact snapshot; every hostile measurement fails with a one-line reason."""
import json
import math

import numpy as np
import pytest

import snake_msgs_json
from snake_sim_node.core.clone import snapshot, world_from_snapshot
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.twin import (JointReading, Measurement, MeasurementError, PoseReading, TwinSettings,
                                      check_measurement, measurement_of, twin_snapshot, twin_world)
from snake_sim_node.core.world import World

TWIN_TOLERANCE_M = 0.005      # the goal: within 5 mm of the source's bodies


@pytest.fixture(scope="module")
def moving_world():
    """A snake on rubble after six actions, with the measurements of its last two control ticks."""
    spec = WorldSpec.load("rubble", 7)
    history = []
    with World(spec) as world:
        for action_id in [15, 16, 17, 18, 15, 16]:
            world.run_action(action_id, on_tick=lambda w: history.append(measurement_of(w)))
        yield spec, world, history[-1], history[-2]


def _positions_error(a: World, b: World) -> float:
    return float(np.linalg.norm(a.body_positions() - b.body_positions(), axis=1).max())


def test_twin_of_measured_state_matches_the_source_and_is_a_valid_snapshot(moving_world):
    spec, world, now, _ = moving_world
    snap = twin_snapshot(spec, now, world.sim_time, TwinSettings(), start_positions=world.start_positions)
    snake_msgs_json.validate(json.loads(json.dumps(snap, allow_nan=False)), "snapshot")
    assert snap["twin"]["source"] == "measured" and snap["twin"]["velocities"] == "zero"
    assert snap["twin"]["max_residual_m"] < 1e-9
    with world_from_snapshot(snap) as twin:
        assert _positions_error(twin, world) < TWIN_TOLERANCE_M
        assert np.allclose(twin.joint_angles(), world.joint_angles(), atol=1e-9)
        assert np.allclose(twin.body_poses()[1], world.body_poses()[1], atol=1e-6)
        assert np.array_equal(twin.start_positions, world.start_positions)
        assert np.allclose(twin.targets, world.joint_angles())          # the twin holds what it measured
        assert twin.metrics().y_min == pytest.approx(world.metrics().y_min, abs=1e-9)


def test_joint_order_of_the_message_does_not_matter(moving_world):
    spec, world, _, _ = moving_world
    names = list(reversed(world.robot.joint_names))
    shuffled = measurement_of(world, joint_names=names)
    assert shuffled.joints.names[0] == "joint_9_yaw"
    with twin_world(spec, check_measurement(shuffled, spec.robot, world.sim_time, TwinSettings()),
                    TwinSettings())[0] as twin:
        assert np.allclose(twin.joint_angles(), world.joint_angles(), atol=1e-12)


def test_base_pose_is_fitted_on_every_body_not_only_the_head(moving_world):
    """Pose noise of 5 mm on each body: the fitted chain is nearer the true bodies than the head's measurement
    is to the true head (the head alone would put the whole chain off by its error)."""
    spec, world, now, _ = moving_world
    rng = np.random.default_rng(3)
    errors, head_errors = [], []
    for _ in range(5):
        noise = rng.normal(0.0, 0.005, (10, 3))
        noisy = Measurement(now.joints, PoseReading(now.poses.stamp, tuple(map(tuple, np.asarray(now.poses.positions) + noise)),
                                                    now.poses.orientations))
        twin, fit = twin_world(spec, check_measurement(noisy, spec.robot, world.sim_time, TwinSettings()), TwinSettings())
        with twin:
            errors.append(_positions_error(twin, world))
        head_errors.append(float(np.linalg.norm(noise[0])))
        assert fit.max_m > 0.0
    assert np.mean(errors) < np.mean(head_errors)
    assert max(errors) < 0.01


def test_first_round_planned_from_the_twin_equals_the_round_from_the_exact_snapshot():
    """Greedy, one action, from a snake that has come to rest after a gait (the zero-velocity twin is then the
    state itself) on flat ground and on rubble: the same action either way.
    (Measured beside it, not asserted: straight after the gait, still moving, the zero-velocity twin differs -
    flat 0 after [15, 16, 17]: the exact clone picks 22, the twin 15; rubble 3 after [17, 18, 15, 16]: 19 vs 18,
    on the physics as configured since issue 31; on rubble 7 after [15, 16, 17, 18, 15, 16], a snake falling off
    a rock, the estimated-velocity twin matches the exact clone where the zero-velocity one does not:
    docs/ros_graph.md.)"""
    from snake_planner_node.core.search import SearchSettings
    from snake_planner_node.core.search.planner import plan
    settings = SearchSettings.from_config(search="greedy", depth=1, backend="inline", workers=1)
    for terrain, seed, sequence in [("flat", 0, [15, 16, 17]), ("rubble", 3, [17, 18, 15, 16])]:
        spec = WorldSpec.load(terrain, seed)
        with World(spec) as world:
            world.run_sequence(sequence)
            world.hold(1.0)
            exact = plan(snapshot(world), settings)
            twin = plan(twin_snapshot(spec, measurement_of(world), world.sim_time, TwinSettings(),
                                      start_positions=world.start_positions), settings)
        assert exact.actions and twin.actions == exact.actions, (terrain, exact.actions, twin.actions)


def test_velocity_choice_zero_or_estimated_from_the_last_two_measurements(moving_world):
    """zero: the twin's joints and head stand still; estimate: they move at the finite difference of the two
    measurements. The difference it makes is printed (the numbers in docs/ros_graph.md)."""
    spec, world, now, before = moving_world
    dt = now.joints.stamp - before.joints.stamp
    assert dt > 0
    saved = world.save()
    world.run_action(3)
    truth = world.body_positions()
    world.restore(saved)
    after = {}
    for choice in ("zero", "estimate"):
        settings = TwinSettings(velocities=choice)
        snap = twin_snapshot(spec, now, world.sim_time, settings, world.start_positions, previous=before)
        assert snap["twin"]["velocities"] == choice
        with world_from_snapshot(snap) as twin:
            rates = twin.joint_velocities()
            if choice == "zero":
                assert np.abs(rates).max() < 1e-9
            else:
                expected = (np.asarray(now.joints.angles) - np.asarray(before.joints.angles)) / dt
                assert np.allclose(rates, expected, atol=1e-6) and np.abs(expected).max() > 0.1
            twin.run_action(3)
            after[choice] = float(np.linalg.norm(twin.body_positions() - truth, axis=1).max())
    print(f"body error after one more action: zero {after['zero'] * 1000:.1f} mm, "
          f"estimate {after['estimate'] * 1000:.1f} mm")
    assert all(math.isfinite(v) for v in after.values())


def _hostile_cases(world: World):
    m = measurement_of(world)
    j, p = m.joints, m.poses
    positions = np.asarray(p.positions)

    def poses(pos=positions, orn=p.orientations, stamp=p.stamp):
        return PoseReading(stamp, tuple(map(tuple, np.asarray(pos).tolist())), tuple(map(tuple, np.asarray(orn).tolist())))
    moved = positions.copy()
    moved[4, 2] += 0.05
    nan_angles = list(j.angles)
    nan_angles[3] = float("nan")
    zero_q = np.asarray(p.orientations).copy()
    zero_q[2] = 0.0
    return {
        "no joint_states received yet": Measurement(None, p),
        "no body_poses received yet": Measurement(j, None),
        "joint_states is stale": Measurement(JointReading(j.stamp - 2.0, j.names, j.angles), p),
        "body_poses is stale": Measurement(j, poses(stamp=p.stamp - 2.0)),
        "body_poses is stamped 3.000 s in the future": Measurement(j, poses(stamp=p.stamp + 3.0)),
        "joint_states has a non-finite stamp": Measurement(JointReading(float("nan"), j.names, j.angles), p),
        "joint_states positions has a NaN": Measurement(JointReading(j.stamp, j.names, tuple(nan_angles)), p),
        "body_poses positions has a NaN or infinite": Measurement(j, poses(pos=np.where(positions == positions[0, 0], np.inf, positions))),
        "joint_states has 18 names and 17 positions": Measurement(JointReading(j.stamp, j.names, j.angles[:17]), p),
        "joint_states lacks 1 of the model's joints (first: joint_9_yaw)": Measurement(JointReading(j.stamp, j.names[:17], j.angles[:17]), p),
        "joint_states names a joint twice": Measurement(JointReading(j.stamp, j.names[:17] + j.names[:1], j.angles), p),
        "body_poses positions has shape (9, 3)": Measurement(j, PoseReading(p.stamp, p.positions[:9], p.orientations[:9])),
        "body_poses orientation of body_2 is a zero quaternion": Measurement(j, poses(orn=zero_q)),
        "inconsistent measurement: body_4 is": Measurement(j, poses(pos=moved)),
    }


def test_every_hostile_measurement_fails_with_a_one_line_reason(moving_world):
    spec, world, _, _ = moving_world
    for expected, measurement in _hostile_cases(world).items():
        with pytest.raises(MeasurementError) as info:
            twin_snapshot(spec, measurement, world.sim_time, TwinSettings(max_age_s=0.5, tolerance_m=0.03))
        message = str(info.value)
        assert expected in message and "\n" not in message, (expected, message)


def test_consistency_tolerance_is_a_parameter(moving_world):
    spec, world, now, _ = moving_world
    moved = np.asarray(now.poses.positions).copy()
    moved[6] += [0.0, 0.0, 0.02]
    measurement = Measurement(now.joints, PoseReading(now.poses.stamp, tuple(map(tuple, moved.tolist())), now.poses.orientations))
    loose = twin_snapshot(spec, measurement, world.sim_time, TwinSettings(tolerance_m=0.05))
    assert 0.01 < loose["twin"]["max_residual_m"] < 0.05
    with pytest.raises(MeasurementError, match="body_6 is"):
        twin_snapshot(spec, measurement, world.sim_time, TwinSettings(tolerance_m=0.01))


@pytest.mark.parametrize("kwargs, message", [({"max_age_s": 0}, "max_age_s"), ({"tolerance_m": float("nan")}, "tolerance_m"),
                                             ({"velocities": "guess"}, "velocities must be one of zero, estimate")])
def test_bad_twin_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TwinSettings(**kwargs)
