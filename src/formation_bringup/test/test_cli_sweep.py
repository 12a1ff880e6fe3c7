"""``formation sweep`` end to end: outputs, the rerun command, bad input, Ctrl-C, and a Dask LocalCluster."""

from __future__ import annotations

import functools
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from formation_core.scenario import load_scenario

from formation_bringup import cli
from formation_core import sweep as sw

NOMINAL = [[20, 0], [10, 10], [10, -10], [0, 10], [0, -10], [-10, 10], [-10, -10]]
EDGES = [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
MEASURED = ("wall_time_s",)  # the only column that differs between two flights of the same run


def tiny_yaml(tmp_path: Path) -> Path:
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
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def unmeasured(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in MEASURED} for r in rows]


def test_sweep_writes_rows_summary_figures_and_a_rerun_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = tiny_yaml(tmp_path)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(scenario), "--seeds", "3", "--jobs", "1", "--out", str(out), "--quiet"]) == 0
    stdout = capsys.readouterr().out
    rows = sw.read_runs_csv(out / "runs.csv")
    assert [(r["seed"], r["method"]) for r in rows] == [(s, m) for s in (1000, 1001, 1002) for m in sw.METHODS]
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    for method in sw.METHODS:
        mine = [r for r in rows if r["method"] == method]
        got = summary["methods"][method]
        assert got["runs"] == 3
        assert got["collision_free"] == sum(r["collisions"] == 0 for r in mine)
        assert got["all_rejoined"] == sum(r["rejoined"] for r in mine)
        assert got["accuracy_pct"]["min"] == min(r["track_accuracy_pct"] for r in mine)
    assert summary["lost"] == [] and summary["seeds"] == {"first": 1000, "last": 1002, "count": 3}
    for name in ("accuracy.png", "worst_proposed_paths.png", "worst_affine_paths.png"):
        assert (out / name).stat().st_size > 0
    assert f"| proposed | 3 | {summary['methods']['proposed']['collision_free']} |" in stdout

    # the printed rerun command flies the worst run again: same metrics as its row
    line = next(x for x in stdout.splitlines() if "rerun: formation simulate" in x and "--method affine" in x)
    argv = shlex.split(line.split("rerun: formation ", 1)[1])
    seed = int(argv[argv.index("--seed") + 1])
    assert seed == summary["methods"]["affine"]["worst"][0]["seed"]
    assert cli.main([*argv, "--out", str(tmp_path / "rerun"), "--no-figures", "--quiet"]) == 0
    metrics = json.loads((tmp_path / "rerun" / "metrics.json").read_text(encoding="utf-8"))
    row = next(r for r in rows if (r["seed"], r["method"]) == (seed, "affine"))
    for key, value in metrics.items():
        if key not in MEASURED:
            assert row[key] == value, key
    # and so does the written-out variant file
    written = load_scenario(out / "worst" / f"affine-seed{seed}.yaml")
    assert written.p0.tolist() == sw.variant(load_scenario(scenario), seed).p0.tolist()


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--seeds", "0"], "--seeds"),
        (["--seeds", "-4"], "--seeds"),
        (["--vary", "start,wind"], "--vary"),
        (["--jobs", "0"], "--jobs"),
        (["--out", "{file}/sub"], "--out"),
        (["--scheduler", "tcp://127.0.0.1:{port}", "--connect-timeout", "0.5"], "--scheduler"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], option: str
) -> None:
    import socket

    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    with socket.socket() as sock:  # a port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    filled = [a.format(file=blocker, port=port) for a in args]
    out = [] if option == "--out" else ["--out", str(tmp_path / "out")]
    code = cli.main(["sweep", str(tiny_yaml(tmp_path)), "--quiet", "--no-figures", *out, *filled])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith(f"formation sweep: error: {option}") and "\n" not in err, err


