"""Integrity checks of an MCAP file: the footer, data-end and chunk CRCs, and which byte ranges are
damaged (what `snake bag recover` and the reader's error messages are built from)."""
from __future__ import annotations

import io
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.records import Chunk, ChunkIndex, Message
from mcap.stream_reader import breakup_chunk


MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER = struct.Struct("<BQQQI")     # opcode, record length, summary_start, summary_offset_start, summary_crc
_DATA_END = struct.Struct("<BQI")     # opcode, record length, data_section_crc
_RECORD_HEAD = struct.Struct("<BQ")   # opcode, record length
_OP_CHUNK, _OP_DATA_END, _OP_FOOTER = 0x06, 0x0F, 0x02
_CRC_BLOCK = 1 << 20


@dataclass(frozen=True)
class Damage:
    """One damaged byte range of an MCAP file: [start, end) and what is wrong there."""

    start: int
    end: int
    what: str

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (`snake bag recover --json`)."""
        return {"start": self.start, "end": self.end, "what": self.what}


@dataclass
class FileCheck:
    """What the CRCs of one finished MCAP file say: intact, or where it is damaged and how many of the
    messages its summary counts are still readable (None when the summary itself is damaged)."""

    path: Path
    messages: int
    readable: int | None
    damage: list[Damage] = field(default_factory=list)
    good_chunks: list[ChunkIndex] = field(default_factory=list)   # in file order, when the summary is intact

    @property
    def intact(self) -> bool:
        """True when no CRC or structure check failed."""
        return not self.damage

    def describe(self) -> str:
        """One line: where the file is damaged and how much is salvageable."""
        where = "; ".join(f"bytes {d.start:,}-{d.end:,}: {d.what}" for d in self.damage[:3])
        if len(self.damage) > 3:
            where += f"; and {len(self.damage) - 3} more damaged range(s)"
        if self.readable is None:
            salvage = "the summary is damaged, so only the readable prefix can be salvaged"
        else:
            salvage = f"{self.readable:,} of {self.messages:,} messages are in undamaged chunks"
        return f"damaged ({where}); {salvage}"


def _crc(stream, start: int, end: int) -> int:
    stream.seek(start)
    crc, left = 0, end - start
    while left > 0:
        block = stream.read(min(_CRC_BLOCK, left))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


def _check_chunk(stream, index: ChunkIndex, channels: dict) -> tuple[str, int]:
    """('' or what is wrong with the chunk the index points at, its message count)."""
    stream.seek(index.chunk_start_offset)
    raw = stream.read(index.chunk_length)
    if len(raw) != index.chunk_length or len(raw) < _RECORD_HEAD.size:
        return "chunk cut short", 0
    opcode, length = _RECORD_HEAD.unpack_from(raw)
    if opcode != _OP_CHUNK or length != index.chunk_length - _RECORD_HEAD.size:
        return "no chunk record where the chunk index says", 0
    try:
        chunk = Chunk.read(ReadDataStream(io.BytesIO(raw[_RECORD_HEAD.size:])))
    except Exception:  # noqa: BLE001 - any garbage in the record header is damage
        return "chunk header unreadable", 0
    if (chunk.compression != index.compression or chunk.uncompressed_size != index.uncompressed_size
            or len(chunk.data) != index.compressed_size or chunk.message_start_time != index.message_start_time
            or chunk.message_end_time != index.message_end_time):
        return "chunk header does not match its index", 0
    # (a chunk written without a CRC, 0, is checked for structure only: decompression and records)
    try:   # decompresses to the size the index confirmed (never an allocation a damaged header asks for)
        records = breakup_chunk(chunk, validate_crc=True)
    except Exception as exc:  # noqa: BLE001 - a CRC mismatch or a chunk that does not decompress
        return ("chunk fails its CRC" if "crc" in str(exc).lower()
                else f"chunk does not decompress ({type(exc).__name__})"), 0
    messages = [r for r in records if isinstance(r, Message)]
    if any(m.channel_id not in channels for m in messages):
        return "message on a channel the summary does not have", 0
    return "", len(messages)


def check_file(path: Path, stream, summary) -> FileCheck:
    """Check a finished MCAP file against its CRCs: the summary's CRC (footer), the data section's CRC
    (DataEnd, when the writer computed it) and, when either fails or the data CRC is absent, every chunk's CRC
    through the chunk indexes - which says where the damage is and which chunks are still readable."""
    stats = summary.statistics
    total = stats.message_count if stats is not None else 0
    check = FileCheck(path=path, messages=total, readable=0)
    size = os.fstat(stream.fileno()).st_size
    footer_at = size - len(MCAP_MAGIC) - _FOOTER.size
    stream.seek(footer_at)
    raw = stream.read(_FOOTER.size)
    opcode, _length, summary_start, _offsets, summary_crc = _FOOTER.unpack(raw)
    summary_from = summary_start or footer_at
    if summary_crc and _crc(stream, summary_from, footer_at + _FOOTER.size - 4) != summary_crc:
        check.damage.append(Damage(summary_from, size, "the summary section fails its CRC"))
        check.readable = None
        return check
    data_end_at = summary_from - _DATA_END.size
    stream.seek(max(0, data_end_at))
    raw = stream.read(_DATA_END.size)
    data_crc = 0
    if data_end_at < 0 or len(raw) != _DATA_END.size or _DATA_END.unpack(raw)[:2] != (_OP_DATA_END, 4):
        check.damage.append(Damage(max(0, data_end_at), summary_from, "no data-end record where the summary begins"))
    else:
        data_crc = _DATA_END.unpack(raw)[2]
        if data_crc and _crc(stream, 0, data_end_at) == data_crc:
            check.readable = total
            check.good_chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
            return check
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        problem, count = _check_chunk(stream, index, summary.channels)
        if problem:
            check.damage.append(Damage(index.chunk_start_offset, index.chunk_start_offset + index.chunk_length, problem))
        else:
            check.good_chunks.append(index)
            check.readable += count
    if data_crc and not check.damage:
        check.damage.append(Damage(0, data_end_at, "the data section fails its CRC outside the message chunks "
                                                   "(schemas, channels or message indexes)"))
    if check.readable is not None and check.readable != total and not check.damage:
        check.damage.append(Damage(0, data_end_at, f"the chunks hold {check.readable:,} messages, "
                                                   f"the summary counts {total:,}"))
    return check
