"""A minimal Foxglove WebSocket protocol client (the `websockets` package), as a viewer speaks it: the
subprotocol handshake, serverInfo / advertise (JSON), subscribe, and the binary Message Data (opcode 1:
subscription id u32, log time u64, payload) and Time (opcode 2: u64) frames. Used by the tests and the
benchmark (here, in the package, so that neither imports the other); it runs its own asyncio loop in a thread
so that blocking callers can drive it. `websockets` is the test extra's (imported when a client is made)."""
from __future__ import annotations

import asyncio
import json
import socket
import struct
import threading
import time
from typing import Any

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]   # foxglove-sdk 0.30 picks the first


class FoxgloveClient:
    """One viewer's connection to a Foxglove WebSocket server: the channels it advertises, what it sends."""

    def __init__(self, url: str, connect_timeout: float = 20.0, small_buffer: bool = False):
        import websockets

        self.url, self.websockets, self.small_buffer = url, websockets, small_buffer
        self.lock = threading.Lock()
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}          # channel id -> advertised channel
        self.subscriptions: dict[int, int] = {}                # subscription id -> channel id
        self.messages: list[tuple[float, str, int, bytes]] = []   # (arrival, topic, log time, payload)
        self.times: list[int] = []
        self.subprotocol: str | None = None
        self.loop = asyncio.new_event_loop()
        self.ws = None
        self.error: BaseException | None = None
        self.closed = threading.Event()
        self.stalled = False
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self._call(self._connect(), connect_timeout)
        deadline = time.monotonic() + connect_timeout   # the server's first message: serverInfo
        while self.server_info is None and time.monotonic() < deadline and not self.closed.is_set():
            time.sleep(0.01)
        if self.server_info is None:
            self.close()
            raise ConnectionError(f"{url}: no serverInfo from the server")

    # --- the loop thread ------------------------------------------------------------------------------
    def _call(self, coro, timeout: float):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    async def _connect(self) -> None:
        sock = None
        if self.small_buffer:   # a small receive window (set before connecting): a stall fills the server's queue soon
            host, port = self.url.split("//", 1)[1].rstrip("/").rsplit(":", 1)
            sock = socket.socket()
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.setblocking(False)
            await self.loop.sock_connect(sock, (host, int(port)))
        self.ws = await self.websockets.connect(self.url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=15,
                                                sock=sock)
        self.subprotocol = self.ws.subprotocol
        self.reader = self.loop.create_task(self._read())

    async def _read(self) -> None:
        try:
            async for frame in self.ws:
                self._on_frame(frame)
        except Exception as exc:   # noqa: BLE001 - the test looks at it
            self.error = exc
        finally:
            self.closed.set()

    def _on_frame(self, frame) -> None:
        with self.lock:
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    self.server_info = msg
                elif msg["op"] == "advertise":
                    for ch in msg["channels"]:
                        self.channels[ch["id"]] = ch
                elif msg["op"] == "unadvertise":
                    for cid in msg["channelIds"]:
                        self.channels.pop(cid, None)
                return
            op = frame[0]
            if op == 1:
                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                channel = self.channels.get(self.subscriptions.get(sub_id, -1), {})
                self.messages.append((time.monotonic(), channel.get("topic", "?"), log_time, bytes(frame[13:])))
            elif op == 2:
                self.times.append(struct.unpack_from("<Q", frame, 1)[0])

    # --- the caller's side ------------------------------------------------------------------------------
    def topics(self) -> dict[str, dict[str, Any]]:
        """The advertised channels by topic."""
        with self.lock:
            return {ch["topic"]: ch for ch in self.channels.values()}

    def subscribe(self, *topics: str) -> None:
        """Subscribe to advertised topics."""
        subs = []
        with self.lock:
            by_topic = {ch["topic"]: cid for cid, ch in self.channels.items()}
            for topic in topics:
                sub_id = len(self.subscriptions) + 1
                self.subscriptions[sub_id] = by_topic[topic]
                subs.append({"id": sub_id, "channelId": by_topic[topic]})
        self._call(self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs})), 10)

    def received(self, topic: str) -> list[tuple[float, int, bytes]]:
        """(arrival time, log time, payload) of each message received on `topic`."""
        with self.lock:
            return [(t, stamp, data) for t, name, stamp, data in self.messages if name == topic]

    def stall(self) -> None:
        """Stop reading (as a frozen viewer would): the socket's buffers fill up, the server's queue next."""
        self.stalled = True
        self.loop.call_soon_threadsafe(self.ws.transport.pause_reading)

    def close(self) -> None:
        """Close the connection (abort it when stalled) and stop the client's loop."""
        async def shut() -> None:
            if self.ws is not None:
                if self.stalled:
                    self.ws.transport.abort()        # no closing handshake through a stalled socket
                else:
                    await asyncio.wait_for(self.ws.close(), 3)
            for task in asyncio.all_tasks(self.loop):
                if task is not asyncio.current_task():
                    task.cancel()
        try:
            self._call(shut(), 5)
        except Exception:   # noqa: BLE001 - a dropped connection: the loop goes anyway
            pass
        finally:
            self.loop.call_soon_threadsafe(self.loop.stop)
            self.thread.join(timeout=5)


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
