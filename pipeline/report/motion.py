"""Report section "motion": accelerations, angular rates and orientation (thesis §5.3.1-5.3.2).

- Figure 5.6, accelerations (mg) per head axis. With a fused input this is the thesis's
  quantity: the acceleration rotated into the head frame with gravity removed, i.e.
  ``rotate_inverse(q, a_world)`` of ``/orientation`` and ``/accel_world``; otherwise the
  specific force of ``/imu_filtered`` or ``/imu`` (gravity included), and the caption says so.
- Figure 5.7, angular rates (deg/s) about the roll (x), pitch (y) and yaw (z) axes.
- Figure 5.8, the thesis's roll, pitch and yaw (deg) of ``/orientation`` (its ``rpy`` field).
- Figure 5.9, the same magnified: a 20 s window in the middle of the recording at full
  resolution.

Day-long inputs are drawn as min/max envelopes (:mod:`headmon.report.render`), streamed
batch by batch; a plot never holds more than ``render.ENVELOPE_BINS`` points per line.
"""
from __future__ import annotations

import numpy as np

from headmon import quat
from headmon.fuse.headframe import describe, head_frame_meta, head_orientation, head_rates, sensor_to_head
from headmon.report import render
from headmon.report.document import Block, Figure, Note, Section
from headmon.report.summary import ACC_ONLY, accel_only

G_MG = 1000.0 / quat.GRAVITY   # (m/s^2) -> mg
DEG = 180.0 / np.pi
ZOOM_S = 20.0


def head_accel_series(fused, t0, max_points=render.MAX_POINTS, q_s2h=None):
    """Gravity-free head-frame acceleration (m/s^2) from a fused file, or None when the
    orientation and world acceleration are not sample-aligned; ``q_s2h``: the file's head frame
    (:func:`headmon.fuse.headframe.sensor_to_head`), None for the sensor's axes."""
    tp = fused.topics
    if "/orientation" not in tp or "/accel_world" not in tp or tp["/orientation"][1] != tp["/accel_world"][1]:
        return None
    n = tp["/accel_world"][1]
    if n == 0:
        return None
    env = None
    ts, ys = [], []
    for o in fused.iter_batches("/orientation", batch_size=500_000):
        to = o["log_time"]
        a = fused.read("/accel_world", start_ns=int(to[0]), end_ns=int(to[-1]))
        if not np.array_equal(a["log_time"], to):
            return None
        y = quat.rotate_inverse(head_orientation(o["orientation"], q_s2h), a["accel"])
        if n <= max_points:
            ts.append(to)
            ys.append(y)
        else:
            if env is None:
                tr = fused.time_range
                env = render.Envelope(tr[0], tr[1], render.ENVELOPE_BINS, 3)
            env.add(to, y)
    if n <= max_points:
        if not ts:
            return None
        t = np.concatenate(ts)
        return render.Series((t - t0) / 1e9, np.concatenate(ys))
    if env is None:
        raise render.no_messages(fused, "/orientation", n)
    tc, lo, hi, mean = env.result()
    return render.Series((tc - t0) / 1e9, lo=lo, hi=hi, mean=mean, n_samples=n)


def _three_axes(series: render.Series, scale, unit, names, title_src):
    def build():
        fig, axes = render.new_figure(9.0, 5.4, 3, 1, sharex=True)
        span = float(series.t[-1] - series.t[0]) if len(series.t) else 0.0
        div, tunit = render.time_axis(span)
        s2 = render.Series(series.t / div, series.y, series.lo, series.hi, series.mean, series.n_samples)
        for j in range(3):
            ax = axes[j, 0]
            s2.plot(ax, j, color=render.AXIS_COLOURS[j], scale=scale)
            ax.set_ylabel(f"{names[j]} ({unit})")
        axes[-1, 0].set_xlabel(f"time ({tunit})")
        axes[0, 0].set_title(title_src, loc="left")
        return fig
    return build


LINESTYLES = ("-", "--", ":", "-.")


def _method(f, k):
    m = (f.metadata.get("fusion") or {}).get("method")
    return str(m) if m else f"fused {k + 1}"


