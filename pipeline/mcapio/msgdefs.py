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
    if not path.exists() and name.endswith(BLOCK_SUFFIX) and (MSG_DIR / f"{name[:-len(BLOCK_SUFFIX)]}.msg").exists():
        return block_definition(name[:-len(BLOCK_SUFFIX)])
    if not path.exists():
        known = sorted(p.stem for p in MSG_DIR.glob("*.msg"))
        raise KeyError(f"unknown message type {msgtype!r}; known: {', '.join(known)}")
    return path.read_text()


def fields_of(msgtype: str, defs: dict | None = None) -> list[Field]:
    """Fields of a type, from ``defs`` (short name -> text, a file's own schema) when it has
    the type, else from our definitions."""
    short = msgtype.replace("/msg/", "/")
    text = defs[short] if defs and short in defs else definition(msgtype)
    return [Field(_qualify(f.type), f.name, f.count) for f in _parse(text)]


def split_schema(text: str) -> tuple[str, dict]:
    """(the main definition, {dependency short name: text}) of a full ros2msg schema text."""
    blocks = re.split(r"^={10,}\s*$", text, flags=re.M)
    deps = {}
    for b in blocks[1:]:
        lines = b.strip("\n").split("\n")
        if lines and lines[0].startswith("MSG:"):
            deps[lines[0][4:].strip().replace("/msg/", "/")] = "\n".join(lines[1:]) + "\n"
    return blocks[0], deps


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


VECTOR_FIELDS = {("x", "y", "z"): "vec3", ("x", "y", "z", "w"): "quat"}


def _vector_kind(t: str, defs=None):
    """("vec3"|"quat", float dtype) when ``t`` is a message of 3 or 4 float fields x, y, z(, w)
    of one type (geometry_msgs Vector3/Quaternion, or our float32 Vector3f/Quaternionf)."""
    if t in PRIMITIVES or t == "string":
        return None
    try:
        fs = fields_of(t, defs)
    except KeyError:
        return None
    kind = VECTOR_FIELDS.get(tuple(f.name for f in fs))
    types = {f.type for f in fs}
    if kind and len(types) == 1 and types <= {"float32", "float64"} and all(f.count is None for f in fs):
        return kind, np.dtype(PRIMITIVES[types.pop()])
    return None


@lru_cache(maxsize=None)
def layout(msgtype: str, schema: str | None = None) -> Layout | None:
    """The fixed layout, or None when the message has strings (variable size).

    Vector-like fields (3 or 4 floats x, y, z(, w)) become (3,) and (4,) sub-arrays of the
    dtype (quaternions in message order x, y, z, w), so a batch is filled with one
    assignment per field. ``schema``: the full schema text stored in a file; the layout then
    follows the file's own definitions (files of earlier format versions read as written).
    """
    main, defs = split_schema(schema) if schema else (None, None)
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
        vk = None if count else _vector_kind(t, defs)
        if vk:
            k = 3 if vk[0] == "vec3" else 4
            off = _align(off, vk[1].itemsize)
            names.append(prefix)
            formats.append((vk[1], (k,)))
            offsets.append(off)
            return off + vk[1].itemsize * k
        if count:
            for i in range(count):
                off = add(f"{prefix}_{i}", t, None, off)
            return off
        for f in fields_of(t, defs):
            off = add(f"{prefix}.{f.name}", f.type, f.count, off)
        return off

    off = 0
    top = ([Field(_qualify(f.type), f.name, f.count) for f in _parse(main)] if main is not None
           else fields_of(msgtype))
    try:
        for f in top:
            off = add(f.name, f.type, f.count, off)
            vk = None if f.count else _vector_kind(f.type, defs)
            if vk:
                api[f.name] = vk[0]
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


def fixed_layout(msgtype: str) -> Layout:
    """:func:`layout` of a type that has one (every sample message; not Event, which has strings)."""
    lay = layout(msgtype)
    if lay is None:
        raise TypeError(f"{msgtype} has string fields, so no fixed layout (StageWriter.write_events writes it)")
    return lay


