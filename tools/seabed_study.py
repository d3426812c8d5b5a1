#!/usr/bin/env python3
"""The seabed study: bottom following (SB_ENABLE 1) over every seabed family x range-sensor
condition x altitude set-point, and the paper's seabed with the path known vs unknown
(sim_plant/studies/seabed_study.py states the grid, the conditions and the verdicts).

    .venv/bin/python tools/seabed_study.py --out docs/seabed          # the full grid, ~5 min
    .venv/bin/python tools/seabed_study.py --quick --out /tmp/seabed   # 2 x 2 x 1, 30 s runs
    .venv/bin/python tools/seabed_study.py --families step,slope20 --altitudes 2 --out /tmp/s
    .venv/bin/python tools/seabed_study.py --range-forward --out /tmp/seabed-fwd  # every job
        # with the forward-looking sonar

Writes OUT/runs.csv (one row per run; ``forward`` 1 with the sensor), OUT/report.md and the
figures (PNG).
"""

from __future__ import annotations

import sys

from sim_plant.studies.seabed_study import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
