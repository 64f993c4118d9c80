"""Recording overhead and replay timing of snake_bag, measured side by side in one run (section "bag" of
docs/performance.md).

1. Recording overhead: the sim node free-running (real_time_factor 0) on rubble; a probe subscribed to
   /clock measures simulated seconds per wall second over windows alternating without and with the
   recorder (recording every topic), so both conditions see the same machine load. Goal: <= 5 % slower.
2. Replay timing: bags recorded from the sim node (paced to real time, and free-running) are played by
   `snake replay`; the player's own send-time error against its schedule, and the spacing of
   /snake/joint_states as a subscriber receives it against the recorded spacing. Goal: <= 1 ms median.

    .venv/bin/python bench/bag.py [--quick]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench._report import table, write_section  # noqa: E402
from snake_cli.common import isolated_ros_env  # noqa: E402
from snake_cli.graph_processes import child_options, stop_process  # noqa: E402

CONTROL_TOPICS = ["/rosout", "/parameter_events"]

# The same subscriptions as the recorder (every topic, raw, the recorder's QoS rule, drained every 10 ms)
# without writing anything: what any subscriber to every topic costs the simulator (DDS delivery).
NULL_SUBSCRIBER = r"""
import sys, time, rclpy
sys.path.insert(0, sys.argv[1])
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from snake_bag.core import qos as qos_io
from snake_bag.ros.ros_types import message_class, profile_to_dict
rclpy.init()
node = rclpy.create_node("bench_null_subscriber")
io = rclpy.create_node("bench_null_subscriber_io")
subs = {}
def discover():
    for name, types in node.get_topic_names_and_types():
        if name in subs or name in ("/rosout", "/parameter_events"):
            continue
        infos = node.get_publishers_info_by_topic(name)
        if not infos:
            continue
        offered = [profile_to_dict(i.qos_profile) for i in infos]
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE if qos_io.is_reliable(offered) else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if qos_io.is_latched(offered) else DurabilityPolicy.VOLATILE)
        subs[name] = io.create_subscription(message_class(types[0]), name, lambda d: None, qos, raw=True)
        print("subscribed", name, flush=True)
def drain():
    for sub in subs.values():
        with sub.handle:
            while sub.handle.take_message(sub.msg_type, True) is not None:
                pass
node.create_timer(0.5, discover)
node.create_timer(0.01, drain)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
    pass