def test_tune_over_seeds(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scenario = str(tiny_yaml(tmp_path))
    snippet = tmp_path / "gains.yaml"
    common = ["tune", scenario, "--seeds", "2", "--maxiter", "1", "--max-evals", "2", "--quiet"]
    assert cli.main([*common, "--objective", "p50", "--out", str(snippet)]) == 0
    report = capsys.readouterr().out
    assert "over seeds 1000-1001 (p50 accuracy): 4 flights" in report
    text = snippet.read_text(encoding="utf-8")
    assert "--seeds 2 --first-seed 1000 --objective p50" in text
    assert set(yaml.safe_load(text)["controller"]) == {"lambda_ij", "lambda_io", "lambda_iv"}
    assert cli.main([*common, "--objective", "median"]) == 2
    assert capsys.readouterr().err.startswith("formation tune: error: --objective")


def _sweep_processes(marker: str) -> list[int]:
    """Pids of live processes whose command line names ``marker`` (the sweep and its forked workers)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = next(x for x in (entry / "status").read_text().splitlines() if x.startswith("State:"))
        except (OSError, StopIteration):
            continue
        if marker in cmdline and "zombie" not in state:
            pids.append(int(entry.name))
    return pids


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_ctrl_c_stops_the_workers_and_keeps_the_rows(tmp_path: Path) -> None:
    scenario = tiny_yaml(tmp_path)
    out = tmp_path / "interrupted-sweep"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "formation_bringup.cli",
            "sweep",
            str(scenario),
            "--seeds",
            "5000",
            "--jobs",
            "2",
            "--out",
            str(out),
            "--quiet",
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        runs = out / "runs.csv"
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and proc.poll() is None:
            if runs.exists() and len(runs.read_text().splitlines()) >= 5:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        seen = len(runs.read_text().splitlines()) - 1
        assert len(_sweep_processes(str(out))) == 3  # the sweep and its two workers
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr
    rows = sw.read_runs_csv(runs)
    assert seen <= len(rows) < 10000
    assert all(r["steps"] == 20 and r["method"] in sw.METHODS for r in rows)  # every kept row is whole
    assert f"{len(rows)} of 10000 runs kept" in stderr
    assert _sweep_processes(str(out)) == []  # no worker left behind
    assert not (out / "summary.json").exists()


# --------------------------------------------------------------------------- Dask


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of two worker processes, one thread each."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        processes=True, n_workers=2, threads_per_worker=1, dashboard_address=None, silence_logs=40
    ) as local:
        yield local


def test_dask_cluster_gives_the_rows_of_the_local_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], cluster: Any
) -> None:
    scenario = tiny_yaml(tmp_path)
    common = ["sweep", str(scenario), "--seeds", "3", "--first-seed", "40", "--quiet", "--no-figures"]
    assert cli.main([*common, "--jobs", "1", "--out", str(tmp_path / "local")]) == 0
    assert cli.main([*common, "--scheduler", cluster.scheduler_address, "--out", str(tmp_path / "dask")]) == 0
    assert f"on Dask scheduler {cluster.scheduler_address}" in capsys.readouterr().out
    local = sw.read_runs_csv(tmp_path / "local" / "runs.csv")
    remote = sw.read_runs_csv(tmp_path / "dask" / "runs.csv")
    assert len(local) == 6 and unmeasured(remote) == unmeasured(local)


def _unreliable(job: sw.SweepJob, task: sw.Task, *, kill: int, fail: int, marker: str) -> dict[str, Any]:
    """Runs ``task``, except: seed ``kill`` kills its worker process the first time, seed ``fail`` always raises."""
    if task.seed == fail:
        raise RuntimeError(f"seed {fail} always fails")
    if task.seed == kill and not os.path.exists(marker):
        Path(marker).write_text("killed once")
        os._exit(17)  # the worker process dies mid-sweep
    return sw.run_task(job, task)


def test_dask_sweep_survives_a_killed_worker_and_reports_the_lost_run(tmp_path: Path, cluster: Any) -> None:
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import this test module
    job = sw.SweepJob.of(load_scenario(tiny_yaml(tmp_path)))
    tasks = sw.tasks_of(range(20, 26), ["proposed"])
    marker = tmp_path / "killed"
    func = functools.partial(_unreliable, kill=21, fail=24, marker=str(marker))
    with sw.DaskRunner(cluster.scheduler_address, job, func=func, retries=1) as runner:
        outcomes = list(runner.outcomes(tasks))
    assert marker.exists()  # a worker did die
    lost = [o for o in outcomes if o.error is not None]
    assert [o.task for o in lost] == [sw.Task(24, "proposed")]
    assert "RuntimeError: seed 24 always fails" in lost[0].error
    rows = sorted((o.row for o in outcomes if o.row is not None), key=lambda r: r["seed"])
    with sw.LocalRunner(job, 1) as runner:
        local = [o.row for o in runner.outcomes([t for t in tasks if t.seed != 24])]
    assert unmeasured(rows) == unmeasured(local)  # seed 21 was retried on another worker
