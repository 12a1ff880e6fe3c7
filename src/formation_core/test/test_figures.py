"""Figures of a flight (paper Figs. 7-10): files written, and the plotted data is the data.

Each figure's line artists are read back (by gid) and compared with arrays computed here
independently from the FlightRecord; crashed samples must be NaN in the error figures.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from formation_core.figures import (
    FIGURES,
    compare_figure,
    figure_data,
    lines_by_gid,
    make_figure,
    obstacle_label,
    write_figures,
)
from formation_core.metrics import compute_metrics
from formation_core.result import FlightRecord
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate
from matplotlib import _pylab_helpers
from matplotlib.figure import Figure
from matplotlib.image import imread
from matplotlib.patches import Polygon as PolygonPatch

SCENARIOS_DIR = Path(__file__).resolve().parents[3] / "scenarios"
NOMINAL = [[20, 0], [10, 10], [10, -10], [0, 10], [0, -10], [-10, 10], [-10, -10]]
EDGES = [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]


def tiny_mapping() -> dict[str, Any]:
    """3 s, 7 agents, a block and a sudden disc: agents collide, so masking is exercised."""
    return copy.deepcopy(
        {
            "name": "tiny",
            "dt": 0.1,
            "duration": 3.0,
            "formation": {"nominal": NOMINAL, "edges": EDGES, "leaders": [1, 2, 3]},
            "initial": {
                "positions": {"random_box": {"min": [-10, -10], "max": [10, 10], "seed": 3}},
                "velocities": {"speed": 15.0},
            },
            "maneuver": [{"t": 0.0}, {"t": 3.0, "b": [45.0, 0.0]}],
            "obstacles": [
                {"rect": [30, -5, 10, 10], "id": "block"},
                {"circle": {"center": [40, 30], "radius": 5}, "id": "pop", "appear_at": 1.0, "vanish_at": 2.0},
            ],
        }
    )


@pytest.fixture(scope="module")
def records() -> dict[str, FlightRecord]:
    scenario = load_scenario(tiny_mapping())
    return {method: simulate(scenario, method) for method in ("affine", "proposed")}


@pytest.fixture(scope="module", params=["affine", "proposed"])
def record(request: pytest.FixtureRequest, records: dict[str, FlightRecord]) -> FlightRecord:
    return records[request.param]


def _masked(values: np.ndarray, crashed: np.ndarray) -> np.ndarray:
    out = values.astype(float).copy()
    for k in range(crashed.shape[0]):
        for i in range(crashed.shape[1]):
            if crashed[k, i]:
                out[k, i] = math.nan
    return out


def _y(fig: Figure, gid: str) -> np.ndarray:
    return np.asarray(lines_by_gid(fig)[gid].get_ydata(), dtype=float)


def _x(fig: Figure, gid: str) -> np.ndarray:
    return np.asarray(lines_by_gid(fig)[gid].get_xdata(), dtype=float)


def test_scenario_exercises_crashes(records: dict[str, FlightRecord]) -> None:
    assert records["affine"].crashed[-1].any(), "the tiny scenario must crash someone under the affine law"


def test_figure_data_names_match_figures(record: FlightRecord) -> None:
    assert list(figure_data(record)) == list(FIGURES)


def test_tracking_error_plots_masked_position_error(record: FlightRecord) -> None:
    expected = _masked(np.sqrt(((record.p - record.p_star) ** 2).sum(axis=2)), record.crashed)
    data = figure_data(record)["tracking_error"]
    np.testing.assert_allclose(data["error"], expected, rtol=0, atol=1e-12)
    fig = make_figure("tracking_error", record)
    for i in range(record.num_agents):
        np.testing.assert_array_equal(_x(fig, f"tracking_error:error:{i}"), record.t)
        np.testing.assert_allclose(_y(fig, f"tracking_error:error:{i}"), expected[:, i], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(_y(fig, "tracking_error:tolerance"), [record.tracking_tolerance] * 2)


def test_crashed_samples_are_nan_in_error_figures(records: dict[str, FlightRecord]) -> None:
    record = records["affine"]
    data = figure_data(record)
    for i in np.flatnonzero(record.crashed[-1]):
        k0 = int(np.argmax(record.crashed[:, i]))
        for name in ("tracking_error", "velocity_error"):
            err = data[name]["error"][:, i]
            assert np.all(np.isnan(err[k0:])), (name, i)
            assert np.all(np.isfinite(err[:k0])), (name, i)


def test_velocity_error_and_total(record: FlightRecord) -> None:
    expected = _masked(np.sqrt(((record.v - record.v_star) ** 2).sum(axis=2)), record.crashed)
    total = np.array(
        [sum(x for x in row if not math.isnan(x)) if not np.all(np.isnan(row)) else math.nan for row in expected]
    )
    fig = make_figure("velocity_error", record)
    for i in range(record.num_agents):
        np.testing.assert_allclose(_y(fig, f"velocity_error:error:{i}"), expected[:, i], rtol=0, atol=1e-12)
    np.testing.assert_allclose(_y(fig, "velocity_error:total"), total, rtol=1e-12, atol=1e-12)


def test_velocities_speed_and_components(record: FlightRecord) -> None:
    fig = make_figure("velocities", record)
    for i in range(record.num_agents):
        speed = np.array([math.hypot(*row) for row in record.v[:, i]])
        np.testing.assert_allclose(_y(fig, f"velocities:speed:{i}"), speed, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(_y(fig, f"velocities:vx:{i}"), record.v[:, i, 0])
        np.testing.assert_array_equal(_y(fig, f"velocities:vy:{i}"), record.v[:, i, 1])
    vl_speed = np.array([math.hypot(*row) for row in record.vl_v])
    np.testing.assert_allclose(_y(fig, "velocities:vl_speed"), vl_speed, rtol=1e-12, atol=1e-12)


def test_acceleration_magnitude(record: FlightRecord) -> None:
    fig = make_figure("acceleration", record)
    for i in range(record.num_agents):
        accel = np.array([math.hypot(*row) for row in record.u[:, i]])
        np.testing.assert_allclose(_y(fig, f"acceleration:accel:{i}"), accel, rtol=1e-12, atol=1e-12)


def test_speed_scale(record: FlightRecord) -> None:
    fig = make_figure("speed_scale", record)
    np.testing.assert_array_equal(_y(fig, "speed_scale:speed_scale"), record.speed_scale)


def _brute_min_distance(record: FlightRecord) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: least distance over agents not crashed before k, least clearance - radius."""
    k_count, n, _ = record.p.shape
    inter = np.full(k_count, math.nan)
    clear = np.full(k_count, math.nan)
    for k in range(k_count):
        present = [i for i in range(n) if k == 0 or not record.crashed[k - 1, i]]
        gaps = [float(np.linalg.norm(record.p[k, i] - record.p[k, j])) for i in present for j in present if i < j]
        if gaps:
            inter[k] = min(gaps)
        active = [o for o in record.obstacles if o.active(record.t[k])]
        sds = [float(o.signed_distance(record.p[k, i, :2])) for o in active for i in present]
        if sds:
            clear[k] = min(sds) - record.agent_radius
    return inter, clear


