"""A small study: two simulated activity sessions of one subject (SD logs, and a CSV export),
a skater's session and a damaged recording (random bytes where the SD logs should be)."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def sources(tmp_path_factory, run_main_ok):
    """Simulated sources, made once per test session (copied into each test's folder). The seeds
    are ones whose 30 s SD logs ingest accepts: ingest's unit check refuses seeds 1, 4, 5 and 6."""
    root = tmp_path_factory.mktemp("study-sources")
    for args in (("activities", "-o", root / "a1", "--seed", 3, "--duration", 30, "--subjects", 1),
                 ("activities", "-o", root / "a2", "--seed", 7, "--duration", 30, "--subjects", 1, "--csv"),
                 ("skate", "-o", root / "sk", "--seed", 3, "--laps", 1)):
        run_main_ok("-q", "simulate", *args)
    (root / "bad").mkdir()
    (root / "bad" / "log0000.hmlog").write_bytes(os.urandom(3000))
    return root


SHEET = """subject,session,source,condition,date,kind
P01,s1,src/a1/sd,pre,2026-01-05,activities
P01,s2,src/a2/session.csv,post,2026-02-05,activities
K01,s1,src/sk/sd,,2026-01-07,skating
P09,s1,src/bad,pre,2026-01-08,
"""


@pytest.fixture
def study(tmp_path, sources):
    """tmp_path/study.csv over a copy of the sources; returns the sheet's path."""
    shutil.copytree(sources, tmp_path / "src")
    sheet = tmp_path / "study.csv"
    sheet.write_text(SHEET)
    return sheet


@pytest.fixture(scope="session")
def files_of():
    return _files_of


def _files_of(out: Path) -> dict[str, tuple[int, bytes]]:
    """Every output file of a study (not Snakemake's own state, step logs or step timings): mtime, bytes."""
    got = {}
    for p in sorted(out.rglob("*")):
        rel = p.relative_to(out)
        if p.is_file() and rel.parts[0] != ".snakemake" and not {"log", "benchmarks"} & set(rel.parts[:-1]):
            got[str(rel)] = (p.stat().st_mtime_ns, p.read_bytes())
    return got
