"""Designed experiments and their response surfaces.

:mod:`.design` (Plackett-Burman, Box-Behnken, face-centred, steepest paths; the only importer of
pyDOE3), :mod:`.terms` (polynomial model terms and design matrices), :mod:`.replicates` (seed
replicates one row per seed), :mod:`.surface` (statsmodels OLS fits and their ANOVA) and
:mod:`.optimize` (meeting a target with a fitted surface inside a coded box).
"""
