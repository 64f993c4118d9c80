"""Issue 15 "Hardening": hostile input and interrupted runs that used to crash (a traceback, exit 1, no
summary). Each case: a clear, specific answer, nothing half-written, every process stopped by its pid."""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time

import pytest

from conftest import REPO, process_gone, run_snake, still_running, wait_for

pytestmark = pytest.mark.timeout(300)
START = 90.0



# --- JSON depth (item 4) ----------------------------------------------------------------------------------
@pytest.mark.reliability("payload: JSON", "nested 100,000 deep (topic, snapshot, file): PayloadError naming the depth, "
                                          "no RecursionError")
@pytest.mark.parametrize("text", ["[" * 100_000, "{\"a\":" * 50_000, "[" * 33 + "]" * 33,
                                  '{"schema": "snake_atomic/action_status@1", "x": ' + "[" * 40 + "]" * 40 + "}"])
def test_deeply_nested_json_is_refused_without_recursion(text):
    import snake_msgs_json
    with pytest.raises(snake_msgs_json.PayloadError, match="levels deep"):
        snake_msgs_json.decode(text, "action_status")
    with pytest.raises(snake_msgs_json.PayloadError, match="levels deep"):
        snake_msgs_json.loads_bounded(text, "a file")


def test_brackets_inside_strings_do_not_count_as_nesting():
    import snake_msgs_json
    assert snake_msgs_json.nesting_depth('{"a": "[[[[[[[[[[\\"[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[", "b": [[1]]}') == 3
    assert snake_msgs_json.loads_bounded('{"a": "' + "[" * 1000 + '"}') == {"a": "[" * 1000}


@pytest.mark.reliability("payload: JSON", "'[' * 100000 on /snake/action_status: planner_node logs it and keeps serving")
def test_planner_survives_deeply_nested_json_on_action_status(processes, ros_env):
    from tools.probe import Probe
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline")
    probe = Probe(ros_env)
    try:
        assert probe.call("planner/cancel", Trigger, timeout=START).message == "nothing to cancel"
        probe.publish("action_status", String(data="[" * 100_000), graph_names.QOS["action_status"])
        probe.wait_for_subscriber("action_status")
        for _ in range(3):
            probe.publish("action_status", String(data="[" * 100_000), graph_names.QOS["action_status"])
        time.sleep(2.0)
        assert planner.poll() is None, planner.stderr.read()[-3000:]
        assert probe.call("planner/cancel", Trigger, timeout=20).message == "nothing to cancel"
    finally:
        probe.close()
    os.kill(planner.pid, signal.SIGINT)
    assert planner.wait(timeout=30) == 0
    err = planner.stderr.read()
    assert "Traceback" not in err and "RecursionError" not in err
    assert "levels deep" in err


def start_plan(probe, plan_id: int, timeout: float = START) -> str:
    """planner/plan, answered as plan `plan_id` started; its answer. The probe sends a request again when an
    answer is late (Fast DDS drops some to a just-made client on a loaded machine): the repeat of a request that
    did start the plan reads "already planning (plan <plan_id>)", which is the same start."""
    from std_srvs.srv import Trigger

    message = probe.call("planner/plan", Trigger, timeout=timeout).message
    assert f"plan {plan_id} started" in message or f"already planning (plan {plan_id})" in message, message
    return message


def fake_simulator(node, snapshot_success: bool, snapshot_message: str, resume_s: float = 0.0,
                   release: threading.Event | None = None) -> dict[str, list]:
    """sim/snapshot (always this answer) and sim/pause (its resume answered `resume_s` late, or when `release`
    is set) on `node`; the calls each received, as (time.monotonic(), request data)."""
    from std_srvs.srv import SetBool, Trigger

    release = release or threading.Event()
    calls: dict[str, list] = {"sim/snapshot": [], "sim/pause": []}

    def snapshot(request, response):
        calls["sim/snapshot"].append((time.monotonic(), None))
        response.success, response.message = snapshot_success, snapshot_message
        return response

    def pause(request, response):
        calls["sim/pause"].append((time.monotonic(), request.data))
        if not request.data:
            release.wait(resume_s)
        response.success, response.message = True, "paused" if request.data else "running"
        return response
    node.create_service(Trigger, "sim/snapshot", snapshot)
    node.create_service(SetBool, "sim/pause", pause)
    return calls


@pytest.mark.reliability("services: hostile answer", "a sim/snapshot answer nested 100,000 levels deep: the plan fails "
                                                   "with 'bad snapshot ... levels deep', the planner stays up, plans "
                                                   "again, exits 0 on SIGINT, no traceback")
def test_planner_survives_a_deeply_nested_snapshot_answer(processes, ros_env):

    from tools.probe import Probe
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    probe = Probe(ros_env)
    calls = fake_simulator(probe.node, True, "[" * 100_000)   # a foreign or broken simulator's answer
    probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline",
                              "-p", "search:=greedy", "-p", "depth:=1")
    try:
        assert probe.call("planner/cancel", Trigger, timeout=START).message == "nothing to cancel"
        for attempt in (1, 2):
            start_plan(probe, attempt)

            def failed() -> list[dict]:
                return [d for m in probe.received("planner_status") if (d := json.loads(m.data))["state"] == "failed"]
            wait_for(lambda: len(failed()) >= attempt, START, message=f"plan {attempt} failed")
            reason = failed()[-1]["reason"]
            assert "bad snapshot" in reason and "levels deep" in reason, reason
        assert len(calls["sim/snapshot"]) >= 2 and planner.poll() is None
    finally:
        probe.close()
    os.kill(planner.pid, signal.SIGINT)
    assert planner.wait(timeout=30) == 0
    err = planner.stderr.read()
    assert "Traceback" not in err and "RecursionError" not in err, err[-3000:]


