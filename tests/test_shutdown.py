"""How every node and command stops on SIGINT, SIGTERM and SIGHUP (snake_ros.shutdown, node_runner): exit 0,
no traceback, within its bound, also during the imports and when stuck in C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from conftest import REPO, Processes, wait_for  # noqa: E402
from tools.foxglove_client import FoxgloveClient, free_port  # noqa: E402
from tools.probe import Probe  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from snake_ros import graph_names, shutdown  # noqa: E402


pytestmark = pytest.mark.timeout(300)


START = 90.0    # s: a node coming up on a busy 2-core machine


STOP = 30.0     # s: a node stopping after the signal


def _bag_for_replay(folder: Path, seconds: float = 120.0) -> None:
    """A bag that plays for `seconds`: a replay_node stays busy while the test signals it."""
    from rclpy.serialization import serialize_message

    from snake_bag.core import qos as qos_io
    from snake_bag.core.writer import BagWriter

    t = 1_800_000_000_000_000_000
    with BagWriter(folder) as w:
        w.add_topic("/chatter", "std_msgs/msg/String", [qos_io.profile(history="unknown", depth=0)])
        for i in range(int(seconds * 50)):
            t += 20_000_000
            w.write("/chatter", serialize_message(String(data=f"chatter {i}")), t)


def _start_graph(processes: Processes, bag: Path, out_bag: Path, fox_port: int) -> dict:
    procs = {
        "sim_node": processes.snake("sim_node", "--ros-args", "-p", "real_time_factor:=1.0"),
        "executor_node": processes.snake("executor_node"),
        # local backend with one worker process: the workers are in the planner's process group
        "planner_node": processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=local",
                                        "-p", "workers:=1", "-p", "search:=greedy", "-p", "depth:=20",
                                        "-p", "receding_horizon:=true"),
        "recorder_node": processes.snake("recorder_node", "--ros-args", "-p", f"bag:={out_bag}"),
        "replay_node": processes.snake("replay_node", "--ros-args", "-p", f"bag:={bag}", "-p", "delay:=0.0"),
        "foxglove_node": processes.snake("foxglove_node", "--port", str(fox_port)),
    }
    return procs


def _signal(proc, signum: int, group: bool) -> None:
    if proc.poll() is None:
        (os.killpg if group else os.kill)(proc.pid, signum)


def _finish(name: str, proc) -> tuple[int | None, str]:
    """Its exit code (None: still running STOP s after the signal, then killed) and its output."""
    try:
        code = proc.wait(timeout=STOP)
    except subprocess.TimeoutExpired:   # reported as a failure below; killed first, so its pipes close
        code = None
        proc.kill()
        proc.wait(timeout=10)
    out = (proc.stdout.read() if proc.stdout else "") + (proc.stderr.read() if proc.stderr else "")
    return code, out


def _connect(port: int):
    """A Foxglove client of foxglove_node on `port`, or None while the server is not up."""
    try:
        return FoxgloveClient(f"ws://127.0.0.1:{port}", connect_timeout=10)
    except Exception:   # noqa: BLE001 - not listening yet
        return None


POOL_UNDER_SIGINT = """
import os, signal, sys, time
from snake_planner_node.core.search.local_pool import LocalPool
if __name__ == "__main__":
    signal.signal(signal.SIGINT, lambda *a: None)    # the owner handles its own Ctrl-C (as the planner node does)
    pool = LocalPool(2)
    for _ in range(40):                              # Ctrl-C to the whole group while the workers import
        os.killpg(os.getpgrp(), signal.SIGINT)
        time.sleep(0.05)
    time.sleep(2.0)
    print("alive", [p.is_alive() for p in pool._procs], flush=True)
    pool.close()
