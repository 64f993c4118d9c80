"""The recorder and the player on real DDS graphs (separate processes, an isolated domain each): a live
recording read back by rosbags and mcap with every message and its QoS; a recorder killed with SIGKILL
recovered with at most ~1 s lost; a replay that a subscriber cannot tell from the live run; the sim node
recorded live and rendered."""
from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import run_snake

from snake_bag.core import qos as qos_io
from snake_bag.core.reader import BagReader

pytestmark = pytest.mark.timeout(240)

# A small graph of our own: three volatile topics (one best effort), one latched topic published once, and
# a topic that appears only after a second. Each publisher waits (bounded) until the recorder subscribed,
# so that "every message" is well defined; it writes what it published to a JSON file.
PUBLISHER = r'''
import json, sys, time
import rclpy
from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy
from std_msgs.msg import String
from sensor_msgs.msg import JointState
from geometry_msgs.msg import Pose, PoseArray
duration, out, wait_subs = float(sys.argv[1]), sys.argv[2], sys.argv[3] == "1"
rclpy.init()
node = rclpy.create_node("bag_test_publisher")
chat = node.create_publisher(String, "/chatter", 10)
js = node.create_publisher(JointState, "/snake/joint_states", 10)
poses = node.create_publisher(PoseArray, "/snake/body_poses", QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
latched = node.create_publisher(String, "/latched", QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
latched.publish(String(data="latched-1"))
def wait_for_subscriber(pubs):
    deadline = time.monotonic() + 20
    while wait_subs and time.monotonic() < deadline and not all(p.get_subscription_count() for p in pubs):
        time.sleep(0.02)
wait_for_subscriber([chat, js, poses])
sent = {"/chatter": [], "/snake/joint_states": [], "/snake/body_poses": [], "/late": []}
print("publishing", time.time_ns(), flush=True)
late = None
t0 = time.monotonic()
i = 0
try:
    while duration <= 0 or time.monotonic() - t0 < duration:
        i += 1
        chat.publish(String(data=f"chatter {i}")); sent["/chatter"].append(f"chatter {i}")
        m = JointState(); m.name = ["joint_1_pitch", "joint_1_yaw"]; m.position = [0.01 * i, -0.01 * i]
        js.publish(m); sent["/snake/joint_states"].append(0.01 * i)
        pa = PoseArray(); pa.header.frame_id = "world"; pa.poses = [Pose() for _ in range(10)]
        for k, p in enumerate(pa.poses):
            p.position.x = 0.1 * k; p.position.y = 0.001 * i
        poses.publish(pa); sent["/snake/body_poses"].append(0.001 * i)
        if late is None and time.monotonic() - t0 > 1.0:
            late = node.create_publisher(String, "/late", 10)
            wait_for_subscriber([late])
        if late is not None:
            late.publish(String(data=f"late {i}")); sent["/late"].append(f"late {i}")
        time.sleep(0.02)
finally:
    json.dump(sent, open(out, "w"))
    print("done", flush=True)
    time.sleep(0.5)   # let the last reliable messages be acknowledged
    node.destroy_node(); rclpy.try_shutdown()
'''

