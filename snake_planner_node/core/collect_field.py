"""One field's training rows in each collection mode (tiered, rollout, planner: collect.py describes
them), the simulation cost of a field, and the node ids of its rows."""
from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from snake_sim_node.core.clone import snapshot
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import PhysicsBlowup, World

from snake_planner_node.core.dataset import check_columns, concatenate, make_columns
from snake_planner_node.core.features import state_features, terrain_ahead
from snake_planner_node.core.search import Planner, SearchSettings, plan
from snake_planner_node.core.search.planner import BOUND_CAP, simulation_bound
from snake_planner_node.core.collect_settings import CollectSettings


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
    columns["terrain"][:] = settings.terrain
    info = {"rows": len(rows), "nodes": len(path) + (1 if stop != "depth reached" else 0), "evaluations": evaluations,
            "blowups": blowups, "path": path, "final_y_min": final.y_min, "stop": stop,
            "wall_time_s": round(time.monotonic() - start, 3)}
    return columns, info


def field_cost(settings: CollectSettings, n_actions: int) -> tuple[int, int]:
    """(a true upper bound on the action simulations of one field, the count without pruning) of `settings`
    (planner.simulation_bound, saturating: a huge depth is answered at once). tiered: the tiered tree;
    rollout: n + 1 per step; planner: the beam's bound, the replays to each labelled state and each label's
    tree (a full tiered expansion, or the wide beam of label_beam)."""
    n = n_actions
    if settings.mode == "tiered":
        size = simulation_bound(n, settings.depth, settings.tier, n, n)
        return size, size
    if settings.mode == "rollout":
        size = settings.depth * (n + 1)
        return size, size
    beam, width = min(settings.beam, n), min(settings.beam, n)
    plan_bound = simulation_bound(n, settings.depth, 3, beam, width)
    plan_typical = simulation_bound(beam, settings.depth, 3, beam, beam)
    labels = settings.depth // settings.label_every + 1
    if settings.label_beam:
        label_bound = simulation_bound(n, settings.tier, settings.tier, settings.label_beam, n)
        label_typical = n * sum(settings.label_beam ** i for i in range(min(settings.tier, 60)))
    else:
        label_bound = label_typical = simulation_bound(n, settings.tier, settings.tier, n, n)
    cap = BOUND_CAP
    return (min(cap, plan_bound + settings.depth + labels * label_bound),
            min(cap, plan_typical + settings.depth + labels * label_typical))


def tiered_field(field_seed: int, settings: CollectSettings, workers: int = 1, backend: str = "inline",
                 ray_address: str | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """A tiered search on the field with record_samples: its rows, in the search's own (deterministic) order."""
    start = time.monotonic()
    spec = WorldSpec.load(settings.terrain, int(field_seed))
    search = SearchSettings.from_config(n_actions=len(spec.actions), search="tiered", depth=settings.depth, tier=settings.tier, prune=settings.prune,
                                        workers=workers, backend=backend, ray_address=ray_address,
                                        record_samples=True)
    result = plan(spec, search)
    columns = search_columns(result.samples)
    n = len(columns["action"])
    columns["node"][:] = node_ids(columns["features"], columns["previous_action"])
    columns["field_seed"][:] = field_seed
    columns["terrain"][:] = settings.terrain
    info = {"rows": n, "nodes": int(columns["node"].max() + 1) if n else 0, "evaluations": result.evaluations,
            "replay_evaluations": result.replay_evaluations, "pruned": dict(result.pruned), "path": list(result.actions),
            "final_y_min": result.y_min, "stop": result.stopped or "depth reached",
            "wall_time_s": round(time.monotonic() - start, 3)}
    return check_columns(columns, f"tiered search samples of field {field_seed}"), info


def search_columns(samples: dict[str, np.ndarray] | None) -> dict[str, np.ndarray]:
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
                                      # and without the fallback of a tier pruned as backtracking
                                      stall_root_beam=0, backtrack_fallback=False,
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
            columns = search_columns(result.samples)
            # a clone's search starts without a previous action: its first level was reached by path[step - 1]
            columns["previous_action"][columns["depth"] == 1] = path[step - 1] if step else -1
            if settings.label_beam:   # below the state only the model's K were tried: not a node's full ranking
                columns = {k: v[columns["depth"] == 1] for k, v in columns.items()}
            parts.append(columns)
    columns = check_columns(concatenate(parts), f"planner samples of field {field_seed}")
    columns["node"][:] = node_ids(columns["features"], columns["previous_action"])
    columns["field_seed"][:] = field_seed
    columns["terrain"][:] = settings.terrain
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
