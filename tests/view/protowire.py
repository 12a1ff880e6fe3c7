"""A minimal protobuf decoder driven by a FileDescriptorSet (the schema a Foxglove server advertises).

Test support only: the venv has no ``protobuf`` package, and the point is to decode what the
server sends with nothing but the schema it advertises. Handles proto3 scalars, strings, bytes,
enums, nested messages and packed / unpacked repeated fields -- what foxglove.SceneUpdate uses.
"""

from __future__ import annotations

import struct
from typing import Any

_REPEATED = 3
_DOUBLE, _FLOAT, _INT64, _UINT64, _INT32, _FIXED64, _FIXED32, _BOOL, _STRING = 1, 2, 3, 4, 5, 6, 7, 8, 9
_MESSAGE, _BYTES, _UINT32, _ENUM, _SFIXED32, _SFIXED64, _SINT32, _SINT64 = 11, 12, 13, 14, 15, 16, 17, 18


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        if not b & 0x80:
            return value, i
        shift += 7


def _fields(buf: bytes):
    """(field number, wire type, value) of every field; value = int or bytes."""
    i = 0
    while i < len(buf):
        key, i = _varint(buf, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _varint(buf, i)
        elif wire == 1:
            value, i = buf[i : i + 8], i + 8
        elif wire == 2:
            n, i = _varint(buf, i)
            value, i = buf[i : i + n], i + n
        elif wire == 5:
            value, i = buf[i : i + 4], i + 4
        else:
            raise ValueError(f"unsupported wire type {wire}")
        yield number, wire, value


def _signed(value: int, bits: int) -> int:
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


class Descriptors:
    """Message types of a serialized FileDescriptorSet, by full name (``foxglove.SceneUpdate``)."""

    def __init__(self, file_descriptor_set: bytes) -> None:
        self.messages: dict[str, dict[int, tuple[str, int, int, str]]] = {}
        for number, _, fdp in _fields(file_descriptor_set):
            if number == 1:
                self._file(fdp)

    def _file(self, fdp: bytes) -> None:
        package = ""
        for number, _, value in _fields(fdp):
            if number == 2:
                package = value.decode()
        for number, _, value in _fields(fdp):
            if number == 4:
                self._message(value, package)

    def _message(self, dp: bytes, scope: str) -> None:
        name, fields, nested = "", {}, []
        for number, _, value in _fields(dp):
            if number == 1:
                name = value.decode()
            elif number == 2:
                f = {n: v for n, _, v in _fields(value)}
                fields[f[3]] = (f[1].decode(), f.get(4, 1), f[5], f.get(6, b"").decode().lstrip("."))
            elif number == 3:
                nested.append(value)
        full = f"{scope}.{name}" if scope else name
        self.messages[full] = fields
        for n in nested:
            self._message(n, full)

    def decode(self, type_name: str, buf: bytes) -> dict[str, Any]:
        spec = self.messages[type_name]
        out: dict[str, Any] = {name: [] for name, label, _, _ in spec.values() if label == _REPEATED}
        for number, wire, value in _fields(buf):
            if number not in spec:
                continue
            name, label, ftype, type_ref = spec[number]
            if wire == 2 and ftype not in (_STRING, _BYTES, _MESSAGE):  # packed scalars
                items = list(self._packed(ftype, value))
            else:
                items = [self._scalar(ftype, type_ref, wire, value)]
            if label == _REPEATED:
                out[name].extend(items)
            else:
                out[name] = items[-1]
        return out

    def _packed(self, ftype: int, buf: bytes):
        if ftype in (_DOUBLE, _FIXED64, _SFIXED64):
            fmt = {_DOUBLE: "<d", _FIXED64: "<Q", _SFIXED64: "<q"}[ftype]
            for k in range(0, len(buf), 8):
                yield struct.unpack_from(fmt, buf, k)[0]
        elif ftype in (_FLOAT, _FIXED32, _SFIXED32):
            fmt = {_FLOAT: "<f", _FIXED32: "<I", _SFIXED32: "<i"}[ftype]
            for k in range(0, len(buf), 4):
                yield struct.unpack_from(fmt, buf, k)[0]
        else:
            i = 0
            while i < len(buf):
                v, i = _varint(buf, i)
                yield self._scalar(ftype, "", 0, v)

    def _scalar(self, ftype: int, type_ref: str, wire: int, value):
        if ftype == _DOUBLE:
            return struct.unpack("<d", value)[0]
        if ftype == _FLOAT:
            return struct.unpack("<f", value)[0]
        if ftype == _STRING:
            return value.decode()
        if ftype == _BYTES:
            return bytes(value)
        if ftype == _MESSAGE:
            return self.decode(type_ref, value)
        if ftype == _BOOL:
            return bool(value)
        if ftype in (_INT64, _INT32, _ENUM):
            return _signed(value, 64)
        if ftype in (_SINT32, _SINT64):
            return (value >> 1) ^ -(value & 1)
        if ftype in (_FIXED64, _SFIXED64, _FIXED32, _SFIXED32):
            fmt = {_FIXED64: "<Q", _SFIXED64: "<q", _FIXED32: "<I", _SFIXED32: "<i"}[ftype]
            return struct.unpack(fmt, value)[0]
        return value  # uint32 / uint64
