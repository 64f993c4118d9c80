"""foxglove_node: the live graph in Foxglove, over the Foxglove WebSocket protocol (foxglove-sdk, the
package's optional `foxglove` extra), with no ROS install on the viewer's side.

Every topic of the graph (or a selection, topics that appear later included) is subscribed raw, as the
recorder does (snake_bag.ros.raw_topics), and served as a Foxglove channel with message encoding `cdr` and
its `ros2msg` schema, the same definition text the bags carry (snake_bag.core.msgdefs). The CDR bytes are
never deserialised; only /clock is read, to send Foxglove the sim time (its timeline follows it) and to
stamp the messages with it (0, the sim's start, for those taken before its first value when the graph has a
/clock publisher: a client's log times never jump from the epoch back to sim time; the wall clock, only in
a graph without /clock).

Latched topics (transient local: robot description, terrain markers, plan) reach a client that subscribes
late: the node subscribes once more as a late ROS subscriber would, and sends what DDS retained (each
publisher's last messages) to that client only.

A slow or stalled client never slows the graph, and what it misses is counted, per client: the node
tells which clients stopped reading from their TCP send queues (Linux /proc/net/tcp; a client's address
is matched to its SDK client id from the SDK's own subscribe log record) and stops sending to them (the
others still get every message: to each its own, by sink id), counting every message that client did not
get; when its queue drains, it gets messages again. Before the node notices (within STALL_CHECK_S), the
SDK's bounded per-client queue (`message_backlog_size`) drops that client's oldest messages (the SDK 0.30
does not count those for Python; it logs a throttled "outbox ... full" line). The node takes the
messages from DDS on its own schedule, keep-last, so it never back-pressures a publisher; what DDS
overwrote before the node took it (the node itself behind) is counted per topic from the publishers'
sequence numbers and logged with the other counts."""
from __future__ import annotations

from snake_ros import shutdown

# First, before the imports below (rclpy, PyBullet: seconds): run as the node itself (its console script,
# `ros2 run`), a Ctrl-C or SIGTERM during them sets the stop flag, and the node exits 0 before it starts.
shutdown.install_if_entry(__name__, "foxglove_node")

import argparse
import collections
import queue
import sys
import time
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from snake_bag import BagError
from snake_bag.core import qos as qos_io
from snake_bag.core.msgdefs import full_definition
from snake_bag.core.select import TopicFilter
from snake_bag.ros.raw_topics import RawTopic, RawTopics, take_all
from snake_bag.ros.ros_types import check_parameters, parameter_values
from snake_config.loader import ros_parameters
from snake_ros import node_runner
from snake_bag.ros.foxglove_clients import FoxgloveError, _ClientAddresses, _Listener, import_foxglove, unsent_bytes


NAME = "foxglove_node"
CLOCK = "/clock"
STALL_CHECK_S = 1.0     # s between looks at the clients' TCP send queues
STALL_BYTES = 32768     # a send queue at least this full and not shrinking: the client stopped reading
REPLAY_WINDOW_S = 3.0   # how long a late client's extra reader of a latched topic waits for the retained messages
# Ranges of the numeric parameters (their defaults and descriptions are in config/foxglove.yaml).
_INT_RANGES = {"port": (0, 65535), "subscription_depth": (1, 10000), "message_backlog_size": (1, 1_000_000)}
_FLOAT_RANGES = {"discovery_period": (0.05, 60.0), "drain_period": (0.001, 1.0), "stats_period": (0.0, 3600.0)}
_ARRAYS = {"topics": "serve only these topics (plus regex matches); empty = all"}


def node_defaults() -> dict[str, Any]:
    """The ros__parameters of foxglove_node in config/foxglove.yaml."""
    return ros_parameters("foxglove.yaml", NAME)   # checked against config/schemas/foxglove.schema.json


