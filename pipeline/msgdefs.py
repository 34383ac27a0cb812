"""ros2msg definitions from ``schemas/msg`` and their fixed CDR layouts as numpy dtypes.

A message whose fields are all primitives, fixed-size arrays and fixed-size nested messages
has the same byte layout for every message, so a batch of N messages is one numpy structured
array and encodes or decodes in one step. ``string`` fields (Event) make a message
variable-sized; those go through a small per-message codec (there are few of them).

CDR (XCDR1, little-endian): a 4-byte encapsulation header ``00 01 00 00``, then the fields,
each aligned to its own size (max 8) relative to the end of that header.
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from headmon.schemas import MSG_DIR

PACKAGE = "headmon_msgs"
SEPARATOR = "=" * 80

PRIMITIVES = {
    "bool": "u1", "byte": "u1", "char": "u1", "uint8": "u1", "int8": "i1",
    "uint16": "<u2", "int16": "<i2", "uint32": "<u4", "int32": "<i4",
    "uint64": "<u8", "int64": "<i8", "float32": "<f4", "float64": "<f8",
}

BUILTIN_DEFS = {
    "builtin_interfaces/Time": "# Time since the Unix epoch\nint32 sec\nuint32 nanosec\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
}

CDR_HEADER = b"\x00\x01\x00\x00"


@dataclass(frozen=True)
class Field:
    type: str            # primitive name, "string", or "pkg/Type"
    name: str
    count: int | None    # fixed array length, or None for a scalar


def _parse(text: str) -> list[Field]:
    fields = []
    for line in text.splitlines():
        parts = line.split("#", 1)[0].split()
        if len(parts) < 2:
            continue
        typ, name = parts[0], parts[1]
        if "=" in name or (len(parts) > 2 and parts[2].startswith("=")):  # a constant, not a field
            continue
        m = re.fullmatch(r"([\w/]+)(?:\[(\d*)\])?", typ)
        if not m:
            raise ValueError(f"cannot parse field type {typ!r}")
        base, n = m.group(1), m.group(2)
        if n == "":
            raise ValueError(f"unbounded array {typ} {name} is not supported in bulk messages")
        fields.append(Field(base, name, int(n) if n else None))
    return fields


def _qualify(t: str) -> str:
    return t if "/" in t or t in PRIMITIVES or t == "string" else f"{PACKAGE}/{t}"


@lru_cache(maxsize=None)
def definition(msgtype: str) -> str:
    """The .msg text of a type: builtin (Time, Vector3, Quaternion) or schemas/msg/<T>.msg."""
    short = msgtype.replace("/msg/", "/")
    if short in BUILTIN_DEFS:
        return BUILTIN_DEFS[short]
    name = short.split("/")[-1]
    path = MSG_DIR / f"{name}.msg"
    if not path.exists():
        known = sorted(p.stem for p in MSG_DIR.glob("*.msg"))
        raise KeyError(f"unknown message type {msgtype!r}; known: {', '.join(known)}")
    return path.read_text()


def fields_of(msgtype: str) -> list[Field]:
    return [Field(_qualify(f.type), f.name, f.count) for f in _parse(definition(msgtype))]


def schema_name(msgtype: str) -> str:
    """'Imu' -> 'headmon_msgs/msg/Imu' (the MCAP schema name)."""
    if "/" not in msgtype:
        return f"{PACKAGE}/msg/{msgtype}"
    pkg, *_, name = msgtype.split("/")
    return f"{pkg}/msg/{name}"


def schema_text(msgtype: str) -> str:
    """Full ros2msg schema text: the message, then every dependency under a MSG: header."""
    deps: list[str] = []

    def walk(t):
        for f in fields_of(t):
            if "/" in f.type and f.type not in deps:
                walk(f.type)
                deps.append(f.type)

    walk(msgtype)
    text = definition(msgtype).rstrip("\n") + "\n"
    for d in deps:
        text += f"{SEPARATOR}\nMSG: {d}\n{definition(d).rstrip(chr(10))}\n"
    return text


@dataclass
class Layout:
    """Fixed CDR layout of a message (offsets relative to the end of the CDR header)."""

    dtype: np.dtype      # structured dtype of the message body (no CDR header)
    size: int            # bytes of the body
    # API view: field name -> (kind, path) where kind is "vec3", "quat", "time", "scalar", "array"
    api: dict


def _align(off, a):
    return (off + a - 1) // a * a


@lru_cache(maxsize=None)
def layout(msgtype: str) -> Layout | None:
    """The fixed layout, or None when the message has strings (variable size).

    Vector3 and Quaternion fields become (3,) and (4,) float64 sub-arrays of the dtype
    (Quaternion in message order x, y, z, w), so a batch is filled with one assignment
    per field.
    """
    names, formats, offsets = [], [], []
    api = {}

    def add(prefix, t, count, off):
        if t == "string":
            raise _Variable
        if t in PRIMITIVES:
            dt = np.dtype(PRIMITIVES[t])
            off = _align(off, dt.itemsize)
            names.append(prefix)
            formats.append((dt, (count,)) if count else dt)
            offsets.append(off)
            return off + dt.itemsize * (count or 1)
        if t in ("geometry_msgs/Vector3", "geometry_msgs/Quaternion") and not count:
            k = 3 if t.endswith("Vector3") else 4
            off = _align(off, 8)
            names.append(prefix)
            formats.append((np.dtype("<f8"), (k,)))
            offsets.append(off)
            return off + 8 * k
        if count:
            for i in range(count):
                off = add(f"{prefix}_{i}", t, None, off)
            return off
        for f in fields_of(t):
            off = add(f"{prefix}.{f.name}", f.type, f.count, off)
        return off

    off = 0
    try:
        for f in fields_of(msgtype):
            off = add(f.name, f.type, f.count, off)
            if f.type == "geometry_msgs/Vector3" and not f.count:
                api[f.name] = "vec3"
            elif f.type == "geometry_msgs/Quaternion" and not f.count:
                api[f.name] = "quat"
            elif f.type == "builtin_interfaces/Time" and not f.count:
                api[f.name] = "time"
            elif f.type in PRIMITIVES:
                api[f.name] = "array" if f.count else "scalar"
            else:
                raise ValueError(f"field {f.name} of type {f.type} is not supported in bulk messages")
    except _Variable:
        return None
    dt = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": off})
    return Layout(dt, off, api)


class _Variable(Exception):
    pass


def field_view(arr: np.ndarray, name: str) -> np.ndarray:
    """A plain strided ndarray view of one field of a structured array.

    Assigning through this view is ~15x faster than ``arr[name] = ...`` for sub-array fields.
    """
    dt, off = arr.dtype.fields[name][:2]
    base = dt.base if dt.subdtype else dt
    shape = (len(arr),) + (dt.shape if dt.subdtype else ())
    if len(arr) == 0:   # no buffer to view into (an offset into 0 bytes is out of bounds)
        return np.empty(shape, base)
    strides = (arr.dtype.itemsize,) + ((base.itemsize,) if dt.subdtype else ())
    return np.ndarray(shape, base, buffer=arr, offset=off, strides=strides)


_WXYZ_TO_XYZW = [1, 2, 3, 0]
_XYZW_TO_WXYZ = [3, 0, 1, 2]


def encode_batch(msgtype: str, log_time: np.ndarray, fields: dict) -> np.ndarray:
    """A (N,) structured array of message bodies; ``stamp`` defaults to ``log_time``."""
    lay = layout(msgtype)
    unknown = set(fields) - set(lay.api)
    if unknown:
        raise KeyError(f"{msgtype} has no field(s) {sorted(unknown)}; fields: {sorted(lay.api)}")
    arr = np.zeros(len(log_time), lay.dtype)
    fill_batch(arr, msgtype, log_time, fields)
    return arr


def fill_batch(arr: np.ndarray, msgtype: str, log_time, fields: dict):
    """Write the fields into ``arr``, a structured array (or view) with the layout's fields."""
    lay = layout(msgtype)
    n = len(log_time)
    for name, kind in lay.api.items():
        if kind == "time":
            t = np.asarray(fields.get(name, log_time), dtype=np.int64)
            sec, nsec = np.divmod(t, 1_000_000_000)
            field_view(arr, f"{name}.sec")[:] = sec
            field_view(arr, f"{name}.nanosec")[:] = nsec
        elif name not in fields:
            continue  # zero-filled; e.g. optional flags
        elif kind == "vec3":
            field_view(arr, name)[:] = np.asarray(fields[name], dtype=np.float64).reshape(n, 3)
        elif kind == "quat":  # API order w, x, y, z; message order x, y, z, w
            field_view(arr, name)[:] = np.asarray(fields[name], dtype=np.float64).reshape(n, 4)[:, _WXYZ_TO_XYZW]
        else:
            v = field_view(arr, name)
            v[:] = np.asarray(fields[name]).reshape(v.shape)


