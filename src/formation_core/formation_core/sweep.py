"""Sweeps over seeds: scenario variants, one flight -> one row, summary statistics.

One run's accuracy is a draw from its start, so results are reported as distributions over
*variants* of a scenario. Variant ``K`` of a scenario is the scenario with every registered
variation in ``vary`` applied with seed ``K`` (:func:`variant`); the variations live in one
registry, :data:`VARIATIONS`, so new ones are added in one place:

* ``start``: a ``random_box`` start gets ``initial.positions.random_box.seed = K``; an
  explicit start is jittered by a uniform draw in ``[-START_JITTER_M, +START_JITTER_M]`` m
  per coordinate (:data:`START_JITTER_M` = 2 m), redrawn until the scenario accepts it (no
  agent within ``agent_radius`` of an obstacle or ``2 agent_radius`` of another);
* ``velocity``: a seeded velocity spec (``speed``/``heading_range`` or ``mean``/``std``) gets
  ``initial.velocities.seed = K``; explicit velocities are jittered by a uniform draw in
  ``[-VELOCITY_JITTER_MPS, +VELOCITY_JITTER_MPS]`` m/s per component (1 m/s);
* ``turbulence``: a scenario with ``environment.turbulence`` gets ``turbulence.seed = K`` (its
  gusts are drawn anew: JSBSim's atmosphere seed, :mod:`formation_core.environment`);
* ``sensors``: a scenario with a ``sensors`` block gets ``sensors.seed = K`` (the navigation
  noise is drawn anew, :mod:`formation_core.sensors`). Both leave other scenarios alone.

The jitter draws come from ``numpy.random.default_rng([K, crc32(name), attempt])``: the same
``K`` always gives the same variant, and the variations draw independent streams.

A run flies one variant with one method (:func:`run_task`) and becomes one row
(:data:`ROW_KEYS`): the seed, the method, every key of ``metrics.json``
(:func:`formation_core.metrics.compute_metrics` plus ``scenario`` and ``agents``) and three
keys of its end state (:func:`final_tracking`):

* ``survivors``: agents not crashed at the last sample;
* ``final_max_tracking_error_m``: the largest ``|p_i - p_i*|`` over them at the last sample
  (None when every agent crashed);
* ``rejoined``: ``final_max_tracking_error_m <= tracking_tolerance`` (the paper's e_xmax, the
  same tolerance as ``track_accuracy_pct``): every surviving agent ends within the tracking
  tolerance of its place in the formation.

:func:`summarize` condenses the rows of each method into ``runs``, ``collision_free`` (runs
with ``collisions == 0``), ``all_rejoined`` (runs with ``rejoined``), the distribution of
``track_accuracy_pct`` (median, p10, min, mean, max; percentiles by numpy's linear
interpolation) and those of ``min_interagent_distance_m`` and ``min_obstacle_clearance_m``, and
the worst seeds (:func:`worst_rows`: collisions first, then runs that do not rejoin, then the
lowest accuracy).

A run flies the batch simulator (the plant ``ideal``, :data:`PLANTS`) or a :class:`Plant` the
caller injects: formation_core knows no flight dynamics model, so the ``formation`` CLI passes
e.g. the lockstep MAVLink chain through JSBSim (``mavlink_bridge.batch``) as a picklable
callable, and the plant's own metrics (``Plant.extra_keys``, read from the record's ``meta``)
become extra columns of the rows.

Runs go to local processes (:class:`LocalRunner`) or a Dask cluster (:class:`DaskRunner`);
both yield :class:`Outcome` objects as runs finish, so :class:`RunsWriter` appends each row to
``runs.csv`` the moment it is known (an interrupted sweep keeps its rows) and rewrites the file
sorted by (seed, method) when the sweep completes, so the same seeds give the same file
whichever runner flew them (``wall_time_s`` aside, which is measured).

Equations are those of "Affine Formation Maneuver Control for Multi-Agent Based on Optimal
Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import copy
import csv
import math
import multiprocessing
import os
import signal
import threading
import uuid
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formation_core.errors import FormationError, ScenarioError
from formation_core.metrics import METRIC_KEYS, compute_metrics
from formation_core.result import FlightRecord
from formation_core.scenario import Scenario, load_scenario

__all__ = [
    "DEFAULT_FIRST_SEED",
    "METHODS",
    "PLANTS",
    "ROW_KEYS",
    "START_JITTER_M",
    "VARIATIONS",
    "VELOCITY_JITTER_MPS",
    "DaskRunner",
    "LocalRunner",
    "Outcome",
    "Plant",
    "RunsWriter",
    "SweepError",
    "SweepJob",
    "SweepSummary",
    "Task",
    "Variation",
    "distribution",
    "final_tracking",
    "fly",
    "parse_methods",
    "parse_vary",
    "read_runs_csv",
    "register_variation",
    "row_of",
    "run_task",
    "summarize",
    "tasks_of",
    "variant",
    "variant_mapping",
    "warm_up",
    "worst_rows",
]

START_JITTER_M = 2.0
"""Half-width [m] of the uniform jitter of every coordinate of an explicit start."""
VELOCITY_JITTER_MPS = 1.0
"""Half-width [m/s] of the uniform jitter of every component of explicit initial velocities."""
MAX_JITTER_ATTEMPTS = 50
"""Jitter draws tried before a variant is given up (each one redrawn from its own stream)."""
DEFAULT_FIRST_SEED = 1000
"""First seed of a sweep by default (the every-seed work sweeps: 1000, 1001, ...)."""
METHODS = ("proposed", "affine")
WORST_COUNT = 3
"""Worst runs named per method in the summary."""

PLANTS: dict[str, dict[str, Any]] = {"ideal": {}}
"""Plants formation_core flies itself: name -> keyword arguments of :func:`formation_core.simulator.simulate`.

