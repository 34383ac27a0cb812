"""Shared fixtures: paths to the repository, to shared/data, and a CLI runner."""
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = (REPO / ".." / "shared" / "data").resolve()


@pytest.fixture(scope="session")
def repo():
    return REPO


@pytest.fixture(scope="session")
def shared_data():
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared test data not found at {SHARED_DATA} (it sits beside the repository clone)")
    return SHARED_DATA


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
