"""`snake traverse` interrupted, faulted and loaded: SIGINT / SIGTERM / SIGKILL mid-run, a node that dies, a
simulator that will not pause, bad options, a busy machine - a partial summary, every node stopped, the bag readable."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import ast
from pathlib import Path

import pytest

from conftest import REPO, process_gone, run_snake, still_running, wait_for, Processes, children, plan_end


pytestmark = pytest.mark.timeout(300)


START = 90.0


# --- snake traverse options (item 10) ---------------------------------------------------------------------
@pytest.mark.reliability("CLI arguments", "traverse --real-time-factor nan / -1 / 1e9, --timeout -1 / 0 / nan: "
                                          "one-line error, exit 2, nothing started or written")
@pytest.mark.parametrize("args", [["--real-time-factor", "nan"], ["--real-time-factor", "-1"],
                                  ["--real-time-factor", "1e9"], ["--timeout", "-1"], ["--timeout", "0"],
                                  ["--timeout", "nan"]])
def test_traverse_options_checked_before_anything_starts(tmp_path, args):
    out = tmp_path / "run"
    result = run_snake("traverse", "--seed", "1", "--out", str(out), *args)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert not out.exists()


# --- Ctrl-C on snake traverse, foreign messages on its topics (items 3a, 5) --------------------------------
@pytest.mark.reliability("shutdown", "SIGINT to a running `snake traverse` (its process group) while foreign payloads "
                                     "arrive on /snake/planner_status and /snake/plan: no traceback, a partial "
                                     "summary.json (cancelled), every node log free of tracebacks and context errors")
def test_sigint_to_a_running_traverse_leaves_a_partial_summary(tmp_path, ros_env):
    from tools.probe import Probe
    from std_msgs.msg import String

    from snake_ros import graph_names

    out = tmp_path / "run"
    err_path = tmp_path / "traverse.err"
    with open(err_path, "w") as err, open(tmp_path / "traverse.out", "w") as stdout:
        proc = subprocess.Popen([sys.executable, "-m", "snake_cli.main", "traverse", "--terrain", "rubble", "--seed", "11",
                                 "--depth", "30", "--tier", "3", "--beam", "3", "--ranker", "random", "--workers", "1",
                                 "--no-render", "--out", str(out)],
                                cwd=REPO, env=ros_env, stdout=stdout, stderr=err, start_new_session=True)
    probe = Probe(ros_env)
    try:
        # Running, with half the plan still to come: the payloads (2 s) and the signal land mid-run. (Waiting
        # for an "[executing]" line instead raced the end: the line comes every 10 s, and under load its first
        # "[executing]" was the last tier's, so the signal arrived during the baselines.)
        def mid_run() -> bool:
            done = [int(n) for n in re.findall(r"\] tier \d+/\d+  actions (\d+)/30", err_path.read_text())]
            return bool(done) and done[-1] <= 15
        wait_for(lambda: proc.poll() is not None or mid_run(), 240, interval=0.2, message="the traverse running")
        assert proc.poll() is None, err_path.read_text()[-3000:]
        for _ in range(5):   # a client must log and ignore what it cannot parse
            probe.publish("planner_status", String(data='{"schema": "someone/else@1"}'), graph_names.QOS["planner_status"])
            probe.publish("plan", String(data="[" * 10_000), graph_names.QOS["plan"])
            time.sleep(0.2)
        time.sleep(1.0)
        assert proc.poll() is None, err_path.read_text()[-3000:]
        os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=90)
    finally:
        probe.close()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    err = err_path.read_text()
    assert "Traceback" not in err and "ExternalShutdownException" not in err, err[-3000:]
    assert code == 1, err[-3000:]   # not done: interrupted
    summary = json.loads((out / "summary.json").read_text())
    assert summary["state"] == "cancelled" and "interrupted" in summary["reason"]
    for log in out.glob("*.log"):
        text = log.read_text()
        assert "Traceback" not in text and "context is invalid" not in text, f"{log.name}:\n{text[-3000:]}"
    assert "graph stopped (sim_node 0, executor_node 0, planner_node 0, recorder_node 0)" in err \
        or all(f"{n} 0" in err for n in ("sim_node", "executor_node", "planner_node", "recorder_node")), err[-2000:]


# --- the recorder sees the start of a run (item 16) -------------------------------------------------------
@pytest.mark.reliability("load", "snake traverse beside a CPU-burning process: the bag holds every id sent, from the "
                                 "first (traverse waits for the recorder's subscriptions before the plan starts); "
                                 "every node exits 0 at the end, no traceback in their logs")
def test_traverse_under_cpu_load_records_every_id(tmp_path, ros_env):
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
    try:
        out = tmp_path / "run"
        result = run_snake("traverse", "--terrain", "rubble", "--seed", "11", "--depth", "6", "--tier", "3",
                           "--beam", "3", "--ranker", "random", "--workers", "1", "--no-render", "--out", str(out),
                           "--json", timeout=600, env=ros_env)
    finally:
        os.kill(burner.pid, signal.SIGKILL)
        burner.wait(timeout=10)
    assert result.returncode == 0, result.stderr[-3000:]
    # every node exits 0 at the end of a normal run (item 3b: the executor crashed there), no traceback in any log
    assert "graph stopped (recorder_node 0, sim_node 0, executor_node 0, planner_node 0)" in result.stderr, result.stderr[-2000:]
    for log in out.glob("*.log"):
        assert "Traceback" not in log.read_text(), log.name
    summary = json.loads(result.stdout)
    from rosbags.highlevel import AnyReader
    with AnyReader([out / "bag"]) as reader:
        sent = [reader.deserialize(raw, c.msgtype).data
                for c, _, raw in reader.messages([c for c in reader.connections if c.topic == "/snake/atomic_action"])]
        statuses = [json.loads(reader.deserialize(raw, c.msgtype).data)
                    for c, _, raw in reader.messages([c for c in reader.connections if c.topic == "/snake/action_status"])]
    assert sent == summary["actions"] and len(sent) == 6
    assert [s["id"] for s in statuses if s["event"] == "queued"] == summary["actions"]


def _start_traverse(tmp_path: Path, env: dict[str, str] | None, *args: str) -> tuple[subprocess.Popen, Path]:
    """`snake traverse ARGS --out tmp/run` in its own session, stderr to a file (read while it runs)."""
    err_path = tmp_path / "traverse.err"
    with open(err_path, "w") as err, open(tmp_path / "traverse.out", "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "snake_cli.main", "traverse", *args, "--out", str(tmp_path / "run")],
                                cwd=REPO, env=env, stdout=out, stderr=err, start_new_session=True)
    return proc, err_path


def _stop(proc: subprocess.Popen) -> None:
    """SIGKILL what is left of the traverse's process group (only when the test failed before it ended)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


