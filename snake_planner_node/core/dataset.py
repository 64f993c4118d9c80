"""Training data: a columnar data set in a folder, one npz shard per field, plus its provenance.

Layout of a data folder DIR:
  DIR/provenance.json           what was run: settings, field seeds, code version, per-field results
  DIR/field_<seed>.npz          the rows of one field, columns as plain arrays (no pickles)

One row is one (expanded node, action evaluated from it). A shard is written atomically (temporary file,
then rename) once its field is done, so an interrupted collection resumes by skipping the fields whose
shard exists; the provenance is rewritten after every field.
"""
from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from snake_config.files import atomic_path, atomic_write
from snake_planner_node.core.collect_settings import CollectSettings
from snake_planner_node.core.features import FEATURE_COUNT, JOINT_COUNT, TERRAIN_AHEAD_COUNT, feature_matrix

DATA_SCHEMA = "snake_atomic/training_data@1"
PROVENANCE = "provenance.json"

# name -> (dtype, trailing shape)
COLUMNS: dict[str, tuple[str, tuple[int, ...]]] = {
    "features": ("float64", (FEATURE_COUNT,)),
    "joint_angles": ("float64", (JOINT_COUNT,)),   # of the expanded node (extended feature set)
    "previous_action": ("int16", ()),      # -1 at the episode start (no previous action)
    "action": ("int16", ()),
    "node_reward": ("float64", ()),        # reward of the expanded node
    "reward_after": ("float64", ()),       # reward after the action
    "y_min_after": ("float64", ()),
    "c_pairwise_after": ("float64", ()),
    "pruned": ("bool", ()),                # the action's result was pruned (never expanded)
    "node": ("int64", ()),                 # index of the expanded node within its field
    "depth": ("int16", ()),                # depth of the action's result below the search root (tiered: the tier root)
    "field_seed": ("int64", ()),
    # the terrain of the row's field: a field is (terrain, field_seed), since every terrain numbers its fields
    # from the same seeds; '' in shards written before the column existed, filled in by load_dataset from the
    # collection's settings
    "terrain": ("<U32", ()),
    # best reward in the row's subtree within the rest of its tier (tiered search); a rollout row, one
    # action deep, has its reward_after. tier_best - node_reward is the tier-value label.
    "tier_best": ("float64", ()),
    # actions left in the row's tier counting its own (1: the tier's last action); 0 in shards written before
    # the column existed, filled in by load_dataset from the collection's settings (tier - depth + 1)
    "remaining": ("int16", ()),
    # the rocks ahead of the expanded node (features.terrain_ahead, the extended_terrain set); NaN in shards
    # written before the column existed: a feature set that needs it then refuses them
    "terrain_ahead": ("float64", (TERRAIN_AHEAD_COUNT,)),
}
REQUIRED = ("features", "previous_action", "action", "node_reward", "reward_after", "y_min_after",
            "c_pairwise_after", "pruned")


class DataError(ValueError):
    """A data folder or shard is missing, malformed, or was collected with other settings."""


def code_version() -> str:
    """The git commit of the source tree (with -dirty), or the package version when not in a checkout."""
    here = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=12"], cwd=here,
                             capture_output=True, text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip():
            return "git:" + out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        return "snake_atomic " + metadata.version("snake_atomic")
    except Exception:  # noqa: BLE001 - any metadata failure means "unknown"
        return "unknown"


def make_columns(rows: int) -> dict[str, np.ndarray]:
    """Empty columns for `rows` rows."""
    return {name: np.zeros((rows, *shape), dtype=dtype) for name, (dtype, shape) in COLUMNS.items()}


