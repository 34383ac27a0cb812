"""pipeline/recordings.mk and `headmon study run` run the same chain: for the same recording
they write the same files, byte for byte (stage files, report and the dataset's partitions)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
MK = Path(__file__).resolve().parents[2] / "pipeline" / "recordings.mk"


def test_folder_makefile_gives_the_study_files(tmp_path, sources, headmon, files_of):
    if shutil.which("make") is None:
        pytest.skip("GNU make not installed")
    rec = tmp_path / "rec" / "P01"
    shutil.copytree(sources / "a1" / "sd", rec / "s1" / "sd")
    sheet = tmp_path / "study.csv"
    sheet.write_text("subject,session,source\nP01,s1,rec/P01/s1/sd\n")
    out = tmp_path / "out"
    r = headmon("study", "run", sheet, "-o", out)
    assert r.returncode == 0, r.stderr
    out.rename(tmp_path / "out.study")   # the files record their own paths: the make run writes the same ones
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    m = subprocess.run(["make", "-s", "-f", str(MK), f"REC={rec}", f"OUT={out}/recordings/P01", f"TABLES={out}/tables"],
                       capture_output=True, text=True, env=env, timeout=600)
    assert m.returncode == 0, m.stderr
    study = {k: v[1] for k, v in files_of(tmp_path / "out.study").items() if k != "failures.csv"}
    made = {k: v[1] for k, v in files_of(out).items()
            if not Path(k).name.startswith(".") and ".args" not in k and k != "recordings/P01/pipeline.log"}
    assert sorted(made) == sorted(study)
    assert "tables/activities/subject=P01/session=s1/part-0.parquet" in made
    assert [k for k in study if study[k] != made[k]] == []
