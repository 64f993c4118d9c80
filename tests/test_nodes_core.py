"""The pure parts of the nodes: trajectory validation and following (JTC semantics) and the executor's
queue, expansion and events, on the real simulator where physics matters."""
import json

import numpy as np
import pytest

import snake_msgs_json
from snake_sim_node.core.actions import ActionSet
from snake_sim_node.core.executor import ActionExecutor
from snake_sim_node.core.expansion import expand
from snake_sim_node.core.limits import within_limits
from snake_sim_node.core.robot import RobotModel
from snake_sim_node.core.trajectory import TrajectoryError, TrajectoryFollower, validate


@pytest.fixture(scope="module")
def robot():
    return RobotModel.load()


@pytest.fixture(scope="module")
def actions(robot):
    return ActionSet.load(None, robot.pair_count)


def executor(robot, actions, **kw):
    return ActionExecutor(robot, actions, 60.0, **kw)


# --- trajectory validation ----------------------------------------------------------------------------
@pytest.mark.parametrize("names, times, positions, velocities, match", [
    (["joint_1_pitch", "elbow"], [0.1], [[0.1, 0.2]], [[]], "unknown joint"),
    (["joint_1_pitch", "joint_1_pitch"], [0.1], [[0.1, 0.2]], [[]], "duplicate"),
    (["joint_1_pitch", "joint_1_yaw"], [0.1], [[0.1]], [[]], "1 positions for 2 joints"),
    (["joint_1_pitch"], [0.1], [[0.1]], [[0.1, 0.2]], "velocities"),
    (["joint_1_pitch"], [0.1], [[float("nan")]], [[]], "non-finite"),
    (["joint_1_pitch"], [0.1], [[float("inf")]], [[]], "non-finite"),
    (["joint_1_pitch"], [0.1], [[5.0]], [[]], "beyond the joint limit"),
    (["joint_1_pitch"], [0.2, 0.1], [[0.1], [0.2]], [[], []], "strictly increasing"),
    (["joint_1_pitch"], [0.0, 0.1], [[0.1], [0.2]], [[], []], "first point"),
])
@pytest.mark.reliability("topic: joint_commands", "mismatched lengths, unknown/duplicate joints, NaN/inf, non-increasing times, beyond limits: TrajectoryError with the reason")
def test_malformed_trajectories_are_rejected_with_the_reason(robot, names, times, positions, velocities, match):
    with pytest.raises(TrajectoryError, match=match):
        validate(names, times, positions, velocities, robot)


@pytest.mark.reliability("topic: joint_commands", "an infeasible whole configuration: rejected")
def test_an_infeasible_whole_configuration_is_rejected(robot):
    q = np.zeros(robot.joint_count)
    q[0] = q[1] = 0.99 * robot.joint_limit   # pitch and yaw of pair 1 both near the limit
    with pytest.raises(TrajectoryError, match="infeasible"):
        validate(robot.joint_names, [0.0], [q.tolist()], [[]], robot)


def test_follower_is_a_set_point_then_follows_time_from_start_and_cancels(robot):
    held = np.zeros(robot.joint_count)
    f = TrajectoryFollower(robot.joint_count)
    f.replace(validate(["joint_2_yaw"], [0.0], [[0.3]], [[]], robot), held, now=1.0)
    assert f.targets(held, 1.0 + 1 / 60)[robot.joint_names.index("joint_2_yaw")] == 0.3   # now
    assert f.targets(held, 1.0 + 1 / 60)[0] == 0.0                                        # others held
    traj = validate(["joint_1_pitch"], [0.5, 1.0], [[0.2], [0.4]], [[], []], robot, start=2.0)
    f.replace(traj, held, now=1.5)
    assert f.targets(held, 1.9)[0] == 0.0                     # stamped in the future: not started
    assert f.targets(held, 2.25)[0] == pytest.approx(0.1)     # halfway from the held 0 to the first point
    assert f.targets(held, 2.75)[0] == pytest.approx(0.3)
    assert f.targets(held, 5.0)[0] == 0.4 and f.finished(5.0)
    f.replace(validate([], [], [], [], robot), held, now=5.0)   # empty: cancel
    assert f.active is None and f.targets(held, 6.0)[0] == 0.0


