"""The autopilot layer: everything the pre-flight steps and the loop do differently for ArduPilot
and for PX4, in one object per autopilot (``ardupilot.ArduPilot``, ``px4.Px4``), each
implementing ``base.Autopilot``. ``select.for_heartbeat`` picks one from the autopilot field of
the vehicle's first heartbeat (MAV_AUTOPILOT_ARDUPILOTMEGA / MAV_AUTOPILOT_PX4).

This package's ``__init__`` imports nothing, so that ``modes`` (the heartbeat's mode name, used
by the telemetry view) can be imported without the session."""
