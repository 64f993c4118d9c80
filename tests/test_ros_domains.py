"""Graph isolation by ROS domain (snake_cli.common.isolated_ros_env, `snake traverse` on a busy domain): two
graphs never cross, and every graph of a long session gets a domain no participant uses."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

pytest.importorskip("rclpy")

from conftest import fresh_ros_env, wait_for  # noqa: E402
from tools.probe import Probe  # noqa: E402
from std_msgs.msg import Int32  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from snake_ros import graph_names  # noqa: E402


pytestmark = pytest.mark.timeout(240)


START = 60.0   # s: bound on a node process coming up on a busy 2-core machine


# --- containment ----------------------------------------------------------------------------------------
@pytest.mark.reliability("containment: ROS graph isolation",
                         "two graphs on two domains (localhost-only) never see each other's nodes, topics or ids")
def test_two_graphs_on_two_domains_do_not_cross(processes):
    env_a, env_b = processes.env, fresh_ros_env()
    processes.snake("sim_node", "--ros-args", "-p", "terrain:=flat")
    processes.start(sys.executable, "-m", "snake_cli.main", "sim_node", "--ros-args", "-p", "terrain:=rubble", env=env_b)
    processes.start(sys.executable, "-m", "snake_cli.main", "executor_node", env=env_b)
    a, b = Probe(env_a, "probe_a"), Probe(env_b, "probe_b")
    try:
        snap_a = json.loads(a.call("sim/snapshot", Trigger, timeout=START).message)
        snap_b = json.loads(b.call("sim/snapshot", Trigger, timeout=START).message)
        assert snap_a["spec"]["terrain"]["name"] == "flat" and snap_b["spec"]["terrain"]["name"] == "rubble"
        wait_for(lambda: ("executor_node", "/snake") in b.node.get_node_names_and_namespaces(), 30, message="B's executor")
        time.sleep(2.0)   # discovery had time to cross, if it could
        names_a = a.node.get_node_names_and_namespaces()
        assert sorted(n for n, ns in names_a if ns == "/snake" and not n.startswith("probe")) == ["sim_node"], names_a
        a.publish("atomic_action", Int32(data=3), graph_names.QOS["atomic_action"])
        assert a._publishers["atomic_action"].get_subscription_count() == 0   # B's executor is not A's
    finally:
        a.close()
        b.close()


@pytest.mark.reliability("containment: ROS graph isolation",
                         "snake traverse on a domain where another snake graph runs: fails naming it, reports "
                         "nothing of the other graph's (no executed action, no picture)")
def test_traverse_on_a_domain_with_another_graph_fails_and_reports_nothing_of_it(processes, tmp_path):
    """A second `make demo` on a busy domain was refused a plan, yet printed the other graph's plan as its
    own and drew the other graph's snake."""
    processes.snake("sim_node", "--ros-args", "-p", "terrain:=flat")
    processes.snake("planner_node")
    probe = Probe(processes.env, "probe_other")
    try:
        probe.call("sim/snapshot", Trigger, timeout=START)   # the other graph is up
    finally:
        probe.close()
    out = tmp_path / "run"
    run = processes.snake("traverse", "--terrain", "flat", "--seed", "0", "--depth", "2", "--tier", "1",
                          "--beam", "1", "--workers", "1", "--out", str(out), "--timeout", "120")
    try:
        code = run.wait(timeout=240)
    except subprocess.TimeoutExpired:
        processes.stop(run)
        raise
    stderr = run.stderr.read()
    assert code == 1, stderr[-3000:]
    assert "another snake graph runs on ROS domain" in stderr, stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["state"] == "failed" and "another snake graph" in summary["reason"]
    assert summary["actions_executed"] == 0
    assert not (out / "frames.png").exists()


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