def _interrupt_when(proc: subprocess.Popen, err_path: Path, pattern: str, timeout: float) -> int:
    """SIGINT to the traverse's process group once `pattern` shows on its stderr; its exit code."""
    try:
        wait_for(lambda: proc.poll() is not None or re.search(pattern, err_path.read_text()), timeout, interval=0.1,
                 message=f"{pattern!r} on the traverse's stderr")
        assert proc.poll() is None, err_path.read_text()[-3000:]
        os.killpg(proc.pid, signal.SIGINT)
        return proc.wait(timeout=90)
    finally:
        _stop(proc)


def _ended_in_one_line(tmp_path: Path, err_path: Path, code: int) -> tuple[str, dict]:
    """A traverse that did not finish: no traceback, exit 1, a summary.json. (its stderr, the summary)"""
    err = err_path.read_text()
    assert "Traceback" not in err, err[-3000:]
    assert code == 1, err[-3000:]
    return err, json.loads((tmp_path / "run" / "summary.json").read_text())


# --- R4: the nodes' exit codes ------------------------------------------------------------------------------------
def _children(pid: int) -> dict[str, int]:
    """{node name: pid} of the traverse's child processes (from /proc, by parent pid)."""
    out = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) != pid:
                continue
            argv = (stat.parent / "cmdline").read_bytes().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        names = [a.decode().rsplit(".", 1)[-1] for a in argv if a.decode().endswith("_node")]   # `-m snake_sim_node.ros.sim_node`
        if names:
            out[names[0]] = int(stat.parent.name)
    return out


# --- SIGTERM to a running traverse (systemd, Docker, a CI runner's cancel) ------------------------------------
# A 30-action traverse whose plan runs long enough to be signalled while it executes.
MID_RUN_TRAVERSE = ("--terrain", "rubble", "--seed", "11", "--depth", "30", "--tier", "3", "--beam", "3",
                    "--ranker", "random", "--workers", "1", "--no-render")


def _actions_done(err_path: Path) -> list[int]:
    """The traverse's progress lines so far: actions executed of 30."""
    return [int(n) for n in re.findall(r"\] tier \d+/\d+  actions (\d+)/30", err_path.read_text())]


