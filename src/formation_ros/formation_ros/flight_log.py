"""Rebuild a :class:`formation_core.result.FlightRecord` from what the nodes published.

Used by ``formation launch`` (live, from its own subscriptions) and ``formation analyze`` (from
a bag), so a distributed run reports with the very metrics and figures of a batch run.

Alignment: every virtual-leader sample is one step k (time t_k, maneuver time tau_k). In
lockstep, agent i's state for step k is the AgentState with ``step == k``; in real time, its
states interpolated (by their own scenario-time stamps) to t_k. The planned positions come
from the affine sample of step k and the nominal configuration of the plan.

Crash semantics match the batch simulator: an agent that collides at sample k reports
``STATUS_CRASHED`` from step k + 1 on, so ``crashed[k]`` is read from the state of step k + 1.
An agent whose states stop (killed process, lost link) is counted as lost from its first
missing step, and its last position is held. In real time an agent whose first state comes
after the first steps is held at that state before it (a late start, not a loss), and gaps
inside an agent's states are interpolated.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from formation_core.result import FlightRecord

from formation_ros.convert import AffineMsgSample, AgentSample, NominalPlan, VirtualLeaderMsgSample
from formation_ros.ids import format_ids


@dataclass
class FlightLog:
    """Accumulates messages; ``record()`` aligns them on the virtual leader's steps."""

    realtime: bool = False
    plan: NominalPlan | None = None
    obstacles: list = field(default_factory=list)
    vl: dict[int, VirtualLeaderMsgSample] = field(default_factory=dict)
    affine: dict[int, AffineMsgSample] = field(default_factory=dict)
    states: dict[int, dict[int, AgentSample]] = field(default_factory=dict)  # step -> id -> sample
    latest: dict[int, AgentSample] = field(default_factory=dict)
    series: dict[int, list[AgentSample]] = field(default_factory=dict)  # real time: id -> samples by time
    meta: dict = field(default_factory=dict)
    vl_agents: dict[int, list[int]] = field(default_factory=dict)  # step -> the agents the sample lists
    extrapolate: float = 1.0  # real time: largest gap [s] bridged past an agent's newest sample

    def add_plan(self, plan: NominalPlan) -> None:
        if self.plan is None:
            self.plan = plan  # the first (start-up) plan defines nominal, edges and leaders

    def add_obstacles(self, obstacles: list) -> None:
        known = {o.id for o in self.obstacles}
        for o in obstacles:  # keep every obstacle ever seen (sudden ones included)
            if o.id not in known:
                self.obstacles.append(o)
                known.add(o.id)
            else:
                self.obstacles = [o if old.id == o.id else old for old in self.obstacles]

    def add_state(self, sample: AgentSample) -> None:
        self.states.setdefault(sample.step, {}).setdefault(sample.agent_id, sample)
        self.latest[sample.agent_id] = sample
        if self.realtime:
            series = self.series.setdefault(sample.agent_id, [])
            if not series or sample.t > series[-1].t:
                series.append(sample)

    def add_virtual_leader(self, sample: VirtualLeaderMsgSample) -> None:
        self.vl.setdefault(sample.step, sample)

    def add_affine(self, sample: AffineMsgSample) -> None:
        self.affine.setdefault(sample.step, sample)

    def end_at(self, last_step: int) -> None:
        """Forget the virtual-leader and affine samples of steps after ``last_step`` (the
        scenario's last): a real-time virtual leader ticks on while the launcher ends the flight,
        one to a few steps depending on how the processes are scheduled, and those steps are
        past the flight (its report and record cover the scenario's steps, no more)."""
        for steps in (self.vl, self.affine, self.vl_agents):
            for k in [k for k in steps if k > last_step]:
                del steps[k]

    @property
    def last_complete_step(self) -> int:
        """Largest k such that steps 0..k all have a virtual-leader and an affine sample."""
        k = -1
        while (k + 1) in self.vl and (k + 1) in self.affine:
            k += 1
        return k

    def coverage(self) -> str:
        """What arrived, for an error message: each step topic's received steps as ranges."""
        return "; ".join(
            f"{what} steps {format_ids(sorted(got)) or 'none'}"
            for what, got in (("virtual-leader", self.vl), ("affine", self.affine))
        )

    def steps(self) -> list[int]:
        """The steps the record covers: 0..last_complete_step in lockstep; in real time (where a
        best-effort link may drop a sample) every step with both a virtual-leader and an
        affine sample."""
        if self.realtime:
            return sorted(set(self.vl) & set(self.affine))
        return list(range(self.last_complete_step + 1))

    def states_at(self, k: int) -> dict[int, AgentSample]:
        """Lockstep: the states of step k. Real time: each agent's state interpolated linearly
        (by its own time stamp) to the virtual leader's time t_k; agents without a sample on
        both sides of t_k are missing."""
        if not self.realtime:
            return self.states.get(k, {})
        if k not in self.vl:
            return {}
        t = self.vl[k].t
        out = {}
        for agent_id, series in self.series.items():
            times = np.array([s.t for s in series])
            j = int(np.searchsorted(times, t))
            if j < len(series) and times[j] == t:
                s0 = s1 = series[j]
                w = 1.0
            elif 0 < j < len(series):
                s0, s1 = series[j - 1], series[j]
                w = (t - s0.t) / (s1.t - s0.t)
            elif j == len(series) and t - times[-1] <= self.extrapolate:
                last = series[-1]  # dead-reckon the newest sample a little
                out[agent_id] = replace(last, step=k, t=t, p=last.p + last.v * (t - last.t))
                continue
            else:
                continue
            out[agent_id] = AgentSample(
                agent_id=agent_id,
                role=s1.role,
                status=s0.status if w < 1.0 else s1.status,
                step=k,
                t=t,
                p=(1 - w) * s0.p + w * s1.p,
                v=(1 - w) * s0.v + w * s1.v,
                a=s1.a,
                apf_force=s1.apf_force,
            )
        return out

    @staticmethod
    def _hold_late_joiners(p: np.ndarray, v: np.ndarray, missing: np.ndarray) -> None:
        """Real time: an agent whose first state is stamped after the first steps (its process
        was slow to start) is held at that first state before it, not counted as lost. Gaps
        inside its series are interpolated by ``states_at``; only the end of its states loses it."""
        for i in range(p.shape[1]):
            seen = np.flatnonzero(~missing[:, i])
            if seen.size and seen[0] > 0:
                first = seen[0]
                p[:first, i] = p[first, i]
                v[:first, i] = v[first, i]
                missing[:first, i] = False

    def record(self, agent_radius: float | None = None, tracking_tolerance: float | None = None) -> FlightRecord:
        """The flight as a FlightRecord over steps 0..last_complete_step."""
        if self.plan is None:
            raise ValueError("nominal: no NominalFormation received: cannot align the flight")
        plan = self.plan
        n, d = plan.nominal.shape
        index = self.steps()
        if not index:
            raise ValueError(
                f"virtual_leader: no complete step (virtual-leader + affine sample) received: {self.coverage()}"
            )
        K = len(index)
        t = np.array([self.vl[k].t for k in index])
        p = np.full((K, n, d), np.nan)
        v = np.zeros((K, n, d))
        u = np.zeros((K, n, d))
        lost = np.zeros((K, n), dtype=bool)
        status_crashed = np.zeros((K + 1, n), dtype=bool)
        for k in range(K + 1):
            step = index[k] if k < K else index[-1] + 1
            bucket = self.states_at(step) if k < K or not self.realtime else {}
            for agent_id, s in bucket.items():
                i = agent_id - 1
                if k < K:
                    p[k, i], v[k, i] = s.p, s.v
                if k > 0:
                    u[k - 1, i] = s.a  # effective acceleration over [t_{k-1}, t_k]
                status_crashed[k, i] = s.crashed
        if K > 1:
            u[K - 1] = u[K - 2]  # as the batch simulator: the last row repeats
        missing = np.isnan(p[:, :, 0])
        if self.realtime:
            self._hold_late_joiners(p, v, missing)
        for k in range(K):
            if k > 0:
                p[k, missing[k]] = p[k - 1, missing[k]]
                v[k, missing[k]] = 0.0
            lost[k] = missing[k] if k == 0 else (missing[k] | lost[k - 1])
        if np.isnan(p).any():
            first = np.argwhere(np.isnan(p[:, :, 0]))[0]
            raise ValueError(f"states: no state at all from uav{first[1] + 1} at step {first[0]}")
        crashed = np.zeros((K, n), dtype=bool)
        for k in range(K):
            nxt = status_crashed[k + 1] if k + 1 <= K else status_crashed[k]
            crashed[k] = nxt | status_crashed[k] | lost[k]
            if k > 0:
                crashed[k] |= crashed[k - 1]
        if not self.realtime and K > 1:
            crashed[K - 1] = crashed[K - 2] | status_crashed[K - 1]
        p_star = np.empty((K, n, d))
        v_star = np.empty((K, n, d))
        for k, step in enumerate(index):
            a = self.affine[step]
            p_star[k] = plan.nominal @ a.A.T + a.b
            v_star[k] = plan.nominal @ a.dA.T + a.db
        return FlightRecord(
            t=t,
            p=p,
            v=v,
            u=u,
            p_star=p_star,
            v_star=v_star,
            crashed=crashed,
            leaders=list(plan.leaders),
            vl_p=np.array([self.vl[k].p for k in index]),
            vl_v=np.array([self.vl[k].v for k in index]),
            speed_scale=np.array([self.vl[k].speed_scale for k in index]),
            obstacles=list(self.obstacles),
            nominal=plan.nominal.copy(),
            edges=list(plan.edges),
            agent_radius=float(plan.agent_radius if agent_radius is None else agent_radius),
            tracking_tolerance=float(plan.tracking_tolerance if tracking_tolerance is None else tracking_tolerance),
            meta={"scenario": plan.scenario, "method": plan.method, "agents": n, **self.meta},
        )
