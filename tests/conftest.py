"""Shared fixtures: paths to the repository, to the real recordings in tests/data, and a CLI runner."""
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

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


class CliRun(NamedTuple):
    """One run of ``headmon``: exit code, stdout, stderr (unpacks as that tuple)."""

    code: int
    out: str
    err: str

    @property
    def output(self) -> str:
        return self.out + self.err


def _main(argv):
    """main() on ``argv`` in this process; its exit code."""
    from headmon.cli.main import main
    try:
        main([str(a) for a in argv])
        return 0
    except SystemExit as e:
        return e.code


@pytest.fixture
def run_main(capsys):
    """``headmon``'s main() in this process, as a user runs it (one-line errors, exit codes):
    ``run_main(*argv) -> CliRun(code, out, err)``. The one way tests run the CLI; a subprocess
    only where a real process is the point (signals, ttys, the installed console script)."""
    def run(*argv, check=False):
        capsys.readouterr()  # what the test printed before is not this run's output
        code = _main(argv)
        r = CliRun(code, *capsys.readouterr())
        if check and code != 0:
            raise AssertionError(f"headmon {' '.join(map(str, argv))} failed ({code}):\n{r.out}\n{r.err}")
        return r
    return run


@pytest.fixture(scope="session")
def run_main_ok():
    """run_main for fixtures wider than one test (capsys is per test): ``run_main_ok(*argv)``
    runs main() in-process and fails unless it exits 0; the output is not kept."""
    def run(*argv):
        code = _main(argv)
        assert code == 0, f"headmon {' '.join(map(str, argv))} exited {code}"
    return run