``ideal`` is the batch simulator's point mass (eqs. 16-18). Plants built above formation_core
(flight dynamics models behind the MAVLink bridge) are injected as a :class:`Plant` instead.
"""


@dataclass(frozen=True)
class Plant:
    """A plant injected by a caller above formation_core: what flies each variant.

    Attributes:
        name: the plant's name in the summary and the messages (e.g. ``jsbsim``).
        fly: ``fly(scenario, method) -> FlightRecord``. It travels to the workers with the job,
            so it must pickle: a module-level function or an instance of a module-level class
            (e.g. ``mavlink_bridge.batch.BatchFlight``), importable on every worker.
        extra_keys: keys of the record's ``meta`` copied into each row as extra columns (None
            when a record lacks one), after the metrics and before ``wall_time_s``.
        options: the command-line options that select this plant (``--plant jsbsim --aircraft
            c172x``), for the rerun command a sweep prints.
    """

    name: str
    fly: Callable[[Scenario, str], FlightRecord]
    extra_keys: tuple[str, ...] = ()
    options: str = ""

    def __post_init__(self) -> None:
        if not self.name or self.name in PLANTS:
            known = ", ".join(PLANTS)
            raise ValueError(f"Plant.name: must be a new nonempty name (not one of {known}), got {self.name!r}")
        clash = [k for k in self.extra_keys if k in ROW_KEYS]
        if clash:
            raise ValueError(f"Plant.extra_keys: {', '.join(clash)} is a column already")


class SweepError(FormationError):
    """Bad sweep input (seeds, variations, jobs, scheduler, output); the message names the option."""


# =========================================================================== variations


@dataclass(frozen=True)
class Variation:
    """One registered way a seed changes a scenario.

    ``apply(mapping, seed, rng)`` edits the validated scenario mapping (``Scenario.raw``, a deep
    copy) in place; ``rng`` is the variation's own generator for this seed and attempt. It
    returns True when it drew random numbers that the scenario may reject: a
    :class:`ScenarioError` on a field starting with one of ``retry_fields`` then means "draw
    again" (up to :data:`MAX_JITTER_ATTEMPTS` times).
    """

    name: str
    help: str
    apply: Callable[[dict[str, Any], int, np.random.Generator], bool]
    retry_fields: tuple[str, ...] = ()


VARIATIONS: dict[str, Variation] = {}
"""The registry of variations by name, in registration order (the default ``vary``)."""


def register_variation(variation: Variation) -> Variation:
    """Add ``variation`` to :data:`VARIATIONS` (names are unique)."""
    if variation.name in VARIATIONS:
        raise ValueError(f"variation {variation.name!r} is registered already")
    VARIATIONS[variation.name] = variation
    return variation


def _vary_start(mapping: dict[str, Any], seed: int, rng: np.random.Generator) -> bool:
    initial = mapping["initial"]
    positions = initial["positions"]
    if isinstance(positions, Mapping) and "random_box" in positions:
        positions["random_box"]["seed"] = int(seed)
        return False
    p = np.asarray(positions, dtype=float)
    initial["positions"] = (p + rng.uniform(-START_JITTER_M, START_JITTER_M, size=p.shape)).tolist()
    return True


def _vary_velocity(mapping: dict[str, Any], seed: int, rng: np.random.Generator) -> bool:
    initial = mapping["initial"]
    velocities = initial.get("velocities")
    if isinstance(velocities, Mapping):
        velocities["seed"] = int(seed)
        return False
    v = np.asarray(velocities, dtype=float)
    initial["velocities"] = (v + rng.uniform(-VELOCITY_JITTER_MPS, VELOCITY_JITTER_MPS, size=v.shape)).tolist()
    return False


register_variation(
    Variation(
        "start",
        f"random_box seed = K; an explicit start jittered by U(-{START_JITTER_M:g}, {START_JITTER_M:g}) m per axis",
        _vary_start,
        retry_fields=("initial.positions",),
    )
)
register_variation(
    Variation(
        "velocity",
        f"velocity seed = K; explicit velocities jittered by U(-{VELOCITY_JITTER_MPS:g}, {VELOCITY_JITTER_MPS:g}) m/s",
        _vary_velocity,
    )
)


def _vary_turbulence(mapping: dict[str, Any], seed: int, rng: np.random.Generator) -> bool:
    environment = mapping.get("environment")
    if isinstance(environment, Mapping) and isinstance(environment.get("turbulence"), Mapping):
        environment["turbulence"]["seed"] = int(seed)
    return False


def _vary_sensors(mapping: dict[str, Any], seed: int, rng: np.random.Generator) -> bool:
    if isinstance(mapping.get("sensors"), Mapping):
        mapping["sensors"]["seed"] = int(seed)
    return False


register_variation(
    Variation("turbulence", "environment.turbulence.seed = K (scenarios with turbulence)", _vary_turbulence)
)
register_variation(Variation("sensors", "sensors.seed = K (scenarios with a sensors block)", _vary_sensors))


def parse_vary(text: str | Sequence[str] | None) -> tuple[str, ...]:
    """``"start,velocity"`` (or a sequence of names) -> a tuple of registered names; None: all of them.

    Raises:
        SweepError: an unknown or repeated name, or an empty list.
    """
    if text is None:
        return tuple(VARIATIONS)
    names = [s.strip() for s in text.split(",")] if isinstance(text, str) else [str(s).strip() for s in text]
    names = [n for n in names if n]
    if not names:
        raise SweepError(f"--vary: empty; choose from {', '.join(VARIATIONS)}")
    for name in names:
        if name not in VARIATIONS:
            raise SweepError(f"--vary: unknown variation {name!r}; known: {', '.join(VARIATIONS)}")
    if len(set(names)) != len(names):
        raise SweepError(f"--vary: a variation is listed twice in {','.join(names)}")
    return tuple(names)


def parse_methods(text: str) -> tuple[str, ...]:
    """``proposed``, ``affine`` or ``both`` (= proposed, affine)."""
    if text == "both":
        return METHODS
    if text not in METHODS:
        raise SweepError(f"--method: must be one of proposed, affine, both; got {text!r}")
    return (text,)


def _rng(seed: int, name: str, attempt: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), zlib.crc32(name.encode("utf-8")), int(attempt)])


def _base_mapping(base: Scenario | Mapping[str, Any]) -> dict[str, Any]:
    return copy.deepcopy(dict(base.raw if isinstance(base, Scenario) else base))


def variant_mapping(base: Scenario | Mapping[str, Any], seed: int, vary: Sequence[str] | None = None) -> dict[str, Any]:
    """The scenario mapping of variant ``seed`` (:data:`VARIATIONS` ``vary`` applied), validated.

    ``base`` is a loaded :class:`~formation_core.scenario.Scenario` or its ``raw`` mapping. The
    result loads with :func:`~formation_core.scenario.load_scenario` and dumps to YAML as it is
    (``yaml.safe_dump``): a file a user can fly with ``formation simulate``.

    Raises:
        SweepError: a negative seed, or no accepted jitter draw in :data:`MAX_JITTER_ATTEMPTS`.
    """
    return variant(base, seed, vary).raw


def variant(base: Scenario | Mapping[str, Any], seed: int, vary: Sequence[str] | None = None) -> Scenario:
    """Variant ``seed`` of ``base`` as a loaded Scenario (see :func:`variant_mapping`)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise SweepError(f"seed: must be an integer >= 0, got {seed!r}")
    names = parse_vary(vary)
    base_mapping = _base_mapping(base)
    source = base.source if isinstance(base, Scenario) else None
    note = f"[variant seed {int(seed)}, vary {','.join(names)}]"
    for attempt in range(MAX_JITTER_ATTEMPTS):
        trial = copy.deepcopy(base_mapping)
        retry_fields: list[str] = []
        for name in names:
            var = VARIATIONS[name]
            if var.apply(trial, int(seed), _rng(seed, name, attempt)):
                retry_fields += var.retry_fields
        trial["description"] = f"{trial.get('description', '')} {note}".strip()
        try:
            scenario = load_scenario(trial)
        except ScenarioError as exc:
            if any(exc.field.startswith(prefix) for prefix in retry_fields):
                continue  # this jitter draw was rejected: draw again
            raise
        return scenario if source is None else _with_source(scenario, source)
    raise SweepError(
        f"seed {seed}: no jitter draw of {','.join(names)} was a valid start in {MAX_JITTER_ATTEMPTS} attempts "
        f"(explicit start too crowded for a jitter of {START_JITTER_M:g} m?)"
    )


