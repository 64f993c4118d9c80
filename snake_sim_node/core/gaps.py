"""Reality gaps as data (config/reality_gaps.yaml): named overlays that make the robot differ from the
planner's model. A gap changes the robot's WorldSpec (friction, mass, motor force, rock heights: `apply`),
how its commands arrive (`latency_ticks`: an action's first set-points skipped, as sim_node does with a late
trajectory) and what is measured of it (`noise`: Gaussian noise on joint angles and body positions). The
planner and the twin always keep the package's model; only the robot gets the gap."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from snake_config.loader import ConfigError, config_file, load_config
from snake_sim_node.core.robot import RobotModel
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.terrain import Terrain
from snake_sim_node.core.twin import JointReading, Measurement, PoseReading, measurement_of

NO_GAP = "none"


@dataclass(frozen=True)
class RealityGap:
    """One named gap; the defaults change nothing."""

    name: str
    description: str = "the model itself"
    friction_scale: float = 1.0
    mass_scale: float = 1.0
    torque_scale: float = 1.0
    latency_ticks: tuple[int, int] = (0, 0)
    joint_noise: float = 0.0
    pose_noise: float = 0.0
    rock_height_offset: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        low, high = self.latency_ticks
        if low > high:
            raise ConfigError(f"reality gap {self.name}: latency_ticks [{low}, {high}]: low is above high")

    @property
    def changes_spec(self) -> bool:
        """Whether the robot's world is built differently (friction, mass, motors, rocks)."""
        return (self.friction_scale, self.mass_scale, self.torque_scale, self.rock_height_offset) != (1.0, 1.0, 1.0, 0.0)

    @property
    def has_latency(self) -> bool:
        """Whether commands arrive late."""
        return self.latency_ticks[1] > 0

    @property
    def has_noise(self) -> bool:
        """Whether measurements are noisy."""
        return self.joint_noise > 0 or self.pose_noise > 0

    def apply(self, spec: WorldSpec) -> WorldSpec:
        """The robot's spec: `spec` (the model's) with this gap's friction, masses, motor force and rocks."""
        robot = self.robot_of(spec.robot)
        rocks = tuple(dataclasses.replace(r, height=max(r.height + self.rock_height_offset, 1e-4)) for r in spec.terrain.rocks)
        return dataclasses.replace(spec, robot=robot, terrain=Terrain(spec.terrain.name, spec.terrain.seed, rocks))

    def robot_of(self, robot: Any) -> Any:
        """The robot model (RobotModel) with this gap's friction, masses and motor force."""
        return dataclasses.replace(robot, lateral_friction=robot.lateral_friction * math.sqrt(self.friction_scale),
                                   body_mass=robot.body_mass * self.mass_scale,
                                   bracket_mass=robot.bracket_mass * self.mass_scale,
                                   max_torque=robot.max_torque * self.torque_scale)

    def to_dict(self) -> dict[str, Any]:
        """The gap as summary.json reports it."""
        data = dataclasses.asdict(self)
        data["latency_ticks"] = list(self.latency_ticks)
        return data


class GapNoise:
    """The random parts of a gap, seeded: each action's latency, and the noise of each measurement."""

    def __init__(self, gap: RealityGap) -> None:
        self.gap = gap
        self.rng = np.random.default_rng(gap.seed)

    def latency(self) -> int:
        """Control ticks the next action's command arrives late."""
        low, high = self.gap.latency_ticks
        return int(self.rng.integers(low, high + 1)) if high > 0 else 0

    def joint_angles(self, angles: np.ndarray) -> np.ndarray:
        """Measured joint angles (rad)."""
        angles = np.asarray(angles, dtype=float)
        return angles + self.rng.normal(0.0, self.gap.joint_noise, angles.shape) if self.gap.joint_noise else angles

    def positions(self, positions: np.ndarray) -> np.ndarray:
        """Measured body positions (m)."""
        positions = np.asarray(positions, dtype=float)
        return positions + self.rng.normal(0.0, self.gap.pose_noise, positions.shape) if self.gap.pose_noise else positions


def load_gaps(path: str | Path | None = None) -> dict[str, RealityGap]:
    """The gaps of config/reality_gaps.yaml (or the file at `path`), checked against its schema, by name;
    `none` is the model itself."""
    path = Path(path) if path else config_file("reality_gaps.yaml")
    data = load_config(path, "reality_gaps")
    seed = int(data.get("seed", 0))
    gaps = {NO_GAP: RealityGap(NO_GAP, seed=seed)}
    for name, entry in data["gaps"].items():
        if name == NO_GAP:
            raise ConfigError(f"{path}: gaps.{NO_GAP}: the name is reserved for the model itself")
        fields = {k: v for k, v in entry.items()}
        if "latency_ticks" in fields:
            fields["latency_ticks"] = tuple(int(v) for v in fields["latency_ticks"])
        gaps[name] = RealityGap(name=name, seed=seed, **fields)
    return gaps


def gap_named(name: str, path: str | Path | None = None) -> RealityGap:
    """One gap by name (ConfigError listing the names when there is no such gap)."""
    gaps = load_gaps(path)
    if name not in gaps:
        raise ConfigError(f"no reality gap {name!r}: one of {', '.join(gaps)}")
    return gaps[name]


def noisy_measurement(world: Any, noise: GapNoise | None) -> Measurement:
    """What is measured of `world` now (snake_sim_node.core.twin.measurement_of), with the gap's noise on
    the joint angles and body positions (orientations exact)."""
    m = measurement_of(world)
    if noise is None or not noise.gap.has_noise:
        return m
    angles = noise.joint_angles(np.asarray(m.joints.angles))
    positions = noise.positions(np.asarray(m.poses.positions))
    return Measurement(JointReading(m.joints.stamp, m.joints.names, tuple(angles.tolist())),
                       PoseReading(m.poses.stamp, tuple(map(tuple, positions.tolist())), m.poses.orientations))


CONFIG_FILES = ("robot.yaml", "terrains.yaml", "atomic_actions.yaml", "physics.yaml", "reward.yaml")


def write_robot_config(gap: RealityGap, dest: str | Path, source_dir: str | Path | None = None) -> Path:
    """A config folder for the robot's simulator (sim_node's config_dir): the files of `source_dir` (default
    the package's config/) with this gap's robot (friction, masses, motor force) and rocks (every terrain's
    heights + rock_height_offset; rubble: its height range shifted, which shifts each seeded rock by exactly
    the offset). Latency and noise are not files: they are the traversal's."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)

    def source(name: str) -> Path:
        return Path(source_dir) / name if source_dir else config_file(name)
    for name in CONFIG_FILES:
        (dest / name).write_text(source(name).read_text())
    robot = gap.robot_of(RobotModel.load(source("robot.yaml")))
    (dest / "robot.yaml").write_text(yaml.safe_dump(robot.to_dict(), sort_keys=False))
    terrains = load_config(source("terrains.yaml"), "terrains")
    offset = gap.rock_height_offset
    if offset:
        for entry in terrains["terrains"].values():
            if entry.get("kind") == "rubble":
                entry["height_range"] = [float(h) + offset for h in entry["height_range"]]
            elif entry.get("kind") == "step":
                entry["height"] = float(entry["height"]) + offset
            elif entry.get("kind") == "rocks":
                for rock in entry["rocks"]:
                    rock["height"] = float(rock["height"]) + offset
    (dest / "terrains.yaml").write_text(yaml.safe_dump(terrains, sort_keys=False))
    return dest