# --- node parameter files (item 9) ------------------------------------------------------------------------
@pytest.mark.reliability("node start-up", "--params file that is not valid YAML: one line on stderr, exit 2, no traceback")
@pytest.mark.parametrize("node", ["sim_node", "executor_node", "planner_node"])
def test_node_params_file_not_yaml_is_one_line(tmp_path, ros_env, node):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/snake/sim_node:\n  ros__parameters: [unclosed\n  : : :\n")
    result = run_snake(node, "--params", str(bad), timeout=120, env=ros_env)
    assert result.returncode == 2, result.stderr[-2000:]
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip() and not line.startswith("pybullet build")]
    assert len(lines) == 1 and f"{node}: error: parameter file {bad} is not valid YAML (line" in lines[0], result.stderr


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


# --- planner parameters at set time (item 11) -------------------------------------------------------------
@pytest.mark.reliability("parameters: run time", "ros2 param set planner search bogus / candidates [99] / beam 0 / "
                                                 "model missing: refused at set time with the plan's reason, value unchanged")
def test_planner_parameters_rejected_at_set_time(processes, ros_env):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters
    from tools.probe import Probe

    def value(kind: str, v) -> ParameterValue:
        if kind == "string":
            return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)
        if kind == "ints":
            return ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY, integer_array_value=v)
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)

    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline")
    probe = Probe(ros_env)
    try:
        def set_one(name: str, kind: str, v):
            request = SetParameters.Request(parameters=[Parameter(name=name, value=value(kind, v))])
            return probe.call("/snake/planner_node/set_parameters", SetParameters, timeout=START, request=request).results[0]
        for name, kind, v, reason in [("search", "string", "bogus", "unknown search 'bogus'"),
                                      ("candidates", "ints", [99], "candidate actions must be distinct ids 0..34"),
                                      ("ranker", "string", "psychic", "unknown ranker"),
                                      ("model", "string", "/nonexistent.npz", "no such model file")]:
            result = set_one(name, kind, v)
            assert not result.successful and reason in result.reason, (name, result.reason)
        assert set_one("depth", "int", 9).successful
        got = probe.call("/snake/planner_node/get_parameters", GetParameters, timeout=20,
                         request=GetParameters.Request(names=["search", "candidates", "ranker", "depth"])).values
        assert got[0].string_value == "beam" and list(got[1].integer_array_value) == [-1]
        assert got[2].string_value == "all" and got[3].integer_value == 9
    finally:
        probe.close()
    assert planner.poll() is None


# --- plan right after cancel (item 12), plan logs (item 15) -----------------------------------------------
@pytest.mark.reliability("services", "plan, cancel after 1.5 s, plan again: accepted at once (not 'already planning'), "
                                     "plan 2 runs to its end; the planner logs start, each round and the end at INFO")
def test_plan_accepted_right_after_cancel_and_logged(processes, ros_env):
    from tools.probe import Probe
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    processes.snake("sim_node")
    processes.snake("executor_node")
    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline",
                              "-p", "search:=greedy", "-p", "depth:=4", "-p", "receding_horizon:=true")
    probe = Probe(ros_env)
    try:
        probe.subscribe("plan", String, graph_names.QOS["plan"])
        probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
        probe.call("executor/stop", Trigger, timeout=START)
        probe.call("sim/snapshot", Trigger, timeout=START)
        probe.call("planner/cancel", Trigger, timeout=START)
        first = probe.call("planner/plan", Trigger, timeout=20)
        assert first.success, first.message
        time.sleep(1.5)
        # cancelled while searching, the simulator paused: the cancelled plan must resume it as it ends
        wait_for(lambda: any(json.loads(m.data)["state"] == "searching" for m in probe.received("planner_status")),
                 60, message="plan 1 searching")
        assert probe.call("planner/cancel", Trigger, timeout=20).success
        t = time.monotonic()
        second = probe.call("planner/plan", Trigger, timeout=20)
        answered = time.monotonic() - t
        assert second.success and "plan 2 started" in second.message, second.message
        assert answered < 1.0, f"planner/plan took {answered:.2f} s"
        plans = lambda: [json.loads(m.data) for m in probe.received("plan")]   # noqa: E731
        end = wait_for(lambda: next((p for p in plans() if p["plan_id"] == 2 and p["state"] in ("done", "failed", "cancelled")),
                                    None), 180, message="plan 2's end")
        assert end["state"] == "done" and len(end["executed"]) == 4, end
        assert any(p["plan_id"] == 1 and p["state"] == "cancelled" for p in plans())
    finally:
        probe.close()
    os.kill(planner.pid, signal.SIGINT)
    assert planner.wait(timeout=30) == 0
    err = planner.stderr.read()
    assert "plan 2 started: greedy depth 4" in err, err[-3000:]
    # Every round at INFO, in order, from the step the previous ones reached, with the actions the plan holds.
    rounds = [(int(k), int(start), [int(a) for a in re.findall(r"-?\d+", ids)]) for k, start, ids in
              re.findall(r"\[INFO\] .*plan 2 round (\d+) from step (\d+): \d+ simulations in [\d.]+ s -> actions \[([^\]]*)\]", err)]
    assert [k for k, _, _ in rounds] == list(range(1, end["replans"] + 2)), err[-3000:]
    assert [start for _, start, _ in rounds] == [sum(len(a) for _, _, a in rounds[:i]) for i in range(len(rounds))]
    assert [a for _, _, ids in rounds for a in ids] == end["actions"], (rounds, end["actions"])
    # The end at INFO with the result line: the plan's own figures.
    final = end["final"]
    assert (f"plan 2 done: 4 of 4 actions executed, executed reward {final['executed_reward']:+.4f} vs predicted "
            f"{final['predicted_reward']:+.4f}, {end['evaluations']} simulations, {end['replans']} replans") in err, err[-3000:]
    assert re.search(r"\[INFO\] .*plan 2 done: ", err) and re.search(r"\[INFO\] .*plan 1 cancelled", err), err[-3000:]
    assert "Traceback" not in err


