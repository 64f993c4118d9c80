"""The work units of the search and what they return: the job a worker is set up with, the tasks
(SubtreeTask, RankTask, NodeTask, BranchTask, GotoTask: tree.py says what each does), a task's result and
best path, the sample columns a search records, and how a tier is cut into work units."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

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
    backtrack: bool = True          # the backtrack pruning rule applies (False: a tier's fallback search)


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
    backtrack: bool = True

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
    backtrack: bool = True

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
    fallback_tiers: int = 0        # coordinator: tiers searched again without the backtrack rule
    cancelled: bool = False

    def merge(self, other: "TaskResult") -> None:
        """Add `other` into this result (samples appended in call order)."""
        self.evaluations += other.evaluations
        self.ranker_evaluations += other.ranker_evaluations
        self.replay_evaluations += other.replay_evaluations
        self.kept_first += other.kept_first
        self.widened_tiers += other.widened_tiers
        self.fallback_tiers += other.fallback_tiers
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
