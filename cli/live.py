"""`headmon live`: a streaming device -> live head view (terminal, Foxglove) and live.mcap."""
from __future__ import annotations

import contextlib
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click

from headmon.cli.common import echo, is_interactive, output_option, positive, stop_on_signals
from headmon.cli.params import param_option
from headmon.ingest.accounting import gap_summary
from headmon.errors import InputError
from headmon.fuse.core import FuseParams

if TYPE_CHECKING:
    from headmon.calibrate import Calibration
    from headmon.live.session import LiveResult
    from headmon.live.simdev import SimDevice
    from headmon.live.view import LiveSink


def _fuse_option(name, onto=None):
    """`headmon fuse`'s option for the FuseParams field ``name`` (choices, range, default, help):
    live's filter options cannot drift from fuse's."""
    return param_option(FuseParams, name, onto)


@click.command()
@click.option("--port", default=None, metavar="DEV",
              help="Serial port of the device (e.g. /dev/ttyUSB0, /dev/serial/by-id/...). Reopened with "
                   "back-off if it disappears.")
@click.option("--sim", "sim", default=None, metavar="SCENARIO",
              help="Instead of --port: a built-in simulated device on a pty streaming a `headmon simulate` "
                   "scenario in real time (dizzyfix, skate, activities, static, calibration).")
@click.option("--sim-seed", type=int, default=0, show_default=True, help="--sim: random seed of the scenario.")
@output_option("Output MCAP (live.mcap): /imu, /imu_raw, /orientation, /accel_world, /events (with "
               "--device-orientation: /device_orientation, as `headmon ingest` writes it, and /events); metadata "
               "device, link_stats, live. Finalised on Ctrl-C / SIGTERM.", formats=("mcap",))
@click.option("--baud", type=click.IntRange(min=1), default=115200, show_default=True, help="Baud rate, bit/s.")
@click.option("--device-orientation", is_flag=True,
              help="Ask the device to stream its own orientation (compute-orientation mode, the firmware's "
                   "Kalman filter) instead of raw samples fused on the host; recorded as /device_orientation. "
                   "Default: raw samples. The --sim device runs the same filter.")
@click.option("--foxglove-port", type=click.IntRange(0, 65535), default=8765, show_default=True,
              help="TCP port of the Foxglove WebSocket server (0: any free port).")
@click.option("--foxglove-host", default="127.0.0.1", show_default=True,
              help="Address the Foxglove server binds to (default loopback only).")
@click.option("--no-foxglove", is_flag=True, help="Do not start the Foxglove WebSocket server.")
@click.option("--json-lines", is_flag=True,
              help="Print one JSON object per status update (and per link event) on stdout, for scripts.")
@click.option("--no-view", is_flag=True, help="No terminal status line (it is shown only on a TTY anyway).")
@click.option("--status-hz", type=positive(), default=4.0, show_default=True, help="Status updates per second.")
@click.option("--duration", "duration_s", type=positive(), default=None,
              help="Stop after this many seconds. Default: until Ctrl-C or SIGTERM.")
@click.option("--reconnect-timeout", "reconnect_timeout_s", type=positive(), default=None,
              help="End the session after this many seconds without a device. Default: keep retrying.")
@_fuse_option("method")
@_fuse_option("use_mag")
@_fuse_option("declination_deg", onto=f"{FuseParams().declination_deg:g}, or the simulator's field with --sim")
@click.option("--cal", "cal_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Calibration file (headmon calibrate fit) applied before fusing and showing; /imu is "
                   "recorded uncalibrated as ingest writes it. Default: nominal sensitivities.")
@click.option("--flush-s", type=positive(), default=1.0, show_default=True,
              help="Seconds of data written to the MCAP per batch (memory stays bounded).")
