"""``formation animate``: an animation of a flight (GIF; MP4 when ffmpeg is installed).

    formation animate BAG|RUN_DIR --out flight.gif [--stride N] [--fps F] [--view follow|full]

One frame per ``stride`` samples (frames ``0, N, 2N, ...`` and always the last sample): agents
(leaders red, followers blue, crashed grey crosses) with their recent trails, their planned
places p_i*(t) as hollow circles, the formation graph, the virtual leader and the obstacles
active at that time. ``--view follow`` (default) keeps a window around the formation,
``--view full`` shows the whole flight area. Drawn with matplotlib's ``FuncAnimation`` and the
Pillow writer, with a progress bar.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

DEFAULT_MAX_FRAMES = 400


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("animate", help="animate a flight (bag or run directory) into a GIF (or MP4 with ffmpeg)")
    p.add_argument("source", help="bag directory / .mcap / .db3, run directory or trajectory.npz")
    p.add_argument("--out", default="flight.gif", metavar="FILE", help="flight.gif (default) or .mp4 (needs ffmpeg)")
    p.add_argument(
        "--stride",
        type=int,
        default=None,
        help=f"samples per frame (default: 1, or more to keep at most {DEFAULT_MAX_FRAMES} frames)",
    )
    p.add_argument("--fps", type=float, default=None, help="frames per second (default: real time, at most 25)")
    p.add_argument("--dpi", type=int, default=80, help="resolution (default 80)")
    p.add_argument("--trail", type=float, default=3.0, metavar="S", help="trail length [s] (default 3)")
    p.add_argument("--view", choices=("follow", "full"), default="follow", help="camera (default follow)")
    p.add_argument(
        "--mode", choices=("lockstep", "realtime"), default=None, help="bag time mode (default: from the bag)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def frame_indices(num_samples: int, stride: int) -> list[int]:
    """Sample indices shown: 0, stride, 2 stride, ... and the last sample."""
    if num_samples < 1:
        return []
    frames = list(range(0, num_samples, max(1, stride)))
    if frames[-1] != num_samples - 1:
        frames.append(num_samples - 1)
    return frames


def default_stride(num_samples: int, max_frames: int = DEFAULT_MAX_FRAMES) -> int:
    return max(1, math.ceil(num_samples / max_frames))


def _limits(points: np.ndarray, margin: float) -> tuple[float, float, float, float]:
    lo = np.nanmin(points, axis=0)
    hi = np.nanmax(points, axis=0)
    return lo[0] - margin, hi[0] + margin, lo[1] - margin, hi[1] + margin


def build_animation(record, stride: int = 1, fps: float = 10.0, trail: float = 3.0, view: str = "follow"):
    """(Figure, FuncAnimation, frame indices) of a FlightRecord; nothing is rendered yet."""
    from formation_core.figures import FOLLOWER_COLOR, LEADER_COLOR, VL_COLOR, obstacle_label, obstacle_style
    from matplotlib.animation import FuncAnimation
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon as PolygonPatch

    t = np.asarray(record.t, dtype=float)
    p = np.asarray(record.p, dtype=float)[:, :, :2]
    p_star = np.asarray(record.p_star, dtype=float)[:, :, :2]
    vl = np.asarray(record.vl_p, dtype=float)[:, :2]
    crashed = np.asarray(record.crashed, dtype=bool)
    K, n = p.shape[:2]
    frames = frame_indices(K, stride)
    leaders = set(record.leaders)
    colors = [LEADER_COLOR if i in leaders else FOLLOWER_COLOR for i in range(n)]
    dt = float(np.median(np.diff(t))) if K > 1 else 1.0
    trail_n = max(1, round(trail / dt)) if dt > 0 else 1
    edges = [tuple(e) for e in record.edges]

    fig = Figure(figsize=(7.0, 5.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.set_aspect("equal", adjustable="datalim" if view == "full" else "box")
    scen = record.meta.get("scenario") if isinstance(record.meta, dict) else None
    ax.set_title(f"{scen or 'flight'} [{record.meta.get('method', '') if isinstance(record.meta, dict) else ''}]")

    obstacle_patches = []
    for k, obstacle in enumerate(record.obstacles):
        polygon = np.asarray(obstacle.as_polygon(64), dtype=float)
        patch = PolygonPatch(polygon, closed=True, label=obstacle_label(obstacle, k), **obstacle_style(obstacle, k))
        ax.add_patch(patch)
        obstacle_patches.append((obstacle, patch))
    for i in range(n):  # planned paths, faint
        ax.plot(p_star[:, i, 0], p_star[:, i, 1], color=colors[i], lw=0.5, ls="--", alpha=0.25)
    graph = LineCollection([], colors="0.4", linewidths=0.8)
    ax.add_collection(graph)
    trails = [ax.plot([], [], color=colors[i], lw=1.2)[0] for i in range(n)]
    planned = ax.scatter(p_star[0, :, 0], p_star[0, :, 1], s=60, facecolors="none", edgecolors=colors, lw=1.0)
    agents = ax.scatter(p[0, :, 0], p[0, :, 1], s=30, c=colors, zorder=3)
    wrecks = ax.scatter([], [], s=50, marker="x", c="0.3", zorder=3)
    (leader_vl,) = ax.plot([], [], marker="*", ms=10, color=VL_COLOR, ls="none", label="virtual leader")
    clock = ax.text(0.02, 0.96, "", transform=ax.transAxes, va="top", fontsize=9)
    # The legend: one entry per kind of mark (the artists above change every frame), and the obstacles.
    kinds = [
        Line2D([], [], ls="none", marker="o", ms=6, color=LEADER_COLOR, label="leaders"),
        Line2D([], [], ls="none", marker="o", ms=6, color=FOLLOWER_COLOR, label="followers"),
        Line2D([], [], ls="none", marker="o", ms=8, mfc="none", mec="0.3", label="planned place"),
        Line2D([], [], ls="--", lw=0.8, color="0.5", label="planned path"),
        Line2D([], [], ls="-", lw=0.8, color="0.4", label="formation graph"),
        Line2D([], [], ls="none", marker="x", ms=7, color="0.3", label="crashed"),
        leader_vl,
    ]
    # outside the axes, on the right: in the follow view anything inside would hide the flight
    ax.legend(
        handles=kinds + [patch for _, patch in obstacle_patches],
        fontsize="x-small",
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        borderaxespad=0.0,
    )
    fig.subplots_adjust(left=0.1, right=0.74)

    if view == "full":
        pts = [p.reshape(-1, 2), p_star.reshape(-1, 2), vl]
        pts += [np.asarray(o.as_polygon(16), dtype=float) for o in record.obstacles]
        x0, x1, y0, y1 = _limits(np.vstack(pts), 5.0)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        half = None
    else:
        # window: the formation's usual size (90th percentile over time of the live agents' spread,
        # planned places included), so a wreck left behind does not zoom the camera out
        spans = []
        for k in range(K):
            alive = ~crashed[k]
            if alive.any():
                pts = np.concatenate([p[k, alive], p_star[k, alive]])
                spans.append(float(np.nanmax(np.ptp(pts, axis=0))))
        half = 0.5 * float(np.percentile(spans, 90) if spans else 1.0) * 1.3 + 10.0

    def update(k: int):
        alive = ~crashed[k]
        agents.set_offsets(p[k][alive] if alive.any() else np.empty((0, 2)))
        agents.set_color([c for c, a in zip(colors, alive, strict=True) if a])
        wrecks.set_offsets(p[k][~alive] if (~alive).any() else np.empty((0, 2)))
        planned.set_offsets(p_star[k])
        lo = max(0, k - trail_n)
        for i, line in enumerate(trails):
            line.set_data(p[lo : k + 1, i, 0], p[lo : k + 1, i, 1])
        graph.set_segments([(p[k, i], p[k, j]) for i, j in edges if alive[i] and alive[j]])
        leader_vl.set_data([vl[k, 0]], [vl[k, 1]])
        for obstacle, patch in obstacle_patches:
            patch.set_visible(bool(obstacle.active(t[k])))
        clock.set_text(f"t = {t[k]:6.2f} s   step {k}/{K - 1}   alive {int(alive.sum())}/{n}")
        if half is not None:
            cx, cy = np.nanmean(p[k][alive] if alive.any() else p[k], axis=0)
            ax.set_xlim(cx - half, cx + half)
            ax.set_ylim(cy - half, cy + half)
        return [agents, wrecks, planned, graph, leader_vl, clock, *trails]

    anim = FuncAnimation(fig, update, frames=frames, interval=1000.0 / fps, blit=False, repeat=False)
    return fig, anim, frames


def write_animation(
    record,
    out: str | Path,
    stride: int | None = None,
    fps: float | None = None,
    dpi: int = 80,
    trail: float = 3.0,
    view: str = "follow",
    progress: bool = True,
) -> int:
    """Render the animation of ``record`` to ``out`` (.gif, or .mp4 with ffmpeg); returns the frame count."""
    from matplotlib import animation
    from tqdm import tqdm

    out = Path(out)
    K = int(np.asarray(record.t).size)
    stride = stride if stride is not None else default_stride(K)
    if stride < 1:
        raise ValueError(f"--stride: must be >= 1, got {stride}")
    dt = float(np.median(np.diff(record.t))) if K > 1 else 0.1
    fps = fps if fps is not None else min(25.0, 1.0 / (dt * stride))
    if not fps > 0:
        raise ValueError(f"--fps: must be > 0, got {fps}")
    suffix = out.suffix.lower()
    if suffix == ".gif":
        writer = animation.PillowWriter(fps=fps)
    elif suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ValueError("--out: MP4 needs ffmpeg, which is not installed; write a .gif instead")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        raise ValueError(f"--out: expected a .gif or .mp4 file, got {out.name}")
    _, anim, frames = build_animation(record, stride=stride, fps=fps, trail=trail, view=view)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tqdm(
        total=len(frames), desc=f"animating {out.name}", unit="frame", file=sys.stderr, disable=not progress
    ) as bar:
        anim.save(str(out), writer=writer, dpi=dpi, progress_callback=lambda i, total: bar.update(1))
    return len(frames)


def run(args: argparse.Namespace) -> int:
    from formation_bringup.bag_reader import BagError, load_flight

    try:
        record = load_flight(args.source, progress=not args.no_progress, mode=args.mode)
    except BagError as exc:
        print(f"formation animate: error: {exc}", file=sys.stderr)
        return 2
    count = write_animation(
        record,
        args.out,
        stride=args.stride,
        fps=args.fps,
        dpi=args.dpi,
        trail=args.trail,
        view=args.view,
        progress=not args.no_progress,
    )
    print(f"formation animate: {count} frames of {record.t.size} samples -> {args.out}")
    return 0
