"""The 35 atomic actions as data, and their expansion: a pure function of (current angles, action)."""
import numpy as np
import pytest

from snake_sim_node.core.actions import ActionSet
from snake_config.loader import ConfigError, config_file, load_yaml
from snake_sim_node.core.expansion import expand, tick_count
from snake_sim_node.core.limits import infeasible_pairs, make_feasible, within_limits
from snake_sim_node.core.physics import PhysicsSettings
from snake_sim_node.core.robot import RobotModel

ROBOT = RobotModel.load()
ACTIONS = ActionSet.load()
RATE = PhysicsSettings.load().control_rate


def random_angles(rng, scale=0.6):
    return make_feasible(rng.uniform(-scale, scale, ROBOT.joint_count) * ROBOT.joint_limit, ROBOT)


def test_thirty_five_actions_with_stable_ids_and_one_relax():
    assert len(ACTIONS) == 35 and ACTIONS.ids == list(range(35))
    assert ACTIONS[0].name == "relax"
    relax_all = [a for a in ACTIONS.actions if a.kind == "relax" and set(a.params["axes"]) == {"pitch", "yaw"}]
    assert [a.name for a in relax_all] == ["relax"]
    categories = {a.category for a in ACTIONS.actions}
    assert {"head", "follow_the_leader", "tail", "sidewinding", "body", "relax"} <= categories
    for name in ("head_lift", "follow_pitch", "tail_up_and_over", "sidewind_left_0", "sidewind_right_3"):
        ACTIONS.by_name(name)


@pytest.mark.reliability("core: action ids", "unknown / wrong-type id refused with the valid range")
@pytest.mark.parametrize("bad", [-1, 35, 1.0, True, "3"])
def test_unknown_action_id_is_refused(bad):
    with pytest.raises(ValueError, match="unknown atomic action id"):
        ACTIONS.get(bad)


@pytest.mark.parametrize("action_id", range(35))
def test_every_expansion_stays_in_limits_and_feasible(action_id):
    rng = np.random.default_rng(action_id)
    action = ACTIONS[action_id]
    for trial in range(20):
        start = random_angles(rng, scale=1.0 if trial % 2 else 0.3)
        stream = expand(start, action, ROBOT, ACTIONS, RATE)
        assert stream.shape == (tick_count(action, RATE), ROBOT.joint_count)
        assert np.all(np.isfinite(stream))
        assert np.all(np.abs(stream) <= ROBOT.joint_limit + 1e-12)
        assert not infeasible_pairs(stream.reshape(len(stream), -1, 2).reshape(-1), ROBOT).any()


def test_expansion_is_pure_and_deterministic():
    rng = np.random.default_rng(3)
    start = random_angles(rng)
    copy = start.copy()
    for action in ACTIONS.actions:
        a = expand(start, action, ROBOT, ACTIONS, RATE)
        b = expand(start, action, ROBOT, ACTIONS, RATE)
        assert np.array_equal(a, b)
    assert np.array_equal(start, copy)   # input not modified


@pytest.mark.parametrize("action", [a for a in ACTIONS.actions if a.kind == "delta"], ids=lambda a: a.name)
def test_delta_actions_move_exactly_the_named_joints_by_the_yaml_amount(action):
    start = np.zeros(ROBOT.joint_count)
    end = expand(start, action, ROBOT, ACTIONS, RATE)[-1]
    expected = np.zeros(ROBOT.joint_count)
    for axis in ("pitch", "yaw"):
        for joint, value in action.params[axis].items():
            expected[ROBOT.joint_index(joint, axis)] = value
    assert np.allclose(end, expected)
    # from a bent start the change is the same (it is a *change* of angles)
    bent = np.full(ROBOT.joint_count, 0.1)
    assert np.allclose(expand(bent, action, ROBOT, ACTIONS, RATE)[-1] - bent, expected)


