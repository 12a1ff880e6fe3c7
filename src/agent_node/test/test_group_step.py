"""agent_node.group_step: local agents stepped by one vectorised call equal each agent's own step."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from agent_node.group_step import step_together
from formation_core.agent import LocalAgent, NeighbourSample
from formation_core.maneuver import Maneuver
from formation_core.obstacles import ObstacleField
from formation_core.scenario import load_scenario
from formation_core.simulator import make_plan

SCENARIO = Path(__file__).resolve().parents[3] / "scenarios" / "phase3.yaml"  # 7 agents, 3 obstacles


@pytest.fixture(scope="module")
def setup():
    scenario = load_scenario(SCENARIO)
    plan = make_plan(scenario, "proposed")
    return scenario, plan


def _agents(scenario, rng: np.random.Generator) -> list[LocalAgent]:
    agents = []
    for i in range(scenario.num_agents):
        agent = LocalAgent(i, scenario.nominal, scenario.p0[i], scenario.v0[i], scenario.agent_radius)
        agent.a, agent.ff = rng.normal(size=scenario.dim), rng.normal(size=scenario.dim)  # mid-flight
        agents.append(agent)
    return agents


def _sample(agent: LocalAgent) -> NeighbourSample:
    return NeighbourSample(p=agent.p, v=agent.v, a=agent.a, crashed=agent.crashed)


@pytest.mark.parametrize("local", [[0, 1, 2], [3, 5, 6], list(range(7))])
def test_step_together_equals_each_agents_own_step(setup, local: list[int]) -> None:
    scenario, plan = setup
    rng = np.random.default_rng(7)
    agents = _agents(scenario, rng)
    # What every agent holds at t: the remote agents' (dead-reckoned) samples, the local agents' states.
    others = {j: _sample(a) for j, a in enumerate(agents)}
    for j in set(range(7)) - set(local):
        others[j] = NeighbourSample(p=agents[j].p + rng.normal(size=2), v=agents[j].v, a=agents[j].a, crashed=False)
    t, dt = 1.3, 0.1
    affine = Maneuver(scenario.keyframes).evaluate(t)
    affines = [affine if plan.law.leader_mask[i] else None for i in local]
    vl = (np.mean(scenario.p0, axis=0), np.array([30.0, 0.0]), np.zeros(2))
    obstacles = ObstacleField(scenario.obstacles)

    alone = copy.deepcopy([agents[i] for i in local])
    for agent, aff in zip(alone, affines, strict=True):
        agent.step(plan.law, {j: s for j, s in others.items() if j != agent.index}, aff, *vl, obstacles, t, dt)
    together = [agents[i] for i in local]
    step_together(together, plan.law, others, affines, *vl, obstacles, t, dt)

    for a, b in zip(alone, together, strict=True):
        for name in ("p", "v", "a", "ff", "u"):
            np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0, atol=1e-9, err_msg=name)
        assert b.apf_force == pytest.approx(a.apf_force, abs=1e-9)
        assert b.last_seen.keys() == a.last_seen.keys()


def test_agents_in_contact_crash_together_and_are_not_stepped(setup) -> None:
    scenario, plan = setup
    agents = _agents(scenario, np.random.default_rng(1))
    agents[1].p = agents[0].p + np.array([0.5 * scenario.agent_radius, 0.0])  # overlapping: a collision at t
    others = {j: _sample(a) for j, a in enumerate(agents)}
    affine = Maneuver(scenario.keyframes).evaluate(0.0)
    local = [agents[0], agents[1], agents[2]]
    before = agents[2].p.copy()
    affines = [affine if plan.law.leader_mask[a.index] else None for a in local]
    step_together(local, plan.law, others, affines, np.zeros(2), np.zeros(2), np.zeros(2), ObstacleField(), 0.0, 0.1)
    assert agents[0].crashed and agents[1].crashed and not agents[2].crashed
    assert not np.array_equal(agents[2].p, before)  # the third one flew its step


@pytest.mark.parametrize("local", [[0, 1, 2], list(range(7))])
def test_compiled_group_step_equals_numpy_bit_for_bit(setup, local: list[int]) -> None:
    from agent_node.group_step import prepare

    scenario, plan = setup
    rng = np.random.default_rng(11)
    agents = _agents(scenario, rng)
    others = {j: _sample(a) for j, a in enumerate(agents)}
    t, dt = 0.7, 0.1
    affine = Maneuver(scenario.keyframes).evaluate(t)
    affines = [affine if plan.law.leader_mask[i] else None for i in local]
    vl = (np.mean(scenario.p0, axis=0), np.array([30.0, 0.0]), np.zeros(2))
    obstacles = ObstacleField(scenario.obstacles)
    prepare(plan.law, scenario.nominal, obstacles)  # loads the kernel; changes nothing
    runs = {}
    for backend in ("compiled", "numpy"):
        mine = copy.deepcopy([agents[i] for i in local])
        step_together(mine, plan.law, others, affines, *vl, obstacles, t, dt, backend=backend)
        runs[backend] = mine
    for a, b in zip(runs["compiled"], runs["numpy"], strict=True):
        for name in ("p", "v", "a", "ff", "u"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert a.apf_force == b.apf_force and a.crashed == b.crashed
    with pytest.raises(ValueError, match="backend"):
        step_together(runs["numpy"], plan.law, others, affines, *vl, obstacles, t, dt, backend="fortran")
