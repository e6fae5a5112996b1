"""Candidate unmodelled effects: named switches, each with one magnitude, on a scenario.

An effect is something the baseline model leaves out (or fixes at an assumed value) that a
physical test may contain.  Each maps onto one existing scenario parameter, so switching it
on is an ordinary, validated, content-addressed run:

flexible (bend, LAMMPS BPM)
    ``tool_friction``
        friction coefficient of the two supports and the indenter against the stem
        (``friction_sw``: the ``mu_sw`` of the three ``fix wall/gran/region`` tools); the
        baseline is the scenario's own ``friction_sw``, the value the model assumes.
    ``initial_bow``
        mid-span bow of the unloaded stem over the supports, mm, negative = sagging
        (``initial_bow_mm``: the stem's centre line is bent onto an arc by
        :func:`barleydem.stem.bow_positions`; |bow| <= span/4); baseline 0 (straight).
    ``solid_core``
        0/1: a pith of bonded spheres on the axis of the hollow section (``section =
        "solid"``: a chain of spheres at every ring position, bonded to each other and to
        the ring, :func:`barleydem.stem.make_stem`); baseline 0 (``hollow``).  Binary: its
        magnitude is not fitted, only switched.

rigid (repose, LIGGGHTS) -- diagnosed by :mod:`barleydem.diagnosis.rigid` (means over seeds)
    ``cohesion``  stem-stem cohesion energy density, J/m3 (``cohesion_ss_J_m3``,
                  LIGGGHTS ``cohesion sjkr``); baseline 0.
    ``curvature`` the stems' curvature 1/R, 1/m: 0 = straight, larger = more curved (carried
                  by ``curvature_radius_mm = 1000 / curvature``, 0 for straight; below
                  0.01 1/m, a radius over 100 m, a 40 mm stem is straight); baseline 0.  A
                  stem bent either way is the same stem, so its fingerprint is even in the
                  curvature: one probe fits ``b k^2`` (``even``), not a line through 0.
    ``length_spread`` relative spread of the stem lengths within each length class
                  (``length_spread``: lengths uniform on L (1 +- s), as three sub-lengths of
                  equal counts, :meth:`barleydem.virtual.repose.ReposeParams.sub_lengths_mm`);
                  baseline 0 (every stem of a class has its class length).  Probe 0.24: the
                  largest spread whose longest 40 mm stem (46.4 mm) still fits across the
                  study's 50 mm tube for random-orientation filling.
    ``rolling_arm`` 0/1 (named only, like the next): the rolling torque's lever arm, 0 = LIGGGHTS' contact radius
                  (``rolling_arm = "contact_radius"``), 1 = the study's code, the distance to
                  the stem's centre of mass (``"centre_of_mass"``, :func:`barleydem.virtual.repose.rolling_scales`);
                  baseline 0.  Binary.
    ``shear_modulus`` the stems' shear modulus, Pa (``shear_modulus_Pa``): a numerical choice
                  (a softer stem allows a longer time step), not a physical effect, so it is a
                  candidate only when named; its one probe is the study's 3.87e6 Pa, for a
                  model softened below it.

The last two are the modelling choices of the rigid fidelity variants
(``benchmarks/repose_variants.py``): with the study's own simulated tables as the "physical"
data, the diagnosis asks which of them explains the model-to-model gap.

``probe`` holds the magnitudes at which the diagnosis measures an effect's fingerprint
(two, one either side or both on one side of the baseline, so a quadratic in the magnitude
can be fitted; one for a binary effect).  They are design choices, sized from the
measured responses in the module's issue (tool friction 0.1 / 0.9 moves the bend peak
-12 / +10 %, a 1 / 3 mm sag -4 / -16 %, the solid section x1.6).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from barleydem.scenario import ScenarioError, did_you_mean


@dataclass(frozen=True)
class Effect:
    """One candidate effect.

    Attributes
    ----------
    name : str
        The effect's public name (``tool_friction`` ...).
    test : str
        Virtual test it belongs to (``bend`` | ``repose``).
    param : str
        Scenario parameter that carries its magnitude.
    kind : {"continuous", "binary"}
    unit, doc : str
    lo, hi : float
        Allowed magnitudes (the parameter's own range may be wider).
    off : float or None
        Magnitude of the baseline model; None = the scenario's own value of ``param``.
    probe : tuple of float
        Magnitudes of the fingerprint runs.
    even : bool
        The effect's fingerprint is even in the magnitude about its baseline (one probe then
        fits a parabola through the baseline, not a line).
    default : bool
        A candidate when none are named (False: a numerical choice, a candidate only by name).
    """

    name: str
    test: str
    param: str
    kind: str
    unit: str
    doc: str
    lo: float
    hi: float
    off: float | None = None
    probe: tuple[float, ...] = field(default=())
    even: bool = False
    default: bool = True

    def baseline(self, sc) -> float:
        """The magnitude the baseline model assumes (the effect switched off)."""
        if self.off is not None:
            return float(self.off)
        return float(getattr(sc.params, self.param))

    def param_value(self, value: float) -> Any:
        """The scenario parameter value for magnitude ``value``."""
        if self.name == "solid_core":
            return "solid" if value >= 0.5 else "hollow"
        if self.name == "rolling_arm":
            return "centre_of_mass" if value >= 0.5 else "contact_radius"
        if self.name == "curvature":
            # 1/R in 1/m -> the scenario's arc radius in mm (0: straight)
            return 0.0 if value < CURVATURE_STRAIGHT else 1000.0 / float(value)
        return float(value)

    def check(self, value: float, source: str = "--effect") -> float:
        """Validate a magnitude; ScenarioError naming the effect and the allowed range."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ScenarioError(source, self.name, f"expected a number, got {value!r}") from None
        if self.kind == "binary" and v not in (0.0, 1.0):
            raise ScenarioError(source, self.name, f"{value!r} is not allowed: expected 0 or 1")
        if not (self.lo <= v <= self.hi):
            raise ScenarioError(source, self.name, f"{v!r} is out of range: allowed is [{self.lo:g}, {self.hi:g}]"
                                f"{' ' + self.unit if self.unit else ''}")
        return v

    def apply(self, sc, value: float, source: str = "--effect"):
        """The scenario with this effect at magnitude ``value`` (validated by the scenario too)."""
        v = self.check(value, source)
        return sc.with_params({self.param: self.param_value(v)}, source=f"{source} {self.name}")