def test_following_an_expansion_as_a_trajectory_is_the_core_run_action_bit_for_bit(flat_world, actions):
    """The sim node samples a trajectory at each tick's end time: row k at start + (k + 1) / rate."""
    world, robot = flat_world, flat_world.robot
    saved = world.save()
    world.run_action(16)
    expected = world.body_positions(), world.joint_angles()
    world.restore(saved)
    rows = expand(world.joint_angles(), actions[16], robot, actions, 60.0)
    start = 12.345
    traj = validate(robot.joint_names, (np.arange(1, len(rows) + 1) / 60.0).tolist(), rows.tolist(),
                    [[]] * len(rows), robot, start=start)
    f = TrajectoryFollower(robot.joint_count)
    f.replace(traj, world.targets, start)
    for k in range(len(rows)):
        world.tick(f.targets(world.targets, start + (k + 1) / 60.0))
    assert np.array_equal(world.body_positions(), expected[0])
    assert np.array_equal(world.joint_angles(), expected[1])


# --- executor core ------------------------------------------------------------------------------------
@pytest.mark.reliability("topic: atomic_action", "out-of-range ids rejected with the valid range, queue untouched")
def test_invalid_ids_are_rejected_with_a_reason(robot, actions):
    ex = executor(robot, actions)
    for bad in (-1, 35, 1000):
        (event,) = ex.submit(bad, 0.0)
        assert event["event"] == "rejected" and event["id"] == bad and "0..34" in event["reason"]
        snake_msgs_json.validate(event, "action_status")
    assert not ex.queue


@pytest.mark.reliability("load: executor queue", "a full queue answers dropped; stop empties it")
def test_queue_overflow_drops_and_stop_empties_the_queue(robot, actions):
    ex = executor(robot, actions, queue_size=2)
    events = [e for a in (1, 2, 3) for e in ex.submit(a, 0.0)]
    assert [e["event"] for e in events] == ["queued", "queued", "dropped"]
    assert "queue full" in events[2]["reason"]
    _, started = ex.on_state(np.zeros(robot.joint_count), 0.0)
    assert [e["event"] for e in started] == ["started"] and ex.active.id == 1
    stopped = ex.stop(0.1)
    assert [(e["event"], e["id"]) for e in stopped] == [("dropped", 1), ("dropped", 2)]
    assert not ex.queue and ex.active is None


@pytest.mark.parametrize("mode", ["stream", "trajectory"])
def test_stream_follows_the_clock_and_ends_done_after_the_last_tick(robot, actions, mode):
    ex = executor(robot, actions, mode=mode)
    ex.submit(3, 0.0)
    q0 = np.zeros(robot.joint_count)
    rows = expand(q0, actions[3], robot, actions, 60.0)
    command, events = ex.on_state(q0, 1.0)
    assert events[0]["event"] == "started"
    if mode == "trajectory":
        assert command.start == 1.0 and np.array_equal(command.positions, rows)
        assert np.allclose(command.times, np.arange(1, len(rows) + 1) / 60.0)
    else:
        assert np.array_equal(command.positions[0], rows[0]) and command.start is None
        sent = [command.positions[0]]
        for k in range(1, len(rows)):
            command, _ = ex.on_state(q0, 1.0 + k / 60.0)
            sent.append(command.positions[0])
        assert np.array_equal(np.array(sent), rows)
    command, events = ex.on_state(q0, 1.0 + (len(rows) - 1) / 60.0 + 1e-3)
    assert not any(e["event"] == "done" for e in events)
    _, events = ex.on_state(q0, 1.0 + len(rows) / 60.0)
    assert [e["event"] for e in events] == ["done"]


