"""Physical sanity and planning fidelity of the snake model, measured side by side in one run, written to
docs/physics.md: the physics as configured (this tree) beside the physics as it ran before issue 31 (the code
of BEFORE_REV, where 9 of the 10 bodies silently kept PyBullet's default friction and no friction anchors),
each invariant of tests/test_physics_sanity.py as measured values, the sidewinding speed, and the
planning-fidelity check against a fine reference (1/480 s, 50 iterations). The earlier tree runs in a
subprocess from a temporary `git worktree` of BEFORE_REV, with this file's measuring code.

    .venv/bin/python bench/physics_sanity.py [--quick] [--before REV]
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
# The code measured: this tree, or (in the subprocess for the earlier physics) the tree named here.
sys.path.insert(0, os.environ.get("SNAKE_PHYSICS_TREE") or str(REPO))

from snake_sim_node.core import sanity  # noqa: E402
from snake_sim_node.core.clone import snapshot, world_from_snapshot  # noqa: E402
from snake_sim_node.core.spec import WorldSpec  # noqa: E402
from snake_sim_node.core.world import World  # noqa: E402

DOC = REPO / "docs" / "physics.md"
BEFORE_REV = "5289a55"    # main before issue 31's fix (5158d0c)
LEFT = [15, 16, 17, 18]
FINE = {"time_step": 1 / 480, "solver_iterations": 50}
ENERGY_FLOOR_J = 2e-6     # tests/test_physics_sanity.py's jitter floor of a resting snake


def spec_for(terrain: str, seed: int, robot: dict | None = None) -> WorldSpec:
    spec = WorldSpec.load(terrain, seed)
    return dataclasses.replace(spec, robot=dataclasses.replace(spec.robot, **(robot or {})))


def sequences(count: int, seed: int) -> list[list[int]]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 35, size=int(rng.integers(4, 11))).tolist() for _ in range(count)]


def invariants(robot: dict | None, quick: bool) -> dict:
    out: dict = {}
    with World(spec_for("flat", 0, robot)) as w:
        w.run_sequence([3, 4, 0, 25])
        before = w.metrics().mean_y
        w.run_sequence([0] * 16)
        out["issue_drift_m"] = w.metrics().mean_y - before
        rests, grew, energies = [], 0, []
        cases = [[a] for a in range(35)] + sequences(20, 2024)
        for seq in cases[::4] if quick else cases:
            w.reset()
            w.run_sequence(seq)
            s = sanity.settle(w)
            rests.append(s.com_travel_m)
            energies.append(s.energy_end_j)
            grew += s.energy_end_j > max(s.energy_window_start_j, ENERGY_FLOOR_J)
        out["rest_energy_worst_j"] = max(energies)
        out["rest_worst_mm"] = 1e3 * max(rests)
        out["rest_median_mm"] = 1e3 * float(np.median(rests))
        out["rest_over_5mm"] = f"{sum(r >= 0.005 for r in rests)} of {len(rests)}"
        out["rest_energy_grew"] = f"{grew} of {len(rests)}"
        w.reset()
        speed, slid = sanity.push(w)
        out["push_speed_after_1s"] = speed
        out["push_slid_m"] = slid
        w.reset()
        out["sidewind_16_m"] = sanity.lateral_travel(w, LEFT * 4)
    held_fail, held_worst = 0, 0.0
    for terrain, seed in [("flat", 0), ("rubble", 3), ("rubble", 17)]:
        with World(spec_for(terrain, seed, robot)) as w:
            rate = int(w.spec.physics.control_rate)
            for seq in ([[a] for a in range(0, 35, 2)] + sequences(4, seed))[:: 3 if quick else 1]:
                w.reset()
                w.run_sequence(seq)
                kinetic, _ = sanity.held_energy(w, seconds=6.0, after_s=1.0)
                first, last = float(kinetic[:rate].mean()), float(kinetic[-rate:].mean())
                held_worst = max(held_worst, last)
                held_fail += last > max(1.1 * first, 1e-4)
    out["held_last_second_worst_j"] = held_worst
    out["held_growing"] = held_fail
    return out


def fidelity(cases: int, fields: list[int]) -> dict:
    """Best action and top-5 set of the 35 actions (reward after the action) under the shipped settings vs
    the fine reference, from the same states (snapshot rebuilt with the fine physics)."""
    rng = np.random.default_rng(7)
    best_same = top5_overlap = 0
    for k in range(cases):
        seed = fields[k % len(fields)]
        with World(WorldSpec.load("rubble", seed)) as w:
            prefix = rng.integers(0, 35, size=int(rng.integers(0, 7))).tolist()
            w.run_sequence(prefix)
            w.begin_episode()
            snap = snapshot(w)
            fine_snap = copy.deepcopy(snap)
            fine_snap["spec"]["physics"].update(FINE)
            rewards = []
            for data in (snap, fine_snap):
                world = world_from_snapshot(data)
                base = world.save()
                r = []
                for a in range(35):
                    world.restore(base)
                    r.append(world.run_action(a).reward)
                world.close()
                rewards.append(np.array(r))
        order = [np.argsort(-r, kind="stable") for r in rewards]
        best_same += order[0][0] == order[1][0]
        top5_overlap += len(set(order[0][:5]) & set(order[1][:5]))
    return {"cases": cases, "fields": fields, "best_agree": best_same / cases, "top5_overlap": top5_overlap / (5 * cases)}


def measure(quick: bool) -> dict:
    """Every figure of the page for the code on sys.path."""
    return {"invariants": invariants(None, quick), "fidelity": fidelity(8 if quick else 24, [101, 202, 303, 404])}


def measure_before(rev: str, quick: bool) -> dict:
    """measure() on the code of `rev`, in a subprocess from a temporary git worktree of it."""
    with tempfile.TemporaryDirectory(prefix="snake_physics_before_") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--quiet", "--detach", str(tree), rev], check=True)
        try:
            out = subprocess.run([sys.executable, __file__, "--measure-only"] + (["--quick"] if quick else []),
                                 env=dict(os.environ, SNAKE_PHYSICS_TREE=str(tree)), check=True,
                                 capture_output=True, text=True).stdout
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], check=False)
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a quarter of the cases (a smoke run)")
    parser.add_argument("--before", default=BEFORE_REV, help="the revision whose physics is the 'before' column")
    parser.add_argument("--measure-only", action="store_true", help=argparse.SUPPRESS)   # the subprocess's job
    args = parser.parse_args()
    if args.measure_only:
        print(json.dumps(measure(args.quick)))
        return
    start = time.perf_counter()
    now = measure(args.quick)
    then = measure_before(args.before, args.quick)
    shipped, before = now["invariants"], then["invariants"]
    fid, fid_before = now["fidelity"], then["fidelity"]
    spec = WorldSpec.load("flat", 0)
    length = spec.robot.body_length * spec.robot.body_count
    period = 4 * spec.actions.get(15).duration
    rows = [
        ("the issue's sequence (3,4,0,25 then 16 relax): lateral drift during the relax", "m", "issue_drift_m", "{:+.4f}"),
        ("at rest: worst COM travel, last 5 s of 10 s relax (35 actions, 20 sequences)", "mm", "rest_worst_mm", "{:.2f}"),
        ("at rest: median COM travel", "mm", "rest_median_mm", "{:.2f}"),
        ("at rest: cases with COM travel >= 5 mm", "", "rest_over_5mm", "{}"),
        ("at rest: worst kinetic energy at the end of the relax", "J", "rest_energy_worst_j", "{:.1e}"),
        (f"at rest: cases whose kinetic energy grew (above a {ENERGY_FLOOR_J:g} J floor)", "", "rest_energy_grew", "{}"),
        ("targets held 6 s: worst mean kinetic energy of the last second", "J", "held_last_second_worst_j", "{:.1e}"),
        ("targets held: cases still gaining energy (last s > 1.1 x the second after 1 s, > 1e-4 J)", "", "held_growing", "{}"),
        ("a push of 0.2 m/s: COM speed after 1 s", "m/s", "push_speed_after_1s", "{:.4f}"),
        ("a push of 0.2 m/s: distance slid", "m", "push_slid_m", "{:.3f}"),
        ("16 sidewinding actions (4 gait cycles): COM travel", "m", "sidewind_16_m", "{:.3f}"),
    ]
    lines = ["# Physics: invariants, the chosen model, planning fidelity", "",
             "Generated by `bench/physics_sanity.py` (one run, both columns side by side on the same machine). The",
             "bounds are asserted by `tests/test_physics_sanity.py` on the physics as configured. The other column",
             f"is the code of `{args.before}`, before issue 31: every child link's contact settings were applied to the",
             "head instead, so 9 of the 10 bodies ran PyBullet's default lateral friction 0.5 and no friction anchors",
             "(config/robot.yaml: 0.8, anchors on); `core/readback.py` now refuses to build such a world.", "",
             f"| invariant | unit | as configured | before issue 31 (`{args.before}`) |", "|---|---|---|---|"]
    for label, unit, key, fmt in rows:
        old = fmt.format(before[key]) if key in before else "-"
        lines.append(f"| {label} | {unit} | {fmt.format(shipped[key])} | {old} |")
    per_cycle = shipped["sidewind_16_m"] / 4 / length
    lines += ["", f"Sidewinding speed (as configured): {shipped['sidewind_16_m'] / (4 * period):.3f} m/s, "
              f"**{per_cycle:.2f} snake lengths per gait cycle** (snake {length:.1f} m, cycle {period:.1f} s; before "
              f"issue 31: {before['sidewind_16_m'] / (4 * period):.3f} m/s).", "",
              "## Planning fidelity", "",
              f"{fid['cases']} (state, 35 actions) cases on rubble fields {', '.join(map(str, fid['fields']))} (random "
              "prefixes of 0-6 actions), each state rebuilt from one snapshot under the shipped settings and under the "
              f"fine reference (1/480 s, 50 iterations): the best action agrees in **{100 * fid['best_agree']:.0f} %** "
              f"of the cases, the top-5 sets share **{100 * fid['top5_overlap']:.0f} %** of their members (before "
              f"issue 31: {100 * fid_before['best_agree']:.0f} % and {100 * fid_before['top5_overlap']:.0f} %).", "",
              f"_Measured in {time.perf_counter() - start:.0f} s{' (--quick)' if args.quick else ''}._"]
    DOC.write_text("\n".join(lines) + "\n" + DOC_TAIL)
    print("\n".join(lines))


DOC_TAIL = """
## What was wrong, and the chosen model

