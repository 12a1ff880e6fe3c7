"""A flight read back from a bag (or a run directory): the analysis half of the bag tools.

:func:`flight_log_from_bag` feeds a :class:`formation_ros.flight_log.FlightLog` from a bag: the
planner's latched ``/formation/nominal`` carries nominal, graph, stress, agent radius and
tolerance, so the bag alone is enough; :func:`load_flight` returns the FlightRecord of a bag or
of a run directory (``trajectory.npz``). Message payloads stay the raw CDR bytes the publishers
sent; decoding uses the generated rclpy classes, so a bag decodes exactly as the topic did.
Part of :mod:`formation_bringup.bag_reader`.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from formation_bringup.bag_storage import Bag, is_bag, open_bag
from formation_bringup.bag_types import BagError

_STATE_TOPIC = re.compile(r"^/uav(\d+)/state$")


@dataclass
class BagFlight:
    """What :func:`flight_log_from_bag` found besides the FlightLog."""

    mode: str
    mode_source: str
    custom: dict[str, str]
    bad_messages: int
    salvaged: bool
    message_count: int


def _lockstep_by_order(bag: Bag, vl_topic: str) -> bool:
    """Lockstep if each virtual-leader step k was logged after every agent's first state of step k."""
    from rclpy.serialization import deserialize_message

    from formation_msgs.msg import AgentState, VirtualLeaderState

    state_topics = [t for t in bag.topics if _STATE_TOPIC.match(t)]
    last_first_state: dict[int, int] = {}  # step -> latest first appearance over the agents
    seen: set[tuple[int, int]] = set()
    first_vl: dict[int, int] = {}
    for topic, ts, raw in bag.messages([vl_topic, *state_topics]):
        if topic == vl_topic:
            first_vl.setdefault(int(deserialize_message(raw, VirtualLeaderState).step), ts)
            continue
        msg = deserialize_message(raw, AgentState)
        key = (int(msg.step), int(msg.agent_id))
        if key not in seen:
            seen.add(key)
            last_first_state[key[0]] = max(last_first_state.get(key[0], ts), ts)
    steps = [k for k in first_vl if k in last_first_state]
    if not steps:
        return False
    ordered = sum(1 for k in steps if last_first_state[k] <= first_vl[k])
    return ordered >= 0.95 * len(steps)