def test_min_distance_series_and_metrics(record: FlightRecord) -> None:
    inter, clear = _brute_min_distance(record)
    fig = make_figure("min_distance", record)
    np.testing.assert_allclose(_y(fig, "min_distance:interagent"), inter, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(_y(fig, "min_distance:clearance"), clear, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(_y(fig, "min_distance:collision_distance"), [2 * record.agent_radius] * 2)
    metrics = compute_metrics(record)
    assert np.nanmin(inter) == pytest.approx(metrics["min_interagent_distance_m"], abs=1e-12)
    assert np.nanmin(clear) == pytest.approx(metrics["min_obstacle_clearance_m"], abs=1e-12)


def test_paths_plot_trajectories_plans_leader_and_obstacles(record: FlightRecord) -> None:
    fig = make_figure("paths", record)
    for i in range(record.num_agents):
        np.testing.assert_array_equal(_x(fig, f"paths:p_xy:{i}"), record.p[:, i, 0])
        np.testing.assert_array_equal(_y(fig, f"paths:p_xy:{i}"), record.p[:, i, 1])
        np.testing.assert_array_equal(_x(fig, f"paths:p_star_xy:{i}"), record.p_star[:, i, 0])
        np.testing.assert_array_equal(_y(fig, f"paths:p_star_xy:{i}"), record.p_star[:, i, 1])
        color = lines_by_gid(fig)[f"paths:p_xy:{i}"].get_color()
        assert color == ("tab:red" if i in record.leaders else "tab:blue")
        assert lines_by_gid(fig)[f"paths:p_star_xy:{i}"].get_linestyle() == "--"
    vl = lines_by_gid(fig)["paths:vl_xy"]
    assert vl.get_linestyle() == ":"
    np.testing.assert_array_equal(vl.get_xydata(), record.vl_p[:, :2])
    snapshots = [gid for gid in lines_by_gid(fig) if gid.startswith("paths:snapshot:")]
    assert 1 <= len(snapshots) <= 6
    patches = [p for p in fig.axes[0].patches if isinstance(p, PolygonPatch)]
    assert [p.get_label() for p in patches] == ["block", "pop (active 1-2 s)"]
    np.testing.assert_allclose(patches[0].get_xy()[:4], record.obstacles[0].as_polygon())


def test_snapshot_edges_are_graph_edges_at_snapshot_times(records: dict[str, FlightRecord]) -> None:
    record = records["proposed"]
    data = figure_data(record)["paths"]
    fig = make_figure("paths", record)
    k = int(data["snapshot_index"][0])
    xs = _x(fig, "paths:snapshot:0").reshape(-1, 3)
    ys = _y(fig, "paths:snapshot:0").reshape(-1, 3)
    expected = [(i, j) for i, j in record.edges if not (record.crashed[k, i] or record.crashed[k, j])]
    assert len(xs) == len(expected)
    for (x0, x1, gap), (y0, y1, _), (i, j) in zip(xs, ys, expected, strict=True):
        assert (x0, y0, x1, y1) == (*record.p[k, i, :2], *record.p[k, j, :2])
        assert math.isnan(gap)


def test_obstacle_label_windows() -> None:
    from formation_core.obstacles import Circle

    assert obstacle_label(Circle((0, 0), 1.0, id="a"), 0) == "a"
    assert obstacle_label(Circle((0, 0), 1.0, id="b", appear_at=13.0, vanish_at=19.0), 0) == "b (active 13-19 s)"
    assert obstacle_label(Circle((0, 0), 1.0, appear_at=2.0), 4) == "obstacle 5 (from 2 s)"


def test_write_figures_png_files(tmp_path: Any, records: dict[str, FlightRecord]) -> None:
    before = _pylab_helpers.Gcf.get_num_fig_managers()
    paths = write_figures(records["proposed"], tmp_path / "figs")
    assert list(paths) == list(FIGURES)
    for name, path in paths.items():
        with open(path, "rb") as handle:
            assert handle.read(8) == b"\x89PNG\r\n\x1a\n", name
        image = imread(path)
        assert image.shape[0] > 100 and image.shape[1] > 100
        assert np.ptp(image[..., :3]) > 0, f"{name}.png is blank"
    assert _pylab_helpers.Gcf.get_num_fig_managers() == before  # no pyplot figures created


def test_compare_figure_mean_and_max(records: dict[str, FlightRecord]) -> None:
    fig = compare_figure(records)
    for method, record in records.items():
        err = _masked(np.sqrt(((record.p - record.p_star) ** 2).sum(axis=2)), record.crashed)
        mean = np.array([np.mean(row[~np.isnan(row)]) if (~np.isnan(row)).any() else math.nan for row in err])
        peak = np.array([np.max(row[~np.isnan(row)]) if (~np.isnan(row)).any() else math.nan for row in err])
        np.testing.assert_allclose(_y(fig, f"compare:mean:{method}"), mean, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(_y(fig, f"compare:max:{method}"), peak, rtol=1e-12, atol=1e-12)


def _synthetic(all_crash: bool) -> FlightRecord:
    k, n = 5, 3
    t = np.arange(k) * 0.5
    p = np.zeros((k, n, 2))
    p[:, :, 0] = np.arange(n) * 10.0
    p[:, :, 1] = t[:, None]
    crashed = np.zeros((k, n), dtype=bool)
    crashed[2:, 1] = True
    if all_crash:
        crashed[3:, :] = True
    return FlightRecord(
        t=t,
        p=p,
        v=np.ones((k, n, 2)),
        u=np.zeros((k, n, 2)),
        p_star=p + 1.0,
        v_star=np.zeros((k, n, 2)),
        crashed=crashed,
        leaders=[0, 1, 2],
        vl_p=p.mean(axis=1),
        vl_v=np.ones((k, 2)),
        speed_scale=np.ones(k),
        obstacles=[],
        nominal=p[0],
        edges=[(0, 1), (1, 2)],
        agent_radius=1.0,
        tracking_tolerance=2.0,
        meta={},
    )


def test_synthetic_record_masks_and_all_crashed_rows() -> None:
    data = figure_data(_synthetic(all_crash=True))
    err = data["tracking_error"]["error"]
    assert np.isnan(err[2:, 1]).all() and np.isnan(err[3:]).all()
    np.testing.assert_allclose(err[:2], math.sqrt(2.0))
    total = data["velocity_error"]["total"]
    np.testing.assert_allclose(total[:2], 3 * math.sqrt(2.0))
    np.testing.assert_allclose(total[2], 2 * math.sqrt(2.0))
    assert np.isnan(total[3:]).all()
    assert np.isnan(data["min_distance"]["clearance"]).all()  # no obstacle at all
    for name in FIGURES:  # every figure still draws
        assert isinstance(make_figure(name, _synthetic(all_crash=True)), Figure)


def test_unknown_figure_name() -> None:
    with pytest.raises(ValueError, match="unknown"):
        make_figure("nope", _synthetic(all_crash=False))


def test_compare_figure_marks_each_agents_crash(records: dict[str, FlightRecord]) -> None:
    fig = compare_figure(records)
    for method, record in records.items():
        first = [
            (i, int(np.argmax(record.crashed[:, i]))) for i in range(record.num_agents) if record.crashed[:, i].any()
        ]
        marks = lines_by_gid(fig).get(f"compare:crashes:{method}")
        if not first:
            assert marks is None, method
            continue
        np.testing.assert_allclose(sorted(marks.get_xdata()), sorted(record.t[k] for _, k in first))
        assert marks.get_label().startswith(f"{method}: {len(first)} crashed (uav{first[0][0] + 1}")
        assert marks.get_label() in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def test_each_obstacle_has_its_own_legend_entry_and_labels_stay_off_the_paths() -> None:
    scenario = load_scenario(SCENARIOS_DIR / "phase3.yaml")
    record = simulate(scenario, "proposed")
    fig = make_figure("paths", record)
    ax = fig.axes[0]
    patches = [p for p in ax.patches if str(p.get_gid()).startswith("paths:obstacle")]
    assert len(patches) == 3
    looks = {(tuple(np.round(p.get_facecolor(), 3)), p.get_hatch()) for p in patches}
    assert len(looks) == 3, "the three obstacles look alike"
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    labels = [t for t in ax.texts if str(t.get_gid()).startswith("paths:snapshot_label")]
    assert labels
    path_px = ax.transData.transform(record.p[:, :, :2].reshape(-1, 2))
    for label in labels:
        box = label.get_window_extent(renderer)
        inside = (
            (path_px[:, 0] >= box.x0)
            & (path_px[:, 0] <= box.x1)
            & (path_px[:, 1] >= box.y0)
            & (path_px[:, 1] <= box.y1)
        )
        assert not inside.any(), f"{label.get_text()} covers the paths"
