"""``report.md`` and its figures for a calibration campaign (matplotlib, Agg backend).

Figures (``report/``): the Plackett-Burman Pareto chart of effects with the noise
threshold, the steepest path, contour plots of every significant pair from the
(last) Box-Behnken reduced model, the inverse-prediction region of the target
(``inverse_region.png``) and the verification runs against the physical scatter.
The text states the plan (seeds per point and why), the multiplicity rule and power
of the screening, the curvature and equal-variance checks, which p-values are after
selection, the answer's interval, region and bootstrap, and the verification verdict.  Everything is read from the typed record
(:class:`barleydem.calibration.record.CalibrationRecord`): the one a calibration returns, or the
one :func:`barleydem.calibration.record_load.load_record` reads back from a finished campaign folder
(``barleydem report CAMPAIGN``).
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

from barleydem.calibration.report_refine import _g  # noqa: E402  (one number formatter for both report parts)


log = logging.getLogger(__name__)

__all__ = ["write_report", "pareto_chart", "contour_plots", "verification_plot", "path_plot", "region_plot"]


def pareto_chart(record, path: Path) -> Path | None:
    """Bar chart of |effect| per factor (significant ones dark, labelled with their parameters) and its limits.

    The limits are drawn as Design-Expert draws them, in the effects' units: the t limit
    ``t(1 - alpha/2, df) se`` and the Bonferroni limit ``t(1 - alpha/(2 k), df) se`` of the first-order
    fit's effect (``se`` twice its coefficient's standard error, ``k`` effects), beside the effect the
    screening finds with power 0.8.
    """
    pb = record.screening
    if pb is None:
        return None
    eff = {k: v for k, v in pb.effects.items() if math.isfinite(v)}
    order = sorted(eff, key=lambda k: abs(eff[k]))
    param = {f: (record.factors.get(f) or {}).get("param", "") for f in order}
    labels = [f"{f} {param[f]}" if param[f] and param[f] != f else f for f in order]
    unit = _unit(record)
    fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(order) + 1.8))
    colours = ["#1f4e79" if k in pb.significant else "#9db4cc" for k in order]
    ax.barh(labels, [abs(eff[k]) for k in order], color=colours)
    for i, k in enumerate(order):
        ax.text(abs(eff[k]), i, f" {eff[k]:+.3g}", va="center", fontsize=8)
    limits = _pareto_limits(pb, order, unit)
    for value, label, style in limits:
        ax.axvline(value, color="#c00000", ls=style, label=label)
    ax.set_xlim(0, 1.18 * max([abs(v) for v in eff.values()] + [v for v, _, _ in limits] + [1e-300]))
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right", fontsize=7)
    ax.set_xlabel(f"|effect| on {record.target['response']}" + (f" ({unit})" if unit else "")
                  + f"; pure-error sd {_g(pb.seed_sd, '.3g')}")
    ax.set_title("Plackett-Burman screening")
    return _save(fig, path)


def _unit(record) -> str:
    """The target response's unit (from the observables' table), or ''."""
    from barleydem.diagnosis.observables import OBSERVABLES

    obs = OBSERVABLES.get(record.scenario.get("test"), {}).get(record.target["response"])
    return "" if obs is None or obs.unit == "1" else obs.unit


def _pareto_limits(pb, factors, unit: str) -> list[tuple[float, str, str]]:
    """(value, legend label, line style) of the Pareto chart's limits that can be drawn."""
    from scipy import stats

    u = f" {unit}" if unit else ""
    out = []
    if math.isfinite(pb.threshold):
        out.append((pb.threshold, f"effect found with power 0.8: {pb.threshold:.3g}{u}", ":"))
    res = getattr(pb.fit, "result", None)
    terms = list(getattr(pb.fit, "terms", ()))
    df = float(getattr(res, "df_resid", 0) or 0)
    if res is None or df <= 0 or not terms:
        return out
    se = [2.0 * float(np.asarray(res.bse)[1 + terms.index(f)]) for f in factors if f in terms]
    if not se or not all(math.isfinite(v) for v in se):
        return out
    se_eff = float(np.mean(se))   # equal for an orthogonal two-level design
    k = len(terms)
    t_lim = float(stats.t.ppf(1 - pb.alpha / 2, df)) * se_eff
    bonf = float(stats.t.ppf(1 - pb.alpha / (2 * k), df)) * se_eff
    out.append((t_lim, f"t limit (alpha {pb.alpha:g}, {df:g} df): {t_lim:.3g}{u}", "--"))
    out.append((bonf, f"Bonferroni limit ({k} effects): {bonf:.3g}{u}", "-."))
    return out


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def path_plot(record, path: Path) -> Path | None:
    """Replicate mean (+- sd) along the steepest path with the target."""
    if record.path is None or not record.path.points:
        return None
    pts = record.path.points
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.errorbar([p.step for p in pts], [p.mean for p in pts],
                yerr=[p.sd if math.isfinite(p.sd) else 0.0 for p in pts], marker="o", capsize=3,
                label="replicate mean +- sd")
    ax.axhline(record.target["value"], color="#c00000", ls="--", label="target")
    ax.set_xlabel("path step")
    ax.set_ylabel(record.target["response"])
    ax.legend(fontsize=8)
    return _save(fig, path)


