"""Report section "recording": device, duration, link/log statistics and gaps, calibration.

Gaps are found from the device's own sample counter (``sample_index`` of ``/imu`` or
``/imu_raw``): a step of more than one sample between consecutive messages is a gap of
``step - 1`` lost samples, whatever the link or log statistics say. The coverage figure
counts the samples received in each time bin against the nominal rate, so a day-long
recording's dropouts are visible at a glance.
"""
from __future__ import annotations

import numpy as np

from headmon.report import render, util
from headmon.report.document import Block, Figure, Note, Section, Table

COVERAGE_BINS = 600   # at most; bins are whole seconds


def sample_stats(f, topic, nbins=COVERAGE_BINS):
    """Counter statistics of one topic, streamed: counts, gaps, samples per time bin."""
    tr = f.time_range
    n_total = f.topics[topic][1]
    if not n_total or tr is None:
        return None
    t0, t1 = tr
    # bins of whole seconds (a whole number of samples each at any integer rate), at most nbins
    bin_ns = max(1, int(np.ceil((t1 - t0 + 1) / nbins / 1e9))) * 1_000_000_000
    nbins = max(1, int(np.ceil((t1 - t0 + 1) / bin_ns)))
    span = nbins * bin_ns
    per_bin = np.zeros(nbins, np.int64)
    gaps: list[tuple[int, int, int, float]] = []   # (t_ns before the gap, sample_index before, lost samples, gap seconds)
    n_gaps = lost = backwards = 0
    first_idx = last_idx = last_t = period = None
    n_tgaps = t_missing = 0
    for d in f.iter_batches(topic, batch_size=1_000_000):
        t = d["log_time"]
        si = np.asarray(d["sample_index"], np.int64)
        b = np.clip(((t - t0).astype(float) * (nbins / span)).astype(np.int64), 0, nbins - 1)
        per_bin += np.bincount(b, minlength=nbins)
        if first_idx is None:
            first_idx = int(si[0])
        if last_idx is not None:
            si_all = np.r_[last_idx, si]
            t_all = np.r_[last_t, t]
        else:
            si_all, t_all = si, t
        step = np.diff(si_all) % (1 << 32)     # the counter is uint32 and may wrap
        step = np.where(step > (1 << 31), step - (1 << 32), step)
        g = np.flatnonzero(step > 1)
        n_gaps += len(g)
        lost += int(np.sum(step[g] - 1))
        backwards += int(np.sum(step <= 0))
        for k in g[:max(0, 200 - len(gaps))]:
            gaps.append((int(t_all[k]), int(si_all[k]), int(step[k] - 1), (int(t_all[k + 1]) - int(t_all[k])) / 1e9))
        dt_all = np.diff(t_all)
        if period is None:
            # the sample period from the first 100,000 steps (the median ignores the gaps)
            pos = dt_all[:100_000][dt_all[:100_000] > 0]
            period = float(np.median(pos)) if pos.size else float("nan")
        # time-stamp gaps: a step of more than 1.5 sample periods, whatever the counter says (a
        # CSV's "counter" is its row number, so only its time column can show lost samples)
        if np.isfinite(period):
            big = dt_all[dt_all > 1.5 * period].astype(float)
            n_tgaps += len(big)
            t_missing += int(np.sum(np.rint(big / period) - 1))
        last_idx, last_t = int(si[-1]), int(t[-1])
    rate = 1e9 / period if period and np.isfinite(period) else float("nan")
    return {"n_time_gaps": n_tgaps, "time_missing": t_missing, "n": n_total, "t0": t0, "t1": t1,
            "first_index": first_idx, "last_index": last_idx,
            "n_gaps": n_gaps, "lost": lost, "backwards": backwards, "gaps": gaps, "per_bin": per_bin,
            "bin_s": span / nbins / 1e9, "rate_hz": rate}


def _device_rate(md):
    dev = md.get("device") or {}
    for k in ("rate_hz", "sample_rate_hz", "sampling_rate_hz", "odr_hz", "rate"):
        v = dev.get(k)
        if isinstance(v, (int, float)) and v > 0:
            return float(v)
    return None


