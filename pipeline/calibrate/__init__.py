"""headmon.calibrate: sensor calibration (thesis §2.3.1 and §4.1) and noise characterisation.

Functions on arrays (SI units, sensor frame FLU):

- :func:`six_pose` (thesis eq. 5), :func:`ferraris` (Ferraris 1995 as imucal computes it),
  :func:`multi_pose_accel` + :func:`multi_pose_gyro` (Tedaldi 2014, no equipment),
  :func:`turntable` (thesis eq. 24), :func:`mag_fit` + :func:`heading_check` (thesis §4.1.3,
  eqs. 13-16), :func:`mag_gyro_fit` (§4.1.3's own fit against the gyroscope's heading),
  :func:`noise` (Table 4.2, Allan deviation), :func:`fit_pair_rotation` (two sensors on one
  head: the rotation between them from their angular rates, and a mirrored frame named;
  :mod:`headmon.calibrate.pair`, whose ``pair_files`` compares two stage files);
- :func:`apply_calibration` and the calibration file (:class:`Calibration`, JSON
  ``headmon-calibration`` v1; imucal import/export with :func:`from_imucal`/:func:`to_imucal`).

File wrappers (MCAP in, JSON/MCAP out) are in :mod:`headmon.calibrate.files`.
"""
from headmon.calibrate.model import (Calibration, SensorCalibration, apply_calibration, from_imucal,  # noqa: F401
                                     to_imucal)
from headmon.calibrate.static import (StaticParams, StillPeriod, find_still_periods,  # noqa: F401
                                      identify_six_poses, label_pose, still_mask)
from headmon.calibrate.accel import (detect_ferraris_regions, ferraris, ferraris_from_regions,  # noqa: F401
                                     multi_pose_accel, six_pose, six_pose_from_means,
                                     validation_table)
from headmon.calibrate.gyro import multi_pose_gyro, turntable  # noqa: F401
from headmon.calibrate.mag import compass_heading, heading_check, mag_fit, mag_gyro_fit  # noqa: F401
from headmon.calibrate.noise import allan_deviation, filter_noise, noise, pearson_kurtosis  # noqa: F401
from headmon.calibrate.fit import multi_pose  # noqa: F401
from headmon.calibrate.pair import fit_pair_rotation  # noqa: F401
