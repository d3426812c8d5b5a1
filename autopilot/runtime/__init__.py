"""Autopilot runtime: the I/O around the pure core (MAVLink/UDP plant and ground-station links,
lockstep and real-time clocks, arming, sensor failsafe, logs). Entry point: ``auv-autopilot``
(:mod:`autopilot.runtime.main`)."""
