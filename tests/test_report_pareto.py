"""The Pareto chart of the screening: parameter names on the bars, units, and its named limits."""
from __future__ import annotations

import types

import numpy as np
import pytest

from barleydem.calibration import report
from barleydem.calibration.record import Screening
from barleydem.doe import design, surface

PARAMS = {"x2": "friction_ss", "x3": "rolling_ss", "x5": "restitution_ss", "x6": "cohesion", "x7": "density"}


def _record(alpha=0.05):
    rng = np.random.default_rng(4)
    names = list(PARAMS)
    coded = np.vstack([design.plackett_burman(len(names), 12)] * 2)     # two seeds a point
    y = 30 + 1.5 * coded[:, 0] - 0.6 * coded[:, 1] + 0.25 * coded[:, 2] + rng.normal(0, 0.5, len(coded))
    fit = surface.fit_coded(coded, y, names, model="linear", response="angle_image_deg")
    p = {f: float(fit.result.pvalues[1 + j]) for j, f in enumerate(names)}
    pb = Screening("01_pb", "PB 12 x 2", dict(fit.effects), p, fit.pure_error_sd, "pure error", 0.9, alpha,
                   [f for f in names if p[f] < alpha / len(names)], len(y), fit)
    return types.SimpleNamespace(screening=pb, factors={f: {"param": q} for f, q in PARAMS.items()},
                                 target={"response": "angle_image_deg"}, scenario={"test": "repose"})


def test_the_t_and_bonferroni_limits_are_where_the_fits_p_crosses_alpha():
    rec = _record()
    pb = rec.screening
    (thr, lab0, _), (t_lim, lab1, _), (bonf, lab2, _) = report._pareto_limits(pb, list(pb.effects), "deg")
    assert thr == 0.9 and "power 0.8" in lab0 and lab0.endswith("deg")
    assert lab1.startswith("t limit (alpha 0.05") and lab2.startswith("Bonferroni limit (5 effects)")
    assert t_lim < bonf
    for f, e in pb.effects.items():   # a bar crosses a limit exactly when its p is below that level
        assert (abs(e) > t_lim) == (pb.p[f] < 0.05), f
        assert (abs(e) > bonf) == (pb.p[f] < 0.05 / 5), f
    assert any(abs(e) > t_lim for e in pb.effects.values()) and any(abs(e) < t_lim for e in pb.effects.values())


def test_the_bars_name_their_parameters_and_the_axis_its_unit(tmp_path, monkeypatch):
    figs = []
    monkeypatch.setattr(report, "_save", lambda fig, path: figs.append(fig) or path)
    assert report.pareto_chart(_record(), tmp_path / "pareto.png") == tmp_path / "pareto.png"
    ax = figs[0].axes[0]
    labels = {t.get_text() for t in ax.get_yticklabels()}
    assert labels == {f"{f} {q}" for f, q in PARAMS.items()}
    assert "(deg)" in ax.get_xlabel() and "pure-error sd" in ax.get_xlabel()
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(s.startswith("t limit") for s in legend) and any(s.startswith("Bonferroni limit") for s in legend)
    import matplotlib.pyplot as plt

    plt.close(figs[0])


def test_without_a_fit_only_the_power_line_is_drawn():
    pb = _record().screening
    pb.fit = None
    assert [lab.split(":")[0] for _, lab, _ in report._pareto_limits(pb, list(pb.effects), "")] == \
        ["effect found with power 0.8"]
