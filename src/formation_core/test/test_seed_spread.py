"""Seeds on which the proposed controller used to fail: collisions, pinned and lagging agents.

Each scenario is flown with its random start changed the way ``benchmarks/seed_spread.py``
changes it (``initial.positions.random_box.seed`` and ``initial.velocities.seed`` both set to
the seed), on the compiled backend. The seeds are the failures of the controller before the
stopping-distance constraint, the boundary following and the follower gains of
docs/algorithm.md section 5: phase2 1000, 1003, 1004, 1006-1008 flew agents into the wall
(1-3 collisions each), phase1 1025, 1067 and phase3 1024, 1029, 1012 kept followers 30-60 m off
their places for most of the flight (53.6-60.8 % accuracy). The same phase2 seeds then kept
27.3-34.7 % accuracy because the followers were carried off after the split at the wall; the
followers' fallback to their own affine targets (D22) lifts them to 38.6-49.8 %, and the virtual
leader's centroid path re-planned round the wall's nearer end (D23) to 87.7-98.0 %.
"""

from __future__ import annotations

import copy
import functools
from pathlib import Path

import numpy as np
import pytest
import yaml
from formation_core.metrics import compute_metrics
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate

from formation_core import kernels

SCENARIOS = Path(__file__).resolve().parents[3] / "scenarios"
BACKEND = None  # the default: compiled where the kernels fly the scenario (meta["backend"] says)


def _seeded(name: str, seed: int):
    with open(SCENARIOS / f"{name}.yaml", encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    data = copy.deepcopy(data)
    data["initial"]["positions"]["random_box"]["seed"] = seed
    data["initial"]["velocities"]["seed"] = seed
    return load_scenario(data)


def _fly(name: str, seed: int):
    scenario = _seeded(name, seed)
    record = simulate(scenario, "proposed", backend=BACKEND)
    return scenario, record, compute_metrics(record)


def _best_possible_gap(p0: np.ndarray, v0: np.ndarray, u_max: float) -> np.ndarray:
    """Upper bound on the least distance any control with |u_i| <= u_max keeps per pair [m].

    Each agent's deviation from its straight line is at most u_max t^2 / 2, so a pair's
    distance at t is at most |p_ij + v_ij t| + u_max t^2, whatever the controller does.
    """
    t = np.linspace(0.0, 3.0, 3001)
    rel_p = p0[:, None, :] - p0[None, :, :]
    rel_v = v0[:, None, :] - v0[None, :, :]
    free = np.linalg.norm(rel_p[None] + rel_v[None] * t[:, None, None, None], axis=3)
    bound = (free + u_max * t[:, None, None] ** 2).min(axis=0)
    np.fill_diagonal(bound, np.inf)
    return bound


PHASE2_SEEDS = (1000, 1003, 1004, 1006, 1007, 1008)


@functools.lru_cache(maxsize=len(PHASE2_SEEDS))
def _fly_phase2(seed: int):
    return _fly("phase2", seed)


@pytest.mark.parametrize("seed", PHASE2_SEEDS)
def test_phase2_agents_no_longer_hit_the_wall_and_leave_it(seed: int) -> None:
    scenario, record, metrics = _fly_phase2(seed)
    assert metrics["collisions"] == 0, metrics
    # The followers' fallback to their affine targets (D22) flies on numpy, as the simulator says.
    assert record.meta["backend"] == ("numpy (recall)" if kernels.AVAILABLE else "numpy")
    # Without the fallback the followers were carried off after the split at the wall (Zhao's
    # stress law tracks an affine image that extrapolates the split leaders' spread): 27.3-34.7 %
    # on these seeds; with it 38.6-49.8 %.
    assert metrics["track_accuracy_pct"] >= 36.0, metrics["track_accuracy_pct"]
    assert metrics["min_obstacle_clearance_m"] > 0.0
    # Nobody stays pinned: an agent held against the wall by its target rests where the barrier
    # of eq. 14 balances u_max (4.4 m with phase2's lambda_io, a, d_react); at the end every
    # agent is farther off.
    wall = scenario.obstacles[0]
    end_clearance = np.asarray(wall.signed_distance(record.p[-1])) - scenario.agent_radius
    assert np.all(end_clearance > 5.0), end_clearance


def test_phase2_formation_goes_round_the_wall_with_its_virtual_leader_and_keeps_its_places() -> None:
    """D23: the plan itself goes round the wall's nearer end. Before, the plan crossed the wall at
    7 m/s while the agents detoured on their own: 38.6-49.8 % on these seeds (median 42.1 % over
    100 seeds, 2 of 100 rejoined); with the detoured plan 87.7-98.0 %, every agent back in place."""
    flights = [_fly_phase2(seed) for seed in PHASE2_SEEDS]
    accuracy = [metrics["track_accuracy_pct"] for _, _, metrics in flights]
    assert np.median(accuracy) >= 85.0 and min(accuracy) >= 80.0, accuracy  # the target: median 55 %
    for scenario, record, _ in flights:
        final_error = np.linalg.norm(record.p[-1] - record.p_star[-1], axis=1)
        assert np.all(final_error <= scenario.tracking_tolerance), final_error  # all rejoined
        # the planned places themselves keep off the wall (the plan goes round it)
        wall = scenario.obstacles[0]
        planned = np.asarray(wall.signed_distance(record.p_star.reshape(-1, 2))) - scenario.agent_radius
        assert planned.min() >= scenario.gains.vl_detour - 1e-6


def test_phase2_followers_are_not_carried_off_by_the_split_leaders() -> None:
    """Over the six seeds, before D22: median accuracy 33.0 %, the worst agent ending 109-300 m off."""
    flights = [_fly_phase2(seed) for seed in PHASE2_SEEDS]
    accuracy = [metrics["track_accuracy_pct"] for _, _, metrics in flights]
    assert np.median(accuracy) >= 40.0, accuracy
    worst_end = [np.linalg.norm(rec.p[-1] - rec.p_star[-1], axis=1).max() for _, rec, _ in flights]
    assert np.median(worst_end) < 120.0, worst_end  # before: median 214 m


def test_phase2_seed_1009_starts_on_a_contact_no_controller_can_avoid() -> None:
    """The one collision left on seed 1009 is decided by the start, not by the control law."""
    scenario, record, metrics = _fly("phase2", 1009)
    bound = _best_possible_gap(scenario.p0, scenario.v0, scenario.u_max)
    doomed = {tuple(sorted(ij)) for ij in zip(*np.nonzero(bound < 2.0 * scenario.agent_radius), strict=True)}
    assert doomed == {(2, 4)}
    crashed = set(np.flatnonzero(record.crashed[-1]).tolist())
    assert crashed == {2, 4}  # exactly that pair, nobody else
    assert record.t[np.argmax(record.crashed[:, 2])] <= 0.5
    assert metrics["min_obstacle_clearance_m"] > 0.0


@pytest.mark.parametrize(
    ("name", "seed"),
    [("phase1", 1025), ("phase1", 1067), ("phase3", 1024), ("phase3", 1029), ("phase3", 1012)],
)
def test_lagging_followers_reach_their_places(name: str, seed: int) -> None:
    scenario, record, metrics = _fly(name, seed)
    assert metrics["collisions"] == 0
    final_error = np.linalg.norm(record.p[-1] - record.p_star[-1], axis=1)
    assert np.all(final_error <= scenario.tracking_tolerance), final_error  # all rejoined
    assert metrics["track_accuracy_pct"] >= 70.0, metrics["track_accuracy_pct"]
