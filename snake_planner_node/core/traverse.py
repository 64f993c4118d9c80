"""Crossing a field in closed loop, in process (no ROS graph): the receding-horizon driver
(snake_planner_node.core.receding) with an in-process World as the robot and its snapshots as the search
roots. Produces the same plan record as planner_node (snake_msgs_json schema `plan`) and a recording of the
run for the pictures, and the run summary shared with the ROS 2 traversal (`summarize`)."""
from __future__ import annotations

import dataclasses
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from snake_sim_node.core.clone import predict_from_snapshot, snapshot, snapshot_positions
from snake_sim_node.core.expansion import expand
from snake_sim_node.core.gaps import NO_GAP, GapNoise, RealityGap, noisy_measurement
from snake_sim_node.core.reward import Metrics
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.twin import MeasurementError, TwinSettings, twin_snapshot
from snake_sim_node.core.world import World

from snake_planner_node.core.plan_record import Plan
from snake_planner_node.core.receding import EXECUTED, PlanCancelled, PlanFailed, drive
from snake_planner_node.core.search import Planner, SearchResult, SearchSettings

SUMMARY_SCHEMA = "snake_atomic/traverse_summary@1"
Progress = Callable[[dict[str, Any]], None]


@dataclass
class Recording:
    """Body positions and joint angles over (simulated) time, sampled every few control ticks."""

    times: list[float] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)
    joint_angles: list[np.ndarray] = field(default_factory=list)
    late_commands: int = 0   # commands that reached the robot late (a gap's latency): their first set-points missed

    def sample(self, world: World) -> None:
        """Record the world's time, body positions and joint angles now."""
        self.times.append(world.sim_time)
        self.positions.append(world.body_positions())
        self.joint_angles.append(world.joint_angles())


@dataclass(frozen=True)
class RobotSetup:
    """Which robot a traversal drives and where the planner's roots come from: the robot is the model
    (`spec`) with `gap` applied (and, with `config_dir`, built from that folder's files); `twin` set: every
    root is a twin of the (gap-noisy) measured state on the planner's model, otherwise the robot's own exact
    snapshot (which carries the robot's spec: the planner then searches on the robot's model)."""

    gap: RealityGap = field(default_factory=lambda: RealityGap(NO_GAP))
    config_dir: str | None = None
    twin: TwinSettings | None = None

    def robot_spec(self, model: WorldSpec) -> WorldSpec:
        """The robot's spec for the field of `model`."""
        base = (WorldSpec.load(model.terrain.name, model.terrain.seed, self.config_dir) if self.config_dir
                else model)
        return self.gap.apply(base)

    def to_dict(self) -> dict[str, Any]:
        """summary.json's `robot`: which model the robot ran and where the planner's snapshots came from."""
        model = f"config_dir {self.config_dir}" if self.config_dir else "the package's config/"
        return {"model": model if self.gap.name == NO_GAP else f"{model} + gap {self.gap.name}",
                "config_dir": self.config_dir, "gap": self.gap.to_dict(),
                "snapshots": ("measured: a twin of the package's model at the robot's measured state" if self.twin
                              else "exact: the robot's own simulator state"),
                "twin": dataclasses.asdict(self.twin) if self.twin else None}


def run_late(world: World, action_id: int, late_ticks: int, on_tick: Callable[[World], None] | None = None) -> Metrics:
    """World.run_action with its command `late_ticks` control ticks late: those ticks hold the previous
    targets and the trajectory goes on from its (k + 1)-th point, as sim_node follows a late trajectory."""
    action = world.spec.actions.get(action_id)
    stream = expand(world.joint_angles(), action, world.robot, world.spec.actions, world.spec.physics.control_rate)
    for k, row in enumerate(stream):
        world.tick(world.targets if k < late_ticks else row)
        if on_tick is not None:
            on_tick(world)
    return world.metrics()


