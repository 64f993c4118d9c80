"""snake_bag without a ROS graph: bags written by BagWriter are read by two independent readers (rosbags,
mcap + mcap_ros2) with every message, QoS and schema; damaged and foreign files give clear errors; a cut
bag is recovered; the player keeps the schedule; render makes a GIF of a real simulated run."""
from __future__ import annotations

import dataclasses
import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import run_snake

from snake_bag import BagError
from snake_bag.core import qos as qos_io
from snake_bag.core.reader import BagReader
from snake_bag.core.writer import BagWriter

rclpy_serialization = pytest.importorskip("rclpy.serialization")
serialize = rclpy_serialization.serialize_message


def _messages(n: int):
    from geometry_msgs.msg import Pose, PoseArray
    from std_msgs.msg import String

    out = []
    for i in range(n):
        pa = PoseArray()
        pa.header.frame_id = "world"
        pa.poses = [Pose() for _ in range(10)]
        for k, p in enumerate(pa.poses):
            p.position.x, p.position.y = 0.1 * k, 0.01 * i
        out.append(("/snake/body_poses", serialize(pa)))
        out.append(("/chatter", serialize(String(data=f"message {i}"))))
    return out


LATCHED = [qos_io.profile(depth=1, durability="transient_local")]
BEST_EFFORT = [qos_io.profile(reliability="best_effort", depth=5)]


def write_bag(folder: Path, n: int = 200, **kwargs) -> list[tuple[str, bytes, int]]:
    """A bag of n PoseArrays (best effort) and n Strings, plus one latched String; returns what was written."""
    written = []
    t0 = 1_700_000_000_000_000_000
    with BagWriter(folder, **kwargs) as w:
        w.add_topic("/snake/body_poses", "geometry_msgs/msg/PoseArray", BEST_EFFORT, "RIHS01_" + "a" * 64)
        w.add_topic("/chatter", "std_msgs/msg/String", [qos_io.profile()])
        w.add_topic("/latched", "std_msgs/msg/String", LATCHED)
        from std_msgs.msg import String
        data = serialize(String(data="latched"))
        w.write("/latched", data, t0)
        written.append(("/latched", data, t0))
        for i, (topic, data) in enumerate(_messages(n)):
            t = t0 + (i + 1) * 5_000_000
            w.write(topic, data, t)
            written.append((topic, data, t))
    return written


