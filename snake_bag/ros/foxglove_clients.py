"""The Foxglove clients of foxglove_node: which client subscribed to which channel (the SDK's listener
callbacks), each client's TCP address (matched to its SDK client id from the SDK's own subscribe log
record) and how many bytes its TCP send queue holds (Linux /proc/net/tcp), which tells a client that
stopped reading; and the SDK itself (import_foxglove: the optional extra, or one line saying how to install it)."""
from __future__ import annotations

import collections
import logging
import queue
import re
import threading
import time


def unsent_bytes(port: int) -> dict[str, int]:
    """Bytes the kernel still holds for each client of the server's TCP port (Linux /proc/net/tcp*: the
    tx_queue of the established connections), by the client's 'ip:port'; {} where /proc is not there.
    A client that stopped reading keeps a full send queue: the SDK's queue behind it fills and drops."""
    out: dict[str, int] = {}
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            with open(name, encoding="ascii") as handle:
                lines = handle.read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) < 5 or fields[3] != "01":          # 01: ESTABLISHED
                continue
            local, remote, queues = fields[1], fields[2], fields[4]
            if int(local.rsplit(":", 1)[1], 16) != port:
                continue
            ip_hex, port_hex = remote.rsplit(":", 1)
            if len(ip_hex) == 8:
                ip = ".".join(str(b) for b in reversed(bytes.fromhex(ip_hex)))
            else:
                ip = "[" + ip_hex + "]"
            out[f"{ip}:{int(port_hex, 16)}"] = int(queues.split(":")[0], 16)
    return out


_SUBSCRIBED = re.compile(r"Client (\S+) subscribed to channel (\d+)")


class _ClientAddresses(logging.Handler):
    """Reads the SDK's own debug record 'Client <ip:port> subscribed to channel <id> ...', logged (through
    Python logging) on the SDK thread that calls on_subscribe just after: the client's address, which the
    SDK's Client object does not carry."""

    LOGGER = "foxglove.websocket.connected_client"

    def __init__(self):
        super().__init__(level=logging.DEBUG)
        # By OS thread id, not threading.local: the SDK's threads are not Python's, and their Python thread
        # state (with its locals) is made anew each time they take the GIL.
        self.last: dict[int, tuple[str, int]] = {}

    def emit(self, record: logging.LogRecord) -> None:
        m = _SUBSCRIBED.match(record.getMessage())
        if m:
            self.last[threading.get_ident()] = (m.group(1), int(m.group(2)))

    def install(self, foxglove) -> None:
        """Before the server starts. The SDK's records reach Python logging once set_log_level is called
        (its first call counts); the others keep the root's level (WARNING: to stderr, as Python does)."""
        if not logging.getLogger().handlers:
            logging.basicConfig(level=logging.WARNING, format="foxglove-sdk %(levelname)s %(name)s: %(message)s")
        logger = logging.getLogger(self.LOGGER)
        logger.setLevel(logging.DEBUG)   # only this logger: its records are per connection, not per message
        logger.propagate = False
        logger.addHandler(self)
        foxglove.set_log_level(logging.DEBUG)

    def remove(self) -> None:
        logging.getLogger(self.LOGGER).removeHandler(self)

    def address_of(self, channel_id: int) -> str | None:
        """The address of the client whose subscription to `channel_id` this thread just logged."""
        address, channel = self.last.pop(threading.get_ident(), (None, None))
        return address if channel == channel_id else None


class _Listener:
    """The SDK's callbacks (its threads): which client subscribed to what, and its address; latched replays
    are queued for the node's own thread, which owns the latched messages."""

    def __init__(self, addresses: _ClientAddresses):
        self.lock = threading.Lock()
        self.subscriptions: dict[int, set[int]] = collections.defaultdict(set)
        self.addresses = addresses
        self.address: dict[int, str] = {}       # client id -> "ip:port" (kept after it leaves: its counts)
        self.replays: queue.SimpleQueue[tuple[int, int, int]] = queue.SimpleQueue()
        self.connected_ever = 0

    def on_subscribe(self, client, channel) -> None:
        address = self.addresses.address_of(channel.id)
        with self.lock:
            if client.id not in self.subscriptions:
                self.connected_ever += 1
            self.subscriptions[client.id].add(channel.id)
            if address is not None:
                self.address.setdefault(client.id, address)
        self.replays.put((client.id, channel.id, time.time_ns()))

    def on_unsubscribe(self, client, channel) -> None:
        with self.lock:
            channels = self.subscriptions.get(client.id)
            if channels is not None:
                channels.discard(channel.id)
                if not channels:
                    del self.subscriptions[client.id]

    def clients(self) -> int:
        with self.lock:
            return len(self.subscriptions)

    def subscribers(self, channel_id: int) -> list[int]:
        with self.lock:
            return [c for c, channels in self.subscriptions.items() if channel_id in channels]

    def ids_at(self, addresses: set[str]) -> set[int]:
        """The subscribed clients at these addresses."""
        with self.lock:
            return {c for c in self.subscriptions if self.address.get(c) in addresses}

    def name(self, client_id: int) -> str:
        with self.lock:
            return self.address.get(client_id, f"client {client_id}")


EXTRA_HINT = "pip install 'snake_atomic[foxglove]' (the foxglove-sdk package)"


class FoxgloveError(RuntimeError):
    """The extra is missing, or the server cannot start (address in use, bad host): one line says which."""


def import_foxglove():
    """The foxglove-sdk module, or FoxgloveError with the install line (another PyPI `foxglove` is no substitute)."""
    try:
        import foxglove
    except ImportError:
        raise FoxgloveError(f"the Foxglove live view needs the foxglove extra: {EXTRA_HINT}") from None
    if not hasattr(foxglove, "start_server") or not hasattr(foxglove, "Schema"):
        raise FoxgloveError(f"the installed `foxglove` module is not foxglove-sdk: {EXTRA_HINT}")
    return foxglove