def _coverage_figure(st, rate_hz, events, t0):
    def build():
        fig, ax = render.new_figure(9.0, 2.4)
        ax = ax[0, 0]
        span_s = (st["t1"] - st["t0"]) / 1e9
        div, unit = render.time_axis(span_s)
        nb = len(st["per_bin"])
        edges = (st["t0"] - t0) / 1e9 + np.arange(nb + 1) * st["bin_s"]
        expected = rate_hz * st["bin_s"]
        frac = np.clip(st["per_bin"] / expected, 0, 1.2) * 100 if expected > 0 else st["per_bin"] * 0.0
        ax.stairs(frac, edges / div, fill=True, color="#1f77b4", alpha=0.6)
        kinds = sorted({k for _t, k in events})
        colours = {k: render.CLASS_COLOURS[3 + i % 7] for i, k in enumerate(kinds)}
        for ev_t, kind in events[:500]:
            ax.axvline((ev_t - t0) / 1e9 / div, color=colours[kind], linewidth=0.5, alpha=0.6)
        for k in kinds:   # one legend entry per kind of event
            ax.plot([], [], color=colours[k], linewidth=1.0, label=f"{k} event")
        if kinds:
            ax.legend(loc="lower left", fontsize=7, ncols=min(4, len(kinds)))
        ax.set_ylim(0, 110)
        ax.set_ylabel("samples received (%)")
        ax.set_xlabel(f"time ({unit})")
        ax.set_xlim(edges[0] / div, edges[-1] / div)
        return fig
    return Figure("fig-coverage", "Data coverage", build,
                  f"Samples received per {util.num(st['bin_s'])} s bin against the nominal {util.num(rate_hz)} Hz; "
                  "vertical lines mark device and pipeline events by kind (see the events table: a gap event "
                  "of a CSV comes from its time column, a device's from its sample counter).")


def calibration_rows(cal: dict):
    """(summary rows, residual rows) of a headmon calibration dict."""
    rows, res = [], []
    sensors = cal.get("sensors") or {}
    for s in ("accel", "gyro", "mag"):
        sd = sensors.get(s)
        if not sd:
            rows.append([s, "not calibrated (identity)", "", "", ""])
            continue
        m = np.asarray(sd.get("matrix", np.eye(3)), float)
        rows.append([s, str(sd.get("method", "")), str(sd.get("date", "")),
                     util.value_text(np.diag(m).tolist()) if m.shape == (3, 3) else util.value_text(sd.get("matrix")),
                     util.value_text(sd.get("bias", [])) + (f" {sd.get('unit', '')}" if sd.get("unit") else "")])
    for s, r in (cal.get("residuals") or {}).items():
        for k, v in util.flatten(r if isinstance(r, dict) else {"value": r}, depth=1):
            res.append([s, k, v])
    for s, r in (cal.get("fit_quality") or {}).items():
        for k, v in util.flatten(r if isinstance(r, dict) else {"value": r}, depth=1):
            res.append([s, f"fit: {k}", v])
    return rows, res


NOISE_COLUMNS = (("mean", "mean"), ("std", "std"), ("variance", "variance"), ("kurtosis", "kurtosis"),
                 ("white_noise_density", "white noise density"), ("bias_instability", "bias instability"))


def noise_blocks(noise: dict, src):
    """The noise figures of ``headmon calibrate noise`` (thesis Table 4.2) and Allan deviations."""
    sensors = noise.get("sensors")
    if not isinstance(sensors, dict):
        return [Table("tab-noise", "Noise figures", ["quantity", "value"], util.flatten(noise),
                      caption=f"From {src}")]
    rows = []
    for name, sd in sensors.items():
        if not isinstance(sd, dict):
            continue
        unit = sd.get("unit", "")
        for j, ax in enumerate("xyz"):
            row = [f"{name} {ax}"]
            for key, _ in NOISE_COLUMNS:
                v = sd.get(key)
                row.append(util.num(v[j]) if isinstance(v, list) and len(v) > j else "")
            rows.append(row)
        rows.append([f"{name} units", unit, unit, f"({unit})^2", "1 (3: Gaussian)",
                     sd.get("white_noise_density_unit", ""), unit])
    blocks: list[Block] = [Table("tab-noise", "Noise figures (still recording)", ["axis"] + [c for _, c in NOISE_COLUMNS], rows,
                    caption=f"From {src}: {util.num(noise.get('duration_s'))} s at {util.num(noise.get('sample_rate_hz'))}"
                            f" Hz, {'calibrated' if noise.get('calibrated') else 'uncalibrated (nominal)'} samples; "
                            "kurtosis as in thesis Table 4.2 (Pearson, 3 for a Gaussian).")]
    curves = {n: sd["allan"] for n, sd in sensors.items() if isinstance(sd, dict) and isinstance(sd.get("allan"), dict)
              and sd["allan"].get("tau_s") and sd["allan"].get("adev")}
    if curves:
        def build():
            fig, axes = render.new_figure(9.0, 3.0, 1, len(curves))
            for k, (n, c) in enumerate(curves.items()):
                ax = axes[0, k]
                tau = np.asarray(c["tau_s"], float)
                adev = np.asarray(c["adev"], float).reshape(-1, len(tau))
                for j in range(adev.shape[0]):
                    ax.loglog(tau, adev[j], color=render.AXIS_COLOURS[j % 3], label="xyz"[j % 3])
                ax.set_title(f"{n} ({sensors[n].get('unit', '')})", loc="left")
                ax.set_xlabel("tau (s)")
                ax.legend(loc="upper right")
            axes[0, 0].set_ylabel("Allan deviation")
            return fig
        blocks.append(Figure("fig-allan", "Allan deviation", build,
                             "Overlapping Allan deviation of each axis (IEEE Std 952), from the still recording."))
    return blocks


