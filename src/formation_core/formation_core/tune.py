"""Tuning of the APF spring constants, the last step of the paper's Algorithm 2.

The paper chooses lambda_ij (inter-agent), lambda_io (obstacle) and lambda_iv
(virtual leader) of eq. 15 "by fmincon in Matlab"; here the same nonlinear
program is solved with :func:`scipy.optimize.minimize` (Nelder-Mead, bounded,
on the natural logarithm of the gains, so one step scales a gain by a factor).

Objective (deterministic: the simulator and the scenario's seeds are)::

    J(lambda) = rms_tracking_error_m
                + COLLISION_PENALTY * collisions
                + CLEARANCE_PENALTY * max(0, -min_obstacle_clearance_m)

i.e. minimise the RMS trajectory error |p_i - p_i*| of eq. 22 (metrics) subject to
"no collision" and "minimum obstacle clearance >= 0", the constraints written as
penalties: a large constant per colliding agent pair / agent-obstacle pair, plus a
hinge on negative clearance.  A flight with no tracked sample (every agent crashed)
costs ``NO_TRACKING_COST`` in place of the RMS error; no active obstacle means no
clearance penalty.

Over a set of seeds (``tune(..., seeds=[...])``, the variants of
:func:`formation_core.sweep.variant`, flown with the same gains) the objective is the
accuracy statistic S (the mean, or the q-th percentile ``pQ``, of ``track_accuracy_pct``
over the seeds) with the collisions as a hard penalty::

    J(lambda) = (100 - S[track_accuracy_pct])
                + COLLISION_PENALTY * sum of collisions
                + CLEARANCE_PENALTY * sum of max(0, -min_obstacle_clearance_m)

so a gain set that collides on any one seed loses to every collision-free one.

Every evaluation is kept; the result is the best one seen, so it is never worse than
the start point (the scenario's own gains, which are evaluated first).  The other points
tried are rounded to 6 significant digits, so the reported gains are exactly those flown.

Equation numbers are those of "Affine Formation Maneuver Control for Multi-Agent Based on
Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml

from formation_core.errors import FormationError
from formation_core.metrics import compute_metrics

__all__ = [
    "CLEARANCE_PENALTY",
    "COLLISION_PENALTY",
    "DEFAULT_BOUNDS",
    "DEFAULT_MAXITER",
    "DEFAULT_MAX_EVALS",
    "NO_TRACKING_COST",
    "TUNED_GAINS",
    "Evaluation",
    "TuneResult",
    "controller_yaml",
    "evaluate",
    "parse_statistic",
    "penalised_cost",
    "seeds_cost",
    "tune",
]

TUNED_GAINS: tuple[str, ...] = ("lambda_ij", "lambda_io", "lambda_iv")
COLLISION_PENALTY = 1000.0  # [m] added per collision (agent pair or agent-obstacle pair)
CLEARANCE_PENALTY = 100.0  # [m per m] of negative obstacle clearance
NO_TRACKING_COST = 1.0e6  # [m] RMS error used when no sample is tracked (all agents crashed)
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "lambda_ij": (0.01, 100.0),
    "lambda_io": (0.01, 100.0),
    "lambda_iv": (0.001, 10.0),
}
DEFAULT_MAXITER = 10
DEFAULT_MAX_EVALS = 40
GAIN_DIGITS = 6  # significant digits of the gains tried (and written)
SIMPLEX_STEP = math.log(2.0)  # initial simplex: each gain doubled in turn


@dataclass(frozen=True)
class Evaluation:
    """One simulated flight of the tuning loop."""

    gains: dict[str, float]
    cost: float
    rms_tracking_error_m: float | None
    collisions: int
    min_obstacle_clearance_m: float | None
    metrics: dict[str, Any] = field(repr=False, default_factory=dict)
    accuracy_pct: float | None = None
    """Over seeds: the accuracy statistic S of the objective (None for a single flight)."""
    runs: int = 1
    """Flights behind this evaluation (the number of seeds)."""


@dataclass(frozen=True)
class TuneResult:
    """Outcome of :func:`tune`: the start point, the best point and every evaluation in order."""

    start: Evaluation
    best: Evaluation
    evaluations: list[Evaluation]
    method: str
    message: str

    @property
    def improvement(self) -> float:
        """``start.cost - best.cost`` (>= 0)."""
        return self.start.cost - self.best.cost


def penalised_cost(metrics: Mapping[str, Any]) -> float:
    """J of the module docstring from a :func:`~formation_core.metrics.compute_metrics` dict."""
    rms = metrics.get("rms_tracking_error_m")
    cost = NO_TRACKING_COST if rms is None else float(rms)
    cost += COLLISION_PENALTY * int(metrics.get("collisions") or 0)
    clearance = metrics.get("min_obstacle_clearance_m")
    if clearance is not None:
        cost += CLEARANCE_PENALTY * max(0.0, -float(clearance))
    return cost


def parse_statistic(text: str) -> float | None:
    """``"mean"`` -> None, ``"p10"`` -> 10.0 (a percentile in [0, 100])."""
    if text == "mean":
        return None
    if text.startswith("p"):
        try:
            q = float(text[1:])
        except ValueError:
            q = math.nan
        if 0.0 <= q <= 100.0:
            return q
    raise FormationError(f"statistic: must be 'mean' or 'pQ' with 0 <= Q <= 100 (e.g. p10), got {text!r}")


def seeds_cost(metrics_list: Sequence[Mapping[str, Any]], statistic: str = "mean") -> tuple[float, float]:
    """(J over seeds of the module docstring, the accuracy statistic S) of the seeds' metrics dicts."""
    q = parse_statistic(statistic)
    accuracy = np.array([float(m.get("track_accuracy_pct") or 0.0) for m in metrics_list])
    if accuracy.size == 0:
        raise FormationError("seeds: need at least one flight")
    stat = float(np.mean(accuracy)) if q is None else float(np.percentile(accuracy, q))
    cost = 100.0 - stat
    for m in metrics_list:
        cost += COLLISION_PENALTY * int(m.get("collisions") or 0)
        clearance = m.get("min_obstacle_clearance_m")
        if clearance is not None:
            cost += CLEARANCE_PENALTY * max(0.0, -float(clearance))
    return cost, stat


