"""``formation simulate`` / ``compare`` / ``tune`` end to end, as subprocesses on a tiny scenario."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from formation_core.metrics import METRIC_KEYS, compute_metrics, metrics_json
from formation_core.record_io import load_trajectory
from formation_core.testing import EDGES, NOMINAL, tiny_scenario


def tiny_yaml(tmp_path: Path, **changes: Any) -> Path:
    """formation_core.testing's tiny scenario with a second, timed obstacle, as a file."""
    obstacles = [
        {"rect": [30, -5, 10, 10], "id": "block"},
        {"circle": {"center": [40, 30], "radius": 5}, "id": "pop", "appear_at": 0.5, "vanish_at": 1.5},
    ]
    data = tiny_scenario(**{"name": "tiny_cli", "obstacles": obstacles, **changes})
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def formation(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "formation_bringup.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def _check_run_dir(run_dir: Path, method: str, scenario: str = "tiny_cli") -> dict[str, Any]:
    """metrics.json equals compute_metrics of the saved trajectory plus scenario/method/agents."""
    text = (run_dir / "metrics.json").read_text(encoding="utf-8")
    written = json.loads(text)
    record = load_trajectory(run_dir / "trajectory.npz")
    expected = dict(compute_metrics(record), scenario=scenario, method=method, agents=7)
    assert set(written) == {*METRIC_KEYS, "scenario", "method", "agents"}
    assert written == json.loads(metrics_json(expected))
    assert text.strip() == metrics_json(expected)
    assert record.meta["method"] == method
    return written


def test_simulate_writes_metrics_trajectory_and_figures(tmp_path: Path) -> None:
    scenario = tiny_yaml(tmp_path)
    proc = formation("simulate", str(scenario), "--method", "affine", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    run_dir = tmp_path / "out"
    metrics = _check_run_dir(run_dir, "affine")
    for name in ("paths", "velocities", "velocity_error", "tracking_error", "min_distance", "acceleration"):
        png = run_dir / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 1000, name
    assert (run_dir / "speed_scale.png").exists()
    assert "track accuracy [%]" in proc.stdout
    assert f"{metrics['track_accuracy_pct']:.2f}" in proc.stdout
    assert "100%" in proc.stderr and "step" in proc.stderr  # progress bar on stderr
    assert "Traceback" not in proc.stderr


def test_simulate_default_dir_quiet_no_figures(tmp_path: Path) -> None:
    scenario = tiny_yaml(tmp_path)
    proc = formation("simulate", str(scenario), "--no-figures", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    run_dir = tmp_path / "runs" / "tiny_cli-proposed"  # method_default
    _check_run_dir(run_dir, "proposed")
    assert not list(run_dir.glob("*.png"))
    assert proc.stderr == ""


def test_compare_writes_both_methods_table_and_figure(tmp_path: Path) -> None:
    scenario = tiny_yaml(tmp_path, name="contrast")  # the paper's Table 1 columns: the contrast test only
    proc = formation("compare", str(scenario), "--out", "cmp", "--quiet", "--no-figures", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "cmp"
    rows = {method: _check_run_dir(out / method, method, "contrast") for method in ("affine", "proposed")}
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (out / "table.md").read_text(encoding="utf-8")
    assert table.splitlines()[0].startswith("| method | wall time [s] | track accuracy [%] | RMS error [m]")
    for method, paper_time, paper_acc in (("affine", "40", "67.34"), ("proposed", "450", "89.51")):
        line = next(row for row in table.splitlines() if row.startswith(f"| {method} |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[2] == f"{rows[method]['track_accuracy_pct']:.2f}"
        assert cells[4] == str(rows[method]["collisions"])
        assert cells[-2:] == [paper_time, paper_acc]
        assert line in proc.stdout


def test_only_the_contrast_test_gets_the_papers_table_1_columns() -> None:
    from formation_bringup.commands.compare import format_table, table_columns, table_row

    rows = [table_row("affine", {"track_accuracy_pct": 86.89, "collisions": 0})]
    for name, expected in (("contrast", True), ("phase1", False), ("my-contrast-copy", False)):
        table = format_table(rows, table_columns(name))
        assert ("paper track accuracy" in table) is expected and ("67.34" in table) is expected, name
        assert "| 86.89 |" in table


def test_tune_writes_controller_snippet(tmp_path: Path) -> None:
    scenario = tiny_yaml(tmp_path)
    proc = formation(
        "tune", str(scenario), "--maxiter", "2", "--max-evals", "5", "--out", "gains.yaml", "--quiet", cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    snippet = yaml.safe_load((tmp_path / "gains.yaml").read_text(encoding="utf-8"))
    assert set(snippet) == {"controller"}
    assert set(snippet["controller"]) == {"lambda_ij", "lambda_io", "lambda_iv"}
    assert all(v > 0 for v in snippet["controller"].values())
    assert "best" in proc.stdout and "start" in proc.stdout

    to_stdout = formation("tune", str(scenario), "--maxiter", "1", "--max-evals", "2", cwd=tmp_path)
    assert to_stdout.returncode == 0, to_stdout.stderr
    assert set(yaml.safe_load(to_stdout.stdout)["controller"]) == {"lambda_ij", "lambda_io", "lambda_iv"}
    assert "objective" not in to_stdout.stdout and "best" in to_stdout.stderr


@pytest.mark.parametrize("command", ["simulate", "compare", "tune"])
def test_malformed_scenario_is_a_clean_error(tmp_path: Path, command: str) -> None:
    bad_edges = [*EDGES, [1, 8]]
    scenario = tiny_yaml(tmp_path, formation={"nominal": NOMINAL, "edges": bad_edges, "leaders": [1, 2, 3]})
    proc = formation(command, str(scenario), "--quiet", cwd=tmp_path)
    assert proc.returncode != 0
    assert f"formation {command}: error:" in proc.stderr
    assert "formation.edges[12]" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "runs").exists()


def test_missing_file_is_a_clean_error(tmp_path: Path) -> None:
    proc = formation("simulate", "nope.yaml", cwd=tmp_path)
    assert proc.returncode != 0
    assert "nope.yaml" in proc.stderr and "Traceback" not in proc.stderr
