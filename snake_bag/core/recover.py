"""Repair a bag whose recorder died (kill -9, power loss) or whose file was damaged: an unfinished MCAP file
(no summary, or a damaged one) is scanned record by record and every complete record up to the first damaged
or missing one is kept; a finished file whose CRCs fail (integrity.check_file) keeps the messages of every chunk
that passes its CRC. Either way a finished MCAP file (summary, indexes, statistics) is rewritten from them
and metadata.yaml rebuilt from what was recovered."""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer as McapWriter

from snake_bag import BagError
from snake_bag.core import qos as qos_io
from snake_bag.core.bag_folder import check_mcap, read_metadata, sorted_mcaps
from snake_bag.core.integrity import FileCheck, check_file
from snake_bag.core.reader import BagReader
from snake_bag.core.writer import LIBRARY, TopicInfo, bag_metadata, write_metadata


@dataclass
class FileReport:
    """What recovery did to one MCAP file."""

    path: str
    intact: bool
    messages: int
    first_ns: int = 0
    last_ns: int = 0
    error: str = ""            # why the scan stopped, or where the file is damaged ('' when it was complete)
    backup: str = ""           # where the damaged original was kept
    lost: int | None = None    # messages the damaged file's summary counts that could not be kept (None: unknown)
    damaged: list[dict[str, Any]] = field(default_factory=list)   # the damaged byte ranges (start, end, what)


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


def _finish(writer: McapWriter, dst: Any) -> None:
    """Close the rewritten MCAP file (summary, indexes) and get it to disk."""
    writer.finish()
    dst.flush()
    os.fsync(dst.fileno())


def _replace(path: Path, tmp: Path, report: FileReport, keep_backup: bool) -> None:
    """The rewritten file in place of the damaged one (kept as *.mcap.damaged when `keep_backup`)."""
    if keep_backup:
        backup = path.with_name(path.name + ".damaged")
        os.replace(path, backup)
        report.backup = backup.name
    os.replace(tmp, path)


def _finished_check(path: Path) -> tuple[FileCheck | None, Any]:
    """(the CRC check, the summary) of a file whose summary reads and passes its CRC, else (None, None)."""
    try:
        with path.open("rb") as stream:
            summary = make_reader(stream, validate_crcs=True).get_summary()
            if summary is None or summary.statistics is None:
                return None, None
            checked = check_file(path, stream, summary)
    except Exception:  # noqa: BLE001 - an unreadable summary: the record-by-record scan decides
        return None, None
    return (checked, summary) if checked.readable is not None else (None, None)


def salvage_file(path: Path, checked: FileCheck, summary: Any, keep_backup: bool = True) -> tuple[FileReport, dict[str, TopicInfo]]:
    """Rewrite a finished but damaged MCAP file from the chunks that pass their CRC (all channels kept)."""
    tmp = path.with_name(path.name + ".recovering")
    topics: dict[str, TopicInfo] = {}
    out_channel: dict[int, int] = {}
    out_schema: dict[int, int] = {}
    report = FileReport(path=path.name, intact=False, messages=0, error=checked.describe(),
                        damaged=[d.to_dict() for d in checked.damage])
    with path.open("rb") as src, tmp.open("wb") as dst:
        header = make_reader(src).get_header()
        writer = McapWriter(dst, compression=CompressionType.ZSTD, enable_data_crcs=True)
        writer.start(profile="ros2", library=header.library or LIBRARY)
        for cid, channel in sorted(summary.channels.items()):
            schema = summary.schemas.get(channel.schema_id)
            if schema is None:
                continue
            if schema.id not in out_schema:
                out_schema[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            out_channel[cid] = writer.register_channel(channel.topic, channel.message_encoding, out_schema[schema.id],
                                                       dict(channel.metadata))
            topics[channel.topic] = TopicInfo(
                name=channel.topic, type=schema.name, qos=qos_io.parse(channel.metadata.get("offered_qos_profiles")),
                type_hash=channel.metadata.get("topic_type_hash", ""), definition=schema.data.decode("utf-8"))
        names = {cid: c.topic for cid, c in summary.channels.items()}
        for index in checked.good_chunks:
            src.seek(index.chunk_start_offset + 9)   # past the record's opcode and length
            chunk = Chunk.read(ReadDataStream(src))
            for record in breakup_chunk(chunk, validate_crc=True):
                if isinstance(record, Message) and record.channel_id in out_channel:
                    writer.add_message(out_channel[record.channel_id], record.log_time, record.data,
                                       record.publish_time, record.sequence)
                    topics[names[record.channel_id]].count += 1
                    report.messages += 1
                    report.first_ns = record.log_time if report.messages == 1 else min(report.first_ns, record.log_time)
                    report.last_ns = max(report.last_ns, record.log_time)
        _finish(writer, dst)
    report.lost = max(0, checked.messages - report.messages)
    _replace(path, tmp, report, keep_backup)
    return report, topics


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
        writer = McapWriter(dst, compression=CompressionType.ZSTD, enable_data_crcs=True)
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
        _finish(writer, dst)
    _replace(path, tmp, report, keep_backup)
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
            checked, summary = _finished_check(f)
            if checked is not None and not checked.intact:
                rep, found = salvage_file(f, checked, summary, keep_backup)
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
