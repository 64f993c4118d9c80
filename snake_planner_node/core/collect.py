"""Training-data collection (paper section IV-C): fields in parallel, one shard per field, resumable.

Two modes (config/learning.yaml `collect`):
  tiered   the search's tiered greedy search of `depth` in tiers of `tier` with record_samples: every
           expanded node and every action evaluated from it is one row (the paper's procedure). Each
           field costs (depth / tier) * (n + n^2 + ... + n^tier) action simulations minus pruning.
  rollout  one path of `depth` steps per field: each node on it is fully expanded (all n actions
           simulated from its saved state and recorded), then the path follows the best unpruned action
           or, with probability `epsilon`, a random unpruned one. n + 1 simulations per step, every state
           on the path is a different one: many more distinct states per simulation than the tiered
           tree, whose rows crowd around the few tier roots.
  planner  dataset aggregation (DAgger): the beam planner (`model`, or a random ranker without one) plans
           `depth` actions on the field; every `label_every`-th state on its path is then labelled by a full
           tiered expansion of depth `tier` from a clone of that state (35 + 35^2 = 1,260 simulations for
           tier 2), so the rows come from the states the planner itself visits. Each row's tier_best is
           the best reward in its subtree: the tier-value label.
Pruned results are recorded (their label is "no improvement") and never expanded.
"""
from __future__ import annotations

import dataclasses
import multiprocessing as mp
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from snake_sim_node.core.clone import snapshot
from snake_sim_node.core.reward import RewardSettings
from snake_sim_node.core.config import ConfigError, config_file, load_config
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import PhysicsBlowup, World

from snake_planner_node.core.dataset import (DATA_SCHEMA, DataError, check_columns, code_version, concatenate, data_reward, label_reward, make_columns,
                                             read_provenance, save_shard, shard_path, write_json)
from snake_planner_node.core.features import state_features, terrain_ahead
from snake_planner_node.core.search import Planner, SearchSettings, plan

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


# --- rollout mode -------------------------------------------------------------------------------------

def rollout_field(field_seed: int, settings: CollectSettings) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """One rollout on the field `field_seed`: every node on the path fully expanded and recorded."""
    start = time.monotonic()
    spec = WorldSpec.load(settings.terrain, int(field_seed))
    ids = list(spec.actions.ids)
    rng = np.random.Generator(np.random.PCG64([int(settings.seed), int(field_seed)]))
    rows: list[tuple[Any, ...]] = []
    evaluations, blowups, stop = 0, 0, "depth reached"
    path: list[int] = []
    with World(spec) as world:
        previous = -1
        for d in range(settings.depth):
            root = world.save()
            try:
                f = state_features(world)
                joints = world.joint_angles()
                ahead = terrain_ahead(world)
                m0 = world.metrics()
                outcomes = []
                for a in ids:
                    world.restore(root)
                    evaluations += 1
                    try:
                        m = world.run_action(a)
                        world.check_health()
                        reason = world.prune_reason(m0.mean_y) if settings.prune else None
                    except PhysicsBlowup:
                        blowups += 1
                        m, reason = m0, "blowup"     # recorded as a pruned non-improvement
                    outcomes.append((a, m, reason))
                    rows.append((f, joints, ahead, previous, a, m0.reward, m.reward, m.y_min, m.c_pairwise, reason is not None, d, d + 1))
                alive = [(a, m) for a, m, reason in outcomes if reason is None]
                if not alive:
                    stop = f"every action pruned at depth {d}"
                    break
                if rng.random() < settings.epsilon:
                    chosen = alive[int(rng.integers(len(alive)))][0]
                else:
                    chosen = min(alive, key=lambda am: (-am[1].reward, am[0]))[0]
                world.restore(root)
                world.run_action(chosen)       # deterministic from the saved state: the same child
                evaluations += 1
            finally:
                root.release()
            path.append(chosen)
            previous = chosen
        final = world.metrics()
    columns = make_columns(len(rows))
    # a row's fields, in order; one action deep, the best reward within the tier is the reward after it
    names = ("features", "joint_angles", "terrain_ahead", "previous_action", "action", "node_reward", "reward_after", "y_min_after",
             "c_pairwise_after", "pruned", "node", "depth")
    for i, row in enumerate(rows):
        for name, value in zip(names, row):
            columns[name][i] = value
        columns["tier_best"][i] = columns["reward_after"][i]
    columns["remaining"][:] = 1            # one action deep: every row is its own tier's last action
    columns["field_seed"][:] = field_seed
    info = {"rows": len(rows), "nodes": len(path) + (1 if stop != "depth reached" else 0), "evaluations": evaluations,
            "blowups": blowups, "path": path, "final_y_min": final.y_min, "stop": stop,
            "wall_time_s": round(time.monotonic() - start, 3)}
    return columns, info


# --- tiered mode (the search's record_samples) ----------------------------------------------------------

