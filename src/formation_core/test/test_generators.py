"""Generated large-swarm formations: their directly built stress satisfies Lemmas 1-3."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import yaml
from formation_core.affine import PSD_TOL, check_formation, eigenvalue_tolerance
from formation_core.generators import (
    grid_formation,
    grid_layout,
    large_scenario,
    load_generated,
    obstacle_field,
    ring_formation,
    split_stress,
    to_yaml,
)
from formation_core.metrics import compute_metrics
from formation_core.obstacles import obstacle_from_spec
from formation_core.scenario import load_scenario
from formation_core.simulator import make_plan, simulate


def _parts(form):
    nominal = np.asarray(form["nominal"], dtype=float)
    edges = [(i - 1, j - 1) for i, j in form["edges"]]
    leaders = [k - 1 for k in form["leaders"]]
    return nominal, edges, leaders, form["stress"]


def _assert_affine_stress(form) -> None:
    """Omega r = 0, Omega 1 = 0, symmetric, PSD of rank N - 3, zero off the graph (eqs. 9-11)."""
    nominal, edges, leaders, stress = _parts(form)
    n = nominal.shape[0]
    assert sp.issparse(stress)
    omega = stress.toarray()
    np.testing.assert_array_equal(omega, omega.T)
    scale = np.abs(omega).max()
    assert np.abs(omega @ nominal).max() <= 1e-12 * scale * np.abs(nominal).max()  # Omega r = 0
    assert np.abs(omega @ np.ones(n)).max() <= 1e-12 * scale  # Omega 1 = 0
    eig = np.linalg.eigvalsh(omega)
    assert eig.min() >= -1e-12 * eig.max()  # PSD
    assert np.count_nonzero(eig > 1e-9 * eig.max()) == n - 3  # rank N - d - 1
    allowed = np.eye(n, dtype=bool)
    for i, j in edges:
        allowed[i, j] = allowed[j, i] = True
    assert not np.any(omega[~allowed])  # the graph is the stress's support
    assert all(omega[i, j] != 0.0 for i, j in edges)
    assert len(set(leaders)) == 3
    report = check_formation(nominal, edges, leaders, stress=omega)  # dense Lemma 1-3 checks
    assert report.lemma1_rank == 3 and report.lemma2_rank == n - 3
    assert report.lemma2_min_nontrivial_eigenvalue > 0.0


@pytest.mark.parametrize("n", [4, 5, 6, 7, 8, 10, 13, 20, 50, 101, 150])
def test_grid_stress_satisfies_lemmas(n):
    form = grid_formation(n, spacing=10.0)
    assert len(form["nominal"]) == n
    _assert_affine_stress(form)


@pytest.mark.parametrize("n", [4, 5, 7, 8, 12, 20, 50, 120])
def test_ring_stress_satisfies_lemmas(n):
    form = ring_formation(n, radius=80.0)
    assert len(form["nominal"]) == n
    _assert_affine_stress(form)


def test_grid_weights_are_exact():
    """Integer dependency weights scaled by a power of two: Omega [r, 1] = 0 to the last bit."""
    form = grid_formation(49, spacing=8.0)
    nominal, _, _, stress = _parts(form)
    rbar = np.hstack([nominal, np.ones((49, 1))])
    assert np.array_equal(stress @ rbar, np.zeros_like(rbar))
    assert np.all(np.abs(stress.data * 16.0 - np.round(stress.data * 16.0)) == 0.0)


def test_grid_layout_pins_partial_rows():
    for n in range(4, 200):
        cols, rows = grid_layout(n)
        assert cols >= 2 and cols * rows >= n > cols * (rows - 1)
        assert n % cols == 0 or rows >= 3


def test_sparse_check_agrees_with_dense():
    """The scalable check of a sparse stress gives the dense check's numbers (N > the dense limit)."""
    nominal, edges, leaders, stress = _parts(grid_formation(400, spacing=10.0))
    sparse = check_formation(nominal, edges, leaders, stress=stress)
    dense = check_formation(nominal, edges, leaders, stress=stress.toarray())
    assert sp.issparse(sparse.stress)
    assert sparse.lemma2_rank == dense.lemma2_rank == 397
    assert sparse.lemma2_min_nontrivial_eigenvalue == pytest.approx(dense.lemma2_min_nontrivial_eigenvalue, rel=1e-6)
    assert sparse.lemma3_condition_number == pytest.approx(dense.lemma3_condition_number, rel=1e-6)
    assert sparse.followers == dense.followers


