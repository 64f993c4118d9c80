"""WorldSpec: everything a world is built from (robot, terrain, actions, physics, reward), loaded from
config/ without touching the simulator, so bad config is reported before PyBullet starts."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from snake_sim_node.core.actions import ActionSet
from snake_sim_node.core.physics import PhysicsSettings
from snake_sim_node.core.reward import RewardSettings
from snake_sim_node.core.robot import RobotModel
from snake_sim_node.core.terrain import Terrain, TerrainLibrary


@dataclass(frozen=True)
class WorldSpec:
    """Everything a world is built from: a clone in another process is built from the same spec."""

    robot: RobotModel
    terrain: Terrain
    actions: ActionSet
    physics: PhysicsSettings
    reward: RewardSettings

    @classmethod
    def load(cls, terrain: str = "flat", seed: int = 0, config_dir: str | Path | None = None) -> "WorldSpec":
        """The spec from the package's config files (or those of `config_dir`)."""
        def path(name: str) -> Path | None:
            return Path(config_dir) / name if config_dir else None
        robot = RobotModel.load(path("robot.yaml"))
        return cls(robot=robot,
                   terrain=TerrainLibrary.load(path("terrains.yaml")).make(terrain, seed),
                   actions=ActionSet.load(path("atomic_actions.yaml"), robot.pair_count),
                   physics=PhysicsSettings.load(path("physics.yaml")),
                   reward=RewardSettings.load(path("reward.yaml")))
