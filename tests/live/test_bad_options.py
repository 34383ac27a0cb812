"""`headmon live` refuses bad options before it starts anything, and says so when
--device-orientation falls back to host fusion (audit findings). Fast: no real session runs."""
import pytest

from headmon.errors import ConfigError
from headmon.live.session import LiveParams, LiveResult


BAD = [(["--duration", "0"], "--duration"), (["--duration", "-5"], "--duration"), (["--baud", "0"], "--baud"),
       (["--status-hz", "0"], "--status-hz"), (["--flush-s", "0"], "--flush-s"), (["--flush-s", "-1"], "--flush-s"),
       (["--reconnect-timeout", "0"], "--reconnect-timeout"), (["--foxglove-port", "70000"], "--foxglove-port"),
       (["--declination-deg", "200"], "--declination-deg"), (["--method", "madgwick"], "--method")]


@pytest.mark.parametrize("args,option", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_option_is_refused_before_the_session(tmp_path, run_main, monkeypatch, args, option):
    import headmon.live.session as session
    monkeypatch.setattr(session, "run_live", lambda *a, **k: pytest.fail("the session ran"))
    code, _, err = run_main("live", "--sim", "static", "--no-foxglove", "-o", tmp_path / "l.mcap", *args)
    last = err.strip().splitlines()[-1]
    assert code == 2 and last.startswith("Error: ") and option in last, err
    assert "until Ctrl-C" not in err and list(tmp_path.iterdir()) == []


LIB = [({"duration_s": 0}, "--duration"), ({"duration_s": -5}, "--duration"), ({"baud": 0}, "--baud"),
       ({"flush_s": 0}, "--flush-s"), ({"status_s": 0}, "--status-hz"), ({"reconnect_timeout_s": 0}, "--reconnect-timeout"),
       ({"retry_s": -1}, "retry_s"), ({"reconnect_min_s": 2, "reconnect_max_s": 1}, "reconnect_max_s")]


@pytest.mark.parametrize("kw,name", LIB, ids=[str(k) for k, _ in LIB])
def test_live_params_name_the_option(kw, name):
    with pytest.raises(ConfigError, match=name):
        LiveParams(**kw)


def _fake_run(mode):
    def run_live(port, output, params, sinks, should_stop=None, **kw):
        return LiveResult(samples=10, orientations=10, reason="duration", duration_s=0.1, mode=mode)
    return run_live


def test_sim_with_device_orientation_asks_the_simulated_device(tmp_path, run_main, monkeypatch):
    """The simulated device runs the device's filter (headmon.ingest.emulator; test_live.py records
    it): no warning unless it sent raw samples after all."""
    import headmon.live.session as session
    seen = {}

    def run(port, output, params, sinks, should_stop=None, **kw):
        seen["device_orientation"] = params.device_orientation
        return _fake_run("device-orientation")(port, output, params, sinks)
    monkeypatch.setattr(session, "run_live", run)
    err = run_main("live", "--sim", "static", "--no-foxglove", "--duration", "0.1", "--device-orientation",
                   "-o", tmp_path / "l.mcap", check=True).err
    assert "Warning" not in err, err
    assert seen["device_orientation"] is True


def test_sim_without_device_orientation_does_not_warn(tmp_path, run_main, monkeypatch):
    import headmon.live.session as session
    monkeypatch.setattr(session, "run_live", _fake_run("host-fusion"))
    r = run_main("live", "--sim", "static", "--no-foxglove", "--duration", "0.1", "-o", tmp_path / "l.mcap", check=True)
    assert "Warning" not in r.err


@pytest.mark.parametrize("source", [["--port", "ttyFAKE"], ["--sim", "static"]], ids=["port", "sim"])
@pytest.mark.parametrize("mode,warned", [("host-fusion", True), ("device-orientation", False)])
def test_a_device_that_sends_no_orientation_frames_is_reported(tmp_path, run_main, monkeypatch, mode, warned, source):
    import headmon.live.session as session
    monkeypatch.setattr(session, "run_live", _fake_run(mode))
    err = run_main("live", *source, "--no-foxglove", "--duration", "0.1", "--device-orientation",
                   "-o", tmp_path / "l.mcap", check=True).err
    assert ("no orientation frames" in err) is warned, err


@pytest.mark.parametrize("args,want", [
    ([], {}),
    (["--method", "kalman", "--no-mag", "--declination-deg", "3.5"],
     {"method": "kalman", "use_mag": False, "declination_deg": 3.5})], ids=["defaults", "given"])
def test_filter_options_are_fuses(tmp_path, run_main, monkeypatch, args, want):
    """--method, --mag/--no-mag, --declination-deg are `headmon fuse`'s FuseParams options: no
    option given is FuseParams() (declination 0 for a port: the simulator's own field is --sim's)."""
    import headmon.live.session as session
    from headmon.fuse import FuseParams
    seen = {}

    def run(port, output, params, sinks, should_stop=None, **kw):
        seen["fuse"] = params.fuse
        return _fake_run("host-fusion")(port, output, params, sinks)
    monkeypatch.setattr(session, "run_live", run)
    run_main("live", "--port", "ttyFAKE", "--no-foxglove", "--duration", "0.1", *args, "-o", tmp_path / "l.mcap",
             check=True)
    assert seen["fuse"] == FuseParams(**want)


def test_filter_options_are_declared_as_fuse_declares_them():
    from headmon.cli.fuse import fuse
    from headmon.cli.live import live
    fuse_opts, live_opts = ({p.name: p for p in cmd.params} for cmd in (fuse, live))
    for name in ("method", "mag", "declination_deg"):
        f, lv = fuse_opts[name], live_opts[name]
        assert (lv.opts, lv.secondary_opts, str(lv.type)) == (f.opts, f.secondary_opts, str(f.type)), name
        assert getattr(lv.type, "choices", None) == getattr(f.type, "choices", None)
        assert lv.help.startswith(f.help), name
    assert live_opts["method"].default == fuse_opts["method"].default and live_opts["mag"].default is True