def tiered_field(field_seed: int, settings: CollectSettings, workers: int = 1, backend: str = "inline",
                 ray_address: str | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """A tiered search on the field with record_samples: its rows, in the search's own (deterministic) order."""
    start = time.monotonic()
    spec = WorldSpec.load(settings.terrain, int(field_seed))
    search = SearchSettings.from_config(n_actions=len(spec.actions), search="tiered", depth=settings.depth, tier=settings.tier, prune=settings.prune,
                                        workers=workers, backend=backend, ray_address=ray_address,
                                        record_samples=True)
    result = plan(spec, search)
    columns = _search_columns(result.samples)
    n = len(columns["action"])
    columns["node"][:] = node_ids(columns["features"], columns["previous_action"])
    columns["field_seed"][:] = field_seed
    info = {"rows": n, "nodes": int(columns["node"].max() + 1) if n else 0, "evaluations": result.evaluations,
            "replay_evaluations": result.replay_evaluations, "pruned": dict(result.pruned), "path": list(result.actions),
            "final_y_min": result.y_min, "stop": result.stopped or "depth reached",
            "wall_time_s": round(time.monotonic() - start, 3)}
    return check_columns(columns, f"tiered search samples of field {field_seed}"), info


def _search_columns(samples: dict[str, np.ndarray] | None) -> dict[str, np.ndarray]:
    """Dataset columns from a search's recorded samples (node, field_seed left to the caller)."""
    s = samples or {}
    n = len(s.get("action", []))
    columns = make_columns(n)
    for name in ("previous_action", "action", "node_reward", "reward_after", "y_min_after", "c_pairwise_after", "depth",
                 "tier_best", "remaining"):
        columns[name][:] = s[name]
    if n:
        columns["features"][:] = s["features"]
        columns["joint_angles"][:] = s["joint_angles"]
        columns["terrain_ahead"][:] = s["terrain_ahead"]
    columns["pruned"][:] = np.asarray(s.get("pruned", []), dtype=str) != ""      # the search gives the reason
    return columns


def planner_field(field_seed: int, settings: CollectSettings, workers: int = 1, backend: str = "inline",
                  ray_address: str | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Dataset aggregation on one field: the beam planner's path, every label_every-th state on it labelled
    by a full tiered expansion of depth `tier` from a clone of that state."""
    start = time.monotonic()
    spec = WorldSpec.load(settings.terrain, int(field_seed))
    beam = SearchSettings.from_config(search="beam", depth=settings.depth, tier=3, beam=settings.beam,
                                      ranker="svm" if settings.model else "random", model=settings.model,
                                      explore=settings.explore, ranker_seed=int(field_seed), prune=settings.prune,
                                      # the data rounds of models/default.npz followed the beam without stall widening
                                      stall_root_beam=0,
                                      workers=workers, backend=backend, ray_address=ray_address,
                                      n_actions=len(spec.actions))
    # one pool for the field: the plan and every label's search (a pool per search spawned its workers 12 times)
    with Planner.for_settings(beam) as planner:
        return _label_path(planner, spec, field_seed, settings, beam, start)


def _label_path(planner: Planner, spec: WorldSpec, field_seed: int, settings: CollectSettings, beam: SearchSettings,
                start: float) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """planner_field's work on one pool: the beam's path, then the labels of every label_every-th state."""
    common = {"workers": beam.workers, "backend": beam.backend, "ray_address": beam.ray_address, "n_actions": len(spec.actions)}
    planned = planner.plan(spec, beam)
    path = list(planned.actions)
    if settings.label_beam:
        label = dataclasses.replace(beam, depth=settings.tier, tier=settings.tier, beam=settings.label_beam,
                                    root_beam=len(spec.actions), record_samples=True)
    else:
        label = SearchSettings.from_config(search="tiered", depth=settings.tier, tier=settings.tier,
                                           prune=settings.prune, record_samples=True, **common)
    parts, evaluations, done = [], planned.evaluations, 0
    with World(spec) as world:
        for step in range(0, len(path) + 1, settings.label_every):
            world.run_sequence(path[done:step])
            done = step
            result = planner.plan(snapshot(world), label)
            evaluations += result.evaluations
            columns = _search_columns(result.samples)
            # a clone's search starts without a previous action: its first level was reached by path[step - 1]
            columns["previous_action"][columns["depth"] == 1] = path[step - 1] if step else -1
            if settings.label_beam:   # below the state only the model's K were tried: not a node's full ranking
                columns = {k: v[columns["depth"] == 1] for k, v in columns.items()}
            parts.append(columns)
    columns = check_columns(concatenate(parts), f"planner samples of field {field_seed}")
    columns["node"][:] = node_ids(columns["features"], columns["previous_action"])
    columns["field_seed"][:] = field_seed
    n = len(columns["action"])
    info = {"rows": n, "nodes": int(columns["node"].max() + 1) if n else 0, "evaluations": evaluations,
            "planner_evaluations": planned.evaluations, "labelled_states": len(parts), "path": path,
            "final_y_min": planned.y_min, "stop": planned.stopped or "depth reached",
            "wall_time_s": round(time.monotonic() - start, 3)}
    return columns, info


def node_ids(features: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """Index of the expanded node of each row: rows with the same state and previous action share a node."""
    if len(features) == 0:
        return np.zeros(0, dtype=np.int64)
    keys = np.hstack([np.asarray(features, dtype=float), np.asarray(previous, dtype=float)[:, None]])
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    # number the nodes in order of first appearance
    order = np.argsort(np.argsort(first))
    return order[np.ravel(inverse)].astype(np.int64)


def _collect_one(task: tuple[int, CollectSettings]) -> tuple[int, dict[str, np.ndarray], dict[str, Any]]:
    seed, settings = task
    columns, info = rollout_field(seed, settings)
    return seed, columns, info


# --- the driver ---------------------------------------------------------------------------------------

def plan_provenance(folder: Path, settings: CollectSettings, seeds: Sequence[int], command: Sequence[str]) -> dict[str, Any]:
    """The provenance of a new collection, or that of the interrupted one in `folder` if it matches."""
    existing = read_provenance(folder)
    wanted = settings.to_dict()
    reward = label_reward(RewardSettings.load().to_dict())   # every label is a reward: two rewards' data do not mix
    if existing is not None:
        if existing.get("settings") != wanted:
            raise DataError(f"{folder} holds data collected with other settings ({existing.get('settings')}); "
                            f"use another --out folder")
        if data_reward(existing) != reward:
            raise DataError(f"{folder} holds data labelled with another reward ({data_reward(existing)}) than "
                            f"config/reward.yaml's ({reward}); use another --out folder")
        missing = [s for s in existing.get("fields_done", []) if not shard_path(folder, s).exists()]
        if missing:
            raise DataError(f"{folder}: provenance lists fields {missing} as done but their shards are missing")
        existing["field_seeds"] = sorted(set(existing.get("field_seeds", [])) | set(int(s) for s in seeds))
        existing.setdefault("commands", []).append(list(command))
        return existing
    return {"schema": DATA_SCHEMA, "settings": wanted, "reward": reward, "field_seeds": sorted(int(s) for s in seeds),
            "fields_done": [], "fields": {}, "code_version": code_version(), "commands": [list(command)],
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "rows": 0, "wall_time_s": 0.0}


def collect(folder: str | Path, settings: CollectSettings, seeds: Sequence[int], workers: int = 1,
            backend: str = "local", ray_address: str | None = None, command: Sequence[str] = (),
            on_field: Callable[[int, dict[str, Any]], None] | None = None,
            progress: Callable[[Iterator[Any], int], Iterator[Any]] | None = None) -> dict[str, Any]:
    """Collect every field of `seeds` not yet in `folder`; returns the provenance (also written there)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    provenance = plan_provenance(folder, settings, seeds, command)
    write_json(folder / "provenance.json", provenance)
    done = set(int(s) for s in provenance["fields_done"])
    todo = [int(s) for s in seeds if int(s) not in done]
    started = time.monotonic()

    def record(seed: int, columns: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        save_shard(shard_path(folder, seed), columns)      # the shard first: a listed field always exists
        provenance["fields_done"] = sorted(set(provenance["fields_done"]) | {seed})
        provenance["fields"][str(seed)] = info
        provenance["rows"] = int(sum(v["rows"] for v in provenance["fields"].values()))
        provenance["wall_time_s"] = round(provenance.get("wall_time_s", 0.0) + info["wall_time_s"], 3)
        write_json(folder / "provenance.json", provenance)
        if on_field:
            on_field(seed, info)

    wrap = progress or (lambda it, total: it)
    if settings.mode in ("tiered", "planner"):
        # the search parallelises inside one field; fields go one after another
        one_field = tiered_field if settings.mode == "tiered" else planner_field
        for seed in wrap(iter(todo), len(todo)):
            columns, info = one_field(seed, settings, workers, "inline" if workers <= 1 else backend, ray_address)
            record(seed, columns, info)
    elif workers <= 1 or len(todo) <= 1:
        for seed in wrap(iter(todo), len(todo)):
            record(*_collect_one((seed, settings)))
    elif backend == "ray":
        for seed, columns, info in wrap(_ray_map(todo, settings, workers, ray_address), len(todo)):
            record(seed, columns, info)
    else:
        # spawn: a fresh interpreter per worker, no PyBullet client inherited through fork
        with mp.get_context("spawn").Pool(workers) as pool:
            for seed, columns, info in wrap(pool.imap_unordered(_collect_one, [(s, settings) for s in todo]), len(todo)):
                record(seed, columns, info)
    provenance["last_run_wall_time_s"] = round(time.monotonic() - started, 3)
    write_json(folder / "provenance.json", provenance)
    return provenance


def _ray_map(seeds: Sequence[int], settings: CollectSettings, workers: int, address: str | None) -> Iterator[Any]:
    """Fields as Ray tasks (one CPU each), yielded as they finish."""
    try:
        import ray
    except ImportError:
        raise DataError("backend 'ray' needs the ray extra: pip install 'snake_atomic[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                 log_to_driver=False, configure_logging=False)
    try:
        task = ray.remote(num_cpus=1)(_collect_one)
        pending = [task.remote((s, settings)) for s in seeds]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started_here:
            ray.shutdown()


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
