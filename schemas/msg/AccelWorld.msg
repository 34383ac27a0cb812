# headmon_msgs/msg/AccelWorld: gravity-free acceleration in the world frame. Topic /accel_world.
builtin_interfaces/Time stamp   # exact ns
uint32 sample_index
Vector3f accel                  # m/s^2, ENU, gravity removed; multiple of 2^-12 (error <= 1.2e-4 m/s^2)