def _with_gains(scenario: Any, gains: Mapping[str, float]) -> Any:
    new_gains = scenario.gains.with_overrides(dict(gains), where="tune")
    return dataclasses.replace(scenario, gains=new_gains)


def evaluate(
    scenario: Any,
    gains: Mapping[str, float],
    method: str = "proposed",
    *,
    variants: Sequence[Any] | None = None,
    statistic: str = "mean",
) -> Evaluation:
    """Fly ``scenario`` with the gains overridden by ``gains`` and score it (J above).

    With ``variants`` (scenarios, e.g. :func:`formation_core.sweep.variant` of several seeds),
    each variant is flown instead and scored together (J over seeds, ``statistic`` "mean" or
    "pQ"); ``rms_tracking_error_m`` is then their mean, ``collisions`` their sum and
    ``min_obstacle_clearance_m`` their least value.
    """
    from formation_core.simulator import simulate  # here: `formation --help` must not load the kernels

    if variants is None:
        record = simulate(_with_gains(scenario, gains), method)
        metrics = compute_metrics(record)
        return Evaluation(
            gains={k: float(v) for k, v in gains.items()},
            cost=penalised_cost(metrics),
            rms_tracking_error_m=metrics["rms_tracking_error_m"],
            collisions=int(metrics["collisions"]),
            min_obstacle_clearance_m=metrics["min_obstacle_clearance_m"],
            metrics=metrics,
        )
    flights = [compute_metrics(simulate(_with_gains(v, gains), method)) for v in variants]
    cost, stat = seeds_cost(flights, statistic)
    rms = [m["rms_tracking_error_m"] for m in flights if m["rms_tracking_error_m"] is not None]
    clearances = [m["min_obstacle_clearance_m"] for m in flights if m["min_obstacle_clearance_m"] is not None]
    return Evaluation(
        gains={k: float(v) for k, v in gains.items()},
        cost=cost,
        rms_tracking_error_m=float(np.mean(rms)) if rms else None,
        collisions=sum(int(m["collisions"]) for m in flights),
        min_obstacle_clearance_m=min(clearances) if clearances else None,
        metrics={"flights": flights},
        accuracy_pct=stat,
        runs=len(flights),
    )


def _check_bounds(names: Sequence[str], bounds: Mapping[str, tuple[float, float]]) -> np.ndarray:
    out = []
    for name in names:
        if name not in bounds:
            raise FormationError(f"bounds.{name}: missing")
        lo, hi = (float(b) for b in bounds[name])
        if not (0.0 < lo < hi and math.isfinite(hi)):
            raise FormationError(f"bounds.{name}: need 0 < low < high < inf, got ({lo!r}, {hi!r})")
        out.append((math.log(lo), math.log(hi)))
    return np.array(out)


