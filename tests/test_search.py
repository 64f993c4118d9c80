"""Search algorithms on a cheap fake world that counts every simulation: tree sizes of the paper's
formulas, save/restore from the parent (no node simulated twice), ranker-reduced beams, pruning, ties,
sample recording, cancellation and bad settings. The real simulator is in test_search_real.py."""
from __future__ import annotations

import hashlib
import itertools
import math
import threading

import numpy as np
import pytest

from snake_sim_node.core.reward import Metrics
from snake_planner_node.core.rankers import (AllRanker, ExploringRanker, OracleRanker, RandomRanker, RankerError,
                                        make_ranker)
from snake_planner_node.core.search import Planner, SearchError, SearchSettings, tree_size


def fake_reward(path: tuple[int, ...]) -> float:
    """A deterministic, irregular reward of a whole action sequence."""
    digest = hashlib.sha256(repr(path).encode()).digest()
    return int.from_bytes(digest[:4], "little") / 2**32 - 0.5


def fake_terrain(world: "FakeWorld") -> np.ndarray:
    """What a fake world "sees" ahead of its node (a real World's is features.terrain_ahead)."""
    return np.array([float(len(world.path)), -1.0])


class _Saved:
    def __init__(self, world: "FakeWorld", path: tuple[int, ...]):
        self.world, self.path, self.released = world, path, False
        world.live_saves += 1

    def release(self) -> None:
        if not self.released:
            self.released = True
            self.world.live_saves -= 1


class FakeWorld:
    """Just enough of World: the state is the action path; run_action records what was simulated."""

    def __init__(self, log: list, reward=fake_reward, prune=None):
        self.path: tuple[int, ...] = ()
        self.log, self.reward_fn, self.prune_fn = log, reward, prune
        self.sim_time, self.live_saves = 0.0, 0

    def run_action(self, action: int) -> Metrics:
        self.path += (int(action),)
        self.sim_time += 0.5
        self.log.append(self.path)
        return self.metrics()

    def metrics(self) -> Metrics:
        r = self.reward_fn(self.path)
        return Metrics(y_min=r, c_pairwise=float(len(self.path)), reward=r, mean_y=0.0)

    def save(self) -> _Saved:
        return _Saved(self, self.path)

    def restore(self, saved: _Saved) -> None:
        assert not saved.released, "restored a released state"
        self.path = saved.path

    def prune_reason(self, root_mean_y: float) -> str | None:
        """prune_fn's reason; its "backtrack" stands for the real rule, which never fires below a line of
        -inf (the tree's fallback search without it)."""
        reason = self.prune_fn(self.path) if self.prune_fn else None
        return None if reason == "backtrack" and root_mean_y == -math.inf else reason

    def check_health(self) -> None:
        pass

    def joint_angles(self) -> np.ndarray:
        return np.array([float(sum(self.path)), float(len(self.path))])

    def body_positions(self) -> np.ndarray:
        return np.zeros((2, 3)) + len(self.path)

    def close(self) -> None:
        pass


class FakeRoot:
    """A world factory (a search root) with `n_actions`; keeps the log of every simulated path."""

    def __init__(self, n_actions: int, **world_kwargs):
        self.n_actions = n_actions
        self.log: list[tuple[int, ...]] = []
        self.world_kwargs = world_kwargs
        self.worlds: list[FakeWorld] = []

    def __call__(self) -> FakeWorld:
        self.worlds.append(FakeWorld(self.log, **self.world_kwargs))
        return self.worlds[-1]


def settings_for(root: FakeRoot, **overrides) -> SearchSettings:
    """Resolved settings for a fake root (the config's defaults, but no explore and no stall widening unless
    asked: exact trees)."""
    return SearchSettings.from_config(n_actions=root.n_actions,
                                      **{"backend": "inline", "explore": 0, "stall_root_beam": 0, **overrides})


def run(root: FakeRoot, **overrides):
    settings = settings_for(root, **overrides)
    with Planner("inline") as planner:
        return planner.plan(root, settings)


def all_paths(n: int, depth: int) -> list[tuple[int, ...]]:
    return [p for d in range(1, depth + 1) for p in itertools.product(range(n), repeat=d)]