@pytest.mark.reliability("topic: joint_states", "any measured state (beyond limits): every command within limits")
def test_nothing_sent_exceeds_a_limit_whatever_the_measured_state(robot, actions):
    """A measured state beyond the limits (a robot pushed by hand, a bad sensor) still gives feasible commands."""
    rng = np.random.default_rng(0)
    ex = executor(robot, actions, mode="trajectory")
    for action_id in range(len(actions)):
        ex.submit(action_id, 0.0)
        state = rng.uniform(-3, 3, robot.joint_count)
        state[rng.integers(robot.joint_count)] = np.nan
        command, _ = ex.on_state(state, float(action_id))
        assert all(within_limits(row, robot) for row in command.positions), action_id
        ex.stop(float(action_id))
    assert within_limits(ex.hold(np.full(robot.joint_count, 9.0)).positions[0], robot)


@pytest.mark.reliability("fault: sim vanishes (core)", "halted once, hold, resumed when states return")
def test_lost_states_halt_once_and_resume(robot, actions):
    ex = executor(robot, actions)
    ex.submit(1, 0.0)
    ex.submit(2, 0.0)
    ex.on_state(np.zeros(robot.joint_count), 0.0)
    events = ex.lost_states(0.5, 1.2)
    assert [e["event"] for e in events] == ["dropped", "dropped", "halted"]
    assert "joint_states lost" in events[0]["reason"] and ex.lost_states(0.6, 1.3) == []
    _, events = ex.on_state(np.zeros(robot.joint_count), 2.0)
    assert [e["event"] for e in events] == ["resumed"]
    assert json.loads(snake_msgs_json.encode(events[0], "action_status"))["id"] is None


# --- node start-up with bad parameters: one line, exit 2, before anything runs ---------------------------
@pytest.mark.parametrize("node, args, match", [
    ("sim_node", ["-p", "terrain:=atlantis"], "atlantis"),
    ("sim_node", ["-p", "real_time_factor:=-1.0"], "real_time_factor"),
    ("executor_node", ["-p", "mode:=teleport"], "parameter mode: 'teleport' is not one of stream, trajectory"),
    ("executor_node", ["-p", "queue_size:=0"], "queue_size"),
])
@pytest.mark.reliability("parameters at start-up", "unknown terrain / out of range / bad mode: one line, exit 2")
def test_a_node_with_a_bad_parameter_says_why_and_exits_2(node, args, match):
    from conftest import fresh_ros_env, run_snake

    out = run_snake(node, "--ros-args", *args, timeout=60, env=fresh_ros_env())
    assert out.returncode == 2, out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith(f"{node}: error:") and match in last


@pytest.mark.reliability("CLI arguments", "missing parameter file: exit 2, nothing started")
def test_snake_launch_refuses_a_missing_parameter_file(tmp_path):
    from conftest import run_snake

    out = run_snake("launch", "--params", str(tmp_path / "nope.yaml"), "--no-record", timeout=60)
    assert out.returncode == 2 and "no such parameter file" in out.stderr


def test_launch_passes_its_parameters_to_every_node_as_a_wildcard_section(tmp_path):
    """`snake launch --ros-args -p backend:=local` is for the nodes that have `backend`: the launcher moves its -p
    into a `/**` section, which a node without the parameter ignores (as in ROS 2), while a -p or a named
    section for one node is still checked (an unknown one stops that node)."""
    import yaml

    from snake_cli.node_commands import shared_parameters
    from snake_ros.parameters import wildcard_only_keys

    args = shared_parameters(["-p", "backend:=local", "-p", "workers:=1", "--log-level", "warn"], tmp_path)
    assert args[0] == "--params-file" and args[2:] == ["--log-level", "warn"]
    assert yaml.safe_load(open(args[1])) == {"/**": {"ros__parameters": {"backend": "local", "workers": 1}}}
    assert wildcard_only_keys(args) == {"backend", "workers"}
    own = tmp_path / "own.yaml"
    own.write_text("/snake/sim_node:\n  ros__parameters:\n    workers: 2\n")
    assert wildcard_only_keys([*args, "--params-file", str(own), "-p", "backend:=ray"]) == set()
