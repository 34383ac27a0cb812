"""headmon.live: the thesis's real-time head view (§5.1, Appendix C) — a streaming device,
fused as it arrives, shown in the terminal and the Foxglove app, recorded at the same time.

>>> from headmon.live import LiveParams, run_live, FoxglovePublisher
>>> fox = FoxglovePublisher("127.0.0.1", 8765)                       # doctest: +SKIP
>>> res = run_live("/dev/ttyUSB0", "live.mcap", LiveParams(), [fox])  # doctest: +SKIP

Modules (one concept each):

- :mod:`~headmon.live.session`: :class:`LiveSession` / :func:`run_live` — port, commands,
  decoding, the :class:`headmon.fuse.Fuser`, recording, reconnects, latency;
- :mod:`~headmon.live.view`: the terminal status line and JSON lines;
- :mod:`~headmon.live.foxpub`: the Foxglove WebSocket server (transform, head model, signals);
- :mod:`~headmon.live.simdev`: ``--sim``: the ingest device emulator fed by ``headmon.simulate``;
- :mod:`~headmon.live.wsclient`: a minimal Foxglove WebSocket client for tests and benchmarks.
"""
from headmon.live.session import LiveParams, LiveResult, LiveSession, PoseUpdate, run_live


def __getattr__(name):   # the Foxglove server and the simulator load only when asked for
    if name == "FoxglovePublisher":
        from headmon.live.foxpub import FoxglovePublisher
        return FoxglovePublisher
    if name == "SimDevice":
        from headmon.live.simdev import SimDevice
        return SimDevice
    raise AttributeError(name)


__all__ = ["LiveParams", "LiveResult", "LiveSession", "PoseUpdate", "run_live", "FoxglovePublisher", "SimDevice"]
