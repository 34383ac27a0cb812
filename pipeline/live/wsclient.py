"""A minimal Foxglove WebSocket client (no browser) for tests and benchmarks of ``headmon live``.

Speaks the server's subprotocol (``foxglove.sdk.v1``; ``foxglove.websocket.v1`` as a
fallback): reads ``serverInfo`` and ``advertise``, subscribes to the wanted topics, and
decodes binary ``MessageData`` frames (opcode 0x01, u32 subscription id, u64 log time,
payload). JSON payloads are parsed; ``foxglove.FrameTransform`` (protobuf) is decoded by a
small wire-format reader (:func:`decode_frame_transform`), so no protobuf package is needed.

>>> with FoxgloveClient("ws://127.0.0.1:8765", ["/tf", "/live/pose"]) as c:   # doctest: +SKIP
...     c.wait_for("/live/pose", 20, timeout=10)
...     c.messages("/tf")[-1]["data"]["rotation"]
"""
from __future__ import annotations

import asyncio
import json
import struct
import threading
import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from websockets.asyncio.client import ClientConnection

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def _varint(b: bytes, i: int):
    shift = out = 0
    while True:
        c = b[i]
        i += 1
        out |= (c & 0x7F) << shift
        if c < 0x80:
            return out, i
        shift += 7


def _fields(b: bytes):
    """Yield (field number, wire type, value) of a protobuf message (values raw: int, bytes, float)."""
    i = 0
    while i < len(b):
        key, i = _varint(b, i)
        num, wt = key >> 3, key & 7
        if wt == 0:
            v, i = _varint(b, i)
        elif wt == 1:
            v = struct.unpack_from("<d", b, i)[0]
            i += 8
        elif wt == 2:
            n, i = _varint(b, i)
            v = b[i:i + n]
            i += n
        elif wt == 5:
            v = struct.unpack_from("<f", b, i)[0]
            i += 4
        else:
            raise ValueError(f"unsupported protobuf wire type {wt}")
        yield num, wt, v


def _vec(b, names):
    out = dict.fromkeys(names, 0.0)   # proto3 omits zero fields
    for num, wt, v in _fields(b):
        if 1 <= num <= len(names) and wt == 1:
            out[names[num - 1]] = v
    return out


def decode_frame_transform(b: bytes) -> dict:
    """foxglove.FrameTransform protobuf -> dict (timestamp_ns, parent/child frame, translation, rotation)."""
    d = {"timestamp_ns": 0, "parent_frame_id": "", "child_frame_id": "", "translation": _vec(b"", "xyz"),
         "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 0.0}}
    for num, wt, v in _fields(b):
        if num == 1 and wt == 2:
            sec = nsec = 0
            for n2, _, v2 in _fields(v):
                if n2 == 1:
                    sec = v2
                elif n2 == 2:
                    nsec = v2
            d["timestamp_ns"] = sec * 1_000_000_000 + nsec
        elif num == 2:
            d["parent_frame_id"] = v.decode()
        elif num == 3:
            d["child_frame_id"] = v.decode()
        elif num == 4:
            d["translation"] = _vec(v, "xyz")
        elif num == 5:
            d["rotation"] = _vec(v, "xyzw")
    return d


class FoxgloveClient:
    """Subscribe to ``topics`` on a Foxglove WebSocket server in a background thread.

    Every message is kept as ``{"topic", "log_time", "recv_ns" (host clock at receipt),
    "data"}`` (``data``: parsed JSON, a decoded FrameTransform, or the raw bytes).
    """

    def __init__(self, url: str, topics, connect_timeout_s: float = 10.0):
        self.url = url
        self.topics = set(topics)
        self.connect_timeout_s = connect_timeout_s
        self._msgs: list[dict] = []
        self._lock = threading.Lock()
        self._subscribed = threading.Event()
        self._stop: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.error: BaseException | None = None
        self.channels: dict[int, dict] = {}

    def __enter__(self):
        self._thread = threading.Thread(target=self._run, name="foxglove-test-client", daemon=True)
        self._thread.start()
        if not self._subscribed.wait(self.connect_timeout_s):
            self.close()
            raise TimeoutError(f"{self.url}: not subscribed to {sorted(self.topics)} within "
                               f"{self.connect_timeout_s} s ({self.error!r})")
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout=5)

    def messages(self, topic=None) -> list[dict]:
        with self._lock:
            return [m for m in self._msgs if topic is None or m["topic"] == topic]

    def wait_for(self, topic, n, timeout=10.0) -> list[dict]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            got = self.messages(topic)
            if len(got) >= n:
                return got
            time.sleep(0.02)
        return self.messages(topic)

    def _run(self):
        try:
            asyncio.run(self._main())
        except BaseException as e:  # reported by __enter__ / the test
            self.error = e

    async def _main(self) -> None:
        """Connect, then keep every message of the subscribed topics until :meth:`close`."""
        self._loop = asyncio.get_running_loop()
        stop = self._stop = asyncio.Event()
        ws = await self._connect()
        subs: dict[int, dict] = {}   # subscription id -> the advertised channel
        try:
            stop_task = asyncio.ensure_future(stop.wait())
            while not stop.is_set():
                recv = asyncio.ensure_future(ws.recv())
                done, _ = await asyncio.wait({recv, stop_task}, return_when=asyncio.FIRST_COMPLETED)
                if recv not in done:
                    recv.cancel()
                    break
                msg = recv.result()
                now = time.time_ns()
                if isinstance(msg, str):
                    await self._on_text(ws, json.loads(msg), subs)
                else:
                    self._on_binary(msg, subs, now)
        finally:
            await ws.close()

    async def _connect(self) -> ClientConnection:
        """The WebSocket, retried until ``connect_timeout_s`` while the server is not up yet."""
        import websockets
        from websockets.typing import Subprotocol
        deadline = time.monotonic() + self.connect_timeout_s
        while True:
            try:
                return await websockets.connect(self.url, subprotocols=[Subprotocol(p) for p in SUBPROTOCOLS],
                                                max_size=None)
            except OSError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.05)

    async def _on_text(self, ws: ClientConnection, d: dict, subs: dict[int, dict]) -> None:
        """A JSON message: on ``advertise``, subscribe to the wanted topics among its channels
        (subscription ids 1, 2, ... in order); subscribed once every wanted topic is."""
        if d.get("op") != "advertise":
            return
        want = []
        for ch in d["channels"]:
            self.channels[ch["id"]] = ch
            if ch["topic"] in self.topics:
                sub_id = len(subs) + 1
                subs[sub_id] = ch
                want.append({"id": sub_id, "channelId": ch["id"]})
        if want:
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": want}))
        if {c["topic"] for c in subs.values()} >= self.topics:
            self._subscribed.set()

    def _on_binary(self, msg: bytes, subs: dict[int, dict], now: int) -> None:
        """A binary frame: keep a MessageData (opcode 0x01) of a subscription, payload decoded."""
        if not msg or msg[0] != 0x01:
            return
        sub_id, log_time = struct.unpack_from("<IQ", msg, 1)
        ch = subs.get(sub_id)
        if ch is None:
            return
        payload = bytes(msg[13:])
        data: Any
        if ch["encoding"] == "json":
            data = json.loads(payload)
        elif ch.get("schemaName") == "foxglove.FrameTransform":
            data = decode_frame_transform(payload)
        else:
            data = payload
        with self._lock:
            self._msgs.append({"topic": ch["topic"], "log_time": log_time, "recv_ns": now, "data": data})
