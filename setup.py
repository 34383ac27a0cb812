"""The package list, found rather than written out (the rest of the build is in pyproject.toml).

The library lives in pipeline/, the commands in cli/ and the message definitions and device
contract in schemas/; they install as headmon, headmon.cli and headmon.schemas (package-dir in
pyproject.toml). setuptools' own discovery would install them under their folder names, so the
folders are searched here: a new stage package under pipeline/ ships without being listed (an
editable install maps the folders and would hide a missing one; tests/foundation/test_install.py
imports every module from a built wheel)."""
from setuptools import find_namespace_packages, find_packages, setup


def _under(name, folder, finder=find_packages):
    return [name] + [f"{name}.{sub}" for sub in finder(folder, exclude=["*__pycache__*"])]


# schemas/msg and schemas/vectors hold data files only (no __init__.py): namespace packages
setup(packages=_under("headmon", "pipeline") + _under("headmon.cli", "cli")
      + _under("headmon.schemas", "schemas", find_namespace_packages))
