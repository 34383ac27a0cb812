# headmon_msgs/msg/Speed: skating speed and track position from headmon laps. Topic /speed.
builtin_interfaces/Time stamp
uint32 sample_index
float64 speed                   # m/s, Kalman estimate
float64 speed_variance          # (m/s)^2, Kalman error variance
float64 track_position          # m along the track from the start line, wraps at lap length
float64 forward_accel           # m/s^2, forward (along-track) acceleration used by the filter
int32 half_lap                  # half-lap number (0 = before the first detected half lap)