def test_exhaustive_simulates_every_node_exactly_once_from_its_parent():
    root = FakeRoot(4)
    result = run(root, search="exhaustive", depth=3, prune=False)
    assert result.evaluations == 4 + 4**2 + 4**3 == tree_size(4, 3, 3)
    assert sorted(root.log) == sorted(all_paths(4, 3))       # each node once: nothing replayed from the root
    assert result.replay_evaluations == 0
    best = max((p for p in all_paths(4, 3) if len(p) == 3), key=lambda p: (fake_reward(p), [-a for a in p]))
    assert result.actions == list(best)
    assert [s["reward"] for s in result.steps] == [fake_reward(best[:i]) for i in (1, 2, 3)]
    assert result.sim_time_s == pytest.approx(0.5 * result.evaluations)
    assert root.worlds[0].live_saves == 1                     # only the worker's root state stays saved


def test_greedy_is_n_times_d_and_takes_the_best_action_each_step():
    root = FakeRoot(5)
    result = run(root, search="greedy", depth=4, prune=False)
    assert result.evaluations == 5 * 4 == tree_size(5, 4, 1)
    prefix: tuple[int, ...] = ()
    for _ in range(4):
        prefix += (max(range(5), key=lambda a: (fake_reward(prefix + (a,)), -a)),)
    assert result.actions == list(prefix)
    assert result.replay_evaluations == 3                     # one new action per tier, in the one worker


def test_tiered_is_tiers_times_the_subtree_and_continues_from_the_best():
    root = FakeRoot(4)
    result = run(root, search="tiered", depth=6, tier=2, prune=False)
    assert result.evaluations == 3 * (4 + 16) == tree_size(4, 6, 2)
    prefix: tuple[int, ...] = ()
    for _ in range(3):
        leaves = [prefix + p for p in itertools.product(range(4), repeat=2)]
        prefix = max(leaves, key=lambda p: (fake_reward(p), [-a for a in p]))
    assert result.actions == list(prefix)


class ModRanker:
    """A test ranker whose order depends on the state: (action + 3 * sum(path)) mod n, then id."""

    name = "mod"

    def __init__(self, n: int):
        self.n = n

    def rank(self, world, previous_action, candidates, remaining=None):
        s = int(world.joint_angles()[0])
        return sorted(candidates, key=lambda a: ((a + 3 * s) % self.n, a))


def test_beam_expands_exactly_the_rankers_top_k(monkeypatch):
    n, k = 6, 2
    ranker = ModRanker(n)
    monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: ranker)
    root = FakeRoot(n)
    result = run(root, search="beam", depth=4, tier=2, beam=k, prune=False)
    assert result.evaluations == 2 * (k + k * k) == tree_size(n, 4, 2, k)
    assert len(set(root.log)) == result.evaluations                 # each node once ...
    assert len(root.log) == result.evaluations + result.replay_evaluations == 14   # ... plus moving to tier 2's root
    top = lambda path: set(sorted(range(n), key=lambda a: ((a + 3 * sum(path)) % n, a))[:k])
    for path in root.log:
        assert path[-1] in top(path[:-1]), f"{path} is not in the ranker's top {k} at its parent"


def test_a_beam_whose_top_k_are_pruned_falls_back_to_the_next_ranked_actions(monkeypatch):
    """A big rock prunes many children: the beam keeps the best-ranked K that survive, not the top K."""
    n, k = 6, 2
    monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: AllRanker())
    pruned_ids = {0, 1, 2}                       # the ranker's (id order's) top three are always pruned
    root = FakeRoot(n, prune=lambda p: "backtrack" if p[-1] in pruned_ids else None)
    result = run(root, search="beam", depth=4, tier=2, beam=k)
    assert len(result.actions) == 4 and not result.stopped
    assert set(result.actions) <= {3, 4}         # the next-ranked survivors
    # every expanded node simulated its children in ranked order until K survived: 0, 1, 2 (pruned), 3, 4
    assert result.evaluations == 2 * (5 + k * 5) and result.pruned["backtrack"] == 2 * (3 + k * 3)
    # at the tier root the ranking falls back the same way: with the top K pruned, the next K are searched
    root = FakeRoot(n, prune=lambda p: "backtrack" if p[-1] in {0, 1} else None)
    result = run(root, search="beam", depth=2, tier=1, beam=k)
    assert result.actions and set(result.actions) <= {2, 3} and not result.stopped
    assert result.evaluations == 2 * 4
    # and when every candidate is pruned (the backtrack fallback off) the search still stops, saying why
    result = run(FakeRoot(n, prune=lambda p: "backtrack"), search="beam", depth=2, tier=1, beam=k,
                 backtrack_fallback=False)
    assert result.actions == [] and "pruned" in result.stopped and result.evaluations == n


