"""The swimmer as an FMI 2.0 co-simulation FMU: the pythonfmu slave (``slave``), its variables
(``interface``), the hinge controller's slave (``controller``), what both share (``base``,
``errors``), the coupled system's SSP file (``system``) and the builder (``build``). All physics
lives in the ``swimmer`` package."""
