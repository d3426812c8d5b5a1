"""Autopilot runtime: the I/O around the pure core, one job per module: MAVLink messages and the
hot-path codec (:mod:`.mavlink_codec`), the UDP endpoint (:mod:`.udp`) and tlog (:mod:`.tlog`),
the plant port (:mod:`.plant_port`), the ground-station port (:mod:`.gcs_port`), the CAN servo
(:mod:`.servo_codec`, :mod:`.servo_link`), the recorder (:mod:`.recorder`) and the loop with its
lockstep and real-time clocks (:mod:`.loop`). Entry point: ``auv-autopilot``
(:mod:`autopilot.runtime.main`)."""
