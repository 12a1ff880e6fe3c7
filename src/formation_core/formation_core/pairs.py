"""Pairs of points closer than a distance: the one search behind the scenario's start check and
the metrics' collision count (ROS-free).

Brute force up to :data:`BRUTE_FORCE_MAX_POINTS` points (every pair a < b, one vectorised
distance), a KD-tree above (SciPy's ``cKDTree``, imported here and not at import: every
``formation`` command imports the modules that use this one, formation_core.lazy_scipy). Both
apply the same exact strict test to the same distances, so they find the same pairs. The agent
law's neighbour search (``formation_core.control.sensed_pairs``, eq. 6 of "Affine Formation
Maneuver Control for Multi-Agent Based on Optimal Flight System", DOI 10.3390/app14062292) is a
different question: pairs between agents and the world, alive ones only, in the order its sums
need.
"""

from __future__ import annotations

import numpy as np

BRUTE_FORCE_MAX_POINTS = 64  # above this, a KD-tree
KD_SLACK = 1e-9  # the KD-tree's radius slack; the exact strict test is applied afterwards

_UPPER_PAIRS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def upper_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.triu_indices(n, 1)``, cached (read-only)."""
    pairs = _UPPER_PAIRS.get(n)
    if pairs is None:
        a, b = np.triu_indices(n, 1)
        a.setflags(write=False)
        b.setflags(write=False)
        pairs = _UPPER_PAIRS[n] = (a, b)
    return pairs


def close_pairs(
    points: np.ndarray, limit: float, brute_force_max: int = BRUTE_FORCE_MAX_POINTS
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (a < b, row indices of ``points``) closer than ``limit``, sorted by (a, b), and their distances.

    Points must be finite and small enough for their squared distances (|coordinates| below
    about 1e154): an overflowing distance is inf and never close. ``brute_force_max``: the most
    points searched without the KD-tree (a one-off search may go higher to keep SciPy out).
    """
    if points.shape[0] < 2:
        return np.empty((0, 2), dtype=np.intp), np.empty(0)
    if points.shape[0] <= brute_force_max:
        a, b = upper_pairs(points.shape[0])
        diff = points[a] - points[b]
        with np.errstate(over="ignore", invalid="ignore"):
            gaps = np.sqrt(np.add.reduce(diff * diff, axis=-1))  # np.linalg.norm(diff, axis=-1)
        keep = (gaps < limit).nonzero()[0]
        return np.stack((a[keep], b[keep]), axis=1).astype(np.intp), gaps[keep]
    from scipy.spatial import cKDTree

    pairs = cKDTree(points).query_pairs(limit * (1.0 + KD_SLACK), output_type="ndarray")
    if pairs.size == 0:
        return np.empty((0, 2), dtype=np.intp), np.empty(0)
    pairs = np.sort(pairs, axis=1)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))].astype(np.intp)
    gaps = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=-1)
    keep = gaps < limit
    return pairs[keep], gaps[keep]
