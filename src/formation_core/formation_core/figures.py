"""Figures of one flight, after the paper's section 5 (Figures 7-10).

Every figure is built from a :class:`~formation_core.result.FlightRecord` alone, on a
``matplotlib.figure.Figure`` with its own Agg canvas (``pyplot`` is never imported, so no
global figure state is created or leaked).  :func:`figure_data` returns the exact arrays
each figure plots; every plotted data line carries a ``gid`` ``"<figure>:<array>[:<agent>]"``
(e.g. ``"tracking_error:error:3"``) so tests can read the data back from the artists.

Figures (``FIGURES``, written by :func:`write_figures` as ``<name>.png``):

* ``paths``: agent trajectories (leaders red, followers blue), planned paths p_i*(t) of
  eq. 22 dashed, the virtual leader (eq. 12) dotted, formation snapshots (graph edges at six
  evenly spaced times, edges to crashed agents left out), obstacles grey (sudden ones
  hatched, activity window in the legend; tiny ones also marked by a square) -- Fig. 7a, 8b,
  10a; drawn to scale unless the flight is more than 5 times longer than wide;
* ``velocities``: speed |v_i|, v_x and v_y per agent -- Fig. 8c, 10c-f;
* ``velocity_error``: |v_i - v_i*| per agent and their total -- Fig. 8d, 8f, 9b;
* ``tracking_error``: |p_i - p_i*| per agent with the tolerance e_xmax -- Fig. 8e, 9d, 10b;
* ``min_distance``: least inter-agent distance with the 2 * agent_radius collision line, and
  least obstacle clearance (signed distance minus agent_radius) with its zero line -- Fig. 9c;
* ``acceleration``: |u_i| -- Fig. 9a;
* ``speed_scale``: the virtual leader's maneuver speed scale.

Masking: in the error figures (velocity error, tracking error, compare) an agent's samples
are NaN where ``record.crashed`` is True (the samples the track-accuracy metric ignores).
The geometry series of ``min_distance`` count an agent up to and including its crash
sample, as :func:`formation_core.metrics.compute_metrics` does, so their minima equal the
metrics' ``min_interagent_distance_m`` and ``min_obstacle_clearance_m``.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon as PolygonPatch

from formation_core.result import FlightRecord

__all__ = [
    "FIGURES",
    "compare_data",
    "compare_figure",
    "figure_data",
    "lines_by_gid",
    "make_figure",
    "obstacle_label",
    "sweep_accuracy_figure",
    "write_figures",
]

FigureData = dict[str, np.ndarray]

SNAPSHOTS = 6
LEADER_COLOR = "tab:red"
FOLLOWER_COLOR = "tab:blue"
VL_COLOR = "darkred"
OBSTACLE_COLOR = "0.6"
_CHUNK_ELEMENTS = 2_000_000
_LEGEND_MAX_AGENTS = 12
MAX_ASPECT_STRETCH = 5.0  # paths drawn to scale unless one extent exceeds the other this many times
SMALL_OBSTACLE = 0.01  # obstacles smaller than this share of the plot also get a square marker
METHOD_COLORS = {"affine": "tab:orange", "proposed": "tab:green"}
#: Per-obstacle face colours and hatches, so that every obstacle's legend entry is its own.
OBSTACLE_FACES = ("0.6", "tan", "lightsteelblue", "darkkhaki", "rosybrown", "thistle")
OBSTACLE_HATCHES = (None, "..", "xx", "++", "oo", "--")


def obstacle_style(obstacle: Any, index: int) -> dict[str, Any]:
    """Patch style of obstacle ``index``: its own face colour and hatch (sudden ones dashed and
    hatched ``//``, fainter), the same in the paths figure and the animation."""
    sudden = _is_sudden(obstacle)
    face = OBSTACLE_FACES[index % len(OBSTACLE_FACES)]
    return {
        "facecolor": to_rgba(face, 0.35 if sudden else 0.7),
        "edgecolor": "0.3",
        "hatch": "//" if sudden else OBSTACLE_HATCHES[index % len(OBSTACLE_HATCHES)],
        "linestyle": "--" if sudden else "-",
    }


def crash_times(record: FlightRecord) -> list[tuple[int, float, int]]:
    """``(agent index, time [s], sample index)`` of each agent's first crashed sample."""
    crashed = np.asarray(record.crashed, dtype=bool)
    t = np.asarray(record.t, dtype=float)
    out = []
    for i in range(crashed.shape[1]):
        hit = np.flatnonzero(crashed[:, i])
        if hit.size:
            out.append((i, float(t[hit[0]]), int(hit[0])))
    return out


# =========================================================================== helpers


def _new_figure(rows: int = 1, cols: int = 1, size: tuple[float, float] = (8.0, 4.5), **kw: Any) -> tuple[Figure, Any]:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False, **kw)
    return fig, axes