@pytest.mark.reliability("services", "a plan that has published its end (failed) while its thread still resumes a slow "
                                     "simulator: planner/plan at once is accepted (not 'already planning') and starts "
                                     "after that resume; exit 0 on SIGINT, no traceback")
def test_plan_accepted_as_soon_as_the_previous_one_has_said_it_ended(processes, ros_env):
    from tools.probe import Probe
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    resume_s = 3.0   # the fake simulator's resume answers this late: the plan thread outlives its "failed"
    sim, probe = Probe(ros_env, name="fake_sim"), Probe(ros_env)   # own executors: a slow answer blocks only sim
    pauses = fake_simulator(sim.node, False, "no clone here", resume_s)["sim/pause"]
    probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline",
                              "-p", "search:=greedy", "-p", "depth:=1", "-p", f"snapshot_timeout:={resume_s + 10}")
    try:
        assert probe.call("planner/cancel", Trigger, timeout=START).message == "nothing to cancel"
        start_plan(probe, 1)
        ended = lambda plan_id: [d for m in probe.received("planner_status")   # noqa: E731
                                 if (d := json.loads(m.data))["plan_id"] == plan_id and d["state"] == "failed"]
        wait_for(lambda: ended(1), START, message="plan 1 failed", interval=0.01)
        seen = time.monotonic()
        start_plan(probe, 2)
        wait_for(lambda: ended(2), START, message="plan 2 failed")
        resumes = [t for t, paused in pauses if not paused]
        # The race is real: plan 2 was asked for while plan 1's resume was still being answered.
        assert resumes and seen < resumes[0] + resume_s, (seen, resumes)
        # And plan 2 began (its first status) only once plan 1's resume was answered: it waited for the thread.
        began = min(t for t, m in probe.timed("planner_status") if json.loads(m.data)["plan_id"] == 2)
        assert began >= resumes[0] + resume_s, (began, resumes)
        assert "no clone here" in ended(2)[0]["reason"] and planner.poll() is None
    finally:
        probe.close()
        sim.close()
    os.kill(planner.pid, signal.SIGINT)
    assert planner.wait(timeout=30) == 0
    assert "Traceback" not in planner.stderr.read()


@pytest.mark.reliability("shutdown", "SIGINT while the plan thread waits for a simulator's resume that never comes: "
                                     "exit 0 within 8 s (it took the 10 s wind-down and a 5 s join, then destroyed the "
                                     "node under the waiting thread: once a SIGSEGV), no traceback")
def test_planner_signalled_while_its_resume_hangs_exits_promptly(processes, ros_env):
    from tools.probe import Probe
    from std_srvs.srv import Trigger

    sim, probe = Probe(ros_env, name="fake_sim"), Probe(ros_env)
    release = threading.Event()   # the fake simulator's resume answers only at the end of the test
    pauses = fake_simulator(sim.node, False, "no clone here", 300.0, release)["sim/pause"]
    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline",
                              "-p", "search:=greedy", "-p", "depth:=1", "-p", "snapshot_timeout:=10.0")
    try:
        assert probe.call("planner/cancel", Trigger, timeout=START).message == "nothing to cancel"
        start_plan(probe, 1)
        wait_for(lambda: any(not paused for _, paused in pauses), START, message="the resume asked for")
        time.sleep(0.5)   # the plan thread is inside the call
        signalled = time.monotonic()
        os.kill(planner.pid, signal.SIGINT)
        code = planner.wait(timeout=60)
        took = time.monotonic() - signalled
    finally:
        release.set()
        probe.close()
        sim.close()
    err = planner.stderr.read()
    assert code == 0 and "Traceback" not in err and "Fatal Python error" not in err, (code, err[-3000:])
    assert took < 8.0, f"planner_node took {took:.1f} s to stop: {err[-2000:]}"


# --- children die with their launcher (item 18) -----------------------------------------------------------
@pytest.mark.reliability("shutdown", "`snake launch` SIGKILLed: every node (and search worker) stops within 30 s, "
                                     "`snake bag recover` makes the recorder's bag readable, with joint states")
