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

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np
from matplotlib.figure import Figure   # the object API: no pyplot state, no GUI backend

from snake_planner_node.core.collect import CollectSettings, collect, field_seeds
from snake_planner_node.core.dataset import DataError, Dataset, code_version, concatenate, load_dataset, write_json
from snake_planner_node.core.models import ActionModels, ModelError
from snake_planner_node.core.training import TrainSettings, fit_dataset, labels
from snake_planner_node.core.search import Planner, SearchSettings, plan
from snake_planner_node.core.svm_ranker import SvmRanker
from snake_sim_node.core.spec import WorldSpec

EVAL_SCHEMA = "snake_atomic/evaluation@1"


class EvaluationError(ValueError):
    """Bad evaluation input: a bad model, fields the model was trained on, missing data."""


def rates(predicted: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """True and false positive rates (and the counts behind them)."""
    predicted, truth = np.asarray(predicted, bool), np.asarray(truth, bool)
    tp, fn = int(np.sum(predicted & truth)), int(np.sum(~predicted & truth))
    fp, tn = int(np.sum(predicted & ~truth)), int(np.sum(~predicted & ~truth))
    return {"tpr": tp / max(tp + fn, 1), "fpr": fp / max(fp + tn, 1), "tp": tp, "fn": fn, "fp": fp, "tn": tn,
            "accuracy": (tp + tn) / max(tp + tn + fp + fn, 1)}


def truth_of(data: Dataset, margin: float = 0.0) -> np.ndarray:
    """The classification truth of each row (labels(): improved by more than `margin`, not pruned)."""
    return labels(data.improvement(), data.columns["pruned"], margin)


def classify_rates(models: ActionModels, data: Dataset, margin: float = 0.0) -> dict[str, float]:
    """The classifier's rates (rates()) on the rows of `data` against truth_of(data)."""
    predicted = models.decision_function(data.feature_matrix(models.feature_set), data.columns["action"]) > 0
    return rates(predicted, truth_of(data, margin))


def rank_analysis(models: ActionModels, data: Dataset, prior: np.ndarray | None = None,
                  target: str = "one_step") -> dict[str, Any]:
    """At each node with all actions evaluated and one unpruned: the model's rank (1 = first) of the truly
    best unpruned action (highest target: reward after for one_step, best reward in its subtree for
    tier_value; ties: lower id), and the same for an action-prior ranker."""
    value = data.target(target)
    ranker = SvmRanker(models)
    X = data.feature_matrix(models.feature_set)
    ids = sorted(int(a) for a in models.action_ids)
    ranks, prior_ranks = [], []
    skipped = 0
    for rows in data.node_groups():
        acts = data.columns["action"][rows]
        if sorted(acts.tolist()) != ids:
            skipped += 1
            continue
        alive = ~data.columns["pruned"][rows]
        if not alive.any():
            skipped += 1
            continue
        reward = np.where(alive, value[rows], -np.inf)
        best = int(min(zip(-reward, acts))[1])
        order = ranker.order(X[rows[0]], ids)
        ranks.append(order.index(best) + 1)
        if prior is not None:
            prior_order = sorted(ids, key=lambda a: (-prior[a], a))
            prior_ranks.append(prior_order.index(best) + 1)
    ranks_a = np.array(ranks)

    def shares(r: np.ndarray) -> dict[str, float]:
        return {f"top_{k}": float(np.mean(r <= k)) if len(r) else 0.0 for k in (1, 5, 10)}

    out: dict[str, Any] = {"nodes": len(ranks), "skipped_nodes": skipped, **shares(ranks_a),
                           "median_rank": float(np.median(ranks_a)) if len(ranks_a) else None,
                           "histogram": np.bincount(ranks_a, minlength=len(ids) + 1)[1:].tolist(),
                           "random_ranker": {f"top_{k}": k / len(ids) for k in (1, 5, 10)}}
    if prior is not None:
        out["prior_ranker"] = shares(np.array(prior_ranks))
    return out


def action_prior(data: Dataset, n: int, margin: float = 0.0) -> np.ndarray:
    """Share of improving rows per action in the training data: a state-blind ranker to compare with."""
    truth = truth_of(data, margin)
    counts = np.bincount(data.columns["action"], minlength=n).astype(float)
    hits = np.bincount(data.columns["action"], weights=truth.astype(float), minlength=n)
    return hits / np.maximum(counts, 1)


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


def plot_roc(points: list[dict[str, Any]], table: dict[str, dict[str, float]], path: Path) -> None:
    """Write the ROC curves (one per C) with Table I's operating points as a PNG."""
    fig = Figure(figsize=(5.5, 4.5))
    ax = fig.subplots()
    for C in sorted({p["C"] for p in points}):
        ps = sorted((p for p in points if p["C"] == C), key=lambda p: p["fpr"])
        ax.plot([p["fpr"] for p in ps], [p["tpr"] for p in ps], "o-", ms=4, label=f"C = {C:g}")
    for name, r in table.items():
        ax.plot(r["fpr"], r["tpr"], "k^" if "not normalised" in name else "ks", ms=6)
        ax.annotate(name, (r["fpr"], r["tpr"]), fontsize=6, xytext=(4, -8), textcoords="offset points")
    ax.axvline(0.10, color="grey", lw=0.8, ls=":")
    ax.axhline(0.85, color="grey", lw=0.8, ls=":")
    ax.set_xlim(0, 1), ax.set_ylim(0, 1)
    ax.set_xlabel("false positive rate (held-out)"), ax.set_ylabel("true positive rate (held-out)")
    ax.set_title("Per-action linear SVMs: ROC from C and FN-penalty sweeps", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def plot_ranks(rank: dict[str, Any], path: Path) -> None:
    """Write the histogram of the ranks the model gave each node's best action as a PNG."""
    hist = np.array(rank["histogram"], dtype=float)
    share = hist / max(hist.sum(), 1)
    fig = Figure(figsize=(6, 3.8))
    ax = fig.subplots()
    ax.bar(np.arange(1, len(hist) + 1), share, color="tab:blue", label="SVM rank of the best action")
    ax.axhline(1 / len(hist), color="grey", ls=":", lw=1, label="random ranker")
    ax2 = ax.twinx()
    ax2.plot(np.arange(1, len(hist) + 1), np.cumsum(share), "r-", lw=1.2, label="cumulative")
    ax2.set_ylim(0, 1.02)
    ax2.set_ylabel("cumulative share")
    ax.set_xlabel("rank of the truly best action (1 = first)")
    ax.set_ylabel("share of held-out nodes")
    ax.set_title(f"{rank['nodes']} held-out nodes: top 1 {rank['top_1']:.0%}, top 5 {rank['top_5']:.0%}, "
                 f"top 10 {rank['top_10']:.0%}", fontsize=9)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7, loc="center right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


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
                # (stall_root_beam 0: the paper's beam, searched once per tier; the planner's widening of a
                # stalled tier is measured by bench/learning.py's scoreboard)
                settings = SearchSettings.from_config(n_actions=len(spec.actions), depth=depth, tier=tier, beam=beam, workers=workers,
                                                      backend="local", stall_root_beam=0, **extra)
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


def table_1(training: Dataset, held: Dataset, train_settings: TrainSettings, C: float) -> dict[str, dict[str, Any]]:
    """Table I as the paper defines it (the one-step improvement, the paper's 94 features): held-out TPR / FPR
    of three classifier variants trained on `training`."""
    margin = train_settings.improvement_margin
    variants = {"1000 / not normalised": dict(samples_per_action=1000, normalise=False),
                "1000 / normalised": dict(samples_per_action=1000, normalise=True),
                "full / normalised": dict(samples_per_action=0, normalise=True)}
    table = {}
    for name, change in variants.items():
        s = TrainSettings.from_dict({**train_settings.to_dict(), "kind": "classify", "target": "one_step",
                                     "features": "paper", "C": C, **change})
        t0 = time.monotonic()
        m = fit_dataset(training, s)
        fit_time = time.monotonic() - t0
        table[name] = {**classify_rates(m, held, margin), "train": classify_rates(m, training, margin),
                       "fit_time_s": round(fit_time, 3), "settings": s.to_dict()}
    return table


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


def results_markdown(summary: dict[str, Any]) -> str:
    """The summary tables of an evaluation, as markdown (each section names the command that made it)."""
    command = " ".join(summary.get("command", []))
    out = [f"Command: `{command}`", ""]
    held = summary.get("held_out_data")
    if held:
        out += [f"Held-out classifier data: {held['rows']} rows from fields {held['field_seeds'][0]}..{held['field_seeds'][-1]} "
                f"({len(held['field_seeds'])} fields, settings {json.dumps(held['settings'])}); "
                f"{held['positive_share']:.1%} of the rows improve the reward.", ""]
    if "table_1" in summary:
        out += ["| Table I variant | TPR held-out | FPR held-out | TPR train | FPR train | paper TPR / FPR (its training data) |",
                "|---|---|---|---|---|---|"]
        paper = {"1000 / not normalised": "0.673 / 0.099", "1000 / normalised": "0.817 / 0.086", "full / normalised": "0.837 / 0.097"}
        for name, r in summary["table_1"].items():
            out.append(f"| {name} | {r['tpr']:.3f} | {r['fpr']:.3f} | {r['train']['tpr']:.3f} | {r['train']['fpr']:.3f} | {paper.get(name, '')} |")
        out.append("")
    if "roc" in summary:
        best = summary.get("roc_best_tpr_at_fpr_0.10")
        out += [f"ROC ({len(summary['roc'])} points, C x FN penalty): best held-out TPR at FPR <= 0.10: "
                f"{'none' if best is None else f'{best:.3f}'} (goal >= 0.85).", "",
                "| C | FN penalty | TPR | FPR |", "|---|---|---|---|"]
        out += [f"| {p['C']:g} | {p['fn_penalty']:g} | {p['tpr']:.3f} | {p['fpr']:.3f} |" for p in summary["roc"]]
        out.append("")
    if "rank" in summary:
        r = summary["rank"]
        prior = r.get("prior_ranker")
        out += ["| ranker | nodes | best action in top 1 | top 5 | top 10 |", "|---|---|---|---|---|",
                f"| the model | {r['nodes']} | {r['top_1']:.3f} | {r['top_5']:.3f} | {r['top_10']:.3f} |"]
        if prior:
            out.append(f"| action prior (state-blind) | {r['nodes']} | {prior['top_1']:.3f} | {prior['top_5']:.3f} | {prior['top_10']:.3f} |")
        rr = r["random_ranker"]
        out += [f"| random (expected) | - | {rr['top_1']:.3f} | {rr['top_5']:.3f} | {rr['top_10']:.3f} |", ""]
    if "search" in summary:
        s = summary["search"]
        out += [f"Search comparison, d = {s['depth']}, d_tier = {s['tier']}, beam {s['beam']}, {len(s['fields'])} held-out fields:", "",
                "| field | tiered y_min (m) | sims | beam-SVM y_min | sims | beam-random y_min | sims | gait y_min |",
                "|---|---|---|---|---|---|---|---|"]
        for f in s["fields"]:
            out.append(f"| {f['seed']} | {f['tiered']['y_min']:.3f} | {f['tiered']['evaluations']} | {f['beam_svm']['y_min']:.3f} | "
                       f"{f['beam_svm']['evaluations']} | {f['beam_random']['y_min']:.3f} | {f['beam_random']['evaluations']} | "
                       f"{f['gait']['y_min']:.3f} |")
        m = s["mean_y_min"]
        out.append(f"| mean | {m['tiered']:.3f} | {s['total_evaluations']['tiered'] / len(s['fields']):.0f} | {m['beam_svm']:.3f} | "
                   f"{s['total_evaluations']['beam_svm'] / len(s['fields']):.0f} | {m['beam_random']:.3f} | "
                   f"{s['total_evaluations']['beam_random'] / len(s['fields']):.0f} | {m['gait']:.3f} |")

        def ratio(x: Any) -> str:
            return "n/a" if x is None else f"{x:.3f}"
        out += ["", f"Lateral distance beam-SVM / tiered: {ratio(s['lateral_distance_ratio_beam_svm_vs_tiered'])} "
                f"(goal >= 0.90; beam-random / tiered {ratio(s['lateral_distance_ratio_beam_random_vs_tiered'])}); "
                f"simulations tiered / beam-SVM: {s['simulation_ratio_tiered_vs_beam_svm']:.1f}x (goal >= 20x); "
                f"beam-SVM / gait: {ratio(s['lateral_distance_ratio_beam_svm_vs_gait'])}; fields where beam-SVM kept >= 90 % "
                f"of tiered: {s['fields_beam_svm_at_least_90pct_of_tiered']} of {len(s['fields'])}.", ""]
    return "\n".join(out)