def test_bag_read_back_by_rosbags_and_mcap_with_qos_and_schemas(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.interfaces import QosDurability, QosReliability
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / "run"
    written = write_bag(bag, chunk_size=4096, max_file_size=6000)
    files = sorted(bag.glob("*.mcap"))
    assert len(files) >= 2, "the size limit splits the bag into several .mcap files"

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == {
            "/snake/body_poses": "geometry_msgs/msg/PoseArray", "/chatter": "std_msgs/msg/String",
            "/latched": "std_msgs/msg/String"}
        latched = conns["/latched"].ext.offered_qos_profiles[0]
        assert latched.durability == QosDurability.TRANSIENT_LOCAL and latched.depth == 1
        assert conns["/snake/body_poses"].ext.offered_qos_profiles[0].reliability == QosReliability.BEST_EFFORT
        assert conns["/snake/body_poses"].digest == "RIHS01_" + "a" * 64
        got = [(c.topic, bytes(raw), t) for c, t, raw in reader.messages()]
        decoded = store.deserialize_cdr(got[-2][1], "geometry_msgs/msg/PoseArray")
    assert got == written
    assert decoded.header.frame_id == "world" and len(decoded.poses) == 10

    # The mcap library with the ros2 decoder, from the schemas in the files alone.
    seen = []
    for f in files:
        with f.open("rb") as handle:
            reader = make_reader(handle, decoder_factories=[DecoderFactory()])
            assert reader.get_header().profile == "ros2"
            for schema, channel, message, obj in reader.iter_decoded_messages(log_time_order=True):
                assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
                assert "offered_qos_profiles" in channel.metadata
                seen.append((channel.topic, message.log_time, obj))
    assert [(t, lt) for t, lt, _ in seen] == [(t, lt) for t, _, lt in written]
    last_pose = [o for t, _, o in seen if t == "/snake/body_poses"][-1]
    assert last_pose.poses[3].position.x == pytest.approx(0.3) and last_pose.poses[0].position.y == pytest.approx(1.99)
    assert [o.data for t, _, o in seen if t == "/chatter"][:2] == ["message 0", "message 1"]
    assert qos_io.parse(make_reader(files[0].open("rb")).get_summary().channels[1].metadata["offered_qos_profiles"])


def test_schema_is_the_full_ros2msg_definition(tmp_path):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    write_bag(tmp_path / "b", n=2)
    with BagReader(tmp_path / "b") as reader:
        text = reader.schemas["geometry_msgs/msg/PoseArray"]
    assert "\n" + "=" * 80 + "\nMSG: geometry_msgs/Pose\n" in text
    assert "MSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text
    with BagReader(tmp_path / "b") as reader:   # several types decoded in one pass, each with its own schema
        kinds = {(m.topic, type(obj).__name__) for m, obj in reader.decoded()}
    assert kinds == {("/snake/body_poses", "PoseArray"), ("/chatter", "String"), ("/latched", "String")}
    parsed = get_types_from_msg(text.split("=" * 80)[0], "geometry_msgs/msg/PoseArray")
    store = get_typestore(Stores.ROS2_JAZZY)
    assert [f[0] for f in parsed["geometry_msgs/msg/PoseArray"][1]] == \
        [f[0] for f in store.fielddefs["geometry_msgs/msg/PoseArray"][1]]


def _truncate(path: Path, keep: float) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


@pytest.mark.reliability("bags", "a cut bag is refused, then recovered")
def test_cut_bag_is_refused_then_recovered_for_both_readers(tmp_path):
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "cut"
    written = write_bag(bag, n=300, chunk_size=4096)
    mcap = next(bag.glob("*.mcap"))
    _truncate(mcap, 0.6)
    with pytest.raises(BagError, match="recover"):
        BagReader(bag)
    with pytest.raises(Exception):
        with Reader(bag) as r:
            list(r.messages())
    result = run_snake("bag", "recover", str(bag), "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    kept = report["messages"]
    assert 0.4 * len(written) < kept < len(written)
    assert (bag / (mcap.name + ".damaged")).exists()
    with Reader(bag) as r:
        got = [(c.topic, bytes(raw), t) for c, t, raw in r.messages()]
        assert sum(c.msgcount for c in r.connections) == kept
        assert next(c for c in r.connections if c.topic == "/latched").ext.offered_qos_profiles[0].depth == 1
    assert got == written[:kept], "recovery keeps exactly the readable prefix"
    with mcap.open("rb") as handle:
        assert sum(1 for _ in make_reader(handle).iter_messages()) == kept
    info = json.loads(run_snake("bag", "info", str(bag), "--json").stdout)
    assert info["message_count"] == kept
    from snake_msgs_json import validate
    validate(info, "bag_info")
    validate(report, "bag_recover")


@pytest.mark.reliability("bags", "missing / empty / not MCAP / wrong profile / truncated: clear error")
@pytest.mark.parametrize("case", ["missing", "empty_folder", "not_mcap", "wrong_profile", "truncated_header"])
def test_bad_bags_give_clear_errors(tmp_path, case):
    from mcap.writer import Writer

    path = tmp_path / "bag"
    expected = {"missing": "no such bag", "empty_folder": "not a bag", "not_mcap": "not an MCAP file",
                "wrong_profile": "expected 'ros2'", "truncated_header": "damaged or unfinished"}[case]
    if case != "missing":
        path.mkdir()
    if case == "not_mcap":
        (path / "bag_0.mcap").write_text("hello, not a bag\n")
    elif case == "wrong_profile":
        with (path / "bag_0.mcap").open("wb") as f:
            w = Writer(f)
            w.start(profile="ros1", library="test")
            w.finish()
    elif case == "truncated_header":
        write_bag(tmp_path / "good", n=5)
        (path / "bag_0.mcap").write_bytes(next((tmp_path / "good").glob("*.mcap")).read_bytes()[:30])
    with pytest.raises(BagError, match=expected):
        BagReader(path)
    result = run_snake("bag", "info", str(path))
    assert result.returncode == 2 and result.stdout == ""
    assert expected in result.stderr and len(result.stderr.strip().splitlines()) == 1
    if case == "wrong_profile":
        result = run_snake("bag", "recover", str(path))
        assert result.returncode == 2 and "expected 'ros2'" in result.stderr


@pytest.mark.reliability("bags", "bad writer input refused; metadata kept current")
def test_writer_refuses_bad_input_and_keeps_metadata_current(tmp_path):
    bag = tmp_path / "w"
    w = BagWriter(bag, flush_interval=0.05)
    with pytest.raises(BagError, match="absolute"):
        w.add_topic("chatter", "std_msgs/msg/String")
    with pytest.raises(BagError, match="no .msg definition"):
        w.add_topic("/x", "no_such_msgs/msg/Thing")
    with pytest.raises(BagError, match="not added"):
        w.write("/nope", b"\x00\x01\x00\x00", 1)
    w.add_topic("/chatter", "std_msgs/msg/String")
    from std_msgs.msg import String
    for i in range(5):
        w.write("/chatter", serialize(String(data=str(i))), 1_000 + i)
    time.sleep(0.1)
    assert w.poll(), "the open chunk is flushed once it is flush_interval old"
    meta = (bag / "metadata.yaml").read_text()
    assert "message_count: 5" in meta and "/chatter" in meta
    w.close()
    with pytest.raises(BagError, match="exists already"):
        BagWriter(bag)


def test_split_by_duration_is_one_bag_for_both_readers(tmp_path):
    from rosbags.rosbag2 import Reader
    from std_msgs.msg import String

    bag = tmp_path / "split"
    with BagWriter(bag, max_file_duration=1.0) as w:
        w.add_topic("/chatter", "std_msgs/msg/String")
        for i in range(35):                          # 3.4 s of messages, 0.1 s apart
            w.write("/chatter", serialize(String(data=str(i))), 10**18 + i * 100_000_000)
    assert [p.name for p in sorted(bag.glob("*.mcap"))] == ["split_0.mcap", "split_1.mcap", "split_2.mcap", "split_3.mcap"]
    with Reader(bag) as r:
        assert [int(bytes(raw)[8:-1]) for _, _, raw in r.messages()] == list(range(35))
    with BagReader(bag) as reader:
        assert reader.message_count == 35 and reader.duration_ns == 3_400_000_000


def test_player_keeps_relative_timing_and_rate(tmp_path):
    from snake_bag.core.player import Player

    write_bag(tmp_path / "p", n=40)          # 81 messages 5 ms apart
    with BagReader(tmp_path / "p") as reader:
        topics = list(reader.topics)
        for rate in (1.0, 2.0):
            sent: list[tuple[str, int]] = []
            player = Player(reader, topics, rate=rate)
            stats = player.run(lambda t, d: sent.append((t, time.perf_counter_ns())), threading.Event())
            assert [t for t, _ in sent] == [m.topic for m in reader.messages()]
            spacing = np.diff([s for _, s in sent]) / 1e6
            assert np.median(np.abs(spacing - 5.0 / rate)) < 1.0
            assert stats.sent == 81
        with pytest.raises(BagError, match="rate"):
            Player(reader, topics, rate=0.0)
        with pytest.raises(BagError, match="beyond"):
            Player(reader, topics, start_offset=100.0)
        # A start offset still gives latched topics their last earlier message first.
        sent = []
        Player(reader, topics, start_offset=0.1).run(lambda t, d: sent.append(t), threading.Event())
        assert sent[0] == "/latched" and len(sent) == 1 + sum(1 for m in reader.messages() if m.log_time >= reader.start_ns + 100_000_000)


def simulated_bag(folder: Path, actions: list[int], pre_split: bool = False) -> None:
    """A bag of a real PyBullet run on rubble: body poses and joint states each control tick, the terrain
    markers once and the body markers at 10 Hz as the sim node publishes them (ros_interface). `pre_split`:
    the layout of bags recorded before the terrain got its own topic (both on /snake/markers, two publishers)."""
    from geometry_msgs.msg import Pose, PoseArray
    from sensor_msgs.msg import JointState

    from snake_sim_node.core.expansion import expand
    from snake_sim_node.core.spec import WorldSpec
    from snake_sim_node.core.world import World
    from snake_ros import messages

    spec = WorldSpec.load("rubble", 1)
    terrain_topic = "/snake/markers" if pre_split else "/snake/terrain_markers"
    with BagWriter(folder) as w, World(spec) as world:
        w.add_topic("/snake/body_poses", "geometry_msgs/msg/PoseArray", [qos_io.profile()])
        w.add_topic("/snake/joint_states", "sensor_msgs/msg/JointState", [qos_io.profile()])
        w.add_topic("/snake/markers", "visualization_msgs/msg/MarkerArray", LATCHED * (2 if pre_split else 1))
        if not pre_split:
            w.add_topic(terrain_topic, "visualization_msgs/msg/MarkerArray", LATCHED)
        w.write(terrain_topic, serialize(messages.terrain_markers(spec.terrain, 0.0)), 1)
        rate = spec.physics.control_rate
        ticks = 0
        for a in actions:
            for targets in expand(world.joint_angles(), spec.actions[a], spec.robot, spec.actions, rate):
                world.tick(targets)
                ns = int(round(world.sim_time * 1e9))
                positions, quats = world.body_poses()
                pa = PoseArray()
                pa.header.frame_id = "world"
                pa.header.stamp.sec, pa.header.stamp.nanosec = ns // 10**9, ns % 10**9
                for p, q in zip(positions.tolist(), quats.tolist()):
                    pose = Pose()
                    pose.position.x, pose.position.y, pose.position.z = p
                    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
                    pa.poses.append(pose)
                js = JointState(name=list(spec.robot.joint_names), position=world.joint_angles().tolist())
                js.header.stamp = pa.header.stamp
                w.write("/snake/body_poses", serialize(pa), 10 + ns)
                w.write("/snake/joint_states", serialize(js), 10 + ns)
                if ticks % 6 == 0:   # 10 Hz of the 60 Hz control rate
                    bodies = messages.body_markers(positions, quats, spec.robot.body_length, spec.robot.body_half_width, ns / 1e9)
                    w.write("/snake/markers", serialize(bodies), 10 + ns)
                ticks += 1


def test_render_gif_strip_and_plot_of_a_simulated_run(tmp_path):
    import imageio.v3 as iio

    bag = tmp_path / "sim"
    simulated_bag(bag, [15, 16, 17, 18])
    result = run_snake("render", str(bag), "-o", str(tmp_path / "run.gif"), "--plot", str(tmp_path / "plot.png"),
                       "--json", timeout=300)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["written"] == [str(tmp_path / "run.gif"), str(tmp_path / "plot.png")]
    frames = iio.imread(tmp_path / "run.gif", index=None)
    assert frames.shape[0] >= 5
    diffs = [np.mean(np.abs(frames[i].astype(int) - frames[i + 1].astype(int))) for i in range(len(frames) - 1)]
    assert np.mean(np.array(diffs) > 0) > 0.8, "the snake moves: consecutive frames differ"
    assert np.mean(np.abs(frames[0].astype(int) - frames[-1].astype(int))) > np.min(diffs)
    # terrain drawn: grey rock pixels in the first frame
    grey = np.all(np.abs(frames[0][..., :3].astype(int) - 190) < 25, axis=-1)
    assert grey.mean() > 0.001
    strip = run_snake("render", str(bag), "-o", str(tmp_path / "frames.png"), "--stills", "4", timeout=300)
    assert strip.returncode == 0, strip.stderr
    img = iio.imread(tmp_path / "frames.png")
    assert img.shape[1] > 2.5 * img.shape[0], "a horizontal strip of stills"
    assert iio.imread(tmp_path / "plot.png").shape[0] > 100
    bad = run_snake("render", str(bag), "-o", str(tmp_path / "run.avi"))
    assert bad.returncode == 2 and ".gif, .mp4" in bad.stderr


@pytest.mark.parametrize("pre_split", [False, True], ids=["terrain_markers", "pre-split bag"])
def test_render_metrics_match_the_reward_functions(tmp_path, pre_split):
    from snake_bag.core.plot import run_metrics
    from snake_bag.core.run import load_run
    from snake_sim_node.core import reward as rw

    bag = tmp_path / "sim"
    simulated_bag(bag, [15], pre_split=pre_split)
    run = load_run(bag)
    settings = dataclasses.replace(rw.RewardSettings.load(), form="paper", c_des=3.0)
    m = run_metrics(run, settings)
    y_at = np.interp(m["t_joints"], m["t"], m["y_min"])
    assert m["reward"] == pytest.approx([rw.reward(y, c, 3.0, "paper") for y, c in zip(y_at, m["c_pairwise"])])
    hinge = run_metrics(run, dataclasses.replace(settings, form="hinge", c_des=7.0))["reward"]
    assert hinge == pytest.approx([rw.reward(y, c, 7.0, "hinge") for y, c in zip(y_at, m["c_pairwise"])])
    assert m["y_min"] == pytest.approx([rw.y_min(p, run.positions[0]) for p in run.positions])
    assert m["y_min"][0] == 0.0 and np.any(m["y_min"] != 0.0)
    assert m["c_pairwise"][-1] == pytest.approx(rw.c_pairwise(run.joint_angles[-1]))
    from snake_sim_node.core.spec import WorldSpec
    rocks = WorldSpec.load("rubble", 1).terrain.rocks
    # The rocks, each where the terrain says, and nothing else: not the ground slab, not the body boxes.
    assert len(run.boxes) == len(rocks) > 0
    assert np.allclose(sorted((b.x, b.y) for b in run.boxes), sorted((r.x, r.y) for r in rocks))


@pytest.mark.parametrize("pre_split", [False, True], ids=["terrain_markers", "pre-split bag"])
def test_the_player_plays_the_terrain_on_its_own_latched_topic(tmp_path, pre_split):
    from visualization_msgs.msg import MarkerArray

    from snake_bag.core.player import Player

    bag = tmp_path / "sim"
    simulated_bag(bag, [15, 16], pre_split=pre_split)
    with BagReader(bag) as reader:
        topics = list(reader.topics)
        player = Player(reader, topics, rate=50.0)
        assert player.added == ({"/snake/terrain_markers": "/snake/markers"} if pre_split else {})
        assert {"/snake/markers", "/snake/terrain_markers"} <= set(player.latched)
        sent: list[tuple[str, bytes]] = []
        player.run(lambda t, d: sent.append((t, d)), threading.Event())
        recorded = list(reader.messages())
        assert len(sent) == len(recorded)                       # nothing lost, nothing added
        terrain = [d for t, d in sent if t == "/snake/terrain_markers"]
        bodies = [d for t, d in sent if t == "/snake/markers"]
        assert len(terrain) == 1 and len(bodies) > 5
        decode = lambda d: rclpy_serialization.deserialize_message(d, MarkerArray)   # noqa: E731
        assert {m.ns for m in decode(terrain[0]).markers} == {"terrain"}
        assert all([m.ns for m in decode(d).markers] == ["bodies"] * 10 for d in bodies)
        # From a start offset: the terrain and the last earlier bodies first, each on its own topic.
        late = []
        Player(reader, topics, rate=50.0, start_offset=0.5).run(lambda t, d: late.append((t, d)), threading.Event())
        first = {t for t, _ in late[:2]}
        assert first == {"/snake/terrain_markers", "/snake/markers"}
        assert [t for t, _ in late].count("/snake/terrain_markers") == 1


@pytest.mark.reliability("CLI arguments", "bad `snake bag record` arguments change nothing")
def test_record_bad_arguments_change_nothing(tmp_path):
    existing = tmp_path / "existing"
    write_bag(existing, n=2)
    before = sorted(p.name for p in existing.iterdir())
    for args, text in (([ "-o", str(existing)], "exists already"), (["chatter", "-o", str(tmp_path / "a")], "must be absolute"),
                       (["--regex", "(", "-o", str(tmp_path / "b")], "not a valid regular expression")):
        result = run_snake("record", *args, timeout=60)
        assert result.returncode == 2 and text in result.stderr, result.stderr
    assert sorted(p.name for p in existing.iterdir()) == before
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_player_loops_until_stopped(tmp_path):
    from snake_bag.core.player import Player

    write_bag(tmp_path / "l", n=10)           # 21 messages over 0.1 s
    with BagReader(tmp_path / "l") as reader:
        stop = threading.Event()
        sent: list[str] = []
        timer = threading.Timer(0.35, stop.set)
        timer.start()
        stats = Player(reader, list(reader.topics), loop=True).run(lambda t, d: sent.append(t), stop)
        timer.cancel()
    assert stats.stopped and stats.loops >= 2 and len(sent) >= 2 * 21
    assert sent[:21] == sent[21:42], "every pass plays the same sequence"


def test_topic_filter_selects_like_ros2_bag_record():
    from snake_bag.core.select import TopicFilter

    everything = TopicFilter(exclude=["/rosout"])
    assert everything("/snake/joint_states") and not everything("/rosout") and not everything("/_hidden/x")
    chosen = TopicFilter(topics=["/a"], regex=r"/snake/.*", exclude_regex=r".*/markers")
    assert [t for t in ("/a", "/b", "/snake/body_poses", "/snake/markers") if chosen(t)] == ["/a", "/snake/body_poses"]
    with pytest.raises(BagError, match="absolute"):
        TopicFilter(exclude=["rosout"])


def test_frame_sampling_never_asks_for_more_frames_than_poses():
    """A pose stamped far in the future (a wall-clock stamp in a sim-time bag) must not size a huge array."""
    from snake_bag.core.animation import frame_indices

    times = np.array([0.0, 0.05, 0.1, 1.8e9])
    assert frame_indices(times, 10.0).tolist() == [0, 1, 2, 3]
    regular = np.arange(0, 2.0 + 1e-9, 1 / 60)
    picked = frame_indices(regular, 10.0)
    assert len(picked) == 21 and np.allclose(np.diff(regular[picked]), 0.1, atol=1 / 60)


def test_rendering_leaves_the_callers_matplotlib_backend_alone(tmp_path):
    """render draws on its own Agg canvases (matplotlib's object API): a caller's backend stays what it chose
    and pyplot is never loaded (matplotlib.use("Agg") inside the library switched it for the whole process)."""
    import subprocess
    import sys

    code = (
        "import sys; from pathlib import Path; import numpy as np, matplotlib\n"
        "matplotlib.use('svg')\n"
        "from snake_bag.core.run import ActionSpan, Box, Run\n"
        "from snake_bag.core.animation import render_animation, render_strip\n"
        "from snake_bag.core.plot import render_plot\n"
        "pos = np.zeros((6, 10, 3)); pos[:, :, 0] = np.linspace(-0.45, 0.45, 10); pos[:, :, 1] = np.linspace(0, 0.2, 6)[:, None]\n"
        "run = Run(times=np.linspace(0.0, 1.0, 6), positions=pos, boxes=[Box(0.0, 0.5, 0.02, 0.1, 0.1, 0.04, 0.3)],\n"
        "          actions=ActionSpan.sequence([15, 16], ['a', 'b'], [0.5, 0.5]))\n"
        f"out = Path({str(tmp_path)!r})\n"
        "frames = render_animation(run, out / 'run.gif', fps=5.0); stills = render_strip(run, out / 'frames.png', 3)\n"
        "render_plot(run, out / 'plot.png', tier=1)\n"
        "print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules, frames, stills)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["svg", "False", "6", "3"], out.stdout
    assert all((tmp_path / f).stat().st_size > 1000 for f in ("run.gif", "frames.png", "plot.png"))


def _damage_every(path: Path, every: int = 50_000, run: int = 256) -> list[int]:
    """256-byte runs of 0xff every 50 kB through the middle half of a file (the outside pass's damage)."""
    data = bytearray(path.read_bytes())
    at = list(range(len(data) // 4, 3 * len(data) // 4, every))
    for a in at:
        data[a:a + run] = b"\xff" * run
    path.write_bytes(bytes(data))
    return at


@pytest.mark.reliability("bags", "a damaged bag (0xff runs mid-file) is called damaged, where and how much is "
                                 "readable, by info / render / replay / recover; recover salvages the good chunks")
def test_damaged_bag_is_called_damaged_and_recover_salvages_its_good_chunks(tmp_path):
    from conftest import fresh_ros_env
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "hit"
    written = write_bag(bag, n=3000, chunk_size=8192)
    mcap = next(bag.glob("*.mcap"))
    assert mcap.stat().st_size > 200_000, "big enough for several 50 kB hits"
    hits = _damage_every(mcap)
    assert len(hits) >= 2
    with pytest.raises(BagError, match=r"damaged \(bytes .*of 6,001 messages are in undamaged chunks"):
        BagReader(bag)
    info = run_snake("bag", "info", str(bag))
    assert info.returncode == 2 and info.stdout == "" and "Traceback" not in info.stderr
    assert len(info.stderr.strip().splitlines()) == 1 and "damaged" in info.stderr and "snake bag recover" in info.stderr
    render = run_snake("render", str(bag), "-o", str(tmp_path / "run.gif"))
    assert render.returncode == 2 and "damaged" in render.stderr and "Traceback" not in render.stderr, render.stderr
    assert not (tmp_path / "run.gif").exists()
    replay = run_snake("replay", str(bag), timeout=60, env=fresh_ros_env())
    assert replay.returncode == 2 and "damaged" in replay.stderr and "Traceback" not in replay.stderr, replay.stderr
    meta_before = (bag / "metadata.yaml").read_bytes()

    result = run_snake("bag", "recover", str(bag), "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    from snake_msgs_json import validate
    validate(report, "bag_recover")
    (f,) = report["files"]
    assert f["intact"] is False and f["damaged"] and "fails its CRC" in f["error"]
    assert all(any(d["start"] <= h < d["end"] or d["start"] <= h + 255 < d["end"] for d in f["damaged"])
               for h in hits if h < f["damaged"][-1]["end"]), "every reported range covers a hit"
    kept = f["messages"]
    assert 0 < kept < len(written) and f["lost"] == len(written) - kept
    assert (bag / (mcap.name + ".damaged")).exists() and (bag / "metadata.yaml").read_bytes() != meta_before
    with Reader(bag) as r:
        got = [(c.topic, bytes(raw), t) for c, t, raw in r.messages()]
    assert len(got) == kept and set(got) <= set(written), "only messages that were written, unaltered"
    with BagReader(bag) as reader:
        assert reader.message_count == kept and len(list(reader.messages())) == kept
    text = run_snake("bag", "recover", str(tmp_path / "nothing"))
    assert text.returncode == 2
    again = run_snake("bag", "recover", str(bag))
    assert again.returncode == 0 and "intact" in again.stdout


@pytest.mark.reliability("CLI arguments", "`snake render BAG --plot` (and no -o) writes beside the bag folder, never into it")
def test_render_defaults_write_beside_the_bag_folder_not_into_it(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    bag = run / "bag"
    simulated_bag(bag, [15])
    before = sorted(p.name for p in bag.iterdir())
    plot = run_snake("render", str(bag), "--plot", "--json", timeout=300)
    assert plot.returncode == 0, plot.stderr
    assert json.loads(plot.stdout)["written"] == [str(run / "plot.png")]
    gif = run_snake("render", str(bag), "--json", timeout=300)
    assert gif.returncode == 0, gif.stderr
    assert json.loads(gif.stdout)["written"] == [str(run / "run.gif")]
    assert sorted(p.name for p in bag.iterdir()) == before, "the bag folder holds only the bag"


def test_a_bag_written_without_crcs_is_read_as_intact(tmp_path):
    """Another writer's MCAP file whose chunks carry no CRC (0, as the MCAP spec allows) is not called damaged."""
    from mcap.writer import CompressionType, Writer

    bag = tmp_path / "other"
    bag.mkdir()
    with (bag / "other_0.mcap").open("wb") as f:
        w = Writer(f, chunk_size=4096, compression=CompressionType.ZSTD, enable_crcs=False)
        w.start(profile="ros2", library="another writer")
        schema = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channel = w.register_channel("/chatter", "cdr", schema, {"offered_qos_profiles": ""})
        for i in range(2000):
            w.add_message(channel, 1_700_000_000_000_000_000 + i * 1000, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00", 0, i)
        w.finish()
    with BagReader(bag) as reader:
        assert reader.message_count == 2000 and len(list(reader.messages())) == 2000
