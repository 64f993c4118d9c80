"""Benchmark of issue 27: a robot that is not the planner's model. For each field and each condition (no gap,
each gap of config/reality_gaps.yaml, all combined) three methods on the gap robot, side by side:

- twin: the receding-horizon beam search planned from a twin of the measured (gap-noisy) state on the
  package's model, planning while moving (--tolerance), the robot paced to real time (--real-time-factor);
- open loop: the whole depth searched once on the model (exact, no gap), replayed on the gap robot (with the
  gap's command latency);
- gait: the open-loop sidewinding gait (best of its two directions) on the gap robot's spec (no latency).

Distance is the paper's y_min (the smallest lateral displacement of any body). Per-round prediction error
(largest body distance between the twin's prediction and the measurement at the round's end), rounds reused /
searched again, the robot's idle time between rounds against its motion time; for the conditions of
--idle-conditions also the same twin run without planning while moving (the idle time it saves).

    nice python bench/reality_gap.py --seeds 9000,9001 --depth 12 --gaps none,friction_low,combined

writes the section `reality_gap` of docs/results.md and bench/results/reality_gap.json (exactly what ran)."""
from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench._report import REPO, table, write_section  # noqa: E402
from snake_planner_node.core.search import Planner, SearchSettings  # noqa: E402
from snake_planner_node.core.traverse import RobotSetup, run_late, traverse_in_process  # noqa: E402
from snake_config.loader import data_path  # noqa: E402
from snake_sim_node.core.gaps import NO_GAP, GapNoise, load_gaps  # noqa: E402
from snake_sim_node.core.spec import WorldSpec  # noqa: E402
from snake_sim_node.core.twin import TwinSettings  # noqa: E402
from snake_sim_node.core.world import World  # noqa: E402


def log(message: str) -> None:
    sys.stderr.write(f"[bench/reality_gap {time.strftime('%H:%M:%S')}] {message}\n")
    sys.stderr.flush()


def twin_run(spec: WorldSpec, settings: SearchSettings, planner: Planner, setup: RobotSetup, tolerance: float | None,
             rtf: float, commit_actions: int | None = None) -> dict:
    """The twin-driven receding plan on the gap robot: distance, prediction errors, replans, idle time."""
    start = time.monotonic()
    plan, recording = traverse_in_process(spec, settings, planner, True, setup=setup, pipeline_tolerance_m=tolerance,
                                          real_time_factor=rtf, commit_actions=commit_actions)
    data = plan.to_dict()
    prediction = data.get("prediction") or {}
    sim_motion = float(recording.times[-1] - recording.times[0]) if recording.times else 0.0
    motion = sim_motion / rtf if rtf > 0 else sim_motion   # wall seconds the paced robot moved
    last = plan.executed[-1].metrics if plan.executed else None
    return {"state": plan.state, "reason": plan.reason, "executed": len(plan.executed),
            "y_min": last.y_min if last else 0.0, "reward": last.reward if last else 0.0,
            "errors_m": [r["error_m"] for r in prediction.get("rounds", [])],
            "worst_error_m": prediction.get("worst_error_m"), "final_error_m": prediction.get("final_error_m"),
            "reused": prediction.get("reused", 0), "replanned": prediction.get("replanned", 0),
            "rounds": len(plan.rounds), "idle_s": prediction.get("idle_s", 0.0), "motion_s": motion,
            "planning_s": plan.search_wall_time_s, "wall_s": time.monotonic() - start}


def open_loop_plan(spec: WorldSpec, settings: SearchSettings, planner: Planner) -> list[int]:
    """The whole depth searched once on the model (exact snapshot, no gap)."""
    plan, _ = traverse_in_process(spec, settings, planner, False)
    return plan.actions