def decode_batch(msgtype: str, arr) -> dict:
    """API arrays from a structured array of message bodies (inverse of encode_batch).

    ``arr`` may also be a list of such arrays (the chunks of one batch): each field is then
    copied once, straight into its output array.
    """
    lay = layout(msgtype)
    parts = arr if isinstance(arr, list) else [arr]
    n = sum(len(p) for p in parts)
    out = {}
    for name, kind in lay.api.items():
        if kind == "time":
            sec = _gather(parts, f"{name}.sec", n, np.int64)
            sec *= 1_000_000_000
            sec += _gather(parts, f"{name}.nanosec", n, np.int64)
            out[name] = sec
        elif kind == "quat":
            out[name] = _gather(parts, name, n)[:, _XYZW_TO_WXYZ]
        else:
            out[name] = _gather(parts, name, n)
    return out


def _gather(parts, name, n, dtype=None):
    first = field_view(parts[0], name) if parts else None
    if first is None:
        raise ValueError("no parts")
    out = np.empty((n,) + first.shape[1:], dtype or first.dtype)
    pos = 0
    for p in parts:
        v = field_view(p, name) if len(p) else None
        if v is not None:
            out[pos:pos + len(v)] = v
            pos += len(v)
    return out


# --- per-message codec for messages with strings (Event) ---------------------------------