# A subscriber that takes raw bytes with receive times, and notes the type and offered QoS of every topic.
SUBSCRIBER = r'''
import json, sys, time
import rclpy
from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy
from std_msgs.msg import String
from sensor_msgs.msg import JointState
from geometry_msgs.msg import PoseArray
from visualization_msgs.msg import MarkerArray
from rosgraph_msgs.msg import Clock
out, idle, first_timeout = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
topics = sys.argv[4].split(",")
rclpy.init()
node = rclpy.create_node("bag_test_subscriber")
got = []
kinds = {"/chatter": (String, 10), "/late": (String, 10), "/snake/joint_states": (JointState, 10),
         "/snake/body_poses": (PoseArray, QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)),
         "/latched": (String, QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)),
         "/clock": (Clock, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)),
         "/snake/markers": (MarkerArray, QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)),
         "/snake/terrain_markers": (MarkerArray, QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))}
def subscribe(t):
    cls, qos = kinds[t]
    node.create_subscription(cls, t, lambda data, t=t: got.append((t, time.monotonic_ns(), data.hex())), qos, raw=True)
for t in topics:
    subscribe(t)
# Optionally subscribe to more topics (comma-separated) only after `after` messages arrived (joining late).
late_topics, after = (sys.argv[5].split(","), int(sys.argv[6])) if len(sys.argv) > 6 else ([], 0)
topics += late_topics
print("ready", flush=True)
start = time.monotonic()
graph = {}
while True:
    rclpy.spin_once(node, timeout_sec=0.02)
    if late_topics and len(got) >= after:
        for t in late_topics:
            subscribe(t)
        print("subscribed", ",".join(late_topics), time.monotonic_ns(), flush=True)
        late_topics = []
    now = time.monotonic()
    for t in topics:
        infos = [i for i in node.get_publishers_info_by_topic(t) if i.node_name != node.get_name()]
        for info in infos:   # type, reliability, durability, publishers
            graph[t] = [info.topic_type, int(info.qos_profile.reliability), int(info.qos_profile.durability), len(infos)]
    if not got and now - start > first_timeout:
        break
    if got and now - got[-1][1] / 1e9 > idle:
        break
json.dump({"messages": got, "graph": graph}, open(out, "w"))
print("done", len(got), flush=True)
node.destroy_node(); rclpy.try_shutdown()
'''


@pytest.fixture
def scripts(tmp_path):
    (tmp_path / "publisher.py").write_text(PUBLISHER)
    (tmp_path / "subscriber.py").write_text(SUBSCRIBER)
    return tmp_path


def _read_line(proc, prefix: str, timeout: float) -> str:
    """The first stdout line of `proc` starting with prefix (bounded wait)."""
    import selectors
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if sel.select(timeout=0.2):
            line = proc.stdout.readline()
            if line.startswith(prefix):
                return line.strip()
            if line == "" and proc.poll() is not None:
                break
    raise AssertionError(f"no {prefix!r} line within {timeout} s (exit {proc.poll()}): {proc.stderr.read() if proc.poll() is not None else ''}")


