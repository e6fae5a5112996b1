"""Seed replicates of designed experiments: stacking them one row per seed, and their scatter."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import pandas as pd

__all__ = ["replicates_to_long", "seed_scatter"]


def replicates_to_long(design: pd.DataFrame, responses, response: str = "y",
                       seed_col: str = "seed") -> pd.DataFrame:
    """Stack per-point seed replicates into one row per seed.

    Parameters
    ----------
    design : pandas.DataFrame
        One row per design point (factor columns, natural or coded).
    responses : array_like, shape (n_points, n_seeds) or list of sequences
        Replicate responses per design point (ragged lists allowed).
    response : str
        Name of the response column to create.
    seed_col : str
        Name of the replicate-index column to create.

    Returns
    -------
    pandas.DataFrame
        The design rows repeated once per replicate, with ``seed_col`` and
        ``response``; fitting it gives pure error from the seeds.
    """
    rows = []
    if len(responses) != len(design):
        raise ValueError(f"{len(responses)} replicate lists for {len(design)} design points")
    for (_, point), reps in zip(design.iterrows(), responses):
        for s, v in enumerate(np.atleast_1d(np.asarray(reps, dtype=float))):
            rows.append({**point.to_dict(), seed_col: s, response: float(v)})
    return pd.DataFrame(rows)


def seed_scatter(data: pd.DataFrame, response: str, factors: Sequence[str]) -> tuple[pd.DataFrame, float]:
    """Per-point replicate mean / sd and the pooled seed-to-seed sd.

    Parameters
    ----------
    data : pandas.DataFrame
        Long table (one row per seed).
    response : str
        Response column.
    factors : sequence of str
        Factor columns defining a design point.

    Returns
    -------
    table : pandas.DataFrame
        Columns: the factors, ``n``, ``mean``, ``sd`` (ddof=1).
    pooled_sd : float
        ``sqrt(sum((n_i - 1) s_i^2) / sum(n_i - 1))``; NaN without replicates.
    """
    g = data.groupby(list(factors), sort=False)[response]
    table = g.agg(n="count", mean="mean", sd="std").reset_index()
    dof = (table["n"] - 1).clip(lower=0)
    num = float(np.nansum(dof * table["sd"].fillna(0.0) ** 2))
    pooled = math.sqrt(num / dof.sum()) if dof.sum() > 0 else math.nan
    return table, pooled
