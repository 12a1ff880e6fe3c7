"""agent_node.realtime_tracking: plan tracking (D20, D21) on the wall clock, against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from agent_node.realtime_tracking import MAX_CATCH_UP, measured_at, plan_step, release_time, tracking_command
from formation_core.measured_separation import MeasuredSeparation, prioritised
from formation_core.tracking import PlanTracking

DT = 0.1


def test_the_plan_steps_to_one_control_step_ahead_of_the_clock() -> None:
    assert plan_step(5.0, 5.0, DT) == pytest.approx(DT)  # a regular tick: one step
    assert plan_step(5.0, 5.07, DT) == pytest.approx(0.17)  # a late tick: a longer step, never behind
    assert plan_step(5.0, 9.0, DT) == pytest.approx(MAX_CATCH_UP * DT)  # a stall: caught up over ticks
    assert plan_step(5.1, 5.0, DT) is None  # a second tick within the step: the plan is ahead already
    assert plan_step(5.1, 5.02, DT) is None


def test_the_release_is_dated_by_the_distance_flown_since() -> None:
    """A trimmed c172x released at t = 0.13 s into straight flight at 45 m/s, first seen moving
    in the sample of t = 0.2 s: it left at 0.13 s (the plan starts from its held state then, not
    at the tick that saw it move); never before the clock's start, never after the sample."""
    held_p, held_v = np.array([61.5, 0.9]), np.array([45.0, 0.0])
    moved = held_p + held_v * (0.2 - 0.13)
    assert release_time(held_p, held_v, moved, 0.2, 0.0) == pytest.approx(0.13, abs=1e-12)
    assert release_time(held_p, held_v, held_p + np.array([45.0, 0.0]), 0.2, 0.0) == 0.0  # clock start bound
    assert release_time(held_p, np.zeros(2), moved, 0.2, 0.0) == 0.2  # no speed to date it by: the sample's time


def test_a_measured_state_is_extrapolated_exactly_at_constant_acceleration() -> None:
    """The closed form of uniformly accelerated motion: the sample taken at t_s, received
    ``age`` before the tick at t_now, brought to the plan's time t_plan."""
    p0, v0, a = np.array([10.0, -4.0]), np.array([30.0, 5.0]), np.array([-2.0, 3.0])

    def truth(t: float) -> tuple[np.ndarray, np.ndarray]:
        return p0 + v0 * t + 0.5 * a * t * t, v0 + a * t

    t_s, t_now, t_plan = 1.0, 1.23, 1.25
    age = t_now - t_s
    p, v = measured_at(*truth(t_s), a, age, t_plan, t_now)
    np.testing.assert_allclose(p, truth(t_plan)[0], atol=1e-12)
    np.testing.assert_allclose(v, truth(t_plan)[1], atol=1e-12)


def test_the_command_is_plan_tracking_of_the_plans_step() -> None:
    tracking = PlanTracking(1.0, 2.0, 5.0)
    before = (np.array([0.0, 0.0]), np.array([20.0, 0.0]))
    after_v, h = np.array([20.0, 0.6]), 0.12
    measured = (np.array([-1.0, 0.5]), np.array([19.0, 0.2]))
    u = tracking_command(tracking, before, after_v, h, measured, u_max=20.0)
    # a_plan (0, 5) plus kp e_p + kv e_v = (1, -0.5) + 2 (1, -0.2) = (3, -0.9), under the bound 5
    np.testing.assert_allclose(u, [3.0, 5.0 - 0.9], atol=1e-12)
    # on the plan, the command is the plan's own acceleration
    on_plan = tracking_command(tracking, before, after_v, h, before)
    np.testing.assert_allclose(on_plan, (after_v - before[1]) / h, atol=1e-12)


