"""`snake actions` and `snake simulate`: the simulation core from the command line."""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from snake_sim_node.core.actions import ActionSet
from snake_config.loader import ConfigError
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.terrain import TerrainLibrary
from snake_sim_node.core.world import World

from .common import CommandError, emit_json, id_list, non_negative_int, progress


def register(sub: argparse._SubParsersAction) -> None:
    """Add `actions`, `terrains` and `simulate` to the CLI."""
    p = sub.add_parser("actions", help="list the 35 atomic actions")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(run=run_actions)

    p = sub.add_parser("terrains", help="list the terrains of config/terrains.yaml and their parameters")
    p.add_argument("--config-dir", default=None, help="a folder with its own terrains.yaml")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(run=run_terrains)

    p = sub.add_parser("simulate", help="run a fixed sequence of atomic actions and print the metrics")
    p.add_argument("--terrain", default="flat", help="terrain name from config/terrains.yaml (default: flat)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="terrain seed (default: 0)")
    p.add_argument("--actions", type=id_list, required=True, help="comma-separated action ids, e.g. 15,16,17,18")
    p.add_argument("--config-dir", default=None, help="a folder with robot/terrains/atomic_actions/physics/reward YAML")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(run=run_simulate)


def run_actions(args: argparse.Namespace) -> int:
    """`snake actions`: the atomic actions of config/atomic_actions.yaml, one a line or as JSON."""
    actions = ActionSet.load()
    if args.json:
        emit_json({"schema": "snake_atomic/actions@1", "actions": [
            {"id": a.id, "name": a.name, "category": a.category, "description": a.description,
             "kind": a.kind, "duration_s": a.duration, "expansion": a.summary()} for a in actions.actions]})
        return 0
    width = max(len(a.name) for a in actions.actions)
    for a in actions.actions:
        print(f"{a.id:>2}  {a.name:<{width}}  {a.category:<17}  {a.description}")
    return 0


def run_terrains(args: argparse.Namespace) -> int:
    """Every terrain: name, kind, description, its parameters, and how many rocks seed 0 gives."""
    try:
        library = TerrainLibrary.load(Path(args.config_dir) / "terrains.yaml" if args.config_dir else None)
        rows = []
        for name, spec in library.definitions.items():
            params = {k: v for k, v in spec.items() if k not in ("description", "kind")}
            rows.append({"name": name, "kind": spec.get("kind"), "description": spec.get("description", ""),
                         "seeded": spec.get("kind") == "rubble", "rocks": len(library.make(name, 0).rocks),
                         "parameters": params})
    except ConfigError as exc:
        raise CommandError(str(exc)) from None
    if args.json:
        emit_json({"schema": "snake_atomic/terrains_list@1", "terrains": rows})
        return 0
    for r in rows:
        seeded = "  (--seed N picks the field)" if r["seeded"] else ""
        print(f"{r['name']}: {r['kind']}, {r['rocks']} rock(s){seeded}. {r['description']}")
        for key, value in r["parameters"].items():
            if key == "rocks":
                for rock in value:
                    print("    rock " + ", ".join(f"{k} {v}" for k, v in rock.items()))
            else:
                print(f"    {key}: {value}")
    return 0


def simulate(terrain: str, seed: int, action_ids: list[int], config_dir: str | None = None,
             show_progress: bool = True) -> dict[str, Any]:
    """Run a fixed action sequence on a fresh world; the result dict of `snake simulate --json`."""
    try:
        spec = WorldSpec.load(terrain, seed, config_dir)
    except ConfigError as exc:
        raise CommandError(str(exc)) from None
    bad = [a for a in action_ids if not 0 <= a < len(spec.actions)]
    if bad:
        raise CommandError(f"unknown action id(s) {bad}: ids are 0..{len(spec.actions) - 1}")
    start = time.perf_counter()
    with World(spec) as world:
        steps = [world.run_action(a).to_dict() for a in progress(action_ids, len(action_ids), "actions", show_progress)]
        world.check_health()
        final = world.metrics()
        positions = world.body_positions()
        sim_time = world.sim_time
    return {
        "schema": "snake_atomic/simulate@1",
        "terrain": terrain, "seed": seed, "actions": action_ids,
        "y_min": final.y_min, "c_pairwise": final.c_pairwise, "reward": final.reward,
        "steps": steps,
        "body_positions": positions.tolist(),
        "sim_time_s": sim_time, "wall_time_s": time.perf_counter() - start,
    }


def run_simulate(args: argparse.Namespace) -> int:
    """`snake simulate`: run the given action ids on a fresh world and print the metrics."""
    result = simulate(args.terrain, args.seed, args.actions, args.config_dir, show_progress=not args.json)
    if args.json:
        emit_json(result)
        return 0
    print(f"terrain {result['terrain']} (seed {result['seed']}), {len(result['actions'])} actions")
    print(f"y_min {result['y_min']:+.4f} m   c_pairwise {result['c_pairwise']:.3f} rad   reward {result['reward']:+.5f}")
    print(f"sim time {result['sim_time_s']:.2f} s   wall time {result['wall_time_s']:.2f} s")
    print("final body positions (x, y, z) m:")
    for i, (x, y, z) in enumerate(result["body_positions"]):
        print(f"  body_{i}: {x:+.3f} {y:+.3f} {z:+.3f}")
    return 0
