"""Reality gaps as data (config/reality_gaps.yaml, snake_sim_node/core/gaps.py) and `snake traverse` driving a
robot that is not the model: the gap changes the robot only, the twin and the planner keep the package's
model, summary.json says so and reports every round's prediction error, and the console's error line is
summary.json's (never 0.0 % when a round was off)."""
import json
import re

import numpy as np
import pytest
import yaml

from conftest import run_snake
from snake_config.loader import ConfigError
from snake_sim_node.core.gaps import NO_GAP, load_gaps, gap_named, write_robot_config
from snake_sim_node.core.spec import WorldSpec

GAPS = {"friction_low", "friction_high", "mass_heavy", "motors_weak", "latency", "noise", "terrain_unknown", "combined"}


def test_the_shipped_gaps_are_the_issues_and_change_what_they_say():
    gaps = load_gaps()
    assert set(gaps) == GAPS | {NO_GAP}
    model = WorldSpec.load("rubble", 3)
    assert gaps[NO_GAP].apply(model) == model
    low = gaps["friction_low"].apply(model)
    # a contact's friction is the product of both bodies' coefficients (ground and rocks have the robot's)
    assert low.robot.lateral_friction ** 2 == pytest.approx(0.75 * model.robot.lateral_friction ** 2)
    heavy = gaps["mass_heavy"].apply(model)
    assert heavy.robot.body_mass == pytest.approx(1.2 * model.robot.body_mass)
    assert gaps["motors_weak"].apply(model).robot.max_torque == pytest.approx(0.7 * model.robot.max_torque)
    taller = gaps["terrain_unknown"].apply(model)
    assert np.allclose([r.height for r in taller.terrain.rocks], [r.height + 0.01 for r in model.terrain.rocks])
    assert gaps["latency"].latency_ticks == (1, 2) and not gaps["latency"].changes_spec
    assert (gaps["noise"].joint_noise, gaps["noise"].pose_noise) == (0.01, 0.005)
    combined = gaps["combined"]
    assert combined.changes_spec and combined.has_latency and combined.has_noise
    assert model == WorldSpec.load("rubble", 3)   # the model itself is never touched


def test_the_robot_config_folder_of_a_gap_builds_the_gapped_robot(tmp_path):
    gap = gap_named("combined")
    folder = write_robot_config(gap, tmp_path / "robot")
    for terrain, seed in (("rubble", 5), ("step", 0), ("big_rock", 0)):
        model = WorldSpec.load(terrain, seed)
        robot = WorldSpec.load(terrain, seed, folder)
        expected = gap.apply(model)
        assert robot.robot == expected.robot
        assert np.allclose([r.height for r in robot.terrain.rocks], [r.height for r in expected.terrain.rocks], atol=2e-6)


def test_a_bad_gaps_file_is_refused_with_the_key(tmp_path):
    from snake_config.loader import config_file
    data = yaml.safe_load(config_file("reality_gaps.yaml").read_text())
    data["gaps"]["friction_low"]["friction_scale"] = -1
    path = tmp_path / "reality_gaps.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"gaps.friction_low.friction_scale: -1 is less than or equal to the minimum of 0"):
        load_gaps(path)
    data["gaps"]["friction_low"] = {"description": "x", "latency_ticks": [2, 1]}
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"latency_ticks \[2, 1\]: low is above high"):
        load_gaps(path)
    with pytest.raises(ConfigError, match="no reality gap 'ice': one of none, friction_low"):
        gap_named("ice")


@pytest.mark.parametrize("args, fragment", [
    (["--gap", "ice"], "no reality gap 'ice'"),
    (["--robot-config-dir", "/nonexistent/dir"], "--robot-config-dir /nonexistent/dir: no such folder"),
])
def test_bad_robot_options_are_one_line_errors(args, fragment, tmp_path):
    out = run_snake("traverse", "--terrain", "flat", "--seed", "0", "--depth", "1", "--out", str(tmp_path / "r"), *args)
    lines = [l for l in out.stderr.strip().splitlines() if not l.startswith("pybullet build time")]
    assert out.returncode == 2 and len(lines) == 1 and fragment in lines[0], out.stderr
    assert not (tmp_path / "r").exists()   # nothing was made


