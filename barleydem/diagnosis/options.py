"""Settings of the gap diagnoses (:class:`barleydem.diagnosis.flexible.Diagnosis`, flexible, and
:class:`barleydem.diagnosis.rigid.RigidDiagnosis`, rigid), frozen.

Each field says what it is and why; the defaults are the ones measured on the twins
(docs/measurements.md).  A study or a test changes one by ``dataclasses.replace(opts, ...)``
and passes the result to the diagnosis; nothing reads a module global at call time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from barleydem.diagnosis.gap import PRIOR_SD


@dataclass(frozen=True)
class FlexOptions:
    """Options of the flexible diagnosis.

    Attributes
    ----------
    step : float
        Forward step (log units) of a calibrated parameter for the Jacobian runs.
    prior_sd : float
        Sd (log units) of the Gaussian prior toward the scenario's values; it decides only what
        the calibration data leave undetermined (default :data:`barleydem.diagnosis.gap.PRIOR_SD`).
    miss_tol : float
        A verification run is accepted when the surrogate missed every calibration observable
        by at most this many sigma.
    max_corrections : int
        Secant corrections of a verification before the verified run nearest the data is kept.
    relinearise : bool
        After a secant correction that still misses, measure the slopes anew at the best
        verified run (one step per parameter and magnitude) and bound the next step by a trust
        region: the secant update learns one direction per run, and the bow's fingerprint
        changes with the parameters in all of them.
    relin_m_step : float
        The magnitude step of those slopes, in units of the effect's widest probe offset.
    tr_expand : bool
        The trust region doubles (up to one Jacobian step) after a step that improved on the best
        verified run and reached the region's edge; otherwise it only shrinks.
    resolution_runs, resolution_step : int, float
        The deterministic model's resolution: runs per condition at a point, each parameter moved
        by +-resolution_step (log) in a full two-level pattern; the jumps beyond the Jacobian's
        prediction are how far the model resolves an observable (bond breaks make the peak's
        travel and energy jumpy at parameter changes of 2 %).
    max_backtracks : int
        Halvings of a step toward the last point that ran when a verification run fails.
    secant : bool
        Broyden's secant update of the slopes in the corrections (False: re-anchoring with the
        probes' slopes, a chord method).
    own_resolution : bool
        Every judged model has its own resolution, measured at its own calibrated point (False:
        the anchor's for every model).
    resolution_mean : bool
        A judged model's values are the local mean of its verified run and its resolution runs,
        with one more least-squares step on that mean: the verified run is the one nearest the
        data, and on a jumpy response its jumps lean toward the data.
    own_slopes : bool
        A judged model's parameter covariance, its propagation and its local-mean step use its own
        local slopes (the plane through its verified and resolution runs) where they are measured
        with a standard error of at most ``slope_se_max``.
    slope_se_max : float
        Largest standard error (log change per log change) of a trusted own slope.
    noise : str
        ``"pooled"``: the physical noise is estimated from the replicates with the variance of each
        observable pooled over the conditions where Bartlett's test does not reject equal variances,
        the correlation of the observables of one curve pooled over all conditions, and every test
        referred to F with the estimate's degrees of freedom (:mod:`barleydem.diagnosis.noise`);
        ``"known"``: the replicates' variances taken as known, diagonal (the former behaviour).
    """

    step: float = math.log(1.25)
    prior_sd: float = PRIOR_SD
    miss_tol: float = 0.5
    max_corrections: int = 4
    relinearise: bool = True
    relin_m_step: float = 0.5
    tr_expand: bool = True
    resolution_runs: int = 4
    resolution_step: float = math.log(1.02)
    max_backtracks: int = 2
    secant: bool = True
    own_resolution: bool = True
    resolution_mean: bool = True
    own_slopes: bool = True
    slope_se_max: float = 0.25
    noise: str = "pooled"


DEFAULTS = FlexOptions()


@dataclass(frozen=True)
class RigidOptions:
    """Options of the rigid (repose) diagnosis: its model values are means over seeds.

    Attributes
    ----------
    step : float
        Jacobian step (log): friction_ss 0.63 -> 0.95, a change of the heap angle of several
        degrees, several times the standard error of a 4-seed mean.
    prior_sd : float
        Sd (log units) of the Gaussian prior toward the scenario's values (default
        :data:`barleydem.diagnosis.gap.PRIOR_SD`, as the flexible diagnosis's).
    miss_sigma : float
        A verification mean that misses the surrogate by more than this many of the miss's sds
        (the mean's and the prediction's seed noise) re-anchors the surrogate.
    max_corrections : int
        Re-anchorings of a verification before the verified point nearest the data is kept.
    fingerprint_z_min : float
        A fingerprint must stand out of the noise that measured it by this many sds on at least
        one calibration row to be told apart at all.
    predicted_gain_min : float
        A candidate is verified with real runs only when its surrogate fit predicts at least this
        fraction of the BIC evidence threshold (``gap.DELTA_BIC_MIN``) against the baseline's
        surrogate fit.
    variance_p : float
        The physical and the model's seed scatter differ (two-sided F test) below this p.
    """

    step: float = math.log(1.5)
    prior_sd: float = PRIOR_SD
    miss_sigma: float = 2.0
    max_corrections: int = 1
    fingerprint_z_min: float = 2.0
    predicted_gain_min: float = 0.5
    variance_p: float = 0.05


RIGID_DEFAULTS = RigidOptions()
