"""The goals tables ("Results against the paper"), rebuilt from the benchmarks' data (never retyped).

Every benchmark section (bench/_report.write_section) leaves its raw numbers in bench/results/<name>.json and
its markdown between <!-- bench:<name> --> markers in docs/ (a superseded section moved to docs/history/ keeps
them as <!-- history:bench:<name> -->). Each row of ROWS below names the section, the JSON keys it reads, the
paper's figure or the goal, and the command; the "measured" cell is formatted from the JSON, the record cell
links to the section (with its "Measured on" date and commit). A row whose JSON or key is missing says "not
measured in this checkout" instead of keeping an old number. The rows are written, by their `table`, between
<!-- results:begin --> and <!-- results:end --> of docs/results.md (today's learning goals) and of
docs/performance.md (the speed goals), and the earlier rows between <!-- results-earlier:begin --> and
<!-- results-earlier:end --> of docs/results.md (TABLES).

    python -m tools.docs            # (make docs) rewrite the generated files, these tables among them
    python -m tools.docs --check    # exit 1 if one is not what its data gives (which row differs)
"""
from __future__ import annotations

import json
import os
import re
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable


class DocsError(Exception):
    """A generated block cannot be written: its markers are missing, or it is out of date."""


REPO = Path(__file__).resolve().parent.parent   # the checkout: bench/results/ is not installed
RESULTS = REPO / "bench" / "results"
MARKER = "results"
# where each table of rows is written: (doc, block) -> the rows' `table` value
TABLES = {("docs/results.md", "results"): "goals", ("docs/results.md", "results-earlier"): "earlier",
          ("docs/performance.md", "results"): "performance"}
DOCS = tuple(dict.fromkeys(doc for doc, _ in TABLES))    # the docs holding generated tables
# Sections measured before this time ran on the capsule model (the physics issue, commit 6d3f3d7): their
# distances contain the capsule's free sideways drift (docs/performance.md says the same).
CAPSULE_UNTIL = "2026-12-15 14:51"
# Sections measured before this time searched with the paper's form of the reward (config/reward.yaml `form`,
# commit ed55843), under which every tier ends in a relax: their distances and rewards are not today's.
PAPER_REWARD_UNTIL = "2026-12-21 17:40"
# Sections measured before this time ran nine of the ten bodies on PyBullet's default friction, not
# config/robot.yaml's (issue 31): their distances are not today's physics. The time is that of the first
# section measured with the fix (scoreboard_physics_fixed, commit 4168708 of the sessions recovered as 1d3d936);
# the one section measured later on the old physics on purpose (scoreboard_physics_old) says so in its rows.
DEFAULT_FRICTION_UNTIL = "2026-12-23 16:57"
NOT_MEASURED = "*not measured in this checkout*"


def physics_mark(measured_on: str | None, reward: bool) -> str:
    """The mark of a row measured on a model of the world that is no longer today's ('' for today's)."""
    if not measured_on:
        return ""
    if measured_on < CAPSULE_UNTIL:
        return " *(capsule)*"
    marks = (["paper reward"] if reward and measured_on < PAPER_REWARD_UNTIL else []) + \
        (["default friction"] if measured_on < DEFAULT_FRICTION_UNTIL else [])
    return f" *({', '.join(marks)})*" if marks else ""


class Missing(Exception):
    """A JSON file or key a row reads is not there."""


def get(data: Any, path: str) -> Any:
    """data["a"][0]["b"] for path "a/0/b"; Missing if any step is absent (or null)."""
    for key in path.split("/"):
        try:
            data = data[int(key)] if isinstance(data, list) else data[key]
        except (KeyError, IndexError, TypeError, ValueError):
            raise Missing(path) from None
        if data is None:
            raise Missing(path)
    return data


Measure = Callable[[dict], str]


def fmt(template: str, **paths: str) -> Measure:
    """A cell: `template` formatted with each name's value at its key path (lists joined by ", ")."""
    def measure(data: dict) -> str:
        values = {name: get(data, path) for name, path in paths.items()}
        return template.format(**{k: ", ".join(map(str, v)) if isinstance(v, list) else v
                                  for k, v in values.items()})
    return measure


def mean(values: list[float]) -> float:
    """The arithmetic mean."""
    return sum(values) / len(values)


def mean_beam_y_min(entry: dict) -> float | None:
    """An ablation row: the mean y_min of its beam plans (None: the row ran no beam)."""
    beams = entry.get("beam") or []
    return mean([b["y_min"] for b in beams]) if beams else None


def per_label(at: str, value: Callable[[dict], float | None], template: str, *, head: Measure | None = None,
              ratio_to: str | None = None, top: int | None = None, keep: tuple[str, ...] = ()) -> Measure:
    """A cell listing, for every label of the dict at `at`, its value (so new rows of a section flow through).

    ratio_to: also give each value as a multiple of that label's. top: only the `top` best by value, plus the
    labels containing one of `keep`, and a count of the others."""
    def measure(data: dict) -> str:
        found = {label: value(entry) for label, entry in get(data, at).items()}
        found = {label: v for label, v in found.items() if v is not None}
        if not found:
            raise Missing(at)
        shown = list(found)
        if top is not None:      # the best first, then the kept ones
            ranked = sorted(found, key=found.__getitem__, reverse=True)
            shown = ranked[:top] + [lb for lb in ranked[top:] if any(k in lb for k in keep)]
        base = found.get(ratio_to) if ratio_to else None
        parts = [f"{label}: " + template.format(found[label])
                 + (f" ({found[label] / base:.2f} × {ratio_to})" if base and label != ratio_to else "")
                 for label in shown]
        more = len(found) - len(shown)
        return (head(data) if head else "") + "; ".join(parts) + (f"; {more} more in the section" if more else "")
    return measure


@dataclass(frozen=True)
class Row:
    """One row of the table: what is measured, the section and JSON keys it reads, the goal, the command."""

    what: str
    section: str                  # bench/results/<section>.json and <!-- bench:<section> --> in `doc`
    doc: str
    measured: Measure
    goal: str
    command: str | None = None    # None: the command in the section's heading
    met: Callable[[dict], bool] | None = None   # the goal met? (appended to the goal cell)
    reward: bool = False          # its figures depend on the reward (distances a search reached, labels)
    also: str | None = None       # a second section whose JSON the cell reads too, as data["also"]
    table: str = ""               # the table it is written in (TABLES); "": "performance" for PERF rows, else "goals"

    @property
    def where(self) -> str:
        return self.table or ("performance" if self.doc == PERF else "goals")


FIDELITY_MIN_Y = 0.5   # m: a plan that goes less far measures no fidelity (a relative error of almost nothing)