def test_traverse_in_process_with_a_gap_and_the_twin_reports_every_rounds_prediction_error(tmp_path):
    out = tmp_path / "run"
    result = run_snake("traverse", "--no-ros", "--terrain", "rubble", "--seed", "3", "--depth", "4", "--tier", "2",
                       "--search", "beam", "--beam", "2", "--ranker", "svm", "--workers", "1", "--no-render",
                       "--gap", "combined", "--twin", "--plan-while-moving", "0.02", "--out", str(out), timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["state"] == "done" and summary["actions_executed"] == 4
    robot = summary["robot"]
    assert robot["model"] == "the package's config/ + gap combined" and robot["gap"]["friction_scale"] == 0.75
    assert robot["snapshots"].startswith("measured") and robot["twin"]["velocities"] == "zero"
    # the combined gap delays every command 1-2 control ticks: each of the 4 missed its first set-points, counted
    assert robot["late_commands"] == 4 and "4 command(s) reached it late" in result.stdout
    prediction = summary["prediction"]
    assert prediction["pipelined"] and len(prediction["rounds"]) == 2
    assert all(r["error_m"] > 0 for r in prediction["rounds"])        # a robot that is not its model is mispredicted
    assert prediction["reused"] + prediction["replanned"] == 1
    assert prediction["worst_error_m"] == max(r["error_m"] for r in prediction["rounds"])
    plan = json.loads((out / "plan.json").read_text())
    assert plan["prediction"]["rounds"][0]["actions"] == plan["actions"][:2]
    # the console's line is summary.json's worst error
    worst = summary["fidelity"]["max_relative_error"]
    assert worst > 0
    from snake_cli.traverse_summary import percent
    # (a figure of exactly 0.0 %, not the end of "40.0 %")
    assert f"{percent(worst)} at worst" in result.stdout and not re.search(r"(?<![\d.])0\.0 %", result.stdout)
    assert f"worst {1000 * prediction['worst_error_m']:.1f} mm" in result.stdout


def test_percent_never_reads_zero_for_an_error():
    from snake_cli.traverse_summary import percent
    assert percent(0.0) == "0 %" and percent(0.0004) == "0.04 %" and percent(0.119) == "11.9 %" and percent(None) == "n/a"


def test_traverse_through_the_graph_with_a_gap_and_the_twin(tmp_path, ros_env):
    """sim_node runs the gap's robot - every gap at once: its own config folder in the run folder (friction, mass,
    motors, rocks), its commands late and its measurements noisy (sim_node's parameters) - twin_node and
    planner_node the package's model: the plan completes from measured state and every round's prediction
    error is > 0."""
    out = tmp_path / "run"
    result = run_snake("traverse", "--terrain", "rubble", "--seed", "3", "--depth", "4", "--tier", "2",
                       "--search", "beam", "--beam", "2", "--ranker", "svm", "--workers", "1", "--no-render",
                       "--gap", "combined", "--twin", "--plan-while-moving", "0.05", "--out", str(out), "--json",
                       timeout=600, env=ros_env)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    assert summary["mode"] == "ros2-graph" and summary["state"] == "done" and summary["actions_executed"] == 4
    assert summary["nodes"] == {name: 0 for name in ("recorder_node", "sim_node", "executor_node", "planner_node", "twin_node")}
    assert summary["robot"]["model"].endswith("gap combined") and summary["robot"]["snapshots"].startswith("measured")
    params = yaml.safe_load((out / "params.yaml").read_text())
    sim = params["/snake/sim_node"]["ros__parameters"]
    assert sim["config_dir"] == str((out / "robot_config").resolve())
    gap = gap_named("combined")
    assert sim["command_latency_ticks"] == list(gap.latency_ticks) and gap.has_latency
    assert (sim["joint_state_noise"], sim["body_pose_noise"]) == (gap.joint_noise, gap.pose_noise) and gap.has_noise
    sim_log = (out / "sim_node.log").read_text()
    assert f"reality gap: commands {gap.latency_ticks[0]}-{gap.latency_ticks[1]} control ticks late" in sim_log, sim_log[-2000:]
    # the late commands sim_node counted reach summary.json (its /diagnostics, read from the bag); its log is
    # throttled, so it shows at most that many
    logged = [int(n) for n in re.findall(r"\((\d+) late so far\)", sim_log)]
    assert 1 <= summary["robot"]["late_commands"] <= 4 and max(logged, default=0) <= summary["robot"]["late_commands"]
    assert params["/snake/planner_node"]["ros__parameters"]["snapshot_service"] == "twin/snapshot"
    assert params["/snake/twin_node"]["ros__parameters"]["config_dir"] == ""          # the package's model
    robot = WorldSpec.load("rubble", 3, out / "robot_config").robot
    assert robot.lateral_friction < WorldSpec.load("rubble", 3).robot.lateral_friction
    assert params["/snake/planner_node"]["ros__parameters"]["plan_while_moving"] == 0.05
    rounds = summary["prediction"]["rounds"]
    assert len(rounds) == 2 and all(r["error_m"] > 0 for r in rounds)
    # planning while moving through the graph: round 2 was searched during round 1, then run or searched again
    assert summary["prediction"]["pipelined"] and summary["prediction"]["reused"] + summary["prediction"]["replanned"] == 1
    assert summary["replans"] == 1
