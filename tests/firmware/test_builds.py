"""Both Cortex-M3 builds fit their chips (firmware/size.py reads the ELF section headers)."""
import subprocess
import sys
from pathlib import Path

FW = Path(__file__).resolve().parents[2] / "firmware"


def test_firmware_fits_the_chips(thumb_builds):
    r = subprocess.run([sys.executable, str(FW / "size.py"), f"board={thumb_builds['board']}:512:64",
                        f"qemu={thumb_builds['qemu']}:128:8"], capture_output=True, text=True)
    print(r.stdout)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = {line.split()[0]: line.split() for line in r.stdout.splitlines()[1:]}
    # board: flash and static RAM well inside the STM32F103RE; QEMU: leaves >= 2 KB of stack in 8 KB
    assert int(rows["board"][1]) < 256 * 1024 and int(rows["board"][5]) < 32 * 1024
    assert 8 * 1024 - int(rows["qemu"][5]) >= 2048
