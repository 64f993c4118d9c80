"""Crossing a field in closed loop, in process (no ROS graph): search one tier from a snapshot of the
robot's world, execute it on the robot's world, take a fresh snapshot, search again (receding horizon).
Produces the same plan record as planner_node (snake_msgs_json schema `plan`) and a recording of the run
for the pictures, and the run summary shared with the ROS 2 traversal (`summarize`)."""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from snake_sim_node.core.clone import snapshot
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import World

from snake_planner_node.core.plan_record import add_round, final_fidelity, last_executed_action, new_plan
from snake_planner_node.core.search import Planner, SearchSettings

SUMMARY_SCHEMA = "snake_atomic/traverse_summary@1"
Progress = Callable[[dict[str, Any]], None]


@dataclass
class Recording:
    """Body positions and joint angles over (simulated) time, sampled every few control ticks."""

    times: list[float] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)
    joint_angles: list[np.ndarray] = field(default_factory=list)

    def sample(self, world: World) -> None:
        self.times.append(world.sim_time)
        self.positions.append(world.body_positions())
        self.joint_angles.append(world.joint_angles())


def traverse_in_process(spec: WorldSpec, settings: SearchSettings, planner: Planner, receding: bool = True,
                        progress: Progress | None = None, cancel: threading.Event | None = None,
                        record_every: int = 6) -> tuple[dict[str, Any], Recording]:
    """Plan and execute `settings.depth` actions on a world of `spec`; returns (plan record, recording)."""
    plan = new_plan(1, settings, receding)
    recording = Recording()
    ticks = 0

    def on_tick(world: World) -> None:
        nonlocal ticks
        ticks += 1
        if ticks % record_every == 0:
            recording.sample(world)

    with World(spec) as robot:
        recording.sample(robot)
        per_round = settings.tier if receding else settings.depth   # greedy: 1, exhaustive: the whole depth
        while len(plan["executed"]) < settings.depth:
            if cancel is not None and cancel.is_set():
                plan["state"], plan["reason"] = "cancelled", "cancelled"
                break
            remaining = settings.depth - len(plan["executed"])
            this = replace(settings, depth=per_round, previous_action=last_executed_action(plan)).limited_to(remaining)
            result = planner.plan(snapshot(robot), this, cancel=cancel)
            add_round(plan, result, [spec.actions[a].name for a in result.actions])
            if result.cancelled:
                plan["state"], plan["reason"] = "cancelled", "cancelled"
                break
            if not result.actions:
                plan["reason"] = f"the search from step {len(plan['executed'])} found no action ({result.stopped})"
                break
            plan["state"] = "executing"
            for action_id in result.actions:
                plan["executed"].append(robot.run_action(action_id, on_tick).to_dict())
                final_fidelity(plan)
                if progress is not None:
                    progress(plan)
            if not receding:
                break
        if plan["state"] not in ("cancelled",):
            plan["state"] = "done"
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
