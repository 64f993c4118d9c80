"""Every config file has a JSON Schema (config/schemas/), the users' reference (docs/config.md) and what every
loader checks: a bad value is refused with the file, the key path and what was expected."""

from __future__ import annotations

import json
import re
import shutil
import time

import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from conftest import REPO, run_snake  # noqa: E402
from snake_config.loader import ConfigError, check_config, config_schema, load_config, ros_parameters  # noqa: E402


CONFIG = REPO / "config"


NAMES = sorted(p.name[: -len(".yaml")] for p in CONFIG.glob("*.yaml"))


ROS_FILES = {"snake_params": "/snake/sim_node", "bag": "recorder_node", "foxglove": "foxglove_node"}


def test_every_config_file_has_a_schema_and_every_schema_a_file():
    schemas = sorted(p.name[: -len(".schema.json")] for p in (CONFIG / "schemas").glob("*.schema.json"))
    assert schemas == NAMES
    from tools.docs import CONFIG_FILES
    assert sorted(CONFIG_FILES) == NAMES   # and docs/config.md documents each


@pytest.mark.parametrize("name", NAMES)
def test_every_shipped_config_file_validates_against_its_schema(name):
    data = load_config(CONFIG / f"{name}.yaml", name)
    assert data == yaml.safe_load((CONFIG / f"{name}.yaml").read_text())


def _properties(node, path=""):
    """(path, schema) of every key a schema describes: properties, map values, list items, $defs."""
    for key, sub in node.get("properties", {}).items():
        yield f"{path}.{key}", sub
        yield from _properties(sub, f"{path}.{key}")
    if isinstance(node.get("additionalProperties"), dict):
        yield f"{path}.<name>", node["additionalProperties"]
        yield from _properties(node["additionalProperties"], f"{path}.<name>")
    if isinstance(node.get("items"), dict):
        yield from _properties(node["items"], f"{path}[]")
    for key, sub in node.get("$defs", {}).items():
        yield from _properties(sub, f"$defs.{key}")


@pytest.mark.parametrize("name", NAMES)
def test_every_key_of_every_schema_is_described(name):
    schema = config_schema(name)
    assert schema["description"] and schema["additionalProperties"] is False
    keys = list(_properties(schema))
    assert len(keys) > 3
    undescribed = [path for path, sub in keys if not sub.get("description")
                   and not ("$ref" in sub and schema["$defs"][sub["$ref"].split("/")[-1]].get("description"))]
    assert undescribed == []


def test_schema_enums_are_the_codes_constants():
    """The choices a schema allows are the ones the code knows (a new search, ranker, mode... needs both)."""
    from snake_planner_node.core import collect_settings, models
    from snake_planner_node.core.features import FEATURE_SETS
    from snake_planner_node.core.rankers import RANKER_NAMES
    from snake_planner_node.core.search.settings import BACKENDS, SEARCHES
    from snake_sim_node.core.actions import KINDS
    from snake_sim_node.core.executor import MODES
    from snake_sim_node.core.robot import AXES

    planner, learning = config_schema("planner"), config_schema("learning")
    search = planner["properties"]["search"]["properties"]
    params = config_schema("snake_params")["properties"]
    node = lambda n: params[f"/snake/{n}"]["properties"]["ros__parameters"]["properties"]   # noqa: E731
    train = learning["properties"]["train"]["properties"]
    actions = config_schema("atomic_actions")
    action = actions["properties"]["actions"]["items"]["properties"]
    assert tuple(search["search"]["enum"]) == SEARCHES == tuple(node("planner_node")["search"]["enum"])
    assert tuple(search["ranker"]["enum"]) == RANKER_NAMES == tuple(node("planner_node")["ranker"]["enum"])
    assert set(search["backend"]["enum"]) == set(BACKENDS) == set(node("planner_node")["backend"]["enum"])
    assert tuple(node("executor_node")["mode"]["enum"]) == MODES
    assert tuple(learning["properties"]["collect"]["properties"]["mode"]["enum"]) == collect_settings.MODES
    assert tuple(train["kind"]["enum"]) == models.KINDS and tuple(train["target"]["enum"]) == models.TARGETS
    assert tuple(train["target_scaling"]["enum"]) == models.TARGET_SCALINGS
    assert tuple(train["features"]["enum"]) == tuple(FEATURE_SETS)
    assert tuple(actions["$defs"]["axes"]["items"]["enum"]) == AXES
    assert tuple(k for k in action if k in KINDS) == KINDS
    # the keys a section allows are settings its dataclass has (the loaders pass them on as keywords)
    from snake_planner_node.core.search.settings import SearchSettings
    assert set(search) <= set(SearchSettings.__dataclass_fields__)
    from snake_planner_node.core.training import TrainSettings
    assert set(train) == set(TrainSettings.__dataclass_fields__)


