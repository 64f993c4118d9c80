"""The search coordinator: tiers of ranker-reduced exhaustive search over simulator clones.

Definitions (n = number of candidate actions, d = depth, d_tier = tier depth, K = n_reduced):

- A *tier* is an exhaustive search of depth d_tier from the tier root in which every expanded node
  keeps only the ranker's top K candidates (all n when there is no reduction): children are simulated in
  ranked order until K of them survived pruning, so pruned children make way for the next-ranked ones
  (without pruning that is exactly the top K). The tier's result is
  its best node: the deepest one reached, then the highest reward R after it, ties by the lower action
  id sequence. The next tier starts from that node; pruned nodes are simulated and counted, never
  expanded and never chosen. If every branch of a tier is pruned, and some as backtracking, the tier is searched
  again without the backtrack rule (`backtrack_fallback`; the coil and infeasible rules still prune): from a
  state on a slope every single action may slide the snake back while two of them leave it. If that finds
  nothing either (or the fallback is off), the search stops there.
- **exhaustive**: one tier, d_tier = d, K = n: n + n^2 + ... + n^d simulations (44,135 for n = 35, d = 3).
- **greedy** (best-first): d tiers of depth 1, K = n: n * d simulations.
- **tiered** (the paper's modified greedy): d / d_tier tiers, K = n: (d / d_tier) * (n + ... + n^d_tier)
  simulations, whose n^d_tier leaves per tier are the paper's (d / d_tier) * n^d_tier sequences.
- **beam**: d / d_tier tiers, each over the ranker-reduced tree: (d / d_tier) * (K + K^2 + ... + K^d_tier)
  simulations, K^d_tier leaves per tier. The ranker's own simulations (oracle) are counted apart as
  `ranker_evaluations`.

`evaluations` counts tree nodes, i.e. action simulations of the tree: with pruning off (`prune=False`)
it equals the formula exactly. Moving the workers to a new tier root costs each worker the d_tier
actions just chosen (`replay_evaluations`, not part of the tree).
"""
from __future__ import annotations

import os
import threading
import time
from typing import Any, Callable

from snake_planner_node.core.rankers import CategoryRanker, ExploringRanker, Ranker, RankerError, make_ranker
from snake_planner_node.core.search.backend import Backend, Cancelled
from snake_planner_node.core.search.backends import make_backend
from snake_planner_node.core.search.gait import run_gait
from snake_planner_node.core.search.result import PRUNE_REASONS, SearchResult
from snake_planner_node.core.search.root import SearchRoot, search_root
from snake_planner_node.core.search.settings import SearchError, SearchSettings, load_planner_config
from snake_planner_node.core.search.tasks import (BranchTask, GotoTask, Job, NodeTask, RankTask, SubtreeTask,
                                                 TaskResult, columnar, split_tier)

Progress = Callable[[float, int, int], None]   # (fraction done, tier index, evaluations so far)


def monotone(progress: Progress | None) -> Progress | None:
    """`progress` with a fraction that never goes back: a tier searched again (the backtrack fallback)
    reports its fractions a second time, which a progress bar and its ETA would show as time running back."""
    if progress is None:
        return None
    done = 0.0

    def report(fraction: float, index: int, evaluations: int) -> None:
        nonlocal done
        done = max(done, fraction)
        progress(done, index, evaluations)
    return report