def _decode_all(bag: Path):
    """(rosbags messages by topic, mcap_ros2 messages by topic, rosbags connections)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    by_rosbags: dict[str, list] = {}
    with Reader(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        for c, _t, raw in reader.messages():
            by_rosbags.setdefault(c.topic, []).append(store.deserialize_cdr(raw, c.msgtype))
    by_mcap: dict[str, list] = {}
    for f in sorted(bag.glob("*.mcap")):
        with f.open("rb") as handle:
            for _s, channel, _m, obj in make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
                by_mcap.setdefault(channel.topic, []).append(obj)
    return by_rosbags, by_mcap, conns


def test_live_graph_recorded_and_read_back_by_both_readers(scripts, processes):
    bag = scripts / "live"
    rec = processes.snake("record", "-o", str(bag), "--exclude", "/rosout", "--exclude", "/parameter_events")
    pub = processes.start(sys.executable, str(scripts / "publisher.py"), "2.5", str(scripts / "sent.json"), "1")
    _read_line(pub, "done", 60)
    pub.wait(timeout=20)
    time.sleep(0.5)
    assert processes.stop(rec) == 0, rec.stderr.read()
    sent = json.loads((scripts / "sent.json").read_text())
    by_rosbags, by_mcap, conns = _decode_all(bag)
    for by in (by_rosbags, by_mcap):
        assert [m.data for m in by["/chatter"]] == sent["/chatter"]
        assert [m.data for m in by["/late"]] == sent["/late"], "a topic appearing later is recorded from its start"
        assert [m.data for m in by["/latched"]] == ["latched-1"], "the latched message published before the recorder subscribed"
        assert [m.position[0] for m in by["/snake/joint_states"]] == pytest.approx(sent["/snake/joint_states"])
        got_poses = [m.poses[0].position.y for m in by["/snake/body_poses"]]
        # best effort on one machine: nothing is expected to be lost, but DDS may drop: allow 2 %
        assert len(got_poses) >= 0.98 * len(sent["/snake/body_poses"])
        assert set(np.round(got_poses, 6)) <= set(np.round(sent["/snake/body_poses"], 6))
    assert "/rosout" not in conns and "/parameter_events" not in conns
    latched = conns["/latched"].ext.offered_qos_profiles
    assert latched and latched[0].durability.name == "TRANSIENT_LOCAL"
    assert conns["/snake/body_poses"].ext.offered_qos_profiles[0].reliability.name == "BEST_EFFORT"
    assert conns["/chatter"].digest.startswith("RIHS01_")
    with BagReader(bag) as reader:
        assert "MSG: geometry_msgs/Pose" in reader.schemas["geometry_msgs/msg/PoseArray"]
    info = json.loads(run_snake("bag", "info", str(bag), "--json").stdout)
    assert {t["name"]: t["count"] for t in info["topics"]}["/chatter"] == len(sent["/chatter"])


@pytest.mark.reliability("fault: kill -9 recorder", "bag recoverable by `snake bag recover`, <= 1 s lost, both readers")
def test_recorder_killed_with_sigkill_is_recovered_losing_at_most_a_second(scripts, processes):
    bag = scripts / "killed"
    rec = processes.snake("recorder_node", "--ros-args", "-p", f"bag:={bag}", "-p", "flush_interval:=0.5")
    pub = processes.start(sys.executable, str(scripts / "publisher.py"), "0", str(scripts / "sent.json"), "1")
    _read_line(pub, "publishing", 60)
    time.sleep(3.0)
    os.killpg(rec.pid, signal.SIGKILL)
    killed_ns = time.time_ns()
    rec.wait(timeout=10)
    processes.stop(pub)
    assert (bag / "metadata.yaml").exists(), "metadata.yaml is written while recording"
    with pytest.raises(Exception):
        BagReader(bag)
    result = run_snake("bag", "recover", str(bag), "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    last_ns = max(f["last_ns"] for f in report["files"])
    lost_s = (killed_ns - last_ns) / 1e9
    assert lost_s <= 1.0, f"{lost_s:.2f} s of data lost"
    sent = json.loads((scripts / "sent.json").read_text())
    by_rosbags, by_mcap, conns = _decode_all(bag)
    for by in (by_rosbags, by_mcap):
        chatter = [m.data for m in by["/chatter"]]
        assert len(chatter) > 50 and chatter == sent["/chatter"][:len(chatter)], "a prefix of what was published"
    assert conns["/latched"].ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
    print(f"recovered {report['messages']} messages; lost the last {lost_s:.3f} s")


def _bag_for_replay(folder: Path) -> None:
    """A bag with irregular spacing (2-30 ms) on three topics and one latched message."""
    from geometry_msgs.msg import Pose, PoseArray
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from snake_bag.core import qos as qos_io
    from snake_bag.core.writer import BagWriter

    rng = np.random.default_rng(3)
    t = 1_800_000_000_000_000_000
    with BagWriter(folder) as w:
        w.add_topic("/chatter", "std_msgs/msg/String", [qos_io.profile(history="unknown", depth=0)])
        w.add_topic("/late", "std_msgs/msg/String", [qos_io.profile(history="unknown", depth=0)])
        w.add_topic("/snake/body_poses", "geometry_msgs/msg/PoseArray", [qos_io.profile(reliability="best_effort")])
        w.add_topic("/latched", "std_msgs/msg/String", [qos_io.profile(depth=0, history="unknown", durability="transient_local")])
        w.write("/latched", serialize_message(String(data="latched-1")), t)
        for i in range(240):
            t += int(rng.uniform(2e6, 30e6))
            topic = ("/chatter", "/late", "/snake/body_poses")[i % 3]
            if topic == "/snake/body_poses":
                pa = PoseArray(); pa.poses = [Pose() for _ in range(10)]; pa.poses[0].position.y = float(i)
                data = serialize_message(pa)
            else:
                data = serialize_message(String(data=f"{topic} {i}"))
            w.write(topic, data, t)


def wakeup_lateness_ms(samples: int = 200) -> tuple[float, float]:
    """Median and 90th percentile of how late a 3 ms sleep wakes on this machine now (its load), in ms."""
    late = []
    for _ in range(samples):
        t0 = time.perf_counter()
        time.sleep(0.003)
        late.append((time.perf_counter() - t0 - 0.003) * 1e3)
    return float(np.median(late)), float(np.percentile(late, 90))


def test_replay_is_indistinguishable_to_a_subscriber(scripts, processes):
    bag = scripts / "bag"
    _bag_for_replay(bag)
    with BagReader(bag) as reader:
        recorded = [m for m in reader.messages() if m.topic != "/latched"]
    sub = processes.start(sys.executable, str(scripts / "subscriber.py"), str(scripts / "early.json"), "1.5", "60",
                          "/chatter,/late,/snake/body_poses")
    # A second subscriber joins /latched late: after 10 /chatter messages of the replay arrived.
    late = processes.start(sys.executable, str(scripts / "subscriber.py"), str(scripts / "late.json"), "1.0", "60",
                           "/chatter", "/latched", "10")
    _read_line(sub, "ready", 60)
    _read_line(late, "ready", 60)
    player = processes.snake("replay", str(bag), "--delay", "20", "--wait-for-subscribers", "--json")
    assert player.wait(timeout=60) == 0, player.stderr.read()
    summary = json.loads(player.stdout.read().strip().splitlines()[-1])
    assert summary["sent"] == len(recorded) + 1
    sub.wait(timeout=60)
    got = json.loads((scripts / "early.json").read_text())
    # DDS pads a CDR payload to 4 bytes on the wire; the bag holds what rclpy serialised (unpadded).
    pad = lambda hexdata: hexdata + "00" * (-(len(hexdata) // 2) % 4)
    messages = [(t, ts, pad(d)) for t, ts, d in got["messages"]]
    recorded_hex = [pad(m.data.hex()) for m in recorded]
    per_topic = lambda seq: {t: [d for tt, *_, d in seq if tt == t] for t in ("/chatter", "/late", "/snake/body_poses")}
    assert per_topic([(m.topic, h) for m, h in zip(recorded, recorded_hex)]) == per_topic([(t, d) for t, _, d in messages]), \
        "same messages, same order on every topic"
    assert len(messages) == len(recorded)
    # Spacing between consecutive messages as the subscriber saw it, against the recording.
    rec_gaps = np.diff([m.log_time for m in recorded]) / 1e6
    got_by_data = {d: ts for _, ts, d in messages}
    got_gaps = np.diff([got_by_data[h] for h in recorded_hex]) / 1e6
    err = np.abs(got_gaps - rec_gaps)
    # 2 ms / 10 ms on a quiet machine; on a loaded one both processes wake late: bounded relative to this
    # machine's wake-up lateness measured just after the replay (a gap has two wake-ups on each side).
    jitter = wakeup_lateness_ms()
    bound_median, bound_p90 = 2.0 + 4 * jitter[0], 10.0 + 4 * jitter[1]
    assert np.median(err) < bound_median and np.percentile(err, 90) < bound_p90, \
        (f"spacing error median {np.median(err):.2f} ms (bound {bound_median:.2f}), p90 {np.percentile(err, 90):.2f} ms "
         f"(bound {bound_p90:.2f}); wake-up lateness median / p90 {jitter[0]:.2f} / {jitter[1]:.2f} ms")
    # Cross-topic order as received follows the bag except for near-ties.
    order = [got_by_data[h] for h in recorded_hex]
    assert np.mean(np.diff(order) > 0) > 0.95
    assert got["graph"]["/chatter"][0] == "std_msgs/msg/String"
    assert got["graph"]["/snake/body_poses"][1] == 2, "best effort, as recorded"
    late.wait(timeout=60)
    late_got = json.loads((scripts / "late.json").read_text())
    late_latched = [(ts, bytes.fromhex(d)) for t, ts, d in late_got["messages"] if t == "/latched"]
    assert [d[8:17] for _, d in late_latched] == [b"latched-1"]
    first_chatter = min(ts for t, ts, _ in late_got["messages"] if t == "/chatter")
    assert late_latched[0][0] > first_chatter + 0.1e9, "it arrived long after it was published"
    assert late_got["graph"]["/latched"][2] == 1, "the player offers the latched topic transient local"


def test_replay_publishes_clock_from_the_bag_time(scripts, processes):
    from rosbags.typesys import Stores, get_typestore

    bag = scripts / "bag"
    _bag_for_replay(bag)
    with BagReader(bag) as reader:
        start, end = reader.start_ns, reader.end_ns
    sub = processes.start(sys.executable, str(scripts / "subscriber.py"), str(scripts / "clock.json"), "1.0", "60",
                          "/clock,/chatter")
    _read_line(sub, "ready", 60)
    player = processes.snake("replay", str(bag), "--clock", "50", "--delay", "20", "--wait-for-subscribers")
    assert player.wait(timeout=90) == 0, player.stderr.read()
    sub.wait(timeout=60)
    store = get_typestore(Stores.ROS2_JAZZY)
    got = json.loads((scripts / "clock.json").read_text())
    clocks = [store.deserialize_cdr(bytes.fromhex(d), "rosgraph_msgs/msg/Clock").clock for t, _, d in got["messages"] if t == "/clock"]
    ns = np.array([c.sec * 10**9 + c.nanosec for c in clocks])
    assert len(ns) >= 0.8 * (end - start) / 1e9 * 50
    assert np.all(np.diff(ns) > 0) and start <= ns[0] and ns[-1] <= end
    assert np.median(np.diff(ns)) == pytest.approx(20_000_000, rel=0.01), "ticks every 1/50 s of bag time"


@pytest.mark.reliability("CLI arguments", "bad replay arguments: clear error")
def test_replay_rejects_bad_arguments(scripts):
    bag = scripts / "bag"
    _bag_for_replay(bag)
    for args, text in ((["--rate", "0"], "positive"), (["--start-offset", "1000"], "beyond"),
                       (["--topics", "/nope"], "not in the bag")):
        result = run_snake("replay", str(bag), *args, timeout=60)
        assert result.returncode == 2 and text in result.stderr, result.stderr
    result = run_snake("replay", str(scripts / "nothing"), timeout=60)
    assert result.returncode == 2 and "no such bag" in result.stderr


def test_sim_node_recorded_live_and_rendered(scripts, processes):
    bag = scripts / "sim"
    rec = processes.snake("record", "-o", str(bag), "--exclude", "/rosout", "--exclude", "/parameter_events")
    time.sleep(2.0)
    sim = processes.snake("sim_node", "--ros-args", "-p", "terrain:=rubble", "-p", "seed:=1")
    ex = processes.snake("executor_node")
    pub = processes.start(sys.executable, "-c", (
        "import rclpy, time\nfrom std_msgs.msg import Int32\nrclpy.init()\nn = rclpy.create_node('act')\n"
        "p = n.create_publisher(Int32, '/snake/atomic_action', 100)\nt = time.monotonic()\n"
        "while p.get_subscription_count() == 0 and time.monotonic() - t < 30: time.sleep(0.05)\n"
        "time.sleep(1.0)\nfor a in (15, 16, 17, 18): p.publish(Int32(data=a))\nprint('sent', flush=True)\ntime.sleep(2)\n"))
    _read_line(pub, "sent", 60)
    time.sleep(6.0)
    for proc in (pub, ex, sim):
        processes.stop(proc)
    assert processes.stop(rec) == 0, rec.stderr.read()
    with BagReader(bag) as reader:
        counts = {t: i.count for t, i in reader.topics.items()}
        for topic in ("/clock", "/snake/joint_states", "/snake/body_poses", "/snake/markers", "/snake/terrain_markers",
                      "/snake/robot_description"):
            assert counts.get(topic, 0) > 0, f"{topic} recorded ({counts})"
        assert reader.topics["/snake/robot_description"].qos[0]["durability"] == "transient_local"
        assert counts["/snake/robot_description"] == 1
        assert counts["/snake/terrain_markers"] == 1                  # published once
        terrain_log = next(reader.messages(["/snake/terrain_markers"])).log_time
        poses_log = [m.log_time for m in reader.messages(["/snake/body_poses"])]
    # metadata.yaml: the terrain topic recorded with the one publisher's QoS, reliable and transient local.
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    offered = {t["topic_metadata"]["name"]: qos_io.parse(t["topic_metadata"]["offered_qos_profiles"])
               for t in meta["topics_with_message_count"]}
    assert [(q["reliability"], q["durability"]) for q in offered["/snake/terrain_markers"]] == [("reliable", "transient_local")]
    assert len(offered["/snake/markers"]) == 1, "one publisher of the body markers"
    by_rosbags, by_mcap, conns = _decode_all(bag)
    assert [q.durability.name for q in conns["/snake/terrain_markers"].ext.offered_qos_profiles] == ["TRANSIENT_LOCAL"]
    assert len(by_rosbags["/snake/body_poses"]) == len(by_mcap["/snake/body_poses"]) == counts["/snake/body_poses"]
    assert "<robot" in by_mcap["/snake/robot_description"][0].data
    # Foxglove / RViz show the snake and the terrain from the bag alone: everything in frame `world`;
    # /snake/markers the 10 bodies in each message, never the terrain; the terrain its ground and rocks.
    for topic in ("/snake/markers", "/snake/terrain_markers"):
        assert {m.header.frame_id for arr in by_mcap[topic] for m in arr.markers} == {"world"}
    assert all([m.ns for m in arr.markers] == ["bodies"] * 10 for arr in by_mcap["/snake/markers"])
    (terrain,) = by_mcap["/snake/terrain_markers"]
    assert {m.ns for m in terrain.markers} == {"terrain"} and len(terrain.markers) > 1
    assert {p.header.frame_id for p in by_mcap["/snake/body_poses"]} == {"world"}
    # The render draws the terrain of the recorded run from /snake/terrain_markers: every rock of rubble seed 1.
    from snake_bag.core.run import load_run
    from snake_sim_node.core.spec import WorldSpec
    assert len(load_run(bag).boxes) == len(WorldSpec.load("rubble", 1).terrain.rocks) > 0
    gif = scripts / "run.gif"
    result = run_snake("render", str(bag), "-o", str(gif), timeout=300)
    assert result.returncode == 0, result.stderr
    import imageio.v3 as iio
    frames = iio.imread(gif, index=None)
    assert len(frames) > 3 and np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 0
    # Replay: a viewer that subscribes to the markers late (after 30 body poses, the terrain published
    # before: see the bag's log times) with their ordinary QoS (depth 1, transient local) gets the terrain,
    # once, from the one terrain publisher, and the latest bodies, as it would from the live sim node.
    assert terrain_log < poses_log[30]
    (scripts / "subscriber.py").write_text(SUBSCRIBER)
    late = processes.start(sys.executable, str(scripts / "subscriber.py"), str(scripts / "markers.json"), "1.0", "60",
                           "/snake/body_poses", "/snake/markers,/snake/terrain_markers", "30")
    _read_line(late, "ready", 60)
    player = processes.snake("replay", str(bag), "--delay", "20", "--wait-for-subscribers",
                             "--topics", "/snake/body_poses", "/snake/markers", "/snake/terrain_markers")
    assert player.wait(timeout=90) == 0, player.stderr.read()
    late.wait(timeout=60)
    result, spaces = _marker_namespaces(scripts / "markers.json")
    assert len(spaces["/snake/terrain_markers"]) == 1 and set(spaces["/snake/terrain_markers"][0]) == {"terrain"}
    assert spaces["/snake/markers"] and all(ns == ["bodies"] * 10 for ns in spaces["/snake/markers"])
    assert result["graph"]["/snake/terrain_markers"][2:] == [1, 1], "transient local, one publisher at replay"
    assert result["graph"]["/snake/markers"][3] == 1, "one publisher at replay"


def _marker_namespaces(path: Path) -> tuple[dict, dict[str, list[list[str]]]]:
    """What the late subscriber wrote to `path`, and the namespaces of each MarkerArray it got, per marker topic."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    result = json.loads(path.read_text())
    spaces = {t: [[m.ns for m in store.deserialize_cdr(bytes.fromhex(d), "visualization_msgs/msg/MarkerArray").markers]
                  for topic, _, d in result["messages"] if topic == t]
              for t in ("/snake/markers", "/snake/terrain_markers")}
    return result, spaces


