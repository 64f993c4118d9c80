"""The atomic actions of config/atomic_actions.yaml as typed data (ids 0..n-1, stable)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from snake_config.loader import ConfigError, check_config, config_file, load_yaml
from snake_sim_node.core.robot import AXES

KINDS = ("delta", "shift", "relax", "gait")


@dataclass(frozen=True)
class Gait:
    """angle = offset + amplitude * sin(spatial_frequency * n - temporal_frequency * t + phase), n the
    joint's module index along the body (pitch and yaw alternate); the yaw wave adds phase_offset."""

    pitch_amplitude: float
    pitch_offset: float
    yaw_amplitude: float
    yaw_offset: float
    spatial_frequency: float
    temporal_frequency: float
    phase_offset: float
    blend: float = 0.5

    @property
    def period(self) -> float:
        """Seconds of one gait cycle (2 pi / |temporal_frequency|)."""
        return 2.0 * 3.141592653589793 / abs(self.temporal_frequency)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Gait":
        """A gait of a mapping its schema has checked (atomic_actions.yaml's gaits, planner.yaml's gait_baseline)."""
        return cls(
            pitch_amplitude=float(data["pitch"]["amplitude"]), pitch_offset=float(data["pitch"].get("offset", 0.0)),
            yaw_amplitude=float(data["yaw"]["amplitude"]), yaw_offset=float(data["yaw"].get("offset", 0.0)),
            spatial_frequency=float(data["spatial_frequency"]), temporal_frequency=float(data["temporal_frequency"]),
            phase_offset=float(data.get("phase_offset", 0.0)), blend=float(data.get("blend", 0.5)),
        )


@dataclass(frozen=True)
class AtomicAction:
    """One atomic action: `kind` names the expansion and `params` holds its parameters as in the YAML."""

    id: int
    name: str
    category: str
    description: str
    kind: str
    params: dict[str, Any] = field(hash=False, compare=False)
    duration: float = 0.5

    def summary(self) -> str:
        """A short human-readable form of the expansion parameters (for tables)."""
        p = self.params
        if self.kind == "delta":
            return "; ".join(f"{axis} " + ", ".join(f"{j}:{v:+g}" for j, v in sorted(p.get(axis, {}).items()))
                             for axis in AXES if p.get(axis))
        if self.kind == "shift":
            return f"{'+'.join(p['axes'])} toward {p['toward']}, feed {p.get('feed', 'keep')}"
        if self.kind == "relax":
            return f"{'+'.join(p['axes'])} x(1-{p['rate']}) per tick"
        return f"{p['name']} direction {p['direction']:+d}, phase {p['start']}..{p['end']}"


@dataclass(frozen=True)
class ActionSet:
    """The atomic actions of config/atomic_actions.yaml (indexed by id) and the gaits they refer to."""

    actions: tuple[AtomicAction, ...]
    gaits: dict[str, Gait] = field(hash=False, compare=False)
    source: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)  # the YAML it came from

    def __len__(self) -> int:
        return len(self.actions)

    def __getitem__(self, action_id: int) -> AtomicAction:
        return self.get(action_id)

    def get(self, action_id: int) -> AtomicAction:
        """The action with this id; ValueError naming the valid range otherwise."""
        if isinstance(action_id, bool) or not isinstance(action_id, int) or not 0 <= action_id < len(self.actions):
            raise ValueError(f"unknown atomic action id {action_id!r}: ids are 0..{len(self.actions) - 1}")
        return self.actions[action_id]

    def by_name(self, name: str) -> AtomicAction:
        """The action with this name; ValueError otherwise."""
        for action in self.actions:
            if action.name == name:
                return action
        raise ValueError(f"unknown atomic action name {name!r}")

    @property
    def ids(self) -> list[int]:
        """Every action id, in order."""
        return [a.id for a in self.actions]

    @classmethod
    def load(cls, path: str | Path | None = None, pair_count: int = 9) -> "ActionSet":
        """config/atomic_actions.yaml (or the file at `path`) for a robot of pair_count joint pairs, checked."""
        path = Path(path) if path else config_file("atomic_actions.yaml")
        return cls.from_dict(load_yaml(path), pair_count, where=str(path))

    @classmethod
    def from_dict(cls, data: dict[str, Any], pair_count: int = 9, where: str = "actions") -> "ActionSet":
        """The actions of an atomic_actions.yaml mapping (or a snapshot's copy) for a robot of pair_count
        joint pairs; ConfigError naming the entry and the key otherwise."""
        check_config(data, "atomic_actions", where)   # types, ranges, enums: config/schemas/atomic_actions.schema.json
        default_duration = float(data.get("defaults", {}).get("duration", 0.5))
        gaits = {name: Gait.from_dict(g) for name, g in data.get("gaits", {}).items()}
        actions = []
        for position, entry in enumerate(data["actions"]):
            here = f"{where}: actions[{position}]"
            kinds = [k for k in KINDS if k in entry]
            # Rules a JSON Schema cannot say (or only with a oneOf whose error names one of the four kinds):
            # an id is its position, one expansion per action, a gait defined above, a delta's joints on
            # this robot, unique names.
            if entry["id"] != position:
                raise ConfigError(f"{here}: ids must be 0..n-1 in order, found id {entry['id']!r}")
            if len(kinds) != 1:
                raise ConfigError(f"{here}: exactly one expansion of {KINDS} expected, found {kinds}")
            kind = kinds[0]
            params = entry[kind]
            if kind == "gait" and params["name"] not in gaits:
                raise ConfigError(f"{here}.gait.name: unknown gait {params['name']!r} (gaits: {', '.join(gaits)})")
            if kind == "gait" and params["end"] <= params["start"]:
                raise ConfigError(f"{here}.gait: start < end (fractions of a period) required")
            if kind == "delta":  # joint indices as ints (JSON turns the keys into strings), values as floats
                params = {axis: _joint_deltas(params.get(axis, {}), pair_count, f"{here}.delta.{axis}") for axis in AXES}
            actions.append(AtomicAction(
                id=position, name=entry["name"], category=entry["category"], description=entry["description"],
                kind=kind, params=params, duration=float(entry.get("duration", default_duration))))
        names = [a.name for a in actions]
        if len(set(names)) != len(names):
            raise ConfigError(f"{where}: action names must be unique")
        return cls(actions=tuple(actions), gaits=gaits, source=data)


def _joint_deltas(joints: dict[Any, float], pair_count: int, where: str) -> dict[int, float]:
    """A delta's {joint index: radians}, each index one of this robot's joints 1..pair_count."""
    out = {}
    for j, v in joints.items():
        index = int(j) if isinstance(j, str) and j.isdigit() else j
        if not isinstance(index, int) or isinstance(index, bool) or not 1 <= index <= pair_count:
            raise ConfigError(f"{where}: bad joint {j!r} (joint 1..{pair_count}: radians)")
        out[index] = float(v)
    return out