def _leader_mask(record: FlightRecord) -> np.ndarray:
    mask = np.zeros(record.num_agents, dtype=bool)
    mask[list(record.leaders)] = True
    return mask


def _agent_colors(record: FlightRecord) -> list[tuple[float, float, float, float]]:
    """Leaders in shades of red, followers in shades of blue (the paper's convention)."""
    from matplotlib import colormaps

    mask = _leader_mask(record)
    colors: list[tuple[float, float, float, float]] = [(0.0, 0.0, 0.0, 1.0)] * record.num_agents
    for group, cmap in ((np.flatnonzero(mask), colormaps["Reds"]), (np.flatnonzero(~mask), colormaps["Blues"])):
        shades = np.linspace(0.9, 0.45, max(group.size, 1))
        for i, shade in zip(group, shades, strict=False):
            colors[int(i)] = cmap(float(shade))
    return colors


def _agent_label(record: FlightRecord, i: int) -> str:
    role = "L" if i in set(record.leaders) else "F"
    return f"agent {i + 1} ({role})"


def _masked(values: np.ndarray, crashed: np.ndarray) -> np.ndarray:
    """Copy of (K, N) ``values`` with NaN where the agent has crashed."""
    out = np.array(values, dtype=float)
    out[np.asarray(crashed, dtype=bool)] = np.nan
    return out


def _present(crashed: np.ndarray) -> np.ndarray:
    """(K, N) agents taking part in geometry: not crashed before sample k (metrics convention)."""
    crashed = np.asarray(crashed, dtype=bool)
    before = np.zeros_like(crashed)
    before[1:] = crashed[:-1]
    return ~before


def _active_over_time(obstacle: Any, t: np.ndarray) -> np.ndarray:
    active = np.ones(t.shape, dtype=bool)
    if getattr(obstacle, "appear_at", None) is not None:
        active &= t >= obstacle.appear_at
    if getattr(obstacle, "vanish_at", None) is not None:
        active &= t < obstacle.vanish_at
    return active


def _is_sudden(obstacle: Any) -> bool:
    return getattr(obstacle, "appear_at", None) is not None or getattr(obstacle, "vanish_at", None) is not None


def obstacle_label(obstacle: Any, index: int) -> str:
    """Legend label: the id (or ``obstacle k``) and, for a sudden obstacle, its activity window."""
    name = getattr(obstacle, "id", "") or f"obstacle {index + 1}"
    start, end = getattr(obstacle, "appear_at", None), getattr(obstacle, "vanish_at", None)
    if start is not None and end is not None:
        return f"{name} (active {start:g}-{end:g} s)"
    if start is not None:
        return f"{name} (from {start:g} s)"
    if end is not None:
        return f"{name} (until {end:g} s)"
    return name


def _sum_alive(values: np.ndarray) -> np.ndarray:
    """Row sums ignoring NaN; NaN where every entry of the row is NaN."""
    finite = ~np.isnan(values)
    total = np.where(finite, values, 0.0).sum(axis=1)
    return np.where(finite.any(axis=1), total, np.nan)


