"""Repair a bag whose recorder died (kill -9, power loss): scan each MCAP file record by record, keep every
complete record up to the first damaged or missing one, rewrite a finished MCAP file (summary, indexes,
statistics) from them and rebuild metadata.yaml from what was recovered."""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.records import Channel, Header, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer as McapWriter

from snake_bag import BagError
from snake_bag.core import qos as qos_io
from snake_bag.core.reader import BagReader, check_mcap, read_metadata, sorted_mcaps
from snake_bag.core.writer import LIBRARY, TopicInfo, bag_metadata, write_metadata


@dataclass
class FileReport:
    """What recovery did to one MCAP file."""

    path: str
    intact: bool
    messages: int
    first_ns: int = 0
    last_ns: int = 0
    error: str = ""            # why the scan stopped ('' when the file was complete)
    backup: str = ""           # where the damaged original was kept


@dataclass
class RecoverReport:
    """What `snake bag recover` did to a bag folder, file by file."""
    folder: str
    files: list[FileReport] = field(default_factory=list)

    @property
    def messages(self) -> int:
        """Messages kept over all files."""
        return sum(f.messages for f in self.files)

    @property
    def last_ns(self) -> int:
        """Log time of the last message kept (0 if none)."""
        return max((f.last_ns for f in self.files), default=0)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form printed by `snake bag recover --json`."""
        return {"schema": "snake_atomic/bag_recover@1", "folder": self.folder, "messages": self.messages,
                "files": [f.__dict__ for f in self.files]}


def _is_finished(path: Path) -> bool:
    try:
        with BagReader(path):
            return True
    except BagError:
        return False


def recover_file(path: Path, keep_backup: bool = True) -> tuple[FileReport, dict[str, TopicInfo]]:
    """Rewrite one damaged MCAP file from its readable prefix; returns the report and its topics."""
    check_mcap(path)
    tmp = path.with_name(path.name + ".recovering")
    topics: dict[str, TopicInfo] = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    out_schema: dict[int, int] = {}
    out_channel: dict[int, int] = {}
    report = FileReport(path=path.name, intact=False, messages=0)
    with path.open("rb") as src, tmp.open("wb") as dst:
        writer = McapWriter(dst, compression=CompressionType.ZSTD)
        records = StreamReader(src, validate_crcs=True).records
        started = False
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception as exc:  # noqa: BLE001 - any damage ends the readable prefix
                report.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                break
            if isinstance(record, Header):
                if record.profile != "ros2":
                    dst.close()
                    tmp.unlink()
                    raise BagError(f"{path}: MCAP profile is {record.profile!r}, expected 'ros2' (not a ROS 2 bag)")
                writer.start(profile="ros2", library=record.library or LIBRARY)
                started = True
            elif isinstance(record, Schema) and record.id not in schemas:
                schemas[record.id] = record
            elif isinstance(record, Channel) and record.id not in channels:
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                schema = schemas.get(channel.schema_id) if channel else None
                if channel is None or schema is None or not started:
                    report.error = f"message on unknown channel {record.channel_id}"
                    break
                if record.channel_id not in out_channel:
                    if schema.id not in out_schema:
                        out_schema[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
                    out_channel[record.channel_id] = writer.register_channel(
                        channel.topic, channel.message_encoding, out_schema[schema.id], dict(channel.metadata))
                writer.add_message(out_channel[record.channel_id], record.log_time, record.data,
                                   record.publish_time, record.sequence)
                info = topics.get(channel.topic)
                if info is None:
                    info = topics[channel.topic] = TopicInfo(
                        name=channel.topic, type=schema.name,
                        qos=qos_io.parse(channel.metadata.get("offered_qos_profiles")),
                        type_hash=channel.metadata.get("topic_type_hash", ""), definition=schema.data.decode("utf-8"))
                info.count += 1
                report.messages += 1
                report.first_ns = record.log_time if report.messages == 1 else min(report.first_ns, record.log_time)
                report.last_ns = max(report.last_ns, record.log_time)
        if not started:
            dst.close()
            tmp.unlink()
            raise BagError(f"{path}: no readable MCAP header: nothing to recover")
        # Channels declared but never written to still belong to the bag.
        for cid, channel in channels.items():
            schema = schemas.get(channel.schema_id)
            if cid not in out_channel and schema is not None:
                if schema.id not in out_schema:
                    out_schema[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
                writer.register_channel(channel.topic, channel.message_encoding, out_schema[schema.id], dict(channel.metadata))
                topics.setdefault(channel.topic, TopicInfo(
                    name=channel.topic, type=schema.name, qos=qos_io.parse(channel.metadata.get("offered_qos_profiles")),
                    type_hash=channel.metadata.get("topic_type_hash", ""), definition=schema.data.decode("utf-8")))
        writer.finish()
        dst.flush()
        os.fsync(dst.fileno())
    if keep_backup:
        backup = path.with_name(path.name + ".damaged")
        os.replace(path, backup)
        report.backup = backup.name
    os.replace(tmp, path)
    return report, topics


def recover(path: str | os.PathLike[str], keep_backup: bool = True) -> RecoverReport:
    """Repair every unfinished MCAP file of a bag folder and rewrite its metadata.yaml."""
    folder = Path(path)
    if folder.is_file():
        folder = folder.parent
    if not folder.is_dir():
        raise BagError(f"{path}: no such bag folder")
    files = sorted_mcaps(folder)
    if not files:
        raise BagError(f"{folder}: not a bag (no .mcap file)")
    custom: dict[str, str] = {}
    try:
        custom = dict(read_metadata(folder).get("custom_data") or {})
    except BagError:
        pass     # a missing or broken metadata.yaml is rebuilt below
    report = RecoverReport(folder=str(folder))
    topics: dict[str, TopicInfo] = {}
    file_infos = []
    for f in files:
        if _is_finished(f):
            with BagReader(f) as reader:
                found = {name: t for name, t in reader.topics.items()}
                rep = FileReport(path=f.name, intact=True, messages=reader.message_count,
                                 first_ns=reader.start_ns or 0, last_ns=reader.end_ns or 0)
        else:
            rep, found = recover_file(f, keep_backup)
        report.files.append(rep)
        for name, t in found.items():
            if name in topics:
                topics[name].count += t.count
            else:
                topics[name] = TopicInfo(name=t.name, type=t.type, qos=t.qos, type_hash=t.type_hash, count=t.count)
        file_infos.append({"path": f.name, "starting_time": {"nanoseconds_since_epoch": rep.first_ns},
                           "duration": {"nanoseconds": max(0, rep.last_ns - rep.first_ns)}, "message_count": rep.messages})
    write_metadata(folder, bag_metadata(list(topics.values()), file_infos, custom))
    return report
