"""What a search returns: the SearchResult type, its JSON schema name and the prune reasons it counts.

Its own module so that every search (planner.py's tree searches, gait.py's baseline) builds one without
importing the others: the imports go result <- gait <- planner, one way."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from snake_planner_node.core.search.settings import SearchSettings
from snake_planner_node.core.search.tasks import BLOWUP

RESULT_SCHEMA = "snake_atomic/search_result@1"
PRUNE_REASONS = ("backtrack", "coiled", "infeasible", BLOWUP)


@dataclass
class SearchResult:
    """What a search found and what it cost (`to_dict()` is the JSON of `snake plan --json`)."""

    actions: list[int]
    steps: list[dict[str, float]]          # per chosen action: reward, y_min, c_pairwise after it
    evaluations: int
    ranker_evaluations: int
    replay_evaluations: int
    pruned: dict[str, int]
    wall_time_s: float
    setup_time_s: float
    sim_time_s: float
    settings: SearchSettings
    workers: int
    tiers_done: int = 0
    cancelled: bool = False
    stopped: str | None = None             # why the search ended early, if it did
    widened_tiers: int = 0                 # tiers whose first level went on to stall_root_beam actions (they stalled)
    fallback_tiers: int = 0                # tiers searched again without the backtrack rule (every branch was pruned)
    samples: dict[str, np.ndarray] | None = field(default=None, repr=False)
    extra: dict[str, Any] = field(default_factory=dict)   # e.g. the gait baseline's parameters

    @property
    def reward(self) -> float:
        """The reward after the last chosen action (0 when none was chosen)."""
        return self.steps[-1]["reward"] if self.steps else 0.0

    @property
    def y_min(self) -> float:
        """The lowest y after the last chosen action (0 when none was chosen)."""
        return self.steps[-1]["y_min"] if self.steps else 0.0

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-ready data (schema RESULT_SCHEMA)."""
        s = self.settings
        return {
            "schema": RESULT_SCHEMA,
            "search": s.search, "actions": list(self.actions), "steps": self.steps,
            "reward": [p["reward"] for p in self.steps], "y_min": [p["y_min"] for p in self.steps],
            "c_pairwise": [p["c_pairwise"] for p in self.steps],
            "evaluations": self.evaluations, "ranker_evaluations": self.ranker_evaluations,
            "replay_evaluations": self.replay_evaluations, "pruned": dict(self.pruned),
            "wall_time_s": self.wall_time_s, "setup_time_s": self.setup_time_s, "sim_time_s": self.sim_time_s,
            "tiers_done": self.tiers_done, "widened_tiers": self.widened_tiers,
            "fallback_tiers": self.fallback_tiers, "cancelled": self.cancelled, "stopped": self.stopped,
            "workers": self.workers, "settings": s.to_dict(), **self.extra,
        }
