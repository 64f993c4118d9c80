"""Every node's parameters as config/snake_params.yaml and its schema say, under one rule: declared with
descriptors (description, range, read-only, choices), and a parameter given to a node that it does not have
refused by name."""
from __future__ import annotations

import sys
from typing import Any

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from snake_config.node_params import IMPLICIT, node_parameters
from snake_ros.node_runner import StartupError


def declare_parameters(node, name: str) -> None:
    """Declare every parameter of `/snake/<name>` on `node` as config/snake_params.yaml and its schema say
    (snake_config.node_params: the one source of defaults, descriptions, ranges, read-only flags)."""
    for spec in node_parameters(name).values():
        if spec.name in IMPLICIT:
            continue
        descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
        if spec.choices is not None:
            descriptor.additional_constraints = f"one of: {', '.join(spec.choices)}"
        if spec.minimum is not None and spec.type == "integer":
            descriptor.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum))]
        elif spec.minimum is not None and spec.type == "number":
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(spec.minimum),
                                                                  to_value=float(spec.maximum))]
        node.declare_parameter(spec.name, spec.default, descriptor)
        if spec.choices is not None:   # rclpy enforces the ranges above, not a choice: one rule for every node
            value = node.get_parameter(spec.name).value
            if value not in spec.choices:
                raise StartupError(f"parameter {spec.name}: {value!r} is not one of {', '.join(spec.choices)}")
    check_overrides(node)



def _flat_keys(params: Any, prefix: str = "") -> set[str]:
    """The parameter names of a ros__parameters mapping (nested mappings are dotted names, as rcl reads them)."""
    if not isinstance(params, dict):
        return set()
    keys: set[str] = set()
    for key, value in params.items():
        name = f"{prefix}{key}"
        keys |= _flat_keys(value, name + ".") if isinstance(value, dict) else {name}
    return keys



def wildcard_only_keys(argv: list[str]) -> set[str]:
    """Parameters set for every node (a `/**` section of a --params-file in `argv`) and nowhere for one node
    alone (no -p, no named section): as in ROS 2, a node that does not have such a parameter ignores it."""
    wildcard, targeted = set(), set()
    for i, arg in enumerate(argv[:-1]):
        if arg in ("-p", "--param"):
            targeted.add(argv[i + 1].split(":=", 1)[0].rsplit(":", 1)[-1])
        if arg != "--params-file":
            continue
        try:
            data = yaml.safe_load(open(argv[i + 1]))
        except (OSError, yaml.YAMLError):
            continue
        for section, body in (data or {}).items() if isinstance(data, dict) else ():
            keys = _flat_keys((body or {}).get("ros__parameters") if isinstance(body, dict) else None)
            (wildcard if str(section).strip("/") in ("**", "*") else targeted).update(keys)
    return wildcard - targeted



def check_overrides(node) -> None:
    """StartupError naming every parameter given to `node` (a --params-file section for it, a -p) that it does
    not declare: rclpy ignores them silently, so a misspelt key would look applied (issue 28). Parameters for
    every node (`/**`, how `snake launch` passes its --ros-args -p) are left to the nodes that have them."""
    shared = wildcard_only_keys(sys.argv)
    unknown = sorted(name for name in getattr(node, "_parameter_overrides", {})
                     if not node.has_parameter(name) and name not in shared)
    if unknown:
        known = ", ".join(sorted(p for p in node._parameters if p not in IMPLICIT))
        raise StartupError(f"unknown parameter(s) {', '.join(unknown)} for {node.get_fully_qualified_name()} "
                           f"(its parameters: {known})")

