"""The emulator method's record (``calibration.json``, strict JSON: no NaN) and its report.

The record keeps the keys every calibration record has (``status``, ``message``, ``run_counts``,
``runs_total``, ``chosen``, ``verification``; see ``scripts/check_campaign.py``) and the method's
own: ``targets``, ``waves``, ``emulators`` (coefficients and covariance: a scorer can recompute the
implausibility anywhere), ``region``, ``predicted`` and ``heaps`` (every heap, design and
verification).  ``report.md`` and the figures (``report/region.png``: the least implausibility
over the other factors for each pair; ``report/heaps.png``: every heap against the target band;
``report/emulator.png``: the leave-one-packing-out check) go beside it.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from barleydem.diagnosis.report import _clean as strict, _pyplot, _save

__all__ = ["EmulatorRecord", "strict", "write_report"]


@dataclass
class EmulatorRecord:
    """What the emulator method did and found (see the module docstring)."""

    scenario: dict[str, Any]
    targets: list[dict[str, Any]]
    factors: dict[str, Any]
    fixed: dict[str, float]
    settings: dict[str, Any]
    contacts: dict[str, Any] | None = None
    status: str = "running"
    message: str = ""
    plan: dict[str, Any] = field(default_factory=dict)
    waves: list[dict[str, Any]] = field(default_factory=list)
    emulators: dict[str, Any] = field(default_factory=dict)
    region: dict[str, Any] = field(default_factory=dict)
    chosen: dict[str, float] = field(default_factory=dict)
    chosen_coded: list[float] = field(default_factory=list)
    chosen_rule: str = ""
    predicted: dict[str, Any] = field(default_factory=dict)
    verification: dict[str, Any] = field(default_factory=dict)
    heaps: list[dict[str, Any]] = field(default_factory=list)
    estimator_spread: dict[str, Any] = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)
    totals: dict[str, Any] = field(default_factory=dict)
    region_obj: Any = None                               # the last history.Region (figures; not in the JSON)

    @classmethod
    def new(cls, camp, contacts, targets, fids, box, fixed) -> "EmulatorRecord":
        from barleydem.scenario import calibration_dict

        sc = camp.sc
        return cls(scenario={"name": sc.name, "test": sc.test, "hash": camp.hash, "source": sc.source},
                   targets=[t.to_dict() for t in targets],
                   factors={f.id: {"param": f.param, "low": f.low, "high": f.high, "label": f.label,
                                   "varied": f.id in fids} for f in sc.factors},
                   fixed=dict(fixed), settings=calibration_dict(sc.calibration), contacts=contacts)

    @property
    def run_counts(self) -> dict[str, int]:
        return dict(self.totals.get("run_counts", {}))

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("region_obj", "totals")}
        d.update(self.totals)
        d["method"] = "emulator"
        return strict(d)

    def write(self, path: Path) -> None:
        from barleydem.runner import write_json_atomic

        d = self.to_dict()
        json.dumps(d, allow_nan=False)           # strict: raises on a NaN that slipped through
        write_json_atomic(Path(path), d)


# ------------------------------------------------------------------ report
def _region_figure(rec: EmulatorRecord, out: Path) -> Path | None:
    reg = rec.region_obj
    names = [f for f, v in rec.factors.items() if v["varied"]]
    if reg is None or len(names) < 1:
        return None
    plt = _pyplot()
    k = len(names)
    pairs = [(a, b) for a in range(k) for b in range(a + 1, k)] or [(0, 0)]
    cols = min(3, len(pairs))
    rows = math.ceil(len(pairs) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.8 * rows), squeeze=False)
    bins = 24
    design = np.array([h["coded"] for h in rec.heaps if h["stage"].endswith("_emulator")]).reshape(-1, k)
    for ax, (a, b) in zip(axes.ravel(), pairs):
        if a == b:                                 # one factor: implausibility along it
            order = np.argsort(reg.z[:, 0])
            ax.plot(reg.z[order, 0], reg.i[order], ".", ms=2)
            ax.axhline(reg.cutoff, color="k", lw=0.8)
            ax.set_xlabel(f"{names[0]} (coded)")
            ax.set_ylabel("implausibility")
            continue
        ia = np.clip(((reg.z[:, a] + 1) / 2 * bins).astype(int), 0, bins - 1)
        ib = np.clip(((reg.z[:, b] + 1) / 2 * bins).astype(int), 0, bins - 1)
        grid = np.full((bins, bins), np.nan)
        for x, y, v in zip(ia, ib, reg.i):
            grid[y, x] = v if np.isnan(grid[y, x]) else min(grid[y, x], v)
        im = ax.imshow(grid, origin="lower", extent=(-1, 1, -1, 1), cmap="viridis_r", aspect="auto",
                       vmin=0.0, vmax=2 * reg.cutoff)
        ax.contour(np.linspace(-1, 1, bins), np.linspace(-1, 1, bins), grid, levels=[reg.cutoff], colors="w")
        if len(design):
            ax.plot(design[:, a], design[:, b], "k.", ms=3, label="heaps")
        if rec.chosen_coded:
            ax.plot(rec.chosen_coded[a], rec.chosen_coded[b], "r*", ms=10, label="verified point")
        ax.set_xlabel(f"{names[a]} (coded)")
        ax.set_ylabel(f"{names[b]} (coded)")
        fig.colorbar(im, ax=ax, label="least implausibility")
    for ax in axes.ravel()[len(pairs):]:
        ax.axis("off")
    fig.suptitle(f"non-implausible region (white line: I = {reg.cutoff:g})")
    _save(fig, out / "region.png")
    return out / "region.png"


def _heaps_figure(rec: EmulatorRecord, out: Path) -> Path | None:
    plt = _pyplot()
    tg = rec.targets
    fig, axes = plt.subplots(1, len(tg), figsize=(4.5 * len(tg), 3.5), squeeze=False)
    for ax, t in zip(axes[0], tg):
        r = t["response"]
        pts = [(i, h["responses"].get(r), h["stage"].endswith("_verify_chosen")) for i, h in enumerate(rec.heaps)
               if h["responses"].get(r) is not None]
        if not pts:
            continue
        i, v, ver = (np.array(x) for x in zip(*pts))
        ax.plot(i[~ver], v[~ver], "k.", label="design heaps")
        ax.plot(i[ver], v[ver], "r^", label="verification heaps")
        ax.axhspan(t["value"] - t["sd"], t["value"] + t["sd"], color="C2", alpha=0.3, label="target +- sd")
        ax.axhline(t["value"], color="C2")
        ax.set_xlabel("heap (run order)")
        ax.set_ylabel(r)
    axes[0][0].legend(fontsize=7)
    _save(fig, out / "heaps.png")
    return out / "heaps.png"


def _emulator_figure(rec: EmulatorRecord, out: Path) -> Path | None:
    """Each target's held-out heaps (leave one packing out) against the emulator's prediction."""
    checks = {r: e.get("check") or {} for r, e in rec.emulators.items()}
    checks = {r: c for r, c in checks.items() if c.get("observed")}
    if not checks:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(checks), figsize=(4.2 * len(checks), 3.8), squeeze=False)
    for ax, (r, c) in zip(axes[0], checks.items()):
        obs, pred = np.asarray(c["observed"]), np.asarray(c["predicted"])
        ax.plot(pred, obs, "k.")
        lim = [min(obs.min(), pred.min()), max(obs.max(), pred.max())]
        ax.plot(lim, lim, "C0-", lw=0.8)
        ax.set_xlabel(f"{r}, predicted without its packing")
        ax.set_ylabel(f"{r}, heap")
        ax.set_title(f"RMSE {c['rmse']:.3g}, {100 * c['coverage']:.0f} % in 95 % interval", fontsize=9)
    _save(fig, out / "emulator.png")
    return out / "emulator.png"


def write_report(rec: EmulatorRecord, root: Path) -> Path:
    """``report.md`` and the figures in ``root`` (``report/``); the report's path."""
    root = Path(root)
    out = root / "report"
    out.mkdir(parents=True, exist_ok=True)
    figs = [p for p in (_region_figure(rec, out), _heaps_figure(rec, out), _emulator_figure(rec, out))
            if p is not None]
    lines = [f"# Calibration (emulator): {rec.scenario['name']}", "", f"**{rec.status}**: {rec.message}", "",
             "## Targets", "", "| response | value | sd | n | from |", "|---|---|---|---|---|"]
    lines += [f"| {t['response']} | {t['value']:.4g} | {t['sd']:.3g} | {t['n']} | {t['source']} |" for t in rec.targets]
    lines += ["", f"Model discrepancy sd: {rec.settings.get('emulator_discrepancy_percent', 5.0)} % of each target; "
              f"cutoff I < {rec.settings.get('emulator_cutoff', 3.0)}.", "", "## Waves", "",
              "| wave | runs | heaps | region (fraction of the box) | closest I |", "|---|---|---|---|---|"]
    for w in rec.waves:
        lines.append(f"| {w['wave']} | {w['runs']} | {w['heaps_total']} | {100 * w['region']['fraction']:.1f} % | "
                     f"{w['region']['closest']['implausibility']:.3g} |")
    lines += ["", "## Emulators (last wave) and their leave-one-packing-out check", ""]
    lines += [f"- {line}" for line in (rec.waves[-1]["emulators"].values() if rec.waves else [])]
    if rec.region.get("ranges"):
        lines += ["", "## Region and answer", "", "| factor | region low | region high | verified point |",
                  "|---|---|---|---|"]
        lines += [f"| {f} | {a:.4g} | {b:.4g} | {rec.chosen.get(f, float('nan')):.4g} |"
                  for f, (a, b) in rec.region["ranges"].items()]
        lines += ["", f"Verified point: {rec.chosen_rule}.", "",
                  "| response | predicted | 95 % interval | verification mean | verdict |", "|---|---|---|---|---|"]
        per = rec.verification.get("chosen", {}).get("per_response", {})
        for r, p in rec.predicted.items():
            v = per.get(r, {})
            lines.append(f"| {r} | {p['mean']:.4g} | {p['interval'][0]:.4g} .. {p['interval'][1]:.4g} | "
                         f"{v.get('mean', float('nan')):.4g} | {v.get('verdict', 'n/a')} |")
    lines += ["", "## Figures", ""] + [f"![{p.stem}](report/{p.name})" for p in figs]
    lines += ["", "## Decisions", ""] + [f"- {m}" for m in rec.messages]
    path = root / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
