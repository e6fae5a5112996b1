"""The prepared specimen as a block: screening effects tested within packings.

When a test's seed is a prepared specimen shared by every design point of a stage (the repose
test with ``packing = "shared"``: replicate r of every point starts from packing r), the runs
on one packing share part of their deviation from the mean.  On paper-rigid-300 two design
points on one packing correlate r = 0.52 (h/r) to 0.83 (image) (docs/measurements.md).  The
first-order model then gets the packing as a block factor, as Design-Expert does for blocked
designs (Montgomery, *Design and Analysis of Experiments*, 8th ed., ch. 7):

    y ~ C(block, Sum) + x_1 + ... + x_k           (statsmodels OLS)

Each packing holds every two-level point once (a complete block; a packing that also holds a
centre run stays balanced, because a centre row is 0 in every coded column), so the effect
estimates are those of the unblocked fit.  Only their error changes: the packing-to-packing
variance leaves the residual, which loses ``blocks - 1`` df.  A retried run (a new seed after a
failure) is a block of its own and adds nothing to the effects; that is the price of keeping
the test exact.  Without blocks (fewer than two packings holding two or more runs) this returns
None and the unblocked fit decides.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import statsmodels.formula.api as smf
from statsmodels.stats.anova import anova_lm

__all__ = ["BlockedFit", "blocked_first_order"]


@dataclass(frozen=True)
class BlockedFit:
    """Result of :func:`blocked_first_order`.

    Attributes
    ----------
    p : dict
        Factor -> p-value of its main effect (t test on the within-block residual).
    coef : dict
        Factor -> coded coefficient (half the two-level effect).
    sd_within, df_within : float, int
        Residual sd and df of the blocked model (the seed scatter within a packing).
    sd_unblocked, df_unblocked : float, int
        The same of the first-order model without blocks, for comparison.
    n_blocks : int
    sd_between : float
        Sd of the packing effects, ``sqrt((MS_block - MS_within) / n_per_block)`` (0 when negative).
    n_two_level : int
        Two-level rows (the effects' sample size).
    """

    p: dict
    coef: dict
    sd_within: float
    df_within: int
    sd_unblocked: float
    df_unblocked: int
    n_blocks: int
    sd_between: float
    n_two_level: int

    def to_dict(self) -> dict:
        return {"p": dict(self.p), "coef_coded": dict(self.coef), "sd_within": self.sd_within,
                "df_within": self.df_within, "sd_unblocked": self.sd_unblocked, "df_unblocked": self.df_unblocked,
                "n_blocks": self.n_blocks, "sd_between": self.sd_between,
                "model": "y ~ C(packing, Sum) + first-order terms (statsmodels OLS)"}


def blocked_first_order(coded, y, blocks: Sequence, factors: Sequence[str]) -> BlockedFit | None:
    """First-order fit with a block term; None when the blocks cannot be estimated.

    Parameters
    ----------
    coded : array_like, shape (n, k)
        Coded settings (two-level rows and centre rows).
    y : array_like, shape (n,)
    blocks : sequence, length n
        The block of each row (the prepared specimen's seed).
    factors : sequence of str

    Returns
    -------
    BlockedFit or None
        None when fewer than two blocks hold two or more rows, no residual df remains, or the
        blocks leave no scatter at all (an identical draw per packing: nothing to test against).
    """
    z = np.atleast_2d(np.asarray(coded, float))
    yv = np.asarray(y, float).ravel()
    b = [str(v) for v in blocks]
    if z.shape != (yv.size, len(factors)) or len(b) != yv.size:
        raise ValueError(f"coded {z.shape}, y {yv.size} and blocks {len(b)} do not match {len(factors)} factors")
    sizes = pd.Series(b).value_counts()
    if int((sizes >= 2).sum()) < 2:
        return None
    cols = [f"x{j}" for j in range(len(factors))]
    df = pd.DataFrame(z, columns=cols)
    df["y"], df["block"] = yv, b
    first = " + ".join(cols)
    plain = smf.ols(f"y ~ {first}", df).fit()
    res = smf.ols(f"y ~ C(block, Sum) + {first}", df).fit()
    if res.df_resid < 1 or res.scale <= (1e-12 * max(1.0, float(np.abs(yv).mean()))) ** 2:
        # a packing that explains all the scatter leaves no error within packings to test against
        return None
    tab = anova_lm(res, typ=2)
    ms_b = float(tab.loc["C(block, Sum)", "sum_sq"] / tab.loc["C(block, Sum)", "df"])
    ms_w = float(res.scale)
    n_per = yv.size / len(sizes)
    centre = np.all(np.isclose(z, 0.0, atol=1e-9), axis=1)
    return BlockedFit(p={f: float(res.pvalues[c]) for f, c in zip(factors, cols)},
                      coef={f: float(res.params[c]) for f, c in zip(factors, cols)},
                      sd_within=math.sqrt(ms_w), df_within=int(round(res.df_resid)),
                      sd_unblocked=math.sqrt(float(plain.scale)), df_unblocked=int(round(plain.df_resid)),
                      n_blocks=int(len(sizes)), sd_between=math.sqrt(max(ms_b - ms_w, 0.0) / n_per),
                      n_two_level=int((~centre).sum()))
