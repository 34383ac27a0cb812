"""The package's layout: the library (pipeline/) never imports its command line (cli/), the
device's modules are one package (headmon.device), the message definitions live in mcapio;
the old module paths still import, as the same module objects."""
import ast
import importlib
from pathlib import Path

import pytest

PIPELINE = Path(__file__).resolve().parents[2] / "pipeline"


def _imports(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
            yield from (f"{node.module}.{a.name}" for a in node.names)


def test_the_library_does_not_import_the_command_line():
    """headmon.classify.default_model ran its recipe through headmon.cli.main: the one import
    from the library up into the CLI (it runs `headmon` processes now)."""
    upward = sorted(f"{p.relative_to(PIPELINE)}: {m}" for p in PIPELINE.rglob("*.py") for m in _imports(p)
                    if m == "headmon.cli" or m.startswith("headmon.cli."))
    assert upward == []


@pytest.mark.parametrize("old,new", [("headmon.sdlog", "headmon.device.sdlog"),
                                     ("headmon.protocol", "headmon.device.protocol"),
                                     ("headmon.msgdefs", "headmon.mcapio.msgdefs")])
def test_old_module_paths_are_the_moved_modules(old, new):
    moved = importlib.import_module(new)
    assert importlib.import_module(old) is moved
    # the form the old code used, `from headmon import sdlog`: the package's attribute is it too
    assert getattr(importlib.import_module("headmon"), old.rsplit(".", 1)[1]) is moved


def test_device_package_exports_what_headmon_device_did():
    import headmon.device as d
    from headmon.device import descriptor
    for name in ("DEFAULT_DESCRIPTOR", "DESCRIPTOR_SIZE", "DeviceDescriptor", "counts_to_si", "si_to_counts", "G",
                 "DEG"):
        assert getattr(d, name) is getattr(descriptor, name)
    assert d.DESCRIPTOR_SIZE == 88
    # nothing of the device is left loose at the package root but the old-import shims
    loose = {p.stem for p in PIPELINE.glob("*.py")} & {"device", "protocol", "sdlog", "msgdefs"}
    for stem in loose:
        text = (PIPELINE / f"{stem}.py").read_text()
        assert "Kept for old imports only" in text and "def " not in text and "class " not in text, stem


def test_the_lint_holds_function_size_and_types_over_the_whole_package():
    """`make lint` (part of `make test`) is where function size and types are held: ruff's
    C901/PLR0915 at 15 / 60 and mypy's check_untyped_defs over every module, with no module
    let off by an ignore_errors override (as most of the package was until issue 28)."""
    import tomllib
    cfg = tomllib.loads((PIPELINE.parent / "pyproject.toml").read_text(encoding="utf-8"))["tool"]
    lint = cfg["ruff"]["lint"]
    assert {"C901", "PLR0915"} <= set(lint["select"])
    assert lint["mccabe"]["max-complexity"] <= 15 and lint["pylint"]["max-statements"] <= 60
    mypy = cfg["mypy"]
    assert mypy["check_untyped_defs"] is True and not mypy.get("ignore_errors", False)
    let_off = [o["module"] for o in mypy.get("overrides", []) if o.get("ignore_errors")]
    assert let_off == []
