"""Issue 13's optimisations change no result: the vectorised expansion, the batched make_feasible and the
SVM ranker's no-op test give bit for bit what the straightforward code gave (tools/reference_impl.py, the
code they replaced), on random joint vectors and on states of the real simulator; a beam search with the
SVM ranker plans the same actions with the same rewards through either path. A beam tier split below its
first level (NodeTask / BranchTask) simulates the same nodes as whole-subtree tasks and plans the same on
any pool (in process, 2 local workers, Ray)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from tools import reference_impl as ref  # noqa: E402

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


# --- a beam tier split below its first level (NodeTask / BranchTask) -------------------------------------

def _whole_subtrees(monkeypatch) -> None:
    """Make the coordinator use the whole-subtree tasks of before (the workers run either kind)."""
    import snake_planner_node.core.search.planner as planner_module
    monkeypatch.setattr(planner_module, "split_below_first_level", lambda settings: False)


def _same(a, b) -> None:
    assert a.actions == b.actions and a.steps == b.steps
    assert (a.evaluations, a.pruned, a.ranker_evaluations, a.tiers_done, a.stopped, a.widened_tiers, a.fallback_tiers) == \
        (b.evaluations, b.pruned, b.ranker_evaluations, b.tiers_done, b.stopped, b.widened_tiers, b.fallback_tiers)


@pytest.mark.parametrize("case", [
    dict(n=6, depth=6, tier=3, beam=2),                                   # a plain beam
    dict(n=6, depth=4, tier=2, beam=2, prune_ids=(0, 1, 2)),              # every level falls back past pruned ids
    dict(n=7, depth=8, tier=4, beam=3, prune_mod=3),                      # deeper tiers, scattered pruning
    dict(n=6, depth=6, tier=3, beam=2, root_beam=5, prune_mod=4),         # a wide first level
    dict(n=6, depth=6, tier=3, beam=3, explore=1, prune_mod=5),           # explore picks (seeded, state-pure)
    dict(n=5, depth=3, tier=3, beam=2, prune_all_at=2),                   # every second-level node pruned
    dict(n=6, depth=9, tier=3, beam=2, stall_root_beam=6, stall_gain=0.3, prune_mod=4),   # stalled tiers widened
    dict(n=6, depth=9, tier=3, beam=2, slide_at=4, prune_mod=5),          # tier 2 searched again without backtrack
])
def test_a_split_beam_tier_simulates_the_same_nodes_as_whole_subtrees(monkeypatch, case):
    """Fake worlds that log every simulation: the split tier simulates exactly the nodes of the
    whole-subtree tasks (the same multiset of paths, replays included) and gives the same plan and counts."""
    from test_search import FakeRoot, ModRanker, settings_for
    from snake_planner_node.core.search import Planner
    import snake_planner_node.core.search.planner as planner_module
    import snake_planner_node.core.search.tree as tree

    case = dict(case)
    n = case.pop("n")
    prune_ids, prune_mod, prune_all_at = case.pop("prune_ids", ()), case.pop("prune_mod", 0), case.pop("prune_all_at", 0)
    slide_at = case.pop("slide_at", 0)

    def rules(path):
        if len(path) == slide_at:
            return "backtrack"                 # every first action of a tier: its fallback search
        if path[-1] in prune_ids or (prune_mod and sum(path) % prune_mod == 0 and len(path) > 1):
            return "backtrack"
        return "coiled" if prune_all_at and len(path) == prune_all_at else None
    ranker = ModRanker(n)   # (explore > 0: the planner wraps it in a seeded ExploringRanker)
    monkeypatch.setattr(planner_module, "make_ranker", lambda *a, **kw: ranker)
    kinds = []
    run = tree.WorkerCore.run
    monkeypatch.setattr(tree.WorkerCore, "run", lambda self, task: kinds.append(type(task).__name__) or run(self, task))

    def search():
        root = FakeRoot(n, prune=rules)
        with Planner("inline") as planner:
            result = planner.plan(root, settings_for(root, search="beam", **({"explore": 0} | case)))
        return result, sorted(root.log)
    split, split_log = search()
    assert "BranchTask" in kinds and "SubtreeTask" not in kinds
    kinds.clear()
    with monkeypatch.context() as m:
        _whole_subtrees(m)
        whole, whole_log = search()
    assert "SubtreeTask" in kinds and "BranchTask" not in kinds
    _same(split, whole)
    assert split.replay_evaluations == whole.replay_evaluations and split_log == whole_log
    assert split.evaluations > 0
    assert split.widened_tiers > 0 or not case.get("stall_root_beam"), "the case meant to widen a tier did not"
    assert split.fallback_tiers > 0 or not slide_at, "the case meant to fall back did not"


def test_the_schedule_keeps_branches_on_the_worker_that_holds_their_parent():
    """A worker takes a branch of a first-level node it simulated, then work that needs no state, and only
    then replays a node: the one with the most branches waiting."""
    from snake_planner_node.core.search.backend import _Schedule
    from snake_planner_node.core.search.tasks import BranchTask, NodeTask, TaskResult

    step = (0.0, 0.0, 0.0)
    tasks = [NodeTask((), 1, 3), NodeTask((), 2, 3), NodeTask((), 3, 3)]
    branches = {1: [BranchTask((), 1, b, 3, step) for b in (4, 5, 6)], 2: [BranchTask((), 2, b, 3, step) for b in (4, 5)]}
    schedule = _Schedule(tasks, lambda i, task, result: branches.get(getattr(task, "action", None), []))
    w1, w2 = object(), object()
    assert schedule.take(w1) == 0 and schedule.take(w2) == 1            # first-level nodes in order
    schedule.done(0, TaskResult())
    schedule.done(1, TaskResult())
    picks = [schedule.tasks[schedule.take(w2)] for _ in range(2)]
    assert [(t.parent, t.action) for t in picks] == [(2, 4), (2, 5)]    # its own node's branches first
    assert schedule.tasks[schedule.take(w2)] == tasks[2]                # then a node that needs no state
    assert [schedule.tasks[schedule.take(w1)].action for _ in range(2)] == [4, 5]
    stolen = schedule.tasks[schedule.take(w2)]                          # nothing of its own: replay node 1
    assert (stolen.parent, stolen.action) == (1, 6) and not schedule.pending


def test_a_replayed_first_level_node_gives_its_branches_bit_for_bit(ranker):
    """Real simulator: the branch below a first-level node, run by the worker that simulated the node and
    by a worker that replays it, finds the same nodes with the same rewards to the last bit."""
    from snake_planner_node.core.search import SearchSettings
    from snake_planner_node.core.search.root import search_root
    from snake_planner_node.core.search.tasks import BranchTask, Job, NodeTask, RankTask
    from snake_planner_node.core.search.tree import WorkerCore

    spec = WorldSpec.load("rubble", 9051)
    settings = SearchSettings.from_config(search="beam", depth=3, tier=3, beam=2, ranker="svm", model=str(MODEL),
                                          backend="inline", explore=0)
    job = Job(root=search_root(spec), ranker=ranker, settings=settings)
    keeper, replayer = WorkerCore(), WorkerCore()
    try:
        keeper.setup(job)
        replayer.setup(job)
        # the ranker's best first action that survives pruning (on the physics as configured the very first
        # one backtracks on this field)
        for first in keeper.run(RankTask((), 3)).ranking:
            node = keeper.run(NodeTask((), first, 3))
            if node.survived:
                break
        assert node.survived and node.ranking
        for k, child in enumerate(node.ranking[:2]):
            task = BranchTask((), first, child, 3, node.step)
            kept, replayed = keeper.run(task), replayer.run(task)
            # the replayer simulates the first-level node once, then keeps it for the next branch
            assert kept.replay_evaluations == 0 and replayed.replay_evaluations == (1 if k == 0 else 0)
            assert replayed.best.steps == kept.best.steps and replayed.best.path == kept.best.path
            assert (replayed.evaluations, replayed.pruned, replayed.survived) == (kept.evaluations, kept.pruned, kept.survived)
    finally:
        keeper.close()
        replayer.close()


def _svm_beam(seed: int, depth: int):
    """A held-out rubble field and a beam-3 SVM search of `depth` (d_tier 3) on 2 workers."""
    if not MODEL.is_file():
        pytest.skip("models/default.npz is not in this tree")
    from snake_planner_node.core.search import SearchSettings
    return WorldSpec.load("rubble", seed), SearchSettings.from_config(
        search="beam", depth=depth, tier=3, beam=3, ranker="svm", model=str(MODEL), explore=0, workers=2)


def test_a_split_beam_search_on_2_workers_equals_the_whole_subtree_search_in_process(monkeypatch):
    """Real simulator, SVM ranker: beam 3, d 6, d_tier 3 on a held-out field, split tiers on a 2-worker
    pool against whole-subtree tasks in process: the same plan, rewards, counts and prune reasons."""
    from snake_planner_node.core.search import Planner

    spec, settings = _svm_beam(9052, 6)
    with Planner("local", 2) as planner:
        split = planner.plan(spec, settings)
    with monkeypatch.context() as m:
        _whole_subtrees(m)
        with Planner("inline") as planner:
            whole = planner.plan(spec, settings)
    _same(split, whole)
    assert len(split.actions) == 6 and split.evaluations >= 2 * (3 + 9 + 27) - 5


def test_ray_runs_a_split_beam_search_like_the_local_pool():
    """The split tier on Ray actors (the same schedule) gives the local pool's result."""
    pytest.importorskip("ray")
    from snake_planner_node.core.search import Planner

    spec, settings = _svm_beam(9050, 3)
    with Planner("local", 2) as planner:
        local = planner.plan(spec, settings)
    with Planner("ray", 2) as planner:
        ray = planner.plan(spec, settings)
    _same(ray, local)