DELETE = object()


def _set(data, dotted, value):
    *parents, last = dotted.split(".")
    for key in parents:
        data = data[int(key)] if isinstance(data, list) else data[key]
    if value is DELETE:
        del data[last]
    elif isinstance(data, list):
        data[int(last)] = value
    else:
        data[last] = value


def _load_with_the_files_own_loader(name, path, monkeypatch):
    """The loader the code uses for config/<name>.yaml, given the (bad) file at `path`."""
    from snake_planner_node.core.collect_settings import load_learning_config
    from snake_planner_node.core.search.settings import SearchSettings
    from snake_sim_node.core.actions import ActionSet
    from snake_sim_node.core.gaps import load_gaps
    from snake_sim_node.core.physics import PhysicsSettings
    from snake_sim_node.core.reward import RewardSettings
    from snake_sim_node.core.robot import RobotModel
    from snake_sim_node.core.terrain import TerrainLibrary

    loaders = {"robot": RobotModel.load, "atomic_actions": ActionSet.load, "terrains": TerrainLibrary.load,
               "physics": PhysicsSettings.load, "reward": RewardSettings.load, "planner": SearchSettings.from_config,
               "learning": load_learning_config, "reality_gaps": load_gaps}
    if name in loaders:
        return loaders[name](path)
    # ROS parameter files are read from the share folder (the nodes' defaults): a share with the bad file
    monkeypatch.setenv("SNAKE_ATOMIC_SHARE", str(path.parent.parent))
    return ros_parameters(path.name, ROS_FILES[name])


