"""Scenario files: load, validate and convert to numpy (schema in ``docs/scenarios.md``).

``load_scenario`` accepts a YAML path or an already-parsed mapping and returns
a frozen :class:`Scenario` whose arrays are ready for the simulator, with
0-based agent indices (files use 1-based ids, as the paper does).  Every
problem is reported as a :class:`~formation_core.errors.ScenarioError` whose
``field`` is the dotted path of the culprit (``"formation.edges[3]"``,
``"initial.positions.random_box.min"``); unknown keys get a "did you mean"
suggestion.  The stress matrix is *not* computed here: callers run
``formation_core.affine.check_formation`` on ``nominal``/``edges``/``leaders``.
"""

from __future__ import annotations

import copy
import importlib
import inspect
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from formation_core.environment import MAX_WIND, SEVERITIES, TURBULENCE_MODELS, Environment, Gust, Turbulence
from formation_core.errors import ScenarioError
from formation_core.gains import ControllerGains
from formation_core.obstacles import Obstacle, ObstacleField, obstacle_from_spec
from formation_core.pairs import close_pairs
from formation_core.safe_end import KINDS as SAFE_END_KINDS
from formation_core.safe_end import TURNS as SAFE_END_TURNS
from formation_core.safe_end import SafeEnd
from formation_core.sensors import (
    MAX_ACCEL_SIGMA,
    MAX_LATENCY,
    MAX_POSITION_SIGMA,
    MAX_VELOCITY_SIGMA,
    MIN_RATE,
    SensorSpec,
)
from formation_core.validation import (
    boolean,
    check_keys,
    choice,
    describe,
    integer,
    mapping,
    number,
    read_yaml,
    reject_huge_integers,
    rows,
    sequence,
    string,
    suggest,
    vector,
)

__all__ = ["MAX_STEPS", "Scenario", "load_scenario", "scenario_to_mapping"]

MAX_STEPS = 10**7
"""Largest number of integration steps ``duration / dt`` a scenario may ask for."""

DEFAULT_DT = 0.1
DEFAULT_LIMITS = {"v_min": 15.0, "v_max": 80.0, "u_max": 20.0}
DEFAULT_AGENT_RADIUS = 1.0
DEFAULT_TRACKING_TOLERANCE = 10.0
METHODS = ("proposed", "affine")

PRESETS = {"phase1": "phase1_keyframes"}

_TOP_KEYS = (
    "name",
    "description",
    "dt",
    "duration",
    "formation",
    "initial",
    "maneuver",
    "obstacles",
    "limits",
    "agent_radius",
    "tracking_tolerance",
    "controller",
    "virtual_leader",
    "method_default",
    "environment",
    "sensors",
    "safe_end",
)
_REQUIRED_TOP = ("name", "duration", "formation", "initial", "maneuver")
_SAMPLE_BATCH = 256
_MAX_TRIES_PER_AGENT = 10_000


