"""The running graph under faults and load: a node killed with -9 mid-plan, a flood of action ids, many plans
in a row (workers and memory), each answered clearly, the rest of the graph going on."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from conftest import Processes, descendants, plan_end, plans, wait_for  # noqa: E402
from tools.probe import Probe  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from snake_ros import graph_names, messages  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402


pytestmark = pytest.mark.timeout(240)


START = 60.0   # s: bound on a node process coming up on a busy 2-core machine


FIGURES: dict[str, object] = {}


# --- helpers --------------------------------------------------------------------------------------------
def planner(processes: Processes, *extra: str):
    """A planner searching in its own process (inline): small, fast plans over two candidates."""
    return processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline",
                           "-p", "search:=greedy", "-p", "candidates:=[3,4]", "-p", "snapshot_timeout:=2.0", *extra)


def watch(probe: Probe) -> None:
    for topic, kind in (("/clock", Clock), ("joint_states", JointState), ("body_poses", PoseArray),
                        ("action_status", String), ("plan", String), ("planner_status", String)):
        probe.subscribe(topic, kind, graph_names.QOS[topic])


def matched_to_the_plan(probe: Probe) -> None:
    """Until the probe's subscriptions are matched with the executor's and the planner's publishers: a 6-action
    plan runs in seconds, and a probe that matches the executor later under load misses every `started` event
    of it (the likely cause of a CI run beside a burner, 25 Dec, waiting 60 s for the first action's `started`)."""
    for topic in ("action_status", "plan", "planner_status"):
        probe.wait_for_publisher(topic, START)


def clock(probe: Probe) -> float:
    msgs = probe.received("/clock")
    return messages.from_time(msgs[-1].clock) if msgs else -1.0


def statuses(probe: Probe, kind: str) -> list[dict]:
    return [s for s in probe.statuses() if s["event"] == kind]


def plan_ok(probe: Probe, timeout: float = 60.0) -> dict:
    n = len(plans(probe))
    answer = wait_for(lambda: try_call(probe, "planner/plan"), START, interval=0.5, message="planner/plan accepted")
    assert answer.success, answer.message
    return plan_end(probe, n, timeout)


_misses: dict[tuple[int, str], int] = {}


def try_call(probe: Probe, service: str):
    """A Trigger answer with success, or None. Short timeouts, retried by the caller: the endpoints of a node
    killed with -9 stay in the DDS discovery data until its participant lease expires (Fast DDS: 20 s), so a
    request may go to the dead node while the restarted one is not matched yet. One client per service, kept:
    a new client for each try met the same race every time (its request sent before the restarted server had
    matched it: 60 s without an answer under load, run 1 of 5)."""
    client = probe.client(Trigger, service)
    if not client.wait_for_service(timeout_sec=1.0):
        return None
    future = client.call_async(Trigger.Request())
    deadline = time.monotonic() + 5.0
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.01)
    if not future.done():
        client.remove_pending_request(future)
        misses = _misses[(id(client), service)] = _misses.get((id(client), service), 0) + 1
        if misses >= 3:   # (run 4 of 5, beside a burner: a kept client unanswered for 60 s) a fresh one then
            del _misses[(id(client), service)]
            probe.drop_client(Trigger, service)
        return None
    answer = future.result()
    return answer if answer.success else None


def assert_sane(probe: Probe) -> int:
    """Every joint state and body pose heard is finite and physical (no NaN, nothing 100 m away)."""
    n = 0
    for msg in probe.received("joint_states"):
        q = np.asarray(msg.position, dtype=float)
        assert q.size == 18 and np.all(np.isfinite(q)) and np.all(np.abs(q) <= 1.5708 + 0.2), q
        n += 1
    for msg in probe.received("body_poses"):
        x = messages.pose_array_positions(msg)
        assert x.shape == (10, 3) and np.all(np.isfinite(x)) and np.all(np.abs(x) < 100.0), x
        n += 1
    assert n > 0
    return n


def kill9(proc) -> float:
    os.kill(proc.pid, signal.SIGKILL)
    t = time.monotonic()
    proc.wait(timeout=10)
    return t


def alive(*procs) -> bool:
    return all(p.poll() is None for p in procs)


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS")


def record(name: str, value) -> None:
    FIGURES[name] = value
    print(f"FIGURE {name} = {value}")
    path = os.environ.get("SNAKE_RELIABILITY_FIGURES")   # a JSON file to collect the figures of a run
    if path:
        data = json.loads(Path(path).read_text()) if Path(path).exists() else {}
        data[name] = value
        Path(path).write_text(json.dumps(data, indent=1))


