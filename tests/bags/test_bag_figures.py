"""``formation plot`` and ``formation animate`` of a recorded flight draw the flight's own data.

The flight of fixture ``recorded_flight`` is plotted from its bag and from its run directory:
the files exist, and the lines of each figure built from the bag carry exactly the arrays
:func:`formation_core.figures.figure_data` gives for the run's own ``trajectory.npz``. The GIF
has one frame per sample (stride 1), or per ``stride`` samples plus the last one.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from bag_support import formation_cmd, ros_env

pytestmark = pytest.mark.ros

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def records(recorded_flight):
    from formation_bringup.bag_reader import load_flight
    from formation_core.record_io import load_trajectory

    run = load_trajectory(recorded_flight.run_dir / "trajectory.npz")
    from_bag = load_flight(recorded_flight.bag, progress=False)
    return run, from_bag


def test_plot_command_writes_the_figure(recorded_flight, tmp_path):
    """The installed entry point, end to end (a separate process)."""
    out = tmp_path / "tracking_error.png"
    res = subprocess.run(
        formation_cmd("plot", str(recorded_flight.bag), "--figure", "tracking_error", "--out", str(out), "--dpi", "60"),
        env=ros_env("plot"),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    data = out.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 5000


@pytest.mark.parametrize(("figure", "source"), [("paths", "run"), ("trajectories", "bag"), ("min_distance", "bag")])
def test_plot_writes_the_figure(recorded_flight, tmp_path, capsys, figure, source):
    from formation_bringup.cli import main

    src = recorded_flight.bag if source == "bag" else recorded_flight.run_dir
    out = tmp_path / f"{figure}.png"
    assert main(["plot", str(src), "--figure", figure, "--out", str(out), "--dpi", "60"]) == 0
    data = out.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 5000
    assert "(31 samples)" in capsys.readouterr().out


def test_plot_rejects_unknown_figure(recorded_flight, capsys):
    from formation_bringup.cli import main

    assert main(["plot", str(recorded_flight.run_dir), "--figure", "nope"]) == 2
    assert "unknown name 'nope'" in capsys.readouterr().err


def test_figures_from_the_bag_plot_the_run_data(records):
    from formation_bringup.commands.plot import render
    from formation_core.figures import figure_data, lines_by_gid

    run, from_bag = records
    want = figure_data(run)
    n = run.p.shape[1]
    checks = {
        "tracking_error": [(f"tracking_error:error:{i}", "error", i) for i in range(n)],
        "velocities": [(f"velocities:speed:{i}", "speed", i) for i in range(n)],
        "min_distance": [("min_distance:interagent", "interagent", None)],
    }
    for name, lines in checks.items():
        fig = render(from_bag, name)
        got = lines_by_gid(fig)
        for gid, key, i in lines:
            assert gid in got, f"{name}: no line {gid} (have {sorted(got)[:5]}...)"
            x, y = got[gid].get_data()
            np.testing.assert_array_equal(np.asarray(x, dtype=float), want[name]["t"], err_msg=gid)
            expected = want[name][key] if i is None else want[name][key][:, i]
            np.testing.assert_array_equal(np.asarray(y, dtype=float), expected, err_msg=gid)
    fig = render(from_bag, "trajectories")  # alias of paths
    got = lines_by_gid(fig)
    for i in range(n):
        x, y = got[f"paths:p_xy:{i}"].get_data()
        np.testing.assert_array_equal(np.column_stack([x, y]), want["paths"]["p_xy"][:, i], err_msg=f"p_xy:{i}")


@pytest.mark.parametrize(("stride", "source"), [(1, "bag"), (7, "run")])
def test_animate_gif_has_a_frame_per_shown_step(recorded_flight, records, tmp_path, capsys, stride, source):
    from formation_bringup.cli import main
    from formation_bringup.commands.animate import frame_indices
    from PIL import Image

    run, _ = records
    samples = run.t.size  # steps + 1
    assert samples == 31
    src = recorded_flight.bag if source == "bag" else recorded_flight.run_dir
    out = tmp_path / "flight.gif"
    argv = ["animate", str(src), "--out", str(out), "--stride", str(stride), "--dpi", "40", "--no-progress"]
    assert main(argv) == 0
    expected = frame_indices(samples, stride)
    assert expected == list(range(0, samples, stride)) + ([samples - 1] if (samples - 1) % stride else [])
    with Image.open(out) as gif:
        assert gif.format == "GIF"
        assert gif.n_frames == len(expected), f"{gif.n_frames} frames, expected {len(expected)} for {samples} samples"
    assert f"{len(expected)} frames of {samples} samples" in capsys.readouterr().out


def test_animate_refuses_mp4_without_ffmpeg(records, tmp_path):
    import shutil

    from formation_bringup.commands.animate import write_animation
    from matplotlib import animation

    run, _ = records
    if animation.writers.is_available("ffmpeg") or shutil.which("ffmpeg"):
        pytest.skip("ffmpeg is installed: MP4 is supported")
    with pytest.raises(ValueError, match="needs ffmpeg"):
        write_animation(run, tmp_path / "flight.mp4", progress=False)