def check_columns(columns: dict[str, np.ndarray], where: str = "samples") -> dict[str, np.ndarray]:
    """Cast and check columns (required ones present, right trailing shape, equal lengths, finite features)."""
    missing = [c for c in REQUIRED if c not in columns]
    if missing:
        raise DataError(f"{where}: missing columns {', '.join(missing)}")
    n = len(np.asarray(columns["action"]))
    out: dict[str, np.ndarray] = {}
    for name, (dtype, shape) in COLUMNS.items():
        if name not in columns:
            if name == "tier_best":      # one action deep: the row's own result
                out[name] = np.asarray(columns["reward_after"], dtype=dtype)
                continue
            default = -1 if name in ("node", "field_seed") else np.nan if name == "terrain_ahead" else "" if name == "terrain" else 0
            out[name] = np.full((n, *shape), default, dtype=dtype)
            continue
        array = np.asarray(columns[name])
        if array.shape != (n, *shape):
            raise DataError(f"{where}: column {name} has shape {array.shape}, expected {(n, *shape)}")
        out[name] = array.astype(dtype, copy=False)
    if not np.all(np.isfinite(out["features"])):
        raise DataError(f"{where}: non-finite features")
    return out


def save_shard(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Write one shard atomically."""
    columns = check_columns(columns, str(path))
    with atomic_path(path, suffix=".tmp.npz") as tmp:
        np.savez_compressed(tmp, schema=np.array(DATA_SCHEMA), **columns)


def load_shard(path: Path) -> dict[str, np.ndarray]:
    """Read and check one field's .npz shard; a bad file is a DataError naming it."""
    try:
        with np.load(path, allow_pickle=False) as data:
            schema = str(data["schema"]) if "schema" in data.files else None
            if schema != DATA_SCHEMA:
                raise DataError(f"{path}: schema {schema!r}, expected {DATA_SCHEMA!r}")
            columns = {name: data[name] for name in data.files if name != "schema"}
    except DataError:
        raise
    except Exception as exc:  # noqa: BLE001 - zip/npz errors come in many types; all mean "bad file"
        raise DataError(f"{path}: not a readable data shard ({type(exc).__name__}: {exc})") from None
    return check_columns(columns, str(path))


def shard_path(folder: Path, seed: int) -> Path:
    """The shard file of field `seed` in a data folder."""
    return Path(folder) / f"field_{seed}.npz"


def write_json(path: Path, payload: dict[str, Any]) -> None:
    """Atomic JSON write (no NaN)."""
    atomic_write(path, json.dumps(payload, indent=2, allow_nan=False) + "\n")


def read_provenance(folder: Path) -> dict[str, Any] | None:
    """A data folder's provenance.json (None when there is none yet); a bad one is a DataError."""
    path = Path(folder) / PROVENANCE
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(data, dict) or data.get("schema") != DATA_SCHEMA:
        raise DataError(f"{path}: not a {DATA_SCHEMA} provenance file")
    return data


@dataclass
class Dataset:
    """All rows of a data folder, columns concatenated over fields, with the provenance."""

    columns: dict[str, np.ndarray]
    provenance: dict[str, Any]

    def __len__(self) -> int:
        return len(self.columns["action"])

    @property
    def field_seeds(self) -> list[int]:
        """The field seeds the rows come from, sorted."""
        return sorted(int(s) for s in np.unique(self.columns["field_seed"]))

    @property
    def fields(self) -> list[tuple[str, int]]:
        """The fields the rows come from, as (terrain, field seed), sorted."""
        pairs = zip(self.columns["terrain"].tolist(), self.columns["field_seed"].tolist())
        return sorted({(str(t), int(s)) for t, s in pairs})

    def feature_matrix(self, feature_set: str) -> np.ndarray:
        """The rows' features in a named feature set (features.FEATURE_SETS)."""
        c = self.columns
        return feature_matrix(c["features"], c["joint_angles"], c["previous_action"], feature_set, c["remaining"],
                              c["terrain_ahead"])

    def target(self, name: str) -> np.ndarray:
        """one_step: reward_after - node_reward; tier_value: tier_best - node_reward (models.TARGETS)."""
        if name == "one_step":
            return self.improvement()
        if name == "tier_value":
            return self.columns["tier_best"] - self.columns["node_reward"]
        raise ValueError(f"unknown target {name!r} (one_step, tier_value)")

    def improvement(self) -> np.ndarray:
        """reward_after - node_reward per row."""
        return self.columns["reward_after"] - self.columns["node_reward"]

    def node_groups(self) -> list[np.ndarray]:
        """Row indices of each expanded node (same terrain, same field seed, same node index): the actions tried
        from one state."""
        c = self.columns
        _, terrain = np.unique(c["terrain"], return_inverse=True)
        order = np.lexsort((c["node"], c["field_seed"], terrain))
        keys = np.stack([terrain[order], c["field_seed"][order], c["node"][order]], axis=1)
        if not len(order):
            return []
        starts = np.flatnonzero(np.any(keys[1:] != keys[:-1], axis=1)) + 1
        return np.split(order, starts)

    def subset(self, mask: np.ndarray) -> "Dataset":
        """The rows where `mask` is true, with the same provenance."""
        return Dataset({k: v[mask] for k, v in self.columns.items()}, self.provenance)


def concatenate(parts: Iterable[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The columns of several parts one after the other (empty columns for no part)."""
    parts = list(parts)
    if not parts:
        return make_columns(0)
    return {name: np.concatenate([p[name] for p in parts]) for name in COLUMNS}


def label_reward(reward: dict[str, Any]) -> dict[str, Any]:
    """What of a reward's settings (config/reward.yaml as a dict) a label depends on: its form and c_des."""
    return {"form": reward.get("form", "paper"), "c_des": float(reward["c_des"])}


def data_reward(provenance: dict[str, Any]) -> dict[str, Any]:
    """The reward a collection's labels were computed with (data collected before the reward was recorded:
    the paper's form, c_des 3.0, the only reward of that code)."""
    return label_reward(provenance.get("reward") or {"form": "paper", "c_des": 3.0})


def load_dataset(folder: str | Path) -> Dataset:
    """Read a data folder (provenance + every shard it lists as done)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: no such data folder")
    provenance = read_provenance(folder)
    if provenance is None:
        raise DataError(f"{folder}: no {PROVENANCE} (not a data folder from `snake collect`)")
    done = [int(s) for s in provenance.get("fields_done", [])]
    if not done:
        raise DataError(f"{folder}: no field has been collected yet")
    parts = []
    for seed in done:
        path = shard_path(folder, seed)
        if not path.exists():
            raise DataError(f"{folder}: provenance lists field {seed} but {path.name} is missing")
        parts.append(_fill_terrain(_fill_remaining(load_shard(path), provenance), provenance))
    return Dataset(concatenate(parts), provenance)


def _fill_remaining(columns: dict[str, np.ndarray], provenance: dict[str, Any]) -> dict[str, np.ndarray]:
    """A shard from before the `remaining` column: derive it from the collection's mode and tier."""
    unknown = columns["remaining"] <= 0
    if unknown.any():
        settings = provenance.get("settings", {})
        tier = int(settings.get("tier", 1)) if settings.get("mode", "tiered") != "rollout" else 1
        derived = np.maximum(tier - columns["depth"].astype(np.int64) + 1, 1)
        columns["remaining"] = np.where(unknown, derived, columns["remaining"]).astype(np.int16)
    return columns


def _fill_terrain(columns: dict[str, np.ndarray], provenance: dict[str, Any]) -> dict[str, np.ndarray]:
    """A shard from before the `terrain` column: its rows are of the collection's terrain (one per folder)."""
    unknown = columns["terrain"] == ""
    if unknown.any():
        terrain = str(provenance.get("settings", {}).get("terrain", CollectSettings.terrain))
        columns["terrain"] = np.where(unknown, terrain, columns["terrain"]).astype(COLUMNS["terrain"][0])
    return columns
