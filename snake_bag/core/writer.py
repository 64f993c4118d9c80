"""A rosbag2 (Jazzy, metadata version 9) bag writer with MCAP storage: profile ros2, ros2msg schemas,
cdr messages, QoS in channel metadata, zstd chunks, split files.

Why a layer over `mcap.writer` at all: crash-safe metadata. `mcap.writer.Writer` writes one MCAP file whose
summary and indexes come only with `finish()`, and a rosbag2 folder also needs the metadata.yaml beside it,
which rosbag2's own recorder writes when it closes (a killed one leaves a folder that needs `ros2 bag
reindex`: ros2/rosbag2#791, #1619). A recorder that is killed (kill -9, a crash, an OOM kill) would leave an
MCAP file without a summary and no metadata.yaml: not a bag. BagWriter instead writes
metadata.yaml when the bag is opened and rewrites it as the bag grows: on every new topic, every file split,
every flush (`poll()` flushes the open chunk once its oldest message is `flush_interval` s old) and at close,
each time atomically (snake_config.files.atomic_write: no reader and no kill ever sees half a file). So a
killed recorder leaves a bag folder whose metadata.yaml is current as of the last flush (topics, files,
counts, custom_data) and whose MCAP records are complete up to that flush, losing about the last `flush_interval`
s of messages; `snake bag recover` (recover.py) turns it into a finished bag. Neither the chunk flush nor
the metadata rewrite calls fsync (only closing a file does): they survive a killed process, not
necessarily a power cut."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType, Writer as McapWriter

from snake_config.files import atomic_write
from snake_bag import BagError
from snake_bag.core import qos as qos_io
from snake_bag.core.msgdefs import full_definition

METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
LIBRARY = "snake_atomic snake_bag"


@dataclass
class TopicInfo:
    """One recorded topic: what metadata.yaml and the MCAP channel say about it."""

    name: str
    type: str
    qos: list[dict[str, Any]]
    type_hash: str = ""
    definition: str = ""
    count: int = 0


@dataclass
class _File:
    path: Path
    writer: McapWriter
    stream: Any
    channels: dict[str, int] = field(default_factory=dict)
    schemas: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int = 0
    count: int = 0


def bag_metadata(topics: list[TopicInfo], files: list[dict[str, Any]], custom: dict[str, str] | None = None) -> dict:
    """The `rosbag2_bagfile_information` mapping of metadata.yaml (version 9, as Jazzy writes it)."""
    counted = [f for f in files if f["message_count"]]
    start = min((f["starting_time"]["nanoseconds_since_epoch"] for f in counted), default=0)
    end = max((f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"] for f in counted), default=0)
    return {"rosbag2_bagfile_information": {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": max(0, end - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f["message_count"] for f in files),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.type, "serialization_format": "cdr",
                                # Jazzy stores the profiles as one YAML string (rosbag2_storage/yaml.hpp).
                                "offered_qos_profiles": qos_io.dump(t.qos),
                                "type_description_hash": t.type_hash},
             "message_count": t.count} for t in topics],
        "compression_format": "",   # chunk compression is inside the MCAP file (storage-level)
        "compression_mode": "",
        "relative_file_paths": [f["path"] for f in files],
        "files": files,
        "custom_data": dict(custom or {}),
        "ros_distro": ROS_DISTRO,
    }}


def write_metadata(folder: Path, metadata: dict) -> None:
    """Write metadata.yaml atomically (a reader never sees half a file)."""
    atomic_write(folder / "metadata.yaml", yaml.safe_dump(metadata, sort_keys=False, default_flow_style=False))


class BagWriter:
    """Write serialized (CDR) messages into a new rosbag2 folder."""

    def __init__(self, path: str | os.PathLike[str], *, chunk_size: int = 1 << 20, flush_interval: float = 0.5,
                 max_file_size: int = 0, max_file_duration: float = 0.0, compression: str = "zstd",
                 custom_data: dict[str, str] | None = None):
        self.folder = Path(path)
        if self.folder.exists() and (not self.folder.is_dir() or any(self.folder.iterdir())):
            raise BagError(f"{self.folder} exists already and is not an empty folder: not overwriting it")
        if compression not in ("zstd", "lz4", "none"):
            raise BagError(f"unknown chunk compression {compression!r} (zstd, lz4 or none)")
        if flush_interval <= 0 or chunk_size <= 0 or max_file_size < 0 or max_file_duration < 0:
            raise BagError("chunk_size and flush_interval must be > 0; split sizes >= 0 (0 = no split)")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.chunk_size = chunk_size
        self.flush_interval = flush_interval
        self.max_file_size = max_file_size
        self.max_file_duration_ns = int(max_file_duration * 1e9)
        self.compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        self.custom_data = dict(custom_data or {})
        self.topics: dict[str, TopicInfo] = {}
        self.closed_files: list[dict[str, Any]] = []
        self._pending_since: float | None = None    # monotonic time of the oldest unflushed message
        self._file: _File | None = None
        self._open_file()
        self.update_metadata()

    # --- files -------------------------------------------------------------------------------------------
    def _open_file(self) -> None:
        index = len(self.closed_files)
        path = self.folder / f"{self.folder.name}_{index}.mcap"
        stream = path.open("xb")
        writer = McapWriter(stream, chunk_size=self.chunk_size, compression=self.compression,
                             enable_data_crcs=True)   # the data section's CRC: `BagReader` checks a bag in one pass
        writer.start(profile="ros2", library=LIBRARY)
        self._file = _File(path=path, writer=writer, stream=stream)
        for topic in self.topics.values():
            self._register(topic)
        writer.flush()

    def _file_info(self, f: _File) -> dict[str, Any]:
        start = f.start_ns or 0
        return {"path": f.path.name, "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": max(0, f.end_ns - start) if f.count else 0}, "message_count": f.count}

    def _close_file(self) -> None:
        f = self._file
        assert f is not None
        info = self._file_info(f)
        self.closed_files.append(info)
        # rosbag2 keeps a copy of the bag's metadata inside the MCAP file (a Metadata record named rosbag2).
        snapshot = bag_metadata(list(self.topics.values()), self.closed_files, self.custom_data)
        f.writer.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(
            snapshot["rosbag2_bagfile_information"], sort_keys=False)})
        f.writer.finish()
        f.stream.flush()
        os.fsync(f.stream.fileno())
        f.stream.close()
        self._file = None

    def _register(self, topic: TopicInfo) -> None:
        f = self._file
        assert f is not None
        if topic.type not in f.schemas:
            f.schemas[topic.type] = f.writer.register_schema(topic.type, "ros2msg", topic.definition.encode("utf-8"))
        f.channels[topic.name] = f.writer.register_channel(
            topic.name, "cdr", f.schemas[topic.type],
            metadata={"offered_qos_profiles": qos_io.dump(topic.qos), "topic_type_hash": topic.type_hash})

    # --- the API -------------------------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, qos: list[dict[str, Any]] | None = None, type_hash: str = "",
                  definition: str | None = None) -> TopicInfo:
        """Declare a topic (once); its schema is the full ros2msg definition of its type."""
        if self._file is None:
            raise BagError("bag writer is closed")
        if not name.startswith("/"):
            raise BagError(f"topic name {name!r} must be absolute (start with '/')")
        if name in self.topics:
            existing = self.topics[name]
            if existing.type != type_name:
                raise BagError(f"topic {name} already recorded as {existing.type}, not {type_name}")
            return existing
        topic = TopicInfo(name=name, type=type_name, qos=[qos_io.normalise(q) for q in (qos or [])],
                          type_hash=type_hash, definition=definition if definition is not None else full_definition(type_name))
        self.topics[name] = topic
        self._register(topic)
        self.update_metadata()
        return topic

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None,
              sequence: int | None = None) -> None:
        """Append one serialized message (log time = receive time, ns since the epoch; sequence = the
        publisher's sample number when known, which lets a player tell several publishers apart)."""
        f = self._file
        if f is None:
            raise BagError("bag writer is closed")
        if topic not in f.channels:
            raise BagError(f"topic {topic} was not added to the bag")
        if self._split_due(f, log_time_ns):
            self._close_file()
            self._open_file()
            self.update_metadata()
            f = self._file
        f.writer.add_message(channel_id=f.channels[topic], log_time=log_time_ns, data=bytes(data),
                             publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                             sequence=self.topics[topic].count if sequence is None else int(sequence) & 0xFFFFFFFF)
        f.start_ns = log_time_ns if f.start_ns is None else min(f.start_ns, log_time_ns)
        f.end_ns = max(f.end_ns, log_time_ns)
        f.count += 1
        self.topics[topic].count += 1
        if self._pending_since is None:
            self._pending_since = time.monotonic()

    def _split_due(self, f: _File, log_time_ns: int) -> bool:
        if not f.count:
            return False
        if self.max_file_size and f.stream.tell() >= self.max_file_size:
            return True
        return bool(self.max_file_duration_ns and f.start_ns is not None
                    and log_time_ns - f.start_ns >= self.max_file_duration_ns)

    def poll(self) -> bool:
        """Call often (a timer): flushes the open chunk once its oldest message is `flush_interval` old
        and rewrites metadata.yaml; returns whether it flushed."""
        if self._pending_since is None or time.monotonic() - self._pending_since < self.flush_interval:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Finish the open chunk, write it to the OS and refresh metadata.yaml."""
        if self._file is None:
            return
        self._file.writer.flush()
        self._pending_since = None
        self.update_metadata()

    def files(self) -> list[dict[str, Any]]:
        """metadata.yaml's file entries: the closed split files and the open one."""
        return self.closed_files + ([self._file_info(self._file)] if self._file else [])

    def update_metadata(self) -> None:
        """Rewrite metadata.yaml with the topics, files and counts so far."""
        write_metadata(self.folder, bag_metadata(list(self.topics.values()), self.files(), self.custom_data))

    @property
    def message_count(self) -> int:
        """Messages written so far, over all topics."""
        return sum(t.count for t in self.topics.values())

    def close(self) -> None:
        """Finish the MCAP file (summary, index, statistics) and write the final metadata.yaml."""
        if self._file is None:
            return
        self._close_file()
        write_metadata(self.folder, bag_metadata(list(self.topics.values()), self.closed_files, self.custom_data))

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
