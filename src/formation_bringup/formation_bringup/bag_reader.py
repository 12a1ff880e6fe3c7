"""rosbag2 bags of the formation stack: message definitions, reading, salvage, repair, analysis.

Shared by ``formation record`` (definitions, repair), ``formation analyze`` / ``plot`` /
``animate`` (reading a flight back) and ``formation play`` (raw messages with their QoS).

* :func:`message_definition` builds the complete ``ros2msg`` definition of a type the way
  rosbag2 does (``rosbag2_cpp::LocalMessageDefinitionSource``): the type's own ``.msg`` text from
  its package's installed share directory, then every dependency, depth first, each after a
  line of 80 ``=`` and ``MSG: <type as written>``; plus its RIHS01 type hash (from the
  ``.json`` rosidl installs next to the ``.msg``, else computed by ``rosbags``).
* :func:`open_bag` reads a bag directory (or a bare ``.mcap`` / ``.db3`` file) through
  ``rosbags``. A bag whose recorder was killed has no ``metadata.yaml`` (and, for MCAP, no
  summary or footer): it is *salvaged* instead -- the MCAP records are scanned up to the last
  complete one, the SQLite database is read from a copy (which rolls a hot journal back) --
  without touching the bag. :func:`repair_bag` rewrites such a bag in place into a complete
  one (``formation record --repair``), keeping the damaged file as ``<file>.damaged``.
* :func:`flight_log_from_bag` feeds a :class:`formation_ros.flight_log.FlightLog` from a bag:
  the planner's latched ``/formation/nominal`` carries nominal, graph, stress, agent radius and
  tolerance, so the bag alone is enough; :func:`load_flight` returns the FlightRecord of a bag
  or of a run directory (``trajectory.npz``).

Message payloads stay the raw CDR bytes the publishers sent; decoding uses the generated rclpy
classes (``rclpy.serialization.deserialize_message``), so a bag decodes exactly as the topic did.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import re
import shutil
import sqlite3
import struct
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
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


def adapted_qos(offered: Iterable[Any], min_depth: int = 100):
    """The QoSProfile that matches every offered profile (rclpy QoSProfile or rosbags Qos).

    Reliable only if every publisher is reliable, transient-local only if every publisher is
    (latched topics then reach late joiners), keep-last with a depth of at least ``min_depth``
    and every publisher's depth.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    offered = list(offered)

    def value(x, name: str) -> int:
        v = getattr(x, name)
        return int(getattr(v, "value", v))

    reliable = bool(offered) and all(value(x, "reliability") == ReliabilityPolicy.RELIABLE.value for x in offered)
    latched = bool(offered) and all(value(x, "durability") == DurabilityPolicy.TRANSIENT_LOCAL.value for x in offered)
    depth = max([min_depth, *[int(x.depth) for x in offered]])
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


# =========================================================================== reading


@dataclass
class BagTopic:
    """One topic of a bag."""

    name: str
    msgtype: str
    count: int
    msgdef: str = ""
    digest: str = ""
    qos: list = field(default_factory=list)  # rosbags Qos of the recorded publishers