def _executing(proc: subprocess.Popen, err_path: Path) -> dict[str, int]:
    """Wait until the traverse of MID_RUN_TRAVERSE is executing (1-15 actions done); its four nodes' pids."""
    wait_for(lambda: proc.poll() is not None or (done := _actions_done(err_path)) and 1 <= done[-1] <= 15,
             START * 3, interval=0.2, message="the traverse executing")
    assert proc.poll() is None, err_path.read_text()[-3000:]
    nodes = _children(proc.pid)
    assert set(nodes) == {"sim_node", "executor_node", "planner_node", "recorder_node"}, nodes
    return nodes


# --- R2: Ctrl-C after the plan, and in process ----------------------------------------------------------------
@pytest.mark.reliability("shutdown", "SIGINT to `snake traverse --compare random` (through the graph and --no-ros) "
                                     "during the baselines (the plan done): exit 1, one line, no traceback; summary.json "
                                     "(interrupted during the baselines, the gait baseline kept) and plan.json written")
@pytest.mark.parametrize("mode", ["--no-ros", "graph"])
def test_sigint_during_the_baselines_writes_a_summary_saying_where(tmp_path, ros_env, mode):
    extra = ["--no-ros"] if mode == "--no-ros" else []
    proc, err_path = _start_traverse(tmp_path, ros_env, *extra, "--terrain", "rubble", "--seed", "11", "--depth", "6",
                                     "--tier", "3", "--beam", "3", "--workers", "1", "--compare", "random", "--no-render")
    err, summary = _ended_in_one_line(tmp_path, err_path, _interrupt_when(
        proc, err_path, r"baseline: the same search with a random ranker", 400))
    assert "interrupted during the baselines" in err, err[-2000:]
    assert summary["interrupted"] == "baselines" and "interrupted" in summary["reason"], summary["reason"]
    assert summary["state"] == "done" and summary["actions_executed"] == 6   # the plan itself had ended
    assert "gait" in summary["baselines"] and "random" not in summary["baselines"]   # what was done, kept
    plan = json.loads((tmp_path / "run" / "plan.json").read_text())
    assert plan["state"] == "done" and len(plan["executed"]) == 6


@pytest.mark.reliability("shutdown", "SIGINT to `snake traverse --no-ros` mid-plan: the plan cancelled (not exit 2 "
                                     "without a summary), exit 1, no traceback, summary.json cancelled / interrupted")
def test_sigint_to_an_in_process_traverse_leaves_a_partial_summary(tmp_path):
    proc, err_path = _start_traverse(tmp_path, None, "--no-ros", "--terrain", "rubble", "--seed", "11", "--depth", "60",
                                     "--tier", "3", "--beam", "3", "--workers", "1", "--no-render")
    _, summary = _ended_in_one_line(tmp_path, err_path, _interrupt_when(proc, err_path, r"\] tier \d+/\d+  actions [1-9]", 300))
    assert summary["state"] == "cancelled" and "interrupted" in summary["reason"], summary
    assert summary["interrupted"] == "plan", summary["interrupted"]   # was null (issue 28, item 7)
    assert summary["actions_executed"] < 60
    assert (tmp_path / "run" / "plan.json").is_file()


# --- R3: the client's spin --------------------------------------------------------------------------------------
@pytest.mark.reliability("shutdown", "no module spins with rclpy.spin / rclpy.spin_once itself: every spin goes through "
                                     "snake_ros.node_runner.spin, which stops on the signal flag between two short waits (the "
                                     "traverse client used spin_once)")
def test_no_module_spins_around_the_guarded_helper():
    found = []
    for path in sorted(p for pkg in ("snake_sim_node", "snake_planner_node", "snake_bag", "snake_cli")
                       for p in (REPO / pkg).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "rclpy"
                    and node.attr.startswith("spin")):
                found.append(f"{path.relative_to(REPO)}:{node.lineno} rclpy.{node.attr}")
            if isinstance(node, ast.ImportFrom) and node.module == "rclpy" and any(a.name.startswith("spin") for a in node.names):
                found.append(f"{path.relative_to(REPO)}:{node.lineno} from rclpy import spin...")
    assert not found, "\n".join(found)


@pytest.mark.reliability("fault: a node dies during `snake traverse`",
                         "kill -9 sim_node mid-run: the traverse says so on stderr, summary.json (failed, the reason "
                         "naming sim_node, `nodes` with its -9) is written, exit 1, no traceback")
