"""A finished campaign folder read back into its :class:`barleydem.calibration.record.CalibrationRecord`:
``calibration.json`` with the stage fits refitted from ``designs/NN_stage.csv`` and the runs'
``result.json`` (what ``barleydem report CAMPAIGN`` draws from)."""
from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from barleydem.box import Box
from barleydem.calibration.record import (CalibrationRecord, Choice, RecordError, Refinement, Screening,
                                          SteepestPath, SurfaceStage, Totals, Verification)
from barleydem.doe import surface


def load_record(root: Path | str) -> CalibrationRecord:
    """The record of the finished calibration in campaign folder ``root``.

    The stage fits are refitted from ``designs/NN_stage.csv`` and the runs' ``result.json``
    (the same rows, so the same fits as when the campaign ran).

    Raises
    ------
    RecordError
        No ``calibration.json``, an unreadable one, a calibration still running, or a
        stage's design or run results missing.
    """
    root = Path(root)
    path = root / "calibration.json"
    if not path.is_file():
        raise RecordError(f"{root}: not a finished calibration campaign (no calibration.json)")
    try:
        d = _in_scenario_order(json.loads(path.read_text()), root)
        record = CalibrationRecord(d["scenario"], d["target"], d["factors"], d["calibration_settings"],
                                d["failure_policy"], d.get("contacts"), d["status"], d["message"],
                                list(d["messages"]), list(d["significant"]), dict(d["fixed"]))
    except (ValueError, KeyError, TypeError) as exc:
        raise RecordError(f"{path}: not a calibration record ({exc!r})") from None
    if record.status == "running":
        raise RecordError(f"{path}: the calibration has not finished (status running)")
    stages = d.get("stages", {})
    alpha = float(record.settings["alpha"])
    if "pb" in stages:
        pb = stages["pb"]
        box = Box(tuple(record.factors), [f["low"] for f in record.factors.values()],
                  [f["high"] for f in record.factors.values()])
        fit = _refit(root, record, pb["stage"], box, "linear") if "pb" in d.get("anova", {}) else None
        record.screening = Screening.from_dict(pb, fit)
    if "path" in stages:
        record.path = SteepestPath.from_dict(stages["path"])
    if "bbd" in stages:
        record.surfaces = [_surface_from_dict(root, record, e, alpha) for e in stages["bbd"]]
    if "chosen" in d and d.get("method") != "adaptive":
        record.choice = Choice.from_dict(d)
    if "verification" in d:
        record.verification = {k: Verification.from_dict(v) for k, v in d["verification"].items()}
    record.plan, record.uncertainty = d.get("plan"), d.get("uncertainty")
    if record.plan:
        record.replicates, record.deterministic = record.plan["replicates"], record.plan["deterministic"]
    if "run_counts" in d:
        record.totals = Totals.from_dict(d)
    if "refinement" in d:
        record.refinement = Refinement.from_dict(d["refinement"])
    record.determinism = d.get("determinism")
    if d.get("method") == "adaptive":
        from barleydem.calibration.adaptive_record import AdaptiveStage

        record.adaptive = AdaptiveStage.from_dict(d)
    return record


