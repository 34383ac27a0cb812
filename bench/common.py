"""Helpers for benchmark scripts: peak memory, a timing context, a function or a headmon
command in a process of its own."""
import os
import resource
import sys
import time
from contextlib import contextmanager


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far, MB (Linux ru_maxrss is in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


@contextmanager
def timed(label, n=None, unit="samples"):
    t = time.perf_counter()
    box = {}
    yield box
    dt = time.perf_counter() - t
    box["seconds"] = dt
    rate = f", {n / dt / 1e6:.2f} M {unit}/s" if n else ""
    print(f"  {label:<48} {dt:8.2f} s{rate}", flush=True)


def run_isolated(func_path, *args):
    """Run a function in a fresh Python process so its peak RSS is its own. Returns stdout."""
    import subprocess
    mod, fn = func_path.split(":")
    code = f"import sys; sys.path.insert(0, {str(__import__('pathlib').Path(__file__).parent)!r}); import {mod}; {mod}.{fn}(*sys.argv[1:])"
    r = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(r.stderr)
    return r.stdout


def time_command(*args) -> tuple[float, float, float]:
    """Run ``headmon ARGS`` as a user does (the installed console script, its own process):
    (wall s, CPU s, peak RSS MB) of that process alone (os.wait4's rusage). SystemExit with
    its stderr when it fails."""
    import subprocess
    import tempfile
    from pathlib import Path
    exe = str(Path(sys.executable).with_name("headmon"))
    with tempfile.TemporaryFile() as err:   # a file, not a pipe: a chatty command cannot block on it
        t = time.perf_counter()
        p = subprocess.Popen([exe, *map(str, args)], stdout=subprocess.DEVNULL, stderr=err)
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t
        if os.waitstatus_to_exitcode(status) != 0:
            err.seek(0)
            raise SystemExit(f"headmon {' '.join(map(str, args))}: exit {os.waitstatus_to_exitcode(status)}\n"
                             f"{err.read().decode(errors='replace')}")
    return wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024
