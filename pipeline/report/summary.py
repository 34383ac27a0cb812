"""Report section "summary": the answer first (``<section id="summary">``).

- skating: a sentence and ``summary-halflaps`` (half-lap and lap times in s and mm:ss.ss,
  splits, speeds, the fastest and slowest half lap: :func:`headmon.report.skating.summary_blocks`);
- activities: ``summary-activities`` (time and share per activity, from the activities table,
  else from the stats table's durations) and ``summary-stats`` with a log-log spectrum
  figure per activity (:func:`headmon.report.stats.summary_blocks`);
- two sessions (``--compare``): the statistics side by side with differences and effect
  sizes, the distributions and spectra overlaid, then each session's summary in a column.

Everything else (motion, skating and activity figures) follows; recording, device, link and
calibration details are the appendix at the end.
"""
from __future__ import annotations

import numpy as np

from headmon.report import activities, skating, stats, util
from headmon.report.document import Note, Section, Table


def activity_table(session, tid="summary-activities"):
    tb = session.table("activities")
    title = "Time per activity" + (f": {session.name}" if session.name else "")
    if tb is not None and tb.num_rows:
        cols = {c: tb.column(c).to_numpy(zero_copy_only=False) for c in ("t_start_ns", "t_end_ns", "label")}
        tpl = activities.time_per_label(cols)
        total = sum(v[1] for v in tpl.values())
        order = sorted(tpl, key=lambda k: -tpl[k][1])
        caption = f"Summed window durations of the activity labels; {util.duration(total)} in all."
        if "in_model" in tb.column_names:  # windows unlike the model's training data (classify, issue 25)
            out = int(np.sum(~tb.column("in_model").to_numpy(zero_copy_only=False).astype(bool)))
            if out:
                caption += (f" {out} of {tb.num_rows} windows ({100 * out / tb.num_rows:.0f} %) are unlike anything "
                            "the model was trained on (in_model false): their labels are its best guess only.")
        return Table(tid, title, ["activity", "time", "time (s)", "share (%)", "windows"],
                     [[k, util.duration(tpl[k][1]), util.fixed(tpl[k][1], 1),
                       util.fixed(100 * tpl[k][1] / total if total else 0, 1), str(tpl[k][0])] for k in order],
                     caption=caption)
    times = stats.activity_times(session)
    acts = {k: v for k, v in times.items() if k != "all"}
    if not acts:
        return None
    total = times.get("all") or sum(acts.values())
    order = sorted(acts, key=lambda k: -acts[k])
    return Table(tid, title, ["activity", "time", "time (s)", "share (%)"],
                 [[k, util.duration(acts[k]), util.fixed(acts[k], 1), util.fixed(100 * acts[k] / total, 1)]
                  for k in order],
                 caption=f"From the stats table's durations (no activities table given); {util.duration(total)} "
                         "in all.")


#: what the report says wherever a figure of an accelerometer-only recording lacks yaw or angular rate
ACC_ONLY = "accelerometer only: no yaw, no angular rate"


def accel_only(session) -> bool:
    """The session's recording has no gyroscope (:meth:`~headmon.report.inputs.Session.no_gyroscope`:
    asked once per session, however many sections ask)."""
    return session.no_gyroscope()


def accel_only_note(session):
    """One warning line for an accelerometer-only session, or None."""
    if not accel_only(session):
        return None
    return Note(f"{ACC_ONLY[0].upper() + ACC_ONLY[1:]}: the device has no gyroscope, so head tilt (pitch, roll) "
                "comes from the low-passed accelerometer alone (several degrees off while walking or running), yaw "
                "is not observed (drawn as 0) and angular-rate statistics and head turns are absent (NaN).",
                kind="warning")


def quality_notes(session):
    """The fused file's self-check (``fusion.quality``) as one line, and each of its warnings
    (:mod:`headmon.fuse.quality`): whether the orientation behind every figure can be trusted;
    first, for a recording without a gyroscope, that it has no yaw and no angular rate."""
    f = session.stage("fused")
    fusion = f.metadata.get("fusion") if f is not None else None
    acc = accel_only_note(session)
    if not isinstance(fusion, dict):
        return [acc] if acc else []
    from headmon.fuse.quality import quality_line

    q = fusion.get("quality")
    line = quality_line(q)
    notes = ([acc] if acc else []) + [Note(line[0].upper() + line[1:] + ".")]
    for w in (q.get("warnings") or []) if isinstance(q, dict) else []:
        notes.append(Note(f"Orientation: {w}.", kind="warning"))
    return notes


def session_blocks(session, suffix=""):
    """The summary blocks of one session (ids carry ``suffix`` when several sessions share a
    report): the fused file's quality line, then :func:`content_blocks`."""
    content = content_blocks(session, suffix)
    return quality_notes(session) + content if content else []


def content_blocks(session, suffix=""):
    """The half-lap, activity and statistics blocks of one session."""
    blocks = []
    sk = skating.summary_blocks(session, tid="summary-halflaps" + suffix)
    if sk:
        blocks += sk
    act = activity_table(session, "summary-activities" + suffix)
    if act is not None:
        blocks.append(act)
    from headmon.report import daily   # the time off the head and the days (issue 29)
    blocks += [b for b in (daily.non_wear_note(session), daily.daily_table(session, "summary-daily" + suffix)) if b]
    st = stats.summary_blocks(session, suffix)
    if not st and session.has("activities"):
        st = [Note("No stats input: `headmon stats fused.mcap --activities activities.parquet -o stats.parquet "
                   "--spectra spectra.parquet` gives the head-motion statistics and spectra per activity.")]
    return blocks + st


def _suffixes(sessions):
    """Ids stay plain for the first session that has them, '-k' after."""
    out: list[str] = []
    seen: set[str] = set()
    for k, s in enumerate(sessions):
        kinds = {x for x in ("laps", "act", "stats") if (x == "laps" and s.has("laps")) or
                 (x == "act" and (s.has("activities") or s.has("stats"))) or (x == "stats" and s.has("stats"))}
        out.append("" if not (kinds & seen) else f"-{k + 1}")
        seen |= kinds
    return out


def section(sessions, compare=False) -> Section:
    if compare:
        a, b = sessions
        blocks = stats.compare_blocks(a, b)
        if not blocks:
            blocks = [Note("Both sessions need a stats table (`headmon stats`) for the statistics side by side.")]
        cols = [(s.name, session_blocks(s) or [Note("Nothing to summarise: no half laps, activities or "
                                                          "statistics among the inputs.")]) for s in (a, b)]
        return Section("summary", f"Summary: {a.name} vs {b.name}", blocks, columns=cols, anchor="summary")
    blocks = []
    for s, sfx in zip(sessions, _suffixes(sessions)):
        bl = session_blocks(s, sfx)
        if bl and len(sessions) > 1:
            bl.insert(0, Note(f"Session {s.name}:", kind="session"))
        blocks += bl
    if not blocks:
        blocks = [q for s in sessions for q in quality_notes(s)]
        blocks.append(Note("Nothing to summarise: the inputs hold no half laps, activities or statistics; the "
                           "figures and the appendix below describe the recording."))
    return Section("summary", "Summary", blocks, anchor="summary")
