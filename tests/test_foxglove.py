"""foxglove_node on a real graph (sim_node and executor_node as processes, an isolated DDS domain), seen
by a real client of the Foxglove WebSocket protocol (tools/foxglove_client.py): the advertised channels
cover the graph's topics with ros2msg schemas and cdr messages; /snake/joint_states decodes to 18 joints;
a client that connects late gets the latched robot description and terrain; /clock drives the server
time; a client that stops reading does not hold up the others; Ctrl-C exits 0; a missing extra is one line."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO, run_snake, wait_for
from tools.foxglove_client import FoxgloveClient, free_port

pytestmark = pytest.mark.timeout(300)

START = 90.0   # s: a node's start on a loaded 2-core machine (the wheels re-exec Python, PyBullet loads)
# What sim_node and executor_node publish (docs/ros_graph.md), with their types.
GRAPH = {"/clock": "rosgraph_msgs/msg/Clock", "/snake/joint_states": "sensor_msgs/msg/JointState",
         "/snake/body_poses": "geometry_msgs/msg/PoseArray", "/snake/markers": "visualization_msgs/msg/MarkerArray",
         "/snake/terrain_markers": "visualization_msgs/msg/MarkerArray",
         "/snake/robot_description": "std_msgs/msg/String", "/snake/joint_commands": "trajectory_msgs/msg/JointTrajectory",
         "/snake/action_status": "std_msgs/msg/String"}


def start_graph(processes, port: int, *extra: str):
    sim = processes.snake("sim_node", "--ros-args", "-p", "real_time_factor:=1.0")
    executor = processes.snake("executor_node")
    fox = processes.snake("foxglove_node", "--port", str(port), *extra)
    return sim, executor, fox


def connect(port: int, processes, timeout: float = START, small_buffer: bool = False) -> FoxgloveClient:
    def attempt():
        for proc in processes.started:
            assert proc.poll() is None, f"a node exited early ({proc.returncode}): {proc.stderr.read()[-2000:]}"
        try:
            return FoxgloveClient(f"ws://127.0.0.1:{port}", connect_timeout=10, small_buffer=small_buffer)
        except Exception:   # noqa: BLE001 - not listening yet
            return None
    return wait_for(attempt, timeout, interval=0.5, message=f"foxglove_node on port {port}")


def decode(data: bytes, type_name: str):
    from rclpy.serialization import deserialize_message

    from snake_bag.ros.ros_types import message_class
    return deserialize_message(data, message_class(type_name))


def test_live_graph_in_a_foxglove_client(processes):
    port = free_port()
    _, _, fox = start_graph(processes, port)
    client = connect(port, processes)
    try:
        assert client.subprotocol == "foxglove.sdk.v1"
        assert "time" in client.server_info["capabilities"]   # /clock drives the client's timeline
        channels = wait_for(lambda: t if set(GRAPH) <= set(t := client.topics()) else None, START,
                            message=f"channels for {sorted(GRAPH)}")
        for topic, type_name in GRAPH.items():
            ch = channels[topic]
            assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == ("cdr", "ros2msg", type_name), ch
        # The schema is the full ros2msg definition, dependencies included: the bags' text, exactly.
        from snake_bag.core.msgdefs import full_definition
        assert channels["/snake/joint_states"]["schema"] == full_definition("sensor_msgs/msg/JointState")
        assert "MSG: std_msgs/Header" in channels["/snake/joint_states"]["schema"]
        assert "/parameter_events" not in channels

        client.subscribe("/snake/joint_states", "/clock")
        data = wait_for(lambda: client.received("/snake/joint_states"), 30, message="joint states over WebSocket")[-1][2]
        state = decode(data, "sensor_msgs/msg/JointState")
        assert len(state.name) == len(state.position) == 18
        assert state.name[0] == "joint_1_pitch" and state.name[-1] == "joint_9_yaw"
        # Sim time reaches the client as server time; the messages are stamped with it.
        wait_for(lambda: len(client.times) > 5, 20, message="server time messages")
        clock = decode(wait_for(lambda: client.received("/clock"), 20, message="/clock")[-1][2], "rosgraph_msgs/msg/Clock")
        assert abs(client.times[-1] - (clock.clock.sec * 10**9 + clock.clock.nanosec)) < 5 * 10**9
        stamps = [stamp for _, stamp, _ in client.received("/snake/joint_states")]
        assert stamps == sorted(stamps) and stamps[-1] < 10**12 * 3600   # sim time (s since the sim's start), not the epoch
    finally:
        client.close()

    # A client that connects late (the latched messages were published long before) still gets them.
    time.sleep(2.0)
    late = connect(port, processes)
    try:
        latched = ("/snake/robot_description", "/snake/terrain_markers", "/snake/markers")
        wait_for(lambda: set(latched) <= set(late.topics()), 20, message="late channels")
        late.subscribe(*latched)
        urdf = wait_for(lambda: late.received("/snake/robot_description"), 20, message="the latched robot description")
        text = decode(urdf[0][2], "std_msgs/msg/String").data
        assert "<robot" in text and "joint_9_yaw" in text
        terrain = wait_for(lambda: late.received("/snake/terrain_markers"), 20, message="the latched terrain markers")
        array = decode(terrain[0][2], "visualization_msgs/msg/MarkerArray")
        assert {m.ns for m in array.markers} == {"terrain"}    # the default terrain (flat): the ground alone
        assert {m.header.frame_id for m in array.markers} == {"world"}
        bodies = wait_for(lambda: late.received("/snake/markers"), 20, message="body markers")
        assert [m.ns for m in decode(bodies[0][2], "visualization_msgs/msg/MarkerArray").markers] == ["bodies"] * 10
        time.sleep(1.0)
        for topic in ("/snake/robot_description", "/snake/terrain_markers"):   # once: sent to the late client only
            assert len(late.received(topic)) == 1, topic
    finally:
        late.close()

    assert processes.stop(fox, timeout=20) == 0
    err = fox.stderr.read()
    assert "Traceback" not in err, err[-3000:]
    summary = err.strip().splitlines()[-1]
    assert summary.startswith("foxglove_node: ws://127.0.0.1:") and "latched replayed" in summary, summary
    assert int(re.search(r"(\d+) latched replayed", summary).group(1)) >= 2, summary   # URDF, terrain (+ bodies)


@pytest.mark.reliability("foxglove", "a client that stops reading: the node stops sending to it and counts its drops "
                                    "(per client, in the node's log and summary); other clients get every message, the sim goes on")
def test_stalled_client_does_not_hold_up_the_others(processes):
    port = free_port()
    _, _, fox = start_graph(processes, port, "--ros-args", "-p", "message_backlog_size:=16", "-p", "stats_period:=1.0")
    stalled = connect(port, processes, small_buffer=True)
    healthy = None
    try:
        wait_for(lambda: set(GRAPH) <= set(stalled.topics()), START, message="channels")
        stalled.subscribe(*GRAPH)
        wait_for(lambda: stalled.received("/snake/joint_states"), 30, message="joint states (before the stall)")
        stalled.stall()
        healthy = connect(port, processes)
        wait_for(lambda: "/snake/joint_states" in healthy.topics(), 20, message="channels (second client)")
        healthy.subscribe("/snake/joint_states", "/snake/markers", "/snake/body_poses")
        wait_for(lambda: len(healthy.received("/snake/joint_states")) > 20, 30, message="joint states to the healthy client")
        # 10 s later the healthy client still receives at the sim's rate (60 Hz joint states, paced).
        n0, t0 = len(healthy.received("/snake/joint_states")), time.monotonic()
        time.sleep(10.0)
        window = len(healthy.received("/snake/joint_states")) - n0   # what the node forwarded in 10 s, on one topic
        rate = window / (time.monotonic() - t0)
        assert rate > 30, f"healthy client got {rate:.1f} joint states/s while another client stalled"
        assert fox.poll() is None
    finally:
        for c in (stalled, healthy):
            if c is not None:
                c.close()
    assert processes.stop(fox, timeout=20) == 0
    err = fox.stderr.read()
    assert "Traceback" not in err, err[-3000:]
    summary = err.strip().splitlines()[-1]
    assert "lost before forwarding (node behind DDS)" in summary, err[-3000:]
    # The node noticed which client stopped reading (its TCP send queue stays full), and only that one; it
    # stopped sending to it and counted, for it alone, every message it did not get.
    stalled_clients = summary.split("clients that stopped reading: ")[1].split(";")[0]
    assert re.fullmatch(r"127\.0\.0\.1:\d+", stalled_clients), summary
    assert "is not reading" in err
    dropped = summary.split("messages dropped per client (not sent while it did not read): ")[1]
    m = re.fullmatch(r"(127\.0\.0\.1:\d+) (\d+)", dropped)
    assert m and m.group(1) == stalled_clients, summary
    # The stalled client missed at least what the healthy one got on joint states alone in the 10 s (it is
    # subscribed to every topic). Not a fixed 1,000 (joint states and poses at 60 Hz): under a CPU burner the
    # node itself forwarded less (run 2 of 5: 758 dropped, the node behind DDS), the same for both clients.
    assert int(m.group(2)) >= window, (window, summary)
    assert re.search(rf"{re.escape(stalled_clients)}: (\d+) messages? dropped|{re.escape(stalled_clients)} \d+", err)


@pytest.mark.reliability("foxglove", "without foxglove-sdk the node fails with one line naming the extra, exit 2")
def test_missing_extra_is_one_clear_line(tmp_path):
    shadow = tmp_path / "shadow"
    (shadow / "foxglove").mkdir(parents=True)
    (shadow / "foxglove" / "__init__.py").write_text("raise ImportError('No module named foxglove')\n")
    env = {"PYTHONPATH": os.pathsep.join([str(shadow), str(REPO), os.environ.get("PYTHONPATH", "")])}
    result = run_snake("foxglove_node", env=env, timeout=60)
    assert result.returncode == 2, result
    lines = result.stderr.strip().splitlines()
    assert lines == ["foxglove_node: error: the Foxglove live view needs the foxglove extra: "
                     "pip install 'snake_atomic[foxglove]' (the foxglove-sdk package)"], result.stderr


@pytest.mark.reliability("foxglove", "a port out of range is a one-line error, exit 2")
def test_bad_port_is_one_line():
    result = run_snake("foxglove_node", "--port", "70000", timeout=60)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "--port 70000" in result.stderr


@pytest.mark.reliability("foxglove", "a port already in use is a one-line error, exit 2, no traceback")
def test_port_in_use_is_one_line(ros_env):
    import socket
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = run_snake("foxglove_node", "--port", str(port), env=ros_env, timeout=90)
    assert result.returncode == 2, result
    lines = [line for line in result.stderr.strip().splitlines() if not line.startswith("[")]   # rclpy's own log lines
    assert len(lines) == 1 and lines[0].startswith(f"foxglove_node: error: cannot serve on 127.0.0.1:{port}"), result.stderr
    assert "Traceback" not in result.stderr


def test_launch_and_traverse_take_foxglove():
    import argparse

    from snake_cli.node_commands import launch_commands
    args = argparse.Namespace(params=None, ros_args=[], bag="runs/x", no_record=False, nodes="sim_node",
                              foxglove=True, foxglove_port=8799)
    names = [name for name, _ in launch_commands(args)]
    assert names[:2] == ["recorder_node", "foxglove_node"]          # stopped just before the recorder
    argv = dict(launch_commands(args))["foxglove_node"]
    assert argv[-2:] == ["-p", "port:=8799"] and sys.executable == argv[0]
    for command in ("launch", "traverse"):
        assert "--foxglove" in run_snake(command, "--help").stdout
    args.foxglove = False
    assert "foxglove_node" not in dict(launch_commands(args))


def test_layout_file_is_valid():
    layout = json.loads((REPO / "docs" / "foxglove_layout.json").read_text())
    panels = layout["configById"]
    kinds = {key.split("!")[0] for key in panels}
    assert {"3D", "Plot", "RawMessages"} <= kinds, kinds
    assert "/snake/plan" in next(iter(layout["userNodes"].values()))["sourceCode"]
    three_d = next(v for k, v in panels.items() if k.startswith("3D!"))
    assert three_d["followTf"] == "world"
    assert three_d["topics"]["/snake/markers"]["visible"] is True            # the snake
    assert three_d["topics"]["/snake/terrain_markers"]["visible"] is True    # the terrain


def test_ros2_run_launcher_starts_foxglove_node():
    """`ros2 run snake_atomic foxglove_node` runs <prefix>/lib/snake_atomic/foxglove_node: it reaches `snake foxglove_node`."""
    exe = Path(sys.prefix) / "lib" / "snake_atomic" / "foxglove_node"
    assert exe.is_file() and os.access(exe, os.X_OK), exe
    out = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "usage: foxglove_node" in out.stdout and "--port" in out.stdout
