"""Statistics that tell the truth under noise: the decision rules, as pure functions.

Submodules, each built on statsmodels / scipy rather than hand-written formulas:

* :mod:`.power` - replicate planning for a stated power, detectable effect at a power;
* :mod:`.screening` - Holm / Benjamini-Hochberg screening decisions, post-selection flags,
  curvature test with centre runs, pure error from the cell-means model;
* :mod:`.blocks` - the shared packing as a block of the screening fit;
* :mod:`.assumptions` - deterministic responses (identical replicates) and the equal-variance
  check with HC3 / WLS errors;
* :mod:`.anova` - the ANOVA of :func:`barleydem.doe.surface.fit_coded` from statsmodels' results;
* :mod:`.verify` - verification by an equivalence test (TOST) with an interval;
* :mod:`.answer` - response interval, inverse-prediction region, bootstrap of the answer;
* :mod:`.path` - the steepest path that holds factors at their allowed bounds.

The rules, with references, are in ``docs/statistics.md``.
"""
from .anova import AnovaStats, anova_statsmodels
from .answer import (BootstrapAnswer, InverseRegion, backward_select, bootstrap_answer, closest_solution,
                     coefficient_cov, consistent_with_target, inverse_prediction_region, packing_components, plot_region,
                     response_interval)
from .assumptions import (ReplicateStructure, VarianceCheck, coefficient_table, collapse_replicates,
                          replicate_structure, variance_check)
from .blocks import BlockedFit, blocked_first_order
from .path import BoundedPath, bounded_steepest_path
from .power import (PLANNED_POWER, ReplicatePlan, detectable_effect_at_power, detectable_effect_from_fit,
                    effect_power, planning_alpha, relevant_effect, replicates_for_power)
from .screening import (MULTIPLICITY, CurvatureTest, ScreeningDecision, curvature_test, pure_error,
                        screening_decisions, selection_statement, with_centre_runs)
from .verify import Verification, seeds_for_equivalence, tost_power, verify_against_target

__all__ = [
    "AnovaStats", "anova_statsmodels",
    "BootstrapAnswer", "InverseRegion", "backward_select", "bootstrap_answer", "coefficient_cov", "packing_components",
    "closest_solution", "consistent_with_target", "inverse_prediction_region",
    "plot_region", "response_interval",
    "ReplicateStructure", "VarianceCheck", "coefficient_table", "collapse_replicates", "replicate_structure",
    "variance_check",
    "BoundedPath", "bounded_steepest_path",
    "BlockedFit", "blocked_first_order",
    "ReplicatePlan", "detectable_effect_at_power", "detectable_effect_from_fit", "effect_power",
    "planning_alpha", "relevant_effect", "replicates_for_power", "PLANNED_POWER",
    "MULTIPLICITY", "CurvatureTest", "ScreeningDecision", "curvature_test", "pure_error",
    "screening_decisions", "selection_statement", "with_centre_runs",
    "Verification", "seeds_for_equivalence", "tost_power", "verify_against_target",
]
