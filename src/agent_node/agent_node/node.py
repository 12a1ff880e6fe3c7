"""``agent``: one UAV of the formation, in its own process, namespace ``/uav<id>``.

A thin shell around :class:`formation_core.agent.LocalAgent`: it turns neighbour, obstacle,
virtual-leader and (for leaders) affine messages into the core's inputs, steps the core, and
publishes the agent's :class:`formation_msgs.msg.AgentState` and commanded acceleration.

Time modes (docs/architecture.md):

* ``lockstep`` — step k runs once the virtual leader's sample for k has arrived (it lists the
  agents that reported state k), the states of all those agents for k and, for a leader, the
  affine sample for k. The agent then publishes its state k + 1. While it waits it re-sends
  its current state, and its state of the step before (which a neighbour one step behind still
  needs), every ``resend_period`` s, so a dropped message costs a resend, never a deadlock.
  Deterministic: the run equals the batch simulator to rounding.
* ``lockstep`` with ``plant: external`` (the MAVLink bridge, ``formation launch --plant
  mavlink``) — step k plans from the aircraft's measured state at k and commands the
  acceleration ``(v_{k+1} - v_k) / dt`` of its plan (eqs. 16-18: the velocity the RK4 step and
  the speed limits arrive at) on ``cmd_accel`` stamped k dt; the bridge flies that step on the
  vehicle in lockstep and answers with the aircraft's state at k + 1, which the agent then
  publishes as its state k + 1. Its one-step prediction is never published: the swarm sees the
  aircraft. While the aircraft flies the step it re-sends the command and its state k, so a
  starved or paused vehicle or bridge process delays the swarm but does not get this agent
  dropped as silent.
* ``realtime`` — a wall-clock timer at 1/dt steps with the freshest data; a neighbour whose
  last message is older than ``neighbour_timeout`` s is dropped until it speaks again. With
  ``plant: external`` the agent plans one step from its aircraft's measured state, dead-reckoned
  to the tick; with plan tracking (``track_kp``/``track_kv``, deviation D20) it instead flies
  its own plan one control step ahead of the clock and commands the plan's acceleration plus
  the pull from the newest measured state extrapolated to the plan's time
  (:mod:`agent_node.realtime_tracking`).

With no virtual leader left (no message from any replica for ``vl_timeout`` wall seconds, lockstep
re-sends included) an agent logs it at once, naming the silent topic, reports DEGRADED from then
on and flies a :class:`formation_core.safe_end.LeaderlessReference`: the last plan with the
virtual leader's last sample dead-reckoned for ``dead_reckon_time`` s, then the scenario's
``safe_end`` (straight and level, or a loiter circle). In lockstep every agent computes that
reference for step k itself and the swarm steps on, clocked by the agents' states alone (each
waits for the states of the agents the last sample listed), deterministically, to the end of
the scenario; the launcher ends the flight as cut short. A virtual leader heard again after that
is ignored in lockstep (logged): the agents never mix its samples with the steps they took
without it; in real time (no step to agree on) the agent follows it again (a starved or restarted
virtual leader).

Alone in its process (``python -m agent_node.node``) the node subscribes to every input itself
and runs its own timer. Several agents in one process (``agent_node.host``, ``formation launch
--agents-per-process K``) share one :class:`agent_node.shared_inputs.SharedInputs`: it holds the
process's only subscriptions and timer and hands every converted sample to each local agent
through the ``accept_*`` methods below, which are the same code the node's own callbacks run.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import copy
import dataclasses
import sys
import time
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from formation_core.agent import LocalAgent, NeighbourSample, advance_affine, advance_point
from formation_core.control import FormationLaw, needs_affine
from formation_core.errors import FormationError
from formation_core.measured_separation import MeasuredSeparation
from formation_core.obstacles import ObstacleField
from formation_core.safe_end import LeaderlessReference
from formation_core.scenario import load_scenario
from formation_core.tracking import PlanTracking
from formation_ros.convert import (
    STAMP_MAX_AGE,
    STAMP_MAX_AHEAD,
    BadMessage,
    affine_from_msg,
    agent_state_from_msg,
    agent_state_to_msg,
    nominal_from_msg,
    obstacles_from_msg,
    to_time,
    virtual_leader_from_msg,
)
from formation_ros.epoch import EpochGate
from formation_ros.inbox import StepInbox
from formation_ros.params import declare_all, reject_changes
from formation_ros.plan import law_from_plan
from formation_ros.plausibility import ClockPlausibility, plausible_states
from formation_ros.reception import with_reception
from formation_ros.run import spin_node
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node

from agent_node import realtime_tracking
from agent_node.parameters import AgentParameters
from formation_msgs.msg import (
    AccelCommand,
    AffineTransform,
    AgentState,
    NominalFormation,
    ObstacleArray,
    VirtualLeaderState,
)
from formation_ros import auth, names, qos

#: A watch round this many timer periods late means this process was not scheduled (as the
#: virtual leader's and the planner's own watchdogs: virtual_leader_node.node.STARVED).
STARVED = 4.0
#: ... and at least this long [s] (a real-time tick is 0.1 s: a 0.4 s hiccup is not starvation).
STARVED_MIN = 1.0

if TYPE_CHECKING:
    from formation_ros.convert import AffineMsgSample, AgentSample, NominalPlan, VirtualLeaderMsgSample


class ProcessInputs(Protocol):
    """What an agent needs from the inputs its process shares between its agents.

    The node depends on this interface only; :class:`agent_node.shared_inputs.SharedInputs`
    implements it (and calls the node's ``accept_*``, ``on_timer``, ``realtime_tick`` and
    ``finish_realtime_step``), so the dependency runs one way: shared_inputs -> node.
    """

    def attach(self, agent: AgentNode) -> None:
        """Register ``agent`` (from its constructor): from now on the inputs feed it and time it."""

    def shares_step(self, agent: AgentNode, t: float, h: float) -> bool:
        """True if ``agent``'s real-time step from ``t`` by ``h`` joins a group that already has a
        member this tick (the agent then need not build its own neighbour view)."""

    def defer(self, agent: AgentNode, step: RealtimeStep) -> bool:
        """True if the process steps ``agent`` itself (with the others) and then calls its
        ``finish_realtime_step``."""

    def publish_local(self, msg: AgentState) -> None:
        """``msg`` was just published by a local agent: hand it to the process's other agents."""


