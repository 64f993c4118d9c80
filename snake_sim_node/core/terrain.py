"""Terrains from config/terrains.yaml: a ground plane plus static flat-topped boxes ("rocks") rotated
about z only, generated from a seed, with an exact height query h(x, y)."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from snake_config.loader import ConfigError, config_file, load_config

MAX_SEED = 2**32 - 1


@dataclass(frozen=True)
class Rock:
    """A static box standing on the ground: centre (x, y), footprint size_x by size_y, height, yaw (rad)."""

    x: float
    y: float
    size_x: float
    size_y: float
    height: float
    yaw: float = 0.0

    def to_dict(self) -> dict[str, float]:
        """The rock as a mapping of its fields (Terrain.from_dict reads it back)."""
        return {"x": self.x, "y": self.y, "size_x": self.size_x, "size_y": self.size_y,
                "height": self.height, "yaw": self.yaw}


@dataclass(frozen=True)
class Terrain:
    """A concrete field: its name, the seed it was made from, and its rocks."""

    name: str
    seed: int
    rocks: tuple[Rock, ...]

    def height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Terrain height h(x, y) >= 0 at the given points (broadcast), exact for these boxes."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        x, y = np.broadcast_arrays(x, y)
        if not self.rocks:
            return np.zeros(x.shape)
        # Every rock at once (issue 13: a loop over 40 rocks was most of a ranker's feature cost); the same
        # elementwise arithmetic as one rock at a time, and a max is exact in any order.
        rx, ry, half_x, half_y, top, c, s = (a.reshape((-1,) + (1,) * x.ndim) for a in self._rock_arrays)
        dx, dy = x - rx, y - ry
        u = c * dx + s * dy      # into each rock's own frame
        v = -s * dx + c * dy
        inside = (np.abs(u) <= half_x) & (np.abs(v) <= half_y)
        return np.maximum(np.max(np.where(inside, top, 0.0), axis=0), 0.0)

    @cached_property
    def _rock_arrays(self) -> tuple[np.ndarray, ...]:
        """Per-rock columns: x, y, half sizes, height, cos and sin of the yaw (each computed per rock)."""
        r = self.rocks
        return (np.array([k.x for k in r]), np.array([k.y for k in r]), np.array([k.size_x / 2 for k in r]),
                np.array([k.size_y / 2 for k in r]), np.array([k.height for k in r]),
                np.array([np.cos(k.yaw) for k in r]), np.array([np.sin(k.yaw) for k in r]))

    def to_dict(self) -> dict[str, Any]:
        """The field as a plain mapping (name, seed, rocks): what a snapshot carries."""
        return {"name": self.name, "seed": self.seed, "rocks": [r.to_dict() for r in self.rocks]}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Terrain":
        """The field of a to_dict mapping; ConfigError if it is malformed."""
        try:
            rocks = tuple(Rock(**{k: float(v) for k, v in r.items()}) for r in data["rocks"])
            return cls(name=str(data["name"]), seed=int(data["seed"]), rocks=rocks)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"terrain: malformed description: {exc}") from exc


class TerrainLibrary:
    """The terrain definitions of config/terrains.yaml; `make(name, seed)` builds a concrete field."""

    def __init__(self, definitions: dict[str, dict[str, Any]]):
        self.definitions = definitions

    @classmethod
    def load(cls, path: str | Path | None = None) -> "TerrainLibrary":
        """The terrains of config/terrains.yaml (or of the file at `path`), checked against its schema."""
        path = Path(path) if path else config_file("terrains.yaml")
        return cls(load_config(path, "terrains")["terrains"])   # config/schemas/terrains.schema.json

    @property
    def names(self) -> list[str]:
        """The terrain names, in the file's order."""
        return list(self.definitions)

    def make(self, name: str, seed: int = 0) -> Terrain:
        """The field `name` built from `seed` (the seed matters for rubble only); ConfigError on a bad name or seed."""
        if name not in self.definitions:
            raise ConfigError(f"unknown terrain {name!r}; known: {', '.join(self.names)}")
        if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_SEED:
            raise ConfigError(f"seed must be an integer in 0..{MAX_SEED}, got {seed!r}")
        spec = self.definitions[name]
        kind = spec.get("kind")
        if kind == "flat":
            rocks: tuple[Rock, ...] = ()
        elif kind == "step":
            depth = float(spec["depth"])
            rocks = (Rock(x=0.0, y=float(spec["y_edge"]) + depth / 2, size_x=float(spec["width"]),
                          size_y=depth, height=float(spec["height"])),)
        elif kind == "rocks":
            rocks = tuple(Rock(**{k: float(v) for k, v in r.items()}) for r in spec["rocks"])
        elif kind == "rubble":
            rocks = _rubble(spec, seed, name)
        else:
            raise ConfigError(f"terrain {name!r}: unknown kind {kind!r} (flat, step, rocks, rubble)")
        return Terrain(name=name, seed=seed, rocks=rocks)


def _rubble(spec: dict[str, Any], seed: int, name: str = "rubble") -> tuple[Rock, ...]:
    """Rejection-sampled rocks; numpy's PCG64 gives the same stream on every machine for a seed."""
    rng = np.random.Generator(np.random.PCG64(seed))
    (x0, x1), (y0, y1) = spec["x_range"], spec["y_range"]
    (s0, s1), (h0, h1) = spec["size_range"], spec["height_range"]
    spacing = float(spec["min_spacing"])
    rocks: list[Rock] = []
    for _ in range(int(spec["max_tries"])):
        if len(rocks) >= int(spec["count"]):
            break
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        size_x, size_y = rng.uniform(s0, s1), rng.uniform(s0, s1)
        height, yaw = rng.uniform(h0, h1), rng.uniform(-np.pi / 2, np.pi / 2)
        if all((x - r.x) ** 2 + (y - r.y) ** 2 >= spacing ** 2 for r in rocks):
            rocks.append(Rock(round(x, 6), round(y, 6), round(size_x, 6), round(size_y, 6),
                              round(height, 6), round(yaw, 6)))
    if len(rocks) < int(spec["count"]):   # never a field of fewer rocks than asked for, silently
        raise ConfigError(f"terrain {name!r}: only {len(rocks)} of count {int(spec['count'])} rocks fit within max_tries "
                          f"{int(spec['max_tries'])} draws at min_spacing {spacing:g} m (seed {seed}): lower count "
                          f"or min_spacing, or raise max_tries")
    return tuple(rocks)
