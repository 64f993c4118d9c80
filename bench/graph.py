"""Benchmark of the ROS 2 graph (section "graph" of docs/performance.md), real processes over real DDS:

1. sim_node free-running (real_time_factor 0) with everything published and subscribed: its real-time
   factor, side by side with the bare core (World.tick in a loop, nothing published) in the same run;
2. sim_node paced (real_time_factor 1): joint_states rate and inter-arrival jitter seen by a subscriber;
3. predicted vs executed reward of a planned sequence run through executor_node on sim_node
   (open loop, and receding horizon), the clone's fidelity as the planner reports it.

    .venv/bin/python bench/graph.py [--quick]
    .venv/bin/python bench/graph.py --speed [--baseline DIR]   # issue 13: the sim node's cost, old vs new

--speed (section "graph_speed"): the sim node's CPU per tick in process against the bare World.tick in
alternating windows (bench/_node_tick.py), and its free-running real-time factor over DDS with every topic
subscribed, for this tree and, alternating with it, the tree in --baseline.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO), str(REPO / "bench")]

from _report import table, write_section  # noqa: E402
from snake_cli.common import isolated_ros_env as fresh_ros_env  # noqa: E402  (own DDS domain, localhost only)
from snake_cli.graph_processes import GraphProcesses  # noqa: E402


class Graph(GraphProcesses):
    """Node processes of one benchmark step, started as the launcher starts them and stopped by pid; `src`:
    the source tree they run from (another tree's nodes may not unblock held signals: they are not held)."""

    def __init__(self, env: dict[str, str], src: Path = REPO):
        super().__init__(env, who="bench/graph.py", hold_signals=False)
        self.src = src

    def snake(self, *args: str) -> subprocess.Popen:
        return self.start(args[0], [sys.executable, "-m", "snake_cli.main", *args], cwd=self.src,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def close(self) -> None:
        self.stop_all()


def wait(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise SystemExit(f"bench/graph.py: timed out waiting for {what}")


def core_rtf(terrain: str, seed: int, seconds: float) -> float:
    """Real-time factor of the bare core: World.tick with nothing published."""
    from snake_sim_node.core.spec import WorldSpec
    from snake_sim_node.core.world import World

    with World(WorldSpec.load(terrain, seed)) as world:
        q, n, t0 = np.zeros(world.robot.joint_count), 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            world.tick(q)
            n += 1
        return n / world.spec.physics.control_rate / (time.perf_counter() - t0)


def free_running(terrain: str, seed: int, seconds: float, src: Path = REPO) -> dict:
    from rosgraph_msgs.msg import Clock
    from tools.probe import Probe
    from snake_ros import graph_names, messages
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import MarkerArray
    from geometry_msgs.msg import PoseArray

    env = fresh_ros_env()
    graph, probe = Graph(env, src), Probe(env, "bench_probe")
    try:
        graph.snake("sim_node", "--ros-args", "-p", "real_time_factor:=0.0", "-p", f"terrain:={terrain}", "-p", f"seed:={seed}")
        for topic, kind, qos in (("joint_states", JointState, graph_names.QOS["joint_states"]),
                                 ("body_poses", PoseArray, graph_names.QOS["body_poses"]),
                                 ("markers", MarkerArray, graph_names.QOS["markers"]),
                                 ("/clock", Clock, graph_names.QOS["/clock"])):
            probe.subscribe(topic, kind, qos)
        wait(lambda: len(probe.received("joint_states")) > 100, 60, "joint states")
        time.sleep(1.0)
        a = probe.timed("joint_states")[-1]
        time.sleep(seconds)
        b = probe.timed("joint_states")[-1]
        sim = messages.from_time(b[1].header.stamp) - messages.from_time(a[1].header.stamp)
        rtf = sim / (b[0] - a[0])
        received = len([1 for t, _ in probe.timed("joint_states") if a[0] < t <= b[0]])
        return {"rtf": rtf, "joint_states_received_per_s": received / (b[0] - a[0]),
                "expected_per_s": 60.0 * rtf}
    finally:
        try:
            probe.close()
        finally:
            graph.close()


def paced(seconds: float) -> dict:
    from tools.probe import Probe
    from snake_ros import graph_names, messages
    from sensor_msgs.msg import JointState

    env = fresh_ros_env()
    graph, probe = Graph(env), Probe(env, "bench_probe")
    try:
        graph.snake("sim_node", "--ros-args", "-p", "real_time_factor:=1.0")
        probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
        wait(lambda: len(probe.received("joint_states")) > 30, 60, "joint states")
        time.sleep(1.0)
        t0 = time.monotonic()
        time.sleep(seconds)
        arrivals = np.array([t for t, _ in probe.timed("joint_states") if t >= t0])
        stamps = np.array([messages.from_time(m.header.stamp) for t, m in probe.timed("joint_states") if t >= t0])
        gaps = np.diff(arrivals)
        return {"rate_hz": (len(arrivals) - 1) / (arrivals[-1] - arrivals[0]),
                "sim_per_wall": (stamps[-1] - stamps[0]) / (arrivals[-1] - arrivals[0]),
                "jitter_std_ms": float(np.std(gaps) * 1e3), "jitter_p99_ms": float(np.percentile(np.abs(gaps - 1 / 60), 99) * 1e3),
                "max_gap_ms": float(gaps.max() * 1e3), "messages": int(len(arrivals))}
    finally:
        try:
            probe.close()
        finally:
            graph.close()


def fidelity(depth: int, receding: bool, workers: int, timeout: float, pause: bool = True) -> dict:
    """A plan of the stack's own search (beam 5, tier 3, the SVM ranker with the shipped model) through the graph:
    its predicted reward against the one executed on the simulator."""
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from tools.probe import Probe
    from snake_ros import graph_names

    env = fresh_ros_env()
    graph, probe = Graph(env), Probe(env, "bench_probe")
    try:
        graph.snake("sim_node", "--ros-args", "-p", "real_time_factor:=1.0", "-p", "terrain:=rubble", "-p", "seed:=1")
        graph.snake("executor_node", "--ros-args", "-p", "mode:=trajectory")
        graph.snake("planner_node", "--ros-args", "-p", "search:=beam", "-p", f"depth:={depth}", "-p", "tier:=3",
                    "-p", "beam:=5", "-p", "ranker:=svm", "-p", "backend:=local",
                    "-p", f"workers:={workers}", "-p", f"receding_horizon:={'true' if receding else 'false'}",
                    "-p", f"pause_sim:={'true' if pause else 'false'}")
        probe.subscribe("plan", String, graph_names.QOS["plan"])
        t0 = time.monotonic()
        answer = probe.call("planner/plan", Trigger, timeout=60)
        assert answer.success, answer.message

        def end():
            for m in reversed(probe.received("plan")):
                p = json.loads(m.data)
                if p["state"] in ("done", "failed", "cancelled"):
                    return p
        plan = wait(end, timeout, "the plan")
        wall = time.monotonic() - t0
        if plan["state"] != "done":
            raise SystemExit(f"bench/graph.py: plan {plan['state']}: {plan['reason']}")
        pred = np.array([s["reward"] for s in plan["predicted"]])
        exe = np.array([s["reward"] for s in plan["executed"]])
        dy = np.abs(np.array([s["y_min"] for s in plan["predicted"]]) - np.array([s["y_min"] for s in plan["executed"]]))
        return {"depth": len(exe), "receding_horizon": receding, "pause_sim": pause, "predicted_reward": float(pred[-1]),
                "executed_reward": float(exe[-1]), "relative_error": plan["final"]["relative_error"],
                "max_abs_y_min_error_m": float(dy.max()), "final_y_min_m": plan["executed"][-1]["y_min"],
                "replans": plan["replans"], "wall_s": wall, "search_wall_s": plan["search_wall_time_s"]}
    finally:
        try:
            probe.close()
        finally:
            graph.close()


def node_tick(src: Path, terrain: str, seed: int, windows: int, ticks: int, extra: list[str] | None = None) -> dict:
    """bench/_node_tick.py on the package in `src`, in a fresh process with its own DDS domain."""
    command = [sys.executable, str(REPO / "bench" / "_node_tick.py"), "--src", str(src), "--terrain", terrain,
               "--seed", str(seed), "--windows", str(windows), "--ticks", str(ticks)] + list(extra or [])
    done = subprocess.run(command, cwd=src, env=fresh_ros_env(), capture_output=True, text=True, timeout=1800)
    if done.returncode != 0:
        raise SystemExit(f"bench/_node_tick.py failed on {src}: {done.stderr.strip().splitlines()[-1:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def speed(baseline: str | None, quick: bool, label: str | None = None) -> tuple[str, dict]:
    """Issue 13: the sim node's own cost per tick and its free-running RTF, this tree beside `baseline`."""
    trees = {"new": REPO} | ({"old": Path(baseline).resolve()} if baseline else {})
    windows, ticks, seconds = (2, 120, 4.0) if quick else (8, 300, 15.0)
    results: dict = {"trees": {k: str(v) for k, v in trees.items()}, "load_average_at_start": os.getloadavg()[0],
                     "tick": {}, "free": {}}
    # at rest (a free-running sim with no command), sidewinding (a commanded sim), and sidewinding with the
    # viewer topics at 10 Hz (body_pose_rate, marker_rate: parameters of config/snake_params.yaml)
    variants = {"at rest": [], "moving": ["--moving"],
                "moving, poses 10 Hz": ["--moving", "--param", "body_pose_rate=10"]}
    for terrain, seed in (("flat", 0), ("rubble", 1)):
        for variant, extra in variants.items():
            for name, src in trees.items():
                if name != "new" and variant == "moving, poses 10 Hz":
                    continue
                r = node_tick(src, terrain, seed, windows, ticks, extra)
                key = f"{name}_{terrain}" if variant == "at rest" else f"{name}_{terrain}_{variant}"
                results["tick"][key] = r | {"variant": variant, "code": name, "terrain": terrain}
                print(name, terrain, variant, r, flush=True)
        for name, src in trees.items():
            r = free_running(terrain, seed, seconds, src) | {"load_average": os.getloadavg()[0]}
            results["free"][f"{name}_{terrain}"] = r
            print(name, terrain, r, flush=True)
    rows = []
    for key, r in results["tick"].items():
        rows.append([r["terrain"], r["variant"], r["code"], f"{r['bare_cpu_us_per_tick']:.0f}", f"{r['node_cpu_us_per_tick']:.0f}",
                     f"{r['node_cpu_us_per_tick'] - r['bare_cpu_us_per_tick']:+.0f}",
                     f"{r['node_cpu_us_per_tick'] / r['bare_cpu_us_per_tick']:.2f}",
                     f"{r['bare_rtf_cpu']:.1f}x", f"{r['node_rtf_cpu']:.1f}x", f"{r['load_average']:.1f}"])
    frows = [[key.split("_")[1], key.split("_")[0], f"{r['rtf']:.1f}x", "met" if r["rtf"] >= 20 else "not met",
              f"{r['joint_states_received_per_s']:.0f} / {r['expected_per_s']:.0f}", f"{r['load_average']:.1f}"]
             for key, r in results["free"].items()]
    md = "\n\n".join([
        f"## Sim node speed (issue 13, `bench/graph.py --speed{' --baseline DIR' if baseline else ''}`)",
        (f"`new` is this tree, `old` {label or 'the code before issue 13'} (`--baseline`), measured alternately in one run. "
         if baseline else "`new` is this tree (no --baseline: nothing beside it). ") +
        f"Load average {results['load_average_at_start']:.1f} on {os.cpu_count()} cores at the start.",
        f"**The node's own cost per tick** (in process, no DDS subscriber; SimNode.tick with the default rates of "
        "config/snake_params.yaml - /clock, joint_states and body_poses every tick, markers at 10 Hz - against the "
        f"bare World.tick of the same world in alternating windows, {windows} x {ticks} ticks each; CPU time; "
        "`at rest`: the snake lies straight, as a free-running sim with no command does (36 contact points); "
        "`moving`: both follow the same endless sidewinding, as a commanded sim does; `poses 10 Hz`: "
        "body_pose_rate:=10 (a viewer's rate; the default is every tick)):",
        table(rows, ["terrain", "state", "code", "bare tick CPU (µs)", "node tick CPU (µs)", "node - bare (µs)", "node ÷ bare",
                     "bare RTF (CPU)", "node RTF (CPU)", "load"]),
        f"**Free-running over DDS** (`real_time_factor:=0.0`, every topic subscribed by a probe process, {seconds:g} s; "
        "wall-clock RTF, so it moves with the machine's load):",
        table(frows, ["terrain", "code", "node RTF", "≥ 20x", "joint_states received / published per s", "load"]),
    ])
    return md, results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="short runs, a 12-action plan")
    parser.add_argument("--speed", action="store_true", help="only issue 13's sim node measurements (section graph_speed)")
    parser.add_argument("--section", default="graph_speed", help="with --speed: the docs/performance.md section to write")
    parser.add_argument("--baseline", default=None, help="with --speed: a source tree of the old code")
    parser.add_argument("--baseline-label", default=None, help="with --speed: what the baseline tree is (for the report)")
    args = parser.parse_args()
    if args.speed:
        md, results = speed(args.baseline, args.quick, args.baseline_label)
        if args.section != "graph_speed":
            md = md.replace("`bench/graph.py --speed", f"`bench/graph.py --speed --section {args.section}", 1)
        write_section(args.section, md, results)
        print(md)
        return
    q = args.quick
    seconds = 4.0 if q else 15.0
    # The stack's own plan: until 24 Dec this was a greedy search over 6 head-turn and sidewinding actions, which
    # on the physics as configured (issue 31) stands still (R ~ 1e-6 m), so its relative error measured nothing.
    depth, workers = (12 if q else 60), 2
    results: dict = {"quick": q}
    for terrain, seed in (("flat", 0), ("rubble", 1)):
        core = core_rtf(terrain, seed, seconds)
        node = free_running(terrain, seed, seconds)
        results[f"free_running_{terrain}"] = {"core_rtf": core, **node, "node_over_core": node["rtf"] / core}
        print(terrain, results[f"free_running_{terrain}"], flush=True)
    results["paced"] = paced(seconds * 2)
    print(results["paced"], flush=True)
    runs = {"open_loop": (False, True), "receding_horizon": (True, True), "open_loop_no_pause": (False, False)}
    for key, (receding, pause) in runs.items():
        results[key] = fidelity(depth, receding, workers=workers, timeout=1800, pause=pause)
        print(key, results[key], flush=True)

    fr = [[t, f"{r['core_rtf']:.1f}x", f"{r['rtf']:.1f}x", f"{r['node_over_core']:.2f}",
           f"{r['joint_states_received_per_s']:.0f} / {r['expected_per_s']:.0f}"]
          for t in ("flat", "rubble") for r in [results[f"free_running_{t}"]]]
    p = results["paced"]
    fid = [[k.replace("_", " "), r["depth"], f"{r['predicted_reward']:.5f}", f"{r['executed_reward']:.5f}",
            f"{100 * r['relative_error']:.1f} %", f"{100 * r['max_abs_y_min_error_m']:.1f} cm", f"{r['final_y_min_m']:.3f} m",
            r["replans"], f"{r['wall_s']:.0f} s"] for k in runs for r in [results[k]]]
    md = "\n\n".join([
        f"## graph{' (quick mode)' if q else ''}\n\n`bench/graph.py{' --quick' if q else ''}`: nodes as separate processes over "
        "Fast DDS (localhost), observed by a subscriber process. Shared 2-core machine: timings are noisy.",
        "**sim_node free-running** (`real_time_factor:=0.0`; joint_states and body_poses every tick, body markers at "
        "10 Hz, /clock every tick, all subscribed) vs the bare core (`World.tick` in a loop, nothing published), "
        f"{seconds:g} s each, side by side:\n\n" + table(fr, ["terrain", "core RTF", "node RTF", "node / core",
                                                               "joint_states received / published per s"]),
        "Goal: node RTF >= 20x. The physics alone (the core's settings, config/physics.yaml) sets the ceiling.",
        f"**sim_node paced** (`real_time_factor:=1.0`, {seconds * 2:g} s): joint_states at {p['rate_hz']:.2f} Hz "
        f"(sim/wall {p['sim_per_wall']:.3f}), inter-arrival jitter std {p['jitter_std_ms']:.2f} ms, "
        f"99th percentile |gap - 16.67 ms| {p['jitter_p99_ms']:.2f} ms, longest gap {p['max_gap_ms']:.1f} ms "
        f"({p['messages']} messages).",
        f"**Predicted vs executed** (planner_node beam 5, depth {depth}, tier 3, the SVM ranker with "
        f"models/default.npz, {workers} workers; executor trajectory mode; sim paced on rubble seed 1): the planner's "
        "predicted reward (the clone's) and the one "
        "measured on the simulator at each `done` stamp:\n\n" + table(fid, ["mode", "actions", "predicted R",
                                                                            "executed R", "relative error",
                                                                            "max abs y_min error", "executed y_min",
                                                                            "replans", "wall"]),
        "Goal: within 5 %. The planner pauses the simulator (`sim/pause`) from the snapshot until the first action "
        "starts and queues each next id as the previous one starts (`lookahead`), so the executor runs the searched "
        "sequence back to back from the searched state; following an expansion as a trajectory is the core's "
        "`run_action` bit for bit (tests/test_nodes_core.py). `open loop no pause` (`pause_sim:=false`, what a "
        "robot without `sim/pause` gets) shows the cost of the snake standing while the search ran.",
    ])
    write_section("graph", md, results)
    print(md)


if __name__ == "__main__":
    main()