class FoxgloveNode(Node):
    """Raw subscriptions to the graph's topics, each served as a Foxglove channel (cdr, ros2msg)."""

    def __init__(self, foxglove, parameter_overrides: list[Parameter] | None = None):
        super().__init__(NAME, parameter_overrides=parameter_overrides or [])
        self.fox = foxglove
        p = self._declare_parameters()
        self.params = p
        self.filter = TopicFilter(topics=p["topics"], regex=p["regex"], exclude=p["exclude"],
                                  exclude_regex=p["exclude_regex"], include_hidden=p["include_hidden"])
        self.addresses = _ClientAddresses()
        self.addresses.install(foxglove)
        self.listener = _Listener(self.addresses)
        self.fx = foxglove.Context()         # this node's channels and server only
        self.channels: dict[int, RawTopic] = {}   # Foxglove channel id -> topic
        self.forwarded: collections.Counter[str] = collections.Counter()
        self.lost: collections.Counter[str] = collections.Counter()   # overwritten in DDS before a drain
        self.replayed = 0
        self.late: list[tuple[float, int, RawTopic, Any, int]] = []   # latched replays under way
        self.sim_ns: int | None = None
        self.clock_pending = False   # a /clock publisher is on the graph, its first value not taken yet
        self.started = time.monotonic()
        self.unsent: dict[str, int] = {}        # client -> bytes unsent at the last look
        self.stalled: dict[str, int] = {}       # client -> bytes unsent, for clients not reading (at the last look)
        self.stalled_ever: set[str] = set()
        self.paused: set[int] = set()           # client ids the node does not send to (they stopped reading)
        self.dropped: collections.Counter[int] = collections.Counter()   # client id -> messages it did not get
        try:
            self.server = foxglove.start_server(
                name="snake_atomic", host=p["host"], port=int(p["port"]), context=self.fx,
                capabilities=[foxglove.Capability.Time], server_listener=self.listener,
                supported_encodings=["cdr"], message_backlog_size=int(p["message_backlog_size"]))
        except Exception as exc:   # noqa: BLE001 - the SDK raises RuntimeError / OSError kinds; say it in one line
            raise FoxgloveError(f"cannot serve on {p['host']}:{p['port']}: {exc}") from None
        self.url = f"ws://{p['host']}:{self.server.port}"
        self.raw = RawTopics(self, self.filter, depth=self._depth, accept=self._advertise)
        self.get_logger().info(f"serving the graph on {self.url} (Foxglove: Open connection > Foxglove WebSocket)")
        self.discover()
        self.create_timer(float(p["discovery_period"]), self.discover)
        self.create_timer(float(p["drain_period"]), self.drain)
        self.create_timer(STALL_CHECK_S, self.check_clients)
        if float(p["stats_period"]) > 0:
            self.create_timer(float(p["stats_period"]), lambda: self.get_logger().info(self.summary()))

    # --- parameters -----------------------------------------------------------------------------------
    def _declare_parameters(self) -> dict[str, Any]:
        defaults = node_defaults()
        for key, value in defaults.items():
            d = ParameterDescriptor(description=f"see config/foxglove.yaml ({key})", read_only=True)
            if key in _INT_RANGES:
                lo, hi = _INT_RANGES[key]
                d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
            elif key in _FLOAT_RANGES:
                lo, hi = _FLOAT_RANGES[key]
                d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
            self.declare_parameter(key, value, d)
        for key, text in _ARRAYS.items():
            self.declare_parameter(key, Parameter.Type.STRING_ARRAY, ParameterDescriptor(description=text, read_only=True))
        values = parameter_values(self, list(defaults) + list(_ARRAYS))
        check_parameters(self, "foxglove.yaml", NAME, values)
        return values

    # --- topics and channels --------------------------------------------------------------------------
    def _depth(self, topic: RawTopic) -> int:
        # /clock: only its newest value matters; every other topic (latched ones too: /rosout, plan updates)
        # a short queue that absorbs the bursts between two drains.
        return 1 if topic.name == CLOCK else int(self.params["subscription_depth"])

    def _advertise(self, topic: RawTopic) -> None:
        """A new topic's channel: cdr messages, its full ros2msg definition (BagError skips the topic)."""
        schema = self.fox.Schema(name=topic.type, encoding="ros2msg", data=full_definition(topic.type).encode("utf-8"))
        channel = self.fox.Channel(topic.name, schema=schema, message_encoding="cdr", context=self.fx,
                                   metadata={"offered_qos_profiles": qos_io.dump(topic.offered)})
        topic.extra["channel"] = channel
        self.channels[channel.id()] = topic

    def discover(self) -> None:
        """Serve every topic newly seen on the graph, logging each one."""
        for topic in self.raw.discover():
            self.get_logger().info(f"serving {topic.name} [{topic.type}] ({qos_io.summary(topic.offered)}"
                                   f"{', latched' if topic.latched else ''})")

    # --- messages -------------------------------------------------------------------------------------
    def drain(self) -> int:
        """Forward every waiting message to the subscribed clients; then the latched ones to new subscribers."""
        batch = self.raw.take()
        # (asked once a batch, and only until the first /clock value: a graph query per message would cost)
        self.clock_pending = self.sim_ns is None and self.count_publishers(CLOCK) > 0
        for received, topic, data, info in batch:
            if topic.name == CLOCK:
                self._on_clock(data)
            self._send(topic, data, self._stamp(received))
            self.forwarded[topic.name] += 1
            self._count_lost(topic, info.get("publication_sequence_number"))
        self._replay()
        return len(batch)

    def _send(self, topic: RawTopic, data: bytes, stamp: int) -> None:
        """To every subscribed client (one call), or, while some stopped reading, to each of the others by
        its sink id, counting a drop for each paused one."""
        channel = topic.extra["channel"]
        if not self.paused:
            channel.log(data, log_time=stamp)
            return
        for client_id in self.listener.subscribers(channel.id()):
            if client_id in self.paused:
                self.dropped[client_id] += 1
            else:
                channel.log(data, log_time=stamp, sink_id=client_id)

    def _replay(self) -> None:
        """Latched topics to a client that subscribed late, sent to that client only (sink_id).

        For each such subscription the node subscribes once more, as a late ROS subscriber: DDS delivers
        every publisher's retained messages (e.g. the terrain markers, published once), which are forwarded
        if they were published before the client subscribed (later ones reach it through the node's main
        subscription); after `replay_window` s the extra reader goes."""
        while True:
            try:
                client_id, channel_id, since_ns = self.listener.replays.get_nowait()
            except queue.Empty:
                break
            topic = self.channels.get(channel_id)
            if topic is not None and topic.latched:
                # Deep enough for the retained messages of every publisher of the topic (a sim node and a bag replay, say).
                sub = self.raw.late_subscription(topic, int(self.params["subscription_depth"]))
                self.late.append((time.monotonic() + REPLAY_WINDOW_S, client_id, topic, sub, since_ns))
        keep = []
        for deadline, client_id, topic, sub, since_ns in self.late:
            for received, data, info in take_all(sub):
                if (info.get("source_timestamp") or received) <= since_ns:
                    stamp = self._stamp(received)
                    topic.extra["channel"].log(data, log_time=stamp, sink_id=client_id)
                    self.replayed += 1
            if time.monotonic() < deadline:
                keep.append((deadline, client_id, topic, sub, since_ns))
            else:
                self.raw.drop(sub)
        self.late = keep

    def check_clients(self) -> None:
        """Which clients stopped reading: a send queue of at least STALL_BYTES that did not shrink since the
        last look (a reading client's queue empties within milliseconds on localhost). The node stops
        sending to them and counts what they miss; once their queue shrinks, it sends to them again."""
        now = unsent_bytes(self.server.port)
        stalled = {c: n for c, n in now.items() if n >= STALL_BYTES and n >= self.unsent.get(c, -1) > 0}
        for client in stalled.keys() - self.stalled.keys():
            self.get_logger().warning(f"client {client} is not reading ({stalled[client]} bytes unsent): the node "
                                      "stops sending to it and counts what it misses; the others get everything")
        paused = self.listener.ids_at(set(stalled))
        for client_id in self.paused - paused:
            self.get_logger().info(f"client {self.listener.name(client_id)} reads again: sending to it again "
                                   f"({self.dropped[client_id]} messages dropped for it so far)")
        self.stalled_ever |= stalled.keys()
        self.unsent, self.stalled, self.paused = now, stalled, paused

    def _count_lost(self, topic: RawTopic, sequence: int | None) -> None:
        """Messages DDS overwrote (keep-last) before the node took them: gaps in the publisher's sequence
        numbers, on topics with one publisher (several publishers' numbers interleave)."""
        if sequence is None or len(topic.offered) != 1 or topic.name == CLOCK:   # /clock: only the newest matters
            return
        last = topic.extra.get("sequence")
        if last is not None and sequence > last + 1:
            self.lost[topic.name] += sequence - last - 1
        topic.extra["sequence"] = sequence

    def _stamp(self, received: int) -> int:
        """A message's log time: the sim time; before its first value, 0 in a graph with a /clock publisher
        (under load the sim's first joint states came before its first /clock was taken, stamped with the
        epoch, and the next ones with sim time: a client's timeline went back), else the reception time."""
        if self.sim_ns is not None:
            return self.sim_ns
        return 0 if self.clock_pending else received

    def _on_clock(self, data: bytes) -> None:
        clock = deserialize_message(data, Clock).clock
        self.sim_ns = int(clock.sec) * 1_000_000_000 + int(clock.nanosec)
        self.server.broadcast_time(self.sim_ns)

    def stats(self) -> dict[str, Any]:
        """Counters of the bridge (channels, clients, forwarded, lost, stalled, dropped) as a dict."""
        return {"url": self.url, "channels": len(self.channels), "clients": self.listener.clients(),
                "clients_ever": self.listener.connected_ever, "forwarded": sum(self.forwarded.values()),
                "forwarded_per_topic": dict(self.forwarded), "latched_replayed": self.replayed,
                "lost_before_forwarding": dict(self.lost), "stalled_clients": dict(self.stalled),
                "dropped_per_client": {self.listener.name(c): n for c, n in self.dropped.items()},
                "stalled_clients_ever": sorted(self.stalled_ever), "uptime_s": round(time.monotonic() - self.started, 1)}

    def summary(self) -> str:
        """stats() as one log line."""
        s = self.stats()
        lost = ", ".join(f"{t} {n}" for t, n in s["lost_before_forwarding"].items()) or "none"
        stalled = ", ".join(s["stalled_clients_ever"]) or "none"
        dropped = ", ".join(f"{c} {n}" for c, n in s["dropped_per_client"].items()) or "none"
        return (f"{s['url']}: {s['channels']} channels, {s['clients']} clients subscribed ({s['clients_ever']} ever), "
                f"{s['forwarded']} messages forwarded, {s['latched_replayed']} latched replayed to late subscribers, "
                f"lost before forwarding (node behind DDS): {lost}; clients that stopped reading: {stalled}; "
                f"messages dropped per client (not sent while it did not read): {dropped}")

    def close(self) -> None:
        """Stop the WebSocket server, destroy the raw subscriptions and write the counts to stderr."""
        try:
            self.server.stop()
        except Exception:   # noqa: BLE001 - stopping twice or after a failed start: nothing left to stop
            pass
        self.raw.destroy()
        self.addresses.remove()
        # After Ctrl-C the context is shut down and /rosout is gone: report on stderr.
        sys.stderr.write(f"{NAME}: {self.summary()}\n")


