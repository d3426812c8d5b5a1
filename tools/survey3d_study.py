#!/usr/bin/env python3
"""The 3-D survey study (issue 24): the bottom-following lawnmower on the 6-DOF plant, the turns'
cost (the lateral -> vertical coupling term by term) and a campaign of perturbed vehicles
(sim_plant/studies/survey3d.py states the mission, the draws, feasibility and success).

    .venv/bin/python tools/survey3d_study.py --out docs/survey3d            # 100 scenarios
    .venv/bin/python tools/survey3d_study.py --quick --campaign 2 --out /tmp/s3   # a short check
    .venv/bin/python tools/survey3d_study.py --replay 7 --out /tmp/s7        # one scenario

Writes OUT/runs.csv, OUT/results.json, OUT/report.md and the figures (PNG).
"""

from __future__ import annotations

import sys

from sim_plant.studies.survey3d import main

if __name__ == "__main__":
    sys.exit(main())