def test_a_split_beam_tier_stops_on_cancel_and_leaves_the_pool_clean():
    """Cancel during a split tier (at its first result, on a 2-worker pool): the search reports cancelled
    with less than a tier done, and the same pool then runs the next search to the end."""
    import threading

    from snake_planner_node.core.search import Planner

    spec, settings = _svm_beam(9051, 6)
    cancel = threading.Event()
    with Planner("local", 2) as planner:
        result = planner.plan(spec, settings, progress=lambda *_: cancel.set(), cancel=cancel)
        assert result.cancelled and result.actions == [] and result.evaluations < 3 + 9 + 27
        spec, short = _svm_beam(9051, 3)
        after = planner.plan(spec, short)
    assert not after.cancelled and len(after.actions) == 3


def test_the_rate_limit_and_the_health_speed_equal_the_reference_bit_for_bit():
    """World.command's rate limit and check_health's body speed, written without numpy's Python wrappers,
    give np.clip's and np.linalg.norm's values (NaN, infinities, signed zeros, every magnitude)."""
    rng = np.random.default_rng(21)
    step = 0.05
    for k in range(3000):
        held = rng.normal(0.0, [1e-6, 0.01, 0.3, 3.0][k % 4], 18)
        wanted = held + rng.normal(0.0, [1e-6, 0.02, 0.1, 10.0][k % 4], 18)
        if k % 7 == 0:
            wanted[k % 18] = [np.nan, np.inf, -np.inf, -0.0, 0.0, step, -step][k // 7 % 7]
            held[(k + 3) % 18] = -0.0
        new = held + np.minimum(np.maximum(wanted - held, -step), step)
        assert new.tobytes() == ref.rate_limited(held, wanted, step).tobytes()
        v = rng.normal(0.0, 10.0 ** rng.integers(-8, 3), (10, 3))
        if k % 13 == 0:
            v[k % 10, k % 3] = [np.nan, np.inf, -0.0][k % 3]
        new_speed = float(np.sqrt((v * v).sum(axis=1)).max())
        old_speed = ref.health_speed(v)
        assert new_speed == old_speed or (np.isnan(new_speed) and np.isnan(old_speed))


def test_a_world_reads_and_commands_through_its_bound_calls_what_the_client_gives():
    """The per-tick PyBullet calls bound once per world read and set the same as the client's own calls, and a
    run of actions (a new world each way) ends in the same state bit for bit as one stepped by the reference
    rate limit."""
    import pybullet as pb

    with World(WorldSpec.load("rubble", 2)) as world:
        for action in (15, 16, 27):
            world.run_action(action)
            c = world.client
            states = c.getJointStates(world.snake, world.joint_ids)
            q, v = world.joint_state()
            assert q.tobytes() == np.array([s[0] for s in states]).tobytes()
            assert v.tobytes() == np.array([s[1] for s in states]).tobytes()
            base, orn = c.getBasePositionAndOrientation(world.snake)
            links = c.getLinkStates(world.snake, world.body_links[1:], computeForwardKinematics=1)
            positions, quats = world.body_poses()
            assert positions.tobytes() == np.array([base] + [s[0] for s in links]).tobytes()
            assert quats.tobytes() == np.array([orn] + [s[1] for s in links]).tobytes()
        first = world.body_positions()
    with World(WorldSpec.load("rubble", 2)) as world:
        def command(targets):   # the reference rate limit, sent through the client
            world.targets = ref.rate_limited(world.targets, targets, world._max_step)
            world.client.setJointMotorControlArray(world.snake, world.joint_ids, pb.POSITION_CONTROL,
                                                   targetPositions=world.targets.tolist(), forces=world._forces,
                                                   positionGains=world._kp, velocityGains=world._kd)
        world.command = command
        for action in (15, 16, 27):
            world.run_action(action)
        assert world.body_positions().tobytes() == first.tobytes()
