"""replay_node: republishes a bag's serialized messages with their recorded timing (scaled by `rate`), on
one publisher per topic with the recorded QoS (latched topics transient local). A bag recorded before the
terrain markers got their own topic plays its terrain on /snake/terrain_markers (snake_bag.core.markers).
A recorded /clock is played like any topic, so nodes with use_sim_time follow the bag; `clock` > 0
publishes /clock from the bag time instead when the bag has none."""
from __future__ import annotations

import sys

from snake_ros import shutdown

# First, before the imports below (rclpy, PyBullet: seconds): run as the node itself (its console script,
# `ros2 run`), a Ctrl-C or SIGTERM during them sets the stop flag, and the node exits 0 before it starts.
shutdown.install_if_entry(__name__, "replay_node")

import faulthandler
import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from snake_bag import BagError
from snake_bag.core.player import Player, PlayStats
from snake_bag.core.reader import BagReader
from snake_bag.core.select import TopicFilter
from snake_bag.ros.ros_types import declare_parameters, message_class, replay_profile
from snake_ros import node_runner

NAME = "replay_node"
_ARRAYS = {"topics": "play only these topics; empty = all", "exclude": "topics not to play"}


class ReplayNode(Node):
    """Creates one publisher per played topic, then plays the bag in a worker thread."""

    def __init__(self, parameter_overrides: list[Parameter] | None = None):
        super().__init__(NAME, parameter_overrides=parameter_overrides or [])
        p = declare_parameters(self, NAME, _ARRAYS)
        if not p["bag"]:
            raise BagError("no bag given (parameter bag)")
        self.reader = BagReader(p["bag"])
        chosen = TopicFilter(topics=p["topics"], exclude=p["exclude"], include_hidden=True)
        topics = [t for t in self.reader.topics if chosen(t) and self.reader.topics[t].count]
        unknown = [t for t in p["topics"] if t and t not in self.reader.topics]
        if unknown:
            raise BagError(f"topic(s) not in the bag: {', '.join(unknown)}")
        clock_hz = float(p["clock"]) if "/clock" not in topics else 0.0
        self.player = Player(self.reader, topics, rate=float(p["rate"]), start_offset=float(p["start_offset"]),
                             loop=bool(p["loop"]), clock_hz=clock_hz)
        self.publishers_by_topic: dict[str, Publisher] = {}
        for t, source in {**{t: t for t in topics}, **self.player.added}.items():
            info = self.reader.topics[source]
            qos = replay_profile(info.qos, int(p["default_depth"]))
            self.publishers_by_topic[t] = self.create_publisher(message_class(info.type), t, qos)
        self.clock_publisher = self.create_publisher(Clock, "/clock", QoSProfile(depth=1)) if clock_hz else None
        self.delay = float(p["delay"])
        self.wait_for_subscribers = bool(p["wait_for_subscribers"])
        self.stop = threading.Event()
        self.stats = PlayStats()
        self.done = threading.Event()
        self.error = ""
        self.get_logger().info(f"playing {len(topics)} topics, {sum(self.reader.topics[t].count for t in topics)} "
                               f"messages from {p['bag']} at rate {p['rate']}")
        self.worker = threading.Thread(target=self._play, daemon=True)
        self.worker.start()

    def _publish(self, topic: str, data: bytes) -> None:
        self.publishers_by_topic[topic].publish(data)

    def _publish_clock(self, bag_ns: int) -> None:
        self.clock_publisher.publish(Clock(clock=Time(sec=bag_ns // 1_000_000_000, nanosec=bag_ns % 1_000_000_000)))

    def _wait_for_subscribers(self) -> None:
        """Up to `delay` s until every non-latched topic has a matched subscriber (latched ones serve late joiners)."""
        deadline = time.monotonic() + self.delay
        waiting = [pub for t, pub in self.publishers_by_topic.items() if t not in self.player.latched]
        while time.monotonic() < deadline and not self.stop.is_set():
            if all(pub.get_subscription_count() > 0 for pub in waiting):
                self.stop.wait(0.2)     # the other side's matching completes too
                return
            self.stop.wait(0.02)

    def _play(self) -> None:
        try:
            if self.wait_for_subscribers:
                self._wait_for_subscribers()
            elif not self.stop.wait(self.delay):   # let subscribers discover the new publishers first
                pass
            if not self.stop.is_set():
                self.stats = self.player.run(self._publish, self.stop, self._publish_clock)
        except Exception as exc:   # noqa: BLE001 - reported by main() as a failed playback, not lost in a thread
            self.error = f"playback failed: {type(exc).__name__}: {exc}"
        finally:
            self.done.set()

    def report(self) -> dict:
        """Log and return the playback's summary (sent, send-error percentiles)."""
        s = self.stats.summary()
        self.get_logger().info(f"played {s['sent']} messages; send error median {s['median_ms']:.3f} ms, "
                               f"p95 {s['p95_ms']:.3f} ms")
        return s

    def close(self) -> None:
        """Stop the playback thread (waits up to 5 s) and close the bag."""
        self.stop.set()
        self.worker.join(timeout=5)
        self.reader.close()


def play(args: list[str] | None = None, parameter_overrides: list[Parameter] | None = None) -> dict:
    """Play the bag until its end (or Ctrl-C, SIGTERM); returns the playback summary (BagError: why it could not).
    A signal ends it within shutdown.STOP_BOUND_S whatever DDS does, as every other node (shutdown.exit_within)."""
    shutdown.exit_within(shutdown.STOP_BOUND_S, NAME)
    faulthandler.enable(all_threads=True)   # a crash inside a C library leaves every thread's stack in the log
    try:
        node_runner.init(node_runner.command_line(NAME, args, params=False))   # valid until the report is logged
    except node_runner.StartupError as exc:
        raise BagError(str(exc)) from None
    node = None
    summary: dict = {}
    try:
        if not shutdown.requested():   # a signal during the imports or rclpy's start: nothing is played
            try:
                node = ReplayNode(parameter_overrides)
            except node_runner.StartupError as exc:   # an unknown parameter or a bad value: one line, exit 2
                raise BagError(str(exc)) from None
            node_runner.spin(node, until=node.done.is_set)   # the bag's end, or SIGINT / SIGTERM
    finally:
        if node is not None:
            node.close()
            summary = node.report()
            error = node.error
            node.destroy_node()
        rclpy.try_shutdown()
    if node is not None and error:
        raise BagError(error)
    return summary


def main(args: list[str] | None = None) -> int:
    """`replay_node [--ros-args -p bag:=DIR ...]` (its console script, `ros2 run`): play the bag; 2 with one
    line when it cannot."""
    try:
        play(args)
    except BagError as exc:
        return node_runner.startup_error(NAME, exc)
    return 0


if __name__ == "__main__":   # `python -m snake_bag.ros.replay_node`: what `ros2 run snake_atomic replay_node` starts
    sys.exit(main())
