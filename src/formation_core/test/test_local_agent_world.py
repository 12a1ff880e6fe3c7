"""formation_core.agent.LocalAgent.world: where an agent without a sample this step stands.

A follower's stress term (Zhao's law) sums over every neighbour, sensed or not, so a neighbour
with no sample must stand where the formation expects it (eq. 22 of "Affine Formation Maneuver
Control for Multi-Agent Based on Optimal Flight System": p_j* = A r_j + b), not at the origin
(never heard) or frozen where it was seconds ago.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from formation_core.agent import LocalAgent, NeighbourSample

NOMINAL = np.array([[2.0, 0.0], [0.0, 2.0], [-2.0, 0.0], [0.0, -2.0]])
AFFINE = SimpleNamespace(
    A=np.array([[10.0, 1.0], [0.0, 8.0]]), b=np.array([700.0, -30.0]), dA=np.diag([0.5, 0.0]), db=np.array([40.0, 1.0])
)


def _agent() -> LocalAgent:
    return LocalAgent(0, NOMINAL, np.array([720.0, -30.0]), np.array([40.0, 0.0]), agent_radius=1.0)


def _sample(p, v) -> NeighbourSample:
    return NeighbourSample(p=np.array(p, float), v=np.array(v, float), a=np.zeros(2), crashed=False)


def test_a_neighbour_without_a_sample_stands_at_its_place_in_the_formation() -> None:
    agent = _agent()
    agent.world({1: _sample([700.0, -14.0], [40.0, 1.0]), 3: _sample([701.0, -46.0], [40.0, 1.0])})
    # uav3 never heard, uav2 and uav4 silent now: all three at A r_j + b, moving at dA r_j + db, not sensed
    world = agent.world({1: _sample([702.0, -14.0], [40.0, 1.0])}, AFFINE)
    for j in (2, 3):
        np.testing.assert_allclose(world.p[j], AFFINE.A @ NOMINAL[j] + AFFINE.b)
        np.testing.assert_allclose(world.v[j], AFFINE.dA @ NOMINAL[j] + AFFINE.db)
        assert not world.alive[j]
    np.testing.assert_array_equal(world.p[1], [702.0, -14.0])  # a sample this step is used as it is
    assert world.alive[1] and world.alive[0]
    np.testing.assert_array_equal(world.p[0], agent.p)


def test_without_an_affine_sample_the_last_known_sample_stays() -> None:
    agent = _agent()
    agent.world({3: _sample([701.0, -46.0], [40.0, 1.0])})
    world = agent.world({})
    np.testing.assert_array_equal(world.p[3], [701.0, -46.0])  # frozen, as before
    np.testing.assert_array_equal(world.p[2], [0.0, 0.0])  # never heard, nothing better known
    assert not world.alive[1:].any()
