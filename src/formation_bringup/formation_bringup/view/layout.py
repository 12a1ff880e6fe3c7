"""The shipped Foxglove layout, built with ``foxglove.layouts``.

Left: the 3-D panel on ``/view/scene`` and ``/view/transforms`` (frame ``map``, top-down).
Right, top to bottom: a plot of every agent's tracking error |p_i - p_i*| and the swarm's track
accuracy so far; a plot of every agent's closest-neighbour distance and obstacle clearance;
the status table (``/view/metrics.agents``: role, status, errors per agent); a State
Transitions panel of every agent's status. ``formation view --write-layout FILE`` writes it;
``docs/foxglove/formation_layout.json`` is this output (a test keeps them equal).
"""

from __future__ import annotations

from pathlib import Path

import foxglove.layouts as fl

from formation_bringup.view.channels import METRICS, SCENE, TRANSFORMS

MAX_AGENTS_PLOTTED = 7  # the shipped scenarios' swarm size; more agents: add series in the app


def _per_agent(field: str, label: str, agents: int) -> list:
    return [
        fl.PlotSeries(value=f"{METRICS}.agents[:]{{id=={i}}}.{field}", label=f"uav{i} {label}")
        for i in range(1, agents + 1)
    ]


def build_layout(agents: int = MAX_AGENTS_PLOTTED) -> fl.Layout:
    three_d = fl.ThreeDeePanel(
        title="swarm (map)",
        config=fl.ThreeDeeConfig(
            follow_tf="map",
            fixed_frame="map",
            follow_mode="follow-none",
            topics={
                SCENE: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                TRANSFORMS: fl.BaseRendererBaseSettings(visible=True),
            },
            layers={"grid": fl.BaseRendererGridLayerSettings(size=2000, divisions=40)},
        ),
    )
    tracking = fl.PlotPanel(
        title="tracking error [m] and track accuracy so far [%]",
        config=fl.PlotConfig(
            paths=[
                *_per_agent("tracking_error", "error", agents),
                fl.PlotSeries(value=f"{METRICS}.swarm.track_accuracy_pct", label="accuracy so far [%]"),
            ],
            show_legend=True,
            legend_display="left",
        ),
    )
    closest = fl.PlotPanel(
        title="closest neighbour and obstacle clearance [m]",
        config=fl.PlotConfig(
            paths=[
                *_per_agent("closest_neighbour", "closest neighbour", agents),
                *_per_agent("obstacle_clearance", "obstacle clearance", agents),
                fl.PlotSeries(value=f"{METRICS}.swarm.min_interagent_distance", label="swarm min distance"),
            ],
            show_legend=True,
            legend_display="left",
        ),
    )
    table = fl.TablePanel(title="agents", config=fl.TableConfig(topic_path=f"{METRICS}.agents"))
    transitions = fl.StateTransitionsPanel(
        title="status",
        config=fl.StateTransitionsConfig(
            paths=[
                fl.StateTransitionsSeries(value=f"{METRICS}.agents[:]{{id=={i}}}.status", label=f"uav{i}")
                for i in range(1, agents + 1)
            ]
        ),
    )
    right = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(proportion=1, content=tracking),
            fl.SplitItem(proportion=1, content=closest),
            fl.SplitItem(proportion=1, content=table),
            fl.SplitItem(proportion=1, content=transitions),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[fl.SplitItem(proportion=3, content=three_d), fl.SplitItem(proportion=2, content=right)],
        )
    )


def layout_json(agents: int = MAX_AGENTS_PLOTTED) -> str:
    import json

    return json.dumps(json.loads(build_layout(agents).to_json()), indent=1) + "\n"


def write_layout(path: str | Path, agents: int = MAX_AGENTS_PLOTTED) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(layout_json(agents))