def _is_csv(raw_md) -> bool:
    ls = raw_md.get("link_stats") or {}
    return ls.get("source_format") == "csv" or "CSV" in str((raw_md.get("device") or {}).get("descriptor_source", ""))


def gap_rows(st, csv, expected):
    """Rows that say which kind of gap each count is (sample counter, time stamps)."""
    if csv:
        counter = "cannot show lost samples: a CSV's sample index is its row number"
    else:
        counter = (f"{st['n_gaps']:,} {'gap' if st['n_gaps'] == 1 else 'gaps'}, {st['lost']:,} samples lost "
                   f"({util.num(100.0 * st['lost'] / max(1, expected), 3)} %)")
    tg = st["n_time_gaps"]
    times = (f"{tg:,} {'gap' if tg == 1 else 'gaps'} longer than 1.5 sample periods, about "
             f"{st['time_missing']:,} samples missing" if tg else "none longer than 1.5 sample periods")
    return [["gaps in the sample counter", counter], ["gaps in the time stamps", times]]


def gap_note(st, csv):
    tg = st["n_time_gaps"]
    times = (f"the time stamps have {tg:,} {'gap' if tg == 1 else 'gaps'} (about {st['time_missing']:,} samples "
             "missing" + ("; the gap events mark them)" if csv else ")") if tg else
             "the time stamps have no gap either")
    if csv:
        return f"A CSV export has no sample counter (its sample index is the row number); {times}."
    return f"No gaps in the sample counter: every sample index from the first to the last is present; {times}."


def source_stats(session):
    """``(kind, StageFile, topic, sample_stats)`` of the session's earliest IMU file (raw, imu
    or fused; ``/imu_raw`` else ``/imu``), all None without one. Cached on the session:
    :func:`sample_stats` reads the whole topic, and the appendix and the ``--compare`` table
    both need it."""
    key = ("sample_stats",)
    if key not in session._cache:
        kind = next((k for k in ("raw", "imu", "fused") if session.stage(k) is not None), None)
        f = session.stage(kind) if kind else None
        topic = None if f is None else ("/imu_raw" if "/imu_raw" in f.topics else ("/imu" if "/imu" in f.topics
                                                                                  else None))
        session._cache[key] = (kind, f, topic, sample_stats(f, topic) if topic else None)
    return session._cache[key]


def _recording_rows(session, src_kind, st, raw_md, dev) -> list[list[str]]:
    """The recording table's rows: source file, device ids, time span, samples and rate, gaps."""
    rows = [["source file", f"{session.paths[src_kind]} ({src_kind})"]]
    for key in ("device_id", "firmware_version", "session_id"):
        if key in dev:
            rows.append([key.replace("_", " "), str(dev[key])])
    if st:
        rate = _device_rate(raw_md) or st["rate_hz"]
        expected = st["last_index"] - st["first_index"] + 1
        rows += [["start", util.utc(st["t0"])], ["end", util.utc(st["t1"])],
                 ["duration", util.duration((st["t1"] - st["t0"]) / 1e9)],
                 ["samples", f"{st['n']:,}"], ["sample rate", f"{util.num(rate)} Hz"
                                               + (" (device)" if _device_rate(raw_md) else " (measured)")],
                 ["sample index", f"{st['first_index']} .. {st['last_index']} ({expected:,} expected)"],
                 *gap_rows(st, _is_csv(raw_md), expected)]
        if st["backwards"]:
            rows.append(["counter anomalies", f"{st['backwards']} repeated or backward sample indexes"])
    return rows


def _events_table(evs) -> tuple[Table | None, list[tuple[int, str]]]:
    """(the events table, or None without events; each event's (log_time, kind) for the coverage figure)."""
    if not evs:
        return None, []
    events = []
    kinds: dict[str, int] = {}
    for e in evs:
        kinds[e["kind"]] = kinds.get(e["kind"], 0) + 1
        events.append((e["log_time"], e["kind"]))
    notes = {}
    for e in evs:
        n = e["detail"].get("note") if isinstance(e.get("detail"), dict) else None
        if n and e["kind"] not in notes:
            notes[e["kind"]] = util.tidy(n)
    return (Table("tab-events", "Events", ["kind", "count", "what"],
                  [[k, str(v), notes.get(k, "")] for k, v in sorted(kinds.items())]), events)


