"""Sweeps over seeds (formation_core.sweep): variants, rows, statistics, runs.csv, local runners, tune over seeds."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest
from formation_core.errors import ScenarioError
from formation_core.metrics import METRIC_KEYS, compute_metrics
from formation_core.result import FlightRecord
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate
from formation_core.tune import COLLISION_PENALTY, seeds_cost, tune

from formation_core import sweep as sw

NOMINAL = [[20, 0], [10, 10], [10, -10], [0, 10], [0, -10], [-10, 10], [-10, -10]]
EDGES = [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]


def tiny(**changes: Any) -> dict[str, Any]:
    """A 2 s, 7-agent scenario with a random start and seeded headings."""
    data: dict[str, Any] = {
        "name": "tiny_sweep",
        "dt": 0.1,
        "duration": 2.0,
        "formation": {"nominal": NOMINAL, "edges": EDGES, "leaders": [1, 2, 3]},
        "initial": {
            "positions": {"random_box": {"min": [-30, -30], "max": [30, 30], "seed": 3, "min_separation": 4.0}},
            "velocities": {"speed": 15.0, "heading_range": [-0.5, 0.5], "seed": 3},
        },
        "maneuver": [{"t": 0.0}, {"t": 2.0, "b": [30.0, 0.0]}],
        "obstacles": [{"rect": [60, -5, 10, 10], "id": "block"}],
    }
    data.update(copy.deepcopy(changes))
    return data


def explicit() -> dict[str, Any]:
    """The tiny scenario flying in formation from an explicit start with explicit velocities."""
    return tiny(initial={"positions": NOMINAL, "velocities": [[15.0, 0.0]] * 7})


# --------------------------------------------------------------------------- variants


def test_random_start_and_velocity_take_the_seed() -> None:
    got = sw.variant(load_scenario(tiny()), 1234)
    by_hand = tiny()
    by_hand["initial"]["positions"]["random_box"]["seed"] = 1234
    by_hand["initial"]["velocities"]["seed"] = 1234
    oracle = load_scenario(by_hand)
    np.testing.assert_array_equal(got.p0, oracle.p0)
    np.testing.assert_array_equal(got.v0, oracle.v0)
    assert not np.array_equal(got.p0, load_scenario(tiny()).p0)
    only_start = sw.variant(load_scenario(tiny()), 1234, ["start"])
    np.testing.assert_array_equal(only_start.p0, oracle.p0)
    np.testing.assert_array_equal(only_start.v0, load_scenario(tiny()).v0)  # velocity seed untouched
    assert "variant seed 1234" in got.description


def test_explicit_start_and_velocities_are_jittered_within_the_documented_bounds() -> None:
    base = load_scenario(explicit())
    seen = []
    for seed in range(5):
        v = sw.variant(base, seed)
        dp, dv = v.p0 - base.p0, v.v0 - base.v0
        assert np.all(np.abs(dp) <= sw.START_JITTER_M) and np.all(np.abs(dv) <= sw.VELOCITY_JITTER_MPS)
        assert np.all(dp != 0.0) and np.all(dv != 0.0)
        seen.append(v.p0)
        np.testing.assert_array_equal(sw.variant(base, seed).p0, v.p0)  # deterministic
    assert len({a.tobytes() for a in seen}) == 5
    again = load_scenario(sw.variant_mapping(base, 3))  # the written-out variant flies as it is
    np.testing.assert_array_equal(again.p0, sw.variant(base, 3).p0)


@pytest.fixture
def flaky_variation():
    """A registered variation whose first draw of every variant puts agent 1 inside the obstacle."""
    calls: list[int] = []

    def apply(mapping: dict[str, Any], seed: int, rng: np.random.Generator) -> bool:
        calls.append(seed)
        first = len(calls) == 1
        mapping["initial"]["positions"][0] = [65.0, 0.0] if first else [24.0, 0.0]
        return True

    sw.register_variation(sw.Variation("flaky", "test only", apply, retry_fields=("initial.positions",)))
    yield calls
    del sw.VARIATIONS["flaky"]


def test_a_registered_variation_takes_part_and_a_rejected_draw_is_redrawn(flaky_variation: list[int]) -> None:
    assert sw.parse_vary("start,flaky") == ("start", "flaky")
    v = sw.variant(load_scenario(explicit()), 7, ["flaky"])
    assert flaky_variation == [7, 7]  # the first draw was rejected (agent 1 inside 'block'), the second kept
    assert v.p0[0].tolist() == [24.0, 0.0]


def test_bad_variations_and_seeds() -> None:
    with pytest.raises(sw.SweepError, match=r"--vary: unknown variation 'wind'"):
        sw.parse_vary("start,wind")
    with pytest.raises(sw.SweepError, match="--vary: empty"):
        sw.parse_vary(" , ")
    with pytest.raises(sw.SweepError, match="twice"):
        sw.parse_vary("start,start")
    with pytest.raises(sw.SweepError, match="seed: must be an integer >= 0"):
        sw.variant(tiny(), -1)
    with pytest.raises(sw.SweepError, match="--plant: unknown plant 'jsbsim'"):
        sw.SweepJob.of(tiny(), plant="jsbsim")
    with pytest.raises(sw.SweepError, match="--method"):
        sw.parse_methods("all")
    with pytest.raises(sw.SweepError, match="--jobs"):
        sw.LocalRunner(sw.SweepJob.of(tiny()), 0)
    with pytest.raises(ScenarioError):  # a bad base scenario is not retried
        sw.variant(tiny(duration=-1.0), 1)


# --------------------------------------------------------------------------- rows


def _record(final_errors: list[float], crashed_last: list[bool], tol: float = 10.0) -> FlightRecord:
    n = len(final_errors)
    t = np.array([0.0, 0.1])
    p_star = np.zeros((2, n, 2))
    p_star[:, :, 1] = 50.0 * np.arange(n)  # agents far apart
    p = p_star.copy()
    p[1, :, 0] = final_errors
    crashed = np.zeros((2, n), dtype=bool)
    crashed[1] = crashed_last
    return FlightRecord(
        t=t, p=p, v=np.zeros_like(p), u=np.zeros_like(p), p_star=p_star, v_star=np.zeros_like(p), crashed=crashed,
        leaders=[0], vl_p=np.zeros((2, 2)), vl_v=np.zeros((2, 2)), speed_scale=np.ones(2), obstacles=[],
        nominal=np.zeros((n, 2)), edges=[], agent_radius=1.0, tracking_tolerance=tol, meta={},
    )  # fmt: skip


def test_final_tracking_and_rejoined_count_the_survivors_only() -> None:
    assert sw.final_tracking(_record([1.0, 9.5, 300.0], [False, False, True])) == (2, 9.5)
    assert sw.final_tracking(_record([1.0, 2.0], [True, True])) == (0, None)
    scenario = load_scenario(tiny())
    task = sw.Task(5, "proposed")
    row = sw.row_of(task, scenario, _record([1.0, 10.0, 300.0], [False, False, True]))
    assert row["rejoined"] is True and row["survivors"] == 2 and row["final_max_tracking_error_m"] == 10.0
    assert sw.row_of(task, scenario, _record([1.0, 10.5], [False, False]))["rejoined"] is False
    assert sw.row_of(task, scenario, _record([1.0, 2.0], [True, True]))["rejoined"] is False
    assert tuple(row) == sw.ROW_KEYS and set(METRIC_KEYS) <= set(row)


def test_run_task_row_equals_an_independent_flight() -> None:
    job = sw.SweepJob.of(load_scenario(tiny()))
    row = sw.run_task(job, sw.Task(1001, "affine"))
    by_hand = tiny()
    by_hand["initial"]["positions"]["random_box"]["seed"] = 1001
    by_hand["initial"]["velocities"]["seed"] = 1001
    metrics = compute_metrics(simulate(load_scenario(by_hand), "affine"))
    for key in METRIC_KEYS:
        if key != "wall_time_s":
            assert row[key] == metrics[key], key
    assert (row["seed"], row["method"], row["scenario"], row["agents"]) == (1001, "affine", "tiny_sweep", 7)


# --------------------------------------------------------------------------- statistics and runs.csv


def _row(seed: int, method: str, acc: float, collisions: int = 0, rejoined: bool = True, **kw: Any) -> dict[str, Any]:
    row = {k: None for k in sw.ROW_KEYS}
    row.update(seed=seed, method=method, track_accuracy_pct=acc, collisions=collisions, rejoined=rejoined)
    row.update(min_interagent_distance_m=float(seed % 7), **kw)
    return row


def test_summary_counts_distributions_and_worst_seeds() -> None:
    acc = [90.0, 40.0, 70.0, 95.0, 60.0, 85.0]
    rows = [_row(1000 + k, "proposed", a) for k, a in enumerate(acc)]
    rows[3]["collisions"] = 2  # seed 1003: best accuracy, but it collides
    rows[5]["rejoined"] = False  # seed 1005
    rows.append(_row(1000, "affine", 10.0, collisions=1, rejoined=False))
    s = sw.summarize(rows, ("proposed", "affine"), scenario="x", seeds=range(1000, 1006)).as_dict()
    m = s["methods"]["proposed"]
    assert (m["runs"], m["collision_free"], m["all_rejoined"]) == (6, 5, 5)
    assert m["accuracy_pct"] == {
        "median": float(np.median(acc)), "p10": float(np.percentile(acc, 10)), "min": 40.0,
        "mean": float(np.mean(acc)), "max": 95.0,
    }  # fmt: skip
    assert m["accuracy_pct"]["p10"] == pytest.approx(50.0)  # linear interpolation between 40 and 60
    assert m["min_obstacle_clearance_m"] is None  # no obstacle in any run
    assert m["min_interagent_distance_m"]["min"] == 0.0  # seed 1001 % 7
    assert [w["seed"] for w in m["worst"]] == [1003, 1005, 1001]  # collision, not rejoined, lowest accuracy
    assert s["methods"]["affine"]["runs"] == 1 and s["seeds"] == {"first": 1000, "last": 1005, "count": 6}
    assert sw.distribution([None, math.nan]) is None


def test_runs_csv_is_written_as_rows_come_and_reads_back_exactly(tmp_path) -> None:
    path = tmp_path / "runs.csv"
    writer = sw.RunsWriter(path)
    late = _row(1001, "proposed", 1.0 / 3.0, wall_time_s=0.1)
    early = _row(1000, "affine", 2.0 / 3.0, collisions=3, rejoined=False)
    first = _row(1000, "proposed", 99.0)
    writer.append(late)
    assert sw.read_runs_csv(path) == [late]  # on disk before the sweep ends
    writer.append(early)
    writer.append(first)
    assert writer.finish() == [first, early, late]  # seed, then proposed before affine
    assert sw.read_runs_csv(path) == [first, early, late]
    with pytest.raises(sw.SweepError, match="--out: cannot write"):
        sw.RunsWriter(tmp_path / "missing" / "runs.csv")


def test_local_processes_give_the_rows_of_one_process() -> None:
    job = sw.SweepJob.of(load_scenario(tiny()))
    tasks = sw.tasks_of([1000, 1001, 1002], sw.METHODS)
    with sw.LocalRunner(job, 1) as runner:
        serial = [o.row for o in runner.outcomes(tasks)]
    with sw.LocalRunner(job, 2) as runner:
        outcomes = list(runner.outcomes(tasks))
    assert all(o.error is None for o in outcomes)
    parallel = {(o.task.seed, o.task.method): o.row for o in outcomes}
    assert len(parallel) == len(tasks)
    for row in serial:
        other = parallel[(row["seed"], row["method"])]
        assert {k: v for k, v in row.items() if k != "wall_time_s"} == {
            k: v for k, v in other.items() if k != "wall_time_s"
        }


# --------------------------------------------------------------------------- tune over seeds


def test_seeds_cost_penalises_any_collision() -> None:
    clean = [{"track_accuracy_pct": a, "collisions": 0, "min_obstacle_clearance_m": 1.0} for a in (90.0, 70.0, 80.0)]
    assert seeds_cost(clean, "mean") == pytest.approx((20.0, 80.0))
    assert seeds_cost(clean, "p0") == pytest.approx((30.0, 70.0))
    dirty = [*clean[:2], {"track_accuracy_pct": 100.0, "collisions": 1, "min_obstacle_clearance_m": -0.5}]
    cost, stat = seeds_cost(dirty, "mean")
    assert stat == pytest.approx(260.0 / 3.0) and cost > COLLISION_PENALTY > seeds_cost(clean, "p0")[0]
    with pytest.raises(ValueError, match="statistic"):
        seeds_cost(clean, "median")


def test_tune_over_seeds_scores_every_variant() -> None:
    scenario = load_scenario(tiny())
    result = tune(scenario, max_evals=2, seeds=[1000, 1001], statistic="p50")
    start = result.start
    assert start.runs == 2 and len(result.evaluations) == 2
    flights = [compute_metrics(simulate(sw.variant(scenario, s), "proposed")) for s in (1000, 1001)]
    assert (start.cost, start.accuracy_pct) == seeds_cost(flights, "p50")
    assert start.collisions == sum(f["collisions"] for f in flights)


def test_accuracy_figure_plots_every_run() -> None:
    from formation_core.figures import lines_by_gid, sweep_accuracy_figure

    values = {"proposed": [90.0, 80.5, 70.25], "affine": [60.0]}
    fig = sweep_accuracy_figure(values, "t", {"affine": "0 collision-free"})
    lines = lines_by_gid(fig)
    for method, v in values.items():
        assert lines[f"sweep_accuracy:{method}"].get_ydata().tolist() == v
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert labels == ["proposed\n(3 runs)", "affine\n(1 runs)\n0 collision-free"]


def test_local_workers_hold_a_bounded_window_and_stop_between_waits() -> None:
    """The pool holds at most IN_FLIGHT_PER_WORKER runs per worker, and a stop request (the
    CLI's SIGINT handler) ends the outcomes with KeyboardInterrupt outside the futures' locks:
    the runner then cancels and terminates without deadlocking (a 5000-run sweep once hung)."""
    import threading

    job = sw.SweepJob.of(load_scenario(tiny()))
    tasks = sw.tasks_of(list(range(1000, 1040)), ("proposed",))
    stop = threading.Event()
    with pytest.raises(KeyboardInterrupt), sw.LocalRunner(job, 2) as runner:
        for k, _ in enumerate(runner.outcomes(tasks, stop)):
            queued = len(runner._pool._pending_work_items)  # submitted, not yet finished
            assert queued <= sw.IN_FLIGHT_PER_WORKER * 2
            if k == 2:
                stop.set()
        pytest.fail("the stop request was not honoured")
    assert runner._pool is None  # closed (terminated) on the way out
