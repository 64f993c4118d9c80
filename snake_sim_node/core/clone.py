"""The simulator clone: a JSON-serialisable snapshot of a world, and the world rebuilt from it.

A snapshot carries the world's spec (robot, terrain, actions, physics, reward) and its state: PyBullet's
.bullet bytes (base64) plus what PyBullet does not save (motor targets, episode start, clock). The
receiver builds the same world from the spec, in the same order, then restores the bytes."""
from __future__ import annotations

import base64
from typing import Any

import numpy as np

from snake_sim_node.core.actions import ActionSet
from snake_sim_node.core.physics import PhysicsSettings
from snake_sim_node.core.reward import RewardSettings
from snake_sim_node.core.robot import RobotModel
from snake_sim_node.core.terrain import Terrain
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import World

SNAPSHOT_SCHEMA = "snake_atomic/snapshot@1"


class SnapshotError(ValueError):
    """A snapshot is malformed or does not fit this code."""


def spec_to_dict(spec: WorldSpec) -> dict[str, Any]:
    """A WorldSpec as plain JSON-able data (the snapshot's spec part)."""
    return {"robot": spec.robot.to_dict(), "terrain": spec.terrain.to_dict(), "actions": spec.actions.source,
            "physics": spec.physics.to_dict(), "reward": spec.reward.to_dict()}


def spec_from_dict(data: dict[str, Any]) -> WorldSpec:
    """The WorldSpec of spec_to_dict's data, each part checked (ConfigError names the bad field)."""
    robot = RobotModel.from_dict(data["robot"], "snapshot.robot")
    return WorldSpec(robot=robot, terrain=Terrain.from_dict(data["terrain"]),
                     actions=ActionSet.from_dict(data["actions"], robot.pair_count, "snapshot.actions"),
                     physics=PhysicsSettings.from_dict(data["physics"], "snapshot.physics"),
                     reward=RewardSettings.from_dict(data["reward"], "snapshot.reward"))


def snapshot(world: World) -> dict[str, Any]:
    """The world as a JSON-serialisable dict (see snake_msgs_json/schemas/snapshot.json)."""
    positions, quats = world.body_poses()
    return {
        "schema": SNAPSHOT_SCHEMA,
        "spec": spec_to_dict(world.spec),
        "state": {
            "bullet": base64.b64encode(world.bullet_state()).decode("ascii"),
            "targets": world.targets.tolist(),
            "sim_time": world.sim_time,
            "steps": world.steps,
            "start_positions": world.start_positions.tolist(),
        },
        # Readable copy of the state, for people and for checking a rebuilt clone.
        "observed": {
            "joint_names": world.robot.joint_names,
            "joint_angles": world.joint_angles().tolist(),
            "body_positions": positions.tolist(),
            "body_orientations": quats.tolist(),
        },
    }


def world_from_snapshot(data: dict[str, Any]) -> World:
    """Rebuild a world identical (within the tolerance of docs/performance.md) to the snapshot's."""
    if not isinstance(data, dict) or data.get("schema") != SNAPSHOT_SCHEMA:
        found = data.get("schema") if isinstance(data, dict) else type(data).__name__
        raise SnapshotError(f"not a {SNAPSHOT_SCHEMA} snapshot (schema {found!r})")
    try:
        spec = spec_from_dict(data["spec"])
        state = data["state"]
        bullet = base64.b64decode(state["bullet"], validate=True)
        targets = np.asarray(state["targets"], dtype=float)
        start = np.asarray(state["start_positions"], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise SnapshotError(f"malformed snapshot: {exc}") from exc
    if targets.shape != (spec.robot.joint_count,) or start.shape != (spec.robot.body_count, 3):
        raise SnapshotError("snapshot state does not fit its robot (targets or start positions have the wrong shape)")
    world = World(spec)
    try:
        world.load_bullet_state(bullet)
    except Exception as exc:  # pybullet raises a bare error on a bad file
        world.close()
        raise SnapshotError(f"snapshot's bullet state does not load: {exc}") from exc
    world.targets = targets
    world.start_positions = start
    world.sim_time = float(state["sim_time"])
    world.steps = int(state["steps"])
    world.apply_targets()
    return world


def predict_from_snapshot(data: dict[str, Any], actions: list[int]) -> tuple[dict[str, Any], np.ndarray]:
    """What the snapshot's model predicts after `actions`: (the snapshot of its world after them, its body
    positions) - a round's predicted end, against which the robot's measured end is compared."""
    world = world_from_snapshot(data)
    try:
        world.run_sequence([int(a) for a in actions])
        return snapshot(world), world.body_positions()
    finally:
        world.close()


def snapshot_positions(data: dict[str, Any]) -> np.ndarray:
    """The body positions (n, 3) a snapshot was taken at (a twin's: its fit of the measured bodies)."""
    try:
        return np.asarray(data["observed"]["body_positions"], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise SnapshotError(f"malformed snapshot: {exc}") from exc
