"""The navigation filter's error against sigma, rate and latency (docs/scenarios.md).

    python benchmarks/sensor_error.py [--seeds 20] [--dt 0.1]

For each sensor model, flies ``seeds`` manoeuvring 3-D trajectories (accelerations up to
8 m/s^2, integrated exactly) through :class:`formation_core.sensors.NavigationFilter` and prints
a markdown row: the measured RMS error per axis of the estimate (position, velocity) over
100 s after a 50 s settling time, next to the filter's predicted stationary error
(:func:`formation_core.sensors.predicted_error`).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from formation_core.sensors import NavigationFilter, SensorSpec, predicted_error

SPECS = [
    SensorSpec(position_sigma_m=1.5, velocity_sigma_mps=0.3, rate_hz=5.0, latency_s=0.1),
    SensorSpec(position_sigma_m=1.5, velocity_sigma_mps=0.3, rate_hz=5.0, latency_s=0.0),
    SensorSpec(position_sigma_m=1.5, velocity_sigma_mps=0.3, rate_hz=5.0, latency_s=0.5),
    SensorSpec(position_sigma_m=1.5, velocity_sigma_mps=0.3, rate_hz=1.0, latency_s=0.1),
    SensorSpec(position_sigma_m=1.5, velocity_sigma_mps=0.3, rate_hz=10.0, latency_s=0.1),
    SensorSpec(position_sigma_m=5.0, velocity_sigma_mps=0.3, rate_hz=5.0, latency_s=0.1),
    SensorSpec(position_sigma_m=1.5, velocity_sigma_mps=1.0, rate_hz=5.0, latency_s=0.1),
    SensorSpec(position_sigma_m=1.5, velocity_sigma_mps=0.0, rate_hz=5.0, latency_s=0.1),
    SensorSpec(position_sigma_m=1.5, velocity_sigma_mps=0.3, rate_hz=5.0, latency_s=0.1, accel_sigma_mps2=0.5),
]


def measure(spec: SensorSpec, seeds: int, dt: float, steps: int = 1500, burn: int = 500) -> tuple[float, float]:
    """Measured RMS error per axis (position, velocity) over ``seeds`` trajectories."""
    sq_p = sq_v = 0.0
    count = 0
    for seed in range(seeds):
        rng = np.random.default_rng(1000 + seed)
        w = rng.uniform(0.2, 0.6, 3)
        p, v = np.zeros(3), np.full(3, 30.0)
        f = NavigationFilter(SensorSpec(**{**spec.__dict__, "seed": seed}), 0, 3, dt)
        f.reset(0.0, p, v)
        for k in range(1, steps + 1):
            a = 8.0 * np.sin(w * (k - 1) * dt)
            p, v = p + dt * v + 0.5 * dt * dt * a, v + dt * a
            pe, ve = f.update(k * dt, p, v, a)
            if k >= burn:
                sq_p += float(np.sum((pe - p) ** 2))
                sq_v += float(np.sum((ve - v) ** 2))
                count += 3
    return float(np.sqrt(sq_p / count)), float(np.sqrt(sq_v / count))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--dt", type=float, default=0.1)
    args = ap.parse_args(argv)
    print(f"telemetry step {args.dt:g} s, {args.seeds} seeds x 100 s per row (after 50 s); RMS per axis")
    print("| sigma_p | sigma_v | rate | latency | IMU noise | position RMS (predicted) | velocity RMS (predicted) |")
    print("|---|---|---|---|---|---|---|")
    for spec in SPECS:
        mp, mv = measure(spec, args.seeds, args.dt)
        pp, pv = predicted_error(spec, args.dt)
        print(
            f"| {spec.position_sigma_m:g} m | {spec.velocity_sigma_mps:g} m/s | {spec.rate_hz:g} Hz | "
            f"{spec.latency_s:g} s | {spec.accel_sigma_mps2:g} m/s^2 | "
            f"{mp:.3f} m ({pp:.3f}) | {mv:.3f} m/s ({pv:.3f}) |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