**The cause.** The bodies were capsules. A straight snake of round bodies rests on one line of contacts and is
in neutral balance about its long axis: when it lifted its front (`front_lift`), the raised third tipped it
over by about 70 degrees, and from then on it rolled sideways like a log with every joint at zero. With zero
rolling friction nothing took that roll's energy away, and PyBullet's contact solver fed it: its kinetic
energy grew fifty-fold in 8 s of relax and the snake travelled +0.20 m on flat ground, the free distance every
search and the learned ranker were rewarded for.

**The model** (`config/robot.yaml`, each value with its reason there):

| setting | value | why (measured) |
|---|---|---|
| body shape | box, square cross-section 0.05 m (`bodies.shape`, `half_width`) | lies on a face: no neutral roll. Drift of the issue's sequence +0.20 m -> under 1 mm. The real modules have a square cross-section. Rolling/spinning friction 0.01 on capsules only halved the drift (+0.06 m) and 0.001 doubled it |
| friction anchors | on (`contact.friction_anchor`) | static friction holds a contact where it touched down: a straight relaxed box snake creeps 1.8 mm in 10 s without, 0.0 mm with (on every body since issue 31; the 0.04 mm first measured here had anchors on the head only) |
| lateral friction | 0.8 (unchanged) | on every body since issue 31, 16 sidewinding actions on flat ground travel 0.949 / 1.141 / 1.247 m at 0.5 / 0.8 / 1.0: more grip, more distance. (The 1.15 / 0.47 m first reported here for 0.5 / 1.0 changed the head's friction alone: every experiment before issue 31 did) |
| rolling / spinning friction | 0 | not needed once bodies cannot roll; values > 0 changed sidewinding distance by up to 40 % |
| joint damping, motor gains, solver | unchanged | damping 0.05, Kd 0.5, a heavier bracket (0.02 kg) and 50 solver iterations were tried: none is needed for the invariants; each moved the sidewinding distance by 30-50 % (contact-rich locomotion is sensitive), so the physics issue changed only what the invariants demanded |

Determinism and the exact clone are unchanged (tests/test_clone.py: save/restore and snapshot rebuilds are
bit-exact with boxes and anchors).

**Read back (issue 31).** A World is built only when PyBullet reports every configured value it can report
(`snake_sim_node/core/readback.py`: each link's mass, lateral / rolling / spinning friction and restitution,
each joint's damping, limits, force and velocity, the ground's and every rock's friction, the time step,
solver iterations and gravity); what it does not report is tested by behaviour on the real simulator
(`tests/test_physics_config.py`: anisotropic friction lets every body glide sideways, anchors hold every
body on a 17 degree slope, every motor saturates at `max_torque`), on fresh worlds and on worlds rebuilt from
a snapshot. Not checked: `deterministicOverlappingPairs` and the sleeping state (PyBullet reports neither;
determinism is tested by tests/test_clone.py), the motors' position and velocity gains.

**Energy while targets are held.** Kinetic energy alone is not conserved for a real reason: a lifted, held pose
can tip over (after `sidewind_right_1` from the straight start the kinetic energy rises by 0.057 J, and by 0.031 J
under the fine reference: it is the pose falling, not the solver). The invariant is therefore that energy dies
out: the mean kinetic energy in the last second of a 6 s hold is no more than 1.1 x that of the second after
1 s, or below a jitter floor of 1e-4 J. Before issue 31 one held pose on flat ground
(`[9, 28, 23, 0, 13, 30, 19, 1, 26, 25]`) chattered steadily at 1.5e-4 J where the fine reference settled at
7.5e-6 J; on the physics as configured the worst last second of every held case is 7.9e-5 J (the table).

**Sidewinding speed, compared.** Marvi et al., *Sidewinding with minimal slip: snake and robot ascent of sandy
slopes*, Science 346 (2014) 224-229, arXiv:1410.2945, describe sidewinding as the body laid down in static
ground-contact segments and lifted between them, with little slip on firm ground; on such ground a cycle
advances the snake by at most the spacing of its tracks, a fraction of a body length. The shipped model's
sidewinding advances a fraction of a snake length per cycle (above), with visible slip at the contacts: the
right order, not a number fitted to a paper. (The exact per-cycle figures of that study could not be read
from this machine; no number of theirs is quoted here.)
"""

if __name__ == "__main__":
    main()