def test_a_tier_pruned_everywhere_as_backtracking_is_searched_again_without_that_rule(monkeypatch):
    """Every first action of tier 2 slides back (pruned as backtracking): the plan used to end there. With
    backtrack_fallback the tier is searched again without the backtrack rule and the plan goes on; the
    other rules still prune, and a tier pruned only by them still ends the plan."""
    from snake_planner_node.core.search.planner import settings_bound
    n, k = 6, 2
    monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: AllRanker())
    slides = lambda p: "backtrack" if len(p) == 3 else None    # tier 2's first level, every action
    result = run(FakeRoot(n, prune=slides), search="beam", depth=4, tier=2, beam=k)
    assert len(result.actions) == 4 and result.stopped is None and result.fallback_tiers == 1
    tier = k + k * k                                           # a beam-2 tier of depth 2 without pruning
    assert result.evaluations == tier + n + tier               # tier 1, tier 2's pruned first level, its search again
    assert result.pruned["backtrack"] == n                     # the second search prunes nothing
    assert result.to_dict()["fallback_tiers"] == 1
    off = run(FakeRoot(n, prune=slides), search="beam", depth=4, tier=2, beam=k, backtrack_fallback=False)
    assert len(off.actions) == 2 and off.stopped == "every branch of tier 2 was pruned" and off.fallback_tiers == 0
    assert off.evaluations == tier + n
    coiled = run(FakeRoot(n, prune=lambda p: "coiled" if len(p) == 3 else None), search="beam", depth=4, tier=2, beam=k)
    assert len(coiled.actions) == 2 and coiled.fallback_tiers == 0 and coiled.evaluations == tier + n
    # A tier that falls back on a mixed first level: it tries all n twice (the second time, whatever the
    # other rules prune is replaced by the next-ranked action): the printed bound counts that search too.
    mixed = lambda p: ("coiled" if p[-1] < n - 1 else "backtrack") if len(p) == 1 else ("coiled" if p[-1] < n - 1 else None)
    worst = run(FakeRoot(n, prune=mixed), search="beam", depth=2, tier=2, beam=1)
    assert worst.actions == [n - 1, n - 1] and worst.fallback_tiers == 1
    settings = settings_for(FakeRoot(n), search="beam", depth=2, tier=2, beam=1)
    assert worst.evaluations == n + (n + n) == settings_bound(settings)   # the bound is met exactly
    import dataclasses
    assert settings_bound(dataclasses.replace(settings, backtrack_fallback=False)) == n + n < worst.evaluations


@pytest.mark.parametrize("split", [True, False], ids=["node and branch tasks", "whole subtrees"])
def test_progress_never_goes_back_when_a_tier_is_searched_again(monkeypatch, split):
    """A tier searched again without the backtrack rule reports its work a second time: the fraction shown
    stays where it was (a progress bar and its ETA never run back), each tier is reported done once, and the
    last report is 1 with every simulation counted."""
    n, k = 6, 2
    monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: AllRanker())
    monkeypatch.setattr("snake_planner_node.core.search.planner.split_below_first_level", lambda settings: split)
    root = FakeRoot(n, prune=lambda p: "backtrack" if len(p) == 3 else None)   # tier 2's first level slides back
    seen = []
    with Planner("inline") as planner:
        result = planner.plan(root, settings_for(root, search="beam", depth=4, tier=2, beam=k, ranker="svm"),
                              progress=lambda f, i, e: seen.append((f, i, e)))
    assert result.fallback_tiers == 1 and len(result.actions) == 4
    fractions = [f for f, _, _ in seen]
    assert fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0)
    assert [f for f in fractions if f == pytest.approx(0.5)] == [pytest.approx(0.5)]   # tier 1 done: once
    # while tier 2 is searched again the fraction holds below 1 and the simulations go on being counted
    held = [(e, e2) for (f, i, e), (f2, i2, e2) in zip(seen, seen[1:]) if i == i2 == 1 and f == f2 < 1]
    assert held and any(e2 > e for e, e2 in held)
    assert seen[-1][2] == result.evaluations
    assert [e for _, _, e in seen] == sorted(e for _, _, e in seen)


def test_ties_are_broken_by_the_lower_action_id():
    root = FakeRoot(5, reward=lambda p: float(p[-1] % 2) if p else 0.0)   # every odd last action ties
    result = run(root, search="exhaustive", depth=2, prune=False)
    assert result.actions == [0, 1]