def test_nodes_die_with_a_sigkilled_launcher(processes, tmp_path):
    import re

    bag = tmp_path / "bag"
    err_path = tmp_path / "launch.err"
    with open(err_path, "w") as err:
        launcher = subprocess.Popen([sys.executable, "-m", "snake_cli.main", "launch", "--bag", str(bag), "--ros-args",
                                     "-p", "backend:=local", "-p", "workers:=1"],
                                    cwd=REPO, env=processes.env, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
    pids: dict[str, int] = {}
    try:
        def started():
            pids.update({m.group(1): int(m.group(2)) for m in
                         re.finditer(r"started (\w+) \(pid (\d+)\)", err_path.read_text())})
            return len(pids) == 4
        wait_for(started, START, message="the four nodes started")
        wait_for(lambda: (bag / "metadata.yaml").exists() or any(bag.glob("*.mcap")), START, message="the bag")
        time.sleep(5.0)   # the nodes are up (the planner's worker too)
        workers = [int(p) for p in os.listdir("/proc") if p.isdigit() and _parent(int(p)) == pids["planner_node"]]
        os.kill(launcher.pid, signal.SIGKILL)
        launcher.wait(timeout=10)
        try:
            wait_for(lambda: all(process_gone(pid) for pid in [*pids.values(), *workers]), 30, interval=0.2,
                     message=f"every node gone after the launcher's SIGKILL ({pids}, workers {workers})")
        except AssertionError as exc:
            raise AssertionError(f"{exc}; still running: {still_running([*pids.values(), *workers])}") from None
    finally:
        for pid in pids.values():   # by pid, whatever happened
            if not process_gone(pid):
                os.kill(pid, signal.SIGKILL)
    result = subprocess.run([sys.executable, "-m", "snake_cli.main", "bag", "recover", str(bag), "--json"],
                            cwd=REPO, env=processes.env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    from snake_bag.core.reader import BagReader
    with BagReader(bag) as reader:
        assert reader.topics.get("/snake/joint_states") and reader.topics["/snake/joint_states"].count > 0, \
            (result.stdout, reader.topics)


def _parent(pid: int) -> int:
    try:
        return int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1])
    except (FileNotFoundError, IndexError, ValueError):
        return -1


# --- oversize JointTrajectory (item 6) --------------------------------------------------------------------
def _rss_mb(pid: int) -> float:
    for line in open(f"/proc/{pid}/status").read().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return 0.0


@pytest.mark.reliability("topics: huge command", "a 200,000-point JointTrajectory: refused before it is decoded (a log "
                                                 "line with the size), joint_states gaps < 1 s, sim RSS + < 150 MB")
def test_oversize_trajectory_refused_before_decoding(processes, ros_env):
    import numpy as np
    from tools.probe import Probe

    from snake_ros import graph_names, messages
    from sensor_msgs.msg import JointState

    sim = processes.snake("sim_node")
    probe = Probe(ros_env)
    try:
        probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
        wait_for(lambda: len(probe.received("joint_states")) > 30, START, message="joint_states")
        names = [f"joint_{i}_{a}" for i in range(1, 10) for a in ("pitch", "yaw")]
        n = 200_000
        huge = messages.joint_trajectory(names, np.zeros((n, 18)), np.arange(1, n + 1) / 60.0, None)
        rss_before = _rss_mb(sim.pid)
        probe.publish("joint_commands", huge, graph_names.QOS["joint_commands"])
        t0 = time.monotonic()
        time.sleep(8.0)
        rss_after = _rss_mb(sim.pid)
        times = [t for t, _ in probe.timed("joint_states") if t > t0 - 0.5]
        gaps = np.diff(times)
        assert len(times) > 100 and gaps.max() < 1.0, f"joint_states gap {gaps.max():.2f} s after the huge command"
        assert rss_after - rss_before < 150, f"sim RSS {rss_before:.0f} -> {rss_after:.0f} MB"
    finally:
        probe.close()
    os.kill(sim.pid, signal.SIGINT)
    assert sim.wait(timeout=30) == 0
    err = sim.stderr.read()
    assert "joint_commands rejected before decoding" in err and "exceed the limit of 2097152 bytes" in err, err[-2000:]


# --- snake render arguments (item 8) ----------------------------------------------------------------------
@pytest.mark.reliability("CLI arguments", "render --fps 1e-5 / 1e9 / nan, -o into a missing folder: one-line error, exit 2, "
                                          "no file written, no folder created")
@pytest.mark.parametrize("extra, fragment", [(["--fps", "1e-5"], "--fps must be between"),
                                              (["--fps", "1e9"], "--fps must be between"),
                                              (["--fps", "nan"], "expected a positive number"),
                                              (["-o", "{missing}/deeper/f.gif"], "does not exist"),
                                              (["--plot", "{missing}/plot.png"], "does not exist")])
def test_render_bad_arguments_write_nothing(tmp_path, extra, fragment):
    from test_bag_files import simulated_bag

    bag = tmp_path / "sim"
    simulated_bag(bag, [15])
    before = sorted(p.name for p in bag.iterdir())
    missing = tmp_path / "missing"
    extra = [e.replace("{missing}", str(missing)) for e in extra]
    result = run_snake("render", str(bag), *extra, timeout=300)
    assert result.returncode == 2, result.stderr
    assert fragment in result.stderr and "Traceback" not in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert sorted(p.name for p in bag.iterdir()) == before, "nothing written beside the bag"
    assert not missing.exists()


