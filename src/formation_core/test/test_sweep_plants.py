"""Sweeps with an injected plant (formation_core.sweep.Plant) and the seeded weather/noise variations."""

from __future__ import annotations

import copy
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from formation_core.result import FlightRecord
from formation_core.scenario import Scenario, load_scenario
from formation_core.simulator import simulate

from formation_core import sweep as sw

NOMINAL = [[20, 0], [10, 10], [10, -10], [0, 10], [0, -10], [-10, 10], [-10, -10]]
EDGES = [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]


def weather(**changes: Any) -> dict[str, Any]:
    """A 1 s, 7-agent scenario with turbulence and a sensors block."""
    data: dict[str, Any] = {
        "name": "tiny_weather",
        "dt": 0.1,
        "duration": 1.0,
        "formation": {"nominal": NOMINAL, "edges": EDGES, "leaders": [1, 2, 3]},
        "initial": {
            "positions": {"random_box": {"min": [-30, -30], "max": [30, 30], "seed": 3, "min_separation": 4.0}},
            "velocities": {"speed": 15.0, "heading_range": [-0.5, 0.5], "seed": 3},
        },
        "maneuver": [{"t": 0.0}, {"t": 1.0, "b": [15.0, 0.0]}],
        "environment": {"wind": [0.0, 3.0, 0.0], "turbulence": {"model": "dryden", "severity": "light", "seed": 13}},
        "sensors": {"position_sigma_m": 1.0, "rate_hz": 5.0, "latency_s": 0.1, "seed": 13},
    }
    data.update(copy.deepcopy(changes))
    return data


def halved_speed_plant(scenario: Scenario, method: str) -> FlightRecord:
    """A stand-in plant (module level: it pickles): the ideal plant flying the scenario at half
    its initial speed, with a metric of its own in ``meta``."""
    slow = scenario.with_changes(v0=0.5 * np.asarray(scenario.v0))
    record = simulate(slow, method=method)
    return replace(record, meta={**record.meta, "plant_speed_factor": np.float64(0.5), "plant_note": "half"})


PLANT = sw.Plant("half-speed", halved_speed_plant, extra_keys=("plant_speed_factor", "plant_note"), options="--x")


def test_weather_and_noise_seeds_follow_the_variant_seed() -> None:
    base = load_scenario(weather())
    v = sw.variant(base, 1234)
    assert v.environment.turbulence.seed == 1234 and v.sensors.seed == 1234
    assert v.environment.wind == base.environment.wind and v.sensors.position_sigma_m == 1.0
    fixed = sw.variant(base, 1234, ["start", "velocity"])
    assert fixed.environment.turbulence.seed == 13 and fixed.sensors.seed == 13
    # a scenario without the blocks is left alone (no block appears)
    calm = sw.variant(load_scenario(weather(environment=None, sensors=None)), 5)
    assert calm.environment is None and calm.sensors is None
    # the sensors seed changes the ideal plant's flight: the noise is drawn anew per seed
    a = simulate(sw.variant(base, 7), method="proposed")
    b = simulate(sw.variant(base, 7, ["start", "velocity"]), method="proposed")
    assert not np.array_equal(a.p, b.p)


def test_an_injected_plant_flies_every_run_and_its_metrics_become_columns(tmp_path) -> None:
    job = sw.SweepJob.of(weather(), plant=PLANT)
    assert job.plant == "half-speed" and job.model is PLANT
    assert job.columns == (*sw.ROW_KEYS[:-1], "plant_speed_factor", "plant_note", "wall_time_s")
    task = sw.Task(1001, "proposed")
    row = sw.run_task(job, task)
    assert list(row) == list(job.columns)
    assert row["plant_speed_factor"] == 0.5 and type(row["plant_speed_factor"]) is float
    # oracle: the plant called by hand on the variant, and the ideal plant differs
    scenario = sw.variant(weather(), 1001)
    by_hand = sw.row_of(task, scenario, halved_speed_plant(scenario, "proposed"), PLANT.extra_keys)
    assert {k: v for k, v in row.items() if k != "wall_time_s"} == {
        k: v for k, v in by_hand.items() if k != "wall_time_s"
    }
    ideal = sw.run_task(sw.SweepJob.of(weather()), task)
    assert ideal["rms_tracking_error_m"] != row["rms_tracking_error_m"] and "plant_note" not in ideal
    # runs.csv carries the extra columns and reads back
    writer = sw.RunsWriter(tmp_path / "runs.csv", job.columns)
    writer.append(row)
    writer.finish()
    back = sw.read_runs_csv(tmp_path / "runs.csv")
    assert list(back[0]) == list(job.columns) and back[0]["plant_speed_factor"] == 0.5
    # local worker processes fly the injected plant too (it travels with the job)
    with sw.LocalRunner(job, 2) as runner:
        rows = [o.row for o in runner.outcomes([task])]
    assert {k: v for k, v in rows[0].items() if k != "wall_time_s"} == {
        k: v for k, v in row.items() if k != "wall_time_s"
    }


def failing_on_1002(scenario: Scenario, method: str) -> FlightRecord:
    """A stand-in plant whose aircraft 'does not trim' at variant 1002 (a plant's own ValueError)."""
    if "variant seed 1002" in scenario.description:
        raise ValueError("aircraft: JSBSim could not trim c172x at 12 m/s")
    return halved_speed_plant(scenario, method)


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_run_whose_plant_raises_is_lost_and_the_sweep_goes_on(jobs: int) -> None:
    job = sw.SweepJob.of(weather(duration=0.3), plant=sw.Plant("flaky", failing_on_1002))
    with sw.LocalRunner(job, jobs) as runner:
        outcomes = sorted(runner.outcomes(sw.tasks_of([1001, 1002, 1003], ["proposed"])), key=lambda o: o.task)
    assert [o.row is not None for o in outcomes] == [True, False, True]
    assert outcomes[1].error == "ValueError: aircraft: JSBSim could not trim c172x at 12 m/s"


def test_a_plant_name_or_column_may_not_clash() -> None:
    with pytest.raises(ValueError, match=r"Plant\.name"):
        sw.Plant("ideal", halved_speed_plant)
    with pytest.raises(ValueError, match=r"Plant\.extra_keys: collisions"):
        sw.Plant("x", halved_speed_plant, extra_keys=("collisions",))