def _mean_max_alive(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    finite = ~np.isnan(values)
    count = finite.sum(axis=1)
    total = np.where(finite, values, 0.0).sum(axis=1)
    mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    peak = np.where(count > 0, np.where(finite, values, -np.inf).max(axis=1, initial=-np.inf), np.nan)
    return mean, peak


def _per_agent_lines(ax: Any, record: FlightRecord, t: np.ndarray, values: np.ndarray, gid: str, **kw: Any) -> None:
    colors = _agent_colors(record)
    for i in range(values.shape[1]):
        (line,) = ax.plot(t, values[:, i], color=colors[i], lw=1.0, label=_agent_label(record, i), **kw)
        line.set_gid(f"{gid}:{i}")


def _finish_axis(ax: Any, ylabel: str, legend: bool = True, xlabel: str | None = "t [s]") -> None:
    if xlabel:
        ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if legend:
        handles, _ = ax.get_legend_handles_labels()
        if 0 < len(handles) <= _LEGEND_MAX_AGENTS + 3:
            ax.legend(fontsize="x-small", ncol=2 if len(handles) > 6 else 1, loc="best")


# =========================================================================== data


def paths_data(record: FlightRecord) -> FigureData:
    """Horizontal positions, planned positions, virtual leader, snapshots and obstacles (Fig. 7a/8b/10a)."""
    t = np.asarray(record.t, dtype=float)
    crashed = np.asarray(record.crashed, dtype=bool)
    k_count = t.size
    snaps = np.unique(np.linspace(0, k_count - 1, min(SNAPSHOTS, k_count)).round().astype(int))
    first_crash = [int(np.argmax(crashed[:, i])) for i in range(crashed.shape[1]) if crashed[:, i].any()]
    crashed_agents = [i for i in range(crashed.shape[1]) if crashed[:, i].any()]
    crash_xy = np.array([record.p[k, i, :2] for k, i in zip(first_crash, crashed_agents, strict=True)]).reshape(-1, 2)
    data: FigureData = {
        "t": t,
        "p_xy": np.asarray(record.p, dtype=float)[:, :, :2],
        "p_star_xy": np.asarray(record.p_star, dtype=float)[:, :, :2],
        "vl_xy": np.asarray(record.vl_p, dtype=float)[:, :2],
        "leader_mask": _leader_mask(record),
        "snapshot_index": snaps,
        "snapshot_t": t[snaps],
        "snapshot_crashed": crashed[snaps],
        "crash_xy": crash_xy,
        "edges": np.asarray([tuple(e) for e in record.edges], dtype=int).reshape(-1, 2),
    }
    for k, obstacle in enumerate(record.obstacles):
        data[f"obstacle{k}"] = np.asarray(obstacle.as_polygon(64), dtype=float)
    return data


def velocities_data(record: FlightRecord) -> FigureData:
    """Speed and horizontal velocity components per agent, and the virtual leader's speed (Fig. 8c, 10c-f)."""
    v = np.asarray(record.v, dtype=float)
    return {
        "t": np.asarray(record.t, dtype=float),
        "speed": np.linalg.norm(v, axis=-1),
        "vx": v[:, :, 0].copy(),
        "vy": v[:, :, 1].copy(),
        "vl_speed": np.linalg.norm(np.asarray(record.vl_v, dtype=float), axis=-1),
    }


def velocity_error_data(record: FlightRecord) -> FigureData:
    """|v_i - v_i*| per agent (NaN once crashed) and its sum over live agents (Fig. 8d, 8f, 9b)."""
    err = _masked(np.linalg.norm(np.asarray(record.v) - np.asarray(record.v_star), axis=-1), record.crashed)
    return {"t": np.asarray(record.t, dtype=float), "error": err, "total": _sum_alive(err)}


def tracking_error_data(record: FlightRecord) -> FigureData:
    """|p_i - p_i*| per agent (NaN once crashed) and the tolerance e_xmax (Fig. 8e, 9d, 10b; eq. 22)."""
    err = _masked(np.linalg.norm(np.asarray(record.p) - np.asarray(record.p_star), axis=-1), record.crashed)
    return {"t": np.asarray(record.t, dtype=float), "error": err, "tolerance": np.asarray(record.tracking_tolerance)}


def _interagent_series(p: np.ndarray, present: np.ndarray) -> np.ndarray:
    k_count, n, d = p.shape
    out = np.full(k_count, np.nan)
    if n < 2:
        return out
    ii, jj = np.triu_indices(n, k=1)
    chunk = max(1, _CHUNK_ELEMENTS // (ii.size * d))
    for start in range(0, k_count, chunk):
        pc = p[start : start + chunk]
        both = present[start : start + chunk][:, ii] & present[start : start + chunk][:, jj]
        gaps = np.where(both, np.linalg.norm(pc[:, ii] - pc[:, jj], axis=-1), np.inf)
        out[start : start + chunk] = gaps.min(axis=1)
    out[~np.isfinite(out)] = np.nan
    return out


def _clearance_series(record: FlightRecord, present: np.ndarray) -> np.ndarray:
    t = np.asarray(record.t, dtype=float)
    p = np.asarray(record.p, dtype=float)
    best = np.full(t.size, np.inf)
    for obstacle in record.obstacles:
        rows = np.flatnonzero(_active_over_time(obstacle, t))
        if rows.size == 0:
            continue
        xy = p[rows, :, :2]
        sd = np.asarray(obstacle.signed_distance(xy.reshape(-1, 2)), dtype=float).reshape(xy.shape[:2])
        sd = np.where(present[rows], sd, np.inf)
        best[rows] = np.minimum(best[rows], sd.min(axis=1))
    out = best - float(record.agent_radius)
    out[~np.isfinite(out)] = np.nan
    return out


def min_distance_data(record: FlightRecord) -> FigureData:
    """Least inter-agent distance and least obstacle clearance per sample (Fig. 9c).

    ``interagent``: min over pairs of present agents of |p_i - p_j| (NaN with < 2 present);
    ``clearance``: min over present agents and active obstacles of the signed distance minus
    ``agent_radius`` (NaN when no obstacle is active); ``collision_distance`` = 2 * agent_radius.
    """
    present = _present(record.crashed)
    return {
        "t": np.asarray(record.t, dtype=float),
        "interagent": _interagent_series(np.asarray(record.p, dtype=float), present),
        "collision_distance": np.asarray(2.0 * float(record.agent_radius)),
        "clearance": _clearance_series(record, present),
    }


def acceleration_data(record: FlightRecord) -> FigureData:
    """|u_i|: magnitude of the recorded acceleration ``record.u`` per agent (Fig. 9a)."""
    return {"t": np.asarray(record.t, dtype=float), "accel": np.linalg.norm(np.asarray(record.u, dtype=float), axis=-1)}


def speed_scale_data(record: FlightRecord) -> FigureData:
    """Maneuver speed scale s(t) applied by the virtual leader (eq. 12)."""
    return {"t": np.asarray(record.t, dtype=float), "speed_scale": np.asarray(record.speed_scale, dtype=float)}


_DATA: dict[str, Callable[[FlightRecord], FigureData]] = {
    "paths": paths_data,
    "velocities": velocities_data,
    "velocity_error": velocity_error_data,
    "tracking_error": tracking_error_data,
    "min_distance": min_distance_data,
    "acceleration": acceleration_data,
    "speed_scale": speed_scale_data,
}


def figure_data(record: FlightRecord) -> dict[str, FigureData]:
    """The arrays each figure of :data:`FIGURES` plots, by figure name."""
    return {name: fn(record) for name, fn in _DATA.items()}


# =========================================================================== figures


def paths_figure(record: FlightRecord, data: FigureData | None = None) -> Figure:
    """Trajectories, planned paths, virtual leader, formation snapshots and obstacles (Fig. 7a, 8b, 10a)."""
    d = data if data is not None else paths_data(record)
    fig, axes = _new_figure(size=(8.0, 7.0))
    ax = axes[0, 0]
    for k, obstacle in enumerate(record.obstacles):
        style = obstacle_style(obstacle, k)
        patch = PolygonPatch(d[f"obstacle{k}"], closed=True, label=obstacle_label(obstacle, k), zorder=1, **style)
        patch.set_gid(f"paths:obstacle{k}")
        ax.add_patch(patch)
    leaders = d["leader_mask"]
    first = {True: True, False: True}
    for i in range(d["p_xy"].shape[1]):
        lead = bool(leaders[i])
        color = LEADER_COLOR if lead else FOLLOWER_COLOR
        role = "leaders" if lead else "followers"
        show = first[lead]
        first[lead] = False
        (planned,) = ax.plot(
            d["p_star_xy"][:, i, 0],
            d["p_star_xy"][:, i, 1],
            ls="--",
            lw=0.8,
            color=color,
            alpha=0.55,
            label=f"planned ({role})" if show else "_nolegend_",
            zorder=2,
        )
        planned.set_gid(f"paths:p_star_xy:{i}")
        (line,) = ax.plot(
            d["p_xy"][:, i, 0], d["p_xy"][:, i, 1], lw=1.3, color=color, label=role if show else "_nolegend_", zorder=3
        )
        line.set_gid(f"paths:p_xy:{i}")
        ax.plot(d["p_xy"][0, i, 0], d["p_xy"][0, i, 1], "o", mfc="none", mec=color, ms=5, zorder=4)
    (vl,) = ax.plot(d["vl_xy"][:, 0], d["vl_xy"][:, 1], ls=":", lw=1.6, color=VL_COLOR, label="virtual leader")
    vl.set_gid("paths:vl_xy")
    edges = d["edges"]
    for s, k in enumerate(d["snapshot_index"]):
        pts = d["p_xy"][k]
        down = d["snapshot_crashed"][s]
        live = edges[~(down[edges[:, 0]] | down[edges[:, 1]])] if edges.size else edges
        if live.size:  # edges among the agents still flying at that time
            gap = np.full(len(live), np.nan)
            seg_x = np.column_stack((pts[live[:, 0], 0], pts[live[:, 1], 0], gap)).ravel()
            seg_y = np.column_stack((pts[live[:, 0], 1], pts[live[:, 1], 1], gap)).ravel()
            (snap,) = ax.plot(
                seg_x, seg_y, color="0.25", lw=0.7, label="formation snapshots" if s == 0 else "_nolegend_", zorder=5
            )
            snap.set_gid(f"paths:snapshot:{s}")
        ax.scatter(pts[leaders, 0], pts[leaders, 1], s=14, color=LEADER_COLOR, zorder=6)
        ax.scatter(pts[~leaders, 0], pts[~leaders, 1], s=14, color=FOLLOWER_COLOR, zorder=6)
        # The time label goes along the bottom of the axes under its snapshot, on a white box,
        # not on the formation (where it covered the paths).
        label = ax.annotate(
            f"t={d['t'][k]:.4g} s",
            (float(pts[:, 0].mean()), 0.0),
            xycoords=("data", "axes fraction"),
            xytext=(0, 3),
            textcoords="offset points",
            fontsize=7,
            ha="center",
            va="bottom",
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.85},
            zorder=8,
        )
        label.set_gid(f"paths:snapshot_label:{s}")
    if d["crash_xy"].size:
        ax.plot(d["crash_xy"][:, 0], d["crash_xy"][:, 1], "kx", ms=8, mew=2, label="crash", zorder=7)
    span = _xy_span(d, record)
    for k, obstacle in enumerate(record.obstacles):  # keep obstacles too small to see at this scale findable
        poly = d[f"obstacle{k}"]
        if np.ptp(poly, axis=0).max() < SMALL_OBSTACLE * span.max():
            mfc = "none" if _is_sudden(obstacle) else "0.45"
            ax.plot(*poly.mean(axis=0), marker="s", ms=7, mec="0.35", mfc=mfc, ls="none", zorder=7)
    to_scale = span.min() >= MAX_ASPECT_STRETCH**-1 * span.max()
    if to_scale:
        ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    what = "Trajectories and formation snapshots (Fig. 7a, 8b, 10a)"
    ax.set_title(_title(record, what if to_scale else what + ", x and y not to scale"))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="x-small", loc="best")
    return fig


