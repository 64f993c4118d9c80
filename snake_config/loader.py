"""Where the package's data lives (config/, models/) and how config files are read from it: bounded YAML, checked
against its JSON Schema in config/schemas/ (load_config, check_config)."""
from __future__ import annotations

import os
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

import snake_msgs_json

PACKAGE = "snake_atomic"


class ConfigError(ValueError):
    """A configuration file or value is missing, malformed or out of range."""


def share_dirs() -> list[Path]:
    """Candidate share folders, most specific first: $SNAKE_ATOMIC_SHARE, the source checkout,
    the installed prefix (pip data_files), then every AMENT_PREFIX_PATH entry (colcon)."""
    candidates: list[Path] = []
    if os.environ.get("SNAKE_ATOMIC_SHARE"):
        candidates.append(Path(os.environ["SNAKE_ATOMIC_SHARE"]))
    candidates.append(Path(__file__).resolve().parents[1])   # snake_config/loader.py -> the checkout
    candidates.append(Path(sys.prefix) / "share" / PACKAGE)
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / "share" / PACKAGE)
    return candidates


def data_path(*parts: str) -> Path:
    """The first existing `<share>/<parts...>`, e.g. data_path('config', 'robot.yaml')."""
    for base in share_dirs():
        path = base.joinpath(*parts)
        if path.exists():
            return path
    raise ConfigError(f"cannot find {'/'.join(parts)} in any of: {', '.join(map(str, share_dirs()))}")


def load_yaml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a YAML mapping, bounded in size and nesting (a config_dir may be anyone's; yaml recurses on deep
    nesting); no schema check (load_config adds it)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    try:
        data = snake_msgs_json.read_yaml_file(path)
    except snake_msgs_json.PayloadError as exc:
        raise ConfigError(str(exc)) from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return data


def load_config(path: str | os.PathLike[str], name: str) -> dict[str, Any]:
    """The config file at `path` read (load_yaml) and checked against config/schemas/<name>.schema.json:
    the one loader of config files. ConfigError names the file, the key path and what was expected."""
    return check_config(load_yaml(path), name, str(path))


def config_file(name: str) -> Path:
    """A file of the package's config/ folder."""
    return data_path("config", name)


@lru_cache(maxsize=None)
def config_schema(name: str) -> dict[str, Any]:
    """The JSON Schema of config/<name>.yaml (config/schemas/<name>.schema.json, the users' reference)."""
    path = data_path("config", "schemas", f"{name}.schema.json")
    try:
        return snake_msgs_json.read_json_file(path)
    except snake_msgs_json.PayloadError as exc:
        raise ConfigError(str(exc)) from None


@lru_cache(maxsize=None)
def _config_validator(name: str) -> Any:
    return snake_msgs_json.make_validator(config_schema(name))


def check_config(data: Any, name: str, where: str) -> dict[str, Any]:
    """`data` (a config file's mapping, or the same mapping in a snapshot) if it is valid under the schema
    `name`, else ConfigError "<where>: <key path>: <what was expected>", e.g.
    "robot.yaml: bodies.count: 1 is less than the minimum of 2". A file kind with a `schema` field is first
    checked to be that kind (a wrong file is named as such, not as a list of missing keys)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    if "schema" in config_schema(name).get("required", ()):
        found = str(data.get("schema", ""))
        if found.split("@")[0] != f"snake_atomic/{name}":
            raise ConfigError(f"{where}: schema is {found!r}, expected snake_atomic/{name}@<version>")
    error = snake_msgs_json.schema_error(_config_validator(name), data)
    if error is not None:
        path, message = error
        raise ConfigError(f"{where}: {path + ': ' if path else ''}{message}")
    return data


def check_ros_parameters(file: str, node: str, values: dict[str, Any]) -> None:
    """ConfigError "parameter <name>: <what was expected>" unless a node's parameters as set (`values`: from
    --params-file and -p overrides) are valid under config/<file>'s schema, as the file's own values are
    (one rule for every node: a bad value stops it at start-up, exit 2). Keys the schema does not describe
    for `node` (string arrays the node adds) are not checked here."""
    name = Path(file).stem
    data = load_config(config_file(file), name)
    try:
        described = config_schema(name)["properties"][node]["properties"]["ros__parameters"]["properties"]
        params = dict(data[node]["ros__parameters"])
    except KeyError:
        raise ConfigError(f"config/{file}: missing {node}.ros__parameters") from None
    params.update({k: v for k, v in values.items() if k in described})
    error = snake_msgs_json.schema_error(_config_validator(name), {**data, node: {"ros__parameters": params}})
    if error is not None:
        path, message = error
        key = path.removeprefix(f"{node}.ros__parameters").lstrip(".")
        raise ConfigError(f"parameter {key}: {message}" if key else f"parameters: {message}")


def ros_parameters(file: str, node: str) -> dict[str, Any]:
    """The ros__parameters of `node` in the package's config/<file> (a ros__parameters file, checked against
    its schema): the one source of that node's parameter defaults."""
    path = config_file(file)
    try:
        return dict(load_config(path, Path(file).stem)[node]["ros__parameters"])
    except KeyError:
        raise ConfigError(f"{path}: missing {node}.ros__parameters") from None
