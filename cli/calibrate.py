"""`headmon calibrate`: fit, apply and inspect sensor calibrations; noise figures."""
from __future__ import annotations

import json
from pathlib import Path

import click

from headmon.calibrate.files import BATCH_SIZE, METHODS, METHODS_HELP, CheckParams, FitParams, NoiseParams
from headmon.calibrate.pair import PairParams, PairResult
from headmon.cli.common import command_line, InPlaceOption, batch_progress, echo, output_option
from headmon.cli.params import param_options

_PATH = click.Path(dir_okay=False, path_type=Path)


@click.group()
def calibrate():
    """Sensor calibration (thesis §4.1) and noise figures (Table 4.2).

    \b
    Example:
      headmon calibrate fit --method six-pose poses.mcap -o cal.json
      headmon calibrate fit --method turntable tt.mcap --reference truth.parquet --update cal.json
      headmon calibrate fit --method mag poses.mcap turn.mcap --field-ut 54.5 --update cal.json
      headmon calibrate apply raw.mcap --cal cal.json -o imu.mcap
      headmon calibrate noise still.mcap -o noise.json
      headmon calibrate pair left.mcap right.mcap -o pair.json
    """


@calibrate.command(short_help="SESSION.mcap... -> CAL.json: fit a calibration for one device.")
@click.argument("sessions", nargs=-1, required=True, type=_PATH)
@click.option("--method", required=True,
              type=click.Choice(METHODS),   # the library's list: a method added there is an option here
              help=METHODS_HELP)   # each method's line, from its registry entry
@output_option("Calibration JSON to write. Default with --update: the file being updated.", required=False,
               formats=("json",))
@click.option("--update", "update", cls=InPlaceOption, type=_PATH, default=None,
              help="Existing calibration JSON: keep its other sensors and replace only those this method fits "
                   "(and use its accel/gyro for the mag heading check). Default: start a new file.")
@click.option("--force", is_flag=True, help="Merge even when the sessions' device id differs from --update's.")
@click.option("--reference", "reference", multiple=True, type=_PATH,
              help="turntable: reference rate file per session (Parquet/CSV: sample_index, reference_rate_rad_s, "
                   "e.g. a simulated session's truth.parquet).")
@click.option("--regions", type=_PATH, default=None,
              help="ferraris: imucal-style section list JSON ({'x_p': {'start':..,'end':..}, ...}) in samples. "
                   "Default: found automatically.")
@param_options(FitParams)
def fit(sessions, method, output, update, force, reference, regions, params):
    """SESSION.mcap... -> CAL.json: fit a calibration for one device.

    Each method replaces only the sensors it calibrates, so one file can hold the
    accelerometer from six-pose, the gyroscope from turntable and the magnetometer from
    a rotation session (chain them with --update).

    \b
    Example:
      headmon calibrate fit --method six-pose poses.mcap -o cal.json
      headmon calibrate fit --method turntable tt.mcap --reference sim/truth.parquet --update cal.json
      headmon calibrate fit --method mag poses.mcap turn.mcap --field-ut 54.5 --update cal.json
      headmon calibrate fit --method mag-gyro turn.mcap --update cal.json -o cal-thesis.json
      headmon calibrate fit --method ferraris session.mcap -o cal.json
    """
    from headmon.calibrate.files import fit_file, load_calibration, save_json
    from headmon.errors import ConfigError

    if output is None and update is None:
        raise ConfigError("give -o CAL.json (or --update CAL.json to update a file in place)")
    base = load_calibration(update) if update is not None else None
    cal = fit_file(method, list(sessions), base=base, params=params, regions=regions,
                   reference=list(reference) or None, force=force)
    dst = output or update
    save_json(cal.to_json(), dst)
    echo(f"{dst}: {method} calibration of {cal.device_id or 'unknown device'} "
         f"({', '.join(f'{s}: {c.method}' for s, c in cal.sensors.items())})")
    for line in _summary_lines(cal, only=_method_sensors(method)):
        echo("  " + line)


def _method_sensors(method):
    from headmon.calibrate.files import CALIBRATION_METHODS
    return CALIBRATION_METHODS[method].sensors


