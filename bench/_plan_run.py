"""One search measurement in a fresh process, on the package found in --src (this tree, or a checkout of an
older commit: bench/search.py times the old code path beside the new one in the same run this way).
Prints one JSON object. Modes:

  plan       `snake plan`'s search on a local pool: wall time, search time (without the per-plan world
             set-up), simulations, plan;
  breakdown  the same search in process (inline), every stepSimulation timed and the other costs of a
             simulation measured per call: where a search's time goes. CPU seconds by part: stepSimulation,
             the rest of run_action (expansion, command, metrics), save, restore, the ranker (features,
             scores, no-op test), and everything else (health, pruning, the tree's bookkeeping).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time


def children_cpu() -> float:
    """CPU seconds of this process's exited (waited-for) children: the pool's workers after close()."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def granularity_bound(batches: list[list[int]], workers: int) -> float:
    """The speed-up the task split allows on `workers` equal workers: all simulations / the sum over
    batches (a tier, or a rank task) of the makespan of handing the batch's tasks, in order, to whichever
    worker is free first (what the pool does), with every simulation the same cost."""
    total = sum(sum(b) for b in batches)
    span = 0
    for batch in batches:
        free = [0] * workers
        for size in batch:
            free[free.index(min(free))] += size
        span += max(free)
    return total / span if span else 1.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--src", required=True, help="source tree whose packages are imported")
    parser.add_argument("--mode", choices=("plan", "breakdown"), default="plan")
    parser.add_argument("--seed", type=int, required=True, help="rubble field seed")
    parser.add_argument("--depth", type=int, default=60)
    parser.add_argument("--tier", type=int, default=3)
    parser.add_argument("--beam", type=int, default=5)
    parser.add_argument("--search", default="beam")
    parser.add_argument("--ranker", default="svm")
    parser.add_argument("--model", default="models/default.npz")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--log", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "plan_runs.jsonl"),
                        help="append the result to this JSONL file too (default: bench/results/plan_runs.jsonl)")
    args = parser.parse_args()
    sys.path.insert(0, os.path.abspath(args.src))
    from snake_sim_node.core.spec import WorldSpec
    from snake_planner_node.core.search import Planner, SearchSettings

    spec = WorldSpec.load("rubble", args.seed)
    settings = SearchSettings.from_config(search=args.search, depth=args.depth, tier=args.tier, beam=args.beam, explore=0,
                              ranker=args.ranker, model=os.path.join(args.src, args.model) if args.ranker == "svm" else None,
                              prune=True)
    out: dict = {"src": args.src, "seed": args.seed, "mode": args.mode, "workers": args.workers,
                 "load_average": os.getloadavg()[0]}
    if args.mode == "plan":
        with Planner("local", args.workers) as planner:
            planner.plan(spec, SearchSettings.from_config(search="greedy", depth=1, candidates=(0,)))   # warm-up: start-up out
            before, own = children_cpu(), time.process_time()
            start = time.perf_counter()
            result = planner.plan(spec, settings)
            wall = time.perf_counter() - start
            out["coordinator_cpu_s"] = time.process_time() - own   # the scheduling and IPC of this process
        out["workers_cpu_s"] = children_cpu() - before   # the workers have exited: their CPU is counted
    else:
        world_box: dict = {}
        step_time = [0.0, 0, 0.0]   # wall s, steps, CPU s of World.step (the stepSimulation calls)

        class Root:
            n_actions = len(spec.actions)

            def __call__(self):
                from snake_sim_node.core.world import World
                world = World(spec)
                raw, clock, cpu_clock = world.step, time.perf_counter, time.process_time

                # World.step(n) timed as a whole (a control tick's 4 stepSimulation calls): one pair of clock
                # reads per tick, not per step (a CPU-clock read is a system call, ~1 µs: it counted as not physics)
                def timed(n: int = 1) -> None:
                    t, c = clock(), cpu_clock()
                    raw(n)
                    step_time[0] += clock() - t
                    step_time[2] += cpu_clock() - c
                    step_time[1] += n
                world.step = timed
                world_box["world"] = world
                return world
        batches: list[list[int]] = []   # simulations (tree + replays) of every task, one list per backend.run
        parts: dict = {}                # part -> [CPU s, calls]

        def timed_method(owner, name: str, part: str) -> None:
            raw = getattr(owner, name)

            def wrapper(*a, **kw):
                c = time.process_time()
                try:
                    return raw(*a, **kw)
                finally:
                    entry = parts.setdefault(part, [0.0, 0])
                    entry[0] += time.process_time() - c
                    entry[1] += 1
            setattr(owner, name, wrapper)
        from snake_sim_node.core.world import World
        from snake_planner_node.core.search.tree import WorkerCore
        for owner, name, part in ((World, "run_action", "run_action"), (World, "save", "save"),
                                  (World, "restore", "restore"), (WorkerCore, "_rank", "rank")):
            timed_method(owner, name, part)

        with Planner("inline") as planner:
            run = planner.backend.run

            def recorded(tasks, cancel=None, on_result=None, more=None):
                results = run(tasks, cancel, on_result, more) if more is not None else run(tasks, cancel, on_result)
                batches.append([r.evaluations + r.replay_evaluations + r.ranker_evaluations for r in results])
                return results
            planner.backend.run = recorded
            cpu = time.process_time()
            start = time.perf_counter()
            result = planner.plan(Root(), settings)
            wall = time.perf_counter() - start
            cpu = time.process_time() - cpu
        out.update(step_time_s=step_time[0], steps=step_time[1], step_cpu_s=step_time[2], cpu_s=cpu, task_batches=batches,
                   granularity_bound_2=granularity_bound(batches, 2), parts={k: v for k, v in parts.items()})
    out.update(wall_s=wall, search_s=result.wall_time_s - result.setup_time_s, setup_s=result.setup_time_s,
               evaluations=result.evaluations, replay_evaluations=result.replay_evaluations,
               actions=result.actions, reward=result.reward, y_min=result.y_min, stopped=result.stopped)
    print(json.dumps(out))
    if args.log:   # one line per run as well, so that an interrupted benchmark keeps what it measured
        os.makedirs(os.path.dirname(os.path.abspath(args.log)), exist_ok=True)
        with open(args.log, "a", encoding="utf-8") as f:
            f.write(json.dumps(out) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