def test_pruned_nodes_are_counted_by_reason_and_not_expanded():
    rules = lambda p: "backtrack" if p[-1] == 0 else "coiled" if p[-2:] == (1, 1) else "infeasible" if p == (2, 3) else None
    root = FakeRoot(4, prune=rules)
    result = run(root, search="exhaustive", depth=3)
    expected: dict[str, int] = {}
    simulated = []

    def walk(path):
        simulated.append(path)
        reason = rules(path)
        if reason:
            expected[reason] = expected.get(reason, 0) + 1
        elif len(path) < 3:
            for a in range(4):
                walk(path + (a,))
    for a in range(4):
        walk((a,))
    assert sorted(root.log) == sorted(simulated)
    assert result.evaluations == len(simulated) < tree_size(4, 3, 3)
    assert {k: v for k, v in result.pruned.items() if v} == expected
    assert all(rules(result.actions[:i]) is None for i in range(1, 4))   # a pruned node is never chosen

    full = run(FakeRoot(4, prune=rules), search="exhaustive", depth=3, prune=False)
    assert full.evaluations == tree_size(4, 3, 3) and sum(full.pruned.values()) == 0


def test_a_tier_with_every_branch_pruned_stops_the_search():
    result = run(FakeRoot(3, prune=lambda p: "coiled" if len(p) >= 2 else None), search="tiered", depth=4, tier=2)
    assert result.stopped and result.actions and len(result.actions) == 1
    result = run(FakeRoot(3, prune=lambda p: "backtrack"), search="greedy", depth=3, backtrack_fallback=False)
    assert result.actions == [] and result.evaluations == 3 and "pruned" in result.stopped
    # with the fallback (the default), the tiers pruned as backtracking are searched once more and the plan goes on
    result = run(FakeRoot(3, prune=lambda p: "backtrack" if len(p) >= 2 else None), search="greedy", depth=3)
    assert len(result.actions) == 3 and result.fallback_tiers == 2 and result.stopped is None
    assert result.evaluations == 3 + 2 * (3 + 3)


def test_record_samples_gives_one_row_per_evaluated_action_of_an_expanded_node():
    root = FakeRoot(3, prune=lambda p: "coiled" if p == (1, 2) else None)
    featurizer = lambda world: np.array([len(world.path), sum(world.path), 7.0])
    settings = settings_for(root, search="tiered", depth=4, tier=2, record_samples=True)
    with Planner("inline") as planner:
        result = planner.plan(root, settings, featurizer=featurizer, terrain=fake_terrain)
    s = result.samples
    assert s["features"].shape == (result.evaluations, 3) and s["features"].dtype == np.float64
    assert len(s["action"]) == result.evaluations == 2 * (3 + 9)
    first = np.arange(len(s["action"])) < 12                       # the first tier's rows come first
    top = first & (s["depth"] == 1)
    assert list(s["action"][top]) == [0, 1, 2] and np.all(s["previous_action"][top] == -1)
    assert np.all(s["features"][top] == [0.0, 0.0, 7.0]) and np.all(s["node_reward"][top] == fake_reward(()))
    assert s["terrain_ahead"].shape == (result.evaluations, 2) and np.all(s["terrain_ahead"][top] == [0.0, -1.0])
    assert np.allclose(s["reward_after"][top], [fake_reward((a,)) for a in range(3)])
    assert list(s["pruned"]).count("coiled") == result.pruned["coiled"] >= 1
    below = first & (s["depth"] == 2) & (s["previous_action"] == 1)   # the children of node (1,)
    assert list(s["action"][below]) == [0, 1, 2] and np.all(s["features"][below] == [1.0, 1.0, 7.0])
    assert np.all(s["terrain_ahead"][below] == [1.0, -1.0])        # the node's own terrain, not its root's
    assert list(s["pruned"][below]) == ["", "", "coiled"]
    second = ~first & (s["depth"] == 1)                             # the second tier starts after the first's best
    a, b = result.actions[:2]
    assert np.all(s["previous_action"][second] == b) and np.all(s["features"][second] == [2.0, a + b, 7.0])


