"""One rule for bad parameters in every node (issue 28, items 9 and 10): a value its config schema refuses
(a choice that is not one, a negative timer period, a depth below 1) or a parameter the node does not
have (a -p, or a key of a --params-file section for the node: rclpy ignores them silently) stops the node
at start-up with one line naming it and exit 2 - never a WARN and running on, never a traceback."""
from __future__ import annotations

import pytest

from conftest import fresh_ros_env, run_snake

pytest.importorskip("rclpy")
pytestmark = pytest.mark.timeout(300)


CASES = [   # (node, arguments after --ros-args, what the last line says)
    ("planner_node", ["-p", "search:=nonsense"], "parameter search: 'nonsense' is not one of exhaustive, greedy"),
    ("planner_node", ["-p", "ranker:=psychic"], "parameter ranker: 'psychic' is not one of"),
    ("executor_node", ["-p", "mode:=burst"], "parameter mode: 'burst' is not one of stream, trajectory"),
    ("recorder_node", ["-p", "drain_period:=-1.0"], "parameter drain_period: -1.0 is less than or equal to the minimum of 0"),
    ("recorder_node", ["-p", "discovery_period:=-1.0"], "parameter discovery_period: -1.0 is less than or equal to the minimum of 0"),
    ("recorder_node", ["-p", "subscription_depth:=-3"], "parameter subscription_depth: -3 is less than the minimum of 1"),
    ("recorder_node", ["-p", "drain_period:=abc"], "expecting type 'DOUBLE'"),
    ("replay_node", ["-p", "bag:={bag}", "-p", "default_depth:=0"], "parameter default_depth: 0 is less than the minimum of 1"),
    ("sim_node", ["-p", "bogus_key:=3"], "unknown parameter(s) bogus_key for /snake/sim_node"),
    ("sim_node", ["--params-file", "{params}"], "unknown parameter(s) bogus_key for /snake/sim_node"),
    ("executor_node", ["-p", "bogus_key:=3"], "unknown parameter(s) bogus_key for /snake/executor_node"),
    ("planner_node", ["-p", "depht:=6"], "unknown parameter(s) depht for /snake/planner_node"),
    ("recorder_node", ["-p", "bogus_key:=3"], "unknown parameter(s) bogus_key for /recorder_node"),
    ("replay_node", ["-p", "bag:={bag}", "-p", "bogus_key:=3"], "unknown parameter(s) bogus_key for /replay_node"),
]


@pytest.mark.reliability("parameters at start-up", "every node: a value outside its schema (a choice, a negative timer "
                         "period, a depth < 1) or an unknown parameter (-p or --params-file): one line naming it, exit 2")
@pytest.mark.parametrize("node, args, match", CASES, ids=[f"{c[0]}:{' '.join(c[1])[:40]}" for c in CASES])
def test_every_node_refuses_a_bad_or_unknown_parameter_with_exit_2(tmp_path, node, args, match):
    bag = tmp_path / "bag"
    if "{bag}" in " ".join(args):
        from snake_bag.core import qos as qos_io
        from snake_bag.core.writer import BagWriter
        with BagWriter(bag) as w:
            w.add_topic("/chatter", "std_msgs/msg/String", [qos_io.profile()])
            w.write("/chatter", b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00", 1_800_000_000_000_000_000)
    params = tmp_path / "params.yaml"
    params.write_text("/snake/sim_node:\n  ros__parameters:\n    seed: 3\n    bogus_key: 3\n")
    args = [a.replace("{bag}", str(bag)).replace("{params}", str(params)) for a in args]
    out = run_snake(node, "--ros-args", *args, timeout=90, env=fresh_ros_env())
    assert out.returncode == 2, out.stderr[-2000:]
    assert "Traceback" not in out.stderr, out.stderr[-2000:]
    last = out.stderr.strip().splitlines()[-1]
    assert last.split(": error: ")[0].endswith(node) and match in last, last
