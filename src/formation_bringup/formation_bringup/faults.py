"""What went wrong during a flight, for a report that tells the truth about it.

``formation launch`` used to report "100 %" over whatever steps it happened to receive: a
flight whose virtual leader died was scored over the seconds before the death, and the steps
the planner never published were left out silently. This module makes the report say

* whether the flight covered the scenario's whole duration, and if not where and why it was
  cut short (:func:`coverage`);
* over which window the accuracy was computed, which steps are missing, and the accuracy over
  the whole scenario with every missing sample counted as out of tolerance (a lower bound);
* every fault it saw (:class:`FaultWatch` for what the launcher sees happen to its processes,
  :func:`faults_from_log` for what the swarm's own messages show: agents the virtual leader
  stopped listing, followers that report the leader role, steps without a planner sample);
* what the swarm flew after its last virtual-leader sample, with no replica left
  (:func:`leaderless_flight`: the agents' states after that sample, their closest approach and
  collisions; agent_node flies the bounded dead reckoning, then the scenario's safe end).

Steps without an affine sample while the virtual leader ran (the planner dead or silent) are
scored against the reference the planner would have sent: the scenario's maneuver at the
virtual leader's maneuver time, ``Maneuver.time_warped(tau_k, s_k)`` — the planner's own
computation of A(t), b(t) (eqs. 8-9 of "Affine Formation Maneuver Control for Multi-Agent
Based on Optimal Flight System", Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292),
:func:`fill_affine_from_maneuver`. A maneuver replaced at run time (``set_maneuver``) is not
known to the launcher; the report lists the filled steps.

Pure Python on :class:`formation_ros.flight_log.FlightLog`; no ROS calls.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from formation_ros.convert import AffineMsgSample
from formation_ros.flight_log import FlightLog
from formation_ros.ids import format_ids

#: Default bound [s] on the virtual leader's silence (no sample, not even a lockstep re-send,
#: which comes every 0.25 s while it waits) before the launcher ends the flight as cut short.
VL_SILENCE_LIMIT = 5.0

#: AgentState.ROLE_LEADER (formation_msgs), kept here so the report builder needs no messages.
ROLE_LEADER = 0


@dataclass
class Fault:
    """One fault: ``kind`` (process_exited, agent_dropped, agent_listed_again, leader_promoted,
    virtual_leader_silent, planner_silent, takeover: a replica's first sample in a newer term,
    ``formation launch --replicas``; respawned: ``--respawn`` restarted it; leaderless: the agents
    flew on with no virtual leader left), who it concerns, scenario time [s] it started (and
    ended, for a silence; None: to the end of the flight) and a human-readable detail."""

    kind: str
    who: str
    t_s: float | None
    detail: str
    until_s: float | None = None

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "who": self.who, "t_s": self.t_s}
        if self.kind.endswith("_silent"):
            out["until_s"] = self.until_s
        out["detail"] = self.detail
        return out

    def line(self) -> str:
        when = "t = ?" if self.t_s is None else f"t = {self.t_s:.2f} s"
        if self.kind.endswith("_silent"):
            end = "the end" if self.until_s is None else f"{self.until_s:.2f} s"
            when = f"t = {self.t_s:.2f} s to {end}"
        return f"{when}: {self.who} {self.detail}"


@dataclass
class FaultWatch:
    """The launcher's own observations: its processes' deaths and the kills it was asked for."""

    faults: list[Fault] = field(default_factory=list)
    killed: set[str] = field(default_factory=set)

    def kill(self, name: str) -> None:
        """``--kill NAME@T`` was carried out."""
        self.killed.add(name)

    def process_exited(self, name: str, code: int, t_s: float | None, wall_s: float | None) -> None:
        """Process ``name`` exited with ``code`` (negative: killed by that signal) while the newest
        virtual-leader sample was at scenario time ``t_s``, ``wall_s`` after the flight started."""
        how = f"signal {-code}" if code < 0 else f"status {code}"
        why = " (--kill)" if name in self.killed else ""
        wall = "" if wall_s is None else f", {wall_s:.2f} s wall time into the flight"
        self.faults.append(Fault("process_exited", name, t_s, f"exited with {how}{why}{wall}"))

    def respawned(self, name: str, t_s: float | None, after_s: float) -> None:
        """``--respawn`` restarted process ``name`` (as a standby) ``after_s`` wall seconds after it died."""
        self.faults.append(
            Fault("respawned", name, t_s, f"restarted as a standby (--respawn) {after_s:.2f} s after its exit")
        )

    def dead(self) -> set[str]:
        """The processes that exited and were not restarted since."""
        out: set[str] = set()
        for f in self.faults:
            if f.kind == "process_exited":
                out.add(f.who)
            elif f.kind == "respawned":
                out.discard(f.who)
        return out


def ranges(steps: Iterable[int]) -> list[tuple[int, int]]:
    """Sorted steps as inclusive runs: ``[3, 4, 5, 9]`` -> ``[(3, 5), (9, 9)]``."""
    out: list[tuple[int, int]] = []
    for k in sorted(steps):
        if out and k == out[-1][1] + 1:
            out[-1] = (out[-1][0], k)
        else:
            out.append((k, k))
    return out


def fill_affine_from_maneuver(log: FlightLog, maneuver) -> list[int]:
    """Give every virtual-leader step without an affine sample the planner's reference for it
    (``maneuver.time_warped(tau_k, s_k)``, as the planner computes it); returns those steps."""
    filled = []
    for k, vl in sorted(log.vl.items()):
        if k in log.affine:
            continue
        s = maneuver.time_warped(vl.tau, vl.speed_scale)
        log.affine[k] = AffineMsgSample(
            step=k, t=vl.t, tau=vl.tau, speed_scale=vl.speed_scale, A=s.A, b=s.b, dA=s.dA, db=s.db, ddA=s.ddA, ddb=s.ddb
        )
        filled.append(k)
    return filled


def faults_from_log(log: FlightLog, vl_agents: Mapping[int, list[int]], last_step: int, dt: float) -> list[Fault]:
    """The faults the swarm's messages show, in scenario time.

    * ``virtual_leader_silent``: runs of steps 0..``last_step`` with no virtual-leader sample
      (from the first missing step's time; ``until_s`` None when the run reaches the end);
    * ``planner_silent``: runs of virtual-leader steps up to ``last_step`` with no affine sample
      (call this before :func:`fill_affine_from_maneuver`); the steps a real-time virtual leader
      publishes while the launcher ends the flight are past the flight, and so is an answer to them;
    * ``agent_dropped`` / ``agent_listed_again``: an agent the virtual leader's sample stops
      (or starts again) listing among those it counted (``vl_agents``: step -> ids), up to ``last_step``;
    * ``leader_promoted``: an agent whose states switch from the follower to the leader role.
    """
    out: list[Fault] = []
    for a, b in ranges(set(range(last_step + 1)) - set(log.vl)):
        until = None if b == last_step else (b + 1) * dt
        steps = f"step {a}" if a == b else f"steps {a}-{b}"
        out.append(Fault("virtual_leader_silent", "virtual_leader", a * dt, f"published no sample ({steps})", until))
    flown = {k for k in log.vl if k <= last_step}  # a real-time virtual leader ticks on past the end
    for a, b in ranges(flown - set(log.affine)):
        until = None if b == max(flown) else log.vl[b + 1].t if b + 1 in log.vl else (b + 1) * dt
        steps = f"step {a}" if a == b else f"steps {a}-{b}"
        detail = f"published no affine sample ({steps}); the leaders flew on their last one"
        out.append(Fault("planner_silent", "planner", log.vl[a].t, detail, until))
    previous: set[int] | None = None
    for k in sorted(k for k in vl_agents if k <= last_step):
        listed = set(vl_agents[k])
        if previous is not None:
            t = log.vl[k].t if k in log.vl else k * dt
            for agent in sorted(previous - listed):
                out.append(Fault("agent_dropped", f"uav{agent}", t, f"dropped by the virtual leader at step {k}"))
            for agent in sorted(listed - previous):
                out.append(Fault("agent_listed_again", f"uav{agent}", t, f"listed again at step {k}"))
        previous = listed
    role: dict[int, int] = {}
    for k in sorted(log.states):
        for agent, s in sorted(log.states[k].items()):
            if role.get(agent, s.role) != ROLE_LEADER and s.role == ROLE_LEADER:
                out.append(Fault("leader_promoted", f"uav{agent}", s.t, f"flies as a leader from step {k}"))
            role[agent] = s.role
    return out


def leaderless_flight(log: FlightLog, dt: float, agent_radius: float) -> dict[str, Any] | None:
    """What the agents flew after the virtual leader's last sample (none left: agent_node's
    bounded dead reckoning, then the safe end), from their own states; None if nothing.

    The states after that sample's time are grouped on the step grid (lockstep: the agents' own
    steps; real time: each state dead-reckoned to the nearest multiple of ``dt``); the closest
    approach is the smallest distance between two agents at one grid time, a collision a pair
    closer than ``2 agent_radius`` (as :mod:`formation_core.metrics` counts them)."""
    if not log.vl:
        return None
    last = log.vl[max(log.vl)]
    grid: dict[int, dict[int, np.ndarray]] = {}
    degraded: set[int] = set()
    for bucket in log.states.values():
        for agent, s in bucket.items():
            if s.t <= last.t + 1e-9 or s.crashed:
                continue
            k = round(s.t / dt)
            p = np.asarray(s.p, dtype=float) + np.asarray(s.v, dtype=float) * (k * dt - s.t)
            grid.setdefault(k, {}).setdefault(agent, p)
            if s.status == 1:  # AgentState.STATUS_DEGRADED
                degraded.add(agent)
    if not grid or max(grid) * dt - last.t < 2.0 * dt:  # real time: states run up to a step ahead anyway
        return None
    closest, collisions = float("inf"), 0
    for positions in grid.values():
        if len(positions) < 2:
            continue
        p = np.array(list(positions.values()))
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)[np.triu_indices(len(p), 1)]
        closest = min(closest, float(d.min()))
        collisions += int(np.sum(d < 2.0 * agent_radius))
    return {
        "from_s": last.t,
        "to_s": max(grid) * dt,
        "steps": len(grid),
        "agents": sorted({a for positions in grid.values() for a in positions}),
        "agents_degraded": sorted(degraded),
        "closest_approach_m": None if closest == float("inf") else closest,
        "collisions": collisions,
    }


def coverage(
    reported: list[int], last_step: int, dt: float, accuracy_pct: float | None, filled: list[int]
) -> dict[str, Any]:
    """The window the metrics cover: ``reported`` steps out of 0..``last_step``.

    ``track_accuracy_pct_of_scenario`` counts every missing sample as out of tolerance (the
    accuracy is a share of (agent, sample) pairs, so it scales by reported / expected samples)."""
    expected = last_step + 1
    missing = sorted(set(range(expected)) - set(reported))
    of_scenario = None if accuracy_pct is None else accuracy_pct * len(reported) / expected
    return {
        "samples_expected": expected,
        "samples_reported": len(reported),
        "missing_samples": len(missing),
        "missing_steps": format_ids(missing),
        "accuracy_window_s": [reported[0] * dt, reported[-1] * dt] if reported else None,
        "track_accuracy_pct_of_scenario": of_scenario,
        "affine_from_scenario_steps": format_ids(filled),
    }


def truth_report(
    log: FlightLog,
    vl_agents: Mapping[int, list[int]],
    watch: FaultWatch,
    last_step: int,
    dt: float,
    maneuver,
    cut_reason: str | None,
    agent_radius: float | None = None,
) -> tuple[dict[str, Any], list[int]]:
    """Faults and cut-short verdict of a flight; fills the planner's missing affine samples into
    ``log`` (:func:`fill_affine_from_maneuver`) so that ``log.record()`` then covers every step
    the virtual leader published up to ``last_step`` (later ones are dropped: FlightLog.end_at).

    ``cut_reason``: why the launcher ended the flight early (None: it ended normally; a flight
    whose last virtual-leader step is before ``last_step`` is cut short all the same).
    ``maneuver`` None (not known): the planner's missing steps stay missing. ``agent_radius``
    given: a flight cut short also reports what the agents flew after the last virtual-leader
    sample (``leaderless``, :func:`leaderless_flight`, and a ``leaderless`` fault). Returns the
    report's part and the filled steps; complete it with :func:`coverage` once the metrics are
    known."""
    # Before the steps past the end are dropped: a real-time virtual leader that skipped the last
    # step (a late tick publishes only its own) but ticked past it has reached the end.
    newest = max(log.vl) if log.vl else -1
    log.end_at(last_step)  # the steps a real-time virtual leader ticks past the end are not the flight's
    seen = faults_from_log(log, vl_agents, last_step, dt)
    filled = fill_affine_from_maneuver(log, maneuver) if log.vl and maneuver is not None else []
    if cut_reason is None and newest < last_step:
        cut_reason = f"the virtual leader's last sample is step {newest} of {last_step}"
    t_cut = (log.vl[newest].t if log.vl else 0.0) if cut_reason else None
    flown = leaderless_flight(log, dt, agent_radius) if cut_reason and agent_radius is not None else None
    if flown is not None:
        closest = flown["closest_approach_m"]
        detail = (
            f"flew on without a virtual leader to t = {flown['to_s']:.2f} s ({flown['steps']} steps; "
            f"degraded: {_uavs(flown['agents_degraded'])}): the last plan dead-reckoned, then "
            f"the safe end; closest approach {'-' if closest is None else f'{closest:.2f} m'}, "
            f"{flown['collisions']} collision(s)"
        )
        seen.append(Fault("leaderless", "agents", flown["from_s"], detail))
    faults = sorted([*watch.faults, *seen], key=lambda f: (f.t_s is None, f.t_s or 0.0))
    report = {
        "complete": cut_reason is None,
        "cut_short": {"t_s": t_cut, "reason": cut_reason} if cut_reason else None,
        "faults": [f.as_dict() for f in faults],
        "leaderless": flown,
    }
    return report, filled


def report_lines(truth: Mapping[str, Any]) -> list[str]:
    """The printed part of the truth report: cut short or not, the window, the faults."""
    lines = []
    cut = truth.get("cut_short")
    if cut:
        lines.append(f"FLIGHT CUT SHORT at t = {cut['t_s']:.2f} s: {cut['reason']}")
    window = truth.get("accuracy_window_s")
    if truth.get("missing_samples"):
        span = "-" if window is None else f"t = {window[0]:.2f}-{window[1]:.2f} s"
        lines.append(
            f"track accuracy over {span} only: {truth['samples_reported']} of {truth['samples_expected']} samples "
            f"(missing steps {truth['missing_steps']}); over the whole scenario, missing samples counted as out of "
            f"tolerance: {_pct(truth.get('track_accuracy_pct_of_scenario'))}"
        )
    if truth.get("affine_from_scenario_steps"):
        lines.append(
            f"planner silent: steps {truth['affine_from_scenario_steps']} scored against the scenario's maneuver "
            "(the reference the planner would have sent)"
        )
    faults = truth.get("faults") or []
    lines.append(f"faults seen: {len(faults)}" if faults else "faults seen: none")
    lines += [f"  {Fault(**f).line()}" for f in faults]
    return lines


def _uavs(ids: list[int]) -> str:
    return f"uav{format_ids(ids)}" if ids else "none"


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f} %"