def field_dtype(dt: np.dtype, name: str) -> np.dtype:
    """The dtype of field ``name`` of the structured dtype ``dt`` (a sub-array's: ``(base, shape)``)."""
    fields = dt.fields
    assert fields is not None, f"{dt} is not a structured dtype"
    return fields[name][0]


def field_view(arr: np.ndarray, name: str) -> np.ndarray:
    """A plain strided ndarray view of one field of a structured array.

    Assigning through this view is ~15x faster than ``arr[name] = ...`` for sub-array fields.
    """
    fields = arr.dtype.fields
    assert fields is not None, f"field_view of {name} in an array of {arr.dtype}, not a structured one"
    dt, off = fields[name][:2]
    base = dt.base if dt.subdtype else dt
    shape = (len(arr),) + (dt.shape if dt.subdtype else ())
    if len(arr) == 0:   # no buffer to view into (an offset into 0 bytes is out of bounds)
        return np.empty(shape, base)
    strides = (arr.dtype.itemsize,) + ((base.itemsize,) if dt.subdtype else ())
    return np.ndarray(shape, base, buffer=arr, offset=off, strides=strides)


_WXYZ_TO_XYZW = [1, 2, 3, 0]
_XYZW_TO_WXYZ = [3, 0, 1, 2]


def _to_rpy(d):
    from headmon.quat import to_rpy
    return to_rpy(d["orientation"])


# Fields a writer accepts but does not store, because readers derive them exactly from what is
# stored (format version 2): {message: {field: function of the decoded fields}}.
DERIVED = {"Orientation": {"rpy": _to_rpy}}


def derived(msgtype: str, decoded: dict, lay: Layout | None = None) -> dict:
    """Add the derived fields (:data:`DERIVED`) that the stored layout lacks to ``decoded``."""
    lay = lay or fixed_layout(msgtype)
    for name, fn in DERIVED.get(msgtype.split("/")[-1], {}).items():
        if name not in lay.api and name not in decoded:
            decoded[name] = fn(decoded)
    return decoded


@lru_cache(maxsize=None)
def quanta(msgtype: str) -> dict:
    """{field: step} of fields stored rounded to a multiple of a power of two, as declared in
    the .msg comment (``multiple of 2^-N``): the stored error is at most step / 2."""
    out = {}
    for line in definition(msgtype).splitlines():
        m = re.match(r"\s*\S+\s+(\w+)\s*#.*multiple of 2\^-(\d+)", line)
        if m:
            out[m.group(1)] = 2.0 ** -int(m.group(2))
    return out


def _quantized(x, step):
    # x / step and back are exact in binary floating point (step is a power of two)
    return np.rint(np.asarray(x, dtype=np.float64) * (1.0 / step)) * step


def check_fields(msgtype: str, fields) -> Layout:
    """The layout of ``msgtype``; KeyError naming any of ``fields`` it has no place for
    (derived fields such as ``rpy`` are accepted: they are computed on read)."""
    lay = fixed_layout(msgtype)
    unknown = set(fields) - set(lay.api) - set(DERIVED.get(msgtype, {}))
    if unknown:
        raise KeyError(f"{msgtype} has no field(s) {sorted(unknown)}; fields: {sorted(lay.api)}")
    return lay


def encode_batch(msgtype: str, log_time: np.ndarray, fields: dict) -> np.ndarray:
    """A (N,) structured array of message bodies; ``stamp`` defaults to ``log_time``."""
    lay = check_fields(msgtype, fields)
    arr = np.zeros(len(log_time), lay.dtype)
    fill_batch(arr, msgtype, log_time, fields)
    return arr


def fill_batch(arr: np.ndarray, msgtype: str, log_time, fields: dict) -> None:
    """Write the fields into ``arr``, a structured array (or view) with the layout's fields.
    Fields declared with a quantum (:func:`quanta`) are rounded to it; derived fields are not
    stored."""
    lay = fixed_layout(msgtype)
    q = quanta(msgtype)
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
            v = fields[name] if name not in q else _quantized(fields[name], q[name])
            field_view(arr, name)[:] = np.asarray(v, dtype=np.float64).reshape(n, 3)
        elif kind == "quat":  # API order w, x, y, z; message order x, y, z, w
            field_view(arr, name)[:] = np.asarray(fields[name], dtype=np.float64).reshape(n, 4)[:, _WXYZ_TO_XYZW]
        else:
            v = field_view(arr, name)
            x = fields[name] if name not in q else _quantized(fields[name], q[name])
            v[:] = np.asarray(x).reshape(v.shape)


