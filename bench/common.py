"""Helpers for benchmark scripts: peak memory and a timing context."""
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
