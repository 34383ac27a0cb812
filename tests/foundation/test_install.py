"""A normal (non-editable) install carries the library, the CLI and the schema files.

The editable install maps the folders (pipeline/ -> headmon, ...), so a package that the
build leaves out still imports there; only a built wheel shows it. This builds one offline,
installs it into a fresh venv whose only other packages are this environment's (read through
a path file, which does not run this environment's editable-install hook, so our own source
tree is not importable), and imports every module of pipeline/ and cli/ from it."""
import shutil
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest


def _modules(repo):
    """Every module name the source tree defines: pipeline/ is headmon, cli/ is headmon.cli."""
    names = []
    for folder, name in (("pipeline", "headmon"), ("cli", "headmon.cli")):
        for f in sorted((repo / folder).rglob("*.py")):
            parts = f.relative_to(repo / folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            names.append(".".join((name, *parts)))
    return names


@pytest.mark.slow
def test_wheel_in_a_clean_venv_imports_every_module_and_has_package_data(repo, tmp_path):
    # build from a copy of what the wheel is made of: an in-tree build would reuse build/lib,
    # where a package the build no longer finds can linger from an earlier build
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy(repo / name, src / name)
    for folder in ("pipeline", "cli", "schemas"):
        shutil.copytree(repo / folder, src / folder, ignore=shutil.ignore_patterns("__pycache__"))
    wheels = tmp_path / "wheels"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "-w", str(wheels), str(src)], capture_output=True, text=True)
    if r.returncode != 0 and "No module named" in r.stderr:
        pytest.skip(f"build backend unavailable offline: {r.stderr.strip()[-200:]}")
    assert r.returncode == 0, r.stderr
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    # the dependencies (numpy, click, ...) from this environment, after the venv's own site-packages
    Path(site).mkdir(parents=True, exist_ok=True)
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    (whl,) = wheels.glob("headmon-*.whl")
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", site, str(whl)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    modules = _modules(repo)
    assert "headmon.fuse.core" in modules and "headmon.cli.main" in modules
    code = textwrap.dedent("""
        import importlib, sys
        import headmon
        assert headmon.__file__.startswith(%r), headmon.__file__
        failed = []
        for name in %r:
            try:
                importlib.import_module(name)
            except Exception as e:
                failed.append(f"{name}: {type(e).__name__}: {e}")
        assert not failed, "modules that do not import from the wheel:\\n" + "\\n".join(failed)
        from headmon.schemas import MSG_DIR, VECTOR_DIR
        assert (MSG_DIR / "Imu.msg").exists() and (VECTOR_DIR / "packets.json").exists()
        from importlib.resources import files
        assert files("headmon").joinpath("recordings.mk").is_file()
        import pathlib, headmon.study.run
        assert headmon.study.run.snakefile().is_file()       # the study workflow ships as package data
        assert (pathlib.Path(headmon.__file__).parent / "recordings-deps.sh").is_file()
        print("ok")
    """ % (site, modules))
    r = subprocess.run([str(py), "-c", code], capture_output=True, text=True, cwd=tmp_path,
                       env={"PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"})
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stdout + r.stderr
