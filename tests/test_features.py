"""The 94 features against hand-computed cases, and on the real simulator."""
from __future__ import annotations

import numpy as np
import pytest

from snake_planner_node.core.features import (FEATURE_COUNT, FEATURE_NAMES, canonical_quat, features_from_poses,
                                         quat_multiply, state_features)
from snake_sim_node.core.robot import RobotModel
from snake_sim_node.core.terrain import Rock, Terrain

ROBOT = RobotModel.load()
R = ROBOT.body_half_width
L = ROBOT.body_length
FLAT = Terrain("flat", 0, ())


def straight(z: float = R) -> tuple[np.ndarray, np.ndarray]:
    """The straight snake along x, head at +x, resting on the ground, identity orientation."""
    pos = np.zeros((10, 3))
    pos[:, 0] = (4.5 - np.arange(10)) * L
    pos[:, 2] = z
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (10, 1))
    return pos, quats


def yaw_quat(angle: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)])


def test_names_and_layout():
    assert len(FEATURE_NAMES) == FEATURE_COUNT == 94 and len(set(FEATURE_NAMES)) == 94
    assert FEATURE_NAMES[0] == "body_0_x_tail" and FEATURE_NAMES[69] == "body_9_qw_tail"
    assert FEATURE_NAMES[70:74] == ["tail_qx_world", "tail_qy_world", "tail_qz_world", "tail_qw_world"]
    assert FEATURE_NAMES[74] == "body_0_clearance" and FEATURE_NAMES[93] == "body_9_clearance_ahead"


def test_straight_snake_on_flat_ground():
    pos, quats = straight()
    f = features_from_poses(pos, quats, FLAT, ROBOT)
    assert f.dtype == np.float64 and f.shape == (94,)
    config = f[:70].reshape(10, 7)
    # body i sits (9 - i) body lengths ahead of the tail along the tail's x axis
    np.testing.assert_allclose(config[:, 0], (9 - np.arange(10)) * L, atol=1e-12)
    np.testing.assert_allclose(config[:, 1:3], 0.0, atol=1e-12)
    np.testing.assert_allclose(config[:, 3:], np.tile([0, 0, 0, 1.0], (10, 1)), atol=1e-12)
    np.testing.assert_allclose(f[70:74], [0, 0, 0, 1.0])
    np.testing.assert_allclose(f[74:94], 0.0, atol=1e-12)   # resting on the surface, flat ahead


def test_rotated_snake_keeps_its_shape_features():
    pos, quats = straight()
    # a bent snake: body 0 turned 30 degrees about z
    quats[0] = yaw_quat(np.radians(30))
    base = features_from_poses(pos, quats, FLAT, ROBOT)
    angle = np.radians(90)
    rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    pos_r = pos @ rot.T + np.array([0.3, -0.2, 0.0])
    quats_r = quat_multiply(yaw_quat(angle)[None, :], quats)
    f = features_from_poses(pos_r, -quats_r, FLAT, ROBOT)    # and the opposite quaternion sign
    np.testing.assert_allclose(f[:70], base[:70], atol=1e-12)
    np.testing.assert_allclose(f[70:74], [0, 0, np.sin(angle / 2), np.cos(angle / 2)], atol=1e-12)
    np.testing.assert_allclose(f[74:], base[74:], atol=1e-12)
    # body 0's quaternion relative to the tail: 30 degrees about z
    np.testing.assert_allclose(f[3:7], yaw_quat(np.radians(30)), atol=1e-12)


def test_tail_pitched_up_frame():
    pos, quats = straight()
    # tail pitched: rotated +90 degrees about y, so its x axis points down (-z) in the world
    quats[9] = [0.0, np.sin(np.pi / 4), 0.0, np.cos(np.pi / 4)]
    f = features_from_poses(pos, quats, FLAT, ROBOT)
    # body 0 lies 0.9 m along world +x = the tail's +z axis
    np.testing.assert_allclose(f[0:3], [0.0, 0.0, 0.9], atol=1e-12)


def test_snake_beside_a_step():
    # a 0.03 m step whose near edge is at y = 0.04: one body width (0.05 m) ahead of y = 0 lies on it
    step = Terrain("step", 0, (Rock(x=0.0, y=1.04, size_x=3.0, size_y=2.0, height=0.03),))
    pos, quats = straight()
    pos[0, 2] = R + 0.03      # the head lifted onto the step's height, still beside it
    f = features_from_poses(pos, quats, step, ROBOT)
    np.testing.assert_allclose(f[74:84], [0.03] + [0.0] * 9, atol=1e-12)
    np.testing.assert_allclose(f[84:94], [0.0] + [-0.03] * 9, atol=1e-12)
    # a body standing on the step reads 0 under it
    pos2 = pos.copy()
    pos2[:, 1] = 0.5
    pos2[:, 2] = R + 0.03
    f2 = features_from_poses(pos2, quats, step, ROBOT)
    np.testing.assert_allclose(f2[74:94], 0.0, atol=1e-12)


