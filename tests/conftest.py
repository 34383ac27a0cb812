"""Shared fixtures: paths to the repository, to the real recordings in tests/data, and a CLI runner."""
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# real recordings kept in the repository (tests/data/PROVENANCE.md), so a clone alone runs every test
DATA = REPO / "tests" / "data"


@pytest.fixture(scope="session")
def repo():
    return REPO


@pytest.fixture(scope="session")
def real_data():
    return DATA


def run_headmon(*args, check=False, **kw):
    """Run the installed ``headmon`` console script (the real entry point, exit codes and all)."""
    exe = Path(sys.executable).with_name("headmon")
    cmd = [str(exe) if exe.exists() else "headmon", *map(str, args)]
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if check and r.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    return r


@pytest.fixture
def headmon():
    return run_headmon


@pytest.fixture
def run_main(capsys):
    """``headmon``'s main() in this process: ``run_main(*argv) -> (exit code, stdout, stderr)``."""
    from headmon.cli.main import main

    def run(*argv):
        try:
            main([str(a) for a in argv])
            code = 0
        except SystemExit as e:
            code = e.code
        out, err = capsys.readouterr()
        return code, out, err
    return run
