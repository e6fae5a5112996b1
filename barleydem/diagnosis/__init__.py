"""The open-world gap diagnosis: its options, its noise model, its verdict and its twins.

- :mod:`.options`: every setting of the flexible diagnosis as one frozen dataclass
  (:class:`~.options.FlexOptions`; tests and studies pass ``dataclasses.replace(opts, ...)``).
- :mod:`.noise`: the physical data's noise, estimated from few replicates (pooled variances,
  the covariance of the observables of one curve, F- and t-based tests).
- :mod:`.discrepancy`: a low-order discrepancy term over the conditions (Kennedy & O'Hagan's
  delta), fitted by generalised least squares, that absorbs what no candidate explains.
- :mod:`.verdict`: the open-world verdict ("effect E", "E or F", "none of the candidates",
  "no gap") and the condition that would separate two candidates.
- :mod:`.standin` and :mod:`.twins`: the analytic stand-in of the bend model and blind twins
  drawn over the box (used by ``benchmarks/blind_twins.py`` and the tests).
"""
