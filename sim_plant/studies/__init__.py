"""The studies: the paper's figures (``paper``), the campaign (``campaign``), the seabed study
(``seabed_study``), the minimum-time approach (``min_time``), the trim a vehicle needs
(``feasibility``), surfacing (``surfacing``), the bench (``bench``). Their figures are drawn in
:mod:`sim_plant.plots`."""
