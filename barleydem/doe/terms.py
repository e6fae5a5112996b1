"""Polynomial model terms on coded factors: names, design matrices, natural-unit expansion.

Terms are named after the factors: a main effect ``A``, a two-factor interaction ``A*B``
(factors in the order given) and a square ``A^2`` (Design-Expert order: mains,
interactions, squares).  Pure functions of numpy; imports only :mod:`barleydem.box`.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from barleydem.box import Box

__all__ = ["model_terms", "term_matrix", "natural_coefficients", "is_parent"]


def _term_catalogue(factors: Sequence[str]) -> dict[str, tuple[int, ...]]:
    """All main / interaction / square term names -> exponent tuples."""
    k = len(factors)
    cat: dict[str, tuple[int, ...]] = {}
    for i, a in enumerate(factors):
        cat[a] = tuple(1 if m == i else 0 for m in range(k))
    for i in range(k):
        for j in range(i + 1, k):
            cat[f"{factors[i]}*{factors[j]}"] = tuple(
                1 if m in (i, j) else 0 for m in range(k))
    for i, a in enumerate(factors):
        cat[f"{a}^2"] = tuple(2 if m == i else 0 for m in range(k))
    return cat


def model_terms(factors: Sequence[str], model: str = "quadratic") -> list[str]:
    """Term names of a standard model, in Design-Expert order.

    Parameters
    ----------
    factors : sequence of str
        Factor names.
    model : {"linear", "interaction", "quadratic"}
        ``linear``: main effects; ``interaction``: plus all two-factor
        interactions; ``quadratic``: plus all squares.

    Returns
    -------
    list of str
        Mains, then interactions ``A*B`` (i < j), then squares ``A^2``.
    """
    factors = list(factors)
    k = len(factors)
    mains = list(factors)
    inter = [f"{factors[i]}*{factors[j]}" for i in range(k) for j in range(i + 1, k)]
    squares = [f"{a}^2" for a in factors]
    if model == "linear":
        return mains
    if model == "interaction":
        return mains + inter
    if model == "quadratic":
        return mains + inter + squares
    raise ValueError(f"unknown model {model!r}; use linear, interaction or quadratic")


def term_matrix(coded: np.ndarray, factors: Sequence[str], terms: Sequence[str]) -> np.ndarray:
    """Design matrix ``[1, term_1, ..., term_p]`` evaluated at coded points.

    Parameters
    ----------
    coded : ndarray, shape (n, k)
        Coded factor values.
    factors : sequence of str
        Factor names (columns of ``coded``).
    terms : sequence of str
        Term names (see :func:`model_terms`).

    Returns
    -------
    ndarray, shape (n, p + 1)
    """
    z = np.atleast_2d(np.asarray(coded, dtype=float))
    cat = _term_catalogue(factors)
    cols = [np.ones(z.shape[0])]
    for t in terms:
        if t not in cat:
            raise ValueError(f"unknown term {t!r} for factors {list(factors)}")
        cols.append(np.prod(z ** np.asarray(cat[t]), axis=1))
    return np.column_stack(cols)



def natural_coefficients(coef_coded: Mapping[str, float], factors: Sequence[str],
                         low, high) -> dict:
    """Expand a coded polynomial into natural units (exact algebra).

    Each coded variable is ``z = (x - c) / h`` with ``c = (low + high) / 2``
    and ``h = (high - low) / 2``; every term is multiplied out and like
    monomials are collected.

    Parameters
    ----------
    coef_coded : mapping
        ``{"Intercept": b0, term: b}`` with terms named as in
        :func:`model_terms`.
    factors : sequence of str
        Factor names.
    low, high : array_like
        Natural values at coded -1 / +1.

    Returns
    -------
    dict
        ``{"Intercept": a0, term: a}`` over the hierarchical closure of the
        coded terms, in Design-Expert order.
    """
    factors = list(factors)
    k = len(factors)
    box = Box(tuple(factors), low, high)
    c, h = box.centre, box.half
    cat = _term_catalogue(factors)
    poly: dict[tuple[int, ...], float] = {}
    zero = (0,) * k
    for name, b in coef_coded.items():
        expo = zero if name == "Intercept" else cat[name]
        term = {zero: float(b)}
        for i, e in enumerate(expo):
            for _ in range(e):  # multiply by (x_i / h_i - c_i / h_i)
                new: dict[tuple[int, ...], float] = {}
                unit = tuple(1 if m == i else 0 for m in range(k))
                for mono, v in term.items():
                    up = tuple(a + u for a, u in zip(mono, unit))
                    new[up] = new.get(up, 0.0) + v / h[i]
                    new[mono] = new.get(mono, 0.0) - v * c[i] / h[i]
                term = new
        for mono, v in term.items():
            poly[mono] = poly.get(mono, 0.0) + v
    out = {"Intercept": poly.get(zero, 0.0)}
    for name in model_terms(factors, "quadratic"):
        if cat[name] in poly:
            out[name] = poly[cat[name]]
    return out



def is_parent(main: str, term: str, factors: Sequence[str]) -> bool:
    """Whether main effect ``main`` is contained in the (different) term ``term``."""
    cat = _term_catalogue(factors)
    if main == term or sum(cat[main]) != 1:
        return False
    i = cat[main].index(1)
    return cat[term][i] > 0

