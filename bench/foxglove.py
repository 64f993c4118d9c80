"""Benchmark of foxglove_node (section "foxglove" of docs/performance.md): the free-running sim node's tick
rate (rubble, seed 1, real_time_factor 0, so every message the sim sends is a cost) with foxglove_node
serving the graph to no client and to one client that subscribes to everything and then stops reading (a
frozen viewer), side by side in one run: short windows, the two conditions in ABBA order round after round
(a drift of the machine's load cancels), each stalled window paired with its round's no-client window; once
free-running and once paced (real_time_factor 1, as the demo runs: 60 ticks/s if it keeps up).
With --reading, a third condition: a client that reads everything.

Beside the tick rate: the sim node's CPU share (CPU seconds per wall second: what the machine's other jobs
left it) and its CPU per tick (the load-independent cost of the node beside it), and the voluntary context
switches per tick (a sim that blocks on anything shows them); the drops foxglove_node counted for the
stalled client (its summary line).

    .venv/bin/python bench/foxglove.py [--rounds 8] [--window 4] [--reading] [--real-time-factors 0,1]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO), str(REPO / "bench")]

from _report import table, write_section  # noqa: E402
from bag import Probe, cpu_seconds, snake, stop  # noqa: E402  (the recorder benchmark's helpers)
from snake_cli.common import isolated_ros_env  # noqa: E402  (its own DDS domain, localhost only)
from tools.foxglove_client import FoxgloveClient, free_port  # noqa: E402  (shared with the tests)

NO_CLIENT, STALLED, READING = "no client", "one client stalled", "one client reading"


def context_switches(pid: int) -> int:
    """Voluntary context switches of a process so far (it waited for something: I/O, a lock, a sleep)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("voluntary_ctxt_switches:"):
            return int(line.split()[1])
    return 0


def connect(port: int, timeout: float = 90.0, small_buffer: bool = False) -> FoxgloveClient:
    deadline = time.monotonic() + timeout
    while True:
        try:
            return FoxgloveClient(f"ws://127.0.0.1:{port}", connect_timeout=10, small_buffer=small_buffer)
        except Exception:   # noqa: BLE001 - not listening yet
            if time.monotonic() > deadline:
                raise SystemExit(f"bench/foxglove.py: foxglove_node did not listen on {port}")
            time.sleep(0.5)


def all_topics(client: FoxgloveClient, timeout: float = 60.0) -> list[str]:
    """The advertised topics once the sim's are there and nothing new came for 2 s."""
    deadline, seen, since = time.monotonic() + timeout, 0, time.monotonic()
    while time.monotonic() < deadline:
        n = len(client.topics())
        if n != seen:
            seen, since = n, time.monotonic()
        elif n >= 7 and time.monotonic() - since > 2.0:
            break
        time.sleep(0.2)
    return sorted(client.topics())


KEYS = ("ticks", "sim_cpu", "cpu_us_per_tick", "switches_per_tick", "fox_cpu", "received")


def measure(rtf: float, conditions: list[str], rounds: int, window: float, control_rate: float, work: Path) -> dict:
    """One sim node at real-time factor `rtf` with foxglove_node; `rounds` ABBA rounds of the conditions."""
    port = free_port()
    sim = snake("sim_node", "--ros-args", "-p", f"real_time_factor:={rtf}", "-p", "terrain:=rubble", "-p", "seed:=1",
                log=work / f"sim_{rtf:g}.log")
    fox_log = work / f"foxglove_{rtf:g}.log"
    fox = snake("foxglove_node", "--port", str(port), "--ros-args", "-p", "stats_period:=0.0", log=fox_log)
    probe = Probe()
    rows: dict[str, dict[str, list[float]]] = {c: {k: [] for k in KEYS} for c in conditions}
    try:
        first = connect(port)
        topics = all_topics(first)
        first.close()
        time.sleep(3.0)   # the sim settles (PyBullet warm-up, discovery)
        for r in range(rounds):
            order = conditions if r % 2 == 0 else conditions[::-1]   # ABBA: a linear drift cancels in pairs
            for condition in order:
                client = None
                if condition != NO_CLIENT:
                    client = connect(port, small_buffer=condition == STALLED)
                    all_topics(client)
                    client.subscribe(*topics)
                    time.sleep(1.0)
                    if condition == STALLED:
                        client.stall()
                        time.sleep(2.5)   # the socket buffers fill, the node notices (1 s checks): the stall is on
                else:
                    time.sleep(1.0)       # the previous client's connection is gone
                n0 = len(client.messages) if client else 0
                c0, f0, v0, t0 = cpu_seconds(sim.pid), cpu_seconds(fox.pid), context_switches(sim.pid), time.monotonic()
                w0, s0 = probe.clock
                time.sleep(window)
                w1, s1 = probe.clock
                dt = time.monotonic() - t0
                ticks = (s1 - s0) * control_rate            # sim ticks in the window (from /clock)
                row = rows[condition]
                row["ticks"].append(ticks / (w1 - w0) if w1 > w0 else float("nan"))
                row["sim_cpu"].append(100 * (cpu_seconds(sim.pid) - c0) / dt)
                row["cpu_us_per_tick"].append(1e6 * (cpu_seconds(sim.pid) - c0) / max(ticks, 1.0))
                row["switches_per_tick"].append((context_switches(sim.pid) - v0) / max(ticks, 1.0))
                row["fox_cpu"].append(100 * (cpu_seconds(fox.pid) - f0) / dt)
                row["received"].append((len(client.messages) - n0) / dt if client else 0.0)
                if client is not None:
                    client.close()
                print(f"rtf {rtf:g} round {r + 1} {condition}: {row['ticks'][-1]:.0f} ticks/s, sim {row['sim_cpu'][-1]:.0f} % CPU, "
                      f"{row['cpu_us_per_tick'][-1]:.0f} us/tick, {row['switches_per_tick'][-1]:.2f} switches/tick, "
                      f"foxglove_node {row['fox_cpu'][-1]:.1f} % CPU, client got {row['received'][-1]:.0f} msgs/s", flush=True)
    finally:
        probe.close()
        codes = {"foxglove_node": stop(fox), "sim_node": stop(sim)}
    log = fox_log.read_text(errors="replace").strip().splitlines()
    summary = next((line for line in reversed(log) if line.startswith("foxglove_node: ws://")), "")
    dropped = summary.split("messages dropped per client (not sent while it did not read): ")[-1] if summary else "?"
    med = {c: {k: float(np.median(v)) for k, v in rows[c].items()} for c in conditions}
    base = {k: np.array(rows[NO_CLIENT][k]) for k in KEYS}

    def paired(c: str, k: str, q: float = 50) -> float:
        """The q-th percentile over rounds of (condition / that round's no-client window) - 1, in %."""
        return float(100 * (np.percentile(np.array(rows[c][k]) / base[k], q) - 1))
    change = {c: {k: paired(c, k) for k in ("ticks", "sim_cpu", "cpu_us_per_tick")} for c in conditions}
    iqr = [paired(STALLED, "ticks", 25), paired(STALLED, "ticks", 75)]
    return {"real_time_factor": rtf, "topics": topics, "raw": rows, "median": med, "paired_change_percent": change,
            "paired_tick_ratio_iqr_percent": iqr, "exit_codes": codes, "node_summary": summary, "dropped": dropped}