BAD = [   # (file, key, bad value, what the error says after "<file>: ")
    ("robot", "bodies.count", 1, "bodies.count: 1 is less than the minimum of 2"),
    ("robot", "bodies.shape", "sphere", "bodies.shape: 'sphere' is not one of ['box', 'capsule']"),
    ("robot", "joints.pairs", 5, "joints.pairs: 10 bodies need 9 joint pairs, got 5"),
    ("atomic_actions", "actions.0.relax.rate", 0, "actions[0].relax.rate: 0 is less than or equal to the minimum of 0"),
    ("atomic_actions", "actions.5.shift.toward", "up", "actions[5].shift.toward: 'up' is not one of ['tail', 'head']"),
    ("atomic_actions", "defaults.duration", "long", "defaults.duration: 'long' is not of type 'number'"),
    ("atomic_actions", "actions.15.gait.name", "crawl", "actions[15].gait.name: unknown gait 'crawl'"),
    ("atomic_actions", "actions.1.relax", {"axes": ["yaw"], "rate": 0.1},
     "actions[1]: exactly one expansion of ('delta', 'shift', 'relax', 'gait') expected, found ['delta', 'relax']"),
    ("atomic_actions", "actions.2.name", "head_lift", "action names must be unique"),
    ("terrains", "terrains.step.height", -0.1, "terrains.step.height: -0.1 is less than or equal to the minimum of 0"),
    ("terrains", "terrains.rubble.kind", "lava", "terrains.rubble.kind: 'lava' is not one of ['flat', 'step', 'rocks', 'rubble']"),
    ("terrains", "terrains.step.width", DELETE, "terrains.step: 'width' is a required property"),
    ("terrains", "terrains.big_rock.rocks.0.size_x", "big", "terrains.big_rock.rocks[0].size_x: 'big' is not of type 'number'"),
    ("physics", "solver_iterations", 0, "solver_iterations: 0 is less than the minimum of 1"),
    ("physics", "control_rate", 70.0, "control period must be a whole number of time steps, got 3.4286"),
    ("physics", "blowup.max_speed", "fast", "blowup.max_speed: 'fast' is not of type 'number'"),
    ("reward", "pruning.coil_distance", DELETE, "pruning: 'coil_distance' is a required property"),
    ("reward", "pruning.coil_min_separation", 2.5, "pruning.coil_min_separation: 2.5 is not of type 'integer'"),
    ("planner", "search.search", "astar", "search.search: 'astar' is not one of ['exhaustive', 'greedy', 'tiered', 'beam', 'gait']"),
    ("planner", "search.beems", 5, "search: Additional properties are not allowed ('beems' was unexpected)"),
    ("planner", "cost_guard.max_simulations", 0, "cost_guard.max_simulations: 0 is less than the minimum of 1"),
    ("planner", "gait_baseline.direction", 2, "gait_baseline.direction: 2 is not one of [1, -1]"),
    ("learning", "train.kind", "cluster", "train.kind: 'cluster' is not one of ['classify', 'regress', 'rank']"),
    ("learning", "held_out_seeds.start", 1100, "training and held-out seeds overlap (1100..1199)"),
    ("learning", "collect", DELETE, "'collect' is a required property"),
    ("learning", "evaluate.roc_C", [0.1, -1], "evaluate.roc_C[1]: -1 is less than or equal to the minimum of 0"),
    ("snake_params", "/snake/sim_node.ros__parameters.seed", -1, "/snake/sim_node.ros__parameters.seed: -1 is less than the minimum of 0"),
    ("snake_params", "/snake/executor_node.ros__parameters.mode", "burst",
     "/snake/executor_node.ros__parameters.mode: 'burst' is not one of ['stream', 'trajectory']"),
    ("snake_params", "/snake/planner_node.ros__parameters.depht", 6,
     "/snake/planner_node.ros__parameters: Additional properties are not allowed ('depht' was unexpected)"),
    ("bag", "recorder_node.ros__parameters.chunk_size", 0, "recorder_node.ros__parameters.chunk_size: 0 is less than the minimum of 1"),
    ("bag", "replay_node.ros__parameters.rate", "fast", "replay_node.ros__parameters.rate: 'fast' is not of type 'number'"),
    ("foxglove", "foxglove_node.ros__parameters.port", 70000,
     "foxglove_node.ros__parameters.port: 70000 is greater than the maximum of 65535"),
    ("snake_params", "/snake/twin_node.ros__parameters.velocities", "guess",
     "/snake/twin_node.ros__parameters.velocities: 'guess' is not one of ['zero', 'estimate']"),
    ("reality_gaps", "gaps.mass_heavy.mass_scale", 0, "gaps.mass_heavy.mass_scale: 0 is less than or equal to the minimum of 0"),
    ("reality_gaps", "gaps.latency.latency_ticks", [1], "gaps.latency.latency_ticks: [1] is too short"),
    ("reality_gaps", "gaps.noise.pose_sigma", 0.005, "gaps.noise: Additional properties are not allowed ('pose_sigma' was unexpected)"),
]


def test_every_file_has_bad_value_cases():
    assert {case[0] for case in BAD} == set(NAMES)


@pytest.mark.reliability("config: every file", "ConfigError naming the file, the key path and what was expected")
@pytest.mark.parametrize("name, key, value, message", BAD, ids=[f"{c[0]}:{c[1]}" for c in BAD])
def test_a_bad_value_is_refused_naming_the_file_and_the_key(tmp_path, monkeypatch, name, key, value, message):
    data = yaml.safe_load((CONFIG / f"{name}.yaml").read_text())
    _set(data, key, value)
    path = tmp_path / "config" / f"{name}.yaml"
    path.parent.mkdir()
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as error:
        _load_with_the_files_own_loader(name, path, monkeypatch)
    assert str(error.value).startswith(f"{path}: {message}"), str(error.value)


def test_a_file_of_another_kind_is_named_as_such(tmp_path):
    path = tmp_path / "physics.yaml"
    path.write_text((CONFIG / "reward.yaml").read_text())
    with pytest.raises(ConfigError, match=re.escape(f"{path}: schema is 'snake_atomic/reward@1', expected snake_atomic/physics@<version>")):
        load_config(path, "physics")


