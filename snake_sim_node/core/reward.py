"""Metrics, reward and pruning predicates of the paper (eq. 1, 2; section III-C). Pure numpy."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from snake_config.loader import check_config, config_file, load_yaml
from snake_sim_node.core.limits import infeasible_pairs
from snake_sim_node.core.robot import RobotModel


def c_pairwise(angles: np.ndarray) -> float:
    """Eq. 1: sum over joint pairs of |pitch| + |yaw|."""
    return float(np.sum(np.abs(np.asarray(angles, dtype=float))))


def y_min(positions: np.ndarray, start_positions: np.ndarray) -> float:
    """The smallest lateral (+y) displacement of any body from its position at the episode start."""
    return float(np.min(np.asarray(positions)[:, 1] - np.asarray(start_positions)[:, 1]))


REWARD_FORMS = ("paper", "hinge")


def reward(y_minimum: float, cost: float, c_des: float, form: str = "paper") -> float:
    """Eq. 2: R = y_min * exp(-(c_pairwise - c_des)); form "hinge" charges only the cost above c_des.

    The paper's form makes c_des a constant factor (it never changes which state is better), so a straight snake
    always beats a sidewinding one of nearly the same y_min; the hinge reads c_des as the bend that costs nothing.
    """
    excess = cost - c_des
    if form == "hinge":
        excess = max(excess, 0.0)
    elif form != "paper":
        raise ValueError(f"reward form must be one of {', '.join(REWARD_FORMS)}, not {form!r}")
    return float(y_minimum * np.exp(-excess))


@dataclass(frozen=True)
class RewardSettings:
    """The reward's desired pairwise cost c_des and the pruning thresholds (config/reward.yaml)."""

    c_des: float
    backtrack_distance: float
    coil_distance: float
    coil_min_separation: int
    form: str = "paper"

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "reward") -> "RewardSettings":
        """The settings of a reward.yaml mapping (or a snapshot's copy); ConfigError naming the key otherwise."""
        pruning = check_config(data, "reward", where)["pruning"]   # config/schemas/reward.schema.json
        return cls(c_des=float(data["c_des"]), backtrack_distance=float(pruning["backtrack_distance"]),
                   coil_distance=float(pruning["coil_distance"]), coil_min_separation=pruning["coil_min_separation"],
                   form=data.get("form", "paper"))

    @classmethod
    def load(cls, path: str | Path | None = None) -> "RewardSettings":
        """config/reward.yaml (or the reward.yaml at `path`), checked against its schema."""
        path = Path(path) if path else config_file("reward.yaml")
        return cls.from_dict(load_yaml(path), where=str(path))

    def to_dict(self) -> dict[str, Any]:
        """The reward.yaml form of these settings (what a snapshot carries; from_dict reads it back)."""
        return {"schema": "snake_atomic/reward@1", "form": self.form, "c_des": self.c_des,
                "pruning": {"backtrack_distance": self.backtrack_distance, "coil_distance": self.coil_distance,
                            "coil_min_separation": self.coil_min_separation}}


@dataclass(frozen=True)
class Metrics:
    """What the search and the user see of a state."""

    y_min: float
    c_pairwise: float
    reward: float
    mean_y: float

    def to_dict(self) -> dict[str, float]:
        """The four metrics by name."""
        return {"y_min": self.y_min, "c_pairwise": self.c_pairwise, "reward": self.reward, "mean_y": self.mean_y}


def measure(positions: np.ndarray, start_positions: np.ndarray, angles: np.ndarray, settings: RewardSettings) -> Metrics:
    """The metrics of a state: y_min from the start positions, c_pairwise of the joint angles, Eq. 2's reward."""
    ym = y_min(positions, start_positions)
    cost = c_pairwise(angles)
    return Metrics(y_min=ym, c_pairwise=cost, reward=reward(ym, cost, settings.c_des, settings.form),
                   mean_y=float(np.mean(np.asarray(positions)[:, 1])))


# Pruning predicates (section III-C). Each returns True when the branch should be cut.

def moved_backwards(mean_y: float, root_mean_y: float, settings: RewardSettings) -> bool:
    """The snake moved significantly opposite to the goal direction since the search root."""
    return mean_y < root_mean_y - settings.backtrack_distance


def coiled(positions: np.ndarray, settings: RewardSettings) -> bool:
    """Two bodies far apart along the chain are close in space: the snake is wrapped around itself."""
    pos = np.asarray(positions, dtype=float)
    n = len(pos)
    i, j = np.triu_indices(n, k=settings.coil_min_separation)
    if len(i) == 0:
        return False
    distances = np.linalg.norm(pos[i] - pos[j], axis=1)
    return bool(np.any(distances < settings.coil_distance))


def infeasible(angles: np.ndarray, robot: RobotModel) -> bool:
    """Some joint pair has pitch and yaw both near their limits (brackets would intersect)."""
    return bool(infeasible_pairs(angles, robot).any())


def prune_reason(positions: np.ndarray, angles: np.ndarray, mean_y: float, root_mean_y: float,
                 settings: RewardSettings, robot: RobotModel) -> str | None:
    """The first pruning rule that fires, by name, or None."""
    if moved_backwards(mean_y, root_mean_y, settings):
        return "backtrack"
    if coiled(positions, settings):
        return "coiled"
    if infeasible(angles, robot):
        return "infeasible"
    return None
