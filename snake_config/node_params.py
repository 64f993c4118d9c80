"""The parameters of the snake_atomic nodes as data, from the config files alone.

A node's parameters, their default values and their descriptors come from two files of config/:
`snake_params.yaml` (the values, in the ros__parameters format that `--params-file` takes) and its JSON
Schema `schemas/snake_params.schema.json` (per parameter: type, description, minimum/maximum, enum,
readOnly). The nodes declare exactly what `node_parameters()` returns (snake_ros
`declare_parameters`), and the CLI takes its defaults from the same values, so no default or range is
written in code. Pure Python: the ROS shell turns a `ParamSpec` into a ParameterDescriptor.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from snake_config.loader import ConfigError, config_file, config_schema, ros_parameters

NAMESPACE = "snake"
PARAMS_FILE = "snake_params.yaml"
PARAMS_SCHEMA = ("schemas", "snake_params.schema.json")
IMPLICIT = ("use_sim_time",)   # declared by rclpy itself in every node: set from the file, never declared again


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: its default (snake_params.yaml) and its descriptor (the schema)."""

    name: str
    default: Any
    type: str                       # JSON Schema type: string | integer | number | boolean | array
    description: str
    read_only: bool = False
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] | None = None


def _coerce(value: Any, kind: str, where: str) -> Any:
    """The YAML value as the parameter's ROS type (a float parameter written `10` stays a double)."""
    if kind == "number" and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    expected = {"string": str, "integer": int, "boolean": bool, "array": list, "number": float}[kind]
    if not isinstance(value, expected) or (kind == "integer" and isinstance(value, bool)):
        raise ConfigError(f"{where}: expected {kind}, got {type(value).__name__} {value!r}")
    return value


def _enum_type(choices: Any, where: str) -> str:
    """The JSON type of a parameter described by its choices alone (`enum` without `type`)."""
    if isinstance(choices, list) and choices and all(isinstance(c, str) for c in choices):
        return "string"
    raise ConfigError(f"{where}: a parameter needs a type (or an enum of strings)")


def params_schema() -> dict[str, Any]:
    """config/schemas/snake_params.schema.json as a dict."""
    return config_schema("snake_params")


def params_file() -> Path:
    """The package's config/snake_params.yaml: the parameter file a node starts with unless --params says."""
    return config_file(PARAMS_FILE)


def parameter_values(node: str) -> dict[str, Any]:
    """The ros__parameters of `/snake/<node>` in the package's config/snake_params.yaml (the file checked
    against its schema first: types, ranges, choices, no unknown parameter)."""
    return ros_parameters(PARAMS_FILE, f"/{NAMESPACE}/{node}")


def node_parameters(node: str) -> dict[str, ParamSpec]:
    """Every parameter `/snake/<node>` declares, in the schema's order (ConfigError when the YAML lacks one
    the schema describes, or has one it does not)."""
    values = parameter_values(node)
    try:
        described = params_schema()["properties"][f"/{NAMESPACE}/{node}"]["properties"]["ros__parameters"]["properties"]
    except (KeyError, TypeError):
        raise ConfigError(f"config/{'/'.join(PARAMS_SCHEMA)}: no parameters described for /{NAMESPACE}/{node}") from None
    where = f"config/{PARAMS_FILE}: /{NAMESPACE}/{node}"
    unknown = sorted(set(values) - set(described))
    if unknown:
        raise ConfigError(f"{where}: unknown parameter(s) {unknown} (not in config/{'/'.join(PARAMS_SCHEMA)})")
    specs = {}
    for name, entry in described.items():
        if name in IMPLICIT and name not in values:
            continue   # (rclpy's own default)
        if name not in values:
            raise ConfigError(f"{where} has no default for {name!r}")
        kind = entry.get("type") or _enum_type(entry.get("enum"), f"config/{'/'.join(PARAMS_SCHEMA)}: {name}")
        specs[name] = ParamSpec(
            name=name, default=_coerce(values[name], kind, f"{where}.{name}"), type=kind,
            description=entry.get("description", ""), read_only=bool(entry.get("readOnly", False)),
            minimum=entry.get("minimum"), maximum=entry.get("maximum"),
            choices=tuple(entry["enum"]) if "enum" in entry else None)
    return specs