def replay(spec: WorldSpec, setup: RobotSetup, actions: list[int]) -> dict:
    """`actions` run on the gap robot (with its command latency): where it got."""
    noise = GapNoise(setup.gap)
    with World(setup.robot_spec(spec)) as robot:
        metrics = None
        for action in actions:
            late = noise.latency()
            metrics = run_late(robot, action, late) if late else robot.run_action(action)
    return {"y_min": metrics.y_min if metrics else 0.0, "reward": metrics.reward if metrics else 0.0}


def gait(spec: WorldSpec, setup: RobotSetup, depth: int) -> dict:
    """The open-loop sidewinding gait on the gap robot's spec for `depth` actions' time, the better direction."""
    from snake_planner_node.core.search.gait import best_direction_gait
    direction, runs = best_direction_gait(setup.robot_spec(spec), depth)
    return {"y_min": runs[direction].y_min, "reward": runs[direction].reward}


def mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def field_settings(spec: WorldSpec, args: argparse.Namespace) -> SearchSettings:
    model = str(data_path("models", "default.npz")) if args.ranker == "svm" else None
    return SearchSettings.from_config(n_actions=len(spec.actions), search="beam", depth=args.depth, tier=args.tier,
                                      beam=args.beam, ranker=args.ranker, model=model, backend="inline", workers=1)


def open_loop_job(args: argparse.Namespace, seed: int) -> list[int]:
    """One field's open-loop plan (a job of the pool: its own process, its own inline planner)."""
    spec = WorldSpec.load(args.terrain, seed)
    log(f"field {seed}: the open-loop plan on the model")
    with Planner("inline") as planner:
        return open_loop_plan(spec, field_settings(spec, args), planner)


def condition_job(args: argparse.Namespace, seed: int, name: str, actions: list[int]) -> dict:
    """One field under one condition: the twin (and, for --idle-conditions, the twin planning after each round),
    the open-loop replay of `actions`, the gait."""
    spec = WorldSpec.load(args.terrain, seed)
    setup = RobotSetup(gap=load_gaps()[name], twin=TwinSettings())
    tolerance = args.tolerance if args.tolerance > 0 else None
    idle_conditions = {g.strip() for g in args.idle_conditions.split(",") if g.strip()}
    log(f"field {seed}, {name}: twin (plan while moving {tolerance}), open loop, gait")
    with Planner("inline") as planner:
        settings = field_settings(spec, args)
        commit = args.commit_actions or None
        row = {"twin": twin_run(spec, settings, planner, setup, tolerance, args.real_time_factor, commit),
               "open_loop": replay(spec, setup, actions), "gait": gait(spec, setup, args.depth)}
        if name in idle_conditions and tolerance is not None:
            row["twin_sequential"] = twin_run(spec, settings, planner, setup, None, args.real_time_factor, commit)
    t = row["twin"]
    log(f"field {seed}, {name}: twin y_min {t['y_min']:+.3f} ({t['state']}), open loop "
        f"{row['open_loop']['y_min']:+.3f}, gait {row['gait']['y_min']:+.3f}; error worst {t['worst_error_m']}, "
        f"idle {t['idle_s']:.1f} s of {t['motion_s']:.1f} s motion")
    return row


