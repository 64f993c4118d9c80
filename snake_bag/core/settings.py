"""The recorder's and player's parameter defaults, from config/bag.yaml (one place for both nodes and the CLI)."""
from __future__ import annotations

from typing import Any

from snake_config.loader import ros_parameters


def node_defaults(node: str) -> dict[str, Any]:
    """The ros__parameters mapping of `node` in config/bag.yaml (checked against config/schemas/bag.schema.json)."""
    return ros_parameters("bag.yaml", node)
