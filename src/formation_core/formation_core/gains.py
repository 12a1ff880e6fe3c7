"""Controller gains and potential-field parameters (eqs. 13-15, 19-21).

Defaults and where each value comes from are tabulated in
``docs/algorithm.md``; scenario files override any field by name under
``controller:``.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).

Zhao's stress law: S. Zhao, "Affine Formation Maneuver Control of Multiagent Systems",
IEEE Transactions on Automatic Control 63(12), 2018.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any


@dataclass(frozen=True)
class ControllerGains:
    """All tunable constants of the proposed law and of the affine baseline.

    Attributes (units in brackets):
        kp_leader: C2 of eq. 21, leader position feedback [1/s^2].
        kv_leader: C3 of eq. 21, leader velocity feedback [1/s].
        kp_follower: k_p of Zhao's double-integrator stress law [1/s^2].
        kv_follower: k_v of Zhao's double-integrator stress law [1/s].
        k_ff: weight of the neighbours' accelerations in Zhao's law (1 = the law as published) [-].
        ff_filter: first-order filter gain beta of that feed-forward per step (1 = unfiltered;
            <= 0.5 keeps the one-step-delayed Jacobi sweep stable, see control.py) [-].
        c1: C1 of eq. 15/20, velocity consensus with sensed neighbours [1/s].
        c_vl: weight of the velocity-matching term towards the virtual leader
            (eq. 15 has it with unit weight) [1/s].
        apf_a: amplitude ``a`` of the log-barrier potential of eq. 13 [m^2/s^2].
        lambda_ij: spring constant of the inter-agent potential (eq. 15).
        lambda_io: spring constant of the obstacle potential (eqs. 14-15).
        lambda_iv: spring constant of the virtual-leader potential (eq. 15).
        d_agent: inter-agent potential range d_sen (eq. 13): repulsive inside,
            zero force outside [m].
        d_react: obstacle reaction distance d_react (Algorithm 1) [m].
        d_vl: desired distance d_0 from the virtual leader: no force inside,
            attraction outside [m].
        sensing_range: R of eq. 6, the range within which other agents are
            sensed for the APF and consensus terms [m].
        k_damp: gain of the damping of closing speed between agents inside
            ``d_agent`` (proximity-weighted part of eq. 15's f_i^v) [1/s].
        tangential: share of the obstacle force turned along the obstacle
            boundary, in the direction of flight (escapes the head-on local
            minimum of a pure repulsion; 0 disables) [-].
        intent_time: weight of the tracking pull in the direction the tangential obstacle force
            turns to (intent = v + intent_time * u_track; 0 = velocity only) [s].
        steer_horizon: look-ahead of the predictive obstacle steering (0 disables) [s].
        steer_margin: clearance the predictive steering keeps from obstacles [m].
        separation_horizon: look-ahead of the predictive inter-agent separation (0 disables) [s].
        separation_distance: miss distance the predictive separation keeps between agents [m].
        obstacle_brake: braking budget of the obstacle barrier constraint as a share of u_max: an
            agent closing on an obstacle faster than it could stop at that deceleration before
            ``steer_margin`` gets at least the deceleration that stops it there (0 disables) [-].
        detour: gain of the boundary following around an obstacle between an agent and its goal:
            within ``d_react``, the velocity along the boundary is driven towards the shorter way
            round at the larger of the agent's and the virtual leader's speed (0 disables) [1/s].
        follower_recall: distance d_r of the followers' fallback to their own affine target
            p_i* = A r_i + b (eq. 22): when the point where Zhao's stress term vanishes lies more
            than d_r from p_i* (the leaders displaced or split, so the stress law would carry the
            follower to an affine image that extrapolates their spread), the follower's command
            is blended towards eq. 21's navigational feedback on p_i*, with weight
            clip((e - d_r) / d_r, 0, 1) for that distance e (0 disables; the followers then need
            the affine sample of each step, as leaders do) [m].
        recall_limit: largest position error eq. 21's navigational feedback acts on (leaders and
            recalled followers): the error is limited in norm to it, so an agent far from its
            target closes on it at most at kp / kv * recall_limit relative speed instead of
            arriving saturated and overshooting (0 disables) [m].
        vl_detour: clearance [m] that the virtual leader's planned centroid path keeps between the
            formation's footprint (every agent's planned place, plus its radius) and the obstacles
            known at the start: where eq. 12's path would run the formation into one, the path
            is shifted sideways round its nearer end and flown with the original speed profile
            (D23, ``formation_core.centroid_detour``; proposed method only; 0 disables) [m].
        vl_s_min: lowest maneuver speed scale the virtual leader applies [-].
        vl_force_ref: APF force at which the speed scale is halfway between
            1 and ``vl_s_min`` [m/s^2].
        vl_rate: largest change of the speed scale per second [1/s].
        vl_join_time: time over which the virtual leader blends from the
            leaders' initial centroid onto the planned centroid [s].
    """

    kp_leader: float = 1.4
    kv_leader: float = 1.6
    kp_follower: float = 1.5
    kv_follower: float = 3.5
    k_ff: float = 1.0
    ff_filter: float = 0.4
    c1: float = 0.012
    c_vl: float = 0.094
    apf_a: float = 1.5
    lambda_ij: float = 4.0
    lambda_io: float = 1.4
    lambda_iv: float = 0.2
    d_agent: float = 5.8
    d_react: float = 8.5
    d_vl: float = 60.0
    sensing_range: float = 60.0
    k_damp: float = 3.8
    tangential: float = 0.33
    intent_time: float = 0.1
    steer_horizon: float = 3.7
    steer_margin: float = 2.2
    separation_horizon: float = 1.7
    separation_distance: float = 6.6
    obstacle_brake: float = 0.0
    detour: float = 0.0
    follower_recall: float = 0.0
    recall_limit: float = 0.0
    vl_detour: float = 0.0
    vl_s_min: float = 0.925
    vl_force_ref: float = 14.0
    vl_rate: float = 0.3
    vl_join_time: float = 5.0

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Field names accepted under ``controller:`` in a scenario file."""
        return tuple(f.name for f in fields(cls))

    def with_overrides(self, overrides: Mapping[str, Any], where: str = "controller") -> ControllerGains:
        """Return a copy with ``overrides`` applied, validating names and values.

        Raises:
            formation_core.errors.ScenarioError: unknown name, non-number,
                NaN/inf, or a value outside its physical range.
        """
        from formation_core.errors import ScenarioError
        from formation_core.validation import number, suggest

        known = sorted(self.names())
        clean: dict[str, float] = {}
        for key, value in overrides.items():
            field_path = f"{where}.{key}"
            if key not in known:
                raise ScenarioError(field_path, f"unknown gain{suggest(key, known)}; known gains: {', '.join(known)}")
            clean[key] = number(value, field_path, ge=0.0)
        result = replace(self, **clean)
        if not 0.0 < result.vl_s_min <= 1.0:
            raise ScenarioError(f"{where}.vl_s_min", f"must be in (0, 1], got {result.vl_s_min!r}")
        for positive in ("d_agent", "d_react", "d_vl", "vl_force_ref"):
            if getattr(result, positive) <= 0.0:
                raise ScenarioError(f"{where}.{positive}", "must be > 0")
        return result

    def as_dict(self) -> dict[str, float]:
        return asdict(self)
