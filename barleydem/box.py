"""The factor box: names and the natural values at coded -1 / +1, and the coding between them.

One description of the parameter space, passed to every design, fit, optimiser and
report (as SALib passes one ``problem``): coded ``z`` and natural ``x`` are related by
``x = centre + z * half`` with ``centre = (low + high) / 2`` and ``half = (high - low) / 2``.
Imports nothing of barleydem.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

__all__ = ["Box"]


@dataclass(frozen=True, eq=False)
class Box:
    """Names and natural bounds of ``k`` factors (coded -1 at ``low``, +1 at ``high``).

    Parameters
    ----------
    names : sequence of str
    low, high : sequence of float
        Natural values at coded -1 / +1 (``low != high`` for every factor).
    """

    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray

    def __post_init__(self) -> None:
        low = np.array(self.low, dtype=float).reshape(-1)
        high = np.array(self.high, dtype=float).reshape(-1)
        names = tuple(str(n) for n in self.names)
        if not (len(names) == low.size == high.size):
            raise ValueError(f"box: {len(names)} names for {low.size} lows and {high.size} highs")
        if np.any(high == low):
            raise ValueError("each factor needs low != high for coding")
        low.setflags(write=False)
        high.setflags(write=False)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @classmethod
    def from_factors(cls, factors: Iterable) -> "Box":
        """The box of scenario factors (objects with ``id``, ``low``, ``high``)."""
        fs = list(factors)
        return cls(tuple(f.id for f in fs), [f.low for f in fs], [f.high for f in fs])

    @classmethod
    def unit(cls, names: Sequence[str]) -> "Box":
        """The box in which natural = coded (-1 .. +1 per factor)."""
        k = len(names)
        return cls(tuple(names), -np.ones(k), np.ones(k))

    @property
    def k(self) -> int:
        """Number of factors."""
        return len(self.names)

    @property
    def centre(self) -> np.ndarray:
        """Natural values at coded 0."""
        return (self.low + self.high) / 2.0

    @property
    def half(self) -> np.ndarray:
        """Half ranges (natural units per coded unit)."""
        return (self.high - self.low) / 2.0

    def to_natural(self, coded) -> np.ndarray:
        """Coded values (last axis over factors) -> natural values."""
        return self.centre + np.asarray(coded, dtype=float) * self.half

    def to_coded(self, natural) -> np.ndarray:
        """Natural values (last axis over factors) -> coded values."""
        return (np.asarray(natural, dtype=float) - self.centre) / self.half

    def point(self, coded) -> dict[str, float]:
        """``{name: natural value}`` of one coded point."""
        return {n: float(v) for n, v in zip(self.names, self.to_natural(coded))}

    def subset(self, names: Sequence[str]) -> "Box":
        """The box of some of the factors, in the order given."""
        idx = [self.names.index(n) for n in names]
        return Box(tuple(names), self.low[idx], self.high[idx])

    def moved(self, low, high) -> "Box":
        """The same factors with new natural bounds."""
        return Box(self.names, low, high)

    def bounds(self) -> dict[str, list[float]]:
        """``{name: [low, high]}`` (JSON-ready)."""
        return {n: [float(a), float(b)] for n, a, b in zip(self.names, self.low, self.high)}

    def __repr__(self) -> str:
        return "Box(" + ", ".join(f"{n}={a:g}..{b:g}" for n, a, b in zip(self.names, self.low, self.high)) + ")"
