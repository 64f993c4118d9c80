"""Full ros2msg message definitions as rosbag2 writes them into MCAP schemas: the type's .msg text, then
each dependency (depth first, sorted, once) after a line of 80 '=' and a 'MSG: pkg/Type' header."""
from __future__ import annotations

import os
import re
import sys
from functools import lru_cache
from pathlib import Path

from snake_bag import BagError

DELIMITER = "=" * 80 + "\n"
# Field types of a .msg file ("foo_msgs/Bar" in "foo_msgs/Bar[] bar"), the same pattern rosbag2 uses.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string", "wstring"}
_TYPE_NAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/(?:([a-zA-Z][a-zA-Z0-9_]*)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
MAX_DEPTH = 50


def share_prefixes() -> list[Path]:
    """Where interface packages install their share/<pkg>/msg folders: AMENT_PREFIX_PATH, then this Python's prefix."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    return prefixes


def split_type(type_name: str) -> tuple[str, str, str]:
    """'geometry_msgs/msg/Pose' or 'geometry_msgs/Pose' -> ('geometry_msgs', 'msg', 'Pose')."""
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise BagError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return match.group(1), match.group(2) or "msg", match.group(3)


@lru_cache(maxsize=None)
def msg_text(type_name: str) -> str:
    """The .msg file of a type, found under share/<pkg>/msg of an install prefix."""
    package, namespace, name = split_type(type_name)
    for prefix in share_prefixes():
        path = prefix / "share" / package / namespace / f"{name}.msg"
        if path.is_file():
            return path.read_text(encoding="utf-8")
    raise BagError(f"no .msg definition of {type_name} under share/{package}/{namespace} of "
                   f"{', '.join(map(str, share_prefixes()))}")


def dependencies(text: str, package: str) -> list[str]:
    """The non-primitive field types of a .msg text, as 'pkg/Type', sorted."""
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(found)


@lru_cache(maxsize=None)
def full_definition(type_name: str) -> str:
    """The concatenated definition of `type_name` and all its dependencies (rosbag2's ros2msg schema text)."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"message definition of {type_name} nests deeper than {MAX_DEPTH}")
        text = msg_text(name)
        result = text
        for dep in dependencies(text, split_type(name)[0]):
            if dep not in seen:
                seen.add(dep)
                result += "\n" + DELIMITER + f"MSG: {dep}\n" + append(dep, depth - 1)
        return result

    return append(type_name, MAX_DEPTH)
