"""Issue 16, the newcomer's first hour: baselines beside the planner's result, pictures written where asked,
a warning (and a refusal) before a search that cannot finish, a progress line in a pipe, no pybullet
banner, the shipped SVM model by default, `snake terrains`, `--domain-id`."""
from __future__ import annotations

import json
import re

import pytest
import yaml

from conftest import REPO, run_snake, wait_for

BANNER = "pybullet build time"


def _planner_config(tmp_path, **cost_guard) -> str:
    """A copy of config/planner.yaml with some cost_guard values changed."""
    data = yaml.safe_load((REPO / "config" / "planner.yaml").read_text())
    data["cost_guard"].update(cost_guard)
    path = tmp_path / "planner.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


# --- 1, 2: baselines in summary.json and the plot; pictures where asked ---------------------------------------
def test_traverse_summary_has_the_baselines_and_the_pictures_are_where_asked(tmp_path):
    out = tmp_path / "run"
    common = ["--no-ros", "--terrain", "rubble", "--seed", "11", "--depth", "6", "--tier", "3", "--beam", "2",
              "--workers", "1"]
    result = run_snake("traverse", *common, "--compare", "random", "--out", str(out), "--json", timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    assert summary == json.loads((out / "summary.json").read_text())
    for name in ("frames.png", "plot.png", "run.gif"):
        assert (out / name).stat().st_size > 0, name
    assert summary["settings"]["ranker"] == "svm" and summary["settings"]["model"].endswith("models/default.npz")

    gait = summary["baselines"]["gait"]
    # the same simulated time as the planner's six 0.5 s actions, the better of the two directions
    assert gait["sim_time_s"] == pytest.approx(3.0, abs=1e-6) and len(gait["steps"]) == 6
    assert gait["y_min"] == max(gait["y_min_by_direction"].values())
    assert gait["y_min_by_direction"][str(gait["direction"])] == gait["y_min"]
    # ... and it is the gait `snake plan --search gait` runs on the same field (config direction -1)
    plan = run_snake("plan", "--search", "gait", "--depth", "6", "--terrain", "rubble", "--seed", "11", "--json")
    assert plan.returncode == 0, plan.stderr
    assert json.loads(plan.stdout)["y_min"][-1] == pytest.approx(gait["y_min_by_direction"]["-1"], abs=1e-9)

    random = summary["baselines"]["random"]
    assert random["evaluations"] > 0 and len(random["steps"]) == 6 and random["ranker_seed"] == 0
    # "same settings, ranker random": exactly the traversal a user gets with --ranker random
    alone = run_snake("traverse", *common, "--ranker", "random", "--out", str(tmp_path / "alone"), "--no-render",
                      "--json", timeout=600)
    assert alone.returncode == 0, alone.stderr[-3000:]
    alone = json.loads(alone.stdout)
    assert random["y_min"] == pytest.approx(alone["y_min"], abs=1e-9)
    assert random["evaluations"] == alone["evaluations"]
    # printed too, not only in the file
    text = run_snake("traverse", *common, "--out", str(tmp_path / "text"), "--no-render", timeout=600)
    assert text.returncode == 0, text.stderr[-3000:]
    assert re.search(r"baseline open-loop sidewinding gait, same field, 3\.0 s simulated: y_min [+-]\d", text.stdout)
    assert BANNER not in text.stdout + text.stderr


def test_render_plot_goes_where_o_says(tmp_path):
    from test_bag_files import simulated_bag

    bag = tmp_path / "sim"
    simulated_bag(bag, [15, 16])
    target = tmp_path / "elsewhere" / "my_plot.png"
    target.parent.mkdir()
    result = run_snake("render", str(bag), "--plot", "-o", str(target), "--json", timeout=300)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["written"] == [str(target)]
    assert target.stat().st_size > 0
    assert not (bag / "plot.png").exists() and not list(bag.glob("*.png"))


def test_stills_show_the_whole_field_and_name_the_running_action(tmp_path):
    """The top view reaches the far rocks of a rubble field; each still's title names its action."""
    from snake_bag.core.animation import _Scene
    from snake_bag.core.run import ActionSpan, Box, Run, action_at
    from snake_sim_node.core.spec import WorldSpec
    import numpy as np

    spec = WorldSpec.load("rubble", 11)
    positions = np.zeros((3, 10, 3))
    positions[:, :, 0] = np.linspace(-0.45, 0.45, 10)
    run = Run(times=np.array([0.0, 0.25, 0.75]), positions=positions,
              boxes=[Box(r.x, r.y, r.height / 2, r.size_x, r.size_y, r.height, r.yaw) for r in spec.terrain.rocks],
              actions=ActionSpan.sequence([15, 16], ["sidewind_left_0", "sidewind_left_1"], [0.5, 0.5]))
    scene = _Scene(run, panels=3)
    top = scene.fig.axes[0]
    far = max(r.y + max(r.size_x, r.size_y) / 2 for r in spec.terrain.rocks)
    assert top.get_xlim()[1] >= far > 2.0       # the goal direction y runs to the right
    for k in range(3):
        scene.show(k, k)
    titles = [t.get_text() for t in scene.titles]
    assert "15 sidewind_left_0" in titles[0] and "16 sidewind_left_1" in titles[2]
    assert action_at(run.actions, 0.75).id == 16 and action_at(run.actions, 1.5) is None


# --- 6, 7: the cost guard and the progress line ------------------------------------------------------------------
@pytest.mark.reliability("CLI arguments", "a search above the configured bound is refused without --force: exit 2, nothing written")
def test_an_oversize_search_is_refused_without_force(tmp_path):
    out = tmp_path / "result.json"
    result = run_snake("plan", "--search", "exhaustive", "--depth", "6", "--out", str(out))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "1,892,332,295 simulations" in lines[0] and "--force" in lines[0], result.stderr
    assert "estimated" in lines[0] and not out.exists() and result.stdout == ""
    run = tmp_path / "run"
    result = run_snake("traverse", "--search", "tiered", "--ranker", "all", "--seed", "1", "--out", str(run))
    assert result.returncode == 2 and "refused" in result.stderr and "883,400" in result.stderr
    assert not run.exists()


def test_force_runs_a_search_above_the_bound(tmp_path):
    config = _planner_config(tmp_path, max_simulations=10)
    args = ["plan", "--search", "greedy", "--depth", "1", "--workers", "1", "--planner-config", config, "--json"]
    refused = run_snake(*args)
    assert refused.returncode == 2 and "above the bound of 10 simulations" in refused.stderr
    forced = run_snake(*args, "--force", timeout=300)
    assert forced.returncode == 0, forced.stderr
    assert json.loads(forced.stdout)["evaluations"] == 35
    assert "at most 70 simulations" in forced.stderr   # 35, and 35 for the tier searched again without the backtrack rule


def test_a_piped_plan_prints_progress_lines_at_a_low_rate_and_no_banner(tmp_path):
    config = _planner_config(tmp_path, progress_interval_s=1.0)
    result = run_snake("plan", "--search", "greedy", "--depth", "4", "--terrain", "rubble", "--seed", "1",
                       "--workers", "1", "--planner-config", config, "--json", timeout=600)
    assert result.returncode == 0, result.stderr
    json.loads(result.stdout)                     # stdout stays one JSON object
    lines = result.stderr.strip().splitlines()
    assert lines[0].startswith("snake plan: greedy search, depth 4: at most 280 simulations")
    progress = [l for l in lines if l.startswith("[greedy]")]
    assert len(progress) >= 2, result.stderr      # at least one tick and the final state
    assert progress[-1].startswith("[greedy] 100 %") and "140 simulations" in progress[-1]
    wall = json.loads(result.stdout)["wall_time_s"]
    assert len(progress) <= wall / 1.0 + 3        # one a second, not one per update (35 updates per tier)
    assert not any("\r" in l for l in lines)
    assert BANNER not in result.stderr + result.stdout


# --- 5, 8: defaults and listings -----------------------------------------------------------------------------------
def test_plan_with_the_svm_ranker_defaults_to_the_shipped_model():
    result = run_snake("plan", "--search", "beam", "--depth", "3", "--tier", "3", "--beam", "2", "--ranker", "svm",
                       "--terrain", "rubble", "--seed", "2", "--workers", "1", "--json", timeout=300)
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert payload["settings"]["model"].endswith("models/default.npz") and payload["evaluations"] > 0


def test_terrains_lists_every_terrain_with_its_parameters():
    result = run_snake("terrains", "--json")
    assert result.returncode == 0, result.stderr
    rows = {r["name"]: r for r in json.loads(result.stdout)["terrains"]}
    config = yaml.safe_load((REPO / "config" / "terrains.yaml").read_text())["terrains"]
    assert set(rows) == set(config)
    assert rows["rubble"]["parameters"]["count"] == rows["rubble"]["rocks"] == config["rubble"]["count"]
    assert rows["rubble"]["seeded"] and not rows["flat"]["seeded"]
    text = run_snake("terrains")
    assert text.returncode == 0 and "rubble: rubble, 40 rock(s)" in text.stdout and "y_range" in text.stdout


def test_traverse_help_lists_no_option_that_does_nothing():
    result = run_snake("traverse", "--help")
    assert result.returncode == 0
    assert "--headless" not in result.stdout
    for option in ("--search", "--no-render", "--timeout", "--compare", "--force", "--domain-id"):
        assert option in result.stdout, option


# --- 9: domain isolation -------------------------------------------------------------------------------------------
@pytest.mark.reliability("CLI arguments", "a bad --domain-id is a one-line error, exit code 2")
def test_bad_domain_id_is_refused():
    result = run_snake("launch", "--domain-id", "102", "--no-record")
    assert result.returncode == 2 and "0..101" in result.stderr


def test_launch_domain_id_puts_the_graph_on_that_domain(processes, ros_env):
    """`snake launch --domain-id D` started from a shell on another domain: a probe on D hears the sim,
    a probe on the shell's domain does not."""
    from sensor_msgs.msg import JointState

    from tools.probe import Probe
    from snake_ros import graph_names

    shell_domain = int(ros_env["ROS_DOMAIN_ID"])
    domain = shell_domain % 100 + 1
    launch = processes.snake("launch", "--domain-id", str(domain), "--no-record", "--nodes", "sim_node")
    there = Probe(dict(ros_env, ROS_DOMAIN_ID=str(domain)), "probe_there")
    here = Probe(ros_env, "probe_here")
    try:
        for probe in (there, here):
            probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
        wait_for(lambda: there.received("joint_states"), 120, message="joint states on the --domain-id domain")
        assert not here.received("joint_states")
        assert launch.poll() is None
    finally:
        there.close()
        here.close()
    assert processes.stop(launch) == 0
    assert f"ROS domain {domain}" in launch.stderr.read()


def test_a_message_stamped_before_the_first_clock_does_not_stretch_the_time_axis():
    """The demo's bag had one joint state stamped 0 (before /clock): its wall-clock log time put the plot's
    end 1.8e9 s after its start. Sim stamps win; log times only for a bag without any stamps."""
    from snake_bag.core.run import stamped

    wall = 1_797_427_848_043_620_823
    assert stamped([0, 16_666_667, 33_333_333], [wall, wall + 1, wall + 2]) == ([16_666_667, 33_333_333], [1, 2])
    assert stamped([0, 0], [wall, wall + 5]) == ([wall, wall + 5], [0, 1])


# --- issue 28, item 1: the README's by-hand snippet, verbatim, under `snake launch` ---------------------------------
def _readme_snippet() -> str:
    text = (REPO / "README.md").read_text()
    start = text.index("```python", text.index("Send an atomic action")) + len("```python")
    return text[start:text.index("```", start)]


@pytest.mark.reliability("README: the by-hand snippet", "run verbatim 20 times under `snake launch` (recorder on): "
                         "every id queued, started and done")
def test_the_readme_snippet_sends_an_id_that_is_done_every_time_under_snake_launch(processes, ros_env, tmp_path):
    """The snippet waited for any subscription: the recorder's matched first, and the id was published before
    the executor's had (nothing printed in 5 of 8 tries, no count). Now it waits for the executor's."""
    import subprocess
    import sys

    from sensor_msgs.msg import JointState

    from snake_ros import graph_names
    from tools.probe import Probe

    snippet = _readme_snippet()
    assert "executor_node" in snippet
    launch = processes.snake("launch", "--bag", str(tmp_path / "bag"))
    probe = Probe(ros_env, "probe_snippet")
    try:
        probe.subscribe("joint_states", JointState, graph_names.QOS["joint_states"])
        wait_for(lambda: probe.received("joint_states"), 120, message="joint states from the launched graph")
    finally:
        probe.close()
    outcomes = []
    for attempt in range(20):
        run = subprocess.run([sys.executable, "-c", snippet], env=ros_env, capture_output=True, text=True, timeout=90)
        events = [json.loads(line) for line in run.stdout.splitlines() if line.startswith("{")]
        outcomes.append([e["event"] for e in events if e.get("id") == 15])
        assert run.returncode == 0, run.stderr[-2000:]
    assert launch.poll() is None
    missed = [k for k, seen in enumerate(outcomes) if seen[-3:] != ["queued", "started", "done"]]
    assert not missed, f"tries without queued, started, done for id 15: {missed} of 20 ({outcomes})"
