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

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from snake_sim_node.core.world import PhysicsBlowup

from snake_planner_node.core.features import state_features, terrain_ahead
from snake_planner_node.core.rankers import Ranker
from snake_planner_node.core.search.root import SearchRoot
from snake_planner_node.core.search.settings import SearchSettings

SAMPLE_COLUMNS = ("features", "joint_angles", "previous_action", "action", "node_reward", "reward_after",
                  "y_min_after", "c_pairwise_after", "pruned", "depth", "tier_best", "remaining", "terrain_ahead")
# tier_best: the best reward reached in the row's subtree within the rest of its tier (its own reward
# included; a pruned row's own reward). tier_best - node_reward is the tier-value label of the learning.
BLOWUP = "blowup"   # the simulation became unphysical: never expanded, even without pruning


@dataclass(frozen=True)
class Job:
    """What every worker needs for one search: where it starts, how it ranks, and the resolved settings
    (candidates, beam = K children kept per expanded node, prune, record_samples, previous_action)."""

    root: SearchRoot               # a worker keeps its world while root.key stays the same
    ranker: Ranker
    settings: SearchSettings
    featurizer: Callable[[Any], np.ndarray] | None = None   # default: snake_planner_node.core.features.state_features
    terrain: Callable[[Any], np.ndarray] | None = None      # default: snake_planner_node.core.features.terrain_ahead

    @property
    def root_previous(self) -> int:
        """The action that led to the search root (-1: none known)."""
        previous = self.settings.previous_action
        return -1 if previous is None else int(previous)


@dataclass(frozen=True)
class SubtreeTask:
    """A worker's task: the subtrees of depth `depth` below `prefix` whose first actions are `first`."""

    prefix: tuple[int, ...]
    first: tuple[int, ...]
    depth: int


@dataclass(frozen=True)
class RankTask:
    """A worker's task: rank the candidates at the node `prefix` (the tier root's order)."""

    prefix: tuple[int, ...]
    remaining: int | None = None    # actions in the tier below this root (the ranker may use it)


@dataclass(frozen=True)
class NodeTask:
    """A worker's task: simulate the first-level node `prefix + (action,)` of a tier `depth` deep; keep its
    state and rank its children when it survives and the tier goes deeper."""

    prefix: tuple[int, ...]
    action: int
    depth: int

    @property
    def provides(self) -> tuple[int, ...]:
        """The node whose state the worker keeps (a BranchTask's `needs`)."""
        return self.prefix + (self.action,)


@dataclass(frozen=True)
class BranchTask:
    """A worker's task: the subtree below the first-level node `prefix + (parent,)` whose first action is
    `action`, down to `depth` actions below the tier root; `parent_step` is the parent's (reward, y_min,
    c_pairwise), `parent_reward` its reward (what a Best's steps and the ranker need of it)."""

    prefix: tuple[int, ...]
    parent: int
    action: int
    depth: int
    parent_step: tuple[float, float, float]

    @property
    def needs(self) -> tuple[int, ...]:
        """The first-level node this branch starts from (a worker that kept its state needs no replay)."""
        return self.prefix + (self.parent,)


@dataclass(frozen=True)
class GotoTask:
    """A worker's task: move to the tier root `prefix` (replaying what the worker has not seen), nothing else."""

    prefix: tuple[int, ...]


@dataclass
class Best:
    """The best node found: deepest first, then highest reward, then the lowest id sequence."""

    path: tuple[int, ...]
    reward: float
    steps: list[tuple[float, float, float]]   # (reward, y_min, c_pairwise) after each action of `path`

    def beats(self, other: "Best | None") -> bool:
        """True when this node is better than `other` (None: no node yet)."""
        if other is None:
            return True
        if len(self.path) != len(other.path):
            return len(self.path) > len(other.path)
        if self.reward != other.reward:
            return self.reward > other.reward
        return self.path < other.path


