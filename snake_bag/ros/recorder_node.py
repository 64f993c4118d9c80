"""recorder_node: records every topic of the graph (or a selection) into a rosbag2/MCAP bag, without
deserialising (raw subscriptions), discovering topics that appear later.

Timestamps, as rosbag2 does: log_time is the DDS reception time and publish_time the publisher's source
timestamp, both on the system clock (ns since the epoch); the simulated time is in the bag as the recorded
/clock topic. The raw subscriptions live on a helper node that is never spun: a timer drains them in
batches (rclpy's take), which costs far less CPU per message than one executor callback each and keeps
the recorder's load on the simulator small."""
from __future__ import annotations

from snake_ros import shutdown

# First, before the imports below (rclpy, PyBullet: seconds): run as the node itself (its console script,
# `ros2 run`), a Ctrl-C or SIGTERM during them sets the stop flag, and the node exits 0 before it starts.
shutdown.install_if_entry(__name__, "recorder_node")

import sys
from datetime import datetime, timezone
from pathlib import Path

from rclpy.node import Node
from rclpy.parameter import Parameter

from snake_bag.core import qos as qos_io
from snake_bag.core.select import TopicFilter
from snake_bag.core.writer import BagWriter
from snake_bag.ros.raw_topics import RawTopic, RawTopics
from snake_bag.ros.ros_types import declare_parameters
from snake_bag import BagError
from snake_ros import node_runner

NAME = "recorder_node"
IO_NODE = RawTopics.io_name(NAME)   # the node that holds the recorder's subscriptions (a launcher waits for them)
_ARRAYS = {"topics": "record only these topics (plus regex matches); empty = all"}


def default_bag_folder() -> Path:
    """runs/bag_<UTC date_time>: where a recording goes when no folder is given."""
    return Path("runs") / f"bag_{datetime.now(timezone.utc):%Y%m%d_%H%M%S}"


class RecorderNode(Node):
    """Subscribes raw to each selected topic as it appears and appends the bytes to a BagWriter."""

    def __init__(self, parameter_overrides: list[Parameter] | None = None):
        super().__init__(NAME, parameter_overrides=parameter_overrides or [])
        p = declare_parameters(self, NAME, _ARRAYS)
        self.filter = TopicFilter(topics=p["topics"], regex=p["regex"], exclude=p["exclude"],
                                  exclude_regex=p["exclude_regex"], include_hidden=p["include_hidden"])
        folder = Path(p["bag"]) if p["bag"] else default_bag_folder()
        self.depth = int(p["subscription_depth"])
        self.writer = BagWriter(folder, chunk_size=int(p["chunk_size"]), flush_interval=float(p["flush_interval"]),
                                max_file_size=int(p["max_bag_size"]), max_file_duration=float(p["max_bag_duration"]),
                                custom_data={"recorder": "snake_atomic recorder_node",
                                             "log_time": "DDS reception time, system clock (ns since epoch)",
                                             "publish_time": "publisher source timestamp, system clock"})
        self.bag = folder
        # Raw subscriptions on a node that no executor spins, drained by self.drain (see the module docstring).
        self.raw = RawTopics(self, self.filter, depth=lambda _topic: self.depth, accept=self._add_topic)
        self.get_logger().info(f"recording to {folder}")
        self.discover()
        self.create_timer(float(p["discovery_period"]), self.discover)
        self.create_timer(min(0.1, float(p["flush_interval"]) / 2), self.writer.poll)
        self.create_timer(float(p["drain_period"]), self.drain)

    def _add_topic(self, topic: RawTopic) -> None:
        """A new topic's entry in the bag (BagError skips the topic)."""
        self.writer.add_topic(topic.name, topic.type, topic.offered, topic.type_hash)

    def discover(self) -> None:
        """Subscribe to selected topics that have publishers and are not recorded yet."""
        for topic in self.raw.discover():
            self.get_logger().info(f"recording {topic.name} [{topic.type}] ({qos_io.summary(topic.offered)})")

    def drain(self) -> int:
        """Take every message waiting on the subscriptions and write them in reception order."""
        batch = self.raw.take()
        for received, topic, data, info in batch:
            self.writer.write(topic.name, data, received, info.get("source_timestamp") or received,
                              info.get("publication_sequence_number"))
        return len(batch)

    def close(self) -> None:
        """Finish the bag (summary, indexes, final metadata.yaml)."""
        try:
            self.drain()
        except Exception:   # noqa: BLE001 - after shutdown the subscriptions may be gone; keep what we have
            pass
        self.writer.close()
        self.raw.destroy()
        # After Ctrl-C the context is shut down and /rosout is gone: report on stderr.
        sys.stderr.write(f"recorder_node: bag {self.bag}: {self.writer.message_count} messages on "
                         f"{len(self.writer.topics)} topics\n")


def record(args: list[str] | None = None, parameter_overrides: list[Parameter] | None = None) -> int:
    """Record until Ctrl-C / SIGTERM (both finish the bag); 2 with one line when ROS refuses the arguments, a
    BagError for a bag that cannot be written. A signal ends it within shutdown.STOP_BOUND_S whatever DDS does
    (a bag left open: `snake bag recover`)."""
    return node_runner.run_node(lambda: RecorderNode(parameter_overrides), NAME, args, wind_down=RecorderNode.close,
                                reraise=(BagError,), params=False)


def main(args: list[str] | None = None) -> int:
    """`recorder_node [--ros-args ...]` (its console script, `ros2 run`): record; 2 with one line when it cannot."""
    try:
        return record(args)
    except BagError as exc:
        return node_runner.startup_error(NAME, exc)


if __name__ == "__main__":   # `python -m snake_bag.ros.recorder_node`: what `ros2 run snake_atomic recorder_node` starts
    sys.exit(main())
