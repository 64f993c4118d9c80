"""Crossing a field in closed loop, in process (no ROS graph): the receding-horizon driver
(snake_planner_node.core.receding) with an in-process World as the robot and its snapshots as the search
roots. Produces the same plan record as planner_node (snake_msgs_json schema `plan`) and a recording of the
run for the pictures, and the run summary shared with the ROS 2 traversal (`summarize`)."""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from snake_sim_node.core.clone import snapshot
from snake_sim_node.core.reward import Metrics
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import World

from snake_planner_node.core.plan_record import Plan
from snake_planner_node.core.receding import EXECUTED, PlanCancelled, drive
from snake_planner_node.core.search import Planner, SearchResult, SearchSettings

SUMMARY_SCHEMA = "snake_atomic/traverse_summary@1"
Progress = Callable[[dict[str, Any]], None]


@dataclass
class Recording:
    """Body positions and joint angles over (simulated) time, sampled every few control ticks."""

    times: list[float] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)
    joint_angles: list[np.ndarray] = field(default_factory=list)

    def sample(self, world: World) -> None:
        """Record the world's time, body positions and joint angles now."""
        self.times.append(world.sim_time)
        self.positions.append(world.body_positions())
        self.joint_angles.append(world.joint_angles())


class InProcessRobot:
    """The driver's world in process (RecedingWorld): the robot is a World, a round's root its snapshot."""

    def __init__(self, robot: World, spec: WorldSpec, planner: Planner, on_tick: Callable[[World], None]) -> None:
        self.robot, self.spec, self.planner, self.on_tick = robot, spec, planner, on_tick

    def take_snapshot(self) -> dict[str, Any]:
        """The robot's world as a snapshot (the round's search root)."""
        return snapshot(self.robot)

    def search(self, root: Any, settings: SearchSettings, tier_offset: int, cancel: threading.Event) -> SearchResult:
        """One search from `root` with the traversal's planner."""
        return self.planner.plan(root, settings, cancel=cancel)

    def action_name(self, action_id: int) -> str:
        """The name of an action of the field's action set."""
        return self.spec.actions[action_id].name

    def execute(self, actions: Sequence[int], on_done: Callable[[Metrics], None], cancel: threading.Event) -> None:
        """Run the actions on the robot's world, the cancel event checked before each."""
        for action_id in actions:
            if cancel.is_set():
                raise PlanCancelled()
            on_done(self.robot.run_action(action_id, self.on_tick))


def traverse_in_process(spec: WorldSpec, settings: SearchSettings, planner: Planner, receding: bool = True,
                        progress: Progress | None = None, cancel: threading.Event | None = None,
                        record_every: int = 6, cancel_reason: str = "cancelled") -> tuple[Plan, Recording]:
    """Plan and execute `settings.depth` actions on a world of `spec` (the receding-horizon driver);
    returns (plan record, recording). `progress` gets the plan's JSON after each executed action; a set
    `cancel` ends the plan `cancelled` with `cancel_reason`."""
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

    with World(spec) as robot:
        recording.sample(robot)
        drive(plan, InProcessRobot(robot, spec, planner, on_tick), settings, receding,
              cancel=cancel, progress=on_progress, cancel_reason=cancel_reason)
        recording.sample(robot)
    return plan, recording


def summarize(plan: dict[str, Any], terrain: str, seed: int, start_mean_y: float, wall_time_s: float,
              bag: str | None, files: list[str], mode: str) -> dict[str, Any]:
    """summary.json of a traversal (ROS 2 graph or in process) from its plan record."""
    executed = plan.get("executed", [])
    last = executed[-1] if executed else {"y_min": 0.0, "reward": 0.0, "c_pairwise": 0.0, "mean_y": 0.0}
    predicted = plan.get("predicted", [])[: len(executed)]
    errors = [abs(e["reward"] - p["reward"]) / max(abs(p["reward"]), 1e-9) for p, e in zip(predicted, executed)]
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
        "planning_time_s": plan.get("search_wall_time_s", 0.0), "wall_time_s": wall_time_s,
        "predicted_reward": predicted[-1]["reward"] if predicted else None,
        "executed_reward": last["reward"] if executed else None,
        "fidelity": {"final_relative_error": errors[-1] if errors else None,
                     "max_relative_error": max(errors) if errors else None},
        "bag": bag, "files": files,
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