def run_jobs(args: argparse.Namespace, seeds: list[int], names: list[str]) -> dict:
    """Every field's open-loop plan, then every (field, condition) run, on `args.jobs` processes (1: this one).
    The jobs are independent: each builds its own worlds and planner, so the pool changes no number but the
    wall times (a paced robot shares its core with at most one other job's search)."""
    fields: dict = {str(seed): {"conditions": {}} for seed in seeds}
    if args.jobs <= 1:
        for seed in seeds:
            fields[str(seed)]["open_loop_actions"] = open_loop_job(args, seed)
            for name in names:
                fields[str(seed)]["conditions"][name] = condition_job(args, seed, name, fields[str(seed)]["open_loop_actions"])
        return fields
    context = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=context) as pool:
        plans = {seed: pool.submit(open_loop_job, args, seed) for seed in seeds}
        for seed, future in plans.items():
            fields[str(seed)]["open_loop_actions"] = future.result()
        rows = {(seed, name): pool.submit(condition_job, args, seed, name, fields[str(seed)]["open_loop_actions"])
                for seed in seeds for name in names}
        for (seed, name), future in rows.items():
            fields[str(seed)]["conditions"][name] = future.result()
    return fields


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--terrain", default="rubble")
    p.add_argument("--seeds", default="9000,9001", help="held-out fields (config/learning.yaml held_out_seeds: 9000..9099)")
    p.add_argument("--depth", type=int, default=12)
    p.add_argument("--tier", type=int, default=3)
    p.add_argument("--beam", type=int, default=3)
    p.add_argument("--ranker", default="svm")
    p.add_argument("--gaps", default="all", help="comma-separated conditions (none = no gap), or all")
    p.add_argument("--tolerance", type=float, default=0.02, help="m: plan-while-moving tolerance (0: off)")
    p.add_argument("--real-time-factor", type=float, default=1.0, help="the robot's pace (0: unpaced)")
    p.add_argument("--idle-conditions", default="none", help="conditions also run without planning while moving")
    p.add_argument("--commit-actions", type=int, default=0,
                   help="the twin runs only the first K actions of each round's search (0: the whole round)")
    p.add_argument("--jobs", type=int, default=1, help="processes running (field, condition) jobs side by side")
    p.add_argument("--section", default="reality_gap")
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args()
    gaps = load_gaps()
    names = list(gaps) if args.gaps == "all" else [g.strip() for g in args.gaps.split(",") if g.strip()]
    unknown = [n for n in names if n not in gaps]
    if unknown:
        p.error(f"unknown condition(s) {unknown}: one of {', '.join(gaps)}")
    if args.jobs < 1:
        p.error(f"--jobs must be at least 1, got {args.jobs}")
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    started = time.monotonic()
    runs: dict = {"settings": {k: v for k, v in vars(args).items()}, "fields": run_jobs(args, seeds, names)}
    runs["wall_s"] = time.monotonic() - started
    markdown = report(runs, names, seeds, args)
    print(markdown)
    if not args.no_write:
        write_section(args.section, markdown, runs, doc=REPO / "docs" / "results.md")
    return 0


