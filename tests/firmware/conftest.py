"""Fixtures that build the firmware (cargo, cached in firmware/target) for the firmware tests.

Every fixture skips with a reason when its tool is missing (cargo, the thumbv7m-none-eabi
target, qemu-system-arm), so the Python suite stays green on a machine without Rust.
"""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
FW = REPO / "firmware"
TARGET = "thumbv7m-none-eabi"


def _find_cargo():
    for c in (shutil.which("cargo"), str(Path.home() / ".cargo" / "bin" / "cargo")):
        if c and Path(c).exists():
            return c
    return None


def cargo_run(cargo, *args, timeout=900, check=True):
    """Run cargo in firmware/; on failure the assertion shows cargo's output."""
    p = subprocess.run([cargo, *args], cwd=FW, capture_output=True, text=True, timeout=timeout)
    if check:
        assert p.returncode == 0, f"cargo {' '.join(args)} failed:\n{p.stdout[-4000:]}\n{p.stderr[-6000:]}"
    return p


@pytest.fixture(scope="session")
def cargo():
    c = _find_cargo()
    if c is None:
        pytest.skip("cargo is not installed: the firmware tests need a Rust toolchain (rustup.rs)")
    return c


@pytest.fixture(scope="session")
def cargo_test(cargo):
    """Run a cargo command in firmware/ (asserting success); returns the CompletedProcess."""
    return lambda *args, **kw: cargo_run(cargo, *args, **kw)


@pytest.fixture(scope="session")
def host_sim(cargo):
    cargo_run(cargo, "build", "--release", "-p", "host-sim")
    exe = FW / "target" / "release" / "host-sim"
    assert exe.exists()
    return exe


@pytest.fixture(scope="session")
def thumb_builds(cargo):
    """The Cortex-M3 builds (QEMU app, QEMU bench, board app)."""
    # one cargo run per app: they select different chips (stm32f100 / stm32f103) of the same
    # PAC crate, and features unify within one invocation
    for pkg in ("qemu", "board"):
        p = cargo_run(cargo, "build", "--release", "-p", pkg, "--target", TARGET, check=False)
        if p.returncode != 0 and ("target may not be installed" in p.stderr or "can't find crate for `core`" in p.stderr):
            pytest.skip(f"the {TARGET} target is not installed (rustup target add {TARGET})")
        assert p.returncode == 0, p.stderr[-6000:]
    out = FW / "target" / TARGET / "release"
    return {"qemu": out / "qemu", "bench": out / "qemu-bench", "board": out / "board"}


@pytest.fixture(scope="session")
def qemu_bin():
    q = shutil.which("qemu-system-arm")
    if q is None:
        pytest.skip("qemu-system-arm is not installed (Debian: apt-get install qemu-system-arm)")
    return q


@pytest.fixture(scope="session")
def headmon_cli():
    """The headmon command of this interpreter's environment."""
    exe = Path(sys.executable).parent / "headmon"
    if exe.exists():
        return [str(exe)]
    return [sys.executable, "-m", "headmon.cli.main"]
