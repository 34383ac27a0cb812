# headmon_msgs/msg/RawImu: the nine int16 readings exactly as the device logs them.
# Topic /imu_raw. Sensitivities (LSB -> SI) are in the file's "device" metadata.
builtin_interfaces/Time stamp
uint32 sample_index
int16[3] accel                  # accelerometer counts (LSM303DLH)
int16[3] gyro                   # gyroscope ADC counts (roll, pitch, yaw axes)
int16[3] mag                    # magnetometer counts
