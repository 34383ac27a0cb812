# headmon_msgs/msg/Orientation: head orientation. Topic /orientation.
builtin_interfaces/Time stamp
uint32 sample_index
geometry_msgs/Quaternion orientation  # Hamilton, sensor-to-ENU (v_enu = q v_sensor q*)
geometry_msgs/Vector3 rpy             # thesis roll, pitch, yaw (rad): z-y'-x'' angles of orientation
geometry_msgs/Vector3 gyro_bias       # estimated gyroscope bias, rad/s, sensor frame
uint8 flags                           # bit 0 rest detected, bit 1 magnetometer rejected/disturbed, bit 2 (re)initialising, bit 3 invalid (NaN) input, estimate held
