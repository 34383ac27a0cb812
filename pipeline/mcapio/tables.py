"""The one Parquet table writer of headmon: columns of arrays, units in the schema metadata.

Every Parquet file a stage writes (laps, classify, export, simulate's truth) goes through
:class:`TableWriter` (streamed, batch by batch: memory flat in the length of a recording) or
:func:`write_table` (one table at once). Both write zstd-compressed Parquet and store:

- schema metadata ``units``: a JSON object, name -> unit, as the caller gives it (a column
  name, or for grouped columns such as simulate's ``quat_w..z`` the group's name);
- field metadata ``unit`` on every column whose name is a key of ``units``;
- any further schema metadata the caller passes (strings as given, anything else JSON).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from headmon.mcapio.outputs import atomic_path


def _meta_value(v) -> str:
    if isinstance(v, (str, bytes)):
        return v.decode() if isinstance(v, bytes) else v
    from headmon.jsonvalues import jsonable
    return json.dumps(jsonable(v), sort_keys=True, default=str)


def _array(v, typ=None):
    import pyarrow as pa
    if isinstance(v, (pa.Array, pa.ChunkedArray)):
        return v if typ is None else v.cast(typ)
    if isinstance(v, np.ndarray) and v.dtype.kind in "OUS" and typ is None:
        return pa.array(v.astype(str).tolist(), pa.string())
    if typ is not None:
        return pa.array(v if isinstance(v, np.ndarray) else list(v), type=typ)
    return pa.array(v if isinstance(v, np.ndarray) else list(v))


def table(cols: dict, units: dict | None = None, metadata: dict | None = None, types: dict | None = None):
    """A pyarrow Table of ``cols`` (name -> array; ``types``: name -> pyarrow type) with the
    units and metadata in its schema (see the module docstring)."""
    import pyarrow as pa
    units = dict(units or {})
    arrays = {k: _array(v, (types or {}).get(k)) for k, v in cols.items()}
    fields = [pa.field(k, a.type, metadata={"unit": str(units[k])} if units.get(k) else None)
              for k, a in arrays.items()]
    meta = {"units": json.dumps(units)}
    for k, v in (metadata or {}).items():
        meta[k.decode() if isinstance(k, bytes) else str(k)] = _meta_value(v)
    return pa.Table.from_arrays(list(arrays.values()), schema=pa.schema(fields, metadata=meta))


class TableWriter:
    """Write a Parquet file batch by batch; the first batch fixes the schema (later batches are
    cast to it). ``where`` is a path or an open binary file; pass ``atomic=True`` (with a
    path) to write under a temporary name and rename into place on a successful close.

    >>> with TableWriter(out, units={"speed": "m/s"}, metadata={"topic": "/speed"}) as w:
    ...     for batch in batches:
    ...         w.write(batch)

    ``options`` go to ``pyarrow.parquet.ParquetWriter`` (e.g. ``use_byte_stream_split``).
    """

    def __init__(self, where, units: dict | None = None, metadata: dict | None = None, types: dict | None = None,
                 atomic: bool = False, **options):
        self.where, self.units, self.metadata, self.types = where, units, metadata, types
        self.options = {"compression": "zstd", **options}
        self.rows = 0
        self._writer = None
        self._ctx = atomic_path(Path(where), suffix=".parquet.tmp") if atomic else None
        self._target = None

    def __enter__(self):
        self._target = self._ctx.__enter__() if self._ctx is not None else self.where
        return self

    def write(self, cols: dict):
        import pyarrow.parquet as pq
        if self._target is None:
            self._target = self.where
        tb = table(cols, self.units, self.metadata, self.types)
        if self._writer is None:
            opts = dict(self.options)
            for key in ("use_dictionary", "use_byte_stream_split"):   # callables pick columns by type
                if callable(opts.get(key)):
                    opts[key] = opts[key](tb.schema) or False
            self._writer = pq.ParquetWriter(self._target, tb.schema, **opts)
        else:
            tb = tb.cast(self._writer.schema)
        self._writer.write_table(tb)
        self.rows += tb.num_rows

    def close(self):
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        elif self._writer is not None:
            try:
                self._writer.close()
            except Exception:
                pass
        if self._ctx is not None:
            return self._ctx.__exit__(exc_type, exc, tb)
        return False


def write_table(path, cols: dict, units: dict | None = None, metadata: dict | None = None, types: dict | None = None,
                atomic: bool = True, **options):
    """Write one table to ``path`` (atomically unless ``atomic=False``, e.g. when ``path`` is
    already a temporary file of :func:`~headmon.mcapio.atomic_outputs`)."""
    with TableWriter(path, units, metadata, types, atomic=atomic, **options) as w:
        w.write(cols)
    return w.rows