def decode_batch(msgtype: str, arr, lay: Layout | None = None) -> dict:
    """API arrays from a structured array of message bodies (inverse of encode_batch).

    ``arr`` may also be a list of such arrays (the chunks of one batch): each field is then
    copied once, straight into its output array. ``lay``: the layout the bodies have (a
    file's own, :func:`layout` with its schema); default ours. Floating-point fields come
    back as float64 whatever their stored width, so every computation downstream is the
    same as with float64 files; derived fields (:data:`DERIVED`) are added.
    """
    lay = lay or fixed_layout(msgtype)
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
            out[name] = _gather(parts, name, n, np.float64)[:, _XYZW_TO_WXYZ]
        else:
            base = field_dtype(lay.dtype, name).base
            out[name] = _gather(parts, name, n, np.float64 if base.kind == "f" else None)
    return derived(msgtype, out, lay)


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


# --- sample blocks (format version 3) ---------------------------------------------------
# A stage file stores a high-rate topic as messages of up to BLOCK_SAMPLES consecutive samples,
# one fixed-size array ("column") per field component. One MCAP message per sample costs a
# 31-byte record header and a 16-byte uncompressed message-index entry beside its values
# (Foxglove's reader needs the index): more than the values themselves once they compress.
# A block message of 100 samples shares that cost 100 ways, and columns of one component
# compress better than interleaved records (README, Formats: 9.3x -> under 4x the SD log).
BLOCK_SAMPLES = 100
BLOCK_SUFFIX = "Block"
# time steps and counter steps are uint32: a longer step than this starts a new block
MAX_BLOCK_STEP = 0xFFFFFFFF
_AXES = {"vec3": "xyz", "quat": "xyzw"}
_PRIMITIVE_NAMES = {"u1": "uint8", "i1": "int8", "<u2": "uint16", "<i2": "int16", "<u4": "uint32",
                    "<i4": "int32", "<u8": "uint64", "<i8": "int64", "<f4": "float32", "<f8": "float64"}


def short_name(msgtype: str) -> str:
    """'headmon_msgs/msg/Imu' (a schema name) or 'Imu' -> 'Imu'."""
    return msgtype.replace("/msg/", "/").split("/")[-1]


def block_type(msgtype: str) -> str:
    """'Imu' or 'headmon_msgs/msg/Imu' -> 'ImuBlock'."""
    return short_name(msgtype) + BLOCK_SUFFIX


def sample_type(block_schema: str) -> str:
    """'headmon_msgs/msg/ImuBlock' -> 'headmon_msgs/msg/Imu'."""
    return schema_name(short_name(block_schema)[: -len(BLOCK_SUFFIX)])


def is_block(schema_name_: str, lay: Layout | None) -> bool:
    """Whether messages of this schema (name and the file's layout of it) are sample blocks."""
    return (lay is not None and schema_name_.endswith(BLOCK_SUFFIX)
            and {"count", "dt_ns", "d_sample_index"} <= set(lay.api))


@lru_cache(maxsize=None)
def blockable(msgtype: str) -> bool:
    """Fixed-size messages with a ``stamp`` and a uint32 ``sample_index`` (every headmon
    sample message) are stored in blocks; Event (strings) is not."""
    if msgtype.endswith(BLOCK_SUFFIX):
        return False
    lay = layout(msgtype)
    return (lay is not None and lay.api.get("stamp") == "time" and lay.api.get("sample_index") == "scalar"
            and field_dtype(lay.dtype, "sample_index") == np.dtype("<u4"))


def _field_comments(msgtype: str) -> dict:
    out = {}
    for line in definition(msgtype).splitlines():
        m = re.match(r"\s*\S+\s+(\w+)\s*#\s*(.*)", line)
        if m:
            out[m.group(1)] = m.group(2).strip()
    return out


