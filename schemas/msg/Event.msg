# headmon_msgs/msg/Event: a device or pipeline event. Topic /events.
builtin_interfaces/Time stamp
uint32 sample_index             # device sample index the event refers to (0 if none)
string kind                     # e.g. "gap", "crc_error", "resync", "start_record", "magnetic_disturbance"
string detail                   # JSON object with the event's fields
