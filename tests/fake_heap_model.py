"""The fake heap's known truth (standard library only: the engine script imports it too).

Coded on the study's box (x2 friction_ss 0.5..0.9, x3 rolling_ss 0.05..0.3, x5 friction_sw
0.4..0.8); x1, x4, x6 act weakly.  ``truth(p)`` is the mean over packings; a packing adds ``u``
(sd ``packing_sd``) to the angles (less to h/r) and takes it from the spread, and sets the packed
height (95 mm - 2 u plus its own 1 mm); the within-packing scatter has sd ``noise_sd``.
"""
import math

RESPONSES = ("angle_image_deg", "angle_hr_deg", "height_mm", "spread_radius_mm", "packed_height_mm")


def coded(p):
    return ((p["friction_ss"] - 0.7) / 0.2, (p["rolling_ss"] - 0.175) / 0.125, (p["friction_sw"] - 0.6) / 0.2,
            (p["restitution_ss"] - 0.35) / 0.15, (p["restitution_sw"] - 0.35) / 0.15, (p["rolling_sw"] - 0.2) / 0.1)


def truth(p):
    """Mean responses over packings at parameters ``p`` (a mapping of the parameter names)."""
    c2, c3, c5, c1, c4, c6 = coded(p)
    angle = 22.0 + 2.0 * c2 + 1.1 * c3 + 1.0 * c5 - 0.6 * c2 * c2 + 0.4 * c2 * c3 - 0.3 * c1 + 0.2 * c6 \
        + 0.3 * math.sin(2.0 * c5)
    return {"angle_image_deg": angle,
            "angle_hr_deg": 18.0 + 1.5 * c2 + 1.5 * c3 + 0.5 * c5 - 0.3 * c3 * c3,
            "height_mm": 30.0 + 3.0 * c2 + 2.0 * c3 + 0.4 * c5,
            "spread_radius_mm": 70.0 - 2.0 * c2 - 6.0 * c3 - 4.0 * c5 + 1.0 * c3 * c5,
            "packed_height_mm": 95.0}


#: effect of a packing's u on each response (per deg of u on the image angle)
PACKING_LOAD = {"angle_image_deg": 1.0, "angle_hr_deg": 0.6, "height_mm": 0.8, "spread_radius_mm": -1.5,
                "packed_height_mm": -2.0}
#: within-packing scatter of each response (per deg of noise_sd on the image angle)
NOISE_LOAD = {"angle_image_deg": 1.0, "angle_hr_deg": 0.5, "height_mm": 0.7, "spread_radius_mm": 1.5,
              "packed_height_mm": 0.0}


def heap(p, seed, shared, packing_draw, noise_draws):
    """One heap: ``packing_draw`` a standard normal (the packing), ``noise_draws`` one per response."""
    t = truth(p)
    u = p["packing_sd"] * packing_draw[0]
    out = {}
    for i, r in enumerate(RESPONSES):
        out[r] = t[r] + PACKING_LOAD[r] * u + NOISE_LOAD[r] * p["noise_sd"] * noise_draws[i]
    out["packed_height_mm"] += packing_draw[1]
    return out
