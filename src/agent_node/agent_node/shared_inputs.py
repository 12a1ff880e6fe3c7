"""One set of subscriptions for all the agents of one process (``formation launch --agents-per-process K``).

With one agent per OS process every agent subscribes to the N - 1 other agents' states, so a
swarm pays N (N - 1) DDS deliveries per step, each a deserialisation and a Python callback. The
K agents of one :mod:`agent_node.host` process share a :class:`SharedInputs` instead:

* one subscription per remote agent's ``/uav<j>/state`` and one each for the virtual leader,
  the affine transform, the obstacles and the nominal formation, created once per process (on
  the first local agent's node, so the node list stays the same); every message is converted
  and validated once and the sample is handed to each local agent through its ``accept_*``
  methods — the very code its own callbacks run when it is alone in its process;
* the states of the local agents are passed in-process the moment they are published (they
  still go out on DDS for the other processes, the planner, the virtual leader and recorders);
* in real time the local agents share one table of the freshest state per agent
  (:attr:`SharedInputs.states`, a :class:`formation_ros.inbox.StepInbox`): a state is stored once
  per process, not once per local agent, and each agent reads the table at its own tick — what
  K separate inboxes fed by the same deliveries would hold. In lockstep every agent keeps its
  own inbox (the agents may be at different steps and forget steps independently);
* one timer for the process (``timers="shared"``) ticks the local agents — or one timer per
  agent (``timers="per-agent"``), as K separate processes would run them. With the shared timer
  every callback that flies lives on the first agent's node; the host spins the other nodes
  (parameter services only) apart, see :meth:`SharedInputs.is_quiet`;
* in real time, with the shared timer, the agents tick at one instant and the ones flying the
  same law with the same step are stepped by one vectorised call
  (:func:`agent_node.group_step.step_together`, ``stepping="together"``): a synchronous bank of
  10 Hz controllers, each seeing the others' states at the start of the tick, instead of K
  calls of a millisecond each (``stepping="in-turn"``: one after the other, each seeing the
  new states of those before it).
* ``aggregate=True`` (real time, shared timer; ``formation launch`` sets it for K > 1): after each
  tick the process also publishes the states its agents just put on their ``/uav<i>/state``
  topics as one ``/formation/agent_states`` message (formation_msgs/AgentStateArray), and it
  reads the other processes' agents from theirs instead of subscribing to every remote
  ``/uav<j>/state``: one delivery per process and tick instead of one per agent. The per-agent
  topics are published all the same (recorders, ``formation echo``, agents of other launches).

The message of a local agent is converted with the same ``agent_state_from_msg`` a DDS receiver
uses, so the samples the other agents hold are identical either way and a lockstep run stays
equal to the batch simulator.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from collections.abc import Sequence
from typing import TYPE_CHECKING

from formation_core.control import FormationLaw
from formation_core.errors import FormationError
from formation_core.obstacles import ObstacleField
from formation_ros.convert import (
    AgentSample,
    BadMessage,
    NominalPlan,
    affine_from_msg,
    agent_state_from_msg,
    agent_states_from_msg,
    agent_states_to_msg,
    nominal_from_msg,
    obstacles_from_msg,
    virtual_leader_from_msg,
)
from formation_ros.epoch import EpochGate
from formation_ros.inbox import StepInbox
from formation_ros.plan import law_from_plan
from formation_ros.plausibility import ClockPlausibility, plausible_states
from formation_ros.reception import with_reception

from agent_node.group_step import prepare, step_together
from formation_msgs.msg import (
    AffineTransform,
    AgentState,
    AgentStateArray,
    NominalFormation,
    ObstacleArray,
    VirtualLeaderState,
)
from formation_ros import auth, names, qos

if TYPE_CHECKING:
    from rclpy.node import Node

    from agent_node.node import AgentNode, RealtimeStep

TIMERS = ("shared", "per-agent")
STEPPING = ("together", "in-turn")


class SharedInputs:
    """The inputs of the local agents ``agent_ids`` of one process, received once, fanned out.

    Args:
        agent_ids: 1-based ids of the agents that will :meth:`attach` (the others are remote).
        timers: ``shared`` — one timer ticks every local agent; ``per-agent`` — each agent gets
            its own timer.
        stepping: real time with a shared timer: ``together`` — the agents that can are stepped
            by one vectorised call; ``in-turn`` — one after the other.
        aggregate: real time: publish the local agents' states of each tick on
            ``/formation/agent_states`` and read the remote agents from there (needs the shared
            timer; ignored in lockstep).
    """

    def __init__(
        self, agent_ids: Sequence[int], timers: str = "shared", stepping: str = "together", aggregate: bool = False
    ) -> None:
        if timers not in TIMERS:
            raise FormationError(f"timers: must be one of {TIMERS}, got {timers!r}")
        if stepping not in STEPPING:
            raise FormationError(f"stepping: must be one of {STEPPING}, got {stepping!r}")
        if aggregate and timers != "shared":
            raise FormationError("aggregate states: need the shared timer (one message per tick of the process)")
        self.aggregate = aggregate
        self._pub_states = None  # /formation/agent_states, real time with aggregate
        self._states_msg = AgentStateArray()
        self._tick_msgs: dict[int, AgentState] | None = None  # what the local agents published this tick
        self.stepping = stepping
        self._deferred: list[tuple[AgentNode, RealtimeStep]] | None = None
        self._deferred_keys: set[tuple[int, float, float]] = set()  # (law, t, h) of this tick's groups
        if not agent_ids or len(set(agent_ids)) != len(agent_ids):
            raise FormationError(f"agent ids: need distinct ids, got {list(agent_ids)}")
        self.local_ids = tuple(int(i) for i in agent_ids)
        self.timers = timers
        self.agents: list[AgentNode] = []
        self.owner: AgentNode | None = None
        self.dropped: dict[str, int] = {}
        self._vl_gate = EpochGate(names.VIRTUAL_LEADER, self._warn_stale)  # replica terms (formation_ros.epoch)
        self._affine_gate = EpochGate(names.AFFINE, self._warn_stale)
        self._nominal_gate = EpochGate(names.NOMINAL, self._warn_stale)
        self.latest_local: dict[int, AgentSample] = {}
        self._nominal: NominalFormation | None = None
        self._obstacles: ObstacleField | None = None
        self._pending: deque[AgentSample] = deque()
        self._draining = False
        #: real time: the freshest state of every agent, shared by the local agents.
        self.states = StepInbox()
        self.realtime: bool | None = None
        self._prepared = False  # the compiled group step loaded (real time, stepping together)

    # ------------------------------------------------------------------ set-up
    def attach(self, agent: AgentNode) -> None:
        """Register a local agent (called by its constructor); the first one carries the subscriptions."""
        if agent.agent_id not in self.local_ids:
            raise FormationError(f"agent_id {agent.agent_id}: not one of this process's agents {list(self.local_ids)}")
        if any(a.agent_id == agent.agent_id for a in self.agents):
            raise FormationError(f"agent_id {agent.agent_id}: attached twice")
        if self.owner is None:
            self.owner = agent
            self.realtime = agent.realtime
            self._subscribe(agent)
            if self.aggregating:
                self._pub_states = agent.create_publisher(AgentStateArray, names.AGENT_STATES, qos.STREAM)
            if self.timers == "shared":
                agent.create_timer(self._period(agent), self.tick, clock=agent.wall)
        else:
            first = self.owner
            same = (agent.scenario.num_agents, agent.dim, agent.dt, agent.mode) == (
                first.scenario.num_agents,
                first.dim,
                first.dt,
                first.mode,
            )
            if not same:
                raise FormationError(
                    f"uav{agent.agent_id}: its scenario or mode differs from uav{first.agent_id}'s; the agents of "
                    "one process share their inputs and need the same scenario and mode"
                )
        if self.timers == "per-agent":
            agent.create_timer(self._period(agent), agent.on_timer, clock=agent.wall)
        self.agents.append(agent)
        if self.realtime:
            agent.states = self.states  # one table for the process, already holding what arrived
        else:  # what the process already holds, for an agent attached after the others started
            for sample in self.latest_local.values():
                agent.accept_state(sample)
        if self._obstacles is not None:
            agent.accept_obstacles(self._obstacles)
        if self._nominal is not None:
            self._nominal_to([agent], self._nominal)

    def is_quiet(self, node: Node) -> bool:
        """True for the local agents the process's subscriptions and timer do not live on: with a
        shared timer their nodes only serve parameter services and QoS events (and ``/clock`` in
        lockstep), so they need not be in the executor that runs the flight (``spin_nodes``)."""
        return self.timers == "shared" and node is not self.owner and node in self.agents

    @property
    def aggregating(self) -> bool:
        """Whether this process publishes and reads ``/formation/agent_states`` (real time only)."""
        return bool(self.aggregate and self.realtime)

    @staticmethod
    def _period(agent: AgentNode) -> float:
        return agent.dt if agent.realtime else agent.resend_period

    def _subscribe(self, node: AgentNode) -> None:
        stream_in = qos.stream_subscription(node.realtime)
        auth.subscription(node, NominalFormation, names.NOMINAL, self.on_nominal, qos.LATCHED)
        auth.subscription(node, ObstacleArray, names.OBSTACLES, self.on_obstacles, qos.LATCHED)
        # Real-time inputs are aged from their DDS reception time (formation_ros.reception).
        vl_cb, affine_cb = with_reception(self.on_virtual_leader), with_reception(self.on_affine)
        clock_check = ClockPlausibility()  # validly signed but impossible samples (a stolen key)
        state_check = plausible_states(node.scenario, self.agents, node.realtime)
        auth.subscription(node, VirtualLeaderState, names.VIRTUAL_LEADER, vl_cb, stream_in, check=clock_check)
        auth.subscription(node, AffineTransform, names.AFFINE, affine_cb, stream_in)
        if self.aggregating:
            states_cb = with_reception(self.on_states)
            auth.subscription(node, AgentStateArray, names.AGENT_STATES, states_cb, qos.AGGREGATE_FRESHEST)
            return
        state_cb = with_reception(self.on_state)
        for j in range(1, node.scenario.num_agents + 1):
            if j not in self.local_ids:
                auth.subscription(node, AgentState, names.agent_state(j), state_cb, stream_in, check=state_check)

    @property
    def _node(self) -> Node:
        assert self.owner is not None
        return self.owner

    def _drop(self, what: str, exc: Exception) -> None:
        self.dropped[what] = self.dropped.get(what, 0) + 1
        self._node.get_logger().warning(
            f"dropped {what} message ({self.dropped[what]} so far): {exc}", throttle_duration_sec=5.0
        )

    # ------------------------------------------------------------------ timer
    def tick(self) -> None:
        """The process's timer (``timers="shared"``): every local agent's own timer work.

        Real time, ``stepping="together"``: every agent prepares its step at one instant, the
        deferred steps (:meth:`defer`) run grouped by law, time and step length, then each agent
        publishes its new state."""
        if not self.realtime:
            for agent in self.agents:
                agent.on_timer()
            return
        self._tick_msgs = {} if self.aggregating else None
        try:
            self._tick_together()
            if self._tick_msgs:
                msgs = [self._tick_msgs[i] for i in sorted(self._tick_msgs)]
                self._pub_states.publish(agent_states_to_msg(self._states_msg, msgs))
        finally:
            self._tick_msgs = None

    def _tick_together(self) -> None:
        """:meth:`tick` in real time: prepare, step (grouped) and publish every local agent."""
        together = self.stepping == "together"
        self._deferred = [] if together else None
        self._deferred_keys = set()
        now = time.monotonic() if together else None
        try:
            for agent in self.agents:
                agent.realtime_tick(now)
            deferred = self._deferred or []
        finally:
            self._deferred = None
            self._deferred_keys = set()
        groups: dict[tuple[int, float, float], list[tuple[AgentNode, RealtimeStep]]] = {}
        for agent, step in deferred:
            groups.setdefault((id(agent.law), step.t, step.h), []).append((agent, step))
        for members in groups.values():
            first, step = members[0]
            cores = [agent.core for agent, _ in members]
            affines = [s.affine for _, s in members]
            step_together(
                cores, first.law, step.others, affines, step.vl_p, step.vl_v, step.vl_a, first.obstacles, step.t, step.h
            )
        for agent, step in deferred:
            agent.finish_realtime_step(step)
        self.states.forget_before(sys.maxsize)  # only the freshest sample per agent is read

    def _defers(self, agent: AgentNode) -> bool:
        return self._deferred is not None and agent.plant == "ideal" and agent.core.simulate_crashes

    def defer(self, agent: AgentNode, step: RealtimeStep) -> bool:
        """Called by a real-time agent about to step its core: True if the process steps it
        (together with the others, in :meth:`tick`) and calls its ``finish_realtime_step``."""
        if not self._defers(agent):
            return False
        self._deferred.append((agent, step))
        self._deferred_keys.add((id(agent.law), step.t, step.h))
        return True

    def shares_step(self, agent: AgentNode, t: float, h: float) -> bool:
        """True if ``agent``'s step from ``t`` by ``h`` will be deferred into a group that already
        has a member this tick: the group is stepped with its first member's neighbour view
        (:meth:`tick`), so the agent need not build its own."""
        return self._defers(agent) and (id(agent.law), t, h) in self._deferred_keys

    def _store(self, sample: AgentSample, arrival: float, source: int | None = None) -> None:
        """A state for the local agents: into the shared table (real time) or each agent's inbox."""
        if self.realtime:
            self.states.put(sample.step, sample.agent_id, sample, arrival)
            return
        for agent in self.agents:
            if agent.agent_id != source:
                agent.accept_state(sample, arrival)

    # ------------------------------------------------------------------ DDS inputs
    def on_nominal(self, msg: NominalFormation) -> None:
        if not self._nominal_gate.accept(msg.epoch):
            return  # a stale planner replica's latched plan (a late joiner gets every latched copy)
        self._nominal = msg
        self._nominal_to(self.agents, msg)

    def _nominal_to(self, agents: Sequence[AgentNode], msg: NominalFormation) -> None:
        try:
            plan: NominalPlan = nominal_from_msg(msg)
        except BadMessage as exc:
            self._drop("nominal", exc)
            return
        laws: dict[str, FormationLaw | Exception] = {}
        for agent in agents:
            method = msg.method or agent.method
            if method not in laws:
                try:
                    laws[method] = law_from_plan(plan, agent.scenario, method)
                except (BadMessage, FormationError, ValueError) as exc:
                    laws[method] = exc
                    self._drop("nominal", exc)
            law = laws[method]
            if isinstance(law, FormationLaw):
                self._prepare(agent, law)
                agent.accept_nominal(plan, law)

    def _prepare(self, agent: AgentNode, law: FormationLaw) -> None:
        """Real time, stepping together: load the compiled group step with the first plan, before
        the flight (group_step.prepare), not at the first step."""
        if self._prepared or not self.realtime or self.stepping != "together":
            return
        self._prepared = True
        try:
            prepare(law, agent.scenario.nominal, agent.obstacles)
        except (ValueError, FormationError) as exc:  # the flight's own steps will say it again
            self._node.get_logger().warning(f"could not prepare the compiled group step: {exc}")

    def on_obstacles(self, msg: ObstacleArray) -> None:
        try:
            field = ObstacleField(obstacles_from_msg(msg))
        except (BadMessage, FormationError) as exc:
            self._drop("obstacles", exc)
            return
        self._obstacles = field
        for agent in self.agents:
            agent.accept_obstacles(field)

    def _warn_stale(self, line: str) -> None:
        self._node.get_logger().warning(line, throttle_duration_sec=5.0)

    def on_virtual_leader(self, msg: VirtualLeaderState, arrival: float | None = None) -> None:
        if not self._vl_gate.accept(msg.epoch):
            return
        try:
            sample = virtual_leader_from_msg(msg, self._node.dim)
        except BadMessage as exc:
            self._drop("virtual_leader", exc)
            return
        listed = [int(a) for a in msg.agents]
        arrival = time.monotonic() if arrival is None else arrival
        for agent in self.agents:
            agent.accept_virtual_leader(sample, listed, arrival)

    def on_affine(self, msg: AffineTransform, arrival: float | None = None) -> None:
        if not self._affine_gate.accept(msg.epoch):
            return
        try:
            sample = affine_from_msg(msg, self._node.dim)
        except BadMessage as exc:
            self._drop("affine", exc)
            return
        arrival = time.monotonic() if arrival is None else arrival
        for agent in self.agents:
            agent.accept_affine(sample, arrival)

    def on_state(self, msg: AgentState, arrival: float | None = None) -> None:
        """A remote agent's state: converted once for all local agents."""
        try:
            sample = agent_state_from_msg(msg, self._node.dim, self._node.scenario.num_agents)
        except BadMessage as exc:
            self._drop("state", exc)
            return
        if sample.agent_id in self.local_ids:  # a local id on a remote topic: not ours to relay
            self._drop("state", BadMessage("agent_id", f"uav{sample.agent_id} runs in this process"))
            return
        self._store(sample, time.monotonic() if arrival is None else arrival)

    def on_states(self, msg: AgentStateArray, arrival: float | None = None) -> None:
        """Another process's agents (``aggregate``): each element as :meth:`on_state` takes one.

        The process's own message comes back too (a subscription hears its own node's
        publisher): recognised by its ids and skipped before any conversion."""
        if all(s.agent_id in self.local_ids for s in msg.states):
            return
        samples, errors = agent_states_from_msg(msg, self._node.dim, self._node.scenario.num_agents)
        for exc in errors:
            self._drop("state", exc)
        arrival = time.monotonic() if arrival is None else arrival
        for sample in samples:
            if sample.agent_id in self.local_ids:
                self._drop("state", BadMessage("agent_id", f"uav{sample.agent_id} runs in this process"))
                continue
            self._store(sample, arrival)

    # ------------------------------------------------------------------ in-process states
    def publish_local(self, msg: AgentState) -> None:
        """A local agent just published ``msg``: hand it to the other local agents.

        Deliveries are queued and drained iteratively: a delivery can let another agent step
        and publish in turn (lockstep), which must not recurse once per agent.
        """
        try:
            sample = agent_state_from_msg(msg, self._node.dim, self._node.scenario.num_agents)
        except BadMessage as exc:
            self._drop("local state", exc)
            return
        self.latest_local[sample.agent_id] = sample
        if self._tick_msgs is not None:
            self._tick_msgs[sample.agent_id] = msg
        self._pending.append(sample)
        if self._draining:
            return
        self._draining = True
        try:
            while self._pending:
                item = self._pending.popleft()
                self._store(item, time.monotonic(), source=item.agent_id)
        finally:
            self._draining = False
