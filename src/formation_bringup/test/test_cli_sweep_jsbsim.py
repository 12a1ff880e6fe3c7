"""``formation sweep --plant jsbsim``: each seed is the single run ``formation simulate --plant jsbsim --seed K``.

The oracle is the single-run path: ``formation simulate SCENARIO --plant jsbsim --seed K`` flies
variant K through the lockstep MAVLink chain (mavlink_bridge.batch.simulate_plant) on its own;
the sweep's row of seed K must carry the same numbers, locally and on a Dask cluster. The
scenario is c172x_obstacles_weather (wind, moderate turbulence, noisy late fixes) cut to 1 s.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from formation_bringup import cli
from formation_core import sweep as sw

pytest.importorskip("jsbsim")

ROOT = Path(__file__).resolve().parents[3]
WEATHER = ROOT / "scenarios" / "c172x_obstacles_weather.yaml"
MEASURED = ("wall_time_s",)  # the only column that differs between two flights of the same run
SEEDS = (1000, 1001)


@pytest.fixture(scope="module")
def short(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """c172x_obstacles_weather cut to 1 s (10 agent steps, 50 bridge substeps of 20 ms, 100 JSBSim steps)."""
    data = yaml.safe_load(WEATHER.read_text(encoding="utf-8"))
    data["duration"] = 1.0
    path = tmp_path_factory.mktemp("jsbsweep") / "c172x_weather_short.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _sweep(short: Path, out: Path, *extra: str) -> list[dict[str, Any]]:
    argv = ["sweep", str(short), "--plant", "jsbsim", "--aircraft", "c172x", "--seeds", str(len(SEEDS))]
    argv += ["--first-seed", str(SEEDS[0]), "--method", "proposed", "--quiet", "--no-figures", "--out", str(out)]
    assert cli.main([*argv, *extra]) == 0
    return sw.read_runs_csv(out / "runs.csv")


def _simulate(short: Path, out: Path, seed: int, *extra: str) -> dict[str, Any]:
    argv = ["simulate", str(short), "--plant", "jsbsim", "--aircraft", "c172x", "--method", "proposed"]
    argv += ["--seed", str(seed), "--quiet", "--no-figures", "--out", str(out), *extra]
    assert cli.main(argv) == 0
    return json.loads((out / "metrics.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def local_rows(short: Path, tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    return _sweep(short, tmp_path_factory.mktemp("local"), "--jobs", "1")


def test_each_row_is_the_single_jsbsim_run_of_its_seed(
    short: Path, local_rows: list[dict[str, Any]], tmp_path: Path
) -> None:
    assert [(r["seed"], r["method"]) for r in local_rows] == [(s, "proposed") for s in SEEDS]
    for row in local_rows:
        metrics = _simulate(short, tmp_path / f"seed{row['seed']}", row["seed"])
        assert metrics["steps"] == 10 and metrics["aircraft_crashes"] == 0
        compared = [k for k in metrics if k not in MEASURED and k in row]
        # every metric of the single run is a column, the chain's realisation metrics included
        assert {"accel_realisation_rms_mps2", "attitude_error_p99_deg", "track_accuracy_pct"} <= set(compared)
        for key in compared:
            assert row[key] == metrics[key], (row["seed"], key)
    # the seeds are different flights
    assert local_rows[0]["rms_tracking_error_m"] != local_rows[1]["rms_tracking_error_m"]


def test_the_variant_weather_and_noise_are_flown_not_the_files(
    short: Path, local_rows: list[dict[str, Any]], tmp_path: Path
) -> None:
    """Seed K sets the turbulence and sensor seeds to K: with them held at the file's (13), the
    same start and velocities fly differently, so the sweep's aircraft flew the variant's."""
    seed = SEEDS[0]
    held = _simulate(short, tmp_path / "held", seed, "--vary", "start,velocity")
    row = next(r for r in local_rows if r["seed"] == seed)
    assert held["rms_tracking_error_m"] != row["rms_tracking_error_m"]
    assert held["attitude_error_rms_deg"] != row["attitude_error_rms_deg"]


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of one worker process (its JSBSim and MAVLink chain are imported there)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        processes=True, n_workers=1, threads_per_worker=1, dashboard_address=None, silence_logs=40
    ) as local:
        yield local


def test_dask_workers_fly_the_same_rows(
    short: Path, local_rows: list[dict[str, Any]], tmp_path: Path, cluster: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    remote = _sweep(short, tmp_path / "dask", "--scheduler", cluster.scheduler_address)
    out = capsys.readouterr().out
    assert f"plant jsbsim --aircraft c172x, on Dask scheduler {cluster.scheduler_address}" in out
    rerun = next(line for line in out.splitlines() if "rerun: formation simulate" in line)
    assert f"{short} --method proposed --seed" in rerun and rerun.endswith("--plant jsbsim --aircraft c172x")

    def unmeasured(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
        return [{k: v for k, v in r.items() if k not in MEASURED} for r in rows]

    assert unmeasured(remote) == unmeasured(local_rows)


@pytest.mark.parametrize(
    ("args", "option", "says"),
    [
        (["--plant", "jsbsim", "--aircraft", "c172"], "--aircraft", "unknown JSBSim aircraft 'c172'"),
        (["--plant", "jsbsim", "--aircraft", "C172X"], "--aircraft", "did you mean 'c172x'"),
        (["--plant", "jsbsim", "--aircraft", "pa28"], "--aircraft", "no autopilot gains"),
        (["--aircraft", "c172x"], "--aircraft", "only with --plant jsbsim"),
        (["--plant", "jsbsim", "--airframe", "/nonexistent.yaml"], "--airframe", "no such file"),
        (["--plant", "6dof"], "--plant", "known: ideal, point-mass, jsbsim"),
    ],
)
def test_bad_plant_options_are_one_line_and_exit_2(
    short: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], option: str, says: str
) -> None:
    code = cli.main(["sweep", str(short), "--quiet", "--no-figures", "--out", str(tmp_path / "out"), *args])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith(f"formation sweep: error: {option}") and "\n" not in err, err
    assert says in err, err
    if "unknown JSBSim" in says:
        assert "c172x" in err and "J3Cub" in err  # the message lists the aircraft available
