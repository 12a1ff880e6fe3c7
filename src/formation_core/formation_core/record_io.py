"""Save and load a :class:`~formation_core.result.FlightRecord` as one ``.npz`` file.

Layout of ``trajectory.npz`` (written by ``formation simulate``; no pickles, so
``numpy.load(path)`` with the default ``allow_pickle=False`` reads it):

* every array field of the record under its own name (:data:`ARRAY_FIELDS`: ``t``, ``p``,
  ``v``, ``u``, ``p_star``, ``v_star``, ``crashed``, ``vl_p``, ``vl_v``, ``speed_scale``,
  ``nominal``, and any array field added to FlightRecord later);
* ``leaders`` (L,) int64 and ``edges`` (E, 2) int64, 0-based;
* ``agent_radius``, ``tracking_tolerance``: 0-d float64;
* ``obstacles``: JSON text of the list of ``obstacle.to_spec()`` mappings
  (the scenario-file forms of ``docs/scenarios.md``, activity windows included);
* ``meta``: JSON text of ``record.meta``;
* ``format_version``: 0-d int.

Floats go through JSON with ``repr`` precision, so :func:`load_trajectory` of
:func:`save_trajectory` reproduces the record exactly (arrays bit for bit).
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from formation_core.errors import FormationError
from formation_core.obstacles import obstacle_from_spec
from formation_core.result import FlightRecord

__all__ = ["ARRAY_FIELDS", "FORMAT_VERSION", "load_trajectory", "save_trajectory"]

FORMAT_VERSION = 1

# FlightRecord fields stored in a form of their own; every other field is an array stored as is
_SPECIAL_FIELDS = ("leaders", "edges", "obstacles", "agent_radius", "tracking_tolerance", "meta")
ARRAY_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(FlightRecord) if f.name not in _SPECIAL_FIELDS)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _json_text(value: Any, where: str) -> str:
    try:
        return json.dumps(value, default=_json_default, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise FormationError(f"record.{where}: cannot be written as JSON ({exc})") from None


def save_trajectory(record: FlightRecord, path: str | os.PathLike[str]) -> str:
    """Write ``record`` to ``path`` (exactly that name; ``.npz`` is not appended).

    Returns:
        The path written, as a string.
    """
    path = os.fspath(path)
    arrays: dict[str, np.ndarray] = {name: np.asarray(getattr(record, name)) for name in ARRAY_FIELDS}
    arrays["leaders"] = np.asarray(list(record.leaders), dtype=np.int64).reshape(-1)
    arrays["edges"] = np.asarray([tuple(e) for e in record.edges], dtype=np.int64).reshape(-1, 2)
    arrays["agent_radius"] = np.asarray(float(record.agent_radius))
    arrays["tracking_tolerance"] = np.asarray(float(record.tracking_tolerance))
    arrays["obstacles"] = np.asarray(_json_text([o.to_spec() for o in record.obstacles], "obstacles"))
    arrays["meta"] = np.asarray(_json_text(dict(record.meta), "meta"))
    arrays["format_version"] = np.asarray(FORMAT_VERSION)
    with open(path, "wb") as handle:
        np.savez_compressed(handle, **arrays)
    return path


def _obstacles_from_json(text: str) -> list[Any]:
    specs = json.loads(text)
    out = []
    for k, spec in enumerate(specs):
        obstacle = obstacle_from_spec(spec, f"obstacles[{k}]")
        if isinstance(spec, Mapping) and "id" not in spec:  # unnamed in the record: keep it unnamed
            obstacle = dataclasses.replace(obstacle, id="")
        out.append(obstacle)
    return out


def load_trajectory(path: str | os.PathLike[str]) -> FlightRecord:
    """Read a file written by :func:`save_trajectory` back into a FlightRecord.

    Raises:
        FormationError: unreadable file, missing entry or unknown format version
            (the message names the file and the entry).
    """
    path = os.fspath(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise FormationError(f"{path}: cannot read trajectory file ({exc})") from None
    with data:
        needed = (*ARRAY_FIELDS, "leaders", "edges", "agent_radius", "tracking_tolerance", "obstacles", "meta")
        missing = [name for name in needed if name not in data.files]
        if missing:
            raise FormationError(f"{path}: not a trajectory file, missing {', '.join(missing)}")
        version = int(data["format_version"]) if "format_version" in data.files else FORMAT_VERSION
        if version != FORMAT_VERSION:
            raise FormationError(f"{path}: format_version {version} is not supported (expected {FORMAT_VERSION})")
        arrays = {name: np.array(data[name]) for name in ARRAY_FIELDS}
        leaders = [int(i) for i in data["leaders"].tolist()]
        edges = [(int(i), int(j)) for i, j in data["edges"].tolist()]
        radius = float(data["agent_radius"])
        tolerance = float(data["tracking_tolerance"])
        obstacles = _obstacles_from_json(str(data["obstacles"][()]))
        meta = json.loads(str(data["meta"][()]))
    return FlightRecord(
        leaders=leaders,
        edges=edges,
        obstacles=obstacles,
        agent_radius=radius,
        tracking_tolerance=tolerance,
        meta=meta,
        **arrays,
    )