def test_a_node_that_dies_during_a_traverse_fails_it_with_a_summary(tmp_path, ros_env):
    proc, err_path = _start_traverse(tmp_path, ros_env, "--terrain", "rubble", "--seed", "11", "--depth", "30",
                                     "--tier", "3", "--beam", "3", "--ranker", "random", "--workers", "1", "--no-render")
    try:
        wait_for(lambda: proc.poll() is not None or re.search(r"\] tier \d+/\d+  actions [1-9]", err_path.read_text()),
                 START * 3, interval=0.2, message="the traverse executing")
        assert proc.poll() is None, err_path.read_text()[-3000:]
        sim = _children(proc.pid)["sim_node"]
        os.kill(sim, signal.SIGKILL)
        code = proc.wait(timeout=120)
    finally:
        _stop(proc)
    err, summary = _ended_in_one_line(tmp_path, err_path, code)
    assert "did not exit 0: sim_node -9" in err, err[-2000:]
    assert summary["state"] == "failed" and "sim_node" in summary["reason"], summary["reason"]
    assert summary["nodes"]["sim_node"] == -9
    assert all(summary["nodes"][n] == 0 for n in ("executor_node", "planner_node", "recorder_node")), summary["nodes"]


# --- R7: no plan against a sim it could not pause -------------------------------------------------------------------
@pytest.mark.reliability("fault: sim/pause missing",
                         "no sim: the plan fails naming sim/pause after snapshot_timeout (not a silent search "
                         "against a moving sim); a sim started 3 s after the request is waited for and paused; "
                         "pause_sim false (a robot without it) plans without asking")
def test_a_plan_waits_for_sim_pause_and_fails_clearly_without_it(ros_env):
    from tools.probe import Probe
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names, messages
    from sensor_msgs.msg import JointState

    processes = Processes(ros_env)
    probe = Probe(ros_env)
    try:
        planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline",
                                  "-p", "search:=greedy", "-p", "candidates:=[3,4]", "-p", "depth:=1",
                                  "-p", "snapshot_timeout:=3.0", "-p", "action_timeout:=60.0")
        for topic, kind in (("plan", String), ("joint_states", JointState)):
            probe.subscribe(topic, kind, graph_names.QOS[topic])

        def sim_time() -> float:   # the stamp of the latest joint state (a paused sim re-publishes its frozen one)
            states = probe.received("joint_states")
            return messages.from_time(states[-1].header.stamp) if states else -1.0
        # No sim: the plan fails after the wait, naming sim/pause (it used to search on without pausing).
        assert probe.call("planner/plan", Trigger, timeout=START).success
        asked = time.monotonic()
        failed = plan_end(probe, 0, 30)
        assert failed["state"] == "failed" and "sim/pause is not available after 3 s" in failed["reason"], failed
        assert "(is sim_node running?)" in failed["reason"] and "pause_sim" in failed["reason"]
        assert time.monotonic() - asked > 2.5

        # A sim that comes up while the plan waits (snapshot_timeout 60 s): paused, and it stays paused while the plan
        # waits for an executor that is not there (its joint states' stamp stands still).
        request = SetParameters.Request(parameters=[Parameter(name="snapshot_timeout", value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=60.0))])
        assert all(r.successful for r in probe.call("planner_node/set_parameters", SetParameters, request=request).results)
        n = len(probe.received("plan"))
        assert probe.call("planner/plan", Trigger, timeout=START).success
        time.sleep(3.0)
        processes.snake("sim_node")
        wait_for(lambda: any(json.loads(m.data)["state"] == "executing" for m in probe.received("plan")[n:]), START,
                 message="the plan executing (waiting for an executor)")
        wait_for(lambda: sim_time() >= 0.0, START, message="joint states")
        frozen, heard = sim_time(), len(probe.received("joint_states"))
        time.sleep(2.0)
        assert len(probe.received("joint_states")) > heard and sim_time() == pytest.approx(frozen, abs=1e-6)
        assert probe.call("planner/cancel", Trigger, timeout=START).success
        plan_end(probe, n, 30)

        # pause_sim false (a robot without sim/pause): the plan does not ask, the sim runs on while it waits.
        request = SetParameters.Request(parameters=[Parameter(name="pause_sim", value=ParameterValue(
            type=ParameterType.PARAMETER_BOOL, bool_value=False))])
        assert all(r.successful for r in probe.call("planner_node/set_parameters", SetParameters, request=request).results)
        n = len(probe.received("plan"))
        wait_for(lambda: probe.call("planner/plan", Trigger, timeout=START).success, 30, interval=0.5,
                 message="a new plan accepted")
        wait_for(lambda: any(json.loads(m.data)["state"] == "executing" for m in probe.received("plan")[n:]), START,
                 message="the plan executing (waiting for an executor)")
        running = sim_time()
        wait_for(lambda: sim_time() > running + 0.5, 10, message="the sim running on")
        assert probe.call("planner/cancel", Trigger, timeout=START).success
        plan_end(probe, n, 30)
        assert planner.poll() is None
    finally:
        probe.close()
        processes.stop_all()


