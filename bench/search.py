"""Benchmark of the search (issue 3), measured in one run, side by side, written to docs/performance.md:

(a) physics steps per second inside a 1-worker search / the raw stepSimulation rate in the same states
    (the same tree, re-run in process with only the stepSimulation calls timed);
(b) throughput (tree simulations per second of search time) of 2 workers / 1 worker, local pool and Ray;
(c) wall time of exhaustive d = 3 over all 35 actions on a rubble field with all cores (full mode only);
(d) lateral distance y_min of tiered greedy d = 6 vs the open-loop sidewinding gait, flat and rubble.

    python bench/search.py --quick     # small sizes, a minute or two
    python bench/search.py             # full sizes; --skip-d3 leaves out (c), the long one
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench._report import table, write_section  # noqa: E402
from snake_sim_node.spec import WorldSpec  # noqa: E402
from snake_planner_node.search import Planner, SearchSettings, tree_size  # noqa: E402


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
        from snake_sim_node.world import World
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
                    planner.plan(spec, SearchSettings(search="greedy", depth=1, candidates=(0,), prune=settings.prune))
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
            searched = planner.plan(spec, SearchSettings(search="tiered", depth=depth, tier=tier))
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
    settings = SearchSettings(search="exhaustive", depth=3, prune=False)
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (a minute or two)")
    parser.add_argument("--skip-d3", action="store_true", help="leave out (c), exhaustive d = 3 (full mode)")
    parser.add_argument("--no-ray", action="store_true", help="leave out the Ray backend")
    args = parser.parse_args(argv)
    cores = os.cpu_count() or 1
    load = os.getloadavg()[0]
    # (a), (b): exhaustive d = 2 over all 35 actions (1,260 simulations), or 8 actions in quick mode.
    candidates = (0, 3, 5, 9, 14, 15, 16, 17) if args.quick else None
    tree = SearchSettings(search="exhaustive", depth=2, prune=False, candidates=candidates)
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
        f"The machine is shared (load average {load:.1f} on {cores} cores at the start): ratios are noisy.",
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
