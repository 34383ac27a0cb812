"""`headmon export` CSV ingests back as it was: Unix nanoseconds exactly, values to the digit."""
import numpy as np

from headmon.mcapio import StageFile, StageWriter


def test_exported_csv_ingests_back_exactly(run_main, tmp_path):
    n = 500
    rng = np.random.default_rng(2)
    t = 1_296_554_400_000_000_000 + np.arange(n, dtype=np.int64) * 10_000_000 + rng.integers(-999, 999, n)
    src = tmp_path / "imu.mcap"
    with StageWriter(src, command="test") as w:
        w.write("/imu", "Imu", t, sample_index=np.arange(n, dtype=np.uint32), accel=rng.normal(size=(n, 3)),
                gyro=rng.normal(size=(n, 3)), mag=rng.normal(size=(n, 3)))
    run_main("export", src, "--topic", "/imu", "-o", tmp_path / "imu.csv", check=True)
    run_main("ingest", tmp_path / "imu.csv", "-o", tmp_path / "back.mcap", check=True)
    a, b = StageFile(src).read("/imu"), StageFile(tmp_path / "back.mcap").read("/imu")
    np.testing.assert_array_equal(b["log_time"], t)       # float64 would round these to 256 ns
    for k in ("accel", "gyro", "mag"):
        np.testing.assert_array_equal(b[k], a[k])
