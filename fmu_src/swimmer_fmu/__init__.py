"""The swimmer as an FMI 2.0 co-simulation FMU: the pythonfmu slave (``slave``), its variables
(``interface``) and the builder (``build``). All physics lives in the ``swimmer`` package."""