def planner_args_small() -> list[str]:
    return ["planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline", "-p", "search:=greedy",
            "-p", "depth:=1", "-p", "candidates:=[3,4]", "-p", "snapshot_timeout:=2.0"]


# --- load -----------------------------------------------------------------------------------------------
FLOOD = """
import json, sys, time
import rclpy
from rclpy.node import Node
from std_msgs.msg import Int32, String
from snake_ros import graph_names, messages
from sensor_msgs.msg import JointState
from geometry_msgs.msg import PoseArray
mode, rate, seconds, out = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
rclpy.init()
node = Node("flood_" + mode, namespace="snake")
if mode in ("publish", "noise"):   # `rate` ids per second for `seconds`, every 36th one out of range (35)
    # noise: the same flood on a topic nobody takes (the same load on the machine, none on the executor)
    topic = "atomic_action" if mode == "publish" else "flood_noise"
    pub = node.create_publisher(Int32, topic, graph_names.QOS["atomic_action"])
    deadline = time.monotonic() + 30
    while mode == "publish" and pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    # This side has matched the executor; its side may match this publisher a moment later, and what is sent
    # before that never reaches it (nor its count: a publisher's numbers before the first id the executor takes
    # may have gone to an executor that ran before it). Give discovery that moment.
    time.sleep(1.0)
    print("publishing", flush=True)
    msg, sent, t0 = Int32(), 0, time.monotonic()
    while (now := time.monotonic() - t0) < seconds:
        while sent < int(now * rate):
            msg.data = sent % 36
            pub.publish(msg)
            sent += 1
        time.sleep(0.0005)
    result = {"sent": sent, "seconds": time.monotonic() - t0}
    time.sleep(1.0)
else:                   # count action_status events for `seconds` (a deep queue: the counter may lag, not lose)
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    counts, seen = {}, {"n": 0, "min_seq": None, "max_seq": 0, "max_queue": 0}
    def on(msg):
        e = json.loads(msg.data)
        counts[e["event"]] = counts.get(e["event"], 0) + e.get("count", 1)
        seen["n"] += 1
        seen["min_seq"] = e["seq"] if seen["min_seq"] is None else min(seen["min_seq"], e["seq"])
        seen["max_seq"] = max(seen["max_seq"], e["seq"])
        seen["max_queue"] = max(seen["max_queue"], e["queue_length"])
    deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1_000_000, reliability=ReliabilityPolicy.RELIABLE)
    sub = node.create_subscription(String, "action_status", on, deep)
    deadline = time.monotonic() + 30
    while sub.get_publisher_count() == 0 and time.monotonic() < deadline:   # matched: nothing missed from here
        rclpy.spin_once(node, timeout_sec=0.05)
    print("counting", flush=True)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    result = {"counts": counts, **seen}
with open(out, "w") as f:
    json.dump(result, f)
node.destroy_node()
rclpy.try_shutdown()
"""


def _stop_latency(client) -> float:
    """One executor/stop call: seconds until its (successful) answer."""
    t0 = time.monotonic()
    future = client.call_async(Trigger.Request())
    while not future.done():
        assert time.monotonic() - t0 < 5.0, "executor/stop did not answer in 5 s"
        time.sleep(0.001)
    assert future.result().success
    return time.monotonic() - t0


def _idle_stop_p90(client, calls: int = 20) -> float:
    """The 90th percentile of executor/stop's answer time, nothing else asked of the executor."""
    times = []
    for _ in range(calls):
        times.append(_stop_latency(client))
        time.sleep(0.05)
    return float(np.percentile(times, 90))


