"""Benchmark of the search (issue 3), measured in one run, side by side, written to docs/performance.md:

(a) physics steps per second inside a 1-worker search / the raw stepSimulation rate in the same states
    (the same tree, re-run in process with only the stepSimulation calls timed);
(b) throughput (tree simulations per second of search time) of 2 workers / 1 worker, local pool and Ray;
(c) wall time of exhaustive d = 3 over all 35 actions on a rubble field with all cores (full mode only);
(d) lateral distance y_min of tiered greedy d = 6 vs the open-loop sidewinding gait, flat and rubble.

    python bench/search.py --quick     # small sizes, a minute or two
    python bench/search.py             # full sizes; --skip-d3 leaves out (c), the long one
    python bench/search.py --speed --baseline DIR   # issue 13: this tree vs the code in DIR, side by side

--speed (section "speed"): where a beam search's time goes (in process, every stepSimulation timed), the
d = 60 beam-5 SVM plan on held-out fields with 2 workers, and 2 / 1 workers, each run in a fresh process
(bench/_plan_run.py) on this tree and, alternating with it, on the tree in --baseline (e.g. the commit
before an optimisation: `git archive COMMIT | tar -x -C DIR`).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench._report import table, write_section  # noqa: E402
from snake_sim_node.core.spec import WorldSpec  # noqa: E402
from snake_planner_node.core.search import Planner, SearchSettings, tree_size  # noqa: E402


def log(message: str) -> None:
    sys.stderr.write(f"[bench/search {time.strftime('%H:%M:%S')}] {message}\n")
    sys.stderr.flush()


class TimedRoot:
    """A search root whose world times its own stepSimulation calls (for the raw rate in the same states)."""

    def __init__(self, spec: WorldSpec):
        self.spec = spec
        self.n_actions = len(spec.actions)
        self.step_time = 0.0
        self.step_calls = 0

    def __call__(self):
        from snake_sim_node.core.world import World
        world = World(self.spec)
        raw = world.client.stepSimulation
        clock = time.perf_counter

        def timed() -> None:
            start = clock()
            raw()
            self.step_time += clock() - start
            self.step_calls += 1
        world.client.stepSimulation = timed   # World.step looks the method up on the client each call
        return world


def search_time(result) -> float:
    """Wall time of the search itself: the per-plan world set-up is reported apart."""
    return result.wall_time_s - result.setup_time_s


def run_parallel(spec: WorldSpec, settings: SearchSettings, use_ray: bool, repeats: int) -> dict:
    """(a) and (b): the same tree in process (timed steps), on 1 and 2 local workers, on 1 and 2 Ray actors."""
    out: dict = {"tree": settings.to_dict(), "runs": {}}
    root = TimedRoot(spec)
    with Planner("inline") as planner:
        inline = planner.plan(root, settings)
    steps = root.step_calls
    out["physics_steps"] = steps
    out["raw_step_time_s"] = root.step_time
    out["raw_steps_per_s"] = steps / root.step_time
    out["runs"]["inline"] = {"search_s": search_time(inline), "evaluations": inline.evaluations}
    log(f"in process: {inline.evaluations} simulations, {steps} steps, raw stepSimulation {steps / root.step_time:.0f} steps/s")
    reference = inline.actions
    # (a) in the same run: the in-process search's wall time against its own stepSimulation time.
    out["ratio_a"] = root.step_time / search_time(inline)
    out["search_steps_per_s_1_worker"] = steps / search_time(inline)
    for backend in ["local"] + (["ray"] if use_ray else []):
        # 1 and 2 workers alternate, best of `repeats`: the machine is shared and its load drifts.
        for repeat in range(repeats):
            for workers in (1, 2):
                with Planner(backend, workers) as planner:
                    # Warm-up on a one-action search: worker start-up (and Ray's) stays out of the timing.
                    planner.plan(spec, SearchSettings.from_config(search="greedy", depth=1, candidates=(0,), prune=settings.prune))
                    result = planner.plan(spec, settings)
                assert result.actions == reference and result.evaluations == inline.evaluations, "backends disagree"
                t = search_time(result)
                key = f"{backend}_{workers}"
                log(f"{backend} x{workers}: {t:.2f} s, {result.evaluations / t:.1f} simulations/s")
                if key in out["runs"] and out["runs"][key]["search_s"] <= t:
                    continue
                out["runs"][key] = {"search_s": t, "setup_s": result.setup_time_s, "evaluations": result.evaluations,
                                    "simulations_per_s": result.evaluations / t}
    local1 = out["runs"]["local_1"]
    out["pool_1_steps_per_s"] = steps / local1["search_s"]
    out["ratio_a_pool_1"] = out["pool_1_steps_per_s"] / out["raw_steps_per_s"]
    out["ratio_b_local"] = out["runs"]["local_2"]["simulations_per_s"] / local1["simulations_per_s"]
    if use_ray:
        out["ratio_b_ray"] = out["runs"]["ray_2"]["simulations_per_s"] / out["runs"]["ray_1"]["simulations_per_s"]
    return out


def run_lateral(depth: int, tier: int, workers: int) -> dict:
    """(d): tiered greedy vs the gait baseline, same simulated time, flat and rubble."""
    out = {}
    with Planner("local", workers) as planner:
        for terrain, seed in (("flat", 0), ("rubble", 1)):
            spec = WorldSpec.load(terrain, seed)
            searched = planner.plan(spec, SearchSettings.from_config(search="tiered", depth=depth, tier=tier))
            gait = planner.plan(spec, SearchSettings.from_config(search="gait", depth=depth))
            out[f"{terrain}_{seed}"] = {
                "tiered": {"y_min": searched.y_min, "reward": searched.reward, "actions": searched.actions,
                           "evaluations": searched.evaluations, "sim_time_s": len(searched.actions) * 0.5,
                           "wall_time_s": searched.wall_time_s, "stopped": searched.stopped},
                "gait": {"y_min": gait.y_min, "reward": gait.reward, "sim_time_s": gait.sim_time_s}}
            log(f"{terrain}: tiered y_min {searched.y_min:+.3f} m ({searched.evaluations} simulations), gait {gait.y_min:+.3f} m")
    return out


def run_d3(workers: int) -> dict:
    """(c): exhaustive d = 3 over all 35 actions on a rubble field, all cores, pruning off (the full tree)."""
    spec = WorldSpec.load("rubble", 1)
    settings = SearchSettings.from_config(search="exhaustive", depth=3, prune=False)
    start = time.perf_counter()
    last = [0.0]

    def progress(fraction: float, tier: int, evaluations: int) -> None:
        if time.perf_counter() - last[0] > 30:
            last[0] = time.perf_counter()
            log(f"d=3: {fraction:.0%}, {evaluations} simulations")
    with Planner("local", workers) as planner:
        result = planner.plan(spec, settings, progress)
    total = time.perf_counter() - start
    assert result.evaluations == tree_size(35, 3, 3)
    log(f"d=3: {result.evaluations} simulations in {result.wall_time_s:.1f} s")
    return {"evaluations": result.evaluations, "wall_time_s": result.wall_time_s, "with_pool_start_s": total,
            "workers": workers, "actions": result.actions, "reward": result.reward}


REPO = Path(__file__).resolve().parent.parent


def plan_run(src: str, **options) -> dict:
    """One measurement of bench/_plan_run.py on the package in `src`, in a fresh process."""
    command = [sys.executable, str(REPO / "bench" / "_plan_run.py"), "--src", src]
    for key, value in options.items():
        command += [f"--{key}", str(value)]
    done = subprocess.run(command, capture_output=True, text=True, cwd=src, timeout=3600)
    if done.returncode != 0:
        raise SystemExit(f"bench/_plan_run.py failed on {src}: {done.stderr.strip().splitlines()[-1:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def run_speed(baseline: str | None, seeds: list[int], quick: bool,
              baseline_seeds: list[int] | None = None, baseline_label: str | None = None,
              scaling_repeats: int = 2, reuse_partial: bool = False,
              scaling_json: str | None = None) -> tuple[dict, str]:
    """Issue 13's measurements, this tree ("new") beside `baseline` ("old") in the same run."""
    trees = {"new": str(REPO)} | ({"old": str(Path(baseline).resolve())} if baseline else {})
    out: dict = {"trees": trees, "load_average_at_start": os.getloadavg()[0], "baseline_label": baseline_label}
    depth = 12 if quick else 60
    partial = REPO / "bench" / "results" / "speed_partial.json"
    if reuse_partial:   # a run stopped after its plans: keep its breakdown and plans, measure the rest
        out = json.loads(partial.read_text())
        trees = out["trees"]
        log(f"reusing the breakdown and plans of {partial}")
    else:
        run_breakdown_and_plans(out, trees, seeds, depth, baseline_seeds)
        partial.parent.mkdir(parents=True, exist_ok=True)   # kept if what follows fails or is stopped
        partial.write_text(json.dumps(out, indent=1))
    out["scaling"] = json.loads(Path(scaling_json).read_text()) if scaling_json else {}
    # 2 / 1 workers on each tree: beam 5, d 12 (SVM), alternating, the best of each
    for repeat in range(scaling_repeats):
        for name, src in trees.items():
            for workers in (1, 2):
                r = plan_run(src, mode="plan", seed=seeds[0], depth=12, workers=workers)
                key = f"workers_{workers}" if name == "new" else f"{name}_workers_{workers}"
                log(f"scaling {name} x{workers}: {r['search_s']:.1f} s, load {r['load_average']:.1f}")
                if key not in out["scaling"] or r["search_s"] < out["scaling"][key]["search_s"]:
                    out["scaling"][key] = r
    partial.unlink(missing_ok=True)
    return out, speed_markdown(out, depth, seeds)