def fidelity_met(data: dict) -> bool:
    """Predicted vs executed reward within 5 % in both modes, of plans that moved the snake at least FIDELITY_MIN_Y."""
    modes = ("open_loop", "receding_horizon")
    return all(get(data, f"{m}/relative_error") <= 0.05 and get(data, f"{m}/final_y_min_m") >= FIDELITY_MIN_Y
               for m in modes)


def plan_walls(data: dict) -> str:
    """The speed section's d = 60 plans of this tree: search wall time per field, with the load it ran at."""
    plans = {k.removeprefix("new_"): v for k, v in get(data, "plans").items() if k.startswith("new_")}
    if not plans:
        raise Missing("plans/new_*")
    return "; ".join(f"{seed}: {p['search_s']:,.0f} s ({p['evaluations']:,} simulations, {p['workers_cpu_s']:,.0f} s "
                     f"workers' CPU, load {p['load_average']:.1f})" for seed, p in plans.items())


def physics_share(data: dict) -> str:
    """The speed section's breakdown: stepSimulation's share of the search's CPU (this tree)."""
    b = get(data, "breakdown/new")
    return f"{b['step_cpu_s'] / b['cpu_s']:.3f} ({b['step_cpu_s']:.1f} of {b['cpu_s']:.1f} s CPU, {b['evaluations']:,} simulations)"


def scaling_ratio(data: dict) -> float:
    """The speed section's 2 ÷ 1 workers of this tree (search wall times)."""
    return get(data, "scaling/workers_1/search_s") / get(data, "scaling/workers_2/search_s")


def beam_scaling(data: dict) -> str:
    """2 ÷ 1 workers with the loads and the bound the task split gives."""
    try:
        before = f"; {get(data, 'breakdown/old/granularity_bound_2'):.2f} for the --baseline tree"
    except Missing:
        before = ""
    return (f"{scaling_ratio(data):.2f} of wall time at load {get(data, 'scaling/workers_1/load_average'):.1f} / "
            f"{get(data, 'scaling/workers_2/load_average'):.1f} (on a shared machine a ratio of CPU shares); "
            f"the task split allows {get(data, 'breakdown/new/granularity_bound_2'):.2f}{before}")


def node_over_bare(data: dict) -> str:
    """The graph_speed section's node ÷ bare CPU per tick and the node's CPU-time RTF, flat and rubble."""
    ticks = {t: get(data, f"tick/new_{t}") for t in ("flat", "rubble")}
    return "; ".join(f"{t} {r['node_cpu_us_per_tick'] / r['bare_cpu_us_per_tick']:.2f} "
                     f"({r['node_cpu_us_per_tick'] - r['bare_cpu_us_per_tick']:+.0f} µs; node {r['node_rtf_cpu']:.1f}× "
                     f"real time of CPU, bare {r['bare_rtf_cpu']:.1f}×)" for t, r in ticks.items())


def recording_overhead(data: dict) -> str:
    """The bag section's recording overhead: throughput, the sim's CPU per tick, the recorder's own share."""
    o = get(data, "overhead")
    return (f"{o['overhead_percent']:+.1f} % of its ticks per second (sim CPU per tick {o['sim_cpu_us_per_tick_without']:,.0f}"
            f" → {o['sim_cpu_us_per_tick_with']:,.0f} µs; the recorder {statistics.median(o['recorder_cpu_percent']):.1f} % "
            f"of a core for {statistics.median(o['recorded_msgs_per_s']):,.0f} messages/s)")


PERF, RES = "docs/performance.md", "docs/results.md"
# superseded sections, moved with their session (docs/history/)
H21, H22, H16 = "docs/history/2026-12-21-results.md", "docs/history/2026-12-22-results.md", "docs/history/2026-12-16-results.md"
# the performance goals table shows issue 13's runs on an idle machine (22 Dec); the side-by-side old/new runs stay in "speed", "graph_speed"
SPEED, GRAPH_SPEED = "speed_idle", "graph_speed_idle"
# every scoreboard section (bench/learning.py) reads the same way: each row label's mean y_min, and its ratio to random
def scoreboard_cell(data: dict, base: str = "beam-random") -> str:
    """Every row's mean y_min, and its ratio to the `base` row's mean on the same fields (a row run on fewer
    fields, the unranked tiered search, is compared on its own fields and says how many)."""
    rows = get(data, "rows")
    y = {label: {f: v["y_min"] for f, v in entry.items() if isinstance(v, dict) and "y_min" in v}
         for label, entry in rows.items()}
    y = {label: per for label, per in y.items() if per}
    if not y:
        raise Missing("rows")
    fields = set().union(*(per.keys() for per in y.values()))
    parts = []
    for label, per in y.items():
        text = f"{label}: {mean(list(per.values())):.3f} m" + ("" if per.keys() == fields else f" ({len(per)} field{'s' if len(per) != 1 else ''})")
        common = [f for f in per if f in y.get(base, {})]
        if label != base and common:
            ratio = mean([per[f] for f in common]) / mean([y[base][f] for f in common])
            text += f" ({ratio:.2f} × {base}" + ("" if len(common) == len(fields) else " on the same fields") + ")"
        parts.append(text)
    return fmt("fields {f}, d = {d}: ", f="fields", d="depth")(data) + "; ".join(parts)


SCOREBOARD_CELL = scoreboard_cell


def _scoreboard_means(data: dict) -> dict[str, float]:
    rows = get(data, "rows")
    return {label: mean([v["y_min"] for v in entry.values() if isinstance(v, dict) and "y_min" in v])
            for label, entry in rows.items()}


def scoreboard_met(data: dict, label: str) -> bool:
    """The scoreboard goal: `label`'s mean y_min ≥ 2 × beam-random's and ≥ 1.5 × the best gait direction's."""
    means = _scoreboard_means(data)
    try:
        ours, random, gait = means[label], means["beam-random"], means["gait (best direction)"]
    except KeyError as exc:
        raise Missing(f"rows/{exc.args[0]}") from None
    return ours >= 2 * random and ours >= 1.5 * gait


def rank_met(data: dict, label: str, prior: str) -> bool:
    """The rank goal: `label`'s top 5 ≥ 0.80 and ≥ the state-blind prior's + 0.05."""
    rows = get(data, "rows")        # (labels hold "/": not key paths)
    try:
        ours, base = rows[label]["top_5"], rows[prior]["top_5"]
    except (KeyError, TypeError):
        raise Missing(f"rows/{label}|{prior}: top_5") from None
    return ours >= 0.80 and ours >= base + 0.05


def own_states_rank_met(data: dict, label: str) -> bool:
    """Issue 30's goal: the best action in `label`'s top 5 at >= 65 % of the states its own beam visits."""
    try:
        return get(data, "rows")[label]["top_5"] >= 0.65
    except (KeyError, TypeError):
        raise Missing(f"rows/{label}: top_5") from None


