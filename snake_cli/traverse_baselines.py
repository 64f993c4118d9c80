"""The baselines `snake traverse` measures on the same field for the same simulated time: the open-loop
sidewinding gait (always; best of its two directions) and, with `--compare random`, the same search with a
random ranker."""
from __future__ import annotations

import dataclasses
import sys
import threading
import time
from typing import Any

from snake_planner_node.core.search import Planner, SearchSettings, best_direction_gait
from snake_planner_node.core.traverse import traverse_in_process
from snake_sim_node.core.spec import WorldSpec

from .traverse_progress import _mean_duration


# --- baselines ------------------------------------------------------------------------------------------
GAIT_LABEL = "open-loop sidewinding gait"
RANDOM_LABEL = "beam, random ranker"


def gait_baseline(spec: WorldSpec, actions: int, cancel: threading.Event | None = None) -> dict[str, Any] | None:
    """The open-loop sidewinding gait (search/gait.best_direction_gait, as every comparison runs it) on
    `spec` for the simulated time of `actions` atomic actions, in both directions; the better one (None when
    `cancel` is set before both ran)."""
    found = best_direction_gait(spec, actions, cancel)
    if found is None:
        return None
    best, runs = found
    r = runs[best]
    return {"label": GAIT_LABEL, "direction": best, "y_min_by_direction": {str(d): runs[d].y_min for d in runs},
            "y_min": r.y_min, "reward": r.reward, "c_pairwise": r.steps[-1]["c_pairwise"] if r.steps else 0.0,
            "sim_time_s": r.sim_time_s, "step_s": r.sim_time_s / max(len(r.steps), 1),
            "wall_time_s": sum(x.wall_time_s for x in runs.values()), "evaluations": 0, "steps": r.steps}


def random_baseline(spec: WorldSpec, settings: SearchSettings, receding: bool,
                    cancel: threading.Event | None = None) -> dict[str, Any] | None:
    """The same search with the random ranker (settings.ranker_seed), planned and executed in process
    (the clone is exact, so this is what the graph would execute, within millimetres); None when `cancel`
    stopped it."""
    start = time.monotonic()
    random_settings = dataclasses.replace(settings, ranker="random", model=None)
    with Planner.for_settings(random_settings) as planner:
        plan, recording = traverse_in_process(spec, random_settings, planner, receding, cancel=cancel)
    if plan.state == "cancelled":
        return None
    steps = [{"y_min": e.metrics.y_min, "reward": e.metrics.reward, "c_pairwise": e.metrics.c_pairwise}
             for e in plan.executed]
    last = steps[-1] if steps else {"y_min": 0.0, "reward": 0.0, "c_pairwise": 0.0}
    return {"label": RANDOM_LABEL, "ranker_seed": settings.ranker_seed, **last,
            "sim_time_s": float(recording.times[-1] - recording.times[0]),
            "step_s": _mean_duration(spec), "wall_time_s": time.monotonic() - start,
            "evaluations": plan.evaluations, "planning_time_s": plan.search_wall_time_s, "steps": steps}


def measure_baselines(spec: WorldSpec, settings: SearchSettings, plan: dict[str, Any], receding: bool,
                      compare: list[str], into: dict[str, Any] | None = None,
                      cancel: threading.Event | None = None) -> dict[str, Any]:
    """summary.json `baselines` (added to `into` one by one; a set `cancel` stops them, keeping those done):
    the gait for the simulated time the planner executed; with --compare random the random-ranked search
    when the traversal ran to its end (skipped after Ctrl-C, with a note)."""
    executed = len(plan.get("executed", []))
    out: dict[str, Any] = into if into is not None else {}
    stopped = (lambda: cancel.is_set()) if cancel is not None else (lambda: False)
    if executed:
        sys.stderr.write(f"snake traverse: baseline: the {GAIT_LABEL} for {executed} actions' time, both directions\n")
        gait = gait_baseline(spec, executed, cancel)
        if gait is not None:
            out["gait"] = gait
    if "random" in compare and not stopped():
        if plan.get("state") == "done" and executed == settings.depth and settings.ranker != "random":
            sys.stderr.write("snake traverse: baseline: the same search with a random ranker (in process)\n")
            random = random_baseline(spec, settings, receding, cancel)
            if random is not None:
                out["random"] = random
        else:
            why = "the planner already ranks at random" if settings.ranker == "random" else "the traversal did not finish"
            out["random"] = {"label": RANDOM_LABEL, "skipped": why}
    return out
