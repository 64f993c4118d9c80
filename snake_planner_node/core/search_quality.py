"""Search quality of a model on held-out fields: beam search with the SVM ranker vs the unranked tiered
search at the same depth (lateral distance y_min ratio, simulation-count ratio), a random-ranker beam, and
the sidewinding gait."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

from snake_planner_node.core.search import Planner, SearchSettings, plan
from snake_sim_node.core.spec import WorldSpec


def search_quality(model_path: Path, seeds: Sequence[int], depth: int, tier: int, beam: int, workers: int,
                   terrain: str, progress: Callable[[Any, int], Any]) -> dict[str, Any]:
    """Per field: tiered (no ranker), beam with the SVM ranker, beam with a random ranker, and the gait."""
    runs = {"tiered": dict(search="tiered"), "beam_svm": dict(search="beam", ranker="svm", model=str(model_path)),
            "beam_random": dict(search="beam", ranker="random"), "gait": dict(search="gait")}
    fields = []
    with Planner("local", workers) as planner:
        for seed in progress(iter(seeds), len(seeds)):
            spec = WorldSpec.load(terrain, int(seed))
            row: dict[str, Any] = {"seed": int(seed)}
            for name, extra in runs.items():
                # (stall_root_beam 0 and no backtrack fallback: the paper's beam, searched once per tier; the
                # planner's widening of a stalled tier is measured by bench/learning.py's scoreboard)
                settings = SearchSettings.from_config(n_actions=len(spec.actions), depth=depth, tier=tier, beam=beam, workers=workers,
                                                      backend="local", stall_root_beam=0, backtrack_fallback=False, **extra)
                if name == "gait":
                    result = plan(spec, settings)
                else:
                    result = planner.plan(spec, settings)
                row[name] = {"y_min": result.y_min, "reward": result.reward, "evaluations": result.evaluations,
                             "actions": list(result.actions), "wall_time_s": round(result.wall_time_s, 3),
                             "stopped": result.stopped}
            fields.append(row)
    def total(name: str, key: str) -> float:
        return float(sum(f[name][key] for f in fields))

    summary = {
        "fields": fields, "depth": depth, "tier": tier, "beam": beam, "workers": workers,
        "mean_y_min": {name: total(name, "y_min") / len(fields) for name in runs},
        "total_evaluations": {name: total(name, "evaluations") for name in runs if name != "gait"},
        "lateral_distance_ratio_beam_svm_vs_tiered": total("beam_svm", "y_min") / total("tiered", "y_min") if total("tiered", "y_min") else None,
        "lateral_distance_ratio_beam_random_vs_tiered": total("beam_random", "y_min") / total("tiered", "y_min") if total("tiered", "y_min") else None,
        "lateral_distance_ratio_beam_svm_vs_gait": total("beam_svm", "y_min") / total("gait", "y_min") if total("gait", "y_min") else None,
        "simulation_ratio_tiered_vs_beam_svm": total("tiered", "evaluations") / max(total("beam_svm", "evaluations"), 1),
        "fields_beam_svm_at_least_90pct_of_tiered": int(sum(f["beam_svm"]["y_min"] >= 0.9 * f["tiered"]["y_min"] for f in fields)),
    }
    return summary