def test_the_measured_separation_has_priority_in_real_time_too() -> None:
    tracking = PlanTracking(1.0, 2.0, 5.0)
    sep = MeasuredSeparation(d_act=4.0, d_min=2.0, lag=0.2, u_max=20.0)
    before = (np.array([0.0, 0.0]), np.array([20.0, 0.0]))
    measured = (np.array([0.0, 0.0]), np.array([20.0, 0.0]))
    neighbour = [(np.array([0.0, 3.0]), np.array([20.0, -1.0]))]  # 3 m to the left, closing at 1 m/s
    after_v = np.array([20.0, 1.0])  # the plan turns towards it
    u = tracking_command(tracking, before, after_v, 0.1, measured, None, sep, neighbour, None, 0.0, 20.0)
    push = sep.command(*measured, neighbour)
    assert push[1] < 0.0  # away from the neighbour
    rest = tracking.command((after_v - before[1]) / 0.1, *before, *measured)
    np.testing.assert_allclose(u, prioritised(push, rest, 20.0 + 5.0), atol=1e-12)
    # far apart the term is zero and the command is D20's, bit for bit
    far = [(np.array([0.0, 50.0]), np.array([20.0, 0.0]))]
    u_far = tracking_command(tracking, before, after_v, 0.1, measured, None, sep, far, None, 0.0, 20.0)
    assert np.array_equal(u_far, rest)


def _fly(extrapolate: bool, latency: float = 0.01) -> float:
    """A plan turning at 2 m/s^2 (20 m/s on a 200 m circle) tracked on the wall clock by an aircraft
    that realises its command exactly (a double integrator, eq. 5) from when it is sent: its
    telemetry at 20 Hz (acceleration from velocity differences, as the bridge publishes it)
    arrives ``latency`` s after it was taken; the agent ticks at 10 Hz, 30 ms of jitter, and
    (``extrapolate``) ages the newest sample from its arrival, as the node does from the DDS
    reception time. Starts 5 m off the plan; returns the largest |plan - aircraft| over the last
    10 s of 30 s."""
    rng = np.random.default_rng(3)
    speed, radius = 20.0, 200.0
    w = speed / radius

    def plan(t: float) -> tuple[np.ndarray, np.ndarray]:
        c, s = math.cos(w * t), math.sin(w * t)
        return radius * np.array([s, 1.0 - c]), speed * np.array([c, s])

    tracking = PlanTracking(1.0, 2.0, 5.0)
    p, v = plan(0.0)[0] + np.array([0.0, 5.0]), plan(0.0)[1].copy()
    u = np.zeros(2)
    h_sim = 0.002
    telemetry: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []  # (arrival, p, v, a)
    last_v, next_sample, next_tick, t_plan = v.copy(), 0.0, 0.0, 0.0
    worst = 0.0
    t = 0.0
    while t < 30.0:
        if t >= next_sample:
            telemetry.append((t + latency, p.copy(), v.copy(), (v - last_v) / 0.05))
            last_v, next_sample = v.copy(), next_sample + 0.05
        if t >= next_tick:
            arrived = [s for s in telemetry if s[0] <= t]
            if arrived:
                arrival, mp, mv, ma = arrived[-1]
                step = plan_step(t_plan, t, DT)
                if step is not None:
                    age = t - arrival if extrapolate else 0.0  # (the transport delay is not known)
                    measured = measured_at(mp, mv, ma, age, t_plan, t)
                    u = tracking_command(tracking, plan(t_plan), plan(t_plan + step)[1], step, measured)
                    t_plan += step
            next_tick = t + DT + rng.uniform(-0.03, 0.03)
        v = v + u * h_sim
        p = p + v * h_sim
        t += h_sim
        if t > 20.0:
            worst = max(worst, float(np.linalg.norm(plan(t)[0] - p)))
    return worst


def test_real_time_tracking_converges_onto_the_plan_and_the_age_matters() -> None:
    with_age, without = _fly(True), _fly(False)
    # 5 m off at the start, on the plan to a fraction of a metre after 20 s
    assert with_age < 0.5
    # the telemetry's age since its arrival (0-50 ms of 20 Hz samples, plus the tick's jitter) left
    # uncounted is a lasting error along the path (1 m at 20 m/s per 50 ms)
    assert without > 2.0 * with_age
