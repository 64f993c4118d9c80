"""Issue 13's optimisations change no result: the vectorised expansion, the batched make_feasible and the
SVM ranker's no-op test give bit for bit what the straightforward code gave (snake_sim_node/core/reference_impl.py, the
code they replaced), on random joint vectors and on states of the real simulator; a beam search with the
SVM ranker plans the same actions with the same rewards through either path."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from snake_sim_node.core import reference_impl as ref  # noqa: E402

from snake_sim_node.core.expansion import expand  # noqa: E402
from snake_sim_node.core.limits import make_feasible  # noqa: E402
from snake_sim_node.core.spec import WorldSpec  # noqa: E402
from snake_sim_node.core.world import World  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
MODEL = REPO / "models" / "default.npz"


def joint_vectors(robot, count: int = 60) -> list[np.ndarray]:
    """Straight, tiny, moderate and beyond-the-limit joint vectors, some with NaN / inf entries."""
    rng = np.random.default_rng(13)
    out = [np.zeros(robot.joint_count)]
    for k in range(count):
        q = rng.normal(0.0, [1e-4, 0.3, 1.0, 3.0][k % 4], robot.joint_count)
        if k % 11 == 0:
            q[k % robot.joint_count] = [np.nan, np.inf, -np.inf][k % 3]
        out.append(q)
    return out


def test_expand_and_make_feasible_equal_the_reference_bit_for_bit():
    spec = WorldSpec.load("rubble", 9050)
    robot, actions, rate = spec.robot, spec.actions, spec.physics.control_rate
    for q in joint_vectors(robot):
        assert make_feasible(q, robot).tobytes() == ref.make_feasible(q, robot).tobytes()
        for a in range(len(actions)):
            new = expand(q, actions.get(a), robot, actions, rate)
            old = ref.expand(q, actions.get(a), robot, actions, rate)
            assert new.shape == old.shape and new.tobytes() == old.tobytes(), f"action {a} differs"
        # a stream in one call gives, row by row, what one call per row gives; the input is not touched
        stream = np.stack([q, -q, 2 * q])
        before = stream.copy()
        rows = make_feasible(stream, robot)
        assert rows.shape == stream.shape
        assert rows.tobytes() == np.stack([ref.make_feasible(r, robot) for r in stream]).tobytes()
        assert np.array_equal(stream, before, equal_nan=True)


@pytest.fixture(scope="module")
def ranker():
    from snake_planner_node.core.svm_ranker import SvmRanker
    if not MODEL.is_file():
        pytest.skip("models/default.npz is not in this tree")
    return SvmRanker.from_file(MODEL)


def test_svm_ranking_and_no_ops_equal_the_reference_on_simulated_states(ranker):
    """States a search meets on two held-out rubble fields: straight at rest, turned, sidewinding, relaxed."""
    from snake_planner_node.core.features import world_features
    from snake_planner_node.core.svm_ranker import no_op_actions

    seen_noops = set()
    for seed in (9050, 9051):
        with World(WorldSpec.load("rubble", seed)) as world:
            previous = None
            for action in (None, 3, 15, 16, 0, 0, 5, 27, 34):
                if action is not None:
                    world.run_action(action)
                    previous = action
                expected_noop = ref.no_op_actions(world, range(35))
                assert no_op_actions(world, range(35)) == expected_noop
                seen_noops |= expected_noop
                order = ranker.order(world_features(world, previous, ranker.feature_set), range(35))
                expected = [c for c in order if c not in expected_noop] + [c for c in order if c in expected_noop]
                assert ranker.rank(world, previous, range(35)) == expected
    assert seen_noops, "no state had a no-op action: the comparison did not exercise the rule"


def test_beam_search_with_the_svm_ranker_plans_the_same_through_the_reference_path(monkeypatch):
    """The whole search, in process: the same actions, rewards and counts with the old expansion."""
    if not MODEL.is_file():
        pytest.skip("models/default.npz is not in this tree")
    from snake_planner_node.core.search import Planner, SearchSettings
    import snake_planner_node.core.svm_ranker as svm
    import snake_sim_node.core.expansion as expansion
    import snake_sim_node.core.world as world_module

    spec = WorldSpec.load("rubble", 9050)
    settings = SearchSettings.from_config(search="beam", depth=4, tier=2, beam=3, ranker="svm", model=str(MODEL), backend="inline", explore=0)

    def run():
        with Planner("inline") as planner:
            return planner.plan(spec, settings)
    new = run()
    monkeypatch.setattr(world_module, "expand", ref.expand)       # what World.run_action simulates
    monkeypatch.setattr(expansion, "expand", ref.expand)          # what the no-op test expands
    monkeypatch.setattr(svm, "no_op_actions", ref.no_op_actions)
    old = run()
    assert new.actions == old.actions and new.steps == old.steps
    assert (new.evaluations, new.pruned) == (old.evaluations, old.pruned)
    assert len(new.actions) == 4


def test_one_reading_per_tick_equals_the_separate_readings():
    """The sim node's tick reads the simulator once: check_health's poses are body_poses(), joint_state() is
    (joint_angles(), joint_velocities()), bit for bit, while moving, against rocks and right after a restore."""
    with World(WorldSpec.load("rubble", 1)) as world:
        saved = world.save()
        for action in (15, 16, 17, 18, 14, 27):
            world.run_action(action)
            for restored in (False, True):
                if restored:
                    inner = world.save()
                    world.restore(inner)
                    inner.release()
                positions, quats = world.check_health()
                expected_p, expected_q = world.body_poses()
                assert positions.tobytes() == expected_p.tobytes() and quats.tobytes() == expected_q.tobytes()
                q, v = world.joint_state()
                assert q.tobytes() == world.joint_angles().tobytes()
                assert v.tobytes() == world.joint_velocities().tobytes()
        world.restore(saved)
        saved.release()


SIM_PARAMETERS = """
import json, rclpy
from snake_sim_node.ros.sim_node import SimNode
rclpy.init()
node = SimNode()
print(json.dumps({name: node.get_parameter(name).value for name in
                  ("marker_rate", "body_pose_rate", "joint_state_rate", "real_time_factor", "terrain", "pause_lease")}
                 | {"marker_every": node.marker_every, "pose_every": node.pose_every}))
