"""Contact coefficients: restitution, friction and rolling friction of a pair of materials.

The repose and the bend test, and the repose test's shared-packing recipe, declare some of
them as parameters (``friction_ss``, ``pack_rolling_sw``, ...).  Their allowed ranges and
the words that describe them are stated here once, so the tests cannot drift apart; a
parameter reads ``contact("friction", "ss", 0.7, "x2 static {}")``.
"""
from __future__ import annotations

from typing import Any

from ..fields import spec

__all__ = ["COEFFICIENTS", "PAIRS", "NAMES", "contact"]

#: coefficient -> (lowest allowed value, highest allowed value, its words in a parameter's doc)
COEFFICIENTS = {
    "restitution": (0.05, 0.95, "restitution"),
    "friction": (0.0, 2.0, "friction"),
    "rolling": (0.0, 1.0, "rolling friction"),
}
#: material pair -> its words (the stems against each other, against the steel of the tools)
PAIRS = {"ss": "stem-stem", "sw": "stem-steel"}
#: every coefficient of every pair, as parameter names: restitution_ss, friction_ss, ... rolling_sw
NAMES = tuple(f"{c}_{pair}" for pair in PAIRS for c in COEFFICIENTS)


def contact(coefficient: str, pair: str, default: float, doc: str = "{}") -> Any:
    """The field spec of one contact coefficient of one material pair.

    Parameters
    ----------
    coefficient : {"restitution", "friction", "rolling"}
        Which coefficient; it sets the allowed range (:data:`COEFFICIENTS`).
    pair : {"ss", "sw"}
        Which pair of materials (:data:`PAIRS`).
    default : float
        The test's default value.
    doc : str
        The parameter's doc; ``{}`` in it stands for the coefficient's and the pair's words
        (``"x5 static {}"`` -> ``"x5 static friction stem-steel"``).
    """
    lo, hi, words = COEFFICIENTS[coefficient]
    return spec(lo, hi, default=default, doc=doc.format(f"{words} {PAIRS[pair]}"))