def _orientation_fig(series, methods):
    def build():
        fig, axes = render.new_figure(9.0, 5.4, 3, 1, sharex=True)
        s0 = series[0]
        span = float(s0.t[-1] - s0.t[0]) if len(s0.t) else 0.0
        div, tunit = render.time_axis(span)
        for k, s in enumerate(series):
            s2 = render.Series(s.t / div, s.y, s.lo, s.hi, s.mean, s.n_samples)
            for j, nm in enumerate(("roll", "pitch", "yaw")):
                s2.plot(axes[j, 0], j, color=render.AXIS_COLOURS[j], scale=DEG, linestyle=LINESTYLES[k % 4],
                        label=methods[k])
                axes[j, 0].set_ylabel(f"{nm} (deg)")
        if len(series) > 1:
            axes[0, 0].legend(loc="upper right", ncols=len(series))
        axes[-1, 0].set_xlabel(f"time ({tunit})")
        axes[0, 0].set_title(f"orientation ({', '.join(methods)})", loc="left")
        return fig
    return build


def _rpy_fn(q_s2h):
    """The z-y'-x'' angles of a /orientation batch, of the head's orientation where the file has a head frame."""
    if q_s2h is None:
        return lambda d: d["rpy"]
    return lambda d: quat.to_rpy(head_orientation(d["orientation"], q_s2h))


def _decimation_note(series, what):
    if series.decimated:
        return (f" {series.n_samples:,} samples drawn as the min/max band (and mean line) of "
                f"{len(series.t)} time bins.")
    return ""


def _accel_figure(fused, imu, t0, q_s2h) -> Figure | None:
    """Figure 5.6: the gravity-free head acceleration of the fused file, else the specific force of
    its /imu_filtered or of the IMU file's /imu (None without either)."""
    acc = head_accel_series(fused, t0, q_s2h=q_s2h) if fused is not None else None
    if acc is not None:
        src = "gravity-free acceleration in the head frame (fused orientation)"
    else:
        acc_file, topic = (fused, "/imu_filtered") if fused is not None and "/imu_filtered" in fused.topics \
            else (imu, "/imu")
        acc = render.stream_series(acc_file, topic, "accel", t0) if acc_file is not None else None
        src = f"specific force of {topic} (gravity included)"
    if acc is None:
        return None
    return Figure("fig-accel", "Accelerations", _three_axes(acc, G_MG, "mg", ("x (forward)", "y (left)", "z (up)"),
                                                            src),
                  f"Head-frame axes FLU; {src}." + _decimation_note(acc, "accel"), thesis="5.6")


def _gyro_blocks(fused, imu, t0, q_s2h, no_gyro) -> list[Block]:
    """Figure 5.7: the angular rates about the head's axes, or a note that the device has no gyroscope."""
    g_file, g_topic = (fused, "/imu_filtered") if fused is not None and "/imu_filtered" in fused.topics \
        else (imu, "/imu")
    g_q = q_s2h if g_file is fused else None
    gyr = render.stream_series(g_file, g_topic, "gyro", t0, fn=lambda d: head_rates(d["gyro"], g_q)) \
        if g_file is not None and not no_gyro else None
    blocks: list[Block] = []
    if no_gyro:
        blocks.append(Note(f"Angular rates (thesis Figure 5.7): none, {ACC_ONLY} (the device has no gyroscope)."))
    if gyr is not None:
        blocks.append(Figure("fig-gyro", "Angular rates", _three_axes(gyr, DEG, "deg/s", ("roll (x)", "pitch (y)",
                                                                                          "yaw (z)"),
                                                                      f"angular rate, {g_topic}"),
                             f"Angular rate about the head's roll, pitch and yaw axes (§1.1.1), from {g_topic}."
                             + _decimation_note(gyr, "gyro"), thesis="5.7"))
    return blocks


