# headmon_msgs/msg/Imu: one inertial sample in the sensor frame (FLU: x forward, y left, z up).
# Topic /imu (raw.mcap: nominal sensitivities from the log header; imu.mcap: calibrated;
# /imu_filtered in fused.mcap: FIR-filtered). Format version 2: float32 values rounded to the
# steps below, finer than the sensor's resolution (LSB: accel 3.9 mg = 0.038 m/s^2 at +-8 g,
# gyro ~0.6 deg/s = 0.01 rad/s, mag 0.9 mG = 0.09 uT); the stored error is at most half a step.
builtin_interfaces/Time stamp   # sample time, ns since the Unix epoch (same as log_time), exact
uint32 sample_index             # the device's own sample counter (gaps stay visible), exact
Vector3f accel                  # specific force, m/s^2; multiple of 2^-12 (error <= 1.2e-4 m/s^2)
Vector3f gyro                   # angular rate, rad/s; multiple of 2^-16 (error <= 7.6e-6 rad/s)
Vector3f mag                    # magnetic flux density, microtesla (uT); multiple of 2^-8 (error <= 2e-3 uT)
