"""The calibration methods of ``barleydem calibrate``, their plan, decisions, record and report.

The study's sequence (``--method study``): :mod:`.study` (the driver: pilot -> PB -> steepest
path -> BBD -> optimise -> verify), :mod:`.path`, :mod:`.verify`, :mod:`.plan` (seeds per point
and CPU-hours), :mod:`.decide` (its decisions as pure functions), :mod:`.refine`,
:mod:`.determinism`, :mod:`.roughness`.  The adaptive method (``--method adaptive``):
:mod:`.adaptive`, :mod:`.gp`, :mod:`.adaptive_record`.  Both write the typed record of
:mod:`.record` (``calibration.json``; read back by :mod:`.record_load`) and the report of
:mod:`.report` and :mod:`.report_refine`.

The emulator method (``calibrate rigid --method emulator``): history matching on emulators over
every heap.  :mod:`.design` (single runs in packing blocks, waves inside the region left),
:mod:`.emulator` (a quadratic surface per response with a packing random effect, statsmodels
MixedLM, and its leave-one-packing-out check), :mod:`.history` (implausibility, the
non-implausible region), :mod:`.method` (the driver on a
:class:`barleydem.campaign.campaign.Campaign`) and :mod:`.emulator_record` (``calibration.json``
and ``report.md`` with its figures).
"""