def test_a_snapshot_is_checked_by_the_same_schemas():
    """A clone is built from a snapshot's copy of the config (JSON: a delta's joint keys become strings)."""
    from snake_sim_node.core.clone import spec_from_dict, spec_to_dict
    from snake_sim_node.core.spec import WorldSpec

    spec = WorldSpec.load("big_rock", 0)
    data = json.loads(json.dumps(spec_to_dict(spec)))
    clone = spec_from_dict(data)
    assert clone.robot == spec.robot and clone.physics == spec.physics and clone.reward == spec.reward
    assert [a.params for a in clone.actions.actions] == [a.params for a in spec.actions.actions]
    data["robot"]["joints"]["limit"] = 0
    with pytest.raises(ConfigError, match=re.escape("snapshot.robot: joints.limit: 0 is less than or equal to the minimum of 0")):
        spec_from_dict(data)


def test_check_config_names_the_top_level():
    with pytest.raises(ConfigError, match=re.escape("reward: 'c_des' is a required property")):
        check_config({"schema": "snake_atomic/reward@1", "pruning": {}}, "reward", "reward")


def test_docs_config_md_is_the_generated_reference():
    from tools.docs import config_markdown

    text = config_markdown()
    assert (REPO / "docs" / "config.md").read_text() == text, "docs/config.md is stale: run `make docs`"
    for name in NAMES:   # every file and every key of it
        assert f"## `config/{name}.yaml`" in text
    assert "| **`bodies.count`** | integer | ≥ 2, ≤ 50 | `10` |" in text


pytestmark = pytest.mark.timeout(300)


def _config_copy(tmp_path, name: str, edit) -> str:
    folder = tmp_path / "config"
    shutil.copytree(REPO / "config", folder)
    path = folder / f"{name}.yaml"
    path.write_text(edit(path.read_text()))
    return str(folder)


@pytest.mark.reliability("config: sizes", "a robot of 1,000 bodies, a rubble count of 10^8 (or more rocks than fit): "
                                          "refused at once naming the key, nothing simulated")
@pytest.mark.parametrize("case", ["bodies_1000", "rubble_1e8", "rubble_does_not_fit"])
def test_huge_robot_and_rubble_configs_are_refused_at_once(tmp_path, case):
    if case == "bodies_1000":
        folder = _config_copy(tmp_path, "robot", lambda t: re.sub(r"pairs: 9\b", "pairs: 999",
                                                                   re.sub(r"count: 10\b", "count: 1000", t)))
        terrain, expected = "flat", "robot.yaml: "
    elif case == "rubble_1e8":
        folder = _config_copy(tmp_path, "terrains", lambda t: t.replace("count: 40 ", "count: 100000000 "))
        terrain, expected = "rubble", "terrains.rubble.count: 100000000 is greater than the maximum of 1000"
    else:
        folder = _config_copy(tmp_path, "terrains", lambda t: t.replace("count: 40 ", "count: 1000 "))
        terrain, expected = "rubble", "terrain 'rubble': only "
    start = time.monotonic()
    result = run_snake("simulate", "--terrain", terrain, "--actions", "15", "--config-dir", folder, "--json", timeout=60)
    assert result.returncode == 2 and result.stdout == "", result.stderr[-2000:]
    assert expected in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr[-2000:]
    assert time.monotonic() - start < 30
    if case == "bodies_1000":   # (the schema names one of the two keys over their bound)
        assert ("bodies.count: 1000 is greater than the maximum of 50" in result.stderr
                or "joints.pairs: 999 is greater than the maximum of 49" in result.stderr), result.stderr
    if case == "rubble_does_not_fit":
        assert "of count 1000 rocks fit within max_tries 2000 draws" in result.stderr


def test_the_shipped_rubble_fields_are_whole():
    """The refusal above never hits the shipped field: every seed in use places all its rocks."""
    from snake_sim_node.core.terrain import TerrainLibrary
    library = TerrainLibrary.load()
    for seed in list(range(0, 50)) + list(range(1000, 1200)) + list(range(9000, 9100)) + [4242]:   # the README's, the learning fields
        assert len(library.make("rubble", seed).rocks) == 40
