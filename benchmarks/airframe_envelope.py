"""How much of a scenario's tracking survives an airframe's along-track acceleration range.

The ideal plant brakes as hard as it turns (|u| <= u_max). A fixed-wing aircraft brakes only
with drag (or reverse thrust). This flies a scenario with the batch simulator (numpy backend)
while clipping every agent's along-track acceleration to [-brake, +accel] at every RK4 stage
(the lateral part untouched), so the planner integrates what the aircraft could fly. Used for
docs/mavlink.md:

    python benchmarks/airframe_envelope.py scenarios/phase3.yaml --range 2.3,9.7 --range 8,9.7
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

import numpy as np
from formation_core.metrics import compute_metrics
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate

from formation_core import control


def clip_along_track(u: np.ndarray, v: np.ndarray, brake: float, accel: float) -> np.ndarray:
    """``u`` with its component along ``v`` clipped to [-brake, accel] (rows are agents)."""
    v_hat = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)
    along = np.einsum("ij,ij->i", u, v_hat)
    return u + (np.clip(along, -brake, accel) - along)[:, None] * v_hat


def with_envelope(brake: float, accel: float, calls: list[int]) -> Callable:
    """control._accelerations (the law at one RK4 stage, numpy backend), followed by the
    along-track clip; ``calls[0]`` counts the calls, so a run the patch never reached is caught."""
    original = control._accelerations

    def clipped(frame, p, v, tau):
        calls[0] += 1
        u, apf = original(frame, p, v, tau)
        return clip_along_track(u, v, brake, accel), apf

    return clipped


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario")
    parser.add_argument("--method", default="proposed", choices=("proposed", "affine"))
    parser.add_argument(
        "--range", action="append", default=[], metavar="BRAKE,ACCEL", help="along-track range [m/s^2] (repeatable)"
    )
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    original = control._accelerations
    print("| along-track range [m/s^2] | track accuracy | collisions |\n|---|---|---|")
    m = compute_metrics(simulate(scenario, args.method, backend="numpy"))
    print(f"| unlimited | {m['track_accuracy_pct']:.2f} % | {m['collisions']} |")
    for text in args.range:
        brake, accel = (float(x) for x in text.split(","))
        calls = [0]
        control._accelerations = with_envelope(brake, accel, calls)
        try:
            # the clip lives in the numpy implementation: the compiled kernels would not see it
            m = compute_metrics(simulate(scenario, args.method, backend="numpy"))
        finally:
            control._accelerations = original
        if calls[0] == 0:
            raise SystemExit("airframe_envelope: the clipped law was never called (control's internals changed)")
        print(f"| -{brake:g} .. +{accel:g} | {m['track_accuracy_pct']:.2f} % | {m['collisions']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
