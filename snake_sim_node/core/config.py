"""Where the package's data lives (config/, models/) and how YAML files are read from it."""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import yaml

PACKAGE = "snake_atomic"


class ConfigError(ValueError):
    """A configuration file or value is missing, malformed or out of range."""


def share_dirs() -> list[Path]:
    """Candidate share folders, most specific first: $SNAKE_ATOMIC_SHARE, the source checkout,
    the installed prefix (pip data_files), then every AMENT_PREFIX_PATH entry (colcon)."""
    candidates: list[Path] = []
    if os.environ.get("SNAKE_ATOMIC_SHARE"):
        candidates.append(Path(os.environ["SNAKE_ATOMIC_SHARE"]))
    candidates.append(Path(__file__).resolve().parents[2])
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


def load_yaml(path: str | os.PathLike[str], expected_schema: str | None = None) -> dict[str, Any]:
    """Read a YAML mapping; check its `schema` field when `expected_schema` (e.g. 'snake_atomic/robot') is given."""
    import snake_msgs_json   # (bounded reading: a config_dir may be anyone's; yaml recurses on deep nesting)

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
    if expected_schema is not None:
        found = str(data.get("schema", ""))
        if found.split("@")[0] != expected_schema:
            raise ConfigError(f"{path}: schema is {found!r}, expected {expected_schema}@<version>")
    return data


def config_file(name: str) -> Path:
    """A file of the package's config/ folder."""
    return data_path("config", name)


def require(mapping: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    """mapping[key], checked for presence and type, with an error naming the place."""
    if not isinstance(mapping, dict) or key not in mapping:
        raise ConfigError(f"{where}: missing key {key!r}")
    value = mapping[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        names = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
        raise ConfigError(f"{where}.{key}: expected {names}, got {type(value).__name__} {value!r}")
    return value


def positive(value: float, where: str) -> float:
    if not value > 0:
        raise ConfigError(f"{where}: must be > 0, got {value!r}")
    return value