def _with_source(scenario: Scenario, source: str) -> Scenario:
    from dataclasses import replace

    return replace(scenario, source=source)


# =========================================================================== one run


ROW_KEYS: tuple[str, ...] = (
    "seed",
    "method",
    "scenario",
    "agents",
    *(k for k in METRIC_KEYS if k != "wall_time_s"),
    "survivors",
    "final_max_tracking_error_m",
    "rejoined",
    "wall_time_s",
)
"""Columns of ``runs.csv``, in order (``wall_time_s``, the only measured one, last)."""

_INT_KEYS = frozenset({"seed", "agents", "collisions", "steps", "survivors"})
_BOOL_KEYS = frozenset({"rejoined"})
_STR_KEYS = frozenset({"method", "scenario"})


def final_tracking(record: FlightRecord) -> tuple[int, float | None]:
    """(agents not crashed at the last sample, their largest ``|p_i - p_i*|`` there [m] or None)."""
    alive = ~np.asarray(record.crashed[-1], dtype=bool)
    survivors = int(np.count_nonzero(alive))
    if survivors == 0:
        return 0, None
    err = np.linalg.norm(np.asarray(record.p[-1]) - np.asarray(record.p_star[-1]), axis=-1)[alive]
    return survivors, float(np.max(err))


@dataclass(frozen=True)
class SweepJob:
    """What every run of a sweep shares: the base scenario mapping, the variations and the plant.

    ``plant`` names it; ``model`` is the injected :class:`Plant` (None: ``plant`` is one of
    :data:`PLANTS`, flown by the batch simulator).
    """

    base: dict[str, Any]
    vary: tuple[str, ...]
    plant: str = "ideal"
    model: Plant | None = None

    @classmethod
    def of(
        cls, base: Scenario | Mapping[str, Any], vary: Sequence[str] | None = None, plant: str | Plant = "ideal"
    ) -> SweepJob:
        """A checked job (names validated, the base mapping copied); ``plant``: a name of
        :data:`PLANTS` or an injected :class:`Plant`."""
        if isinstance(plant, Plant):
            return cls(base=_base_mapping(base), vary=parse_vary(vary), plant=plant.name, model=plant)
        if plant not in PLANTS:
            raise SweepError(f"--plant: unknown plant {plant!r}; known: {', '.join(PLANTS)}")
        return cls(base=_base_mapping(base), vary=parse_vary(vary), plant=plant)

    @property
    def extra_keys(self) -> tuple[str, ...]:
        """The plant's extra row columns (:attr:`Plant.extra_keys`; none for :data:`PLANTS`)."""
        return () if self.model is None else tuple(self.model.extra_keys)

    @property
    def columns(self) -> tuple[str, ...]:
        """The columns of this job's rows: :data:`ROW_KEYS` with the plant's extra keys before ``wall_time_s``."""
        return (*ROW_KEYS[:-1], *self.extra_keys, ROW_KEYS[-1])