SHIPPED_RANK_MODEL = "beam-SVM shipped, rank, configured physics (models/default.npz)"
TIERED = "tiered d_tier 2, unranked"


def per_simulation(data: dict) -> dict[str, tuple[float, float]]:
    """Each search row's (mean y_min, mean simulations) on the fields the unranked tiered search ran."""
    rows = get(data, "rows")
    if TIERED not in rows:
        raise Missing(f"rows/{TIERED}")
    fields = list(rows[TIERED])
    return {label: (mean([entry[f]["y_min"] for f in fields]), mean([entry[f]["evaluations"] for f in fields]))
            for label, entry in rows.items() if all(f in entry for f in fields) and not label.startswith("gait")}


def per_simulation_cell(data: dict) -> str:
    """Every beam row beside the unranked tiered search: its share of the tiered distance, and how many times
    fewer simulations it used."""
    means = per_simulation(data)
    y_t, n_t = means[TIERED]
    parts = [f"{TIERED}: {y_t:.3f} m, {n_t:,.0f} simulations"]
    parts += [f"{label}: {y:.3f} m = {y / y_t:.0%} of it with {n_t / n:.1f} × fewer simulations ({n:,.0f})"
              for label, (y, n) in means.items() if label != TIERED]
    return fmt("fields {f}, d = {d}: ", f="fields", d="depth")(data) + "; ".join(parts)


def per_simulation_met(data: dict, label: str) -> bool:
    """The goal: `label` ≥ 95 % of the unranked tiered (d_tier 2) distance with ≥ 10 × fewer simulations."""
    means = per_simulation(data)
    (y, n), (y_t, n_t) = means[label], means[TIERED]
    return y >= 0.95 * y_t and n_t >= 10 * n


def against_tiered(labels: tuple[str, ...]) -> tuple[Measure, Callable[[dict], bool]]:
    """(cell, met) of beam rows beside the unranked tiered search of another section on the same fields
    (data["also"]: the tiered search is deterministic, so its distance there is its distance here): each
    label's share of the tiered distance and how many times fewer simulations it used, on the tiered fields.
    met: one of the labels (each a learned beam) ≥ 95 % of the tiered distance with ≥ 10 × fewer simulations."""
    def means(data: dict) -> dict[str, tuple[float, float]]:
        tiered = get(data, "also/rows")
        if TIERED not in tiered:
            raise Missing(f"also/rows/{TIERED}")
        rows = {**{lb: e for lb, e in get(data, "rows").items() if lb in labels}, TIERED: tiered[TIERED]}
        found = per_simulation({"rows": rows})   # (it leaves out a row that misses a tiered field)
        missing = [lb for lb in labels if lb not in found]
        if missing:
            raise Missing(f"rows/{missing[0]} on fields {', '.join(tiered[TIERED])}")
        return found

    def measure(data: dict) -> str:
        m = means(data)
        y_t, n_t = m[TIERED]
        parts = [f"{TIERED} (its own run): {y_t:.3f} m, {n_t:,.0f} simulations"]
        parts += [f"{lb}: {m[lb][0]:.3f} m = {m[lb][0] / y_t:.0%} of it with {n_t / m[lb][1]:.1f} × fewer simulations "
                  f"({m[lb][1]:,.0f})" for lb in labels]
        return f"fields {', '.join(get(data, 'also/rows')[TIERED])}, d = {get(data, 'depth')}: " + "; ".join(parts)

    def met(data: dict) -> bool:
        m = means(data)
        y_t, n_t = m[TIERED]
        return any(m[lb][0] >= 0.95 * y_t and n_t >= 10 * m[lb][1] for lb in labels)
    return measure, met


def with_rows_of_also(measure: Callable[[dict], Any], labels: tuple[str, ...]) -> Callable[[dict], Any]:
    """`measure` over the section's rows and the rows `labels` of the section in data["also"], run earlier on the
    same fields (a beam plan is deterministic: the validation runs reproduce every earlier row to the millimetre
    and the simulation), so that a new model's rows are read beside the baselines without re-running them."""
    def merged(data: dict) -> Any:
        rows, also = get(data, "rows"), get(data, "also/rows")
        missing = [lb for lb in labels if lb not in also]
        if missing:
            raise Missing(f"also/rows/{missing[0]}")
        fields = {str(f) for f in get(data, "fields")}
        if any(set(f for f in also[lb] if isinstance(also[lb][f], dict)) != fields for lb in labels):
            raise Missing(f"also/rows on the fields {', '.join(sorted(fields))}")
        return measure({**data, "rows": {**rows, **{lb: also[lb] for lb in labels}}})
    return merged


def cheaper_beams(base: str, cheaper: tuple[str, ...]) -> tuple[Measure, Callable[[dict], bool]]:
    """(cell, met) of cheaper beams beside `base` on the same fields: each one's share of base's mean distance and
    of its mean simulations. met: one reaches base's distance with at most half its simulations."""
    def means(data: dict) -> dict[str, tuple[float, float]]:
        rows = get(data, "rows")
        missing = [lb for lb in (base, *cheaper) if lb not in rows]
        if missing:
            raise Missing(f"rows/{missing[0]}")
        fields = [f for f in rows[base] if isinstance(rows[base][f], dict)]
        return {lb: (mean([rows[lb][f]["y_min"] for f in fields]), mean([rows[lb][f]["evaluations"] for f in fields]))
                for lb in (base, *cheaper)}

    def measure(data: dict) -> str:
        m = means(data)
        y0, n0 = m[base]
        return fmt("fields {f}, d = {d}: ", f="fields", d="depth")(data) + f"{base}: {y0:.3f} m, {n0:,.0f} simulations; " + \
            "; ".join(f"{lb}: {m[lb][0]:.3f} m ({m[lb][0] / y0:.0%}) with {m[lb][1]:,.0f} ({m[lb][1] / n0:.0%})" for lb in cheaper)

    def met(data: dict) -> bool:
        m = means(data)
        y0, n0 = m[base]
        return any(m[lb][0] >= y0 and m[lb][1] <= 0.5 * n0 for lb in cheaper)
    return measure, met


TIERED_GOAL = "goal: beam-SVM ≥ 95 % of the tiered distance with ≥ 10 × fewer simulations"
CHEAPER_GOAL = "goal: the shipped beam's distance with ≤ 50 % of its simulations"


def label_noise_cell(data: dict) -> str:
    """Per terrain (bench/label_noise.py): how often one draw's best action is in another draw's top 5, in the
    top 5 of the other draws pooled, and in each model's top 5 at the same states."""
    states = get(data, "states")
    parts = []
    for terrain in sorted({s["terrain"] for s in states}):
        group = [s for s in states if s["terrain"] == terrain]
        share = lambda key: mean([s[key] for s in group])  # noqa: E731
        models = [k for k in group[0] if k.startswith("model:")]
        parts.append(f"{terrain} ({len(group)} states): in another draw's top 5 {share('best_in_other_top5'):.2f}, "
                     f"in the other draws' pooled top 5 {share('best_in_pooled_top5'):.2f} (the same best action "
                     f"{share('best_same'):.2f}); " + ", ".join(f"{k[len('model:'):]} {share(k):.2f}" for k in models))
    return "; ".join(parts)


