"""How much a scenario's score moves when its start moves a little: the ideal plant's own spread.

Phase III starts from a random box and converges through the pairwise potentials (eqs. 13-15):
small differences in the first seconds grow (the approach is chaotic), so the track accuracy of
one run is a draw from a distribution, not a fixed number. With the initial positions moved by
0.3 m the ideal plant's own phase3 score spreads over several points (docs/mavlink.md). A real-time
flight (processes, MAVLink, latency) perturbs the start at least that much, so its score is best
read against this spread, which :func:`initial_position_spread` computes with the batch simulator.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from formation_core.metrics import compute_metrics
from formation_core.simulator import simulate


@dataclass(frozen=True)
class Spread:
    """Track accuracy [%] over the perturbed runs, and how many of them had a collision."""

    sigma_m: float
    runs: int
    accuracy_min: float
    accuracy_median: float
    accuracy_max: float
    runs_with_collisions: int

    def describe(self) -> str:
        return (
            f"{self.accuracy_min:.1f}-{self.accuracy_max:.1f} % (median {self.accuracy_median:.1f} %) over "
            f"{self.runs} runs with the start moved by {self.sigma_m:g} m, {self.runs_with_collisions} with a collision"
        )


def initial_position_spread(scenario, method: str, sigma: float = 0.3, runs: int = 20, seed: int = 0) -> Spread:
    """Fly ``scenario`` ``runs`` times on the ideal plant (batch simulator) with every initial
    position moved by an independent N(0, sigma^2) offset per axis (seeded, reproducible)."""
    if not (sigma >= 0.0 and np.isfinite(sigma)):
        raise ValueError(f"sigma: must be a finite length >= 0 m, got {sigma!r}")
    if runs < 1:
        raise ValueError(f"runs: must be >= 1, got {runs!r}")
    rng = np.random.default_rng(seed)
    accuracy, collided = [], 0
    for _ in range(runs):
        p0 = scenario.p0 + rng.normal(0.0, sigma, scenario.p0.shape)
        m = compute_metrics(simulate(dataclasses.replace(scenario, p0=p0), method))
        accuracy.append(float(m["track_accuracy_pct"]))
        collided += int(m["collisions"] > 0)
    a = np.array(accuracy)
    return Spread(float(sigma), runs, float(a.min()), float(np.median(a)), float(a.max()), collided)