def test_lemma2_tolerance_scales_with_the_problem():
    """The grids' smallest nontrivial stress eigenvalue falls as 1 / N^2 of the diagonal: the
    Lemma 2 check compares it with the rounding error of an eigenvalue, N eps ||Omega||
    (affine.eigenvalue_tolerance), so N = 10,000 passes, which the fixed PSD_TOL of the diagonal
    refused (its eigenvalue is below 1e-7 of the diagonal)."""
    ratios = {}
    for n in (100, 10000):
        nominal, edges, leaders, stress = _parts(grid_formation(n, spacing=10.0))
        report = check_formation(nominal, edges, leaders, stress=stress)  # 100: dense, 10,000: sparse path
        assert report.lemma2_rank == n - 3
        ratios[n] = report.lemma2_min_nontrivial_eigenvalue / np.abs(stress.diagonal()).max()
        if n == 100:  # the oracle: every eigenvalue of the dense matrix, 3 trivial ones first
            eig = np.linalg.eigvalsh(stress.toarray())
            assert np.abs(eig[:3]).max() < 1e-12 * eig.max()
            assert report.lemma2_min_nontrivial_eigenvalue == pytest.approx(eig[3], rel=1e-9)
    assert ratios[10000] < PSD_TOL < ratios[100]
    assert 0.5 < (ratios[10000] * 10000**2) / (ratios[100] * 100**2) < 2.0  # about 1 / N^2


@pytest.mark.parametrize("half", [50, 200])  # N = 100: dense check; N = 400: sparse check
def test_lemma2_refuses_a_stress_singular_to_rounding(half):
    """Two grids side by side, each with its own stress: an equilibrium stress of the union whose
    nontrivial block has d + 1 eigenvalues that are zero but for rounding: refused (lemma2)."""
    from formation_core.errors import InfeasibleFormation

    nominal, edges, leaders, stress = _parts(grid_formation(half, spacing=10.0))
    both = np.vstack([nominal, nominal + np.array([10.0 * half, 3.0])])
    edges2 = edges + [(i + half, j + half) for i, j in edges]
    omega = sp.block_diag([stress, stress], format="csr")
    exact = np.linalg.eigvalsh(omega.toarray())  # oracle: 2 (d + 1) = 6 zero eigenvalues
    assert np.abs(exact[:6]).max() < 1e-12 * exact.max() < exact[6]
    with pytest.raises(InfeasibleFormation) as err:
        check_formation(both, edges2, leaders, stress=omega)
    assert err.value.condition == "lemma2"


def test_eigenvalue_tolerance_is_matrix_ranks():
    """N eps ||Omega||_2 is numpy.linalg.matrix_rank's default threshold: both count the same rank."""
    rng = np.random.default_rng(4)
    for n, k in ((30, 12), (200, 150)):
        b = rng.normal(size=(n, k))
        a = b @ b.T  # PSD of rank k, the other eigenvalues zero but for rounding
        eig = np.linalg.eigvalsh(a)
        tol = eigenvalue_tolerance(n, np.abs(eig).max())
        assert np.count_nonzero(np.abs(eig) > tol) == np.linalg.matrix_rank(a) == k