def validation_row(label: str, section: str, doc: str | None = None, table: str = "earlier") -> Row:
    """A row of a validation scoreboard (for choosing a model or a search rule, not for the report); `doc`: the
    page its section is in (default: the history page of its session)."""
    doc = doc or (H22 if section == "scoreboard_validation_stall" else H21)
    return Row(label, section, doc, SCOREBOARD_CELL, "for choosing, not for the report", reward=True, table=table)


SHIPPED_RANK = "beam-SVM rank, configured physics (models/rank_configured.npz)"   # round 0: models/default.npz on 24 Dec until round 1
BEAM5 = "beam-SVM, beam 5 (models/default.npz)"   # (round 0 when it was measured)
# the model of aggregation round 1 (issue 30): models/default.npz since 24 Dec, and the beams cheaper than its beam 5
ROUND1 = "beam-SVM rank, rounds 0+1 (models/rank_round1.npz)"
ROUND0 = "beam-SVM rank, round 0 (models/rank_configured.npz, shipped until 24 Dec)"
ROUND1_CHEAPER = ("beam-SVM rank, rounds 0+1, leaf 2 (models/rank_round1.npz)",
                  "beam-SVM rank, rounds 0+1, beam 3 (models/rank_round1.npz)")
ROUND1_OWN = "rounds 0+1 (models/rank_round1.npz, shipped as models/default.npz)"
# the model of aggregation round 2 (not shipped: validation tied it with round 1) and its cheaper beams
ROUND2 = "beam-SVM rank, rounds 0+1+2 (models/rank_round2.npz)"
ROUND2_CHEAPER = ("beam-SVM rank, rounds 0+1+2, leaf 2 (models/rank_round2.npz)",
                  "beam-SVM rank, rounds 0+1+2, leaf 1 (models/rank_round2.npz)",
                  "beam-SVM rank, rounds 0+1+2, beam 3 (models/rank_round2.npz)")
# the rows of scoreboard_round1 (the same held-out fields) the round-2 scoreboards are read beside
ROUND1_BASELINES = (ROUND1, ROUND0, "beam-random", "gait (best direction)")
ISSUE30_GOAL = "issue 30: beam-SVM ≥ 1.6 × beam-random and ≥ 1.5 × the best gait direction (the paper's figure: 2 ×)"


def random_ratio_met(data: dict, label: str, ratio: float = 1.6) -> bool:
    """Issue 30's scoreboard goal: `label`'s mean y_min ≥ `ratio` × beam-random's and ≥ 1.5 × the best gait's."""
    means = _scoreboard_means(data)
    try:
        ours, random, gait = means[label], means["beam-random"], means["gait (best direction)"]
    except KeyError as exc:
        raise Missing(f"rows/{exc.args[0]}") from None
    return ours >= ratio * random and ours >= 1.5 * gait


ROUND1_TIERED = against_tiered((ROUND1, *ROUND1_CHEAPER))
ROUND1_CHEAPER_CELL = cheaper_beams(ROUND0, ROUND1_CHEAPER)
ROUND2_TIERED = against_tiered((ROUND2, *ROUND2_CHEAPER))
ROUND2_CHEAPER_CELL = tuple(with_rows_of_also(f, (ROUND0,)) for f in cheaper_beams(ROUND0, ROUND2_CHEAPER))
ROUND2_AGAINST_ROUND1 = tuple(with_rows_of_also(f, (ROUND1,)) for f in cheaper_beams(ROUND1, ROUND2_CHEAPER))
ROUND2_SCOREBOARD = with_rows_of_also(SCOREBOARD_CELL, ROUND1_BASELINES)
ROUND2_RANDOM_MET = with_rows_of_also(lambda d: random_ratio_met(d, ROUND2), ROUND1_BASELINES)
ROUND2_WHAT = ("beam search on held-out fields, the model of aggregation round 2 (kind rank, data rounds 0 + 1 + 2 and "
               "round 0 of rubble_long: the round-1 model's own beam on 6 more training fields of both boards; not "
               "shipped, models/rank_round2.npz) beside cheaper beams of it; the round-1, round-0, random and gait rows "
               "are those of the round-1 scoreboard on the same fields (deterministic, not re-run): mean y_min")

