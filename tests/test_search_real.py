"""Search on the real simulator: the paper's tree size, determinism across worker counts and backends
(local pool vs Ray), pruning checked against the rules evaluated independently, re-simulation of the
chosen plan, the gait baseline, and `snake plan` from the command line."""
from __future__ import annotations

import dataclasses
import importlib.util
import json

import numpy as np
import pytest

from snake_sim_node.core.clone import snapshot, world_from_snapshot
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import World
from snake_planner_node.core.search import Planner, SearchSettings, plan, tree_size

from snake_msgs_json import validate

from conftest import run_snake

SMALL = (0, 3, 14, 15, 16, 17)   # relax, a head turn, sidewinding segments: a small but varied set


def summary(result) -> dict:
    """Everything that must not depend on workers or backend (wall times aside)."""
    d = result.to_dict()
    keep = ("actions", "steps", "evaluations", "ranker_evaluations", "pruned", "sim_time_s", "tiers_done", "stopped")
    return {k: d[k] for k in keep}


def test_exhaustive_depth_2_over_all_35_actions_is_the_papers_tree():
    settings = SearchSettings.from_config(search="exhaustive", depth=2, prune=False, backend="local", workers=2)
    result = plan(WorldSpec.load("rubble", 1), settings)
    assert result.evaluations == 35 + 35**2 == tree_size(35, 2, 2) == 1260
    assert sum(result.pruned.values()) == 0 and len(result.actions) == 2
    assert result.sim_time_s == pytest.approx(1260 * 0.5)


def test_same_answer_on_1_and_2_workers_and_in_process():
    spec = WorldSpec.load("rubble", 2)
    settings = SearchSettings.from_config(search="tiered", depth=4, tier=2, candidates=SMALL, backend="local", record_samples=True)
    results = {}
    for name, planner in (("inline", Planner("inline")), ("1", Planner("local", 1)), ("2", Planner("local", 2))):
        with planner:
            results[name] = planner.plan(spec, settings)
    assert summary(results["1"]) == summary(results["2"]) == summary(results["inline"])
    assert results["2"].workers == 2 and results["2"].evaluations > 0
    for column in results["1"].samples:
        assert np.array_equal(results["1"].samples[column], results["2"].samples[column]), column
    assert results["2"].samples["features"].shape == (results["2"].evaluations, 94)


def test_chosen_plan_resimulated_from_the_root_gives_the_reported_metrics():
    spec = WorldSpec.load("rubble", 3)
    result = plan(spec, SearchSettings.from_config(search="beam", depth=4, tier=2, beam=3, ranker="random", ranker_seed=1, stall_root_beam=0,
                                       candidates=SMALL, backend="local", workers=2, prune=False))
    assert result.evaluations == 2 * (3 + 9) and len(result.actions) == 4
    with World(spec) as world:
        replay = [world.run_action(a) for a in result.actions]
    assert [s["reward"] for s in result.steps] == [m.reward for m in replay]       # bit-identical
    assert [s["y_min"] for s in result.steps] == [m.y_min for m in replay]
    assert [s["c_pairwise"] for s in result.steps] == [m.c_pairwise for m in replay]


def test_oracle_beam_keeps_the_best_single_action_and_counts_its_own_simulations():
    spec = WorldSpec.load("flat", 0)
    greedy = plan(spec, SearchSettings.from_config(search="greedy", depth=1, candidates=SMALL, backend="inline"))
    oracle = plan(spec, SearchSettings.from_config(search="beam", depth=1, tier=1, beam=1, ranker="oracle", candidates=SMALL, stall_root_beam=0,
                                       backend="inline"))
    assert oracle.actions == greedy.actions and oracle.steps == greedy.steps
    assert oracle.evaluations == 1 and oracle.ranker_evaluations == len(SMALL)


