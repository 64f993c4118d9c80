"""A probe ROS 2 participant: an rclpy node in its own context on a given DDS domain, spun in a background
thread, that records what it hears and calls services with a timeout. The tests and the benchmarks drive
graphs with it (here, in the package, so that neither imports the other)."""
from __future__ import annotations

import json
import os
import threading
import time
from collections import defaultdict
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


class Probe:
    """Subscribe, publish and call services on a graph started by a test (env from the ros_env fixture)."""

    def __init__(self, env: dict[str, str], name: str = "probe"):
        # Discovery settings are read from the environment when the participant is created.
        for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION"):
            os.environ[key] = env[key]
        os.environ.pop("ROS_LOCALHOST_ONLY", None)
        self.context = Context()
        # (not rclpy's signal handlers: the host process, a test run or a benchmark, keeps its own Ctrl-C)
        rclpy.init(context=self.context, domain_id=int(env["ROS_DOMAIN_ID"]), signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(name, namespace="snake", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages: dict[str, list[tuple[float, Any]]] = defaultdict(list)
        self.lock = threading.Lock()
        self._publishers: dict[str, Any] = {}
        self._subscriptions: dict[str, Any] = {}
        self._clients: dict[tuple[type, str], Any] = {}
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:   # shutdown races at teardown
                if not self.context.ok():
                    return
                raise

    def subscribe(self, topic: str, msg_type: type, qos) -> None:
        """Record every message on `topic` (with its arrival time)."""
        def record(msg: Any) -> None:
            with self.lock:
                self.messages[topic].append((time.monotonic(), msg))
        self._subscriptions[topic] = self.node.create_subscription(msg_type, topic, record, qos)

    def received(self, topic: str) -> list[Any]:
        """The messages heard on `topic` so far."""
        with self.lock:
            return [m for _, m in self.messages[topic]]

    def timed(self, topic: str) -> list[tuple[float, Any]]:
        """(arrival time.monotonic(), message) of each heard on `topic`."""
        with self.lock:
            return list(self.messages[topic])

    def statuses(self) -> list[dict[str, Any]]:
        """The action_status events heard, decoded."""
        return [json.loads(m.data) for m in self.received("action_status")]

    def publish(self, topic: str, msg: Any, qos) -> None:
        """Publish `msg` on `topic` (its publisher made on first use)."""
        if topic not in self._publishers:
            self._publishers[topic] = self.node.create_publisher(type(msg), topic, qos)
        self._publishers[topic].publish(msg)

    def wait_for_publisher(self, topic: str, timeout: float = 20.0) -> None:
        """Until a publisher is matched with this probe's subscription to `topic` (nothing it sends is missed)."""
        deadline = time.monotonic() + timeout
        while self._subscriptions[topic].get_publisher_count() == 0:
            if time.monotonic() > deadline:
                raise AssertionError(f"no publisher matched on {topic} after {timeout} s")
            time.sleep(0.05)

    def wait_for_subscriber(self, topic: str, timeout: float = 20.0) -> None:
        """Until this probe's publisher on `topic` has a subscriber (AssertionError after `timeout`)."""
        deadline = time.monotonic() + timeout
        while self._publishers[topic].get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise AssertionError(f"no subscriber on {topic} after {timeout} s")
            time.sleep(0.05)

    def call(self, service: str, srv_type: type, timeout: float = 20.0, request: Any = None,
             resend_after: float = 5.0) -> Any:
        """Call `service` once it is there; its answer (AssertionError after `timeout`). A request unanswered
        for `resend_after` s is sent again, and the first answer to any of them is returned: Fast DDS drops a
        response when the server has not matched the client's response reader within 100 ms ("failed to
        send response (timeout)", a warning on the server), which a just-created client on a loaded machine
        meets (60 s without an answer from a just-started sim_node, beside a CPU burner)."""
        client = self.node.create_client(srv_type, service)
        futures: list[Any] = []
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise AssertionError(f"service {service} not available after {timeout} s")
            deadline = time.monotonic() + timeout
            while True:
                futures.append(client.call_async(request or srv_type.Request()))
                resend = min(deadline, time.monotonic() + resend_after)
                while time.monotonic() < resend:
                    done = next((f for f in futures if f.done()), None)
                    if done is not None:
                        return done.result()
                    time.sleep(0.01)
                if time.monotonic() >= deadline:
                    raise AssertionError(f"service {service} did not answer in {timeout} s ({len(futures)} requests)")
        finally:
            for future in futures:
                if not future.done():
                    client.remove_pending_request(future)
            self.node.destroy_client(client)

    def client(self, srv_type: type, service: str) -> Any:
        """This probe's client of `service`, made once and kept (a kept client's matching with a restarted
        server completes once; a new one per call races it every time)."""
        key = (srv_type, service)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, service)
        return self._clients[key]

    def drop_client(self, srv_type: type, service: str) -> None:
        """Destroy the kept client of `service` (the next client() makes a new one)."""
        client = self._clients.pop((srv_type, service), None)
        if client is not None:
            self.node.destroy_client(client)

    def close(self) -> None:
        """Stop spinning, destroy the node and shut its context down."""
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
            self._thread.join(timeout=5)
