"""Read rosbag2 folders (or single .mcap files) with MCAP storage: topics with types, QoS, schemas and
counts, and the serialized messages in log-time order. Damaged or foreign files give a BagError that
says what is wrong (and that `snake bag recover` repairs an unfinished bag)."""
from __future__ import annotations

import heapq
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Header, Schema
from mcap_ros2.decoder import DecoderFactory

from snake_bag import BagError
from snake_bag.core import qos as qos_io
from snake_bag.core.writer import TopicInfo
from snake_bag.core.bag_folder import find_files
from snake_bag.core.integrity import check_file


@dataclass(frozen=True)
class BagMessage:
    """One recorded message, still serialized."""

    topic: str
    data: bytes
    log_time: int        # ns since the epoch: when the recorder received it
    publish_time: int
    sequence: int = 0


class BagReader:
    """A finished bag, read with its summary (indexes): fast topic info, messages in log-time order."""

    def __init__(self, path: str | os.PathLike[str], check: bool = True):
        self.path = Path(path)
        self.check = check    # the files' CRCs checked at open (a damaged bag refused, saying where and how much is readable)
        self.folder, self.files, self.metadata = find_files(self.path)
        self._streams = []
        self._readers = []
        self.topics: dict[str, TopicInfo] = {}
        self.schemas: dict[str, str] = {}
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.message_count = 0
        self.library = ""
        try:
            for f in self.files:
                self._open(f)
        except BaseException:
            self.close()
            raise
        if self.metadata:   # metadata.yaml may know QoS for topics never written to (and its hashes)
            for entry in self.metadata.get("topics_with_message_count") or []:
                meta = entry.get("topic_metadata", {})
                name = meta.get("name")
                if name and name not in self.topics:
                    self.topics[name] = TopicInfo(name=name, type=meta.get("type", ""),
                                                  qos=qos_io.parse(meta.get("offered_qos_profiles")),
                                                  type_hash=meta.get("type_description_hash", ""), count=0)

    def _open(self, path: Path) -> None:
        stream = path.open("rb")
        self._streams.append(stream)
        reader = make_reader(stream, validate_crcs=True)
        try:
            header: Header = reader.get_header()
            summary = reader.get_summary()
        except (McapError, ValueError, EOFError, OSError, KeyError, struct.error) as exc:
            raise BagError(f"{path}: damaged or unfinished MCAP file ({exc}); "
                           f"run `snake bag recover {self.folder}` to repair it") from None
        if header.profile != "ros2":
            raise BagError(f"{path}: MCAP profile is {header.profile!r}, expected 'ros2' (not a ROS 2 bag)")
        if summary is None or summary.statistics is None:
            raise BagError(f"{path}: MCAP file has no summary (recording was interrupted); "
                           f"run `snake bag recover {self.folder}` to repair it")
        if self.check:
            checked = check_file(path, stream, summary)
            if not checked.intact:
                raise BagError(f"{path}: {checked.describe()}; run `snake bag recover {self.folder}` to salvage them")
        self.library = header.library
        self._readers.append(reader)
        stats = summary.statistics
        for cid, channel in summary.channels.items():
            schema = summary.schemas.get(channel.schema_id)
            if channel.message_encoding != "cdr":
                raise BagError(f"{path}: topic {channel.topic} has message encoding {channel.message_encoding!r}, expected 'cdr'")
            if schema is None or schema.encoding not in ("ros2msg", "ros2idl"):
                raise BagError(f"{path}: topic {channel.topic} has no ros2msg schema")
            type_name = schema.name
            self.schemas[type_name] = schema.data.decode("utf-8")
            count = stats.channel_message_counts.get(cid, 0)
            topic = self.topics.get(channel.topic)
            if topic is None:
                self.topics[channel.topic] = TopicInfo(
                    name=channel.topic, type=type_name, qos=qos_io.parse(channel.metadata.get("offered_qos_profiles")),
                    type_hash=channel.metadata.get("topic_type_hash", ""), definition=self.schemas[type_name], count=count)
            else:
                topic.count += count
        if stats.message_count:
            self.start_ns = stats.message_start_time if self.start_ns is None else min(self.start_ns, stats.message_start_time)
            self.end_ns = stats.message_end_time if self.end_ns is None else max(self.end_ns, stats.message_end_time)
        self.message_count += stats.message_count

    @property
    def duration_ns(self) -> int:
        """Log time from the first to the last message (0 for an empty bag)."""
        return 0 if self.start_ns is None or self.end_ns is None else self.end_ns - self.start_ns

    def size_bytes(self) -> int:
        """Bytes on disk of the bag's MCAP files."""
        return sum(f.stat().st_size for f in self.files)

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages of the given topics (all if None) with start_ns <= log time < end_ns, in log-time order,
        across split files."""
        wanted = list(topics) if topics is not None else None
        iters = [self._iter_file(r, wanted, start_ns, end_ns) for r in self._readers]
        yield from heapq.merge(*iters, key=lambda m: m.log_time) if len(iters) > 1 else (iters[0] if iters else ())

    def _iter_file(self, reader, topics, start_ns, end_ns) -> Iterator[BagMessage]:
        try:
            for _schema, channel, message in reader.iter_messages(topics=topics, start_time=start_ns, log_time_order=True):
                if end_ns is not None and message.log_time >= end_ns:   # end is exclusive
                    return
                yield BagMessage(channel.topic, message.data, message.log_time, message.publish_time, message.sequence)
        except (McapError, ValueError, EOFError, KeyError, struct.error) as exc:   # damage the CRCs did not cover
            raise BagError(f"{self.folder}: damaged MCAP data ({type(exc).__name__}: {exc}); "
                           f"run `snake bag recover {self.folder}` to salvage what is readable") from None

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """(message, decoded object) pairs, decoded from the bag's own schemas (mcap_ros2)."""
        factory = DecoderFactory()
        decoders: dict[str, Any] = {}
        type_ids = {name: i + 1 for i, name in enumerate(sorted(self.schemas))}   # the factory caches by schema id
        for msg in self.messages(topics):
            decode = decoders.get(msg.topic)
            if decode is None:
                info = self.topics[msg.topic]
                decode = factory.decoder_for("cdr", Schema(id=type_ids[info.type], name=info.type, encoding="ros2msg",
                                                           data=self.schemas[info.type].encode("utf-8")))
                decoders[msg.topic] = decode
            yield msg, decode(msg.data)

    def close(self) -> None:
        """Close every open file; the reader cannot be used afterwards."""
        for s in self._streams:
            s.close()
        self._streams.clear()
        self._readers.clear()

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
