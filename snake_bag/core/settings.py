"""The recorder's and player's parameter defaults, from config/bag.yaml (one place for both nodes and the CLI)."""
from __future__ import annotations

from typing import Any

from snake_sim_node.core.config import ConfigError, config_file, load_yaml


def node_defaults(node: str) -> dict[str, Any]:
    """The ros__parameters mapping of `node` in config/bag.yaml."""
    path = config_file("bag.yaml")
    data = load_yaml(path)
    try:
        params = data[node]["ros__parameters"]
    except (KeyError, TypeError):
        raise ConfigError(f"{path}: missing {node}.ros__parameters") from None
    if not isinstance(params, dict):
        raise ConfigError(f"{path}: {node}.ros__parameters must be a mapping")
    return params
