"""``headmon ingest``: device recordings, captures, a live port or CSV -> raw.mcap."""
from __future__ import annotations

from pathlib import Path

import click

from headmon.cli.common import command_line, echo, output_option, positive, progress, stop_on_signals
from headmon.cli.params import param_options
from headmon.errors import InputError
from headmon.ingest.core import IngestParams, IngestResult


@click.command()
@click.argument("sources", nargs=-1, type=click.Path(path_type=Path))
@output_option("Output MCAP file (raw.mcap): /imu, /imu_raw, /events, device and link statistics.",
               formats=("mcap",))
@click.option("--split-by", "split_by", default=None, metavar="COLUMN",
              help="CSV: one MCAP per value of COLUMN; APDM .h5: --split-by sensor, one MCAP per sensor; -o must "
                   "contain {value} (e.g. -o ear_{value}.mcap).")
@click.option("--port", default=None, metavar="DEV",
              help="Record a live device on this serial port (e.g. /dev/ttyUSB0) instead of reading files.")
@click.option("--baud", type=click.IntRange(min=1), default=115200, show_default=True, help="Live port: baud rate, bit/s.")
@click.option("--duration", "duration_s", type=positive(), default=None,
              help="Live port: stop after this many seconds. Default: until Ctrl-C or SIGTERM.")
@param_options(IngestParams)
def ingest(sources, output, split_by, port, baud, duration_s, params) -> None:
    """SD logs, card image, capture, CSV, Axivity .cwa or live port -> raw.mcap

    Gaps stay visible (never filled); corrupt frames and blocks are skipped and counted
    (--strict fails instead, naming the file and byte offset).

    \b
    Example:
      headmon ingest sess/sd/ -o raw.mcap
      headmon ingest card.img --format image --session 3 -o raw.mcap
      headmon ingest serial.cap -o raw.mcap --strict
      headmon ingest recording.cwa -o raw.mcap
      headmon ingest sensor_data.csv --start-time 2026-12-12T10:00:00Z -o raw.mcap
      headmon ingest poses/*.csv --device-id XIO-1 -o poses.mcap
      headmon ingest ears.csv --where side=left --mount ear-pa-ml-si --columns ... -o left.mcap
      headmon ingest dizzyfix.bin --format thesis --rate 100 -o orientation.mcap
      headmon ingest --port /dev/ttyUSB0 --duration 60 -o raw.mcap
    """
    _check_split_output(output, split_by, params.where)
    command = command_line("ingest")
    if port:
        if sources:
            raise InputError("give either SOURCE files or --port DEV, not both")
        if params.where or split_by:
            raise InputError("--where and --split-by select rows of a CSV; a live port has one sensor")
        _live(port, output, baud, duration_s, params, command)
        return
    if split_by is not None:
        _split(list(sources), output, split_by, params, command)
        return
    if not sources:
        raise InputError("no input: pass SD log files, a directory, a card image, a capture or a CSV, or --port DEV")
    rep = _run_with_progress(list(sources), output, params, command)
    for m in rep.messages:
        echo(f"Warning: {m}")
    echo(_summary(output, rep))


def _check_split_output(output: Path, split_by: str | None, where: tuple | None) -> None:
    """--split-by and --where are one or the other, and {value} is in -o with --split-by only."""
    if split_by is not None and where is not None:
        raise click.UsageError("give --where (one sensor) or --split-by (one file per sensor), not both")
    if split_by is not None and "{value}" not in output.name:
        raise click.BadParameter(f"with --split-by the output names one file per value: put {{value}} in it "
                                 f"(e.g. -o {output.stem}_{{value}}{output.suffix or '.mcap'})", param_hint="'-o'")
    if split_by is None and "{value}" in output.name:
        raise click.BadParameter("{value} in the output is for --split-by COLUMN", param_hint="'-o'")


def _run_with_progress(sources: list, output: Path, params: IngestParams, command: str) -> IngestResult:
    """:func:`headmon.ingest.core.ingest` with a progress bar over the input bytes."""
    from headmon.ingest.core import ingest as run, total_bytes
    total = max(1, total_bytes(sources))
    done = [0]

    with progress(length=total, label="ingest") as bar:
        def step(n):
            done[0] += n
            bar.update(n)
        rep = run(sources, output, params, command=command, progress=step)
        bar.update(max(0, total - done[0]))   # parts of a card image that hold no log
    return rep


def _sdlog_extra(rep: IngestResult) -> str:
    """SD logs and card images: bad blocks, truncated bytes, damaged headers, skipped files."""
    ls = rep.link_stats
    extra = f", {ls['bad_blocks']} bad blocks, {ls['truncated_bytes']} truncated bytes"
    if ls.get("damaged_headers"):
        extra += f", {ls['damaged_headers']} damaged log header(s)"
    if ls.get("skipped_files"):
        extra += f", {ls['skipped_files']} file(s) skipped"
    return extra


def _serial_extra(rep: IngestResult) -> str:
    """A serial capture: CRC errors, bytes skipped, the device's own orientation samples."""
    ls = rep.link_stats
    extra = f", {ls['crc_errors']} CRC errors, {ls['bytes_skipped']} bytes skipped"
    if rep.orientation_samples:
        extra += f"; {rep.orientation_samples:,} device orientation samples (/device_orientation)"
    return extra