def test_the_oracle_with_lookahead_ranks_by_the_best_reward_within_it_and_stops_at_the_tiers_end():
    """oracle_lookahead 1: a candidate's value is the best reward of it and of its one-action continuations,
    every one simulated (n + n^2); at the tier's last action (remaining 1) it is the reward after it (n)."""
    from snake_planner_node.core.rankers import make_ranker
    spec = WorldSpec.load("rubble", 5)
    ids = [0, 15, 16, 29]
    with World(spec) as world:
        world.run_action(16)
        start = world.save()
        values = {}
        for c in ids:   # by hand: the best of the reward after c and after each c, c2
            world.restore(start)
            first = world.run_action(c).reward
            after_c = world.save()
            seconds = []
            for c2 in ids:
                world.restore(after_c)
                seconds.append(world.run_action(c2).reward)
            after_c.release()
            values[c] = max(first, *seconds)
        world.restore(start)
        oracle = make_ranker("oracle", oracle_lookahead=1)
        order = oracle.rank(world, 16, ids, remaining=3)
        assert order == sorted(ids, key=lambda c: (-values[c], c)) and oracle.evaluations == len(ids) + len(ids) ** 2
        world.restore(start)
        last_oracle = make_ranker("oracle", oracle_lookahead=1)
        last = last_oracle.rank(world, 16, ids, remaining=1)
        rewards = {}
        for c in ids:
            world.restore(start)
            rewards[c] = world.run_action(c).reward
        assert last == sorted(ids, key=lambda c: (-rewards[c], c)) and last_oracle.evaluations == len(ids)
        start.release()


def coiled_root() -> dict:
    """A snapshot of a curled-up snake, with a coil distance that makes the curl count as coiled."""
    spec = WorldSpec.load("flat", 0)
    spec = dataclasses.replace(spec, reward=dataclasses.replace(spec.reward, coil_distance=0.08))
    with World(spec) as world:
        q = np.zeros(spec.robot.joint_count)
        q[1::2] = 1.4
        for _ in range(120):
            world.tick(q)
        world.begin_episode()
        return snapshot(world)


# Validation field 1192 after the first 12 actions of the round-1 model's plan at leaf 2 (24 Dec): every one of
# the 35 actions slides the snake back 5-18 cm (pruned as backtracking), and that plan ended there.
SLIDING_FIELD, SLIDING_PREFIX = 1192, (32, 24, 20, 15, 8, 15, 9, 20, 8, 21, 20, 8)


def test_a_tier_that_slides_back_everywhere_is_searched_again_without_the_backtrack_rule_and_leaves():
    """The backtrack fallback on the real simulator: from the state where every single action slides back, the
    plan used to end; with the fallback its tier is searched again without that rule, and that plan's model's
    beam finds 3 actions that leave the trap (y_min and the mean y above the root's, replayed from the start)."""
    from snake_config.loader import data_path
    from snake_planner_node.core.search.planner import settings_bound
    spec = WorldSpec.load("rubble", SLIDING_FIELD)
    with World(spec) as world:
        for action in SLIDING_PREFIX:
            world.run_action(action)
        root, state = world.metrics(), snapshot(world)
    settings = SearchSettings.from_config(search="beam", depth=3, tier=3, beam=5, leaf_beam=2, ranker="svm",
                                          model=str(data_path("models", "rank_round1.npz")), stall_root_beam=0, backend="inline", workers=1)
    off = plan(state, dataclasses.replace(settings, backtrack_fallback=False))
    assert off.actions == [] and off.stopped == "every branch of tier 1 was pruned"
    assert off.evaluations == 35 and off.pruned["backtrack"] == 35
    result = plan(state, settings)
    assert len(result.actions) == 3 and result.stopped is None and result.fallback_tiers == 1
    assert result.pruned["backtrack"] == 35 and result.evaluations <= settings_bound(settings)
    with World(spec) as world:
        for action in SLIDING_PREFIX + tuple(result.actions):
            after = world.run_action(action)
        assert after.y_min == pytest.approx(result.y_min, abs=1e-9)
        assert after.y_min > root.y_min and world.metrics().mean_y > root.mean_y