def _read_line(proc, text: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if text in line:
            return
        if proc.poll() is not None:
            raise AssertionError(proc.stderr.read()[-2000:])
    raise AssertionError(f"no {text!r} in {timeout} s")


def _fates(stderr: str) -> dict[str, int]:
    """The executor's last 'ids: N done, N dropped, N rejected, N lost ..., N waiting or running ...; not
    counted: N numbered before the first id taken from a publisher, N taken while several ...' line."""
    import re
    m = re.findall(r"ids: (\d+) done, (\d+) dropped, (\d+) rejected, (\d+) lost before they were taken, (\d+) waiting"
                   r".*; not counted: (\d+) numbered before the first id taken from a publisher, (\d+) taken while", stderr)
    assert m, stderr[-2000:]
    return dict(zip(["done", "dropped", "rejected", "lost", "waiting", "before_first", "unattributed"], map(int, m[-1])))


# --- faults ---------------------------------------------------------------------------------------------
@pytest.mark.reliability("fault: kill -9 planner while the sim is paused",
                         "the pause is a lease: renewed while the planner searches, expires when it dies; the sim runs "
                         "on, the executor stays up; a restarted planner plans and executes")
def test_kill_9_planner_while_the_sim_is_paused_the_lease_expires(processes, probe):
    sim = processes.snake("sim_node", "--ros-args", "-p", "pause_lease:=2.0")
    executor = processes.snake("executor_node")
    watch(probe)
    first = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline",
                            "-p", "search:=exhaustive", "-p", "depth:=3")   # 44,135 simulations: minutes
    wait_for(lambda: clock(probe) > 0.5, START, message="the sim running")
    assert probe.call("planner/plan", Trigger, timeout=START).success
    wait_for(lambda: any(json.loads(m.data)["state"] == "searching" for m in probe.received("planner_status")), START,
             message="searching")
    frozen = clock(probe)
    time.sleep(5.0)   # 2.5 leases: the planner renews it
    assert clock(probe) == frozen, "the sim ran while the planner searched"
    killed = kill9(first)
    wait_for(lambda: clock(probe) > frozen, 2.0 + 3.0, interval=0.02, message="the sim resuming after the lease")
    resumed_after = time.monotonic() - killed
    assert alive(sim, executor)
    record("pause_lease_resume_after_planner_kill_s", round(resumed_after, 3))

    restarted = processes.snake(*planner_args_small())
    wait_for(lambda: restarted.poll() is not None or try_call(probe, "planner/cancel"), START, interval=0.2,
             message="the restarted planner")
    assert restarted.poll() is None, restarted.stderr.read()[-3000:]
    plan = plan_ok(probe)
    assert plan["state"] == "done" and len(plan["executed"]) == 1, plan["reason"]
    record("planner_kill_messages_checked", assert_sane(probe))
    assert alive(sim, executor)


@pytest.mark.reliability("fault: kill -9 sim during a plan",
                         "executor `halted` within its 1 s timeout, the plan fails naming the lost sim (joint_states lost, or its "
                         "sim/pause unanswered), a new plan fails "
                         "with '... (is sim_node running?)'; a restarted sim: `resumed`, a new plan runs")
def test_kill_9_sim_during_a_plan_executor_halts_planner_fails_clearly_and_both_rejoin(processes, probe):
    sim = processes.snake("sim_node")
    executor = processes.snake("executor_node")
    plan_node = planner(processes, "-p", "depth:=6", "-p", "action_timeout:=5.0")
    watch(probe)
    matched_to_the_plan(probe)
    n = len(plans(probe))
    assert probe.call("planner/plan", Trigger, timeout=START).success
    wait_for(lambda: statuses(probe, "started"), START, message="the first action started")
    killed = kill9(sim)
    halted = wait_for(lambda: statuses(probe, "halted"), 5, interval=0.01, message="halted")[0]
    halted_after = time.monotonic() - killed
    assert "no joint_states" in halted["reason"]
    failed = plan_end(probe, n, 15)
    # Whichever the planner meets first names the lost sim: the executor's halt, or (when the kill came just as
    # the first action started) the resume of the paused sim that no longer answers.
    assert failed["state"] == "failed" and ("joint_states lost" in failed["reason"] or
                                            "sim/pause did not answer" in failed["reason"]), failed["reason"]
    assert alive(executor, plan_node)
    record("sim_kill_executor_halted_after_s", round(halted_after, 3))

    n = len(plans(probe))
    wait_for(lambda: try_call(probe, "planner/plan"), 10, message="a new plan accepted")   # (the failed one winds down)
    no_sim = plan_end(probe, n, 15)
    # (a killed node's services stay discovered until its DDS lease ends: "did not answer", then "not available")
    assert no_sim["state"] == "failed" and "(is sim_node running?)" in no_sim["reason"], no_sim["reason"]

    processes.snake("sim_node")
    wait_for(lambda: statuses(probe, "resumed"), START, message="the executor resumed")
    plan = plan_ok(probe)
    assert plan["state"] == "done" and len(plan["executed"]) == 6, plan["reason"]
    assert alive(executor, plan_node)
    record("sim_kill_messages_checked", assert_sane(probe))