@lru_cache(maxsize=None)
def block_columns(msgtype: str) -> tuple:
    """((column, field, component index or None, primitive type), ...) of a block type:
    ``accel`` (a 3-vector) -> accel_x, accel_y, accel_z; a quaternion -> _x, _y, _z, _w (message
    order); ``int16[3] accel`` -> accel_0..accel_2; a scalar keeps its name."""
    lay = fixed_layout(msgtype)
    cols: list[tuple[str, str, int | None, str]] = []
    for f in fields_of(msgtype):
        if f.name in ("stamp", "sample_index"):
            continue
        kind = lay.api[f.name]
        base = field_dtype(lay.dtype, f.name).base
        prim = _PRIMITIVE_NAMES[base.str if base.itemsize > 1 else base.str[1:]]
        if kind in _AXES:
            cols += [(f"{f.name}_{a}", f.name, i, prim) for i, a in enumerate(_AXES[kind])]
        elif kind == "array":
            assert f.count is not None   # the layout's "array" is a fixed-count field
            cols += [(f"{f.name}_{i}", f.name, i, prim) for i in range(f.count)]
        else:
            cols.append((f.name, f.name, None, prim))
    return tuple(cols)


def block_definition(msgtype: str, n: int = BLOCK_SAMPLES) -> str:
    """The .msg text of ``msgtype``'s block type (generated: the rule is the same for every
    sample message, so the columns cannot drift from the sample definition)."""
    name = schema_name(msgtype)
    comments = _field_comments(msgtype)
    cols = block_columns(msgtype)
    groups = ", ".join(sorted({f for _c, f, _i, _p in cols}, key=[f for _c, f, _i, _p in cols].index))
    lines = [
        f"# {schema_name(block_type(msgtype))}: up to {n} consecutive samples of {name} in one message,",
        "# one column per field component (headmon stage-file format version 3; README, Formats).",
        "# Sample i < count: time = stamp + dt_ns[0] + ... + dt_ns[i] ns (also its log time);",
        "# sample_index = sample_index + d_sample_index[0] + ... + d_sample_index[i] (mod 2^32);",
        f"# its {groups}: column[i] (vectors as _x, _y, _z(, _w), arrays as _0, _1, ...).",
        "# Entries from count on are 0. Values as in the sample message, steps and errors included.",
        "builtin_interfaces/Time stamp     # time of sample 0 (the message's log time), exact ns",
        "uint32 sample_index               # device sample counter of sample 0",
        f"uint16 count                      # samples in this block, 1..{n}",
        f"uint32[{n}] dt_ns                 # ns since the previous sample; dt_ns[0] = 0",
        f"uint32[{n}] d_sample_index        # counter minus the previous sample's, mod 2^32; d_sample_index[0] = 0",
    ]
    for col, field, _i, prim in cols:
        c = comments.get(field, "")
        lines.append(f"{prim}[{n}] {col}".ljust(34) + (f"# {field}: {c}" if c else f"# {field}"))
    return "\n".join(lines) + "\n"