def report(runs: dict, names: list[str], seeds: list[int], args: argparse.Namespace) -> str:
    """The docs/results.md section: what ran, the table, the goals met or not (with the numbers)."""
    def cond(name: str, method: str, key: str) -> list[float]:
        return [runs["fields"][str(s)]["conditions"][name][method][key] for s in seeds
                if method in runs["fields"][str(s)]["conditions"][name]]
    base = mean(cond(NO_GAP, "twin", "y_min")) if NO_GAP in names else None
    rows, goals = [], []
    for name in names:
        twin, open_loop, gait_y = mean(cond(name, "twin", "y_min")), mean(cond(name, "open_loop", "y_min")), mean(cond(name, "gait", "y_min"))
        errors = [e for s in seeds for e in runs["fields"][str(s)]["conditions"][name]["twin"]["errors_m"] if e is not None]
        idle, motion = sum(cond(name, "twin", "idle_s")), sum(cond(name, "twin", "motion_s"))
        kept = f"{100 * twin / base:.0f} %" if base and base > 0 else "n/a"
        ratio = f"{twin / open_loop:.2f}" if open_loop > 0 else ("n/a (open loop <= 0)")
        rows.append([name, f"{twin:+.3f}", kept, f"{open_loop:+.3f}", ratio, f"{gait_y:+.3f}",
                     f"{1000 * mean(errors):.1f} / {1000 * max(errors):.1f}" if errors else "n/a",
                     f"{sum(cond(name, 'twin', 'reused'))} / {sum(cond(name, 'twin', 'replanned'))}",
                     f"{idle:.1f} / {motion:.1f} ({100 * idle / motion:.0f} %)" if motion else "n/a"])
        if name != NO_GAP and base:
            single = name != "combined"
            need = 0.8 if single else 0.6
            goals.append(f"- {name}: twin keeps {kept} of its no-gap y_min (goal >= {100 * need:.0f} %: "
                         f"{'met' if twin >= need * base else 'not met'}); {ratio} x the open-loop replay "
                         f"(goal >= 1.5: {'met' if open_loop > 0 and twin >= 1.5 * open_loop else 'not met' if open_loop > 0 else 'open loop <= 0'})")
    idle_lines = []
    for name in names:
        seq = cond(name, "twin_sequential", "idle_s")
        if seq:
            motion = sum(cond(name, "twin_sequential", "motion_s"))
            moving, moving_motion = sum(cond(name, "twin", "idle_s")), sum(cond(name, "twin", "motion_s"))
            idle_lines.append(f"- {name}: idle between rounds {sum(seq):.1f} s of {motion:.1f} s motion "
                              f"({100 * sum(seq) / motion:.0f} %) planning after each round, {moving:.1f} s of "
                              f"{moving_motion:.1f} s ({100 * moving / moving_motion:.0f} %) planning while moving "
                              f"(goal <= 20 % at d = 60: {'met' if moving <= 0.2 * moving_motion else 'not met'} at d = {args.depth})")
    s = runs["settings"]
    issue_scale = len(seeds) >= 5 and s["depth"] >= 60
    full = issue_scale and set(load_gaps()) <= set(names)
    scope = ("The issue's matrix: 5 held-out fields x every condition x 3 methods at d = 60." if full else
             f"The issue's 5 fields at d = {s['depth']}, {len(names)} of its {len(load_gaps())} conditions."
             if issue_scale else
             "A reduced matrix (the issue's is 5 fields x 9 conditions x 3 methods at d = 60): these numbers say "
             "nothing about d = 60 on 5 fields.")
    matrix = "the issue's" if full else "these fields'" if issue_scale else "this reduced"
    commit = s.get("commit_actions") or 0
    heading = (f"### The twin committing {commit} action(s) a round (`bench/reality_gap.py --commit-actions {commit}`)"
               if commit else "## A robot that is not the model (issue 27, `bench/reality_gap.py`)")
    lines = [heading, "",
             f"What ran: {args.terrain} fields {', '.join(map(str, seeds))} (held out), beam search d = {s['depth']}, tier "
             f"{s['tier']}, beam {s['beam']}, ranker {s['ranker']}, inline backend (1 process); the robot paced at real-time "
             f"factor {s['real_time_factor']:g}; plan-while-moving tolerance {s['tolerance']} m; "
             + (f"the twin runs {s['commit_actions']} action(s) of each round's search; " if s.get("commit_actions") else "")
             + f"conditions: {', '.join(names)}. "
             f"Wall time {runs['wall_s'] / 60:.1f} min on a 2-core machine, {s.get('jobs', 1)} job(s) side by side. "
             f"{scope}", "",
             "y_min: the paper's distance (m, the smallest lateral displacement of any body), mean over the fields. "
             "Twin: the receding plan from a twin of the measured state (the gap's noise on the measurements) on the "
             "package's model, planning while moving. Open loop: the whole depth searched once on the model, replayed "
             "on the gap robot (with its latency). Gait: the sidewinding gait on the gap robot's spec (latency and noise "
             "not applied). Prediction error: the largest body distance between the model's prediction of a round and "
             "the measurement at its end (mean / worst over all rounds). Idle: wall time the robot stood between rounds "
             "against its motion time.", "",
             table(rows, ["condition", "twin y_min", "of no-gap", "open loop y_min", "twin / open loop", "gait y_min",
                          "prediction error mm (mean / worst)", "rounds reused / searched again", "idle / motion s"]),
             "", f"Goals (issue 27), on {matrix} matrix:", ""] + (goals or ["- no no-gap condition ran: no ratio"]) + \
            [""] + (idle_lines or ["- no run without planning while moving: no idle comparison"])
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
