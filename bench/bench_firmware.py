#!/usr/bin/env python3
"""Firmware figures: Cortex-M3 instructions per sample (QEMU -icount), flash/RAM, and the
host simulator's speed at writing SD logs.

    python bench/bench_firmware.py

Needs cargo and the thumbv7m-none-eabi target; the QEMU figures need qemu-system-arm.
"""
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FW = Path(__file__).resolve().parents[1] / "firmware"


def run(*cmd, **kw):
    return subprocess.run(cmd, cwd=FW, capture_output=True, text=True, check=True, **kw)


def main():
    if shutil.which("cargo") is None:
        sys.exit("cargo not found")
    run("cargo", "build", "--release", "-p", "host-sim")
    run("cargo", "build", "--release", "-p", "qemu", "--target", "thumbv7m-none-eabi")
    run("cargo", "build", "--release", "-p", "board", "--target", "thumbv7m-none-eabi")
    print(run(sys.executable, "size.py", "board=target/thumbv7m-none-eabi/release/board:512:64",
              "qemu=target/thumbv7m-none-eabi/release/qemu:128:8").stdout)
    if shutil.which("qemu-system-arm"):
        r = run("qemu-system-arm", "-M", "stm32vldiscovery", "-nographic", "-monitor", "none", "-semihosting",
                "-icount", "shift=0", "-kernel", "target/thumbv7m-none-eabi/release/qemu-bench", timeout=300)
        print("Cortex-M3 (QEMU, -icount shift=0: instructions, not cycles)")
        print(r.stdout)
    else:
        print("qemu-system-arm not found: no instruction counts")
    with tempfile.TemporaryDirectory() as d:
        hours = 24
        t = time.perf_counter()
        run("target/release/host-sim", "--no-link", "--fast", "--record", "--duration", str(hours * 3600),
            "--sd-dir", d, timeout=600)
        dt = time.perf_counter() - t
        size = sum(p.stat().st_size for p in Path(d).iterdir())
        print(f"host-sim: {hours} h of SD logs ({hours * 360000:,} samples, {size / 1e6:.1f} MB) in {dt:.2f} s "
              f"= {hours * 3600 / dt:,.0f}x real time")


if __name__ == "__main__":
    main()
