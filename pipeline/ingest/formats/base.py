"""The contract every input format of ``headmon ingest`` implements: one module, one entry.

A format module (``headmon.ingest.formats.<name>``) defines ``FORMAT = InputFormat(...)``;
the registry (``headmon.ingest.formats.REGISTRY``) lists the modules. ``ingest --format``'s
choices, ``info`` on a raw file, the README's format table and the tests' list of formats
all come from the registry, so adding a format touches its module, its tests and its
README row (which ``tests/foundation/test_docs.py`` checks against the registry).

Detection is by content (magic bytes and structure), never by the file's suffix: a
format's ``detect`` gets the path and the file's first ``DETECT_BYTES`` bytes and answers
True only when the bytes are this format's (a directory or block device gets ``head=b""``).
It may raise :class:`headmon.errors.InputError` to refuse clearly: a file whose suffix
promises this format but whose bytes are not its (a text file named ``.cwa``), or bytes that
look like it but are taken only when asked for by name (``--format thesis``). ``suffixes``
are for messages only ("did you mean ..."), and for such a refusal.

``prepare(sources, params)`` returns the files to read and hash (a list of paths, or a
:class:`Prepared`: that list with the format's own findings in ``.context``, e.g. the SD
logs found in a folder and the files skipped there) and refuses what the format cannot
take (a directory, several files where one is meant ...). ``ingest`` gets that same object.
Readers open their files with :func:`headmon.ingest.hashing.open_input`, so that each
file's sha256 is computed in the same pass as the reading (``source``/``provenance``
metadata).

``ingest(files, w, params, events, report, mount)`` reads ``files`` (already checked by
``prepare``) and writes into ``w`` (a :class:`headmon.mcapio.StageWriter`-like writer:
``w.write(topic, schema, t_ns, **columns)``), in bounded memory (chunks, never the whole
file). It fills ``report`` (:class:`headmon.ingest.core._Report`):

- ``report.samples``: rows of ``/imu`` written;
- ``report.link_stats``: flat counters, ``source_format`` first, then what was read, what was
  damaged and lost (``bad_blocks``, ``checksum_errors``, ``missing_samples`` ...), each damage
  also an event in ``events`` (:class:`headmon.ingest.accounting.EventLog`) at its time,
  with the byte offset;
- ``report.device``: ``device_id``, ``sample_rate_hz``, ``start_time_ns``, ``end_time_ns``,
  ``start_time_source``, ``units`` (SI: m/s^2, rad/s, uT), ``has_gyro``, ``has_mag``,
  ``calibrated`` (what the file's own calibration did), plus the format's own ids
  (serial number, session id, sensor label ...);
- ``report.messages``: one line per thing a user must know (damage kept and counted, a
  sensor missing, ...).

A format module takes :mod:`headmon.ingest.core` as a module (``from headmon.ingest import
core``; ``core.DeviceStream`` inside its functions), not ``from headmon.ingest.core import X``
at its top: core imports the registry for ``--format``'s choices, so core is still loading
when the format modules are imported. ``options`` that name a field of one format or a few
(``session_id``, ``columns``, ``csv_rate_hz``, ``skip_rows``) are refused, by option name, for a
format that does not list them.

/imu columns are ``sample_index`` (uint32, running across the recording), ``accel``
(m/s^2, sensor frame), ``gyro`` (rad/s; all NaN when the device has no gyroscope) and
``mag`` (uT; all NaN when it has no magnetometer). ``mount`` (a 3x3 rotation or None) is
applied with :func:`headmon.ingest.mount.apply` before writing. With ``params.strict`` the
first damaged byte raises :class:`headmon.errors.CorruptInput` naming the file and offset.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

DETECT_BYTES = 4 << 20   # what detect() sees of a file (a CSV's header, a capture's first frames)
SI_UNITS = {"accel": "m/s^2", "gyro": "rad/s", "mag": "uT"}   # /imu's units (the ``device`` record's ``units``)


def si_claims(columns: dict[str, str], fix: Callable[[str], str],
              fix_signs: Callable[[str], str] | None = None) -> dict:
    """The claims (:func:`headmon.ingest.plausible.check_sensors`) of a source whose values are
    SI by its header (a device log's counts x sensitivities, an APDM dataset, a GENEActiv's
    calibrated x/y/z): ``columns``: quantity -> what its values are, ``fix(quantity)``: how to
    mend a sensor whose data are not in that unit, ``fix_signs(axes)``: how to mend gyroscope
    axes that look mirrored (``axes``: "x, z")."""
    def signs(s) -> str:
        assert fix_signs is not None
        return fix_signs(", ".join(a for a, v in zip("xyz", s) if v < 0))
    return {q: (col, SI_UNITS[q], 1.0, lambda u, q=q: fix(q), *((signs,) if q == "gyro" and fix_signs else ()))
            for q, col in columns.items()}


def one_file(sources, what: str) -> Path:
    """The one file of a format whose file is a whole recording (``what``: "the .cwa file"):
    a directory or several files are refused, naming what to give instead."""
    from headmon.errors import InputError
    for s in map(Path, sources):
        if s.is_dir():
            raise InputError(f"{s}: is a directory; give {what} itself")
    if len(sources) != 1:
        raise InputError(f"give one recording at a time ({len(sources)} files given); {what} is a whole recording")
    return Path(sources[0])


class Prepared(list):
    """The files ``prepare`` chose (a list of Paths), with the format's findings in ``context``."""

    def __init__(self, files=(), **context):
        super().__init__(Path(f) for f in files)
        self.context = context


@dataclass(frozen=True)
class InputFormat:
    """One input format: what ``ingest --format NAME`` and detection use.

    name: the ``--format`` value (``cwa``). title: the README's row name ("Axivity AX3/AX6
    (.cwa)"). sensors: what its files hold, for the README ("accel, gyro (AX6), temperature").
    suffixes: the usual file names' suffixes (messages only; detection is by content).
    detect(path, head) -> bool: True when ``head`` (the first DETECT_BYTES) is this format's.
    prepare(sources, params) -> list[Path]: the files to read (refuses directories, several
    files where one is meant ...); default: the sources as given, directories refused.
    ingest(files, w, params, events, report, mount): read and write, as the module says.
    summary(path) -> dict: what ``headmon info FILE`` prints of a raw file in this format
    (device, times, sensors, rate) without reading every sample; None: not offered.
    options: the IngestParams fields that apply (others given are refused by name).
    priority: detection order (lower first) where two formats could claim the same bytes.
    """
    name: str
    title: str
    sensors: str
    suffixes: tuple[str, ...]
    detect: Callable[[Path, bytes], bool]
    ingest: Callable
    prepare: Callable | None = None
    summary: Callable[[Path], dict] | None = None
    options: tuple[str, ...] = field(default_factory=tuple)
    priority: int = 50
