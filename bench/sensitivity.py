"""How far a state's tiny change carries: the same actions from a world and from the same world changed by
almost nothing (the base moved by eps; the world reset to its own pose, which PyBullet's contact and solver
caches do not survive; the twin's rebuild from the measured poses and angles), the largest body distance
after the actions. It bounds what any model of the robot can predict, the twin included (issue 27).

    nice python bench/sensitivity.py --seeds 9001,9002 --actions 29,15,16

writes the section `sensitivity` of docs/results.md and bench/results/sensitivity.json."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench._report import REPO, table, write_section  # noqa: E402
from snake_sim_node.core.spec import WorldSpec  # noqa: E402
from snake_sim_node.core.twin import TwinSettings, check_measurement, measurement_of, twin_world  # noqa: E402
from snake_sim_node.core.world import World  # noqa: E402


def _run(world: World, actions: list[int]) -> np.ndarray:
    for action in actions:
        world.run_action(action)
    return world.body_positions()


def _shifted(spec: WorldSpec, warm: list[int], eps: float) -> World:
    world = _warmed(spec, warm)
    c = world.client
    pos, orn = c.getBasePositionAndOrientation(world.snake)
    c.resetBasePositionAndOrientation(world.snake, [pos[0] + eps, pos[1], pos[2]], orn)
    return world


def _warmed(spec: WorldSpec, warm: list[int]) -> World:
    world = World(spec)
    for action in warm:
        world.run_action(action)
    return world


def _twin(spec: WorldSpec, warm: list[int]) -> World:
    source = _warmed(spec, warm)
    try:
        settings = TwinSettings()
        state = check_measurement(measurement_of(source), spec.robot, source.sim_time, settings)
        world, _ = twin_world(spec, state, settings, source.start_positions)
        return world
    finally:
        source.close()


def divergence(spec: WorldSpec, warm: list[int], actions: list[int]) -> dict[str, float]:
    """{variant: mm} the largest body distance after `actions` between the world and each variant of it."""
    reference = _warmed(spec, warm)
    ref = _run(reference, actions)
    reference.close()
    variants = {"same world again": lambda: _warmed(spec, warm),
                **{f"base moved {eps:g} m": (lambda eps=eps: _shifted(spec, warm, eps)) for eps in (1e-9, 1e-7, 1e-5, 1e-3)},
                "reset to its own pose": lambda: _shifted(spec, warm, 0.0),
                "twin (rebuilt from poses and angles)": lambda: _twin(spec, warm)}
    out = {}
    for name, make in variants.items():
        world = make()
        try:
            out[name] = float(np.max(np.linalg.norm(_run(world, actions) - ref, axis=1)) * 1000)
        finally:
            world.close()
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--terrain", default="rubble")
    p.add_argument("--seeds", default="9001,9002")
    p.add_argument("--warm", default="18,15,8", help="actions run first (the state is then in motion and in contact)")
    p.add_argument("--actions", default="29,15,16", help="the actions run from each variant")
    p.add_argument("--section", default="sensitivity")
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args()
    ints = lambda text: [int(x) for x in text.split(",") if x.strip()]  # noqa: E731
    seeds, warm, actions = ints(args.seeds), ints(args.warm), ints(args.actions)
    results = {}
    for seed in seeds:
        spec = WorldSpec.load(args.terrain, seed)
        for label, first in (("at rest", []), (f"after {','.join(map(str, warm))}", warm)):
            results[f"{seed} {label}"] = divergence(spec, first, actions)
            print(seed, label, {k: round(v, 3) for k, v in results[f"{seed} {label}"].items()}, file=sys.stderr)
    names = list(next(iter(results.values())))
    rows = [[case] + [f"{results[case][n]:.3f}" for n in names] for case in results]
    markdown = "\n\n".join([
        f"## How far a tiny change of state carries (`bench/sensitivity.py --seeds {args.seeds} --actions {args.actions}`)",
        f"The largest body distance (mm) after actions {args.actions} ({args.terrain} fields; 'after ...': the actions "
        "run first, so the snake is moving and in contact) between a world and each variant of the same state. The "
        "simulation is deterministic (same world again: 0), and chaotic: a nanometre, a reset of the world to its own "
        "pose (PyBullet's contact and solver caches do not survive it) or the twin's rebuild parts the runs by "
        "millimetres to centimetres within three actions. No model of a robot predicts it closer than this.",
        table(rows, ["state"] + names)])
    if not args.no_write:
        write_section(args.section, markdown, {"settings": vars(args), "divergence_mm": results},
                      doc=REPO / "docs" / "results.md")
    print(markdown)
    return 0


if __name__ == "__main__":
    sys.exit(main())