#: plant: external — without telemetry for this long the agent stops commanding [s].
VEHICLE_TIMEOUT = 3.0


def measured_monotonic(stamp: float, arrival: float, wall_now: float | None = None, now: float | None = None) -> float:
    """The monotonic time at which a real-time vehicle_state stamped ``stamp`` (ROS system time
    of its measurement, mavlink_bridge.node's ``_measured_at``) was measured: its age on the
    system clock taken from the monotonic clock now, so that the telemetry's way through the
    bridge, DDS and this process counts as age. ``arrival`` (its monotonic arrival) when the
    stamp is further ahead than :data:`STAMP_MAX_AHEAD` or older than :data:`STAMP_MAX_AGE`. ``wall_now`` / ``now``: the
    system and monotonic clocks now (tests)."""
    wall_now = time.time() if wall_now is None else wall_now
    now = time.monotonic() if now is None else now
    age = wall_now - stamp
    if not -STAMP_MAX_AHEAD <= age <= STAMP_MAX_AGE:
        return arrival
    return now - age


@dataclasses.dataclass(frozen=True)
class RealtimeStep:
    """The inputs of one real-time step of an agent's core, from ``t`` by ``h``."""

    others: dict[int, NeighbourSample]
    affine: Any
    vl_p: np.ndarray
    vl_v: np.ndarray
    vl_a: np.ndarray
    t: float
    h: float
    stale: bool


#: real time: an agent still missing part of what it needs to fly after this long speaks anyway [s].
READY_TIMEOUT = 60.0


