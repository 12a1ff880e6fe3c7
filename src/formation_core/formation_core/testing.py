"""A tiny scenario for tests: 7 agents in the paper's hexagon-like formation, 2 s, one box.

Shared by the test suites of several packages (``formation simulate`` / ``compare`` / ``tune``
end to end, the tuner's unit tests), so they fly the same small set-up. No module of the stack
imports it.
"""

from __future__ import annotations

import copy
from typing import Any

#: Nominal configuration [m] and graph (1-based agent ids), leaders 1-3.
NOMINAL = [[20, 0], [10, 10], [10, -10], [0, 10], [0, -10], [-10, 10], [-10, -10]]
EDGES = [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]


def tiny_scenario(**changes: Any) -> dict[str, Any]:
    """The YAML mapping of the tiny scenario, with top-level keys replaced by ``changes``."""
    data: dict[str, Any] = {
        "name": "tiny",
        "dt": 0.1,
        "duration": 2.0,
        "formation": {"nominal": NOMINAL, "edges": EDGES, "leaders": [1, 2, 3]},
        "initial": {
            "positions": {"random_box": {"min": [-10, -10], "max": [10, 10], "seed": 3}},
            "velocities": {"speed": 15.0},
        },
        "maneuver": [{"t": 0.0}, {"t": 2.0, "b": [30.0, 0.0]}],
        "obstacles": [{"rect": [30, -5, 10, 10], "id": "block"}],
    }
    data.update(copy.deepcopy(changes))
    return copy.deepcopy(data)
