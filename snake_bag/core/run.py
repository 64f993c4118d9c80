"""A recorded run as the pictures need it, loaded from a bag: body centres over time (/snake/body_poses),
the terrain boxes (the latched cube markers on /snake/terrain_markers), the joint states and the atomic
actions with their time spans (/snake/action_status)."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from snake_bag import BagError
from snake_bag.core import markers
from snake_bag.core.reader import BagReader


POSES_TOPIC = "/snake/body_poses"
JOINTS_TOPIC = "/snake/joint_states"
STATUS_TOPIC = "/snake/action_status"
CUBE = 1          # visualization_msgs/Marker CUBE
DELETEALL = 3
BODY_RADIUS = 0.025


@dataclass
class Box:
    """A terrain rock as the markers describe it: centre, size, yaw about z."""

    x: float
    y: float
    z: float
    sx: float
    sy: float
    sz: float
    yaw: float

    def corners(self) -> np.ndarray:
        """The (4, 2) x-y corners of the rock's footprint, counter-clockwise."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [self.sx / 2, self.sy / 2]
        return local @ np.array([[c, s], [-s, c]]) + [self.x, self.y]


@dataclass
class Run:
    """What the pictures need from a bag."""

    times: np.ndarray                     # (n,) s since the first pose
    positions: np.ndarray                 # (n, bodies, 3)
    boxes: list[Box] = field(default_factory=list)
    joint_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_angles: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    actions: list["ActionSpan"] = field(default_factory=list)   # executed atomic actions, in order


@dataclass
class ActionSpan:
    """One executed atomic action on the run's time axis (s since the first pose)."""

    start: float
    end: float
    id: int
    name: str

    @staticmethod
    def sequence(ids: list[int], names: list[str], durations: list[float], start: float = 0.0) -> list["ActionSpan"]:
        """Back-to-back actions from `start` (an in-process run: nothing happens between actions)."""
        spans, t = [], start
        for i, name, d in zip(ids, names, durations):
            spans.append(ActionSpan(t, t + d, int(i), name))
            t += d
        return spans


def action_at(actions: list[ActionSpan], t: float) -> ActionSpan | None:
    """The action running at time t (None between actions: resting or planning)."""
    for a in actions:
        if a.start <= t < a.end or (a is actions[-1] and abs(t - a.end) < 1e-9):
            return a
    return None


def action_spans(events: list[dict[str, Any]], t0: float) -> list[ActionSpan]:
    """Executed actions from the executor's action_status events (started ... done, `stamp` in clock time):
    a started action without its done event (the run was stopped) lasts until the last event."""
    spans: list[ActionSpan] = []
    open_: dict[str, Any] | None = None
    last = t0
    for e in events:
        last = max(last, float(e.get("stamp", last)))
        if e.get("event") == "started":
            open_ = e
        elif e.get("event") == "done" and open_ is not None and open_.get("id") == e.get("id"):
            spans.append(ActionSpan(float(open_["stamp"]) - t0, float(e["stamp"]) - t0, int(e["id"]), str(e.get("name", ""))))
            open_ = None
    if open_ is not None:
        spans.append(ActionSpan(float(open_["stamp"]) - t0, last - t0, int(open_["id"]), str(open_.get("name", ""))))
    return spans


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def stamped(stamps: list[int], log_times: list[int]) -> tuple[list[int], list[int]]:
    """(times in ns, kept indices) of messages: their header stamps (sim time under /clock); a message
    stamped 0 (published before the first /clock) is dropped when the others carry stamps, and a bag
    without any stamps falls back to the recorder's log times. Mixing the two would put one message
    decades after the rest (log times are wall-clock)."""
    if any(stamps):
        keep = [i for i, ns in enumerate(stamps) if ns > 0]
        return [stamps[i] for i in keep], keep
    return list(log_times), list(range(len(log_times)))


def _yaw(q: Any) -> float:
    return float(np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z)))


def load_run(path: Path) -> Run:
    """Body poses, terrain boxes and joint angles of a bag (times from the message stamps, i.e. sim time)."""
    with BagReader(path) as reader:
        if POSES_TOPIC not in reader.topics or not reader.topics[POSES_TOPIC].count:
            raise BagError(f"{path}: no {POSES_TOPIC} messages to render")
        stamps, logs, frames = [], [], []
        for msg, pa in reader.decoded([POSES_TOPIC]):
            if not pa.poses:
                continue
            stamps.append(_stamp(pa.header))
            logs.append(msg.log_time)
            frames.append([[p.position.x, p.position.y, p.position.z] for p in pa.poses])
        stamps, keep = stamped(stamps, logs)
        frames = [frames[i] for i in keep]
        if not frames or len({len(f) for f in frames}) != 1:
            raise BagError(f"{path}: {POSES_TOPIC} messages are empty or change their number of bodies")
        boxes: dict[tuple[str, int], Box] = {}
        for _msg, array in markers.terrain_messages(reader):   # a pre-split bag's terrain too
            for m in array.markers:
                if m.action == DELETEALL:
                    boxes = {k: b for k, b in boxes.items() if k[0] != m.ns}
                elif m.type == CUBE:
                    p, s = m.pose.position, m.scale
                    if p.z + s.z / 2 <= 1e-6:
                        continue    # the ground slab (top at z = 0): the views draw the ground themselves
                    boxes[(m.ns, m.id)] = Box(p.x, p.y, p.z, s.x, s.y, s.z, _yaw(m.pose.orientation))
        jt, jl, ja = [], [], []
        if JOINTS_TOPIC in reader.topics:
            for msg, js in reader.decoded([JOINTS_TOPIC]):
                if len(js.position):
                    jt.append(_stamp(js.header))
                    jl.append(msg.log_time)
                    ja.append(list(js.position))
        jt, keep = stamped(jt, jl)
        ja = [ja[i] for i in keep]
        events = []
        if STATUS_TOPIC in reader.topics:
            for _msg, status in reader.decoded([STATUS_TOPIC]):
                try:
                    event = json.loads(status.data)
                except ValueError:
                    continue     # a foreign payload on the topic: not an action of this run
                if isinstance(event, dict) and event.get("event") in ("started", "done") and "stamp" in event:
                    events.append(event)
    order = np.argsort(stamps, kind="stable")
    t0 = stamps[order[0]]
    run = Run(times=(np.asarray(stamps)[order] - t0) / 1e9, positions=np.asarray(frames, dtype=float)[order],
              boxes=list(boxes.values()), actions=action_spans(events, t0 / 1e9))
    if ja and len({len(a) for a in ja}) == 1:
        run.joint_times = (np.asarray(jt) - t0) / 1e9
        run.joint_angles = np.asarray(ja, dtype=float)
    return run
