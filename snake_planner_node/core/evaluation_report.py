"""The figures and the summary table of an evaluation: the ROC plot (Fig. 3), the rank plot (Fig. 4) and
OUT/results.md."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure   # the object API: no pyplot state, no GUI backend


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