def test_delta_is_eased_monotonically():
    stream = expand(np.zeros(18), ACTIONS.by_name("head_lift"), ROBOT, ACTIONS, RATE)
    j = ROBOT.joint_index(1, "pitch")
    assert np.all(np.diff(stream[:, j]) >= 0) and stream[-1, j] == pytest.approx(0.5)
    assert np.diff(stream[:, j])[0] < np.diff(stream[:, j])[len(stream) // 2]   # slow start


def test_delta_is_clamped_at_the_limit():
    start = np.zeros(18)
    start[ROBOT.joint_index(1, "pitch")] = 1.4
    end = expand(start, ACTIONS.by_name("head_lift"), ROBOT, ACTIONS, RATE)[-1]
    assert end[ROBOT.joint_index(1, "pitch")] == pytest.approx(ROBOT.joint_limit)


def test_relax_shrinks_every_joint_geometrically():
    rng = np.random.default_rng(1)
    start = random_angles(rng)
    action = ACTIONS.by_name("relax")
    stream = expand(start, action, ROBOT, ACTIONS, RATE)
    rate = action.params["rate"]
    ratios = stream[1:] / stream[:-1]
    assert np.allclose(ratios, 1 - rate)
    assert np.allclose(stream[0], start * (1 - rate))


def test_straighten_yaw_leaves_pitch_alone():
    start = np.full(18, 0.3)
    end = expand(start, ACTIONS.by_name("straighten_yaw"), ROBOT, ACTIONS, RATE)[-1]
    assert np.allclose(end[0::2], 0.3) and np.all(np.abs(end[1::2]) < 0.3 * 0.1)


def test_follow_the_leader_passes_the_pitch_shape_toward_the_tail():
    start = np.zeros(18)
    start[ROBOT.joint_index(1, "pitch")] = -0.5
    start[ROBOT.joint_index(1, "yaw")] = 0.2
    end = expand(start, ACTIONS.by_name("follow_pitch"), ROBOT, ACTIONS, RATE)[-1]
    pitch = end[0::2]
    assert pitch[0] == pytest.approx(-0.5) and pitch[1] == pytest.approx(-0.5) and np.allclose(pitch[2:], 0)
    assert end[1] == pytest.approx(0.2)    # yaw untouched
    cleared = expand(start, ACTIONS.by_name("follow_pitch_clear"), ROBOT, ACTIONS, RATE)[-1][0::2]
    assert cleared[0] == pytest.approx(0) and cleared[1] == pytest.approx(-0.5)


def test_four_sidewinding_quarters_chain_into_one_continuous_cycle():
    q = np.zeros(18)
    ends = []
    for name in ("sidewind_left_0", "sidewind_left_1", "sidewind_left_2", "sidewind_left_3", "sidewind_left_0"):
        stream = expand(q, ACTIONS.by_name(name), ROBOT, ACTIONS, RATE)
        if ends:
            assert np.max(np.abs(stream[0] - ends[-1])) < 0.1   # no jump between quarters
        q = stream[-1]
        ends.append(q)
    assert np.allclose(ends[0], ends[4])    # one cycle later the shape repeats
    assert not np.allclose(ends[0], ends[2])


@pytest.mark.reliability("core: joint targets", "NaN / infeasible / beyond-limit targets made safe")
def test_make_feasible_projects_pairs_out_of_the_infeasible_corner():
    q = np.zeros(18)
    q[0], q[1] = 1.5, -1.45          # both near the limit: infeasible
    assert infeasible_pairs(q, ROBOT)[0]
    fixed = make_feasible(q, ROBOT)
    assert within_limits(fixed, ROBOT)
    assert fixed[0] == pytest.approx(1.5)   # the larger one kept, the smaller one brought back
    assert abs(fixed[1]) == pytest.approx(ROBOT.infeasible_fraction * ROBOT.joint_limit)
    assert np.all(np.isfinite(make_feasible(np.full(18, np.nan), ROBOT)))


@pytest.mark.reliability("config: atomic_actions.yaml", "bad ids, joints, rates: ConfigError naming the entry")
def test_action_file_errors_are_specific():
    data = load_yaml(config_file("atomic_actions.yaml"))
    data["actions"][3]["id"] = 7
    with pytest.raises(ConfigError, match=r"actions\[3\]: ids must be 0..n-1"):
        ActionSet.from_dict(data)
    data = load_yaml(config_file("atomic_actions.yaml"))
    data["actions"][1]["delta"]["pitch"][12] = 0.5
    with pytest.raises(ConfigError, match=r"actions\[1\]\.delta\.pitch: bad joint 12 \(joint 1..9"):
        ActionSet.from_dict(data)
    data = load_yaml(config_file("atomic_actions.yaml"))
    data["actions"][0]["relax"]["rate"] = 2
    with pytest.raises(ConfigError, match=r"actions\[0\]\.relax\.rate: 2 is greater than the maximum of 1"):
        ActionSet.from_dict(data)
