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

import multiprocessing as mp
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from snake_sim_node.core.reward import RewardSettings

from snake_planner_node.core.dataset import (DATA_SCHEMA, DataError, code_version, data_reward, label_reward, read_provenance, save_shard, shard_path, write_json)
from snake_planner_node.core.collect_field import planner_field, rollout_field, tiered_field
from snake_planner_node.core.collect_settings import CollectSettings


def _collect_one(task: tuple[int, CollectSettings]) -> tuple[int, dict[str, np.ndarray], dict[str, Any]]:
    seed, settings = task
    columns, info = rollout_field(seed, settings)
    return seed, columns, info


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