def serve(args: list[str] | None = None, parameter_overrides: list[Parameter] | None = None) -> int:
    """Run the node until Ctrl-C / SIGTERM; FoxgloveError (missing extra, port in use, a bad parameter or ROS
    argument) in one line, the extra checked before any ROS work. Its own process: a signal ends it within
    shutdown.STOP_BOUND_S whatever the SDK or DDS does (shutdown.exit_within)."""
    foxglove = import_foxglove()

    def make() -> FoxgloveNode:
        try:
            return FoxgloveNode(foxglove, parameter_overrides)
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            raise FoxgloveError(f"bad parameter: {exc}") from None
    return node_runner.run_node(make, NAME, args, wind_down=FoxgloveNode.close, reraise=(FoxgloveError,), params=False)


def command_parser() -> argparse.ArgumentParser:
    """foxglove_node's command line: --host, --port and --ros-args."""
    parser = argparse.ArgumentParser(prog=NAME, description="serve the graph's topics to Foxglove on ws://HOST:PORT "
                                     "(the foxglove extra; defaults in config/foxglove.yaml)")
    parser.add_argument("--host", default=None, help="interface to listen on (default 127.0.0.1: this machine only)")
    parser.add_argument("--port", type=int, default=None, help="TCP port (default 8765; 0 = any free port, logged)")
    node_runner.add_node_options(parser, params=False)
    return parser


def main(args: list[str] | None = None) -> int:
    """`foxglove_node [--host H] [--port P] [--ros-args ...]` (its console script, `ros2 run`): serve until
    Ctrl-C; a bad --port, the missing extra or a busy port in one line (exit 2). --host and --port are
    parameters after the user's --ros-args (they win)."""
    options = command_parser().parse_args((sys.argv if args is None else list(args))[1:])
    extra = [a for a in options.ros_args if a != "--ros-args"]
    extra += [word for key in ("host", "port") if getattr(options, key) is not None
              for word in ("-p", f"{key}:={getattr(options, key)}")]
    try:
        if options.port is not None and not 0 <= options.port <= 65535:
            raise FoxgloveError(f"--port {options.port}: expected 0..65535")
        return serve([NAME] + (["--ros-args", *extra] if extra else []))
    except (FoxgloveError, BagError) as exc:
        return node_runner.startup_error(NAME, exc)


__all__ = ["FoxgloveNode", "FoxgloveError", "main", "serve", "import_foxglove"]


if __name__ == "__main__":   # `python -m snake_bag.ros.foxglove_node`: what `ros2 run snake_atomic foxglove_node` starts
    sys.exit(main())
