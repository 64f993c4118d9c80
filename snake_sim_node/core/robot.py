"""The snake robot model, read from config/robot.yaml, and the URDF generated from it."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from snake_config.loader import ConfigError, check_config, config_file, load_yaml

AXES = ("pitch", "yaw")


@dataclass(frozen=True)
class RobotModel:
    """Geometry, mass, motors and contact of the snake. Joint order everywhere is
    joint_1_pitch, joint_1_yaw, joint_2_pitch, ..., joint_9_yaw (pitch nearest the head first)."""

    name: str
    body_count: int
    body_length: float
    body_shape: str          # "box" (square cross-section, the default) or "capsule"
    body_half_width: float   # half the side of the square cross-section, or the capsule radius
    body_mass: float
    joint_limit: float
    max_torque: float
    max_velocity: float
    position_gain: float
    velocity_gain: float
    joint_damping: float
    infeasible_fraction: float
    bracket_mass: float
    lateral_friction: float
    rolling_friction: float
    spinning_friction: float
    restitution: float
    friction_anchor: bool    # PyBullet's friction anchors: static friction holds a contact point in place
    anisotropic_friction: tuple[float, float, float]
    start_height: float
    start_y: float

    @property
    def pair_count(self) -> int:
        """Joint pairs (one between each two neighbouring bodies)."""
        return self.body_count - 1

    @property
    def joint_count(self) -> int:
        """Joints: a pitch and a yaw per pair."""
        return 2 * self.pair_count

    @property
    def joint_names(self) -> list[str]:
        """joint_<pair>_<axis> in joint-vector order (pair 1-based, pitch before yaw)."""
        return [f"joint_{i}_{axis}" for i in range(1, self.body_count) for axis in AXES]

    @property
    def body_names(self) -> list[str]:
        """body_0 (the head) .. body_<n-1>."""
        return [f"body_{i}" for i in range(self.body_count)]

    def joint_index(self, pair: int, axis: str) -> int:
        """Position of joint_<pair>_<axis> in the joint vector (pair is 1-based)."""
        if not 1 <= pair <= self.pair_count or axis not in AXES:
            raise ValueError(f"no joint_{pair}_{axis} on a snake with {self.pair_count} joint pairs")
        return 2 * (pair - 1) + AXES.index(axis)

    def start_positions(self) -> np.ndarray:
        """(body_count, 3) body centres of the straight snake at the start, head at +x."""
        offsets = (np.arange(self.body_count) - (self.body_count - 1) / 2.0) * self.body_length
        xyz = np.zeros((self.body_count, 3))
        xyz[:, 0] = -offsets
        xyz[:, 1] = self.start_y
        xyz[:, 2] = self.start_height
        return xyz

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "robot") -> "RobotModel":
        """The model of a robot.yaml mapping (or a snapshot's copy); ConfigError naming the key otherwise."""
        check_config(data, "robot", where)   # types, ranges, required keys: config/schemas/robot.schema.json
        bodies, joints, contact, start = data["bodies"], data["joints"], data["contact"], data["start"]
        # A rule between two keys, which a JSON Schema cannot say: one joint pair between neighbouring bodies.
        if joints["pairs"] != bodies["count"] - 1:
            raise ConfigError(f"{where}: joints.pairs: {bodies['count']} bodies need {bodies['count'] - 1} "
                              f"joint pairs, got {joints['pairs']}")
        return cls(
            name=str(data.get("name", "snake")),
            body_count=bodies["count"],
            body_length=float(bodies["length"]),
            body_shape=bodies.get("shape", "box"),
            body_half_width=float(bodies["half_width"]),
            body_mass=float(bodies["mass"]),
            joint_limit=float(joints["limit"]),
            max_torque=float(joints["max_torque"]),
            max_velocity=float(joints["max_velocity"]),
            position_gain=float(joints["position_gain"]),
            velocity_gain=float(joints["velocity_gain"]),
            joint_damping=float(joints["damping"]),
            infeasible_fraction=float(joints["infeasible_fraction"]),
            bracket_mass=float(data["bracket"]["mass"]),
            lateral_friction=float(contact["lateral_friction"]),
            rolling_friction=float(contact.get("rolling_friction", 0.0)),
            spinning_friction=float(contact.get("spinning_friction", 0.0)),
            restitution=float(contact.get("restitution", 0.0)),
            friction_anchor=bool(contact.get("friction_anchor", True)),
            anisotropic_friction=tuple(float(v) for v in contact.get("anisotropic_friction", (1.0, 1.0, 1.0))),  # type: ignore[arg-type]
            start_height=float(start["height"]),
            start_y=float(start["y"]),
        )

    @classmethod
    def load(cls, path: str | Path | None = None) -> "RobotModel":
        """config/robot.yaml (or the robot.yaml at `path`), checked against its schema."""
        path = Path(path) if path else config_file("robot.yaml")
        return cls.from_dict(load_yaml(path), where=str(path))

    def to_dict(self) -> dict[str, Any]:
        """The YAML layout again (used in snapshots so a clone is built from the same robot)."""
        return {
            "schema": "snake_atomic/robot@1",
            "name": self.name,
            "bodies": {"count": self.body_count, "length": self.body_length, "shape": self.body_shape,
                       "half_width": self.body_half_width, "mass": self.body_mass},
            "joints": {"pairs": self.pair_count, "limit": self.joint_limit, "max_torque": self.max_torque,
                       "max_velocity": self.max_velocity, "position_gain": self.position_gain,
                       "velocity_gain": self.velocity_gain, "damping": self.joint_damping,
                       "infeasible_fraction": self.infeasible_fraction},
            "bracket": {"mass": self.bracket_mass},
            "contact": {"lateral_friction": self.lateral_friction, "rolling_friction": self.rolling_friction,
                        "spinning_friction": self.spinning_friction, "restitution": self.restitution,
                        "friction_anchor": self.friction_anchor,
                        "anisotropic_friction": list(self.anisotropic_friction)},
            "start": {"height": self.start_height, "y": self.start_y},
        }

    def to_urdf(self) -> str:
        """URDF of the snake: body_0 (head) is the root; each pair is a pitch joint into a small bracket
        link, then a yaw joint into the next body. Body link frames sit at the joint, with the body's centre
        of mass half a body length behind it, so a link's COM frame is the body centre."""
        half = self.body_length / 2.0
        w = self.body_half_width
        m = self.body_mass
        if self.body_shape == "box":
            # Square cross-section: a straight snake lies on a face and cannot roll (a capsule snake is in
            # neutral balance about its long axis, and PyBullet feeds that roll: docs/physics.md).
            # 2 % shorter than the body so the end faces of neighbours never touch.
            shape = f'<box size="{0.98 * self.body_length} {2 * w} {2 * w}"/>'
            rpy = "0 0 0"
            ixx = m * (2 * w) ** 2 / 6.0
            iyy = m * ((2 * w) ** 2 + self.body_length ** 2) / 12.0
        else:
            cyl = max(self.body_length - 2.0 * w, 1e-4)  # capsule: cylinder part + two caps
            shape = f'<capsule radius="{w}" length="{cyl}"/>'
            rpy = "0 1.5707963267948966 0"
            ixx = 0.5 * m * w * w
            iyy = m * (3 * w * w + self.body_length ** 2) / 12.0
        bm = self.bracket_mass
        bi = 1e-7

        def body_link(name: str, centre_x: float) -> str:
            geom = f'<origin xyz="{centre_x} 0 0" rpy="{rpy}"/><geometry>{shape}</geometry>'
            return (
                f'  <link name={quoteattr(name)}>\n'
                f'    <inertial><origin xyz="{centre_x} 0 0"/><mass value="{m}"/>'
                f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{iyy}" ixy="0" ixz="0" iyz="0"/></inertial>\n'
                f'    <visual>{geom}<material name="snake"><color rgba="0.85 0.45 0.1 1"/></material></visual>\n'
                f'    <collision>{geom}</collision>\n'
                f'  </link>\n'
            )

        parts = [f'<?xml version="1.0"?>\n<robot name={quoteattr(self.name)}>\n', body_link("body_0", 0.0)]
        for i in range(1, self.body_count):
            parent_offset = -half if i == 1 else -self.body_length
            bracket = f"bracket_{i}"
            limit = f'<limit lower="{-self.joint_limit}" upper="{self.joint_limit}" effort="{self.max_torque}" velocity="{self.max_velocity}"/>'
            dynamics = f'<dynamics damping="{self.joint_damping}" friction="0"/>'
            parts.append(
                f'  <link name="{bracket}"><inertial><mass value="{bm}"/>'
                f'<inertia ixx="{bi}" iyy="{bi}" izz="{bi}" ixy="0" ixz="0" iyz="0"/></inertial></link>\n'
                f'  <joint name="joint_{i}_pitch" type="revolute"><parent link="body_{i - 1}"/><child link="{bracket}"/>'
                f'<origin xyz="{parent_offset} 0 0"/><axis xyz="0 1 0"/>{limit}{dynamics}</joint>\n'
                f'  <joint name="joint_{i}_yaw" type="revolute"><parent link="{bracket}"/><child link="body_{i}"/>'
                f'<origin xyz="0 0 0"/><axis xyz="0 0 1"/>{limit}{dynamics}</joint>\n'
            )
            parts.append(body_link(f"body_{i}", -half))
        parts.append("</robot>\n")
        return "".join(parts)
