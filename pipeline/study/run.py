"""``headmon study run``: the packaged Snakefile driven by Snakemake's own command line.

Scheduling, retries, resuming and the cluster are Snakemake's (and its SLURM executor
plugin's); this module only builds the command line, runs it and reads back failures.csv.
"""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

from headmon.errors import ConfigError
from headmon.study import tables
from headmon.study.sheet import read_sheet

EXECUTORS = ("local", "slurm")
JOB_PER = ("step", "recording")   # SLURM: a job per step, or one per recording running its steps in order
SLURM_JOBS = 100   # SLURM: jobs queued at once, without --jobs


def snakefile() -> Path:
    """The workflow shipped inside the package."""
    return Path(__file__).with_name("Snakefile")


def config_args(sheet, out, model=None, step_args=None) -> list[str]:
    cfg = [f"sheet={Path(sheet).resolve()}", f"out={Path(out).resolve()}"]
    if model:
        cfg.append(f"model={model}")
    for step, value in sorted((step_args or {}).items()):
        if step not in tables.OPTION_STEPS:
            raise ConfigError(f"extra options for {step!r}: only {', '.join(tables.OPTION_STEPS)} take them")
        if value:
            cfg.append(f"{step}_args={value}")
    return ["--config", *cfg]


def snakemake_command(sheet, out, cores=1, executor="local", profile=None, jobs=None, model=None,
                      step_args=None, quiet=True, dry_run=False, extra=(), job_per="step") -> list[str]:
    """The snakemake command line of a study run (``extra``: more snakemake options, verbatim)."""
    if executor not in EXECUTORS:
        raise ConfigError(f"--executor {executor!r}: use {' or '.join(EXECUTORS)} (or a --profile naming another)")
    if job_per not in JOB_PER:
        raise ConfigError(f"--job-per {job_per!r}: use {' or '.join(JOB_PER)}")
    # -P: not the caller's folder first on sys.path (a source checkout's stale headmon.egg-info
    # there would give the workflow another headmon version than the installed one)
    cmd = [sys.executable, "-P", "-m", "snakemake", "-s", str(snakefile()), "--directory", str(Path(out).resolve()),
           *config_args(sheet, out, model, step_args),
           # a failed recording does not stop the others; a run killed half-way is redone
           "--keep-going", "--rerun-incomplete"]
    if executor == "slurm":
        if importlib.util.find_spec("snakemake_executor_plugin_slurm") is None:
            raise ConfigError("--executor slurm needs the SLURM executor plugin: pip install "
                              "snakemake-executor-plugin-slurm")
        # on a cluster --cores is per job; --jobs is how many are queued at once
        cmd += ["--executor", "slurm", "--jobs", str(jobs or SLURM_JOBS)]
        if job_per == "recording":
            # one group for every rule: Snakemake submits each connected part of the graph (one
            # recording's chain) as one job, its steps run in order inside it
            cmd += ["--groups", *(f"{r}=recording" for r in tables.STEPS)]
    else:
        cmd += ["--cores", str(cores)]
    if profile:
        cmd += ["--profile", str(profile)]
    if quiet and not dry_run:  # a dry run is asked for its list of jobs
        cmd += ["--quiet", "all"]
    if dry_run:
        cmd += ["--dry-run"]
    return cmd + list(extra)


def run_study(sheet, out, cores=1, executor="local", profile=None, jobs=None, model=None, step_args=None,
              quiet=True, dry_run=False, extra=(), job_per="step") -> tuple[int, list[dict]]:
    """Check the sheet, run the workflow, collect failures. Returns (snakemake's exit code,
    the failed recordings as in OUT/failures.csv)."""
    recordings = read_sheet(sheet)  # refused here, before anything runs
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a folder; give -o a folder for the study's outputs")
    # the command first: its options are checked before OUT/ is made
    cmd = snakemake_command(sheet, out, cores, executor, profile, jobs, model, step_args, quiet, dry_run, extra,
                            job_per)
    out.mkdir(parents=True, exist_ok=True)
    rc = subprocess.run(cmd).returncode
    if dry_run:
        return rc, []
    # Snakemake's onsuccess/onerror do this too; again here for a run that stopped before them
    failures = tables.collect(recordings, out, tables.have_stats())
    return rc, failures
