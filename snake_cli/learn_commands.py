"""`snake collect`, `snake train`, `snake blend`, `snake evaluate`: training data, per-action SVM models, held-out
analyses."""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

from snake_sim_node.core.actions import ActionSet
from snake_config.loader import ConfigError

from snake_planner_node.core.collect import collect
from snake_planner_node.core.collect_field import field_cost
from snake_planner_node.core.collect_settings import MODES as COLLECT_MODES
from snake_planner_node.core.collect_settings import CollectSettings, field_seeds, load_learning_config
from snake_planner_node.core.dataset import DataError
from snake_planner_node.core.features import FEATURE_SETS
from snake_planner_node.core.models import KINDS, RANK_LOSSES, TARGET_SCALINGS, TARGETS
from snake_planner_node.core.names import REMOTE_BACKENDS
from snake_planner_node.core.search.settings import SearchError, check_workers
from snake_planner_node.core.search.planner import BOUND_CAP

from .common import (CommandError, emit_json, fraction, id_list, non_negative_int, positive_float,
                     positive_int, progress, share_list)
from .search_commands import check_simulations


def register(sub: argparse._SubParsersAction) -> None:
    """Add `collect`, `train`, `blend` and `evaluate` to the CLI."""
    p = sub.add_parser("collect", help="training data: searches on random rubble fields, every expansion recorded")
    p.add_argument("--fields", type=positive_int, required=True, help="number of rubble fields")
    p.add_argument("--depth", type=positive_int, default=None, help="search depth (tiered) or path length (rollout)")
    p.add_argument("--tier", type=positive_int, default=None, help="tier depth d_tier (tiered mode)")
    p.add_argument("--model", default=None, help="planner mode: the beam planner's model (default: a random ranker)")
    p.add_argument("--label-every", type=positive_int, default=None,
                   help="planner mode: label every k-th state of the planner's path (default 3)")
    p.add_argument("--explore", type=non_negative_int, default=0,
                   help="planner mode: the beam's explore slots (random picks per node; default 0)")
    p.add_argument("--label-beam", type=non_negative_int, default=0,
                   help="planner mode: label each state by a wide beam of depth --tier (every action at the state, "
                        "the model's beam of K below) instead of a full expansion; only the state's rows are kept")
    p.add_argument("--mode", choices=COLLECT_MODES, default=None,
                   help="tiered: the tiered search with every expansion recorded; rollout: fully expanded nodes along one path per field")
    p.add_argument("--epsilon", type=fraction, default=None, help="rollout mode: chance of a random unpruned step")
    p.add_argument("--seed", type=non_negative_int, default=None,
                   help="first field seed (default: the first training seed of config/learning.yaml)")
    p.add_argument("--held-out", action="store_true", help="draw the fields from the held-out seeds (evaluation data)")
    p.add_argument("--no-prune", action="store_true", help="expand pruned nodes too")
    p.add_argument("--workers", type=non_negative_int, default=0, help="worker processes (0: one per core)")
    p.add_argument("--backend", choices=REMOTE_BACKENDS, default="local")
    p.add_argument("--ray-address", default=None, help="an existing Ray cluster (default: a local one)")
    p.add_argument("--out", required=True, help="data folder (an interrupted run resumes there)")
    p.add_argument("--config", default=None, help="learning.yaml to use (default: config/learning.yaml)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--force", action="store_true",
                   help="collect above config/planner.yaml cost_guard.max_simulations (refused otherwise)")
    p.set_defaults(run=run_collect)

    p = sub.add_parser("train", help="fit the 35 per-action SVMs on a data folder; write a model file")
    p.add_argument("--data", action="append", required=True, help="data folder from `snake collect` (repeatable)")
    p.add_argument("--out", required=True, help="model file, e.g. models/NAME.npz")
    p.add_argument("--kind", choices=list(KINDS), default=None)
    p.add_argument("--target", choices=list(TARGETS), default=None,
                   help="one_step: the reward change after the action (the paper's); tier_value: the best reward "
                        "in the action's subtree within the rest of its tier, minus the node's reward")
    p.add_argument("--features", choices=list(FEATURE_SETS), default=None,
                   help="feature set: paper (the 94) or extended (+ joint angles, magnitudes, previous action)")
    p.add_argument("--target-scaling", choices=list(TARGET_SCALINGS), default=None,
                   help="global: one spread over all rows; node_z / node_rank: standardise / rank each target among "
                        "the actions tried from the same state (the order a beam needs, without the node's offset)")
    p.add_argument("--samples-per-action", type=non_negative_int, default=None, help="rows per action (0: the full set)")
    p.add_argument("--full", action="store_true", help="train on the full set (same as --samples-per-action 0)")
    p.add_argument("--field-seeds", type=id_list, default=None, help="use only these fields of the data (e.g. for a validation split)")
    p.add_argument("--C", dest="C", type=positive_float, default=None, help="SVM regularisation C")
    p.add_argument("--fp-penalty", type=positive_float, default=None, help="weight of a false positive")
    p.add_argument("--fn-penalty", type=positive_float, default=None, help="weight of a false negative")
    p.add_argument("--no-normalise", action="store_true", help="skip the per-action zero-mean / unit-variance scaling")
    p.add_argument("--basis-components", type=non_negative_int, default=None,
                   help="random Fourier features of the features under the linear SVMs (an approximate RBF-kernel "
                        "SVM; 0: none)")
    p.add_argument("--basis-gamma", type=positive_float, default=None,
                   help="the RBF kernel's gamma of --basis-components, on standardised features")
    p.add_argument("--rank-loss", choices=list(RANK_LOSSES), default=None,
                   help="kind rank: pairwise (a ranking SVM on pairs of a node's actions) or listwise (each node's "
                        "softmax against its targets' softmax, ListNet)")
    p.add_argument("--temperature", type=positive_float, default=None,
                   help="kind rank, listwise: the temperature of each node's target distribution")
    p.add_argument("--config", default=None)
    p.add_argument("--json", action="store_true")
    p.set_defaults(run="snake_cli.learn_run:run_train")   # scikit-learn, scipy: imported once the arguments are good

    p = sub.add_parser("blend", help="one model from several of the same features: their scores, each in units of its "
                                     "spread over a data set's nodes, summed by shares (still 35 linear scorers)")
    p.add_argument("--model", action="append", required=True, help="model file (repeat it: two or more)")
    p.add_argument("--shares", type=share_list, required=True,
                   help="each model's share of the sum, in --model order, e.g. 0.5,0.5")
    p.add_argument("--data", action="append", required=True,
                   help="data folder(s) the score spreads are measured on (e.g. the models' training data)")
    p.add_argument("--out", required=True, help="model file to write, e.g. models/NAME.npz")
    p.add_argument("--json", action="store_true")
    p.set_defaults(run="snake_cli.learn_run:run_blend")

    p = sub.add_parser("evaluate", help="the paper's analyses of a model on held-out fields")
    p.add_argument("--model", default=None, help="model file from `snake train` (default: the shipped models/default.npz)")
    p.add_argument("--fields", type=positive_int, default=None, help="held-out fields for the search comparison")
    p.add_argument("--field-seeds", type=id_list, default=None, help="explicit held-out field seeds for the search comparison")
    p.add_argument("--data", default=None, help="held-out data folder (default: OUT/heldout_data, collected if missing)")
    p.add_argument("--data-fields", type=positive_int, default=None, help="held-out fields for the classifier data")
    p.add_argument("--data-seeds", type=id_list, default=None, help="use only these fields of --data (e.g. a validation split)")
    p.add_argument("--data-depth", type=positive_int, default=None, help="path length of the held-out classifier data")
    p.add_argument("--train-data", action="append", default=None,
                   help="training data folder(s) for the Table I / ROC variants (default: the model's own)")
    p.add_argument("--depth", type=positive_int, default=None, help="depth of the search comparison")
    p.add_argument("--tier", type=positive_int, default=None)
    p.add_argument("--beam", type=positive_int, default=None)
    p.add_argument("--skip", action="append", default=[], choices=["table", "roc", "rank", "search"],
                   help="leave an analysis out (repeatable)")
    p.add_argument("--workers", type=non_negative_int, default=0)
    p.add_argument("--out", required=True, help="folder for the JSON and PNG results")
    p.add_argument("--config", default=None)
    p.add_argument("--json", action="store_true")
    p.set_defaults(run="snake_cli.learn_run:run_evaluate")   # (matplotlib too)