"""


# (how started, seconds after the start): as `snake launch` / `snake traverse` start a node (`python -m MODULE`,
# SIGINT and SIGTERM blocked until its handler is in: child_options), from the very start; by hand - its
# console script, and `snake NODE` - after Python's own start-up (its `site`, with the ROS wheels' .pth, takes
# 0.05-0.15 s on this machine before any code of ours runs).
EARLY = [("launcher", 0.0), ("launcher", 0.1), ("launcher", 0.2), ("launcher", 0.3), ("launcher", 0.8),
         ("console script", 0.3), ("console script", 0.8), ("snake NODE", 0.3)]


STUCK_IN_C = """
import ctypes, sys
from snake_ros import shutdown
shutdown.install()
shutdown.exit_within(1.0, "stuck_in_c")
libc = ctypes.CDLL(None)
mutex = ctypes.create_string_buffer(64)      # zeroed: PTHREAD_MUTEX_INITIALIZER (glibc), a default mutex
libc.pthread_mutex_lock(mutex)
print("ready", flush=True)
libc.pthread_mutex_lock(mutex)   # locked again: the main thread never comes back to run the signal's handler
"""


def _signalled_run(tmp_path: Path, script: str, name: str) -> tuple[int, float, str]:
    """Run `script` (it prints "ready" when stuck as it means to be), SIGTERM it: (its exit code, the seconds
    from the signal to its exit, its stderr); killed when still running STOP s later."""
    path = tmp_path / f"{name}.py"
    path.write_text(script)
    proc = subprocess.Popen([sys.executable, str(path)], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        os.kill(proc.pid, signal.SIGTERM)
        start = time.monotonic()
        code = proc.wait(timeout=STOP)
        took = time.monotonic() - start
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    return code, took, proc.stderr.read()


def _exits_within_its_bound(tmp_path: Path, script: str, name: str) -> None:
    """`script`, SIGTERMed (_signalled_run), is forced out in its 1 s bound with exit code 124 (not 0: it did not
    stop by itself), saying so with the stack of the file it was stuck in, no traceback."""
    code, took, err = _signalled_run(tmp_path, script, name)
    assert code == shutdown.FORCED_EXIT_CODE == 124 and 1.0 <= took < STOP, (code, took, err[-2000:])
    assert f"{name}: still stopping 1 s after SIGTERM: exiting with code 124" in err, err[-2000:]
    assert f"{name}.py" in err and "Traceback" not in err, err[-2000:]   # the stack says where it was stuck


STUCK_AFTER_SIGTERM = """
import os, signal, sys, threading, time
from snake_ros import shutdown
shutdown.install()
shutdown.exit_within(1.0, "stuck_node")
print("ready", flush=True)
while not shutdown.requested():
    time.sleep(0.01)
