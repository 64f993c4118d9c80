"""Search settings: resolved once, at the boundary, from config/planner.yaml and the caller's options.

`SearchSettings.from_config(...)` is the one way to make settings: it takes the defaults of
config/planner.yaml's `search` section, applies the options given (the CLI's, the planner node's
parameters, a script's), checks them against the action set, and fixes what each algorithm means
(exhaustive: one tier of depth d; greedy: tiers of depth 1; only beam reduces K below the candidates).
The result is frozen, and every field means one thing from then on: `tier` is the depth of every tier
searched (d_tier), `beam` the children kept per expanded node (K, n_reduced in the paper; the number of
candidates when nothing is reduced). The search, the planner, the backends and the tree take it as it is.
`limited_to()` and `dataclasses.replace()` give settings that are checked again (`__post_init__`), so an
inconsistent object cannot exist.
"""
from __future__ import annotations

import functools
import math
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from snake_sim_node.core.actions import ActionSet
from snake_config.loader import config_file, load_config

from snake_planner_node.core.names import BACKENDS, RANKER_NAMES, REMOTE_BACKENDS, SEARCHES, TREE_SEARCHES

__all__ = ["BACKENDS", "REMOTE_BACKENDS", "SEARCHES", "TREE_SEARCHES", "SearchError", "SearchSettings",
           "default_action_count", "load_planner_config"]


class SearchError(ValueError):
    """Bad search settings, an unreachable backend, or a failed worker: one clear line."""


def load_planner_config(path: str | Path | None = None) -> dict[str, Any]:
    """config/planner.yaml as a dict."""
    return load_config(Path(path) if path else config_file("planner.yaml"), "planner")


@functools.lru_cache(maxsize=1)
def default_action_count() -> int:
    """The number of atomic actions of the package's config/atomic_actions.yaml (ids 0..n-1)."""
    return len(ActionSet.load())