def contour_plots(record, folder: Path) -> list[Path]:
    """Contours of the last BBD reduced model for every significant pair (others at the chosen point)."""
    if not record.surfaces:
        return []
    s = record.surfaces[-1]
    fit, box = s.reduced, s.box
    k = len(fit.factors)
    base = np.zeros(k) if s.point is None else np.asarray(s.point, float)
    target = record.target["value"]
    if k == 1:
        z = np.linspace(-1, 1, 101)
        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot(box.to_natural(z[:, None])[:, 0], fit.predict(z[:, None]))
        ax.axhline(target, color="#c00000", ls="--")
        ax.set_xlabel(fit.factors[0])
        ax.set_ylabel(fit.response)
        return [_save(fig, folder / f"surface_{fit.factors[0]}.png")]
    return [_contour(s, i, j, base, target, folder) for i, j in itertools.combinations(range(k), 2)]


def _contour(s, i: int, j: int, base: np.ndarray, target: float, folder: Path) -> Path:
    fit, box = s.reduced, s.box
    g = np.linspace(-1, 1, 61)
    Zi, Zj = np.meshgrid(g, g)
    pts = np.tile(base, (Zi.size, 1))
    pts[:, i], pts[:, j] = Zi.ravel(), Zj.ravel()
    Y = fit.predict(pts).reshape(Zi.shape)
    nat = box.to_natural(pts)
    Xi, Xj = nat[:, i].reshape(Zi.shape), nat[:, j].reshape(Zj.shape)
    fig, ax = plt.subplots(figsize=(5, 4))
    cs = ax.contourf(Xi, Xj, Y, levels=14, cmap="viridis")
    fig.colorbar(cs, ax=ax, label=fit.response)
    if Y.min() <= target <= Y.max():
        ax.contour(Xi, Xj, Y, levels=[target], colors="#c00000", linewidths=2)
    if s.point is not None:
        star = box.to_natural(s.point)
        ax.plot(star[i], star[j], "w*", ms=12, mec="k", label="chosen")
        ax.legend(fontsize=8, loc="upper right")
    ax.set_xlabel(fit.factors[i])
    ax.set_ylabel(fit.factors[j])
    ax.set_title(f"{s.stage} reduced model (red: target {target:g})", fontsize=9)
    return _save(fig, folder / f"contour_{fit.factors[i]}_{fit.factors[j]}.png")


def verification_plot(record, path: Path) -> Path | None:
    """Verification runs at the chosen and rounded points against the physical scatter."""
    if not record.verification:
        return None
    t = record.target
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    lo, hi = t["band"]
    ax.axhspan(lo, hi, color="#f4cccc", alpha=0.7, label=f"physical scatter ({t['band_from']})")
    ax.axhline(t["value"], color="#c00000", ls="--", label=f"physical mean {t['value']:g}")
    labels = []
    for x, (key, v) in enumerate(record.verification.items()):
        ys = v.values
        ax.plot(np.full(len(ys), x) + np.linspace(-0.08, 0.08, len(ys)), ys, "o", color="#1f4e79", alpha=0.6)
        if ys:
            m, sd = float(np.mean(ys)), float(np.std(ys, ddof=1)) if len(ys) > 1 else 0.0
            ax.errorbar([x + 0.25], [m], yerr=[sd], fmt="s", color="k", capsize=4)
        labels.append(key)
    if t["values"]:
        ax.plot(np.full(len(t["values"]), len(labels)), t["values"], "^", color="#c00000")
        labels.append("physical")
    ax.set_xticks(range(len(labels)), labels)
    ax.set_ylabel(t["response"])
    ax.legend(fontsize=7, loc="best")
    reused = [k for k, v in record.verification.items() if "verify" not in v.stage]
    ax.set_title("verification (new seeds)" if not reused else
                 f"verification ({', '.join(reused)}: its own run, deterministic response)")
    return _save(fig, path)


