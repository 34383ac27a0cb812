"""Limits of the simulator's options, shared by the library checks and ``headmon simulate``'s
option types (kept free of imports so the CLI can use them without loading the simulator)."""

#: the device header's sample_rate_mhz is a u32 in millihertz (schemas/device-protocol.md)
RATE_MIN_HZ = 0.001
RATE_MAX_HZ = 0xFFFFFFFF / 1000.0
#: skate: head roll at most twice the body's lean
HEAD_LEAN_MAX = 2.0
#: activities: the shortest bout, ramp in (1.5 s), 2 s of the activity, ramp out (1.5 s)
MIN_BOUT_S = 5.0
#: calibration multi-pose: `calibrate fit --method multi-pose` accepts nine arbitrary still poses
MIN_POSES = 9
