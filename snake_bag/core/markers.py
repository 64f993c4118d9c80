"""The marker topics of a bag, and the layout of bags recorded before the terrain got its own topic.

Since issue 14 the sim node publishes the terrain once on the latched `/snake/terrain_markers` (one
publisher) and the snake bodies on `/snake/markers`. Older bags carry both on `/snake/markers`, from two
latched publishers (namespace `terrain` once, `bodies` at the marker rate). `terrain_messages` finds the
terrain in either layout by content (the decoded marker namespaces), so render and replay treat an old bag
like a new one."""
from __future__ import annotations

from typing import Any, Iterator

from snake_bag.core.reader import BagMessage, BagReader

MARKERS_TOPIC = "/snake/markers"            # the snake bodies (and, in a pre-split bag, the terrain)
TERRAIN_TOPIC = "/snake/terrain_markers"    # the terrain, once, transient local
TERRAIN_NS = "terrain"


def is_pre_split(reader: BagReader) -> bool:
    """A bag recorded before the split: markers recorded, no terrain topic."""
    return MARKERS_TOPIC in reader.topics and TERRAIN_TOPIC not in reader.topics


def terrain_messages(reader: BagReader) -> Iterator[tuple[BagMessage, Any]]:
    """(message, decoded MarkerArray) of the bag's terrain: every `/snake/terrain_markers` message, or in a
    pre-split bag the `/snake/markers` messages whose markers are all of namespace `terrain`."""
    if TERRAIN_TOPIC in reader.topics:
        yield from reader.decoded([TERRAIN_TOPIC])
    elif MARKERS_TOPIC in reader.topics:
        for msg, array in reader.decoded([MARKERS_TOPIC]):
            if array.markers and all(m.ns == TERRAIN_NS for m in array.markers):
                yield msg, array
