"""The offline source of ``formation view BAG``: a recorded bag served with Foxglove's playback controls.

The bag is opened with ``bag_reader.open_bag`` (a bag whose recorder was killed is salvaged
read-only, with a warning, by the same rules as ``formation analyze``). Its messages go out on
the same channels as live -- every topic as recorded (ros2msg schema from the bag, CDR bytes),
plus the scene, transforms and metrics built from them by the same :class:`..model.SwarmModel`
-- with their recorded log times, in log-time order, spaced by their log times divided by the
playback speed.

The server advertises the bag's time range (``playback_time_range``: the ``PlaybackControl``
capability) and the current time (``broadcast_time``); a ``PlaybackControlRequest`` from the
client plays, pauses, changes the speed or seeks. A seek to T rebuilds the model from the start
up to T without sending anything, re-sends the last message before T of every latched topic
(plan, maneuver, obstacles, markers: what a live subscriber holds) stamped T, then continues
from the first message at or after T. Playback starts paused at the first message.
"""

from __future__ import annotations

import bisect
import threading
import time
from dataclasses import dataclass

from formation_bringup.view.channels import LATCHED_TYPES, ViewServer
from formation_bringup.view.model import SwarmModel

TIME_BROADCAST_PERIOD = 0.05  # [s] wall


@dataclass
class PlaybackStatusView:
    playing: bool
    speed: float
    current: int  # [ns] log time of the playback position
    ended: bool


class BagPlayer:
    """Plays ``messages`` [(topic, log time ns, raw)] (log-time order) into a :class:`ViewServer`."""

    def __init__(self, messages: list[tuple[str, int, bytes]], types: dict[str, str], trail_seconds: float = 5.0):
        if not messages:
            raise ValueError("the bag holds no message")
        self.messages = messages
        self.times = [ts for _, ts, _ in messages]
        self.types = types
        self.start, self.end = self.times[0], self.times[-1]
        self.trail_seconds = trail_seconds
        self.model = self._new_model()
        self.view: ViewServer | None = None
        self.cond = threading.Condition()
        self.playing = False
        self.speed = 1.0
        self.cursor = 0  # index of the next message to send
        self.current = self.start
        self.pending_seek: int | None = None
        self.stopped = False
        self.sent = 0

    def _new_model(self) -> SwarmModel:
        """A model that knows the run's mode from the bag's topics (a lockstep run records
        /clock): its first frames wait for their step's states, as live."""
        return SwarmModel(trail_seconds=self.trail_seconds, lockstep="/clock" in self.types)

    # ------------------------------------------------------------------ control (SDK thread)
    def on_playback(self, request):
        """ServerListener.on_playback_control_request: apply and return the new PlaybackState."""
        from foxglove.websocket import PlaybackCommand

        with self.cond:
            if request.playback_speed and request.playback_speed > 0:
                self.speed = float(request.playback_speed)
            self.playing = request.playback_command == PlaybackCommand.Play
            did_seek = request.seek_time is not None
            if did_seek:
                self.pending_seek = min(max(int(request.seek_time), self.start), self.end)
                self.current = self.pending_seek
            self._anchor()
            self.cond.notify_all()
            return self._state(did_seek, request.request_id)

    def _state(self, did_seek: bool = False, request_id: str | None = None):
        from foxglove.websocket import PlaybackState, PlaybackStatus

        if self.cursor >= len(self.messages) and self.pending_seek is None:
            status = PlaybackStatus.Ended
        else:
            status = PlaybackStatus.Playing if self.playing else PlaybackStatus.Paused
        return PlaybackState(status, int(self.current), float(self.speed), did_seek, request_id)

    def _anchor(self) -> None:
        """Wall clock <-> log time from here on (after play / speed / seek)."""
        self.anchor_wall = time.monotonic()
        self.anchor_log = self.current

    def status(self) -> PlaybackStatusView:
        with self.cond:
            return PlaybackStatusView(self.playing, self.speed, self.current, self.cursor >= len(self.messages))

    # ------------------------------------------------------------------ playing (own thread)
    def _send(self, index: int, log_time: int | None = None) -> None:
        topic, ts, raw = self.messages[index]
        when = ts if log_time is None else log_time
        self.view.forward(topic, self.types[topic], raw, when)
        for frame in self.model.ingest(topic, raw):
            self.view.publish_frame(frame, when, force=True)
        self.sent += 1

    def _seek(self, target: int) -> None:
        self.model = self._new_model()
        self.view.reset_derived(target)
        index = bisect.bisect_left(self.times, target)
        last_latched: dict[str, int] = {}
        for i in range(index):
            topic, _, raw = self.messages[i]
            if self.types[topic] in LATCHED_TYPES:
                last_latched[topic] = i
            for frame in self.model.ingest(topic, raw):
                self.view.metrics.update(frame, message=False)  # the accuracy so far includes the skipped steps
                self.view.scene_builder.update(frame)
        for i in sorted(last_latched.values()):
            topic, _, raw = self.messages[i]
            self.view.forward(topic, self.types[topic], raw, target)
        self.cursor = index

    def run(self, view: ViewServer) -> None:
        """The playback loop; returns when :meth:`stop` is called."""
        self.view = view
        for topic, msgtype in self.types.items():  # advertised before the first client comes
            view.add_topic(topic, msgtype)
        self._anchor()
        last_time_broadcast = 0.0
        while True:
            view.resend_latched()
            with self.cond:
                if self.stopped:
                    return
                if self.pending_seek is not None:
                    target, self.pending_seek = self.pending_seek, None
                    self._seek(target)
                    self._anchor()
                    view.server.broadcast_time(int(self.current))
                if not self.playing or self.cursor >= len(self.messages):
                    if self.playing and self.cursor >= len(self.messages):
                        self.playing = False
                        self.current = self.end
                        view.server.broadcast_playback_state(self._state())
                    self.cond.wait(timeout=0.1)
                    continue
                due_log = self.times[self.cursor]
                due_wall = self.anchor_wall + (due_log - self.anchor_log) * 1e-9 / self.speed
                wait = due_wall - time.monotonic()
                if wait > 0:
                    self.cond.wait(timeout=min(wait, TIME_BROADCAST_PERIOD))
                    now_log = self.anchor_log + int((time.monotonic() - self.anchor_wall) * self.speed * 1e9)
                    self.current = min(max(self.current, now_log), due_log)
                else:
                    while self.cursor < len(self.messages) and self.times[self.cursor] <= due_log:
                        self._send(self.cursor)
                        self.cursor += 1
                    self.current = due_log
            if time.monotonic() - last_time_broadcast >= TIME_BROADCAST_PERIOD:
                view.server.broadcast_time(int(self.current))
                last_time_broadcast = time.monotonic()

    def stop(self) -> None:
        with self.cond:
            self.stopped = True
            self.cond.notify_all()


def load_bag(path: str, warn) -> tuple[list[tuple[str, int, bytes]], dict[str, str], dict[str, str]]:
    """(messages, topic -> type, topic -> ros2msg definition) of a bag; BagError when unreadable."""
    from formation_bringup.bag_reader import BagError, open_bag

    bag = open_bag(path, warn=warn)
    messages = list(bag.messages())
    if not messages:
        raise BagError(f"{path}: the bag holds no message")
    return messages, {t.name: t.msgtype for t in bag.topics.values()}, {t.name: t.msgdef for t in bag.topics.values()}
