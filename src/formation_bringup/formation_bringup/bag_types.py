"""rosbag2 message definitions, type hashes and QoS of the formation stack's bags.

:func:`message_definition` builds the complete ``ros2msg`` definition of a type the way rosbag2
does (``rosbag2_cpp::LocalMessageDefinitionSource``): the type's own ``.msg`` text from its
package's installed share directory, then every dependency, depth first, each after a line of
80 ``=`` and ``MSG: <type as written>``; plus its RIHS01 type hash (from the ``.json`` rosidl
installs next to the ``.msg``, else computed by ``rosbags``). :func:`qos_to_rosbags` and
:func:`adapted_qos` carry the publishers' QoS into and out of a bag. Part of
:mod:`formation_bringup.bag_reader`.
"""

from __future__ import annotations

import importlib
import json
import re
from collections.abc import Iterable
from functools import cache
from pathlib import Path
from typing import Any

#: Written by the recorder into the bag directory while it records (removed on a clean close):
#: storage plugin and the run's metadata (custom_data), so a killed bag can be repaired.
RECORDING_MARKER = "formation_recording.json"
#: Types recorded by default besides every formation_msgs type.
EXTRA_DEFAULT_TYPES = frozenset(
    {"geometry_msgs/msg/Vector3Stamped", "visualization_msgs/msg/MarkerArray", "rosgraph_msgs/msg/Clock"}
)
STORAGE_SUFFIX = {"mcap": ".mcap", "sqlite3": ".db3"}
MCAP_MAGIC = b"\x89MCAP0\r\n"
DELIMITER = "=" * 80 + "\n"

_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64"}
    | {"uint64", "string", "wstring"}
)


class BagError(ValueError):
    """A bag cannot be read, salvaged or repaired; the message says why."""


def is_default_type(msgtype: str) -> bool:
    """Whether ``formation record`` records a topic of this type when no --topics are given."""
    return msgtype.startswith("formation_msgs/msg/") or msgtype in EXTRA_DEFAULT_TYPES


# =========================================================================== message classes / definitions


def message_class(msgtype: str) -> type:
    """``pkg/msg/Type`` -> the generated rclpy message class."""
    parts = msgtype.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise BagError(f"type {msgtype!r}: expected pkg/msg/Type")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError) as exc:
        raise BagError(f"type {msgtype}: no Python message class installed ({exc})") from None


def _split_type(msgtype: str) -> tuple[str, str, str]:
    parts = msgtype.split("/")
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    raise BagError(f"type {msgtype!r}: expected pkg/Type or pkg/msg/Type")


@cache
def _share_file(msgtype: str, ext: str) -> Path | None:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    pkg, ns, name = _split_type(msgtype)
    try:
        path = Path(get_package_share_directory(pkg)) / ns / f"{name}{ext}"
    except (PackageNotFoundError, ValueError, LookupError):
        return None
    return path if path.is_file() else None


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        typ = match.group(1)
        if typ in _PRIMITIVES:
            continue
        deps.add(typ if "/" in typ else f"{package}/{typ}")
    return sorted(deps)  # std::set order, as rosbag2


@cache
def _jazzy_typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _full_msg_text(msgtype: str) -> str | None:
    """rosbag2's complete ros2msg text from installed .msg files; None if one is missing."""
    seen: set[str] = set()

    def recurse(typ: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"type {msgtype}: definition nests too deeply")
        path = _share_file(typ, ".msg")
        if path is None:
            raise FileNotFoundError(typ)
        text = path.read_text()
        out = text
        for dep in _msg_dependencies(text, _split_type(typ)[0]):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + DELIMITER + f"MSG: {dep}\n" + recurse(dep, depth - 1)
        return out

    try:
        return recurse(msgtype, 50)
    except FileNotFoundError:
        return None


def _hash_from_json(msgtype: str) -> str | None:
    path = _share_file(msgtype, ".json")
    if path is None:
        return None
    try:
        hashes = json.loads(path.read_text()).get("type_hashes", [])
    except (OSError, ValueError):
        return None
    pkg, ns, name = _split_type(msgtype)
    full = f"{pkg}/{ns}/{name}"
    return next((h["hash_string"] for h in hashes if h.get("type_name") == full), None)


def typestore_from_definition(msgtype: str, msgdef: str):
    """A fresh typestore holding ``msgtype`` and its dependencies parsed from ``msgdef``."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(msgdef, msgtype))
    return store


@cache
def message_definition(msgtype: str) -> tuple[str, str]:
    """(complete ros2msg definition, RIHS01 hash) of an installed type, as rosbag2 records them."""
    pkg, ns, name = _split_type(msgtype)
    full = f"{pkg}/{ns}/{name}"
    text = _full_msg_text(full)
    if text is None:  # a dependency without .msg file: rosbags' generated text of the Jazzy type
        store = _jazzy_typestore()
        if full not in store.fielddefs:
            raise BagError(f"type {full}: no .msg file installed and not a ROS 2 Jazzy type")
        text = store.generate_msgdef(full, ros_version=2)[0]
    digest = _hash_from_json(full)
    if digest is None:
        digest = typestore_from_definition(full, text).hash_rihs01(full)
    return text, digest


# =========================================================================== QoS


def qos_to_rosbags(profile) -> Any:
    """rclpy QoSProfile -> rosbags Qos (the enum values are rmw's in both)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def dur(d) -> QosTime:
        ns = int(d.nanoseconds)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    def enum(cls, value, default):
        try:
            return cls(int(value))
        except ValueError:
            return default

    return Qos(
        history=enum(QosHistory, profile.history, QosHistory.UNKNOWN),
        depth=int(profile.depth),
        reliability=enum(QosReliability, profile.reliability, QosReliability.UNKNOWN),
        durability=enum(QosDurability, profile.durability, QosDurability.UNKNOWN),
        deadline=dur(profile.deadline),
        lifespan=dur(profile.lifespan),
        liveliness=enum(QosLiveliness, profile.liveliness, QosLiveliness.UNKNOWN),
        liveliness_lease_duration=dur(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


#: the deepest history :func:`adapted_qos` gives a recorder's reader
MAX_DEPTH = 10000


def adapted_qos(offered: Iterable[Any], min_depth: int = 100):
    """The QoSProfile that matches every offered profile (rclpy QoSProfile or rosbags Qos).

    Reliable only if every publisher is reliable, transient-local only if every publisher is
    (latched topics then reach late joiners), keep-last with a depth of at least ``min_depth``
    and the publishers' depths summed (at most ``MAX_DEPTH``): a reader's history of a keyless
    topic is shared by all its writers (``/formation/alarms`` has one per node).
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    offered = list(offered)

    def value(x, name: str) -> int:
        v = getattr(x, name)
        return int(getattr(v, "value", v))

    reliable = bool(offered) and all(value(x, "reliability") == ReliabilityPolicy.RELIABLE.value for x in offered)
    latched = bool(offered) and all(value(x, "durability") == DurabilityPolicy.TRANSIENT_LOCAL.value for x in offered)
    depth = min(MAX_DEPTH, max(min_depth, sum(int(x.depth) for x in offered)))
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


# =========================================================================== reading