def test_pruning_matches_the_rules_evaluated_independently():
    root = coiled_root()
    result = plan(root, SearchSettings.from_config(search="greedy", depth=1, backend="local", workers=2))
    expected = {"backtrack": 0, "coiled": 0, "infeasible": 0, "blowup": 0}
    with world_from_snapshot(root) as world:
        base = world.save()
        root_mean_y = world.metrics().mean_y
        for action in range(35):
            world.restore(base)
            world.run_action(action)
            reason = world.prune_reason(root_mean_y)
            if reason:
                expected[reason] += 1
    assert result.pruned == expected
    # (on the physics as configured no action backtracks from this root: 22 coil, 0 backtrack; before issue 31 both)
    assert expected["coiled"] > 0 and result.evaluations == 35
    unpruned = plan(root, SearchSettings.from_config(search="greedy", depth=1, backend="inline", prune=False))
    assert sum(unpruned.pruned.values()) == 0


def test_ray_backend_gives_the_same_answer_as_the_local_pool():
    pytest.importorskip("ray")
    spec = WorldSpec.load("rubble", 4)
    settings = SearchSettings.from_config(search="tiered", depth=4, tier=2, candidates=SMALL[:5], workers=2)
    with Planner("local", 2) as planner:
        local = planner.plan(spec, settings)
    with Planner("ray", 2) as planner:
        first = planner.plan(spec, settings)
        again = planner.plan(spec, SearchSettings.from_config(search="greedy", depth=4, candidates=SMALL[:5],
                                                              workers=2))   # the pool is reusable
    assert summary(first) == summary(local)
    assert again.evaluations == 4 * 5 and first.workers == 2


def test_planner_is_reusable_and_close_stops_its_workers():
    planner = Planner("local", 2)
    procs = list(planner.backend._procs)
    try:
        a = planner.plan(WorldSpec.load("flat", 0), SearchSettings.from_config(search="greedy", depth=2, candidates=SMALL))
        b = planner.plan(WorldSpec.load("rubble", 5), SearchSettings.from_config(search="greedy", depth=2, candidates=SMALL))
        assert a.evaluations == b.evaluations == 12 and all(p.is_alive() for p in procs)
    finally:
        planner.close()
    assert not any(p.is_alive() for p in procs)


def test_gait_baseline_moves_toward_plus_y_for_the_simulated_time_of_d_actions():
    result = plan(WorldSpec.load("flat", 0), SearchSettings.from_config(search="gait", depth=6))
    assert result.sim_time_s == pytest.approx(6 * 0.5)
    assert len(result.steps) == 6 and result.evaluations == 0
    # every body moved toward +y: 0.115 m on the physics as configured (over 0.2 m before issue 31, with nine bodies
    # at friction 0.5 and no anchors)
    assert result.y_min > 0.08
    assert result.to_dict()["gait"]["temporal_frequency"] == 5.0
    validate(result.to_dict(), "search_result")


