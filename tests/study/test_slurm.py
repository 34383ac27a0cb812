"""`headmon study run --executor slurm` on a real (one-node) SLURM cluster: the jobs go through
sbatch (their ids are in sacct) and the outputs equal a local run's, byte for byte.

.ci/slurm-up.sh brings the cluster up (munged, mariadb, slurmdbd, slurmctld, slurmd); without
it the test is skipped, saying why.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest

pytestmark = pytest.mark.slow


def skip(reason):
    # .ci/run sets HEADMON_REQUIRE_SLURM once its cluster is up: then a missing piece is a failure
    if os.environ.get("HEADMON_REQUIRE_SLURM") == "1":
        pytest.fail(f"HEADMON_REQUIRE_SLURM=1 but {reason}")
    pytest.skip(reason)


def cluster_or_skip():
    for tool in ("sbatch", "sacct", "sinfo"):
        if shutil.which(tool) is None:
            skip(f"{tool} not installed (bring a cluster up with .ci/slurm-up.sh)")
    r = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True)
    if r.returncode != 0 or not re.search(r"idle|mixed|allocated", r.stdout):
        skip(f"no SLURM node answers (sinfo: {(r.stderr or r.stdout).strip()[:200]}); run .ci/slurm-up.sh")
    r = subprocess.run(["sacct", "-n", "-X", "-S", "now-1minutes", "-o", "jobid"], capture_output=True, text=True)
    if r.returncode != 0:
        skip(f"sacct does not answer ({r.stderr.strip()[:200]}): accounting (slurmdbd) is not up")


def test_study_through_slurm_equals_local(study, tmp_path, headmon, files_of):
    cluster_or_skip()
    out = tmp_path / "out"
    local = headmon("study", "run", study, "-o", out, "--cores", "2")
    assert local.returncode == 1, local.stderr        # the damaged recording
    out.rename(tmp_path / "out.local")                 # same path for both runs: the files record their paths
    # the plugin's first status check after 1 s instead of 40 (it then backs off by 10 s per idle check);
    # one job per recording keeps the chain's scheduling rounds to one
    r = headmon("study", "run", study, "-o", out, "--executor", "slurm", "--job-per", "recording", "--",
           "--slurm-init-seconds-before-status-checks", "1", "--slurm-keep-successful-logs", timeout=900)
    assert r.returncode == 1, r.stderr
    assert "failed: P09/s1 at ingest" in r.stderr
    # the jobs went through sbatch: the plugin's logs (kept) are named by job id, and sacct knows each id
    ids = sorted({p.stem for p in (out / ".snakemake" / "slurm_logs").rglob("*.log") if p.stem.isdigit()}, key=int)
    assert len(ids) == 4, ids                          # one job per recording
    acct = subprocess.run(["sacct", "-n", "-X", "-P", "-j", ",".join(ids), "-o", "jobid,state"],
                          capture_output=True, text=True, check=True).stdout
    states = dict(line.split("|")[:2] for line in acct.split())
    assert sorted(states, key=int) == ids
    assert sorted(states.values()) == ["COMPLETED"] * 3 + ["FAILED"], states
    # and produced what a local run does
    a, b = files_of(tmp_path / "out.local"), files_of(out)
    assert sorted(a) == sorted(b)
    assert [k for k in a if a[k][1] != b[k][1]] == []
