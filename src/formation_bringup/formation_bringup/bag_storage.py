"""Reading a bag, and salvaging and repairing one whose recorder was killed.

:func:`open_bag` reads a bag directory (or a bare ``.mcap`` / ``.db3`` file) through ``rosbags``.
A bag whose recorder was killed has no ``metadata.yaml`` (and, for MCAP, no summary or footer):
it is *salvaged* instead -- the MCAP records are scanned up to the last complete one, the SQLite
database is read from a copy (which rolls a hot journal back) -- without touching the bag.
:func:`repair_bag` rewrites such a bag in place into a complete one (``formation record
--repair``), keeping the damaged file as ``<file>.damaged``. Part of
:mod:`formation_bringup.bag_reader`.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sqlite3
import struct
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from formation_bringup.bag_types import (
    MCAP_MAGIC,
    RECORDING_MARKER,
    STORAGE_SUFFIX,
    BagError,
    message_definition,
    typestore_from_definition,
)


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


def is_bag(path: str | os.PathLike[str]) -> bool:
    path = Path(path)
    if path.is_file():
        return path.suffix in STORAGE_SUFFIX.values()
    if not path.is_dir():
        return False
    if (path / "metadata.yaml").is_file() or (path / RECORDING_MARKER).is_file():
        return True
    return any(path.glob("*.mcap")) or any(path.glob("*.db3"))