# --- sim/reset during an action and during a plan (item 13) -----------------------------------------------
@pytest.mark.reliability("services", "sim/reset while an action runs: it is reported dropped ('interrupted: the "
                                     "simulator reported world reset'), never done; a plan it interrupts ends failed "
                                     "with that reason")
def test_reset_during_an_action_is_reported_interrupted(processes, ros_env):
    from tools.probe import Probe
    from std_msgs.msg import Int32, String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    processes.snake("sim_node")
    processes.snake("executor_node")
    processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline", "-p", "search:=greedy",
                    "-p", "candidates:=[3,4]", "-p", "depth:=6", "-p", "receding_horizon:=true")
    probe = Probe(ros_env)
    try:
        probe.subscribe("action_status", String, graph_names.QOS["action_status"])
        probe.subscribe("plan", String, graph_names.QOS["plan"])
        probe.call("executor/stop", Trigger, timeout=START)
        probe.call("sim/reset", Trigger, timeout=START)
        probe.call("planner/cancel", Trigger, timeout=START)
        events = lambda: [json.loads(m.data) for m in probe.received("action_status")]   # noqa: E731
        # 1. an id sent by hand
        probe.publish("atomic_action", Int32(data=3), graph_names.QOS["atomic_action"])
        probe.wait_for_subscriber("atomic_action")
        probe.publish("atomic_action", Int32(data=3), graph_names.QOS["atomic_action"])
        wait_for(lambda: any(e["event"] == "started" for e in events()), 30, message="the action started")
        assert probe.call("sim/reset", Trigger, timeout=20).success
        end = wait_for(lambda: next((e for e in events() if e["event"] in ("done", "dropped")), None), 30,
                       message="the action's end")
        assert end["event"] == "dropped" and "world reset" in end["reason"], end
        time.sleep(2.0)
        assert not any(e["event"] == "done" for e in events()), events()   # every id sent ended dropped
        assert sum(e["event"] == "queued" for e in events()) == sum(e["event"] == "dropped" for e in events())
        # 2. a plan
        n = len(events())
        assert probe.call("planner/plan", Trigger, timeout=20).success
        wait_for(lambda: any(e["event"] == "started" for e in events()[n:]), 120, message="the plan's first action")
        assert probe.call("sim/reset", Trigger, timeout=20).success
        plans = lambda: [json.loads(m.data) for m in probe.received("plan")]   # noqa: E731
        final = wait_for(lambda: next((p for p in plans() if p["state"] in ("done", "failed", "cancelled")), None), 60,
                         message="the plan's end")
        assert final["state"] == "failed" and "world reset" in final["reason"], final
    finally:
        probe.close()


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


# --- bounded JSON / YAML at every entry point (item 4) ----------------------------------------------------
DEEP_YAML = "[" * 100_000                                          # yaml recursed: RecursionError traceback
DEEP_BLOCK_YAML = "a:\n" + "".join(" " * (i + 1) + "- \n" for i in range(3000))


@pytest.mark.reliability("payload: JSON / YAML files", "plan.json / summary.json nested 100,000 deep or larger than the "
                                                       "limit, YAML nested (flow or block) 100,000 deep: PayloadError "
                                                       "naming the file, no RecursionError; legitimate files parse as before")
def test_json_and_yaml_files_are_read_bounded(tmp_path):
    import yaml

    import snake_msgs_json as sj

    for name, text, fragment in [("plan.json", "[" * 100_000, "levels deep"),
                                 ("summary.json", '{"a": ' * 50_000, "levels deep"),
                                 ("summary2.json", '{"reward": NaN}', "NaN"),
                                 ("deep.yaml", DEEP_YAML, "levels deep"),
                                 ("block.yaml", DEEP_BLOCK_YAML, "levels deep")]:
        path = tmp_path / name
        path.write_text(text)
        read = sj.read_yaml_file if name.endswith(".yaml") else sj.read_json_file
        with pytest.raises(sj.PayloadError, match=fragment) as err:
            read(path)
        assert str(path) in str(err.value)
    big = tmp_path / "big.json"
    with open(big, "wb") as f:          # a sparse file: its size is refused before anything is read
        f.truncate(sj.MAX_FILE_BYTES + 1)
    with pytest.raises(sj.PayloadError, match="exceeds the"):
        sj.read_json_file(big)
    with pytest.raises(sj.PayloadError, match="exceeds the"):
        sj.read_yaml_file(big)
    # the package's own YAML files (and a bag's metadata) read exactly as yaml reads them
    for path in sorted((REPO / "config").glob("*.yaml")):
        assert sj.read_yaml_file(path) == yaml.safe_load(path.read_text()), path.name
    summary = tmp_path / "ok.json"
    summary.write_text(json.dumps({"state": "done", "actions": [1, 2, 3], "nested": {"a": [[1]]}}))
    assert sj.read_json_file(summary)["actions"] == [1, 2, 3]


