"""The affine planner refuses an infeasible formation at start-up, naming the failed lemma."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.ros


def _planner(tmp_path: Path, **changes) -> subprocess.CompletedProcess:
    mapping = yaml.safe_load((ROOT / "scenarios" / "contrast.yaml").read_text())
    for key, value in changes.items():
        mapping["formation"][key] = value
    path = tmp_path / "infeasible.yaml"
    path.write_text(yaml.safe_dump(mapping))
    cmd = [sys.executable, "-m", "affine_planner_node.node", "--ros-args", "-p", f"scenario:={path}"]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def test_collinear_leaders_fail_lemma_3(tmp_path: Path) -> None:
    # Agents 2, 4 and 6 all sit on the line y = 1 of Zhao's nominal configuration.
    run = _planner(tmp_path, leaders=[2, 4, 6])
    assert run.returncode == 2
    assert "refusing to start" in run.stderr and "lemma3" in run.stderr
    assert "Traceback" not in run.stderr


def test_a_graph_without_a_full_rank_stress_fails_lemma_2(tmp_path: Path) -> None:
    # A spanning tree of the seven agents: no nonzero equilibrium stress exists.
    run = _planner(tmp_path, edges=[[1, 2], [1, 3], [1, 4], [1, 5], [1, 6], [1, 7]])
    assert run.returncode == 2
    assert "lemma2" in run.stderr and "Traceback" not in run.stderr
