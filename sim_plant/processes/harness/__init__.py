"""The SIL harness: what the simulator puts around the flight software, never part of it.

* :mod:`sim_plant.processes.harness.faults`: link fault injection by composition, a
  :class:`~sim_plant.processes.harness.faults.FaultyEndpoint` around a UDP endpoint and a
  :class:`~sim_plant.processes.harness.faults.FaultyBus` around a python-can bus, and the options that
  configure them (docs/faults.md).
* :mod:`sim_plant.processes.harness.autopilot_node`: ``auv-autopilot`` with those faults on its links
  (``python -m sim_plant.processes.harness.autopilot_node [fault options] [auv-autopilot options]``).

The flight software (:mod:`autopilot`) contains no fault injection and imports nothing from here.
"""