class InProcessRobot:
    """The driver's world in process (RecedingWorld): the robot is a World, a round's root its snapshot (or,
    with a twin, a twin of its measured state on the model `spec`)."""

    def __init__(self, robot: World, spec: WorldSpec, planner: Planner, on_tick: Callable[[World], None],
                 setup: RobotSetup | None = None, real_time_factor: float = 0.0) -> None:
        self.robot, self.spec, self.planner, self.on_tick = robot, spec, planner, on_tick
        self.real_time_factor = real_time_factor   # > 0: each control tick paced to wall time, as sim_node does
        self.setup = setup or RobotSetup()
        self.noise = GapNoise(self.setup.gap)
        self.late_commands = 0   # as sim_node counts them: a command whose first set-points were missed
        # the twin's episode start: the first measurement (noisy, as a twin_node's would be)
        self.start = np.asarray(noisy_measurement(robot, self.noise).poses.positions) if self.setup.twin else None

    def take_snapshot(self) -> dict[str, Any]:
        """The round's search root: the robot's world as a snapshot, or the twin of its measured state."""
        if self.setup.twin is None:
            return snapshot(self.robot)
        try:
            return twin_snapshot(self.spec, noisy_measurement(self.robot, self.noise), self.robot.sim_time,
                                 self.setup.twin, start_positions=self.start)
        except MeasurementError as exc:
            raise PlanFailed(f"twin: {exc}") from None

    def predict(self, root: dict[str, Any], actions: Sequence[int]) -> tuple[dict[str, Any], np.ndarray]:
        """The model's prediction (PredictingWorld): `root`'s world runs `actions`; its snapshot and bodies."""
        return predict_from_snapshot(root, list(actions))

    def positions(self, root: dict[str, Any]) -> np.ndarray:
        """The body positions a root was taken at (a twin's: its fit of the measured bodies)."""
        return snapshot_positions(root)

    def search(self, root: Any, settings: SearchSettings, tier_offset: int, cancel: threading.Event) -> SearchResult:
        """One search from `root` with the traversal's planner."""
        return self.planner.plan(root, settings, cancel=cancel)

    def action_name(self, action_id: int) -> str:
        """The name of an action of the field's action set."""
        return self.spec.actions[action_id].name

    def execute(self, actions: Sequence[int], on_done: Callable[[Metrics], None], cancel: threading.Event) -> None:
        """Run the actions on the robot's world, the cancel event checked before each."""
        on_tick = self.on_tick
        if self.real_time_factor > 0:
            period = 1.0 / (self.robot.spec.physics.control_rate * self.real_time_factor)
            began, ticks = time.monotonic(), 0

            def on_tick(world: World) -> None:
                nonlocal ticks
                ticks += 1
                self.on_tick(world)
                wait = began + ticks * period - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
        for action_id in actions:
            if cancel.is_set():
                raise PlanCancelled()
            late = self.noise.latency()
            self.late_commands += late > 0
            on_done(run_late(self.robot, action_id, late, on_tick) if late
                    else self.robot.run_action(action_id, on_tick))