def _xy_span(d: FigureData, record: FlightRecord) -> np.ndarray:
    """(2,) extent in x and y of everything the paths figure draws (at least 1 m)."""
    pts = [d["p_xy"].reshape(-1, 2), d["p_star_xy"].reshape(-1, 2), d["vl_xy"]]
    pts += [d[f"obstacle{k}"] for k in range(len(record.obstacles))]
    allp = np.vstack(pts)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    return np.maximum(np.ptp(allp, axis=0), 1.0) if allp.size else np.ones(2)


def _title(record: FlightRecord, what: str) -> str:
    meta = record.meta if isinstance(record.meta, Mapping) else {}
    tag = " / ".join(str(meta[k]) for k in ("scenario", "method") if meta.get(k))
    return f"{what}\n{tag}" if tag else what


def velocities_figure(record: FlightRecord, data: FigureData | None = None) -> Figure:
    """Speed |v_i|, v_x and v_y of every agent, the virtual leader's speed dotted (Fig. 8c, 10c-f)."""
    d = data if data is not None else velocities_data(record)
    fig, axes = _new_figure(3, 1, size=(8.0, 8.5), sharex=True)
    panels = (("speed", "|v_i| [m/s]"), ("vx", "v_x [m/s]"), ("vy", "v_y [m/s]"))
    for ax, (key, ylabel) in zip(axes[:, 0], panels, strict=True):
        _per_agent_lines(ax, record, d["t"], d[key], f"velocities:{key}")
        if key == "speed":
            (vl,) = ax.plot(d["t"], d["vl_speed"], ls=":", color=VL_COLOR, lw=1.5, label="virtual leader")
            vl.set_gid("velocities:vl_speed")
        _finish_axis(ax, ylabel, legend=key == "speed", xlabel="t [s]" if key == "vy" else None)
    axes[0, 0].set_title(_title(record, "Agent velocities (Fig. 8c, 10c-f)"))
    return fig


