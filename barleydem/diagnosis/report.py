"""``gap.json`` and the diagnosis report (markdown + figures) of :mod:`barleydem.diagnosis.flexible`."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from barleydem.diagnosis.gap import HELD_GAP_P
from barleydem.runner import write_json_atomic


def write_gap(record: Mapping[str, Any], out_dir: Path) -> Path:
    """Write ``gap.json`` atomically; returns its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "gap.json"
    write_json_atomic(path, _clean(record))
    return path


def _clean(o: Any) -> Any:
    """JSON-safe copy: numpy scalars to Python, non-finite floats to None."""
    if isinstance(o, Mapping):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return [_clean(v) for v in o.tolist()]
    if isinstance(o, (np.floating, float)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def _pyplot():
    """matplotlib's pyplot on the file-only Agg backend (imported when a figure is drawn)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_discrepancy(rec, path: Path) -> None:
    plt = _pyplot()

    obs = rec["observables"]
    labels = [o["label"] for o in obs]
    z = [o["z"] if o["z"] is not None else 0.0 for o in obs]
    colors = ["tab:red" if o["flagged"] else ("tab:blue" if o["calibration"] else "tab:gray") for o in obs]
    fig, ax = plt.subplots(figsize=(7, 0.35 * len(obs) + 1.2))
    ax.barh(range(len(obs)), z, color=colors)
    cut = rec["thresholds"]["implausibility"]
    for x in (-cut, cut):
        ax.axvline(x, color="k", ls="--", lw=0.8)
    ax.set_yticks(range(len(obs)), labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("z = (physical - model) / sigma, calibrated baseline", fontsize=8)
    ax.set_title("where: blue calibration condition, grey held-out, red flagged (|z| > 3)", fontsize=9)
    _save(fig, path)


def _fig_candidates(rec, path: Path) -> None:
    plt = _pyplot()

    c = rec["candidates"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 0.5 * len(c) + 1.6))
    names = [x["effect"] for x in c]
    score = [x["score"] if x["score"] is not None else 0.0 for x in c]
    a1.barh(range(len(c)), score, color=["tab:green" if x["beats_baseline"] else "tab:gray" for x in c])
    a1.axvline(rec["thresholds"]["delta_bic"], color="k", ls="--", lw=0.8)
    a1.set_yticks(range(len(c)), names)
    a1.invert_yaxis()
    a1.set_xlabel("score = -delta BIC (real runs)")
    a2.barh(range(len(c)), [x["r"] if x["r"] is not None else 0.0 for x in c], color="tab:purple")
    a2.axvline(rec["thresholds"]["r_min"], color="k", ls="--", lw=0.8)
    a2.set_yticks(range(len(c)), names)
    a2.invert_yaxis()
    a2.set_xlabel("identifiability ratio r")
    fig.suptitle("which: candidates ranked", fontsize=9)
    _save(fig, path)


def _fig_curves(rec, path: Path) -> bool:
    """Load-displacement curves before (baseline) and after (cause or best candidate), per condition."""
    plt = _pyplot()

    after = next((c for c in rec["candidates"] if c["effect"] == rec["cause"]), None) or \
        next((c for c in rec["candidates"] if c.get("run_dirs")), None)
    conds = rec["conditions"]
    fig, axes = plt.subplots(1, len(conds), figsize=(4 * len(conds), 3.2), squeeze=False)
    drawn = False
    for ci, cond in enumerate(conds):
        ax = axes[0][ci]
        for model, style, name in ((rec["baseline"], "-", "baseline"), (after, "--", after and after["effect"])):
            if not model or not model.get("run_dirs", {}).get(str(ci)):
                continue  # no run there, or it failed
            f = Path(model["run_dirs"][str(ci)]) / "load_curve.csv"
            if f.is_file():
                cv = pd.read_csv(f)
                ax.plot(cv["disp_mm"], cv["load_N"], style, lw=1, label=f"model {name}")
                drawn = True
        for o in rec["observables"]:
            if o["condition"] == cond and o["name"] == "peak_load_N":
                disp = next((q["physical_mean"] for q in rec["observables"]
                             if q["condition"] == cond and q["name"] == "disp_at_peak_mm"), None)
                if disp is not None:
                    ax.errorbar([disp], [o["physical_mean"]], yerr=[o["physical_sd"] or 0], fmt="ko",
                                label="physical peak")
                else:
                    ax.axhspan(o["physical_mean"] - (o["physical_sd"] or 0), o["physical_mean"] + (o["physical_sd"] or 0),
                               color="k", alpha=0.15, label="physical peak +- sd")
        ax.set_title(", ".join(f"{k}={v:g}" for k, v in cond.items() if k != "scenario") or "scenario", fontsize=8)
        ax.set_xlabel("indenter travel (mm)")
        ax.set_ylabel("load (N)")
        ax.legend(fontsize=6)
    _save(fig, path)
    return drawn


def _fmt(v, spec=".3g") -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "-"
    return format(v, spec) if isinstance(v, (int, float)) else str(v)


def write_report(rec: Mapping[str, Any], out_dir: Path) -> Path:
    """Write ``report.md`` and ``report/*.png``; returns the report's path."""
    out_dir = Path(out_dir)
    fig_dir = out_dir / "report"
    fig_dir.mkdir(parents=True, exist_ok=True)
    _fig_discrepancy(rec, fig_dir / "discrepancy.png")
    _fig_candidates(rec, fig_dir / "candidates.png")
    curves = _fig_curves(rec, fig_dir / "curves.png") if rec["test"] == "bend" else False
    L = [f"# Gap diagnosis: {rec['test']} ({rec['scenario']})", "",
         f"Physical data: `{rec['physical']}`. {_calibrated(rec)}", "",
         f"**{rec['verdict']}**", "",
         "## Where", "", "![discrepancy](report/discrepancy.png)", "",
         "| observable@condition | segment | physical mean | sd | n | model | z | implausibility | flagged |",
         "|---|---|---|---|---|---|---|---|---|"]
    for o in rec["observables"]:
        L.append(f"| {o['label']}{' (cal)' if o['calibration'] else ''} | {o['segment']} | {_fmt(o['physical_mean'])} "
                 f"| {_fmt(o['physical_sd'])} | {o['n']} | {_fmt(o['sim_mean'])} | {_fmt(o['z'], '.2f')} "
                 f"| {_fmt(o['implausibility'], '.2f')} | {'**yes**' if o['flagged'] else 'no'} |")
    L += ["", f"Flagged (implausibility > {rec['thresholds']['implausibility']}): "
          f"{', '.join(rec['where']) or 'none'}; segments: {', '.join(rec['where_segments']) or 'none'}.", "",
          "## Which", "", "![candidates](report/candidates.png)", "",
          "| rank | effect | identifiable (r) | fitted value | delta BIC | LR p | gap before | gap after | p after | shrinkage [90 %] |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for c in rec["candidates"]:
        iv = c.get("shrinkage_interval")
        ivs = f" [{_fmt(iv[0], '.2f')}, {_fmt(iv[1], '.2f')}]" if iv else (" (no interval)" if c.get("shrinkage_interval_note") else "")
        L.append(f"| {c['rank']} | {c['effect']} | {'yes' if c['identifiable'] else 'no'} ({_fmt(c['r'], '.3f')}) "
                 f"| {_fmt(c['fitted_value'])} | {_fmt(c['delta_bic'], '.1f')} | {_fmt(c['lr_p'], '.2g')} "
                 f"| {_fmt(c['gap_before'], '.2f')} | {_fmt(c['gap_after'], '.2f')} | {_fmt(c.get('gap_after_p'), '.2g')} "
                 f"| {_fmt(c['shrinkage'], '.2f')}{ivs} |")
    L.append("")
    L.append("gap = sqrt(max(mean z^2 - 1, 0)) over the held-out observations, the discrepancy beyond noise "
             "(a model without discrepancy has mean z^2 = 1); the raw RMS z is in gap.json (rms_z_before/after). "
             "p after: the chance that a model without discrepancy leaves a held-out chi-square this large "
             f"(above {HELD_GAP_P:g}, what remains is within noise, and a shrinkage short of 1 is noise too).")
    for c in rec["candidates"]:
        if c.get("note"):
            L.append(f"- {c['effect']}: {c['note']}")
        if c.get("shrinkage_note"):
            L.append(f"- {c['effect']}: {c['shrinkage_note']}")
        if c.get("not_admissible_because"):
            L.append(f"- {c['effect']} is not the verdict's effect: {'; '.join(c['not_admissible_because'])}")
        if c.get("moves"):
            ch = c.get("change_at_probe", {})
            how = (">1 sigma; change in %, the drop fraction absolute" if rec["test"] == "bend" else
                   f">= {rec['thresholds'].get('fingerprint_z_min', 2):g} sds of its seed noise; change in %, "
                   f"angles and fractions absolute")
            L.append(f"- {c['effect']} at {c['probe']:g} moves ({how}): "
                     + ", ".join(f"{m} ({ch[m]:+.1f})" if m in ch else m for m in c["moves"]))
    if rec["test"] == "bend":
        L += ["", "## Curves before and after", ""]
        L.append("![curves](report/curves.png)" if curves else "(no model curves found in the run store)")
    if rec.get("variance"):
        L += ["", "## Seed scatter against the physical scatter", "",
              "| observable@condition | physical sd (n) | model seed sd (dof) | ratio | F test p | flagged |",
              "|---|---|---|---|---|---|"]
        for v in rec["variance"]:
            L.append(f"| {v['label']} | {_fmt(v['physical_sd'])} ({v['physical_n']}) | {_fmt(v['model_seed_sd'])} "
                     f"({v['model_dof']}) | {_fmt(v['ratio'], '.2f')} | {_fmt(v['p'], '.2g')} "
                     f"| {'**yes**' if v['flagged'] else 'no'} |")
    L += ["", "## Notes", ""] + [f"- {n}" for n in rec["notes"]]
    r = rec["runs"]
    L += ["", f"Runs: {r['total']} ({r['fresh']} run now, {r['cached']} from the store), engine CPU of the fresh "
          f"runs {r['engine_cpu_s_fresh']:.0f} s; wall time {rec['wall_s']:.0f} s.", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(L))
    return path


def _cond(c: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in c.items() if k != "scenario") or "the scenario's condition"


def dumps(rec: Mapping[str, Any]) -> str:
    """``gap.json``'s text."""
    return json.dumps(_clean(rec), indent=2, sort_keys=True)


def _calibrated(rec) -> str:
    """What was calibrated where (nothing: the model compared at the data's own parameters)."""
    at = "; ".join(_cond(c) for c in rec["calibration_conditions"])
    if not rec["calibrated_params"]:
        return (f"Calibrated: nothing (the model at the data's own parameters); candidates' magnitudes are fitted "
                f"at {at}, the other conditions are held out.")
    return f"Calibrated: {', '.join(rec['calibrated_params'])} at {at}; the other conditions are held out."
