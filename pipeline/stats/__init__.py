"""``headmon stats``: head-motion statistics per activity (Carriot, Jamali, Chacron & Cullen
2014, J Neurosci 34:8347): distributions, two-power-law spectra, envelopes, yaw head turns.

Modules:

- :mod:`headmon.stats.core`: the signals (head-frame angular velocity and linear
  acceleration, pitch and roll), :class:`StatsParams`, the streaming
  :class:`StatsAccumulator` and the array-level :func:`stats`;
- :mod:`headmon.stats.accumulate`: exact running moments and the log-binned quantile
  histogram (bounded memory);
- :mod:`headmon.stats.spectrum`: Welch's periodogram accumulated run by run (with blocks of
  segments for the bootstrap) and the two-power-law description: noise-floor band, gait
  peak, 95 % intervals, fit quality, NaN with a note where the data do not say;
- :mod:`headmon.stats.synth`: signals of a designed spectrum (tests and bench_spectra);
- :mod:`headmon.stats.files`: :func:`stats_file`, fused.mcap (+ activities.parquet) ->
  stats.parquet (+ spectra.parquet).
"""
from headmon.stats.core import SIGNAL_UNITS, SIGNALS, StatsAccumulator, StatsParams, head_signals, scope_of, stats

__all__ = ["SIGNALS", "SIGNAL_UNITS", "StatsAccumulator", "StatsParams", "head_signals", "scope_of", "stats",
           "stats_file"]


def __getattr__(name):
    if name == "stats_file":  # the file wrapper pulls in the MCAP and Parquet readers: only when asked
        from headmon.stats.files import stats_file
        return stats_file
    raise AttributeError(name)
