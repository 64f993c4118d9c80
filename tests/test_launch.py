"""`snake launch`: the graph started as processes with one parameter file; Ctrl-C stops every node (exit 0),
SIGKILL of the launcher stops them too, and under CPU load every id is recorded."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("rclpy")

from conftest import REPO, process_gone, still_running, wait_for, Processes  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from snake_ros import graph_names  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402


pytestmark = pytest.mark.timeout(300)


START = 90.0


def _parent(pid: int) -> int:
    try:
        return int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1])
    except (FileNotFoundError, IndexError, ValueError):
        return -1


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


@pytest.mark.reliability("shutdown", "`snake launch`, then Ctrl-C: every node exits 0 with no traceback, and launch exits 0 "
                         "(a node with any other exit code, a death by SIGINT included, is named and launch exits 1); its temporary "
                         "parameter file is removed")
def test_snake_launch_starts_the_graph_and_ctrl_c_stops_every_node_with_exit_code_0(ros_env, probe, tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text((REPO / "config" / "snake_params.yaml").read_text().replace("ranker: svm", "ranker: all"))
    scratch = tmp_path / "tmp"   # the launcher's temp folder: its shared parameter file (the -p below) goes here
    scratch.mkdir()
    launch = subprocess.Popen([sys.executable, "-m", "snake_cli.main", "launch", "--params", str(params),
                               "--bag", str(tmp_path / "bag"), "--ros-args", "-p", "real_time_factor:=1.0"], cwd=REPO,
                              env={**ros_env, "TMPDIR": str(scratch)}, stderr=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
        wait_for(lambda: probe.received("joint_states"), START, message="joint states from the launched sim")
        for service in ("executor/stop", "planner/cancel"):
            assert probe.call(service, Trigger, timeout=START).success
        time.sleep(1.0)   # let the recorder discover the topics
        os.kill(launch.pid, signal.SIGINT)
        assert launch.wait(timeout=30) == 0
        err = launch.stderr.read()
        launch.stderr.close()
        for node in ("sim_node", "executor_node", "planner_node"):
            assert f"{node} (0)" in err, err[-3000:]
        assert "Traceback" not in err and "did not exit 0" not in err, err[-3000:]
        if "recorder_node" in err:
            assert "recorder_node (0)" in err and (tmp_path / "bag" / "metadata.yaml").exists()
        assert list(scratch.iterdir()) == [], "snake launch left its shared parameter file behind"
    finally:
        Processes.stop(launch)
        # The nodes run in their own sessions: if the launcher itself failed, stop them by their pids.
        text = launch.stderr.read() if not launch.stderr.closed else ""
        for pid in re.findall(r"started \w+ \(pid (\d+)\)", text):
            try:
                os.kill(int(pid), signal.SIGKILL)
            except ProcessLookupError:
                pass
        for stream in (launch.stdout, launch.stderr):
            stream.close()