def encode_one(msgtype: str, values: dict) -> bytes:
    """CDR bytes (with header) of one message of any supported type, field by field."""
    buf = bytearray()

    def put(t, count, v):
        if count:
            for x in v:
                put(t, None, x)
            return
        if t == "string":
            b = str(v).encode("utf-8") + b"\0"
            pad(4)
            buf.extend(struct.pack("<I", len(b)))
            buf.extend(b)
        elif t in PRIMITIVES:
            dt = np.dtype(PRIMITIVES[t])
            pad(dt.itemsize)
            buf.extend(np.asarray(v, dtype=dt).tobytes())
        else:
            for f in fields_of(t):
                put(f.type, f.count, v[f.name])

    def pad(a):
        while len(buf) % a:
            buf.append(0)

    for f in fields_of(msgtype):
        put(f.type, f.count, values[f.name])
    return CDR_HEADER + bytes(buf)


def decode_one(msgtype: str, data: bytes) -> dict:
    """Inverse of :func:`encode_one` (nested messages as dicts)."""
    body = memoryview(data)[4:]
    pos = 0

    def get(t, count):
        nonlocal pos
        if count:
            return [get(t, None) for _ in range(count)]
        if t == "string":
            pos = _align(pos, 4)
            (n,) = struct.unpack_from("<I", body, pos)
            s = bytes(body[pos + 4:pos + 4 + n]).rstrip(b"\0").decode("utf-8", "replace")
            pos += 4 + n
            return s
        if t in PRIMITIVES:
            dt = np.dtype(PRIMITIVES[t])
            pos = _align(pos, dt.itemsize)
            v = np.frombuffer(body, dtype=dt, count=1, offset=pos)[0].item()
            pos += dt.itemsize
            return v
        return {f.name: get(f.type, f.count) for f in fields_of(t)}

    return {f.name: get(f.type, f.count) for f in fields_of(msgtype)}
