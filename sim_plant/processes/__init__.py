"""The simulator's processes: ``auv-plant`` (``plant_node``), ``auv-servo`` (``servo_node``,
``servo_dronecan``; what they share: ``servo_base``; the command acceptance: ``servo_guard``),
``auv-sil`` (``sil``: its command line; ``sil_supervise``, ``sil_merge``, ``sil_summary``),
``auv-pil`` (``pil``) and the fault-injection harness (``harness/``)."""
