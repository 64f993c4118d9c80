"""Physical limits of the simulation core, measured side by side in one run (section "physics" of
docs/performance.md): raw stepSimulation rate, wall time per atomic action and save/restore cost on flat and
rubble worlds, plus the physics-settings comparison behind config/physics.yaml.

    .venv/bin/python bench/physics.py [--quick]
    .venv/bin/python bench/physics.py --speed [--quick]   # issue 13: contacts vs cost, planning fidelity
    .venv/bin/python bench/physics.py --calls [--quick]   # issue 13: CPU per call of a search node / sim tick

--speed (section "physics_speed", measure only: config/physics.yaml is not changed): what a stepSimulation
costs against the contacts of the state (a straight snake at rest, moving, pressed against rocks), and the
planning fidelity of cheaper physics settings: on (state, 35 actions) cases from several rubble fields, how
often the best action and the top-5 set under a setting agree with a fine reference (1/480 s, 50 solver
iterations), beside today's settings and the CPU time each setting takes.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench._report import table, write_section  # noqa: E402
from snake_sim_node.core.spec import WorldSpec  # noqa: E402
from snake_sim_node.core.world import World  # noqa: E402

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


REFERENCE = (1 / 480, 50)
CANDIDATES = [(1 / 240, 30), (1 / 240, 20), (1 / 240, 15), (1 / 240, 10), (1 / 120, 30), (1 / 120, 15)]


def contact_counts(world: World) -> tuple[int, int]:
    """(points with the ground, points with rocks) of the snake now."""
    points = world.client.getContactPoints(bodyA=world.snake)
    ground = sum(1 for p in points if p[2] == world.ground)
    rocks = sum(1 for p in points if p[2] in world.rocks)
    return ground, rocks


def fidelity_cases(seeds: list[int], per_field: int) -> list[dict]:
    """States a search meets: on each rubble field a seeded mix of sidewinding toward the rocks (+y) and
    other actions; a state every 3 actions, kept as a snapshot (spec + .bullet state) under today's settings."""
    from snake_sim_node.core.clone import snapshot

    cases = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        with World(WorldSpec.load("rubble", seed)) as world:
            k = 0
            for n in range(per_field):
                for _ in range(3):
                    action = SIDEWIND[k % 4] if rng.random() < 0.7 else int(rng.integers(0, len(world.spec.actions)))
                    k += 1
                    world.run_action(action)
                ground, rocks = contact_counts(world)
                cases.append({"seed": seed, "index": n, "snapshot": snapshot(world), "ground": ground, "rocks": rocks})
    return cases


def world_with_settings(case: dict, time_step: float, iterations: int) -> World:
    """The case's state in a world with other physics settings (the .bullet state carries no solver settings)."""
    from snake_sim_node.core.clone import world_from_snapshot

    data = dict(case["snapshot"], spec=dict(case["snapshot"]["spec"]))
    data["spec"]["physics"] = dict(data["spec"]["physics"], time_step=time_step, solver_iterations=iterations)
    world = world_from_snapshot(data)
    world.client.setPhysicsEngineParameter(fixedTimeStep=time_step, numSolverIterations=iterations)
    return world


def action_rewards(case: dict, time_step: float, iterations: int) -> tuple[np.ndarray, float, list[dict]]:
    """Reward after each of the 35 actions from the case's state; CPU s of the 35; per action: the
    stepSimulation CPU per step and the contacts at its end."""
    world = world_with_settings(case, time_step, iterations)
    try:
        saved = world.save()
        raw, spent = world.client.stepSimulation, [0.0]

        def timed() -> None:
            t = time.process_time()
            raw()
            spent[0] += time.process_time() - t
        world.client.stepSimulation = timed
        rewards, costs, start = [], [], time.process_time()
        for a in range(len(world.spec.actions)):
            world.restore(saved)
            before, steps = spent[0], world.steps
            rewards.append(world.run_action(a).reward)
            ground, rocks = contact_counts(world)
            costs.append({"step_ms": 1e3 * (spent[0] - before) / (world.steps - steps), "ground": ground, "rocks": rocks})
        cpu = time.process_time() - start
        saved.release()
    finally:
        world.close()
    return np.array(rewards), cpu, costs


def top(rewards: np.ndarray, k: int) -> set[int]:
    return set(np.argsort(-rewards, kind="stable")[:k].tolist())