node.destroy_node()
rclpy.try_shutdown()
"""


def test_sim_node_parameter_defaults_come_from_snake_params_yaml(tmp_path):
    """config/snake_params.yaml is the one source of the sim node's defaults: edit it, the node follows;
    remove a key, the node refuses to start with one line naming it."""
    import json
    import shutil
    import subprocess

    from conftest import fresh_ros_env

    share = tmp_path / "share"
    shutil.copytree(REPO / "config", share / "config")
    params = share / "config" / "snake_params.yaml"
    text = params.read_text()
    assert "    marker_rate: 10.0" in text and "    body_pose_rate: 60.0" in text
    params.write_text(text.replace("    marker_rate: 10.0", "    marker_rate: 7.5")
                      .replace("    body_pose_rate: 60.0", "    body_pose_rate: 20.0"))
    env = fresh_ros_env() | {"SNAKE_ATOMIC_SHARE": str(share)}
    done = subprocess.run([sys.executable, "-c", SIM_PARAMETERS], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    values = json.loads(done.stdout.strip().splitlines()[-1])
    assert values["marker_rate"] == 7.5 and values["marker_every"] == 8      # 60 Hz / 7.5 Hz
    assert values["body_pose_rate"] == 20.0 and values["pose_every"] == 3
    assert values["joint_state_rate"] == 60.0 and values["terrain"] == "flat" and values["pause_lease"] == 5.0
    params.write_text(text.replace("    marker_rate: 10.0", ""))
    done = subprocess.run([sys.executable, "-m", "snake_cli.main", "sim_node"], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "marker_rate" in done.stderr and "Traceback" not in done.stderr


def test_terrain_height_equals_the_rock_by_rock_reference():
    """On many rubble fields, at random points, rock centres and rock edges, any array shape, and after a
    pickle round trip (workers receive the terrain pickled)."""
    import pickle

    rng = np.random.default_rng(5)
    for seed in list(range(1, 13)) + [9050, 9051, 9052]:
        terrain = WorldSpec.load("rubble", seed).terrain
        assert terrain.rocks
        edges_x = np.array([r.x + sign * r.size_x / 2 for r in terrain.rocks for sign in (-1, 0, 1)])
        edges_y = np.array([r.y for r in terrain.rocks for _ in (-1, 0, 1)])
        for x, y in ((rng.uniform(-2, 2, 10), rng.uniform(-1, 4, 10)), (rng.uniform(-2, 2, (3, 5)), 0.7),
                     (edges_x, edges_y), (0.1, 0.2)):
            expected = ref.terrain_height(terrain, x, y)
            assert terrain.height(x, y).tobytes() == expected.tobytes()
            assert pickle.loads(pickle.dumps(terrain)).height(x, y).tobytes() == expected.tobytes()
        assert terrain.height(edges_x, edges_y).max() > 0, "no point on a rock: the comparison saw only ground"
    flat = WorldSpec.load("flat", 0).terrain
    assert flat.height(np.ones(4), np.ones(4)).tobytes() == np.zeros(4).tobytes()
