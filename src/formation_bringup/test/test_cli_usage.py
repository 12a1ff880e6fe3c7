"""What a new user meets first: usage on a typo, --domain where a swarm is joined, the hint on an
empty domain, the console script run without activation, one labelled metrics table."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from formation_bringup.cli import build_parser, parse
from formation_bringup.commands.introspect import empty_domain_hint
from formation_bringup.report import format_metrics

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize(
    ("argv", "usage"),
    [
        (["launch", "x.yaml", "--mdoe", "realtime"], "usage: formation launch"),
        (["simulate", "s.yaml", "--methd", "affine"], "usage: formation simulate"),
    ],
)
def test_a_mistyped_option_prints_the_subcommands_usage(argv, usage, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        parse(build_parser(), argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2
    assert err.startswith(usage) and f"unrecognized arguments: {argv[2]} {argv[3]}" in err


@pytest.mark.parametrize("command", ["record", "play", "topics", "echo"])
def test_commands_that_join_a_swarm_take_a_domain_and_say_so(command, capsys) -> None:
    parser = build_parser()
    with pytest.raises(SystemExit):
        parser.parse_args([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--domain N" in text and "ROS_DOMAIN_ID" in text
    extra = {"play": ["bag"], "echo": ["/t"]}.get(command, [])
    assert parser.parse_args([command, *extra, "--domain", "42"]).domain == 42


def test_only_the_ros_defaults_on_a_domain_get_a_hint(monkeypatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "17")
    hint = empty_domain_hint(["/parameter_events", "/rosout"])
    assert hint is not None and "ROS_DOMAIN_ID=17" in hint and "--domain" in hint
    assert empty_domain_hint([]) is not None
    assert empty_domain_hint(["/rosout", "/formation/virtual_leader"]) is None


def test_the_console_script_runs_without_activation(tmp_path: Path) -> None:
    script = ROOT / "ros2_ws" / "install" / "formation_bringup" / "bin" / "formation"
    if not script.is_file():
        pytest.skip("workspace not built (bash ros2_ws/setup.sh)")
    run = subprocess.run(
        [str(script), "info", "--help"], env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)},
        capture_output=True, text=True, timeout=60, cwd=tmp_path,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "usage: formation info" in run.stdout and "Traceback" not in run.stderr


def test_every_command_prints_the_same_labelled_table() -> None:
    metrics = {"track_accuracy_pct": 81.6174, "collisions": 0, "steps": 400, "wall_time_s": 2.5, "processes": 6}
    text = format_metrics(metrics, extra_keys=["processes", "steps"])
    lines = [line.split() for line in text.splitlines()]
    assert ["track", "accuracy", "[%]", "81.62"] in lines and ["collisions", "0"] in lines
    assert ["RMS", "tracking", "error", "[m]", "-"] in lines  # undefined: a dash
    assert ["processes", "6"] in lines and sum(1 for line in lines if line[0] == "steps") == 1
    assert "track_accuracy_pct" not in text


def test_the_parser_lists_the_figures_without_importing_matplotlib() -> None:
    """``formation --help`` builds every subcommand's parser; the plot parser's figure names are
    written out (no matplotlib or numba import for a usage line; scipy comes with the scenario
    loader) and must stay formation_core.figures' names. ``formation launch`` builds its own
    parser alone."""
    import subprocess
    import sys

    from formation_bringup.commands.plot import FIGURE_NAMES
    from formation_core.figures import FIGURES

    assert tuple(FIGURES) == FIGURE_NAMES
    for only in ("None", "'launch'"):
        probe = (
            f"import sys; from formation_bringup.cli import build_parser; build_parser({only}); "
            "watched = ('matplotlib', 'numba', 'formation_bringup.commands.simulate'); "
            "print(sorted(m for m in watched if m in sys.modules))"
        )
        loaded = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
        assert loaded.returncode == 0, loaded.stderr
        expected = "['formation_bringup.commands.simulate']" if only == "None" else "[]"
        assert loaded.stdout.strip() == expected, (only, loaded.stdout)
