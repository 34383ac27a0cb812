# headmon_msgs/msg/Vector3f: a 3-vector in float32 (24 bits of mantissa: relative error <= 6e-8),
# the storage type of headmon's measured and estimated vectors since format version 2.
float32 x
float32 y
float32 z