def tree_size(n: int, depth: int, tier: int, beam: int | None = None) -> int:
    """Simulations of a search without pruning: (depth / tier) * (K + K^2 + ... + K^tier), K = beam or n."""
    k = n if beam is None else beam
    return (depth // tier) * sum(k ** i for i in range(1, tier + 1))


BOUND_CAP = 10 ** 18   # simulation_bound saturates here: a bound this large only ever meets a refusal


def simulation_bound(n: int, depth: int, tier: int, beam: int | None = None, first: int | None = None,
                     ranker_simulates: bool = False, cap: int = BOUND_CAP, ranker_lookahead: int = 0,
                     fallback: bool = False) -> int:
    """A true upper bound on a search's simulations (`evaluations`, plus the ranker's own when it simulates:
    the oracle), whatever is pruned: n candidates, K = beam (n: no reduction), `first` the most first-level
    actions a tier keeps (root_beam, or a stalled tier's stall_root_beam; default K).

    Every expanded node simulates its children in ranked order until K survived, so a node may simulate all
    n of them (each pruned child replaced by the next-ranked one); a tier's first level likewise simulates at
    most n, of which at most `first` survive (a widened stalled tier included). Level L + 1 of a tier thus
    has at most S_L * n simulations, S_1 = first, S_(L+1) = S_L * K survivors, and a simulating ranker at
    most n + n^2 + ... + n^(1 + a) per ranked node (each expanded node and the tier root; a = its lookahead,
    at most tier - 1: it never looks past the tier's end). Without reduction (K = first = n) this is
    tree_size() exactly. `fallback`: a tier may be searched a second time without the backtrack rule
    (backtrack_fallback), which it is only when its first search found no node at all: that search was its
    first level (at most n simulations, all pruned) and the root's ranking, so each tier adds n and, with a
    simulating ranker, one ranked node. Computed without big integers: any value above `cap` is `cap`
    (depth 10^30 is answered at once)."""
    k = n if beam is None else max(1, min(beam, n))
    w = k if first is None else max(1, min(first, n))
    tiers = depth // tier
    levels = tier - 1                      # levels below the first
    if k == 1:
        expanded = min(cap, levels * w)    # survivors per level stay w: closed form, no loop over levels
        sims = min(cap, n + expanded * n)
    else:
        sims, survivors, expanded = n, w, 0
        for _ in range(levels):
            if sims >= cap:
                break
            expanded += survivors
            sims += survivors * n
            survivors = min(cap, survivors * k)
        sims, expanded = min(sims, cap), min(expanded, cap)
    if ranker_simulates:
        per_node = 0
        for i in range(1, min(ranker_lookahead, tier - 1) + 2):   # n + n^2 + ... + n^(1 + lookahead)
            per_node = min(cap, per_node + n ** i)
        sims = min(cap, sims + min(cap, per_node * (1 + expanded)))
        if fallback:
            sims = min(cap, sims + per_node)
    if fallback:
        sims = min(cap, sims + n)
    return cap if tiers and sims > cap // tiers else min(cap, tiers * sims)


def settings_bound(settings: SearchSettings, cap: int = BOUND_CAP) -> int:
    """simulation_bound() of resolved search settings (0 for the gait baseline, which searches nothing)."""
    if settings.search == "gait":
        return 0
    n = len(settings.candidates)
    width = settings.root_beam or settings.beam
    first = max(width, _stall_width(settings, width) or 0) if settings.reduced else n
    return simulation_bound(n, settings.depth, settings.tier, settings.beam, first,
                            ranker_simulates=settings.reduced and settings.ranker == "oracle", cap=cap,
                            ranker_lookahead=settings.oracle_lookahead,
                            fallback=settings.prune and settings.backtrack_fallback)


class Planner:
    """A reusable search pool: `plan()` many times, `close()` once. Not thread-safe (one plan at a time)."""

    def __init__(self, backend: str = "local", workers: int = 0, ray_address: str | None = None,
                 ray_options: dict[str, Any] | None = None):
        if ray_options is None:
            ray_options = dict(load_planner_config().get("ray") or {})
        count = workers if workers > 0 else max(1, os.cpu_count() or 1)
        self.backend: Backend = make_backend(backend, count, ray_address, ray_options)
        self.workers = self.backend.workers

    @classmethod
    def for_settings(cls, settings: SearchSettings) -> "Planner":
        """A pool of the settings' backend and worker count."""
        return cls(settings.backend, settings.worker_count() if settings.backend != "inline" else 1,
                   settings.ray_address, settings.extra.get("ray"))

    def close(self) -> None:
        """Stop the pool's workers."""
        self.backend.close()

    def __enter__(self) -> "Planner":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def plan(self, root: SearchRoot | Any, settings: SearchSettings, progress: Progress | None = None,
             cancel: threading.Event | None = None, featurizer: Callable | None = None,
             terrain: Callable | None = None) -> SearchResult:
        """Search from `root` (a SearchRoot, or what search_root() takes: a WorldSpec, a snapshot dict, a
        world factory with `n_actions`) with resolved `settings` (SearchSettings.from_config); `featurizer` and
        `terrain` say what a recorded sample keeps of a node (default: state_features, terrain_ahead of a World)."""
        start = time.perf_counter()
        root = _checked_root(root, settings)
        if settings.search == "gait":
            return run_gait(root, settings, progress)
        ranker = _ranker(settings)
        progress = monotone(progress)
        job = Job(root=root, ranker=ranker, settings=settings, featurizer=featurizer, terrain=terrain)
        total = TaskResult()
        prefix: tuple[int, ...] = ()
        steps: list[tuple[float, float, float]] = []
        tiers, cancelled, stopped, done = settings.tiers, False, None, 0
        setup_time = 0.0
        try:
            # (a world that takes long to build - a tiny time step - is cancelled here too)
            self.backend.setup(job, cancel)
            setup_time = time.perf_counter() - start
            for index in range(tiers):   # (tier: the depth of each; index: which one)
                width = settings.root_beam or settings.beam   # the tier root's first level (a wide beam: more)
                tier_search = self._beam_tier if split_below_first_level(settings) else self._subtree_tier
                tier_total = tier_search(prefix, settings, width, index, total.evaluations, progress, cancel)
                if tier_total.best is None and settings.backtrack_fallback and tier_total.pruned.get("backtrack"):
                    # every branch pruned, some as backtracking: the tier again without that rule (a first
                    # level that all slid back cost at most one simulation per candidate)
                    again = tier_search(prefix, settings, width, index, total.evaluations + tier_total.evaluations,
                                        progress, cancel, backtrack=False)
                    again.fallback_tiers += 1
                    tier_total.merge(again)
                if progress:   # the tier is done once, whether or not it was searched again
                    progress((index + 1) / tiers, index, total.evaluations + tier_total.evaluations)
                best = tier_total.best
                tier_total.best = None
                total.merge(tier_total)
                if best is None:
                    stopped = f"every branch of tier {index + 1} was pruned" + (
                        " (also without the backtrack rule)" if tier_total.fallback_tiers else "")
                    break
                prefix += best.path
                steps += best.steps
                done += 1
                if len(best.path) < settings.tier:
                    stopped = f"tier {index + 1} reached depth {len(best.path)} of {settings.tier} (deeper branches pruned)"
        except Cancelled:
            cancelled = True
        return SearchResult(
            actions=list(prefix),
            steps=[{"reward": r, "y_min": y, "c_pairwise": c} for r, y, c in steps],
            evaluations=total.evaluations, ranker_evaluations=total.ranker_evaluations,
            replay_evaluations=total.replay_evaluations,
            pruned={reason: total.pruned.get(reason, 0) for reason in PRUNE_REASONS},
            wall_time_s=time.perf_counter() - start, setup_time_s=setup_time, sim_time_s=total.sim_time,
            settings=settings, workers=self.workers, tiers_done=done, cancelled=cancelled, stopped=stopped,
            widened_tiers=total.widened_tiers, fallback_tiers=total.fallback_tiers, samples=columnar(total.samples))

    def _subtree_tier(self, prefix: tuple[int, ...], settings: SearchSettings, width: int, index: int,
                      evaluations: int, progress: Progress | None, cancel: threading.Event | None,
                      backtrack: bool = True) -> TaskResult:
        """One tier as whole-subtree tasks (a subtree per first-level action, or leaf batches), after the
        tier root's ranking when the first level is reduced; `backtrack` False: without the backtrack rule."""
        tiers = settings.tiers
        tier_total = TaskResult()
        order: list[int] = list(settings.candidates)
        if width < len(settings.candidates):
            ranked = self.backend.run([RankTask(prefix, settings.tier)], cancel)[0]
            tier_total.merge(ranked)
            order = ranked.ranking or []
        # The beam's first level, like every node below it, keeps the best-ranked `beam` actions that
        # survive pruning: the top `beam`, then as many next-ranked ones as were pruned, and so on.
        offset, wide = 0, _stall_width(settings, width)
        while True:
            while offset < len(order) and tier_total.kept_first < width:
                first = order[offset:offset + width - tier_total.kept_first]
                offset += len(first)
                tasks = [SubtreeTask(prefix, chunk, settings.tier, backtrack)
                         for chunk in split_tier(first, settings.tier, settings.leaf_batch)]
                finished, running = 0, evaluations + tier_total.evaluations

                def report(i: int, result: TaskResult) -> None:
                    nonlocal finished, running
                    finished += 1
                    running += result.evaluations
                    if progress:   # (below 1: plan() reports the tier done, after a fallback search)
                        progress((index + min(0.99, finished / len(tasks))) / tiers, index, running)

                results = self.backend.run(tasks, cancel, report)
                for result in results:          # task order: deterministic whatever the arrival order
                    tier_total.merge(result)
            if wide is None or offset >= len(order) or not _stalled(tier_total, settings.stall_gain):
                return tier_total
            width, wide = wide, None            # a stalled tier: its first level goes on to `wide` actions
            tier_total.widened_tiers += 1

    def _beam_tier(self, prefix: tuple[int, ...], settings: SearchSettings, width: int, index: int,
                   evaluations: int, progress: Progress | None, cancel: threading.Event | None,
                   backtrack: bool = True) -> TaskResult:
        """One beam tier split below its first level (split_below_first_level): the tier root ranked (the
        other workers move to the root meanwhile), each first-level node a NodeTask, each second-level
        subtree a BranchTask, handed out as the results before them arrive. A node's children are simulated
        in ranked order until `beam` survived, as in the whole-subtree tasks: a pruned child's result brings
        in the next-ranked one. The same nodes as the whole-subtree path, hence the same result. `backtrack`
        False: without the backtrack rule (a tier's fallback search)."""
        tier, beam = settings.tier, settings.kept_below(settings.tier - 1)   # a first-level node's children
        first = {"order": list(settings.candidates), "next": 0}
        nodes: dict[int, dict[str, Any]] = {}   # first-level action -> its ranking and next child to hand out

        def first_level(count: int) -> list[NodeTask]:
            start = first["next"]
            first["next"] = min(len(first["order"]), start + count)
            return [NodeTask(prefix, a, tier, backtrack) for a in first["order"][start:first["next"]]]

        def more(i: int, task: Any, result: TaskResult) -> list[Any]:
            if isinstance(task, RankTask):
                first["order"] = list(result.ranking or [])
                return first_level(width)
            if isinstance(task, NodeTask):
                if not result.survived:
                    return first_level(1)          # a pruned first-level node: the next-ranked one instead
                ranking = list(result.ranking or [])
                nodes[task.action] = {"ranking": ranking, "next": min(beam, len(ranking)), "step": result.step}
                return [BranchTask(prefix, task.action, b, tier, result.step, backtrack) for b in ranking[:beam]]
            if isinstance(task, BranchTask) and not result.survived:
                node = nodes[task.parent]
                if node["next"] < len(node["ranking"]):
                    node["next"] += 1
                    return [BranchTask(prefix, task.parent, node["ranking"][node["next"] - 1], tier, node["step"],
                                       backtrack)]
            return []

        if width < len(settings.candidates):
            tasks: list[Any] = [RankTask(prefix, tier)] + [GotoTask(prefix)] * (self.workers - 1)
        else:
            tasks = first_level(width)
        expected = 1 + width * (1 + beam)   # tasks of a tier without pruning (progress only)
        seen = {"finished": 0, "evaluations": evaluations, "fraction": 0.0}

        def report(i: int, result: TaskResult) -> None:
            seen["finished"] += 1
            seen["evaluations"] += result.evaluations
            seen["fraction"] = max(seen["fraction"], min(0.99, seen["finished"] / expected))
            if progress:
                progress((index + seen["fraction"]) / settings.tiers, index, seen["evaluations"])

        tier_total = TaskResult()
        for result in self.backend.run(tasks, cancel, report, more):
            tier_total.merge(result)
        wide = _stall_width(settings, width)
        if wide is not None and _stalled(tier_total, settings.stall_gain):
            extra = first_level(wide - width)   # a stalled tier: its first level goes on to `wide` actions
            if extra:
                tier_total.widened_tiers += 1
                expected += len(extra) * (1 + beam)
                for result in self.backend.run(extra, cancel, report, more):
                    tier_total.merge(result)
        return tier_total


def _stall_width(settings: SearchSettings, width: int) -> int | None:
    """The first-level width a stalled tier goes on to (settings.stall_root_beam, at most every candidate),
    None when that is not wider.

    A tier stalls in a trap: the snake against a rock, every kept branch pruned as backtracking or no
    better than the root. Trying the next-ranked first actions before settling for a move in place costs
    only the new subtrees: the tier's tree grows by them, so its result is that of a search with that many
    first-level actions from the start."""
    if not settings.stall_root_beam or not settings.reduced:
        return None
    wide = min(settings.stall_root_beam, len(settings.candidates))
    return wide if wide > width else None


def _stalled(tier: TaskResult, gain: float) -> bool:
    """True when a tier's best node is missing or its reward is less than `gain` above the tier root's."""
    if tier.best is None:
        return True
    return tier.root_reward is not None and tier.best.reward < tier.root_reward + gain


def split_below_first_level(settings: SearchSettings) -> bool:
    """True when a tier is searched as NodeTasks and BranchTasks (Planner._beam_tier): a ranker-reduced tier
    at least 2 deep whose samples are not recorded (the rows of recorded samples keep the whole-subtree
    tasks' order). Its few first-level subtrees (5 for beam 5) would otherwise be the work units, which
    bounds 2 workers at 1.66x."""
    return settings.reduced and settings.tier >= 2 and not settings.record_samples


def _ranker(settings: SearchSettings) -> Ranker:
    """The ranker the settings name, wrapped as they say; a ranker's refusal (a missing model, a model for
    another action set) is the caller's input error like bad settings: a SearchError with its message."""
    try:
        ranker = make_ranker(settings.ranker, settings.model, settings.ranker_seed, settings.n_actions,
                             settings.oracle_lookahead)
        if settings.reduced and settings.ranker not in ("all", "random"):
            if settings.by_category:
                ranker = CategoryRanker(ranker)
            if settings.explore and settings.beam > 1:
                lead = max(1, settings.beam - settings.explore)   # the ranker's best always has a slot
                ranker = ExploringRanker(ranker, lead, settings.ranker_seed, settings.explore_pool)
    except RankerError as exc:
        raise SearchError(str(exc)) from None
    return ranker


def _checked_root(root: SearchRoot | Any, settings: SearchSettings) -> SearchRoot:
    """The SearchRoot of `root`, refused when `settings` were resolved for another action set."""
    root = search_root(root)
    if root.n_actions != settings.n_actions:
        raise SearchError(f"the settings were resolved for {settings.n_actions} actions, the search root has "
                          f"{root.n_actions}")
    return root


def plan(root: SearchRoot | Any, settings: SearchSettings, progress: Progress | None = None,
         cancel: threading.Event | None = None, featurizer: Callable | None = None,
         terrain: Callable | None = None) -> SearchResult:
    """One search on a pool started for it and closed after (use Planner to keep a pool across plans)."""
    if settings.search == "gait":
        return run_gait(_checked_root(root, settings), settings, progress)
    with Planner.for_settings(settings) as planner:
        return planner.plan(root, settings, progress, cancel, featurizer, terrain)