class AgentNode(Node):
    """One UAV: subscribes to what a real UAV would hear, publishes its own state."""

    def __init__(self, inputs: ProcessInputs | None = None, **node_args: Any) -> None:
        """``inputs``: the process's shared subscriptions and timer (several agents per process);
        None (one agent per process): this node subscribes and ticks on its own. ``node_args``
        go to :class:`rclpy.node.Node` (``cli_args`` with this agent's namespace and id)."""
        super().__init__(names.AGENT_NODE, **node_args)
        p = self.params = declare_all(self, AgentParameters)
        self.agent_id, self.method, self.mode, self.plant = p.agent_id, p.method, p.mode, p.plant
        self.role_param, self.neighbour_timeout, self.resend_period = p.role, p.neighbour_timeout, p.resend_period
        scenario_path = p.scenario
        track_kp, track_kv, track_limit = p.track_kp, p.track_kv, p.track_limit
        sep_distance, sep_lag = p.track_sep_distance, p.track_sep_lag
        self.track_clip_along = p.track_clip_along
        self.vl_timeout, self.dead_reckon_time = p.vl_timeout, p.dead_reckon_time
        reject_changes(self)
        # Steady-clock timers: they must fire while sim time (/clock) stands still waiting for a step.
        self.wall = RosClock(clock_type=ClockType.STEADY_TIME)
        if not scenario_path:
            raise FormationError("parameter scenario: a scenario file is required")
        self.scenario = load_scenario(scenario_path)
        n = self.scenario.num_agents
        if self.agent_id > n:
            raise FormationError(f"parameter agent_id: {self.agent_id} > number of agents {n} in {scenario_path}")
        self.index = self.agent_id - 1
        self.dim = self.scenario.dim
        self.dt = self.scenario.dt
        self.core = LocalAgent(
            self.index,
            self.scenario.nominal,
            self.scenario.p0[self.index],
            self.scenario.v0[self.index],
            self.scenario.agent_radius,
        )
        # An external plant (the MAVLink bridge) reports its aircraft's own crash.
        self.core.simulate_crashes = self.plant != "external"
        self.tracking = PlanTracking(track_kp, track_kv, track_limit)
        if self.tracking.active and self.plant != "external":
            raise FormationError("parameter track_kp/track_kv: plan tracking needs plant external")
        #: plan tracking: the aircraft's measured state (p, v) at the step being planned
        self.measured = (self.core.p.copy(), self.core.v.copy())
        #: plan tracking in real time: the plan's state at the start of the tick's step, and the
        #: command of the latest tick (agent_node.realtime_tracking)
        self._plan_before: tuple[np.ndarray, np.ndarray] | None = None
        self._tracked_u: np.ndarray | None = None
        #: ... and the state (p, v) its vehicle holds before it flies
        self._held_at: tuple[np.ndarray, np.ndarray] | None = None
        #: D21: the separation between the aircraft, on the neighbours' measured vehicle_state
        #: (u_max: the law's, set with the plan); their samples by step
        radius = float(self.scenario.agent_radius)
        try:
            d_act = sep_distance if self.tracking.active else 0.0
            self.separation = MeasuredSeparation(d_act, 2.0 * radius, sep_lag, 1.0)
        except ValueError as exc:
            raise FormationError(f"parameter track_sep_distance: {exc}") from None
        self.neighbour_vehicles = StepInbox()
        self.is_leader = self.index in self.scenario.leaders
        self.law: FormationLaw | None = None
        self.obstacles = ObstacleField(self.scenario.obstacles)
        self.step_k = 0
        self.last_stamp = 0.0
        self.started = False
        self.clock_start = 0.0  # real time: the scenario time of the first virtual-leader sample heard
        self.waiting_since = time.monotonic()  # real time: see ready_to_fly()
        self.undiscovered: list[str] | None = None  # topics whose publishers are still unknown
        self.dropped: dict[str, int] = {}
        self.states = StepInbox()
        self.vl_inbox = StepInbox()
        self.affine_inbox = StepInbox()
        self.vl_heard = time.monotonic()  # the newest virtual-leader message (re-sends too) [monotonic s]
        self._last_watch = self.vl_heard  # the last watch_virtual_leader round [monotonic s]
        #: with no virtual leader left: the reference this agent flies, and whom the last sample listed
        self.leaderless: LeaderlessReference | None = None
        self.leaderless_listed: list[int] = []
        self.in_safe_end = False
        self.ignored_vl = 0
        # replica terms (formation_ros.epoch): a sample of an older term than heard is a stale replica's
        self.vl_gate = EpochGate(names.VIRTUAL_LEADER, self._warn_stale)
        self.affine_gate = EpochGate(names.AFFINE, self._warn_stale)
        self.nominal_gate = EpochGate(names.NOMINAL, self._warn_stale)
        self.realtime = self.mode == "realtime"
        stream_in = qos.stream_subscription(self.realtime)

        self.pub_state = auth.publisher(self, AgentState, names.agent_state(self.agent_id), qos.STREAM)
        self.pub_cmd = auth.publisher(self, AccelCommand, names.agent_command(self.agent_id), qos.STREAM)
        self._state_msg = AgentState()
        self._published_step: int | None = None  # lockstep: the step of the last state published
        self._state_key: tuple | None = None  # lockstep: the re-use key of the last state published (auth.publish)
        self._previous_state: AgentState | None = None  # lockstep: the last state of the step before
        self._cmd_msg = AccelCommand(agent_id=self.agent_id)
        self.inputs = inputs
        if inputs is None:
            auth.subscription(self, NominalFormation, names.NOMINAL, self.on_nominal, qos.LATCHED)
            auth.subscription(self, ObstacleArray, names.OBSTACLES, self.on_obstacles, qos.LATCHED)
            # Real-time inputs are aged from their DDS reception time (formation_ros.reception).
            vl_cb, affine_cb, state_cb = (
                with_reception(cb) for cb in (self.on_virtual_leader, self.on_affine, self.on_state)
            )
            # validly signed but physically impossible samples are refused too (a stolen key)
            clock_check, state_check = ClockPlausibility(), plausible_states(self.scenario, [self], self.realtime)
            auth.subscription(self, VirtualLeaderState, names.VIRTUAL_LEADER, vl_cb, stream_in, check=clock_check)
            auth.subscription(self, AffineTransform, names.AFFINE, affine_cb, stream_in)
            for j in range(1, n + 1):
                if j != self.agent_id:
                    auth.subscription(self, AgentState, names.agent_state(j), state_cb, stream_in, check=state_check)
        #: plant: external: (monotonic time measured (real time) or received, AgentSample)
        self.vehicle: tuple[float, object] | None = None
        # lockstep, plant: external: the step whose measured state the agent waits for, and the
        # command of the step being flown (re-sent while it waits)
        self.awaiting_vehicle: int | None = None
        self._command: tuple[np.ndarray, float] | None = None
        # ... and whether its aircraft is armed in GUIDED: only then does the agent report state 0,
        # so the virtual leader starts the clock when every aircraft can fly its first step
        self.vehicle_ready = self.realtime or self.plant != "external"
        if self.plant == "external":
            auth.subscription(
                self,
                AgentState,
                names.vehicle_state(self.agent_id),
                with_reception(self.on_vehicle_state),
                qos.STREAM_FRESHEST if self.realtime else stream_in,
            )
        if self.separation.active:  # D21: the neighbours' aircraft as their bridges measure them
            for j in range(1, n + 1):
                if j != self.agent_id:
                    auth.subscription(
                        self, AgentState, names.vehicle_state(j), with_reception(self.on_neighbour_vehicle), stream_in
                    )
        if inputs is not None:
            inputs.attach(self)  # its subscriptions feed this node; its timer calls on_timer
        elif self.realtime:
            self.create_timer(self.dt, self.realtime_tick, clock=self.wall)
        else:
            self.create_timer(self.resend_period, self.on_timer, clock=self.wall)
        self.publish_state()
        self.get_logger().info(
            f"uav{self.agent_id}: {'leader' if self.is_leader else 'follower'}, {self.method}, {self.mode}, "
            f"{n} agents, dt={self.dt}"
        )

    # ------------------------------------------------------------------ inputs
    def _warn_stale(self, line: str) -> None:
        self.get_logger().warning(line, throttle_duration_sec=5.0)

    def _drop(self, what: str, exc: Exception) -> None:
        self.dropped[what] = self.dropped.get(what, 0) + 1
        self.get_logger().warning(
            f"dropped {what} message ({self.dropped[what]} so far): {exc}", throttle_duration_sec=5.0
        )

    def on_nominal(self, msg: NominalFormation) -> None:
        if not self.nominal_gate.accept(msg.epoch):
            return  # a stale planner replica's latched plan (a late joiner gets every latched copy)
        try:
            plan = nominal_from_msg(msg)
            law = law_from_plan(plan, self.scenario, msg.method or self.method)
        except (BadMessage, FormationError) as exc:
            self._drop("nominal", exc)
            return
        self.accept_nominal(plan, law)

    @property
    def uses_affine(self) -> bool:
        """Whether this agent's law reads the affine sample of each step: a leader (eq. 21), or a
        follower of a law with ``follower_recall`` (formation_core.control.needs_affine)."""
        return self.is_leader if self.law is None else needs_affine(self.law, self.index)

    def accept_nominal(self, plan: NominalPlan, law: FormationLaw) -> None:
        """A validated plan and the law built from it (shared by the agents of one process)."""
        excluded = not np.any(plan.stress[self.index])
        planned = bool(law.leader_mask[self.index])
        if excluded and not planned:
            # Dropped from the plan (the planner lost this aircraft's messages): without stress
            # weights the follower law is undefined, so fly to the own affine target as a
            # leader does (eq. 21) until the planner takes this aircraft back.
            mask = law.leader_mask.copy()
            mask[self.index] = True
            law = dataclasses.replace(law, leader_mask=mask)
        was_leader = self.is_leader if self.law is not None else None
        self.law = law
        self.is_leader = bool(law.leader_mask[self.index])
        if was_leader is not None and was_leader != self.is_leader and not self.core.crashed:
            role = "leader" if self.is_leader else "follower"
            why = " (left out of the plan: tracking its own affine target)" if excluded and not planned else ""
            self.get_logger().warning(f"uav{self.agent_id}: now a {role}{why}, leaders {[i + 1 for i in plan.leaders]}")
        if self.role_param != "auto" and (self.role_param == "leader") != self.is_leader:
            self.get_logger().warning(
                f"parameter role={self.role_param} but the planner made uav{self.agent_id} a "
                f"{'leader' if self.is_leader else 'follower'}: following the planner (Lemma 3 needs its leaders)"
            )
        self.try_advance()

    def on_obstacles(self, msg: ObstacleArray) -> None:
        try:
            self.obstacles = ObstacleField(obstacles_from_msg(msg))
        except BadMessage as exc:
            self._drop("obstacles", exc)

    def accept_obstacles(self, field: ObstacleField) -> None:
        self.obstacles = field

    def on_virtual_leader(self, msg: VirtualLeaderState, arrival: float | None = None) -> None:
        if not self.vl_gate.accept(msg.epoch):
            return
        try:
            sample = virtual_leader_from_msg(msg, self.dim)
        except BadMessage as exc:
            self._drop("virtual_leader", exc)
            return
        self.accept_virtual_leader(sample, [int(a) for a in msg.agents], arrival)

    def accept_virtual_leader(
        self, sample: VirtualLeaderMsgSample, agents: list[int], arrival: float | None = None
    ) -> None:
        """The virtual-leader sample and the agents it counted (``arrival``: monotonic time, default now)."""
        if self.leaderless is not None and self.realtime:  # real time: no step to agree on, follow it again
            self.get_logger().warning(
                f"uav{self.agent_id}: the virtual leader is heard again (step {sample.step}, t = {sample.t:.2f} s): "
                "following it again"
            )
            self.leaderless, self.in_safe_end = None, False
        if self.leaderless is not None:  # lockstep: the swarm steps on without it: never mix its samples in
            self.ignored_vl += 1
            if self.ignored_vl == 1:
                self.get_logger().warning(
                    f"uav{self.agent_id}: a virtual-leader sample (step {sample.step}) after flying on without one: "
                    "ignored (the flight ends without a virtual leader)"
                )
            return
        self.vl_heard = time.monotonic() if arrival is None else arrival
        first = not self.vl_inbox.latest
        self.vl_inbox.put(sample.step, "vl", (sample, agents), time.monotonic() if arrival is None else arrival)
        self.try_advance()
        if first and self.realtime and self.plant == "external" and self.inputs is None:
            # The clock has just started: command the aircraft now, not at this node's next
            # timer tick (0-dt later), so all aircraft leave their start points together.
            self.realtime_tick()

    def on_affine(self, msg: AffineTransform, arrival: float | None = None) -> None:
        # Kept by followers too: a follower promoted to leader (or left out of a re-plan) needs
        # the sample of the very step on which the new plan reaches it.
        if not self.affine_gate.accept(msg.epoch):
            return
        try:
            sample = affine_from_msg(msg, self.dim)
        except BadMessage as exc:
            self._drop("affine", exc)
            return
        self.accept_affine(sample, arrival)

    def accept_affine(self, sample: AffineMsgSample, arrival: float | None = None) -> None:
        self.affine_inbox.put(sample.step, "affine", sample, time.monotonic() if arrival is None else arrival)
        self.try_advance()

    def on_vehicle_state(self, msg: AgentState, arrival: float | None = None) -> None:
        """plant: external — the aircraft's measured state (from the MAVLink bridge), received at
        monotonic time ``arrival`` (default now). Real time: the agent dead-reckons it from when
        it was measured, its stamp (:func:`measured_monotonic`), not from its arrival."""
        try:
            sample = agent_state_from_msg(msg, self.dim, self.scenario.num_agents)
        except BadMessage as exc:
            self._drop("vehicle_state", exc)
            return
        if sample.agent_id != self.agent_id:
            self._drop("vehicle_state", BadMessage("agent_id", f"{sample.agent_id} is not this agent"))
            return
        arrival = time.monotonic() if arrival is None else arrival
        if self.realtime:
            self.vehicle = (measured_monotonic(sample.t, arrival), sample)
            return
        self.vehicle = (arrival, sample)
        if not self.vehicle_ready and sample.status == AgentState.STATUS_OK and self.step_k == 0:
            self.vehicle_ready = True
            if self.tracking.active:  # D20: the aircraft's state at the start, as the telemetry has it
                self.measured = (
                    np.array(sample.p[: self.dim], dtype=float),
                    np.array(sample.v[: self.dim], dtype=float),
                )
            self.get_logger().info(f"uav{self.agent_id}: aircraft armed in GUIDED: joining the swarm's clock")
            self.publish_state()
        elif sample.step == self.awaiting_vehicle:
            self.accept_flown_step(sample)

    def on_neighbour_vehicle(self, msg: AgentState, arrival: float | None = None) -> None:
        """D21: a neighbour's aircraft as its bridge measures it (``vehicle_state``: lockstep step
        k; real time its newest sample, received at monotonic time ``arrival``, kept with the
        monotonic time it was measured at)."""
        try:
            sample = agent_state_from_msg(msg, self.dim, self.scenario.num_agents)
        except BadMessage as exc:
            self._drop("neighbour vehicle_state", exc)
            return
        if sample.agent_id == self.agent_id:
            self._drop("neighbour vehicle_state", BadMessage("agent_id", "this agent's own aircraft"))
            return
        arrival = time.monotonic() if arrival is None else arrival
        if self.realtime:  # dated by its measurement, as the agent's own aircraft (measured_monotonic)
            arrival = measured_monotonic(sample.t, arrival)
        self.neighbour_vehicles.put(sample.step, sample.agent_id, sample, arrival)
        if self.realtime:  # the newest sample of each neighbour is all a tick reads (its latest)
            self.neighbour_vehicles.forget_before(sample.step)
        elif sample.step == self.step_k:
            self.try_advance()

    def accept_flown_step(self, sample: AgentSample) -> None:
        """Lockstep, plant: external: the aircraft's state at the end of the step it flew (k + 1)
        replaces the plan's; published as this agent's state k + 1, and the next step may run."""
        p, v = np.array(sample.p[: self.dim], dtype=float), np.array(sample.v[: self.dim], dtype=float)
        if self.tracking.active:  # D20: the agent's own state stays its plan
            self.measured = (p, v)
        else:
            self.core.p, self.core.v = p, v
        if sample.crashed and not self.core.crashed:
            self.get_logger().error(f"uav{self.agent_id}: the aircraft reports a crash")
            self.core.crash()
        self.awaiting_vehicle = None
        self._command = None
        self._enter_step(sample.step)
        self.try_advance()

    def on_state(self, msg: AgentState, arrival: float | None = None) -> None:
        try:
            sample = agent_state_from_msg(msg, self.dim, self.scenario.num_agents)
        except BadMessage as exc:
            self._drop("state", exc)
            return
        self.accept_state(sample, arrival)

    def accept_state(self, sample: AgentSample, arrival: float | None = None) -> None:
        """Another agent's validated state (from DDS, or in-process from an agent of this process)."""
        self.states.put(sample.step, sample.agent_id, sample, time.monotonic() if arrival is None else arrival)
        if not self.realtime and sample.step == self.step_k:
            self.try_advance()

    # ------------------------------------------------------------------ stepping
    def _neighbours(self, samples, at: float | None = None) -> dict[int, NeighbourSample]:
        """Neighbour samples for the core; in real time dead-reckoned to this agent's time ``at``
        (their stamps differ by up to a period: 4.5 m at 45 m/s)."""
        others = [s for s in samples if s.agent_id != self.agent_id]
        if at is None or not others:
            return {s.agent_id - 1: NeighbourSample(p=s.p, v=s.v, a=s.a, crashed=s.crashed) for s in others}
        # All at once (a row per neighbour): the same arithmetic as advance_point on each sample,
        # element for element, without 2 x 7 numpy calls per neighbour (50 agents: 49 each tick).
        age = np.array([[at - s.t] for s in others])
        p_all, v_all = advance_point(
            np.array([s.p for s in others]), np.array([s.v for s in others]), np.array([s.a for s in others]), age
        )
        crashed = [s.crashed for s in others]  # a property: read once per sample, not three times
        return {
            s.agent_id - 1: NeighbourSample(p=s.p, v=s.v, a=s.a, crashed=True)
            if dead
            else NeighbourSample(p=p_all[row], v=v_all[row], a=s.a, crashed=False)
            for row, (s, dead) in enumerate(zip(others, crashed, strict=True))
        }

    def try_advance(self) -> None:
        """Lockstep: run step k as soon as everything it needs for k has arrived.

        With no virtual leader left nothing else triggers the next step (its sample is this
        agent's own): step on while the inputs of the next one are in already."""
        while self._advance_once() and self.leaderless is not None:
            pass

    def _advance_once(self) -> bool:
        """One lockstep step if its inputs are in; True when it was taken."""
        if self.realtime or self.law is None or self.step_k >= self.scenario.steps or self.awaiting_vehicle is not None:
            return False
        k = self.step_k
        entry = self.vl_inbox.get(k, "vl")
        if entry is None and self.leaderless is not None:
            entry = (self._leaderless_sample(k), self.leaderless_listed)
        if entry is None:
            return False
        vl, listed = entry
        expected = [a for a in listed if a != self.agent_id]
        if not self.states.have_all(k, expected):
            return False
        wants_affine = self.uses_affine
        affine = self.affine_inbox.get(k, "affine") if wants_affine else None
        if wants_affine and affine is None and self.leaderless is not None:
            affine = self.leaderless.affine_at(k * self.dt)
        if wants_affine and affine is None:
            return False
        bucket = self.states.at(k)
        measured = None
        if self.separation.active:  # D21: the live neighbours' aircraft at k too, in id order
            flying = sorted(a for a in expected if not bucket[a].crashed)
            if not self.neighbour_vehicles.have_all(k, flying):
                return False
            ships = (self.neighbour_vehicles.get(k, a) for a in flying)
            measured = [(np.array(s.p[: self.dim], dtype=float), np.array(s.v[: self.dim], dtype=float)) for s in ships]
        others = self._neighbours(bucket[a] for a in expected)
        p_k, v_k = self.core.p.copy(), self.core.v.copy()
        self.core.step(self.law, others, affine, vl.p, vl.v, vl.a, self.obstacles, k * self.dt, self.dt)
        if self.plant == "external" and not self.core.crashed:
            # The aircraft flies the step: command the acceleration that takes it to the plan's
            # velocity, and publish state k + 1 once its measured state arrives (accept_flown_step).
            # With plan tracking (D20) the plan's acceleration plus the pull onto the plan.
            self.awaiting_vehicle = k + 1
            u = (self.core.v - v_k) / self.dt
            if self.tracking.active:
                along = self.law.u_along if self.track_clip_along else None
                u_sep = None
                if measured is not None:
                    sep = dataclasses.replace(self.separation, u_max=float(self.law.u_max), u_along=self.law.u_along)
                    u_sep = sep.command(*self.measured, measured, self.obstacles, k * self.dt)
                u = self.tracking.command(u, p_k, v_k, *self.measured, along, u_sep, float(self.law.u_max))
            self._command = (u, k * self.dt)
            self.publish_command()
            return True
        self._enter_step(k + 1)
        return True

    def _enter_step(self, k: int) -> None:
        """Lockstep: this agent now holds its state k; the inputs of earlier steps go, and it says so."""
        self.step_k = k
        self.states.forget_before(k)
        self.vl_inbox.forget_before(k)
        self.affine_inbox.forget_before(k)
        self.neighbour_vehicles.forget_before(k)
        self.publish_state()

    # ------------------------------------------------------------------ no virtual leader left
    def watch_virtual_leader(self, now: float) -> None:
        """No message from any virtual-leader replica for ``vl_timeout``: say so and fly on without
        it (the module's docstring). Lockstep: only while this agent waits for the sample of its
        step (a flight under way, not ended)."""
        gap, self._last_watch = now - self._last_watch, now
        if gap > max(STARVED * (self.dt if self.realtime else self.resend_period), STARVED_MIN):
            # this process was not scheduled (a loaded machine): it could not hear anyone, so the
            # gap is not the virtual leader's silence; it is counted again from now
            self.vl_heard = max(self.vl_heard, now)
        if self.leaderless is not None or self.law is None or not self.vl_inbox.latest:
            return
        silent = now - self.vl_heard
        if silent <= self.vl_timeout:
            return
        done = self.step_k >= self.scenario.steps or self.vl_inbox.get(self.step_k, "vl") is not None
        if not self.realtime and done:
            return
        _, _, (vl, listed) = self.vl_inbox.latest["vl"]
        latest_affine = self.affine_inbox.latest.get("affine")
        affine = None if latest_affine is None else latest_affine[2]
        self.leaderless = LeaderlessReference(
            vl.t,
            np.asarray(vl.p, dtype=float),
            np.asarray(vl.v, dtype=float),
            np.asarray(vl.a, dtype=float),
            affine,
            vl.t if affine is None else affine.t,
            self.dead_reckon_time,
            self.scenario.safe_end,
        )
        self.leaderless_listed = list(listed)
        self.get_logger().warning(
            f"uav{self.agent_id}: no virtual leader left: {names.VIRTUAL_LEADER} silent for {silent:.1f} s (its last "
            f"sample: step {vl.step}, t = {vl.t:.2f} s); DEGRADED, flying the last plan with the virtual leader "
            f"dead-reckoned to t = {self.leaderless.t_end:.2f} s, then the safe end: "
            f"{self.scenario.safe_end.describe()}"
        )
        if not self.realtime:
            self.try_advance()

    def _leaderless_sample(self, k: int):
        """Lockstep without a virtual leader: the sample of step k this agent computes itself."""
        t = k * self.dt
        self._note_safe_end(t)
        p, v, a = self.leaderless.virtual_leader(t)
        _, _, (last, _) = self.vl_inbox.latest["vl"]
        return dataclasses.replace(last, step=k, t=t, p=p, v=v, a=a)

    def _note_safe_end(self, t: float) -> None:
        if not self.in_safe_end and self.leaderless.in_safe_end(t):
            self.in_safe_end = True
            self.get_logger().warning(
                f"uav{self.agent_id}: t = {t:.2f} s: dead-reckoning bound of {self.dead_reckon_time:g} s reached; "
                f"flying the safe end: {self.scenario.safe_end.describe()}, the last formation held"
            )

    def ready_to_fly(self, now: float) -> bool:
        """Real time, before the flight: can this agent fly yet? (It reports DEGRADED until then.)

        Only once it holds the plan, has discovered the publishers of the virtual leader and (a
        leader) of the affine stream, (a leader) has received a sample of that stream (the
        planner's pre-flight A(0), b(0): a writer known is not yet a writer that sends to this
        reader; leaders without it started up to 0.6 s late in real time through MAVLink, flying
        straight while the formation turned), and has received a state from every other agent. The
        virtual leader starts the clock once every agent reports OK. On a lossy link DDS
        discovery takes seconds and is not symmetric (an agent's reader may know a writer that
        does not send to it yet): an agent flying before it hears the others would start late
        or steer by neighbours it never heard, and drag the formation along (docs/reliability.md,
        "Several hosts and link faults"). After ``READY_TIMEOUT`` it reports OK anyway: an
        aircraft that never shows up must not ground the swarm.
        """
        if self.undiscovered is None:
            self.undiscovered = [names.VIRTUAL_LEADER] + ([names.AFFINE] if self.uses_affine else [])
        if self.undiscovered:
            self.undiscovered = [t for t in self.undiscovered if self.count_publishers(t) == 0]
        others = range(1, self.scenario.num_agents + 1)
        unheard = [j for j in others if j != self.agent_id and j not in self.states.latest]
        # a leader also needs the transform stream to reach it (the planner's pre-flight samples)
        no_affine = [names.AFFINE] if self.uses_affine and self.affine_inbox.latest.get("affine") is None else []
        if self.law is not None and not self.undiscovered and not unheard and not no_affine:
            return True
        if now - self.waiting_since > READY_TIMEOUT:
            missing = sorted(set(self.undiscovered + no_affine)) + [names.agent_state(j) for j in unheard]
            missing += [] if self.law is not None else [names.NOMINAL]
            self.get_logger().warning(f"still missing {missing} after {READY_TIMEOUT:g} s: flying anyway", once=True)
            return True
        return False

    def realtime_tick(self, now: float | None = None) -> None:
        """Real time: integrate from this aircraft's own state time to now with the freshest data.

        Scenario time is the virtual leader's latest stamp plus its age. The step covers the
        time actually elapsed since the last state (a late timer never makes the aircraft fall
        behind), with the leader's affine sample and the virtual leader aged to the state's
        time; neighbours older than ``neighbour_timeout`` are dropped. ``now``: the monotonic
        time of the tick (the agents of one process tick at one instant); default: now. The
        agents of one process may hand the step itself to the process (:meth:`ProcessInputs.defer`),
        which steps them together and then calls :meth:`finish_realtime_step`.
        """
        now = time.monotonic() if now is None else now
        if self.law is None or not self.vl_inbox.latest:
            # Ready to fly: the virtual leader starts the clock once every agent is heard and
            # reports OK, so an agent says DEGRADED until it can fly (ready_to_fly), and an
            # agent of an external plant only speaks once its aircraft's telemetry arrives.
            if self.plant != "external" or (self.vehicle is not None and now - self.vehicle[0] < VEHICLE_TIMEOUT):
                self.publish_state(degraded=not self.ready_to_fly(now))
            return
        _, vl_arrival, (vl, _) = self.vl_inbox.latest["vl"]
        self.watch_virtual_leader(now)
        t_now = vl.t + (now - vl_arrival)
        if not self.started:
            self.started = True
            self.clock_start = vl.t
            late = max(0.0, vl.t - self.last_stamp)
            if self.plant != "external":
                # The clock started before this agent heard it (its first samples lost or late):
                # the aircraft has flown on at its velocity meanwhile, as its neighbours assume
                # when they dead-reckon its last state, rather than waited at its start point.
                self.core.p = self.core.p + self.core.v * late
            self.last_stamp += late
        stale = now - vl_arrival > self.neighbour_timeout
        if self.plant == "external":
            if self.vehicle is None or now - self.vehicle[0] > VEHICLE_TIMEOUT:
                self.get_logger().warning("no vehicle telemetry: not commanding", throttle_duration_sec=2.0)
                self.publish_state(degraded=True)  # no telemetry: keep the last command, say so
                return
            stale = stale or now - self.vehicle[0] > self.neighbour_timeout
            # The aircraft's measured state replaces the integrated one, dead-reckoned to now.
            measured, meas = self.vehicle
            if meas.crashed:
                if not self.core.crashed:
                    self.get_logger().error(f"uav{self.agent_id}: the aircraft reports a crash")
                    self.core.crash()
                self.publish_state()
                return
            if self.tracking.active:  # D20 in real time: the plan flies on, the aircraft tracks it
                h = self._realtime_plan_step(meas, now - measured, t_now)
                if h is None:
                    return
            else:
                self.core.p, self.core.v = advance_point(meas.p, meas.v, meas.a, now - measured)
                self.last_stamp, h = t_now, self.dt  # plan one step ahead from the measured state
        else:
            h = min(t_now - self.last_stamp, 3.0 * self.dt)
            if h < 0.2 * self.dt:
                return
        if self.inputs is not None and self.inputs.shares_step(self, self.last_stamp, h):
            # Stepped with an agent of this process that ticked before it, from the same time by
            # the same step: the group's step reads that agent's neighbour view (from the same
            # table, at the same time), never this one's, so it is not built (49 per tick at K = 50).
            others: dict[int, NeighbourSample] = {}
        else:
            fresh = self.states.fresh(now, self.neighbour_timeout)
            others = self._neighbours(fresh.values(), at=self.last_stamp)
        affine = None
        latest = self.affine_inbox.latest.get("affine")
        if self.leaderless is not None and self.leaderless.affine is not None and latest is not None:
            latest = (latest[0], latest[1], self.leaderless.affine_at(self.last_stamp))
        if self.uses_affine:
            if latest is None:
                # No transform sample yet (the first ones lost, or the planner's writer has not
                # matched this reader yet): a fixed-wing aircraft cannot wait in place for it
                # (its followers would fly into it), so it coasts at its current velocity.
                if self.plant != "external" or self.tracking.active:  # (with D20: the plan coasts)
                    self.core.p = self.core.p + self.core.v * h
                self.publish_state(degraded=True, t=self.last_stamp + h)
                return
            stale = stale or now - latest[1] > self.neighbour_timeout
        if latest is not None:
            # A follower's law needs no transform, but its neighbours silent for longer than
            # neighbour_timeout stand at their places in the formation (LocalAgent.world).
            # With no virtual leader left, latest[2] is the leaderless reference at this time already.
            affine = advance_affine(latest[2], self.last_stamp - latest[2].t) if self.leaderless is None else latest[2]
        if self.leaderless is None:
            vl_p, vl_v = advance_point(vl.p, vl.v, vl.a, self.last_stamp - vl.t)
            vl_a = vl.a
        else:  # no virtual leader left: the bounded dead reckoning, then the safe end
            self._note_safe_end(self.last_stamp)
            vl_p, vl_v, vl_a = self.leaderless.virtual_leader(self.last_stamp)
            stale = True
        step = RealtimeStep(others, affine, vl_p, vl_v, vl_a, self.last_stamp, h, stale)
        if self.inputs is not None and self.inputs.defer(self, step):
            return
        self.core.step(self.law, others, affine, vl_p, vl_v, vl_a, self.obstacles, self.last_stamp, h)
        self.finish_realtime_step(step)

    def _realtime_plan_step(self, meas: AgentSample, age: float, t_now: float) -> float | None:
        """Plan tracking in real time (agent_node.realtime_tracking): the plan's step of this tick
        (None: the plan is already a step ahead), the aircraft's newest measured state ``meas``
        (received ``age`` s ago) extrapolated to the plan's time as ``self.measured``."""
        p, v, a = (np.array(x[: self.dim], dtype=float) for x in (meas.p, meas.v, meas.a))
        if self._plan_before is None:
            self._held_at = (p, v)
        if self._held_at is not None and np.array_equal(p, self._held_at[0]):
            # The vehicle holds its initial state until it flies its first setpoint (docs/mavlink.md,
            # "Start (real time)"): until its telemetry shows it moving the plan starts over from it,
            # not extrapolated (it stands still whatever its velocity says).
            self.core.p, self.core.v = p, v
            self.last_stamp = t_now
        elif self._held_at is not None:
            # The first sample of the aircraft flying: it left when its bridge released it, before
            # this sample (and before this agent's ticks that still saw it held): the plan starts
            # over from the held state at that time, estimated from how far it has flown since.
            held_p, held_v = self._held_at
            self.core.p, self.core.v = held_p.copy(), held_v.copy()
            self.last_stamp = realtime_tracking.release_time(held_p, held_v, p, t_now - age, self.clock_start)
            self._held_at = None
        h = realtime_tracking.plan_step(self.last_stamp, t_now, self.dt)
        if h is None:
            return None
        self.measured = realtime_tracking.measured_at(p, v, a, age, self.last_stamp, t_now)
        self._plan_before = (self.core.p.copy(), self.core.v.copy())
        return h

    def _neighbour_aircraft(self, t_plan: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """D21 in real time: the live neighbours' newest measured aircraft (within
        ``neighbour_timeout``), extrapolated to the plan's time ``t_plan``, in id order."""
        now = time.monotonic()
        t_now = self.vl_clock(now)
        out = []
        for agent_id in sorted(self.neighbour_vehicles.latest):
            _, arrival, s = self.neighbour_vehicles.latest[agent_id]
            if s.crashed or now - arrival > self.neighbour_timeout:
                continue
            p, v, a = (np.array(x[: self.dim], dtype=float) for x in (s.p, s.v, s.a))
            out.append(realtime_tracking.measured_at(p, v, a, now - arrival, t_plan, t_now))
        return out

    def vl_clock(self, now: float) -> float:
        """Real time: the scenario time at monotonic ``now`` (the virtual leader's newest stamp plus its age)."""
        _, vl_arrival, (vl, _) = self.vl_inbox.latest["vl"]
        return vl.t + (now - vl_arrival)

    def finish_realtime_step(self, step: RealtimeStep) -> None:
        """After the core stepped from ``step.t`` by ``step.h``: count it and publish the new state
        (with plan tracking, D20, the plan's, and the aircraft's tracking command)."""
        self.step_k += 1
        if self.tracking.active and self._plan_before is not None and self.law is not None and not self.core.crashed:
            along = self.law.u_along if self.track_clip_along else None
            sep = dataclasses.replace(self.separation, u_max=float(self.law.u_max), u_along=self.law.u_along)
            neighbours = self._neighbour_aircraft(step.t) if sep.active else []
            self._tracked_u = realtime_tracking.tracking_command(
                self.tracking,
                self._plan_before,
                self.core.v,
                step.h,
                self.measured,
                along,
                sep,
                neighbours,
                self.obstacles,
                step.t,
                float(self.law.u_max),
            )
        self.publish_state(degraded=step.stale, t=step.t + step.h)

    def on_timer(self) -> None:
        """What this node's own timer runs: a real-time step, or the lockstep re-send (of the
        command of the step being flown, while its aircraft's state has not come back)."""
        if self.realtime:
            self.realtime_tick()
            return
        self.watch_virtual_leader(time.monotonic())
        if self._command is not None:
            self.publish_command()
            # Its state of this step too, while the aircraft's next state has not come back: the
            # virtual leader (and a standby) then hears this agent alive, waiting on its plant (a
            # starved or paused vehicle or bridge process), and does not drop it as silent
            # ("load is not loss"; the wait is bounded by its BLOCKED x agent_timeout).
            self.resend_state()
        else:
            self.publish_state()
            if self._previous_state is not None and self._a_neighbour_may_lag():
                self.pub_state.publish(self._previous_state)

    def _a_neighbour_may_lag(self) -> bool:
        """Lockstep: whether an agent may still be at the step before this one and need this
        agent's state of it (re-sent then, see :meth:`publish_state`). Not once every other agent
        the latest virtual-leader sample listed has been heard at this agent's step: they are all
        past it (the virtual leader and the monitor have the state of that step already, since
        this agent stepped on a virtual-leader sample that counted it). Re-sending it anyway cost
        every receiver one more signature check per re-send (docs/benchmarks.md, "Signed
        messages")."""
        if self.leaderless is not None:
            listed = self.leaderless_listed
        else:
            latest = self.vl_inbox.latest.get("vl")
            if latest is None:
                return True
            listed = latest[2][1]
        return not self.states.have_all(self.step_k, [a for a in listed if a != self.agent_id])

    # ------------------------------------------------------------------ outputs
    def publish_state(self, degraded: bool = False, t: float | None = None) -> None:
        """Publish the current state, stamped with its scenario time (k dt in lockstep)."""
        if not self.vehicle_ready:
            return  # lockstep, plant: external: the aircraft is not armed in GUIDED yet
        c = self.core
        if c.crashed:
            status = AgentState.STATUS_CRASHED
        elif degraded or self.leaderless is not None:
            status = AgentState.STATUS_DEGRADED
        else:
            status = AgentState.STATUS_OK
        if t is None:
            t = self.step_k * self.dt if not self.realtime else self.last_stamp
        self.last_stamp = t
        if not self.realtime and self._published_step is not None and self._published_step != self.step_k:
            # Lockstep: the state of the step before is re-sent with the current one. A neighbour
            # still at that step needs it, and this agent, one step ahead, no longer sends it; if
            # the neighbour's reader history lost it (a flood of forgeries on this keyless topic
            # pushes genuine samples out), a re-send of the current state alone would never
            # bring it back and the neighbour would wait until the virtual leader drops it.
            self._previous_state = copy.deepcopy(self._state_msg)
        self._published_step = self.step_k
        agent_state_to_msg(
            self._state_msg,
            agent_id=self.agent_id,
            role=AgentState.ROLE_LEADER if self.is_leader else AgentState.ROLE_FOLLOWER,
            status=status,
            step=self.step_k,
            t=t,
            p=c.p,
            v=c.v,
            a=c.a,
            apf_force=c.apf_force,
        )
        # Lockstep: a re-send of the same state (the same step, status, role and numbers) goes out
        # as the bytes signed for it, which receivers that have it refuse undecoded (auth.REUSE_MAX_AGE)
        key = None if self.realtime else (status, self._state_msg.role, self.step_k, t, *c.p, *c.v, *c.a, c.apf_force)
        self._state_key = key
        auth.publish(self.pub_state, self._state_msg, key)
        if self.inputs is not None:  # the other agents of this process get it without DDS
            self.inputs.publish_local(self._state_msg)
        if self.realtime or self.plant != "external":  # lockstep external: publish_command only
            # real time with plan tracking (D20): the tracking command of the latest tick
            self._send_command(c.u if self._tracked_u is None else self._tracked_u, t)

    def resend_state(self) -> None:
        """Lockstep: the state last published, unchanged (its signed bytes again while
        ``auth.REUSE_MAX_AGE`` allows, then re-signed). Not :meth:`publish_state`: with
        ``plant: external`` the core already holds the plan's prediction of the next step,
        which the swarm never sees."""
        if self._published_step is not None and self.vehicle_ready:
            auth.publish(self.pub_state, self._state_msg, self._state_key)

    def publish_command(self) -> None:
        """Lockstep, plant: external: the command of the step being flown, stamped with its start."""
        if self._command is not None:
            self._send_command(*self._command)

    def _send_command(self, u: np.ndarray, t: float) -> None:
        self._cmd_msg.header.stamp = to_time(t)
        self._cmd_msg.header.frame_id = "map"
        u = np.concatenate((u, np.zeros(3 - self.dim)))
        a = self._cmd_msg.acceleration
        a.x, a.y, a.z = (float(x) for x in u)
        auth.publish(self.pub_cmd, self._cmd_msg, None if self.realtime else (t, a.x, a.y, a.z))


def main(args: list[str] | None = None) -> int:
    return spin_node(AgentNode, "agent", args)


if __name__ == "__main__":
    sys.exit(main())
