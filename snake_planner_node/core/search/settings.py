"""Search settings: defaults from config/planner.yaml, checked before any simulator starts."""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from snake_sim_node.core.config import ConfigError, config_file, load_yaml

from snake_planner_node.core.rankers import RANKER_NAMES

SEARCHES = ("exhaustive", "greedy", "tiered", "beam", "gait")
BACKENDS = ("inline", "local", "ray")   # inline: in the calling process (library use, fake worlds in tests)


class SearchError(ValueError):
    """Bad search settings, an unreachable backend, or a failed worker: one clear line."""


def load_planner_config(path: str | Path | None = None) -> dict[str, Any]:
    """config/planner.yaml as a dict."""
    return load_yaml(Path(path) if path else config_file("planner.yaml"), "snake_atomic/planner")


@dataclass(frozen=True)
class SearchSettings:
    """One search. `tier` and `beam` are the effective d_tier and n_reduced after `resolved()`."""

    search: str = "tiered"
    depth: int = 6
    tier: int = 3
    beam: int = 5
    explore: int = 0          # beam slots per node given to seeded random picks instead of the ranker's next best
    #                           (at most beam - 1: the ranker's best always has a slot)
    explore_pool: int = 0     # explore picks come from the ranker's top explore_pool (0: from all candidates)
    root_beam: int | None = None  # beam: actions kept at each tier root's first level (None: beam; labels: all)
    by_category: bool = False  # beam: the ranker's best action of each action category first, then the second ...
    ranker: str = "all"
    ranker_seed: int = 0
    model: str | None = None
    workers: int = 0
    backend: str = "local"
    ray_address: str | None = None
    prune: bool = True
    leaf_batch: int = 2
    record_samples: bool = False
    candidates: tuple[int, ...] | None = None   # None: every action of the world's action set
    previous_action: int | None = None          # the action that led to the root (a ranker's feature)
    extra: dict[str, Any] = field(default_factory=dict, compare=False)   # ray / gait sections of the config

    @classmethod
    def from_config(cls, path: str | Path | None = None, **overrides: Any) -> "SearchSettings":
        """Defaults from config/planner.yaml, then `overrides` (None values are ignored)."""
        data = load_planner_config(path)
        section = data.get("search", {})
        if not isinstance(section, dict):
            raise ConfigError(f"{path or 'planner.yaml'}: 'search' must be a mapping")
        known = {f for f in cls.__dataclass_fields__ if f not in ("extra", "candidates", "record_samples",
                                                                  "previous_action")}
        unknown = set(section) - known
        if unknown:
            raise ConfigError(f"planner.yaml: unknown search setting(s) {sorted(unknown)}")
        values = {k: v for k, v in section.items()}
        values.update({k: v for k, v in overrides.items() if v is not None})
        if values.get("candidates") is not None:
            values["candidates"] = tuple(int(c) for c in values["candidates"])
        extra = {"ray": dict(data.get("ray") or {}), "gait_baseline": dict(data.get("gait_baseline") or {})}
        return cls(**values, extra=extra)

    def worker_count(self) -> int:
        return self.workers if self.workers > 0 else max(1, os.cpu_count() or 1)

    def resolved(self, n_actions: int) -> "SearchSettings":
        """Check the settings against an action set of n_actions and fix the algorithm's d_tier and K:
        exhaustive = one tier of depth d; greedy = tiers of depth 1; tiered and beam as given; only
        beam reduces K below the number of candidates."""
        def bad(message: str) -> SearchError:
            return SearchError(message)

        if self.search not in SEARCHES:
            raise bad(f"unknown search {self.search!r}: choose one of {', '.join(SEARCHES)}")
        if self.backend not in BACKENDS:
            raise bad(f"unknown backend {self.backend!r}: choose one of local, ray")
        if self.ranker not in RANKER_NAMES:
            raise bad(f"unknown ranker {self.ranker!r}: choose one of {', '.join(RANKER_NAMES)}")
        for name in ("depth", "tier", "beam", "leaf_batch"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise bad(f"{name} must be an integer >= 1, got {value!r}")
        if isinstance(self.explore, bool) or not isinstance(self.explore, int) or self.explore < 0:
            raise bad(f"explore must be an integer >= 0, got {self.explore!r}")
        if isinstance(self.explore_pool, bool) or not isinstance(self.explore_pool, int) or self.explore_pool < 0:
            raise bad(f"explore_pool must be an integer >= 0 (0: every candidate), got {self.explore_pool!r}")
        if self.root_beam is not None and (isinstance(self.root_beam, bool) or not isinstance(self.root_beam, int)
                                           or not 1 <= self.root_beam <= n_actions):
            raise bad(f"root_beam must be an integer 1..{n_actions} or null, got {self.root_beam!r}")
        if not isinstance(self.by_category, bool):
            raise bad(f"by_category must be true or false, got {self.by_category!r}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 0:
            raise bad(f"workers must be an integer >= 0 (0 = one per core), got {self.workers!r}")
        candidates = tuple(range(n_actions)) if self.candidates is None else tuple(self.candidates)
        if not candidates:
            raise bad("the candidate action list is empty")
        if len(set(candidates)) != len(candidates) or any(not 0 <= c < n_actions for c in candidates):
            raise bad(f"candidate actions must be distinct ids 0..{n_actions - 1}, got {list(candidates)}")
        n = len(candidates)
        tier, beam = self.tier, n
        if self.search == "exhaustive":
            tier = self.depth
        elif self.search == "greedy":
            tier = 1
        elif self.search in ("tiered", "beam"):
            if self.tier > self.depth or self.depth % self.tier:
                raise bad(f"depth {self.depth} is not a multiple of tier {self.tier}")
            if self.search == "beam":
                if self.beam > n:
                    raise bad(f"beam {self.beam} is larger than the number of actions ({n})")
                beam = self.beam
        else:  # gait: no tree
            tier = self.depth
        return replace(self, tier=tier, beam=beam, candidates=tuple(sorted(candidates)))

    @property
    def tiers(self) -> int:
        return self.depth // self.tier

    def limited_to(self, depth: int) -> "SearchSettings":
        """The settings of a search for at most `depth` more actions (a receding-horizon round, or the
        end of a plan whose earlier round stopped short): the tier shrinks with the depth so that the
        depth stays a multiple of it."""
        depth = max(1, min(self.depth, depth))
        return replace(self, depth=depth, tier=min(self.tier, depth))

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data.pop("extra")
        data["candidates"] = None if self.candidates is None else list(self.candidates)
        return data
