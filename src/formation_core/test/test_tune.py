"""Gain tuning (Algorithm 2, last step): penalty, monotone result, budget, determinism, YAML output."""

from __future__ import annotations

import math
from typing import Any

import pytest
import yaml
from formation_core.errors import FormationError
from formation_core.metrics import compute_metrics
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate
from formation_core.testing import NOMINAL, tiny_scenario
from formation_core.tune import (
    CLEARANCE_PENALTY,
    COLLISION_PENALTY,
    DEFAULT_BOUNDS,
    NO_TRACKING_COST,
    TUNED_GAINS,
    controller_yaml,
    evaluate,
    penalised_cost,
    tune,
)


def tiny(**changes: Any) -> dict[str, Any]:
    return tiny_scenario(**{"name": "tiny_tune", **changes})


def wall() -> dict[str, Any]:
    """Agents start at the nominal shape flying +x at 15 m/s into a wall 1.5 m ahead: the front ones hit it."""
    return tiny(
        initial={"positions": [[float(x), float(y)] for x, y in NOMINAL], "velocities": {"speed": 15.0}},
        obstacles=[{"rect": [22.0, -40.0, 5.0, 80.0], "id": "wall"}],
    )


def test_penalty_terms() -> None:
    base = {"rms_tracking_error_m": 2.5, "collisions": 0, "min_obstacle_clearance_m": 1.0}
    assert penalised_cost(base) == 2.5
    assert penalised_cost({**base, "collisions": 3}) == 2.5 + 3 * COLLISION_PENALTY
    assert penalised_cost({**base, "min_obstacle_clearance_m": -0.5}) == 2.5 + 0.5 * CLEARANCE_PENALTY
    assert penalised_cost({**base, "min_obstacle_clearance_m": None}) == 2.5  # no obstacle ever active
    assert penalised_cost({**base, "rms_tracking_error_m": None}) == NO_TRACKING_COST  # nobody tracked


def test_evaluate_counts_collisions() -> None:
    scenario = load_scenario(wall())
    ev = evaluate(scenario, {"lambda_io": 6.0}, "affine")
    metrics = compute_metrics(simulate(scenario, "affine"))
    assert ev.collisions == metrics["collisions"] >= 3
    hinge = max(0.0, -metrics["min_obstacle_clearance_m"])
    expected = metrics["rms_tracking_error_m"] + COLLISION_PENALTY * ev.collisions + CLEARANCE_PENALTY * hinge
    assert ev.cost == pytest.approx(expected, rel=1e-12)
    assert ev.cost >= COLLISION_PENALTY * ev.collisions


def test_evaluate_applies_the_gains() -> None:
    scenario = load_scenario(tiny())
    a = evaluate(scenario, {"lambda_ij": 4.0, "lambda_io": 6.0, "lambda_iv": 0.2})
    b = evaluate(scenario, {"lambda_ij": 0.05, "lambda_io": 60.0, "lambda_iv": 5.0})
    assert a.metrics != b.metrics


@pytest.fixture(scope="module")
def tuned() -> tuple[Any, Any, list[Any]]:
    scenario = load_scenario(tiny())
    calls: list[Any] = []
    result = tune(scenario, maxiter=3, max_evals=12, progress=lambda ev, best: calls.append((ev, best)))
    return scenario, result, calls


def test_tune_keeps_or_improves_the_start(tuned: tuple[Any, Any, list[Any]]) -> None:
    scenario, result, _ = tuned
    assert result.start.gains == {name: getattr(scenario.gains, name) for name in TUNED_GAINS}
    assert result.start is result.evaluations[0]
    assert result.best.cost <= result.start.cost
    assert result.best.cost == min(ev.cost for ev in result.evaluations)
    assert result.improvement >= 0.0
    direct = evaluate(scenario, result.best.gains)
    assert direct.cost == result.best.cost  # deterministic objective


def test_tune_respects_budget_bounds_and_reports_progress(tuned: tuple[Any, Any, list[Any]]) -> None:
    _, result, calls = tuned
    assert 1 < len(result.evaluations) <= 12
    keys = [tuple(ev.gains.values()) for ev in result.evaluations]
    assert len(set(keys)) == len(keys)  # every flight is a new point
    for ev in result.evaluations:
        for name, value in ev.gains.items():
            lo, hi = DEFAULT_BOUNDS[name]
            assert lo * (1 - 1e-12) <= value <= hi * (1 + 1e-12)
    assert [ev for ev, _ in calls] == result.evaluations
    running = [best.cost for _, best in calls]
    assert running == sorted(running, reverse=True)


def test_tune_is_deterministic(tuned: tuple[Any, Any, list[Any]]) -> None:
    scenario, result, _ = tuned
    again = tune(scenario, maxiter=3, max_evals=6)
    assert [ev.gains for ev in again.evaluations] == [ev.gains for ev in result.evaluations[:6]]


def test_controller_yaml_reads_back_exactly(tuned: tuple[Any, Any, list[Any]]) -> None:
    _, result, _ = tuned
    text = controller_yaml(result.best.gains, "tuned\nby test")
    assert text.startswith("# tuned\n# by test\ncontroller: {")
    parsed = yaml.safe_load(text)
    assert parsed == {"controller": result.best.gains}
    reloaded = load_scenario(tiny(controller=parsed["controller"]))
    for name, value in result.best.gains.items():
        assert getattr(reloaded.gains, name) == value
    assert yaml.safe_load(controller_yaml({"lambda_iv": 1e-5}))["controller"]["lambda_iv"] == 1e-5


def test_bad_arguments() -> None:
    scenario = load_scenario(tiny())
    with pytest.raises(FormationError, match=r"bounds\.lambda_ij"):
        tune(scenario, bounds={**DEFAULT_BOUNDS, "lambda_ij": (0.0, 1.0)}, max_evals=2)
    with pytest.raises(FormationError, match="unknown gain"):
        tune(scenario, names=("lambda_xx",))
    with pytest.raises(FormationError, match="max_evals"):
        tune(scenario, max_evals=0)
    one = tune(scenario, max_evals=1)
    assert len(one.evaluations) == 1 and one.best is one.start
    assert math.isfinite(one.best.cost)
