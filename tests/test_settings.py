"""One source of defaults: the nodes' parameter declarations, config/snake_params.yaml (and its schema),
config/planner.yaml and the CLI's defaults and choices agree; search settings are resolved once into an
object that cannot hold an inconsistent value; a search root is one of three explicit types."""
from __future__ import annotations

import dataclasses
import json
import re

import pytest
import yaml

from conftest import REPO

from snake_planner_node.core.collect_settings import MODES as COLLECT_MODES
from snake_planner_node.core.names import BACKENDS, RANKER_NAMES, REMOTE_BACKENDS, SEARCHES, TREE_SEARCHES
from snake_planner_node.core.search import SearchError, SearchSettings, plan, search_root
from snake_planner_node.core.search.root import FactoryRoot, SnapshotRoot, SpecRoot
from snake_sim_node.core.executor import MODES
from snake_config.node_params import node_parameters

NODES = {"sim_node": "snake_sim_node/ros/sim_node.py", "executor_node": "snake_sim_node/ros/executor_node.py",
         "planner_node": "snake_planner_node/ros/planner_node.py"}
YAML = yaml.safe_load((REPO / "config" / "snake_params.yaml").read_text())
SCHEMA = json.loads((REPO / "config" / "schemas" / "snake_params.schema.json").read_text())
PLANNER_YAML = yaml.safe_load((REPO / "config" / "planner.yaml").read_text())["search"]


class Declared:
    """Stands in for an rclpy Node: records what snake_sim_node.ros.snake_ros.parameters.declare_parameters declares."""

    def __init__(self) -> None:
        self.params: dict = {}

    _parameter_overrides: dict = {}   # nothing given on a command line

    def declare_parameter(self, name, value, descriptor):
        assert name not in self.params, f"{name} declared twice"
        self.params[name] = (value, descriptor)

    def get_parameter(self, name):
        from types import SimpleNamespace
        return SimpleNamespace(value=self.params[name][0])

    def has_parameter(self, name) -> bool:
        return name in self.params


def declared(node: str) -> dict:
    from snake_ros import parameters

    fake = Declared()
    parameters.declare_parameters(fake, node)
    return fake.params


@pytest.mark.parametrize("node", NODES)
def test_a_node_declares_exactly_the_yaml_values_with_the_schemas_descriptors(node):
    values = YAML[f"/snake/{node}"]["ros__parameters"]
    described = SCHEMA["properties"][f"/snake/{node}"]["properties"]["ros__parameters"]["properties"]
    params = declared(node)
    assert set(params) == set(values) - {"use_sim_time"} and set(values) == set(described)
    for name, (value, descriptor) in params.items():
        assert value == values[name] and type(value) is type(values[name]) or isinstance(value, float), name
        entry = described[name]
        assert descriptor.description == entry["description"] and descriptor.description, name
        assert descriptor.read_only == entry.get("readOnly", False), name
        if "minimum" in entry:
            rng = descriptor.integer_range or descriptor.floating_point_range
            assert (rng[0].from_value, rng[0].to_value) == (entry["minimum"], entry["maximum"]), name
            assert entry["minimum"] <= value <= entry["maximum"], f"{name}: the default is outside its own range"


@pytest.mark.parametrize("node, path", NODES.items())
def test_no_node_writes_a_default_or_descriptor_in_code(node, path):
    """Every parameter a node has is declared from the config files: the node calls declare_parameters
    and never declare_parameter itself."""
    text = (REPO / path).read_text()
    assert f'parameters.declare_parameters(self, "{node}")' in text
    assert not re.search(r"\bdeclare_parameter\(", text) and "ParameterDescriptor(" not in text


def test_the_schemas_choices_are_the_cores_constants():
    planner = SCHEMA["properties"]["/snake/planner_node"]["properties"]["ros__parameters"]["properties"]
    executor = SCHEMA["properties"]["/snake/executor_node"]["properties"]["ros__parameters"]["properties"]
    assert tuple(planner["search"]["enum"]) == SEARCHES
    assert tuple(planner["ranker"]["enum"]) == RANKER_NAMES
    assert tuple(planner["backend"]["enum"]) == BACKENDS
    assert tuple(executor["mode"]["enum"]) == MODES