def _coverage_and_gap_blocks(st, raw_md, events, t0) -> list[Block]:
    """The coverage figure, and the table of the sample counter's gaps (else a note that there are none)."""
    rate = _device_rate(raw_md) or st["rate_hz"]
    blocks: list[Block] = [_coverage_figure(st, rate, events, t0)]
    if st["gaps"]:
        blocks.append(Table("tab-gaps", "Gaps in the sample counter",
                            ["time from start (s)", "sample index before", "samples lost", "gap (s)"],
                            [[util.fixed((g[0] - t0) / 1e9, 3), str(g[1]), str(g[2]), util.fixed(g[3], 3)]
                             for g in st["gaps"]],
                            caption=f"{st['n_gaps']} gaps in the sample counter in all" + (" (first 200 listed)"
                                                                     if st["n_gaps"] > 200 else "")))
    else:
        blocks.append(Note(gap_note(st, _is_csv(raw_md))))
    return blocks


def _source_blocks(session, src_kind, f, st, t0) -> list[Block]:
    """The recording, device, link/log statistics, source and events tables, the coverage figure
    and the gaps, of the session's IMU file ``f`` (times from ``t0``)."""
    raw_md = session.stage("raw").metadata if session.stage("raw") is not None else f.metadata
    dev = raw_md.get("device") or {}
    blocks: list[Block] = [Table("tab-recording", "Recording", ["item", "value"],
                                 _recording_rows(session, src_kind, st, raw_md, dev))]
    for tid, title, d in (("tab-device", "Device", dev),
                          ("tab-link-stats", "Link and log statistics", raw_md.get("link_stats")),
                          ("tab-source", "Source", raw_md.get("source"))):
        if d:
            blocks += people_tables(tid, title, d)
    evf = session.stage("raw") or f
    table, events = _events_table(evf.events() if evf.has_topic("/events") else [])
    if table is not None:
        blocks.append(table)
    if st:
        blocks += _coverage_and_gap_blocks(st, raw_md, events, t0)
    return blocks


def _calibration_of(session) -> tuple[dict | None, str]:
    """(the calibration record, where it is from): cal.json, else the metadata a later stage copied
    through; None when the first record found is not a JSON object (stage metadata is any JSON)."""
    cal = session.json("cal")
    cal_src = str(session.paths.get("cal", ""))
    for k in ("imu", "fused", "speed"):   # later stages copy the calibration record through
        if cal is None and session.stage(k) is not None and session.stage(k).metadata.get("calibration"):
            cal = session.stage(k).metadata.get("calibration")
            cal_src = f"{session.paths[k]} (metadata)"
    return (cal if isinstance(cal, dict) else None), cal_src


def _calibration_blocks(cal: dict, cal_src: str) -> list[Block]:
    """The calibration used, its residuals, and a table per residual or fit-quality record."""
    rows, res = calibration_rows(cal)
    dev_id = cal.get("device_id", "")
    blocks: list[Block] = [Table("tab-calibration", "Calibration used", ["sensor", "method", "date",
                                                                          "gains (diagonal)", "bias"], rows,
                                 caption=f"From {cal_src}" + (f"; device {dev_id}" if dev_id else "") +
                                         (f"; model: {cal['model']}" if cal.get("model") else ""))]
    if res:
        blocks.append(Table("tab-cal-residuals", "Calibration residuals", ["sensor", "quantity", "value"], res))
    for s_name, r in list((cal.get("residuals") or {}).items()) + list((cal.get("fit_quality") or {}).items()):
        if isinstance(r, dict):
            for key, cols, rws in util.record_tables(r):
                blocks.append(Table(f"tab-cal-{s_name}-{key.replace('.', '-').replace('_', '-')}",
                                    f"Calibration, {s_name}: {key}", cols, rws))
    return blocks


def section(session) -> Section | None:
    """The appendix: the recording and its device, link and gaps, the calibration used, the noise figures."""
    blocks: list[Block] = []
    t0 = session.t0_ns()
    src_kind, f, _topic, st = source_stats(session)
    if f is not None:
        blocks += _source_blocks(session, src_kind, f, st, t0)
    cal, cal_src = _calibration_of(session)
    if cal:
        blocks += _calibration_blocks(cal, cal_src)
    noise = session.json("noise")
    if isinstance(noise, dict):
        blocks += noise_blocks(noise, session.paths["noise"])
    if not blocks:
        return None
    return Section("recording", "Appendix: recording, device, link and calibration", blocks)


def people_tables(tid, title, d):
    """A dict as a field/value table, and each list of dicts in it as a table of its own."""
    out = [Table(tid, title, ["field", "value"], util.flatten(d))]
    for key, cols, rows in util.record_tables(d):
        out.append(Table(f"{tid}-{key.replace('.', '-').replace('_', '-')}", f"{title}: {key}", cols, rows))
    return out
