"""Message definitions (ros2msg) and the device byte contract, installed as data.

``SCHEMA_DIR`` is the folder holding ``msg/*.msg``, ``device-protocol.md`` and
``vectors/*.json``; the firmware's Rust tests read the same files from the repository.
"""
from pathlib import Path

SCHEMA_DIR = Path(__file__).resolve().parent
MSG_DIR = SCHEMA_DIR / "msg"
VECTOR_DIR = SCHEMA_DIR / "vectors"