def _config(path: str | None) -> dict[str, Any]:
    try:
        return load_learning_config(path)
    except ConfigError as exc:
        raise CommandError(str(exc)) from None


def _workers(n: int, backend: str = "local", ray_address: str | None = None) -> int:
    try:
        check_workers(n, backend, ray_address)
    except SearchError as exc:
        raise CommandError(f"--{exc}") from None
    return n if n > 0 else max(1, os.cpu_count() or 1)


def run_collect(args: argparse.Namespace) -> int:
    """`snake collect`: searches on training (or held-out) fields, every expansion written to --out."""
    config = _config(args.config)
    c = config["collect"]
    try:
        settings = CollectSettings(mode=args.mode or c.get("mode", "tiered"), terrain=str(config.get("terrain", "rubble")),
                                   depth=args.depth or int(c.get("depth", 6)), tier=args.tier or int(c.get("tier", 3)),
                                   epsilon=float(c.get("epsilon", 0.3)) if args.epsilon is None else args.epsilon,
                                   prune=bool(c.get("prune", True)) and not args.no_prune,
                                   model=str(Path(args.model).resolve()) if args.model else None,
                                   label_every=args.label_every or int(c.get("label_every", 3)),
                                   explore=args.explore, label_beam=args.label_beam)
        if settings.model and not Path(settings.model).is_file():
            raise ValueError(f"--model {args.model}: no such model file")
        seeds = field_seeds(config, "held_out" if args.held_out else "training", args.fields, args.seed)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    workers = _workers(args.workers, args.backend, args.ray_address)
    per_field, typical = field_cost(settings, len(ActionSet.load()))
    fields = len(seeds)
    check_simulations("collect", f"{fields} field(s) of {settings.mode} mode, depth {settings.depth}"
                      + (f" tier {settings.tier}" if settings.mode != "rollout" else ""),
                      min(BOUND_CAP, fields * per_field), min(BOUND_CAP, fields * typical),
                      workers if settings.mode != "rollout" else min(workers, fields), args.force)
    command = ["snake", *sys.argv[1:]] if Path(sys.argv[0]).name in ("snake", "main.py") else ["snake", "collect", "..."]
    start = time.monotonic()
    bar = lambda it, total: progress(it, total, f"collect ({settings.mode})", not args.json)  # noqa: E731
    try:
        provenance = collect(args.out, settings, seeds, workers=workers, backend=args.backend,
                             ray_address=args.ray_address, command=command, progress=bar)
    except DataError as exc:
        raise CommandError(str(exc)) from None
    result = {"schema": "snake_atomic/collect_result@1", "out": str(args.out), "settings": settings.to_dict(),
              "field_seeds": seeds, "fields_done": provenance["fields_done"], "rows": provenance["rows"],
              "evaluations": int(sum(f.get("evaluations") or 0 for f in provenance["fields"].values())),
              "workers": workers, "wall_time_s": round(time.monotonic() - start, 3)}
    if args.json:
        emit_json(result)
    else:
        print(f"{result['rows']} rows from {len(result['fields_done'])} fields in {args.out} "
              f"({result['evaluations']} action simulations, {result['wall_time_s']:.1f} s this run)")
    return 0
