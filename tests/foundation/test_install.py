"""A normal (non-editable) install carries the library, the CLI and the schema files."""
import subprocess
import sys
import textwrap

import pytest


@pytest.mark.slow
def test_wheel_install_has_package_data(repo, tmp_path):
    target = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "-q",
                        "--target", str(target), str(repo)], capture_output=True, text=True)
    if r.returncode != 0 and "No module named" in r.stderr:
        pytest.skip(f"build backend unavailable offline: {r.stderr.strip()[-200:]}")
    assert r.returncode == 0, r.stderr
    code = textwrap.dedent("""
        import headmon, headmon.cli.main, headmon.schemas, headmon.mcapio
        from headmon.schemas import MSG_DIR, VECTOR_DIR
        assert headmon.__file__.startswith(%r), headmon.__file__
        assert (MSG_DIR / "Imu.msg").exists() and (VECTOR_DIR / "packets.json").exists()
        import pathlib, headmon.study.run
        assert headmon.study.run.snakefile().is_file()       # the study workflow ships as package data
        assert (pathlib.Path(headmon.__file__).parent / "recordings-deps.sh").is_file()
        print("ok")
    """ % str(target))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                       env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
