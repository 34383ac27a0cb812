"""The device session both `ingest --port` and `live` run: handshake, stream, stop, and a
reconnect after an unplug (a pty closed, then re-created at the same path)."""
import os
import threading
import time

import numpy as np
import pytest

from headmon.ingest.device_session import DeviceSession
from headmon.ingest.emulator import DeviceEmulator

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals")


def _steps(kinds):
    """The kinds of the reads with repeats collapsed (data, data, data -> data)."""
    return [k for i, k in enumerate(kinds) if i == 0 or kinds[i - 1] != k]


def test_reconnects_after_an_unplug_and_the_device_continues(tmp_path):
    link = tmp_path / "ttyHM0"           # like a /dev/serial/by-id/ link that udev re-creates
    a = DeviceEmulator(speed=1.0).start()
    os.symlink(a.port, link)
    b = None
    stop = threading.Event()
    sess = DeviceSession(str(link), should_stop=stop.is_set, reconnect=True, reconnect_min_s=0.05,
                         reconnect_max_s=0.2, info_timeout_s=0.5, drain_timeout_s=0.5)
    kinds, index = [], {1: [], 2: []}
    unplugged_at = None
    deadline = time.monotonic() + 30
    try:
        for r in sess.reads():
            assert time.monotonic() < deadline, f"session did not get through: {_steps(kinds)}"
            kinds.append(r.kind)
            if r.kind == "data" and len(r.index):
                index[r.conn.number].append(r.index.astype(np.int64))
            n1 = sum(map(len, index[1]))
            if unplugged_at is None and n1 >= 100:
                a.unplug()
                os.unlink(link)
                unplugged_at = time.monotonic()
            if r.kind == "waiting" and b is None and time.monotonic() - unplugged_at > 0.3:
                b = DeviceEmulator(speed=1.0, first_sample_index=a.current_index()).start()
                os.symlink(b.port, link)
            if sum(map(len, index[2])) >= 100:
                stop.set()
    finally:
        a.close()
        if b is not None:
            b.close()
    assert _steps(kinds) == ["connected", "data", "closed", "waiting", "connected", "data", "closed"]
    assert sess.reason == "stopped" and sess.disconnects == 1 and len(sess.connections) == 2
    first, second = sess.connections
    assert not first.stop_acked and second.stop_sent and second.stop_acked
    # each connection did its own handshake and has its own time anchor
    for c in sess.connections:
        assert c.reader.descriptor is not None and c.first_sync is not None
        assert c.anchor(round(c.reader.descriptor.sample_rate_hz * 1000))[1] == "TIME_SYNC round trip (midpoint)"
    i1, i2 = np.concatenate(index[1]), np.concatenate(index[2])
    assert np.all(np.diff(i1) == 1) and np.all(np.diff(i2) == 1)
    assert i2[0] > i1[-1]                # the device kept counting while it was away
    # the second reader's byte offsets continue after the first's
    assert second.reader.dec.base >= first.reader.dec.stats.bytes_in > 0


def test_without_reconnect_an_unplug_ends_the_session_with_a_message(tmp_path):
    with DeviceEmulator(speed=1.0) as dev:
        sess = DeviceSession(dev.port, info_timeout_s=0.5)
        n, pulled = 0, False
        for r in sess.reads():
            n += len(r.index)
            if n >= 50 and not pulled:
                dev.unplug()
                pulled = True
    assert sess.reason == "unplugged" and "vanished" in sess.message and "kept the samples" in sess.message
    assert n >= 50 and len(sess.connections) == 1
