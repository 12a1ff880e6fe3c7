"""Bare-airframe (open-loop) step responses of a JSBSim aircraft, a reference for the inner loop.

    python benchmarks/jsbsim_open_loop.py [--aircraft c172x] [--altitude 300] [--speeds 40,50,60]

From JSBSim's level trim at each airspeed, with the throttle and the other surfaces held:

* **aileron step** +0.1 (normalised; rolls right): the roll rate ``p`` (the roll mode,
  first order): its value at 2 s, the 63 % time constant and the 10-90 % rise time towards it,
  and the bank reached after 1 and 2 s;
* **elevator steps** -0.05 and -0.2 (normalised; nose up): the first peak of the pitch rate
  (the short period) and its time, the angle-of-attack and pitch-attitude changes at 0.5 / 1
  and 2 s, and the largest load-factor change within 2 s.

Prints Markdown tables (docs/jsbsim.md). The c172x's elevator actuator has a 0.05 rad
hysteresis (its ``hysteresis_width``): the -0.05 step (1.3 deg of elevator) does not move it.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from mavlink_bridge.jsbsim_fdm import JsbsimAircraft

RATE = 120.0


def _fly(ac: JsbsimAircraft, seconds: float, probes: dict[str, str]) -> dict[str, np.ndarray]:
    out: dict[str, list[float]] = {k: [] for k in ("t", *probes)}
    steps = round(seconds * RATE)
    for _ in range(steps):
        ac.step()
        out["t"].append(ac.t)
        for key, prop in probes.items():
            out[key].append(float(ac.fdm[prop]))
    return {k: np.asarray(v) for k, v in out.items()}


def _trimmed(aircraft: str, altitude: float, V: float) -> tuple[JsbsimAircraft, dict[str, float]]:
    ac = JsbsimAircraft(aircraft, rate_hz=RATE)
    ac.initialise(0.0, 0.0, altitude, V, 0.0)
    f = ac.fdm
    trim = {k: float(f[f"fcs/{k}-cmd-norm"]) for k in ("aileron", "elevator", "rudder", "throttle")}
    return ac, trim


def _rise(t: np.ndarray, y: np.ndarray, final: float) -> tuple[float, float, float]:
    """(10-90 % rise time, 63 % time, time of the peak) of a response y(t) from 0 towards ``final``."""
    s = np.sign(final)
    y = s * y
    final = abs(final)
    t10 = t[np.argmax(y >= 0.1 * final)]
    t63 = t[np.argmax(y >= 0.632 * final)]
    t90 = t[np.argmax(y >= 0.9 * final)]
    return float(t90 - t10), float(t63 - t[0]), float(t[np.argmax(y)] - t[0])


def roll_step(aircraft: str, altitude: float, V: float, delta: float = 0.1) -> dict[str, float]:
    ac, trim = _trimmed(aircraft, altitude, V)
    t0 = ac.t
    ac.set_controls(trim["aileron"] + delta, trim["elevator"], trim["rudder"], trim["throttle"])
    r = _fly(ac, 2.0, {"p": "velocities/p-rad_sec", "phi": "attitude/phi-rad"})
    t = r["t"] - t0
    p_end = float(r["p"][-1])
    rise, tau, _ = _rise(t, r["p"], p_end)
    return {
        "p_2s_dps": math.degrees(p_end),
        "tau_s": tau,
        "rise_s": rise,
        "phi_1s_deg": math.degrees(float(np.interp(1.0, t, r["phi"]))),
        "phi_2s_deg": math.degrees(float(r["phi"][-1])),
    }


def pitch_step(aircraft: str, altitude: float, V: float, delta: float) -> dict[str, float]:
    ac, trim = _trimmed(aircraft, altitude, V)
    t0 = ac.t
    f = ac.fdm
    alpha0, theta0, nz0 = float(f["aero/alpha-rad"]), float(f["attitude/theta-rad"]), float(f["accelerations/Nz"])
    ac.set_controls(trim["aileron"], trim["elevator"] + delta, trim["rudder"], trim["throttle"])
    probes = {"alpha": "aero/alpha-rad", "theta": "attitude/theta-rad", "q": "velocities/q-rad_sec"}
    r = _fly(ac, 2.0, {**probes, "nz": "accelerations/Nz"})
    t = r["t"] - t0
    q = r["q"]
    # the first local maximum of |q|: the short period's peak
    i = next((k for k in range(1, len(q) - 1) if abs(q[k]) >= abs(q[k - 1]) and abs(q[k]) > abs(q[k + 1])), len(q) - 1)
    at = lambda key, s, ref: math.degrees(float(np.interp(s, t, r[key])) - ref)  # noqa: E731
    return {
        "q_peak_dps": math.degrees(float(q[i])),
        "t_q_peak_s": float(t[i]),
        "d_alpha_05_deg": at("alpha", 0.5, alpha0),
        "d_alpha_2_deg": at("alpha", 2.0, alpha0),
        "d_theta_1_deg": at("theta", 1.0, theta0),
        "d_theta_2_deg": at("theta", 2.0, theta0),
        "d_nz_peak": float(np.max(np.abs(r["nz"] - nz0))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--aircraft", default="c172x")
    parser.add_argument("--altitude", type=float, default=300.0)
    parser.add_argument("--speeds", default="40,50,60", help="airspeeds [m/s], comma-separated")
    args = parser.parse_args()
    speeds = [float(s) for s in args.speeds.split(",")]
    print(f"{args.aircraft} at {args.altitude:g} m AMSL, JSBSim at {RATE:g} Hz, from level trim\n")
    print(
        "| V [m/s] | aileron +0.1: p at 2 s [deg/s] | roll-mode tau [s] | p rise 10-90 % [s] "
        "| bank at 1 s / 2 s [deg] |"
    )
    print("|---:|---:|---:|---:|---:|")
    for V in speeds:
        r = roll_step(args.aircraft, args.altitude, V)
        print(
            f"| {V:g} | {r['p_2s_dps']:.1f} | {r['tau_s']:.2f} | {r['rise_s']:.2f} "
            f"| {r['phi_1s_deg']:.1f} / {r['phi_2s_deg']:.1f} |"
        )
    print()
    print(
        "| V [m/s] | elevator step | first q peak [deg/s] at [s] | alpha change at 0.5 s / 2 s [deg] "
        "| pitch change at 1 s / 2 s [deg] | peak Nz change (2 s) [-] |"
    )
    print("|---:|---:|---:|---:|---:|---:|")
    for V in speeds:
        for delta in (-0.05, -0.2):
            r = pitch_step(args.aircraft, args.altitude, V, delta)
            print(
                f"| {V:g} | {delta:g} | {r['q_peak_dps']:.2f} at {r['t_q_peak_s']:.2f} "
                f"| {r['d_alpha_05_deg']:.2f} / {r['d_alpha_2_deg']:.2f} "
                f"| {r['d_theta_1_deg']:.2f} / {r['d_theta_2_deg']:.2f} | {r['d_nz_peak']:.3f} |"
            )


if __name__ == "__main__":
    main()
