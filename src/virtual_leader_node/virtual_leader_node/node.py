"""``virtual_leader``: the maneuver clock and the virtual leader (eq. 12), one process.

A thin shell around :class:`formation_core.virtual_leader.VirtualLeader`. It reads the
maneuver from the planner's latched ``/formation/maneuver``, the agents' states (for their
potential-field forces) and publishes :class:`formation_msgs.msg.VirtualLeaderState`.

In ``lockstep`` mode it is also the system's clock: it publishes the sample for step k — and
``/clock = k dt`` — only once every expected agent has reported its state for step k. An agent
that stays silent longer than ``agent_timeout`` (``startup_timeout`` for step 0) is dropped
from the expected set and the swarm goes on without it; the sample lists the agents it counted,
so the agents know whose states to wait for. Load is not loss: an agent whose re-sends are
still heard is alive and waiting for an input of its own, and is dropped only after ``BLOCKED``
timeouts; a watchdog round that came late (this process was not scheduled) restarts the count.
In ``realtime`` mode a wall-clock timer ticks at 1/dt with the freshest forces.

Replicas (``replicas`` > 1, lockstep): every replica subscribes to the same agent states and to
``/formation/virtual_leader``. Rank 0 starts active; a standby (rank r > 0) publishes nothing
and runs the same deterministic computation in shadow: it ticks its own
:class:`~formation_core.virtual_leader.VirtualLeader` for step k once it has heard the active's
sample of step k (with the agents it listed) and holds those agents' states of step k, so its
core is the active's after every completed step. When no sample has come from the active for ``k
x takeover_timeout`` (k = 1, 2, ...: the standby's place after the active's rank,
:func:`formation_ros.epoch.takeover_rank`) (the active re-sends every ``resend_period`` while it
waits), the standby takes over: it continues from the last completed step, publishing step k
(and ``/clock``) once every agent's state of step k is in, exactly as the dead active would
have. Before step 0 the active is legitimately silent (it waits for every agent): a standby
counts its silence from when it could itself have taken step 0 (every subscriber matched and,
lockstep, every agent's state of step 0 in; real time, every agent ready), so an active that
dies before its first sample is replaced as well.

No split brain: every sample carries the publisher's replica term (``epoch``,
:mod:`formation_ros.epoch`); the replica that takes over publishes in a term above every term it
heard. A message of an older term is ignored and logged, and an active that hears a newer term
stands down to standby (a paused or partitioned active that comes back).

In real time a standby cannot shadow by ticking (the active ticks on the freshest forces, which
no other process sees alike): it keeps the active's newest sample and its arrival, and when no
sample came for ``takeover_rank x takeover_timeout`` (``formation launch`` passes 0.3 s in real
time) it copies the active's state from that sample as a restarted one does (below), with the
active's clock (``started_at`` = arrival - t), and continues the clock from the step that is
due. Once the active's samples come, the agents' states reach a real-time standby undecoded and
unverified, only the newest per publisher kept (:class:`formation_ros.auth.Deferral`); a
takeover checks and decodes them first (the forces of its first tick). Its cost is so the
executor's rounds, not the conversions (docs/reliability.md, "What a standby costs").

Restarted (``rejoin``: ``formation launch --respawn``, or by hand with ``-p rejoin:=true``), a
replica starts as a standby whatever its rank and takes the current state from the active's
samples instead of ticking from step 0: after each sample of step k it holds the core's maneuver
time ``tau_k + s_k dt`` (the very operation the active's tick did, bit for bit), the speed scale
``s_k``, the agents the active counted and the step k + 1; the start offset is the leaders' start
centroid of the scenario, as at step 0. (It cannot shadow by ticking: the agents' states of
the steps before its start are gone.) When the active falls silent it takes over from there as any
standby (never from step 0) and ticks on its own.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import copy
import math
import sys
import time

import numpy as np
from formation_core.errors import FormationError
from formation_core.maneuver import Maneuver
from formation_core.scenario import load_scenario
from formation_core.virtual_leader import VirtualLeader, VirtualLeaderSample
from formation_ros.agent_states import subscribe_agent_states
from formation_ros.convert import (
    BadMessage,
    agent_state_from_msg,
    keyframes_from_msgs,
    to_time,
    virtual_leader_from_msg,
    virtual_leader_to_msg,
)
from formation_ros.epoch import ReplicaNode
from formation_ros.inbox import StepInbox
from formation_ros.params import declare_all, reject_changes
from formation_ros.run import spin_node
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from formation_msgs.msg import AgentState, ManeuverPlan, VirtualLeaderState
from formation_ros import auth, names, qos
from virtual_leader_node.parameters import VirtualLeaderParameters

#: Replicated: how many recent steps' states a replica keeps to rewind to when it stands down.
SNAPSHOTS = 200
#: A watchdog round this many resend periods late means the process was not scheduled (a
#: loaded machine, a flood the executor was busy with): the agents' silence is not counted
#: for that gap, neither by a standby (the active's) nor in the lockstep agent timeout.
STARVED = 4.0
#: Lockstep: an agent still heard (re-sending an earlier step) but with no state of the step in
#: progress is dropped only after this many agent timeouts.
BLOCKED = 10.0


class VirtualLeaderNode(ReplicaNode, Node):
    def __init__(self) -> None:
        super().__init__(names.VIRTUAL_LEADER_NODE)
        p = self.params = declare_all(self, VirtualLeaderParameters)
        scenario_path, self.method, self.mode = p.scenario, p.method, p.mode
        self.startup_timeout, self.agent_timeout = p.startup_timeout, p.agent_timeout
        self.resend_period, self.neighbour_timeout, self.max_rate = p.resend_period, p.neighbour_timeout, p.max_rate
        self.wait_for_subscribers, self.aggregate_states = p.wait_for_subscribers, p.aggregate_states
        reject_changes(self)
        self.init_replica(p.replicas, p.replica, p.takeover_timeout)
        self.rejoining = p.rejoin  # restarted: a standby that copies the active's state from its samples
        self.synced = 0  # rejoining: samples copied so far
        if self.rejoining:
            if self.replicas == 1:
                raise FormationError("parameter rejoin: needs replicas > 1 (the state comes from the active replica)")
            self.active = False
        # Steady-clock timers: they must fire while sim time (/clock) stands still waiting for a step.
        self.wall = RosClock(clock_type=ClockType.STEADY_TIME)
        if not scenario_path:
            raise FormationError("parameter scenario: a scenario file is required")
        self.scenario = load_scenario(scenario_path)
        self.dt = self.scenario.dt
        self.dim = self.scenario.dim
        n = self.scenario.num_agents
        self.expected: set[int] = set(range(1, n + 1))
        self.lost: list[int] = []
        self.realtime = self.mode == "realtime"
        self.followed: dict[int, list[int]] = {}  # standby: the active's steps heard, and whom each listed
        self.heard_at: float | None = None  # standby: monotonic time of the active's last sample
        self.gate = self.epoch_gate(names.VIRTUAL_LEADER)
        self.maneuver_gate = self.epoch_gate(names.MANEUVER)
        # replicated: the state before each recent step, to rewind a replica that stands down
        self.snapshots: dict[int, tuple[VirtualLeader | None, set[int], list[int]]] = {}
        self.last_watchdog = time.monotonic()
        self.starved = 0  # watchdog rounds that came STARVED x resend_period late
        self.waiting_alive = 0  # watchdog rounds past the timeout that waited on agents still heard
        self.core: VirtualLeader | None = None
        self.maneuver: Maneuver | None = None
        self.revision = -1
        self.step_k = 0
        self.started_at = 0.0  # real time: the monotonic time of step 0
        self.waiting_since = time.monotonic()
        self.states = StepInbox()
        # real-time standby: the states held undecoded while the active's samples come; its newest one
        self.deferral = auth.Deferral() if self.replicas > 1 and self.realtime else None
        self._newest: tuple[VirtualLeaderState, float] | None = None
        self.status: dict[int, int] = {}  # real time: each agent's latest reported status (ready or not)
        self.dropped = 0
        self._msg = VirtualLeaderState()
        self._clock = Clock()
        self.pub = auth.publisher(self, VirtualLeaderState, names.VIRTUAL_LEADER, qos.STREAM)
        self.pub_clock = self.create_publisher(Clock, names.CLOCK, qos.CLOCK) if not self.realtime else None
        auth.subscription(self, ManeuverPlan, names.MANEUVER, self.on_maneuver, qos.LATCHED)
        stream_in = qos.stream_subscription(self.realtime)
        subscribe_agent_states(
            self, n, self.on_state, stream_in, self.aggregate_states, self.realtime, defer=self.deferral
        )
        if self.replicas > 1:
            auth.subscription(self, VirtualLeaderState, names.VIRTUAL_LEADER, self.on_replica, stream_in)
        if self.realtime:
            self.tick_timer = self.create_timer(self.tick_period(), self.realtime_tick, clock=self.wall)
        else:
            self.create_timer(self.resend_period, self.watchdog, clock=self.wall)
            if self.max_rate > 0.0:
                self.create_timer(1.0 / self.max_rate, self.try_tick, clock=self.wall)
        self.last_tick = 0.0
        role = f", {self.replica_banner()}" if self.replicas > 1 else ""
        self.get_logger().info(
            f"virtual leader: {self.method}, {self.mode}, {n} agents, {self.scenario.steps} steps{role}"
        )

    # ------------------------------------------------------------------ inputs
    def on_maneuver(self, msg: ManeuverPlan) -> None:
        if not self.maneuver_gate.accept(msg.epoch):
            return  # a stale planner replica's latched maneuver: logged by the gate
        try:
            maneuver = Maneuver(keyframes_from_msgs(msg.keyframes, self.dim))
        except (BadMessage, FormationError) as exc:
            self.get_logger().error(f"ignoring maneuver revision {msg.revision}: {exc}")
            return
        self.maneuver = maneuver
        self.revision = msg.revision
        if self.core is not None:
            self.core.maneuver = maneuver
        self.try_tick()

    def tick_period(self) -> float:
        """Real time: the period of ``realtime_tick``: dt for an active; for a standby the largest
        fraction ``takeover_timeout / m`` not above 2 dt. A real-time standby's timer is reset by
        every sample of the active (:meth:`on_replica`), so it fires only once the active has been
        silent that long: a standby that follows a live active is not woken by it, and a dead one
        is detected ``m`` firings after its last sample, at the takeover time itself (the 2 dt
        bound keeps the firings well inside the starvation check's ``STARVED`` dt)."""
        if self.active or self.replicas == 1:
            return self.dt
        return self.takeover_timeout / math.ceil(self.takeover_timeout / (2.0 * self.dt) - 1e-9)

    def _retime_ticks(self) -> None:
        """Real time: the tick period of this replica's role (after a takeover or a stand-down)."""
        if self.realtime:
            self.tick_timer.timer_period_ns = round(self.tick_period() * 1e9)

    def on_replica(self, msg: VirtualLeaderState) -> None:
        """The active's sample of a step (and whom it counted), for a standby; an active ignores its
        own echo and stands down on hearing a newer term; any replica ignores an older term."""
        if self.active and int(msg.epoch) == self.epoch:
            return  # our own
        if not self.gate.accept(msg.epoch):
            return  # a stale replica: logged by the gate
        if self.active:
            self.active = False
            self.followed.clear()
            if self.deferral is not None:
                self.deferral.hold_again()
            at = self.step_k
            self._rewind(int(msg.step))
            self._retime_ticks()
            self.get_logger().warning(
                f"replica term {msg.epoch} is active (step {msg.step}), above this replica's term {self.epoch}: "
                f"standing down to standby at step {at}, rewound to step {self.step_k} (wall clock {time.time():.3f})"
            )
        if self.realtime and not (self.rejoining and self.synced == 0):
            # the state is copied from the newest sample only when this replica takes over
            if self.maneuver is None:
                return
            self._newest = (msg, time.monotonic())
            if self.deferral is not None and not self.deferral.deferring:
                self.deferral.hold_again()  # the active is heard: its inputs wait until a takeover
            self.last_watchdog = self._newest[1]  # this process is scheduled (the starvation check)
            self.tick_timer.reset()  # the silence check fires only once the active is silent (tick_period)
        elif (self.rejoining or self.realtime) and not self._rejoin_from(msg):
            return  # no maneuver yet, or an old sample of the active's history
        self.heard_at = time.monotonic()
        step = int(msg.step)
        if not self.realtime and step >= self.step_k and step not in self.followed:
            self.followed[step] = sorted(int(a) for a in msg.agents)
            self.try_tick()

    def _rejoin_from(self, msg: VirtualLeaderState, arrival: float | None = None) -> bool:
        """Restarted: take the active's state after its sample ``msg`` (see the module's docstring);
        False while the latched maneuver has not arrived yet (the next sample or re-send retries)."""
        if self.maneuver is None or (not self.realtime and int(msg.step) < self.step_k - 1):
            return False
        try:
            vl = virtual_leader_from_msg(msg, self.dim)
        except BadMessage as exc:
            self.get_logger().warning(f"rejoin: dropped virtual-leader message: {exc}")
            return False
        sc = self.scenario
        leaders = [sc.p0[i] for i in sorted(sc.leaders)]
        adaptive = self.method == "proposed" and sc.virtual_leader
        self.core = VirtualLeader(self.maneuver, sc.nominal, sc.gains, np.mean(leaders, axis=0), adaptive=adaptive)
        self.core.s = float(vl.speed_scale)
        self.core.tau = float(vl.tau)
        self.core.tau += self.core.s * self.dt  # as the active's tick advanced it, bit for bit
        self.expected = {int(a) for a in msg.agents}
        self.lost = [a for a in range(1, sc.num_agents + 1) if a not in self.expected]
        self.last_sample = VirtualLeaderSample(
            t=vl.t, tau=vl.tau, speed_scale=vl.speed_scale, p=vl.p, v=vl.v, a=vl.a, max_force=float(msg.max_apf_force)
        )
        self.last_agents = sorted(self.expected)
        self.step_k = vl.step + 1
        # real time: the active's clock, as heard here
        self.started_at = (time.monotonic() if arrival is None else arrival) - vl.t
        self.followed = {k: v for k, v in self.followed.items() if k > vl.step}
        self.synced += 1
        if self.synced > 1 or not self.rejoining:
            return True
        self.get_logger().warning(
            f"rejoined as a standby: state from the active's sample of step {vl.step} (term {msg.epoch}, maneuver "
            f"time {vl.tau:.3f} s, speed scale {vl.speed_scale:.4f}, agents {self.last_agents}); following from "
            f"step {self.step_k} (wall clock {time.time():.3f})"
        )
        return True

    def _copy_core(self) -> VirtualLeader | None:
        """A copy of the core's state sharing its (immutable) maneuver."""
        if self.core is None:
            return None
        return copy.deepcopy(self.core, {id(self.core.maneuver): self.core.maneuver})

    def _rewind(self, step: int) -> None:
        """Back to the state before ``step`` (a replica standing down follows the active from there)."""
        if step >= self.step_k or step not in self.snapshots:
            return
        core, expected, lost = self.snapshots[step]
        self.core, self.expected, self.lost = core, set(expected), list(lost)
        self.step_k = step
        for k in [k for k in self.snapshots if k >= step]:
            del self.snapshots[k]

    def on_state(self, msg: AgentState) -> None:
        try:
            sample = agent_state_from_msg(msg, self.dim, self.scenario.num_agents)
        except BadMessage as exc:
            self.dropped += 1
            self.get_logger().warning(
                f"dropped state message ({self.dropped} so far): {exc}", throttle_duration_sec=5.0
            )
            return
        arrival = self.deferral.arrival_time() if self.deferral is not None else time.monotonic()
        self.states.put(sample.step, sample.agent_id, sample, arrival)
        self.status[sample.agent_id] = sample.status  # the inbox keeps the first sample of a step
        if not self.realtime and sample.step == self.step_k:
            self.try_tick()

    # ------------------------------------------------------------------ ticking
    def _ensure_core(self, samples) -> bool:
        if self.core is not None:
            return True
        if self.maneuver is None:
            return False
        leaders = [s.p for s in samples if s.role == AgentState.ROLE_LEADER]
        start = np.mean(leaders, axis=0) if leaders else None
        adaptive = self.method == "proposed" and self.scenario.virtual_leader
        self.core = VirtualLeader(self.maneuver, self.scenario.nominal, self.scenario.gains, start, adaptive=adaptive)
        return True

    def _publish(self, sample, step: int, agents: list[int]) -> None:
        virtual_leader_to_msg(self._msg, step=step, sample=sample)
        self._msg.agents = agents
        self._msg.epoch = self.epoch
        self.pub.publish(self._msg)
        if self.pub_clock is not None:
            self._clock.clock = to_time(sample.t)
            self.pub_clock.publish(self._clock)

    def try_tick(self) -> None:
        """Lockstep: publish the sample of step k once every expected agent reported state k.

        A standby ticks, unpublished, every step the active completed (as far as it holds the
        states), with the agents the active listed for it; see the module's docstring."""
        while self._tick_once():
            if self.active:
                return

    def _tick_once(self) -> bool:
        """One lockstep step if it is due and its states are in; True when one was taken."""
        if self.realtime or self.step_k > self.scenario.steps:
            return False
        k = self.step_k
        followed = self.followed.pop(k, None) if not self.active else None
        if not self.active and followed is None:
            return False  # a standby never runs ahead of the active
        if self.active and k == 0 and self.pub.get_subscription_count() < self.subscribers_needed():
            return False  # the watchdog calls again
        if self.active and self.max_rate > 0.0 and time.monotonic() - self.last_tick < 0.999 / self.max_rate:
            return False  # the rate timer calls again
        agents = followed if followed is not None else sorted(self.expected)
        if not self.states.have_all(k, agents) or not self._ensure_core([self.states.at(k)[a] for a in agents]):
            if followed is not None:
                self.followed[k] = followed
            return False
        if self.replicas > 1:
            self.snapshots[k] = (self._copy_core(), set(self.expected), list(self.lost))
            self.snapshots.pop(k - SNAPSHOTS, None)
        if followed is not None:  # the active counted these: so does the standby from now on
            for a in sorted(self.expected - set(agents)):
                self.expected.discard(a)
                self.lost.append(a)
        bucket = self.states.at(k)
        samples = [bucket[a] for a in agents]
        forces = [s.apf_force for s in samples if not s.crashed]
        self.last_sample = self.core.tick(k * self.dt, self.dt, np.asarray(forces, dtype=float))
        self.last_agents = agents
        if self.active:
            self._publish(self.last_sample, k, self.last_agents)
        self.step_k = k + 1
        self.waiting_since = self.last_tick = time.monotonic()
        self.states.forget_before(k if self.replicas == 1 else k - SNAPSHOTS)  # replicated: rewindable
        return True

    def take_over_if_silent(self) -> bool:
        """Standby: become active once the active has been silent for k x ``takeover_timeout`` (k: ``takeover_rank``)
        (counted from its newest sample, or before the first from when this replica could itself
        have taken step 0, :meth:`_ready_to_start`: an active dead before its first sample is replaced too)."""
        if self.active or self.heard_at is None:
            return False
        silent = time.monotonic() - self.heard_at
        # real time, before any replica's first sample: the wait for the active's first tick
        # (lockstep keeps its timeout: its takeover before step 0 is a tested batch track)
        first_sample = self.realtime and self.gate.newest < 0
        if not self.takeover_due(self.gate.newest, silent, first_sample):
            return False
        if self._newest is not None:  # real time: the active's state after its newest sample
            self._rejoin_from(*self._newest)
            self._newest = None
        if self.deferral is not None:
            self.deferral.release()  # the agents' newest states, checked and decoded: the forces
        self.gate.accept(self.become_active(self.gate.newest))
        self._retime_ticks()  # real time: from now on at dt
        self.rejoining = False  # from now on it ticks on its own
        self.followed.clear()
        self.waiting_since = time.monotonic()
        self.get_logger().warning(
            f"takeover: no virtual-leader sample for {silent:.2f} s; replica {self.replica} active in term "
            f"{self.epoch} from step "
            f"{self.step_k} (last completed step {self.step_k - 1}, wall clock {time.time():.3f})"
        )
        return True

    def watchdog(self) -> None:
        """Lockstep: re-send the last sample, and drop agents that stay silent past the timeout.
        A standby only checks whether the active is still heard (and takes over if not)."""
        now = time.monotonic()
        starved = now - self.last_watchdog > STARVED * self.resend_period
        self.last_watchdog = now
        if starved:  # this process was not scheduled (paused, a loaded machine): nobody was silent
            self.starved += 1
            self.waiting_since = now
            if self.heard_at is not None:
                self.heard_at = now
        if not self.active:
            if self.heard_at is None and self._ready_to_start(now):
                self.heard_at = now  # the active would have taken step 0 by now: its silence counts
            if not self.take_over_if_silent():
                return
            self.try_tick()
        if self.step_k > 0 and self.step_k <= self.scenario.steps + 1:
            self._publish(self.last_sample, self.step_k - 1, self.last_agents)
        if self.step_k > self.scenario.steps:
            return
        limit = self.startup_timeout if self.step_k == 0 else self.agent_timeout
        if time.monotonic() - self.waiting_since < limit:
            if self.step_k == 0:
                self.try_tick()  # start as soon as every subscriber has matched
            return
        missing = self.states.missing(self.step_k, sorted(self.expected))
        waited = time.monotonic() - self.waiting_since
        # An agent whose re-sends of an earlier step are still heard is alive, waiting for an
        # input of its own (a neighbour's state its reader lost, on a loaded machine or under a
        # flood): not lost. Only an agent heard from not at all for the timeout is (or any after
        # BLOCKED x the timeout, so a swarm never waits forever on one that cannot go on).
        alive = [a for a in missing if self._heard_within(a, limit) and waited < BLOCKED * limit]
        if alive:
            self.waiting_alive += 1
            self.get_logger().warning(
                f"step {self.step_k}: no state from uav{', uav'.join(map(str, alive))} for {waited:.1f} s, but "
                f"its re-sends are heard: alive, waiting (dropped after {BLOCKED * limit:.0f} s)",
                throttle_duration_sec=5.0,
            )
        missing = [a for a in missing if a not in alive]
        if missing:
            for a in missing:
                self.expected.discard(a)
                self.lost.append(a)
            self.get_logger().warning(
                f"step {self.step_k}: no state from uav{', uav'.join(map(str, missing))} for {limit:.1f} s: "
                f"dropped; flying on with {len(self.expected)} agents (watchdog rounds starved so far: {self.starved})"
            )
            self.try_tick()

    def _heard_within(self, agent: int, limit: float) -> bool:
        """Whether any state of ``agent`` (a re-send included) arrived within ``limit`` s."""
        latest = self.states.latest.get(agent)
        return latest is not None and time.monotonic() - latest[1] < limit

    def subscribers_needed(self) -> int:
        """Subscriptions of ``/formation/virtual_leader`` to wait for before step 0: all of
        ``wait_for_subscribers`` for the first active; a standby (and one that took over) does
        not count the other virtual-leader replicas' (one of them may be dead: killed before it
        subscribed)."""
        if self.replicas == 1 or (self.replica == 0 and self.epoch == 0 and not self.rejoining):
            return self.wait_for_subscribers
        return max(0, self.wait_for_subscribers - (self.replicas - 1))

    def _ready_to_start(self, now: float) -> bool:
        """Whether step 0 may be taken: every subscriber matched and, lockstep, every expected
        agent's state of step 0 in (and the maneuver); real time, every agent heard reporting OK
        (it reports DEGRADED until it holds the plan and has heard the other agents,
        agent_node.node.AgentNode.ready_to_fly), or ``startup_timeout`` passed. A standby asks it
        too: from then on, the active's silence before its first sample is a death (it would
        have published)."""
        if self.step_k != 0 or self.pub.get_subscription_count() < self.subscribers_needed():
            return False
        if not self.realtime:
            return self.maneuver is not None and self.states.have_all(0, sorted(self.expected))
        fresh = self.states.fresh(now, self.neighbour_timeout)
        everyone = all(a in fresh and self.status.get(a) == AgentState.STATUS_OK for a in self.expected)
        return bool(fresh) and (everyone or now - self.waiting_since > self.startup_timeout)

    def realtime_tick(self) -> None:
        """Real time: tick at 1/dt with the freshest forces. The clock starts (t = 0) once every
        agent is heard reporting OK, i.e. ready (or ``startup_timeout`` has passed), so no
        aircraft starts late.

        Scenario time is wall time since that start: step k is published at t0 + k dt. A tick
        the loaded machine delivered late publishes the step that is due, after advancing the
        maneuver through the steps it missed (unpublished). Counting ticks instead would slow
        the reference below the aircraft, which fly in wall time whatever the CPU does: the
        followers would chase a leader frame that lags their own physics.
        """
        now = time.monotonic()
        if self.replicas > 1:
            starved = now - self.last_watchdog > STARVED * self.dt
            self.last_watchdog = now
            if starved and self.heard_at is not None:  # this process was not scheduled: nobody was silent
                self.heard_at = now
            if not self.active and self.heard_at is None and self._ready_to_start(now):
                self.heard_at = now  # the active would have started the clock by now: its silence counts
            if not self.active and not self.take_over_if_silent():
                return  # a standby copies the active's state from its samples (on_replica)
        fresh = self.states.fresh(now, self.neighbour_timeout)
        if self.step_k == 0 and not self._ready_to_start(now):
            return
        if not self._ensure_core(fresh.values()):
            return
        forces = np.asarray([s.apf_force for s in fresh.values() if not s.crashed], dtype=float)
        if self.step_k == 0:
            self.started_at = now
        else:
            due = round((now - self.started_at) / self.dt)  # the timer fires on its dt grid
            if due < self.step_k:
                return  # an early tick: that step is published already
            while self.step_k < due:  # late: the missed steps' reference, not published
                self.core.tick(self.step_k * self.dt, self.dt, forces)
                self.step_k += 1
        sample = self.core.tick(self.step_k * self.dt, self.dt, forces)
        self._publish(sample, self.step_k, sorted(fresh))
        self.step_k += 1


def main(args: list[str] | None = None) -> int:
    return spin_node(VirtualLeaderNode, "virtual_leader", args)


if __name__ == "__main__":
    sys.exit(main())