def _deep_bag(folder, how: str):
    """A bag whose metadata.yaml (or, with no metadata.yaml, its MCAP channel's QoS metadata) nests 100,000 deep."""
    from test_bag_files import simulated_bag

    simulated_bag(folder, [15])
    meta = folder / "metadata.yaml"
    if how == "metadata":
        meta.write_text("rosbag2_bagfile_information:\n  version: 9\n  topics: " + DEEP_YAML)
    elif how == "metadata_block":
        meta.write_text("rosbag2_bagfile_information:\n" + "".join(" " * (i + 2) + "- \n" for i in range(3000)))
    else:   # an MCAP file written by someone else, its channel's offered_qos_profiles a YAML bomb
        from mcap.writer import Writer
        meta.unlink()
        for f in folder.glob("*.mcap"):
            f.unlink()
        with open(folder / "foreign.mcap", "wb") as stream:
            w = Writer(stream)
            w.start(profile="ros2", library="test")
            sid = w.register_schema(name="std_msgs/msg/Int32", encoding="ros2msg", data=b"int32 data")
            cid = w.register_channel(topic="/x", message_encoding="cdr", schema_id=sid,
                                     metadata={"offered_qos_profiles": DEEP_YAML})
            w.add_message(channel_id=cid, log_time=1, publish_time=1, data=b"\x00\x01\x00\x00\x07\x00\x00\x00")
            w.finish()


@pytest.mark.reliability("payload: JSON / YAML files", "a bag whose metadata.yaml (flow or block) or MCAP QoS metadata "
                                                       "nests 100,000 deep: bag info / replay / render answer one line, "
                                                       "exit 2, no traceback (the player read it with a recursive parser)")
@pytest.mark.parametrize("how", ["metadata", "metadata_block", "mcap_qos"])
@pytest.mark.parametrize("command", [["bag", "info"], ["replay"]])
def test_bag_with_deeply_nested_metadata_is_one_line(tmp_path, ros_env, how, command):
    bag = tmp_path / "bag"
    _deep_bag(bag, how)
    result = run_snake(*command, str(bag), timeout=120, env=ros_env)
    assert result.returncode == 2, result.stderr[-2000:]
    assert "Traceback" not in result.stderr and "RecursionError" not in result.stderr, result.stderr[-2000:]
    assert "levels deep" in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr


@pytest.mark.reliability("node start-up", "--params file or a config_dir YAML nested 100,000 deep (flow or block): one "
                                          "line naming the file, exit 2, no RecursionError traceback; snake launch "
                                          "refuses it before starting a node")
@pytest.mark.parametrize("node", ["sim_node", "executor_node", "planner_node", "recorder_node", "launch"])
def test_node_parameter_and_config_files_nested_deep_are_one_line(tmp_path, ros_env, node):
    deep = tmp_path / "deep.yaml"
    deep.write_text("/snake/sim_node:\n  ros__parameters:\n    terrain: " + DEEP_YAML)
    if node == "recorder_node":
        args = ["recorder_node", "--ros-args", "--params-file", str(deep)]
    elif node == "launch":
        args = ["launch", "--params", str(deep), "--bag", str(tmp_path / "bag")]
    else:
        args = [node, "--params", str(deep)]
    result = run_snake(*args, timeout=120, env=ros_env)
    assert result.returncode == 2, result.stderr[-2000:]
    lines = [line for line in result.stderr.splitlines() if line.strip() and not line.startswith("pybullet build")]
    assert "Traceback" not in result.stderr and len(lines) == 1, result.stderr[-2000:]
    assert f"parameter file {deep} nests more than 32 levels deep" in lines[0], lines
    assert not (tmp_path / "bag").exists()
    if node in ("sim_node", "executor_node"):   # a config_dir whose robot.yaml is a block-nesting bomb
        config = tmp_path / "config"
        shutil.copytree(REPO / "config", config)
        (config / "robot.yaml").write_text(DEEP_BLOCK_YAML)
        result = run_snake(node, "--ros-args", "-p", f"config_dir:={config}", timeout=120, env=ros_env)
        lines = [line for line in result.stderr.splitlines() if line.strip() and not line.startswith("pybullet build")]
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr[-2000:]
        assert len(lines) == 1 and "robot.yaml nests more than 32 levels deep" in lines[0], lines


# --- the executor's status events and its count of lost ids (item 14), in the core -----------------------
@pytest.mark.reliability("load: executor queue", "ids overwritten before the executor took them are counted from "
                                                 "the publisher's sequence numbers (one publisher), not guessed with "
                                                 "several; what cannot be counted (numbers before a publisher's first "
                                                 "id taken, ids taken while several publishers were matched) is counted "
                                                 "apart and said; every event kind the core emits is a valid action_status")
