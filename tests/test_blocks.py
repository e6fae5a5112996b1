"""The shared packing as a block of the screening fit (barleydem.inference.blocks), on data with known answers."""
from __future__ import annotations

import math

import numpy as np
import pytest
import statsmodels.api as sm

from barleydem.calibration import decide
from barleydem.doe import design, surface
from barleydem.inference import blocked_first_order

FACTORS = ["a", "b", "c", "d", "e", "f"]


def pb_blocks(n_blocks, sd_block, sd_within, effects, seed=0, centre=True):
    """A 12-run PB per block (+ one centre run each), block effects and within noise of known sd."""
    rng = np.random.default_rng(seed)
    D = design.plackett_burman(len(FACTORS), 12)
    rows, y, blocks = [], [], []
    for b in range(n_blocks):
        shift = rng.normal(0.0, sd_block)
        pts = np.vstack([np.zeros((1, len(FACTORS))), D]) if centre else D
        for z in pts:
            rows.append(z)
            y.append(20.0 + shift + float(np.dot(z, effects)) / 2.0 + rng.normal(0.0, sd_within))
            blocks.append(1000 + b)
    return np.array(rows), np.array(y), blocks


def test_complete_blocks_leave_the_effects_and_take_the_block_ss_out_of_the_residual():
    z, y, blocks = pb_blocks(4, 5.0, 1.0, [2.0, 0, 0, 0, 0, 0])
    bf = blocked_first_order(z, y, blocks, FACTORS)
    # the effects are those of the unblocked fit (complete blocks are orthogonal to the columns)
    plain = sm.OLS(y, np.column_stack([np.ones(len(y)), z])).fit()
    assert [bf.coef[f] for f in FACTORS] == pytest.approx(list(plain.params[1:]), abs=1e-10)
    # by hand: residual SS within = unblocked residual SS - block SS, on B - 1 fewer df
    g = np.array(blocks)
    means = {b: y[g == b].mean() for b in set(blocks)}
    ss_block = sum((g == b).sum() * (m - y.mean()) ** 2 for b, m in means.items())
    assert bf.df_within == int(plain.df_resid) - 3 == 52 - 7 - 3
    assert bf.sd_within ** 2 * bf.df_within == pytest.approx(plain.ssr - ss_block, rel=1e-10)
    assert bf.sd_unblocked == pytest.approx(math.sqrt(plain.scale), rel=1e-12)
    assert bf.n_blocks == 4 and bf.n_two_level == 48


def test_blocks_find_an_effect_that_packing_scatter_hides():
    # packing-to-packing sd 5, within sd 1, effect of a = 2 (below the unblocked noise of ~5)
    z, y, blocks = pb_blocks(4, 5.0, 1.0, [2.0, 0, 0, 0, 0, 0], seed=3)
    bf = blocked_first_order(z, y, blocks, FACTORS)
    fit = surface.fit_coded(z, y, FACTORS, model="linear")
    assert bf.sd_within == pytest.approx(1.0, rel=0.35)
    assert bf.sd_between == pytest.approx(5.0, rel=0.8)
    assert bf.sd_unblocked > 2.5 * bf.sd_within
    d_plain = decide.screen(fit, FACTORS, 0.05)
    d_block = decide.screen(fit, FACTORS, 0.05, blocked=bf)
    assert d_block.significant == ["a"]
    assert "a" not in d_plain.significant
    assert d_block.threshold < 0.5 * d_plain.threshold
    assert d_block.seed_sd == bf.sd_within and d_block.effects == d_plain.effects


def test_without_packing_scatter_the_blocks_cost_only_their_df():
    z, y, blocks = pb_blocks(4, 0.0, 1.0, [0, 0, 0, 0, 0, 0], seed=5)
    bf = blocked_first_order(z, y, blocks, FACTORS)
    assert bf.sd_within == pytest.approx(bf.sd_unblocked, rel=0.1)
    assert bf.sd_between < 0.5


def test_no_blocks_to_estimate_gives_none():
    z, y, _ = pb_blocks(1, 0.0, 1.0, [1, 0, 0, 0, 0, 0])
    assert blocked_first_order(z, y, [7] * len(y), FACTORS) is None
    # every run its own seed (no shared packing): no block has two runs
    assert blocked_first_order(z, y, list(range(len(y))), FACTORS) is None
    # the packing explains all the scatter (a stand-in whose noise is the seed's alone): no error to test on
    z4, y4, b4 = pb_blocks(4, 5.0, 0.0, [2.0, 0, 0, 0, 0, 0])
    assert blocked_first_order(z4, y4, b4, FACTORS) is None
    with pytest.raises(ValueError, match="blocks"):
        blocked_first_order(z, y, [1, 2], FACTORS)


def test_blocks_with_a_centre_run_in_some_packings_only_keep_the_effects():
    # top-up packings hold the PB points without the pilot's centre run: still orthogonal
    z1, y1, b1 = pb_blocks(2, 4.0, 1.0, [0, 3.0, 0, 0, 0, 0], seed=8)
    z2, y2, b2 = pb_blocks(2, 4.0, 1.0, [0, 3.0, 0, 0, 0, 0], seed=9, centre=False)
    z, y, b = np.vstack([z1, z2]), np.concatenate([y1, y2]), b1 + [x + 10 for x in b2]
    bf = blocked_first_order(z, y, b, FACTORS)
    plain = sm.OLS(y, np.column_stack([np.ones(len(y)), z])).fit()
    assert [bf.coef[f] for f in FACTORS] == pytest.approx(list(plain.params[1:]), abs=1e-10)
    assert bf.p["b"] < 1e-6
