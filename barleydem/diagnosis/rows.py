"""The rows a gap diagnosis compares: each physical observable under each condition, with its
uncertainty, and the calibration conditions among them (shared by the flexible diagnosis,
:mod:`barleydem.diagnosis.flexible`, and the rigid one, :mod:`barleydem.diagnosis.rigid`)."""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from barleydem.diagnosis.observables import OBSERVABLES, model_conditions
from barleydem.diagnosis.physical import PhysicalData
from barleydem.diagnosis.record import cond_label as _cond_label
from barleydem.scenario import ScenarioError


class DiagnosisError(ValueError):
    """The diagnosis cannot be set up from this scenario and data (a usage error)."""


@dataclass
class Row:
    """One comparison: an observable under a condition."""

    name: str
    cond: int
    label: str
    y: float
    var_obs: float
    mean: float
    sd: float | None
    n: int
    log: bool
    segment: str
    #: the physical observation's own condition (before mapping to the model's)
    key: tuple = ()


def build_rows(sc, data: PhysicalData, test: str, notes: list[str]):
    """Rows, the model condition of each data condition, and their labels."""
    obs = data.for_test(test)
    if not obs:
        raise DiagnosisError(f"{data.path}: no {test} observations")
    known = OBSERVABLES[test]
    conds: list[dict[str, float]] = []
    rows: list[Row] = []
    cvs = [o.sd / abs(o.mean) for o in obs if o.sd is not None and o.n > 1 and o.mean != 0]
    pooled = float(np.sqrt(np.mean(np.square(cvs)))) if cvs else None
    for o in obs:
        ob = known[o.observable]
        bad = [v for v in (o.values or ()) if not v > 0] if ob.log else []
        if bad:
            # compared on a log scale, so every replicate must be positive (a bend curve whose first contact
            # bounces can give a negative initial-stiffness fit); the other observables still carry the condition
            notes.append(f"{data.path}: {o.label()}: {len(bad)} of {len(o.values)} replicates are not positive "
                         f"({', '.join(f'{v:.4g}' for v in bad)}); it is compared on a log scale, so it is left out "
                         f"of the diagnosis")
            continue
        mc, n2 = model_conditions(test, sc, dict(o.condition))
        for s in n2:
            if s not in notes:
                notes.append(s)
        for k, v in mc.items():
            try:
                sc.with_params({k: v}, source=f"{data.path} condition")
            except ScenarioError as exc:
                raise DiagnosisError(str(exc)) from None
        if mc not in conds:
            conds.append(mc)
        sd = o.sd
        if sd is None:
            if pooled is None:
                raise DiagnosisError(f"{data.path}: {o.label()} has a single value and no sd, and no other "
                                     f"observation has replicates to pool a CV from")
            sd = pooled * abs(o.mean)
            notes.append(f"{o.label()}: single value; sd from the pooled CV {100 * pooled:.2f} % of the others")
        if ob.log:
            if o.mean <= 0:
                raise DiagnosisError(f"{data.path}: {o.label()} must be positive (mean {o.mean:g})")
            y, var = math.log(o.mean), (sd / o.mean) ** 2 / o.n
        else:
            y, var = o.mean, sd ** 2 / o.n
        if var <= 0:
            raise DiagnosisError(f"{data.path}: {o.label()} has zero scatter; a comparison needs its uncertainty")
        ci = conds.index(mc)
        rows.append(Row(o.observable, ci, f"{o.observable}@{_cond_label(mc)}", y, var, o.mean, sd, o.n,
                        ob.log, ob.segment, tuple(o.condition)))
    return rows, conds


def calibration_conditions(test: str, sc, conds: Sequence[Mapping[str, float]], rows: Sequence[Row],
                           at: Sequence[Mapping[str, float]] | None) -> list[int]:
    """Indices of the calibration conditions (``at``; default the scenario's own condition, else the
    condition with most observations); DiagnosisError naming a condition the data do not have."""
    out: list[int] = []
    for one in at or []:
        want, _ = model_conditions(test, sc, dict(one))
        hit = [i for i, c in enumerate(conds)
               if all(math.isclose(c.get(k, getattr(sc.params, k)), v) for k, v in want.items())]
        if not hit:
            raise DiagnosisError(f"--calibrate-at {_cond_label(dict(one))}: no observations at that condition; "
                                 f"the data have {', '.join(_cond_label(c) for c in conds)}")
        out += [i for i in hit if i not in out]
    if out:
        return out
    for i, c in enumerate(conds):
        if all(math.isclose(v, getattr(sc.params, k)) for k, v in c.items()):
            return [i]
    counts = [sum(r.cond == i for r in rows) for i in range(len(conds))]
    return [int(np.argmax(counts))]
