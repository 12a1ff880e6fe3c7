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


def test_close_pairs_brute_force_and_k_d_tree_equal_every_pair_checked_one_by_one() -> None:
    """formation_core.pairs.close_pairs, both searches, against the plain double loop (math.dist)."""
    import math

    from formation_core.pairs import close_pairs

    rng = np.random.default_rng(7)
    for n in (0, 1, 2, 7, 64, 65, 300):
        p0 = rng.uniform(-50.0, 50.0, size=(n, 2))
        limit = 12.0
        expected = [(a, b) for a in range(n) for b in range(a + 1, n) if math.dist(p0[a], p0[b]) < limit]
        for brute_force_max in (0, 512):  # the KD-tree, then the brute force
            pairs, gaps = close_pairs(p0, limit, brute_force_max)
            assert [tuple(map(int, pair)) for pair in pairs] == expected, (n, brute_force_max)
            np.testing.assert_allclose(gaps, [math.dist(p0[a], p0[b]) for a, b in expected], rtol=1e-12)