def _summary_lines(cal, only=None):
    import numpy as np

    from headmon.quat import GRAVITY

    out = []
    for s, c in cal.sensors.items():
        if only and s not in only:
            continue
        d = np.diag(c.matrix)
        if s == "accel":
            b = ", ".join(f"{v / GRAVITY * 1000:+.1f}" for v in c.bias)
            res = c.residuals.get("rms_mg")
            out.append(f"accel ({c.method}): gains {', '.join(f'{v:.4f}' for v in d)}; bias {b} mg"
                       + (f"; residual {res:.2f} mg RMS" if res is not None else ""))
        elif s == "gyro":
            b = ", ".join(f"{np.degrees(v):+.3f}" for v in c.bias)
            out.append(f"gyro ({c.method}): gains {', '.join(f'{v:.4f}' for v in d)}; bias {b} deg/s")
        else:
            hc = c.fit_quality.get("heading_check") or []
            if any("skipped" not in x for x in hc):
                hc = [x for x in hc if "skipped" not in x]    # sessions without a level turn: not checked
            h = "; ".join(f"heading vs gyro {x['raw_vs_gyro_rms_deg']:.1f} -> {x['calibrated_vs_gyro_rms_deg']:.1f} deg "
                          "RMS (raw -> calibrated)" if "skipped" not in x else f"heading check skipped: {x['skipped']}"
                          for x in hc)
            b = ", ".join(f"{v:+.1f}" for v in c.bias)
            fit = c.fit_quality.get("fit")
            if c.method == "mag-gyro":
                amp = c.fit_quality.get("amplitude_uT") or []
                fit = f"{fit}, x/y gains {', '.join(f'{v:.4f}' for v in d[:2])}" + (
                    f" (amplitudes {', '.join(f'{v:.2f}' for v in amp)} uT)" if amp else "")
            if c.extra.get("observed") == "plane":
                ax, kept = c.extra.get("unobservable_axis"), c.extra.get("unobservable_kept")
                fit = f"{fit}, axis {ax} not observed: kept {kept}"
            elif c.extra.get("field_uT") is not None:
                fit = f"{fit}, field {c.extra['field_uT']:.1f} uT"
            # mag-gyro's offsets also hold the soft iron's share of the vertical field (level device)
            what = "offset" if c.method == "mag-gyro" else "hard iron"
            out.append(f"mag ({c.method}, {fit}): {what} {b} uT" + (f"; {h}" if h else ""))
    return out


@calibrate.command()
@click.argument("input", type=_PATH)
@click.option("--cal", "cal_path", required=True, type=_PATH, help="Calibration JSON from `headmon calibrate fit`.")
@output_option("Calibrated MCAP (imu.mcap): /imu calibrated, other topics and metadata copied.", formats=("mcap",))
@click.option("--force", is_flag=True,
              help="Apply even if the calibration's device id differs from the file's (prints a warning), or the "
                   "file is already calibrated.")
@click.option("--batch-size", type=click.IntRange(1), default=BATCH_SIZE, show_default=True, help="Samples per batch.")
def apply(input, cal_path, output, force, batch_size):
    """RAW.mcap -> IMU.mcap: apply a calibration to /imu.

    The calibration must belong to the device that recorded the file (device metadata).
    Apply it before `headmon fuse`: a fused file is refused, as its orientation was
    computed from the uncalibrated readings (calibrate the ingest output, then fuse).

    \b
    Example:
      headmon calibrate apply raw.mcap --cal cal.json -o imu.mcap
    """
    from headmon.calibrate.files import apply_file, load_calibration

    cal = load_calibration(cal_path)
    with batch_progress("calibrating") as on_batch:
        s = apply_file(input, cal, output, force=force, command=command_line("calibrate"), batch_size=batch_size, on_batch=on_batch)
    echo(f"{output}: {s.samples} samples calibrated with {cal_path} ({s.method}, device {s.device_id})")


