"""formation_core.sensitivity: the ideal plant's spread under small start perturbations."""

from __future__ import annotations

from pathlib import Path

import pytest
from formation_core.metrics import compute_metrics
from formation_core.scenario import load_scenario
from formation_core.sensitivity import initial_position_spread
from formation_core.simulator import simulate

SCENARIOS = Path(__file__).resolve().parents[3] / "scenarios"


def test_no_perturbation_reproduces_the_nominal_run() -> None:
    scenario = load_scenario(SCENARIOS / "contrast.yaml")
    nominal = compute_metrics(simulate(scenario, "proposed"))["track_accuracy_pct"]
    spread = initial_position_spread(scenario, "proposed", sigma=0.0, runs=2)
    assert spread.accuracy_min == spread.accuracy_max == pytest.approx(nominal, abs=1e-12)


def test_phase3_spreads_over_points_when_its_start_moves_by_decimetres() -> None:
    # The chaotic approach of phase III (docs/mavlink.md): 0.3 m moves the score by points.
    scenario = load_scenario(SCENARIOS / "phase3.yaml")
    spread = initial_position_spread(scenario, "proposed", sigma=0.3, runs=12, seed=1)
    assert spread.accuracy_max - spread.accuracy_min > 2.0
    again = initial_position_spread(scenario, "proposed", sigma=0.3, runs=12, seed=1)
    assert again == spread  # seeded: reproducible
    assert "over 12 runs with the start moved by 0.3 m" in spread.describe()


@pytest.mark.parametrize(("sigma", "runs", "field"), [(-1.0, 3, "sigma"), (float("nan"), 3, "sigma"), (0.3, 0, "runs")])
def test_bad_arguments_name_the_field(sigma: float, runs: int, field: str) -> None:
    scenario = load_scenario(SCENARIOS / "contrast.yaml")
    with pytest.raises(ValueError, match=field):
        initial_position_spread(scenario, "proposed", sigma=sigma, runs=runs)
