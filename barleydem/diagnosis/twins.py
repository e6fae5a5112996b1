"""Blind twins of the flexible diagnosis: truths drawn over the box, noisy curves, and the score.

A twin is physical-format data (:mod:`barleydem.diagnosis.physical`) made from a truth the diagnosis
never sees: the calibrated factors drawn log-uniformly over the inner part of the scenario's
box, and one of

``null``            no effect;
``single``          one candidate (tool friction or the bow), either sign, its magnitude drawn
                    away from the probes and from the baseline (:data:`MAGNITUDES`);
``double``          the bow and tool friction at once;
``unlisted``        an effect the registry does not have (:data:`barleydem.diagnosis.standin.UNLISTED`);
``withheld``        a bow, diagnosed with ``--candidates tool_friction,solid_core`` (the effect is
                    real but not in the list).

Each replicate is its own specimen (the factors times ``exp(specimen_cv N(0, 1))``) and its
own curve, whose observables carry measurement noise of CV ``noise_cv`` with correlation
``rho`` between the observables of one curve (one shared and one own normal draw per
observable).  :func:`classify` and :func:`score` read the truth only after the verdict.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .standin import CURVE_OBSERVABLES, UNLISTED

#: magnitudes a twin draws (uniform on these intervals, either sign where the effect has one), and
#: the probes and baseline they stay away from
MAGNITUDES = {"initial_bow_mm": {"abs": (0.8, 4.5), "sign": True, "avoid": (-2.0, 2.0), "off": 0.0},
              "friction_sw": {"abs": (0.2, 0.45), "sign": True, "avoid": (0.2, 1.0), "off": 0.6}}
#: the smallest distance of a drawn magnitude from a probe or the baseline (units of the magnitude)
AWAY = {"initial_bow_mm": 0.3, "friction_sw": 0.05}
EFFECT_NAMES = {"initial_bow_mm": "initial_bow", "friction_sw": "tool_friction"}
UNLISTED_RANGE = (0.15, 0.5)
KINDS = ("null", "single", "double", "unlisted", "withheld")


def draw_magnitude(rng: np.random.Generator, param: str) -> float:
    """A magnitude of ``param`` (:data:`MAGNITUDES`), away from its probes and its baseline."""
    spec = MAGNITUDES[param]
    while True:
        a = float(rng.uniform(*spec["abs"]))
        v = spec["off"] + (a if not spec["sign"] or rng.random() < 0.5 else -a)
        away = all(abs(v - q) >= AWAY[param] for q in spec["avoid"])
        if away and (param != "friction_sw" or v > 0.0):  # a friction coefficient is positive
            return round(v, 4)


def draw_truth(rng: np.random.Generator, kind: str, box: Mapping[str, tuple[float, float]],
               inner: float = 0.7) -> dict[str, Any]:
    """A twin's truth: factors log-uniform over the inner ``inner`` of each log-range of ``box``, and an effect."""
    factors = {}
    for p, (lo, hi) in box.items():
        a, b = math.log(lo), math.log(hi)
        c, h = 0.5 * (a + b), 0.5 * inner * (b - a)
        factors[p] = float(math.exp(rng.uniform(c - h, c + h)))
    truth: dict[str, Any] = {"kind": kind, "factors": factors, "set": {}, "unlisted": None, "candidates": None}
    if kind == "single":
        p = "initial_bow_mm" if rng.random() < 0.5 else "friction_sw"
        truth["set"] = {p: draw_magnitude(rng, p)}
    elif kind == "double":
        truth["set"] = {p: draw_magnitude(rng, p) for p in ("initial_bow_mm", "friction_sw")}
    elif kind == "unlisted":
        truth["unlisted"] = {"name": "shear_loss", "c": round(float(rng.uniform(*UNLISTED_RANGE)), 4)}
    elif kind == "withheld":
        truth["set"] = {"initial_bow_mm": draw_magnitude(rng, "initial_bow_mm")}
        truth["candidates"] = ["tool_friction", "solid_core"]
    elif kind != "null":
        raise ValueError(f"unknown twin kind {kind!r}; known: {', '.join(KINDS)}")
    return truth


