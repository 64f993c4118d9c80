"""QoS profiles as rosbag2 (metadata version 9) stores them: a YAML string of a list of mappings with
lower-case policy names and {sec, nsec} durations, in metadata.yaml and in each MCAP channel's metadata."""
from __future__ import annotations

from typing import Any

import yaml

import snake_msgs_json

from snake_bag import BagError

MAX_QOS_TEXT = 1024 * 1024   # a topic's offered profiles: ~200 bytes each

INFINITE_NS = 2**63 - 1           # rmw's "infinite" duration (RMW_DURATION_INFINITE)
HISTORY = ["system_default", "keep_last", "keep_all", "unknown"]
RELIABILITY = ["system_default", "reliable", "best_effort", "unknown", "best_available"]
DURABILITY = ["system_default", "transient_local", "volatile", "unknown", "best_available"]
LIVELINESS = ["system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown", "best_available"]
_ENUMS = {"history": HISTORY, "reliability": RELIABILITY, "durability": DURABILITY, "liveliness": LIVELINESS}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")


def duration(ns: int) -> dict[str, int]:
    """Nanoseconds -> rosbag2's {sec, nsec} (infinite stays 9223372036 s 854775807 ns)."""
    ns = int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def profile(history: str = "keep_last", depth: int = 10, reliability: str = "reliable",
            durability: str = "volatile", deadline_ns: int = INFINITE_NS, lifespan_ns: int = INFINITE_NS,
            liveliness: str = "automatic", lease_ns: int = INFINITE_NS) -> dict[str, Any]:
    """One QoS profile as a plain dict (the v9 form)."""
    return normalise({"history": history, "depth": depth, "reliability": reliability, "durability": durability,
                      "deadline": duration(deadline_ns), "lifespan": duration(lifespan_ns),
                      "liveliness": liveliness, "liveliness_lease_duration": duration(lease_ns),
                      "avoid_ros_namespace_conventions": False})


def normalise(item: dict[str, Any]) -> dict[str, Any]:
    """Check one profile mapping; accept v8 integer enums; return the v9 form (lower-case names)."""
    if not isinstance(item, dict):
        raise BagError(f"QoS profile must be a mapping, got {type(item).__name__}")
    out: dict[str, Any] = {}
    for key, names in _ENUMS.items():
        value = item.get(key, "unknown" if key != "liveliness" else "automatic")
        if isinstance(value, bool) or not isinstance(value, (int, str)):
            raise BagError(f"QoS {key}: unexpected value {value!r}")
        if isinstance(value, int):
            if not 0 <= value < len(names):
                raise BagError(f"QoS {key}: unknown enum value {value}")
            value = names[value]
        value = value.lower()
        if value not in names:
            raise BagError(f"QoS {key}: unknown policy {value!r} (expected one of {', '.join(names)})")
        out[key] = value
    depth = item.get("depth", 0)
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise BagError(f"QoS depth: expected a non-negative integer, got {depth!r}")
    out["depth"] = depth
    for key in _DURATIONS:
        value = item.get(key, duration(INFINITE_NS))
        try:
            out[key] = {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
        except (KeyError, TypeError, ValueError):
            raise BagError(f"QoS {key}: expected {{sec, nsec}}, got {value!r}") from None
    out["avoid_ros_namespace_conventions"] = bool(item.get("avoid_ros_namespace_conventions", False))
    order = ["history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
             "liveliness_lease_duration", "avoid_ros_namespace_conventions"]
    return {key: out[key] for key in order}


def dump(profiles: list[dict[str, Any]]) -> str:
    """Profiles -> the YAML string rosbag2 stores ('' for none)."""
    if not profiles:
        return ""
    return yaml.safe_dump([normalise(p) for p in profiles], sort_keys=False, default_flow_style=False).strip()


def parse(text: str | list | None) -> list[dict[str, Any]]:
    """The stored form (YAML string, or an already-parsed list) -> normalised profiles."""
    if not text:
        return []
    if isinstance(text, str):
        try:   # from a bag's channel metadata: bounded (size, nesting) before yaml parses it
            text = snake_msgs_json.loads_yaml_bounded(text, "offered_qos_profiles", max_bytes=MAX_QOS_TEXT)
        except snake_msgs_json.PayloadError as exc:
            raise BagError(str(exc)) from None
        except yaml.YAMLError as exc:
            raise BagError(f"offered_qos_profiles is not valid YAML: {exc}") from None
    if not isinstance(text, list):
        raise BagError(f"offered_qos_profiles must be a list, got {type(text).__name__}")
    return [normalise(p) for p in text]


def is_latched(profiles: list[dict[str, Any]]) -> bool:
    """Transient local offered by every publisher: a late subscriber must still get the last messages."""
    return bool(profiles) and all(p["durability"] == "transient_local" for p in profiles)


def is_reliable(profiles: list[dict[str, Any]]) -> bool:
    """True when every publisher's profile is reliable (and there is at least one)."""
    return bool(profiles) and all(p["reliability"] == "reliable" for p in profiles)


def summary(profiles: list[dict[str, Any]]) -> str:
    """A short human form: 'reliable, transient_local' (or the distinct set over publishers)."""
    if not profiles:
        return "-"
    kinds = sorted({f"{p['reliability']}, {p['durability']}" for p in profiles})
    return " | ".join(kinds)