@dataclass
class Bag:
    """An opened bag: topics, custom metadata and a message iterator (log-time order)."""

    path: Path
    storage: str
    topics: dict[str, BagTopic]
    custom: dict[str, str]
    message_count: int
    salvaged: bool
    _messages: Callable[[set[str] | None], Iterator[tuple[str, int, bytes]]]

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time [ns], raw CDR bytes) in log-time order, optionally of some topics only."""
        return self._messages(None if topics is None else set(topics))


def _storage_file(path: Path) -> tuple[Path, str]:
    """The storage file of a bag directory or file and its plugin name."""
    if path.is_file():
        for storage, suffix in STORAGE_SUFFIX.items():
            if path.suffix == suffix:
                return path, storage
        raise BagError(f"{path}: not an .mcap or .db3 file")
    if not path.is_dir():
        raise BagError(f"{path}: no such bag")
    meta = path / "metadata.yaml"
    if meta.is_file():
        import yaml

        with contextlib.suppress(Exception):
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            files = [path / Path(p).name for p in info["relative_file_paths"]]
            if files and files[0].is_file():
                return files[0], str(info["storage_identifier"])
    found = sorted(p for suffix in STORAGE_SUFFIX.values() for p in path.glob(f"*{suffix}"))
    if not found:
        raise BagError(f"{path}: no .mcap or .db3 storage file in the bag directory")
    if len(found) > 1:
        raise BagError(f"{path}: several storage files ({', '.join(p.name for p in found)}); split bags unsupported")
    storage = next(s for s, suffix in STORAGE_SUFFIX.items() if found[0].suffix == suffix)
    return found[0], storage


def _marker_custom(bag_dir: Path) -> dict[str, str]:
    marker = bag_dir / RECORDING_MARKER
    if not marker.is_file():
        return {}
    try:
        data = json.loads(marker.read_text())
    except (OSError, ValueError):
        return {}
    return {str(k): str(v) for k, v in dict(data.get("custom_data", {})).items()}


def _open_rosbags(path: Path) -> Bag:
    from rosbags.rosbag2 import Reader

    reader = Reader(path)
    reader.open()
    try:
        by_topic: dict[str, list] = {}
        for conn in reader.connections:
            by_topic.setdefault(conn.topic, []).append(conn)
        topics = {}
        for name, conns in by_topic.items():
            c0 = conns[0]
            topics[name] = BagTopic(
                name=name,
                msgtype=c0.msgtype,
                count=sum(c.msgcount for c in conns),
                msgdef=c0.msgdef.data,
                digest=c0.digest,
                qos=list(getattr(c0.ext, "offered_qos_profiles", [])),
            )
        meta = getattr(reader.storage, "metadata", None)
        custom = dict(getattr(meta, "custom", None) or {})
        storage = "mcap" if str(path).endswith(".mcap") else "sqlite3" if str(path).endswith(".db3") else ""
        if not storage:
            storage = _storage_file(path)[1]
        count = reader.message_count
    except BaseException:
        reader.close()
        raise
    reader.close()

    def messages(wanted: set[str] | None) -> Iterator[tuple[str, int, bytes]]:
        with Reader(path) as rd:
            conns = [c for c in rd.connections if wanted is None or c.topic in wanted]
            if not conns:
                return
            for conn, timestamp, data in rd.messages(connections=conns):
                yield conn.topic, int(timestamp), bytes(data)

    return Bag(Path(path), storage, topics, custom, count, False, messages)


# --------------------------------------------------------------------------- salvage


@dataclass
class _Salvage:
    storage: str
    file: Path
    topics: dict[int, BagTopic]  # by connection id
    messages: list[tuple[int, int, bytes]]  # (connection id, log time, data), log-time order
    complete: bool  # the storage file was whole (footer / metadata present)
    note: str = ""


def _u16(b: bytes, o: int) -> tuple[int, int]:
    return struct.unpack_from("<H", b, o)[0], o + 2


def _u32(b: bytes, o: int) -> tuple[int, int]:
    return struct.unpack_from("<I", b, o)[0], o + 4


def _u64(b: bytes, o: int) -> tuple[int, int]:
    return struct.unpack_from("<Q", b, o)[0], o + 8


def _str(b: bytes, o: int) -> tuple[str, int]:
    n, o = _u32(b, o)
    return bytes(b[o : o + n]).decode(), o + n


def _string_map(b: bytes, o: int) -> tuple[dict[str, str], int]:
    size, o = _u32(b, o)
    end = o + size
    out = {}
    while o < end:
        k, o = _str(b, o)
        v, o = _str(b, o)
        out[k] = v
    return out, end


def _salvage_mcap(path: Path) -> _Salvage:
    """Scan an MCAP file record by record up to the last complete one (no summary needed)."""
    from rosbags.rosbag2.metadata import parse_qos
    from rosbags.rosbag2.storage_mcap import DECOMPRESSORS

    data = memoryview(path.read_bytes())
    if bytes(data[:8]) != MCAP_MAGIC:
        raise BagError(f"{path}: not an MCAP file (bad magic)")
    schemas: dict[int, tuple[str, str, str]] = {}
    channels: dict[int, tuple[int, str, str, dict[str, str]]] = {}
    messages: list[tuple[int, int, bytes]] = []
    notes: list[str] = []
    complete = False

    def records(buf: memoryview, start: int, nested: bool) -> bool:
        """Handle every whole record of buf from start; True when the footer was reached."""
        pos = start
        while pos + 9 <= len(buf):
            op = buf[pos]
            length = struct.unpack_from("<Q", buf, pos + 1)[0]
            body_start = pos + 9
            end = body_start + length
            if end > len(buf):
                notes.append(f"truncated record at byte {pos}")
                return False
            body = buf[body_start:end]
            if op == 0x03:  # schema
                sid, o = _u16(body, 0)
                name, o = _str(body, o)
                enc, o = _str(body, o)
                sdata, o = _str(body, o)
                schemas[sid] = (name, enc, sdata)
            elif op == 0x04:  # channel
                cid, o = _u16(body, 0)
                sid, o = _u16(body, o)
                topic, o = _str(body, o)
                enc, o = _str(body, o)
                meta, o = _string_map(body, o)
                channels[cid] = (sid, topic, enc, meta)
            elif op == 0x05:  # message
                cid, o = _u16(body, 0)
                o += 4  # sequence
                log_time, o = _u64(body, o)
                o += 8  # publish time
                messages.append((cid, log_time, bytes(body[o:])))
            elif op == 0x06 and not nested:  # chunk
                o = 16  # message start / end time
                size, o = _u64(body, o)
                o += 4  # crc
                compression, o = _str(body, o)
                size_compressed, o = _u64(body, o)
                payload = bytes(body[o : o + size_compressed])
                try:
                    inner = DECOMPRESSORS[compression](payload, size)
                except KeyError:
                    notes.append(f"chunk with unsupported compression {compression!r} skipped")
                else:
                    records(memoryview(inner), 0, True)
            elif op == 0x02 and not nested:  # footer
                return True
            pos = end
        if not nested and pos < len(buf):
            notes.append(f"{len(buf) - pos} trailing bytes")
        return False

    complete = records(data, 8, False)
    if not complete:
        notes.insert(0, "MCAP not closed: no summary or footer")
    topics: dict[int, BagTopic] = {}
    counts: dict[int, int] = {}
    for cid, _, _ in messages:
        counts[cid] = counts.get(cid, 0) + 1
    for cid, (sid, topic, enc, meta) in sorted(channels.items()):
        if enc != "cdr":
            continue
        name, _, sdata = schemas.get(sid, ("", "", ""))
        qos = parse_qos(meta.get("offered_qos_profiles", "")) if meta.get("offered_qos_profiles") else []
        topics[cid] = BagTopic(topic, name, counts.get(cid, 0), sdata, "", qos)
    messages = [m for m in messages if m[0] in topics]
    messages.sort(key=lambda m: m[1])  # stable: same-time messages keep file order
    return _Salvage("mcap", path, topics, messages, complete, "; ".join(notes))


def _salvage_sqlite3(path: Path) -> _Salvage:
    """Read a rosbag2 SQLite database from a copy (opening the copy rolls a hot journal back)."""
    from rosbags.rosbag2.metadata import parse_qos

    with tempfile.TemporaryDirectory(prefix="formation-salvage-") as tmp:
        copy = Path(tmp) / path.name
        shutil.copy2(path, copy)
        for suffix in ("-journal", "-wal", "-shm"):
            side = path.with_name(path.name + suffix)
            if side.exists():
                shutil.copy2(side, copy.with_name(copy.name + suffix))
        conn = sqlite3.connect(str(copy))
        try:
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            if not {"topics", "messages"} <= tables:
                raise BagError(f"{path}: not a rosbag2 database (no topics/messages tables)")
            defs = {}
            if "message_definitions" in tables:
                for typ, enc, text, digest in conn.execute(
                    "SELECT topic_type, encoding, encoded_message_definition, type_description_hash "
                    "FROM message_definitions"
                ):
                    defs[typ] = (enc, text, digest)
            complete = "metadata" in tables and conn.execute("SELECT count(*) FROM metadata").fetchone()[0] > 0
            topics: dict[int, BagTopic] = {}
            for tid, name, typ, fmt, qos_text, digest in conn.execute(
                "SELECT id, name, type, serialization_format, offered_qos_profiles, type_description_hash FROM topics"
            ):
                if fmt != "cdr":
                    continue
                _, text, def_digest = defs.get(typ, ("", "", ""))
                topics[tid] = BagTopic(name, typ, 0, text, digest or def_digest, parse_qos(qos_text or ""))
            messages = [
                (int(tid), int(ts), bytes(blob))
                for tid, ts, blob in conn.execute(
                    "SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id"
                )
                if tid in topics
            ]
        except sqlite3.DatabaseError as exc:
            raise BagError(f"{path}: unreadable database: {exc}") from None
        finally:
            conn.close()
    for tid, _, _ in messages:
        topics[tid].count += 1
    return _Salvage("sqlite3", path, topics, messages, complete, "" if complete else "database not closed: no metadata")


def _salvage(path: Path) -> _Salvage:
    file, storage = _storage_file(path)
    return _salvage_mcap(file) if storage == "mcap" else _salvage_sqlite3(file)


def _bag_from_salvage(path: Path, s: _Salvage, custom: dict[str, str]) -> Bag:
    topics: dict[str, BagTopic] = {}
    for t in s.topics.values():
        if t.name in topics:
            topics[t.name].count += t.count
        else:
            topics[t.name] = BagTopic(t.name, t.msgtype, t.count, t.msgdef, t.digest, list(t.qos))
    names = {cid: t.name for cid, t in s.topics.items()}

    def messages(wanted: set[str] | None) -> Iterator[tuple[str, int, bytes]]:
        for cid, ts, data in s.messages:
            topic = names[cid]
            if wanted is None or topic in wanted:
                yield topic, ts, data

    return Bag(Path(path), s.storage, topics, custom, len(s.messages), True, messages)


def needs_repair(path: str | os.PathLike[str]) -> bool:
    """True when the bag cannot be opened as a complete rosbag2 bag (killed recorder)."""
    from rosbags.rosbag2 import Reader, ReaderError

    try:
        with Reader(Path(path)):
            return False
    except (FileNotFoundError, ReaderError):
        return True


def open_bag(path: str | os.PathLike[str], warn: Callable[[str], None] | None = None) -> Bag:
    """Open a bag; an incomplete one (recorder killed) is salvaged read-only, with a warning."""
    from rosbags.rosbag2 import ReaderError

    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    try:
        return _open_rosbags(path)
    except (FileNotFoundError, ReaderError) as exc:
        reason = str(exc)
    s = _salvage(path)
    bag_dir = path if path.is_dir() else path.parent
    if warn is not None:
        warn(
            f"{path}: not a complete bag ({reason}); read {len(s.messages)} messages from what was written "
            f"({s.note or 'all records whole'}). 'formation record --repair {path}' fixes it in place."
        )
    return _bag_from_salvage(path, s, _marker_custom(bag_dir))


# --------------------------------------------------------------------------- repair


@dataclass
class RepairReport:
    path: Path
    storage: str
    topics: int
    messages: int
    repaired: bool
    backup: Path | None
    note: str = ""


def repair_bag(path: str | os.PathLike[str], keep_damaged: bool = True, force: bool = False) -> RepairReport:
    """Rewrite a bag whose recorder died into a complete one (metadata.yaml, indexed storage).

    Everything that was flushed is kept; the damaged storage file is kept as ``<file>.damaged``
    (unless ``keep_damaged`` is False). A complete bag is left alone unless ``force``.
    """
    import yaml
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = Path(path)
    if path.is_file():
        raise BagError(f"{path}: give the bag directory, not its storage file")
    file, storage = _storage_file(path)
    if not force and not needs_repair(path):
        bag = _open_rosbags(path)
        return RepairReport(path, storage, len(bag.topics), bag.message_count, False, None, "bag is complete")
    s = _salvage(path)
    custom = _marker_custom(path)
    work = path / ".formation-repair"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    tmp_bag = work / path.name
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(tmp_bag, version=9, storage_plugin=plugin)
    for k, v in custom.items():
        writer.set_custom_data(k, v)
    writer.open()
    try:
        conns = {}
        for cid, t in s.topics.items():
            msgdef, digest = t.msgdef, t.digest
            if not msgdef:
                msgdef, digest = message_definition(t.msgtype)
            if not digest:
                digest = typestore_from_definition(t.msgtype, msgdef).hash_rihs01(t.msgtype)
            conns[cid] = writer.add_connection(
                t.name, t.msgtype, msgdef=msgdef, rihs01=digest, serialization_format="cdr", offered_qos_profiles=t.qos
            )
        for cid, ts, data in s.messages:
            writer.write(conns[cid], ts, data)
    except BaseException:
        writer.abort()
        shutil.rmtree(work, ignore_errors=True)
        raise
    writer.close()
    new_file = next(tmp_bag.glob(f"*{STORAGE_SUFFIX[storage]}"))
    meta = yaml.safe_load((tmp_bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = [file.name]
    for entry in info.get("files", []):
        entry["path"] = file.name
    backup = None
    if keep_damaged:
        backup = file.with_name(file.name + ".damaged")
        file.replace(backup)
    for suffix in ("-journal", "-wal", "-shm"):
        side = file.with_name(file.name + suffix)
        if side.exists():
            if keep_damaged:
                side.replace(side.with_name(side.name + ".damaged"))
            else:
                side.unlink()
    new_file.replace(file)
    tmp_meta = path / "metadata.yaml.tmp"
    tmp_meta.write_text(yaml.safe_dump(meta, sort_keys=False))
    tmp_meta.replace(path / "metadata.yaml")
    shutil.rmtree(work, ignore_errors=True)
    (path / RECORDING_MARKER).unlink(missing_ok=True)
    return RepairReport(path, storage, len(s.topics), len(s.messages), True, backup, s.note)


# =========================================================================== flight analysis


_STATE_TOPIC = re.compile(r"^/uav(\d+)/state$")


@dataclass
class BagFlight:
    """What :func:`flight_log_from_bag` found besides the FlightLog."""

    mode: str
    mode_source: str
    custom: dict[str, str]
    bad_messages: int
    salvaged: bool
    message_count: int


def _lockstep_by_order(bag: Bag, vl_topic: str) -> bool:
    """Lockstep if each virtual-leader step k was logged after every agent's first state of step k."""
    from rclpy.serialization import deserialize_message

    from formation_msgs.msg import AgentState, VirtualLeaderState

    state_topics = [t for t in bag.topics if _STATE_TOPIC.match(t)]
    last_first_state: dict[int, int] = {}  # step -> latest first appearance over the agents
    seen: set[tuple[int, int]] = set()
    first_vl: dict[int, int] = {}
    for topic, ts, raw in bag.messages([vl_topic, *state_topics]):
        if topic == vl_topic:
            first_vl.setdefault(int(deserialize_message(raw, VirtualLeaderState).step), ts)
            continue
        msg = deserialize_message(raw, AgentState)
        key = (int(msg.step), int(msg.agent_id))
        if key not in seen:
            seen.add(key)
            last_first_state[key[0]] = max(last_first_state.get(key[0], ts), ts)
    steps = [k for k in first_vl if k in last_first_state]
    if not steps:
        return False
    ordered = sum(1 for k in steps if last_first_state[k] <= first_vl[k])
    return ordered >= 0.95 * len(steps)