def _in_scenario_order(d: dict[str, Any], root: Path) -> dict[str, Any]:
    """Put the dicts keyed by factor id (or contact parameter) back in the scenario's order.

    ``calibration.json`` is written with sorted keys; the record keeps the scenario's
    order (``scenario.json``), as the running calibration does.
    """
    try:
        order = [f["id"] for f in json.loads((root / "scenario.json").read_text())["scenario"]["factors"]]
    except (OSError, ValueError, KeyError, TypeError):
        return d

    def o(m):
        return {k: m[k] for k in sorted(m, key=lambda k: order.index(k) if k in order else len(order))}

    for key in ("factors", "fixed", "chosen", "rounded"):
        if isinstance(d.get(key), dict):
            d[key] = o(d[key])
    stages = d.get("stages", {})
    for key in ("effects", "p"):
        if key in stages.get("pb", {}):
            stages["pb"][key] = o(stages["pb"][key])
    if "path" in stages:
        stages["path"]["coef_coded"], stages["path"]["fixed"] = o(stages["path"]["coef_coded"]), o(stages["path"]["fixed"])
    for e in stages.get("bbd", []):
        e["box"] = o(e["box"])
    if "range" in d.get("solution_set", {}):
        d["solution_set"]["range"] = o(d["solution_set"]["range"])
    unc = d.get("uncertainty") or {}
    for part, key in (("bootstrap", "sd"), ("inverse_region", "range")):
        if isinstance((unc.get(part) or {}).get(key), dict):
            unc[part][key] = o(unc[part][key])
    ref = d.get("refinement") or {}
    for point in [ref.get("initial") or {}, *(ref.get("steps") or [])]:
        if isinstance(point.get("point"), dict):
            point["point"] = o(point["point"])
    if d.get("contacts"):
        from barleydem.virtual import get_test

        names = [f.name for f in fields(get_test(d["scenario"]["test"]).Params)]
        d["contacts"]["set"] = {k: d["contacts"]["set"][k] for k in sorted(d["contacts"]["set"], key=names.index)}
    return d


def _surface_from_dict(root: Path, record: CalibrationRecord, e: dict[str, Any], alpha: float) -> SurfaceStage:
    box = Box(tuple(e["box"]), [v[0] for v in e["box"].values()], [v[1] for v in e["box"].values()])
    full = _refit(root, record, e["stage"], box, "quadratic")
    vc = e.get("variance_check") or {}
    robust = "hc3" if vc.get("equal_variance") is False else None   # as the campaign reduced it
    s = SurfaceStage(e["stage"], e["design"], box, full, surface.reduce_model(full, alpha=alpha, robust=robust),
                     e["runs"], e["centre_from_path_step"], e["extrapolated_neighbour"], e.get("lack_of_fit_note"),
                     optimisation=e.get("optimisation"),
                     extra={k: e[k] for k in ("variance_check", "selection") if k in e})
    if s.optimisation and s.optimisation["status"] == "ok" and record.choice is not None:
        s.point = box.to_coded([record.choice.chosen[f] for f in box.names])
    return s


def _refit(root: Path, record: CalibrationRecord, stage: str, box: Box, model: str):
    """Fit ``model`` to a stage's finished runs, read from its design CSV and result.json files."""
    design = root / "designs" / f"{stage}.csv"
    if not design.is_file():
        raise RecordError(f"{root}: the design of stage {stage} is missing ({design})")
    df = pd.read_csv(design, dtype={"run_id": str})
    ok = df[df["status"] == "ok"]
    resp, test = record.target["response"], record.scenario["test"]
    if not (root / "runs").is_dir() and resp in ok:
        # a campaign published without its run folders (docs/data/campaigns/*): the design CSV
        # carries each run's response as it was read from result.json when the stage ran
        y = ok[resp].to_numpy(dtype=float)
        if not np.all(np.isfinite(y)):
            raise RecordError(f"{root}: the design of stage {stage} ({design}) has a run without a finite {resp}")
    else:
        y = [_run_response(root / "runs" / f"{test}-{run_id}" / "result.json", resp, root, stage, run_id)
             for run_id in ok["run_id"]]
    z = ok[[f"{f}_coded" for f in box.names]].to_numpy(dtype=float)
    return surface.fit_coded(z, y, box.names, model=model, response=resp, box=box)


def _run_response(res: Path, resp: str, root: Path, stage: str, run_id: str) -> float:
    try:
        return float(json.loads(res.read_text())[resp])
    except (OSError, ValueError, KeyError):
        raise RecordError(f"{root}: run {run_id} of stage {stage} has no readable {resp} in {res}") from None