def _zoom_figure(files, qs, methods, t0) -> Figure | None:
    """Figure 5.9: ZOOM_S seconds of orientation from the middle of the recording (of the first,
    the session's, fused file) at full resolution (None when that file has no samples there)."""
    tr = files[0].time_range
    mid = (tr[0] + tr[1]) // 2
    half = int(ZOOM_S / 2 * 1e9)
    z0, z1 = max(tr[0], mid - half), min(tr[1], mid + half)
    zs = []
    for f, q in zip(files, qs):
        d = f.read("/orientation", start_ns=z0, end_ns=z1)
        zs.append(render.Series((d["log_time"] - t0) / 1e9, _rpy_fn(q)(d)) if len(d["log_time"]) > 1 else None)
    if zs[0] is None:
        return None
    label = f"orientation ({', '.join(methods)})"

    def build_zoom(zs=zs, label=label):
        fig, axes = render.new_figure(9.0, 3.2, 1, 1)
        ax = axes[0, 0]
        for k, z in enumerate(zs):
            if z is None:
                continue
            for j, nm in enumerate(("roll", "pitch", "yaw")):
                z.plot(ax, j, color=render.AXIS_COLOURS[j], scale=DEG, linestyle=LINESTYLES[k % 4],
                       label=nm + (f" ({methods[k]})" if len(files) > 1 else ""))
        ax.set_xlabel("time (s)")
        ax.set_ylabel("angle (deg)")
        ax.set_title(f"{label}, magnified", loc="left")
        ax.legend(loc="upper right", ncols=3, fontsize=7)
        return fig
    return Figure("fig-orientation-zoom", "Head orientation, magnified", build_zoom,
                  f"{(z1 - z0) / 1e9:.1f} s from the middle of the recording at full resolution "
                  f"({len(zs[0].t)} samples).", thesis="5.9")


def _orientation_blocks(session, fused, t0, no_gyro) -> list[Block]:
    """Figures 5.8 and 5.9: the head orientation of every fused file (fusion methods overlaid),
    whole and magnified."""
    files = [f for f in [fused, *session.extra_stages("fused")] if f.topics.get("/orientation", ("", 0))[1]]
    methods = [_method(f, k) for k, f in enumerate(files)]
    qs = [sensor_to_head(f.metadata) for f in files]
    series = [render.stream_series(f, "/orientation", "rpy", t0, fn=_rpy_fn(q)) for f, q in zip(files, qs)]
    several = len(files) > 1
    blocks: list[Block] = [Figure("fig-orientation", "Head orientation",
                                  _orientation_fig(series, methods),
                                  "The thesis's roll, pitch and yaw (z-y'-x'' angles of the orientation to ENU, in the "
                                  "axes above)"
                                  + (f"; {' vs '.join(methods)} (line styles)." if several else ".")
                                  + (f" {ACC_ONLY[0].upper() + ACC_ONLY[1:]}: roll and pitch from the "
                                     "accelerometer's tilt; yaw is not observed and drawn as 0." if no_gyro else "")
                                  + _decimation_note(series[0], "rpy"), thesis="5.8")]
    zoom = _zoom_figure(files, qs, methods, t0)
    if zoom is not None:
        blocks.append(zoom)
    return blocks


def section(session) -> Section | None:
    """Motion: the head's accelerations (5.6), angular rates (5.7) and orientation (5.8, 5.9)."""
    fused = session.stage("fused")
    kind, imu = session.imu_source()
    if fused is None and imu is None:
        return None
    t0 = session.t0_ns()
    blocks: list[Block] = []
    # the head frame fuse recorded: every figure here in its axes (None: the sensor's, as ingested)
    meta = fused.metadata if fused is not None else {}
    q_s2h = sensor_to_head(meta)
    if fused is not None:
        blocks.append(Note(f"Axes: {describe(head_frame_meta(meta))}."))
    acc = _accel_figure(fused, imu, t0, q_s2h)
    if acc is not None:
        blocks.append(acc)
    no_gyro = accel_only(session)
    blocks += _gyro_blocks(fused, imu, t0, q_s2h, no_gyro)
    if fused is not None and fused.topics.get("/orientation", ("", 0))[1]:
        blocks += _orientation_blocks(session, fused, t0, no_gyro)
    elif fused is None:
        blocks.append(Note("No fused input: run `headmon fuse` and pass fused.mcap for the orientation figures "
                           "(thesis Figures 5.8, 5.9)."))
    if not blocks:
        return None
    return Section("motion", "Motion", blocks)
