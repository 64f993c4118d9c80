"""Physics settings of a world, from config/physics.yaml."""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from snake_config.loader import ConfigError, check_config, config_file, load_yaml


@dataclass(frozen=True)
class PhysicsSettings:
    """The simulator's step, solver, control rate, gravity and blow-up limits (config/physics.yaml)."""

    time_step: float
    solver_iterations: int
    control_rate: float
    gravity: float = -9.81
    settle_time: float = 1.0
    disable_sleeping: bool = True
    deterministic_overlapping_pairs: bool = True
    blowup_max_speed: float = 20.0
    blowup_max_abs_position: float = 50.0

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return max(1, int(round(1.0 / (self.control_rate * self.time_step))))

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "physics") -> "PhysicsSettings":
        """The settings of a physics.yaml mapping (or a snapshot's copy); ConfigError naming the key otherwise."""
        check_config(data, "physics", where)   # types, ranges, required keys: config/schemas/physics.schema.json
        blowup = data.get("blowup", {})
        settings = cls(
            time_step=float(data["time_step"]),
            solver_iterations=data["solver_iterations"],
            control_rate=float(data["control_rate"]),
            gravity=float(data.get("gravity", -9.81)),
            settle_time=float(data.get("settle_time", 1.0)),
            disable_sleeping=data.get("disable_sleeping", True),
            deterministic_overlapping_pairs=data.get("deterministic_overlapping_pairs", True),
            blowup_max_speed=float(blowup.get("max_speed", 20.0)),
            blowup_max_abs_position=float(blowup.get("max_abs_position", 50.0)),
        )
        # A rule between two keys, which a JSON Schema cannot say: a control tick is whole physics steps.
        ratio = 1.0 / (settings.control_rate * settings.time_step)
        if abs(ratio - round(ratio)) > 1e-6:
            raise ConfigError(f"{where}: control period must be a whole number of time steps, got {ratio:.4f}")
        return settings

    @classmethod
    def load(cls, path: str | Path | None = None) -> "PhysicsSettings":
        """config/physics.yaml (or the physics.yaml at `path`), checked against its schema."""
        path = Path(path) if path else config_file("physics.yaml")
        return cls.from_dict(load_yaml(path), where=str(path))

    def to_dict(self) -> dict[str, Any]:
        """The physics.yaml form of these settings (what a snapshot carries; from_dict reads it back)."""
        d = asdict(self)
        d["blowup"] = {"max_speed": d.pop("blowup_max_speed"), "max_abs_position": d.pop("blowup_max_abs_position")}
        d["schema"] = "snake_atomic/physics@1"
        return d
