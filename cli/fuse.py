"""`headmon fuse`: orientation, FIR-filtered and gravity-free world-frame acceleration."""
from __future__ import annotations

from pathlib import Path

import click

from headmon.cli.common import FloatRange, echo, output_option, positive, progress


@click.command()
@click.argument("input", type=click.Path(dir_okay=False, path_type=Path))
@output_option("Output MCAP (fused.mcap): /orientation, /accel_world, /imu_filtered, /imu copied through.",
               formats=("mcap",))
@click.option("--method", type=click.Choice(["vqf", "complementary", "kalman"]), default="vqf", show_default=True,
              help="Orientation filter: vqf (VQF 2023, most accurate), complementary (thesis Fig. 2.3), "
                   "kalman (thesis App. B; the device's filter, schemas/kalman.md).")
@click.option("--no-mag", is_flag=True, help="6-axis fusion (ignore the magnetometer; heading then drifts). "
                                              "Default: 9-axis.")
@click.option("--offline", is_flag=True, help="Acausal offline VQF (uses future samples; recorded sessions "
                                               "only). Default: online, as live.")
@click.option("--noise", "noise_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="noise.json from `headmon calibrate noise`: sets the Kalman filter's process noise "
                   "(--method kalman only; other methods ignore it, with a warning). Default: built-in figures.")
@click.option("--kalman-tilt", type=click.Choice(["euler", "thesis"]), default="euler", show_default=True,
              help="--method kalman: roll/pitch from the accelerometer as exact Euler angles (atan2) or as "
                   "thesis eqs. 11-12 print them (the device's COMPUTE_ORIENTATION has the same choice; "
                   "schemas/kalman.md).")
@click.option("--declination-deg", type=FloatRange(-180, 180), default=0.0, show_default=True,
              help="Magnetic declination, degrees east: 9-axis heading to true north (0: magnetic north).")
@click.option("--rate-hz", type=positive(), default=None,
              help="Sample rate in Hz. Default: from the device metadata, else the time stamps.")
@click.option("--tau-acc", type=positive(), default=3.0, show_default=True,
              help="VQF accelerometer time constant, s (small: trust accelerometer). Use 10-20 for speed "
                   "skating: sustained centripetal acceleration in the turns (pipeline/fuse/ACCURACY.md).")
@click.option("--tau-mag", type=FloatRange(min=0), default=9.0, show_default=True,
              help="VQF magnetometer time constant, s (small: trust magnetometer).")
@click.option("--fir-order", type=click.IntRange(min=2), default=28, show_default=True,
              help="FIR order M (even; delay M/2 samples). Thesis: 28.")
@click.option("--fir-beta", type=FloatRange(min=0), default=4.11, show_default=True, help="Kaiser window beta. Thesis: 4.11.")
@click.option("--fir-cutoff-hz", type=positive(), default=6.0, show_default=True,
              help="FIR cut-off (-6 dB point), Hz. Thesis: 6 Hz.")
@click.option("--fir-mode", type=click.Choice(["causal", "zero_phase"]), default="causal", show_default=True,
              help="causal: as on the device (delay M/2 samples); zero_phase: delay-compensated.")
@click.option("--fir-gyro", is_flag=True,
              help="Low-pass the gyroscope in /imu_filtered too. Default: accelerometer and magnetometer "
                   "only, as the thesis (§4.5.1) and the device.")
@click.option("--max-gap", "max_gap_s", type=positive(), default=1.0, show_default=True,
              help="Gaps in time or sample index longer than this (s) restart the filter.")
@click.option("--batch-size", type=click.IntRange(min=1), default=1_000_000, show_default=True,
              help="Samples per processing batch (memory vs. speed).")
def fuse(input, output, method, no_mag, offline, noise_path, kalman_tilt, declination_deg, rate_hz, tau_acc, tau_mag, fir_order, fir_beta,
         fir_cutoff_hz, fir_mode, fir_gyro, max_gap_s, batch_size):
    """IMU.mcap -> FUSED.mcap: head orientation (sensor-to-ENU), gyro bias, flags,
    FIR-filtered IMU and gravity-free ENU acceleration.

    Reads /imu from `calibrate apply` (or `ingest` directly). A gap longer than
    --max-gap restarts the filter instead of integrating across it.

    \b
    Example:
      headmon fuse imu.mcap -o fused.mcap
      headmon fuse imu.mcap -o fused6.mcap --no-mag --offline
      headmon fuse imu.mcap -o thesis.mcap --method kalman --noise noise.json
    """
    import sys

    from headmon.fuse.core import FuseParams
    from headmon.fuse.files import fuse_file, load_noise

    params = FuseParams(method=method, use_mag=not no_mag, offline=offline, declination_deg=declination_deg, rate_hz=rate_hz, tau_acc_s=tau_acc,
                        tau_mag_s=tau_mag, fir_order=fir_order, fir_beta=fir_beta, fir_cutoff_hz=fir_cutoff_hz,
                        fir_mode=fir_mode, fir_gyro=fir_gyro, max_gap_s=max_gap_s, kalman_tilt=kalman_tilt)
    noise = load_noise(noise_path) if noise_path else None
    command = "headmon " + " ".join(sys.argv[1:]) if sys.argv and sys.argv[0].endswith("headmon") else "headmon fuse"
    with progress(length=100, label="fusing") as bar:
        state = {"pct": 0}

        def on_batch(done, total):
            pct = int(100 * done / max(total, 1))
            bar.update(pct - state["pct"])
            state["pct"] = pct

        s = fuse_file(input, output, params, noise=noise, command=command, batch_size=batch_size, on_batch=on_batch)
    fc = s["flag_counts"]
    axes = "6-axis (no magnetometer in the input)" if s.get("no_magnetometer_in_input") else \
        f"{'9' if s['mag'] else '6'}-axis"
    echo(f"{output}: {s['samples']} samples fused ({s['method']}, {axes}"
         f"{', offline' if s['offline'] else ''}, {s['rate_hz']:.4g} Hz); {len(s['restarts'])} restart(s) at gaps; "
         f"rest {fc['rest']}, magnetic field not trusted {fc['mag_rejected']}, invalid {fc['invalid']} samples")
    if s["mag"] and s["method"] == "vqf" and fc["mag_rejected"] > 0.5 * max(s["samples"], 1):
        # VQF takes a field as its reference only after seconds of turning (>= 20 deg/s); on a
        # still or a gently moving recording it keeps flagging it, and heading then leans on the gyro
        echo(f"{output}: the magnetic field was not trusted for {100 * fc['mag_rejected'] / s['samples']:.0f} % of "
             "the samples (disturbed, or not yet confirmed: VQF confirms a field while the head turns); heading "
             "there follows the gyroscope and corrects slowly")