@pytest.mark.parametrize("search,beam", [("exhaustive", None), ("beam", 2)])
def test_the_tier_value_label_is_the_best_reward_in_the_rows_subtree(monkeypatch, search, beam):
    """tier_best of every recorded row equals a brute-force recomputation over the simulated subtree: the
    best reward of the row's node and of every unpruned descendant simulated in the same tier."""
    if beam:
        monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: ModRanker(4))
    rules = lambda p: "coiled" if p[-2:] == (1, 1) else "backtrack" if p == (2,) else None
    root = FakeRoot(4, prune=rules)
    featurizer = lambda world: np.array([float(len(world.path))])
    extra = {"beam": beam} if beam else {}
    settings = settings_for(root, search=search, depth=3, tier=3, record_samples=True, **extra)
    with Planner("inline") as planner:
        result = planner.plan(root, settings, featurizer=featurizer, terrain=fake_terrain)
    s = result.samples
    simulated = set(root.log)
    assert len(s["action"]) == len(simulated) == result.evaluations
    for path in simulated:
        # the row of `path`: the rows are in simulation order, the same order as the log
        row = root.log.index(path)
        assert s["action"][row] == path[-1] and s["depth"][row] == len(path)
        if rules(path):
            expected = fake_reward(path)
        else:
            below = [q for q in simulated if q[:len(path)] == path and not any(rules(q[:k]) for k in range(len(path) + 1, len(q) + 1))]
            expected = max(fake_reward(q) for q in below)
        assert s["tier_best"][row] == pytest.approx(expected), path
    assert np.all(s["tier_best"] >= s["reward_after"])
    assert s["joint_angles"].shape == (len(simulated), 2)          # the FakeWorld's two "joints"


def test_the_action_that_led_to_the_root_reaches_the_ranker_and_the_samples(monkeypatch):
    """A receding-horizon round starts from a clone: the action executed before it is the root's previous
    action (a feature of the extended ranker), in ranking and in the recorded rows."""
    seen = []

    class Recording(ModRanker):
        def rank(self, world, previous_action, candidates, remaining=None):
            seen.append((len(world.path), previous_action))
            return super().rank(world, previous_action, candidates)

    monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: Recording(4))
    settings = settings_for(FakeRoot(4), search="beam", depth=2, tier=2, beam=2, record_samples=True,
                            previous_action=7)
    with Planner("inline") as planner:
        result = planner.plan(FakeRoot(4), settings, featurizer=lambda w: np.zeros(1), terrain=fake_terrain)
    assert seen[0] == (0, 7)                                   # the tier root's ranking
    assert all(prev != 7 for depth, prev in seen[1:]) and all(depth == 1 for depth, _ in seen[1:])
    top = result.samples["depth"] == 1
    assert np.all(result.samples["previous_action"][top] == 7)


def test_the_ranker_is_told_how_many_actions_are_left_in_the_tier(monkeypatch):
    """A tier-value ranker needs to know whether it picks a tier's last action: the tier root ranks with
    `remaining` = d_tier, each level below with one less; the recorded rows carry the same count."""
    seen = []

    class Recording(ModRanker):
        def rank(self, world, previous_action, candidates, remaining=None):
            seen.append((len(world.path), remaining))
            return super().rank(world, previous_action, candidates)

    monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: Recording(4))
    settings = settings_for(FakeRoot(4), search="beam", depth=6, tier=3, beam=2, record_samples=True)
    with Planner("inline") as planner:
        result = planner.plan(FakeRoot(4), settings, featurizer=lambda w: np.zeros(1), terrain=fake_terrain)
    by_depth = {}
    for depth, remaining in seen:
        by_depth.setdefault(depth % 3, set()).add(remaining)
    assert by_depth == {0: {3}, 1: {2}, 2: {1}}, seen
    s = result.samples
    np.testing.assert_array_equal(s["remaining"], 3 - s["depth"] + 1)


def test_cancel_stops_between_work_units_and_reports_it():
    cancel = threading.Event()
    calls = []

    def progress(fraction, tier, evaluations):
        calls.append(fraction)
        cancel.set()
    with Planner("inline") as planner:
        root = FakeRoot(4)
        result = planner.plan(root, settings_for(root, search="greedy", depth=5, prune=False),
                              progress=progress, cancel=cancel)
    assert result.cancelled and result.evaluations < 20 and len(calls) == 1


def test_progress_reaches_one_and_counts_evaluations():
    seen = []
    with Planner("inline") as planner:
        root = FakeRoot(3)
        result = planner.plan(root, settings_for(root, search="tiered", depth=4, tier=2, prune=False),
                              progress=lambda f, t, e: seen.append((f, t, e)))
    assert seen[-1][0] == pytest.approx(1.0) and seen[-1][2] == result.evaluations == 24
    assert [f for f, _, _ in seen] == sorted(f for f, _, _ in seen)