"""


def snake(*args: str, log: Path) -> subprocess.Popen:
    """`snake ARGS` from the source tree, as the launcher starts a graph's process (own session, SIGTERM when
    this one dies), its output into `log`."""
    handle = log.open("w")
    return subprocess.Popen([sys.executable, "-m", "snake_cli.main", *args], cwd=REPO, stdout=handle,
                            stderr=subprocess.STDOUT, text=True, **child_options(hold_signals=False))


def stop(proc: subprocess.Popen, timeout: float = 15.0) -> int:
    """SIGINT, then SIGKILL to its group after `timeout` s (snake_cli.graph_processes.stop_process)."""
    return stop_process(proc, timeout)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_for_text(log: Path, text: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and text in log.read_text(errors="replace"):
            return True
        time.sleep(0.1)
    return False


class Probe:
    """An in-process subscriber: the latest (wall, sim) of /clock, and raw /snake/joint_states receive times."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        rclpy.init()
        self.node = rclpy.create_node("bench_bag_probe")
        self.clock = (0.0, 0.0)
        self.joint_states: list[tuple[int, str]] | None = None
        self.node.create_subscription(Clock, "/clock", self._on_clock, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.node.create_subscription(JointState, "/snake/joint_states", self._on_js, 10, raw=True)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_clock(self, msg) -> None:
        self.clock = (time.monotonic(), msg.clock.sec + msg.clock.nanosec * 1e-9)

    def _on_js(self, data: bytes) -> None:
        if self.joint_states is not None:
            self.joint_states.append((time.monotonic_ns(), data.hex()))

    def sim_rate(self, seconds: float) -> float:
        """Simulated seconds per wall second over the next `seconds`."""
        w0, s0 = self.clock
        time.sleep(seconds)
        w1, s1 = self.clock
        return (s1 - s0) / (w1 - w0) if w1 > w0 else float("nan")

    def close(self) -> None:
        import rclpy
        self.executor.shutdown(timeout_sec=1)
        self.node.destroy_node()
        rclpy.try_shutdown()


def overhead(probe: Probe, work: Path, rounds: int, window: float) -> tuple[dict, list[Path]]:
    from snake_sim_node.core.spec import WorldSpec
    control_rate = WorldSpec.load("rubble", 1).physics.control_rate
    sim_log = work / "sim.log"
    sim = snake("sim_node", "--ros-args", "-p", "terrain:=rubble", "-p", "seed:=1", "-p", "real_time_factor:=0.0", log=sim_log)
    bags, without, with_rec, counts, rec_cpu, sim_cpu_without, sim_cpu_with = [], [], [], [], [], [], []
    with_null, sim_cpu_null, null_cpu = [], [], []
    try:
        deadline = time.monotonic() + 60
        while probe.clock[1] <= 0 and time.monotonic() < deadline:
            time.sleep(0.1)
        if probe.clock[1] <= 0:
            raise SystemExit(f"the sim node did not publish /clock: {sim_log.read_text()[-2000:]}")
        time.sleep(2.0)                                   # past start-up transients
        def measured(into: list, cpu_into: list, rec_pid: int | None = None, rec_into: list | None = None) -> None:
            c0, r0, t0 = cpu_seconds(sim.pid), cpu_seconds(rec_pid) if rec_pid else 0.0, time.monotonic()
            into.append(probe.sim_rate(window))
            dt = time.monotonic() - t0
            cpu_into.append(100 * (cpu_seconds(sim.pid) - c0) / dt)
            if rec_pid:
                rec_into.append(100 * (cpu_seconds(rec_pid) - r0) / dt)

        def null_subscriber() -> None:
            log = work / "null.log"
            handle = log.open("w")
            proc = subprocess.Popen([sys.executable, "-c", NULL_SUBSCRIBER, str(REPO)], cwd=REPO, stdout=handle,
                                    stderr=subprocess.STDOUT, text=True, start_new_session=True)
            wait_for_text(log, "subscribed /snake/joint_states", 30)
            wait_for_text(log, "subscribed /clock", 10)
            time.sleep(1.0)
            measured(with_null, sim_cpu_null, proc.pid, null_cpu)
            stop(proc)
            time.sleep(1.0)

        for k in range(rounds):
            if k % 2 == 0:        # alternate the order, so a drift of the machine's load does not favour one side
                measured(without, sim_cpu_without)
                null_subscriber()
            bag = work / f"free_{k}"
            log = work / f"rec_{k}.log"
            rec = snake("record", "-o", str(bag), *sum((["--exclude", t] for t in CONTROL_TOPICS), []), log=log)
            wait_for_text(log, "recording /snake/joint_states", 30)
            wait_for_text(log, "recording /clock", 10)
            time.sleep(1.0)
            measured(with_rec, sim_cpu_with, rec.pid, rec_cpu)
            stop(rec)
            bags.append(bag)
            if k % 2 == 1:
                time.sleep(1.0)
                null_subscriber()
                measured(without, sim_cpu_without)
            from snake_bag.core.reader import BagReader
            with BagReader(bag) as reader:
                counts.append(reader.message_count / max(reader.duration_ns / 1e9, 1e-9))
            time.sleep(1.0)
    finally:
        stop(sim)
    a, b, c = np.array(without), np.array(with_rec), np.array(with_null)
    # CPU time the sim node spends per control tick: what it costs the simulator's own process, whatever
    # share of a core the (shared) machine gives it.
    per_tick = lambda rates, cpu: float(np.median(np.array(cpu) / 100 / (np.array(rates) * control_rate)) * 1e6)
    return {"control_rate_hz": control_rate, "window_s": window, "rounds": rounds,
            "sim_rate_without": a.tolist(), "sim_rate_with": b.tolist(),
            "ticks_per_s_without": float(np.median(a) * control_rate), "ticks_per_s_with": float(np.median(b) * control_rate),
            "overhead_percent": float(100 * (1 - np.median(b) / np.median(a))),
            "sim_rate_null_subscriber": c.tolist(), "ticks_per_s_null_subscriber": float(np.median(c) * control_rate),
            "null_subscriber_overhead_percent": float(100 * (1 - np.median(c) / np.median(a))),
            "recorder_vs_null_subscriber_percent": float(100 * (1 - np.median(b) / np.median(c))),
            "null_subscriber_cpu_percent": null_cpu, "sim_cpu_percent_null": sim_cpu_null,
            "sim_cpu_us_per_tick_without": per_tick(a, sim_cpu_without), "sim_cpu_us_per_tick_null": per_tick(c, sim_cpu_null),
            "sim_cpu_us_per_tick_with": per_tick(b, sim_cpu_with),
            "recorded_msgs_per_s": counts, "recorder_cpu_percent": rec_cpu,
            "sim_cpu_percent_without": sim_cpu_without, "sim_cpu_percent_with": sim_cpu_with}, bags


def record_paced(probe: Probe, work: Path, seconds: float) -> Path:
    sim = snake("sim_node", "--ros-args", "-p", "terrain:=rubble", "-p", "seed:=1", "-p", "real_time_factor:=1.0", log=work / "sim_paced.log")
    bag = work / "paced"
    try:
        log = work / "rec_paced.log"
        rec = snake("record", "-o", str(bag), *sum((["--exclude", t] for t in CONTROL_TOPICS), []), log=log)
        wait_for_text(log, "recording /snake/joint_states", 60)
        time.sleep(seconds)
        stop(rec)
    finally:
        stop(sim)
    return bag


def replay_timing(probe: Probe, bag: Path, work: Path) -> dict:
    from snake_bag.core.reader import BagReader

    with BagReader(bag) as reader:
        recorded = [(m.log_time, m.data.hex()) for m in reader.messages(["/snake/joint_states"])]
        rate = reader.message_count / max(reader.duration_ns / 1e9, 1e-9)
        total = reader.message_count
    pad = lambda h: h + "00" * (-(len(h) // 2) % 4)     # DDS pads CDR payloads to 4 bytes
    probe.joint_states = []
    log = work / f"replay_{bag.name}.log"
    proc = subprocess.run([sys.executable, "-m", "snake_cli.main", "replay", str(bag), "--json", "--delay", "3"],
                          cwd=REPO, capture_output=True, text=True, timeout=600)
    log.write_text(proc.stderr)
    if proc.returncode != 0:
        raise SystemExit(f"replay failed: {proc.stderr[-2000:]}")
    time.sleep(1.0)
    player = json.loads(proc.stdout.strip().splitlines()[-1])
    got = {pad(h): t for t, h in probe.joint_states}
    probe.joint_states = None
    pairs = [(lt, got[pad(h)]) for lt, h in recorded if pad(h) in got]
    rec_gap = np.diff([p[0] for p in pairs]) / 1e6
    got_gap = np.diff([p[1] for p in pairs]) / 1e6
    err = np.abs(got_gap - rec_gap)
    return {"bag": bag.name, "messages": total, "msgs_per_s": rate, "joint_states": len(recorded),
            "received": len(pairs), "send_error_median_ms": player["median_ms"], "send_error_p95_ms": player["p95_ms"],
            "send_error_max_ms": player["max_ms"],
            "spacing_error_median_ms": float(np.median(err)) if err.size else float("nan"),
            "spacing_error_p95_ms": float(np.percentile(err, 95)) if err.size else float("nan")}


def report(results: dict) -> str:
    """The markdown of the "bag" section, from the raw results."""
    over, replays, quick = results["overhead"], results["replay"], results["quick"]
    rounds, window = over["rounds"], over["window_s"]
    md = ["## Bag: recording overhead and replay timing (`bench/bag.py" + (" --quick" if quick else "") + "`)", "",
          f"Recording overhead on the free-running sim node (rubble, seed 1), {rounds} alternating windows of "
          f"{window:g} s without / with `snake record` (all topics):", "",
          table([["no subscriber to most topics", f"{over['ticks_per_s_without']:.0f}", ", ".join(f"{x:.2f}" for x in over["sim_rate_without"]),
                  f"{over['sim_cpu_us_per_tick_without']:.0f}", "-"],
                 ["a subscriber to every topic, discarding", f"{over['ticks_per_s_null_subscriber']:.0f}",
                  ", ".join(f"{x:.2f}" for x in over["sim_rate_null_subscriber"]), f"{over['sim_cpu_us_per_tick_null']:.0f}",
                  f"{np.median(over['null_subscriber_cpu_percent']):.1f}"],
                 ["the recorder (`snake record`)", f"{over['ticks_per_s_with']:.0f}", ", ".join(f"{x:.2f}" for x in over["sim_rate_with"]),
                  f"{over['sim_cpu_us_per_tick_with']:.0f}", f"{np.median(over['recorder_cpu_percent']):.1f}"]],
                ["condition", "control ticks/s (median)", "sim s per wall s, per window", "sim node CPU per tick (µs)",
                 "subscriber's CPU, % of a core"]), "",
          f"Sim node CPU per tick with the recorder vs without: "
          f"{100 * (over['sim_cpu_us_per_tick_with'] / over['sim_cpu_us_per_tick_without'] - 1):+.1f} % "
          f"(vs a discarding subscriber: {100 * (over['sim_cpu_us_per_tick_with'] / over['sim_cpu_us_per_tick_null'] - 1):+.1f} %); "
          f"with a free core for the recorder, this is the throughput cost.", "",
          f"Throughput ratios (noisy: the windows of one condition differ by up to 2x on this shared machine): a "
          f"discarding subscriber to every topic {over['null_subscriber_overhead_percent']:+.1f} %, the recorder vs the "
          f"discarding subscriber {over['recorder_vs_null_subscriber_percent']:+.1f} % (positive = slower).", "",
          f"**Recording overhead: {over['overhead_percent']:+.1f} %** of the sim node's free-running throughput "
          f"(goal <= 5 %); the recorder wrote {np.median(over['recorded_msgs_per_s']):.0f} messages/s using "
          f"{np.median(over['recorder_cpu_percent']):.1f} % of one core (median over windows); the sim node used "
          f"{np.median(over['sim_cpu_percent_without']):.0f} % / {np.median(over['sim_cpu_percent_with']):.0f} % of a core "
          f"without / with the recorder. On 2 cores shared with other jobs, the throughput ratio mostly measures "
          f"CPU contention: the recorder's own CPU share is the load-independent cost.", "",
          "Replay timing (`snake replay`, rate 1): the player's send time against its schedule, and the spacing of "
          "/snake/joint_states at a subscriber against the recorded spacing:", "",
          table([[r["bag"], r["messages"], f"{r['msgs_per_s']:.0f}", f"{r['send_error_median_ms']:.3f}", f"{r['send_error_p95_ms']:.3f}",
                  f"{r['spacing_error_median_ms']:.3f}", f"{r['spacing_error_p95_ms']:.3f}", f"{r['received']}/{r['joint_states']}"]
                 for r in replays],
                ["bag", "messages", "msgs/s", "send error median (ms)", "send p95 (ms)", "spacing error median (ms)",
                 "spacing p95 (ms)", "joint_states received"]), "",
          "Goal: <= 1 ms median. The machine is shared by several engineers' jobs: numbers are noisy."]
    return "\n".join(md)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short windows, fewer rounds (a smoke run)")
    parser.add_argument("--report-only", action="store_true", help="rewrite the section from bench/results/bag.json")
    args = parser.parse_args()
    if args.report_only:
        results = json.loads((REPO / "bench" / "results" / "bag.json").read_text())
        write_section("bag", report(results), results)
        return 0
    os.environ.update(isolated_ros_env())   # its own DDS domain, localhost only
    rounds, window, paced_s = (2, 3.0, 4.0) if args.quick else (4, 8.0, 15.0)
    probe = Probe()
    with tempfile.TemporaryDirectory(prefix="bench_bag_") as tmp:
        work = Path(tmp)
        over, bags = overhead(probe, work, rounds, window)
        paced = record_paced(probe, work, paced_s)
        replays = [replay_timing(probe, paced, work), replay_timing(probe, bags[-1], work)]
    probe.close()
    results = {"quick": args.quick, "overhead": over, "replay": replays}
    write_section("bag", report(results), results)
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
