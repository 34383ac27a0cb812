"""headmon.fuse: orientation and gravity-free world-frame acceleration (thesis §2.3, §4.5, App. B).

- :func:`fuse` (arrays) and :class:`Fuser` (incremental, stateful: ``update(batch)`` /
  ``finish()``; what ``headmon live`` runs) with :class:`FuseParams`;
- :func:`fuse_file` (imu.mcap -> fused.mcap, streamed in batches);
- :mod:`headmon.fuse.fir` (Kaiser FIR), :mod:`headmon.fuse.align` (initial alignment,
  tilt compensation, gravity removal), :mod:`headmon.fuse.methods` (VQF, complementary,
  Kalman), :mod:`headmon.fuse.evaluate` (BROAD benchmark scoring).
"""
from headmon.fuse.core import (FLAG_INIT, FLAG_INVALID, FLAG_MAG_REJECTED, FLAG_REST, Fused, Fuser,  # noqa: F401
                               FuseParams, fuse)
from headmon.fuse.files import fuse_file  # noqa: F401
