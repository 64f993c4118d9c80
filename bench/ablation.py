"""The learning issue's ablation, measured side by side in one run (section "ablation" of docs/results.md):
each change to the ranker alone, then together - the tier-value target (1), the extended features (2),
the planner-visited training data of dataset aggregation (3), and a regression target whose scores are
comparable across the per-action models versus classification margins (4), the node-relative target (5), the
tier position (6), the terrain ahead of the snake (7) and a random Fourier basis under the linear SVMs (8) -
against the paper's one-step, 94-feature model, on held-out data (rank of the truly best action at every fully expanded node) and, for
the variants named in --beam, on d = 60 beam plans of held-out fields.

    .venv/bin/python bench/ablation.py --data runs/learning/r0 [--data runs/learning/r1 ...]
        --heldout runs/learning/heldout [--beam-fields 9080,9081] [--save-best models/default.npz]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench._report import REPO, table, write_section  # noqa: E402
from snake_planner_node.core.dataset import Dataset, concatenate, load_dataset  # noqa: E402
from snake_planner_node.core.ranking_metrics import rank_analysis  # noqa: E402
from snake_planner_node.core.training import TrainSettings, fit_dataset, fit_prior  # noqa: E402

RESULTS_DOC = REPO / "docs" / "results.md"
LEGACY = str(REPO / "models" / "legacy_one_step_paper.npz")   # the model shipped before the learning issue


# (8): 500 random Fourier features of the standardised features under each action's linear SVM (basis.py)
FOURIER = {"basis_components": 500, "basis_gamma": 0.002}


def variants(rounds: int) -> list[tuple[str, dict, int]]:
    """(label, train settings, data rounds used): the paper's model, each change alone, then together."""
    base = {"kind": "regress", "target": "one_step", "features": "paper"}
    both = {**base, "target": "tier_value", "features": "extended"}
    ranked = {**both, "target_scaling": "node_rank"}
    out = [("paper: one-step target, 94 features, round 0", base, 1),
           ("(1) tier-value target", {**base, "target": "tier_value"}, 1),
           ("(2) extended features", {**base, "features": "extended"}, 1),
           ("(4) classification margins (tier-value sign), extended", {**both, "kind": "classify"}, 1),
           ("(5) node-relative target (rank within the node)", {**base, "target_scaling": "node_rank"}, 1),
           ("(6) tier position features (extended_tier)", {**base, "features": "extended_tier"}, 1),
           ("(7) terrain ahead features (extended_terrain)", {**base, "features": "extended_terrain"}, 1),
           ("(1)+(2) tier value + extended, round 0", both, 1),
           ("(1)+(2)+(5) + node-relative, round 0", ranked, 1),
           ("(1)+(2)+(5)+(6) + tier position, round 0", {**ranked, "features": "extended_tier"}, 1),
           ("(1)+(2)+(5)+(6)+(7) + terrain ahead, round 0", {**ranked, "features": "extended_terrain"}, 1),
           ("(1)+(2)+(5)+(6)+(8) + Fourier basis, round 0", {**ranked, "features": "extended_tier", **FOURIER}, 1)]
    if rounds > 1:
        last = f"rounds 0..{rounds - 1}"
        out.insert(3, (f"(3) + planner-visited data ({last}), one-step, 94", base, rounds))
        out.append((f"(1)+(2)+(3) tier value + extended, {last}", both, rounds))
        out.append((f"(1)+(2)+(3)+(5) + node-relative, {last}", ranked, rounds))
        out.append((f"(1)+(2)+(3)+(5)+(6)+(7) all + terrain ahead, {last}", {**ranked, "features": "extended_terrain"},
                    rounds))
        out.append((f"(1)+(2)+(3)+(5)+(6)+(8) all + Fourier basis, {last}",
                    {**ranked, "features": "extended_tier", **FOURIER}, rounds))
        # the recipe of models/default.npz last: the rounds table below follows it
        out.append((f"(1)+(2)+(3)+(5)+(6) all, {last}", {**ranked, "features": "extended_tier"}, rounds))
    return out


def leave_one_field_out(data: Dataset, held: Dataset, settings: TrainSettings) -> dict:
    """Top-k of the tier value at the nodes of each field of `held` (the last round's: the planner's own
    states), by a model fit on every row of `data` but that field's; the shares over all those nodes."""
    ranks = {"nodes": 0, "top_1": 0.0, "top_5": 0.0, "top_10": 0.0}
    seeds = data.columns["field_seed"]
    for seed in held.field_seeds:
        model = fit_dataset(data.subset(seeds != seed), settings)
        fold = rank_analysis(model, held.subset(held.columns["field_seed"] == seed), target="tier_value")
        for k in ("top_1", "top_5", "top_10"):
            ranks[k] += fold[k] * fold["nodes"]
        ranks["nodes"] += fold["nodes"]
    return {k: (v / ranks["nodes"] if k != "nodes" and ranks["nodes"] else v) for k, v in ranks.items()}


