"""headmon: head-motion monitoring from a head-worn IMU.

The library behind the ``headmon`` command line. Each stage is one function on arrays
(``headmon.<stage>``) plus a thin file wrapper; the click commands live in ``headmon.cli``.
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("headmon")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0+unknown"

from headmon.errors import HeadmonError  # noqa: E402,F401