def curves(truth: Mapping[str, Any], sc, fn, conds: Sequence[Mapping[str, float]], replicates: int,
           noise_cv: float, rho: float, specimen_cv: float, rng: np.random.Generator) -> list[tuple]:
    """Rows ``(condition, observable, replicate, value)`` of the twin, from the stand-in ``fn``.

    Every replicate at every condition is its own specimen and curve (see the module docstring).
    """
    base = sc.with_params({**truth["factors"], **truth["set"]}, source="twin truth")
    rows = []
    for cond in conds:
        for k in range(1, replicates + 1):
            spec = {p: v * math.exp(specimen_cv * rng.standard_normal()) for p, v in truth["factors"].items()}
            obs = fn(base.with_params({**spec, **cond}, source="twin specimen").params)
            if truth.get("unlisted"):
                u = truth["unlisted"]
                obs = UNLISTED[u["name"]](obs, float(cond.get("span_mm", sc.params.span_mm)), u["c"])
            shared = rng.standard_normal()
            for name in CURVE_OBSERVABLES:
                e = math.sqrt(rho) * shared + math.sqrt(1.0 - rho) * rng.standard_normal()
                rows.append((dict(cond), name, k, obs[name] * math.exp(noise_cv * e)))
    return rows


def classify(rec: Mapping[str, Any]) -> str:
    """A verdict's class for the confusion table: ``no gap``, ``none``, ``E`` or ``A or B``."""
    kind = rec.get("verdict_kind")
    if kind == "no_gap":
        return "no gap"
    if kind == "none":
        return "none"
    if kind == "ambiguous":
        return "A or B"
    if kind == "effect":
        return rec["verdict_effects"][0]
    return "?"


def truth_class(truth: Mapping[str, Any]) -> str:
    """A truth's class: ``null``, the effect's name, ``double``, ``unlisted`` or ``withheld``."""
    if truth["kind"] == "single":
        return EFFECT_NAMES[next(iter(truth["set"]))]
    return truth["kind"]


def score(truth: Mapping[str, Any], rec: Mapping[str, Any]) -> dict[str, Any]:
    """One twin's score: its classes, whether a named cause is false, the magnitude's error and coverage."""
    t, v = truth_class(truth), classify(rec)
    out: dict[str, Any] = {"truth": t, "verdict": v, "false_cause": False, "named": v not in ("no gap", "none"),
                           "mag_rel_err": None, "covered": None, "contains_truth": None}
    named = list(rec.get("verdict_effects") or [])
    true_names = {EFFECT_NAMES[p] for p in truth["set"]}
    if t in ("null", "unlisted", "withheld"):
        out["false_cause"] = v not in ("no gap", "none", "A or B")
    elif t == "double":
        out["false_cause"] = v not in ("no gap", "none", "A or B") and v not in true_names
    else:
        out["false_cause"] = v not in ("no gap", "none", "A or B", t)
        if v == "A or B":
            out["contains_truth"] = t in named
    if v in true_names and len(true_names) == 1:
        p = next(iter(truth["set"]))
        m_true, m = float(truth["set"][p]), rec.get("fitted_value")
        off = MAGNITUDES[p]["off"]
        if m is not None:
            out["mag_rel_err"] = float((m - m_true) / (m_true - off))
            iv = rec.get("fitted_interval")
            out["covered"] = bool(iv and iv[0] <= m_true <= iv[1])
    return out


def confusion(scores: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[str], dict[tuple[str, str], int]]:
    """Rows (truth classes), columns (verdict classes) and counts."""
    cols = ["no gap", "none", "tool_friction", "initial_bow", "solid_core", "A or B"]
    rows = [r for r in ("null", "tool_friction", "initial_bow", "double", "unlisted", "withheld")
            if any(s["truth"] == r for s in scores)]
    counts: dict[tuple[str, str], int] = {}
    for s in scores:
        counts[(s["truth"], s["verdict"])] = counts.get((s["truth"], s["verdict"]), 0) + 1
    return rows, cols, counts