@pytest.mark.reliability("fault: kill -9 executor during a plan",
                         "the sim runs on (holding its last command); the plan fails after action_timeout naming the "
                         "executor; a restarted executor rejoins and a new plan runs")
def test_kill_9_executor_during_a_plan_the_sim_runs_on_and_a_restarted_executor_rejoins(processes, probe):
    sim = processes.snake("sim_node")
    executor = processes.snake("executor_node")
    plan_node = planner(processes, "-p", "depth:=6", "-p", "action_timeout:=3.0")
    watch(probe)
    matched_to_the_plan(probe)
    n = len(plans(probe))
    assert probe.call("planner/plan", Trigger, timeout=START).success
    wait_for(lambda: statuses(probe, "started"), START, message="the first action started")
    killed = kill9(executor)
    failed = plan_end(probe, n, 20)
    failed_after = time.monotonic() - killed
    assert failed["state"] == "failed" and "executor_node" in failed["reason"], failed["reason"]
    before = clock(probe)
    wait_for(lambda: clock(probe) > before + 0.5, 5, message="the sim running on")
    assert alive(sim, plan_node)
    record("executor_kill_plan_failed_after_s", round(failed_after, 3))

    restarted = processes.snake("executor_node")
    # The dead executor's subscription stays discovered until its DDS lease ends: wait for the new one to answer.
    wait_for(lambda: restarted.poll() is not None or try_call(probe, "executor/stop"), START, interval=0.2,
             message="the restarted executor")
    assert restarted.poll() is None, restarted.stderr.read()[-3000:]
    plan = plan_ok(probe)
    assert plan["state"] == "done" and len(plan["executed"]) == 6, plan["reason"]
    record("executor_kill_messages_checked", assert_sane(probe))


@pytest.mark.reliability("load: 10,000 ids/s at the executor",
                         "every id sent has one counted fate: sent = done + dropped + rejected + lost (ids overwritten "
                         "in DDS, counted from the publisher's sequence numbers, on action_status) + the numbers before "
                         "the first id taken (counted apart, in the exit line), exactly; queue bounded "
                         "(<= queue_size), RSS grows < 50 MB, executor/stop answered throughout: p90 within 5 x (at "
                         "least 250 ms) its p90 beside the same flood on a topic it does not take, every call < 1 s")