@pytest.mark.reliability("search", "bad search settings: one clear SearchError, nothing runs")
@pytest.mark.parametrize("overrides, message", [
    (dict(search="tiered", depth=5, tier=2), "not a multiple of tier"),
    (dict(search="beam", depth=2, tier=1, beam=36), "larger than the number of actions"),
    (dict(search="beam", depth=2, tier=1, beam=0), "beam must be an integer >= 1"),
    (dict(search="greedy", depth=0), "depth must be an integer >= 1"),
    (dict(search="greedy", depth=2, ranker="nope"), "unknown ranker"),
    (dict(search="walk", depth=2), "unknown search"),
    (dict(search="greedy", depth=2, candidates=(1, 1)), "distinct ids"),
    (dict(search="greedy", depth=2, candidates=(40,)), "distinct ids"),
    (dict(search="beam", depth=3, tier=3, by_category="yes"), "by_category must be true or false"),
])
def test_bad_settings_are_one_clear_error(overrides, message):
    with pytest.raises(SearchError, match=message):
        SearchSettings.from_config(n_actions=35, **overrides)


def test_config_defaults_and_effective_tier_and_beam():
    s = SearchSettings.from_config()
    assert s.search in ("exhaustive", "greedy", "tiered", "beam") and s.depth >= 1
    assert s.n_actions == 35 and s.candidates == tuple(range(35))   # the action set's size, not a number in code
    assert SearchSettings.from_config(search="exhaustive", depth=3).tier == 3
    g = SearchSettings.from_config(search="greedy", depth=4, tier=3, beam=2)
    assert (g.tier, g.beam, g.tiers, g.reduced) == (1, 35, 4, False)
    b = SearchSettings.from_config(search="beam", depth=6, tier=3, beam=5)
    assert (b.tier, b.beam, b.tiers, b.reduced) == (3, 5, 2, True)
    t = SearchSettings.from_config(search="tiered", depth=6, tier=3, beam=5, candidates=[9, 2, 4])
    assert (t.tier, t.beam, t.candidates) == (3, 3, (2, 4, 9))   # no reduction: K is every candidate


@pytest.mark.reliability("search", "unknown ranker or missing SVM model file: a clear RankerError")
def test_rankers_by_name_and_their_errors(tmp_path):
    assert isinstance(make_ranker("all"), AllRanker)
    assert isinstance(make_ranker("random", seed=3), RandomRanker)
    assert isinstance(make_ranker("oracle"), OracleRanker)
    with pytest.raises(RankerError, match="unknown ranker"):
        make_ranker("best")
    with pytest.raises(RankerError, match="needs a model file"):
        make_ranker("svm")
    with pytest.raises(RankerError, match="does not exist"):
        make_ranker("svm", model_path=tmp_path / "missing.npz")


def test_random_ranker_is_a_function_of_seed_and_state():
    world_a, world_b = FakeWorld([]), FakeWorld([])
    world_a.path = world_b.path = (1, 2)
    r = RandomRanker(5)
    order = r.rank(world_a, 2, range(10))
    assert sorted(order) == list(range(10))
    assert RandomRanker(5).rank(world_b, 2, list(range(10))[::-1]) == order   # not call order, not input order
    assert RandomRanker(6).rank(world_a, 2, range(10)) != order
    world_b.path = (2, 2)
    assert RandomRanker(5).rank(world_b, 2, range(10)) != order


def test_an_exploring_ranker_keeps_the_bases_lead_then_a_seeded_random_order():
    world = FakeWorld([])
    world.path = (4, 1)
    base = ModRanker(10)
    ranked = base.rank(world, 1, range(10))
    explored = ExploringRanker(base, 3, seed=7).rank(world, 1, range(10))
    assert explored[:3] == ranked[:3] and sorted(explored) == list(range(10))
    assert explored[3:] == RandomRanker(7).rank(world, 1, ranked[3:])      # the random ranker's order of the rest
    assert explored[3:] != ranked[3:]
    assert ExploringRanker(base, 3, seed=7).rank(world, 1, range(10)) == explored   # a function of seed and state
    assert ExploringRanker(base, 0, seed=7).rank(world, 1, range(10)) == RandomRanker(7).rank(world, 1, ranked)
    pooled = ExploringRanker(base, 1, seed=7, pool=5).rank(world, 1, range(10))
    assert pooled[0] == ranked[0] and set(pooled[1:5]) == set(ranked[1:5]) and set(pooled[5:]) == set(ranked[5:])
    assert pooled[1:5] == RandomRanker(7).rank(world, 1, ranked[1:5])   # random within the base's top 5
    with pytest.raises(RankerError, match="lead and pool must be >= 0"):
        ExploringRanker(base, -1)


