"""Acceleration step responses of a JSBSim aircraft through the whole MAVLink chain (deviation D20).

    python benchmarks/jsbsim_accel_step.py [--aircraft c172x] [--airspeed 45]

One aircraft of ``formation simulate --plant jsbsim`` (:class:`mavlink_bridge.batch._Aircraft`:
the bridge's eq. 4 with the identified airframe, every MAVLink frame, the vehicle's JSBSim
model behind its autopilot, 100 Hz physics, 50 Hz setpoints) in level flight at 300 m, still
air, the bridge's mismatch integrators off. After 1 s of zero command, a step of commanded
acceleration held in the path frame (re-aimed every 0.1 s agent step at the measured
velocity): +0.4 and -0.8 m/s^2 along the path, +2 m/s^2 across it. Printed per step: the
realised acceleration of each 0.1 s step ``(v_{k+1} - v_k) / dt`` as a share of the command,
its dead time (first step above 10 %), the time to 63 % of its value after 3 s, and the shares
at 1, 2 and 3 s. This is the lag the plan tracking of D20 (formation_core.tracking) works
against (docs/jsbsim.md, "Acceleration step responses").
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from formation_bringup.commands.launch import plant_spec, repo_root
from mavlink_bridge.airframe_id import load_bridge_airframe
from mavlink_bridge.batch import _Aircraft

DT = 0.1
STEPS = (("along", 0.4), ("along", -0.8), ("lateral", 2.0))


def response(aircraft: str, airspeed: float, axis: str, size: float, seconds: float = 5.0) -> np.ndarray:
    """The realised acceleration along ``axis`` of each 0.1 s step after the step, as a share of ``size``."""
    scenario = repo_root() / "scenarios" / "c172x_contrast.yaml"  # only for the airframe paths
    spec = plant_spec(argparse.Namespace(fdm="jsbsim", aircraft=aircraft, airframe=None), str(scenario))
    spec = dataclasses.replace(spec, mismatch_ki=0.0, mismatch_ki_along=0.0, environment=None)
    airframe, throttle_map = load_bridge_airframe(spec.airframe)
    ac = _Aircraft(1, spec, [0.0, 0.0], [airspeed, 0.0], airframe, throttle_map, 5, round(DT * 1000))
    lead = round(1.0 / DT)
    out = []
    for k in range(lead + round(seconds / DT)):
        v = ac.sample.v[:2]
        e = v / np.linalg.norm(v)
        n = np.array((-e[1], e[0]))
        along, lateral = (size, 0.0) if axis == "along" else (0.0, size)
        u = np.zeros(2) if k < lead else along * e + lateral * n
        start = ac.sample.v[:2].copy()
        end = ac.fly(k, np.array((u[0], u[1], 0.0))).v[:2]
        a = (end - start) / DT
        if k >= lead:
            out.append(float(a @ (e if axis == "along" else n)) / size)
    return np.asarray(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--aircraft", default="c172x")
    parser.add_argument("--airspeed", type=float, default=45.0)
    args = parser.parse_args()
    print(f"{args.aircraft} at {args.airspeed:g} m/s, 300 m, still air (share of the commanded step)")
    print("| step [m/s^2] | dead time (10 %) [s] | 63 % of the 3 s value at [s] | at 1 s | at 2 s | at 3 s |")
    print("|---|---:|---:|---:|---:|---:|")
    for axis, size in STEPS:
        r = response(args.aircraft, args.airspeed, axis, size)
        t = (np.arange(r.size) + 1) * DT  # the end of each step
        final = r[round(3.0 / DT) - 1]
        dead = t[np.argmax(r > 0.1)]
        rise = t[np.argmax(r > 0.63 * final)]
        shares = [r[round(s / DT) - 1] for s in (1.0, 2.0, 3.0)]
        print(f"| {axis} {size:+g} | {dead:.1f} | {rise:.1f} | " + " | ".join(f"{x:.2f}" for x in shares) + " |")


if __name__ == "__main__":
    main()