def traverse_in_process(spec: WorldSpec, settings: SearchSettings, planner: Planner, receding: bool = True,
                        progress: Progress | None = None, cancel: threading.Event | None = None,
                        record_every: int = 6, cancel_reason: str = "cancelled",
                        setup: RobotSetup | None = None,
                        pipeline_tolerance_m: float | None = None,
                        real_time_factor: float = 0.0, commit_actions: int | None = None) -> tuple[Plan, Recording]:
    """Plan and execute `settings.depth` actions on a world of `spec` (the receding-horizon driver);
    returns (plan record, recording). `progress` gets the plan's JSON after each executed action; a set
    `cancel` ends the plan `cancelled` with `cancel_reason`. `setup`: a robot that is not the model
    (RobotSetup: a gap, another config folder, a twin as the planner's roots). Every round's prediction
    error is measured (the robot predicts: receding.PredictingWorld); `pipeline_tolerance_m` plans while
    moving and `commit_actions` runs only that many of each round's actions (receding.drive). `real_time_factor` > 0 paces the robot's control ticks to wall time (the
    robot's idle time between rounds then compares with its motion time as on a real robot)."""
    plan = Plan.new(1, settings, receding)
    recording = Recording()
    ticks = 0

    def on_tick(world: World) -> None:
        nonlocal ticks
        ticks += 1
        if ticks % record_every == 0:
            recording.sample(world)

    def on_progress(plan: Plan, event: str) -> None:
        if event == EXECUTED and progress is not None:
            progress(plan.to_dict())

    setup = setup or RobotSetup()
    with World(setup.robot_spec(spec)) as robot:
        recording.sample(robot)
        driven = InProcessRobot(robot, spec, planner, on_tick, setup, real_time_factor)
        try:
            drive(plan, driven, settings, receding, cancel=cancel, progress=on_progress, cancel_reason=cancel_reason,
                  pipeline_tolerance_m=pipeline_tolerance_m, commit_actions=commit_actions)
        finally:
            recording.late_commands = driven.late_commands
        recording.sample(robot)
    return plan, recording


def summarize(plan: dict[str, Any], terrain: str, seed: int, start_mean_y: float, wall_time_s: float,
              bag: str | None, files: list[str], mode: str, robot: RobotSetup | None = None,
              late_commands: int | None = None) -> dict[str, Any]:
    """summary.json of a traversal (ROS 2 graph or in process) from its plan record; `robot`: which robot it
    drove and where the planner's snapshots came from (default: the model itself, exact snapshots);
    `late_commands`: how many commands reached the robot late (None: not known)."""
    executed = plan.get("executed", [])
    last = executed[-1] if executed else {"y_min": 0.0, "reward": 0.0, "c_pairwise": 0.0, "mean_y": 0.0}
    predicted = plan.get("predicted", [])[: len(executed)]
    errors = [abs(e["reward"] - p["reward"]) / max(abs(p["reward"]), 1e-9) for p, e in zip(predicted, executed)]
    prediction = plan.get("prediction")
    if prediction is not None:   # each round's reward error too, at its last executed action
        prediction = {**prediction, "rounds": [
            {**r, "relative_error": errors[min(r["start"] + len(r["actions"]), len(errors)) - 1]
             if r["start"] < len(errors) else None} for r in prediction["rounds"]]}
    return {
        "schema": SUMMARY_SCHEMA,
        "mode": mode, "terrain": terrain, "seed": seed, "state": plan.get("state", "unknown"),
        "reason": plan.get("reason", ""),
        "settings": plan.get("settings", {}),
        "actions_planned": len(plan.get("actions", [])), "actions_executed": len(executed),
        "actions": plan.get("actions", [])[: len(executed)],
        "names": plan.get("names", [])[: len(executed)],
        # the snake's mean lateral displacement; y_min is the paper's smallest displacement of any body
        "lateral_distance_m": (last.get("mean_y", start_mean_y) - start_mean_y) if executed else 0.0,
        "y_min": last["y_min"], "reward": last["reward"], "c_pairwise": last["c_pairwise"],
        "evaluations": plan.get("evaluations", 0), "pruned": plan.get("pruned", {}),
        "replans": plan.get("replans", 0),
        "widened_tiers": plan.get("widened_tiers", 0), "fallback_tiers": plan.get("fallback_tiers", 0),
        "planning_time_s": plan.get("search_wall_time_s", 0.0), "wall_time_s": wall_time_s,
        "predicted_reward": predicted[-1]["reward"] if predicted else None,
        "executed_reward": last["reward"] if executed else None,
        "fidelity": {"final_relative_error": errors[-1] if errors else None,
                     "max_relative_error": max(errors) if errors else None},
        "robot": {**(robot or RobotSetup()).to_dict(), "late_commands": late_commands},
        "prediction": prediction,
        "bag": bag, "files": files,
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
