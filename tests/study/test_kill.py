"""A `headmon study run` killed with SIGKILL (an OOM kill, a power cut, a preempted head job)
recovers: the next run clears the lock of the dead run, removes the temporary files its steps
left and finishes with the same tables as an uninterrupted run; a run that cannot start (a
live run on the same folder, a lock it cannot check, a snakemake error) says why in one line,
exits non-zero and changes nothing; `headmon study unlock OUT` clears a lock."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from headmon.study.tables import TABLES

pytestmark = pytest.mark.slow
EXE = str(Path(sys.executable).with_name("headmon"))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory, sources, headmon_exe):
    """One recording (a 30 s SD log), its tables from an uninterrupted run."""
    root = tmp_path_factory.mktemp("kill")
    shutil.copytree(sources / "a1", root / "src")
    sheet = root / "study.csv"
    sheet.write_text("subject,session,source,condition,kind\nP01,s1,src/sd,pre,activities\n")
    out = root / "out"
    r = headmon_exe("study", "run", sheet, "-o", out)
    assert r.returncode == 0, r.stderr
    ref = _tables(out)
    assert len(ref) == len(TABLES)  # one partition of each table (activities, laps, stats, recordings, daily)
    shutil.rmtree(out)
    return root, sheet, out, ref


def _tables(out) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted((out / "tables").rglob("*")) if p.is_file()}


def _temporaries(out) -> list[str]:
    """Dot files among the stage files and the dataset: a step's temporary output."""
    return [str(p) for sub in ("recordings", "tables") for p in (out / sub).rglob(".*") if p.is_file()]


def _start(sheet, out, log):
    return subprocess.Popen([EXE, "study", "run", str(sheet), "-o", str(out)], stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def _wait_for(path: Path, proc=None, timeout=120):
    t0 = time.monotonic()
    while not path.exists():
        assert proc is None or proc.poll() is None, f"the run ended before {path} appeared"
        assert time.monotonic() - t0 < timeout, f"{path} did not appear"
        time.sleep(0.05)


def test_killed_at_the_first_step_the_next_run_finishes_the_study(tiny, headmon, tmp_path):
    _root, sheet, out, ref = tiny
    shutil.rmtree(out, ignore_errors=True)
    with open(tmp_path / "run.log", "wb") as log:
        proc = _start(sheet, out, log)
        _wait_for(out / "recordings/P01/s1/log/ingest.log", proc)
        os.killpg(proc.pid, signal.SIGKILL)       # headmon, snakemake and the step, as a power cut
        proc.wait()
    assert list((out / ".snakemake" / "locks").glob("*")), "the killed run left no lock (nothing tested)"
    r = headmon("study", "run", sheet, "-o", out)
    assert r.returncode == 0, r.stderr
    assert "cleared the lock of a run that is no longer running" in r.stderr
    assert _tables(out) == ref
    assert not _temporaries(out) and not list((out / ".snakemake" / "locks").glob("*"))


def test_killed_mid_run_a_second_run_waits_then_recovers(tiny, headmon, tmp_path):
    _root, sheet, out, ref = tiny
    shutil.rmtree(out, ignore_errors=True)
    with open(tmp_path / "run.log", "wb") as log:
        proc = _start(sheet, out, log)
        _wait_for(out / "recordings/P01/s1/log/fuse.log", proc)
        # only headmon dies (an OOM kill): its snakemake goes on, so the folder is still in use
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        owner = json.loads((out / ".headmon-run.json").read_text())
        busy = headmon("study", "run", sheet, "-o", out)
        assert busy.returncode == 1
        assert busy.stderr.count("\n") == 1 and "another study run is using this folder" in busy.stderr, busy.stderr
        assert str(owner["processes"][1]["pid"]) in busy.stderr
        # then the rest of that run dies mid-step
        _wait_for(out / "recordings/P01/s1/log/classify.log")
        os.killpg(proc.pid, signal.SIGKILL)
    time.sleep(0.2)
    r = headmon("study", "run", sheet, "-o", out)
    assert r.returncode == 0, r.stderr
    assert "cleared the lock" in r.stderr
    assert _tables(out) == ref
    assert not _temporaries(out) and not (out / ".headmon-run.json").exists()


def test_a_run_that_cannot_start_changes_nothing_and_unlock_clears_a_lock(tiny, headmon, files_of):
    _root, sheet, out, ref = tiny
    if not (out / "tables").is_dir():
        r = headmon("study", "run", sheet, "-o", out)
        assert r.returncode == 0, r.stderr
    before = files_of(out)
    # snakemake refuses its command line: it never got to a step
    r = headmon("study", "run", sheet, "-o", out, "--", "--no-such-option")
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert "snakemake stopped before running any step" in r.stderr and "nothing in the dataset changed" in r.stderr
    assert files_of(out) == before
    # a lock no record explains (snakemake run by hand and killed, or another host's run)
    locks = out / ".snakemake" / "locks"
    locks.mkdir(parents=True, exist_ok=True)
    (locks / "0.output.lock").write_text(str(out / "recordings/P01/s1/raw.mcap") + "\n")
    r = headmon("study", "run", sheet, "-o", out)
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert f"headmon study unlock {out}" in r.stderr and "nothing was changed" in r.stderr
    assert files_of(out) == before
    u = headmon("study", "unlock", out)
    assert u.returncode == 0 and "unlocked" in u.stderr and not list(locks.glob("*")), u.stderr
    r = headmon("study", "run", sheet, "-o", out)
    assert r.returncode == 0, r.stderr
    assert files_of(out) == before and _tables(out) == ref
