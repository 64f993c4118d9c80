"""The search's printed simulation bound and the cost guards (snake_planner_node.core.search.planner,
receding): true upper bounds on real searches, saturating, checked before anything runs."""

from __future__ import annotations

import json
import re
import time

import pytest

from conftest import run_snake
from snake_planner_node.core.search.planner import BOUND_CAP, simulation_bound, tree_size


pytestmark = pytest.mark.timeout(900)


def _printed_bound(stderr: str) -> int:
    m = re.search(r"at most ([\d,]+) simulations", stderr)
    assert m, stderr
    return int(m.group(1).replace(",", ""))


BEAM_CASES = [   # small real searches on which pruning replaces children and stalled tiers widen
    ["--search", "beam", "--depth", "6", "--tier", "1", "--beam", "1", "--terrain", "flat"],   # the case
    ["--search", "beam", "--depth", "4", "--tier", "2", "--beam", "2", "--terrain", "rubble", "--seed", "1",
     "--candidates", "0,1,2,15,16,17,18,30"],
    ["--search", "beam", "--depth", "3", "--tier", "3", "--beam", "2", "--terrain", "step", "--ranker", "oracle",
     "--candidates", "0,15,16,17,18,19"],
    ["--search", "beam", "--depth", "3", "--tier", "3", "--beam", "2", "--terrain", "rubble", "--seed", "4",
     "--ranker", "oracle", "--oracle-lookahead", "2", "--candidates", "0,15,16,17"],   # exact tier values
    ["--search", "beam", "--depth", "2", "--tier", "2", "--beam", "3", "--stall-root-beam", "0", "--terrain", "rubble",
     "--seed", "3", "--candidates", "0,5,10,15,16,17,20,25"],
    ["--search", "tiered", "--depth", "2", "--tier", "1", "--terrain", "rubble", "--seed", "2",
     "--candidates", "0,15,16,17,18"],
]


@pytest.mark.reliability("search cost", "the printed 'at most N simulations' holds on real beam searches (pruned "
                                        "children replaced, stalled tiers widened, oracle ranker): simulations <= N")
@pytest.mark.parametrize("args", BEAM_CASES, ids=lambda a: " ".join(a[:8] + a[a.index("--oracle-lookahead"):][:2]
                                                                    if "--oracle-lookahead" in a else a[:8]))
def test_printed_simulation_bound_holds_on_real_searches(args):
    result = run_snake("plan", *args, "--workers", "2", "--json", timeout=800)
    assert result.returncode == 0, result.stderr
    bound = _printed_bound(result.stderr)
    out = json.loads(result.stdout)
    done = out["evaluations"] + out["ranker_evaluations"]
    assert done <= bound, f"{done} simulations against a printed bound of {bound}"
    if args[:8] == BEAM_CASES[0][:8]:
        assert out["widened_tiers"] or sum(out["pruned"].values()), "the case exercises what the old bound left out"


@pytest.mark.reliability("search cost", "the cost guard compares the true bound: a beam search whose old count "
                                        "was below the guard but whose bound is above it is refused")
def test_cost_guard_uses_the_true_bound(tmp_path):
    config = tmp_path / "planner.yaml"
    from snake_planner_node.core.search.settings import load_planner_config
    import yaml
    data = load_planner_config()
    # the old count of this search: 6; its true bound: 420 (its tree 210 with every pruned child replaced, and
    # 35 a tier for a first level all pruned as backtracking before the tier is searched again without that rule)
    data["cost_guard"]["max_simulations"] = 100
    config.write_text(yaml.safe_dump(data))
    result = run_snake("plan", *BEAM_CASES[0], "--planner-config", str(config), timeout=120)
    assert result.returncode == 2 and "refused" in result.stderr and "at most 420 simulations" in result.stderr
    assert result.stdout == ""


def _twin_traverses(tmp_path, depth: int, options: list[str]):
    """Two in-process traverses of one field with the twin under a friction gap (beam 2, d_tier 2): as they
    are, into tmp_path/plain, and with `options`, into tmp_path/other. Both exited 0."""
    base = ["traverse", "--no-ros", "--terrain", "rubble", "--seed", "3", "--depth", str(depth), "--tier", "2",
            "--search", "beam", "--beam", "2", "--ranker", "random", "--workers", "1", "--no-render",
            "--gap", "friction_low", "--twin", "--json"]
    plain = run_snake(*base, "--out", str(tmp_path / "plain"), timeout=600)
    other = run_snake(*base, *options, "--out", str(tmp_path / "other"), timeout=600)
    assert plain.returncode == 0 and other.returncode == 0, (plain.stderr[-2000:], other.stderr[-2000:])
    return plain, other


@pytest.mark.reliability("search cost", "planning while moving: the printed bound of `snake traverse --plan-while-moving` "
                                        "counts every round after the first twice (pre-planned, then replanned) and holds "
                                        "on a real traverse that replanned")
def test_the_traverse_bound_counts_the_rounds_planning_while_moving_searches_again(tmp_path):
    from snake_planner_node.core.receding import plan_simulation_bound, searches_at_most
    from snake_planner_node.core.search import SearchSettings
    from snake_planner_node.core.search.planner import settings_bound
    settings = SearchSettings.from_config(search="beam", depth=6, tier=2, beam=2, ranker="random")
    per_round = settings_bound(settings.limited_to(2))
    assert settings_bound(settings) == 3 * per_round
    assert searches_at_most(settings, receding=False) == 1 and searches_at_most(settings, receding=True) == 3
    assert plan_simulation_bound(settings, True) == settings_bound(settings)
    assert plan_simulation_bound(settings, True, pipelined=True) == 5 * per_round     # rounds 2 and 3 twice
    assert plan_simulation_bound(settings, False, pipelined=True) == settings_bound(settings)   # open loop: one search
    # a real traverse whose robot is not its model (every measurement beyond a 1 mm tolerance: each round replanned)
    plain, moving = _twin_traverses(tmp_path, 6, ["--plan-while-moving", "0.001"])
    summary = json.loads(moving.stdout)
    assert summary["prediction"]["replanned"] == 2, summary["prediction"]
    bound = _printed_bound(moving.stderr)
    assert bound == _printed_bound(plain.stderr) * 5 // 3
    assert summary["evaluations"] <= bound, f"{summary['evaluations']} simulations against a printed bound of {bound}"


