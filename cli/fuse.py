"""`headmon fuse`: orientation, FIR-filtered and gravity-free world-frame acceleration."""
from __future__ import annotations

from pathlib import Path

import click

from headmon.cli.common import command_line, batch_progress, echo, output_option
from headmon.cli.params import param_options
from headmon.fuse.core import FuseParams
from headmon.fuse.files import BATCH_SIZE


def _turns_aside(b: dict) -> str:
    """The bias line's word on the spans set aside as steady turns (headmon.fuse.bias.split_turns), "" when none."""
    n = b.get("spans_rejected_as_turns")
    return f", {n} more set aside as steady turns about the vertical," if n else ""


@click.command()
@click.argument("input", type=click.Path(dir_okay=False, path_type=Path))
@output_option("Output MCAP (fused.mcap): /orientation, /accel_world, /imu_filtered; /imu linked to INPUT (read from it; keep it beside).",
               formats=("mcap",))
@click.option("--noise", "noise_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="noise.json from `headmon calibrate noise`: sets the Kalman filter's process noise "
                   "(--method kalman only; other methods ignore it, with a warning). Default: built-in figures.")
@param_options(FuseParams)
@click.option("--batch-size", type=click.IntRange(min=1), default=BATCH_SIZE, show_default=True,
              help="Samples per processing batch (memory vs. speed).")
def fuse(input, output, noise_path, params, batch_size):
    """IMU.mcap -> FUSED.mcap: head orientation (sensor-to-ENU), gyro bias, flags,
    FIR-filtered IMU and gravity-free ENU acceleration.

    Reads /imu from `calibrate apply` (or `ingest` directly). A gap longer than
    --max-gap restarts the filter instead of integrating across it. A recording without a
    gyroscope (an accelerometer-only device) gets tilt from the low-passed accelerometer and
    no yaw (method accel-tilt; --method and --offline need a gyroscope).

    \b
    Example:
      headmon fuse imu.mcap -o fused.mcap
      headmon fuse imu.mcap -o fused6.mcap --no-mag --offline
      headmon fuse imu.mcap -o thesis.mcap --method kalman --noise noise.json
    """

    from headmon.fuse.files import fuse_file, load_noise

    noise = load_noise(noise_path) if noise_path else None
    command = command_line("fuse")
    # --method typed out (not its default): refused on a recording without a gyroscope
    given = click.get_current_context().get_parameter_source("method") not in (None, click.core.ParameterSource.DEFAULT)
    with batch_progress("fusing") as on_batch:
        s = fuse_file(input, output, params, noise=noise, command=command, batch_size=batch_size, on_batch=on_batch,
                      method_given=given)
    fc = s.flag_counts
    axes = "6-axis (no magnetometer in the input)" if s.no_magnetometer_in_input else \
        f"{'9' if s.mag else '6'}-axis"
    if s.yaw_observed is False:
        axes = "accelerometer only"
    echo(f"{output}: {s.samples} samples fused ({s.method}, {axes}"
         f"{', offline' if s.offline else ''}, {s.rate_hz:.4g} Hz); {len(s.restarts)} restart(s) at gaps; "
         f"rest {fc['rest']}, magnetic field not trusted {fc['mag_rejected']}, invalid {fc['invalid']} samples")
    b = s.gyro_bias or {}
    if b.get("estimated"):
        echo(f"{output}: gyroscope bias ({', '.join(f'{v:+.2f}' for v in b['first_bias_dps'])}) deg/s measured on "
             f"{b['still_spans']} still span(s) ({b['still_s']:g} s){_turns_aside(b)} and subtracted; it moved by "
             f"{b['drift_dps']:.2f} ± {b.get('drift_se_dps', 0):.2f} deg/s between them")
    from headmon.fuse.quality import quality_line
    echo(f"{output}: {quality_line(s.quality)}")
    hf = s.head_frame or {}
    if hf.get("mode") == "auto":
        from headmon.fuse.headframe import describe
        echo(f"{output}: {describe(hf)}")