def test_canonical_quaternion_sign():
    q = np.array([[0.1, 0.2, 0.3, -0.9], [0.5, 0.5, 0.5, 0.5], [0.0, -1.0, 0.0, 0.0]])
    c = canonical_quat(q)
    assert np.all(c[:2, 3] >= 0)
    np.testing.assert_allclose(c[2], [0.0, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(canonical_quat(-q), c)


def test_bad_poses_are_refused():
    pos, quats = straight()
    with pytest.raises(ValueError, match="expected positions"):
        features_from_poses(pos[:9], quats, FLAT, ROBOT)
    pos[3, 1] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        features_from_poses(pos, quats, FLAT, ROBOT)


def test_state_features_on_the_simulator(flat_world):
    f = state_features(flat_world)
    assert f.shape == (94,) and np.all(np.isfinite(f))
    np.testing.assert_allclose(f[74:94], 0.0, atol=0.005)     # settled on flat ground
    np.testing.assert_allclose(f[0:70:7], (9 - np.arange(10)) * L, atol=0.01)  # straight along x
    flat_world.run_action(3)   # head turn toward +y changes the head's relative yaw
    g = state_features(flat_world)
    assert np.linalg.norm(g[3:7] - f[3:7]) > 0.05
    flat_world.reset()
    np.testing.assert_allclose(state_features(flat_world), f, atol=1e-9)


def test_the_extended_feature_set_is_named_and_deterministic(flat_world):
    from snake_planner_node.core.features import FEATURE_SETS, FeatureSetError, feature_matrix, feature_names, world_features

    names = feature_names("extended")
    assert names[:94] == FEATURE_NAMES and len(names) == 94 + 18 + 18 + 35 == len(set(names))
    assert names[94] == "joint_1_pitch" and names[112] == "abs_joint_1_pitch" and names[129] == "abs_joint_9_yaw"
    assert names[130] == "previous_action_0" and names[-1] == "previous_action_34"
    assert set(FEATURE_SETS) == {"paper", "extended", "extended_tier", "extended_tier3", "extended_terrain"}
    with pytest.raises(FeatureSetError, match="unknown feature set 'fancy'"):
        feature_names("fancy")
    flat_world.run_action(3)                      # head turned left: a joint is off zero
    f = world_features(flat_world, 3, "extended")
    assert f.shape == (165,) and np.array_equal(f, world_features(flat_world, 3, "extended"))
    np.testing.assert_array_equal(f[:94], state_features(flat_world))
    np.testing.assert_array_equal(f[94:112], flat_world.joint_angles())
    np.testing.assert_array_equal(f[112:130], np.abs(flat_world.joint_angles()))
    assert f[130 + 3] == 1.0 and f[130:].sum() == 1.0
    assert world_features(flat_world, None, "extended")[130:].sum() == 0.0     # the start: no previous action
    np.testing.assert_array_equal(world_features(flat_world, 3, "paper"), state_features(flat_world))
    rows = feature_matrix(np.tile(f[:94], (3, 1)), np.tile(f[94:112], (3, 1)), np.array([-1, 0, 34]), "extended")
    assert rows.shape == (3, 165) and rows[0, 130:].sum() == 0 and rows[1, 130] == 1 and rows[2, 164] == 1


def test_the_tier_aware_features_say_whether_the_action_ends_its_tier(flat_world):
    """extended_tier = extended + tier_last + tier_last x bend, from the actions left in the tier."""
    from snake_planner_node.core.features import feature_matrix, feature_names, world_features

    names = feature_names("extended_tier")
    assert names[:165] == feature_names("extended") and names[165:] == ["tier_last", "tier_last_x_bend"]
    flat_world.run_action(3)
    bend = float(np.abs(flat_world.joint_angles()).sum())
    assert bend > 0.05
    last = world_features(flat_world, 3, "extended_tier", remaining=1)
    more = world_features(flat_world, 3, "extended_tier", remaining=2)
    np.testing.assert_array_equal(last[:165], world_features(flat_world, 3, "extended"))
    assert last[165] == 1.0 and abs(last[166] - bend) < 1e-12
    assert more[165] == 0.0 and more[166] == 0.0
    assert world_features(flat_world, 3, "extended_tier")[165] == 0.0          # unknown: not the last
    rows = feature_matrix(np.tile(last[:94], (3, 1)), np.tile(last[94:112], (3, 1)), np.array([3, 3, 3]),
                          "extended_tier", np.array([1, 2, 3]))
    assert rows.shape == (3, 167) and rows[:, 165].tolist() == [1.0, 0.0, 0.0]


def test_the_tier3_features_also_say_whether_the_action_is_a_deep_tiers_first(flat_world):
    """extended_tier3 = extended_tier + tier_root (3 or more actions left) + tier_root x bend."""
    from snake_planner_node.core.features import feature_matrix, feature_names, world_features

    names = feature_names("extended_tier3")
    assert names[:167] == feature_names("extended_tier") and names[167:] == ["tier_root", "tier_root_x_bend"]
    flat_world.run_action(3)
    bend = float(np.abs(flat_world.joint_angles()).sum())
    root = world_features(flat_world, 3, "extended_tier3", remaining=3)
    np.testing.assert_array_equal(root[:167], world_features(flat_world, 3, "extended_tier", remaining=3))
    assert root[167] == 1.0 and abs(root[168] - bend) < 1e-12 and root[165] == 0.0
    rows = feature_matrix(np.tile(root[:94], (4, 1)), np.tile(root[94:112], (4, 1)), np.array([3, 3, 3, 3]),
                          "extended_tier3", np.array([1, 2, 3, 4]))
    assert rows.shape == (4, 169) and rows[:, 165].tolist() == [1, 0, 0, 0] and rows[:, 167].tolist() == [0, 0, 1, 1]
    assert world_features(flat_world, 3, "extended_tier3")[165:].tolist() == [0.0, 0.0, 0.0, 0.0]   # unknown


def test_the_terrain_features_see_the_highest_rock_in_each_band_ahead():
    """terrain_ahead against a hand-placed rock: per body, the highest ground 5-15 and 15-35 cm ahead (+y)
    above its underside; bodies beside the rock, and the band the rock is not in, read 0."""
    from snake_planner_node.core.features import TERRAIN_AHEAD_NAMES, terrain_ahead_from_poses

    assert len(TERRAIN_AHEAD_NAMES) == 20 == len(set(TERRAIN_AHEAD_NAMES))
    assert TERRAIN_AHEAD_NAMES[:3] == ["body_0_rise_near", "body_0_rise_far", "body_1_rise_near"]
    pos, _ = straight()
    # a 4 cm rock 20-40 cm ahead of the bodies with |x| <= 0.10 (the smallest rock of a rubble field is 4 cm)
    rock = Terrain("rock", 0, (Rock(x=0.0, y=0.30, size_x=0.20, size_y=0.20, height=0.04),))
    rise = terrain_ahead_from_poses(pos, rock, ROBOT).reshape(10, 2)
    under = np.abs(pos[:, 0]) <= 0.10
    assert 0 < under.sum() < 10
    np.testing.assert_allclose(rise[under, 1], 0.04, atol=1e-12)   # the far band reaches it
    np.testing.assert_allclose(rise[~under], 0.0, atol=1e-12)      # bodies beside it see open ground
    np.testing.assert_allclose(rise[:, 0], 0.0, atol=1e-12)        # the near band (5-15 cm) is clear
    # the snake moved up to 10 cm from the rock: now the near band sees it too; a body lifted 1 cm reads 1 cm less
    closer = pos.copy()
    closer[:, 1] = 0.10
    closer[0, 2] += 0.01
    rise = terrain_ahead_from_poses(closer, rock, ROBOT).reshape(10, 2)
    np.testing.assert_allclose(rise[under, 0], 0.04 - 0.01 * (np.arange(10)[under] == 0), atol=1e-12)
    # a rock only 2 cm deep in y between two samples of 1 cm spacing is still seen
    thin = Terrain("thin", 0, (Rock(x=0.0, y=0.255, size_x=0.20, size_y=0.02, height=0.03),))
    np.testing.assert_allclose(terrain_ahead_from_poses(pos, thin, ROBOT).reshape(10, 2)[under, 1], 0.03, atol=1e-12)
    with pytest.raises(ValueError, match="expected finite body positions"):
        terrain_ahead_from_poses(pos[:9], rock, ROBOT)


def test_the_terrain_feature_set_on_the_simulator(flat_world):
    """extended_terrain = extended_tier + terrain_ahead of the world; on flat ground the ground ahead is level
    with the bodies' undersides; rows without the terrain column are refused, not filled in."""
    from snake_planner_node.core.features import (FeatureSetError, feature_matrix, feature_names, terrain_ahead,
                                                  world_features)
    from snake_sim_node.core.spec import WorldSpec
    from snake_sim_node.core.world import World

    names = feature_names("extended_terrain")
    assert names[:167] == feature_names("extended_tier") and len(names) == 187 == len(set(names))
    flat_world.run_action(3)
    f = world_features(flat_world, 3, "extended_terrain", remaining=1)
    np.testing.assert_array_equal(f[:167], world_features(flat_world, 3, "extended_tier", remaining=1))
    np.testing.assert_array_equal(f[167:], terrain_ahead(flat_world))
    np.testing.assert_allclose(f[167:], 0.0, atol=0.005)
    with World(WorldSpec.load("big_rock", 0)) as world:     # a 6 cm rock 20-40 cm ahead of the middle bodies
        rise = terrain_ahead(world).reshape(10, 2)
        assert np.all(rise[:, 0] < 0.005) and rise[:, 1].max() > 0.05 and rise[0, 1] < 0.005
    with pytest.raises(FeatureSetError, match="terrain_ahead"):
        feature_matrix(f[None, :94], f[None, 94:112], np.array([3]), "extended_terrain", 1,
                       np.full((1, 20), np.nan))