def run_breakdown_and_plans(out: dict, trees: dict, seeds: list[int], depth: int,
                            baseline_seeds: list[int] | None) -> None:
    # 1. Where the time goes: beam 5, d 12, SVM ranker, in process, field 9050.
    out["breakdown"] = {}
    for name, src in trees.items():
        r = plan_run(src, mode="breakdown", seed=seeds[0], depth=12)
        out["breakdown"][name] = r
        log(f"breakdown {name}: {r['search_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU, stepSimulation "
            f"{r['step_time_s']:.1f} s, {r['evaluations']} simulations, load {r['load_average']:.1f}")
    # 2. The d = 60 plan on held-out fields, 2 workers, old and new alternating per field.
    out["plans"] = {}
    for seed in seeds:
        for name, src in trees.items():
            if name == "old" and baseline_seeds is not None and seed not in baseline_seeds:
                continue
            r = plan_run(src, mode="plan", seed=seed, depth=depth, workers=2)
            out["plans"][f"{name}_{seed}"] = r
            log(f"plan d {depth} field {seed} {name}: {r['search_s']:.1f} s, {r['evaluations']} simulations, "
                f"workers' CPU {r['workers_cpu_s']:.1f} s, load {r['load_average']:.1f}")


def speed_markdown(out: dict, depth: int, seeds: list[int]) -> str:
    b = out["breakdown"]
    rows = []
    for name, r in b.items():
        sims = r["evaluations"] + r["replay_evaluations"]
        rows.append([name, f"{r['search_s']:.1f}", f"{r['cpu_s']:.1f}", f"{r['step_cpu_s']:.1f}",
                     f"**{r['step_cpu_s'] / r['cpu_s']:.3f}**", f"{r['step_time_s'] / r['search_s']:.3f}",
                     f"{1e3 * (r['cpu_s'] - r['step_cpu_s']) / sims:.2f}",
                     f"{1e3 * r['step_cpu_s'] / sims:.1f}", r["evaluations"], f"{r['load_average']:.1f}"])
    same = len({json.dumps(r["actions"]) for r in b.values()}) == 1
    if "old" in b:
        rows.append(["new ÷ old", f"{b['new']['search_s'] / b['old']['search_s']:.2f}",
                     f"{b['new']['cpu_s'] / b['old']['cpu_s']:.2f}", f"{b['new']['step_cpu_s'] / b['old']['step_cpu_s']:.2f}",
                     "", "", f"{(b['new']['cpu_s'] - b['new']['step_cpu_s']) / (b['old']['cpu_s'] - b['old']['step_cpu_s']):.2f}",
                     "", "", ""])
    parts = [f"## Speed (issue 13, `bench/search.py --speed{' --baseline DIR' if 'old' in out['trees'] else ''}`)",
             (f"`new` is this tree; `old` is {out.get('baseline_label') or 'the --baseline tree'}, run alternately "
              "in the same benchmark run, each in a fresh process. " if "old" in out["trees"] else
              "`new` is this tree (no --baseline: nothing beside it), each run in a fresh process. ") +
             f"Load average {out['load_average_at_start']:.1f} on {os.cpu_count()} cores at the start, "
             "each run's own load in the table (a 2-worker run's own workers make a load of 2). Wall times under "
             "another job's load are inflated; CPU seconds are the load-independent cost.",
             f"**Where a beam search's time goes** (beam 5, d = 12, d_tier 3, SVM ranker models/default.npz, "
             f"field {seeds[0]}, in process, the stepSimulation calls timed per control tick):",
             table(rows, ["code", "search wall (s)", "search CPU (s)", "stepSimulation CPU (s)",
                          "physics ÷ all, CPU (goal ≥ 0.9)", "physics ÷ all, wall", "not physics per simulation, CPU (ms)",
                          "physics per simulation, CPU (ms)", "simulations", "load"]),
             (f"Both trees planned {'the same' if same else 'DIFFERENT'} actions " if len(b) > 1 else "The plan: ") +
             f"({','.join(map(str, next(iter(b.values()))['actions']))}).",
             ]
    bounds = ", ".join(f"{name} {r['granularity_bound_2']:.2f}x" for name, r in b.items())
    parts.append(f"Task granularity: with every simulation the same cost, the work units of this search (one list per "
                 f"tier, in order, handed to whichever worker is free first, dependencies ignored) allow at most "
                 f"**{bounds}** on 2 workers (bench/_plan_run.py `granularity_bound`). Whole-subtree tasks: a tier "
                 "is a rank task and 5 subtrees of 31 simulations (3 rounds on 2 workers); split below the first "
                 "level: 5 first-level nodes and 25 second-level subtrees of 6 simulations, handed out as the "
                 "results before them arrive.")
    prows = []
    for name, r in b.items():
        if "parts" not in r:
            continue
        sims = r["evaluations"] + r["replay_evaluations"]
        p = {k: v[0] for k, v in r["parts"].items()}
        calls = {k: v[1] for k, v in r["parts"].items()}
        action_rest = p.get("run_action", 0.0) - r["step_cpu_s"]
        other = r["cpu_s"] - p.get("run_action", 0.0) - p.get("save", 0.0) - p.get("restore", 0.0) - p.get("rank", 0.0)
        prows.append([name, f"{1e3 * r['step_cpu_s'] / sims:.2f}", f"{1e3 * action_rest / sims:.2f}",
                      f"{1e3 * p.get('save', 0.0) / sims:.2f} ({1e3 * p.get('save', 0.0) / max(1, calls.get('save', 1)):.2f} per save)",
                      f"{1e3 * p.get('restore', 0.0) / sims:.2f}",
                      f"{1e3 * p.get('rank', 0.0) / sims:.2f} ({1e3 * p.get('rank', 0.0) / max(1, calls.get('rank', 1)):.2f} per ranked node)",
                      f"{1e3 * other / sims:.2f}", f"{r['replay_evaluations']}", f"{1e3 * r['cpu_s'] / sims:.2f}"])
    if prows:
        parts.append("CPU per simulation by part (ms; simulations = tree + replays), the same runs:")
        parts.append(table(prows, ["code", "stepSimulation", "rest of run_action (expand, command, metrics)", "save",
                                   "restore", "ranker (features, scores, no-op test)",
                                   "other (health, pruning, tree, tasks)", "replays", "all"]))
    prow = []
    for seed in seeds:
        for name in out["trees"]:
            r = out["plans"].get(f"{name}_{seed}")
            if r is None:
                continue
            prow.append([seed, name, f"{r['search_s']:.1f}", f"{r['workers_cpu_s']:.1f}", r["evaluations"],
                         r.get("replay_evaluations", "-"),
                         f"{1e3 * r['workers_cpu_s'] / (r['evaluations'] + r.get('replay_evaluations', 0)):.1f}",
                         f"{r['y_min']:+.3f}" if "y_min" in r else "-", "met" if r["search_s"] <= 30 else "not met",
                         f"{r['load_average']:.1f}"])
    parts += [f"**d = {depth} beam-5 SVM plan, 2 workers** (local pool, held-out fields; search time without the "
              "pool start-up and per-plan world set-up; workers' CPU = the two workers' user + system seconds):",
              table(prow, ["field", "code", "search wall (s)", "workers' CPU (s)", "simulations", "replays",
                           "CPU per simulation (ms)", "y_min (m)", "≤ 30 s", "load"])]
    for seed in seeds:
        if f"old_{seed}" in out["plans"]:
            o, n = out["plans"][f"old_{seed}"], out["plans"][f"new_{seed}"]
            same = f"same plan: {o['actions'] == n['actions']}" if "actions" in o else "same number of simulations: " \
                f"{o['evaluations'] == n['evaluations']}"
            parts.append(f"Field {seed}: new ÷ old wall {n['search_s'] / o['search_s']:.2f}, workers' CPU "
                         f"{n['workers_cpu_s'] / o['workers_cpu_s']:.2f}; {same}.")
    sc = out["scaling"]
    srows = []
    for name in out["trees"]:
        key = "workers_{}" if name == "new" else name + "_workers_{}"
        if key.format(1) not in sc or key.format(2) not in sc:
            continue
        s1, s2 = sc[key.format(1)], sc[key.format(2)]
        srows.append([name, f"{s1['search_s']:.1f}", f"{s2['search_s']:.1f}", f"**{s1['search_s'] / s2['search_s']:.2f}**",
                      f"{s1['workers_cpu_s']:.1f}", f"{s2['workers_cpu_s']:.1f}",
                      f"{s2.get('replay_evaluations', 0)}", f"{s2.get('coordinator_cpu_s', float('nan')):.2f}",
                      f"{b[name]['granularity_bound_2']:.2f}" if name in b else "-",
                      f"{s1['load_average']:.1f} / {s2['load_average']:.1f}"])
    parts.append(f"**2 ÷ 1 workers** (local pool, beam 5, d = 12, SVM, field {seeds[0]}, search wall time, the best of "
                 "alternating runs; goal ≥ 1.8). The machine is shared: a 2-worker run gets 2 cores only when "
                 "nothing else runs, so the workers' CPU seconds (the work done, replays and IPC included) are "
                 "given beside the wall times:")
    parts.append(table(srows, ["code", "1 worker (s)", "2 workers (s)", "2 ÷ 1", "1 worker CPU (s)", "2 workers CPU (s)",
                               "replays (2 workers)", "coordinator CPU (s, 2 workers)", "split allows", "load"]))
    return "\n\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (a minute or two)")
    parser.add_argument("--skip-d3", action="store_true", help="leave out (c), exhaustive d = 3 (full mode)")
    parser.add_argument("--no-ray", action="store_true", help="leave out the Ray backend")
    parser.add_argument("--speed", action="store_true", help="only issue 13's measurements (section 'speed')")
    parser.add_argument("--baseline", default=None, help="with --speed: a source tree of the old code to time beside this one")
    parser.add_argument("--seeds", default="9050,9051,9052", help="with --speed: held-out fields of the d = 60 plans")
    parser.add_argument("--baseline-label", default=None, help="with --speed: what the baseline tree is (for the report)")
    parser.add_argument("--scaling-repeats", type=int, default=2, help="with --speed: alternating 1 / 2-worker runs")
    parser.add_argument("--scaling-json", default=None,
                        help="with --speed: 2 / 1-worker runs measured apart ({'workers_1': ..., 'workers_2': ...} of bench/_plan_run.py)")
    parser.add_argument("--reuse-partial", action="store_true",
                        help="with --speed: take the breakdown and plans of an interrupted run (bench/results/speed_partial.json)")
    parser.add_argument("--baseline-seeds", default=None, help="with --speed: the fields the baseline plans too (default: all)")
    parser.add_argument("--section", default="speed", help="with --speed: the docs/performance.md section to write")
    args = parser.parse_args(argv)
    cores = os.cpu_count() or 1
    if args.speed:
        seeds = [int(s) for s in args.seeds.split(",")]
        baseline_seeds = [int(s) for s in args.baseline_seeds.split(",")] if args.baseline_seeds else None
        results, markdown = run_speed(args.baseline, seeds, args.quick, baseline_seeds, args.baseline_label,
                                      args.scaling_repeats, args.reuse_partial, args.scaling_json)
        if args.section != "speed":
            markdown = markdown.replace("`bench/search.py --speed", f"`bench/search.py --speed --section {args.section}", 1)
        write_section(args.section, markdown, results)
        log(f"wrote the {args.section} section of docs/performance.md")
        return 0
    load = os.getloadavg()[0]
    # (a), (b): exhaustive d = 2 over all 35 actions (1,260 simulations), or 8 actions in quick mode.
    candidates = (0, 3, 5, 9, 14, 15, 16, 17) if args.quick else None
    tree = SearchSettings.from_config(search="exhaustive", depth=2, prune=False, candidates=candidates)
    spec = WorldSpec.load("rubble", 1)
    results: dict = {"mode": "quick" if args.quick else "full", "cores": cores, "load_average_at_start": load}
    results["parallel"] = parallel = run_parallel(spec, tree, not args.no_ray, 1 if args.quick else 2)
    lateral_tier = 1 if args.quick else 2
    results["lateral"] = lateral = run_lateral(6, lateral_tier, cores)
    results["d3"] = None if (args.quick or args.skip_d3) else run_d3(cores)

    n = len(candidates) if candidates else 35
    rows = [["(a) physics steps/s in a 1-worker search ÷ its own raw stepSimulation rate (same run, same states)",
             f"{parallel['ratio_a']:.3f}", "≥ 0.9",
             f"{parallel['search_steps_per_s_1_worker']:.0f} vs {parallel['raw_steps_per_s']:.0f} steps/s, in process"],
            ["(a') the same, 1 pool worker process (separate run) ÷ the raw rate above", f"{parallel['ratio_a_pool_1']:.3f}",
             "(≥ 0.9)", f"{parallel['pool_1_steps_per_s']:.0f} steps/s; includes IPC and load drift between runs"],
            ["(b) 2 workers ÷ 1 worker, local pool", f"{parallel['ratio_b_local']:.2f}", "≥ 1.8",
             f"{parallel['runs']['local_2']['simulations_per_s']:.1f} vs {parallel['runs']['local_1']['simulations_per_s']:.1f} simulations/s"]]
    if "ratio_b_ray" in parallel:
        rows.append(["(b) 2 workers ÷ 1 worker, Ray (local instance)", f"{parallel['ratio_b_ray']:.2f}", "≥ 1.6",
                     f"{parallel['runs']['ray_2']['simulations_per_s']:.1f} vs {parallel['runs']['ray_1']['simulations_per_s']:.1f} simulations/s"])
    d3 = results["d3"]
    rows.append(["(c) exhaustive d = 3, n = 35, rubble, all cores", f"{d3['wall_time_s']:.0f} s" if d3 else "not run",
                 "≤ 300 s", f"{d3['evaluations']} simulations on {d3['workers']} workers" if d3 else
                 ("quick mode" if args.quick else "--skip-d3")])
    lat_rows = [[name, f"{v['tiered']['y_min']:+.3f}", f"{v['gait']['y_min']:+.3f}", v["tiered"]["evaluations"],
                 ",".join(map(str, v["tiered"]["actions"]))] for name, v in lateral.items()]
    markdown = "\n\n".join([
        "## Search (bench/search.py)",
        f"`python bench/search.py{' --quick' if args.quick else ''}{' --skip-d3' if args.skip_d3 else ''}`, "
        f"mode {results['mode']}. Tree of (a) and (b): exhaustive d = 2 over {n} actions without pruning "
        f"({tree_size(n, 2, 2)} simulations) on rubble seed 1; every backend returned the same plan. Search time "
        "excludes worker start-up and the per-plan world set-up (reported in bench/results/search.json). "
        + (f"The machine was otherwise idle (load average {load:.1f} on {cores} cores at the start)." if load < 1.0 else
         f"The machine is shared (load average {load:.1f} on {cores} cores at the start): ratios are noisy."),
        table(rows, ["measure", "value", "goal", "detail"]),
        f"(d) Lateral distance y_min (m) after 6 actions (3 s simulated): tiered greedy search, d = 6, "
        f"d_tier = {lateral_tier}, all {cores} cores, pruning on, vs the open-loop sidewinding gait "
        "(A 0.6 / 0.6, wS 0.5, wT 5, δ π/4) for the same simulated time.",
        table(lat_rows, ["terrain", "tiered search y_min", "gait y_min", "simulations", "plan"]),
    ])
    write_section("search", markdown, results)
    log("wrote the search section of docs/performance.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
