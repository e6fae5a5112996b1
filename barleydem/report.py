"""``report.md`` and its figures for a calibration campaign (matplotlib, Agg backend).

Figures (``report/``): the Plackett-Burman Pareto chart of effects with the noise
threshold, the steepest path, contour plots of every significant pair from the
(last) Box-Behnken reduced model, and the verification runs against the physical
scatter.
"""
from __future__ import annotations

import itertools
import logging
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


log = logging.getLogger(__name__)

__all__ = ["write_report", "pareto_chart", "contour_plots", "verification_plot", "path_plot"]


def _g(v, fmt=".4g") -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "n/a"
    return format(v, fmt) if math.isfinite(v) else "n/a"


def pareto_chart(outcome, path: Path) -> Path | None:
    """Bar chart of |effect| per factor (significant ones dark) with the threshold line."""
    pb = outcome.record["stages"].get("pb")
    if not pb:
        return None
    eff = {k: v for k, v in pb["effects"].items() if v is not None}
    order = sorted(eff, key=lambda k: abs(eff[k]))
    fig, ax = plt.subplots(figsize=(6, 0.45 * len(order) + 1.5))
    colours = ["#1f4e79" if k in pb["significant"] else "#9db4cc" for k in order]
    ax.barh(order, [abs(eff[k]) for k in order], color=colours)
    for i, k in enumerate(order):
        ax.text(abs(eff[k]), i, f" {eff[k]:+.3g}", va="center", fontsize=8)
    thr = pb.get("smallest_detectable_effect")
    if thr is not None:
        ax.axvline(thr, color="#c00000", ls="--", label=f"noise threshold {thr:.3g} (alpha {pb['alpha']:g})")
        ax.legend(loc="lower right", fontsize=8)
    ax.set_xlabel(f"|effect| on {outcome.record['target']['response']} (error sd {_g(pb['seed_sd'], '.3g')})")
    ax.set_title("Plackett-Burman screening")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def path_plot(outcome, path: Path) -> Path | None:
    """Replicate mean (+- sd) along the steepest path with the target."""
    if not outcome.path:
        return None
    steps = [p["step"] for p in outcome.path]
    means = [p["mean"] for p in outcome.path]
    sds = [p["sd"] or 0.0 for p in outcome.path]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.errorbar(steps, means, yerr=sds, marker="o", capsize=3, label="replicate mean +- sd")
    ax.axhline(outcome.record["target"]["value"], color="#c00000", ls="--", label="target")
    ax.set_xlabel("path step")
    ax.set_ylabel(outcome.record["target"]["response"])
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def contour_plots(outcome, folder: Path) -> list[Path]:
    """Contours of the last BBD reduced model for every significant pair (others at the chosen point)."""
    if not outcome.bbd:
        return []
    b = outcome.bbd[-1]
    fit, (low, high) = b["reduced"], b["box"]
    sol = b.get("solution")
    k = len(fit.factors)
    base = np.zeros(k) if sol is None or sol.point_coded is None else np.asarray(sol.point_coded, float)
    target = outcome.record["target"]["value"]
    out = []
    if k == 1:
        z = np.linspace(-1, 1, 101)
        x = low[0] + (z + 1) / 2 * (high[0] - low[0])
        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot(x, fit.predict(z[:, None]))
        ax.axhline(target, color="#c00000", ls="--")
        ax.set_xlabel(fit.factors[0])
        ax.set_ylabel(fit.response)
        p = folder / f"surface_{fit.factors[0]}.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        return [p]
    g = np.linspace(-1, 1, 61)
    for i, j in itertools.combinations(range(k), 2):
        Zi, Zj = np.meshgrid(g, g)
        pts = np.tile(base, (Zi.size, 1))
        pts[:, i], pts[:, j] = Zi.ravel(), Zj.ravel()
        Y = fit.predict(pts).reshape(Zi.shape)
        Xi = low[i] + (Zi + 1) / 2 * (high[i] - low[i])
        Xj = low[j] + (Zj + 1) / 2 * (high[j] - low[j])
        fig, ax = plt.subplots(figsize=(5, 4))
        cs = ax.contourf(Xi, Xj, Y, levels=14, cmap="viridis")
        fig.colorbar(cs, ax=ax, label=fit.response)
        if Y.min() <= target <= Y.max():
            ax.contour(Xi, Xj, Y, levels=[target], colors="#c00000", linewidths=2)
        if sol is not None and sol.point_natural is not None:
            ax.plot(sol.point_natural[i], sol.point_natural[j], "w*", ms=12, mec="k", label="chosen")
            ax.legend(fontsize=8, loc="upper right")
        ax.set_xlabel(fit.factors[i])
        ax.set_ylabel(fit.factors[j])
        ax.set_title(f"{b['stage']} reduced model (red: target {target:g})", fontsize=9)
        p = folder / f"contour_{fit.factors[i]}_{fit.factors[j]}.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        out.append(p)
    return out


