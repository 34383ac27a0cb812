# headmon_msgs/msg/DeviceOrientation: the device's own orientation estimate, as its
# COMPUTE_ORIENTATION mode streams it in ORIENTATION packets (schemas/kalman.md: the filter;
# schemas/device-protocol.md: the packet). Topic /device_orientation, written by `headmon ingest` and `headmon live`.
builtin_interfaces/Time stamp       # start_time_ns + sample_index / rate, as /imu
uint32 sample_index                 # the device sample this estimate belongs to
geometry_msgs/Quaternion orientation  # Hamilton, sensor-to-ENU, from Q14 (1.0 = 16384) / 16384, not renormalised
