"""The learning loop's speed goals, measured in one run (section "learning" of docs/performance.md):

- pipeline: `snake collect` (rollout mode) + `snake train` at 1000 samples per action, wall time
  (goal <= 15 min); full mode collects 35 fields x 30 nodes = 1050 nodes, i.e. >= 1000 rows per action.
- beam60: the paper's headline search, beam 5 with the SVM ranker, d = 60, d_tier = 3, on a held-out field
  (goal <= 60 s), beside the simulation count of the unranked tiered search of the same depth
  (from the formula) and the gait baseline's lateral distance for the same simulated time.

    .venv/bin/python bench/learning.py [--quick] [--model models/default.npz]

With --full (or --scoreboard N for the first N of them), the learning issue's scoreboard instead: on the
held-out fields 9090..9099, d = 60, d_tier = 3, beam 5, every row side by side in one run - beam with the
new default model, beam with the model shipped before it (models/hinge_round0.npz: round 0 of the hinge
reward's data, without the planner's own states), beam with a random ranker, beam with the state-blind per-action prior
(models/prior.npz), the sidewinding gait in both
directions (best of the two), and on the first --tiered-fields of them the unranked tiered search at
d_tier = 2 (37,800 simulations) - written to the "scoreboard" section of docs/results.md.

    .venv/bin/python bench/learning.py --full [--tiered-fields 4]
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench._report import REPO, table, write_section  # noqa: E402
from snake_cli.main import main as snake  # noqa: E402


RESULTS_DOC = REPO / "docs" / "results.md"


def pipeline(fields: int, depth: int, workers: int) -> dict:
    """collect + train at 1000 samples per action, through the real commands, timed."""
    with tempfile.TemporaryDirectory(prefix="snake_bench_learning_") as tmp:
        data, model = Path(tmp) / "data", Path(tmp) / "m.npz"
        start = time.perf_counter()
        code = snake(["collect", "--mode", "rollout", "--fields", str(fields), "--depth", str(depth),
                      "--workers", str(workers), "--out", str(data), "--json"])
        collect_s = time.perf_counter() - start
        assert code == 0, "snake collect failed"
        start = time.perf_counter()
        code = snake(["train", "--data", str(data), "--out", str(model), "--samples-per-action", "1000", "--json"])
        train_s = time.perf_counter() - start
        assert code == 0, "snake train failed"
        provenance = json.loads((data / "provenance.json").read_text())
        from snake_planner_node.core.models import ActionModels
        rows = json.loads(ActionModels.load(model).provenance[-1])["rows"]
    return {"fields": fields, "depth": depth, "workers": workers, "rows": provenance["rows"],
            "evaluations": sum(f["evaluations"] for f in provenance["fields"].values()),
            "rows_per_action_min": min(rows.values()), "collect_s": round(collect_s, 2), "train_s": round(train_s, 2),
            "total_s": round(collect_s + train_s, 2)}


def beam60(model: str, depth: int, seed: int, workers: int) -> dict:
    from snake_planner_node.core.search import SearchSettings, plan, tree_size
    from snake_sim_node.core.spec import WorldSpec

    spec = WorldSpec.load("rubble", seed)
    beam = plan(spec, SearchSettings.from_config(search="beam", depth=depth, tier=3, beam=5, ranker="svm", model=model,
                                                 workers=workers, backend="local"))
    gait = plan(spec, SearchSettings.from_config(search="gait", depth=depth))
    return {"depth": depth, "seed": seed, "workers": workers, "wall_time_s": round(beam.wall_time_s, 2),
            "evaluations": beam.evaluations, "tree_size_beam": tree_size(35, depth, 3, 5),
            "tree_size_tiered": tree_size(35, depth, 3), "y_min": beam.y_min, "gait_y_min": gait.y_min,
            "stopped": beam.stopped}


SCOREBOARD_FIELDS = list(range(9090, 9100))
@dataclass(frozen=True)
class Row:
    """A ranked row of the scoreboard: a ranker and SearchSettings' beam options (None: the config's; beam
    None: 5, the paper's; leaf: leaf_beam; lookahead: the oracle's, oracle_lookahead)."""

    label: str
    ranker: str
    model: str | None = None
    explore: int | None = None
    by_category: bool | None = None
    pool: int | None = None
    beam: int | None = None
    leaf: int | None = None
    lookahead: int | None = None

    FORMAT = "LABEL=RANKER[:MODEL][+categories][+explore=N[/POOL]][+beam=K][+leaf=K][+lookahead=L]"

    @classmethod
    def parse(cls, text: str) -> "Row":
        """--row 'LABEL=RANKER[:MODEL][+categories][+explore=N[/POOL]][+beam=K][+leaf=K][+lookahead=L]', e.g.
        'x=svm:runs/m.npz+beam=3' or 'tier values=oracle+lookahead=2'."""
        label, _, spec = text.partition("=")
        if not label or not spec:
            raise SystemExit(f"--row {text!r}: expected {cls.FORMAT}")
        head, *options = spec.split("+")
        ranker, _, model = head.partition(":")
        values: dict = {"explore": 0, "by_category": False, "pool": 0}
        try:
            for option in options:
                key, _, value = option.partition("=")
                if key == "categories" and not value:
                    values["by_category"] = True
                elif key == "explore":
                    explore, _, pool = value.partition("/")
                    values.update(explore=int(explore), pool=int(pool or 0))
                elif key in ("beam", "leaf", "lookahead"):
                    values[key] = int(value)
                else:
                    raise ValueError(option)
        except ValueError:
            raise SystemExit(f"--row {text!r}: expected {cls.FORMAT} (N, POOL, K, L integers)") from None
        return cls(label, ranker, model or None, **values)

    def spec(self) -> str:
        """The row as --row takes it (the command line a section names)."""
        return (f"{self.label}={self.ranker}{':' + self.model if self.model else ''}"
                f"{'+categories' if self.by_category else ''}{f'+explore={self.explore}' if self.explore else ''}"
                f"{f'/{self.pool}' if self.pool else ''}{f'+beam={self.beam}' if self.beam else ''}"
                f"{f'+leaf={self.leaf}' if self.leaf else ''}{f'+lookahead={self.lookahead}' if self.lookahead else ''}")


RANKED = [Row("beam-SVM (new default)", "svm", "models/default.npz"),
          Row("beam-SVM (shipped before: round 0)", "svm", "models/hinge_round0.npz", 0, False, 0),
          Row("beam-random", "random", None, 0, False, 0),
          Row("beam-prior (state-blind)", "svm", "models/prior.npz", 0, False, 0)]


def scoreboard(fields: list[int], tiered_fields: int, depth: int, workers: int,
               ranked: list[Row] = RANKED, gait_rows: bool = True,
               validation: bool = False, seed_offset: int = 0, terrain: str = "rubble") -> dict:
    """Every row of the scoreboard on every field, in one run (see the module docstring). `validation`:
    fields may be training seeds no data round used (model selection there, the report on held-out ones).
    A ranker's random stream (random ranker, explore picks) is seeded with the field's seed + `seed_offset`:
    another offset is another draw of the same rows (how much of a result is the luck of one draw)."""
    from snake_planner_node.core.collect_settings import load_learning_config
    from snake_planner_node.core.search import Planner, SearchSettings, best_direction_gait
    from snake_sim_node.core.spec import WorldSpec

    config = load_learning_config()
    held, train = config["held_out_seeds"], config["training_seeds"]
    inside = lambda f, r: r["start"] <= f < r["start"] + r["count"]
    outside = [f for f in fields if not (inside(f, held) or (validation and inside(f, train)))]
    if outside:
        raise SystemExit(f"scoreboard fields {outside} are not held-out seeds"
                         + (" or training seeds" if validation else ""))
    rows: dict[str, dict[int, dict]] = {}
    rocks_end: dict[int, float] = {}
    with Planner("local", workers) as planner:
        for k, seed in enumerate(fields):
            spec = WorldSpec.load(terrain, seed)
            rocks_end[seed] = rocks_end_y(spec.terrain)
            for row in ranked:
                settings = SearchSettings.from_config(search="beam", depth=depth, tier=3, beam=row.beam or 5,
                                                      ranker=row.ranker, model=row.model, explore=row.explore,
                                                      by_category=row.by_category, explore_pool=row.pool,
                                                      leaf_beam=row.leaf, oracle_lookahead=row.lookahead, ranker_seed=seed + seed_offset,
                                                      workers=workers)
                r = planner.plan(spec, settings)
                # an oracle's own simulations are the price of its ranking: counted with the search's
                rows.setdefault(row.label, {})[seed] = {"y_min": r.y_min, "evaluations": r.evaluations + r.ranker_evaluations,
                                                        "ranker_evaluations": r.ranker_evaluations,
                                                        "wall_time_s": round(r.wall_time_s, 2), "stopped": r.stopped,
                                                        "widened_tiers": r.widened_tiers, "fallback_tiers": r.fallback_tiers,
                                                        "y_by_action": y_by_action(r.steps)}
                print(f"field {seed} {row.label}: y_min {r.y_min:+.3f} m, {r.evaluations + r.ranker_evaluations} "
                      f"simulations, {r.wall_time_s:.0f} s", file=sys.stderr)
            if gait_rows:
                direction, runs = best_direction_gait(spec, depth)
                rows.setdefault("gait (best direction)", {})[seed] = {
                    "y_min": runs[direction].y_min, "evaluations": 0, "wall_time_s": round(runs[direction].wall_time_s, 2),
                    "direction": direction, "y_by_action": y_by_action(runs[direction].steps)}
            if k < tiered_fields:   # (with --no-gait too: it once skipped these)
                settings = SearchSettings.from_config(search="tiered", depth=depth, tier=2, workers=workers)
                r = planner.plan(spec, settings)
                rows.setdefault("tiered d_tier 2, unranked", {})[seed] = {
                    "y_min": r.y_min, "evaluations": r.evaluations, "wall_time_s": round(r.wall_time_s, 2)}
                print(f"field {seed} tiered d_tier 2, unranked: y_min {r.y_min:+.3f} m, {r.evaluations} simulations, "
                      f"{r.wall_time_s:.0f} s", file=sys.stderr)
    return {"fields": fields, "depth": depth, "workers": workers, "rows": rows, "terrain": terrain,
            "rocks_end": rocks_end}


def y_by_action(steps: list[dict]) -> list[float]:
    """The y_min after every action of a plan or gait run (to the 0.1 mm the scoreboard keeps)."""
    return [round(float(step["y_min"]), 4) for step in steps]


def rocks_end_y(terrain) -> float:
    """How far in y the field's rocks reach (each rock's centre plus half its footprint's diagonal; 0: no rocks):
    a snake whose y_min is past it has every body beyond the last rock."""
    return max((r.y + 0.5 * math.hypot(r.size_x, r.size_y) for r in terrain.rocks), default=0.0)


def distance_split(board: dict) -> dict[str, dict]:
    """Per row with the y_min after every action: where its distance was made, on the rocks (until the action
    whose y_min first passes the field's rocks_end) or past them, summed over the fields (metres per action)."""
    out = {}
    for label, per in board["rows"].items():
        runs = [(per[f]["y_by_action"], board["rocks_end"][f]) for f in board["fields"]
                if f in per and per[f].get("y_by_action") and f in board.get("rocks_end", {})]
        if not runs:
            continue
        on_m = on_n = past_m = past_n = 0.0
        passed = []
        for ys, end in runs:
            k = next((i for i, y in enumerate(ys) if y >= end), None)
            cut = len(ys) - 1 if k is None else k
            on_m, on_n = on_m + ys[cut], on_n + cut + 1
            past_m, past_n = past_m + ys[-1] - ys[cut], past_n + len(ys) - 1 - cut
            if k is not None:
                passed.append(k + 1)
        out[label] = {"fields": len(runs), "fields_past_the_rocks": len(passed),
                      "actions_to_pass": sum(passed) / len(passed) if passed else None,
                      "m_per_action_on_rocks": on_m / on_n, "m_per_action_past": past_m / past_n if past_n else None}
    return out


def split_markdown(split: dict[str, dict]) -> str:
    rows = [[label, f"{r['fields_past_the_rocks']} of {r['fields']}",
             "-" if r["actions_to_pass"] is None else f"{r['actions_to_pass']:.1f}",
             f"{1000 * r['m_per_action_on_rocks']:.1f}",
             "-" if r["m_per_action_past"] is None else f"{1000 * r['m_per_action_past']:.1f}"]
            for label, r in split.items()]
    return table(rows, ["ranker / baseline", "fields where the whole snake passed the rocks", "actions to pass them (mean)",
                        "mm per action on the rocks", "mm per action past them"])


def gait_rows(fields: list[int], depth: int) -> dict[int, dict]:
    """The gait baseline, the better of its two directions, on each field (no search: seconds)."""
    from snake_planner_node.core.search.gait import best_direction_gait
    from snake_sim_node.core.spec import WorldSpec

    rows = {}
    for seed in fields:
        direction, runs = best_direction_gait(WorldSpec.load("rubble", seed), depth)
        rows[seed] = {"y_min": runs[direction].y_min, "evaluations": 0,
                      "wall_time_s": round(runs[direction].wall_time_s, 2), "direction": direction}
    return rows


LOG_LINE = re.compile(r"^field (\d+) (.+): y_min ([-+]?[\d.]+) m, (\d+) simulations(?:, ([\d.]+) s)?$")


def board_from_log(log: str, depth: int, workers: int, gait: bool) -> dict:
    """The scoreboard of a run stopped before its end, from the per-plan lines it wrote to stderr (every
    finished plan prints one), plus the gait rows (recomputed: no search, deterministic)."""
    rows: dict[str, dict[int, dict]] = {}
    for line in Path(log).read_text().splitlines():
        if m := LOG_LINE.match(line.strip()):
            rows.setdefault(m.group(2), {})[int(m.group(1))] = {
                "y_min": float(m.group(3)), "evaluations": int(m.group(4)),
                "wall_time_s": float(m.group(5)) if m.group(5) else 0.0, "stopped": None}
    if not rows:
        raise SystemExit(f"{log}: no finished plan in it")
    fields = sorted({f for per in rows.values() for f in per})
    if gait:
        rows["gait (best direction)"] = gait_rows(fields, depth)
    return {"fields": fields, "depth": depth, "workers": workers, "rows": rows, "from_log": log}


def scoreboard_markdown(board: dict) -> str:
    fields = board["fields"]
    header = ["ranker / baseline", "mean y_min (m)"] + [str(f) for f in fields] + ["mean simulations", "mean wall (s)"]
    lines = []
    for label, per in board["rows"].items():
        ys = [per[f]["y_min"] for f in fields if f in per]
        sims = [per[f]["evaluations"] for f in fields if f in per]
        walls = [per[f]["wall_time_s"] for f in fields if f in per]
        lines.append([label, f"{sum(ys) / len(ys):+.3f}" + ("" if len(ys) == len(fields) else f" ({len(ys)} fields)")]
                     + [f"{per[f]['y_min']:+.3f}" if f in per else "-" for f in fields]
                     + [f"{sum(sims) / len(sims):,.0f}", f"{sum(walls) / len(walls):.0f}"])
    return table(lines, header)


def rank_board(heldout: str, models: list[tuple[str, str]]) -> dict:
    """Offline: at every fully expanded node of `heldout`, the rank each model gives the truly best action
    (tier value: the best reward within the rest of the tier), side by side (snake evaluate's rank analysis)."""
    from snake_planner_node.core.dataset import load_dataset
    from snake_planner_node.core.ranking_metrics import rank_analysis
    from snake_planner_node.core.models import ActionModels

    data = load_dataset(heldout)
    past = past_the_rocks(data)
    parts = {"on_rocks": ~past, "past_rocks": past} if past.any() and not past.all() else {}
    rows = {}
    for label, path in models:
        model = ActionModels.load(path)
        r = rank_analysis(model, data, target="tier_value")
        rows[label] = {"model": path, **{k: r[k] for k in ("nodes", "top_1", "top_5", "top_10", "median_rank")}}
        for part, mask in parts.items():
            p = rank_analysis(model, data.subset(mask), target="tier_value")
            rows[label][part] = {k: p[k] for k in ("nodes", "top_1", "top_5")}
        rows.setdefault("random ranker (expected)", {"model": None, "nodes": r["nodes"], **r["random_ranker"],
                                                     "median_rank": None})
    return {"heldout": heldout, "field_seeds": data.field_seeds, "rows": rows}


def past_the_rocks(data) -> np.ndarray:
    """Per row: whether its node's state has the whole snake past its field's last rock (the lowest y_min after
    any of the node's actions beyond rocks_end_y)."""
    from snake_sim_node.core.spec import WorldSpec

    ends = {(t, s): rocks_end_y(WorldSpec.load(t, s).terrain) for t, s in data.fields}
    past = np.zeros(len(data), dtype=bool)
    c = data.columns
    for rows in data.node_groups():
        first = rows[0]
        past[rows] = c["y_min_after"][rows].min() >= ends[(str(c["terrain"][first]), int(c["field_seed"][first]))]
    return past


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (a smoke run, minutes not tens)")
    parser.add_argument("--full", action="store_true", help="the scoreboard on the 10 held-out fields 9090..9099")
    parser.add_argument("--scoreboard", type=int, default=None, metavar="N", help="the scoreboard on the first N of them")
    parser.add_argument("--tiered-fields", type=int, default=4, help="scoreboard: fields that also get the unranked tiered search")
    parser.add_argument("--depth", type=int, default=60, help="scoreboard: plan depth")
    parser.add_argument("--terrain", default="rubble", help="scoreboard: the terrain of the fields (rubble_long: rubble all the way)")
    parser.add_argument("--model", default="models/default.npz")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--fields", type=int, default=None, help="pipeline fields (default 35; quick 2)")
    parser.add_argument("--row", action="append", default=[], type=Row.parse,
                        help=f"scoreboard: a ranked row instead of the default ones, {Row.FORMAT} (repeat it; "
                             "lookahead: the oracle ranker's, its own simulations counted with the search's)")
    parser.add_argument("--no-gait", action="store_true", help="scoreboard: without the gait rows")
    parser.add_argument("--section", default=None,
                        help="the docs/results.md section to write (default: scoreboard, or rank with --rank)")
    parser.add_argument("--field-seeds", default=None, metavar="SEEDS",
                        help="scoreboard on these held-out seeds (comma-separated) instead of the first N of 9090..9099")
    parser.add_argument("--validation", default=None, metavar="SEEDS",
                        help="scoreboard on these training seeds (comma-separated; seeds no data round used) "
                             "instead of the held-out ones: for choosing between models, not for reporting")
    parser.add_argument("--ranker-seed-offset", type=int, default=0, metavar="N",
                        help="scoreboard: seed each field's ranker with the field seed + N (another random draw)")
    parser.add_argument("--from-log", default=None, metavar="LOG",
                        help="scoreboard: the section of a run stopped early, from the per-plan lines of its stderr "
                             "LOG (repeat the stopped run's other options)")
    parser.add_argument("--rank", default=None, metavar="HELDOUT",
                        help="offline top-k of --rank-model models on this held-out data folder (section rank)")
    parser.add_argument("--rank-model", action="append", default=[], metavar="LABEL=PATH",
                        help="--rank: a model to rank with (repeat it)")
    args = parser.parse_args()
    if args.rank:
        models = [tuple(m.split("=", 1)) for m in args.rank_model]
        board = rank_board(args.rank, models)
        command = f"bench/learning.py --rank {args.rank}" + "".join(f" --rank-model '{m}'" for m in args.rank_model) + \
            (f" --section {args.section}" if args.section else "")
        split = any("past_rocks" in r for r in board["rows"].values())
        lines = [[label, r["nodes"], f"{r['top_1']:.2f}", f"{r['top_5']:.2f}", f"{r['top_10']:.2f}",
                  "-" if r["median_rank"] is None else f"{r['median_rank']:g}"]
                 + ([f"{r[part]['top_5']:.2f} ({r[part]['nodes']})" if part in r else "-"
                     for part in ("on_rocks", "past_rocks")] if split else [])
                 for label, r in board["rows"].items()]
        md = [f"### Rank analysis (`{command}`)", "",
              f"Held-out nodes: every fully expanded node of `{args.rank}` (fields {', '.join(map(str, board['field_seeds']))}, "
              "never trained on). top-k: the share of nodes whose truly best action - the best reward within the rest "
              "of its tier (tier value) - is among the ranker's first k."
              + (" The last two columns split the nodes: the snake on its field's rocks, or wholly past them (the "
                 "lowest y_min after any of the node's actions beyond the last rock); nodes in brackets." if split else ""),
              "", table(lines, ["ranker", "nodes", "top-1", "top-5", "top-10", "median rank of the best"]
                        + (["top-5 on the rocks", "top-5 past them"] if split else []))]
        write_section(args.section or "rank", "\n".join(md), board, doc=RESULTS_DOC)
        print("\n".join(md))
        return
    if args.full or args.scoreboard:
        count = len(SCOREBOARD_FIELDS) if args.full else args.scoreboard
        chosen = args.validation or args.field_seeds
        fields = [int(f) for f in chosen.split(",")][:count] if chosen else SCOREBOARD_FIELDS[:count]
        if args.from_log:
            board = board_from_log(args.from_log, args.depth, args.workers, not args.no_gait)
        else:
            board = scoreboard(fields, args.tiered_fields, args.depth, args.workers, args.row or RANKED,
                               not args.no_gait, validation=bool(args.validation), seed_offset=args.ranker_seed_offset,
                               terrain=args.terrain)
        command = "bench/learning.py " + ("--full" if args.full else f"--scoreboard {count}") + \
            (f" --validation {args.validation}" if args.validation else "") + \
            (f" --field-seeds {args.field_seeds}" if args.field_seeds else "") + \
            f" --tiered-fields {args.tiered_fields}" + ("" if args.depth == 60 else f" --depth {args.depth}") + \
            "".join(f" --row '{row.spec()}'" for row in args.row) + (" --no-gait" if args.no_gait else "") + \
            (f" --section {args.section}" if args.section else "") + \
            ("" if args.terrain == "rubble" else f" --terrain {args.terrain}") + \
            (f" --ranker-seed-offset {args.ranker_seed_offset}" if args.ranker_seed_offset else "")
        md = [f"### Scoreboard (`{command}`)", "",
              ("Validation fields (training seeds no data round used: for choosing a model, not for the report)"
               if args.validation else f"Held-out {args.terrain} fields")
              + f", d = {args.depth}, d_tier = 3, beam 5 unless a row says, {args.workers} workers; y_min after the "
              "plan, per field and mean"
              + (f"; rankers seeded with the field seed + {args.ranker_seed_offset}" if args.ranker_seed_offset else "")
              + "."
              + (f" Rows read from the per-plan lines the runs wrote to stderr (`--from-log {args.from_log}`; a run stopped "
                 f"early keeps every plan it finished): {len(board['fields'])} of {count} fields"
                 + ("; the gait rows recomputed (no search)." if not args.no_gait else ".") if args.from_log else ""),
              "", scoreboard_markdown(board)]
        split = distance_split(board)
        if split:
            board["distance_split"] = split
            md += ["", "Where the distance was made: on the rocks (every action until the one after which the snake's "
                   "y_min, its rearmost body, is past the field's last rock) and past them, the metres summed over "
                   "the fields and divided by the actions:", "", split_markdown(split)]
        write_section(args.section or "scoreboard", "\n".join(md), board, doc=RESULTS_DOC)
        print("\n".join(md))
        return
    fields, depth = (2, 3) if args.quick else (35, 30)
    fields = args.fields or fields
    d = 12 if args.quick else 60
    p = pipeline(fields, depth, args.workers)
    b = beam60(args.model, d, 9050, args.workers)
    results = {"quick": args.quick, "pipeline": p, "beam": b}
    md = ["## Learning (bench/learning.py" + (" --quick" if args.quick else "") + ")", "",
          table([[f"collect {p['fields']} fields x {p['depth']} nodes + train (1000/action)", p["rows_per_action_min"],
                  p["evaluations"], f"{p['collect_s']:.1f} + {p['train_s']:.1f} = {p['total_s']:.1f}",
                  f"{p['total_s'] / 900:.2f}"],
                 [f"beam 5, SVM ranker, d {b['depth']}, d_tier 3 (field {b['seed']})", "-", b["evaluations"],
                  f"{b['wall_time_s']:.1f}", f"{b['wall_time_s'] / 60:.2f}"]],
                ["run", "rows/action (min)", "action simulations", "wall time (s)", "÷ goal (15 min / 60 s)"]),
          "",
          f"Beam 5 at d = {b['depth']}: {b['evaluations']} simulations (tree bound {b['tree_size_beam']}) vs "
          f"{b['tree_size_tiered']} for the unranked tiered search of the same depth "
          f"({b['tree_size_tiered'] / max(b['evaluations'], 1):.0f}x); lateral distance y_min {b['y_min']:.3f} m "
          f"vs {b['gait_y_min']:.3f} m for the sidewinding gait over the same simulated time.",
          "", f"{args.workers} workers on a machine shared with other jobs: wall times are noisy."]
    write_section("learning", "\n".join(md), results)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
