"""Calibration by history matching on emulators over every heap (``calibrate rigid --method emulator``).

:mod:`.design` (single runs in packing blocks, waves inside the region left), :mod:`.emulator`
(a quadratic surface per response with a packing random effect, statsmodels MixedLM, and its
leave-one-packing-out check), :mod:`.history` (implausibility, the non-implausible region),
:mod:`.method` (the driver on a :class:`barleydem.campaign.campaign.Campaign`) and :mod:`.record`
(``calibration.json`` and ``report.md`` with its figures).
"""