def live(port, sim, sim_seed, output, baud, device_orientation, foxglove_port, foxglove_host, no_foxglove, json_lines,
         no_view, status_hz, duration_s, reconnect_timeout_s, method, mag, declination_deg, cal_path, flush_s):
    """DEVICE (--port or --sim) -> live view (terminal, Foxglove) + LIVE.mcap

    Puts the device in streaming mode (GET_INFO, TIME_SYNC, START_TRANSMIT), runs the
    orientation filter of `headmon fuse` on each packet as it arrives, shows roll, pitch,
    yaw, rates, sample rate and link quality, publishes the head pose and a head model to
    the Foxglove app (open ws://127.0.0.1:8765 in it), and records everything at once.
    Unplugging the device keeps the session: the port is reopened when it comes back.

    \b
    Example:
      headmon live --port /dev/ttyUSB0 -o session.mcap
      headmon live --sim dizzyfix -o demo.mcap --duration 60
      headmon live --port /dev/ttyUSB0 --json-lines --no-foxglove -o s.mcap | jq .yaw_deg
    """
    if bool(port) == bool(sim):
        raise InputError("give either --port DEV (a device) or --sim SCENARIO (a simulated one)")
    from headmon.live.session import LiveParams, run_live

    cal = None
    if cal_path is not None:
        from headmon.calibrate.files import load_calibration
        cal = load_calibration(cal_path)
    simdev = _sim_device(sim, sim_seed)
    if declination_deg is None:
        declination_deg = simdev.declination_deg if simdev is not None else FuseParams().declination_deg
    params = LiveParams(baud=baud, device_orientation=device_orientation,
                        fuse=FuseParams(method=method, use_mag=mag, declination_deg=declination_deg),
                        flush_s=flush_s, status_s=1.0 / status_hz, duration_s=duration_s,
                        reconnect_timeout_s=reconnect_timeout_s, calibration=cal)
    # closed in reverse order once the session ended: the views, then the simulated device
    with contextlib.ExitStack() as closing:
        if simdev is not None:
            simdev.start()
            closing.callback(simdev.close)
            port = simdev.port
        with stop_on_signals() as stop:
            sinks = _open_sinks(closing, no_foxglove, foxglove_host, foxglove_port, json_lines, no_view)
            what = f"simulated {sim} device on {port}" if sim else port
            echo(f"Live: {what} -> {output}" + (f" for {duration_s:g} s" if duration_s else " until Ctrl-C"))
            res = run_live(port, output, params, sinks, should_stop=stop)
    _warn_after(res, port, baud, device_orientation, cal, cal_path, stop.name if stop() else None)
    ls = res.link_stats
    lat = res.latency_ms
    gaps, missing = gap_summary(ls)
    echo(f"{output}: {res.samples:,} samples, {res.orientations:,} orientations in {res.duration_s:.1f} s; "
         f"{gaps or 0} gaps ({missing or 0} samples missing), "
         f"{ls.get('crc_errors', 0)} CRC errors, {res.disconnects} disconnect(s)"
         + (f"; latency median {lat['median']:.1f} ms, p95 {lat['p95']:.1f} ms" if lat.get("count") else ""))


def _sim_device(sim: str | None, seed: int) -> SimDevice | None:
    """--sim: the simulated device of that scenario, not started yet (every option is checked
    first); None without --sim."""
    if not sim:
        return None
    from headmon.live.simdev import SimDevice
    from headmon.simulate import SCENARIOS
    if sim not in SCENARIOS:
        raise InputError(f"--sim {sim}: unknown scenario; choose one of {', '.join(SCENARIOS)}")
    return SimDevice(sim, seed=seed)


def _open_sinks(closing: contextlib.ExitStack, no_foxglove: bool, host: str, port: int, json_lines: bool,
                no_view: bool) -> list[LiveSink]:
    """The views asked for: the Foxglove server (its URL said), JSON lines on stdout, the
    terminal status line (on a TTY, not with -q); each closed by ``closing``."""
    from headmon.live.view import JsonLinesView, TerminalView
    sinks: list[LiveSink] = []
    if not no_foxglove:
        from headmon.live.foxpub import FoxglovePublisher
        fox = FoxglovePublisher(host, port)
        closing.callback(fox.close)
        sinks.append(fox)
        echo(f"Foxglove: {fox.url} (open it in the Foxglove app: Open connection -> Foxglove WebSocket)")
    if json_lines:
        sinks.append(JsonLinesView(sys.stdout))
    ctx = click.get_current_context(silent=True)
    quiet = bool(ctx and ctx.find_root().obj and ctx.find_root().obj.get("quiet"))
    if not no_view and not quiet and is_interactive():
        term = TerminalView(sys.stderr)
        closing.callback(term.close)
        sinks.append(term)
    return sinks


def _warn_after(res: LiveResult, port: str, baud: int, device_orientation: bool, cal: Calibration | None,
                cal_path: Path | None, stopped_by: str | None) -> None:
    """What the session's end should make the user check: no orientation frames, the end
    reason, the signal that stopped it, a calibration of another device, no samples at all."""
    if device_orientation and res.mode == "host-fusion" and res.samples:
        echo(f"Warning: --device-orientation: {port} sent raw samples, no orientation frames; they were fused "
             "on the host (live mode host-fusion)")
    if res.message and res.reason not in ("stopped", "duration"):
        echo(f"Warning: {res.message}")
    if stopped_by is not None:
        echo(f"Stopped by {stopped_by}.")
    if cal is not None and "calibration_not_applied" in res.link_stats.get("events_by_kind", {}):
        echo(f"Warning: {cal_path} is for device {cal.device_id!r}, not {res.device.get('device_id')!r}: "
             f"not applied (fused nominal SI values)")
    if res.samples == 0 and res.orientations == 0:
        echo(f"Warning: no samples received from {port} (is the device on, and the baud rate {baud} right?)")
