"""The atomic actions of config/atomic_actions.yaml as typed data (ids 0..n-1, stable)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from snake_sim_node.core.config import ConfigError, config_file, load_yaml, positive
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
        return 2.0 * 3.141592653589793 / abs(self.temporal_frequency)

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str) -> "Gait":
        try:
            return cls(
                pitch_amplitude=float(data["pitch"]["amplitude"]), pitch_offset=float(data["pitch"].get("offset", 0.0)),
                yaw_amplitude=float(data["yaw"]["amplitude"]), yaw_offset=float(data["yaw"].get("offset", 0.0)),
                spatial_frequency=float(data["spatial_frequency"]),
                temporal_frequency=positive(float(data["temporal_frequency"]), f"{where}.temporal_frequency"),
                phase_offset=float(data.get("phase_offset", 0.0)), blend=float(data.get("blend", 0.5)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: malformed gait: {exc}") from exc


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
    actions: tuple[AtomicAction, ...]
    gaits: dict[str, Gait] = field(hash=False, compare=False)
    source: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)  # the YAML it came from

    def __len__(self) -> int:
        return len(self.actions)

    def __getitem__(self, action_id: int) -> AtomicAction:
        return self.get(action_id)

    def get(self, action_id: int) -> AtomicAction:
        if isinstance(action_id, bool) or not isinstance(action_id, int) or not 0 <= action_id < len(self.actions):
            raise ValueError(f"unknown atomic action id {action_id!r}: ids are 0..{len(self.actions) - 1}")
        return self.actions[action_id]

    def by_name(self, name: str) -> AtomicAction:
        for action in self.actions:
            if action.name == name:
                return action
        raise ValueError(f"unknown atomic action name {name!r}")

    @property
    def ids(self) -> list[int]:
        return [a.id for a in self.actions]

    @classmethod
    def load(cls, path: str | Path | None = None, pair_count: int = 9) -> "ActionSet":
        path = Path(path) if path else config_file("atomic_actions.yaml")
        return cls.from_dict(load_yaml(path, "snake_atomic/atomic_actions"), pair_count, where=str(path))

    @classmethod
    def from_dict(cls, data: dict[str, Any], pair_count: int = 9, where: str = "actions") -> "ActionSet":
        default_duration = float(data.get("defaults", {}).get("duration", 0.5))
        gaits = {name: Gait.from_dict(g, f"{where}.gaits.{name}") for name, g in (data.get("gaits") or {}).items()}
        raw = data.get("actions")
        if not isinstance(raw, list) or not raw:
            raise ConfigError(f"{where}: 'actions' must be a non-empty list")
        actions = []
        for position, entry in enumerate(raw):
            here = f"{where}.actions[{position}]"
            if not isinstance(entry, dict):
                raise ConfigError(f"{here}: expected a mapping")
            if entry.get("id") != position:
                raise ConfigError(f"{here}: ids must be 0..n-1 in order, found id {entry.get('id')!r}")
            kinds = [k for k in KINDS if k in entry]
            if len(kinds) != 1:
                raise ConfigError(f"{here}: exactly one expansion of {KINDS} expected, found {kinds}")
            kind = kinds[0]
            params = entry[kind]
            _check_params(kind, params, gaits, pair_count, here)
            if kind == "delta":  # joint indices as ints, values as floats
                params = {axis: {int(j): float(v) for j, v in (params.get(axis) or {}).items()} for axis in AXES}
            for key in ("name", "category", "description"):
                if not isinstance(entry.get(key), str) or not entry[key]:
                    raise ConfigError(f"{here}.{key}: a non-empty string is required")
            actions.append(AtomicAction(
                id=position, name=entry["name"], category=entry["category"], description=entry["description"],
                kind=kind, params=params,
                duration=positive(float(entry.get("duration", default_duration)), f"{here}.duration")))
        names = [a.name for a in actions]
        if len(set(names)) != len(names):
            raise ConfigError(f"{where}: action names must be unique")
        return cls(actions=tuple(actions), gaits=gaits, source=data)


def _check_params(kind: str, params: Any, gaits: dict[str, Gait], pair_count: int, where: str) -> None:
    if not isinstance(params, dict):
        raise ConfigError(f"{where}.{kind}: expected a mapping")
    if kind == "delta":
        for axis, joints in params.items():
            if axis not in AXES or not isinstance(joints, dict):
                raise ConfigError(f"{where}.delta: keys must be pitch/yaw mapping joint index to radians")
            for j, v in joints.items():
                j = int(j) if isinstance(j, str) and j.isdigit() else j   # JSON turns the keys into strings
                if not isinstance(j, int) or not 1 <= j <= pair_count or not isinstance(v, (int, float)):
                    raise ConfigError(f"{where}.delta.{axis}: bad entry {j!r}: {v!r} (joint 1..{pair_count}: radians)")
    elif kind in ("shift", "relax"):
        axes = params.get("axes")
        if not isinstance(axes, list) or not axes or any(a not in AXES for a in axes):
            raise ConfigError(f"{where}.{kind}.axes: a non-empty list of pitch/yaw is required")
        if kind == "shift" and (params.get("toward") not in ("tail", "head") or params.get("feed", "keep") not in ("keep", "zero")):
            raise ConfigError(f"{where}.shift: toward must be tail/head and feed keep/zero")
        if kind == "relax" and not (isinstance(params.get("rate"), (int, float)) and 0 < params["rate"] <= 1):
            raise ConfigError(f"{where}.relax.rate: a number in (0, 1] is required")
    elif kind == "gait":
        if params.get("name") not in gaits:
            raise ConfigError(f"{where}.gait.name: unknown gait {params.get('name')!r}")
        if params.get("direction") not in (1, -1):
            raise ConfigError(f"{where}.gait.direction: 1 or -1")
        if not all(isinstance(params.get(k), (int, float)) for k in ("start", "end")) or params["end"] <= params["start"]:
            raise ConfigError(f"{where}.gait: start < end (fractions of a period) required")