def _count(value: Any, name: str, low: int, what: str = "") -> None:
    """`value` is an int >= low (bools are not counts), else SearchError naming `name`."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise SearchError(f"{name} must be an integer >= {low}{what}, got {value!r}")


WORKERS_PER_CORE = 4   # the most worker processes per core a search on this machine may start


def check_workers(workers: int, backend: str = "local", ray_address: str | None = None) -> None:
    """SearchError unless `workers` worker processes fit this machine: at most WORKERS_PER_CORE per core for
    the processes started here (the local pool, a local Ray instance); a remote Ray cluster is not capped."""
    if backend == "inline" or (backend == "ray" and ray_address):
        return
    cores = max(1, os.cpu_count() or 1)
    cap = WORKERS_PER_CORE * cores
    if isinstance(workers, int) and workers > cap:
        raise SearchError(f"workers {workers} is more than this machine can run: at most {cap} ({WORKERS_PER_CORE} "
                          f"per core, {cores} core(s)); each worker is a process simulating full time; "
                          f"use 0 (one per core) or 1..{cap}")


@dataclass(frozen=True)
class SearchSettings:
    """One search, resolved and checked (make it with `from_config`). Fields keep one meaning."""

    search: str                    # exhaustive | greedy | tiered | beam | gait
    depth: int                     # d: actions the search plans
    tier: int                      # d_tier: depth of every tier searched (exhaustive: d, greedy: 1, gait: d)
    beam: int                      # K: children kept per expanded node (= len(candidates) unless search is beam)
    explore: int                   # beam slots per node given to seeded random picks (the ranker's best keeps one)
    explore_pool: int              # explore picks come from the ranker's top explore_pool (0: from all candidates)
    root_beam: int | None          # beam: actions kept at each tier root's first level (None: beam)
    leaf_beam: int | None          # beam: children kept at a tier's last level below its first (None: beam)
    stall_root_beam: int | None    # beam: a stalled tier's first level goes on to this many actions (at most all; 0 or None: never)
    stall_gain: float              # a tier stalls when its best node's reward exceeds its root's by less than this
    backtrack_fallback: bool       # a tier whose every branch was pruned as backtracking is searched again without that rule
    by_category: bool              # beam: the ranker's best action of each category first, then the second ...
    ranker: str
    ranker_seed: int
    oracle_lookahead: int          # oracle ranker: actions looked at past each candidate (0: the reward after it)
    model: str | None
    workers: int                   # worker processes; 0 = one per core
    backend: str
    ray_address: str | None
    prune: bool
    leaf_batch: int                # depth-1 subtrees per work unit (greedy tiers)
    candidates: tuple[int, ...]    # the action ids searched, sorted
    n_actions: int                 # size of the action set the settings were checked against (ids 0..n-1)
    record_samples: bool = False
    previous_action: int | None = None   # the action that led to the root (a ranker's feature)
    extra: dict[str, Any] = field(default_factory=dict, compare=False)   # ray / gait_baseline sections

    # Options that planner.yaml's `search` section may set (the others are per call).
    CONFIG_KEYS = ("search", "depth", "tier", "beam", "explore", "explore_pool", "root_beam", "leaf_beam",
                   "stall_root_beam", "stall_gain", "backtrack_fallback", "by_category", "ranker", "ranker_seed", "oracle_lookahead", "model", "workers", "backend", "ray_address", "prune", "leaf_batch")

    @classmethod
    def from_config(cls, path: str | Path | None = None, *, n_actions: int | None = None,
                    **options: Any) -> "SearchSettings":
        """Defaults from config/planner.yaml (or the planner.yaml at `path`), then `options` (None values are
        ignored: an option not given), resolved against an action set of `n_actions` actions (default: the
        package's atomic_actions.yaml). SearchError on a bad value, ConfigError on a bad file."""
        data = load_planner_config(path)
        # every setting and no other: config/schemas/planner.schema.json (the file is the one source of defaults)
        section = data["search"]
        allowed = set(cls.CONFIG_KEYS) | {"candidates", "record_samples", "previous_action"}
        bad = set(options) - allowed
        if bad:
            raise TypeError(f"unknown search option(s) {sorted(bad)}")
        values = dict(section)
        values.update({k: v for k, v in options.items() if v is not None})
        n = default_action_count() if n_actions is None else n_actions
        _count(n, "the number of actions", 1)
        candidates = values.pop("candidates", None)
        if candidates is None:
            candidates = tuple(range(n))
        else:
            try:
                candidates = tuple(int(c) for c in candidates)
            except (TypeError, ValueError):
                raise SearchError(f"candidate actions must be a list of ids, got {candidates!r}") from None
            if len(set(candidates)) != len(candidates) or any(not 0 <= c < n for c in candidates):
                raise SearchError(f"candidate actions must be distinct ids 0..{n - 1}, got {list(candidates)}")
        search, depth, tier, beam = values["search"], values["depth"], values["tier"], values["beam"]
        if search not in SEARCHES:
            raise SearchError(f"unknown search {search!r}: choose one of {', '.join(SEARCHES)}")
        for name in ("depth", "tier", "beam"):
            _count(values[name], name, 1)
        if search in ("tiered", "beam") and (tier > depth or depth % tier):
            raise SearchError(f"depth {depth} is not a multiple of tier {tier}")
        if search == "beam" and candidates and beam > len(candidates):
            raise SearchError(f"beam {beam} is larger than the number of actions ({len(candidates)})")
        # What each algorithm is, in the two numbers the tree uses (planner.py has the definitions).
        tier = {"exhaustive": depth, "greedy": 1, "gait": depth}.get(search, tier)
        beam = beam if search == "beam" else len(candidates)
        values.update(tier=tier, beam=beam, candidates=tuple(sorted(candidates)), n_actions=n)
        extra = {"ray": dict(data.get("ray") or {}), "gait_baseline": dict(data.get("gait_baseline") or {})}
        return cls(**values, extra=extra)

    def __post_init__(self) -> None:
        """The invariants every SearchSettings keeps (SearchError names the value that breaks one)."""
        if self.search not in SEARCHES:
            raise SearchError(f"unknown search {self.search!r}: choose one of {', '.join(SEARCHES)}")
        if self.backend not in BACKENDS:
            raise SearchError(f"unknown backend {self.backend!r}: choose one of {', '.join(REMOTE_BACKENDS)}")
        if self.ranker not in RANKER_NAMES:
            raise SearchError(f"unknown ranker {self.ranker!r}: choose one of {', '.join(RANKER_NAMES)}")
        for name in ("depth", "tier", "beam", "leaf_batch", "n_actions"):
            _count(getattr(self, name), name, 1)
        _count(self.explore, "explore", 0)
        _count(self.explore_pool, "explore_pool", 0, " (0: every candidate)")
        _count(self.ranker_seed, "ranker_seed", 0)
        _count(self.oracle_lookahead, "oracle_lookahead", 0, " (0: the reward after the candidate)")
        _count(self.workers, "workers", 0, " (0 = one per core)")
        check_workers(self.workers, self.backend, self.ray_address)
        n = self.n_actions
        if self.root_beam is not None and (isinstance(self.root_beam, bool) or not isinstance(self.root_beam, int)
                                           or not 1 <= self.root_beam <= n):
            raise SearchError(f"root_beam must be an integer 1..{n} or null, got {self.root_beam!r}")
        if self.leaf_beam is not None and (isinstance(self.leaf_beam, bool) or not isinstance(self.leaf_beam, int)
                                           or not 1 <= self.leaf_beam <= n):
            raise SearchError(f"leaf_beam must be an integer 1..{n} or null, got {self.leaf_beam!r}")
        if self.stall_root_beam is not None:
            _count(self.stall_root_beam, "stall_root_beam", 0, " or null")
        if (isinstance(self.stall_gain, bool) or not isinstance(self.stall_gain, (int, float))
                or not math.isfinite(self.stall_gain) or self.stall_gain < 0):
            raise SearchError(f"stall_gain must be a finite number >= 0, got {self.stall_gain!r}")
        for name in ("backtrack_fallback", "by_category", "prune", "record_samples"):
            if not isinstance(getattr(self, name), bool):
                raise SearchError(f"{name} must be true or false, got {getattr(self, name)!r}")
        c = self.candidates
        if not isinstance(c, tuple) or not c:
            raise SearchError("the candidate action list is empty")
        if list(c) != sorted(set(c)) or not 0 <= c[0] <= c[-1] < n:
            raise SearchError(f"candidate actions must be distinct ids 0..{n - 1}, got {list(c)}")
        if self.tier > self.depth or self.depth % self.tier:
            raise SearchError(f"depth {self.depth} is not a multiple of tier {self.tier}")
        expected_tier = {"exhaustive": self.depth, "greedy": 1, "gait": self.depth}.get(self.search)
        if expected_tier is not None and self.tier != expected_tier:
            raise SearchError(f"{self.search} search has tier {expected_tier}, got {self.tier}")
        if self.beam > len(c) or (self.search != "beam" and self.beam != len(c)):
            raise SearchError(f"beam {self.beam} does not fit {self.search} search over {len(c)} candidates")
        if self.previous_action is not None:
            _count(self.previous_action, "previous_action", 0)

    # --- what the settings mean ------------------------------------------------------------------------
    @property
    def tiers(self) -> int:
        """Tiers of the search (depth / d_tier)."""
        return self.depth // self.tier

    def kept_below(self, depth_left: int) -> int:
        """Children a beam keeps at an expanded node `depth_left` levels above its tier's end (1: the
        children are the tier's last level, where leaf_beam applies)."""
        return self.leaf_beam if depth_left == 1 and self.leaf_beam is not None and self.reduced else self.beam

    @property
    def reduced(self) -> bool:
        """True when a ranker cuts every expanded node down to `beam` of the candidates (beam search)."""
        return self.beam < len(self.candidates)

    def worker_count(self) -> int:
        """The worker processes this search uses (workers 0: one per core)."""
        return self.workers if self.workers > 0 else max(1, os.cpu_count() or 1)

    def limited_to(self, depth: int) -> "SearchSettings":
        """The settings of a search for at most `depth` more actions (a receding-horizon round, or the
        end of a plan whose earlier round stopped short): the tier shrinks with the depth so that the
        depth stays a multiple of it (exhaustive and gait: one tier of the new depth)."""
        depth = max(1, min(self.depth, depth))
        tier = depth if self.search in ("exhaustive", "gait") else min(self.tier, depth)
        return replace(self, depth=depth, tier=tier)

    def after(self, previous_action: int | None) -> "SearchSettings":
        """The same settings for a search whose root was reached by `previous_action` (a ranker's feature)."""
        return replace(self, previous_action=previous_action)

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON (the `settings` of a search result and of a plan record)."""
        data = asdict(self)
        for key in ("extra", "n_actions"):
            data.pop(key)
        data["candidates"] = list(self.candidates)
        return data

