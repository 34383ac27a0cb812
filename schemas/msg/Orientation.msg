# headmon_msgs/msg/Orientation: head orientation. Topic /orientation.
# Format version 2: float32, and no rpy field: the thesis roll, pitch, yaw (z-y'-x'' angles of
# orientation) are computed from the quaternion by headmon's reader, export and report.
builtin_interfaces/Time stamp         # exact ns
uint32 sample_index
Quaternionf orientation               # Hamilton, sensor-to-ENU (v_enu = q v_sensor q*); float32 (norm within 2e-7 of 1)
Vector3f gyro_bias                    # estimated gyroscope bias, rad/s, sensor frame; multiple of 2^-24 (error <= 3e-8 rad/s)
uint8 flags                           # bit 0 rest detected, bit 1 magnetometer rejected/disturbed, bit 2 (re)initialising, bit 3 invalid (NaN) input, estimate held
