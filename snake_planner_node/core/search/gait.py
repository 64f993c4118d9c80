"""The baseline a user would pick instead of a search: CMU's open-loop gait-equation sidewinding.

angle_n(t) = offset + A sin(wS n - direction * wT t + delta) (snake_sim_node.core.expansion.gait_angles),
pitch on even modules and yaw on odd ones, parameters from config/planner.yaml `gait_baseline`, streamed
as joint targets at the control rate through `World.tick` (so the same servo rate limit applies) for the
simulated time of `depth` atomic actions. Metrics are reported after each action-length segment."""
from __future__ import annotations

import dataclasses
import threading
import time
from typing import Any, Callable

import numpy as np

from snake_sim_node.core.actions import Gait
from snake_sim_node.core.expansion import gait_angles
from snake_sim_node.core.limits import make_feasible

from snake_planner_node.core.search.result import PRUNE_REASONS, SearchResult
from snake_planner_node.core.search.root import SearchRoot, search_root
from snake_planner_node.core.search.settings import SearchSettings, load_planner_config


def baseline_gait(config: dict[str, Any] | None = None) -> tuple[Gait, int]:
    """The baseline's Gait and direction (+1 / -1) from planner.yaml's gait_baseline section."""
    section = dict(config if config is not None else load_planner_config().get("gait_baseline") or {})
    direction = int(section.pop("direction", 1))   # +1 or -1: config/schemas/planner.schema.json
    return Gait.from_dict(section), direction


def run_gait(root: SearchRoot, settings: SearchSettings, progress: Callable[[float, int, int], None] | None = None) -> SearchResult:
    """Stream the gait from `root` for depth x (mean action duration) simulated seconds."""
    start = time.perf_counter()
    gait, direction = baseline_gait(settings.extra.get("gait_baseline") or None)
    world = root.build_world()
    try:
        setup_time = time.perf_counter() - start
        rate = world.spec.physics.control_rate
        pairs = world.robot.pair_count
        duration = float(np.mean([a.duration for a in world.spec.actions.actions]))
        ticks_per_step = max(1, int(round(duration * rate)))
        sim_start = world.sim_time
        steps, tick = [], 0
        for step in range(settings.depth):
            for _ in range(ticks_per_step):
                world.tick(make_feasible(gait_angles(gait, tick / rate, direction, pairs), world.robot))
                tick += 1
            world.check_health()
            m = world.metrics()
            steps.append({"reward": m.reward, "y_min": m.y_min, "c_pairwise": m.c_pairwise})
            if progress:
                progress((step + 1) / settings.depth, 0, 0)
        sim_time = world.sim_time - sim_start
    finally:
        world.close()
    return SearchResult(
        actions=[], steps=steps, evaluations=0, ranker_evaluations=0, replay_evaluations=0,
        pruned={r: 0 for r in PRUNE_REASONS}, wall_time_s=time.perf_counter() - start, setup_time_s=setup_time,
        sim_time_s=sim_time, settings=settings, workers=1, tiers_done=0,
        extra={"gait": {"pitch_amplitude": gait.pitch_amplitude, "yaw_amplitude": gait.yaw_amplitude,
                        "spatial_frequency": gait.spatial_frequency, "temporal_frequency": gait.temporal_frequency,
                        "phase_offset": gait.phase_offset, "direction": direction,
                        "pitch_offset": gait.pitch_offset, "yaw_offset": gait.yaw_offset}})


def best_direction_gait(root: SearchRoot | Any, depth: int,
                        cancel: threading.Event | None = None) -> tuple[int, dict[int, SearchResult]] | None:
    """The gait baseline as every comparison runs it: from `root` (a SearchRoot, a WorldSpec or a snapshot) for
    the simulated time of `depth` actions in both directions (-1, +1); (the direction of the larger y_min,
    the result of each direction), or None when `cancel` is set before both ran."""
    root = search_root(root)
    base = SearchSettings.from_config(search="gait", depth=depth, n_actions=root.n_actions)
    runs: dict[int, SearchResult] = {}
    for direction in (-1, 1):
        if cancel is not None and cancel.is_set():
            return None
        extra = {**base.extra, "gait_baseline": {**base.extra["gait_baseline"], "direction": direction}}
        runs[direction] = run_gait(root, dataclasses.replace(base, extra=extra))
    return max(runs, key=lambda d: runs[d].y_min), runs
