"""The search coordinator: tiers of ranker-reduced exhaustive search over simulator clones.

Definitions (n = number of candidate actions, d = depth, d_tier = tier depth, K = n_reduced):

- A *tier* is an exhaustive search of depth d_tier from the tier root in which every expanded node
  keeps only the ranker's top K candidates (all n when there is no reduction): children are simulated in
  ranked order until K of them survived pruning, so pruned children make way for the next-ranked ones
  (without pruning that is exactly the top K). The tier's result is
  its best node: the deepest one reached, then the highest reward R after it, ties by the lower action
  id sequence. The next tier starts from that node; pruned nodes are simulated and counted, never
  expanded and never chosen. If every branch of a tier is pruned, the search stops there.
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
from snake_planner_node.core.search.backends import Backend, Cancelled, make_backend
from snake_planner_node.core.search.gait import run_gait
from snake_planner_node.core.search.result import PRUNE_REASONS, SearchResult
from snake_planner_node.core.search.root import SearchRoot, search_root
from snake_planner_node.core.search.settings import SearchError, SearchSettings, load_planner_config
from snake_planner_node.core.search.tree import Job, RankTask, SubtreeTask, TaskResult, columnar, split_tier

Progress = Callable[[float, int, int], None]   # (fraction done, tier index, evaluations so far)


def tree_size(n: int, depth: int, tier: int, beam: int | None = None) -> int:
    """Simulations of a search without pruning: (depth / tier) * (K + K^2 + ... + K^tier), K = beam or n."""
    k = n if beam is None else beam
    return (depth // tier) * sum(k ** i for i in range(1, tier + 1))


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
             cancel: threading.Event | None = None, featurizer: Callable | None = None) -> SearchResult:
        """Search from `root` (a SearchRoot, or what search_root() takes: a WorldSpec, a snapshot dict, a
        world factory with `n_actions`) with resolved `settings` (SearchSettings.from_config)."""
        start = time.perf_counter()
        root = _checked_root(root, settings)
        if settings.search == "gait":
            return run_gait(root, settings, progress)
        ranker = _ranker(settings)
        job = Job(root=root, ranker=ranker, settings=settings, featurizer=featurizer)
        self.backend.setup(job)
        setup_time = time.perf_counter() - start
        total = TaskResult()
        prefix: tuple[int, ...] = ()
        steps: list[tuple[float, float, float]] = []
        tiers, cancelled, stopped, done = settings.tiers, False, None, 0
        try:
            for index in range(tiers):   # (tier: the depth of each; index: which one)
                order: list[int] = list(settings.candidates)
                width = settings.root_beam or settings.beam   # the tier root's first level (a wide beam: more)
                if width < len(settings.candidates):
                    ranked = self.backend.run([RankTask(prefix, settings.tier)], cancel)[0]
                    total.merge(ranked)
                    order = ranked.ranking or []
                # The beam's first level, like every node below it, keeps the best-ranked `beam` actions that
                # survive pruning: the top `beam`, then as many next-ranked ones as were pruned, and so on.
                tier_total = TaskResult()
                offset = 0
                while offset < len(order) and tier_total.kept_first < width:
                    first = order[offset:offset + width - tier_total.kept_first]
                    offset += len(first)
                    tasks = [SubtreeTask(prefix, chunk, settings.tier)
                             for chunk in split_tier(first, settings.tier, settings.leaf_batch)]
                    finished, running = 0, total.evaluations + tier_total.evaluations

                    def report(i: int, result: TaskResult) -> None:
                        nonlocal finished, running
                        finished += 1
                        running += result.evaluations
                        if progress:
                            progress((index + finished / len(tasks)) / tiers, index, running)

                    results = self.backend.run(tasks, cancel, report)
                    for result in results:          # task order: deterministic whatever the arrival order
                        tier_total.merge(result)
                best = tier_total.best
                tier_total.best = None
                total.merge(tier_total)
                if best is None:
                    stopped = f"every branch of tier {index + 1} was pruned"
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
            samples=columnar(total.samples))


def _ranker(settings: SearchSettings) -> Ranker:
    """The ranker the settings name, wrapped as they say; a ranker's refusal (a missing model, a model for
    another action set) is the caller's input error like bad settings: a SearchError with its message."""
    try:
        ranker = make_ranker(settings.ranker, settings.model, settings.ranker_seed, settings.n_actions)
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
         cancel: threading.Event | None = None, featurizer: Callable | None = None) -> SearchResult:
    """One search on a pool started for it and closed after (use Planner to keep a pool across plans)."""
    if settings.search == "gait":
        return run_gait(_checked_root(root, settings), settings, progress)
    with Planner.for_settings(settings) as planner:
        return planner.plan(root, settings, progress, cancel, featurizer)