def test_a_bag_recorded_before_the_terrain_topic_replays_its_terrain_on_it(scripts, processes):
    """The pre-split layout (terrain once and bodies at 10 Hz, both on /snake/markers from two latched
    publishers): the replay puts the terrain on /snake/terrain_markers (one latched publisher) and the
    bodies alone on /snake/markers, so a viewer joining late gets both, as from a new bag."""
    from rclpy.serialization import serialize_message

    from snake_bag.core.writer import BagWriter
    from snake_sim_node.core.spec import WorldSpec
    from snake_ros import messages

    bag, spec = scripts / "pre_split", WorldSpec.load("rubble", 1)
    latched = [qos_io.profile(depth=1, durability="transient_local")]
    t = 1_800_000_000_000_000_000
    with BagWriter(bag) as w:
        w.add_topic("/snake/markers", "visualization_msgs/msg/MarkerArray", latched * 2)
        w.add_topic("/snake/body_poses", "geometry_msgs/msg/PoseArray", [qos_io.profile()])
        w.write("/snake/markers", serialize_message(messages.terrain_markers(spec.terrain, 0.0)), t)
        for i in range(180):   # 3 s: body poses at 60 Hz, body markers at 10 Hz
            t += 16_666_667
            positions = np.column_stack([np.zeros(10), 0.001 * i + 0.1 * np.arange(10), np.full(10, 0.02)])
            quats = np.tile([0.0, 0.0, 0.0, 1.0], (10, 1))
            w.write("/snake/body_poses", serialize_message(messages.pose_array(positions, quats, i / 60)), t)
            if i % 6 == 0:
                w.write("/snake/markers", serialize_message(messages.body_markers(positions, quats, 0.1, 0.02, i / 60)), t)
    late = processes.start(sys.executable, str(scripts / "subscriber.py"), str(scripts / "pre_split.json"), "1.0", "60",
                           "/snake/body_poses", "/snake/markers,/snake/terrain_markers", "60")
    _read_line(late, "ready", 60)
    player = processes.snake("replay", str(bag), "--delay", "20", "--wait-for-subscribers")
    assert player.wait(timeout=90) == 0, player.stderr.read()
    late.wait(timeout=60)
    result, spaces = _marker_namespaces(scripts / "pre_split.json")
    assert spaces["/snake/terrain_markers"] == [["terrain"] * (1 + len(spec.terrain.rocks))]   # once, joined late
    assert spaces["/snake/markers"] and all(ns == ["bodies"] * 10 for ns in spaces["/snake/markers"])
    assert result["graph"]["/snake/terrain_markers"][2:] == [1, 1], "transient local, one publisher"
    assert result["graph"]["/snake/markers"][3] == 1, "one publisher"
