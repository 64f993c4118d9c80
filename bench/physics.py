"""Physical limits of the simulation core, measured side by side in one run (section "physics" of
docs/performance.md): raw stepSimulation rate, wall time per atomic action and save/restore cost on flat and
rubble worlds, plus the physics-settings comparison behind config/physics.yaml.

    .venv/bin/python bench/physics.py [--quick]
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench._report import table, write_section  # noqa: E402
from snake_sim_node.spec import WorldSpec  # noqa: E402
from snake_sim_node.world import World  # noqa: E402

SIDEWIND = [15, 16, 17, 18]


def raw_step_rate(world: World, steps: int) -> float:
    """stepSimulation calls per second, with the motors holding a sidewinding pose (contacts as in use)."""
    step = world.client.stepSimulation
    start = time.perf_counter()
    for _ in range(steps):
        step()
    return steps / (time.perf_counter() - start)


def measure_world(terrain: str, seed: int, actions: int, repeats: int) -> dict:
    spec = WorldSpec.load(terrain, seed)
    build = time.perf_counter()
    world = World(spec)
    build_s = time.perf_counter() - build
    for a in SIDEWIND:                       # get into a typical moving state first
        world.run_action(a)
    raw = [raw_step_rate(world, 1200) for _ in range(repeats)]
    world.reset()
    per_action = []
    for k in range(actions):
        start = time.perf_counter()
        world.run_action(SIDEWIND[k % 4])
        per_action.append(time.perf_counter() - start)
    saves, restores = [], []
    for _ in range(50):
        start = time.perf_counter()
        saved = world.save()
        saves.append(time.perf_counter() - start)
        start = time.perf_counter()
        world.restore(saved)
        restores.append(time.perf_counter() - start)
        saved.release()
    steps_per_action = round(spec.actions[15].duration * spec.physics.control_rate) * spec.physics.substeps
    world.close()
    return {
        "terrain": terrain, "rocks": len(spec.terrain.rocks), "build_s": build_s,
        "raw_steps_per_s": statistics.median(raw),
        "action_wall_ms": 1e3 * statistics.median(per_action),
        "steps_per_action": steps_per_action,
        "action_steps_per_s": steps_per_action / statistics.median(per_action),
        "save_ms": 1e3 * statistics.median(saves), "restore_ms": 1e3 * statistics.median(restores),
    }


def settings_comparison(actions: int, terrain: str) -> list[dict]:
    """Sidewinding distance and speed for candidate time steps and solver iterations (same run)."""
    base = WorldSpec.load(terrain, 1)
    rows = []
    for time_step, iterations in [(1 / 480, 50), (1 / 240, 50), (1 / 240, 30), (1 / 240, 15), (1 / 120, 30)]:
        physics = dataclasses.replace(base.physics, time_step=time_step, solver_iterations=iterations)
        spec = dataclasses.replace(base, physics=physics)
        with World(spec) as world:
            start = time.perf_counter()
            for k in range(actions):
                world.run_action(SIDEWIND[k % 4])
            wall = time.perf_counter() - start
            metrics = world.metrics()
            rows.append({"terrain": terrain, "time_step": time_step, "solver_iterations": iterations, "y_min": metrics.y_min,
                         "mean_y": metrics.mean_y, "wall_per_action_ms": 1e3 * wall / actions,
                         "healthy": _healthy(world)})
    return rows


def _healthy(world: World) -> bool:
    try:
        world.check_health()
        return True
    except Exception:
        return False


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    args = parser.parse_args()
    actions, repeats = (8, 2) if args.quick else (40, 5)
    worlds = [measure_world("flat", 0, actions, repeats), measure_world("rubble", 1, actions, repeats)]
    comparison = [row for terrain in ("flat", "rubble") for row in settings_comparison(8 if args.quick else 32, terrain)]
    rows = [[w["terrain"], w["rocks"], f"{w['raw_steps_per_s']:,.0f}", f"{w['action_wall_ms']:.1f}",
             f"{w['action_steps_per_s'] / w['raw_steps_per_s']:.2f}", f"{w['save_ms']:.2f}",
             f"{w['restore_ms']:.3f}", f"{w['build_s'] * 1e3:.0f}"] for w in worlds]
    md = ["## Physics core (`bench/physics.py`)", "",
          "One snake, one world, one core. An atomic action is "
          f"{worlds[0]['steps_per_action']} physics steps (0.5 s at 240 Hz, control at 60 Hz).", "",
          table(rows, ["terrain", "rocks", "raw stepSimulation / s", "wall per action (ms)",
                       "steps/s in an action ÷ raw", "saveState (ms)", "restore (ms)", "world build (ms)"]),
          "", "Physics settings compared on flat ground and rubble seed 1, the same sidewinding sequence "
          f"({8 if args.quick else 32} actions toward +y); config/physics.yaml uses 1/240 s and 30 iterations:", "",
          table([[r["terrain"], f"1/{round(1 / r['time_step'])}", r["solver_iterations"], f"{r['y_min']:+.3f}",
                  f"{r['mean_y']:+.3f}", f"{r['wall_per_action_ms']:.1f}", r["healthy"]] for r in comparison],
                ["terrain", "time step (s)", "solver iterations", "y_min (m)", "mean y (m)", "wall per action (ms)", "healthy"])]
    if args.quick:
        md.insert(1, "_Quick run (small sizes)._")
    write_section("physics", "\n".join(md), {"worlds": worlds, "settings": comparison, "quick": args.quick})
    print("\n".join(md))


if __name__ == "__main__":
    main()
