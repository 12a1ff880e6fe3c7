"""Several local agents of one process stepped by one vectorised call (ROS-free).

In real time the K agents of an ``agent_node.host`` process tick together on the process's timer
(:class:`agent_node.shared_inputs.SharedInputs`). Stepped one by one, each agent pays a whole
call of :func:`formation_core.control.step_agents` (four RK4 stages, the pair terms, the
collision test) for its one row: about a millisecond of numpy overhead per agent, 50 ms per
period for 50 agents. Agents that tick at the same scenario time with the same step length and
the same law share everything that call needs but their own rows, so :func:`step_together`
evaluates them in one call, as the batch simulator evaluates a whole swarm.

The call goes through the compiled kernel :func:`formation_core.kernels.step_agents` (the same
interface and results, bit-identical but for the ulp of polygon edges off the axes, see
formation_core.kernels; 0.4 ms instead of 5 ms for 50 agents on the benchmark machine) for any
number K of local agents (grid neighbour search and CSR stress rows beyond the brute force),
which hands to the numpy :func:`formation_core.control.step_agents` by itself what it does not
compute (:func:`formation_core.kernels.unsupported`: 3-D states, the envelope D19, the recall
D22) and everything when numba is missing;
``backend="numpy"`` forces the reference. :func:`prepare` loads the kernel's machine code ahead
of the flight (numba's cache; a compilation when the cache is cold), so the first real-time step
does not pay it.

Each agent's result is what :meth:`formation_core.agent.LocalAgent.step` gives it with the same
inputs — the world it sees (the other agents' samples at ``t``, the local ones at their current
state), the same collision test, its own affine target and filtered feed-forward — up to the
rounding of a vectorised evaluation (1e-10 m, as between a lockstep run and the batch simulator).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from formation_core.agent import LocalAgent, NeighbourSample
from formation_core.control import FormationLaw, Reference, WorldSample
from formation_core.obstacles import ObstacleField

from formation_core import control, kernels

#: ``backend`` of :func:`step_together`: the compiled kernel (falling back to numpy) or numpy only.
BACKENDS = ("compiled", "numpy")


def prepare(law: FormationLaw, nominal: np.ndarray, obstacles: ObstacleField) -> None:
    """Make the compiled step ready before the flight: one throw-away step of agent 0 of a
    formation at rest on its nominal configuration (nothing is kept)."""
    n, dim = nominal.shape
    z = np.zeros((n, dim))
    world = WorldSample(p=np.array(nominal, dtype=float), v=z, a=z, alive=np.ones(n, dtype=bool))
    ref = Reference(world.p, z, z, world.p.mean(axis=0), np.zeros(dim), np.zeros(dim), tuple(obstacles.active_at(0.0)))
    kernels.step_agents(law, np.array([0], dtype=np.intp), world, ref, 0.1, np.zeros((1, dim)))


def step_together(
    agents: Sequence[LocalAgent],
    law: FormationLaw,
    others: Mapping[int, NeighbourSample],
    affines: Sequence[object | None],
    vl_p: np.ndarray,
    vl_v: np.ndarray,
    vl_a: np.ndarray,
    obstacles: ObstacleField,
    t: float,
    dt: float,
    backend: str = "compiled",
) -> None:
    """Advance ``agents`` one step from ``t`` to ``t + dt``, as ``agent.step(...)`` would each.

    Args:
        agents: the local agents to step (same formation, ``simulate_crashes`` set).
        others: held samples of the other agents at ``t`` by 0-based index, as the first agent
            sees them; the rows of ``agents`` themselves are taken from their current state.
        affines: each agent's affine sample at ``t`` (None for a follower).
        backend: ``compiled`` (:func:`formation_core.kernels.step_agents`) or ``numpy``
            (:func:`formation_core.control.step_agents`); the results are identical.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend: must be one of {BACKENDS}, got {backend!r}")
    live = [a for a in agents if not a.crashed]
    if not live:
        return
    first = live[0]
    # the silent agents at their places in the formation (LocalAgent.world): any local agent's sample of the step
    world = first.world(others, next((a for a in affines if a is not None), None))
    for agent in live[1:]:  # what agent.world(others) remembers of the agents gone silent
        agent.last_seen.update((j, s) for j, s in others.items() if j != agent.index)
    for agent in live:
        world.p[agent.index], world.v[agent.index], world.a[agent.index] = agent.p, agent.v, agent.a
        world.alive[agent.index] = True
    hit = first.collided(world, obstacles, t)
    for agent in live:
        if agent.index in hit:
            agent.crash()
    rows = [(agent, affine) for agent, affine in zip(live, affines, strict=True) if not agent.crashed]
    if not rows:
        return
    alive = world.alive.copy()
    alive[hit] = False
    world = WorldSample(p=world.p, v=world.v, a=world.a, alive=alive)
    n, dim = world.p.shape
    p_star, v_star, a_star = np.zeros((n, dim)), np.zeros((n, dim)), np.zeros((n, dim))
    for agent, affine in rows:
        if control.needs_affine(law, agent.index):
            if affine is None:
                raise ValueError("affine: the agent needs the affine sample of the step (a leader, or follower_recall)")
            r = agent.nominal[agent.index]
            p_star[agent.index] = affine.A @ r + affine.b
            v_star[agent.index] = affine.dA @ r + affine.db
            a_star[agent.index] = affine.ddA @ r + affine.ddb
    ref = Reference(p_star, v_star, a_star, vl_p, vl_v, vl_a, tuple(obstacles.active_at(t)))
    idx = np.array([agent.index for agent, _ in rows], dtype=np.intp)
    step_agents = kernels.step_agents if backend == "compiled" else control.step_agents
    res = step_agents(law, idx, world, ref, dt, np.stack([agent.ff for agent, _ in rows]))
    for row, (agent, _) in enumerate(rows):
        agent.p, agent.v, agent.a, agent.ff = res.p[row], res.v[row], res.a_eff[row], res.ff[row]
        agent.u, agent.apf_force = res.u[row], float(res.apf_force[row])