ROWS: list[Row] = [
    Row("beam search on held-out fields, the model of aggregation round 1 (kind rank, its data rounds 0 + 1: the "
        "round-0 model's own beam on 6 training fields of both boards; shipped as models/default.npz on 24 Dec) "
        "beside cheaper beams of it, the round-0 model it replaced and the random ranker: mean y_min",
        "scoreboard_round1", RES, SCOREBOARD_CELL, ISSUE30_GOAL, reward=True,
        met=lambda d: random_ratio_met(d, ROUND1)),
    Row("the same on the board where the state matters (rubble_long: rocks all the way, issue 30)",
        "scoreboard_round1_long", RES, SCOREBOARD_CELL, ISSUE30_GOAL, reward=True,
        met=lambda d: random_ratio_met(d, ROUND1)),
    Row("the same on rubble_long on 5 held-out fields like rubble's (run on 25 Dec's machine, whose numpy kernels "
        "round differently: docs/results.md, Reproducing a record)",
        "scoreboard_round1_long5", RES, SCOREBOARD_CELL, ISSUE30_GOAL, reward=True,
        met=lambda d: random_ratio_met(d, ROUND1)),
    Row("distance per simulation, rubble: the round-1 model's beams beside the unranked tiered search (d_tier 2) on "
        "the same held-out fields, the tiered search from its own run (deterministic)",
        "scoreboard_round1", RES, ROUND1_TIERED[0], TIERED_GOAL, reward=True,
        met=ROUND1_TIERED[1], also="scoreboard_per_simulation_rubble"),
    Row("the same on rubble_long", "scoreboard_round1_long", RES, ROUND1_TIERED[0], TIERED_GOAL, reward=True,
        met=ROUND1_TIERED[1], also="scoreboard_per_simulation_rubble_long"),
    Row("the same on rubble_long on 5 held-out fields, the tiered search and the beam side by side (run on 25 Dec's "
        "machine, whose numpy kernels round differently: docs/results.md, Reproducing a record)",
        "scoreboard_round1_tiered_long5", RES, per_simulation_cell, TIERED_GOAL, reward=True,
        met=lambda d: per_simulation_met(d, ROUND1)),
    Row("a cheaper learned beam (the round-1 model at leaf 2, or beam 3) beside the beam 5 shipped until round 1 "
        "(the round-0 model), rubble: distance and simulations as shares of it",
        "scoreboard_round1", RES, ROUND1_CHEAPER_CELL[0],
        CHEAPER_GOAL, reward=True, met=ROUND1_CHEAPER_CELL[1]),
    Row("the same on rubble_long", "scoreboard_round1_long", RES, ROUND1_CHEAPER_CELL[0],
        CHEAPER_GOAL, reward=True, met=ROUND1_CHEAPER_CELL[1]),
    Row("best action in the learned top 5 at the states the round-1 model's own beam visits (held-out fields 9005, "
        "9006, d = 60 paths, every 6th state and its children expanded, tier value of d_tier 2)",
        "rank_round1", RES, per_label("rows", lambda e: e.get("top_5"), "{:.2f}"),
        "goal: ≥ 0.65 (issue 30)", reward=True, met=lambda d: own_states_rank_met(d, ROUND1_OWN)),
    validation_row("validation fields (training seeds no data round used): the choice of aggregation round 1, "
                   "rubble",
                   "scoreboard_validation_round1", RES, table=""),
    validation_row("the same choice on rubble_long", "scoreboard_validation_round1_long", RES, table=""),
    validation_row("validation fields: round 1 with and without d_tier 3 labels (2 more fields' beam states, every 3rd "
                   "one labelled by a wide beam 3 deep: every action, the model's 5 below), rubble",
                   "scoreboard_validation_round1_t3", RES, table=""),
    Row(ROUND2_WHAT, "scoreboard_round2", RES, ROUND2_SCOREBOARD, ISSUE30_GOAL, reward=True, met=ROUND2_RANDOM_MET,
        also="scoreboard_round1"),
    Row("the same on rubble_long (round 2)", "scoreboard_round2_long", RES, ROUND2_SCOREBOARD, ISSUE30_GOAL, reward=True,
        met=ROUND2_RANDOM_MET, also="scoreboard_round1_long"),
    Row("distance per simulation, rubble: the round-2 model's beams beside the unranked tiered search (d_tier 2) on "
        "the same held-out fields, the tiered search from its own run (deterministic)",
        "scoreboard_round2", RES, ROUND2_TIERED[0], TIERED_GOAL, reward=True,
        met=ROUND2_TIERED[1], also="scoreboard_per_simulation_rubble"),
    Row("the same on rubble_long (round 2)", "scoreboard_round2_long", RES, ROUND2_TIERED[0], TIERED_GOAL, reward=True,
        met=ROUND2_TIERED[1], also="scoreboard_per_simulation_rubble_long"),
    Row("cheaper learned beams of the round-2 model (leaf 2, leaf 1, beam 3) beside the beam 5 shipped until round 1 "
        "(the round-0 model, its row of the round-1 scoreboard), rubble: distance and simulations as shares of it",
        "scoreboard_round2", RES, ROUND2_CHEAPER_CELL[0], CHEAPER_GOAL, reward=True,
        met=ROUND2_CHEAPER_CELL[1], also="scoreboard_round1"),
    Row("the same on rubble_long (round 2)", "scoreboard_round2_long", RES, ROUND2_CHEAPER_CELL[0], CHEAPER_GOAL,
        reward=True, met=ROUND2_CHEAPER_CELL[1], also="scoreboard_round1_long"),
    Row("the same cheaper beams beside the beam 5 shipped now (the round-1 model), rubble", "scoreboard_round2", RES,
        ROUND2_AGAINST_ROUND1[0], CHEAPER_GOAL, reward=True, met=ROUND2_AGAINST_ROUND1[1], also="scoreboard_round1"),
    Row("the same on rubble_long (round 2 beside round 1)", "scoreboard_round2_long", RES, ROUND2_AGAINST_ROUND1[0],
        CHEAPER_GOAL, reward=True, met=ROUND2_AGAINST_ROUND1[1], also="scoreboard_round1_long"),
    Row("best action in the learned top 5 at the states the shipped (round-1) model's beam visits, the round-2 "
        "model beside it (the nodes of the round-1 rank analysis above)",
        "rank_round2_at_round1_states", RES, per_label("rows", lambda e: e.get("top_5"), "{:.2f}"),
        "for comparing two models on the same states (issue 30's goal, ≥ 0.65, is at a model's own beam's states)",
        reward=True),
    Row("the ceiling of that goal: the same state's 35 labels (tier values, d_tier 2) drawn again after a change "
        "of almost nothing (reset to its own pose, the base moved by ±1 nm: features equal to 1e-9), at states of "
        "round 1's own beam on training fields; how often one draw's best action is in another's top 5 bounds any "
        "ranker of the state",
        "label_noise", RES, label_noise_cell,
        "issue 30's goal: ≥ 0.65 at the beam's states (this row: how far any ranker of the state can get)",
        reward=True),
    validation_row("validation fields (training seeds no data round used): the choice of aggregation round 2, "
                   "rubble",
                   "scoreboard_validation_round2_rubble", RES, table=""),
    validation_row("the same choice on rubble_long", "scoreboard_validation_round2_long", RES, table=""),
    validation_row("the same choice on 4 more validation fields (run after the held-out rows above), rubble",
                   "scoreboard_validation_round2_more", RES, table=""),
    validation_row("the same on rubble_long", "scoreboard_validation_round2_more_long", RES, table=""),
    validation_row("validation fields: round 1 and round 2 at leaf 2 (a tier's last level keeps 2 children a node), "
                   "rubble",
                   "scoreboard_validation_round2_leaf2", RES, table=""),
    validation_row("the same on rubble_long", "scoreboard_validation_round2_leaf2_long", RES, table=""),
    validation_row("validation field 1192: round 1 at leaf 2 with the backtrack fallback (a tier pruned everywhere as "
                   "backtracking searched again without that rule); its plan above had ended after 12 of 60 actions "
                   "at 1.133 m", "scoreboard_backtrack_fallback_1192", RES, table=""),
    validation_row("validation fields: rounds 0+1 with the terrain ahead (extended_terrain, the data collected again), "
                   "rubble; round 1 went 6.495 m on these fields", "scoreboard_validation_terrain_round1", RES, table=""),
    validation_row("the same on rubble_long; round 1 went 5.386 m", "scoreboard_validation_terrain_round1_long", RES,
                   table=""),
    validation_row("validation fields: rounds 0+1 fit by the listwise loss (ListNet per node, temperature 0.05, C 0.3) "
                   "instead of the pairwise ranking SVM, rubble; round 1 went 6.495 m", "scoreboard_validation_listwise_round1",
                   RES, table=""),
    validation_row("the same on rubble_long; round 1 went 5.386 m", "scoreboard_validation_listwise_round1_long", RES,
                   table=""),
    validation_row("validation fields: aggregation round 3 (the round-2 beam's states on 6 more fields), all of rounds 0-3 "
                   "fit pairwise as before, rubble; round 1 went 6.495 m", "scoreboard_validation_round3", RES, table=""),
    validation_row("the same on rubble_long; round 1 went 5.386 m", "scoreboard_validation_round3_long", RES, table=""),
    validation_row("validation fields: rounds 0-3 fit by the listwise loss, rubble; round 1 went 6.495 m",
                   "scoreboard_validation_listwise_round3", RES, table=""),
    validation_row("the same on rubble_long; round 1 went 5.386 m", "scoreboard_validation_listwise_round3_long", RES,
                   table=""),
    validation_row("validation fields, rubble: round 1, the listwise fit of its data and their even blend side by side "
                   "(the section splits each plan at the rocks' end: the two are ahead on the rocks, behind past them)",
                   "scoreboard_validation_split", RES, table=""),
    validation_row("validation fields: rounds 0+1 pairwise and listwise blended (`snake blend`, shares 0.5 / 0.5), "
                   "rubble; round 1 went 6.495 m", "scoreboard_validation_blend50", RES, table=""),
    validation_row("the same on rubble_long; round 1 went 5.386 m", "scoreboard_validation_blend50_long", RES, table=""),
    validation_row("validation fields: the blend nearer round 1 (shares 0.75 / 0.25), rubble; round 1 went 6.495 m",
                   "scoreboard_validation_blend25", RES, table=""),
    validation_row("the same on rubble_long; round 1 went 5.386 m", "scoreboard_validation_blend25_long", RES, table=""),
    validation_row("validation fields: round 1 with a narrower last level (leaf 4, leaf 3 of beam 5), rubble; round 1 "
                   "went 6.477 m with 3,598 simulations a plan on the same machine (the next rows)",
                   "scoreboard_validation_round1_leaf43", RES, table=""),
    validation_row("the same on rubble_long; round 1 went 5.443 m with 3,746", "scoreboard_validation_round1_leaf43_long",
                   RES, table=""),
    validation_row("validation fields: round 1 (beam 5) on 25 Dec's machine (numpy's AVX-512 kernels), rubble; 6.495 m "
                   "on 24 Dec's (AVX2)", "scoreboard_validation_round1_beam5_today", RES, table=""),
    validation_row("the same on rubble_long; 5.386 m on 24 Dec's", "scoreboard_validation_round1_beam5_today_long", RES,
                   table=""),
    validation_row("validation fields: rounds 0+1 collected again with labels six actions deep (round 1's beam on 10 "
                   "more fields, each action at every 2nd state followed by round 1's greedy choice for 5 more), "
                   "rubble; round 1 went 6.477 m on this machine", "scoreboard_validation_deep", RES, table=""),
    validation_row("the same on rubble_long; round 1 went 5.443 m", "scoreboard_validation_deep_long", RES, table=""),
    validation_row("validation fields: rounds 0+1 collected again, without the deep labels (the same data's "
                   "baseline), rubble", "scoreboard_validation_r01_again", RES, table=""),
    validation_row("validation fields: the recipe of round 1 (round 0's beam, d_tier 2 labels, 3 + 3 fields) collected on "
                   "two more sets of training fields, two more models of the same size, rubble; round 1 went 6.477 m, "
                   "its recipe collected again 6.087 m", "scoreboard_validation_r01_bc", RES, table=""),
    validation_row("the same on rubble_long, beside round 1 collected again; round 1 went 5.443 m",
                   "scoreboard_validation_r01_abc_long", RES, table=""),
    Row("beam search on held-out fields, the physics as configured, the model of data round 0 (kind rank, "
        "models/default.npz on 24 Dec until round 1, now models/rank_configured.npz) beside the model it replaced",
        "scoreboard_rank_configured", RES, SCOREBOARD_CELL,
        "goal: beam-SVM ≥ 2 × beam-random and ≥ 1.5 × the best gait direction", reward=True,
        met=lambda d: scoreboard_met(d, SHIPPED_RANK), table="earlier"),
    Row("the same on the board where the state matters (rubble_long: rocks all the way, issue 30)",
        "scoreboard_rank_configured_long", RES, SCOREBOARD_CELL,
        "goal: beam-SVM ≥ 2 × beam-random and ≥ 1.5 × the best gait direction", reward=True,
        met=lambda d: scoreboard_met(d, SHIPPED_RANK), table="earlier"),
    Row("distance per simulation, rubble_long (rocks all the way): the round-0 model's beam (beam 5, and a cheaper "
        "beam 3; models/default.npz when measured) beside the unranked tiered search, d = 60, held-out fields",
        "scoreboard_per_simulation_rubble_long", RES, per_simulation_cell,
        TIERED_GOAL, reward=True,
        met=lambda d: per_simulation_met(d, BEAM5), table="earlier"),
    Row("the same on rubble", "scoreboard_per_simulation_rubble", RES, per_simulation_cell,
        TIERED_GOAL, reward=True,
        met=lambda d: per_simulation_met(d, BEAM5), table="earlier"),
    Row("best action in the learned top 5 at the states the round-0 model's own beam visits (held-out fields 9005, "
        "9006, d = 60 paths, every 6th state and its children expanded, tier value of d_tier 2)",
        "rank_planner_configured", RES, per_label("rows", lambda e: e.get("top_5"), "{:.2f}"),
        "goal: ≥ 0.65 (issue 30)", reward=True, met=lambda d: own_states_rank_met(d, SHIPPED_RANK_MODEL),
        table="earlier"),
    Row("validation fields (training seeds no data round used): the choice of the round-0 model, rubble",
        "scoreboard_validation_configured", RES, SCOREBOARD_CELL, "for choosing, not for the report", reward=True,
        table="earlier"),
    Row("the same choice on rubble_long", "scoreboard_validation_configured_long", RES, SCOREBOARD_CELL,
        "for choosing, not for the report", reward=True, table="earlier"),
    Row("beam search on held-out fields, the physics as configured (issue 31), the model trained on the old physics "
        "(models/default.npz until 24 Dec, now models/regress_old_physics.npz)",
        "scoreboard_physics_fixed", RES, SCOREBOARD_CELL,
        "goal: beam-SVM ≥ 2 × beam-random and ≥ 1.5 × the best gait direction", reward=True, table="earlier"),
    Row("the same fields and rankers on the physics as it ran before issue 31 (9 of 10 bodies at PyBullet's "
        "default friction, no anchors; the code of 5289a55)", "scoreboard_physics_old", RES, SCOREBOARD_CELL,
        "side by side with the first row of today's goals", reward=True, table="earlier"),
    Row("beam search on held-out fields before issue 31 (the scoreboard of 22 Dec: 9 of 10 bodies at PyBullet's "
        "default friction)", "scoreboard", H22, SCOREBOARD_CELL,
        "goal: beam-SVM ≥ 2 × beam-random and ≥ 1.5 × the best gait direction", reward=True, table="earlier"),
    validation_row("validation fields (training seeds no data round used): the choice of the data rounds",
                   "scoreboard_validation_h1"),
    validation_row("the same choice on six more validation fields", "scoreboard_validation_more"),
    validation_row("validation fields: the beam with and without the widening of a stalled tier (stall_root_beam)",
                   "scoreboard_validation_stall"),
    Row("best action in the learned top 5, held-out nodes (tier value), the model shipped until 23 Dec (now "
        "models/regress_old_physics.npz; the old physics) beside the prior; the retrained model: at its own beam's "
        "states, in today's goals",
        "rank", RES,
        per_label("rows", lambda e: e.get("top_5"), "{:.2f}"),
        "goal ≥ 0.80 and ≥ the state-blind prior + 5 points", reward=True,
        met=lambda d: rank_met(d, "beam-SVM model shipped now, rounds 0+1 (models/default.npz)", "state-blind prior (models/prior.npz)"),
        table="earlier"),
    Row("the same, at held-out states the beam of the model shipped until 23 Dec visits (its own d = 60 paths, "
        "every 10th state expanded)",
        "rank_planner", RES,
        per_label("rows", lambda e: e.get("top_5"), "{:.2f}"),
        "(the goal's nodes are the rank row's)", reward=True, table="earlier"),
    Row("offline ablation (hinge reward): top 5 of each change alone and together, held-out nodes", "ablation_hinge",
        H21, per_label("rows", lambda e: e.get("tier_value", {}).get("top_5"), "{:.2f}", top=2,
                       keep=("prior", "paper")),
        "which of the changes helped", command="python bench/ablation.py ... --section ablation_hinge", reward=True,
        table="earlier"),
    Row("ablation: beam plans per model, mean y_min over the ablation's beam fields", "ablation", H16,
        per_label("rows", mean_beam_y_min, "{:.3f} m", ratio_to="random ranker (beam only)"),
        "goal: 2 × random", command="python bench/ablation.py ...", reward=True, table="earlier"),
    Row("raw `stepSimulation`, one snake; a whole atomic action through `World.run_action`", "physics", PERF,
        fmt("{t0} / {t1}: {r0:,.0f} / {r1:,.0f} steps/s; an atomic action ({n} steps) {a0:.1f} / {a1:.1f} ms",
            t0="worlds/0/terrain", t1="worlds/1/terrain", r0="worlds/0/raw_steps_per_s",
            r1="worlds/1/raw_steps_per_s", n="worlds/0/steps_per_action", a0="worlds/0/action_wall_ms",
            a1="worlds/1/action_wall_ms"),
        "—", command="python bench/physics.py"),
    Row("exhaustive d = 3 on rubble, all cores", "search", PERF,
        fmt("{s:,.0f} s, {n:,} simulations on {w} workers", s="d3/wall_time_s", n="d3/evaluations", w="d3/workers"),
        "paper: \"could not expand past d ≈ 3\"; goal ≤ 300 s", command="python bench/search.py",
        met=lambda d: get(d, "d3/wall_time_s") <= 300),
    Row("search steps/s ÷ raw physics rate, 1 worker", "search", PERF,
        fmt("{a:.2f}", a="parallel/ratio_a"), "goal ≥ 0.9", command="python bench/search.py",
        met=lambda d: get(d, "parallel/ratio_a") >= 0.9),
    Row("search, 2 workers ÷ 1 worker", "search", PERF,
        fmt("{local:.2f} local pool, {ray:.2f} Ray", local="parallel/ratio_b_local", ray="parallel/ratio_b_ray"),
        "goal ≥ 1.8 local, ≥ 1.6 Ray", command="python bench/search.py",
        met=lambda d: get(d, "parallel/ratio_b_local") >= 1.8 and get(d, "parallel/ratio_b_ray") >= 1.6),
    Row("tiered greedy d = 6 (d_tier 2) vs CMU sidewinding gait, same simulated time: y_min", "search", PERF,
        fmt("flat {ft:+.3f} m vs {fg:+.3f} m; rubble {rt:+.3f} m vs {rg:+.3f} m",
            ft="lateral/flat_0/tiered/y_min", fg="lateral/flat_0/gait/y_min",
            rt="lateral/rubble_1/tiered/y_min", rg="lateral/rubble_1/gait/y_min"),
        "—", command="python bench/search.py", reward=True),
    Row("predicted vs executed reward, a d = 60 plan through the graph", "graph", PERF,
        fmt("{ol:.2%} open loop, {rh:.2%} receding horizon (executed y_min {oy:.3f} / {ry:.3f} m)",
            ol="open_loop/relative_error", rh="receding_horizon/relative_error",
            oy="open_loop/final_y_min_m", ry="receding_horizon/final_y_min_m"),
        "goal within 5 %, of a plan that moves the snake", command="python bench/graph.py", met=fidelity_met),
    Row("sim node free-running with everything published (real-time factor)", "graph", PERF,
        fmt("flat {f:.1f}×, rubble {r:.1f}× (the bare core beside it: {cf:.1f}× / {cr:.1f}×)",
            f="free_running_flat/rtf", r="free_running_rubble/rtf",
            cf="free_running_flat/core_rtf", cr="free_running_rubble/core_rtf"),
        "goal ≥ 20×", command="python bench/graph.py",
        met=lambda d: min(get(d, "free_running_flat/rtf"), get(d, "free_running_rubble/rtf")) >= 20),
    Row("d = 60 beam-5 SVM plan on held-out fields, 2 workers: search wall time", SPEED, PERF,
        plan_walls, "goal ≤ 30 s",
        met=lambda d: max(v["search_s"] for k, v in get(d, "plans").items() if k.startswith("new_")) <= 30),
    Row("beam search (beam 5, d = 12, SVM ranker), in process: stepSimulation's share of the search's CPU", SPEED, PERF,
        physics_share, "goal ≥ 0.9", met=lambda d: get(d, "breakdown/new/step_cpu_s") / get(d, "breakdown/new/cpu_s") >= 0.9),
    Row("beam search (beam 5, d = 12, SVM), 2 workers ÷ 1 worker, local pool", SPEED, PERF,
        beam_scaling, "goal ≥ 1.8", met=lambda d: scaling_ratio(d) >= 1.8),
    Row("sim node's own CPU per tick (everything published) ÷ the bare World.tick, snake at rest", GRAPH_SPEED, PERF,
        node_over_bare, "goal: little more than the bare loop; ≥ 20× real time",
        met=lambda d: min(get(d, f"tick/new_{t}/node_rtf_cpu") for t in ("flat", "rubble")) >= 20),
    Row("recording overhead: the free-running sim node's throughput with `snake record` on every topic", "bag", PERF,
        recording_overhead,
        "goal ≤ 5 %", command="python bench/bag.py", met=lambda d: get(d, "overhead/overhead_percent") <= 5),
    Row("replay timing error (median), bag `paced`", "bag", PERF,
        fmt("{send:.3f} ms at the player, {spacing:.2f} ms spacing at a subscriber",
            send="replay/0/send_error_median_ms", spacing="replay/0/spacing_error_median_ms"),
        "goal ≤ 1 ms", command="python bench/bag.py",
        met=lambda d: max(get(d, "replay/0/send_error_median_ms"), get(d, "replay/0/spacing_error_median_ms")) <= 1),
]