def velocity_error_figure(record: FlightRecord, data: FigureData | None = None) -> Figure:
    """|v_i - v_i*| per agent and the total over live agents (Fig. 8d, 8f, 9b)."""
    d = data if data is not None else velocity_error_data(record)
    fig, axes = _new_figure(2, 1, size=(8.0, 6.5), sharex=True)
    _per_agent_lines(axes[0, 0], record, d["t"], d["error"], "velocity_error:error")
    _finish_axis(axes[0, 0], "|v_i - v_i*| [m/s]", xlabel=None)
    (total,) = axes[1, 0].plot(d["t"], d["total"], color="k", lw=1.2, label="total")
    total.set_gid("velocity_error:total")
    _finish_axis(axes[1, 0], "sum_i |v_i - v_i*| [m/s]", legend=False)
    axes[0, 0].set_title(_title(record, "Velocity error (Fig. 8d, 8f, 9b)"))
    return fig


def tracking_error_figure(record: FlightRecord, data: FigureData | None = None) -> Figure:
    """|p_i - p_i*| per agent with the tracking tolerance e_xmax (Fig. 8e, 9d, 10b)."""
    d = data if data is not None else tracking_error_data(record)
    fig, axes = _new_figure()
    ax = axes[0, 0]
    _per_agent_lines(ax, record, d["t"], d["error"], "tracking_error:error")
    tol = ax.axhline(float(d["tolerance"]), color="k", ls="--", lw=1.0, label=f"tolerance {float(d['tolerance']):g} m")
    tol.set_gid("tracking_error:tolerance")
    _finish_axis(ax, "|p_i - p_i*| [m]")
    ax.set_title(_title(record, "Trajectory error (Fig. 8e, 9d, 10b)"))
    return fig


