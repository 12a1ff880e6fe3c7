"""The launcher's own node: listens to everything the swarm publishes and logs the flight.

It only subscribes, so it does not change the run it watches (it publishes on
``/formation/alarms`` only if it has to refuse a message itself). With a roster
(``formation_ros.auth``) it verifies every message as the nodes do, so the report never counts
a forged sample, and it collects the swarm's alarms for the report.
"""

from __future__ import annotations

import time
from dataclasses import replace

from formation_ros.agent_states import subscribe_agent_states
from formation_ros.convert import (
    BadMessage,
    affine_from_msg,
    agent_state_from_msg,
    nominal_from_msg,
    obstacles_from_msg,
    virtual_leader_from_msg,
)
from formation_ros.epoch import EpochGate
from formation_ros.flight_log import FlightLog
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from formation_bringup.alarms import alarm_report
from formation_bringup.faults import Fault
from formation_bringup.spin_drain import drain
from formation_msgs.msg import AffineTransform, AgentState, Alarm, NominalFormation, ObstacleArray, VirtualLeaderState
from formation_ros import auth, names, qos


class WallToScenario:
    """Real time: the scenario time of a wall-clock stamp (``vehicle_state``: the bridges run on the
    system clock, the swarm on the virtual leader's scenario time).

    Each virtual-leader sample, stamped with its scenario time t and received at wall time w,
    bounds the offset ``w - t`` from above by its delivery delay; the smallest seen is the
    estimate (on one host the clocks are one, so the error is the fastest delivery's delay)."""

    def __init__(self) -> None:
        self.offset: float | None = None

    def observe(self, wall: float, scenario_t: float) -> None:
        """A virtual-leader sample of scenario time ``scenario_t`` received at ``wall``."""
        off = wall - scenario_t
        self.offset = off if self.offset is None else min(self.offset, off)

    def scenario_time(self, wall: float) -> float | None:
        """The scenario time of the wall-clock stamp ``wall`` (None before the first sample)."""
        return None if self.offset is None else wall - self.offset


#: [s] the longest the monitor drains its readers after the swarm stopped (drain_backlog); the
#: attack suite's alarm backlog on a loaded two-core machine was up to 18 s of alarms
BACKLOG_LIMIT = 30.0


