"""`snake train`, `snake blend` and `snake evaluate`, run once their arguments are parsed (learn_commands registers them):
scikit-learn, scipy and matplotlib are imported only by a command that gets this far, so a bad argument
is refused before the seconds those imports take (issue 28)."""
from __future__ import annotations

import argparse
from collections import Counter
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from snake_planner_node.core.dataset import Dataset, DataError, code_version, concatenate, data_reward, load_dataset
from snake_planner_node.core.ensemble import blend, check_compatible, score_spread
from snake_planner_node.core.evaluate import EvaluateOptions, EvaluationError, evaluate
from snake_planner_node.core.models import ActionModels, ModelError
from snake_planner_node.core.training import TrainSettings, fit_dataset

from .common import CommandError, default_model, emit_json, progress
from .learn_commands import _config


def train_settings(config: dict[str, Any], args: argparse.Namespace) -> TrainSettings:
    """learning.yaml's `train` section with the command line's overrides."""
    values = dict(config["train"])
    overrides = {"kind": args.kind, "target": args.target, "features": args.features,
                 "target_scaling": args.target_scaling, "samples_per_action": 0 if args.full else args.samples_per_action, "C": args.C,
                 "fp_penalty": args.fp_penalty, "fn_penalty": args.fn_penalty,
                 "basis_components": args.basis_components, "basis_gamma": args.basis_gamma,
                 "rank_loss": args.rank_loss, "temperature": args.temperature}
    values.update({k: v for k, v in overrides.items() if v is not None})
    if args.no_normalise:
        values["normalise"] = False
    try:
        return TrainSettings.from_dict(values)
    except (TypeError, ValueError) as exc:
        raise CommandError(f"train settings: {exc}") from None


def load_data(folders: list[str]) -> Any:
    """One Dataset from one or more data folders (provenance: the list of them)."""
    try:
        parts = [load_dataset(f) for f in folders]
    except DataError as exc:
        raise CommandError(str(exc)) from None
    twice = sorted(f for f, n in Counter(f for p in parts for f in p.fields).items() if n > 1)
    if twice:
        raise CommandError("the data folders share fields (the same field twice): "
                           + ", ".join(f"{terrain} {seed}" for terrain, seed in twice))
    rewards = {json.dumps(data_reward(p.provenance), sort_keys=True) for p in parts}
    if len(rewards) > 1:
        raise CommandError(f"the data folders were labelled with different rewards ({', '.join(sorted(rewards))}): "
                           f"their labels do not mix")
    provenance = {"folders": [str(Path(f).resolve()) for f in folders], "parts": [p.provenance for p in parts]}
    data = Dataset(concatenate(p.columns for p in parts), provenance)
    if len(data) == 0 or not np.isfinite(data.columns["reward_after"]).all():
        raise CommandError("the training data is empty or holds non-finite rewards")
    return data


def run_train(args: argparse.Namespace) -> int:
    """`snake train`: fit the per-action SVMs on the data folders and write the model file."""
    config = _config(args.config)
    settings = train_settings(config, args)
    out = Path(args.out)
    if out.suffix != ".npz":
        raise CommandError(f"--out must be an .npz file, got {args.out!r}")
    data = load_data(args.data)
    if args.field_seeds:
        missing = sorted(set(args.field_seeds) - set(data.field_seeds))
        if missing:
            raise CommandError(f"--field-seeds {missing} are not in the data")
        data = data.subset(np.isin(data.columns["field_seed"], args.field_seeds))
    start = time.monotonic()
    record = {"step": "data", "folders": data.provenance["folders"], "field_seeds": data.field_seeds,
              "reward": data_reward(data.provenance["parts"][0]),
              "rows": len(data), "collect_settings": [p.get("settings") for p in data.provenance["parts"]],
              "code_version": [p.get("code_version") for p in data.provenance["parts"]],
              "collect_wall_time_s": round(sum(float(p.get("wall_time_s", 0.0)) for p in data.provenance["parts"]), 3)}
    models = fit_dataset(data, settings, provenance=[record])
    elapsed = time.monotonic() - start
    train_record = json.loads(models.provenance[-1])
    train_record["wall_time_s"] = round(elapsed, 3)
    train_record["code_version"] = code_version()
    train_record["created"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    models.provenance[-1] = json.dumps(train_record, sort_keys=True)
    models.save(out)
    rows = train_record["rows"]
    result = {"schema": "snake_atomic/train_result@1", "out": str(out), "kind": settings.kind,
              "settings": settings.to_dict(), "rows": len(data), "field_seeds": data.field_seeds,
              "rows_per_action_min": min(rows.values()), "rows_per_action_max": max(rows.values()),
              "not_converged": [a for a, ok in train_record["converged"].items() if not ok],
              "wall_time_s": round(elapsed, 3)}
    if args.json:
        emit_json(result)
    else:
        print(f"{out}: {len(models.action_ids)} per-action {settings.kind} SVMs from {len(data)} rows "
              f"({result['rows_per_action_min']}..{result['rows_per_action_max']} per action) in {elapsed:.1f} s")
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    """`snake evaluate`: the paper's analyses of a model on held-out fields, written to --out."""
    config = _config(args.config)
    model = default_model(args.model, "svm")
    if not Path(model).is_file():
        raise CommandError(f"--model {model}: no such model file")
    options = EvaluateOptions(
        model=Path(model), out=Path(args.out), data=Path(args.data) if args.data else None,
        data_fields=args.data_fields, data_seeds=tuple(args.data_seeds or ()), data_depth=args.data_depth,
        train_data=tuple(args.train_data or ()), skip=frozenset(args.skip or ()),
        field_seeds=tuple(args.field_seeds or ()), fields=args.fields, depth=args.depth, tier=args.tier,
        beam=args.beam, workers=args.workers, command=("snake", *sys.argv[1:]))
    try:
        summary = evaluate(options, config, lambda items, total, label: progress(items, total, label, not args.json))
    except EvaluationError as exc:
        raise CommandError(str(exc)) from None
    if args.json:
        emit_json(summary)
    else:
        for line in summary.get("lines", []):
            print(line)
    return 0


def run_blend(args: argparse.Namespace) -> int:
    """`snake blend`: one model from several (ensemble.blend), their score spreads measured on --data."""
    out = Path(args.out)
    if out.suffix != ".npz":
        raise CommandError(f"--out must be an .npz file, got {args.out!r}")
    if len(args.model) < 2:
        raise CommandError("--model: a blend needs two or more models")
    if len(args.shares) != len(args.model):
        raise CommandError(f"--shares has {len(args.shares)} values for {len(args.model)} models: one per --model")
    try:
        models = [ActionModels.load(path) for path in args.model]
        check_compatible(models)   # before the data is read: a refusal costs no seconds
        data = load_data(args.data)
        spreads = [score_spread(m, data) for m in models]
        blended = blend(models, args.shares, spreads, provenance={
            "models": [str(Path(p).resolve()) for p in args.model], "spread_data": data.provenance["folders"],
            "code_version": code_version(), "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
    except ModelError as exc:
        raise CommandError(str(exc)) from None
    blended.save(out)
    record = blended.provenance_records()[-1]
    if args.json:
        emit_json({"schema": "snake_atomic/blend_result@1", "out": str(out), "models": record["models"],
                   "shares": record["shares"], "spreads": record["spreads"], "kind": blended.kind})
    else:
        print(f"{out}: a {blended.kind} model of {len(models)} blended ("
              + ", ".join(f"{Path(p).name} share {s:.3g}, spread {d:.3g}"
                          for p, s, d in zip(args.model, record["shares"], record["spreads"])) + ")")
    return 0