def test_sequence_gaps_count_lost_ids_and_every_event_is_valid():
    import numpy as np

    import snake_msgs_json
    from snake_sim_node.core.actions import ActionSet
    from snake_sim_node.core.executor import ActionExecutor, SequenceGaps
    from snake_sim_node.core.robot import RobotModel

    gaps = SequenceGaps()
    assert [gaps.gap(s, 1) for s in (1, 2, 3, 10, 11, 50)] == [0, 0, 0, 6, 0, 38] and gaps.total == 44
    assert gaps.gap(1, 1) == 0 and gaps.gap(5, 1) == 3          # a new publisher (numbers start again)
    assert gaps.before_first == 0 and gaps.note == ""
    assert gaps.gap(5, 1) == 0 and gaps.gap(8, 1) == 2          # another, whose first id taken is its 5th:
    assert gaps.before_first == 4                                # 1..4 not taken here, counted apart, said
    gaps.gap(3, 1)
    assert "its number 3: its 2 earlier id(s) were not taken here" in gaps.note and gaps.before_first == 6
    assert not gaps.uncounted
    assert gaps.gap(9, 2) == 0 and "2 publishers" in gaps.note   # two publishers: not attributed, said once
    assert gaps.gap(20, 2) == 0 and gaps.note == "" and gaps.uncounted and gaps.unattributed == 2
    assert gaps.gap(30, 1) == 0 and gaps.gap(32, 1) == 1         # one again: counting restarts from its next id
    assert gaps.gap(40, 0) == 7                                  # the publisher left: its last ids still count
    assert gaps.gap(None, 1) == 0
    assert (gaps.total, gaps.before_first, gaps.unattributed) == (57, 6, 2)
    assert gaps.summary() == ("not counted: 6 numbered before the first id taken from a publisher, 2 taken while "
                              "several publishers were matched")
    late = SequenceGaps()   # the first id taken is a publisher's 22nd: the 21 before it may have gone to an
    assert late.gap(22, 1) == 0 and late.gap(24, 1) == 1   # executor that ran before this one: not lost, said apart
    assert (late.total, late.before_first) == (1, 21)

    robot = RobotModel.load(None)
    ex = ActionExecutor(robot, ActionSet.load(None, robot.pair_count), 60.0, queue_size=1)
    events = ex.submit(3, 0.0) + ex.submit(4, 0.0) + ex.submit(99, 0.0) + ex.lost(7, 0.0, "7 id(s) overwritten")
    q = np.zeros(robot.joint_count)
    _, started = ex.on_state(q, 0.0)
    _, finished = ex.on_state(q, 100.0)
    events += started + finished + ex.submit(5, 100.0) + ex.lost_states(101.0, 1.5)
    _, resumed = ex.on_state(q, 102.0)
    events += resumed
    kinds = [e["event"] for e in events]
    assert set(kinds) == {"queued", "dropped", "rejected", "lost", "started", "done", "halted", "resumed"}, kinds
    for event in events:   # the executor node publishes them without validating each again (its hot path)
        snake_msgs_json.validate(event, "action_status")
        assert snake_msgs_json.decode(snake_msgs_json.encode(event, "action_status", validate_first=False),
                                      "action_status") == event
    assert ex.lost(0, 0.0, "none") == []
    assert ex.totals["lost"] == 7 and "7 lost before they were taken" in ex.fates()


# --- snake launch: the recorder sees the first id (item 16) -----------------------------------------------
@pytest.mark.reliability("load", "snake launch beside a CPU-burning process, its recorder slow to discover topics "
                                 "(discovery_period 15 s, as a recorder whose discovery lags under load), a plan asked for the moment planner/plan exists: the bag "
                                 "holds every id sent, from the first (the planner waits for recorder_node_io)")
def test_launch_under_cpu_load_records_every_id_from_the_first(processes, tmp_path):
    from tools.probe import Probe
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    params = tmp_path / "params.yaml"
    params.write_text((REPO / "config" / "snake_params.yaml").read_text()
                      + "recorder_node:\n  ros__parameters:\n    discovery_period: 15.0\n")
    bag = tmp_path / "bag"
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
    launcher = processes.snake("launch", "--params", str(params), "--bag", str(bag), "--ros-args",
                               "-p", "ranker:=all", "-p", "backend:=inline", "-p", "search:=greedy",
                               "-p", "candidates:=[3,4]", "-p", "depth:=4", "-p", "receding_horizon:=true")
    probe = Probe(processes.env)
    try:
        probe.subscribe("plan", String, graph_names.QOS["plan"])
        answer = probe.call("planner/plan", Trigger, timeout=START)   # at the first moment it exists
        assert answer.success, answer.message
        end = wait_for(lambda: next((json.loads(m.data) for m in probe.received("plan")
                                     if json.loads(m.data)["state"] in ("done", "failed", "cancelled")), None),
                       240, message="the plan's end")
        assert end["state"] == "done" and len(end["executed"]) == 4, end
    finally:
        probe.close()
        os.kill(burner.pid, signal.SIGKILL)
        burner.wait(timeout=10)
    os.kill(launcher.pid, signal.SIGINT)
    assert launcher.wait(timeout=60) == 0, launcher.stderr.read()[-3000:]
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:
        sent = [reader.deserialize(raw, c.msgtype).data
                for c, _, raw in reader.messages([c for c in reader.connections if c.topic == "/snake/atomic_action"])]
        statuses = [json.loads(reader.deserialize(raw, c.msgtype).data)
                    for c, _, raw in reader.messages([c for c in reader.connections if c.topic == "/snake/action_status"])]
    assert sent == end["actions"], (sent, end["actions"])
    assert [s["id"] for s in statuses if s["event"] == "queued"] == end["actions"]


# --- a test graph never shares a domain with a running one ------------------------------------------------
@pytest.mark.reliability("isolation", "a session of more than 100 graphs (the full suite) gets a domain for every one: the "
                                      "first 100 all differ, then the record of given domains starts over (CI's 101st "
                                      "graph once failed with 'no free ROS domain')")
