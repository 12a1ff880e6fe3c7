"""Re-planning over the survivors (formation_core.replan): Lemmas 2-3 still hold after losses."""

from __future__ import annotations

import numpy as np
import pytest
from formation_core.affine import check_formation, follower_targets, stress_matrix, zhao_example
from formation_core.errors import InfeasibleFormation
from formation_core.replan import ContingencyPlans, replan


def _check_survivors(nominal, result) -> None:
    alive = np.flatnonzero(result.alive)
    sub = result.stress[np.ix_(alive, alive)]
    # Equilibrium (eq. 9-10) on the survivors, nothing on the lost rows/columns.
    np.testing.assert_allclose(sub @ nominal[alive], 0.0, atol=1e-9)
    np.testing.assert_allclose(sub @ np.ones(alive.size), 0.0, atol=1e-9)
    lost = np.flatnonzero(~result.alive)
    np.testing.assert_array_equal(result.stress[lost], 0.0)
    np.testing.assert_array_equal(result.stress[:, lost], 0.0)
    eig = np.linalg.eigvalsh(sub)
    assert eig.min() > -1e-9 and np.sum(eig > 1e-9) == alive.size - nominal.shape[1] - 1  # Lemma 2
    row = {int(g): k for k, g in enumerate(alive)}
    local = [(row[i], row[j]) for i, j in result.edges]
    check_formation(nominal[alive], local, [row[i] for i in result.leaders], sub)  # Lemma 3, no raise


def test_losing_a_follower_keeps_the_leaders_and_affine_localizability() -> None:
    nominal, edges, leaders = zhao_example()
    alive = np.ones(7, dtype=bool)
    alive[5] = False
    result = replan(nominal, edges, leaders, alive)
    assert result.leaders == [0, 1, 2] and result.promoted == []
    _check_survivors(nominal, result)


def test_losing_a_leader_promotes_a_follower_that_keeps_lemma_3() -> None:
    nominal, edges, leaders = zhao_example()
    alive = np.ones(7, dtype=bool)
    alive[1] = False  # leader 2 destroyed
    result = replan(nominal, edges, leaders, alive)
    assert 1 not in result.leaders and len(result.promoted) == 1
    assert set(result.leaders) == {0, 2, *result.promoted}
    _check_survivors(nominal, result)
    # The promoted set pins the followers: targets of a random affine map are reproduced.
    rng = np.random.default_rng(4)
    A, b = rng.normal(size=(2, 2)) + 2 * np.eye(2), rng.normal(size=2)
    alive_idx = np.flatnonzero(result.alive)
    row = {int(g): k for k, g in enumerate(alive_idx)}
    sub = result.stress[np.ix_(alive_idx, alive_idx)]
    lead_local = [row[i] for i in result.leaders]
    targets = follower_targets(sub, lead_local, nominal[result.leaders] @ A.T + b)
    followers = [g for g in alive_idx if g not in result.leaders]
    np.testing.assert_allclose(targets, nominal[followers] @ A.T + b, atol=1e-9)


def test_losing_too_many_agents_is_reported_not_silently_accepted() -> None:
    nominal, edges, leaders = zhao_example()
    alive = np.zeros(7, dtype=bool)
    alive[:2] = True
    with pytest.raises(InfeasibleFormation) as err:
        replan(nominal, edges, leaders, alive)
    assert err.value.condition == "lemma1"


def test_a_survivor_graph_that_lost_rigidity_is_healed() -> None:
    """Removing agent 1 from Zhao's graph leaves a graph without a full-rank PSD stress; the
    re-plan joins its former neighbours and still finds one."""
    nominal, edges, leaders = zhao_example()
    alive = np.ones(7, dtype=bool)
    alive[0] = False
    kept = [(i, j) for i, j in edges if alive[i] and alive[j]]
    keep = np.flatnonzero(alive)
    row = {int(g): k for k, g in enumerate(keep)}
    with pytest.raises(InfeasibleFormation):  # the plain subgraph has no usable stress ...
        stress_matrix(nominal[keep], [(row[i], row[j]) for i, j in kept])
    result = replan(nominal, edges, leaders, alive)
    assert set(result.edges) > set(kept)  # ... so edges were added between former neighbours
    _check_survivors(nominal, result)


def test_contingency_plans_answer_exactly_what_replan_solves() -> None:
    nominal, edges, leaders = zhao_example()
    plans = ContingencyPlans(nominal, edges)
    everyone = np.ones(7, dtype=bool)
    assert plans.precompute(leaders, everyone) == 7  # Zhao's graph survives any single loss
    solved = len(plans._memo)
    for lost in range(7):
        alive = everyone.copy()
        alive[lost] = False
        cached = plans.replan(leaders, alive)
        direct = replan(nominal, edges, leaders, alive)
        np.testing.assert_array_equal(cached.stress, direct.stress)
        assert cached.leaders == direct.leaders and cached.promoted == direct.promoted
        _check_survivors(nominal, cached)
    assert len(plans._memo) == solved  # all seven answered from the cache


def test_contingency_plans_cache_infeasible_cases_and_still_raise() -> None:
    nominal, edges, leaders = zhao_example()
    plans = ContingencyPlans(nominal, edges)
    alive = np.zeros(7, dtype=bool)
    alive[:2] = True
    for _ in range(2):
        with pytest.raises(InfeasibleFormation) as info:
            plans.replan(leaders, alive)
        assert info.value.condition == "lemma1"


def test_memoised_replan_equals_a_fresh_solve_and_hands_out_copies() -> None:
    from formation_core import replan as replan_module

    nominal, edges, leaders = zhao_example()
    alive = np.ones(7, dtype=bool)
    alive[[1, 4]] = False
    replan_module._CACHE.clear()
    fresh = replan_module._replan(nominal, edges, leaders, alive)
    first = replan(nominal, edges, leaders, alive)
    first.stress[:] = 7.0  # a caller scribbling on its copy
    first.leaders.append(99)
    second = replan(nominal, edges, leaders, alive)
    np.testing.assert_array_equal(second.stress, fresh.stress)
    assert (second.leaders, second.promoted, second.edges) == (fresh.leaders, fresh.promoted, fresh.edges)
    assert len(replan_module._CACHE) == 1
    few = np.zeros(7, dtype=bool)
    few[:2] = True
    for _ in range(2):  # an infeasible case is cached and still raises, with its condition
        with pytest.raises(InfeasibleFormation, match="only 2 agents left") as info:
            replan(nominal, edges, leaders, few)
        assert info.value.condition == "lemma1"