def physics_speed(quick: bool) -> tuple[str, dict]:
    seeds = [1, 2, 3] if quick else [1, 2, 3, 4, 5]
    cases = fidelity_cases(seeds, 2 if quick else 4)
    # Step cost at rest: a straight snake lying on the ground (every box face down: 4 points each).
    rest = []
    for terrain, seed in (("flat", 0), ("rubble", 1)):
        with World(WorldSpec.load(terrain, seed)) as world:
            ground, rocks = contact_counts(world)
            t = time.process_time()
            world.step(480)
            rest.append({"state": f"{terrain} {seed}, straight at rest", "step_ms": 1e3 * (time.process_time() - t) / 480,
                         "ground": ground, "rocks": rocks})
    settings = [REFERENCE] + CANDIDATES
    results = {f"1/{round(1 / ts)}_{it}": {"rewards": [], "cpu_s": 0.0, "costs": []} for ts, it in settings}
    for case in cases:
        for ts, it in settings:
            rewards, cpu, costs = action_rewards(case, ts, it)
            r = results[f"1/{round(1 / ts)}_{it}"]
            r["rewards"].append(rewards.tolist())
            r["cpu_s"] += cpu
            r["costs"] += costs
    ref = [np.array(r) for r in results[f"1/{round(1 / REFERENCE[0])}_{REFERENCE[1]}"]["rewards"]]
    rows = []
    today = f"1/{round(1 / CANDIDATES[0][0])}_{CANDIDATES[0][1]}"
    for key, r in results.items():
        got = [np.array(x) for x in r["rewards"]]
        best = sum(int(np.argmax(g) == np.argmax(f)) for g, f in zip(got, ref))
        top5 = sum(int(top(g, 5) == top(f, 5)) for g, f in zip(got, ref))
        overlap = np.mean([len(top(g, 5) & top(f, 5)) / 5 for g, f in zip(got, ref)])
        # What a plan loses by the setting's choice: the reference reward of the setting's best action below the
        # reference's best, in units of the case's reward range (reference best - worst of the 35 actions; the
        # median is no unit: in most cases all but one or two actions are within 0.01 of each other)
        regret = np.mean([(f.max() - f[int(np.argmax(g))]) / max(1e-12, f.max() - f.min()) for g, f in zip(got, ref)])
        worst = max(float(f.max() - f[int(np.argmax(g))]) for g, f in zip(got, ref))
        rho = np.mean([np.corrcoef(np.argsort(np.argsort(g)), np.argsort(np.argsort(f)))[0, 1] for g, f in zip(got, ref)])
        r.update(best_agree=best, top5_agree=top5, top5_overlap=float(overlap), regret=float(regret), spearman=float(rho),
                 worst_regret=worst)
        ts, it = key.split("_")
        rows.append([ts, it, "reference" if key.startswith("1/480") else ("today (config/physics.yaml)" if key == today else ""),
                     f"{best} / {len(cases)}", f"{top5} / {len(cases)}", f"{overlap:.2f}", f"{regret:.4f}", f"{worst:.4f}", f"{rho:.3f}",
                     f"{1e3 * r['cpu_s'] / (35 * len(cases)):.1f}",
                     f"{results[today]['cpu_s'] / r['cpu_s']:.2f}"])
    # step cost against contacts, today's settings, over every simulated action of the cases
    costs = results[today]["costs"]
    bins = [(0, 4), (5, 8), (9, 16), (17, 40)]
    crow = [[x["state"], x["ground"], x["rocks"], f"{x['step_ms']:.3f}"] for x in rest]
    for lo, hi in bins:
        sel = [c for c in costs if lo <= c["ground"] + c["rocks"] <= hi]
        if sel:
            crow.append([f"after an action, {lo}-{hi} contact points ({len(sel)} actions)",
                         f"{np.mean([c['ground'] for c in sel]):.1f}", f"{np.mean([c['rocks'] for c in sel]):.1f}",
                         f"{np.median([c['step_ms'] for c in sel]):.3f}"])
    with_rocks = [c for c in costs if c["rocks"] > 0]
    if with_rocks:
        crow.append([f"after an action, touching rocks ({len(with_rocks)} actions)",
                     f"{np.mean([c['ground'] for c in with_rocks]):.1f}", f"{np.mean([c['rocks'] for c in with_rocks]):.1f}",
                     f"{np.median([c['step_ms'] for c in with_rocks]):.3f}"])
    md = "\n\n".join([
        f"## Physics speed (issue 13, `bench/physics.py --speed{' --quick' if quick else ''}`)",
        "Measure only: config/physics.yaml is unchanged (1/240 s, 30 iterations). CPU time of the process "
        f"(not wall time: the machine was shared, load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the end).",
        "**stepSimulation cost against contacts** (today's settings; the contacts counted at the end of each "
        "action, the cost the median over the action's steps):",
        table(crow, ["state", "ground contact points", "rock contact points", "CPU per stepSimulation (ms)"]),
        f"**Planning fidelity** on {len(cases)} (state, 35 actions) cases from rubble fields {seeds} (a seeded "
        "mix of sidewinding toward +y and other actions, a state every 3 actions, each carried to every setting "
        "as a snapshot): the reward after each of the 35 actions under a setting, against the fine reference. "
        "best = the same best action, top-5 = the same set of 5 best:",
        table(rows, ["time step (s)", "solver iterations", "", "best agrees", "top-5 set agrees", "top-5 overlap",
                     "regret of the best (÷ range)", "worst regret (reward)", "rank correlation", "CPU per action (ms)",
                     "speed vs today"]),
        "regret: the reference reward of the action the setting ranks best, below the reference's best, divided by "
        "the case's range (reference best - worst of the 35), mean over cases (0: always the best action); worst "
        "regret: the largest such loss in reward units over the cases; rank correlation: Spearman's over the 35 "
        "actions, mean over cases.",
        "A setting is acceptable only if it agrees with the reference at least as often as today's; the lead "
        "decides (the learned models are trained on today's physics).",
    ])
    return md, {"cases": [{k: v for k, v in c.items() if k != "snapshot"} for c in cases], "rest": rest, "contact_rows": crow,
                "settings": {k: {kk: vv for kk, vv in v.items() if kk != "costs"} for k, v in results.items()}}


