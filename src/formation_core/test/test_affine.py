"""Tests of formation_core.affine against analytic facts about stress matrices (section 2.3)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.linalg
from formation_core.affine import (
    check_formation,
    follower_targets,
    followers_of,
    select_leaders,
    stress_matrix,
    zhao_example,
)
from formation_core.errors import FormationError, InfeasibleFormation


def complete(n: int) -> list[tuple[int, int]]:
    return list(itertools.combinations(range(n), 2))


def complement_projector(r: np.ndarray) -> np.ndarray:
    """I - P, P the orthogonal projector onto span[r, 1] (independent of the module)."""
    rbar = np.hstack([r, np.ones((r.shape[0], 1))])
    return np.eye(r.shape[0]) - rbar @ np.linalg.pinv(rbar)


def stress_space_dim(r: np.ndarray, edges: list[tuple[int, int]]) -> int:
    """Dimension of the equilibrium stresses, from the rank of the rigidity-style map (independent)."""
    n, d = r.shape
    rows = np.zeros((n * d, len(edges)))
    for e, (i, j) in enumerate(edges):
        rows[d * i : d * i + d, e] += r[j] - r[i]
        rows[d * j : d * j + d, e] += r[i] - r[j]
    return len(edges) - np.linalg.matrix_rank(rows)


def assert_valid_stress(omega: np.ndarray, r: np.ndarray, edges: list[tuple[int, int]]) -> None:
    n, d = r.shape
    scale = np.abs(omega).max()
    assert np.array_equal(omega, omega.T)
    np.testing.assert_allclose(omega @ np.ones(n), 0.0, atol=1e-11 * scale)
    np.testing.assert_allclose(omega @ r, 0.0, atol=1e-11 * scale * np.abs(r).max())
    eig = np.linalg.eigvalsh(omega)
    assert eig.min() > -1e-10 * scale
    assert np.count_nonzero(eig > 1e-8 * scale) == n - d - 1
    on_graph = np.eye(n, dtype=bool)
    for i, j in edges:
        on_graph[i, j] = on_graph[j, i] = True
    assert np.all(omega[~on_graph] == 0.0)


# ----------------------------------------------------------------------------- Zhao's example


def test_zhao_stress_is_psd_rank_n_minus_3_and_in_equilibrium() -> None:
    r, edges, _ = zhao_example()
    omega = stress_matrix(r, edges)
    assert omega.shape == (7, 7)
    assert_valid_stress(omega, r, edges)
    assert np.max(np.diag(omega)) == pytest.approx(1.0, abs=1e-15)


def test_zhao_stress_matches_hand_computed_weights() -> None:
    r, edges, _ = zhao_example()
    w = np.array([1, 1, 2, 1, 0.5, 1, 2, -0.5, -0.5, -0.5, 0.25, -0.5])
    # eq. 9 by hand at every agent: sum_j w_ij (r_j - r_i) = 0
    for i in range(7):
        terms = [wk * (r[b] - r[a]) * (1 if a == i else -1) for wk, (a, b) in zip(w, edges, strict=True) if i in (a, b)]
        total = np.sum(terms, axis=0)
        np.testing.assert_allclose(total, 0.0, atol=1e-15)
    expected = np.zeros((7, 7))
    for wk, (i, j) in zip(w, edges, strict=True):
        expected[[i, j], [j, i]] -= wk
        expected[i, i] += wk
        expected[j, j] += wk
    expected /= expected.diagonal().max()  # node 4 (0-based 3): 2 + 1 - 0.5 + 0.25 = 2.75
    np.testing.assert_allclose(stress_matrix(r, edges), expected, atol=1e-12)


def test_one_dimensional_stress_sign_is_fixed(monkeypatch: pytest.MonkeyPatch) -> None:
    r, edges, _ = zhao_example()
    reference = stress_matrix(r, edges)
    original = scipy.linalg.null_space
    monkeypatch.setattr(scipy.linalg, "null_space", lambda a, rcond=None: -original(a, rcond=rcond))
    np.testing.assert_allclose(stress_matrix(r, edges), reference, atol=1e-12)


def test_stress_is_invariant_under_edge_order_orientation_and_affine_maps() -> None:
    r, edges, _ = zhao_example()
    reference = stress_matrix(r, edges)
    rng = np.random.default_rng(1)
    for _ in range(5):
        order = rng.permutation(len(edges))
        shuffled = [edges[k][::-1] if rng.random() < 0.5 else edges[k] for k in order]
        A = rng.normal(size=(2, 2)) + 2 * np.eye(2)
        moved = r @ A.T + rng.normal(size=2) * 100
        np.testing.assert_allclose(stress_matrix(moved, shuffled), reference, atol=1e-9)


def test_check_formation_report_on_zhao_example() -> None:
    r, edges, leaders = zhao_example()
    report = check_formation(r, edges, leaders)
    omega = report.stress
    assert report.lemma1_rank == 3
    assert report.lemma2_rank == 4
    assert report.leaders == (0, 1, 2)
    assert report.followers == (3, 4, 5, 6)
    eig = np.linalg.eigvalsh(omega)
    assert report.lemma2_min_nontrivial_eigenvalue == pytest.approx(eig[3], rel=1e-9)
    ff = omega[3:, 3:]
    assert report.lemma3_condition_number == pytest.approx(np.linalg.cond(ff), rel=1e-9)


def test_follower_targets_reproduce_random_affine_images() -> None:
    r, edges, _ = zhao_example()
    omega = stress_matrix(r, edges)
    rng = np.random.default_rng(7)
    for leaders in ([0, 1, 2], [2, 0, 5], [6, 3, 0, 1]):
        followers = followers_of(7, leaders)
        assert followers == sorted(set(range(7)) - set(leaders))
        for _ in range(20):
            A = rng.normal(size=(2, 2)) * 20
            while abs(np.linalg.det(A)) < 1.0:
                A = rng.normal(size=(2, 2)) * 20
            b = rng.normal(size=2) * 500
            p = r @ A.T + b
            got = follower_targets(omega, leaders, p[leaders])
            np.testing.assert_allclose(got, p[followers], atol=1e-9)


def test_all_leaders_gives_no_followers() -> None:
    r, edges, _ = zhao_example()
    omega = stress_matrix(r, edges)
    assert follower_targets(omega, list(range(7)), r).shape == (0, 2)
    assert check_formation(r, edges, list(range(7))).lemma3_condition_number == 1.0


# ----------------------------------------------------------------------------- SDP path


def test_complete_graph_uses_sdp_and_gives_the_complement_projector() -> None:
    # For K_N every symmetric Omega with Omega [r, 1] = 0 is a stress, so the SDP
    # optimum (all nontrivial eigenvalues equal) is unique: Omega ~ I - P.
    r, _, _ = zhao_example()
    edges = complete(7)
    assert stress_space_dim(r, edges) == 21 - 11  # > 1: SDP path
    omega = stress_matrix(r, edges)
    assert_valid_stress(omega, r, edges)
    expected = complement_projector(r)
    np.testing.assert_allclose(omega, expected / expected.diagonal().max(), atol=1e-6)


def test_sdp_path_on_a_redundantly_braced_hexagon() -> None:
    r, edges, leaders = zhao_example()
    extra = [*edges, (1, 2), (5, 4), (3, 6)]
    assert stress_space_dim(r, extra) > 1
    omega = stress_matrix(r, extra)
    assert_valid_stress(omega, r, extra)

    # the SDP maximises the smallest nontrivial eigenvalue: not worse than the
    # sparser graph's unique stress at the same normalisation (trace = N - d - 1)
    def min_over_mean(om: np.ndarray) -> float:
        eig = np.linalg.eigvalsh(om)[3:]
        return eig.min() / eig.mean()

    assert min_over_mean(omega) >= min_over_mean(stress_matrix(r, edges)) - 1e-6
    p = r @ np.array([[1.0, 0.3], [-0.2, 0.7]]).T + [5.0, -3.0]
    np.testing.assert_allclose(follower_targets(omega, leaders, p[leaders]), p[3:], atol=1e-9)


# ----------------------------------------------------------------------------- 3D


def test_3d_bipyramid_k5_stress_is_rank_one_affine_dependency() -> None:
    r = np.array([[0, 0, 1.5], [0, 0, -1], [1, 0, 0], [-0.5, 0.9, 0], [-0.5, -0.8, 0.2]])
    edges = complete(5)
    omega = stress_matrix(r, edges)
    assert_valid_stress(omega, r, edges)
    alpha = scipy.linalg.null_space(np.hstack([r, np.ones((5, 1))]).T)[:, 0]
    expected = np.outer(alpha, alpha)
    np.testing.assert_allclose(omega, expected / expected.diagonal().max(), atol=1e-12)


def test_3d_octahedron_with_diagonals_and_follower_targets() -> None:
    r = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float) * 15.0
    edges = complete(6)
    omega = stress_matrix(r, edges)
    assert_valid_stress(omega, r, edges)
    leaders = [0, 2, 4, 1]
    report = check_formation(r, edges, leaders, stress=omega)
    assert report.lemma1_rank == 4 and report.lemma2_rank == 2
    rng = np.random.default_rng(3)
    for _ in range(20):
        A = rng.normal(size=(3, 3)) + 2 * np.eye(3)
        b = rng.normal(size=3) * 50
        p = r @ A.T + b
        np.testing.assert_allclose(follower_targets(omega, leaders, p[leaders]), p[[3, 5]], atol=1e-9)
    with pytest.raises(InfeasibleFormation, match="coplanar") as info:
        check_formation(r, edges, [0, 1, 2, 3], stress=omega)  # all in z = 0
    assert info.value.condition == "lemma3"


# ----------------------------------------------------------------------------- infeasible


def test_collinear_nominal_fails_lemma1() -> None:
    r = np.array([[0, 0], [1, 1], [2, 2], [3, 3.0]])
    with pytest.raises(InfeasibleFormation, match="collinear") as info:
        stress_matrix(r, complete(4))
    assert info.value.condition == "lemma1"
    assert "rank [r, 1] = 2" in str(info.value)


def test_too_few_points_fail_lemma1() -> None:
    with pytest.raises(InfeasibleFormation) as info:
        stress_matrix([[0, 0], [1, 0]], [(0, 1)])
    assert info.value.condition == "lemma1"


def test_cycle_is_too_sparse_for_lemma2() -> None:
    r = np.array([[0, 0], [2, 0], [3, 1], [2, 2], [0, 2], [-1, 1.0]])
    with pytest.raises(InfeasibleFormation, match="no nonzero equilibrium stress") as info:
        stress_matrix(r, [(i, (i + 1) % 6) for i in range(6)])
    assert info.value.condition == "lemma2"


def test_indefinite_unique_stress_fails_lemma2() -> None:
    # octahedron plus one diagonal: a unique stress with eigenvalues of both signs
    r = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
    edges = [e for e in complete(6) if e not in [(2, 3), (4, 5)]]
    assert stress_space_dim(r, edges) == 1
    with pytest.raises(InfeasibleFormation, match="indefinite") as info:
        stress_matrix(r, edges)
    assert info.value.condition == "lemma2"


def test_rank_deficient_stress_fails_lemma2() -> None:
    # K4 plus a vertex on two edges: equilibrium there forces both weights to 0,
    # so every stress lives on the K4 and has rank 1 < N - d - 1 = 2.
    r = np.array([[0, 0], [2, 0], [2, 2], [0, 2], [3, 3.0]])
    with pytest.raises(InfeasibleFormation, match="rank 1") as info:
        stress_matrix(r, [*complete(4), (2, 4), (1, 4)])
    assert info.value.condition == "lemma2"


def test_two_disjoint_k4_fail_lemma2_through_the_sdp() -> None:
    quad = np.array([[0, 0], [2, 0], [2.5, 2], [0, 1.5]])
    r = np.vstack([quad, quad + np.array([5.0, 0.3])])
    edges = [*complete(4), *[(i + 4, j + 4) for i, j in complete(4)]]
    assert stress_space_dim(r, edges) == 2
    with pytest.raises(InfeasibleFormation) as info:
        stress_matrix(r, edges)
    assert info.value.condition == "lemma2"
    assert "< N - d - 1 = 5" in str(info.value)


def test_simplex_needs_complete_graph() -> None:
    r = np.array([[0, 0], [1, 0], [0, 1.0]])
    assert np.array_equal(stress_matrix(r, complete(3)), np.zeros((3, 3)))
    with pytest.raises(InfeasibleFormation) as info:
        stress_matrix(r, [(0, 1), (1, 2)])
    assert info.value.condition == "lemma2"


@pytest.mark.parametrize(
    ("leaders", "needle"),
    [([0, 1], "only 2 point(s): d + 1 = 3 needed"), ([1, 3, 5], "collinear"), ([], "only 0 point(s)")],
)
def test_bad_leaders_fail_lemma3(leaders: list[int], needle: str) -> None:
    r, edges, _ = zhao_example()
    with pytest.raises(InfeasibleFormation) as info:
        check_formation(r, edges, leaders)
    assert info.value.condition == "lemma3"
    assert needle in str(info.value)
    assert str(leaders) in str(info.value)


def test_follower_targets_rejects_singular_omega_ff() -> None:
    r, edges, _ = zhao_example()
    omega = stress_matrix(r, edges)
    with pytest.raises(InfeasibleFormation) as info:
        follower_targets(omega, [1, 3, 5], r[[1, 3, 5]])
    assert info.value.condition == "lemma3"


@pytest.mark.parametrize(
    ("nominal", "edges", "needle"),
    [
        ("zhao", [(0, 0)], "edges[0] = (0, 0): self loop"),
        ("zhao", [(0, 1), (0, 7)], "edges[1][1]: index 7 out of range"),
        ("zhao", [(0, 1), (2, 3), (1, 0)], "edges[2] = (1, 0) duplicates edges[0]"),
        ("zhao", [(0, 1), (2, 3), (2, 3)], "duplicates edges[1]"),
        ("zhao", [(0, 1.5)], "edges[0][1]: must be an integer"),
        ("zhao", [(0, 1, 2)], "edges[0]: must be a pair"),
        ("zhao", [(True, 1)], "edges[0][0]: must be an integer"),
        ("zhao", "01", "edges: must be a sequence"),
        ([[0, 0, 0, 0]], [], "nominal: must have shape (N, d) with d = 2 or 3"),
        ([1.0, 2.0], [], "nominal: must have shape"),
        ([[0, 0], [1, np.nan], [0, 1]], [], "nominal[1]: must be finite"),
        ([[0, 0], [1, 0], [0, 1], [1, 0]], [], "nominal[1] and nominal[3] coincide"),
        ([["a", "b"]], [], "nominal: must be a numeric"),
    ],
)
def test_malformed_input_is_reported_as_input(nominal: object, edges: object, needle: str) -> None:
    r = zhao_example()[0] if isinstance(nominal, str) else nominal
    with pytest.raises(InfeasibleFormation) as info:
        stress_matrix(r, edges)
    assert info.value.condition == "input"
    assert needle in str(info.value)
    assert isinstance(info.value, FormationError) and isinstance(info.value, ValueError)


def test_malformed_leaders_and_positions_are_input_errors() -> None:
    r, edges, _ = zhao_example()
    omega = stress_matrix(r, edges)
    cases = [
        (lambda: check_formation(r, edges, [0, 1, 9]), "leaders[2]: index 9 out of range"),
        (lambda: check_formation(r, edges, [0, 1, 1]), "leaders[2] = 1 is listed twice"),
        (lambda: follower_targets(omega, [0, 1, 2], r[:2]), "leader_positions: must have shape (3, d)"),
        (lambda: follower_targets(omega, [0, 1, 2], [[0, 0], [1, np.inf], [0, 1]]), "leader_positions[1]"),
        (lambda: follower_targets(omega[:, :6], [0, 1, 2], r[:3]), "stress: must be a square"),
        (lambda: select_leaders(r, omega, [0, 1, -1]), "candidates[2]: index -1 out of range"),
    ]
    for call, needle in cases:
        with pytest.raises(InfeasibleFormation) as info:
            call()
        assert info.value.condition == "input"
        assert needle in str(info.value)


# ----------------------------------------------------------------------------- supplied stress


def random_psd_stress(r: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    q = scipy.linalg.null_space(np.hstack([r, np.ones((r.shape[0], 1))]).T)
    m = rng.normal(size=(q.shape[1], q.shape[1]))
    return q @ (m @ m.T + np.eye(q.shape[1])) @ q.T


def test_check_formation_accepts_a_supplied_complete_graph_stress() -> None:
    rng = np.random.default_rng(11)
    r = rng.uniform(-20, 20, size=(9, 2))
    omega = random_psd_stress(r, rng)
    report = check_formation(r, complete(9), [0, 4, 7], stress=omega)
    assert report.lemma2_rank == 6
    np.testing.assert_allclose(report.lemma2_min_nontrivial_eigenvalue, np.linalg.eigvalsh(omega)[3], rtol=1e-9)


def test_check_formation_rejects_supplied_stresses_that_do_not_fit() -> None:
    r, edges, leaders = zhao_example()
    rng = np.random.default_rng(5)
    full = random_psd_stress(r, rng)
    with pytest.raises(InfeasibleFormation, match=r"is not an edge") as info:
        check_formation(r, edges, leaders, stress=full)  # lives on K7, not on G
    assert info.value.condition == "input"
    lap = np.diag([2.0] * 7) - np.roll(np.eye(7), 1, 0) - np.roll(np.eye(7), -1, 0)
    with pytest.raises(InfeasibleFormation, match="not an equilibrium stress"):
        check_formation(r, complete(7), leaders, stress=lap)
    omega = stress_matrix(r, edges)
    with pytest.raises(InfeasibleFormation) as info:
        check_formation(r, edges, leaders, stress=-omega)
    assert info.value.condition == "lemma2"


# ----------------------------------------------------------------------------- leader selection


def brute_force_best(r: np.ndarray, omega: np.ndarray, candidates: list[int], count: int) -> float:
    best = np.inf
    for subset in itertools.combinations(candidates, count):
        if np.linalg.matrix_rank(np.hstack([r[list(subset)], np.ones((count, 1))])) < r.shape[1] + 1:
            continue
        followers = [i for i in range(r.shape[0]) if i not in subset]
        best = min(best, np.linalg.cond(omega[np.ix_(followers, followers)]))
    return best


def test_select_leaders_spans_and_is_best_conditioned() -> None:
    r, edges, _ = zhao_example()
    omega = stress_matrix(r, edges)
    for candidates, count in (([0, 1, 2, 3, 4, 5, 6], 3), ([1, 2, 3, 4, 5, 6], 3), ([0, 3, 4, 5, 6], 4)):
        chosen = select_leaders(r, omega, candidates, count)
        assert len(chosen) == count and set(chosen) <= set(candidates) and chosen == sorted(chosen)
        report = check_formation(r, edges, chosen, stress=omega)
        assert report.lemma3_condition_number == pytest.approx(brute_force_best(r, omega, candidates, count))


def test_select_leaders_breaks_symmetric_ties_by_lowest_index() -> None:
    # Regular hexagon + centre with the symmetric stress I - P: the triangles
    # {0, 2, 4} and {1, 3, 5} are exactly as good under any relabelling by rotation.
    for shift in range(6):
        ang = (np.arange(6) + shift) * np.pi / 3
        r = np.vstack([np.c_[np.cos(ang), np.sin(ang)], [0.0, 0.0]])
        assert select_leaders(r, complement_projector(r), range(7)) == [0, 2, 4]


def test_select_leaders_greedy_path_is_close_to_exhaustive() -> None:
    rng = np.random.default_rng(2)
    r = rng.uniform(-30, 30, size=(14, 2))
    omega = random_psd_stress(r, rng)
    cands = list(range(14))
    exhaustive = select_leaders(r, omega, cands)
    greedy = select_leaders(r, omega, cands, exhaustive_limit=0)
    cond = {
        k: check_formation(r, complete(14), s, stress=omega).lemma3_condition_number
        for k, s in (("e", exhaustive), ("g", greedy))
    }
    assert cond["e"] == pytest.approx(brute_force_best(r, omega, cands, 3))
    assert cond["g"] <= 1.5 * cond["e"]


def test_select_leaders_reports_impossible_requests_as_lemma3() -> None:
    r, edges, _ = zhao_example()
    omega = stress_matrix(r, edges)
    for candidates, count, needle in (
        ([1, 3, 5], None, "collinear"),
        ([0, 1, 2], 2, "count = 2"),
        ([0, 1, 2], 4, "only 3 candidates"),
    ):
        with pytest.raises(InfeasibleFormation, match=needle) as info:
            select_leaders(r, omega, candidates, count)
        assert info.value.condition == "lemma3"