#: a curvature below this (1/m; a radius over 100 m) is a straight stem (the radius parameter's range ends there)
CURVATURE_STRAIGHT = 0.01

EFFECTS: dict[str, Effect] = {e.name: e for e in (
    Effect("tool_friction", "bend", "friction_sw", "continuous", "",
           "friction coefficient of supports and indenter against the stem", 0.0, 2.0, None, (0.2, 1.0)),
    Effect("initial_bow", "bend", "initial_bow_mm", "continuous", "mm",
           "mid-span bow of the unloaded stem (negative = sagging)", -10.0, 10.0, 0.0, (-2.0, 2.0)),
    Effect("solid_core", "bend", "section", "binary", "",
           "pith of bonded spheres filling the hollow section (0/1)", 0.0, 1.0, 0.0, (1.0,)),
    Effect("cohesion", "repose", "cohesion_ss_J_m3", "continuous", "J/m3",
           "stem-stem cohesion energy density (LIGGGHTS cohesion sjkr)", 0.0, 1.0e7, 0.0, (1.0e5,)),
    Effect("curvature", "repose", "curvature_radius_mm", "continuous", "1/m",
           "stem curvature 1/R (0 = straight; 25 1/m is an arc of 40 mm radius)", 0.0, 50.0, 0.0, (25.0,),
           even=True),
    Effect("length_spread", "repose", "length_spread", "continuous", "",
           "relative spread of stem lengths within each class (uniform on L (1 +- s))", 0.0, 0.5, 0.0, (0.24,)),
    Effect("rolling_arm", "repose", "rolling_arm", "binary", "",
           "rolling torque about the stem's centre of mass, as the study's code (0/1)", 0.0, 1.0, 0.0, (1.0,),
           default=False),
    Effect("shear_modulus", "repose", "shear_modulus_Pa", "continuous", "Pa",
           "stem shear modulus (a numerical choice: softer stems allow a longer time step)", 1.0e5, 1.0e8, None,
           (3.87e6,), default=False),
)}

#: effects named by the brief that are not built (a request gets a clear answer); none at present
LATER: dict[str, str] = {}


def for_test(test: str) -> dict[str, Effect]:
    """The registered effects of virtual test ``test``, by name."""
    return {k: e for k, e in EFFECTS.items() if e.test == test}


def candidates(test: str, names=None, source: str = "--candidates") -> list[Effect]:
    """The named candidate effects of ``test`` (default: its physical ones, ``default``), validated."""
    if not names:
        names = [n for n, e in for_test(test).items() if e.default]
    return [get(n, test, source) for n in names]


def get(name: str, test: str, source: str = "--effect") -> Effect:
    """The effect ``name`` of ``test``; ScenarioError listing the known ones otherwise."""
    known = for_test(test)
    if name in known:
        return known[name]
    if name in LATER:
        raise ScenarioError(source, name, f"not available yet: {LATER[name]}")
    raise ScenarioError(source, name, f"unknown effect for the {test} test; known: {', '.join(sorted(known))}"
                                      f"{did_you_mean(name, [*known, *LATER])}")


def parse_assignments(items, test: str, source: str = "--effect") -> dict[str, float]:
    """``NAME=VALUE`` strings -> {effect name: validated magnitude}."""
    out: dict[str, float] = {}
    for item in items:
        if "=" not in item:
            raise ScenarioError(source, item, "expected NAME=VALUE")
        name, raw = (s.strip() for s in item.split("=", 1))
        out[name] = get(name, test, source).check(raw, source)
    return out