def min_distance_figure(record: FlightRecord, data: FigureData | None = None) -> Figure:
    """Least inter-agent distance (2 r line) and least obstacle clearance (zero line) (Fig. 9c)."""
    d = data if data is not None else min_distance_data(record)
    fig, axes = _new_figure(2, 1, size=(8.0, 6.5), sharex=True)
    top, bottom = axes[0, 0], axes[1, 0]
    (line,) = top.plot(d["t"], d["interagent"], color="tab:purple", lw=1.2, label="min inter-agent distance")
    line.set_gid("min_distance:interagent")
    limit = top.axhline(
        float(d["collision_distance"]), color="tab:red", ls="--", lw=1.0, label="2 x agent radius (collision)"
    )
    limit.set_gid("min_distance:collision_distance")
    _finish_axis(top, "min_ij |p_i - p_j| [m]", xlabel=None)
    (clear,) = bottom.plot(d["t"], d["clearance"], color="tab:brown", lw=1.2, label="min obstacle clearance")
    clear.set_gid("min_distance:clearance")
    zero = bottom.axhline(0.0, color="tab:red", ls="--", lw=1.0, label="contact")
    zero.set_gid("min_distance:zero")
    _finish_axis(bottom, "clearance [m]")
    top.set_title(_title(record, "Minimum distances (Fig. 9c)"))
    return fig