def verification_plot(outcome, path: Path) -> Path | None:
    """Verification runs at the chosen and rounded points against the physical scatter."""
    if not outcome.verification:
        return None
    t = outcome.record["target"]
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    lo, hi = t["band"]
    ax.axhspan(lo, hi, color="#f4cccc", alpha=0.7, label=f"physical scatter ({t['band_from']})")
    ax.axhline(t["value"], color="#c00000", ls="--", label=f"physical mean {t['value']:g}")
    labels = []
    for x, (key, ys) in enumerate(outcome.verification.items()):
        ax.plot(np.full(len(ys), x) + np.linspace(-0.08, 0.08, len(ys)), ys, "o", color="#1f4e79", alpha=0.6)
        if ys:
            m, s = float(np.mean(ys)), float(np.std(ys, ddof=1)) if len(ys) > 1 else 0.0
            ax.errorbar([x + 0.25], [m], yerr=[s], fmt="s", color="k", capsize=4)
        labels.append(key)
    if t["values"]:
        ax.plot(np.full(len(t["values"]), len(labels)), t["values"], "^", color="#c00000")
        labels.append("physical")
    ax.set_xticks(range(len(labels)), labels)
    ax.set_ylabel(t["response"])
    ax.legend(fontsize=7, loc="best")
    ax.set_title("verification (new seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _table(header, rows) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return lines


def write_report(outcome, root: Path | str) -> Path:
    """Write ``report.md`` (and figures under ``report/``) for a calibration outcome.

    Parameters
    ----------
    outcome : barleydem.calibrate.Outcome
    root : path
        Campaign folder.

    Returns
    -------
    Path
        The report's path.
    """
    root = Path(root)
    figs = root / "report"
    figs.mkdir(exist_ok=True)
    r = outcome.record
    t = r["target"]
    L = [f"# Calibration report: {r['scenario']['name']} ({r['scenario']['test']})", "",
         f"Scenario hash `{r['scenario']['hash']}`, source `{r['scenario']['source']}`.", "",
         f"**Status: {r['status']}.** {r['message']}", ""]
    if r.get("contacts"):
        c = r["contacts"]
        L += [f"Stem-steel contacts from `{c['from']}` ({c['which']} point): "
              + ", ".join(f"{k} = {v:g}" for k, v in c["set"].items())
              + (f"; no counterpart in this test: {', '.join(c['no_counterpart_in_bend'])}"
                 if c["no_counterpart_in_bend"] else ""), ""]
    L += [f"Target: {t['response']} = {t['value']:g} (physical scatter {t['band'][0]:.4g} .. {t['band'][1]:.4g}, "
          f"{t['band_from']}).", ""]
    if r["messages"]:
        L += ["## Decisions", ""] + [f"- {m}" for m in r["messages"]] + [""]
    L += ["## Runs", ""]
    L += _table(["stage", "runs", "failed", "dropped", "cached (this invocation)", "wall s (this invocation)"],
                [(k, v["runs"], v["failed"], v["dropped"], v["cached"], v["wall_s"])
                 for k, v in r.get("stage_summaries", {}).items()])
    L += ["", f"Total runs {r.get('runs_total')}; engine wall time over all runs {_g(r.get('engine_wall_s_total'), '.1f')} s, "
          f"engine CPU {_g(r.get('engine_cpu_s_total'), '.1f')} s; this invocation {_g(r.get('wall_s'), '.1f')} s. "
          f"Failed attempts: {r['failures']['count']} (policy {r['failure_policy']['policy']}).", ""]
    pb = r["stages"].get("pb")
    if pb:
        L += ["## Screening (Plackett-Burman)", "", pb["design"] + ".", "",
              f"Error sd **{_g(pb['seed_sd'])}** ({pb['seed_sd_from']}); smallest effect distinguishable "
              f"from noise at alpha = {pb['alpha']:g}: **{_g(pb['smallest_detectable_effect'])}**.", ""]
        L += _table(["factor", "parameter", "effect", "p", "significant"],
                    [(f, r["factors"][f]["param"], _g(pb["effects"][f]), _g(pb["p"][f], ".3g"),
                      "yes" if f in pb["significant"] else "no") for f in pb["effects"]])
        p = pareto_chart(outcome, figs / "pareto.png")
        if p:
            L += ["", f"![Pareto chart of effects](report/{p.name})"]
        if outcome.pb_fit is not None:
            L += ["", "```", outcome.pb_fit.table(), "```", ""]
    path = r["stages"].get("path")
    if path and path["points"]:
        sig = list(path["coef_coded"])
        L += ["## Steepest path", "", f"{path['direction']}, step {path['step_coded']:g} coded units for the "
              f"largest coefficient; fixed: " + ", ".join(f"{k} = {v:.4g}" for k, v in path["fixed"].items()), ""]
        L += _table(["step", *sig, "mean", "sd", "n"],
                    [(p["step"], *(_g(p[f]) for f in sig), _g(p["mean"]), _g(p["sd"], ".3g"), p["n"])
                     for p in path["points"]])
        p = path_plot(outcome, figs / "path.png")
        if p:
            L += ["", f"![steepest path](report/{p.name})", ""]
    for b, e in zip(outcome.bbd, r["stages"].get("bbd", [])):
        L += [f"## Response surface ({e['stage']})", "", e["design"] + "; box: "
              + ", ".join(f"{f} {a:.4g} .. {c:.4g}" for f, (a, c) in e["box"].items()) + ".", "",
              "Full quadratic model:", "", "```", b["full"].table(), "```", "",
              "Reduced hierarchical model (non-significant terms dropped and the model **refitted**; the "
              "study's printed equations delete terms without refitting, which changes predictions):", "",
              "```", b["reduced"].table(), "```", ""]
        if "optimisation" in e:
            L += [f"Optimisation: {e['optimisation']['message']}", ""]
    if outcome.bbd:
        for p in contour_plots(outcome, figs):
            L += [f"![{p.stem}](report/{p.name})"]
        L += [""]
    if "chosen" in r:
        sig = list(r["chosen"])
        L += ["## Calibrated parameters", ""]
        L += _table(["factor", "parameter", "chosen", "rounded", "solution-set range"],
                    [(f, r["factors"][f]["param"], _g(r["chosen"][f]), _g(r["rounded"][f]),
                      f"{_g(r['solution_set']['range'][f][0])} .. {_g(r['solution_set']['range'][f][1])}")
                     for f in sig])
        L += ["", f"Predicted {t['response']}: {_g(r['predicted']['chosen'])} (chosen), "
              f"{_g(r['predicted']['rounded'])} (rounded). {r['solution_set']['note']} "
              f"({r['solution_set']['n']} sampled solutions). Fixed at mid level: "
              + (", ".join(f"{k} = {v:.4g}" for k, v in r["fixed"].items()) or "none") + ".", ""]
    if r.get("verification"):
        L += ["## Verification", ""]
        L += _table(["point", "n", "mean", "sd", "relative error %", "within physical scatter"],
                    [(k, v["n"], _g(v["mean"]), _g(v["sd"], ".3g"), _g(v["rel_error_percent"], "+.2f"),
                      "yes" if v["within_scatter"] else "no") for k, v in r["verification"].items()])
        L += [f"\n{k}: {v['note']}." for k, v in r["verification"].items() if v.get("note")]
        p = verification_plot(outcome, figs / "verification.png")
        if p:
            L += ["", f"![verification](report/{p.name})", ""]
    out = root / "report.md"
    out.write_text("\n".join(L) + "\n")
    return out