@pytest.mark.reliability("shutdown", "SIGTERM to a running `snake traverse` mid-plan, to its process or its process "
                                     "group, or SIGHUP (its terminal closed): the plan cancelled, summary.json and "
                                     "plan.json written (partial), exit 1 (as docs/usage.md says), every node exited 0 "
                                     "and none left running, no traceback")
@pytest.mark.parametrize("target", ["process", "group", "process-SIGHUP"])
def test_sigterm_to_a_running_traverse_leaves_a_partial_summary_and_no_node(tmp_path, ros_env, target):
    proc, err_path = _start_traverse(tmp_path, ros_env, *MID_RUN_TRAVERSE)
    try:
        nodes = _executing(proc, err_path)
        signum = signal.SIGHUP if target.endswith("SIGHUP") else signal.SIGTERM
        (os.killpg if target == "group" else os.kill)(proc.pid, signum)
        code = proc.wait(timeout=90)
    finally:
        _stop(proc)
    err, summary = _ended_in_one_line(tmp_path, err_path, code)
    assert "interrupted: cancelling the plan" in err, err[-2000:]
    assert summary["state"] == "cancelled" and "interrupted" in summary["reason"], summary["reason"]
    assert summary["interrupted"] == "plan", summary["interrupted"]   # was null (issue 28, item 7)
    assert 1 <= summary["actions_executed"] < 30
    assert summary["nodes"] == {"sim_node": 0, "executor_node": 0, "planner_node": 0, "recorder_node": 0}, summary["nodes"]
    plan = json.loads((tmp_path / "run" / "plan.json").read_text())
    assert plan["state"] == "cancelled" and len(plan["executed"]) == summary["actions_executed"]
    left = {name: pid for name, pid in nodes.items() if not process_gone(pid)}
    assert not left, f"still running after the traverse exited: {left}"
    for log in (tmp_path / "run").glob("*.log"):
        text = log.read_text()
        assert "Traceback" not in text and "context is invalid" not in text, f"{log.name}:\n{text[-3000:]}"


# --- item 18 for `snake traverse`: its nodes die with it, and the bag is recoverable -----------------------------
@pytest.mark.reliability("shutdown", "`snake traverse` SIGKILLed mid-plan: every node and search worker stops within "
                                     "30 s (none left as an orphan), and `snake bag recover` makes the run's bag "
                                     "readable, with the ids executed before the kill")
def test_nodes_die_with_a_sigkilled_traverse_and_the_bag_is_recoverable(tmp_path, ros_env):
    from snake_bag.core.reader import BagReader

    proc, err_path = _start_traverse(tmp_path, ros_env, *MID_RUN_TRAVERSE)
    nodes: dict[str, int] = {}
    workers: list[int] = []
    try:
        nodes = _executing(proc, err_path)
        workers = list(children(nodes["planner_node"]))
        assert workers, "the planner's search worker is running"
        proc.kill()
        proc.wait(timeout=10)
        try:
            wait_for(lambda: all(process_gone(pid) for pid in [*nodes.values(), *workers]), 30, interval=0.2,
                     message=f"every node gone after the traverse's SIGKILL ({nodes}, workers {workers})")
        except AssertionError as exc:
            raise AssertionError(f"{exc}; still running: {still_running([*nodes.values(), *workers])}") from None
    finally:
        for pid in [*nodes.values(), *workers]:   # by pid, whatever happened
            if not process_gone(pid):
                os.kill(pid, signal.SIGKILL)
        _stop(proc)
    bag = tmp_path / "run" / "bag"
    result = subprocess.run([sys.executable, "-m", "snake_cli.main", "bag", "recover", str(bag), "--json"],
                            cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["messages"] > 0
    with BagReader(bag) as reader:
        ids = list(reader.messages(["/snake/atomic_action"]))
    executed = max(_actions_done(err_path))
    assert len(ids) >= executed >= 1, f"{len(ids)} ids in the bag, {executed} actions reported executed"
