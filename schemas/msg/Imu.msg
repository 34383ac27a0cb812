# headmon_msgs/msg/Imu: one inertial sample in the sensor frame (FLU: x forward, y left, z up).
# Topic /imu (raw.mcap: nominal sensitivities from the log header; imu.mcap: calibrated).
builtin_interfaces/Time stamp   # sample time, ns since the Unix epoch (same as log_time)
uint32 sample_index             # the device's own sample counter (gaps stay visible)
geometry_msgs/Vector3 accel     # specific force, m/s^2
geometry_msgs/Vector3 gyro      # angular rate, rad/s
geometry_msgs/Vector3 mag       # magnetic flux density, microtesla (uT)