def section(m: dict, conditions: list[str], rounds: int, window: float) -> list[str]:
    med, change, rows = m["median"], m["paired_change_percent"], m["raw"]
    st, (q1, q3) = change[STALLED], m["paired_tick_ratio_iqr_percent"]
    mode = "free-running (real_time_factor 0: every message the sim sends is a cost)" if m["real_time_factor"] == 0 \
        else f"paced (real_time_factor {m['real_time_factor']:g}, as `make demo` runs it: 60 ticks/s when it keeps up)"
    return [f"**Sim {mode}.**", "",
            table([[c, f"{med[c]['ticks']:.1f}", ", ".join(f"{x:.0f}" for x in rows[c]["ticks"]),
                    f"{change[c]['ticks']:+.1f} %", f"{med[c]['sim_cpu']:.0f} ({change[c]['sim_cpu']:+.1f} %)",
                    f"{med[c]['cpu_us_per_tick']:.0f} ({change[c]['cpu_us_per_tick']:+.1f} %)",
                    f"{med[c]['switches_per_tick']:.2f}", f"{med[c]['fox_cpu']:.1f}",
                    f"{med[c]['received']:.0f}" if c != NO_CLIENT else "-"] for c in conditions],
                  ["condition", "sim ticks/s (median)", "per window (round order)", "tick rate vs no client (paired)",
                   "sim CPU % (paired change)", "sim CPU µs per tick (paired change)", "sim voluntary switches per tick",
                   "foxglove_node CPU % of a core", "client received msgs/s"]), "",
            f"A stalled client: tick rate **{st['ticks']:+.1f} %** against no client (median of {rounds} pairs, "
            f"interquartile range {q1:+.1f} % to {q3:+.1f} %), CPU per tick {st['cpu_us_per_tick']:+.1f} %, CPU share "
            f"{st['sim_cpu']:+.1f} %; foxglove_node's drops for the stalled clients (address, messages not sent to it): "
            f"{m['dropped']}.", ""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--window", type=float, default=4.0, help="seconds per measured window")
    parser.add_argument("--reading", action="store_true", help="also a client that reads everything")
    parser.add_argument("--real-time-factors", default="0,1", help="the sim's real_time_factor, one run each (default 0,1)")
    args = parser.parse_args()
    from snake_sim_node.core.spec import WorldSpec

    conditions = [NO_CLIENT, STALLED] + ([READING] if args.reading else [])
    control_rate = WorldSpec.load("rubble", 1).physics.control_rate
    os.environ.update(isolated_ros_env())
    work = Path(tempfile.mkdtemp(prefix="bench_foxglove_"))
    runs = [measure(float(rtf), conditions, args.rounds, args.window, control_rate, work)
            for rtf in args.real_time_factors.split(",")]
    md = ["## Foxglove live view: the sim's tick rate with a stalled client (`bench/foxglove.py`)", "",
          f"The sim node (rubble, seed 1) with foxglove_node serving every topic, side by side in one run: {args.rounds} "
          f"rounds of {args.window:g} s windows, the conditions in ABBA order (no client; a client that subscribed "
          f"to all {len(runs[0]['topics'])} channels and stopped reading, a frozen viewer, its socket full before "
          "the window starts), each stalled window paired with its round's no-client window. Goal: a stalled client "
          "lowers the sim's tick rate by no more than 5 %.", ""]
    for m in runs:
        md += section(m, conditions, args.rounds, args.window)
    md += ["foxglove_node stops sending to a client once its TCP send queue stays full (checked every second) and "
           "counts, per client, what it did not send (its log and summary line); before that the SDK's bounded "
           "per-client queue drops its oldest. It takes from DDS keep-last on its own schedule, so no publisher waits "
           "for it: what a stalled client could cost the sim itself is its CPU per tick and its voluntary context "
           "switches per tick. The free-running tick rate follows the CPU share the machine's other jobs leave the "
           "sim on these 2 shared cores (the CPU share column moves with it)."]
    results = {"rounds": args.rounds, "window_s": args.window, "control_rate": control_rate, "runs": runs}
    write_section("foxglove", "\n".join(md), results)
    print("\n".join(md))


if __name__ == "__main__":
    main()