def tune(
    scenario: Any,
    method: str = "proposed",
    *,
    maxiter: int = DEFAULT_MAXITER,
    max_evals: int = DEFAULT_MAX_EVALS,
    names: Sequence[str] = TUNED_GAINS,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    progress: Callable[[Evaluation, Evaluation], None] | None = None,
    seeds: Sequence[int] | None = None,
    vary: Sequence[str] | None = None,
    statistic: str = "mean",
) -> TuneResult:
    """Minimise J over the gains ``names`` of ``scenario`` (Algorithm 2, last step).

    Args:
        scenario: a loaded :class:`~formation_core.scenario.Scenario`; its gains are the start
            point (clipped into ``bounds``).
        method: "proposed" (the lambdas only act in the proposed law) or "affine".
        maxiter: Nelder-Mead iterations (scipy's ``maxiter``).
        max_evals: cap on simulated flights (scipy's ``maxfev``); the budget stops the
            search even when ``maxiter`` is not reached.
        bounds: ``{name: (low, high)}``, low > 0 (the search runs on log-gains);
            default :data:`DEFAULT_BOUNDS`.
        progress: called after every new evaluation with (this one, best so far).
        seeds: optimise over these variants of the scenario (:func:`formation_core.sweep.variant`
            with ``vary``, default all variations) instead of the scenario itself; every point
            flies every seed and J is the one over seeds (module docstring).
        statistic: over seeds, "mean" or "pQ" (the Q-th percentile, e.g. "p10") of the accuracy.

    Raises:
        FormationError: bad bounds, names, budget, seeds or statistic.
    """
    names = tuple(names)
    known = scenario.gains.names()
    for name in names:
        if name not in known:
            raise FormationError(f"names: unknown gain {name!r}")
    if int(maxiter) < 1 or int(max_evals) < 1:
        raise FormationError(f"maxiter / max_evals: must be >= 1, got {maxiter!r} / {max_evals!r}")
    log_bounds = _check_bounds(names, bounds if bounds is not None else DEFAULT_BOUNDS)
    variants = None
    parse_statistic(statistic)
    if seeds is not None:
        from formation_core.sweep import variant

        if len(seeds) == 0:
            raise FormationError("seeds: need at least one seed")
        variants = [variant(scenario, int(s), vary) for s in seeds]
    lo, hi = np.exp(log_bounds[:, 0]), np.exp(log_bounds[:, 1])
    start_gains = {n: float(min(max(getattr(scenario.gains, n), lo[k]), hi[k])) for k, n in enumerate(names)}
    x0 = np.clip(np.log([start_gains[n] for n in names]), log_bounds[:, 0], log_bounds[:, 1])

    cache: dict[tuple[float, ...], Evaluation] = {}
    order: list[Evaluation] = []

    def gains_of(x: np.ndarray) -> dict[str, float]:
        if np.array_equal(x, x0):
            return dict(start_gains)  # the scenario's gains exactly (clipped into the bounds)
        clipped = np.clip(x, log_bounds[:, 0], log_bounds[:, 1])
        # 6 significant digits: the flown gains are exactly the reported ones (no 7.999999999999998)
        return {n: float(f"{math.exp(v):.{GAIN_DIGITS}g}") for n, v in zip(names, clipped, strict=True)}

    def objective(x: np.ndarray) -> float:
        gains = gains_of(np.asarray(x, dtype=float))
        key = tuple(gains[n] for n in names)
        if key not in cache:
            ev = evaluate(scenario, gains, method, variants=variants, statistic=statistic)
            cache[key] = ev
            order.append(ev)
            if progress is not None:
                progress(ev, min(order, key=lambda e: e.cost))
        return cache[key].cost

    objective(x0)  # the start point is evaluated first: it is the reference of the result
    simplex = [x0]
    for k in range(len(names)):  # step up, or down when the start sits on the upper bound
        step = np.zeros(len(names))
        up = x0[k] + SIMPLEX_STEP <= log_bounds[k, 1]
        step[k] = SIMPLEX_STEP if up else -SIMPLEX_STEP
        simplex.append(np.clip(x0 + step, log_bounds[:, 0], log_bounds[:, 1]))
    message = "budget of one evaluation used by the start point"
    if int(max_evals) > 1:
        from scipy.optimize import minimize  # here, not at import (see evaluate)

        res = minimize(
            objective,
            x0,
            method="Nelder-Mead",
            bounds=[tuple(b) for b in log_bounds],
            options={
                "maxiter": int(maxiter),
                "maxfev": int(max_evals),
                "initial_simplex": np.array(simplex),
                "xatol": 1e-3,
                "fatol": 1e-6,
            },
        )
        message = str(res.message)
    start = order[0]
    best = min(order, key=lambda e: e.cost)
    return TuneResult(start=start, best=best, evaluations=list(order), method=method, message=message)


def controller_yaml(gains: Mapping[str, float], comment: str | None = None) -> str:
    """``controller: {lambda_ij: ..., lambda_io: ..., lambda_iv: ...}`` as YAML text (exact floats).

    Merge it into the scenario's ``controller:`` mapping (other gains stay as they are).
    """
    body = yaml.safe_dump(
        {"controller": {str(k): float(v) for k, v in gains.items()}}, default_flow_style=None, sort_keys=False
    )
    head = "".join(f"# {line}\n" for line in comment.splitlines()) if comment else ""
    return head + body