def test_a_beam_with_explore_expands_the_rankers_lead_and_random_picks(monkeypatch):
    """explore = m: at every expanded node the beam's K children are the ranker's top K - m and m of the
    seeded random order of the others."""
    n, k, m = 8, 3, 1
    base = ModRanker(n)
    monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: base)
    root = FakeRoot(n)
    result = run(root, search="beam", depth=4, tier=2, beam=k, explore=m, ranker="svm", ranker_seed=3, prune=False)
    assert result.evaluations == tree_size(n, 4, 2, k)
    lead = lambda path: sorted(range(n), key=lambda a: ((a + 3 * sum(path)) % n, a))[:k - m]
    by_parent: dict = {}
    for path in set(root.log):
        by_parent.setdefault(path[:-1], set()).add(path[-1])
    explored = 0
    for parent, children in by_parent.items():
        assert len(children) == k and set(lead(parent)) <= children   # the lead always, plus m others
        explored += len(children - set(lead(parent)))
    assert explored == m * len(by_parent)


def test_a_wide_beam_tries_every_action_at_the_tier_root_and_k_below(monkeypatch):
    """root_beam: the tier root's first level keeps that many (all: a wide beam, the labels of a deep
    tier at a state), every node below it the ranker's K."""
    n, k = 6, 2
    monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: ModRanker(n))
    root = FakeRoot(n)
    result = run(root, search="beam", depth=3, tier=3, beam=k, root_beam=n, ranker="svm", prune=False)
    assert result.evaluations == n * (1 + k + k * k)
    assert {p for p in root.log if len(p) == 1} == {(a,) for a in range(n)}
    with pytest.raises(SearchError, match="root_beam must be an integer 1..35"):
        SearchSettings.from_config(n_actions=35, search="beam", depth=3, tier=3, beam=5, root_beam=36)


@pytest.mark.parametrize("tier", [2, 3])
@pytest.mark.parametrize("split", [True, False], ids=["node and branch tasks", "whole subtrees"])
def test_a_narrow_leaf_level_keeps_leaf_beam_children_per_node_at_the_tiers_end(monkeypatch, tier, split):
    """leaf_beam: at a tier's last level (below its first) each node keeps the ranker's top leaf_beam children,
    every level above it K; the two ways a tier is searched (node and branch tasks, whole subtrees) agree."""
    n, k, leaf = 6, 3, 1
    monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: ModRanker(n))
    monkeypatch.setattr("snake_planner_node.core.search.planner.split_below_first_level", lambda settings: split)
    root = FakeRoot(n)
    result = run(root, search="beam", depth=2 * tier, tier=tier, beam=k, leaf_beam=leaf, ranker="svm", prune=False)
    per_tier = k + (k * k if tier == 3 else 0) + k ** (tier - 1) * leaf   # first level, middle, leaves
    assert result.evaluations == 2 * per_tier
    first_tier = [p for p in set(root.log) if len(p) == tier]
    by_parent: dict = {}
    for path in first_tier:
        by_parent.setdefault(path[:-1], set()).add(path[-1])
    assert len(by_parent) == k ** (tier - 1) and all(len(c) == leaf for c in by_parent.values())
    # the leaf kept is the ranker's best at its parent's state
    for parent, children in by_parent.items():
        s = sum(parent)
        assert children == {min(range(n), key=lambda a: ((a + 3 * s) % n, a))}
    wide = run(FakeRoot(n), search="beam", depth=2 * tier, tier=tier, beam=k, ranker="svm", prune=False)
    assert wide.evaluations == 2 * tree_size(k, tier, tier) and result.evaluations < wide.evaluations
    with pytest.raises(SearchError, match="leaf_beam must be an integer 1..35"):
        SearchSettings.from_config(n_actions=35, search="beam", depth=3, tier=3, beam=5, leaf_beam=0)


class IdRanker:
    """A test ranker that ranks by id, whatever the state."""

    name = "ids"

    def rank(self, world, previous_action, candidates, remaining=None):
        return sorted(candidates)


