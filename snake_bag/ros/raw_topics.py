"""Raw subscriptions to every topic of the graph, topics that appear later included: the part that the
recorder and the Foxglove bridge share (one place for how a topic is found, typed and subscribed).

The subscriptions live on a helper node that is never spun: the owner drains them in batches (rclpy's
take), which costs far less CPU per message than one executor callback each. Each topic is subscribed so
that every publisher's offer matches: reliable / transient local only if all publishers offer it (a late
subscriber still gets the latched messages)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from snake_bag import BagError
from snake_bag.core import qos as qos_io
from snake_bag.ros.ros_types import message_class, profile_to_dict
from snake_bag.core.select import TopicFilter


@dataclass
class RawTopic:
    """One subscribed topic: its type, the QoS its publishers offered (rosbag2 v9 dicts), the subscription."""

    name: str
    type: str
    offered: list[dict[str, Any]]
    type_hash: str
    subscription: Any = None
    latched: bool = False
    extra: dict[str, Any] = field(default_factory=dict)   # the owner's per-topic state


def subscription_qos(offered: list[dict[str, Any]], depth: int) -> QoSProfile:
    """Keep-last `depth`; reliable / transient local only when every publisher offers it."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(1, int(depth)),
                      reliability=ReliabilityPolicy.RELIABLE if qos_io.is_reliable(offered) else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if qos_io.is_latched(offered) else DurabilityPolicy.VOLATILE)


class RawTopics:
    """Finds the graph's topics (through `owner`'s graph view) and subscribes raw to the selected ones.

    accept(topic) is called before subscribing; raising BagError there skips the topic for good (logged).
    depth(topic) gives the keep-last depth of a topic's subscription."""

    def __init__(self, owner: Node, topic_filter: TopicFilter, depth: Callable[[RawTopic], int],
                 accept: Callable[[RawTopic], None] | None = None):
        self.owner, self.filter, self.depth, self.accept = owner, topic_filter, depth, accept
        self.io = rclpy.create_node(self.io_name(owner.get_name()), context=owner.context)
        self.topics: dict[str, RawTopic] = {}
        self.skipped: set[str] = set()

    @staticmethod
    def io_name(owner: str) -> str:
        """The name of the helper node that holds the subscriptions of node `owner` (seen in the graph)."""
        return f"{owner}_io"

    def discover(self) -> list[RawTopic]:
        """Subscribe to selected topics that have publishers and are not subscribed yet; the new ones."""
        new = []
        for name, types in self.owner.get_topic_names_and_types():
            if name in self.topics or name in self.skipped or not self.filter(name):
                continue
            infos = self.owner.get_publishers_info_by_topic(name)
            if not infos:
                continue          # a subscriber-only topic: nothing to take (yet)
            topic = RawTopic(name=name, type=types[0], offered=[profile_to_dict(i.qos_profile) for i in infos],
                             type_hash=str(infos[0].topic_type_hash))
            topic.latched = qos_io.is_latched(topic.offered)
            try:
                cls = message_class(topic.type)
                if self.accept is not None:
                    self.accept(topic)
            except BagError as exc:
                self.owner.get_logger().warning(f"skipping {name}: {exc}")
                self.skipped.add(name)
                continue
            topic.subscription = self.io.create_subscription(cls, name, _never_called,
                                                             subscription_qos(topic.offered, self.depth(topic)), raw=True)
            self.topics[name] = topic
            new.append(topic)
        return new

    def take(self) -> list[tuple[int, RawTopic, bytes, dict[str, Any]]]:
        """Every message waiting, as (received ns on the system clock, topic, CDR bytes, info), in reception order."""
        batch = [(received, topic, data, info) for topic in self.topics.values()
                 for received, data, info in take_all(topic.subscription)]
        batch.sort(key=lambda m: m[0])
        return batch

    def late_subscription(self, topic: RawTopic, depth: int):
        """One more raw subscription to a topic, as a late subscriber: a latched topic delivers each
        publisher's retained messages to it (drain it with take_all, destroy it with drop)."""
        return self.io.create_subscription(topic.subscription.msg_type, topic.name, _never_called,
                                           subscription_qos(topic.offered, depth), raw=True)

    def drop(self, subscription) -> None:
        """Destroy one raw subscription."""
        self.io.destroy_subscription(subscription)

    def destroy(self) -> None:
        """Destroy the node that holds the raw subscriptions."""
        self.io.destroy_node()


def take_all(subscription) -> list[tuple[int, bytes, dict[str, Any]]]:
    """The messages waiting on a raw subscription: (received ns, CDR bytes, info)."""
    out = []
    with subscription.handle:
        while True:
            taken = subscription.handle.take_message(subscription.msg_type, True)
            if taken is None:
                return out
            data, info = taken
            out.append((info.get("received_timestamp") or time.time_ns(), data, info))


def _never_called(_data: bytes) -> None:
    """The io node is never spun; its subscriptions are drained by RawTopics.take."""