@pytest.mark.reliability("search cost", "committing fewer actions a round: the printed bound of `snake traverse "
                                        "--commit-actions K` counts every round's search and holds on a real traverse")
def test_the_traverse_bound_counts_the_rounds_of_committing_fewer_actions(tmp_path):
    whole, one = _twin_traverses(tmp_path, 4, ["--commit-actions", "1"])
    summary = json.loads(one.stdout)
    plan = json.loads((tmp_path / "other" / "plan.json").read_text())
    # 4 rounds of 1 action (the twin's root re-measured each time) against 2 of 2
    assert summary["state"] == "done" and summary["actions_executed"] == 4 and summary["replans"] == 3
    assert [len(r["actions"]) for r in plan["prediction"]["rounds"]] == [1, 1, 1, 1]
    assert json.loads(whole.stdout)["replans"] == 1
    bound = _printed_bound(one.stderr)
    assert bound == _printed_bound(whole.stderr) * 2     # 4 searches of a tier of 2 (the last of 1: less) against 2
    assert summary["evaluations"] <= bound, f"{summary['evaluations']} simulations against a printed bound of {bound}"


@pytest.mark.reliability("search cost", "the bound without reduction is the tree size; huge depths saturate at once")
def test_simulation_bound_is_the_tree_without_reduction_and_saturates():
    for n, depth, tier in ((4, 3, 3), (5, 4, 1), (4, 6, 2), (35, 2, 2)):
        assert simulation_bound(n, depth, tier, n, n) == tree_size(n, depth, tier)
    assert simulation_bound(35, 6, 1, 1, 35) == 210
    start = time.monotonic()
    assert simulation_bound(35, 10 ** 30, 10 ** 30) == BOUND_CAP
    assert simulation_bound(35, 10 ** 30, 1, 1, 35) == BOUND_CAP
    assert simulation_bound(35, 50_000, 50_000) == BOUND_CAP
    assert simulation_bound(35, 10 ** 30, 3, 1, 1, ranker_simulates=True) == BOUND_CAP
    assert time.monotonic() - start < 0.5


@pytest.mark.reliability("search cost", "`snake plan` / `snake traverse --no-ros` with depth 50,000 or 10^30: "
                                        "refused at once (no big-integer sums), nothing written")
@pytest.mark.parametrize("command", ["plan", "traverse"])
@pytest.mark.parametrize("depth", ["50000", "1000000000000000000000000000000"])
def test_size_guard_refuses_huge_depths_at_once(tmp_path, command, depth):
    extra = ["--no-ros", "--out", str(tmp_path / "run")] if command == "traverse" else []
    start = time.monotonic()
    result = run_snake(command, "--search", "exhaustive", "--depth", depth, *extra, timeout=60)
    assert result.returncode == 2, result.stderr
    assert "refused" in result.stderr and "more than 1e18 simulations" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and result.stdout == ""
    assert time.monotonic() - start < 30
    assert not (tmp_path / "run").exists()


@pytest.mark.reliability("search cost", "--workers above 4 per core (plan, traverse, collect): refused at once with "
                                        "the cap, no worker started, nothing written")
@pytest.mark.parametrize("command", ["plan", "traverse", "collect"])
def test_workers_are_capped_with_a_clear_message(tmp_path, command):
    import os
    cap = 4 * (os.cpu_count() or 1)
    extra = {"plan": [], "traverse": ["--no-ros", "--out", str(tmp_path / "run")],
             "collect": ["--fields", "1", "--out", str(tmp_path / "run")]}[command]
    for workers in (1000, cap + 1):
        start = time.monotonic()
        result = run_snake(command, "--workers", str(workers), *extra, timeout=60)
        assert result.returncode == 2 and result.stdout == "", result.stderr
        assert f"workers {workers} is more than this machine can run: at most {cap}" in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1
        assert time.monotonic() - start < 30 and not (tmp_path / "run").exists()


@pytest.mark.reliability("search cost", "`snake collect` prints its size and estimate first, and its guard refuses "
                                        "docs/usage.md's --depth 6 --tier 3 over 4 fields (353,080) or a depth of 10^30 at once")
def test_collect_prints_its_cost_and_refuses_above_the_guard(tmp_path):
    out = tmp_path / "data"
    for args, expected in ((["--fields", "4", "--depth", "6", "--tier", "3"], "at most 353,080 simulations"),
                           (["--fields", "1", "--depth", "1" + "0" * 30, "--tier", "2"], "more than 1e18 simulations")):
        start = time.monotonic()
        result = run_snake("collect", *args, "--out", str(out), timeout=60)
        assert result.returncode == 2 and "refused" in result.stderr and expected in result.stderr, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1 and time.monotonic() - start < 30
        assert not out.exists()
    result = run_snake("collect", "--fields", "1", "--mode", "rollout", "--depth", "2", "--workers", "1",
                       "--out", str(out), "--json", timeout=600)
    assert result.returncode == 0, result.stderr
    first = result.stderr.strip().splitlines()[0]
    assert first.startswith("snake collect: 1 field(s) of rollout mode, depth 2: at most 72 simulations, estimated")
    assert json.loads(result.stdout)["evaluations"] <= 72
