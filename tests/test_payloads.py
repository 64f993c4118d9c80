"""Bounded reading of every payload (snake_msgs_json, the config and bag readers): JSON on topics and services,
JSON / YAML files, bag metadata - nested or large input refused with one line, no recursion, nothing unsafe."""

from __future__ import annotations

import json
import re

import pytest

rclpy = pytest.importorskip("rclpy")

from conftest import REPO, run_snake  # noqa: E402


pytestmark = pytest.mark.timeout(300)


START = 90.0


# --- bounded JSON / YAML at every entry point (item 4) ----------------------------------------------------
DEEP_YAML = "[" * 100_000                                          # yaml recursed: RecursionError traceback


DEEP_BLOCK_YAML = "a:\n" + "".join(" " * (i + 1) + "- \n" for i in range(3000))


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


# --- containment (no ROS) ---------------------------------------------------------------------------------
def _sources() -> list:
    skip = {".venv", "build", "dist", ".git", "runs", "node_modules"}
    return [p for p in REPO.rglob("*.py") if not (set(p.relative_to(REPO).parts) & skip)
            and p.parent.name != "tests"]


@pytest.mark.reliability("containment: code", "no pickle, no shell=True, no unsafe YAML; every np.load refuses pickles")
def test_no_pickle_no_shell_no_unsafe_yaml_in_the_code():
    offenders = []
    for path in _sources():
        text = path.read_text()
        rel = path.relative_to(REPO)
        for pattern in (r"shell\s*=\s*True", r"^\s*import pickle", r"^\s*from pickle", r"allow_pickle\s*=\s*True",
                        r"yaml\.load\(", r"\beval\(", r"os\.system\("):
            for m in re.finditer(pattern, text, re.M):
                offenders.append(f"{rel}:{text[:m.start()].count(chr(10)) + 1}: {m.group(0).strip()}")
        for m in re.finditer(r"np\.load\(([^)]*)\)", text):
            if "allow_pickle=False" not in m.group(1):
                offenders.append(f"{rel}: np.load without allow_pickle=False")
    assert not offenders, offenders
    assert len(_sources()) > 30   # the scan saw the code


@pytest.mark.reliability("payload: JSON", "malformed / too large / NaN / wrong schema / future version / invalid: PayloadError with the reason")
@pytest.mark.parametrize("text, message", [
    ("{not json", "not valid JSON"),
    ('{"schema": "snake_atomic/action_status@1", "event": "done", "stamp": NaN}', "NaN"),
    ("x" * (4 * 1024 * 1024 + 1), "exceeds the"),
    ('["a list"]', "must be a JSON object"),
    ('{"schema": "someone/else@1"}', "expected 'snake_atomic/action_status@1'"),
    ('{"schema": "snake_atomic/action_status@2", "event": "done"}', "has schema 'snake_atomic/action_status@2'"),
    ('{"schema": "snake_atomic/action_status@1", "event": "exploded", "id": 1, "name": "", "reason": "", '
     '"queue_length": 0, "stamp": 0.0}', "invalid at event"),
])
def test_bad_json_payloads_are_refused_with_the_reason(text, message):
    import snake_msgs_json
    with pytest.raises(snake_msgs_json.PayloadError, match=re.escape(message)):
        snake_msgs_json.decode(text, "action_status")