@calibrate.command()
@click.argument("input", type=_PATH)
@click.option("--cal", "cal_path", required=True, type=_PATH, help="Calibration JSON to check.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@param_options(CheckParams)
def check(input, cal_path, as_json, params):
    """VALIDATION.mcap -> Table 4.1 on stdout: a still pose of known acceleration, before and
    after calibration, and the error in %.

    \b
    Example:
      headmon calibrate check pose45.mcap --cal cal.json
      headmon calibrate check flat.mcap --cal cal.json --expect-mg 0,0,1000
    """
    from headmon.calibrate.files import check_file, load_calibration

    r = check_file(input, load_calibration(cal_path), params)
    if as_json:
        click.echo(json.dumps(r.as_dict(), indent=2))
        return
    fmt = lambda v: "n/a" if v is None else f"{v:.2f}"  # noqa: E731
    click.echo(f"{'axis':<18}{'X':>12}{'Y':>12}{'Z':>12}")
    click.echo(f"{'expected (mg)':<18}" + "".join(f"{v:>12.1f}" for v in r.expected_mg))
    click.echo(f"{'pre-calibration':<18}" + "".join(f"{v:>12.4f}" for v in r.pre_calibration_mg))
    click.echo(f"{'post-calibration':<18}" + "".join(f"{v:>12.4f}" for v in r.post_calibration_mg))
    click.echo(f"{'error (%)':<18}" + "".join(f"{fmt(v):>12}" for v in r.error_pct))


@calibrate.command(name="noise")
@click.argument("input", type=_PATH)
@output_option("Noise JSON (noise.json): variance, kurtosis, Allan deviation, filter noise values.",
               formats=("json",))
@click.option("--cal", "cal_path", type=_PATH, default=None,
              help="Calibrate first with this calibration JSON. Default: use the file as it is.")
@param_options(NoiseParams)
def noise_cmd(input, output, cal_path, params):
    """STILL.mcap -> NOISE.json: sensor noise of a still recording (Table 4.2, Allan deviation).

    The device must lie still for the whole recording: a recording whose accel or gyro
    spread is far above sensor noise (it moved) is refused.

    \b
    Example:
      headmon calibrate noise still.mcap -o noise.json
      headmon fuse imu.mcap -o fused.mcap --method kalman --noise noise.json
    """
    from headmon.calibrate.files import load_calibration, noise_file

    cal = load_calibration(cal_path) if cal_path else None
    r = noise_file(input, output, params=params, calibration=cal)
    echo(f"{output}: {r.duration_s:.0f} s still at {r.sample_rate_hz:.4g} Hz")
    for name, s in r.sensors.items():
        k = ", ".join(f"{v:.4g}" for v in s["kurtosis"])
        n = ", ".join(f"{v:.3g}" for v in s["noise_density_one_sided"])
        echo(f"  {name}: kurtosis {k}; noise density {n} {s['white_noise_density_unit']}")
    g = r.sensors.get("gyro")
    if g:
        echo(f"  gyro: ARW {', '.join(f'{v:.3g}' for v in g['angle_random_walk_deg_per_sqrt_h'])} deg/sqrt(h); "
             f"bias instability {', '.join(f'{v:.3g}' for v in g['bias_instability_deg_per_h'])} deg/h")
    absent = r.sensors_absent or []
    if absent:
        echo(f"  not measured: {', '.join(absent)} (the recording has no such readings; fuse --noise has no figures of it)")


@calibrate.command(short_help="A.mcap B.mcap -> PAIR.json: the rotation between two sensors on one head; a mirror named.")
@click.argument("a", metavar="A.mcap", type=_PATH)
@click.argument("b", metavar="B.mcap", type=_PATH)
@output_option("Pair JSON to write (every figure). Default: the summary only.", required=False, formats=("json",))
@param_options(PairParams)
def pair(a, b, output, params):
    """A.mcap B.mcap -> summary (and PAIR.json): compare two recordings of one head over their
    common time.

    A rigid head turns both sensors alike, so their angular rates give the rotation from A's
    axes to B's (omega_B = R omega_A; Wahba/Kabsch fit), its residual and the per-axis rate
    correlations, before and after. The accelerometer must agree with the same rotation: when
    it does only with some axes negated (a mirror image, e.g. a medio-lateral axis that points
    the other way on one ear), the verdict is MIRRORED and names the axes to negate, as the
    --columns option that ingests B (or A) again. Which of the two is right the pair cannot
    tell: check each device's axis convention. Exit 0 for any verdict (a mirror is a finding);
    too little common time or rotation is an error.

    \b
    Example:
      headmon calibrate pair left.mcap right.mcap
      headmon calibrate pair left.mcap right.mcap -o pair.json --min-rate-dps 10
    """
    import warnings

    from headmon.calibrate.pair import pair_files
    from headmon.errors import HeadmonWarning

    r = pair_files(a, b, output, params=params)
    for line in _pair_lines(r):
        click.echo(line)
    if r.verdict in ("mirrored", "inconsistent"):
        assert r.fix is not None   # a mirror or an inconsistency always names a fix on each side
        fb, fa = r.fix["B"], r.fix["A"]
        how = lambda f, p: (f"--columns '{f['columns']}'" if f.get("columns")  # noqa: E731
                            else f"its {f['words']} negated") + f" ({p})"
        warnings.warn(f"{r.verdict.upper()}: {b} and {a} do not describe one rigid head: {b}'s "
                      f"{fb['words']} point the other way relative to {a}'s; ingest {b} again with "
                      f"{how(fb, 'B')}, or {a} with {how(fa, 'A')}, whichever device's axis convention is wrong",
                      HeadmonWarning, stacklevel=1)
    elif r.verdict == "no fit":
        warnings.warn(f"NO FIT: {a} and {b} turn differently ({_fig(r.residual_share, '.0f', 100)} % of the rate RMS left "
                      "by the best rotation or reflection): not two sensors on one head over this time, or their "
                      "clocks are further apart than --max-lag-s", HeadmonWarning, stacklevel=1)
    if output is not None:
        echo(f"{output}: pair figures written")


def _fig(v: float | None, spec: str, scale: float = 1.0) -> str:
    """A figure of the pair document as ``format(scale * v, spec)``; None (not finite, as the
    document writes it: a correlation of an axis that did not vary) shown as a NaN was: nan."""
    return format(float("nan") if v is None else scale * v, spec)


def _pair_lines(r: PairResult) -> list[str]:
    """The human summary of :func:`headmon.calibrate.pair.pair_files`'s result."""
    from headmon.calibrate.pair import axis_words

    f3 = lambda v: ", ".join(_fig(x, "+.3f") for x in v)  # noqa: E731
    rot = r.rotation
    about = f"{rot['angle_deg']:.1f} deg about {axis_words(rot['axis'])}"
    c = r.common
    out = [f"A {r.a} ({r.device_a or 'unknown device'}), B {r.b} ({r.device_b or 'unknown device'})",
           f"common time {c['overlap_s']:.1f} s at {c['rate_hz']:.4g} Hz ({c['interpolated']} interpolated); "
           f"{r.samples_used} samples with rotation ({_fig(r.seconds_used, '.1f')} s) used"]
    lag = r.time_offset
    if lag.get("offset_s") is not None:
        off = lag["offset_s"]
        out.append(f"time offset: B's rates {'lag' if off > 0 else 'lead'} A's by {abs(off):.3f} s "
                   f"({abs(off) / lag['step_s']:.1f} samples{'; B shifted by it for the fit' if lag.get('applied') else ''})")
    fixed = " (with the fix below)" if r.fix else ""
    out += [f"rotation A -> B{fixed}: {about}; quaternion w,x,y,z {f3(rot['quaternion_wxyz'])}",
            f"angular-rate residual: {_fig(r.residual_dps, '.2f')} deg/s RMS, {_fig(r.residual_share, '.1f', 100)} % "
            f"of the rate RMS ({_fig(r.rate_rms_dps, '.1f')} deg/s); best reflection "
            f"{_fig(r.reflection['residual_dps'], '.2f')} deg/s",
            f"rate correlation x, y, z: as recorded {f3(r.correlation_before)}; after the fit "
            f"{f3(r.correlation_after)}"]
    if r.accel:
        out.append(f"accelerometer vs the rotation (0.5 s averages): {_fig(r.accel['residual_m_s2'], '.2f')} m/s^2 "
                   f"RMS{fixed} (as recorded {_fig(r.accel['residual_as_recorded_m_s2'], '.2f')})")
    v = r.verdict
    if v == "same frame":
        out.append(f"verdict: same frame (rotated by {about}, below {r.params['same_frame_deg']:g} deg)")
    elif v == "rotated":
        out.append(f"verdict: rotated by {about}")
    elif v == "no fit":
        out.append(f"verdict: NO FIT: the rates disagree ({_fig(r.residual_share, '.0f', 100)} % of their RMS left by "
                   "the best fit): not one head, or not one time")
    else:
        assert r.fix is not None   # mirrored or inconsistent: a fix on each side
        fb, fa = r.fix["B"], r.fix["A"]
        out.append(f"verdict: {v.upper()}: negate B's {fb['words']}"
                   + (f" in --columns: {fb['columns']}" if fb.get("columns") else "")
                   + f" (then rotated by {fb['remaining_rotation']['angle_deg']:.1f} deg)")
        out.append(f"  or A's {fa['words']}" + (f" in --columns: {fa['columns']}" if fa.get("columns") else "")
                   + "; the pair cannot tell which device's axes are wrong: check each one's axis convention")
    return out


@calibrate.command()
@click.argument("cal_path", metavar="CAL.json", type=_PATH)
@click.option("--json", "as_json", is_flag=True, help="Print the file's JSON (normalised) instead of a summary.")
def show(cal_path, as_json):
    """CAL.json -> summary on stdout: device, methods, matrices, biases, residuals.

    \b
    Example:
      headmon calibrate show cal.json
    """
    import numpy as np

    from headmon.calibrate.files import load_calibration

    cal = load_calibration(cal_path)
    if as_json:
        click.echo(cal.to_json(), nl=False)
        return
    click.echo(f"device {cal.device_id or '(unknown)'}; date {cal.date}; method {cal.method}")
    for line in _summary_lines(cal):
        click.echo(line)
    for s, c in cal.sensors.items():
        click.echo(f"{s} matrix ({c.method}, {c.date}):")
        for row in np.asarray(c.matrix):
            click.echo("  " + "  ".join(f"{v:+.6f}" for v in row))


@calibrate.command(name="import")
@click.argument("imucal_path", metavar="IMUCAL.json", type=_PATH)
@output_option("headmon calibration JSON to write.", formats=("json",))
@click.option("--device-id", default=None, help="Device id to record. Default: from --sens-from, else none.")
@click.option("--sens-from", type=_PATH, default=None,
              help="A raw.mcap of the device: its nominal sensitivities convert an imucal calibration of raw "
                   "counts ('a.u.'). Default: none (the imucal file must be in physical units).")
def import_cmd(imucal_path, output, device_id, sens_from):
    """IMUCAL.json -> CAL.json: convert an imucal (Ferraris/Turntable, format 2.0) calibration.

    \b
    Example:
      headmon calibrate import imucal_cal.json -o cal.json --sens-from raw.mcap
    """
    from headmon.calibrate.files import import_imucal, save_json

    cal = import_imucal(imucal_path, device_id=device_id, sens_from=sens_from)
    save_json(cal.to_json(), output)
    echo(f"{output}: imported {imucal_path} (accel, gyro) for device {cal.device_id or 'unknown'}")


@calibrate.command(name="export")
@click.argument("cal_path", metavar="CAL.json", type=_PATH)
@output_option("imucal JSON to write (format 2.0, cal_type Ferraris, from m/s^2 and deg/s).", formats=("json",))
def export_cmd(cal_path, output):
    """CAL.json -> IMUCAL.json: write the accel and gyro calibration in imucal's format.

    \b
    Example:
      headmon calibrate export cal.json -o imucal_cal.json
    """
    from headmon.calibrate.files import export_imucal, load_calibration, save_json

    save_json(json.dumps(export_imucal(load_calibration(cal_path)), indent=4) + "\n", output)
    echo(f"{output}: imucal calibration written")