def test_sparse_check_rejects_bad_stress():
    from formation_core.errors import InfeasibleFormation

    nominal, edges, leaders, stress = _parts(grid_formation(400, spacing=10.0))
    indefinite = stress.copy()
    indefinite.data = -indefinite.data  # still an equilibrium, now negative semi-definite
    with pytest.raises(InfeasibleFormation) as err:
        check_formation(nominal, edges, leaders, stress=indefinite)
    assert err.value.condition == "lemma2"
    with pytest.raises(InfeasibleFormation) as err:
        check_formation(nominal, edges[:-1], leaders, stress=stress)  # an edge missing from the graph
    assert err.value.condition == "input"
    moved = nominal.copy()
    moved[200] += [0.5, 0.3]  # not an equilibrium any more (an affine map of r would still be one)
    with pytest.raises(InfeasibleFormation) as err:
        check_formation(moved, edges, leaders, stress=stress)
    assert err.value.condition == "input"


def test_obstacle_field_specs_are_valid_and_reproducible():
    args = dict(n_obstacles=12, region=(0.0, -50.0, 400.0, 50.0), seed=3, size=(3.0, 8.0))
    specs = obstacle_field(**args, keep_clear=[((0.0, 0.0), 30.0)])
    assert specs == obstacle_field(**args, keep_clear=[((0.0, 0.0), 30.0)])
    assert len(specs) == 12 and {"circle", "rect"} <= {k for s in specs for k in s}
    for k, spec in enumerate(specs):
        obstacle = obstacle_from_spec(spec, f"obstacles[{k}]")
        corners = obstacle.as_polygon(16)
        assert corners[:, 0].min() >= 0.0 and corners[:, 0].max() <= 400.0
        assert corners[:, 1].min() >= -50.0 and corners[:, 1].max() <= 50.0
        assert obstacle.signed_distance(np.zeros(2)) >= 30.0 - 1e-9


def test_large_scenario_loads_and_round_trips(tmp_path):
    mapping = large_scenario(300, n_obstacles=6, seed=2)
    rest, stress = split_stress(mapping)
    assert "stress" not in rest and stress.shape == (300, 300)
    scenario, stress2 = load_generated(mapping)
    assert scenario.num_agents == 300 and len(scenario.obstacles) == 6
    assert (stress2 != stress).nnz == 0
    path = to_yaml(mapping, tmp_path / "grid300.yaml")
    assert "stress" not in yaml.safe_load(path.read_text())
    again = load_scenario(path)
    np.testing.assert_array_equal(again.p0, scenario.p0)
    assert again.edges == scenario.edges
    plan = make_plan(scenario, "proposed", stress=stress)
    assert sp.issparse(plan.law.stress)


def test_precomputed_stress_gives_the_same_law_as_the_sdp():
    """For a small generated formation the SDP stress and the built one both pass; the plan
    built from the precomputed one equals a plan checked from its dense copy."""
    scenario, stress = load_generated(large_scenario(9, n_obstacles=0, duration=2.0))
    sdp = make_plan(scenario, "affine")  # no stress: computed by formation_core.affine.stress_matrix
    assert sdp.law.stress.shape == (9, 9)
    sparse_plan = make_plan(scenario, "affine", stress=stress)
    dense_plan = make_plan(scenario, "affine", stress=stress.toarray())
    np.testing.assert_array_equal(sparse_plan.law._offdiag, dense_plan.law._offdiag)
    np.testing.assert_array_equal(sparse_plan.law._diag, dense_plan.law._diag)


@pytest.mark.parametrize("method", ["proposed", "affine"])
def test_generated_swarm_of_50_converges(method):
    """From 2 m offsets the 50-agent grid settles onto its translating target, clear of obstacles."""
    scenario, stress = load_generated(large_scenario(50, duration=10.0, jitter=2.0, seed=4))
    record = simulate(scenario, method, stress=stress)
    metrics = compute_metrics(record)
    assert metrics["collisions"] == 0
    err = np.linalg.norm(record.p - record.p_star, axis=2)
    assert err[0].mean() > 1.0
    assert err[-1].max() < 2.0
    assert err[-1].mean() < 0.5 * err[0].mean()
    assert metrics["track_accuracy_pct"] == 100.0