def test_snake_plan_json_and_out_file(tmp_path):
    out = tmp_path / "plan.json"
    proc = run_snake("plan", "--search", "greedy", "--depth", "2", "--candidates", "0,14,15", "--workers", "2",
                     "--terrain", "rubble", "--seed", "1", "--json", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    payload = json.loads(proc.stdout)
    assert payload == json.loads(out.read_text())
    validate(payload, "search_result")
    assert payload["schema"] == "snake_atomic/search_result@1" and payload["evaluations"] == 6
    assert len(payload["actions"]) == 2 and len(payload["reward"]) == len(payload["y_min"]) == 2
    assert set(payload["pruned"]) >= {"backtrack", "coiled", "infeasible"}
    assert payload["settings"]["search"] == "greedy" and payload["terrain"] == "rubble"


def test_snake_plan_no_prune_gives_the_formula():
    proc = run_snake("plan", "--search", "tiered", "--depth", "2", "--tier", "1", "--candidates", "0,3,14,15",
                     "--no-prune", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["evaluations"] == tree_size(4, 2, 1) == 8


@pytest.mark.reliability("search", "bad `snake plan` settings: one-line error, exit 2, no --out file")
@pytest.mark.parametrize("args, message", [
    (["--search", "tiered", "--depth", "5", "--tier", "2"], "not a multiple of tier"),
    (["--search", "beam", "--depth", "2", "--tier", "1", "--beam", "36"], "larger than the number of actions"),
    (["--search", "beam", "--depth", "2", "--tier", "1", "--ranker", "bogus"], "--ranker: invalid choice: 'bogus'"),
    (["--search", "beam", "--depth", "1", "--tier", "1", "--ranker", "svm", "--model", "/nonexistent/m.npz"], "does not exist"),
    (["--search", "greedy", "--depth", "0"], "expected a positive integer"),
    # Ray is an extra (`make test EXTRAS=ray`): without it the same command says what to install
    # (a fixed id: the case list in docs/reliability.md is the same with and without the extra)
    pytest.param(["--backend", "ray", "--ray-address", "127.0.0.1:9"],
                 "cannot reach Ray" if importlib.util.find_spec("ray") else "the ray backend needs Ray: pip install",
                 id="args5-ray backend: unreachable, or the extra missing"),
    (["--terrain", "nowhere"], "nowhere"),
])
def test_snake_plan_bad_settings(tmp_path, args, message):
    out = tmp_path / "plan.json"
    proc = run_snake("plan", *args, "--out", str(out), timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len([l for l in lines if "error" in l]) == 1 and message in proc.stderr, proc.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_cancel_stops_a_running_pool_search_promptly():
    import threading
    import time
    cancel = threading.Event()
    with Planner("local", 2) as planner:
        start = time.monotonic()
        result = planner.plan(WorldSpec.load("flat", 0), SearchSettings.from_config(search="exhaustive", depth=2, prune=False),
                              progress=lambda *_: cancel.set(), cancel=cancel)
        elapsed = time.monotonic() - start
        assert result.cancelled and result.evaluations == 0 and result.actions == []
        assert elapsed < 20                                        # far less than the 1,260-simulation tree
        after = planner.plan(WorldSpec.load("flat", 0), SearchSettings.from_config(search="greedy", depth=1, candidates=SMALL))
        assert after.evaluations == len(SMALL) and not after.cancelled   # the pool is clean for the next search


@pytest.mark.reliability("search", "a worker process dies mid-search: SearchError, and the next search replaces it")
def test_a_worker_dying_mid_search_is_a_clear_error_and_is_replaced():
    import os
    import signal
    import threading
    from snake_planner_node.core.search import SearchError
    spec = WorldSpec.load("flat", 0)
    with Planner("local", 2) as planner:
        victim = planner.backend._procs[0]
        started = threading.Event()
        outcome: list = []

        def search() -> None:
            try:
                planner.plan(spec, SearchSettings.from_config(search="exhaustive", depth=2, prune=False),
                             progress=lambda *_: started.set())
                outcome.append("finished")
            except SearchError as exc:
                outcome.append(exc)
        thread = threading.Thread(target=search)
        thread.start()
        assert started.wait(60), "the search did not start"
        os.kill(victim.pid, signal.SIGKILL)
        thread.join(60)
        assert not thread.is_alive() and isinstance(outcome[0], SearchError) and "died" in str(outcome[0])
        result = planner.plan(spec, SearchSettings.from_config(search="greedy", depth=1, candidates=SMALL))
        assert result.evaluations == len(SMALL) and planner.backend._procs[0].pid != victim.pid


def test_beam_with_an_svm_model_file_expands_the_models_top_k(tmp_path):
    from snake_planner_node.core.models import ActionModels
    from snake_planner_node.core.svm_ranker import SvmRanker
    rng = np.random.default_rng(7)
    model = tmp_path / "svm.npz"
    ActionModels(kind="classify", weights=rng.normal(size=(35, 94)), bias=rng.normal(size=35),
                 mean=np.zeros((35, 94)), scale=np.ones((35, 94)), action_ids=np.arange(35)).save(model)
    spec = WorldSpec.load("rubble", 6)
    result = plan(spec, SearchSettings.from_config(search="beam", depth=2, tier=2, beam=3, ranker="svm", model=str(model), explore=0, stall_root_beam=0,
                                       candidates=SMALL, prune=False, record_samples=True, workers=2))
    assert result.evaluations == 3 + 9
    with World(spec) as world:
        top = SvmRanker.from_file(model).rank(world, None, SMALL)[:3]
    first_level = result.samples["action"][result.samples["depth"] == 1]
    assert sorted(first_level) == sorted(top) and result.actions[0] in top


@pytest.mark.reliability("search pool", "owner SIGKILLed mid-search: workers exit by themselves, no traceback")
def test_workers_whose_owner_was_killed_exit_quietly(processes):
    """A `snake plan` killed with SIGKILL cannot stop its pool: each worker finds the broken pipe when it
    answers its current task and exits, without a traceback on the terminal."""
    import os
    import signal
    import time

    proc = processes.snake("plan", "--search", "tiered", "--depth", "4", "--tier", "2", "--terrain", "rubble",
                           "--seed", "3", "--workers", "2", "--json")
    deadline = time.monotonic() + 120
    group_size = 0
    while time.monotonic() < deadline and group_size < 3:      # the planner and its two workers
        time.sleep(0.5)
        group_size = sum(1 for pid in os.listdir("/proc") if pid.isdigit() and _pgid(int(pid)) == proc.pid)
    assert group_size >= 3, "the search's workers did not start"
    time.sleep(2.0)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)                  # reap the owner itself (a zombie keeps its group id)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and any(_pgid(int(p)) == proc.pid for p in os.listdir("/proc") if p.isdigit()):
        time.sleep(0.5)
    left = [p for p in os.listdir("/proc") if p.isdigit() and _pgid(int(p)) == proc.pid]
    assert not left, f"workers still running 60 s after their owner died: {[_cmdline(int(p)) for p in left]}"
    stderr = proc.stderr.read()
    assert "Traceback" not in stderr, stderr[-2000:]


def _pgid(pid: int) -> int | None:
    import os
    try:
        return os.getpgid(pid)
    except (ProcessLookupError, PermissionError):
        return None


def _cmdline(pid: int) -> str:
    try:
        return open(f"/proc/{pid}/cmdline", "rb").read().replace(b"\0", b" ").decode()[:200]
    except OSError:
        return str(pid)


def test_the_category_ranker_gives_the_beam_one_move_of_each_kind_and_no_ops_last():
    """By category: the base order regrouped, best of each action category first; on the straight start
    state relax and the follow-the-leader shifts change nothing and stay behind every move that does."""
    from snake_planner_node.core.rankers import AllRanker, CategoryRanker
    from snake_planner_node.core.svm_ranker import no_op_actions

    spec = WorldSpec.load("flat", 0)
    with World(spec) as world:
        order = CategoryRanker(AllRanker()).rank(world, None, range(len(spec.actions)))
        noop = no_op_actions(world, range(len(spec.actions)))
    assert sorted(order) == list(range(len(spec.actions)))
    assert {0, 5, 6, 7} <= noop and set(order[-len(noop):]) == noop
    moving = [c for c in order if c not in noop]
    categories = [spec.actions.get(c).category for c in moving]
    kinds = len(set(categories))
    assert kinds >= 4 and len(set(categories[:kinds])) == kinds       # the first K picks: K different kinds
    assert moving[:kinds] == sorted(moving[:kinds])                     # each the kind's best by the base (id order)
    first_of = {k: min(c for c in moving if spec.actions.get(c).category == k) for k in set(categories)}
    assert sorted(moving[:kinds]) == sorted(first_of.values())


def _slow_spec() -> WorldSpec:
    """A world the schemas still allow that takes long to build: 10 s of settling at 1e-4 s steps (100,000
    physics steps in the world's constructor, where no cancel flag is looked at)."""
    spec = WorldSpec.load("flat", 0)
    return dataclasses.replace(spec, physics=dataclasses.replace(spec.physics, time_step=1e-4, control_rate=100.0,
                                                                 settle_time=10.0))


@pytest.mark.reliability("search pool", "cancel while the workers build a slow world: the search ends cancelled "
                                        "within the grace (workers killed, replaced for the next search)")
def test_cancel_while_workers_build_a_slow_world_stops_them():
    """A snapshot whose world took minutes to build sat at 0 evaluations; planner/cancel said 'cancelled' and
    nothing stopped (the workers never looked at the flag)."""
    import threading
    import time

    from snake_planner_node.core.search.local_pool import CANCEL_GRACE_S

    cancel = threading.Event()
    with Planner("local", 1) as planner:
        stuck = planner.backend._procs[0]
        threading.Timer(1.0, cancel.set).start()
        start = time.monotonic()
        result = planner.plan(_slow_spec(), SearchSettings.from_config(search="greedy", depth=1, candidates=SMALL),
                              cancel=cancel)
        elapsed = time.monotonic() - start
        assert result.cancelled and result.evaluations == 0
        assert elapsed < 1.0 + CANCEL_GRACE_S + 5.0, elapsed
        assert not stuck.is_alive()
        after = planner.plan(WorldSpec.load("flat", 0), SearchSettings.from_config(search="greedy", depth=1, candidates=SMALL))
        assert after.evaluations == len(SMALL) and planner.backend._procs[0].pid != stuck.pid


ORPHAN_OWNER = """
import dataclasses, sys
from snake_sim_node.core.spec import WorldSpec
from snake_planner_node.core.search import Planner, SearchSettings
if __name__ == "__main__":   # (spawn imports this file again in the worker)
    spec = WorldSpec.load("flat", 0)
    spec = dataclasses.replace(spec, physics=dataclasses.replace(spec.physics, time_step=1e-4, control_rate=100.0,
                                                                 settle_time=10.0))
    with Planner("local", 1) as planner:
        print(planner.backend._procs[0].pid, flush=True)
        planner.plan(spec, SearchSettings.from_config(search="greedy", depth=1, candidates=(0, 15)))
"""


@pytest.mark.reliability("search pool", "owner SIGKILLed while its worker is inside one long call: the worker "
                                        "exits within seconds (it was left under PID 1, burning a core)")
def test_a_worker_in_a_long_call_never_outlives_its_owner(processes, tmp_path):
    import os
    import signal
    import sys
    import time

    from conftest import process_gone

    script = tmp_path / "owner.py"
    script.write_text(ORPHAN_OWNER)
    owner = processes.start(sys.executable, str(script))
    worker = int(owner.stdout.readline())
    time.sleep(2.0)                       # the worker is building the slow world
    assert not process_gone(worker)
    os.kill(owner.pid, signal.SIGKILL)
    owner.wait(timeout=30)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not process_gone(worker):
        time.sleep(0.1)
    gone = process_gone(worker)
    if not gone:
        os.kill(worker, signal.SIGKILL)
    assert gone, "the worker outlived its owner by 10 s"


@pytest.mark.reliability("CLI arguments", "snake plan names its summed simulated time as a sum over simulations "
                                          "(it printed 'sim time 173.5 s' for a plan of 3 s)")
def test_snake_plan_says_its_simulated_time_is_summed_over_the_simulations():
    out = run_snake("plan", "--search", "greedy", "--depth", "1", "--terrain", "flat", "--workers", "1", timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "sim time" not in out.stdout
    assert "(summed over the 35 simulations)" in out.stdout, out.stdout
