"""Step responses of the JSBSim autopilot (:mod:`mavlink_bridge.autopilot`): rise time, overshoot, steady error.

``python -m mavlink_bridge.autopilot_steps --aircraft c172x --gains scenarios/airframes/c172x_autopilot.yaml``
prints the table that ``docs/jsbsim.md`` shows. Each response starts from JSBSim's trim in
level flight at ``airspeed``, holds the trim attitude for 1 s, then steps one setpoint (roll, or
pitch above the trim pitch) with the other axes held at trim and the throttle at its trim value.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import numpy as np

from mavlink_bridge.autopilot import Autopilot, AutopilotGains
from mavlink_bridge.jsbsim_fdm import JsbsimAircraft


@dataclass(frozen=True)
class StepResponse:
    """One step of ``amplitude`` [rad] on ``axis``: 10-90 % rise time [s], overshoot [% of the
    step], steady error (mean over the last second) [rad], and the recorded response."""

    axis: str
    amplitude: float
    rise_time: float
    overshoot_pct: float
    steady_error: float
    t: np.ndarray
    y: np.ndarray


def step_response(
    aircraft: str,
    gains: AutopilotGains,
    axis: str,
    amplitude: float,
    *,
    airspeed: float = 45.0,
    altitude: float = 300.0,
    duration: float = 8.0,
    rate_hz: float = 200.0,
) -> StepResponse:
    """Fly one step response (see the module docstring); ``axis`` is "roll" or "pitch"."""
    if axis not in ("roll", "pitch"):
        raise ValueError(f"axis: must be roll or pitch, got {axis!r}")
    ac = JsbsimAircraft(aircraft, rate_hz=rate_hz)
    ac.initialise(0.0, 0.0, altitude, airspeed, 0.0)
    trim = ac.state()
    throttle = float(ac.fdm["fcs/throttle-cmd-norm"])
    ap = Autopilot(gains, elevator_trim=float(ac.fdm["fcs/elevator-cmd-norm"]))
    ap.throttle = throttle
    pitch0 = trim.pitch
    ts, ys = [], []
    steps = round(duration * rate_hz)
    hold = round(1.0 * rate_hz)
    for k in range(steps):
        st = ac.state()
        on = k >= hold
        roll_sp = amplitude if (on and axis == "roll") else 0.0
        pitch_sp = pitch0 + (amplitude if (on and axis == "pitch") else 0.0)
        s = ap.update(ac.dt, roll_sp, pitch_sp, throttle, st)
        ac.set_controls(s.aileron, s.elevator, s.rudder, s.throttle)
        ac.step()
        if on:
            ts.append((k - hold + 1) * ac.dt)
            ys.append(st.roll if axis == "roll" else st.pitch - pitch0)
    t, y = np.array(ts), np.array(ys)
    y10, y90 = 0.1 * amplitude, 0.9 * amplitude
    sign = 1.0 if amplitude >= 0 else -1.0
    t10 = t[np.argmax(sign * y >= sign * y10)] if np.any(sign * y >= sign * y10) else math.nan
    t90 = t[np.argmax(sign * y >= sign * y90)] if np.any(sign * y >= sign * y90) else math.nan
    overshoot = max(0.0, float(np.max(sign * y) - abs(amplitude))) / abs(amplitude) * 100.0
    tail = y[t >= t[-1] - 1.0]
    return StepResponse(
        axis=axis,
        amplitude=amplitude,
        rise_time=float(t90 - t10),
        overshoot_pct=overshoot,
        steady_error=float(amplitude - np.mean(tail)),
        t=t,
        y=y,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mavlink_bridge.autopilot_steps", description=__doc__)
    parser.add_argument("--aircraft", default="c172x")
    parser.add_argument("--gains", required=True, help="autopilot gains YAML")
    parser.add_argument("--airspeed", type=float, default=45.0)
    args = parser.parse_args(argv)
    try:
        gains = AutopilotGains.from_yaml(args.gains)
    except ValueError as exc:
        print(f"autopilot_steps: error: {exc}", file=sys.stderr)
        return 2
    print(f"| {args.aircraft} at {args.airspeed:g} m/s | step | rise time 10-90 % | overshoot | steady error |")
    print("|---|---|---|---|---|")
    for axis, deg in (("roll", 10.0), ("roll", 30.0), ("pitch", 3.0), ("pitch", -3.0)):
        r = step_response(args.aircraft, gains, axis, math.radians(deg), airspeed=args.airspeed)
        print(
            f"| {axis} | {deg:+g} deg | {r.rise_time:.2f} s | {r.overshoot_pct:.1f} % | "
            f"{math.degrees(r.steady_error):+.2f} deg |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
