"""The settings of training-data collection (config/learning.yaml `collect`): the collection modes, the
CollectSettings, the learning configuration file and the field seeds of each split."""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from snake_config.loader import ConfigError, config_file, load_config


MODES = ("tiered", "rollout", "planner")


@dataclass(frozen=True)
class CollectSettings:
    """What `snake collect` runs; stored in the provenance, and a resumed run must match it."""

    mode: str = "tiered"
    terrain: str = "rubble"
    depth: int = 6
    tier: int = 3
    epsilon: float = 0.3
    prune: bool = True
    seed: int = 0          # the rollout's exploration stream (mixed with each field's seed)
    model: str | None = None   # planner mode: the beam's model file (None: a random ranker)
    label_every: int = 3       # planner mode: label every k-th state of the planner's path
    beam: int = 5              # planner mode: the beam's K (its tiers are 3 deep)
    explore: int = 0           # planner mode: the beam's explore slots (search setting `explore`)
    label_beam: int = 0        # planner mode: 0 = label by a full tiered expansion of depth `tier`; K = by a
    # wide beam of depth `tier`: all actions at the state, then the model's beam of K below each; only the
    # state's own rows are kept (35 tier-value labels of a deep tier: 35 x (1 + K + K^2) simulations for 3)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"collect mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.depth < 1:
            raise ValueError(f"depth must be >= 1, got {self.depth}")
        if self.mode == "tiered" and (self.tier < 1 or self.depth % self.tier):
            raise ValueError(f"depth {self.depth} is not a multiple of tier {self.tier}")
        if self.mode == "planner" and (self.tier < 1 or self.label_every < 1 or self.depth % 3):
            raise ValueError(f"planner mode: depth must be a multiple of 3 (got {self.depth}), tier and label_every >= 1")
        if self.mode == "planner" and (self.label_beam < 0 or not 0 <= self.explore <= self.beam):
            raise ValueError(f"planner mode: label_beam must be >= 0 and explore 0..beam, got {self.label_beam}, "
                             f"{self.explore}")
        if self.label_beam and not self.model:
            raise ValueError("label_beam needs a model (--model): the wide beam's lower levels are the model's")
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {self.epsilon}")

    def to_dict(self) -> dict[str, Any]:
        """The settings that apply to this mode, as stored in the provenance (a resumed run must match them)."""
        data = asdict(self)
        if self.mode != "rollout":
            data.pop("epsilon")
        if self.mode == "rollout":
            data.pop("tier")
        if self.mode != "planner":
            for key in ("model", "label_every", "beam", "explore", "label_beam"):
                data.pop(key)
        elif not self.label_beam:   # a collection from before these settings keeps its provenance's form
            for key in ("explore", "label_beam"):
                if not data[key]:
                    data.pop(key)
        return data


def field_seeds(config: dict[str, Any], which: str, count: int, first: int | None = None) -> list[int]:
    """`count` seeds of the training or held-out range of config/learning.yaml (from `first` if given)."""
    section = config[f"{which}_seeds"]
    start, size = int(section["start"]), int(section["count"])
    first = start if first is None else int(first)
    seeds = list(range(first, first + count))
    outside = [s for s in seeds if not start <= s < start + size]
    if outside:
        raise ValueError(f"seeds {outside[0]}..{outside[-1]} are outside the {which} range {start}..{start + size - 1} "
                         f"of config/learning.yaml")
    return seeds


def load_learning_config(path: str | Path | None = None) -> dict[str, Any]:
    """config/learning.yaml, with the training and held-out seed ranges checked to be disjoint."""
    path = Path(path) if path else config_file("learning.yaml")
    data = load_config(path, "learning")   # types, ranges, sections: config/schemas/learning.schema.json
    # A rule between two keys, which a JSON Schema cannot say: no field is both a training and a held-out one.
    training, held_out = (range(s["start"], s["start"] + s["count"]) for s in (data["training_seeds"], data["held_out_seeds"]))
    overlap = set(training) & set(held_out)
    if overlap:
        raise ConfigError(f"{path}: training and held-out seeds overlap ({min(overlap)}..{max(overlap)})")
    return data