threading.Event().wait()     # a library call that never returns (the main thread never gets out)
"""


@pytest.mark.reliability("shutdown", "SIGINT / SIGTERM / SIGHUP (a closed terminal) to each node (sim, executor, planner with a search worker, "
                                     "recorder, replay, foxglove_node with a viewer streaming), idle and busy, to the pid or the process group: exit 0, no "
                                     "traceback, no 'context is invalid', the bag readable")
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["SIGINT", "SIGTERM", "SIGHUP"])
@pytest.mark.parametrize("busy", [False, True], ids=["idle", "busy"])
def test_every_node_exits_0_without_traceback_on_signal(processes, ros_env, tmp_path, signum, busy):
    bag = tmp_path / "replay_bag"
    _bag_for_replay(bag)
    out_bag = tmp_path / "recorded"
    probe = Probe(ros_env)
    viewer = None
    try:
        for topic, kind in (("/clock", Clock), ("planner_status", String), ("action_status", String)):
            probe.subscribe(topic, kind, graph_names.QOS[topic])
        probe.subscribe("/chatter", String, 10)
        port = free_port()
        procs = _start_graph(processes, bag, out_bag, port)
        wait_for(lambda: probe.received("/clock"), START, message="the simulator's /clock")
        wait_for(lambda: probe.received("/chatter"), START, message="the replay")
        probe.call("planner/cancel", Trigger, timeout=START)   # the planner is up
        probe.call("executor/stop", Trigger, timeout=START)
        wait_for(lambda: out_bag.exists(), START, message="the recorder's bag")
        if busy:
            # a live viewer: foxglove_node streams the joint states to a connected client
            viewer = wait_for(lambda: _connect(port), START, interval=0.5, message=f"foxglove_node on port {port}")
            wait_for(lambda: "/snake/joint_states" in viewer.topics(), START, message="foxglove_node's channels")
            viewer.subscribe("/snake/joint_states")
            wait_for(lambda: viewer.received("/snake/joint_states"), START, message="joint states in the viewer")
            time.sleep(3.0)   # the planner's worker process comes up
            answer = probe.call("planner/plan", Trigger, timeout=START)
            assert answer.success, answer.message
            # executing (the executor busy) and searching again (the planner and its worker busy)
            wait_for(lambda: any(json.loads(m.data).get("state") == "executing" for m in probe.received("planner_status")),
                     START, message="the plan executing")
            wait_for(lambda: any(json.loads(m.data).get("event") == "started" for m in probe.received("action_status")),
                     START, message="an action started")
        for name, proc in procs.items():
            assert proc.poll() is None, f"{name} exited early with {proc.returncode}"
        # The planner and sim by process group (a terminal's Ctrl-C), the others by pid.
        for name in ("planner_node", "executor_node", "sim_node", "replay_node", "foxglove_node", "recorder_node"):
            _signal(procs[name], signum, group=name in ("planner_node", "sim_node"))
        results = {name: _finish(name, proc) for name, proc in procs.items()}
    finally:
        probe.close()
        if viewer is not None:
            viewer.close()
    bad = {n: (c, o[-3000:]) for n, (c, o) in results.items()
           if c != 0 or "Traceback" in o or "context is invalid" in o or "Failed to publish" in o}
    assert not bad, "\n\n".join(f"--- {n} exit {c}\n{o}" for n, (c, o) in bad.items())
    from snake_bag.core.reader import BagReader
    with BagReader(out_bag) as reader:
        assert reader.topics, "the recorder closed its bag"


@pytest.mark.reliability("shutdown", "Ctrl-C to the process group while a search pool's workers start (still importing): "
                         "no KeyboardInterrupt in a worker, no traceback, both workers alive (the owner stops them)")
def test_search_workers_starting_ignore_a_ctrl_c_to_their_group(tmp_path: Path) -> None:
    import subprocess

    script = tmp_path / "pool.py"
    script.write_text(POOL_UNDER_SIGINT)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, str(script)], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)   # its own group to signal
    try:
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out[-3000:]
    assert "alive [True, True]" in out, out[-3000:]
    assert proc.returncode == 0, out[-3000:]


@pytest.mark.reliability("shutdown", "SIGINT / SIGTERM during a node's imports, before it could handle a signal (0-0.3 s "
                                     "after a launcher started it, 0.3 s after a start by hand) and during its start-up "
                                     "(0.8 s): exit 0, no traceback, for each node")
@pytest.mark.parametrize("name", ["sim_node", "executor_node", "planner_node", "recorder_node", "replay_node"])
def test_a_signal_during_the_imports_exits_0_without_traceback(processes, tmp_path, name):
    from snake_cli.main import NODES
    from snake_cli.graph_processes import child_options

    bag = tmp_path / "replay_bag"
    if name == "replay_node":
        _bag_for_replay(bag, seconds=30.0)
    bad = []
    for k, (how, delay) in enumerate(EARLY):
        extra = {"recorder_node": ["--ros-args", "-p", f"bag:={tmp_path / f'recorded_{k}'}"],
                 "replay_node": ["--ros-args", "-p", f"bag:={bag}"],
                 "planner_node": ["--ros-args", "-p", "workers:=1", "-p", "backend:=local"]}.get(name, [])
        signum = (signal.SIGINT, signal.SIGTERM)[k % 2]
        if how == "launcher":
            proc = processes.start(sys.executable, "-m", NODES[name], *extra, **child_options())
        elif how == "console script":
            proc = processes.start(str(Path(sys.executable).parent / name), *extra)
        else:
            proc = processes.snake(name, *extra)
        time.sleep(delay)
        _signal(proc, signum, group=True)   # (its own group: a terminal's Ctrl-C)
        code, out = _finish(name, proc)
        if code != 0 or "Traceback" in out or "KeyboardInterrupt" in out:
            bad.append(f"--- {signal.Signals(signum).name} {delay} s after a start {how}: exit {code}\n{out[-2000:]}")
    assert not bad, "\n".join(bad)


@pytest.mark.reliability("shutdown", "no exception is raised asynchronously on a signal: no module of the package raises "
                                     "KeyboardInterrupt, replaces sys.unraisablehook or starts rclpy with its own signal "
                                     "handlers; every signal.signal handler of a node's is the stop flag's")
def test_signals_only_set_the_stop_flag():
    import ast

    from snake_ros import shutdown

    found = []
    for path in sorted(p for pkg in ("snake_sim_node", "snake_planner_node", "snake_bag", "snake_cli", "snake_msgs_json")
                       for p in (REPO / pkg).rglob("*.py")):
        where = path.relative_to(REPO)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Raise) and isinstance(node.exc, (ast.Name, ast.Call)) and \
                    "KeyboardInterrupt" in ast.unparse(node.exc):
                found.append(f"{where}:{node.lineno} raises KeyboardInterrupt")
            if isinstance(node, ast.Assign) and any(ast.unparse(t) == "sys.unraisablehook" for t in node.targets):
                found.append(f"{where}:{node.lineno} replaces sys.unraisablehook")
            if isinstance(node, ast.Call) and ast.unparse(node.func) == "rclpy.init" and not any(
                    k.arg == "signal_handler_options" and ast.unparse(k.value) == "SignalHandlerOptions.NO"
                    for k in node.keywords):
                found.append(f"{where}:{node.lineno} rclpy.init with rclpy's signal handlers")
    assert not found, "\n".join(found)
    # the handler itself: a flag, nothing raised (as a signal would call it)
    shutdown.clear()
    shutdown._on_signal(signal.SIGTERM, None)
    assert shutdown.requested() and shutdown.signal_name() == "SIGTERM"
    with pytest.raises(shutdown.Interrupted):
        shutdown.check()
    shutdown.clear()
    assert not shutdown.requested()


@pytest.mark.reliability("shutdown", "a node whose main thread is stuck in C when its SIGTERM comes (a recorder_node once "
                                     "outlived its SIGKILLed traverse by 30 s so): the bound still holds, exit 124 (forced)")
def test_a_node_stuck_in_c_when_its_signal_comes_still_exits_within_its_bound(tmp_path: Path) -> None:
    _exits_within_its_bound(tmp_path, STUCK_IN_C, "stuck_in_c")


@pytest.mark.reliability("shutdown", "a node stuck in a library call after SIGTERM (foxglove_node once was, 30 s under "
                                     "load): it is still forced out within its bound (exit 124), saying so with every thread's stack")
def test_a_node_stuck_after_its_signal_still_exits_within_its_bound(tmp_path: Path) -> None:
    _exits_within_its_bound(tmp_path, STUCK_AFTER_SIGTERM, "stuck_node")


STUCK_WHILE_FINALIZING = """
import time
from snake_ros import shutdown
shutdown.install()
shutdown.exit_within(1.0, "stuck_at_exit")


class Handle:
    def __del__(self):    # a destructor that never returns (an rclpy handle's, destroyed at the interpreter's exit)
        time.sleep(600)


handle = Handle()
print("ready", flush=True)
while not shutdown.requested():
    time.sleep(0.01)
"""


@pytest.mark.reliability("shutdown", "a node stuck after its main() returned, in a destructor the interpreter's exit runs (a replay_node "
                                     "once outlived its SIGINT by 30 s after its last log line): forced out within its bound (exit 1)")
def test_a_node_stuck_while_the_interpreter_finalizes_still_exits_within_its_bound(tmp_path: Path) -> None:
    """Once the interpreter finalizes no daemon thread runs Python again, so the bound's own watcher cannot end
    the process: faulthandler's watchdog (C), armed by the last atexit handler, does, with the stack."""
    code, took, err = _signalled_run(tmp_path, STUCK_WHILE_FINALIZING, "stuck_at_exit")
    assert code == 1 and 1.0 <= took < STOP, (code, took, err[-2000:])
    assert "stuck_at_exit.py" in err and "__del__" in err and "Traceback" not in err, err[-2000:]

