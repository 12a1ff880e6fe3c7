"""trajectory.npz round trip: load_trajectory(save_trajectory(record)) is exact."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from formation_core.errors import FormationError
from formation_core.metrics import compute_metrics
from formation_core.obstacles import Circle, Polygon, Rectangle
from formation_core.record_io import ARRAY_FIELDS, load_trajectory, save_trajectory
from formation_core.result import FlightRecord
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate

NOMINAL = [[20, 0], [10, 10], [10, -10], [0, 10], [0, -10], [-10, 10], [-10, -10]]
EDGES = [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]


def _assert_same(a: FlightRecord, b: FlightRecord) -> None:
    for f in dataclasses.fields(FlightRecord):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray), f.name
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            assert np.array_equal(x, y), f.name
        else:
            assert type(x) is type(y), f.name
            assert x == y, f.name


@pytest.fixture(scope="module")
def record() -> FlightRecord:
    scenario = load_scenario(
        {
            "name": "io",
            "dt": 0.1,
            "duration": 2.0,
            "formation": {"nominal": NOMINAL, "edges": EDGES, "leaders": [1, 2, 3]},
            "initial": {"positions": {"random_box": {"min": [-10, -10], "max": [10, 10], "seed": 3}}},
            "maneuver": [{"t": 0.0}, {"t": 2.0, "b": [30.0, 0.0]}],
            "obstacles": [
                {"rect": [30, -5, 10, 10], "id": "block"},
                {"circle": {"center": [40, 30], "radius": 5.5}, "id": "pop", "appear_at": 0.5, "vanish_at": 1.5},
                {"polygon": [[0, 40], [10, 40], [5, 48.1]], "appear_at": 1.0},
            ],
        }
    )
    return simulate(scenario, "affine")


def test_round_trip_is_exact(tmp_path: Any, record: FlightRecord) -> None:
    path = save_trajectory(record, tmp_path / "trajectory.npz")
    back = load_trajectory(path)
    _assert_same(record, back)
    assert back.edges and all(isinstance(e, tuple) for e in back.edges)
    assert back.meta["wall_time_s"] == record.meta["wall_time_s"]
    assert compute_metrics(back) == compute_metrics(record)


def test_obstacles_keep_kind_id_and_window(tmp_path: Any, record: FlightRecord) -> None:
    back = load_trajectory(save_trajectory(record, tmp_path / "t.npz"))
    assert [type(o) for o in back.obstacles] == [Rectangle, Circle, Polygon]
    assert [(o.id, o.appear_at, o.vanish_at) for o in back.obstacles] == [
        ("block", None, None),
        ("pop", 0.5, 1.5),
        ("obs2", 1.0, None),  # the scenario default id
    ]


def test_unnamed_obstacle_and_odd_meta(tmp_path: Any, record: FlightRecord) -> None:
    odd = dataclasses.replace(
        record,
        obstacles=[Circle((1.0, 2.0), 0.1 + 0.2)],  # id "" (not from a file)
        meta={"scenario": "x", "nested": {"a": [1, 2.5, None]}, "wall_time_s": 1 / 3},
        leaders=[2, 0, 1],
    )
    back = load_trajectory(save_trajectory(odd, tmp_path / "odd.npz"))
    _assert_same(odd, back)


def test_exact_file_name_and_plain_numpy_load(tmp_path: Any, record: FlightRecord) -> None:
    path = tmp_path / "no_suffix"
    save_trajectory(record, path)
    assert path.exists() and not (tmp_path / "no_suffix.npz").exists()
    with np.load(path, allow_pickle=False) as data:
        assert set(ARRAY_FIELDS) <= set(data.files)
        assert data["edges"].shape == (len(record.edges), 2)


def test_bad_files_raise_formation_error(tmp_path: Any) -> None:
    with pytest.raises(FormationError, match="cannot read"):
        load_trajectory(tmp_path / "missing.npz")
    other = tmp_path / "other.npz"
    np.savez(other, t=np.zeros(3))
    with pytest.raises(FormationError, match="missing p"):
        load_trajectory(other)