def test_a_stalled_tier_goes_on_to_a_wider_first_level(monkeypatch):
    """stall_root_beam: the ranker's top K lead nowhere (only the last-ranked action pays), so each tier
    stalls and its first level goes on to every action: the tier's tree becomes that of a search with n
    first-level actions (nothing simulated twice). Off (0), or a tier that does not fall below its
    root + stall_gain, is searched once."""
    n, k = 6, 2
    monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: IdRanker())
    pays = lambda path: float(path.count(n - 1))

    def search(**options):
        root = FakeRoot(n, reward=pays)
        return run(root, search="beam", depth=4, tier=2, beam=k, ranker="svm", prune=False, **options), root

    narrow_tier, wide_tier = k + k * k, n + n * k
    result, root = search(stall_root_beam=99, stall_gain=0.5)   # (at most every candidate)
    assert result.widened_tiers == 2
    assert result.actions == [n - 1, 0, n - 1, 0]
    assert [s["reward"] for s in result.steps] == [1.0, 1.0, 2.0, 2.0]
    assert result.evaluations == 2 * wide_tier
    assert result.to_dict()["widened_tiers"] == 2

    off, _ = search(stall_root_beam=0)
    assert (off.actions, off.widened_tiers, off.evaluations) == ([0, 0, 0, 0], 0, 2 * narrow_tier)
    not_below, _ = search(stall_root_beam=n, stall_gain=0.0)   # reward equal to the root's: not a stall at gain 0
    assert (not_below.actions, not_below.widened_tiers) == ([0, 0, 0, 0], 0)


@pytest.mark.parametrize("options, message", [
    (dict(stall_root_beam=-1), "stall_root_beam must be an integer >= 0 or null"),
    (dict(stall_root_beam=True), "stall_root_beam must be an integer >= 0 or null"),
    (dict(stall_gain=-0.1), "stall_gain must be a finite number >= 0"),
    (dict(stall_gain=float("nan")), "stall_gain must be a finite number >= 0"),
])
def test_stall_settings_are_checked(options, message):
    with pytest.raises(SearchError, match=message):
        SearchSettings.from_config(n_actions=35, search="beam", depth=3, tier=3, beam=5, **options)


def test_explore_pool_must_be_a_count():
    with pytest.raises(SearchError, match="explore_pool must be an integer >= 0"):
        SearchSettings.from_config(n_actions=35, search="beam", depth=3, tier=3, beam=5, explore=2, explore_pool=-3)


@pytest.mark.parametrize("explore", [-1, True, 1.5])
def test_explore_must_be_a_count_of_beam_slots(explore):
    with pytest.raises(SearchError, match="explore must be an integer >= 0"):
        SearchSettings.from_config(n_actions=35, search="beam", depth=3, tier=3, beam=5, explore=explore)


def test_the_rankers_best_keeps_its_slot_whatever_explore_asks(monkeypatch):
    """explore >= beam leaves the ranker one slot (its best); beam 1 is the ranker's greedy choice."""
    n = 8
    monkeypatch.setattr("snake_planner_node.core.search.planner.make_ranker", lambda *a, **kw: ModRanker(n))
    best = lambda path: sorted(range(n), key=lambda a: ((a + 3 * sum(path)) % n, a))[0]
    root = FakeRoot(n)
    run(root, search="beam", depth=2, tier=2, beam=3, explore=9, ranker="svm", prune=False)
    for parent in {p[:-1] for p in set(root.log)}:
        assert (*parent, best(parent)) in root.log
    greedy = FakeRoot(n)
    result = run(greedy, search="beam", depth=2, tier=2, beam=1, explore=2, ranker="svm", prune=False)
    assert result.evaluations == 2 and result.actions[0] == best(())


def test_the_last_short_round_of_a_receding_horizon_plan_is_a_valid_search():
    """A round that stopped short leaves fewer actions than a tier: the next search shrinks its tier."""
    from snake_planner_node.core.search import SearchSettings
    settings = SearchSettings.from_config(search="beam", depth=3, tier=3, beam=5)
    for remaining, expected in [(3, (3, 3)), (2, (2, 2)), (1, (1, 1)), (7, (3, 3))]:
        short = settings.limited_to(remaining)     # checked on construction: a depth-1 round has tier 1
        assert (short.depth, short.tier, short.beam) == (*expected, 5)
    exhaustive = SearchSettings.from_config(search="exhaustive", depth=4)
    assert (exhaustive.limited_to(2).depth, exhaustive.limited_to(2).tier) == (2, 2)