def github_anchor(heading: str, seen: dict[str, int]) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens, -1, -2 for repeats."""
    slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
    count = seen.get(slug, 0)
    seen[slug] = count + 1
    return f"{slug}-{count}" if count else slug


@dataclass(frozen=True)
class Section:
    """A benchmark section of a doc: its heading, its link anchor and its "Measured on" line."""

    heading: str
    anchor: str
    measured_on: str | None       # "2026-12-16 14:58 UTC, commit 48a9968"


def find_section(doc_text: str, name: str) -> Section | None:
    """The heading, anchor and "Measured on" stamp of the <!-- bench:name --> block of a docs file."""
    seen: dict[str, int] = {}
    inside = False
    found: Section | None = None
    for line in doc_text.splitlines():
        if line.startswith("#"):
            text = line.lstrip("#").strip()
            anchor = github_anchor(text, seen)
            if inside and found is None:
                found = Section(text, anchor, None)
        elif line.strip() in (f"<!-- bench:{name} -->", f"<!-- history:bench:{name} -->"):
            inside = True
        elif line.strip() in (f"<!-- /bench:{name} -->", f"<!-- /history:bench:{name} -->"):
            break
        elif inside and found and (m := re.search(r"(\d{4}-\d\d-\d\d \d\d:\d\d) UTC, commit (\w+)", line)):
            found = Section(found.heading, found.anchor, f"{m.group(1)} UTC, commit {m.group(2)}")
    return found


def heading_command(heading: str) -> str | None:
    """The `bench/...` command a section's heading names, if it names one."""
    m = re.search(r"`((?:python )?bench/[^`]+)`", heading)
    return None if m is None else (m.group(1) if m.group(1).startswith("python ") else "python " + m.group(1))


