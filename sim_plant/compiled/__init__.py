"""The compiled closed loop of the vertical plane (issue 26): the plant, the sensor noise, the
C core's step and the truth overlay stepped in C, no Python per step
(:func:`sim_plant.compiled.loop.run_compiled`; docs/compiled.md)."""
