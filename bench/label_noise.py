"""How much of a training label is the state and how much is chaos: the 35 tier values of a state (the labels
of `snake collect`: d_tier 2, pruned) computed again at the same state changed by almost nothing (the world
reset to its own pose, which PyBullet's contact caches do not survive; the base moved by +-1 nm), at states on
the paths a data folder's beam took. A ranker sees the state's features, identical to 1e-9 between these draws,
so how often one draw's best action is in another draw's top 5 bounds what any ranker of the state reaches on
issue 30's goal (the best action in the top 5 at the states the beam visits); the models' own hit rates are
measured at the same states against the same draws.

    nice python bench/label_noise.py --data runs/d/deep_rubble --data runs/d/deep_long --fields 2 --steps 6,24,42 \
        --model 'round 1=models/rank_round1.npz'

writes the section `label_noise` of docs/results.md and bench/results/label_noise.json."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench._report import REPO, table, write_section  # noqa: E402
from snake_planner_node.core.collect_field import search_columns  # noqa: E402
from snake_planner_node.core.dataset import Dataset  # noqa: E402
from snake_planner_node.core.models import ActionModels  # noqa: E402
from snake_planner_node.core.ranking_metrics import label_agreement  # noqa: E402
from snake_planner_node.core.search import Planner, SearchSettings  # noqa: E402
from snake_planner_node.core.training import fitted_target  # noqa: E402
from snake_sim_node.core.clone import snapshot  # noqa: E402
from snake_sim_node.core.spec import WorldSpec  # noqa: E402
from snake_sim_node.core.world import World  # noqa: E402


def _moved(eps: float | None) -> Callable[[World], None]:
    """A change of the world by almost nothing: None leaves it as it is; eps moves its base by eps m in x (0: a
    reset of the base to its own pose)."""
    def change(world: World) -> None:
        if eps is None:
            return
        c = world.client
        pos, orn = c.getBasePositionAndOrientation(world.snake)
        c.resetBasePositionAndOrientation(world.snake, [pos[0] + eps, pos[1], pos[2]], orn)
    return change


DRAWS = {"as run": _moved(None), "reset to its own pose": _moved(0.0), "base +1 nm": _moved(1e-9),
         "base -1 nm": _moved(-1e-9)}


def labels_at(planner: Planner, spec: WorldSpec, path: list[int], step: int, change: Callable[[World], None],
              settings: SearchSettings) -> tuple[Dataset, int]:
    """The depth-1 rows (one per action, by action id) of a d_tier-2 labelling search at the state after
    path[:step], the world changed by `change` first, and the search's simulations."""
    with World(spec) as world:
        world.run_sequence(path[:step])
        change(world)
        result = planner.plan(snapshot(world), settings)
    columns = search_columns(result.samples)
    first = np.flatnonzero(columns["depth"] == 1)
    columns["previous_action"][first] = path[step - 1] if step else -1
    rows = first[np.argsort(columns["action"][first], kind="stable")]
    return Dataset({k: v[rows] for k, v in columns.items()}, {}), result.evaluations


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", action="append", required=True, help="a `snake collect` folder (planner mode): its paths")
    p.add_argument("--fields", type=int, default=2, help="the first N fields of each folder")
    p.add_argument("--steps", default="6,24,42", help="states after these many actions of each path")
    p.add_argument("--model", action="append", default=[], help="LABEL=PATH: a model's top 5 at the same states")
    p.add_argument("--section", default="label_noise")
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args()
    steps = [int(x) for x in args.steps.split(",") if x.strip()]
    models = {label: ActionModels.load(path) for label, path in (m.split("=", 1) for m in args.model)}
    started = time.monotonic()
    per_state: list[dict[str, Any]] = []
    with Planner(backend="inline", workers=1) as planner:
        for folder in args.data:
            record = json.loads((Path(folder) / "provenance.json").read_text())
            terrain = record["settings"]["terrain"]
            for seed in list(record["fields"])[:args.fields]:
                spec = WorldSpec.load(terrain, int(seed))
                path = record["fields"][seed]["path"]
                label = SearchSettings.from_config(search="tiered", depth=2, tier=2, prune=True, record_samples=True,
                                                   workers=1, backend="inline", n_actions=len(spec.actions))
                for step in steps:
                    draws, simulations, model_scores = [], 0, {}
                    for name, change in DRAWS.items():
                        data, n = labels_at(planner, spec, path, step, change, label)
                        simulations += n
                        draws.append((fitted_target(data, "tier_value"), ~data.columns["pruned"]))
                        if name == "as run":   # the features are the same to 1e-9 in every draw
                            for m, model in models.items():
                                model_scores[m] = model.decision_function(data.feature_matrix(model.feature_set),
                                                                          data.columns["action"])
                    metrics = {"terrain": terrain, "field": int(seed), "step": step, "simulations": simulations,
                               **label_agreement(draws, model_scores)}
                    per_state.append(metrics)
                    print(json.dumps(metrics), file=sys.stderr)
    markdown = report(per_state, list(models), args, time.monotonic() - started)
    if not args.no_write:
        write_section(args.section, markdown, {"settings": vars(args), "draws": list(DRAWS), "states": per_state},
                      doc=REPO / "docs" / "results.md")
    print(markdown)
    return 0


def report(per_state: list[dict[str, Any]], models: list[str], args: argparse.Namespace, wall: float) -> str:
    """The section: per terrain, the draws' agreement and the models' hit rates, means over the states."""
    header = ["terrain", "states", "best the same", "best in another draw's top 5",
              "best in the top 5 of the other draws pooled", "mm lost by another draw's best",
              "best minus median (mm)"] + [f"{m}: best in its top 5" for m in models]
    rows = []
    for terrain in sorted({s["terrain"] for s in per_state}):
        group = [s for s in per_state if s["terrain"] == terrain]
        mean = lambda key: float(np.mean([s[key] for s in group]))  # noqa: E731
        rows.append([terrain, len(group), f"{mean('best_same'):.2f}", f"{mean('best_in_other_top5'):.2f}",
                     f"{mean('best_in_pooled_top5'):.2f}", f"{mean('loss_mm'):.1f}", f"{mean('median_gap_mm'):.1f}"]
                    + [f"{mean('model:' + m):.2f}" for m in models])
    command = " ".join(["bench/label_noise.py"] + [f"--data {d}" for d in args.data]
                       + [f"--fields {args.fields} --steps {args.steps}"] + [f"--model '{m}'" for m in args.model])
    simulations = sum(s["simulations"] for s in per_state)
    return "\n\n".join([
        f"### Label noise (`{command}`)",
        f"At each state (after {args.steps} actions of the first {args.fields} paths of each folder), the 35 tier "
        f"values (d_tier 2, pruned, as `snake collect` labels) in {len(DRAWS)} draws: {', '.join(DRAWS)}. "
        "Pairs of draws are ordered pairs; 'pooled': the 5 best by mean rank over the other draws; the models' "
        f"columns: the share of draws whose best action is in the model's top 5. {simulations:,} simulations, "
        f"{wall / 60:.0f} min wall (one process).",
        table(rows, header)])


if __name__ == "__main__":
    sys.exit(main())