def _parsed(*argv: str):
    from snake_cli.main import build_parser

    return build_parser().parse_args(list(argv))


def _choices(command: str) -> dict:
    from snake_cli.main import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return {a.dest: tuple(a.choices) for a in sub.choices[command]._actions if a.choices}


def test_snake_traverse_defaults_are_the_planner_nodes_parameters():
    """`snake traverse` drives planner_node: its search defaults are that node's (config/snake_params.yaml)."""
    node = {name: spec.default for name, spec in node_parameters("planner_node").items()}
    args = _parsed("traverse")
    assert (args.search, args.tier, args.beam, args.ranker, args.explore, args.workers, args.backend) == (
        node["search"], node["tier"], node["beam"], node["ranker"], node["explore"], node["workers"], node["backend"])
    assert args.real_time_factor == YAML["/snake/sim_node"]["ros__parameters"]["real_time_factor"]


def test_the_cli_choices_are_the_cores_constants():
    plan_choices, traverse_choices = _choices("plan"), _choices("traverse")
    assert (plan_choices["search"], plan_choices["ranker"], plan_choices["backend"]) == (SEARCHES, RANKER_NAMES, REMOTE_BACKENDS)
    assert (traverse_choices["search"], traverse_choices["ranker"], traverse_choices["backend"]) == (
        TREE_SEARCHES, RANKER_NAMES, REMOTE_BACKENDS)
    assert _choices("collect")["backend"] == REMOTE_BACKENDS and _choices("collect")["mode"] == COLLECT_MODES


def test_snake_plan_defaults_are_planner_yaml():
    """`snake plan` leaves every search option unset; the settings then take planner.yaml's values."""
    args = _parsed("plan")
    assert all(getattr(args, k) is None for k in ("search", "depth", "tier", "beam", "ranker", "explore", "stall_root_beam",
                                                  "workers", "backend"))
    s = SearchSettings.from_config()
    for key in ("search", "depth", "tier", "explore", "stall_root_beam", "stall_gain", "backtrack_fallback", "ranker",
                "workers", "backend", "prune", "leaf_batch"):
        assert getattr(s, key) == PLANNER_YAML[key], key


def test_the_planner_node_and_planner_yaml_agree_where_they_mean_the_same():
    """The graph's planner and the offline search share depth, tier, beam, explore, workers, backend, prune."""
    node = YAML["/snake/planner_node"]["ros__parameters"]
    for key in ("depth", "tier", "beam", "explore", "workers", "backend", "prune"):
        assert node[key] == PLANNER_YAML[key], key


# --- settings resolved once -----------------------------------------------------------------------------
def test_resolved_settings_cannot_be_made_inconsistent():
    exhaustive = SearchSettings.from_config(search="exhaustive", depth=3)
    with pytest.raises(SearchError, match="exhaustive search has tier 3"):
        dataclasses.replace(exhaustive, tier=1)
    tiered = SearchSettings.from_config(search="tiered", depth=6, tier=3)
    with pytest.raises(SearchError, match="does not fit tiered search"):
        dataclasses.replace(tiered, beam=5)          # no reduction in tiered search: K is every candidate
    with pytest.raises(SearchError, match="not a multiple of tier"):
        dataclasses.replace(tiered, depth=4)
    with pytest.raises(SearchError, match="distinct ids 0..34"):
        dataclasses.replace(tiered, candidates=(3, 1))
    with pytest.raises(TypeError, match="unknown search option"):
        SearchSettings.from_config(n_reduced=5)
    assert tiered.after(7).previous_action == 7 and tiered.after(7).tier == 3


def test_a_search_refuses_settings_resolved_for_another_action_set(flat_spec):
    settings = SearchSettings.from_config(n_actions=4, search="greedy", depth=1, backend="inline")
    with pytest.raises(SearchError, match="resolved for 4 actions, the search root has 35"):
        plan(flat_spec, settings)