def load(folders: list[str]) -> Dataset:
    parts = [load_dataset(f) for f in folders]
    return Dataset(concatenate(p.columns for p in parts), {"folders": folders})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", action="append", required=True, help="training data folder of one round, in order")
    parser.add_argument("--heldout", required=True, help="held-out data folder (tiered mode, never trained on)")
    parser.add_argument("--samples-per-action", type=int, default=0, help="rows per action (0: all)")
    parser.add_argument("--C", type=float, default=0.01)
    parser.add_argument("--beam-fields", default="", help="held-out seeds for d = 60 beam plans of each variant")
    parser.add_argument("--beam-variants", default="", help="only these variants get beam plans: label prefixes, "
                        "';'-separated (default: all regressors)")
    parser.add_argument("--depth", type=int, default=60)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--save-dir", default=None, help="keep every variant's model file here")
    parser.add_argument("--no-legacy", action="store_true", help="no beam plans for the model shipped before")
    parser.add_argument("--rounds-beam", action="store_true", help="beam plans for the earlier rounds' models too")
    parser.add_argument("--section", default="ablation", help="the docs/results.md section to write")
    parser.add_argument("--lofo", action="store_true", help="also the top-k at the last round's own nodes, each of "
                        "its fields left out of the training in turn (for the variants that use every round)")
    args = parser.parse_args()
    start = time.perf_counter()
    heldout = load([args.heldout])
    rounds = [load(args.data[:k + 1]) for k in range(len(args.data))]
    save_dir = Path(args.save_dir) if args.save_dir else Path(tempfile.mkdtemp(prefix="snake_ablation_"))
    save_dir.mkdir(parents=True, exist_ok=True)
    beam_fields = [int(s) for s in args.beam_fields.split(",") if s]
    rows, raw = [], {}
    # the baseline of the final variant: same target and scaling, blind to the state (not to the tier position)
    prior_settings = TrainSettings(kind="regress", target="tier_value", features="extended_tier", target_scaling="node_rank")
    prior = fit_prior(rounds[-1], prior_settings)
    prior.save(save_dir / "prior.npz")
    prior_rank = rank_analysis(prior, heldout, target="tier_value")
    for label, settings_dict, used in [("state-blind per-action prior (tier value, rank within the node, last / not last)", None, len(rounds))] + variants(len(rounds)):
        if settings_dict is None:
            model, path = prior, save_dir / "prior.npz"
        else:
            settings = TrainSettings(samples_per_action=args.samples_per_action, C=args.C, **settings_dict)
            model = fit_dataset(rounds[used - 1], settings)
            path = save_dir / (label.split(":")[0].replace(" ", "_").replace("(", "").replace(")", "").replace("+", "_")[:40] + ".npz")
            model.save(path)
        tier = rank_analysis(model, heldout, target="tier_value")
        step = rank_analysis(model, heldout, target="one_step")
        entry = {"model": str(path), "rows": len(rounds[used - 1]), "tier_value": tier, "one_step": step}
        if args.lofo and settings_dict is not None and used == len(rounds) > 1:
            entry["lofo"] = leave_one_field_out(rounds[-1], load([args.data[-1]]), settings)
        wanted = [v for v in args.beam_variants.split(";") if v]
        if beam_fields and settings_dict is not None and settings_dict.get("kind") != "classify" and \
                (not wanted or any(label.startswith(v) for v in wanted)):
            entry["beam"] = beam_runs(str(path), beam_fields, args.depth, args.workers)
        raw[label] = entry
        beam = entry.get("beam")
        rows.append([label, f"{len(rounds[used - 1]):,}", f"{tier['top_1']:.2f}", f"{tier['top_5']:.2f}",
                     f"{tier['top_10']:.2f}", f"{step['top_5']:.2f}"]
                    + ([f"{entry['lofo']['top_5']:.2f}" if "lofo" in entry else "-"] if args.lofo else [])
                    + [f"{sum(b['y_min'] for b in beam) / len(beam):+.3f}" if beam else "-"])
        print(rows[-1], file=sys.stderr)
    rounds_rows = []
    if len(rounds) > 1:
        # dataset aggregation, round by round: the final variant's settings on rounds 0, 0..1, ... (the last is
        # the final variant itself, above)
        final_label, final_settings, _ = variants(len(rounds))[-1]
        for k in range(len(rounds)):
            if k == len(rounds) - 1:
                entry = raw[final_label]
            else:
                model = fit_dataset(rounds[k], TrainSettings(samples_per_action=args.samples_per_action, C=args.C,
                                                             **final_settings))
                path = save_dir / f"final_settings_rounds_0_{k}.npz"
                model.save(path)
                entry = {"model": str(path), "rows": len(rounds[k]),
                         "tier_value": rank_analysis(model, heldout, target="tier_value")}
                if beam_fields and args.rounds_beam:
                    entry["beam"] = beam_runs(str(path), beam_fields, args.depth, args.workers)
                raw[f"rounds 0..{k} (final settings)"] = entry
            beam = entry.get("beam")
            rounds_rows.append([f"0..{k}" if k else "0", ", ".join(args.data[:k + 1]), f"{entry['rows']:,}",
                                f"{entry['tier_value']['top_5']:.2f}",
                                f"{sum(b['y_min'] for b in beam) / len(beam):+.3f}" if beam else "-"]
                               + ([f"{b['y_min']:+.3f}" for b in beam] if beam else ["-"] * len(beam_fields)))
    if beam_fields:
        extra = [("random ranker (beam only)", None)] + ([] if args.no_legacy else [("model shipped before (beam only)", LEGACY)])
        for label, model in extra:
            beam = beam_runs(model, beam_fields, args.depth, args.workers)
            raw[label] = {"beam": beam}
            rows.append([label, "-", "-", "-", "-", "-"] + (["-"] if args.lofo else [])
                        + [f"{sum(b['y_min'] for b in beam) / len(beam):+.3f}"])
    header = ["ranker", "training rows", "top-1 (tier value)", "top-5 (tier value)", "top-10 (tier value)",
              "top-5 (one step)"] + ([f"top-5 (tier value), {args.data[-1]} nodes, its field left out"] if args.lofo else []) \
        + [f"beam d={args.depth} mean y_min (m)"]
    nodes = prior_rank["nodes"]
    md = [f"### Ablation (`bench/ablation.py {' '.join('--data ' + d for d in args.data)} --heldout {args.heldout}"
          + (f" --C {args.C}" if args.C != 0.01 else "") + (f" --beam-fields {args.beam_fields}" if beam_fields else "")
          + (" --lofo" if args.lofo else "") + ("" if args.section == "ablation" else f" --section {args.section}") + "`)", "",
          f"Held-out nodes: {nodes} fully expanded nodes of `{args.heldout}` (never trained on). \"top-k (tier value)\": "
          "share of nodes whose truly best action - the one leading to the best reward within the rest of its tier - "
          "is among the ranker's first k; \"one step\": the same for the best next reward. A random ranker's top-5 "
          f"share is {5 / 35:.2f}." + (f" Beam plans on held-out fields {args.beam_fields}." if beam_fields else ""), "",
          table(rows, header), ""]
    if rounds_rows:
        md += ["Dataset aggregation, round by round (the last row's settings: "
               f"`{json.dumps(variants(len(rounds))[-1][1], sort_keys=True)}`, C {args.C}):", "",
               table(rounds_rows, ["rounds", "data", "training rows", "top-5 (tier value)",
                                   f"beam d={args.depth} mean y_min (m)"] + [str(f) for f in beam_fields]), ""]
    md += [f"_Measured in {time.perf_counter() - start:.0f} s._"]
    write_section(args.section, "\n".join(md), {"rows": raw}, doc=RESULTS_DOC)
    print("\n".join(md))


def beam_runs(model: str | None, fields: list[int], depth: int, workers: int) -> list[dict]:
    """d-deep beam-5 plans (d_tier 3) with the model's SVM ranker, or a random ranker (seeded by the field)."""
    from snake_planner_node.core.search import SearchSettings, plan
    from snake_sim_node.core.spec import WorldSpec

    out = []
    for seed in fields:
        r = plan(WorldSpec.load("rubble", seed), SearchSettings.from_config(
            search="beam", depth=depth, tier=3, beam=5, ranker="svm" if model else "random", model=model,
            ranker_seed=seed, workers=workers))
        out.append({"seed": seed, "y_min": r.y_min, "evaluations": r.evaluations, "wall_time_s": round(r.wall_time_s, 1)})
        print(f"  {Path(model).name if model else 'random'} field {seed}: y_min {r.y_min:+.3f} m ({r.evaluations} sims, "
              f"{r.wall_time_s:.0f} s)", file=sys.stderr)
    return out


if __name__ == "__main__":
    main()