def to_blocks(msgtype: str, body: np.ndarray, t: np.ndarray, n_per_block: int = BLOCK_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """(log times, block messages) of one run of samples: ``body`` the (n,) sample bodies
    (:func:`fill_batch`'s layout, values already on their steps), ``t`` their int64 ns times,
    no step longer than :data:`MAX_BLOCK_STEP`. Blocks of ``n_per_block`` from the first
    sample; the last may be partial."""
    n = len(t)
    blay = fixed_layout(block_type(msgtype))
    nb = -(-n // n_per_block)
    starts = np.arange(0, n, n_per_block)
    out = np.zeros(nb, blay.dtype)
    field_view(out, "count")[:] = np.minimum(n_per_block, n - starts)
    sec, nsec = np.divmod(t[starts], 1_000_000_000)
    field_view(out, "stamp.sec")[:] = sec
    field_view(out, "stamp.nanosec")[:] = nsec
    idx = field_view(body, "sample_index").astype(np.int64)
    field_view(out, "sample_index")[:] = idx[starts]

    def column(values, dtype):
        buf = np.zeros(nb * n_per_block, dtype)
        buf[:n] = values
        return buf.reshape(nb, n_per_block)

    for name, x in (("dt_ns", t), ("d_sample_index", idx)):
        d = column(np.diff(x, prepend=x[:1]) & MAX_BLOCK_STEP, np.uint32)
        d[:, 0] = 0
        field_view(out, name)[:] = d
    for col, field, i, _prim in block_columns(msgtype):
        v = field_view(body, field)
        field_view(out, col)[:] = column(v if i is None else v[:, i], v.dtype)
    return t[starts].astype(np.int64), out


def block_field_groups(blay: Layout) -> dict:
    """The sample fields of a block layout's flat columns: ``{field: [(suffix, column), ...]}``
    (``accel`` -> ``accel_x``, ``accel_y``, ``accel_z``; a quaternion in the API's order w, x,
    y, z; a scalar field: ``[(None, column)]``), leaving out the block's own times and counters."""
    groups: dict = {}
    for col in blay.api:
        if col in ("stamp", "sample_index", "count", "dt_ns", "d_sample_index"):
            continue
        base, _, suffix = col.rpartition("_")
        if base and (suffix.isdigit() or (len(suffix) == 1 and suffix in "xyzw")):
            groups.setdefault(base, []).append((suffix, col))
        else:
            groups.setdefault(col, []).append((None, col))
    for field, cols in groups.items():
        if {s for s, _c in cols} == set("xyzw"):   # quaternion: w, x, y, z as everywhere else
            groups[field] = sorted(cols, key=lambda sc: "wxyz".index(sc[0]))
    return groups


def from_blocks(msgtype: str, parts: list, blay: Layout, base_ns: list | None = None) -> dict:
    """The API arrays (as :func:`decode_batch` gives them, plus ``log_time``) of the samples in
    block messages: ``parts`` structured arrays of blocks in the layout ``blay`` (the file's
    own), ``msgtype`` the sample type. ``base_ns``: the blocks' MCAP log times (arrays like
    ``parts``), the first sample's time in uint64 ns; without them ``stamp``, whose int32
    seconds end in 2038."""
    def cat(name):
        vs = [field_view(p, name) for p in parts if len(p)]
        return np.concatenate(vs) if vs else np.zeros((0,) + field_dtype(blay.dtype, name).shape,
                                                      field_dtype(blay.dtype, name).base)

    count = cat("count").astype(np.int64)
    width = field_dtype(blay.dtype, "dt_ns").shape[0]
    valid = (np.arange(width) < count[:, None]).reshape(-1)
    if base_ns is not None:
        t0 = np.concatenate([np.asarray(b, np.int64) for b in base_ns]) if base_ns else np.zeros(0, np.int64)
    else:
        t0 = cat("stamp.sec").astype(np.int64) * 1_000_000_000 + cat("stamp.nanosec")
    t = (t0[:, None] + np.cumsum(cat("dt_ns").astype(np.int64), axis=1)).reshape(-1)[valid]
    i0 = cat("sample_index").astype(np.int64)
    idx = ((i0[:, None] + np.cumsum(cat("d_sample_index").astype(np.int64), axis=1)) & MAX_BLOCK_STEP)
    out = {"stamp": t, "sample_index": idx.reshape(-1)[valid].astype(np.uint32)}
    for field, cols in block_field_groups(blay).items():
        dt = field_dtype(blay.dtype, cols[0][1]).base
        want = np.float64 if dt.kind == "f" else dt
        if cols[0][0] is None:
            out[field] = cat(cols[0][1]).reshape(-1)[valid].astype(want)
            continue
        arr = np.empty((int(valid.sum()), len(cols)), want)
        for j, (_s, col) in enumerate(cols):
            arr[:, j] = cat(col).reshape(-1)[valid]
        out[field] = arr
    out["log_time"] = t
    for name, fn in DERIVED.get(short_name(msgtype), {}).items():
        if name not in out:
            out[name] = fn(out)
    return out