def acceleration_figure(record: FlightRecord, data: FigureData | None = None) -> Figure:
    """|u_i| of every agent (Fig. 9a)."""
    d = data if data is not None else acceleration_data(record)
    fig, axes = _new_figure()
    _per_agent_lines(axes[0, 0], record, d["t"], d["accel"], "acceleration:accel")
    _finish_axis(axes[0, 0], "|u_i| [m/s^2]")
    axes[0, 0].set_title(_title(record, "Acceleration of agents (Fig. 9a)"))
    return fig


def speed_scale_figure(record: FlightRecord, data: FigureData | None = None) -> Figure:
    """The virtual leader's maneuver speed scale s(t) (eq. 12)."""
    d = data if data is not None else speed_scale_data(record)
    fig, axes = _new_figure(size=(8.0, 3.5))
    (line,) = axes[0, 0].plot(d["t"], d["speed_scale"], color=VL_COLOR, lw=1.2)
    line.set_gid("speed_scale:speed_scale")
    _finish_axis(axes[0, 0], "speed scale s [-]", legend=False)
    axes[0, 0].set_title(_title(record, "Virtual-leader speed scale"))
    return fig


FIGURES: dict[str, Callable[..., Figure]] = {
    "paths": paths_figure,
    "velocities": velocities_figure,
    "velocity_error": velocity_error_figure,
    "tracking_error": tracking_error_figure,
    "min_distance": min_distance_figure,
    "acceleration": acceleration_figure,
    "speed_scale": speed_scale_figure,
}


def make_figure(name: str, record: FlightRecord) -> Figure:
    """The figure ``name`` of :data:`FIGURES` for ``record``."""
    try:
        builder = FIGURES[name]
    except KeyError:
        raise ValueError(f"figure: unknown name {name!r}; known: {', '.join(FIGURES)}") from None
    return builder(record)


def write_figures(
    record: FlightRecord, out_dir: str | os.PathLike[str], names: Any = None, dpi: int = 120
) -> dict[str, str]:
    """Write ``<out_dir>/<name>.png`` for each figure (all of :data:`FIGURES` by default).

    Returns:
        ``{name: path}`` in :data:`FIGURES` order.
    """
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    wanted = list(FIGURES) if names is None else list(names)
    unknown = [n for n in wanted if n not in FIGURES]
    if unknown:
        raise ValueError(f"figures: unknown name(s) {', '.join(unknown)}; known: {', '.join(FIGURES)}")
    paths: dict[str, str] = {}
    for name in FIGURES:
        if name not in wanted:
            continue
        fig = FIGURES[name](record, _DATA[name](record))
        path = os.path.join(out_dir, f"{name}.png")
        fig.savefig(path, dpi=dpi)
        paths[name] = path
    return paths


# =========================================================================== comparison


def compare_data(records: Mapping[str, FlightRecord]) -> dict[str, FigureData]:
    """Per method: mean and max over live agents of |p_i - p_i*| (crashed agents masked)."""
    out: dict[str, FigureData] = {}
    for method, record in records.items():
        err = tracking_error_data(record)["error"]
        mean, peak = _mean_max_alive(err)
        out[method] = {"t": np.asarray(record.t, dtype=float), "mean": mean, "max": peak}
    return out