# =========================================================================== dataclass


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario (numpy arrays, 0-based agent indices).

    Attributes:
        name, description: free text.
        dt: integration step [s]; duration: simulated time [s];
            steps: ``duration / dt`` (an integer).
        nominal: (N, d) nominal configuration r [m].
        edges: 0-based undirected edges ``(i, j)`` with ``i < j``, file order.
        leaders: 0-based leader indices, file order.
        p0, v0: (N, d) initial positions [m] and velocities [m/s].
        keyframes: ``formation_core.maneuver.Keyframe`` objects when that
            module exists, else dicts ``{"t": float, "A": (d, d), "b": (d,)}``.
        obstacles: obstacle objects (``formation_core.obstacles``).
        v_min, v_max [m/s], u_max [m/s^2]: actuator limits.
        u_along: (brake, accelerate) limits of the acceleration along the velocity [m/s^2]
            (a fixed-wing's thrust and drag), or None: only the norm bound u_max.
        agent_radius: collision radius of one agent [m].
        tracking_tolerance: e_xmax of the paper [m].
        gains: controller gains with the file's overrides applied.
        virtual_leader: whether the proposed method uses the virtual leader.
        method_default: ``"proposed"`` or ``"affine"``.
        environment: wind, gusts and turbulence (``formation_core.environment``), None
            for still air (no ``environment:`` block).
        sensors: the navigation sensor model (``formation_core.sensors``), None for
            perfect knowledge of the state (no ``sensors:`` block).
        safe_end: what the agents fly once no virtual-leader replica is left and the
            dead-reckoning bound has passed (``formation_core.safe_end``; default straight
            and level).
        source: the file it was read from (None for a mapping).
        raw: the validated mapping with every default filled in; feeding it
            back to :func:`load_scenario` reproduces this scenario exactly.
    """

    name: str
    dt: float
    duration: float
    steps: int
    nominal: np.ndarray
    edges: list[tuple[int, int]]
    leaders: list[int]
    p0: np.ndarray
    v0: np.ndarray
    keyframes: list[Any]
    obstacles: list[Obstacle]
    v_min: float
    v_max: float
    u_max: float
    agent_radius: float
    tracking_tolerance: float
    gains: ControllerGains
    description: str = ""
    u_along: tuple[float, float] | None = None
    virtual_leader: bool = True
    method_default: str = "proposed"
    environment: Environment | None = None
    sensors: SensorSpec | None = None
    safe_end: SafeEnd = field(default_factory=SafeEnd)
    source: str | None = None
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def num_agents(self) -> int:
        return int(self.nominal.shape[0])

    @property
    def dim(self) -> int:
        return int(self.nominal.shape[1])

    @property
    def followers(self) -> list[int]:
        """0-based indices of the agents that are not leaders."""
        lead = set(self.leaders)
        return [i for i in range(self.num_agents) if i not in lead]

    def obstacle_field(self) -> ObstacleField:
        return ObstacleField(self.obstacles)

    def with_changes(self, **changes: Any) -> Scenario:
        """Copy with some fields replaced, re-validated as a whole.

        Values are given in code form (arrays, 0-based indices, obstacle
        objects, ControllerGains).  ``steps`` follows ``duration``/``dt``;
        ``raw`` is regenerated (explicit positions and keyframes).

        Raises:
            ScenarioError: unknown field, a derived field, or an invalid result
                (the field path is the file path, e.g. ``initial.positions[2]``).
        """
        names = [f.name for f in fields(self)]
        for key in changes:
            if key in ("steps", "raw"):
                raise ScenarioError(key, "is derived; change duration/dt or the other fields instead")
            if key not in names:
                raise ScenarioError(key, f"unknown Scenario field{suggest(key, names)}")
        candidate = replace(self, **changes)
        rebuilt = load_scenario(scenario_to_mapping(candidate))
        return replace(rebuilt, source=candidate.source)


def _seed(m: Mapping[str, Any], where: str) -> int:
    return integer(m.get("seed", 0), f"{where}.seed", ge=0)


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=float)
    arr.setflags(write=False)
    return arr


# =========================================================================== sections


def _parse_time(data: Mapping[str, Any]) -> tuple[float, float, int]:
    dt = number(data.get("dt", DEFAULT_DT), "dt", gt=0.0)
    duration = number(data["duration"], "duration", gt=0.0)
    ratio = duration / dt
    if not math.isfinite(ratio):  # e.g. dt = 5e-324: round() would overflow
        raise ScenarioError("duration", f"duration / dt = {ratio:g} steps exceeds the limit of {MAX_STEPS}")
    steps = round(ratio)
    if abs(ratio - steps) > 1e-6 * max(1.0, ratio):
        raise ScenarioError("duration", f"must be a whole number of dt = {dt:g} s steps, got {ratio:.6g} steps")
    if steps < 1:
        raise ScenarioError("duration", f"must be at least one step dt = {dt:g} s, got {duration:g}")
    if steps > MAX_STEPS:
        raise ScenarioError("duration", f"duration / dt = {steps} steps exceeds the limit of {MAX_STEPS}")
    return dt, duration, int(steps)


def _parse_limits(data: Mapping[str, Any]) -> dict[str, Any]:
    limits = mapping(data.get("limits", {}), "limits")
    check_keys(limits, "limits", (*DEFAULT_LIMITS, "u_along"))
    out: dict[str, Any] = {
        key: number(limits.get(key, default), f"limits.{key}", gt=0.0) for key, default in DEFAULT_LIMITS.items()
    }
    if "u_along" in limits:
        along = limits["u_along"]
        if not isinstance(along, (list, tuple)) or len(along) != 2:
            raise ScenarioError("limits.u_along", f"must be [brake, accelerate] (two numbers, m/s^2), got {along!r}")
        lo = number(along[0], "limits.u_along[0]")
        hi = number(along[1], "limits.u_along[1]")
        if not -out["u_max"] <= lo <= 0.0 <= hi <= out["u_max"] or lo == hi:
            raise ScenarioError(
                "limits.u_along",
                f"must satisfy -u_max <= brake <= 0 <= accelerate <= u_max (u_max = {out['u_max']:g}), "
                f"not both 0; got [{lo:g}, {hi:g}]",
            )
        out["u_along"] = [lo, hi]
    if out["v_min"] > out["v_max"]:
        raise ScenarioError("limits.v_min", f"must be <= limits.v_max = {out['v_max']:g}, got {out['v_min']:g}")
    return out


def _agent_id(value: Any, where: str, n: int) -> int:
    """1-based id in the file -> 0-based index."""
    ident = integer(value, where)
    if not 1 <= ident <= n:
        raise ScenarioError(where, f"agent id {ident} out of range 1..{n} (formation.nominal has {n} agents)")
    return ident - 1


def _zero_based_hint(ids: list[tuple[str, Any]], n: int) -> None:
    """Detect a 0-based id list (uses 0, never n) and say so plainly."""
    values = [v for _, v in ids if isinstance(v, (int, np.integer)) and not isinstance(v, bool)]
    if 0 in values:
        where = next(w for w, v in ids if v == 0 and not isinstance(v, bool))
        looks = f"; the list never uses {n}, so it looks 0-based: add 1 to every id" if n not in values else ""
        raise ScenarioError(where, f"agent ids are 1-based (1..{n}) in scenario files, got 0{looks}")


def _parse_formation(data: Mapping[str, Any]) -> tuple[np.ndarray, list[tuple[int, int]], list[int]]:
    form = mapping(data["formation"], "formation")
    check_keys(form, "formation", ("nominal", "edges", "leaders"), required=("nominal", "edges", "leaders"))
    nominal = rows(form["nominal"], "formation.nominal", what="positions")
    n, d = nominal.shape
    if n < d + 1:
        raise ScenarioError("formation.nominal", f"needs at least d + 1 = {d + 1} agents in {d}-D, got {n}")
    first_at: dict[tuple[float, ...], int] = {}
    for i, row in enumerate(nominal):
        key = tuple(row.tolist())
        if key in first_at:
            raise ScenarioError(
                f"formation.nominal[{i}]", f"agent {i + 1} coincides with agent {first_at[key] + 1} at {list(key)}"
            )
        first_at[key] = i

    raw_edges = sequence(form["edges"], "formation.edges", nonempty=True)
    pairs: list[tuple[str, Any]] = []
    for k, edge in enumerate(raw_edges):
        where = f"formation.edges[{k}]"
        items = sequence(edge, where)
        if len(items) != 2:
            raise ScenarioError(where, f"must be a pair [i, j] of agent ids, got {len(items)} items")
        pairs += [(where, items[0]), (where, items[1])]
    _zero_based_hint(pairs, n)
    edges: list[tuple[int, int]] = []
    seen: dict[tuple[int, int], int] = {}
    for k, edge in enumerate(raw_edges):
        where = f"formation.edges[{k}]"
        i, j = _agent_id(edge[0], where, n), _agent_id(edge[1], where, n)
        if i == j:
            raise ScenarioError(where, f"self-loop [{i + 1}, {j + 1}]: an edge joins two different agents")
        key = (min(i, j), max(i, j))
        if key in seen:
            raise ScenarioError(where, f"duplicate of formation.edges[{seen[key]}] (edges are undirected)")
        seen[key] = k
        edges.append(key)
    used = {i for e in edges for i in e}
    missing = [i + 1 for i in range(n) if i not in used]
    if missing:
        raise ScenarioError("formation.edges", f"agent(s) {missing} appear in no edge")
    components = _components(n, edges)
    if len(components) > 1:
        shown = "; ".join(str([i + 1 for i in c]) for c in components)
        raise ScenarioError("formation.edges", f"graph is disconnected: components {shown}")

    raw_leaders = sequence(form["leaders"], "formation.leaders", nonempty=True)
    _zero_based_hint([(f"formation.leaders[{k}]", v) for k, v in enumerate(raw_leaders)], n)
    leaders: list[int] = []
    for k, value in enumerate(raw_leaders):
        where = f"formation.leaders[{k}]"
        idx = _agent_id(value, where, n)
        if idx in leaders:
            raise ScenarioError(where, f"duplicate leader id {idx + 1}")
        leaders.append(idx)
    if len(leaders) < d + 1:
        raise ScenarioError(
            "formation.leaders",
            f"needs at least d + 1 = {d + 1} leaders in {d}-D (affine localizability), got {len(leaders)}",
        )
    return nominal, edges, leaders


def _components(n: int, edges: list[tuple[int, int]]) -> list[list[int]]:
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in edges:
        parent[root(i)] = root(j)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return sorted(groups.values())


def _parse_obstacles(data: Mapping[str, Any]) -> list[Obstacle]:
    specs = data.get("obstacles")
    if specs is None:
        return []
    items = sequence(specs, "obstacles")
    out: list[Obstacle] = []
    first_at: dict[str, int] = {}
    for k, spec in enumerate(items):
        obstacle = obstacle_from_spec(spec, f"obstacles[{k}]", default_id=f"obs{k}")
        if obstacle.id in first_at:
            raise ScenarioError(
                f"obstacles[{k}].id", f"duplicate id {obstacle.id!r} (also obstacles[{first_at[obstacle.id]}])"
            )
        first_at[obstacle.id] = k
        out.append(obstacle)
    return out


#: up to this many agents the start check compares every pair (no k-d tree, no SciPy import:
#: every node checks its scenario at start-up, formation_core.lazy_scipy)
_BRUTE_FORCE_AGENTS = 512
#: start coordinates above this [m] are refused: their squared distances would overflow
MAX_COORDINATE = 1e150


def _check_positions(p0: np.ndarray, where: str, field_: ObstacleField, radius: float) -> None:
    """Explicit initial positions: no agent in (or within radius of) an obstacle, none closer than 2 r."""
    dist = field_.distances(p0, 0.0)
    if dist.size:
        hit_agent, hit_obs = np.nonzero(dist < radius)
        if hit_agent.size:
            i, k = int(hit_agent[0]), int(hit_obs[0])
            raise ScenarioError(
                f"{where}[{i}]",
                f"agent {i + 1} at {p0[i].tolist()} is inside or within agent_radius = {radius:g} m of obstacle "
                f"{field_.obstacles[k].id!r} active at t = 0 (signed distance {dist[i, k]:.3g} m)",
            )
    reach = np.abs(p0).max(axis=1)
    if np.any(reach > MAX_COORDINATE):  # their squared distances would overflow
        i = int(np.argmax(reach))
        raise ScenarioError(f"{where}[{i}]", f"coordinates {p0[i].tolist()} too large: distances overflow")
    pairs, gaps = close_pairs(p0, 2.0 * radius, _BRUTE_FORCE_AGENTS)
    if pairs.size:
        k = int(np.lexsort((pairs[:, 0], pairs[:, 1]))[0])  # the first offender by its later agent
        i, j = int(pairs[k, 0]), int(pairs[k, 1])
        raise ScenarioError(
            f"{where}[{j}]",
            f"agent {j + 1} is {gaps[k]:.3g} m from agent {i + 1} (< 2 * agent_radius = {2.0 * radius:g} m)",
        )


def _sample_box(
    lo: np.ndarray, hi: np.ndarray, n: int, seed: int, min_sep: float, field_: ObstacleField, radius: float, where: str
) -> np.ndarray:
    """Rejection sampling: uniform in [lo, hi], >= min_sep apart, clear of obstacles active at t = 0."""
    rng = np.random.default_rng(seed)
    d = lo.size
    out = np.empty((n, d))
    count = 0
    failures = 0
    while count < n:
        batch = rng.uniform(lo, hi, size=(_SAMPLE_BATCH, d))
        clear = field_.clearance(batch, 0.0) >= radius if len(field_) else np.ones(_SAMPLE_BATCH, dtype=bool)
        for cand, ok in zip(batch, clear, strict=True):
            if ok and (count == 0 or np.min(np.linalg.norm(out[:count] - cand, axis=1)) >= min_sep):
                out[count] = cand
                count += 1
                failures = 0
                if count == n:
                    break
            else:
                failures += 1
                if failures >= _MAX_TRIES_PER_AGENT:
                    raise ScenarioError(
                        where,
                        f"could not place agent {count + 1} of {n} after {_MAX_TRIES_PER_AGENT} tries "
                        f"(min_separation = {min_sep:g} m, clear of obstacles by agent_radius = {radius:g} m): "
                        "enlarge the box or reduce min_separation",
                    )
    return out


def _parse_positions(
    initial: Mapping[str, Any], n: int, d: int, field_: ObstacleField, radius: float
) -> tuple[np.ndarray, Any]:
    where = "initial.positions"
    spec = initial["positions"]
    if isinstance(spec, Mapping):
        check_keys(spec, where, ("random_box",), required=("random_box",))
        box_where = f"{where}.random_box"
        box = mapping(spec["random_box"], box_where)
        check_keys(box, box_where, ("min", "max", "seed", "min_separation"), required=("min", "max"))
        lo = vector(box["min"], f"{box_where}.min", d)
        hi = vector(box["max"], f"{box_where}.max", d)
        for k in range(d):
            if lo[k] > hi[k]:
                raise ScenarioError(f"{box_where}.min", f"min[{k}] = {lo[k]:g} exceeds max[{k}] = {hi[k]:g}")
            if not math.isfinite(float(hi[k]) - float(lo[k])):
                raise ScenarioError(f"{box_where}.max", f"max[{k}] - min[{k}] overflows ({hi[k]:g} - {lo[k]:g})")
        seed = _seed(box, box_where)
        min_sep = number(box.get("min_separation", 3.0 * radius), f"{box_where}.min_separation")
        if min_sep < 2.0 * radius:
            raise ScenarioError(
                f"{box_where}.min_separation",
                f"must be >= 2 * agent_radius = {2.0 * radius:g} m (agents would collide at t = 0), got {min_sep:g}",
            )
        p0 = _sample_box(lo, hi, n, seed, min_sep, field_, radius, box_where)
        raw = {"random_box": {"min": lo.tolist(), "max": hi.tolist(), "seed": seed, "min_separation": min_sep}}
        return p0, raw
    p0 = rows(spec, where, count=n, dim=d, what="positions")
    _check_positions(p0, where, field_, radius)
    return p0, p0.tolist()


def _parse_velocities(initial: Mapping[str, Any], n: int, d: int, v_min: float) -> tuple[np.ndarray, Any]:
    where = "initial.velocities"
    spec = initial.get("velocities")
    if spec is None:
        v0 = np.zeros((n, d))
        v0[:, 0] = v_min
        return v0, v0.tolist()
    if not isinstance(spec, Mapping):
        v0 = rows(spec, where, count=n, dim=d, what="velocities")
        return v0, v0.tolist()
    heading_keys = ("speed", "heading_range", "seed")
    normal_keys = ("mean", "std", "seed")
    if "speed" in spec or "heading_range" in spec:
        check_keys(spec, where, heading_keys, required=("speed",))
        speed = number(spec["speed"], f"{where}.speed", ge=0.0)
        rng_lohi = vector(spec.get("heading_range", [0.0, 0.0]), f"{where}.heading_range", 2)
        if rng_lohi[0] > rng_lohi[1]:
            raise ScenarioError(f"{where}.heading_range", f"lo = {rng_lohi[0]:g} exceeds hi = {rng_lohi[1]:g}")
        if not math.isfinite(float(rng_lohi[1]) - float(rng_lohi[0])):
            raise ScenarioError(f"{where}.heading_range", f"hi - lo overflows ({rng_lohi[1]:g} - {rng_lohi[0]:g})")
        seed = _seed(spec, where)
        heading = np.random.default_rng(seed).uniform(rng_lohi[0], rng_lohi[1], size=n)
        v0 = np.zeros((n, d))
        v0[:, 0] = speed * np.cos(heading)
        v0[:, 1] = speed * np.sin(heading)
        return v0, {"speed": speed, "heading_range": rng_lohi.tolist(), "seed": seed}
    if "mean" in spec or "std" in spec:
        check_keys(spec, where, normal_keys, required=("mean",))
        mean = vector(spec["mean"], f"{where}.mean", d)
        std = number(spec.get("std", 1.0), f"{where}.std", ge=0.0)
        seed = _seed(spec, where)
        with np.errstate(over="ignore", invalid="ignore"):
            v0 = mean + std * np.random.default_rng(seed).standard_normal((n, d))
        if not np.all(np.isfinite(v0)):
            raise ScenarioError(f"{where}.std", f"mean + std * N(0, 1) overflows (mean {mean.tolist()}, std {std:g})")
        return v0, {"mean": mean.tolist(), "std": std, "seed": seed}
    for key in spec:
        if key not in heading_keys + normal_keys:
            raise ScenarioError(f"{where}.{key}", f"unknown key{suggest(key, heading_keys + normal_keys)}")
    raise ScenarioError(where, "needs either {speed, heading_range, seed} or {mean, std, seed}, or an explicit list")


# --------------------------------------------------------------------------- environment, sensors


def _parse_gust(item: Any, where: str) -> Gust:
    g = mapping(item, where)
    keys = ("start_s", "amplitude_mps", "direction", "rise_s", "hold_s", "fall_s")
    check_keys(g, where, keys, required=("start_s", "amplitude_mps", "direction", "rise_s"))
    start = number(g["start_s"], f"{where}.start_s", ge=0.0)
    amplitude = number(g["amplitude_mps"], f"{where}.amplitude_mps", gt=0.0)
    if amplitude > MAX_WIND:
        raise ScenarioError(f"{where}.amplitude_mps", f"must be <= {MAX_WIND:g} m/s, got {amplitude:g}")
    direction = vector(g["direction"], f"{where}.direction", 3)
    norm = float(np.linalg.norm(direction))
    if not norm > 1e-9 or not math.isfinite(norm):
        raise ScenarioError(
            f"{where}.direction", f"must be a nonzero finite vector [east, north, up], got {direction.tolist()}"
        )
    rise = number(g["rise_s"], f"{where}.rise_s", gt=0.0)
    hold = number(g.get("hold_s", 0.0), f"{where}.hold_s", ge=0.0)
    fall = number(g.get("fall_s", rise), f"{where}.fall_s", gt=0.0)
    unit = tuple(float(c) for c in direction / norm)
    return Gust(start_s=start, amplitude_mps=amplitude, direction=unit, rise_s=rise, hold_s=hold, fall_s=fall)


def _parse_environment(data: Mapping[str, Any]) -> Environment | None:
    """The optional ``environment:`` block (formation_core.environment)."""
    if data.get("environment") is None:
        return None
    where = "environment"
    env = mapping(data["environment"], where)
    check_keys(env, where, ("wind", "gusts", "turbulence"))
    wind = vector(env.get("wind", [0.0, 0.0, 0.0]), f"{where}.wind", 3)
    speed = float(np.linalg.norm(wind))
    if not speed <= MAX_WIND:
        raise ScenarioError(f"{where}.wind", f"magnitude must be <= {MAX_WIND:g} m/s, got {speed:g} ({wind.tolist()})")
    gust_items = sequence([] if env.get("gusts") is None else env["gusts"], f"{where}.gusts")
    gusts = tuple(_parse_gust(item, f"{where}.gusts[{k}]") for k, item in enumerate(gust_items))
    turbulence = Turbulence()
    if env.get("turbulence") is not None:
        tw = f"{where}.turbulence"
        turb = mapping(env["turbulence"], tw)
        check_keys(turb, tw, ("model", "severity", "windspeed_at_20ft_mps", "seed"), required=("model",))
        model = choice(turb["model"], f"{tw}.model", tuple(TURBULENCE_MODELS))
        severity = choice(turb.get("severity", "moderate"), f"{tw}.severity", tuple(SEVERITIES))
        w20 = turb.get("windspeed_at_20ft_mps")
        if w20 is not None:
            w20 = number(w20, f"{tw}.windspeed_at_20ft_mps", ge=0.0)
            if w20 > MAX_WIND:
                raise ScenarioError(f"{tw}.windspeed_at_20ft_mps", f"must be <= {MAX_WIND:g} m/s, got {w20:g}")
        seed = _seed(turb, tw)
        turbulence = Turbulence(model=model, severity=severity, windspeed_at_20ft_mps=w20, seed=seed)
    return Environment(wind=tuple(float(c) for c in wind), gusts=gusts, turbulence=turbulence)


def _parse_safe_end(data: Mapping[str, Any]) -> SafeEnd:
    """The optional ``safe_end:`` block (formation_core.safe_end): ``kind`` straight (default) or
    loiter, with a loiter's ``radius`` [m] and ``turn`` (left / right)."""
    if data.get("safe_end") is None:
        return SafeEnd()
    where = "safe_end"
    spec = mapping(data["safe_end"], where)
    check_keys(spec, where, ("kind", "radius", "turn"), required=("kind",))
    kind = choice(spec["kind"], f"{where}.kind", SAFE_END_KINDS)
    if kind == "straight" and ("radius" in spec or "turn" in spec):
        extra = sorted(k for k in ("radius", "turn") if k in spec)
        raise ScenarioError(f"{where}.{extra[0]}", "only a loiter circle has a radius and a turn direction")
    radius = number(spec.get("radius", SafeEnd.radius), f"{where}.radius", gt=0.0)
    turn = choice(spec.get("turn", SafeEnd.turn), f"{where}.turn", SAFE_END_TURNS)
    return SafeEnd(kind=kind, radius=radius, turn=turn)


def _parse_sensors(data: Mapping[str, Any], dt: float) -> SensorSpec | None:
    """The optional ``sensors:`` block (formation_core.sensors)."""
    if data.get("sensors") is None:
        return None
    where = "sensors"
    spec = mapping(data["sensors"], where)
    keys = ("position_sigma_m", "velocity_sigma_mps", "rate_hz", "latency_s", "seed", "accel_sigma_mps2")
    check_keys(spec, where, keys)

    def bounded(key: str, top: float, unit: str) -> float:
        value = number(spec.get(key, 0.0), f"{where}.{key}", ge=0.0)
        if value > top:
            raise ScenarioError(f"{where}.{key}", f"must be <= {top:g} {unit}, got {value:g}")
        return value

    pos = bounded("position_sigma_m", MAX_POSITION_SIGMA, "m")
    vel = bounded("velocity_sigma_mps", MAX_VELOCITY_SIGMA, "m/s")
    acc = bounded("accel_sigma_mps2", MAX_ACCEL_SIGMA, "m/s^2")
    latency = bounded("latency_s", MAX_LATENCY, "s")
    rate = None
    if spec.get("rate_hz") is not None:
        rate = number(spec["rate_hz"], f"{where}.rate_hz", gt=0.0)
        if rate * dt > 1.0 + 1e-9:
            raise ScenarioError(
                f"{where}.rate_hz", f"must be <= the telemetry rate 1 / dt = {1.0 / dt:g} Hz, got {rate:g}"
            )
        if rate < MIN_RATE:
            raise ScenarioError(f"{where}.rate_hz", f"must be >= {MIN_RATE:g} Hz (a fix per 100 s), got {rate:g}")
    seed = _seed(spec, where)
    return SensorSpec(
        position_sigma_m=pos, velocity_sigma_mps=vel, rate_hz=rate, latency_s=latency, seed=seed, accel_sigma_mps2=acc
    )


# --------------------------------------------------------------------------- maneuver


def _maneuver_module() -> Any | None:
    try:
        return importlib.import_module("formation_core.maneuver")
    except ModuleNotFoundError as exc:
        if exc.name == "formation_core.maneuver":
            return None
        raise


def _kf_parts(kf: Any) -> tuple[Any, Any, Any]:
    """(t, A, b) of a Keyframe object or a keyframe dict."""
    if isinstance(kf, Mapping):
        return kf.get("t"), kf.get("A"), kf.get("b")
    return kf.t, kf.A, kf.b


def _parse_keyframe(item: Any, where: str, d: int) -> tuple[float, np.ndarray, np.ndarray]:
    kf = mapping(item, where)
    check_keys(kf, where, ("t", "A", "b"), required=("t",))
    t = number(kf["t"], f"{where}.t", ge=0.0)
    if kf.get("A") is None:
        A = np.eye(d)
    else:
        a_rows = sequence(kf["A"], f"{where}.A")
        if len(a_rows) != d:
            raise ScenarioError(f"{where}.A", f"must be a {d}x{d} matrix, got {len(a_rows)} rows")
        A = np.array([vector(r, f"{where}.A[{k}]", d) for k, r in enumerate(a_rows)])
        rank = int(np.linalg.matrix_rank(A))
        if rank < d:
            raise ScenarioError(f"{where}.A", f"is singular (rank {rank} < {d}): the formation would collapse")
    b = np.zeros(d) if kf.get("b") is None else vector(kf["b"], f"{where}.b", d)
    return t, A, b


def _preset_keyframes(spec: Mapping[str, Any], nominal: np.ndarray, duration: float) -> tuple[list[Any], Any]:
    name = string(spec["preset"], "maneuver.preset")
    if name not in PRESETS:
        raise ScenarioError("maneuver.preset", f"unknown preset {name!r}{suggest(name, list(PRESETS))}")
    module = _maneuver_module()
    func = getattr(module, PRESETS[name], None) if module is not None else None
    if func is None:
        raise ScenarioError(
            "maneuver.preset", f"preset {name!r} needs formation_core.maneuver.{PRESETS[name]}, which is not available"
        )
    params = {k: v for k, v in spec.items() if k != "preset"}
    try:
        signature = inspect.signature(func)
    except (TypeError, ValueError):
        signature = None
    if signature is not None:
        accepted = list(signature.parameters)
        var_kw = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in signature.parameters.values())
        if not var_kw:
            for key in params:
                if key not in accepted:
                    raise ScenarioError(
                        f"maneuver.{key}",
                        f"unknown parameter of preset {name!r}{suggest(key, accepted)}"
                        f" (accepted: {', '.join(accepted)})",
                    )
        context = {"nominal": np.array(nominal), "dim": nominal.shape[1], "duration": duration}
        for key, value in context.items():
            if key in signature.parameters and key not in params:
                params[key] = value
    try:
        result = func(**params)
    except ScenarioError as exc:
        prefix = f"{name}."
        if exc.field.startswith(prefix):  # e.g. "phase1.scale" -> "maneuver.scale"
            message = str(exc).split(": ", 1)[1]
            raise ScenarioError(f"maneuver.{exc.field[len(prefix) :]}", message) from None
        # e.g. "keyframe.b: must be finite" when a huge speed overflows: name the section and the preset
        raise ScenarioError("maneuver", f"preset {name!r} with these parameters fails: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ScenarioError("maneuver", f"preset {name!r} rejected its parameters: {exc}") from None
    keyframes = list(getattr(result, "keyframes", result))
    raw = {k: v for k, v in spec.items()}
    return keyframes, raw


def _parse_maneuver(data: Mapping[str, Any], nominal: np.ndarray, duration: float) -> tuple[list[Any], Any]:
    d = nominal.shape[1]
    spec = data["maneuver"]
    if isinstance(spec, Mapping):
        if "preset" not in spec:
            raise ScenarioError("maneuver", "must be a list of keyframes {t, A, b} or a mapping with 'preset'")
        found, raw = _preset_keyframes(spec, nominal, duration)
        parts = []
        for k, kf in enumerate(found):
            t, A, b = _kf_parts(kf)
            parts.append(
                _parse_keyframe(
                    {"t": float(t), "A": np.asarray(A, float).tolist(), "b": np.asarray(b, float).tolist()},
                    f"maneuver (preset {spec['preset']!r}) keyframe[{k}]",
                    d,
                )
            )
    else:
        items = sequence(spec, "maneuver", nonempty=True)
        parts = [_parse_keyframe(item, f"maneuver[{k}]", d) for k, item in enumerate(items)]
        raw = [{"t": t, "A": A.tolist(), "b": b.tolist()} for t, A, b in parts]
    for k in range(1, len(parts)):
        if parts[k][0] <= parts[k - 1][0]:
            raise ScenarioError(
                f"maneuver[{k}].t",
                f"keyframe times must increase strictly, got {parts[k][0]:g} after {parts[k - 1][0]:g}",
            )
    return _make_keyframes(parts), raw


def _make_keyframes(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> list[Any]:
    module = _maneuver_module()
    if module is not None and hasattr(module, "Keyframe"):
        keyframes = [module.Keyframe(t, _frozen(A), _frozen(b)) for t, A, b in parts]
        if hasattr(module, "Maneuver"):
            module.Maneuver(keyframes)  # validates the sequence; raises ScenarioError itself
        return keyframes
    return [{"t": t, "A": _frozen(A), "b": _frozen(b)} for t, A, b in parts]


# =========================================================================== public API


def load_scenario(path_or_mapping: str | os.PathLike[str] | Mapping[str, Any]) -> Scenario:
    """Read and validate a scenario (YAML file path or parsed mapping).

    Raises:
        ScenarioError: ``field`` is the dotted path of the first problem found,
            or the file name for unreadable / malformed YAML.
    """
    if isinstance(path_or_mapping, Mapping):
        source = None
        try:
            data: Any = copy.deepcopy(dict(path_or_mapping))
        except RecursionError:
            raise ScenarioError("<scenario>", "mapping nested too deeply") from None
    elif isinstance(path_or_mapping, (str, os.PathLike)):
        source = os.fspath(path_or_mapping)
        data = read_yaml(source)
        if data is None:
            raise ScenarioError(source, "file is empty; expected a mapping with name, duration, formation, ...")
        if not isinstance(data, Mapping):
            raise ScenarioError(source, f"top level must be a mapping of scenario fields, got {describe(data)}")
    else:
        raise ScenarioError("<scenario>", f"expected a file path or a mapping, got {describe(path_or_mapping)}")

    check_keys(data, "", _TOP_KEYS, required=_REQUIRED_TOP)
    reject_huge_integers(data, "")
    name = string(data["name"], "name")
    description = string(data.get("description", ""), "description", nonempty=False)
    dt, duration, steps = _parse_time(data)
    limits = _parse_limits(data)
    radius = number(data.get("agent_radius", DEFAULT_AGENT_RADIUS), "agent_radius", gt=0.0)
    tolerance = number(data.get("tracking_tolerance", DEFAULT_TRACKING_TOLERANCE), "tracking_tolerance", gt=0.0)

    nominal, edges, leaders = _parse_formation(data)
    n, d = nominal.shape
    obstacles = _parse_obstacles(data)
    field_ = ObstacleField(obstacles)

    initial = mapping(data["initial"], "initial")
    check_keys(initial, "initial", ("positions", "velocities"), required=("positions",))
    p0, raw_positions = _parse_positions(initial, n, d, field_, radius)
    v0, raw_velocities = _parse_velocities(initial, n, d, limits["v_min"])

    keyframes, raw_maneuver = _parse_maneuver(data, nominal, duration)

    controller = mapping({} if data.get("controller") is None else data["controller"], "controller")
    gains = ControllerGains().with_overrides(controller, where="controller")

    vl = mapping({} if data.get("virtual_leader") is None else data["virtual_leader"], "virtual_leader")
    check_keys(vl, "virtual_leader", ("enabled",))
    vl_enabled = boolean(vl.get("enabled", True), "virtual_leader.enabled")
    method = string(data.get("method_default", "proposed"), "method_default")
    if method not in METHODS:
        raise ScenarioError(
            "method_default", f"must be one of {', '.join(METHODS)}{suggest(method, METHODS)}, got {method!r}"
        )
    environment = _parse_environment(data)
    sensors = _parse_sensors(data, dt)
    safe_end = _parse_safe_end(data)

    raw = {
        "name": name,
        "description": description,
        "dt": dt,
        "duration": duration,
        "formation": {
            "nominal": nominal.tolist(),
            "edges": [[i + 1, j + 1] for i, j in edges],
            "leaders": [i + 1 for i in leaders],
        },
        "initial": {"positions": raw_positions, "velocities": raw_velocities},
        "maneuver": raw_maneuver,
        "obstacles": [o.to_spec() for o in obstacles],
        "limits": dict(limits),
        "agent_radius": radius,
        "tracking_tolerance": tolerance,
        "controller": gains.as_dict(),
        "virtual_leader": {"enabled": vl_enabled},
        "method_default": method,
    }
    if environment is not None:
        raw["environment"] = environment.to_spec()
    if sensors is not None:
        raw["sensors"] = sensors.to_spec()
    if data.get("safe_end") is not None:
        raw["safe_end"] = safe_end.to_spec()
    return Scenario(
        name=name,
        dt=dt,
        duration=duration,
        steps=steps,
        nominal=_frozen(nominal),
        edges=edges,
        leaders=leaders,
        p0=_frozen(p0),
        v0=_frozen(v0),
        keyframes=keyframes,
        obstacles=obstacles,
        v_min=limits["v_min"],
        v_max=limits["v_max"],
        u_max=limits["u_max"],
        u_along=tuple(limits["u_along"]) if "u_along" in limits else None,
        agent_radius=radius,
        tracking_tolerance=tolerance,
        gains=gains,
        description=description,
        virtual_leader=vl_enabled,
        method_default=method,
        environment=environment,
        sensors=sensors,
        safe_end=safe_end,
        source=source,
        raw=raw,
    )


def scenario_to_mapping(scenario: Scenario) -> dict[str, Any]:
    """Plain-Python mapping of ``scenario`` (explicit positions, velocities and keyframes).

    ``yaml.safe_dump`` of the result, read back by :func:`load_scenario`,
    reproduces every array bit for bit.  Ids are written 1-based.
    """

    def floats(arr: Any) -> Any:
        return np.asarray(arr, dtype=float).tolist()

    keyframes = []
    for kf in scenario.keyframes:
        t, A, b = _kf_parts(kf)
        keyframes.append({"t": float(t), "A": floats(A), "b": floats(b)})
    gains = scenario.gains
    out = {
        "name": scenario.name,
        "description": scenario.description,
        "dt": float(scenario.dt),
        "duration": float(scenario.duration),
        "formation": {
            "nominal": floats(scenario.nominal),
            "edges": [[int(i) + 1, int(j) + 1] for i, j in scenario.edges],
            "leaders": [int(i) + 1 for i in scenario.leaders],
        },
        "initial": {"positions": floats(scenario.p0), "velocities": floats(scenario.v0)},
        "maneuver": keyframes,
        "obstacles": [o.to_spec() for o in scenario.obstacles],
        "limits": {
            "v_min": float(scenario.v_min),
            "v_max": float(scenario.v_max),
            "u_max": float(scenario.u_max),
            **({"u_along": [float(c) for c in scenario.u_along]} if scenario.u_along is not None else {}),
        },
        "agent_radius": float(scenario.agent_radius),
        "tracking_tolerance": float(scenario.tracking_tolerance),
        "controller": gains.as_dict() if isinstance(gains, ControllerGains) else dict(gains),
        "virtual_leader": {"enabled": bool(scenario.virtual_leader)},
        "method_default": scenario.method_default,
    }
    if scenario.environment is not None:
        out["environment"] = scenario.environment.to_spec()
    if scenario.sensors is not None:
        out["sensors"] = scenario.sensors.to_spec()
    if scenario.safe_end != SafeEnd():
        out["safe_end"] = scenario.safe_end.to_spec()
    return out