@dataclass(frozen=True, order=True)
class Task:
    """One run: variant ``seed`` flown with ``method``."""

    seed: int
    method: str


def tasks_of(seeds: Iterable[int], methods: Sequence[str]) -> list[Task]:
    """Every (seed, method) pair, seed-major."""
    return [Task(int(s), m) for s in seeds for m in methods]


def _fly_plant(job: SweepJob, scenario: Scenario, method: str) -> FlightRecord:
    if job.model is not None:
        return job.model.fly(scenario, method)
    from formation_core.simulator import simulate

    return simulate(scenario, method=method, **PLANTS[job.plant])


def fly(job: SweepJob, task: Task) -> tuple[Scenario, FlightRecord]:
    """The variant of ``task`` and its flight (the batch simulator, or the job's injected plant)."""
    scenario = variant(job.base, task.seed, job.vary)
    return scenario, _fly_plant(job, scenario, task.method)


def row_of(task: Task, scenario: Scenario, record: FlightRecord, extra_keys: Sequence[str] = ()) -> dict[str, Any]:
    """The ``runs.csv`` row of one flight: :data:`ROW_KEYS`, with ``extra_keys`` of the record's
    ``meta`` (a plant's own metrics, :attr:`Plant.extra_keys`) before ``wall_time_s``."""
    metrics = compute_metrics(record)
    survivors, final_err = final_tracking(record)
    row: dict[str, Any] = {
        "seed": task.seed,
        "method": task.method,
        "scenario": scenario.name,
        "agents": int(record.num_agents),
        **metrics,
        "survivors": survivors,
        "final_max_tracking_error_m": final_err,
        "rejoined": final_err is not None and final_err <= float(record.tracking_tolerance),
    }
    for key in extra_keys:
        value = record.meta.get(key)
        row[key] = value.item() if isinstance(value, np.generic) else value
    return {k: row[k] for k in (*ROW_KEYS[:-1], *extra_keys, ROW_KEYS[-1])}


