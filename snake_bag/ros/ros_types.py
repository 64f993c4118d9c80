"""Translations between rclpy objects and snake_bag's plain data (imported only by the node shells)."""
from __future__ import annotations

import importlib
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

from snake_bag import BagError
from snake_bag.core import qos as qos_io
from snake_bag.core.msgdefs import split_type
from snake_bag.core.settings import node_defaults
from snake_config.loader import ConfigError, check_ros_parameters
from snake_ros import node_runner, parameters


def message_class(type_name: str) -> type:
    """'std_msgs/msg/String' -> the generated Python class (rosidl_runtime_py is not on PyPI)."""
    package, namespace, name = split_type(type_name)
    try:
        return getattr(importlib.import_module(f"{package}.{namespace}"), name)
    except (ImportError, AttributeError):
        raise BagError(f"message type {type_name} is not installed (no Python module {package}.{namespace}.{name})") from None


def profile_to_dict(profile: QoSProfile) -> dict[str, Any]:
    """An offered QoS profile (from get_publishers_info_by_topic) in rosbag2's v9 form."""
    return qos_io.normalise({
        "history": int(profile.history), "depth": int(profile.depth), "reliability": int(profile.reliability),
        "durability": int(profile.durability), "liveliness": int(profile.liveliness),
        "deadline": qos_io.duration(profile.deadline.nanoseconds),
        "lifespan": qos_io.duration(profile.lifespan.nanoseconds),
        "liveliness_lease_duration": qos_io.duration(profile.liveliness_lease_duration.nanoseconds),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions)})


def _ns(value: dict[str, int]) -> int:
    return int(value["sec"]) * 1_000_000_000 + int(value["nsec"])


def replay_profile(profiles: list[dict[str, Any]], default_depth: int) -> QoSProfile:
    """The player's publisher QoS for a topic recorded with these offered profiles: reliable / transient
    local only when every recorded publisher offered it (rosbag2's rule), keep-last `default_depth`
    (DDS discovery does not carry the publisher's depth), and the recorded deadline/lifespan/liveliness."""
    reliable = qos_io.is_reliable(profiles) or not profiles
    latched = qos_io.is_latched(profiles)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(1, default_depth),
                     reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
    if profiles:
        first = profiles[0]
        infinite = qos_io.INFINITE_NS
        for key in ("deadline", "lifespan"):
            ns = _ns(first[key])
            if 0 < ns < infinite:
                setattr(qos, key, Duration(nanoseconds=ns))
        if first["liveliness"] == "manual_by_topic":
            qos.liveliness = LivelinessPolicy.MANUAL_BY_TOPIC
        lease = _ns(first["liveliness_lease_duration"])
        if 0 < lease < qos_io.INFINITE_NS:
            qos.liveliness_lease_duration = Duration(nanoseconds=lease)
    return qos


def parameter_values(node, keys: list[str]) -> dict[str, Any]:
    """Values of declared parameters; a string-array parameter declared without a value reads as []."""
    out: dict[str, Any] = {}
    for key in keys:
        try:
            value = node.get_parameter(key).value
        except ParameterUninitializedException:
            value = None
        out[key] = [] if value is None else value
    return out


def declare_parameters(node, name: str, arrays: dict[str, str]) -> dict[str, Any]:
    """Declare a node's parameters (read-only): those of config/bag.yaml with their defaults, plus string
    arrays that default to empty (`arrays`: name -> description); return all their values."""
    defaults = node_defaults(name)
    try:
        for key, value in defaults.items():
            node.declare_parameter(key, value, ParameterDescriptor(description=f"see config/bag.yaml ({key})", read_only=True))
        for key, text in arrays.items():
            node.declare_parameter(key, Parameter.Type.STRING_ARRAY, ParameterDescriptor(description=text, read_only=True))
    except ParameterException as exc:   # a value of the wrong type: one line, exit 2 (as every node)
        raise node_runner.StartupError(str(exc)) from None
    values = parameter_values(node, list(defaults) + list(arrays))
    check_parameters(node, "bag.yaml", name, values)
    return values


def check_parameters(node, file: str, name: str, values: dict[str, Any]) -> None:
    """StartupError (exit 2, one line) for a parameter the node does not declare, or a value its config
    schema (config/<file>) refuses: a negative timer period, a depth below 1 (issue 28: one rule for every node)."""
    parameters.check_overrides(node)
    try:
        check_ros_parameters(file, name, values)
    except ConfigError as exc:
        raise node_runner.StartupError(str(exc)) from None