def test_flood_of_ids_keeps_the_executor_bounded_and_responsive(processes, probe, tmp_path):
    seconds = float(os.environ.get("SNAKE_FLOOD_SECONDS", "3"))
    rate = 10_000.0
    script = tmp_path / "flood.py"
    script.write_text(FLOOD)
    sim = processes.snake("sim_node")
    executor = processes.snake("executor_node")
    assert probe.call("executor/stop", Trigger, timeout=START).success   # up, and idle: "0 action(s) dropped"
    base = rss_mb(executor.pid)
    client = probe.node.create_client(Trigger, "executor/stop")
    assert client.wait_for_service(timeout_sec=10)
    # This run's reference: the same calls while the same flood goes to a topic the executor does not take.
    noise = processes.start(sys.executable, str(script), "noise", str(rate), "4.0", str(tmp_path / "noise.json"))
    _read_line(noise, "publishing", START)
    time.sleep(0.5)
    idle_p90 = _idle_stop_p90(client)
    noise.wait(timeout=30)
    counter = processes.start(sys.executable, str(script), "count", "0", str(seconds + 8.0), str(tmp_path / "count.json"))
    _read_line(counter, "counting", START)
    flood = processes.start(sys.executable, str(script), "publish", str(rate), str(seconds), str(tmp_path / "sent.json"))
    _read_line(flood, "publishing", START)
    latencies, peak = [], base
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        latencies.append(_stop_latency(client))
        peak = max(peak, rss_mb(executor.pid))
        time.sleep(0.1)
    flood.wait(timeout=30)
    assert probe.call("executor/stop", Trigger, timeout=10).success   # what still waits ends dropped
    counter.wait(timeout=60)
    assert alive(sim, executor)
    peak = max(peak, rss_mb(executor.pid))
    Processes.stop(executor)
    fates = _fates(executor.stderr.read())   # the executor's own count of every id's fate, logged as it stops
    sent = json.loads((tmp_path / "sent.json").read_text())
    count = json.loads((tmp_path / "count.json").read_text())
    c = count["counts"]
    heard_all = count["n"] == count["max_seq"] - count["min_seq"] + 1
    figures = {"seconds": round(sent["seconds"], 2), "ids_sent": sent["sent"],
               "ids_per_s": round(sent["sent"] / sent["seconds"]), "executor_fates": fates, "events": c,
               "status_heard": count["n"], "status_seq_range": [count["min_seq"], count["max_seq"]],
               "max_queue_length": count["max_queue"],
               "rss_base_mb": round(base, 1), "rss_peak_mb": round(peak, 1), "rss_growth_mb": round(peak - base, 1),
               "stop_calls": len(latencies), "stop_latency_max_ms": round(1000 * max(latencies), 1),
               "stop_latency_median_ms": round(1000 * float(np.median(latencies)), 1),
               "stop_latency_p90_ms": round(1000 * float(np.percentile(latencies, 90)), 1),
               "reference_stop_latency_p90_ms": round(1000 * idle_p90, 1),
               "ids_taken_per_s": round((fates["done"] + fates["dropped"] + fates["rejected"]) / sent["seconds"])}
    record("flood", figures)
    assert sent["sent"] >= 0.9 * rate * seconds
    # Every id sent has exactly one counted fate (issue 15 item 14: 86 % used to vanish in DDS, uncounted).
    assert fates["waiting"] == 0
    # (one publisher: nothing taken while several were matched; its numbers before the first id taken, if any,
    # are counted apart: sent before the executor's side matched it, or overwritten before the first take)
    assert fates["unattributed"] == 0, figures
    assert sent["sent"] == fates["done"] + fates["dropped"] + fates["rejected"] + fates["lost"] + fates["before_first"], figures
    assert fates["dropped"] > 0 and fates["rejected"] > 0   # the queue overflows; every 36th id is out of range
    if heard_all:   # and so on action_status (when the counter heard every event: seq without a gap)
        assert sent["sent"] == c.get("done", 0) + c.get("dropped", 0) + c.get("rejected", 0) + c.get("lost", 0), figures
    assert count["max_queue"] <= 32
    assert peak - base < 50.0
    # The goal is 100 ms (met on a quiet machine); on this shared 2-core machine (sim, executor, flood, counter,
    # the test and other jobs: load average 10-15) the bound that holds is relative to the executor's answer
    # beside the same flood on a topic it does not take (the difference: the executor's own work, thousands of
    # ids a second, and the status events the counter decodes): 5 x that, 250 ms at least; every call < 1 s.
    bound = max(0.25, 5 * idle_p90)
    slowest = sorted(round(1000 * t) for t in latencies)[-5:]   # (ms: shown when the bound fails)
    assert float(np.percentile(latencies, 90)) < bound and max(latencies) < max(1.0, 10 * idle_p90), (slowest, figures)


@pytest.mark.reliability("load: plans in a row",
                         "SNAKE_PLANS plans (CI 30, figures 100) each done; no worker process or memory leak")
def test_many_plans_in_a_row_leak_no_workers_and_no_memory(processes, probe):
    count = int(os.environ.get("SNAKE_PLANS", "30"))
    # Paced (real time): free-running, the sim can publish more than the planner's 600-state window between
    # an action's last state and its `done` on a loaded machine (then that plan fails to measure; seen at plan 27).
    processes.snake("sim_node")
    processes.snake("executor_node")
    node = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=local", "-p", "workers:=1",
                           "-p", "search:=greedy", "-p", "depth:=1", "-p", "candidates:=[3,4]")
    probe.subscribe("plan", String, graph_names.QOS["plan"])
    t0 = time.monotonic()
    rss, workers = [], []
    for k in range(count):
        plan = plan_ok(probe)
        assert plan["state"] == "done" and len(plan["executed"]) == 1, (k, plan["reason"])
        workers.append(len(descendants(node.pid)))
        rss.append(rss_mb(node.pid) + sum(rss_mb(p) for p in descendants(node.pid) if Path(f"/proc/{p}").exists()))
    warm = min(5, count - 1)
    figures = {"plans": count, "wall_s": round(time.monotonic() - t0, 1), "workers_first": workers[0],
               "workers_max": max(workers), "workers_last": workers[-1], "rss_mb_after_warmup": round(rss[warm], 1),
               "rss_mb_last": round(rss[-1], 1), "rss_growth_mb": round(rss[-1] - rss[warm], 1)}
    record("plans_in_a_row", figures)
    assert max(workers) == workers[0] == workers[-1], workers
    assert rss[-1] - rss[warm] < 20.0, figures