def run_task(job: SweepJob, task: Task) -> dict[str, Any]:
    """Fly ``task`` and return its row (the function a runner's workers execute)."""
    scenario, record = fly(job, task)
    return row_of(task, scenario, record, job.extra_keys)


def warm_up(job: SweepJob) -> None:
    """Load the compiled kernels (numba's cache, or compile them) with a one-step flight of the base.

    Run in the parent before local workers fork, the loaded code is inherited: every worker
    starts warm, and a stale cache is compiled once, not once per worker. The SDP solver of the
    re-planning after a collision (cvxpy, imported lazily by formation_core.affine, about 1.5 s)
    is imported here too, so a run's ``wall_time_s`` does not include it. An injected plant
    flies the same one-step flight (its start-up errors, e.g. an aircraft that does not trim,
    surface here, before any worker starts).
    """
    import importlib.util

    if importlib.util.find_spec("cvxpy") is not None:
        import cvxpy  # noqa: F401

    base = load_scenario(job.base)
    short = base.with_changes(duration=float(base.dt))
    _fly_plant(job, short, METHODS[0])


# =========================================================================== runners


@dataclass(frozen=True)
class Outcome:
    """A finished run: its row, or why there is none (``error``: a lost worker or the run raised)."""

    task: Task
    row: dict[str, Any] | None = None
    error: str | None = None


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


_WORKER: dict[str, Any] = {}


