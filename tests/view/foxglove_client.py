"""A Foxglove WebSocket client for the view's tests and benchmark (``websockets``, subprotocol ``foxglove.sdk.v1``).

It subscribes to the channels whose topic a predicate accepts as soon as they are advertised,
keeps every message with its log time, and decodes with the advertised schemas only: ``ros2msg``
+ ``cdr`` with rosbags (the definition text parsed by ``rosbags.typesys.get_types_from_msg``),
``protobuf`` with :mod:`protowire` (the FileDescriptorSet), ``jsonschema`` + ``json`` with json.
"""

from __future__ import annotations

import base64
import json
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from protowire import Descriptors

SUBPROTOCOL = "foxglove.sdk.v1"


@dataclass
class Received:
    topic: str
    log_time: int
    payload: bytes


@dataclass
class FoxgloveClient:
    url: str
    wanted: Callable[[str], bool]
    channels: dict[int, dict] = field(default_factory=dict)
    messages: list[Received] = field(default_factory=list)
    statuses: list[dict] = field(default_factory=list)
    server_info: dict = field(default_factory=dict)
    times: list[int] = field(default_factory=list)
    playback_states: list[bytes] = field(default_factory=list)
    error: str = ""

    def __post_init__(self) -> None:
        self.lock = threading.Lock()
        self._subs: dict[int, int] = {}  # subscription id -> channel id
        self._stop = threading.Event()
        self._ws = None
        self._decoders: dict[int, Callable[[bytes], object]] = {}
        self.resubscribed: set[int] = set()

    # ------------------------------------------------------------------ connection
    def connect(self, timeout: float = 30.0) -> None:
        from websockets.sync.client import connect

        deadline = time.monotonic() + timeout
        while True:
            try:
                self._connection = connect(self.url, subprotocols=[SUBPROTOCOL], open_timeout=5, max_size=None)
                self._ws = self._connection.__enter__()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        assert self._ws.subprotocol == SUBPROTOCOL
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._ws is not None:
            self._connection.__exit__(None, None, None)
            self._thread.join(timeout=5)

    def send_text(self, text: str) -> None:
        self._ws.send(text)

    def send_binary(self, data: bytes) -> None:
        self._ws.send(data)

    def playback(self, play: bool, speed: float, seek_ns: int | None = None, request_id: str = "req") -> None:
        """A PlaybackControlRequest (binary opcode 3: command u8, speed f32, had_seek u8, seek u64, id)."""
        rid = request_id.encode()
        body = struct.pack("<BfBQI", 0 if play else 1, speed, seek_ns is not None, seek_ns or 0, len(rid)) + rid
        self._ws.send(bytes([3]) + body)

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except Exception as exc:  # closed: by us (close) or by the server
                self.error = f"{type(exc).__name__}: {exc}"
                return
            try:
                self._handle(msg)
            except Exception as exc:
                self.error = f"{type(exc).__name__}: {exc}"
                raise

    def _handle(self, msg) -> None:
        if isinstance(msg, str):
            self._text(json.loads(msg))
            return
        op = msg[0]
        if op == 1:  # message data: subscription id u32, log time u64, payload
            sub, log_time = struct.unpack_from("<IQ", msg, 1)
            with self.lock:
                channel = self.channels.get(self._subs.get(sub, -1))
                if channel is not None:
                    self.messages.append(Received(channel["topic"], log_time, bytes(msg[13:])))
        elif op == 2:
            self.times.append(struct.unpack_from("<Q", msg, 1)[0])
        else:
            self.playback_states.append(bytes(msg))

    def _text(self, d: dict) -> None:
        op = d.get("op")
        if op == "serverInfo":
            self.server_info = d
        elif op == "status":
            self.statuses.append(d)
            self._resubscribe(d.get("message", ""))
        elif op == "advertise":
            subscribe = []
            with self.lock:
                for ch in d["channels"]:
                    self.channels[ch["id"]] = ch
                    if self.wanted(ch["topic"]) and ch["id"] not in self._subs.values():
                        sub = len(self._subs) + 1
                        self._subs[sub] = ch["id"]
                        subscribe.append({"id": sub, "channelId": ch["id"]})
            if subscribe:
                self._ws.send(json.dumps({"op": "subscribe", "subscriptions": subscribe}))

    def _resubscribe(self, message: str) -> None:
        """'Unknown channel ID: N' for a channel the server advertised a moment ago: subscribe again.

        The SDK (0.30.3) can answer a subscription that arrives right after a channel's
        advertisement before it knows the channel (seen under load); the Foxglove app would show
        the topic without data until it reconnects. The tests ask again, once per channel, and
        report it (``resubscribed``)."""
        prefix = "Unknown channel ID: "
        if not message.startswith(prefix):
            return
        try:
            cid = int(message[len(prefix) :])
        except ValueError:
            return
        with self.lock:
            if cid not in self.channels or cid in self.resubscribed:
                return
            self.resubscribed.add(cid)
            sub = next(s for s, c in self._subs.items() if c == cid)
        threading.Timer(
            0.2,
            lambda: self._ws.send(
                json.dumps({"op": "subscribe", "subscriptions": [{"id": sub + 10_000, "channelId": cid}]})
            ),
        ).start()
        with self.lock:
            self._subs[sub + 10_000] = cid

    # ------------------------------------------------------------------ decoding
    def channel_of(self, topic: str) -> dict:
        return next(c for c in self.channels.values() if c["topic"] == topic)

    def decoder(self, topic: str) -> Callable[[bytes], object]:
        ch = self.channel_of(topic)
        if ch["id"] in self._decoders:
            return self._decoders[ch["id"]]
        if ch["encoding"] == "cdr":
            assert ch["schemaEncoding"] == "ros2msg"
            from rosbags.typesys import Stores, get_types_from_msg, get_typestore

            store = get_typestore(Stores.EMPTY)
            store.register(_types_from_ros2msg(ch["schema"], ch["schemaName"], get_types_from_msg))
            name = ch["schemaName"]

            def decode(data: bytes, store=store, name=name):
                return store.deserialize_cdr(data, name)
        elif ch["encoding"] == "protobuf":
            descriptors = Descriptors(base64.b64decode(ch["schema"]))
            name = ch["schemaName"]

            def decode(data: bytes, descriptors=descriptors, name=name):
                return descriptors.decode(name, data)
        elif ch["encoding"] == "json":
            decode = json.loads
        else:
            raise AssertionError(f"unexpected encoding {ch['encoding']}")
        self._decoders[ch["id"]] = decode
        return decode

    def decoded(self, topic: str) -> list[tuple[int, object]]:
        with self.lock:
            raw = [m for m in self.messages if m.topic == topic]
        decode = self.decoder(topic)
        return [(m.log_time, decode(m.payload)) for m in raw]


def _types_from_ros2msg(text: str, name: str, get_types_from_msg) -> dict:
    """Every type of a complete ros2msg definition (main type, then ``MSG: pkg/Type`` sections)."""
    sections = text.split("=" * 80 + "\n")
    types = dict(get_types_from_msg(sections[0], name))
    for section in sections[1:]:
        header, _, body = section.partition("\n")
        assert header.startswith("MSG: "), header
        dep = header[5:].strip()
        if "/msg/" not in dep:
            pkg, _, tname = dep.partition("/")
            dep = f"{pkg}/msg/{tname}"
        types.update(get_types_from_msg(body, dep))
    return types
