"""SciPy stays out of a node's start-up (formation_core.lazy_scipy): the swarm's processes import
the numeric core and load a scenario without it, and the sparse / k-d-tree paths still work."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from formation_core.lazy_scipy import is_sparse

SCENARIOS = Path(__file__).resolve().parents[3] / "scenarios"


def test_the_core_imports_and_loads_a_scenario_without_scipy() -> None:
    code = (
        "import sys\n"
        "from formation_core.scenario import load_scenario\n"
        "import formation_core.agent, formation_core.control, formation_core.affine, formation_core.sensors\n"
        "import formation_core.centroid_detour\n"
        f"load_scenario({str(SCENARIOS / 'contrast.yaml')!r})\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_is_sparse_tells_a_sparse_matrix_from_an_array() -> None:
    scipy_sparse = pytest.importorskip("scipy.sparse")
    assert is_sparse(scipy_sparse.csr_matrix(np.eye(3)))
    assert is_sparse(scipy_sparse.csr_array(np.eye(3)))
    assert not is_sparse(np.eye(3))
    assert not is_sparse([[1.0]])


def test_start_pairs_brute_force_equals_the_k_d_tree() -> None:
    from formation_core.scenario import _close_pairs
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(7)
    for n in (2, 7, 60, 300):
        p0 = rng.uniform(-50.0, 50.0, size=(n, 2))
        reach = 12.0
        tree = {tuple(sorted(map(int, pair))) for pair in cKDTree(p0).query_pairs(reach, output_type="ndarray")}
        brute = {tuple(map(int, pair)) for pair in _close_pairs(p0, reach)}
        assert brute == tree, n
    with pytest.raises(ValueError):
        _close_pairs(np.array([[1e200, 0.0], [-1e200, 0.0]]), 1.0)
