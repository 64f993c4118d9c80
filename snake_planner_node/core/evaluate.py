"""The paper's analyses of a model, on held-out fields (fields whose seeds the model never saw):

- Table I: TPR / FPR of (1000 samples per action, not normalised), (1000, normalised), (full set,
  normalised), each trained on the model's training data and tested on held-out data.
- ROC (Fig. 3): (FPR, TPR) points from sweeping C and the false-negative penalty.
- Rank analysis (Fig. 4): the distribution of the model's rank of the truly best action at each held-out
  node, and the share of nodes where it is in the top 1, 5, 10.
- Search quality: beam search with the SVM ranker vs the unranked tiered search at the same depth
  (lateral distance y_min ratio, simulation-count ratio), a random-ranker beam, and the sidewinding gait.

Results go to OUT/evaluation.json, OUT/roc.png, OUT/rank.png and OUT/results.md (a summary table).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from snake_planner_node.core.collect import collect
from snake_planner_node.core.collect_settings import CollectSettings, field_seeds
from snake_planner_node.core.dataset import DataError, Dataset, code_version, concatenate, load_dataset, write_json
from snake_planner_node.core.models import ActionModels, ModelError
from snake_planner_node.core.training import TrainSettings, fit_dataset
from snake_planner_node.core.evaluation_report import plot_ranks, plot_roc, results_markdown
from snake_planner_node.core.ranking_metrics import action_prior, classify_rates, rank_analysis, table_1, truth_of
from snake_planner_node.core.search_quality import search_quality


EVAL_SCHEMA = "snake_atomic/evaluation@1"


class EvaluationError(ValueError):
    """Bad evaluation input: a bad model, fields the model was trained on, missing data."""


def _training_folders(models: ActionModels, override: Sequence[str] | None) -> list[str]:
    if override:
        return list(override)
    for record in models.provenance_records():
        if record.get("step") == "data":
            return list(record["folders"])
    raise EvaluationError("the model's provenance names no training data; pass --train-data")


def _training_seeds(models: ActionModels) -> set[int]:
    seeds: set[int] = set()
    for record in models.provenance_records():
        seeds |= set(int(s) for s in record.get("field_seeds", []))
    return seeds


def _load(folders: Sequence[str]) -> Dataset:
    parts = [load_dataset(f) for f in folders]
    return Dataset(concatenate(p.columns for p in parts), {"folders": [str(f) for f in folders]})


@dataclass(frozen=True)
class EvaluateOptions:
    """What `snake evaluate` asks for (None: the value of config/learning.yaml's `evaluate` section)."""

    model: Path
    out: Path
    data: Path | None = None              # held-out data folder; None: OUT/heldout_data, collected if missing
    data_fields: int | None = None
    data_seeds: tuple[int, ...] = ()      # only these fields of `data`
    data_depth: int | None = None
    train_data: tuple[str, ...] = ()      # training folders for Table I / ROC; empty: the model's own
    skip: frozenset[str] = frozenset()    # analyses left out: table, roc, rank, search
    field_seeds: tuple[int, ...] = ()     # explicit search-comparison fields
    fields: int | None = None
    depth: int | None = None
    tier: int | None = None
    beam: int | None = None
    workers: int = 0                      # 0: every core
    command: tuple[str, ...] = ()         # the command line, recorded in the summary


# progress(items, total, label) -> the same items, reporting as they are consumed (a progress bar, or nothing)
Progress = Callable[[Iterable[Any], int, str], Iterable[Any]]


def no_progress(items: Iterable[Any], total: int, label: str) -> Iterable[Any]:
    """A Progress that reports nothing."""
    return items


@dataclass
class _Run:
    """The state one evaluation shares between its analyses."""

    options: EvaluateOptions
    config: dict[str, Any]
    progress: Progress
    models: ActionModels
    trained_on: set[int]
    summary: dict[str, Any]
    lines: list[str]

    @property
    def terrain(self) -> str:
        return str(self.config.get("terrain", "rubble"))

    @property
    def workers(self) -> int:
        return self.options.workers or _cores()

    def check_held_out(self, seeds: Iterable[int], what: str) -> None:
        """Refuse fields the model was trained on."""
        overlap = sorted(set(int(s) for s in seeds) & self.trained_on)
        if overlap:
            raise EvaluationError(f"{what}: fields {overlap[:5]} are in the model's training data; evaluate on held-out fields")


def evaluate(options: EvaluateOptions, config: dict[str, Any], progress: Progress = no_progress) -> dict[str, Any]:
    """Run the analyses `options` asks for; returns the summary, also written to OUT (evaluation.json,
    results.md, and roc.png / rank.png for those analyses). OUT is created only once the inputs passed
    their checks."""
    try:
        models = ActionModels.load(options.model)
    except ModelError as exc:
        raise EvaluationError(str(exc)) from None
    trained_on = _training_seeds(models)
    summary: dict[str, Any] = {"schema": EVAL_SCHEMA, "model": str(options.model), "command": list(options.command),
                               "code_version": code_version(), "model_training_seeds": sorted(trained_on)}
    run = _Run(options, config, progress, models, trained_on, summary, [])
    started = time.monotonic()
    if not {"table", "roc", "rank"} <= options.skip:
        held = _held_out_data(run)
        train_settings = TrainSettings.from_dict(dict(config["train"]))
        margin = train_settings.improvement_margin
        summary["model_rates_held_out"] = classify_rates(models, held, margin) if models.kind == "classify" else None
        training = None if {"table", "roc"} <= options.skip else _training_data(run, held)
        if "table" not in options.skip:
            summary["table_1"] = table_1(training, held, train_settings, float(config["evaluate"].get("table_C", train_settings.C)))
            run.lines.append("Table I (held-out): " + "; ".join(f"{k}: TPR {v['tpr']:.3f} FPR {v['fpr']:.3f}"
                                                                for k, v in summary["table_1"].items()))
        if "roc" not in options.skip:
            _roc(run, training, held, train_settings)
        if "rank" not in options.skip:
            _rank(run, training, held, margin)
    if "search" not in options.skip:
        _search(run)
    summary["wall_time_s"] = round(time.monotonic() - started, 3)
    summary["lines"] = run.lines
    write_json(options.out / "evaluation.json", summary)
    (options.out / "results.md").write_text(results_markdown(summary) + "\n")
    return summary


def _held_out_data(run: _Run) -> Dataset:
    """The held-out classifier data: OPTIONS.data, or collected into OUT/heldout_data on held-out fields."""
    options, ev, c = run.options, run.config["evaluate"], run.config["collect"]
    data_dir = options.data or options.out / "heldout_data"
    if options.data is None:
        count = options.data_fields or int(ev.get("data_fields", 10))
        settings = CollectSettings(mode="rollout", terrain=run.terrain, depth=options.data_depth or int(ev.get("data_depth", 30)),
                                   epsilon=float(c.get("epsilon", 0.3)), prune=bool(c.get("prune", True)))
        seeds = field_seeds(run.config, "held_out", count)
        run.check_held_out(seeds, "held-out data")
        collect(data_dir, settings, seeds, workers=run.workers, command=list(options.command),
                progress=lambda it, total: run.progress(it, total, "held-out data"))
    try:
        held = load_dataset(data_dir)
    except DataError as exc:
        raise EvaluationError(str(exc)) from None
    if options.data_seeds:
        missing = sorted(set(options.data_seeds) - set(held.field_seeds))
        if missing:
            raise EvaluationError(f"--data-seeds {missing} are not in {data_dir}")
        held = held.subset(np.isin(held.columns["field_seed"], list(options.data_seeds)))
    run.check_held_out(held.field_seeds, f"held-out data {data_dir}")
    run.summary["held_out_data"] = {"folder": str(data_dir), "field_seeds": held.field_seeds, "rows": len(held),
                                    "positive_share": float(truth_of(held).mean()),
                                    "settings": held.provenance.get("settings")}
    return held


def _training_data(run: _Run, held: Dataset) -> Dataset:
    """The model's training data (or OPTIONS.train_data), restricted to the fields the model used."""
    try:
        training = _load(_training_folders(run.models, list(run.options.train_data) or None))
    except DataError as exc:
        raise EvaluationError(f"training data: {exc}") from None
    if run.trained_on and not run.options.train_data:
        # the model may have used part of its folders (snake train --field-seeds): the same part
        training = training.subset(np.isin(training.columns["field_seed"], sorted(run.trained_on)))
    overlap = set(training.field_seeds) & set(held.field_seeds)
    if overlap:
        raise EvaluationError(f"training and held-out data share fields {sorted(overlap)[:5]}")
    return training


def _roc(run: _Run, training: Dataset, held: Dataset, train_settings: TrainSettings) -> None:
    """ROC points from the C and false-negative-penalty sweeps of config/learning.yaml, and roc.png."""
    ev, margin = run.config["evaluate"], train_settings.improvement_margin
    points = []
    for C in ev.get("roc_C", [0.1, 1.0]):
        for fn in ev.get("roc_fn_penalty", [1.0]):
            s = TrainSettings.from_dict({**train_settings.to_dict(), "kind": "classify", "C": float(C),
                                         "fn_penalty": float(fn), "fp_penalty": 1.0, "target": "one_step",
                                         "features": "paper"})
            r = classify_rates(fit_dataset(training, s), held, margin)
            points.append({"C": float(C), "fn_penalty": float(fn), "fp_penalty": 1.0, **r})
    run.summary["roc"] = points
    ok = [p for p in points if p["fpr"] <= 0.10]
    best = run.summary["roc_best_tpr_at_fpr_0.10"] = max((p["tpr"] for p in ok), default=None)
    run.options.out.mkdir(parents=True, exist_ok=True)
    plot_roc(points, run.summary.get("table_1", {}), run.options.out / "roc.png")
    run.lines.append(f"ROC: {len(points)} points; best TPR at FPR <= 0.10: {best}")


def _rank(run: _Run, training: Dataset | None, held: Dataset, margin: float) -> None:
    """The rank analysis (Fig. 4) on the held-out nodes, beside the state-blind prior, and rank.png."""
    prior = action_prior(training, int(run.models.action_ids.max()) + 1, margin) if training is not None else None
    rank = run.summary["rank"] = rank_analysis(run.models, held, prior)
    run.options.out.mkdir(parents=True, exist_ok=True)
    plot_ranks(rank, run.options.out / "rank.png")
    run.lines.append(f"Rank of the best action ({rank['nodes']} held-out nodes): top 1 {rank['top_1']:.3f}, "
                     f"top 5 {rank['top_5']:.3f}, top 10 {rank['top_10']:.3f}")


def _search_seeds(run: _Run) -> list[int]:
    """The search-comparison fields: OPTIONS.field_seeds (held-out seeds only), else the last held-out seeds
    (after the classifier data's, so that both stay held out and distinct)."""
    held_range = run.config["held_out_seeds"]
    lo, hi = int(held_range["start"]), int(held_range["start"]) + int(held_range["count"])
    if run.options.field_seeds:
        seeds = list(run.options.field_seeds)
        outside = [s for s in seeds if not lo <= s < hi]
        if outside:
            raise EvaluationError(f"--field-seeds {outside} are not held-out seeds ({lo}..{hi - 1}, config/learning.yaml)")
    else:
        count = run.options.fields or int(run.config["evaluate"].get("search_fields", 10))
        seeds = field_seeds(run.config, "held_out", count, hi - count)
    run.check_held_out(seeds, "search fields")
    return seeds


def _search(run: _Run) -> None:
    """Beam-SVM vs unranked tiered vs beam-random vs the gait on held-out fields."""
    ev, options = run.config["evaluate"], run.options
    seeds = _search_seeds(run)
    depth = options.depth or int(ev.get("search_depth", 6))
    tier = options.tier or int(ev.get("search_tier", 3))
    beam = options.beam or int(ev.get("beam", 5))
    if depth % tier:
        raise EvaluationError(f"depth {depth} is not a multiple of tier {tier}")
    sq = run.summary["search"] = search_quality(options.model, seeds, depth, tier, beam, run.workers, run.terrain,
                                                lambda it, total: run.progress(it, total, "search comparison"))
    run.lines.append(f"Search on {len(seeds)} held-out fields (d {depth}, tier {tier}, beam {beam}): y_min beam/tiered "
                     f"{sq['lateral_distance_ratio_beam_svm_vs_tiered']}, simulations tiered/beam "
                     f"{sq['simulation_ratio_tiered_vs_beam_svm']:.1f}")


def _cores() -> int:
    return max(1, os.cpu_count() or 1)
