"""SciPy on demand: what the numeric core needs to know about SciPy objects without importing it.

Every node of the swarm imports the numeric core when it starts, and ``scipy.sparse``,
``scipy.spatial``, ``scipy.linalg`` and ``scipy.ndimage`` took about 0.4 s of each process's
1.1 s import (``python -X importtime -c "import agent_node.node"``), for a 7-agent swarm that
never builds a k-d tree or a sparse matrix. The modules of ``formation_core`` therefore import
SciPy inside the functions that use it (large swarms, the planner's checks, the sensor filter's
Riccati equation), and test for SciPy's types here.
"""

from __future__ import annotations

import sys
from typing import Any


def is_sparse(x: Any) -> bool:
    """Whether ``x`` is a ``scipy.sparse`` matrix or array. Without importing SciPy: an object
    of ``scipy.sparse`` exists only once that module is loaded."""
    sparse = sys.modules.get("scipy.sparse")
    return sparse is not None and bool(sparse.issparse(x))