def _init_local_worker(job: SweepJob, func: Callable[[SweepJob, Task], dict[str, Any]]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the workers; no traceback per worker
    _WORKER["job"], _WORKER["func"] = job, func


def _local_task(task: Task) -> dict[str, Any]:
    return _WORKER["func"](_WORKER["job"], task)


#: Runs submitted to the pool per worker at a time (the rest wait in the runner, not in futures).
IN_FLIGHT_PER_WORKER = 2
#: [s] the runner looks at its stop request at least this often.
STOP_POLL_S = 0.2


class LocalRunner:
    """Runs on ``jobs`` local processes (``jobs == 1``: in this process, one after the other).

    Workers are forked where the platform allows it, after :func:`warm_up` in the parent, so
    the compiled kernels are loaded once. Use as a context manager: leaving it with an exception
    (Ctrl-C) cancels the queued runs and terminates the workers.
    """

    def __init__(self, job: SweepJob, jobs: int, func: Callable[[SweepJob, Task], dict[str, Any]] = run_task) -> None:
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise SweepError(f"--jobs: must be an integer >= 1, got {jobs!r}")
        self.job, self.jobs, self.func = job, jobs, func
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> LocalRunner:
        warm_up(self.job)
        if self.jobs > 1:
            methods = multiprocessing.get_all_start_methods()
            ctx = multiprocessing.get_context("fork") if "fork" in methods else None
            self._pool = ProcessPoolExecutor(
                self.jobs, mp_context=ctx, initializer=_init_local_worker, initargs=(self.job, self.func)
            )
            # start every worker now (one call each), before the caller starts threads (a progress bar)
            for started in [self._pool.submit(int) for _ in range(self.jobs)]:
                started.result()
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close(terminate=exc_type is not None)

    def close(self, terminate: bool = False) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if not terminate:
            pool.shutdown(wait=True)
            return
        # ProcessPoolExecutor has no public way to stop a running call: terminate its processes
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in processes:  # running flights are not waited for
            if proc.is_alive():
                proc.terminate()
        for proc in processes:
            proc.join(timeout=5.0)

    def outcomes(self, tasks: Sequence[Task], stop: threading.Event | None = None) -> Iterator[Outcome]:
        """Outcomes in completion order (task order for ``jobs == 1``).

        With workers, at most :data:`IN_FLIGHT_PER_WORKER` runs per worker are submitted at a
        time, and ``stop`` (set by the caller's SIGINT handler) raises KeyboardInterrupt here,
        between waits: a KeyboardInterrupt raised inside ``concurrent.futures.wait`` leaves the
        futures' locks it was acquiring held, and cancelling them then deadlocks (a 5000-run
        sweep hung in one suite run)."""
        if self._pool is None:
            for task in tasks:
                try:
                    yield Outcome(task, row=self.func(self.job, task))
                except (ValueError, RuntimeError) as exc:
                    # the flight itself failed (a non-finite state; an injected plant's aircraft that does not
                    # trim at this variant's start): reported lost, as a worker process's exception is
                    yield Outcome(task, error=_describe(exc))
            return
        queued = iter(tasks)
        pending: dict[Future, Task] = {}

        def submit_more() -> None:
            while len(pending) < IN_FLIGHT_PER_WORKER * self.jobs:
                task = next(queued, None)
                if task is None:
                    return
                pending[self._pool.submit(_local_task, task)] = task

        submit_more()
        while pending:
            done, _ = wait(list(pending), timeout=STOP_POLL_S, return_when=FIRST_COMPLETED)
            if stop is not None and stop.is_set():
                raise KeyboardInterrupt
            for fut in sorted(done, key=lambda f: pending[f]):
                task = pending.pop(fut)
                exc = fut.exception()
                yield Outcome(task, row=fut.result()) if exc is None else Outcome(task, error=_describe(exc))
            submit_more()


class DaskRunner:
    """Runs on a Dask distributed cluster (``client.map`` and ``as_completed``).

    Every worker must import this ``formation_core`` (same code and environment). A run whose
    worker is lost is rescheduled by the scheduler on another worker; one that keeps losing
    workers (more than ``distributed.scheduler.allowed-failures``, default 3) or raises
    ``retries + 1`` times is reported as an :class:`Outcome` with ``error`` and the sweep goes
    on; so are the runs left when the cluster has had no worker for ``no_worker_timeout`` s.
    """

    def __init__(
        self,
        address: str,
        job: SweepJob,
        *,
        timeout: float = 10.0,
        retries: int = 2,
        no_worker_timeout: float = 60.0,
        poll_s: float = 1.0,
        func: Callable[[SweepJob, Task], dict[str, Any]] = run_task,
    ) -> None:
        import logging

        from distributed import Client

        if not isinstance(address, str) or "://" not in address:
            raise SweepError(f"--scheduler: expected an address like tcp://HOST:8786, got {address!r}")
        logging.getLogger("distributed").setLevel(logging.ERROR)  # its connection retries are our error message
        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(
                f"--scheduler: no Dask scheduler answered at {address} within {timeout:g} s ({_describe(exc)})"
            ) from None
        self.job, self.retries, self.func = job, retries, func
        self.no_worker_timeout, self.poll_s = float(no_worker_timeout), float(poll_s)
        self._futures: list[Any] = []

    def __enter__(self) -> DaskRunner:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close()

    def close(self) -> None:
        if self._futures:
            self.client.cancel(self._futures, force=True)
            self._futures = []
        self.client.close()

    def outcomes(self, tasks: Sequence[Task]) -> Iterator[Outcome]:
        """Outcomes in completion order.

        When the cluster has had no worker for ``no_worker_timeout`` seconds, the runs not
        finished are reported lost ("no worker") instead of waiting for ever.
        """
        import time

        from distributed import as_completed

        token = uuid.uuid4().hex[:8]
        keys = [f"formation-sweep-{token}-{t.seed}-{t.method}" for t in tasks]
        # the job goes into every task (a few kB), not scattered: scattered data dies with its workers
        futures = self.client.map(self.func, [self.job] * len(tasks), list(tasks), key=keys, retries=self.retries)
        self._futures = list(futures)
        pending = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        ready = as_completed(futures, loop=self.client.loop)
        checked = workerless_since = None
        while pending:
            batch = ready.next_batch(block=False)
            for fut in sorted(batch, key=lambda f: pending[f.key]):
                task = pending.pop(fut.key)
                if fut.status == "finished":
                    outcome = Outcome(task, row=fut.result())
                elif fut.status == "error":
                    outcome = Outcome(task, error=_describe(fut.exception()))
                else:
                    outcome = Outcome(task, error=f"run {fut.status}")
                fut.release()
                yield outcome
            if batch or not pending:
                continue
            now = time.monotonic()
            if checked is None or now - checked >= self.poll_s:  # a cluster with no worker: give up in time
                checked = now
                if self.client.nthreads():
                    workerless_since = None
                elif workerless_since is None:
                    workerless_since = now
                elif now - workerless_since >= self.no_worker_timeout:
                    for task in sorted(pending.values()):
                        yield Outcome(task, error=f"no worker in the cluster for {self.no_worker_timeout:g} s")
                    break
            time.sleep(0.02)
        self._futures = []


# =========================================================================== rows on disk


def _cell(key: str, value: Any) -> str:
    if value is None:
        return ""
    if key in _BOOL_KEYS:
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _parse_cell(key: str, text: str) -> Any:
    if text == "":
        return None
    if key in _BOOL_KEYS:
        return text == "true"
    if key in _INT_KEYS:
        return int(text)
    if key in _STR_KEYS:
        return text
    try:
        return float(text)
    except ValueError:  # a plant's own non-numeric column (Plant.extra_keys)
        return text


class RunsWriter:
    """``runs.csv``: each row appended (and flushed) as it comes; :meth:`finish` rewrites it sorted.

    ``columns``: the header (:data:`ROW_KEYS`, or a job's :attr:`SweepJob.columns`). Opening it
    checks that ``path`` can be written (:class:`SweepError` naming ``--out``).
    """

    def __init__(self, path: str | os.PathLike[str], columns: Sequence[str] = ROW_KEYS) -> None:
        self.path = os.fspath(path)
        self.columns = tuple(columns)
        self.rows: list[dict[str, Any]] = []
        try:
            self._handle = open(self.path, "w", encoding="utf-8", newline="")  # noqa: SIM115 - closed in finish/close
        except OSError as exc:
            raise SweepError(f"--out: cannot write {self.path}: {exc.strerror or exc}") from None
        self._csv = csv.writer(self._handle)
        self._csv.writerow(self.columns)
        self._handle.flush()

    def append(self, row: Mapping[str, Any]) -> None:
        self.rows.append(dict(row))
        self._csv.writerow([_cell(k, row.get(k)) for k in self.columns])
        self._handle.flush()

    def close(self) -> None:
        if not self._handle.closed:
            self._handle.close()

    def finish(self) -> list[dict[str, Any]]:
        """Rewrite the file sorted by (seed, method order); returns the sorted rows."""
        self.close()
        order = {m: k for k, m in enumerate(METHODS)}
        self.rows.sort(key=lambda r: (r["seed"], order.get(r["method"], len(order)), r["method"]))
        tmp = self.path + ".tmp"
        with open(tmp, "w", encoding="utf-8", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(self.columns)
            for row in self.rows:
                writer.writerow([_cell(k, row.get(k)) for k in self.columns])
        os.replace(tmp, self.path)
        return self.rows


def read_runs_csv(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a ``runs.csv``, typed back (ints, floats, bools, None for empty cells; a plant's
    extra columns as floats, or the text when it is not a number)."""
    with open(path, encoding="utf-8", newline="") as handle:
        return [{k: _parse_cell(k, v) for k, v in row.items()} for row in csv.DictReader(handle)]


# =========================================================================== statistics


def distribution(values: Iterable[float | None]) -> dict[str, float] | None:
    """{median, p10, min, mean, max} of the values that are not None (None when there are none)."""
    data = np.array([float(v) for v in values if v is not None and math.isfinite(float(v))], dtype=float)
    if data.size == 0:
        return None
    return {
        "median": float(np.median(data)),
        "p10": float(np.percentile(data, 10.0)),
        "min": float(np.min(data)),
        "mean": float(np.mean(data)),
        "max": float(np.max(data)),
    }


def _badness(row: Mapping[str, Any]) -> tuple[bool, bool, float]:
    return (int(row["collisions"]) == 0, bool(row["rejoined"]), float(row["track_accuracy_pct"]))


def worst_rows(rows: Iterable[Mapping[str, Any]], count: int = WORST_COUNT) -> list[dict[str, Any]]:
    """The ``count`` worst rows: with collisions first, then not rejoined, then by lowest accuracy."""
    return [dict(r) for r in sorted(rows, key=lambda r: (*_badness(r), r["seed"]))[:count]]


@dataclass
class SweepSummary:
    """``summary.json`` of a sweep (:meth:`as_dict`)."""

    scenario: str
    seeds: list[int]
    vary: tuple[str, ...]
    plant: str
    methods: dict[str, dict[str, Any]] = field(default_factory=dict)
    lost: list[dict[str, Any]] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "seeds": {"first": min(self.seeds), "last": max(self.seeds), "count": len(self.seeds)}
            if self.seeds
            else {"count": 0},
            "vary": list(self.vary),
            "plant": self.plant,
            "methods": self.methods,
            "lost": self.lost,
        }


def summarize(
    rows: Sequence[Mapping[str, Any]],
    methods: Sequence[str],
    *,
    scenario: str = "",
    seeds: Sequence[int] = (),
    vary: Sequence[str] = (),
    plant: str = "ideal",
    lost: Sequence[Outcome] = (),
) -> SweepSummary:
    """Per method: runs, collision_free, all_rejoined, the distributions and the worst seeds."""
    out = SweepSummary(scenario=scenario, seeds=[int(s) for s in seeds], vary=tuple(vary), plant=plant)
    for method in methods:
        mine = [r for r in rows if r["method"] == method]
        out.methods[method] = {
            "runs": len(mine),
            "collision_free": sum(1 for r in mine if int(r["collisions"]) == 0),
            "all_rejoined": sum(1 for r in mine if r["rejoined"]),
            "accuracy_pct": distribution(r["track_accuracy_pct"] for r in mine),
            "min_interagent_distance_m": distribution(r["min_interagent_distance_m"] for r in mine),
            "min_obstacle_clearance_m": distribution(r["min_obstacle_clearance_m"] for r in mine),
            "worst": [
                {
                    "seed": r["seed"],
                    "track_accuracy_pct": r["track_accuracy_pct"],
                    "collisions": r["collisions"],
                    "rejoined": r["rejoined"],
                }
                for r in worst_rows(mine)
            ],
        }
    out.lost = [
        {"seed": o.task.seed, "method": o.task.method, "error": o.error} for o in sorted(lost, key=lambda o: o.task)
    ]
    return out