def per_call_costs(repeats: int) -> tuple[str, dict]:
    """CPU µs of every call a search node or a sim tick makes, in a state a search meets (rubble 9050 after
    three sidewinding quarters), with the code issue 13 replaced (tools/reference_impl.py) beside the new."""
    from tools import reference_impl as ref
    from snake_planner_node.core.svm_ranker import SvmRanker, no_op_actions
    from snake_sim_node.core.expansion import expand

    spec = WorldSpec.load("rubble", 9050)
    build = time.process_time()
    world = World(spec)
    build_us = 1e6 * (time.process_time() - build)
    for a in (15, 16, 17):
        world.run_action(a)
    ranker = SvmRanker.from_file(Path(__file__).resolve().parent.parent / "models" / "default.npz")
    saved = world.save()
    q, actions, robot, rate = world.joint_angles(), spec.actions, spec.robot, spec.physics.control_rate

    def cost(f, n: int = repeats) -> float:
        """CPU µs per call: the least of 5 batch means (the machine's other jobs only ever add)."""
        batch, best = max(1, n // 5), float("inf")
        for _ in range(5):
            start = time.process_time()
            for _ in range(batch):
                f()
            best = min(best, (time.process_time() - start) / batch)
        return 1e6 * best

    def save_release() -> None:
        world.save().release()
    rows = [
        ("per tick", "World.command + apply_targets (rate limit, setJointMotorControlArray)", cost(lambda: world.command(world.targets)), None),
        ("per tick", f"stepSimulation x {spec.physics.substeps} (one control tick)", cost(lambda: world.step(spec.physics.substeps), repeats // 4), None),
        ("per simulation", "expand, a sidewinding quarter (gait)", cost(lambda: expand(q, actions.get(15), robot, actions, rate)),
         cost(lambda: ref.expand(q, actions.get(15), robot, actions, rate))),
        ("per simulation", "expand, a delta action", cost(lambda: expand(q, actions.get(3), robot, actions, rate)),
         cost(lambda: ref.expand(q, actions.get(3), robot, actions, rate))),
        ("per simulation", "metrics()", cost(world.metrics), None),
        ("per simulation", "check_health()", cost(world.check_health), None),
        ("per simulation", "prune_reason()", cost(lambda: world.prune_reason(0.0)), None),
        ("per simulation", "restore()", cost(lambda: world.restore(saved)), None),
        ("per expanded node", "save() + release()", cost(save_release, max(10, repeats // 20)), None),
        ("per expanded node", "SVM no-op test, 35 actions", cost(lambda: no_op_actions(world, range(35)), max(10, repeats // 10)),
         cost(lambda: ref.no_op_actions(world, range(35)), max(10, repeats // 10))),
        ("per expanded node", "SvmRanker.rank, 35 actions (features + scores + no-op test)",
         cost(lambda: ranker.rank(world, 17, range(35)), max(10, repeats // 10)), None),
        ("per search root", "World build (terrain, URDF, settle)", build_us, None),
    ]
    world.restore(saved)
    action = cost(lambda: (world.restore(saved), world.run_action(15)), max(5, repeats // 50))
    saved.release()
    world.close()
    table_rows = [[where, what, f"{new:,.1f}", "" if old is None else f"{old:,.1f}",
                   "" if old is None else f"{old / new:.1f}x"] for where, what, new, old in rows]
    md = "\n\n".join([
        "## Per-call costs (issue 13, `bench/physics.py --calls`)",
        "CPU µs per call (process time, the least of 5 batch means) on rubble 9050 after three sidewinding "
        "quarters, a state a search meets; `old` is the code issue 13 replaced (tools/reference_impl.py), timed "
        f"beside the new in the same run. One whole simulated action (restore + run_action) costs {action / 1e3:.1f} ms. "
        f"Shared machine: load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores.",
        table(table_rows, ["paid", "call", "new (µs)", "old (µs)", "old ÷ new"]),
    ])
    return md, {"rows": [dict(zip(("paid", "call", "new_us", "old_us"), r)) for r in rows], "action_us": action}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    parser.add_argument("--speed", action="store_true", help="only issue 13's contacts and fidelity (section physics_speed)")
    parser.add_argument("--calls", action="store_true", help="only the per-call costs of issue 13 (section physics_calls)")
    args = parser.parse_args()
    if args.calls:
        md, results = per_call_costs(100 if args.quick else 400)
        write_section("physics_calls", md, results)
        print(md)
        return
    if args.speed:
        md, results = physics_speed(args.quick)
        write_section("physics_speed", md, results)
        print(md)
        return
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
