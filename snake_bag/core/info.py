"""`snake bag info`: what `ros2 bag info` shows (files, size, duration, start/end, counts, per-topic type,
count, serialization format and offered QoS), as text or as a JSON-ready dict."""
from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from snake_bag.core import qos as qos_io
from snake_bag.core.reader import BagReader


def bag_info(path: str | Path) -> dict[str, Any]:
    """The summary of a finished bag (BagError if it is not one)."""
    with BagReader(path) as reader:
        meta = reader.metadata or {}
        return {
            "schema": "snake_atomic/bag_info@1",
            "path": str(reader.folder),
            "files": [f.name for f in reader.files],
            "size_bytes": reader.size_bytes(),
            "storage_id": "mcap",
            "ros_distro": str(meta.get("ros_distro", "")),
            "library": reader.library,
            "duration_s": reader.duration_ns / 1e9,
            "start_ns": reader.start_ns or 0,
            "end_ns": reader.end_ns or 0,
            "message_count": reader.message_count,
            "topics": [{"name": t.name, "type": t.type, "count": t.count, "serialization_format": "cdr",
                        "type_description_hash": t.type_hash, "latched": qos_io.is_latched(t.qos),
                        "offered_qos_profiles": t.qos} for t in sorted(reader.topics.values(), key=lambda t: t.name)],
        }


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.1f} GiB"


def _stamp(ns: int) -> str:
    t = datetime.fromtimestamp(ns / 1e9, tz=timezone.utc)
    return f"{t:%b %d %Y %H:%M:%S}.{t.microsecond // 1000:03d} UTC ({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})"


def format_info(info: dict[str, Any]) -> str:
    """The `snake bag info` text of bag_info()'s dict, laid out like `ros2 bag info`."""
    lines = [
        f"Files:             {', '.join(info['files'])}",
        f"Bag size:          {_size(info['size_bytes'])}",
        f"Storage id:        {info['storage_id']}",
        f"ROS Distro:        {info['ros_distro'] or '-'}",
        f"Duration:          {info['duration_s']:.9f}s",
        f"Start:             {_stamp(info['start_ns'])}",
        f"End:               {_stamp(info['end_ns'])}",
        f"Messages:          {info['message_count']}",
    ]
    width = max((len(t["name"]) for t in info["topics"]), default=0)
    twidth = max((len(t["type"]) for t in info["topics"]), default=0)
    for i, t in enumerate(info["topics"]):
        head = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{head}Topic: {t['name']:<{width}} | Type: {t['type']:<{twidth}} | Count: {t['count']:>7} | "
                     f"Serialization Format: cdr | QoS: {qos_io.summary(t['offered_qos_profiles'])}")
    if not info["topics"]:
        lines.append("Topic information: (none)")
    return "\n".join(lines)
