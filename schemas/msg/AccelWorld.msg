# headmon_msgs/msg/AccelWorld: gravity-free acceleration in the world frame. Topic /accel_world.
builtin_interfaces/Time stamp
uint32 sample_index
geometry_msgs/Vector3 accel     # m/s^2, ENU, gravity removed
