"""Playback schedule of a bag, without ROS: each message is handed to `publish(topic, data)` at its
recorded time offset divided by the rate, measured on the monotonic clock. Sleeps coarsely and spins
only the last ~0.2 ms, so the send-time error stays far below a millisecond without burning a core."""
from __future__ import annotations

import heapq
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from snake_bag import BagError
from snake_bag.core import markers
from snake_bag.core import qos as qos_io
from snake_bag.core.reader import BagMessage, BagReader

SPIN_NS = 200_000          # busy-wait only the last 0.2 ms before a send


def wait_until(target_ns: int, stop: threading.Event) -> bool:
    """Sleep until perf_counter_ns() >= target_ns; False if `stop` was set first."""
    while True:
        remaining = target_ns - time.perf_counter_ns()
        if remaining <= 0:
            return True
        if stop.is_set():
            return False
        if remaining > 2_000_000:
            stop.wait((remaining - 1_000_000) / 1e9)
        elif remaining > SPIN_NS:
            time.sleep((remaining - SPIN_NS) / 1e9)


@dataclass
class PlayStats:
    """What a playback did: messages sent, and send-time error vs the schedule (ns, >= 0 = late)."""

    sent: int = 0
    loops: int = 0
    errors_ns: list[int] = field(default_factory=list)
    stopped: bool = False

    def summary(self) -> dict[str, float]:
        """Messages sent and the median, p95 and max absolute send error (ms)."""
        e = np.abs(np.asarray(self.errors_ns, dtype=float)) / 1e6
        if not e.size:
            return {"sent": self.sent, "median_ms": 0.0, "p95_ms": 0.0, "max_ms": 0.0}
        return {"sent": self.sent, "median_ms": float(np.median(e)), "p95_ms": float(np.percentile(e, 95)),
                "max_ms": float(e.max())}


class Player:
    """Plays the selected topics of an open BagReader."""

    def __init__(self, reader: BagReader, topics: list[str], rate: float = 1.0, start_offset: float = 0.0,
                 loop: bool = False, clock_hz: float = 0.0):
        if not rate > 0 or rate != rate or rate == float("inf"):
            raise BagError(f"rate must be a positive finite number, got {rate}")
        if start_offset < 0 or start_offset != start_offset:
            raise BagError(f"start offset must be >= 0 s, got {start_offset}")
        if clock_hz < 0:
            raise BagError(f"clock rate must be >= 0 Hz, got {clock_hz}")
        if reader.start_ns is None:
            raise BagError(f"{reader.folder}: the bag has no messages")
        if start_offset * 1e9 > reader.duration_ns:
            raise BagError(f"start offset {start_offset} s is beyond the bag's {reader.duration_ns / 1e9:.3f} s")
        self.reader = reader
        self.topics = topics
        self.rate = rate
        self.loop = loop
        self.clock_hz = clock_hz
        self.start_ns = reader.start_ns + int(start_offset * 1e9)
        self.latched = [t for t in topics if qos_io.is_latched(reader.topics[t].qos)]
        # A bag recorded before the terrain got its own topic: its terrain messages (found by content) are
        # played on /snake/terrain_markers, so that a late subscriber gets them there, as from a new bag.
        self.renamed: dict[tuple[str, int], str] = {}
        if markers.MARKERS_TOPIC in topics and markers.is_pre_split(reader):
            self.renamed = {(m.topic, m.log_time): markers.TERRAIN_TOPIC for m, _ in markers.terrain_messages(reader)}
        # Played topics that are not in the bag -> the recorded topic whose type and QoS they take.
        self.added: dict[str, str] = {markers.TERRAIN_TOPIC: markers.MARKERS_TOPIC} if self.renamed else {}
        self.latched += [t for t, source in self.added.items() if source in self.latched]

    def played_topic(self, msg: BagMessage) -> str:
        """The topic a recorded message is played on (its own, unless renamed above)."""
        return self.renamed.get((msg.topic, msg.log_time), msg.topic) if self.renamed else msg.topic

    def _events(self) -> Iterator[tuple[int, int, str, bytes]]:
        """(bag time, kind, topic, data) in bag-time order; kind 0 = message, 1 = clock tick."""
        # Starting later than the beginning: latched topics still get their last earlier message first.
        if self.start_ns > self.reader.start_ns and self.latched:
            last: dict[str, BagMessage] = {}
            for msg in self.reader.messages([t for t in self.latched if t not in self.added], end_ns=self.start_ns):
                last[self.played_topic(msg)] = msg
            for topic, msg in sorted(last.items(), key=lambda item: item[1].log_time):
                yield self.start_ns, 0, topic, msg.data
        messages = ((m.log_time, 0, self.played_topic(m), m.data)
                    for m in self.reader.messages(self.topics, start_ns=self.start_ns))
        if self.clock_hz <= 0:
            yield from messages
            return
        period = int(1e9 / self.clock_hz)
        end = self.reader.end_ns
        ticks = ((t, 1, "/clock", b"") for t in range(self.start_ns, end + 1, period))
        yield from heapq.merge(ticks, messages, key=lambda e: (e[0], -e[1]))

    def run(self, publish: Callable[[str, bytes], None], stop: threading.Event,
            clock: Callable[[int], None] | None = None) -> PlayStats:
        """Play (once, or until `stop` when looping): publish(topic, data) for each message;
        clock(bag_time_ns) is called for clock ticks."""
        stats = PlayStats()
        while True:
            origin = time.perf_counter_ns()
            for bag_ns, kind, topic, data in self._events():
                target = origin + int((bag_ns - self.start_ns) / self.rate)
                if not wait_until(target, stop):
                    stats.stopped = True
                    return stats
                sent = time.perf_counter_ns()
                if kind == 1:
                    if clock is not None:
                        clock(bag_ns)
                    continue
                publish(topic, data)
                stats.errors_ns.append(sent - target)
                stats.sent += 1
            stats.loops += 1
            if not self.loop or stop.is_set():
                return stats
