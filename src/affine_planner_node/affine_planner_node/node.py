"""``affine_planner``: the formation's plan, in its own process.

At start-up it loads the formation and maneuver, computes the stress matrix and checks
Lemmas 1-3 once — refusing to start, with the failing lemma named, when the formation is
infeasible — and latches the plan (reliable, transient-local):

* ``/formation/nominal`` — nominal configuration, graph, leaders and stress matrix (eqs. 7-11);
* ``/formation/maneuver`` — the keyframes of A(t), b(t).

For every virtual-leader sample (maneuver time tau_k, speed scale s_k) it broadcasts
``/formation/affine``: A(tau_k), b(tau_k) and their time derivatives scaled by s_k (eq. 22),
which the leaders track, and ``/formation/metrics`` for the step. When agents crash or are
dropped it re-plans over the survivors (formation_core.replan: new stress, promoted leaders)
and re-latches the plan. ``/formation/set_maneuver`` replaces the maneuver at run time (in a
signed run only for a call the roster's operator signed: ``formation_ros.signed_services``).

Replicas (``replicas`` > 1): rank 0 starts active; a standby (rank r > 0) follows the active's
state at low cost: it adopts the active's latched plan (``/formation/nominal``: stress, leaders,
edges, who is alive) and maneuver revisions instead of re-planning, computes no stress at start
(no Lemma check, no contingency re-plans: the active did them) and nothing per step but which
step is pending; the agents' states reach it undecoded and unverified, only the newest per
publisher kept (:class:`formation_ros.auth.Deferral`). It hears the active's
``/formation/affine``; when a virtual-leader step has gone unanswered by the active for ``k x
takeover_timeout`` (k = 1, 2, ...: the standby's place after the active's rank,
:func:`formation_ros.epoch.takeover_rank`) it takes over: it checks and decodes the states it
held (a crash, who was heard when), computes the scenario's plan only if it never heard the
active's, latches the plan and the maneuver, answers the pending step as the active would have
(the losses of that step, re-planned if any, the affine sample and the metrics) and serves
``/formation/set_maneuver`` from then on. A loss after a takeover is solved when it happens (no
contingency cache: the same plan, an SDP solve later), and the cumulative accuracy of
``/formation/metrics`` counts from the takeover. Terms (``epoch``,
:mod:`formation_ros.epoch`) as the virtual leader's: the affine samples carry the publisher's
term, a takeover publishes above every term heard, older terms are ignored and logged
(virtual-leader samples too), and an active that hears a newer term stands down.

Restarted (``rejoin``: ``formation launch --respawn``, or by hand with ``-p rejoin:=true``), a
replica starts as a standby whatever its rank, latches nothing, and takes the current plan from
the active's latched ``/formation/nominal`` (stress, leaders, edges; an agent with a zero stress
row is not alive) and its maneuver revision from ``/formation/maneuver``, never the scenario's
start; until it holds the plan it does not take over. It skips the start-up's contingency
re-plans (seconds on a loaded machine: it must be back as a standby quickly), so a loss after it
took over is solved when it happens (an SDP solve instead of a cache hit; the same plan).

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from formation_core.affine import check_formation
from formation_core.centroid_detour import plan_keyframes
from formation_core.errors import FormationError, InfeasibleFormation
from formation_core.liveness import SilenceWatch
from formation_core.maneuver import Keyframe, Maneuver
from formation_core.obstacles import ObstacleField
from formation_core.replan import ContingencyPlans
from formation_core.scenario import load_scenario
from formation_ros.agent_states import subscribe_agent_states
from formation_ros.convert import (
    BadMessage,
    affine_to_msg,
    agent_state_from_msg,
    keyframes_from_msgs,
    nominal_from_msg,
    nominal_to_msg,
    obstacles_from_msg,
    to_time,
    virtual_leader_from_msg,
)
from formation_ros.epoch import ReplicaNode
from formation_ros.inbox import StepInbox
from formation_ros.params import declare_all, reject_changes
from formation_ros.run import spin_node
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node

from affine_planner_node.parameters import PlannerParameters
from formation_msgs.msg import (
    AffineKeyframe,
    AffineTransform,
    AgentState,
    FormationMetrics,
    ManeuverPlan,
    NominalFormation,
    ObstacleArray,
    VirtualLeaderState,
)
from formation_msgs.srv import SetManeuver
from formation_ros import auth, names, qos, signed_services

#: Real time, before the flight: how often the active publishes the start's transform [s].
PREFLIGHT_PERIOD = 0.5


class AffinePlannerNode(ReplicaNode, Node):
    def __init__(self) -> None:
        super().__init__(names.PLANNER_NODE)
        p = self.params = declare_all(self, PlannerParameters)
        scenario_path, self.method, self.mode, self.loss_timeout = p.scenario, p.method, p.mode, p.loss_timeout
        precompute_max, self.aggregate_states = p.contingency_max_agents, p.aggregate_states
        reject_changes(self)
        self.init_replica(p.replicas, p.replica, p.takeover_timeout)
        self.rejoining = p.rejoin  # restarted: a standby without the current plan yet
        if self.rejoining:
            if self.replicas == 1:
                raise FormationError("parameter rejoin: needs replicas > 1 (the plan comes from the active replica)")
            self.active = False
        self.answered = -1  # standby: the newest step the active published a sample of
        self.answered_at = time.monotonic()
        self.pending_since: float | None = None  # standby: when the oldest unanswered step arrived
        self.vl_step = -1
        self.affine_gate = self.epoch_gate(names.AFFINE)
        self.vl_gate = self.epoch_gate(names.VIRTUAL_LEADER)
        # the latched plan and maneuver: a stale replica's copy (an older term) is ignored
        self.nominal_gate = self.epoch_gate(names.NOMINAL)
        self.maneuver_gate = self.epoch_gate(names.MANEUVER)
        if not scenario_path:
            raise FormationError("parameter scenario: a scenario file is required")
        self.scenario = load_scenario(scenario_path)
        sc = self.scenario
        self.n, self.dim = sc.nominal.shape
        # A standby takes the active's latched plan; it checks the scenario's itself only if it
        # must take over without having heard one (check_formation: the SDP, seconds of CPU).
        report = check_formation(sc.nominal, sc.edges, sc.leaders) if self.active else None  # lemma named
        self.stress: np.ndarray | None = None if report is None else report.stress
        self.leaders = list(sc.leaders)
        self.edges = list(sc.edges)
        self.alive = np.ones(self.n, dtype=bool)
        self.watch = SilenceWatch(self.n, self.loss_timeout)  # real time: who is silent, who is back
        self.crashed = self.watch.crashed  # crashed agents never rejoin; silent ones may
        # D23: the proposed method's virtual leader flies the detoured plan (the same keyframes as
        # the batch simulator's make_plan); the virtual-leader node receives them latched
        self.maneuver = Maneuver(plan_keyframes(sc, self.method))
        self.revision = 0
        self.obstacles = ObstacleField(sc.obstacles)
        self.states = StepInbox()
        self._last_vl: VirtualLeaderState | None = None  # standby: the newest sample, answered at a takeover
        # standby: the agents' states held undecoded until a takeover (replicated only)
        self.deferral = auth.Deferral(deferring=not self.active) if self.replicas > 1 else None
        self.collisions = 0
        self.samples = 0
        self.accurate = 0
        self.last_tau = 0.0
        self.realtime = self.mode == "realtime"
        stream_in = qos.stream_subscription(self.realtime)

        self.pub_nominal = auth.publisher(self, NominalFormation, names.NOMINAL, qos.LATCHED)
        self.pub_maneuver = auth.publisher(self, ManeuverPlan, names.MANEUVER, qos.LATCHED)
        self.pub_affine = auth.publisher(self, AffineTransform, names.AFFINE, qos.STREAM)
        self.pub_metrics = self.create_publisher(FormationMetrics, names.METRICS, qos.STREAM)
        self._affine_msg = AffineTransform()
        auth.subscription(self, VirtualLeaderState, names.VIRTUAL_LEADER, self.on_virtual_leader, stream_in)
        auth.subscription(self, ObstacleArray, names.OBSTACLES, self.on_obstacles, qos.LATCHED)
        subscribe_agent_states(
            self, self.n, self.on_state, stream_in, self.aggregate_states, self.realtime, defer=self.deferral
        )
        self.service = (
            signed_services.service(self, SetManeuver, names.SET_MANEUVER, self.on_set_maneuver)
            if self.active
            else None
        )
        if self.replicas > 1:
            auth.subscription(self, AffineTransform, names.AFFINE, self.on_replica, stream_in)
            auth.subscription(self, ManeuverPlan, names.MANEUVER, self.on_replica_maneuver, qos.LATCHED)
            auth.subscription(self, NominalFormation, names.NOMINAL, self.on_replica_plan, qos.LATCHED)
            # a steady-clock timer: it must fire while sim time (/clock) stands still in lockstep;
            # armed only while a step waits for the active's answer (a standby that follows a live
            # active is not woken by it: see _arm_takeover)
            wall = RosClock(clock_type=ClockType.STEADY_TIME)
            self.takeover_timer = self.create_timer(
                min(0.25, self.takeover_timeout / 4), self.take_over_if_silent, clock=wall
            )
            self.takeover_timer.cancel()
        self.contingency = ContingencyPlans(sc.nominal, sc.edges)
        # a standby (restarted or not) re-plans nothing ahead: a loss after a takeover is solved when it happens
        if 0 < self.n <= precompute_max and self.active:
            t0 = time.monotonic()
            feasible = self.contingency.precompute(self.leaders, self.alive)
            self.get_logger().info(
                f"contingency: {feasible} of {self.n} single-agent losses re-planned ahead "
                f"in {time.monotonic() - t0:.2f} s"
            )
        self.publish_plan()
        self.publish_maneuver()
        if self.realtime:
            # Before the flight the leaders must hear the transform stream itself, not only know
            # its writer (agent_node's ready_to_fly): until the virtual leader's first sample the
            # active publishes the start's A(0), b(0) (step 0, t = 0), which a leader also flies
            # on, extrapolated, should the answers to the first steps come late.
            self.preflight_timer = self.create_timer(PREFLIGHT_PERIOD, self.publish_preflight)
        role = f"{self.replica_banner()}, " if self.replicas > 1 else ""
        if report is None:
            self.get_logger().info(f"{role}plan '{sc.name}': {self.n} agents: following the active's latched plan")
        else:
            self._log_lemmas(role, report)

    def _log_lemmas(self, role: str, report) -> None:
        self.get_logger().info(
            f"{role}plan '{self.scenario.name}': {self.n} agents, leaders {[i + 1 for i in self.leaders]}, "
            f"Lemma 1 rank {report.lemma1_rank}, Lemma 2 rank {report.lemma2_rank} "
            f"(min nontrivial eigenvalue {report.lemma2_min_nontrivial_eigenvalue:.3g}), "
            f"Lemma 3 cond(Omega_ff) {report.lemma3_condition_number:.3g}"
        )

    def _plan_from_scenario(self) -> None:
        """A standby taking over that never heard the active's plan: the scenario's, as rank 0 at start."""
        sc = self.scenario
        report = check_formation(sc.nominal, sc.edges, sc.leaders)
        self.stress, self.leaders, self.edges = report.stress, list(sc.leaders), list(sc.edges)
        self._log_lemmas(f"{self.replica_banner()}, no plan heard from the active: ", report)

    # ------------------------------------------------------------------ replicas
    def on_replica(self, msg: AffineTransform) -> None:
        """Standby: the active answered a step. An active ignores its own echo and stands down on
        hearing a newer term; any replica ignores an older term (logged)."""
        if self.active and int(msg.epoch) == self.epoch:
            return
        if not self.affine_gate.accept(msg.epoch):
            return
        if self.active:
            self.active = False
            self.pending_since = None
            if self.deferral is not None:
                self.deferral.hold_again()
            self.get_logger().warning(
                f"replica term {msg.epoch} is active (step {msg.step}), above this replica's term {self.epoch}: "
                f"standing down to standby (wall clock {time.time():.3f})"
            )
        self.answered = max(self.answered, int(msg.step))
        self.answered_at = time.monotonic()
        if self.answered >= self.vl_step:
            self.pending_since = None
            self.takeover_timer.cancel()  # nothing waits for an answer: no silence to time

    def on_replica_maneuver(self, msg: ManeuverPlan) -> None:
        """Standby: adopt a newer maneuver revision the active latched (``set_maneuver``), or the
        maneuver a replica that took over latched (a newer term); an older term's is ignored."""
        newer_term = int(msg.epoch) > self.maneuver_gate.newest
        if self.active or not self.maneuver_gate.accept(msg.epoch):
            return
        if msg.revision <= self.revision and not newer_term:
            return
        try:
            self.maneuver = Maneuver(keyframes_from_msgs(msg.keyframes, self.dim))
        except (BadMessage, FormationError) as exc:
            self.get_logger().error(f"ignoring the active's maneuver revision {msg.revision}: {exc}")
            return
        self.revision = msg.revision

    def on_replica_plan(self, msg: NominalFormation) -> None:
        """Standby: the active's current plan (latched, re-latched on every re-plan), instead of
        re-planning itself; restarted, instead of the scenario's. An older term's is ignored."""
        if self.active or not self.nominal_gate.accept(msg.epoch):
            return
        try:
            plan = nominal_from_msg(msg)
        except BadMessage as exc:
            self.get_logger().error(f"rejoin: ignoring the active's plan: {exc}")
            return
        rows = [plan.row_of(i + 1) for i in range(self.n)]
        self.stress = np.asarray(plan.stress, dtype=float)[np.ix_(rows, rows)]
        index = [i - 1 for i in plan.agent_ids]  # the plan's rows as this node's 0-based agent indices
        self.leaders = [index[r] for r in plan.leaders]
        self.edges = [(index[a], index[b]) for a, b in plan.edges]
        self.alive = np.any(self.stress != 0.0, axis=1)
        if not self.rejoining:
            return
        self.rejoining = False
        self.get_logger().warning(
            f"rejoined as a standby: the active's plan, leaders {[i + 1 for i in self.leaders]}, alive "
            f"uav{[i + 1 for i in range(self.n) if self.alive[i]]}, maneuver revision {self.revision} "
            f"(wall clock {time.time():.3f})"
        )

    def take_over_if_silent(self) -> None:
        """Standby: a virtual-leader step unanswered by the active for k x ``takeover_timeout`` (k: ``takeover_rank``)
        (measured from the later of the step's arrival and the active's last sample): take over."""
        if self.active or self.pending_since is None:
            self.takeover_timer.cancel()  # re-armed by the next step that waits (_arm_takeover)
            return
        if self.rejoining:
            return
        now = time.monotonic()
        silent = now - max(self.pending_since, self.answered_at)
        if not self.takeover_due(self.affine_gate.newest, silent):
            return
        self.affine_gate.accept(self.become_active(self.affine_gate.newest))
        self._affine_msg.epoch = self.epoch
        if self.service is None:
            self.service = signed_services.service(self, SetManeuver, names.SET_MANEUVER, self.on_set_maneuver)
        self.get_logger().warning(
            f"takeover: step {self.vl_step} unanswered for {silent:.2f} s (the active's last sample: step "
            f"{self.answered}); replica {self.replica} active in term {self.epoch}, "
            f"leaders {[i + 1 for i in self.leaders]} "
            f"(wall clock {time.time():.3f})"
        )
        if self.stress is None:
            self._plan_from_scenario()
        held = self.deferral.release() if self.deferral is not None else 0  # crashes, who was heard when
        self.publish_plan()
        self.publish_maneuver()
        if self._last_vl is not None:  # the pending step, as the active would have answered it
            self._answer(self._last_vl)
        self.get_logger().info(f"takeover: {held} held state message(s) checked and decoded")

    # ------------------------------------------------------------------ latched plan
    def publish_plan(self) -> None:
        if not self.active:
            return
        msg = nominal_to_msg(
            NominalFormation(),
            scenario=self.scenario.name,
            method=self.method,
            agent_ids=range(1, self.n + 1),
            nominal=self.scenario.nominal,
            edges=self.edges,
            leaders=self.leaders,
            stress=self.stress,
            agent_radius=self.scenario.agent_radius,
            tracking_tolerance=self.scenario.tracking_tolerance,
            dt=self.scenario.dt,
            t=self.last_tau,
        )
        msg.epoch = self.epoch
        self.pub_nominal.publish(msg)

    def publish_maneuver(self) -> None:
        if not self.active:
            return
        msg = ManeuverPlan()
        msg.header.stamp = to_time(self.last_tau)
        msg.header.frame_id = "map"
        msg.revision = self.revision
        msg.epoch = self.epoch
        msg.dimension = self.dim
        frames = []
        for kf in self.maneuver.keyframes:
            frame = AffineKeyframe()
            frame.t = float(kf.t)
            frame.a = np.asarray(kf.A, dtype=float).ravel().tolist()
            frame.b = np.asarray(kf.b, dtype=float).tolist()
            frames.append(frame)
        msg.keyframes = frames
        self.pub_maneuver.publish(msg)

    # ------------------------------------------------------------------ inputs
    def on_obstacles(self, msg: ObstacleArray) -> None:
        try:
            self.obstacles = ObstacleField(obstacles_from_msg(msg))
        except BadMessage as exc:
            self.get_logger().warning(f"dropped obstacles message: {exc}")

    def on_state(self, msg: AgentState) -> None:
        try:
            sample = agent_state_from_msg(msg, self.dim, self.n)
        except BadMessage as exc:
            self.get_logger().warning(f"dropped state message: {exc}", throttle_duration_sec=5.0)
            return
        arrival = self.deferral.arrival_time() if self.deferral is not None else time.monotonic()
        self.states.put(sample.step, sample.agent_id, sample, arrival)
        if sample.crashed and not self.crashed[sample.agent_id - 1]:
            self.crashed[sample.agent_id - 1] = True
            if self.alive[sample.agent_id - 1]:
                self.lose([sample.agent_id - 1], "crashed")

    def lose(self, indices: list[int], why: str) -> None:
        """Re-plan over the survivors (new stress, promoted leaders) and re-latch the plan."""
        alive = self.alive.copy()
        alive[indices] = False
        self._replan(alive, f"uav{[i + 1 for i in indices]} {why}")

    def rejoin(self, indices: list[int]) -> None:
        """Real time: agents dropped for silence speak again (a healed link): plan them back in.

        The current leaders, promoted ones included, stay leaders, so nobody's role flips twice."""
        alive = self.alive.copy()
        alive[indices] = True
        self._replan(alive, f"uav{[i + 1 for i in indices]} heard again")

    def _replan(self, alive: np.ndarray, why: str) -> None:
        """formation_core.replan over ``alive``; latch the new plan (agents switch roles on it)."""
        t0 = time.monotonic()
        try:
            new = self.contingency.replan(self.leaders, alive)
        except InfeasibleFormation as exc:
            self.get_logger().error(f"{why}: survivors cannot be re-planned: {exc}")
            self.alive = alive
            return
        self.alive, self.stress, self.leaders, self.edges = alive, new.stress, new.leaders, new.edges
        promoted = f", promoted uav{[i + 1 for i in new.promoted]} to leader" if new.promoted else ""
        self.publish_plan()
        self.get_logger().warning(
            f"{why}: re-planned over {int(alive.sum())} agents in {1e3 * (time.monotonic() - t0):.0f} ms, "
            f"leaders {[i + 1 for i in self.leaders]}{promoted}"
        )

    def watch_realtime_losses(self, listed: set[int]) -> None:
        """Real time: an agent unheard for ``loss_timeout`` is lost (re-plan, promote a leader if
        it led); a lost agent heard again that has not crashed rejoins (formation_core.liveness)."""
        heard = {int(s) - 1: arrival for s, (_, arrival, _) in self.states.latest.items()}
        silent, back = self.watch.check(time.monotonic(), heard, listed, self.alive)
        if silent:
            self.lose(silent, f"silent for more than {self.loss_timeout:g} s")
        if back:
            self.rejoin(back)

    def on_virtual_leader(self, msg: VirtualLeaderState) -> None:
        if not self.vl_gate.accept(msg.epoch):
            return  # a stale virtual-leader replica: logged by the gate
        if self.active:
            self._answer(msg)
            return
        # Standby: only which step waits for the active's answer (answered at a takeover).
        step = int(msg.step)
        self._last_vl = msg
        self.last_tau = float(msg.maneuver_time)
        if step >= self.answered and self.pending_since is None:
            # Every virtual-leader message wants an answer, its lockstep re-sends included: the
            # active answers each one. A step the active answered counts again when it is re-sent,
            # because an active killed right after its answer may have reached this standby and
            # not the leaders (one lost datagram, no writer left to repair it): they wait for that
            # step's sample for ever, the virtual leader re-sends it, and only silence is left.
            self.pending_since = time.monotonic()
            self._arm_takeover()
        self.vl_step = max(self.vl_step, step)

    def _arm_takeover(self) -> None:
        """Standby: a step now waits for the active's answer; time its silence from here.

        The takeover timer runs only while a step is pending (it is cancelled when the active's
        answer comes, usually milliseconds after the step): a standby that follows a live active
        spends no timer wake-ups (13 a second in real time, 4 in lockstep), and a dead active is
        detected at the same instants as by a free-running timer, its periods counted from the
        step's arrival (docs/reliability.md, "What a standby costs")."""
        self.takeover_timer.reset()

    def publish_preflight(self) -> None:
        """Real time, before the virtual leader's first sample: the start's transform (step 0,
        t = 0, maneuver time 0 at full speed); once a sample is heard the timer is cancelled."""
        if self.vl_step >= 0:
            self.preflight_timer.cancel()
            return
        if not self.active:
            return
        sample = self.maneuver.time_warped(0.0, 1.0)
        affine_to_msg(self._affine_msg, step=0, t=0.0, tau=0.0, speed_scale=1.0, sample=sample)
        self._affine_msg.epoch = self.epoch
        self.pub_affine.publish(self._affine_msg)

    def _answer(self, msg: VirtualLeaderState) -> None:
        """The active's answer to a virtual-leader sample: losses (re-planned), the affine sample, the metrics."""
        try:
            vl = virtual_leader_from_msg(msg, self.dim)
        except BadMessage as exc:
            self.get_logger().warning(f"dropped virtual-leader message: {exc}")
            return
        listed = {int(a) - 1 for a in msg.agents}
        silent = [i for i in range(self.n) if self.alive[i] and i not in listed]
        if self.realtime:
            self.watch_realtime_losses(listed)
        elif silent:
            self.lose(silent, "stopped reporting")
        sample = self.maneuver.time_warped(vl.tau, vl.speed_scale)
        self.last_tau = vl.tau
        affine_to_msg(self._affine_msg, step=vl.step, t=vl.t, tau=vl.tau, speed_scale=vl.speed_scale, sample=sample)
        self._affine_msg.epoch = self.epoch
        self.pub_affine.publish(self._affine_msg)
        self.vl_step = max(self.vl_step, vl.step)
        self.publish_metrics(vl.step, vl.t, sample, sorted(listed))

    def publish_metrics(self, step: int, t: float, sample, listed: list[int]) -> None:
        """Per-step formation quality from the states of this step (informational)."""
        bucket = self.states.at(step)
        got = [bucket[i + 1] for i in listed if (i + 1) in bucket and not bucket[i + 1].crashed]
        self.states.forget_before(step)
        if not got:
            return
        rows = np.array([s.agent_id - 1 for s in got])
        p = np.array([s.p for s in got])
        p_star = self.scenario.nominal[rows] @ sample.A.T + sample.b
        err = np.linalg.norm(p - p_star, axis=1)
        self.samples += err.size
        self.accurate += int(np.sum(err <= self.scenario.tracking_tolerance))
        msg = FormationMetrics()
        msg.header.stamp = to_time(t)
        msg.header.frame_id = "map"
        msg.step = int(step)
        msg.tracking_error_rms = float(np.sqrt(np.mean(err**2)))
        msg.tracking_error_max = float(err.max())
        msg.track_accuracy_pct = 100.0 * self.accurate / max(self.samples, 1)
        if len(got) > 1:
            dist = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2) + np.diag(np.full(len(got), np.inf))
            msg.min_interagent_distance = float(dist.min())
        else:
            msg.min_interagent_distance = math.inf
        clearance = self.obstacles.clearance(p[:, :2], t) - self.scenario.agent_radius
        msg.min_obstacle_clearance = float(np.min(clearance)) if clearance.size else math.inf
        msg.collisions = int((~self.alive).sum())
        msg.agents_alive = len(got)
        self.pub_metrics.publish(msg)

    # ------------------------------------------------------------------ services
    def on_set_maneuver(self, request: SetManeuver.Request, response: SetManeuver.Response) -> SetManeuver.Response:
        """Replace the maneuver; it starts from the current A, b so the targets do not jump."""
        try:
            offset = self.last_tau if request.relative else 0.0
            frames = keyframes_from_msgs(request.keyframes, self.dim, offset)
            if not frames:
                raise BadMessage("keyframes", "at least one keyframe is required")
            if frames[0].t <= self.last_tau:
                raise BadMessage("keyframes[0].t", f"must be after the current maneuver time {self.last_tau:.3f} s")
            now = self.maneuver.evaluate(self.last_tau)
            maneuver = Maneuver([Keyframe(t=self.last_tau, A=now.A, b=now.b), *frames])
        except (BadMessage, FormationError) as exc:
            response.success = False
            response.message = str(exc)
            return response
        self.maneuver = maneuver
        self.revision += 1
        self.publish_maneuver()
        response.success = True
        response.message = f"maneuver revision {self.revision}: {len(frames)} keyframes from t = {self.last_tau:.2f} s"
        self.get_logger().info(response.message)
        return response


def main(args: list[str] | None = None) -> int:
    return spin_node(AffinePlannerNode, "affine_planner", args)


if __name__ == "__main__":
    sys.exit(main())