def flight_log_from_bag(
    path: str | os.PathLike[str],
    *,
    mode: str | None = None,
    until: float | None = None,
    progress: bool = True,
    warn: Callable[[str], None] | None = None,
    accept: Callable[[str, bytes], bool] | None = None,
):
    """(FlightLog, BagFlight) of a recorded flight.

    ``accept(topic, raw)``: False drops a sample before the log sees it (formation analyze's
    signature check, :class:`formation_bringup.bag_auth.BagVerifier`).

    The time mode (it decides how agent states align with the virtual leader's steps) is, in
    order: ``mode``; the bag's ``mode`` metadata (``formation launch --record`` writes it);
    ``lockstep`` when ``/clock`` was recorded (only lockstep runs publish it); else lockstep if
    every virtual-leader step was logged after the agents' states of that step.
    ``until``: ignore virtual-leader samples after this flight time [s]; by default, for a
    real-time run, the scenario's ``duration`` stored in the bag (the launcher stops a real-time
    flight there, while the nodes of a container swarm fly on).
    """
    from formation_ros.convert import (
        BadMessage,
        affine_from_msg,
        agent_state_from_msg,
        nominal_from_msg,
        obstacles_from_msg,
        virtual_leader_from_msg,
    )
    from formation_ros.flight_log import FlightLog
    from rclpy.serialization import deserialize_message
    from tqdm import tqdm

    from formation_msgs.msg import AffineTransform, AgentState, NominalFormation, ObstacleArray, VirtualLeaderState
    from formation_ros import names

    warn = warn or (lambda text: print(f"formation: warning: {text}", file=sys.stderr))
    bag = open_bag(path, warn=warn)
    if names.NOMINAL not in bag.topics or bag.topics[names.NOMINAL].count == 0:
        raise BagError(f"{path}: no {names.NOMINAL} message: the bag cannot be aligned (was the planner recorded?)")
    first_nominal = next(bag.messages([names.NOMINAL]))[2]
    plan = nominal_from_msg(deserialize_message(first_nominal, NominalFormation))
    dim = plan.nominal.shape[1]
    max_id = max(plan.agent_ids)

    if mode is not None:
        source = "option"
    elif bag.custom.get("mode") in ("lockstep", "realtime"):
        mode, source = bag.custom["mode"], "bag metadata"
    elif names.CLOCK in bag.topics and bag.topics[names.CLOCK].count > 0:
        mode, source = "lockstep", "/clock recorded"
    else:
        lockstep = names.VIRTUAL_LEADER in bag.topics and _lockstep_by_order(bag, names.VIRTUAL_LEADER)
        mode, source = ("lockstep" if lockstep else "realtime"), "message order"
    if until is None and mode == "realtime" and "duration" in bag.custom:
        with contextlib.suppress(ValueError):
            until = float(bag.custom["duration"])
    log = FlightLog(realtime=mode == "realtime")
    bad = 0
    vl_times: dict[int, int] = {}

    def on_vl(raw: bytes, ts: int) -> None:
        sample = virtual_leader_from_msg(deserialize_message(raw, VirtualLeaderState), dim)
        if until is not None and sample.t > until + 1e-9:
            return
        vl_times.setdefault(sample.step, ts)
        log.add_virtual_leader(sample)

    handlers: dict[str, Callable[[bytes, int], None]] = {
        names.NOMINAL: lambda raw, ts: log.add_plan(nominal_from_msg(deserialize_message(raw, NominalFormation))),
        names.OBSTACLES: lambda raw, ts: log.add_obstacles(obstacles_from_msg(deserialize_message(raw, ObstacleArray))),
        names.VIRTUAL_LEADER: on_vl,
        names.AFFINE: lambda raw, ts: log.add_affine(affine_from_msg(deserialize_message(raw, AffineTransform), dim)),
    }

    def on_state(raw: bytes, ts: int) -> None:
        log.add_state(agent_state_from_msg(deserialize_message(raw, AgentState), dim, max_id))

    for topic in bag.topics:
        if _STATE_TOPIC.match(topic):
            handlers[topic] = on_state
    wanted = [t for t in handlers if t in bag.topics]
    total = sum(bag.topics[t].count for t in wanted)
    with tqdm(
        total=total,
        desc=f"reading {Path(path).name}",
        unit="msg",
        file=sys.stderr,
        mininterval=0.5,
        disable=not progress,
    ) as bar:
        for topic, ts, raw in bag.messages(wanted):
            if accept is not None and not accept(topic, raw):
                bar.update()
                continue
            try:
                handlers[topic](raw, ts)
            except BadMessage as exc:
                bad += 1
                if bad <= 5:
                    warn(f"{topic}: ignored malformed message: {exc}")
            bar.update()
    # the launcher measures wall time from the first virtual-leader sample it sees to the end
    steps = log.last_complete_step
    if steps >= 0 and vl_times:
        log.meta["wall_time_s"] = (vl_times.get(steps, max(vl_times.values())) - min(vl_times.values())) * 1e-9
    log.meta["mode"] = mode
    return log, BagFlight(mode, source, dict(bag.custom), bad, bag.salvaged, bag.message_count)


def is_bag(path: str | os.PathLike[str]) -> bool:
    path = Path(path)
    if path.is_file():
        return path.suffix in STORAGE_SUFFIX.values()
    if not path.is_dir():
        return False
    if (path / "metadata.yaml").is_file() or (path / RECORDING_MARKER).is_file():
        return True
    return any(path.glob("*.mcap")) or any(path.glob("*.db3"))


def load_flight(source: str | os.PathLike[str], progress: bool = True, mode: str | None = None):
    """FlightRecord of a bag (directory or storage file), a run directory or a trajectory.npz."""
    from formation_core.record_io import load_trajectory

    source = Path(source)
    if source.is_file() and source.suffix == ".npz":
        return load_trajectory(source)
    if source.is_dir() and (source / "trajectory.npz").is_file() and not is_bag(source):
        return load_trajectory(source / "trajectory.npz")
    if is_bag(source):
        log, _ = flight_log_from_bag(source, progress=progress, mode=mode)
        return log.record()
    raise BagError(f"{source}: neither a bag nor a run directory (no trajectory.npz)")