def flight_log_from_bag(
    path: str | os.PathLike[str],
    *,
    mode: str | None = None,
    until: float | None = None,
    progress: bool = True,
    warn: Callable[[str], None] | None = None,
    accept: Callable[[str, bytes], bool] | None = None,
):
    """(FlightLog, BagFlight) of a recorded flight.

    ``accept(topic, raw)``: False drops a sample before the log sees it (formation analyze's
    signature check, :class:`formation_bringup.bag_auth.BagVerifier`).

    The time mode (it decides how agent states align with the virtual leader's steps) is, in
    order: ``mode``; the bag's ``mode`` metadata (``formation launch --record`` writes it);
    ``lockstep`` when ``/clock`` was recorded (only lockstep runs publish it); else lockstep if
    every virtual-leader step was logged after the agents' states of that step.
    ``until``: ignore virtual-leader samples after this flight time [s]; by default, for a
    real-time run, the scenario's ``duration`` stored in the bag (the launcher stops a real-time
    flight there, while the nodes of a container swarm fly on).
    """
    from formation_ros.convert import (
        BadMessage,
        affine_from_msg,
        agent_state_from_msg,
        nominal_from_msg,
        obstacles_from_msg,
        virtual_leader_from_msg,
    )
    from formation_ros.flight_log import FlightLog
    from rclpy.serialization import deserialize_message
    from tqdm import tqdm

    from formation_msgs.msg import AffineTransform, AgentState, NominalFormation, ObstacleArray, VirtualLeaderState
    from formation_ros import names

    warn = warn or (lambda text: print(f"formation: warning: {text}", file=sys.stderr))
    bag = open_bag(path, warn=warn)
    if names.NOMINAL not in bag.topics or bag.topics[names.NOMINAL].count == 0:
        raise BagError(f"{path}: no {names.NOMINAL} message: the bag cannot be aligned (was the planner recorded?)")
    first_nominal = next(bag.messages([names.NOMINAL]))[2]
    plan = nominal_from_msg(deserialize_message(first_nominal, NominalFormation))
    dim = plan.nominal.shape[1]
    max_id = max(plan.agent_ids)

    if mode is not None:
        source = "option"
    elif bag.custom.get("mode") in ("lockstep", "realtime"):
        mode, source = bag.custom["mode"], "bag metadata"
    elif names.CLOCK in bag.topics and bag.topics[names.CLOCK].count > 0:
        mode, source = "lockstep", "/clock recorded"
    else:
        lockstep = names.VIRTUAL_LEADER in bag.topics and _lockstep_by_order(bag, names.VIRTUAL_LEADER)
        mode, source = ("lockstep" if lockstep else "realtime"), "message order"
    if until is None and mode == "realtime" and "duration" in bag.custom:
        with contextlib.suppress(ValueError):
            until = float(bag.custom["duration"])
    log = FlightLog(realtime=mode == "realtime")
    bad = 0
    vl_times: dict[int, int] = {}

    def on_vl(raw: bytes, ts: int) -> None:
        msg = deserialize_message(raw, VirtualLeaderState)
        sample = virtual_leader_from_msg(msg, dim)
        if until is not None and sample.t > until + 1e-9:
            return
        log.vl_agents.setdefault(sample.step, [int(a) for a in msg.agents])
        vl_times.setdefault(sample.step, ts)
        log.add_virtual_leader(sample)

    handlers: dict[str, Callable[[bytes, int], None]] = {
        names.NOMINAL: lambda raw, ts: log.add_plan(nominal_from_msg(deserialize_message(raw, NominalFormation))),
        names.OBSTACLES: lambda raw, ts: log.add_obstacles(obstacles_from_msg(deserialize_message(raw, ObstacleArray))),
        names.VIRTUAL_LEADER: on_vl,
        names.AFFINE: lambda raw, ts: log.add_affine(affine_from_msg(deserialize_message(raw, AffineTransform), dim)),
    }

    def on_state(raw: bytes, ts: int) -> None:
        log.add_state(agent_state_from_msg(deserialize_message(raw, AgentState), dim, max_id))

    for topic in bag.topics:
        if _STATE_TOPIC.match(topic):
            handlers[topic] = on_state
    wanted = [t for t in handlers if t in bag.topics]
    total = sum(bag.topics[t].count for t in wanted)
    with tqdm(
        total=total,
        desc=f"reading {Path(path).name}",
        unit="msg",
        file=sys.stderr,
        mininterval=0.5,
        disable=not progress,
    ) as bar:
        for topic, ts, raw in bag.messages(wanted):
            if accept is not None and not accept(topic, raw):
                bar.update()
                continue
            try:
                handlers[topic](raw, ts)
            except BadMessage as exc:
                bad += 1
                if bad <= 5:
                    warn(f"{topic}: ignored malformed message: {exc}")
            bar.update()
    # the launcher measures wall time from the first virtual-leader sample it sees to the end
    steps = log.last_complete_step
    if steps >= 0 and vl_times:
        log.meta["wall_time_s"] = (vl_times.get(steps, max(vl_times.values())) - min(vl_times.values())) * 1e-9
    log.meta["mode"] = mode
    return log, BagFlight(mode, source, dict(bag.custom), bad, bag.salvaged, bag.message_count)


def load_flight(source: str | os.PathLike[str], progress: bool = True, mode: str | None = None):
    """FlightRecord of a bag (directory or storage file), a run directory or a trajectory.npz."""
    from formation_core.record_io import load_trajectory

    source = Path(source)
    if source.is_file() and source.suffix == ".npz":
        return load_trajectory(source)
    if source.is_dir() and (source / "trajectory.npz").is_file() and not is_bag(source):
        return load_trajectory(source / "trajectory.npz")
    if is_bag(source):
        log, _ = flight_log_from_bag(source, progress=progress, mode=mode)
        return log.record()
    raise BagError(f"{source}: neither a bag nor a run directory (no trajectory.npz)")
