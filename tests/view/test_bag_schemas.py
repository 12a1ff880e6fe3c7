"""Bags written by ``formation record`` open directly in Foxglove: every channel of the
MCAP carries a complete ``ros2msg`` schema, dependencies included.

The bag is the one ``formation launch --record`` wrote during the viewed flight (its recorder is
``formation record``'s). Read with the ``mcap`` package alone, every schema must

* hold one ``MSG: pkg/msg/Type`` section for every non-primitive type it references (complete);
* define each type with exactly the fields of the installed message class (names and types,
  from ``get_fields_and_field_types``, the rosidl-generated code -- not the recorder's source);
* hash (RIHS01, computed by rosbags from the schema text alone) to the hash rosidl installed in
  the type's ``.json`` description, which covers the type and all its dependencies;
* decode every recorded message with ``mcap_ros2`` (the decoder a ROS 2 MCAP reader uses).
"""

from __future__ import annotations

import importlib
import json
import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32"}
_PRIMITIVES |= {"uint32", "int64", "uint64", "string", "wstring"}


def _sections(text: str, name: str) -> dict[str, str]:
    parts = text.split("=" * 80 + "\n")
    out = {name: parts[0]}
    for part in parts[1:]:
        header, _, body = part.partition("\n")
        assert header.startswith("MSG: "), header
        dep = header[5:].strip()
        pkg, _, tname = dep.rpartition("/")
        out[f"{pkg.split('/')[0]}/msg/{tname}"] = body
    return out


def _referenced(body: str, package: str) -> set[str]:
    refs = set()
    for line in body.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or "=" in line.split()[1 if len(line.split()) > 1 else 0]:
            continue
        typ = re.sub(r"\[.*\]$", "", line.split()[0])
        typ = re.sub(r"<=\d+$", "", typ)
        if typ in _PRIMITIVES or typ.startswith("string<=") or typ == "time" or typ == "duration":
            continue
        pkg, _, tname = typ.rpartition("/")
        refs.add(f"{pkg.split('/')[0] if pkg else package}/msg/{tname}")
    return refs


def _installed_hash(msgtype: str) -> str | None:
    from ament_index_python.packages import get_package_share_directory

    pkg, _, name = msgtype.split("/")
    path = Path(get_package_share_directory(pkg)) / "msg" / f"{name}.json"
    if not path.is_file():
        return None
    hashes = json.loads(path.read_text())["type_hashes"]
    return next(h["hash_string"] for h in hashes if h["type_name"] == msgtype)


def _ros_field_types(msgtype: str) -> dict[str, str]:
    pkg, _, name = msgtype.split("/")
    cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
    return dict(cls.get_fields_and_field_types())


def test_every_recorded_schema_is_complete(viewed_flight):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    (mcap_file,) = viewed_flight.bag.glob("*.mcap")
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = summary.schemas
        assert {s.name for s in schemas.values()} >= {
            "formation_msgs/msg/AgentState",
            "formation_msgs/msg/NominalFormation",
            "formation_msgs/msg/AccelCommand",  # nests geometry_msgs/Vector3, std_msgs/Header, Auth
            "visualization_msgs/msg/MarkerArray",
        }
        hashed = 0
        for schema in schemas.values():
            assert schema.encoding == "ros2msg", schema.name
            sections = _sections(schema.data.decode(), schema.name)
            store = get_typestore(Stores.EMPTY)
            for typ, body in sections.items():
                missing = _referenced(body, typ.split("/")[0]) - set(sections)
                assert not missing, f"{schema.name}: no definition of {missing} in its schema"
                store.register(get_types_from_msg(body, typ))
            for typ in sections:
                fields = store.fielddefs[typ][1]
                assert [f[0] for f in fields] == list(_ros_field_types(typ)), f"{schema.name}: fields of {typ}"
            expected = _installed_hash(schema.name)
            if expected is not None:
                assert store.hash_rihs01(schema.name) == expected, schema.name
                hashed += 1
        assert hashed >= 5  # every formation_msgs type installs its .json
        decoded = 0
        for _, channel, _message, ros_msg in reader.iter_decoded_messages():
            assert ros_msg is not None, channel.topic
            decoded += 1
        assert decoded == summary.statistics.message_count
