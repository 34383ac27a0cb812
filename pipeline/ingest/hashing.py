"""sha256 of each input file computed while it is read (no extra pass over the file).

``ingest`` opens a :func:`session` over the files it is about to read; a reader opens its
file with :func:`open_input` (instead of ``open(path, "rb")``), which, inside a session,
returns a file object that feeds what is read to the file's hash. Reads need not be
sequential: the hash covers the file from byte 0 up to a high-water mark; a read that
starts past it first hashes the gap (``os.pread``, the skipped bytes only), a read behind it
hashes only what goes past it. :meth:`Session.digest` hashes whatever was never read (a
reader that stopped early, a mmap, a tail of zeros after the last block) and returns the
digest of the whole file, the same as :func:`headmon.mcapio.file_sha256`, whatever the
reader did. Outside a session, :func:`open_input` is ``open(path, "rb")``.
"""
from __future__ import annotations

import contextvars
import hashlib
import os
from contextlib import contextmanager
from pathlib import Path

_CHUNK = 1 << 20
_current: contextvars.ContextVar[Session | None] = contextvars.ContextVar("headmon_input_hashes", default=None)


class _State:
    def __init__(self, path: Path):
        self.path = path
        self.h = hashlib.sha256()
        self.done = 0          # bytes 0..done are in h
        self.caught_up = 0     # bytes hashed that no reader read there and then (gaps, the unread tail)

    def feed(self, fd: int, pos: int, data) -> None:
        end = pos + len(data)
        if end <= self.done:
            return
        if pos > self.done:
            self._catch_up(fd, pos)
        self.h.update(memoryview(data)[self.done - pos:])
        self.done = end

    def _catch_up(self, fd: int, to: int | None) -> None:
        while to is None or self.done < to:
            want = _CHUNK if to is None else min(_CHUNK, to - self.done)
            b = os.pread(fd, want, self.done)
            if not b:
                break
            self.h.update(b)
            self.done += len(b)
            self.caught_up += len(b)


class HashingFile:
    """A binary file whose reads feed a :class:`_State` (file-like: read, readinto, seek, tell)."""

    def __init__(self, path, state: _State):
        self._f = open(path, "rb", buffering=0)
        self._st = state
        self.name = str(path)

    def read(self, n: int = -1) -> bytes:
        pos = self._f.tell()
        if n is None or n < 0:
            parts = []
            while True:
                b = self._f.read(_CHUNK)
                if not b:
                    break
                parts.append(b)
            data = b"".join(parts)
        else:
            # a raw file may return short reads: fill the request like a buffered file does
            data = self._f.read(n)
            if data and len(data) < n:
                more = [data]
                got = len(data)
                while got < n:
                    b = self._f.read(n - got)
                    if not b:
                        break
                    more.append(b)
                    got += len(b)
                data = b"".join(more)
        if data:
            self._st.feed(self._f.fileno(), pos, data)
        return data

    def readinto(self, buf) -> int:
        pos = self._f.tell()
        n = self._f.readinto(buf)
        if n:
            self._st.feed(self._f.fileno(), pos, memoryview(buf)[:n])
        return n

    def read1(self, n: int = -1) -> bytes:
        return self.read(n if n is not None and n >= 0 else _CHUNK)

    def seek(self, off: int, whence: int = 0) -> int:
        return self._f.seek(off, whence)

    def tell(self) -> int:
        return self._f.tell()

    def fileno(self) -> int:
        return self._f.fileno()

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def writable(self) -> bool:
        return False

    @property
    def closed(self) -> bool:
        return self._f.closed

    def close(self) -> None:
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Session:
    """The hashes of one ingest's input files (regular files only). Inside another session
    (``outer``) a file it holds keeps its hash there: runs over one file (``ingest --split-by
    sensor`` of an APDM .h5, a run per sensor) hash it once, not once per run."""

    def __init__(self, paths, outer: Session | None = None):
        self.states: dict[str, _State] = {}
        for p in paths:
            p = Path(p)
            if p.is_file():
                k = _key(p)
                self.states[k] = (outer.states.get(k) if outer is not None else None) or _State(p)

    def state(self, path) -> _State | None:
        return self.states.get(_key(Path(path)))

    def digest(self, path) -> str:
        """The sha256 (hex) of the whole file: what was read, plus whatever was not."""
        st = self.state(path)
        if st is None:
            raise KeyError(f"{path}: not an input of this hashing session")
        fd = os.open(st.path, os.O_RDONLY)
        try:
            st._catch_up(fd, None)
        finally:
            os.close(fd)
        return st.h.copy().hexdigest()

    def extra_bytes(self, path) -> int:
        """Bytes hashed that no reader read (the catch-up reads): for tests and benchmarks."""
        st = self.state(path)
        return st.caught_up if st else 0


def _key(p: Path) -> str:
    try:
        return str(p.resolve())
    except OSError:
        return str(p)


@contextmanager
def session(paths):
    """Hash ``paths`` as the readers inside this block read them (:func:`open_input`); a file
    that an enclosing session holds is hashed there (once, whatever the runs inside)."""
    s = Session(paths, _current.get())
    token = _current.set(s)
    try:
        yield s
    finally:
        _current.reset(token)


def open_input(path):
    """``open(path, "rb")``, or inside a :func:`session` that holds ``path``, a
    :class:`HashingFile` that hashes what is read."""
    s = _current.get()
    st = s.state(path) if s is not None else None
    if st is None:
        return open(path, "rb")
    return HashingFile(path, st)
