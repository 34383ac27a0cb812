# headmon_msgs/msg/Quaternionf: a quaternion in float32 (each component within 6e-8 of the
# float64 estimate; the norm stays within 2e-7 of 1). Format version 2's orientations.
float32 x
float32 y
float32 z
float32 w
