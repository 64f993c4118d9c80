"""`snake traverse`, the main job, end to end on a small field with a short depth: through the real ROS 2
graph (separate processes, real DDS, the recorder's bag) and in process (--no-ros)."""
import json

import numpy as np
import pytest

from conftest import run_snake


def _check_run_folder(out, summary):
    for name in ("summary.json", "plan.json", "run.gif", "frames.png", "plot.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    import imageio.v2 as imageio
    frames = imageio.mimread(out / "run.gif")
    assert len(frames) >= 2
    assert any(not np.array_equal(frames[0], f) for f in frames[1:])     # the snake moves in the animation
    plan = json.loads((out / "plan.json").read_text())
    assert summary["actions"] == plan["actions"][: summary["actions_executed"]]
    assert summary["evaluations"] == plan["evaluations"] > 0


def test_traverse_through_the_graph_leaves_a_consistent_run_folder(tmp_path, ros_env):
    out = tmp_path / "run"
    result = run_snake("traverse", "--terrain", "rubble", "--seed", "11", "--depth", "6", "--tier", "3",
                       "--beam", "3", "--ranker", "random", "--workers", "1", "--out", str(out), "--json",
                       timeout=600, env=ros_env)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    assert summary == json.loads((out / "summary.json").read_text())
    assert summary["mode"] == "ros2-graph" and summary["state"] == "done"
    assert summary["actions_executed"] == 6 and summary["replans"] == 1     # receding horizon: one replan per tier
    _check_run_folder(out, summary)
    # the baseline beside the result: the open-loop gait on the same field for the same simulated time
    gait = summary["baselines"]["gait"]
    assert gait["sim_time_s"] == pytest.approx(3.0, abs=1e-6) and len(gait["steps"]) == 6
    assert gait["y_min"] == max(gait["y_min_by_direction"].values())
    # the bag is a rosbag2 folder an independent reader opens, and it agrees with the summary
    from rosbags.highlevel import AnyReader
    with AnyReader([out / "bag"]) as reader:
        topics = {c.topic for c in reader.connections}
        assert {"/snake/body_poses", "/snake/joint_states", "/snake/atomic_action", "/snake/action_status",
                "/snake/plan", "/clock"} <= topics
        sent = [reader.deserialize(raw, c.msgtype).data
                for c, _, raw in reader.messages([c for c in reader.connections if c.topic == "/snake/atomic_action"])]
        statuses = [json.loads(reader.deserialize(raw, c.msgtype).data)
                    for c, _, raw in reader.messages([c for c in reader.connections if c.topic == "/snake/action_status"])]
    assert sent == summary["actions"]
    assert [s["id"] for s in statuses if s["event"] == "done"] == summary["actions"]
    # The executed run follows the clone's prediction (exact clone, sim paused while planning) while every
    # action starts when the one before it ends. Under load the executor can see the end's joint state a
    # control tick late: the next action then starts late, from other joint angles, and on rubble the runs
    # part (1.5 cm seen once on a busy machine). Late starts are read from the bag's `started` stamps
    # (within a round of 3: a round's first action starts from a fresh snapshot whenever it was taken).
    from snake_sim_node.core.actions import ActionSet
    from snake_sim_node.core.robot import RobotModel
    actions = ActionSet.load(None, RobotModel.load(None).pair_count)
    started = [(s["id"], s["stamp"]) for s in statuses if s["event"] == "started"]
    lags = [0.0] + [round(t - (t0 + actions.get(a0).duration), 4) for (a0, t0), (_, t) in zip(started, started[1:])]
    plan = json.loads((out / "plan.json").read_text())
    on_time = all(lag < 1e-3 for k, lag in enumerate(lags) if k % 3)   # a round's first action starts from its snapshot
    # An action can also start on time by its stamp and still reach the simulator a tick late (the executor's
    # trajectory crosses DDS under load): sim_node says so in its log.
    late = [line for line in (out / "sim_node.log").read_text().splitlines() if "after their start stamp" in line]
    on_time = on_time and not late
    lags = (lags, late)
    for predicted, executed in zip(plan["predicted"], plan["executed"]):
        assert abs(predicted["y_min"] - executed["y_min"]) < (0.005 if on_time else 0.05), (lags, predicted, executed)


def test_traverse_in_process(tmp_path):
    out = tmp_path / "run"
    result = run_snake("traverse", "--no-ros", "--terrain", "rubble", "--seed", "11", "--depth", "6",
                       "--beam", "3", "--ranker", "random", "--workers", "1", "--out", str(out), "--json", timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    assert summary["mode"] == "in-process" and summary["state"] == "done" and summary["bag"] is None
    assert summary["actions_executed"] == 6 and summary["replans"] == 1   # the graph's round structure (same driver)
    assert summary["fidelity"]["max_relative_error"] < 1e-9      # same process, same clone: exact
    _check_run_folder(out, summary)


@pytest.mark.reliability("CLI arguments", "one-line error, exit code 2, no run folder written")
@pytest.mark.parametrize("args, fragment", [
    (["--depth", "7", "--tier", "3"], "multiple"),
    (["--beam", "99"], "beam"),
    (["--terrain", "moon"], "unknown terrain"),
    (["--model", "/nonexistent.npz"], "no such model file"),
])
def test_traverse_bad_settings(tmp_path, args, fragment):
    out = tmp_path / "run"
    result = run_snake("traverse", "--seed", "1", "--out", str(out), *args)
    assert result.returncode == 2
    assert fragment in result.stderr
    assert not out.exists()


@pytest.mark.reliability("CLI arguments", "two `snake traverse --no-ros` into one --out at once: one runs, the other is "
                                          "refused (in use / not empty), exit 2; no run is lost silently")
def test_two_traversals_into_one_run_folder_one_is_refused(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "run"
    args = [sys.executable, "-m", "snake_cli.main", "traverse", "--no-ros", "--no-render", "--terrain", "flat",
            "--seed", "0", "--depth", "2", "--tier", "1", "--beam", "1", "--workers", "1", "--out", str(out), "--json"]
    runs = [subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = []
    for run in runs:
        try:
            stdout, stderr = run.communicate(timeout=300)
        except subprocess.TimeoutExpired:
            run.kill()
            raise
        results.append((run.returncode, stdout, stderr))
    codes = sorted(code for code, _, _ in results)
    assert codes == [0, 2], [(c, e[-800:]) for c, _, e in results]
    refused = next(e for c, _, e in results if c == 2)
    assert f"run folder {out}" in refused and ("in use by another run" in refused or "not empty" in refused), refused
    winner = json.loads(next(o for c, o, _ in results if c == 0))
    assert json.loads((out / "summary.json").read_text()) == winner
    assert not (out / ".snake_run.lock").exists()
