#!/usr/bin/env python3
"""headmon stats' spectral description on signals of a known spectrum: how often the 95 %
intervals hold the designed value, whether each figure lies in its own interval, and how far
the transition moves between settings (issue 26).

    .venv/bin/python bench/bench_spectra.py [--seeds 6] [--duration 600]

Three designed signals (headmon.stats.synth, Gaussian processes): two power laws only
(fc 3 Hz, slopes -0.5 / -3.5); the same over a white floor 1e-3 (it meets the spectrum near
12 Hz); and floor plus a gait peak at 1.8 Hz with two harmonics. Each is run through
StatsAccumulator (100 Hz) over 27 settings: Welch segments 2.56 / 5.12 / 10.24 s, 10 / 20 /
40 bins per decade, fit bands from 0.5 or 1 Hz to the default or 20 Hz (the floor given to
the accumulator, as `calibrate noise` figures are). Then the transition's seed-to-seed spread
against its intervals' width (30 seeds, defaults), and a 15 Hz and a 25 Hz recording run with
the default parameters.
"""
from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from headmon.stats import StatsAccumulator, StatsParams
from headmon.stats.synth import designed_psd, gaussian_signal

FC, LO, HI, FLOOR, PEAK = 3.0, -0.5, -3.5, 1e-3, 1.8
DESIGNS = {"power laws": {}, "+ floor": {"floor": FLOOR}, "+ floor + gait": {"floor": FLOOR, "peak_hz": PEAK,
                                                                            "peak_level": 10.0}}
SETTINGS = list(itertools.product((2.56, 5.12, 10.24), (10, 20, 40), ((0.5, None), (1.0, None), (0.5, 20.0))))


def run(seed, duration_s, fs=100.0):
    """{design: [(setting, row figures)]} for one seed."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * fs)
    X = rng.standard_normal((n, 8))
    for c, kw in enumerate(DESIGNS.values()):
        X[:, c] = gaussian_signal(n, fs, lambda f, kw=kw: designed_psd(f, FC, LO, HI, **kw), rng)
    t = (np.arange(n) * (1e9 / fs)).astype(np.int64)
    floor = np.array([1e-12, FLOOR, FLOOR, 1.0, 1.0, 1.0])
    out = {d: [] for d in DESIGNS}
    for seg, bpd, (flo, fhi) in SETTINGS:
        p = StatsParams(segment_s=seg, fit_bins_per_decade=bpd, fit_low_hz=flo, fit_high_hz=fhi)
        acc = StatsAccumulator(fs, params=p, noise_floor=(floor, "designed"))
        acc.update(t, X)
        cols, _ = acc.result()
        for c, d in enumerate(DESIGNS):
            out[d].append(((seg, bpd, flo, fhi), {k: cols[k][c] for k in cols}))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--spread-seeds", type=int, default=30)
    args = ap.parse_args()
    t0 = time.perf_counter()
    res = {d: [] for d in DESIGNS}
    for seed in range(args.seeds):
        for d, rows in run(seed, args.duration).items():
            res[d] += rows
    print(f"headmon stats spectra: {args.seeds} seeds x {len(SETTINGS)} settings, {args.duration:g} s at 100 Hz "
          f"({time.perf_counter() - t0:.0f} s); designed fc {FC} Hz, slopes {LO} / {HI}")
    truth = {"psd_low_slope": LO, "psd_high_slope": HI, "psd_transition_hz": FC}
    bounds = {"psd_low_slope": ("psd_low_slope_lo", "psd_low_slope_hi"),
              "psd_high_slope": ("psd_high_slope_lo", "psd_high_slope_hi"),
              "psd_transition_hz": ("psd_transition_lo_hz", "psd_transition_hi_hz")}
    for d, rows in res.items():
        print(f"  {d}:")
        for k, v in truth.items():
            a, b = bounds[k]
            est = np.array([r[k] for _, r in rows])
            lo = np.array([r[a] for _, r in rows])
            hi = np.array([r[b] for _, r in rows])
            ok = np.isfinite(est) & np.isfinite(lo)
            cover = np.mean((lo[ok] <= v) & (v <= hi[ok])) if ok.any() else float("nan")
            inside = np.mean((lo[ok] <= est[ok]) & (est[ok] <= hi[ok])) if ok.any() else float("nan")
            print(f"    {k:<18} median {np.nanmedian(est):7.3f} (range {np.nanmin(est):.3f} to {np.nanmax(est):.3f}); "
                  f"interval holds the design {cover:5.1%}, the figure {inside:5.1%}; median width "
                  f"{np.nanmedian(hi - lo):.3f}; {int((~ok).sum())} rows without figures")
        band = np.array([r["psd_band_high_hz"] for _, r in rows])
        peak = np.array([r["peak_hz"] for _, r in rows])
        print(f"    band ends {np.nanmin(band):.1f}-{np.nanmax(band):.1f} Hz; gait peak found in "
              f"{np.mean(np.isfinite(peak)):.0%} of the rows (median {np.nanmedian(peak) if np.isfinite(peak).any() else float('nan'):.2f} Hz)")
    # the intervals' width against the seed-to-seed spread, default settings, the plain design
    ft, sd = [], []
    for seed in range(100, 100 + args.spread_seeds):
        rng = np.random.default_rng(seed)
        n = int(args.duration * 100)
        X = rng.standard_normal((n, 8))
        X[:, 0] = gaussian_signal(n, 100.0, lambda f: designed_psd(f, FC, LO, HI), rng)
        acc = StatsAccumulator(100.0)
        acc.update((np.arange(n) * 10_000_000).astype(np.int64), X)
        cols, _ = acc.result()
        ft.append(cols["psd_transition_hz"][0])
        sd.append((cols["psd_transition_hi_hz"][0] - cols["psd_transition_lo_hz"][0]) / 3.92)
    print(f"  transition over {args.spread_seeds} seeds (defaults, power laws): SD across seeds "
          f"{np.std(ft, ddof=1):.3f} Hz, the intervals' mean width / 3.92 {np.mean(sd):.3f} Hz")
    for fs in (15.0, 25.0):
        rng = np.random.default_rng(100)
        n = int(args.duration * fs)
        X = rng.standard_normal((n, 8))
        X[:, 0] = gaussian_signal(n, fs, lambda f: designed_psd(f, 1.5, LO, HI), rng)
        acc = StatsAccumulator(fs)
        acc.update((np.arange(n) * (1e9 / fs)).astype(np.int64), X)
        cols, _ = acc.result()
        print(f"  {fs:g} Hz, defaults (design fc 1.5 Hz): band {cols['psd_band_low_hz'][0]:g}-"
              f"{cols['psd_band_high_hz'][0]:g} Hz, transition {cols['psd_transition_hz'][0]:.3f} Hz "
              f"(95 % {cols['psd_transition_lo_hz'][0]:.3f}-{cols['psd_transition_hi_hz'][0]:.3f}), slopes "
              f"{cols['psd_low_slope'][0]:.2f} / {cols['psd_high_slope'][0]:.2f}")


if __name__ == "__main__":
    main()
