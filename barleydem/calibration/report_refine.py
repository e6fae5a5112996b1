"""Report sections of the adaptive method, refinement, determinism and the solution set.

:func:`sections` returns the markdown lines (and writes the figures) that
:func:`barleydem.calibration.report.write_report` appends; a record without any of these parts gives no
lines, so the study's reports are unchanged.  :func:`refinement_message` is the sentence the
calibrated message ends with.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["sections", "refinement_message", "solution_set_plot"]


def _g(v, fmt=".4g") -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "n/a"
    return format(v, fmt) if math.isfinite(v) else "n/a"


def refinement_message(ref) -> str:
    """``"; refined ..."`` for the calibrated message, or "" without refinement."""
    if ref is None:
        return ""
    if ref.status == "disabled":
        return f"; the miss exceeds the tolerance {ref.tolerance:.3g} and refinement is off"
    last = ref.final
    if last is None:
        return ""
    return (f"; refined in {len(ref.steps)} step(s) ({ref.status}): "
            f"{', '.join(f'{k} = {v:.4g}' for k, v in last.point.items())} verified at "
            f"{last.stats['mean']:.4g} ({last.stats['rel_error_percent']:+.2f} %)")


def solution_set_plot(record, folder: Path) -> Path | None:
    """Pairwise scatter of the solution set's points (natural units), the chosen point starred."""
    ss = record.adaptive.solution_set if record.adaptive is not None else None
    if not ss or not ss.get("points"):
        return None
    names = list(ss["factors"])
    pts = np.array([[p[f] for f in names] for p in ss["points"]])
    pairs = list(itertools.combinations(range(len(names)), 2)) or [(0, 0)]
    cols = min(3, len(pairs))
    rows = math.ceil(len(pairs) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.0 * rows), squeeze=False)
    box = record.adaptive.box
    for ax, (i, j) in zip(axes.ravel(), pairs):
        ax.plot(pts[:, i], pts[:, j], ".", color="#1f4e79", alpha=0.6, label="solution set")
        if record.adaptive.chosen:
            ax.plot(record.adaptive.chosen[names[i]], record.adaptive.chosen[names[j]], "*", color="#c00000",
                    ms=12, mec="k", label="chosen")
        ax.set_xlim(*box[names[i]])
        ax.set_ylim(*box[names[j]])
        ax.set_xlabel(names[i])
        ax.set_ylabel(names[j])
    for ax in axes.ravel()[len(pairs):]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("parameter sets consistent with the target (surrogate posterior)", fontsize=9)
    fig.tight_layout()
    out = folder / "solution_set.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def sections(record, figs: Path) -> list[str]:
    """Markdown lines of the adaptive stage, the solution set, refinement and determinism."""
    return _adaptive(record, figs) + _refinement(record) + _determinism(record)


def _table(header, rows) -> list[str]:
    return (["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            + ["| " + " | ".join(str(c) for c in r) + " |" for r in rows])


def _adaptive(r, figs: Path) -> list[str]:
    a = r.adaptive
    if a is None:
        return []
    L = ["## Adaptive calibration (Gaussian-process surrogate)", "",
         f"Factors {', '.join(a.factors)} ({a.factors_from}); fixed at mid level: "
         + (", ".join(f"{k} = {v:.4g}" for k, v in a.fixed.items()) or "none") + ".",
         f"Start: {a.start['points']} points, {a.start['design']}, seed {a.start['seed']}"
         + ("; the centre run twice to see any seed-to-seed scatter" if a.start.get("centre_repeated") else "")
         + ".", f"Target band {r.target['value']:g} +- {_g(a.band_tolerance, '.3g')} ({a.tolerance_from}); "
         f"noise: {a.noise.get('from', 'n/a')} (sd {_g(a.noise.get('noise_sd'), '.3g')}); kernel `{a.kernel}`.", ""]
    if a.steps:
        L += _table(["step", *a.factors, "expected", "P(in band)", "got"],
                    [(s.step, *(_g(s.point[f]) for f in a.factors), f"{_g(s.predicted)} +- {_g(s.predicted_sd, '.2g')}",
                      _g(s.p_in, ".2f"), _g(s.mean)) for s in a.steps]) + [""]
    if a.stop:
        L += [f"Stopped: {a.stop['reason']} (P(in band) {_g(a.stop['p_in'], '.3f')} at the chosen point, after "
              f"{a.stop['after_steps']} surrogate steps).", ""]
    if a.chosen:
        L += ["## Calibrated parameters", ""]
        ss = a.solution_set or {"factors": {}}
        L += _table(["factor", "chosen", "solution-set range"],
                    [(f, _g(a.chosen[f]), " .. ".join(_g(v) for v in ss["factors"].get(f, [math.nan] * 2)))
                     for f in a.chosen])
        L += ["", f"Predicted {_g(a.predicted['mean'])} +- {_g(a.predicted['sd'], '.2g')}. "
              "The target is met on a whole set of parameter sets; "
              + (f"{ss['n']} found: {ss['rule']}." if "rule" in ss else ""), ""]
        p = solution_set_plot(r, figs)
        if p:
            L += [f"![solution set](report/{p.name})", ""]
    return L


def _refinement(r) -> list[str]:
    ref = r.refinement
    if ref is None:
        return []
    L = ["## Refinement", "",
         f"The first verification ({ref.of}) missed by {_g(ref.initial['miss'], '+.4g')}, more than the tolerance "
         f"{_g(ref.tolerance, '.3g')} ({ref.tolerance_from}); status **{ref.status}** (at most {ref.max_steps} steps).",
         ""]
    if ref.steps:
        names = list(ref.steps[0].point)
        L += _table(["step", *names, "corrected prediction", "slope", "n", "mean", "relative error %", "met"],
                    [(s.step, *(_g(s.point[f]) for f in names), _g(s.predicted), _g(s.slope, ".3g"), s.stats["n"],
                      _g(s.stats["mean"]), _g(s.stats["rel_error_percent"], "+.2f"), "yes" if s.met else "no")
                     for s in ref.steps]) + [""]
    return L


def _determinism(r) -> list[str]:
    d = r.determinism
    if not d:
        return []
    saved = "; ".join(f"{s['where']}: 1 run instead of {s['configured']}" for s in d["replicates_saved"])
    return ["## Determinism", "",
            f"Deterministic response: {'yes' if d['deterministic'] else 'no'} (scenario: {d['declared']}"
            + (f"; {d['evidence']}" if d["evidence"] else "") + "). " + (saved + "." if saved else ""), ""]