def _apdm_extra(rep: IngestResult) -> str:
    """An APDM .h5: the sensor read, its own orientation samples."""
    extra = f"; sensor {rep.link_stats['sensor']}"
    if rep.orientation_samples:
        extra += f", {rep.orientation_samples:,} device orientation samples (/device_orientation)"
    return extra


# the summary line's format-specific part (after the gaps), by format
_SUMMARY_EXTRA = {"sdlog": _sdlog_extra, "image": _sdlog_extra, "serial": _serial_extra, "apdm": _apdm_extra,
                  "geneactiv": lambda rep: f", {rep.link_stats['bad_pages']} corrupt pages skipped"}


def _summary(output: Path, rep: IngestResult) -> str:
    """The line ingest ends with: samples, files, gaps and what the format skipped."""
    from headmon.ingest import gap_summary
    ls = rep.link_stats
    if rep.format == "thesis":
        return (f"{output}: {rep.samples:,} orientation frames from {rep.files[0]['path']} at "
                f"{rep.device['sample_rate_hz']:g} Hz; {ls['bytes_skipped']} bytes skipped, {ls['bad_frames']} bad "
                f"frames")
    gaps, miss = gap_summary(ls)
    extra = ""
    if rep.format in _SUMMARY_EXTRA:
        extra = _SUMMARY_EXTRA[rep.format](rep)
    elif "bad_sectors" in ls:     # a sector-based device file (cwa ...)
        extra = f", {ls['bad_sectors']} bad sectors, {ls.get('truncated_bytes', 0)} truncated bytes"
    return (f"{output}: {rep.samples:,} samples from {len(rep.files)} {rep.format} file(s); "
            f"{gaps} gaps ({miss} samples missing){extra}")


def _split(sources: list, output: Path, column: str, params: IngestParams, command: str) -> None:
    """--split-by: one MCAP per value of the column, all or nothing; the CSV read once."""
    from headmon.ingest import formats
    from headmon.ingest.core import ingest_split
    form = formats.detect(sources[0]) if len(sources) == 1 and Path(sources[0]).is_file() else None
    if form is not None and form.name == "apdm":
        if column != "sensor":
            raise InputError(f"{sources[0]}: an APDM .h5 file splits by sensor only: --split-by sensor (not {column})")
        return _split_sensors(sources[0], output, params, command)

    def output_of(v: str) -> Path:
        return _value_output(output, v, f"{sources[0]}: --split-by {column}: the value {v!r}",
                             f"--where {column}=VALUE")

    for v, o, rep in ingest_split(sources, column, output_of, params, command=command):
        for m in rep.messages:
            echo(f"Warning: {m}")
        echo(f"{o}: {rep.samples:,} samples with {column}={v}")


def _value_output(output: Path, value: str, what: str, instead: str) -> Path:
    """-o with ``{value}`` replaced by ``value``; InputError naming ``what`` (and the option to use
    ``instead``) when the value cannot name a file."""
    if not value or "/" in value or value in (".", ".."):
        raise InputError(f"{what} cannot name a file; use {instead} -o NAME.mcap for it")
    return output.with_name(output.name.replace("{value}", value))


def _split_sensors(source, output, params, command) -> None:
    """--split-by sensor of an APDM .h5: one MCAP per sensor (its label in -o's {value}), all or nothing."""
    from dataclasses import replace

    from headmon.ingest import hashing
    from headmon.ingest.core import ingest as run
    from headmon.ingest.formats import apdm
    from headmon.mcapio import atomic_outputs
    if params.sensor is not None:
        raise click.UsageError("give --sensor (one sensor) or --split-by sensor (one file per sensor), not both")
    names = apdm.sensor_names(source)
    outs = [_value_output(output, v.replace(" ", "_"), f"{source}: --split-by sensor: the sensor {v!r}", f"--sensor {v}")
            for v in names]
    with atomic_outputs(*outs) as temps, hashing.session([source]):   # the file hashed once, not once per sensor
        reps = [run([source], tmp, replace(params, sensor=v), command=command) for v, tmp in zip(names, temps)]
    for v, o, rep in zip(names, outs, reps):
        for m in rep.messages:
            echo(f"Warning: {m}")
        echo(f"{o}: {rep.samples:,} samples of sensor {v}")


def _live(port, output, baud, duration_s, params, command) -> None:
    """--port: record the live device until --duration, Ctrl-C or SIGTERM, and say how it went."""
    from headmon.ingest.livecap import capture
    with stop_on_signals() as stop:
        echo(f"Recording {port} at {baud} baud" + (f" for {duration_s} s" if duration_s else " until Ctrl-C") + " ...")
        res = capture(port, output, baud=baud, duration_s=duration_s, params=params, should_stop=stop,
                      command=command)
    ls = res.link_stats
    if res.reason == "unplugged":
        echo(f"Warning: {res.message}")
    if res.samples == 0:
        echo(f"Warning: no samples received from {port} (is the device on, and the baud rate {baud} right?)")
    elif stop():
        echo(f"Stopped by {stop.name}.")
    echo(f"{output}: {res.samples:,} samples in {res.duration_s:.1f} s; {ls['sequence_gaps']} gaps "
         f"({ls['missing_samples']} samples missing), {ls['crc_errors']} CRC errors; "
         f"stop command {'sent' if res.stop_sent else 'not sent'}"
         + (" and acknowledged" if res.stop_acked else ""))
