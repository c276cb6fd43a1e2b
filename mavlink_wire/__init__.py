"""MAVLink 2 frames without pymavlink's per-byte parser and message objects, shared by both
processes: ``FrameParser`` (clean unsigned datagrams -> light messages, ``parse``) and
``FramePacker`` (fields -> the frame pymavlink's ``pack`` gives, ``pack``).

Pure: imports neither groundstation, sim_vehicle nor pymavlink (the dialect's message table is
passed in; tests/test_imports.py, tests/sim_vehicle/test_vehicle_imports.py).
"""

from .pack import FramePacker
from .parse import HEADER_LEN, MAGIC_V2, FrameParser, LightMessage

__all__ = ["HEADER_LEN", "MAGIC_V2", "FrameParser", "FramePacker", "LightMessage"]
