"""The sim-to-real gap diagnosis: where the gap lies, which effect causes it, how far it shrinks.

- :mod:`.flexible` (:class:`~.flexible.Diagnosis`, the bend model, with :mod:`.rows`,
  :mod:`.resolution`, :mod:`.candidate`, :mod:`.local` and :mod:`.open_world`) and :mod:`.rigid`
  (:class:`~.rigid.RigidDiagnosis`, the repose model: every point a mean over seeds).
- :mod:`.gap`: the statistics (surrogate, fits, BIC, shrinkage; no engines).
- :mod:`.options`: every setting of each diagnosis as one frozen dataclass
  (:class:`~.options.FlexOptions`, :class:`~.options.RigidOptions`; tests and studies pass
  ``dataclasses.replace(opts, ...)``).
- :mod:`.noise`: the physical data's noise, estimated from few replicates (pooled variances,
  the covariance of the observables of one curve, F- and t-based tests).
- :mod:`.discrepancy`: a low-order discrepancy term over the conditions (Kennedy & O'Hagan's
  delta), fitted by generalised least squares, that absorbs what no candidate explains.
- :mod:`.verdict`: the open-world verdict ("effect E", "E or F", "none of the candidates",
  "no gap") and the condition that would separate two candidates.
- :mod:`.record`, :mod:`.record_rigid` (``gap.json``) and :mod:`.report` (report.md, figures).
- :mod:`.runs` (the content-addressed run store), :mod:`.effects` (candidate effects),
  :mod:`.observables` (what is compared, at which conditions), :mod:`.physical` (the data file).
- :mod:`.standin` and :mod:`.twins`: the analytic stand-in of the bend model and blind twins
  drawn over the box (used by ``benchmarks/blind_twins.py`` and the tests).
"""