def cell(text: str) -> str:
    """Text safe inside a markdown table cell."""
    return text.replace("|", "\\|").replace("\n", " ")


def render(results: Path = RESULTS, repo: Path = REPO, table: str | None = None, at: str = "docs/results.md") -> str:
    """The results table as the data in `results` (bench/results) and the docs under `repo` give it: the rows
    of `table` (None: every row), its links relative to the file `at` (a path in the checkout) it is written in."""
    lines = ["| what | measured | paper / goal | met? | command | record |", "|---|---|---|---|---|---|"]
    for row in ROWS:
        if table is not None and row.where != table:
            continue
        doc_path = repo / row.doc
        section = find_section(doc_path.read_text(), row.section) if doc_path.exists() else None
        path = results / f"{row.section}.json"
        goal, met = row.goal, "—"
        if not path.exists():
            measured = f"{NOT_MEASURED} (no bench/results/{row.section}.json)"
        else:
            data = json.loads(path.read_text())
            try:
                if row.also is not None:
                    other = results / f"{row.also}.json"
                    if not other.exists():
                        raise Missing(f"bench/results/{row.also}.json")
                    data = {**data, "also": json.loads(other.read_text())}
                measured = row.measured(data)
                if row.met is not None:
                    met = "yes" if row.met(data) else "**no**"
            except Missing as missing:
                measured = f"{NOT_MEASURED} (no `{missing}` in bench/results/{row.section}.json)"
        what = row.what
        what += physics_mark(section.measured_on if section else None, row.reward)
        command = row.command or (heading_command(section.heading) if section else None)
        link = os.path.relpath(row.doc, os.path.dirname(at) or ".")
        if section:
            stamp = f" ({section.measured_on})" if section.measured_on else ""
            record = f"[{row.doc} § {section.heading.split(' (')[0]}]({link}#{section.anchor}){stamp}"
        else:
            record = f"[{row.doc}]({link}) (no `{row.section}` section yet)"
        lines.append("| " + " | ".join(cell(c) for c in (what, measured, goal, met, f"`{command}`" if command else "—",
                                                           record)) + " |")
    return "\n".join(lines) + "\n"


