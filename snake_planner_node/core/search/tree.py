"""The work a search worker does: hold one world, and search subtrees of a tier from saved states.

A worker builds its world once per root (a SearchRoot: spec, snapshot or - in tests - a factory), keeps
the root of the current tier as a saved state, and answers two kinds of work unit:

- `SubtreeTask(prefix, first, depth)`: from the state after `prefix` (the actions chosen so far), search
  the subtrees under each first-level action in `first`, down to `depth` actions below the tier root.
- `RankTask(prefix)`: rank the candidates at the tier root (beam search with a ranker).

A beam tier (a ranker-reduced tier of depth >= 2, samples not recorded) is split finer, so that its few
first-level subtrees do not bound what 2 workers gain (5 subtrees on 2 workers: 3 rounds; issue 13):

- `NodeTask(prefix, action, depth)`: simulate one first-level node; when it survives, keep its state in
  the worker and rank its children (the children the coordinator hands out next);
- `BranchTask(prefix, parent, action, depth, ...)`: the subtree below the first-level node `parent`
  whose first action is `action`, from the parent's kept state (or, on a worker that did not simulate
  the parent, from the parent replayed once: counted in `replay_evaluations`);
- `GotoTask(prefix)`: only move to the tier root (the other workers replay it while one ranks there).

The same nodes are simulated, in the same operations from the same states, as the whole-subtree tasks:
the search's results are bit for bit the same (tests/test_speed.py).

Every node is simulated exactly once, from its parent's saved state (`World.save()/restore()`): a node
is one `run_action`, counted in `evaluations`. Only nodes that will be expanded are saved. A pruned node
is counted and not expanded. Reaching a new tier root replays the newly chosen actions once in each
worker (counted apart, in `replay_evaluations`); results are bit-identical to the tree's, since a given
action sequence gives bit-identical floating point in any process.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from snake_sim_node.core.world import PhysicsBlowup

from snake_planner_node.core.features import state_features, terrain_ahead
from snake_planner_node.core.search.tasks import BLOWUP, Best, BranchTask, GotoTask, Job, NodeTask, RankTask, SAMPLE_COLUMNS, SubtreeTask, TaskResult


class _Cancelled(Exception):
    pass


class WorkerCore:
    """One search worker: a world, the tier root it is at, and the tree search below it."""

    def __init__(self, cancel_flag: Any = None):
        self.cancel_flag = cancel_flag   # anything with is_set(): checked between node simulations
        self.world: Any = None
        self.job: Job | None = None
        self._key: str | None = None
        self._base: Any = None           # saved state of the root (the snapshot's state)
        self._root_prefix: tuple[int, ...] | None = None
        self._root_saved: Any = None
        self._root_metrics: Any = None
        self._kept: dict[tuple[int, ...], Any] = {}   # first-level nodes' saved states (NodeTask), this tier only

    # --- set-up -------------------------------------------------------------------------------------------
    def setup(self, job: Job) -> bool:
        """Adopt a job; the world is rebuilt only when the root changed. Returns True when rebuilt."""
        rebuilt = False
        if self.world is None or job.root.key != self._key:
            self.close()
            self.world = job.root.build_world()
            self._base = self.world.save()
            self._key = job.root.key
            rebuilt = True
        self._release_root()
        self.job = job
        if job.settings.record_samples and (job.featurizer is None or job.terrain is None):
            self.job = Job(**{**job.__dict__, "featurizer": job.featurizer or state_features,
                              "terrain": job.terrain or terrain_ahead})
        return rebuilt

    def close(self) -> None:
        """Release the root state and close the worker's world."""
        self._release_root()
        if self.world is not None:
            self.world.close()
        self.world, self._key, self._base = None, None, None

    def _release_kept(self) -> None:
        for saved in self._kept.values():
            saved.release()
        self._kept = {}

    def _release_root(self) -> None:
        self._release_kept()
        if self._root_saved is not None and self._root_saved is not self._base:
            self._root_saved.release()
        self._root_prefix, self._root_saved, self._root_metrics = None, None, None

    def _go_to_root(self, prefix: tuple[int, ...], result: TaskResult) -> None:
        """Put the world at the state after `prefix`, replaying only what this worker has not seen."""
        world = self.world
        if self._root_prefix == prefix:
            world.restore(self._root_saved)
            return
        self._release_kept()
        if self._root_prefix is not None and prefix[:len(self._root_prefix)] == self._root_prefix:
            world.restore(self._root_saved)
            todo = prefix[len(self._root_prefix):]
        else:
            world.restore(self._base)
            todo = prefix
        for action in todo:
            world.run_action(action)
            result.replay_evaluations += 1
        saved = world.save() if todo else self._base
        self._release_root()
        self._root_prefix, self._root_saved, self._root_metrics = prefix, saved, world.metrics()

    # --- work units ------------------------------------------------------------------------------------
    def run(self, task: "SubtreeTask | RankTask | NodeTask | BranchTask | GotoTask") -> TaskResult:
        """Run one task on the worker's world (set up by setup()) and return what it found."""
        if self.job is None:
            raise RuntimeError("worker has no job (setup() first)")
        result = TaskResult()
        if self.job.settings.record_samples and isinstance(task, SubtreeTask):
            result.samples = {c: [] for c in SAMPLE_COLUMNS}
        try:
            self._go_to_root(task.prefix, result)
            result.root_reward = float(self._root_metrics.reward)
            if isinstance(task, RankTask):
                previous = task.prefix[-1] if task.prefix else self.job.root_previous
                result.ranking = self._rank(None if previous < 0 else previous, result, task.remaining)
                return result
            if isinstance(task, NodeTask):
                self._node(task, result)
            elif isinstance(task, BranchTask):
                self._branch(task, result)
            elif isinstance(task, SubtreeTask):
                self._subtree(task, result)
        except _Cancelled:
            result.cancelled = True
        return result

    def _rank(self, previous: int | None, result: TaskResult, remaining: int | None) -> list[int]:
        """Every candidate at the current state, best first (in id order without reduction). The beam
        expands them in this order until `beam` of them survived pruning, so a node whose top `beam`
        children are all pruned falls back to the next-ranked ones instead of ending the branch.
        `remaining`: actions left in the tier counting the one ranked here (1: the tier's last)."""
        job, candidates = self.job, self.job.settings.candidates
        if not job.settings.reduced:
            return list(candidates)
        before = getattr(job.ranker, "evaluations", 0)
        order = [int(c) for c in job.ranker.rank(self.world, previous, candidates, remaining)]
        result.ranker_evaluations += getattr(job.ranker, "evaluations", 0) - before
        if sorted(order) != list(candidates):
            raise RuntimeError(f"ranker {job.ranker.name!r} returned {order}, not a permutation of the candidates")
        return order

    def _subtree(self, task: SubtreeTask, result: TaskResult) -> None:
        world, job = self.world, self.job
        root_saved, root_metrics = self._root_saved, self._root_metrics
        previous = task.prefix[-1] if task.prefix else job.root_previous
        features = self._node_state(world) if job.settings.record_samples else None
        trail: list[tuple[float, float, float]] = []
        for action in task.first:
            world.restore(root_saved)
            result.kept_first += self._visit((action,), previous, root_metrics.reward, features, task.depth - 1,
                                             self._backtrack_line(task), trail, result) is not None

    def _simulate(self, action: int, root_mean_y: float, result: TaskResult) -> tuple[Any, str | None]:
        """Run `action` from the current state: its metrics and why it is pruned (None: it survives); the
        same calls in the same order as _visit's."""
        world = self.world
        start = world.sim_time
        metrics = world.run_action(action)
        result.evaluations += 1
        result.sim_time += world.sim_time - start
        reason = self._health(world)
        if reason is None and self.job.settings.prune:
            reason = world.prune_reason(root_mean_y)
        return metrics, reason

    def _node(self, task: NodeTask, result: TaskResult) -> None:
        """NodeTask: the first-level node, as _visit simulates it; kept (saved) and ranked when it survives."""
        if self.cancel_flag is not None and self.cancel_flag.is_set():
            raise _Cancelled()
        world = self.world
        world.restore(self._root_saved)
        metrics, reason = self._simulate(task.action, self._backtrack_line(task), result)
        if reason is not None:
            result.pruned[reason] = result.pruned.get(reason, 0) + 1
            return
        result.survived, result.kept_first = True, 1
        result.step = (metrics.reward, metrics.y_min, metrics.c_pairwise)
        result.best = Best((task.action,), metrics.reward, [result.step])
        if task.depth > 1:
            self._keep(task.provides, world.save())
            result.ranking = self._rank(task.action, result, task.depth - 1)

    def _keep(self, path: tuple[int, ...], saved: Any) -> None:
        old = self._kept.pop(path, None)
        if old is not None:
            old.release()
        self._kept[path] = saved

    def _branch(self, task: BranchTask, result: TaskResult) -> None:
        """BranchTask: _visit of the second-level node below the kept first-level node (replayed if not kept)."""
        world = self.world
        saved = self._kept.get(task.needs)
        if saved is None:
            # The parent was simulated by another worker: the same operations as its NodeTask (restore the
            # root, simulate, read health and pruning, save), so the state restored below is the same.
            world.restore(self._root_saved)
            world.run_action(task.parent)
            result.replay_evaluations += 1
            self._health(world)
            if self.job.settings.prune:
                world.prune_reason(self._root_metrics.mean_y)
            saved = world.save()
            self._keep(task.needs, saved)
        world.restore(saved)
        trail = [tuple(task.parent_step)]
        below = self._visit((task.parent, task.action), task.parent, task.parent_step[0], None, task.depth - 2,
                            self._backtrack_line(task), trail, result)
        result.survived = below is not None

    def _visit(self, path: tuple[int, ...], previous: int, parent_reward: float, parent_features: Any,
               depth_left: int, root_mean_y: float, trail: list, result: TaskResult) -> float | None:
        """Simulate the last action of `path` from the parent's state (already restored), then expand.
        Returns None when the node was pruned (or blew up), else the best reward in its subtree."""
        if self.cancel_flag is not None and self.cancel_flag.is_set():
            raise _Cancelled()
        world, job = self.world, self.job
        action = path[-1]
        start = world.sim_time
        metrics = world.run_action(action)
        result.evaluations += 1
        result.sim_time += world.sim_time - start
        reason = self._health(world)
        if reason is None and job.settings.prune:
            reason = world.prune_reason(root_mean_y)
        row = None
        if result.samples is not None:
            s = result.samples
            row = len(s["action"])
            s["features"].append(np.asarray(parent_features[0], dtype=np.float64))
            s["joint_angles"].append(np.asarray(parent_features[1], dtype=np.float64))
            s["terrain_ahead"].append(np.asarray(parent_features[2], dtype=np.float64))
            s["tier_best"].append(metrics.reward)
            s["previous_action"].append(previous)
            s["action"].append(action)
            s["node_reward"].append(parent_reward)
            s["reward_after"].append(metrics.reward)
            s["y_min_after"].append(metrics.y_min)
            s["c_pairwise_after"].append(metrics.c_pairwise)
            s["pruned"].append(reason or "")
            s["depth"].append(len(path))
            s["remaining"].append(depth_left + 1)
        if reason is not None:
            result.pruned[reason] = result.pruned.get(reason, 0) + 1
            return None
        trail.append((metrics.reward, metrics.y_min, metrics.c_pairwise))
        try:
            node = Best(path, metrics.reward, list(trail))
            if node.beats(result.best):
                result.best = node
            if depth_left == 0:
                return metrics.reward
            best = metrics.reward
            saved = world.save()
            try:
                features = self._node_state(world) if job.settings.record_samples else None
                kept = 0
                for child in self._rank(action, result, depth_left):
                    world.restore(saved)
                    below = self._visit(path + (child,), action, metrics.reward, features, depth_left - 1,
                                        root_mean_y, trail, result)
                    if below is not None:
                        kept += 1
                        best = max(best, below)
                        if kept == job.settings.kept_below(depth_left):
                            break
            finally:
                saved.release()
            if row is not None:
                result.samples["tier_best"][row] = best
            return best
        finally:
            trail.pop()

    def _backtrack_line(self, task: "SubtreeTask | NodeTask | BranchTask") -> float:
        """The tier root's mean y, below which a node is pruned as backtracking (-inf: the rule is off, as in
        a tier's fallback search)."""
        return self._root_metrics.mean_y if task.backtrack else -math.inf

    def _node_state(self, world: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What a sample records of an expanded node: its features, its joint angles and the terrain ahead."""
        return self.job.featurizer(world), np.asarray(world.joint_angles(), dtype=np.float64), self.job.terrain(world)

    @staticmethod
    def _health(world: Any) -> str | None:
        try:
            world.check_health()
        except PhysicsBlowup:
            return BLOWUP
        return None
