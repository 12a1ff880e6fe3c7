"""``formation animate``: the animation has a legend naming every kind of mark and each obstacle."""

from __future__ import annotations

from pathlib import Path

from formation_bringup.commands.animate import build_animation
from formation_core.figures import obstacle_label
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate

SCENARIO = Path(__file__).resolve().parents[3] / "scenarios" / "phase3.yaml"


def test_the_animation_has_a_legend_with_roles_and_obstacles() -> None:
    record = simulate(load_scenario(SCENARIO), "proposed")
    fig, _, _ = build_animation(record, stride=100)
    legend = fig.axes[0].get_legend()
    assert legend is not None
    texts = [t.get_text() for t in legend.get_texts()]
    for kind in ("leaders", "followers", "planned place", "virtual leader", "crashed"):
        assert kind in texts
    assert [obstacle_label(o, k) for k, o in enumerate(record.obstacles)] == texts[-len(record.obstacles) :]