def replace_block(text: str, name: str, block: str) -> str:
    """Replace what stands between <!-- name:begin --> and <!-- name:end --> in text."""
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    if begin not in text or end not in text:
        raise DocsError(f"markers {begin} ... {end} not found")
    head, rest = text.split(begin, 1)
    return head + begin + "\n" + block.rstrip() + "\n" + end + rest.split(end, 1)[1]


def rebuilt(text: str, doc: str, results: Path = RESULTS, repo: Path = REPO) -> str:
    """`text` (the doc `doc`, e.g. "docs/results.md") with each of its results blocks (TABLES) replaced by the
    table the data gives."""
    for (where, block), table in TABLES.items():
        if where == doc:
            text = replace_block(text, block, render(results, repo, table, at=doc))
    return text


def difference(old: str, new: str) -> str | None:
    """A one-line summary of how two versions of a doc's results tables differ (None: they do not)."""
    if old == new:
        return None
    blocks = [name for name in dict.fromkeys(block for _, block in TABLES) if f"<!-- {name}:begin -->" in new]
    pick = lambda text, name: text.split(f"<!-- {name}:begin -->", 1)[-1].split(f"<!-- {name}:end -->", 1)[0]
    a = b = []
    for name in blocks:
        a, b = pick(old, name).strip().splitlines(), pick(new, name).strip().splitlines()
        if a != b:
            break
    changed = [i for i in range(max(len(a), len(b))) if a[i:i + 1] != b[i:i + 1]]
    if not changed:
        return "the doc differs outside its results tables"
    i = changed[0]
    if i >= len(a) or i >= len(b):
        return f"{len(changed)} row(s) differ: the doc has {len(a)} lines, the data gives {len(b)}"
    old_cells, new_cells = a[i].split(" | "), b[i].split(" | ")
    j = next((j for j, (x, y) in enumerate(zip(old_cells, new_cells)) if x != y), 0)
    short = lambda t: t if len(t) <= 80 else t[:77] + "..."
    return (f"{len(changed)} row(s) differ; row {old_cells[0].lstrip('| ')[:50]!r}: the doc has "
            f"{short(old_cells[j])!r}, the data gives {short(new_cells[j])!r}")