class FlightMonitor(Node):
    """Feeds a :class:`formation_ros.flight_log.FlightLog` from the swarm's topics."""

    def __init__(
        self, num_agents: int, dim: int, realtime: bool, aggregate: bool = False, vehicle_states: bool = False
    ) -> None:
        """``aggregate``: real time, read the agents' states from ``/formation/agent_states`` (the
        agent hosts' one message per tick) instead of every ``/uav<i>/state``. ``vehicle_states``:
        the track is the aircraft's, ``/uav<i>/vehicle_state`` (the MAVLink bridges' measured
        states), not the agents' own states (plan tracking, deviation D20: those are the plans)."""
        super().__init__("formation_monitor")
        self.n = num_agents
        self.dim = dim
        self.log = FlightLog(realtime=realtime)
        # real time, the aircraft's track: vehicle_state is stamped on the wall clock
        self.wall_clock = WallToScenario() if realtime and vehicle_states else None
        self.bad = 0
        self.taken = 0  # messages handed to a callback (drain_backlog's progress)
        self.vl_heard: float | None = None  # monotonic time of the newest virtual-leader message (re-sends too)
        self.newest_state_step = -1  # the newest step of any agent's state
        self.state_progress: float | None = None  # monotonic time that step was first heard
        self.replicas = 1  # publishers of each singleton topic this swarm has (formation launch --replicas)
        # replica terms (formation_ros.epoch): messages of a stale replica stay out of the log
        self.vl_gate, self.affine_gate = EpochGate(names.VIRTUAL_LEADER), EpochGate(names.AFFINE)
        self.nominal_gate = EpochGate(names.NOMINAL)
        self.takeovers: list[Fault] = []  # a replica's first sample in a newer term, for the report
        # The recorder wants every message, in either time mode: reliable, with the publishers'
        # transient-local history (qos.STREAM), never the freshest-only real-time profile.
        stream_in = qos.STREAM_OBSERVED  # a deep reader history: a flood of forgeries evicts nothing
        auth.subscription(self, NominalFormation, names.NOMINAL, self._on_nominal, qos.LATCHED)
        auth.subscription(self, ObstacleArray, names.OBSTACLES, self._on_obstacles, qos.LATCHED)
        self._singletons = {  # topics only one process of a swarm publishes
            names.VIRTUAL_LEADER: auth.subscription(
                self, VirtualLeaderState, names.VIRTUAL_LEADER, self._on_vl, stream_in
            ),
            names.AFFINE: auth.subscription(self, AffineTransform, names.AFFINE, self._on_affine, stream_in),
        }
        if vehicle_states:
            on_vehicle = self._on_state if self.wall_clock is None else self._on_vehicle_state
            for j in range(1, num_agents + 1):
                auth.subscription(self, AgentState, names.vehicle_state(j), on_vehicle, stream_in)
        else:
            subscribe_agent_states(
                self, num_agents, self._on_state, stream_in, aggregate, realtime, aggregate_qos=stream_in
            )
        self.alarms: dict[tuple[str, str, str, int], Alarm] = {}  # (receiver, topic, sender, reason) -> latest
        self.first_heard: dict[tuple[str, str, str, int], float] = {}  # per alarm key, wall time [s]
        #: per alarm key, the receiver's wall time [s] in the first alarm's stamp: when it was raised
        self.first_raised: dict[tuple[str, str, str, int], float] = {}
        self.create_subscription(Alarm, names.ALARMS, self._on_alarm, qos.ALARMS_OBSERVED)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self)

    def _guard(self, fn, msg) -> None:
        self.taken += 1
        try:
            fn(msg)
        except BadMessage as exc:
            self.bad += 1
            self.get_logger().warning(f"ignored malformed message: {exc}", throttle_duration_sec=5.0)

    def _on_nominal(self, msg: NominalFormation) -> None:
        if not self.nominal_gate.accept(msg.epoch):
            return  # a stale planner replica's latched plan
        self._guard(lambda m: self.log.add_plan(nominal_from_msg(m)), msg)

    def _on_obstacles(self, msg: ObstacleArray) -> None:
        self._guard(lambda m: self.log.add_obstacles(obstacles_from_msg(m)), msg)

    def _note_takeover(self, gate: EpochGate, who: str, msg) -> None:
        """A message in a newer term than the one heard so far (not the first): a takeover."""
        if gate.newest >= 0 and int(msg.epoch) > gate.newest:
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            detail = f"replica took over in term {msg.epoch} (was {gate.newest}) from step {msg.step}"
            self.takeovers.append(Fault("takeover", who, t, detail))

    def _on_vl(self, msg: VirtualLeaderState) -> None:
        self._note_takeover(self.vl_gate, "virtual_leader", msg)
        if not self.vl_gate.accept(msg.epoch):
            return

        def add(m: VirtualLeaderState) -> None:
            sample = virtual_leader_from_msg(m, self.dim)
            self.log.vl_agents.setdefault(sample.step, [int(a) for a in m.agents])
            self.log.add_virtual_leader(sample)
            self.vl_heard = time.monotonic()
            if self.wall_clock is not None:
                self.wall_clock.observe(time.time(), sample.t)

        self._guard(add, msg)

    def _on_affine(self, msg: AffineTransform) -> None:
        self._note_takeover(self.affine_gate, "planner", msg)
        if not self.affine_gate.accept(msg.epoch):
            return
        self._guard(lambda m: self.log.add_affine(affine_from_msg(m, self.dim)), msg)

    def _on_state(self, msg: AgentState) -> None:
        self._guard(self._add_state, msg)

    def _add_state(self, msg: AgentState) -> None:
        sample = agent_state_from_msg(msg, self.dim, self.n)
        self.log.add_state(sample)
        if sample.step > self.newest_state_step:
            self.newest_state_step, self.state_progress = sample.step, time.monotonic()

    def states_still_for(self) -> float:
        """Wall seconds since an agent last reported a step newer than every one before (0 before
        the first): lockstep agents flying on without a virtual leader stop at the scenario's end."""
        return 0.0 if self.state_progress is None else time.monotonic() - self.state_progress

    def _on_vehicle_state(self, msg: AgentState) -> None:
        """Real time, plan tracking: an aircraft's measured state, re-stamped in scenario time
        (dropped before the swarm's clock is heard)."""

        def add(m: AgentState) -> None:
            sample = agent_state_from_msg(m, self.dim, self.n)
            t = self.wall_clock.scenario_time(sample.t)
            if t is not None:
                self.log.add_state(replace(sample, t=t))

        self._guard(add, msg)

    def _on_alarm(self, msg: Alarm) -> None:
        self.taken += 1
        key = (msg.receiver, msg.topic, msg.sender, int(msg.reason))
        self.alarms[key] = msg
        self.first_heard.setdefault(key, time.time())
        raised = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.first_raised[key] = min(self.first_raised.get(key, raised), raised)

    def alarm_report(self, secure: bool) -> dict:
        """The report's security part (:func:`formation_bringup.alarms.alarm_report`)."""
        own = auth.alarm_sink(self).counts() if secure else {}
        return alarm_report("ed25519" if secure else "insecure", self.alarms, self.first_heard, own, self.first_raised)

    def scenario_time(self) -> float | None:
        """Scenario time of the newest virtual-leader sample [s], or None before the first."""
        return self.log.vl[max(self.log.vl)].t if self.log.vl else None

    def vl_silent_for(self) -> float:
        """Wall seconds since the virtual leader was last heard (0 before it ever was)."""
        return 0.0 if self.vl_heard is None else time.monotonic() - self.vl_heard

    def states_behind(self, t_end: float, silent_after: float) -> list[int]:
        """Real time: the agents still flying whose newest state is stamped before ``t_end``:
        their last samples are still on their way (a reliable repair on a lossy link takes
        seconds), and without them the record would hold the agent still and call it lost.
        Agents silent since before ``t_end - silent_after`` (dead, or lost) are not waited for."""
        out = []
        for agent_id, series in self.log.series.items():
            newest = series[-1]
            if not newest.crashed and t_end - silent_after <= newest.t < t_end - 1e-9:
                out.append(agent_id)
        return sorted(out)

    def lockstep_done(self, steps: int) -> bool:
        """True once every agent the virtual leader counted at the last step reported it."""
        listed = self.log.vl_agents.get(steps)
        if listed is None:
            return False
        got = self.log.states.get(steps, {})
        return all(a in got for a in listed)

    def foreign_swarm(self) -> str | None:
        """Why another swarm shares this ROS domain (more publishers of the virtual leader's or the
        planner's topic than the swarm's ``replicas``), or None. Its transient-local history would
        mix into this run's log (formation_bringup.domains)."""
        for topic, sub in self._singletons.items():
            count = sub.get_publisher_count()
            if count > self.replicas:
                return f"{count} publishers of {topic}: another swarm runs in this ROS domain"
        return None

    def spin_for(self, seconds: float) -> None:
        """Run the callbacks that are ready, or wait up to ``seconds`` for one.

        Through the monitor's own executor, which keeps this node: ``rclpy.spin_once(node)`` adds
        the node to the global executor and removes it again on every call, so each call rebuilt
        the wait set — every subscription — to run a single callback; the executor's own
        ``spin_once`` runs all the callbacks one wait found ready before it waits again."""
        self._executor.spin_once(timeout_sec=seconds)

    def drain_backlog(self, limit: float = BACKLOG_LIMIT) -> int:
        """Take what is still queued in the monitor's readers once the swarm has stopped; returns
        how many messages that was.

        The executor takes one message per ready reader and wait, so a busy reader falls behind
        the others: in the attack suite nine kinds of alarm from twenty receivers (360 a second)
        queued up seconds of alarms behind the states, and a flight that ended before the monitor
        reached them reported an attack without its alarm. The readers' histories
        (``qos.ALARMS_OBSERVED``, ``qos.STREAM_OBSERVED``) keep those samples after their writers
        exit, so nothing the swarm published is lost to the report. Progress is what reaches a
        callback: forgeries a rogue still sends are refused (and counted) without delaying the end."""
        return drain(self._executor, lambda: self.taken, quiet=0.5, limit=limit)

    def destroy_node(self) -> None:
        self._executor.remove_node(self)
        self._executor.shutdown(timeout_sec=0.0)
        super().destroy_node()
