"""How exactly one lockstep step through the bridge realises the agent's acceleration.

The bridge flies every agent step of ``period_ms`` in ``substeps`` substeps, re-linearising
eq. 4 of the seed paper ("Affine Formation Maneuver Control for Multi-Agent Based on Optimal
Flight System", Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292) at each substep's state
(:class:`mavlink_bridge.bridge.LockstepStepper`). :func:`one_step_errors` flies random states
and commands through the simulated vehicle (``VehicleServer.on_system_time``, no sockets) and
measures the worst distance to the double integrator's exact step p0 + v0 h + u h^2 / 2.
Used by ``benchmarks/mavlink_lockstep.py substeps`` (docs/mavlink.md) and the package's tests.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from formation_core.flight import Airframe

from mavlink_bridge.bridge import Limits, LockstepStepper, compute_setpoint
from mavlink_bridge.vehicle import VehicleServer, build_parser
from mavlink_bridge.vehicle_model import GUIDED


@dataclass(frozen=True)
class StepErrors:
    """Worst errors of one step over the cases, and where every case's clock ended."""

    position: float  # [m]
    velocity: float  # [m/s]
    end_ms: frozenset[int]  # the vehicles' sim_ms after the step (one value: every case exact)
    end_t: tuple[float, ...]  # the vehicle models' time after the step [s]


def one_step_errors(airframe: Path, substeps: int, cases: int, seed: int, period_ms: int = 100) -> StepErrors:
    """Fly ``cases`` random (speed 25-45 m/s, any heading, |u| up to 21 m/s^2) single steps."""
    af = Airframe.from_yaml(airframe)
    limits = Limits.from_airframe(af)
    rng = np.random.default_rng(seed)
    h = period_ms / 1000.0
    worst_p = worst_v = 0.0
    end_ms, end_t = set(), []
    for _ in range(cases):
        V, chi = rng.uniform(25.0, 45.0), rng.uniform(-math.pi, math.pi)
        options = ["--lockstep", "--listen", "udp:127.0.0.1:0", "--airframe", str(airframe)]
        options += [f"--initial=0,0,300,{V},{chi}", "--armed", "--mode", str(GUIDED)]
        server = VehicleServer(build_parser().parse_args(options), out=io.StringIO())
        try:
            m = server.model
            u = np.array([*rng.uniform(-15.0, 15.0, 2), 0.0])
            p0, v0 = m.state[:3].copy(), m.velocity_world()
            stepper = LockstepStepper(period_ms, substeps)
            stepper.request(0, u, sample_ms=0)
            while True:
                target, finished = stepper.advance(server.sim_ms, now=0.0)
                if finished is not None:
                    break
                x = m.state
                r = compute_setpoint(u, x[3], x[4], x[5], x[2], af, limits)
                m.set_setpoint(r.command.q, r.command.thrust, m.t)
                server.on_system_time(target)
            end_ms.add(server.sim_ms)
            end_t.append(float(m.t))
            worst_p = max(worst_p, float(np.linalg.norm(m.state[:3] - (p0 + v0 * h + 0.5 * u * h * h))))
            worst_v = max(worst_v, float(np.linalg.norm(m.velocity_world() - (v0 + u * h))))
        finally:
            server.sock.close()
    return StepErrors(worst_p, worst_v, frozenset(end_ms), tuple(end_t))