@dataclass
class TaskResult:
    """What a task found and cost: counts, prune reasons, its best node, samples or a ranking."""

    evaluations: int = 0
    ranker_evaluations: int = 0
    replay_evaluations: int = 0
    sim_time: float = 0.0
    pruned: dict[str, int] = field(default_factory=dict)
    best: Best | None = None
    samples: dict[str, list] | None = None
    ranking: list[int] | None = None
    kept_first: int = 0            # first-level actions of the task's subtrees that survived pruning
    survived: bool = False         # NodeTask / BranchTask: its node survived pruning (not merged)
    step: tuple[float, float, float] | None = None   # NodeTask: (reward, y_min, c_pairwise) after its node
    root_reward: float | None = None   # the reward at the task's tier root (a stalled tier is one that beats it by little)
    widened_tiers: int = 0         # coordinator: tiers whose first level went on because they stalled
    cancelled: bool = False

    def merge(self, other: "TaskResult") -> None:
        """Add `other` into this result (samples appended in call order)."""
        self.evaluations += other.evaluations
        self.ranker_evaluations += other.ranker_evaluations
        self.replay_evaluations += other.replay_evaluations
        self.kept_first += other.kept_first
        self.widened_tiers += other.widened_tiers
        self.sim_time += other.sim_time
        if self.root_reward is None:
            self.root_reward = other.root_reward
        for reason, count in other.pruned.items():
            self.pruned[reason] = self.pruned.get(reason, 0) + count
        if other.best is not None and other.best.beats(self.best):
            self.best = other.best
        if other.samples is not None:
            if self.samples is None:
                self.samples = {c: [] for c in SAMPLE_COLUMNS}
            for c in SAMPLE_COLUMNS:
                self.samples[c].extend(other.samples[c])
        self.cancelled = self.cancelled or other.cancelled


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
                                             root_metrics.mean_y, trail, result) is not None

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
        metrics, reason = self._simulate(task.action, self._root_metrics.mean_y, result)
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
                            self._root_metrics.mean_y, trail, result)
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
                        if kept == job.settings.beam:
                            break
            finally:
                saved.release()
            if row is not None:
                result.samples["tier_best"][row] = best
            return best
        finally:
            trail.pop()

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


def columnar(samples: dict[str, list] | None) -> dict[str, np.ndarray] | None:
    """Sample rows as numpy columns (features (N, F) float64, ints, floats, pruned reasons as str)."""
    if samples is None:
        return None
    n = len(samples["action"])
    width = len(samples["features"][0]) if n else 0
    joints = len(samples["joint_angles"][0]) if n else 0
    ahead = len(samples["terrain_ahead"][0]) if n else 0
    return {
        "features": np.array(samples["features"], dtype=np.float64).reshape(n, width),
        "joint_angles": np.array(samples["joint_angles"], dtype=np.float64).reshape(n, joints),
        "terrain_ahead": np.array(samples["terrain_ahead"], dtype=np.float64).reshape(n, ahead),
        "tier_best": np.array(samples["tier_best"], dtype=np.float64),
        "previous_action": np.array(samples["previous_action"], dtype=np.int64),
        "action": np.array(samples["action"], dtype=np.int64),
        "node_reward": np.array(samples["node_reward"], dtype=np.float64),
        "reward_after": np.array(samples["reward_after"], dtype=np.float64),
        "y_min_after": np.array(samples["y_min_after"], dtype=np.float64),
        "c_pairwise_after": np.array(samples["c_pairwise_after"], dtype=np.float64),
        "pruned": np.array(samples["pruned"], dtype=str),
        "depth": np.array(samples["depth"], dtype=np.int64),
        "remaining": np.array(samples["remaining"], dtype=np.int64),
    }


def split_tier(first: Sequence[int], depth: int, leaf_batch: int) -> list[tuple[int, ...]]:
    """Work units of one tier: a subtree per first-level action, or batches of `leaf_batch` actions when
    the tier is one action deep. Independent of the worker count, so results and samples come out in the
    same order on any pool."""
    first = list(first)
    size = leaf_batch if depth == 1 else 1
    return [tuple(first[i:i + size]) for i in range(0, len(first), size)]
