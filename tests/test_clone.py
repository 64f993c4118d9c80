"""The simulator clone: in-process save/restore is bit-identical; a snapshot rebuilt in another process
matches the original (measured tolerance: docs/performance.md)."""
import json
import subprocess
import sys

import numpy as np
import pytest

import snake_msgs_json
from snake_sim_node.core.clone import SnapshotError, snapshot, world_from_snapshot
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import World

from conftest import REPO

CLONE_TOLERANCE_M = 1e-9     # measured: 0.0 m over 9 actions on rubble (bench/physics.py); margin for other CPUs
SEQUENCE = [17, 18, 15, 16, 5, 3, 0, 23]


@pytest.fixture
def rubble_world():
    with World(WorldSpec.load("rubble", 7)) as world:
        for action_id in [15, 16, 17, 18, 15, 16]:
            world.run_action(action_id)
        yield world


def test_same_state_same_action_twice_is_bit_identical(rubble_world):
    saved = rubble_world.save()
    results = []
    for _ in range(3):
        rubble_world.restore(saved)
        for action_id in SEQUENCE:
            rubble_world.run_action(action_id)
        results.append(rubble_world.body_poses())
    for positions, quats in results[1:]:
        assert np.array_equal(positions, results[0][0]) and np.array_equal(quats, results[0][1])
    saved.release()


def test_child_from_saved_parent_equals_straight_run():
    """Tree search runs a child from its parent's saved state; that equals running the path from the root."""
    spec = WorldSpec.load("rubble", 2)
    with World(spec) as straight, World(spec) as tree:
        for action_id in SEQUENCE:
            straight.run_action(action_id)
        for action_id in SEQUENCE[:4]:
            tree.run_action(action_id)
        parent = tree.save()
        tree.run_action(1)                       # a sibling branch, then back to the parent
        tree.run_action(2)
        tree.restore(parent)
        for action_id in SEQUENCE[4:]:
            tree.run_action(action_id)
        assert np.array_equal(tree.body_positions(), straight.body_positions())
        assert tree.sim_time == pytest.approx(straight.sim_time)


def test_restore_resends_motor_targets(rubble_world):
    """PyBullet's saved state leaves out motor targets: a restore after other commands must bring them back."""
    saved = rubble_world.save()
    rubble_world.run_action(15)
    after_a = rubble_world.body_positions()
    rubble_world.restore(saved)
    rubble_world.command(np.full(18, 1.0))      # clobber the motors
    rubble_world.restore(saved)
    rubble_world.run_action(15)
    assert np.array_equal(rubble_world.body_positions(), after_a)


def test_snapshot_is_json_and_valid_against_its_schema(rubble_world):
    snap = snapshot(rubble_world)
    text = json.dumps(snap, allow_nan=False)
    snake_msgs_json.validate(json.loads(text), "snapshot")
    assert snap["observed"]["joint_names"] == rubble_world.robot.joint_names


def test_snapshot_rebuilt_in_another_process_matches(rubble_world, tmp_path):
    path = tmp_path / "snapshot.json"
    path.write_text(json.dumps(snapshot(rubble_world)))
    code = (
        "import json, sys\n"
        "from snake_sim_node.core.clone import world_from_snapshot\n"
        f"w = world_from_snapshot(json.load(open({str(path)!r})))\n"
        f"for a in {SEQUENCE!r}: w.run_action(a)\n"
        "print(json.dumps({'positions': w.body_positions().tolist(), 'angles': w.joint_angles().tolist(), 't': w.sim_time}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120, check=True)
    other = json.loads(out.stdout.strip().splitlines()[-1])
    for action_id in SEQUENCE:
        rubble_world.run_action(action_id)
    assert np.max(np.abs(np.array(other["positions"]) - rubble_world.body_positions())) <= CLONE_TOLERANCE_M
    assert np.max(np.abs(np.array(other["angles"]) - rubble_world.joint_angles())) <= CLONE_TOLERANCE_M
    assert other["t"] == pytest.approx(rubble_world.sim_time)


def test_rebuilt_clone_keeps_episode_start_and_metrics(rubble_world):
    with world_from_snapshot(snapshot(rubble_world)) as clone:
        assert clone.metrics() == rubble_world.metrics()
        assert np.array_equal(clone.start_positions, rubble_world.start_positions)


@pytest.mark.reliability("payload: snapshot", "SnapshotError with the reason; no world left behind")
@pytest.mark.parametrize("mutate, message", [
    (lambda s: s.__setitem__("schema", "snake_atomic/snapshot@9"), "not a snake_atomic/snapshot@1"),
    (lambda s: s["state"].__setitem__("bullet", "%%%not base64"), "malformed snapshot"),
    (lambda s: s["state"].__setitem__("targets", [0.0] * 3), "wrong shape"),
    (lambda s: s["state"].__setitem__("bullet", "AAAA"), "does not load"),
    (lambda s: s["spec"].pop("terrain"), "malformed snapshot"),
])
def test_bad_snapshot_is_refused_with_a_reason(rubble_world, mutate, message):
    snap = json.loads(json.dumps(snapshot(rubble_world)))
    mutate(snap)
    with pytest.raises(SnapshotError, match=message):
        world_from_snapshot(snap)
