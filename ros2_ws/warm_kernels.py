"""Load the compiled control law once, compiling it if numba's cache is stale (ros2_ws/setup.sh, step 6).

formation_core.kernels is compiled by numba with ``cache=True``: the machine code is kept in
``src/formation_core/formation_core/__pycache__`` and loaded by every later process in about a
second. On a fresh clone that cache is empty, and every process that starts before it is written
compiles on its own (about 50 s of CPU each on the 2-core machine): the 7 agent nodes of a first
`formation launch`, the workers of a first sweep, the test suite's xdist workers. Compiling here,
once, before any of them starts, is what `pip install` does for .pyc files.

What is compiled: both entry points, with the argument types the swarm uses:
* the batch tick loop (``kernels._fly``, what `formation simulate` and the launcher's report fly),
  2-D and 3-D, both methods;
* one agent's own step (``kernels.step_agents``, what an agent node and an agent host fly).
Anything else compiles where it is first used, as before.

    python ros2_ws/warm_kernels.py        # prints what it did and how long it took
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: short flights of shipped scenarios whose types cover the 2-D and 3-D kernels
SCENARIOS = ("phase3.yaml", "phase3_3d.yaml")


def warm(path: Path) -> None:
    """Two steps of ``path`` with each method (the tick loop), and one agent's own step."""
    from formation_core.agent import LocalAgent, NeighbourSample
    from formation_core.maneuver import Maneuver
    from formation_core.obstacles import ObstacleField
    from formation_core.scenario import load_scenario
    from formation_core.simulator import make_plan, simulate

    scenario = load_scenario(path)
    short = scenario.with_changes(duration=2 * scenario.dt)
    for method in ("proposed", "affine"):
        simulate(short, method, backend="compiled")
    plan = make_plan(scenario, "proposed")
    agents = [
        LocalAgent(i, scenario.nominal, scenario.p0[i], scenario.v0[i], scenario.agent_radius)
        for i in range(scenario.num_agents)
    ]
    others = {j: NeighbourSample(p=a.p, v=a.v, a=a.a, crashed=a.crashed) for j, a in enumerate(agents)}
    affine = Maneuver(scenario.keyframes).evaluate(0.0)
    zero = np.zeros(scenario.dim)
    vl_p = np.mean(scenario.p0, axis=0)
    leader = agents[int(np.flatnonzero(plan.law.leader_mask)[0])]
    follower = agents[int(np.flatnonzero(~np.asarray(plan.law.leader_mask))[0])]
    field = ObstacleField(scenario.obstacles)
    for agent, aff in ((leader, affine), (follower, None)):
        agent.step(plan.law, {j: s for j, s in others.items() if j != agent.index}, aff, vl_p, zero, zero, field, 0.0,
                   scenario.dt)  # fmt: skip


def main() -> int:
    from formation_core import kernels

    if not kernels.AVAILABLE:
        print("[setup]     numba is not installed: the numpy backend flies everything, nothing to compile")
        return 0
    start = time.perf_counter()
    cpu = time.process_time()
    for name in SCENARIOS:
        warm(ROOT / "scenarios" / name)
    print(
        f"[setup]     compiled control law ready ({time.perf_counter() - start:.1f} s, "
        f"{time.process_time() - cpu:.1f} s CPU; about 1 s when numba's cache is current)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