def _table(header, rows) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return lines


def write_report(record, root: Path | str) -> Path:
    """Write ``report.md`` (and figures under ``report/``) for a calibration record.

    Parameters
    ----------
    record : barleydem.calibration.record.CalibrationRecord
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
    lines = _head(record) + _runs(record) + _plan(record)
    for section in (_screening, _path, _surfaces, _chosen, _uncertainty, _verification):
        lines += section(record, figs)
    from barleydem.calibration.report_refine import sections  # adaptive stage, refinement, determinism (none: no lines)

    lines += sections(record, figs)
    out = root / "report.md"
    # a file name's undecodable byte (a surrogate in Python) is written as its escape: the report stays text
    out.write_text("\n".join(lines) + "\n", encoding="utf-8", errors="backslashreplace")
    return out


def _head(r) -> list[str]:
    t, sc = r.target, r.scenario
    L = [f"# Calibration report: {sc['name']} ({sc['test']})", "",
         f"Scenario hash `{sc['hash']}`, source `{sc['source']}`.", "",
         f"**Status: {r.status}.** {r.message}", ""]
    if r.contacts:
        c = r.contacts
        L += [f"Stem-steel contacts from `{c['from']}` ({c['which']} point): "
              + ", ".join(f"{k} = {v:g}" for k, v in c["set"].items())
              + (f"; no counterpart in this test: {', '.join(c['no_counterpart_in_bend'])}"
                 if c["no_counterpart_in_bend"] else ""), ""]
    L += [f"Target: {t['response']} = {t['value']:g} (physical scatter {t['band'][0]:.4g} .. {t['band'][1]:.4g}, "
          f"{t['band_from']}).", ""]
    if r.messages:
        L += ["## Decisions", ""] + [f"- {m}" for m in r.messages] + [""]
    return L


def _runs(r) -> list[str]:
    tot = r.totals
    L = ["## Runs", ""]
    L += _table(["stage", "runs", "failed", "dropped", "cached (this invocation)", "wall s (this invocation)"],
                [(k, v["runs"], v["failed"], v["dropped"], v["cached"], v["wall_s"])
                 for k, v in tot.stage_summaries.items()])
    stood = {k: v for k, v in tot.stage_summaries.items() if v.get("standing")}
    if stood:
        L += ["", "Standing columns (a run whose column stood in the lifted tube is an outcome, not an angle: "
              "counted here, left out of every fit; a point's angle is the mean over its collapsed runs): "
              + "; ".join(f"{k} {v['standing']} of {v['runs']} runs (collapse fraction per point "
                          + ", ".join("-" if f is None else f"{f:.2g}" for f in v["collapse_fraction"]) + ")"
                          for k, v in stood.items()) + "."]
    L += ["", f"Total runs {sum(tot.run_counts.values())}; engine wall time over all runs "
          f"{_g(tot.engine_wall_s_total, '.1f')} s, engine CPU {_g(tot.engine_cpu_s_total, '.1f')} s; "
          f"this invocation {_g(tot.wall_s, '.1f')} s; runs in progress over all invocations "
          f"{_g(tot.active_wall_s, '.1f')} s. "
          f"Failed attempts: {tot.failures['count']} (policy {r.failure_policy['policy']}).", ""]
    return L


def _screening(r, figs: Path) -> list[str]:
    pb = r.screening
    if pb is None:
        return []
    x = pb.extra
    mult = x.get("multiplicity", {})
    L = ["## Screening (Plackett-Burman)", "", pb.design + ".", "",
         f"Error sd **{_g(pb.seed_sd)}** ({pb.seed_sd_from}); the effect found with power 0.8 at the "
         f"per-test level {_g(mult.get('alpha_per_test', pb.alpha), '.3g')}: **{_g(pb.threshold)}**.", ""]
    if mult:
        L += [f"Multiplicity: {mult['method']} over {len(pb.effects)} factors, so the screening controls the "
              f"{mult['controlled']}. The p-values below are of the full first-order model (before any "
              f"selection); 'adjusted' is after the {mult['method']} correction.", ""]
    rp = x.get("replicate_plan")
    if rp:
        L += [f"Replicates: {rp['rule']}." + (f" **The cap bound: power reached {_g(rp['power'], '.2f')} at the "
                                              f"relevant effect {_g(rp['relevant_effect'])}.**" if rp["capped"] else ""), ""]
    if "curvature" in x:
        L += [f"Curvature (centre runs): {x['curvature']['statement']}.", ""]
    adj = mult.get("p_adjusted", {})
    L += _table(["factor", "parameter", "effect", "p", "p adjusted", "significant"],
                [(f, r.factors[f]["param"], _g(pb.effects[f]), _g(pb.p[f], ".3g"), _g(adj.get(f), ".3g"),
                  "yes" if f in pb.significant else "no") for f in pb.effects])
    p = pareto_chart(r, figs / "pareto.png")
    if p:
        L += ["", f"![Pareto chart of effects](report/{p.name})"]
    if pb.fit is not None:
        L += ["", "```", pb.fit.table(), "```", ""]
    return L


def _path(r, figs: Path) -> list[str]:
    path = r.path
    if path is None or not path.points:
        return []
    sig = list(path.coef_coded)
    L = ["## Steepest path", "", f"{path.direction}, step {path.step_coded:g} coded units for the "
         f"largest coefficient; fixed: " + ", ".join(f"{k} = {v:.4g}" for k, v in path.fixed.items()), ""]
    L += _table(["step", *sig, "mean", "sd", "n"],
                [(p.step, *(_g(p.values[f]) for f in sig), _g(p.mean), _g(p.sd, ".3g"), p.n) for p in path.points])
    p = path_plot(r, figs / "path.png")
    if p:
        L += ["", f"![steepest path](report/{p.name})", ""]
    return L


def _surfaces(r, figs: Path) -> list[str]:
    L: list[str] = []
    for s in r.surfaces or []:
        L += [f"## Response surface ({s.stage})", "", s.design + "; box: "
              + ", ".join(f"{f} {a:.4g} .. {c:.4g}" for f, (a, c) in s.box.bounds().items()) + ".", "",
              "Full quadratic model:", "", "```", s.full.table(), "```", "",
              "Reduced hierarchical model (non-significant terms dropped and the model **refitted**; the "
              "study's printed equations delete terms without refitting, which changes predictions). "
              "**Its p-values are after selection** (" + s.extra.get("selection", "terms were dropped for "
                                                                      "large p-values") + "):", "",
              "```", s.reduced.table(), "```", ""]
        if "variance_check" in s.extra:
            L += [f"Equal variance: {s.extra['variance_check']['statement']}. The tests use the pooled seed sd "
                  f"over all design points (OLS on every replicate row)"
                  + (", with HC3 errors for the reduction." if s.extra["variance_check"]["errors"] != "ols" else "."),
                  ""]
        if s.optimisation is not None:
            L += [f"Optimisation: {s.optimisation['message']}", ""]
    if r.surfaces:
        L += [f"![{p.stem}](report/{p.name})" for p in contour_plots(r, figs)] + [""]
    return L


def _chosen(r, figs: Path) -> list[str]:
    c, t = r.choice, r.target
    if c is None:
        return []
    L = ["## Calibrated parameters", ""]
    L += _table(["factor", "parameter", "chosen", "rounded", "solution-set range"],
                [(f, r.factors[f]["param"], _g(c.chosen[f]), _g(c.rounded[f]),
                  f"{_g(c.solution_set['range'][f][0])} .. {_g(c.solution_set['range'][f][1])}")
                 for f in c.chosen])
    L += ["", f"Predicted {t['response']}: {_g(c.predicted['chosen'])} (chosen), "
          f"{_g(c.predicted['rounded'])} (rounded). {c.solution_set['note']} "
          f"({c.solution_set['n']} sampled solutions). Fixed at mid level: "
          + (", ".join(f"{k} = {v:.4g}" for k, v in r.fixed.items()) or "none") + ".", ""]
    return L


def _interval(iv) -> str:
    return "n/a" if not iv else f"{_g(iv[0], '+.3g')} .. {_g(iv[1], '+.3g')}"


def _plan(r) -> list[str]:
    p = r.plan
    if not p:
        return []
    L = ["## Plan", "", f"{p['replicates']} seed(s) per design point: {p['rule']}.", ""]
    L += _table(["stage", "runs planned", "what"],
                [(s["stage"], f"up to {s['at_most']}" if "at_most" in s else s["runs"], s["what"]) for s in p["stages"]])
    cost = (f"{_g(p['cpu_h'], '.3g')} engine CPU-hours at {_g(p['run_cost_s'], '.3g')} CPU-s per run ({p['cost_from']})"
            if p.get("cpu_h") is not None and math.isfinite(float(p["cpu_h"] if p["cpu_h"] is not None else math.nan))
            else "engine CPU-hours unknown (no run cost)")
    return L + ["", f"In all up to {p['runs']} runs, {cost}.", ""]


def region_plot(record, path: Path) -> Path | None:
    """The inverse-prediction region of the target over the last box (pairwise projections)."""
    from barleydem import inference
    from barleydem.calibration.decide import target_sd

    s = record.surfaces[-1] if record.surfaces else None
    if s is None or record.uncertainty is None or record.choice is None:
        return None
    t = record.target
    tgt = type("T", (), {"value": t["value"], "cv_percent": t["cv_percent"], "values": tuple(t["values"]),
                         "repeats": record.uncertainty["inverse_region"]["n_target"]})
    s_t, n_t = target_sd(tgt)
    region = inference.inverse_prediction_region(s.reduced, t["value"], s_t, n_t, alpha=record.uncertainty["alpha"])
    chosen = [record.choice.chosen[f] for f in s.box.names]
    return inference.plot_region(region, path, chosen_natural=chosen, box_natural=(s.box.low, s.box.high))


def _uncertainty(r, figs: Path) -> list[str]:
    u = r.uncertainty
    if not u:
        return []
    reg, boot = u["inverse_region"], u["bootstrap"]
    L = ["## Uncertainty of the answer", "", f"Response interval: {u['statement']}.", "",
         "Inverse-prediction region: every point of the last box whose prediction is consistent with the target, "
         "|y_hat(x) - T| <= t sqrt(se_fit(x)^2 + s_T^2 / n_T): " + reg["statement"] + ".", ""]
    L += _table(["factor", "region range", "bootstrap sd of the chosen point"],
                [(f, f"{_g(a)} .. {_g(b)}", _g(boot["sd"].get(f), ".3g")) for f, (a, b) in reg["range"].items()])
    L += ["", f"Bootstrap: {boot['statement']}.", ""]
    p = region_plot(r, figs / "inverse_region.png")
    if p:
        L += [f"![inverse-prediction region](report/{p.name})", ""]
    return L


def _verification(r, figs: Path) -> list[str]:
    if not r.verification:
        return []
    L = ["## Verification", "", "Each point is tested twice against the physical target, with the target's own "
         "error: for consistency (the two-sided test of no difference) and for equivalence within the relevance "
         "margin (TOST: the interval of the difference inside +-margin). `equivalent`: shown within the margin; "
         "`consistent`: cannot be told from the target but not shown within the margin; `not_equivalent`: "
         "differs from the target and not shown within the margin. A deterministic response's values are "
         "nearby parameter sets, its roughness their noise.", ""]
    L += _table(["point", "n", "mean", "sd used", "relative error %", "difference interval", "margin", "power",
                 "status"],
                [(k, v.stats["n"], _g(v.stats["mean"]), _g(v.stats.get("sd_used", v.stats["sd"]), ".3g"),
                  _g(v.stats["rel_error_percent"], "+.2f"), _interval(v.stats.get("interval")),
                  _g(v.stats.get("margin"), ".3g"), _g(v.stats.get("power"), ".2f"),
                  v.stats.get("status", v.stats.get("verdict", "n/a"))) for k, v in r.verification.items()])
    L += [f"\n{k}: {v.stats['statement']}." for k, v in r.verification.items() if v.stats.get("statement")]
    L += [f"\n{k}: {v.stats['note']}." for k, v in r.verification.items() if v.stats.get("note")]
    p = verification_plot(r, figs / "verification.png")
    if p:
        L += ["", f"![verification](report/{p.name})", ""]
    return L