def test_a_search_root_is_one_of_three_types_made_in_one_place(flat_spec, flat_world):
    from snake_sim_node.core.clone import snapshot

    spec_root, again = search_root(flat_spec), search_root(flat_spec)
    assert isinstance(spec_root, SpecRoot) and spec_root.n_actions == 35 and spec_root.key == again.key
    assert search_root(spec_root) is spec_root
    snap = snapshot(flat_world)
    snap_root = search_root(snap)
    assert isinstance(snap_root, SnapshotRoot) and snap_root.n_actions == 35 and snap_root.key != spec_root.key
    with snap_root.build_world() as world:
        assert world.joint_angles().tolist() == flat_world.joint_angles().tolist()

    def factory():
        return flat_world
    factory.n_actions = 35
    assert isinstance(search_root(factory), FactoryRoot) and search_root(factory).build_world() is flat_world
    with pytest.raises(SearchError, match="malformed snapshot"):
        search_root({"schema": "snake_atomic/snapshot@1"})
    with pytest.raises(SearchError, match="not str"):
        search_root("rubble")


def test_what_a_node_reads_once_at_start_up_is_read_only():
    """sim_node and executor_node read every parameter once, planner_node starts its pool once: a run-time
    change of those would be silently ignored, so the declarations refuse it (readOnly in the schema)."""
    for node in ("sim_node", "executor_node"):
        assert all(descriptor.read_only for _, descriptor in declared(node).values()), node
    planner = declared("planner_node")
    assert planner["workers"][1].read_only and planner["backend"][1].read_only
    assert not planner["search"][1].read_only and not planner["depth"][1].read_only   # set per plan


SEARCH_SETTINGS = ("search", "depth", "tier", "beam", "explore", "explore_pool", "root_beam", "leaf_beam", "stall_root_beam",
                   "stall_gain", "backtrack_fallback", "by_category", "ranker", "ranker_seed", "oracle_lookahead", "model",
                   "workers", "backend")


def test_every_search_setting_has_one_name_in_snake_plan_snake_traverse_and_the_planner_node():
    """Issue 29, item 4: a search setting a user sets is reachable the same way from `snake plan`, `snake
    traverse` and the planner node, under one name - SearchSettings' own (stall_root_beam could once be set
    by `snake plan` only; the node's `algorithm` was the others' `search`)."""
    from snake_cli.main import build_parser

    fields = {f.name for f in dataclasses.fields(SearchSettings)}
    node = set(node_parameters("planner_node"))
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name in SEARCH_SETTINGS:
        assert name in fields and name in node, name
        for command in ("plan", "traverse"):
            assert name in {a.dest for a in sub.choices[command]._actions}, (command, name)


def test_the_planner_nodes_beam_parameters_reach_its_search_settings():
    """The node's parameters become the plan's SearchSettings (a stand-in for get_parameter, the node's own
    settings() code): every one of them, with root_beam 0 meaning the beam."""
    from snake_planner_node.ros.planner_node import PlannerNode

    values = {name: spec.default for name, spec in node_parameters("planner_node").items()}
    values.update(search="beam", ranker="random", explore=1, explore_pool=7, root_beam=0, leaf_beam=2, stall_root_beam=9,
                  stall_gain=0.25, backtrack_fallback=False, by_category=True, ranker_seed=42, oracle_lookahead=2,
                  backend="inline")
    stand_in = type("Node", (), {"n_actions": 35, "get_parameter": lambda self, name: type("P", (), {"value": values[name]})()})()
    settings, _ = PlannerNode.settings(stand_in)
    assert (settings.explore_pool, settings.root_beam, settings.leaf_beam, settings.stall_root_beam, settings.stall_gain,
            settings.backtrack_fallback, settings.by_category, settings.ranker_seed, settings.oracle_lookahead) == \
        (7, None, 2, 9, 0.25, False, True, 42, 2)