def compare_figure(records: Mapping[str, FlightRecord]) -> Figure:
    """Trajectory error of several methods on the same scenario on one axis (contrast test, Fig. 10b).

    Solid: mean over live agents of |p_i - p_i*|; thin dashed: the worst agent; crosses on a
    dotted vertical: each agent's crash (its error is not counted after it); black dotted: the
    tracking tolerance of the first record.
    """
    data = compare_data(records)
    fig, axes = _new_figure()
    ax = axes[0, 0]
    cycle = iter(("tab:blue", "tab:purple", "tab:olive", "tab:cyan"))
    for method, d in data.items():
        color = METHOD_COLORS.get(method) or next(cycle, "k")
        (mean,) = ax.plot(d["t"], d["mean"], color=color, lw=1.5, label=f"{method}: mean")
        mean.set_gid(f"compare:mean:{method}")
        (peak,) = ax.plot(d["t"], d["max"], color=color, lw=0.8, ls="--", label=f"{method}: max")
        peak.set_gid(f"compare:max:{method}")
        crashes = crash_times(records[method])
        if crashes:  # the error of a crashed agent is masked from then on: mark when it crashed
            times = np.array([c[1] for c in crashes])
            at = np.array([c[2] for c in crashes])
            level = np.where(np.isfinite(d["max"][at]), d["max"][at], np.nanmax(d["max"]))
            (marks,) = ax.plot(
                times, level, ls="none", marker="X", ms=9, mec="k", mfc=color,
                label=f"{method}: {len(crashes)} crashed (uav{', uav'.join(str(c[0] + 1) for c in crashes)})",
            )  # fmt: skip
            marks.set_gid(f"compare:crashes:{method}")
            for when in sorted(set(times.tolist())):
                ax.axvline(when, color=color, lw=0.6, ls=":", alpha=0.8)
    if records:
        first = next(iter(records.values()))
        tol = ax.axhline(float(first.tracking_tolerance), color="k", ls=":", lw=1.0, label="tolerance")
        tol.set_gid("compare:tolerance")
        scen = first.meta.get("scenario") if isinstance(first.meta, Mapping) else None
    else:
        scen = None
    _finish_axis(ax, "|p_i - p_i*| [m]")
    ax.set_title("Trajectory error, contrast test (Fig. 10b)" + (f"\n{scen}" if scen else ""))
    return fig


# =========================================================================== sweeps


def sweep_accuracy_figure(
    accuracy: Mapping[str, Any], title: str = "", notes: Mapping[str, str] | None = None
) -> Figure:
    """Track-accuracy distributions over seeds of several methods side by side (``formation sweep``).

    ``accuracy`` maps a method to its runs' ``track_accuracy_pct`` values. Each method gets a
    box (median, quartiles, whiskers at the 10th and 90th percentiles) and every run as a dot
    (gid ``"sweep_accuracy:<method>"``, x jittered deterministically, y the exact values).
    ``notes`` adds a line under a method's name (e.g. its collision-free count: the accuracy
    counts only agents that have not crashed).
    """
    fig, axes = _new_figure(size=(6.0, 4.5))
    ax = axes[0, 0]
    names = [m for m, values in accuracy.items() if len(values)]
    data = [np.asarray(accuracy[m], dtype=float) for m in names]
    if data:
        box = ax.boxplot(data, whis=(10, 90), showfliers=False, widths=0.5)
        notes = notes or {}
        labels = [
            f"{m}\n({len(v)} runs)" + (f"\n{notes[m]}" if m in notes else "") for m, v in zip(names, data, strict=True)
        ]
        ax.set_xticks(range(1, len(names) + 1), labels)
        for median_line in box["medians"]:
            median_line.set_color("k")
    rng = np.random.default_rng(0)
    cycle = iter(("tab:blue", "tab:purple", "tab:olive", "tab:cyan"))
    for k, (method, values) in enumerate(zip(names, data, strict=True)):
        color = METHOD_COLORS.get(method) or next(cycle, "k")
        x = k + 1 + rng.uniform(-0.15, 0.15, size=values.size)
        (dots,) = ax.plot(x, values, "o", ms=3.5, alpha=0.6, color=color, label=method)
        dots.set_gid(f"sweep_accuracy:{method}")
    ax.set_ylabel("track accuracy [%]")
    ax.grid(True, axis="y", alpha=0.3)
    ax.set_title("Track accuracy over seeds (box: quartiles, whiskers: p10-p90)" + (f"\n{title}" if title else ""))
    return fig


def lines_by_gid(fig: Figure) -> dict[str, Line2D]:
    """Every Line2D of ``fig`` that has a gid, keyed by it (for tests and notebooks)."""
    out: dict[str, Line2D] = {}
    for ax in fig.axes:
        for line in ax.get_lines():
            gid = line.get_gid()
            if gid:
                out[gid] = line
    return out