def test_more_graphs_than_domains_each_get_a_free_domain():
    from snake_cli.common import ISOLATED_DOMAINS, domains_in_use, isolated_ros_env

    given: set[int] = set()
    free = len(set(ISOLATED_DOMAINS) - domains_in_use())
    domains = [int(isolated_ros_env(given)["ROS_DOMAIN_ID"]) for _ in range(2 * len(ISOLATED_DOMAINS) + 5)]
    assert len(set(domains[:free])) == free             # none twice while another is free
    assert set(domains) <= set(ISOLATED_DOMAINS) and len(domains) == 2 * len(ISOLATED_DOMAINS) + 5


@pytest.mark.reliability("isolation", "ROS domains of tests and benchmarks: one with a live DDS participant on the machine "
                                      "(another test run's, a benchmark's) is never chosen; a clear error when none is free")
def test_an_isolated_domain_is_one_no_participant_uses(ros_env):
    import socket

    from snake_cli.common import DDS_DOMAIN_GAIN, DDS_PORT_BASE, ISOLATED_DOMAINS, domains_in_use, isolated_ros_env
    from tools.probe import Probe

    # A real participant (Fast DDS, localhost discovery) makes its domain in use, and only while it lives.
    domain = int(ros_env["ROS_DOMAIN_ID"])
    probe = Probe(ros_env)
    try:
        wait_for(lambda: domain in domains_in_use(), 20, message=f"domain {domain} seen in use")
    finally:
        probe.close()
    wait_for(lambda: domain not in domains_in_use(), 20, message=f"domain {domain} free again")

    # Every domain but one taken by a bound port (a participant's): that one is chosen, every time.
    spare, sockets = ISOLATED_DOMAINS[-1], []
    try:
        for d in ISOLATED_DOMAINS[:-1]:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.bind(("127.0.0.1", DDS_PORT_BASE + DDS_DOMAIN_GAIN * d + 10))
            except OSError:   # bound already: a participant of another run has it, in use all the same
                sock.close()
                continue
            sockets.append(sock)
        if spare in domains_in_use():
            pytest.skip(f"domain {spare} is in use on this machine")
        assert {isolated_ros_env()["ROS_DOMAIN_ID"] for _ in range(20)} == {str(spare)}
        # Given out before and the only one free: given again (a session of over 100 graphs once failed its
        # 101st), and the record starts over with it.
        given = {spare}
        assert isolated_ros_env(given)["ROS_DOMAIN_ID"] == str(spare) and given == {spare}
        # Every domain with a participant: a clear error.
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as last:
            try:
                last.bind(("127.0.0.1", DDS_PORT_BASE + DDS_DOMAIN_GAIN * spare + 10))
            except OSError:
                pytest.skip(f"domain {spare} was taken meanwhile")
            with pytest.raises(RuntimeError, match=r"no free ROS domain in 1\.\.100: every one has a DDS participant"):
                isolated_ros_env(set())
    finally:
        for sock in sockets:
            sock.close()


@pytest.mark.reliability("services: hostile answer", "planner/cancel after the plan has failed (its thread still resuming "
                                                     "the simulator): 'nothing to cancel', not 'cancelled'")
def test_cancel_after_a_failed_plan_says_there_is_nothing_to_cancel(processes, ros_env):
    from tools.probe import Probe
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    sim, probe = Probe(ros_env, name="fake_sim"), Probe(ros_env)
    fake_simulator(sim.node, False, "no clone here", resume_s=5.0)
    probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
    processes.snake("planner_node", "--ros-args", "-p", "backend:=inline", "-p", "search:=greedy", "-p", "depth:=1")
    try:
        start_plan(probe, 1)
        wait_for(lambda: [m for m in probe.received("planner_status") if json.loads(m.data)["state"] == "failed"],
                 START, message="plan 1 failed")
        answer = probe.call("planner/cancel", Trigger, timeout=START)
        assert answer.message == "nothing to cancel (plan 1 has ended)", answer.message
    finally:
        sim.close()
        probe.close()


@pytest.mark.reliability("services: hostile answer", "a snapshot whose physics.time_step is 1e-8 s (a world that would "
                                                     "take days to build): the plan fails at once naming the key")
def test_a_snapshot_with_a_tiny_time_step_fails_the_plan_naming_it(processes, ros_env):
    from snake_sim_node.core import clone
    from snake_sim_node.core.spec import WorldSpec
    from snake_sim_node.core.world import World
    from tools.probe import Probe
    from std_msgs.msg import String

    from snake_ros import graph_names

    with World(WorldSpec.load("flat", 0)) as world:
        data = clone.snapshot(world)
    data["spec"]["physics"]["time_step"] = 1e-8
    sim, probe = Probe(ros_env, name="fake_sim"), Probe(ros_env)
    fake_simulator(sim.node, True, json.dumps(data))
    probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
    processes.snake("planner_node", "--ros-args", "-p", "search:=greedy", "-p", "depth:=1", "-p", "workers:=1")
    try:
        start_plan(probe, 1)
        ended = lambda: [d for m in probe.received("planner_status")   # noqa: E731
                         if (d := json.loads(m.data))["state"] in ("failed", "done", "cancelled")]
        wait_for(ended, START, message="plan 1 ended")
        end = ended()[0]
        assert end["state"] == "failed" and "time_step" in end["reason"], end
    finally:
        sim.close()
        probe.close()
