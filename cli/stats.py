"""`headmon stats`: head-motion statistics per activity (Carriot et al. 2014)."""
from __future__ import annotations

from pathlib import Path

import click

from headmon.cli.common import FloatRange, OutputOption, echo, output_option, positive

from headmon.stats.core import StatsParams

D = StatsParams()  # the defaults live in the dataclass only


@click.command()
@click.argument("input", type=click.Path(dir_okay=False, path_type=Path))
@output_option("Output Parquet (stats.parquet): one row per (scope, signal).")
@click.option("--activities", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="activities.parquet from `headmon classify predict`: adds a scope per activity label (the "
                   "samples inside that label's windows). Default: the 'all' scope only.")
@click.option("--spectra", "spectra_out", cls=OutputOption, type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Also write the Welch spectra (scope, signal, freq_hz, psd; long format) to this "
                                 "Parquet file. Default: not written.")
@click.option("--min-duration", "min_duration_s", type=FloatRange(min=0), default=D.min_duration_s,
              show_default=True, help="Shortest scope with statistics, s; a shorter one gets NaN and a note.")
@click.option("--segment", "segment_s", type=positive(), default=D.segment_s,
              show_default=True, help="Welch segment length, s (frequency resolution 1/segment).")
@click.option("--fit-low", "fit_low_hz", type=positive(), default=D.fit_low_hz,
              show_default=True, help="Lowest frequency of the two-power-law fit, Hz.")
@click.option("--fit-high", "fit_high_hz", type=positive(), default=D.fit_high_hz,
              show_default=True, help="Highest frequency of the two-power-law fit, Hz (at most the Nyquist frequency).")
@click.option("--turn-threshold", "turn_threshold_dps", type=positive(),
              default=D.turn_threshold_dps, show_default=True,
              help="Peak yaw rate a head turn must reach, deg/s.")
@click.option("--turn-min-amplitude", "turn_min_amplitude_deg", type=FloatRange(min=0),
              default=D.turn_min_amplitude_deg, show_default=True,
              help="Smallest head-turn angle counted, deg.")
@click.option("--envelope-cutoff", "envelope_cutoff_hz", type=positive(),
              default=D.envelope_cutoff_hz, show_default=True,
              help="Low-pass cutoff of the envelope (rectified signal), Hz.")
@click.option("--recording", default=None, help="Recording id in every row. Default: the input file name up to its "
                                                 "first dot.")
@click.option("--session", default=None, help="Session id in every row (e.g. pre, post). Default: empty.")
def stats(input, output, activities, spectra_out, min_duration_s, segment_s, fit_low_hz, fit_high_hz,
          turn_threshold_dps, turn_min_amplitude_deg, envelope_cutoff_hz, recording, session):
    """FUSED.mcap [--activities ACTIVITIES.parquet] -> STATS.parquet: head-motion statistics per
    activity after Carriot, Jamali, Chacron & Cullen 2014 (J Neurosci 34:8347).

    For angular velocity (angvel_x/y/z, deg/s) and gravity-free linear acceleration
    (linacc_x/y/z, m/s^2), both in the head frame (x forward, y left, z up), and head pitch
    and roll (deg): mean, SD, RMS, percentiles, skewness, kurtosis, the two power laws of the
    Welch spectrum and their transition frequency, envelope statistics and, for yaw, head
    turns per hour. One pass over the file: memory does not grow with its length.

    \b
    Example:
      headmon stats fused.mcap -o stats.parquet
      headmon stats fused.mcap --activities activities.parquet -o stats.parquet --spectra spectra.parquet
    """
    import sys

    from headmon.stats.files import stats_file

    params = StatsParams(min_duration_s=min_duration_s, segment_s=segment_s, fit_low_hz=fit_low_hz,
                         fit_high_hz=fit_high_hz, turn_threshold_dps=turn_threshold_dps,
                         turn_min_amplitude_deg=turn_min_amplitude_deg, envelope_cutoff_hz=envelope_cutoff_hz)
    command = "headmon " + " ".join(sys.argv[1:]) if sys.argv and sys.argv[0].endswith("headmon") else "headmon stats"
    s = stats_file(input, output, activities=activities, spectra_out=spectra_out, params=params,
                   recording=recording, session=session, command=command)
    t = s["table"]
    echo(f"{output}: {s['rows']} rows, scopes {', '.join(s['scopes'])}; {s['samples']} samples at "
         f"{s['rate_hz']:g} Hz ({s['excluded_samples']} left out, {s['gaps']} gaps)")
    for scope, sig, sd, ft, note in zip(t["scope"], t["signal"], t["sd"], t["psd_transition_hz"], t["note"]):
        if sig in ("angvel_z", "linacc_z"):
            echo(f"  {scope} {sig}: " + (note if note and not sd == sd else f"SD {sd:.3g}, transition {ft:.3g} Hz"))
    if spectra_out is not None:
        echo(f"{spectra_out}: {s['spectra_rows']} spectrum rows")
