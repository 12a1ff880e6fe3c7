"""Read a bag with rosbags alone (no rclpy) and print what it holds as JSON (run as a script).

    python bag_dump.py BAG

For every topic: type, message count, the sha256 of the content of every message (log-time
order) as decoded by rosbags with the bag's own message definition (:func:`canon`: plain JSON
of the fields; the publisher hashes its messages the same way, so equal hashes mean the
definition is complete and right and the data intact -- the serialized bytes themselves are not
compared, CDR padding bytes are not initialised by the middleware), the recorded QoS
(reliability, durability), and the RIHS01 hash computed from the definition next to the
recorded one. Plus the bag's custom_data, storage identifier and ros2 bag format version.
"""

from __future__ import annotations

import array
import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


def canon(x):
    """A message (rclpy or rosbags) as plain JSON-able data, field by field."""
    if hasattr(x, "get_fields_and_field_types"):
        return {k: canon(getattr(x, k)) for k in x.get_fields_and_field_types()}
    if dataclasses.is_dataclass(x):  # rosbags: constants and __msgtype__ are fields too
        return {
            f.name: canon(getattr(x, f.name))
            for f in dataclasses.fields(x)
            if not f.name.startswith("__") and not f.name.isupper()
        }
    if isinstance(x, (bytes, bytearray)):
        return list(x)
    if isinstance(x, (list, tuple, array.array, np.ndarray)):
        return [canon(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x)
    return x


def content_sha(msg) -> str:
    return hashlib.sha256(json.dumps(canon(msg), sort_keys=True).encode()).hexdigest()


def main() -> int:
    bag = Path(sys.argv[1])
    out: dict = {"topics": {}}
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    out["version"] = meta["version"]
    out["storage"] = meta["storage_identifier"]
    out["custom"] = meta.get("custom_data") or {}
    out["hashes_in_metadata"] = {
        t["topic_metadata"]["name"]: t["topic_metadata"].get("type_description_hash", "")
        for t in meta["topics_with_message_count"]
    }
    with Reader(bag) as reader:
        stores = {}
        for conn in reader.connections:
            store = get_typestore(Stores.EMPTY)
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            stores[conn.id] = store
            out["topics"][conn.topic] = {
                "type": conn.msgtype,
                "count": conn.msgcount,
                "msgdef_format": conn.msgdef.format.name,
                "digest": conn.digest,
                "digest_from_msgdef": store.hash_rihs01(conn.msgtype),
                "qos": [
                    {"reliability": q.reliability.name.lower(), "durability": q.durability.name.lower()}
                    for q in conn.ext.offered_qos_profiles
                ],
                "shas": [],
            }
        for conn, _, raw in reader.messages():
            entry = out["topics"][conn.topic]
            entry["shas"].append(content_sha(stores[conn.id].deserialize_cdr(bytes(raw), conn.msgtype)))
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
