"""Local updates of the flexible diagnosis's calibration surrogate: slopes measured anew at a
point (the relinearisation), the surrogate's build run nearest a point, an effect's magnitude
scale and its allowed magnitudes (a mixin of :class:`barleydem.diagnosis.flexible.Diagnosis`; the step sizes
it reads, ``step`` and ``relin_m_step``, are the diagnosis's options, :class:`barleydem.diagnosis.options.FlexOptions`)."""
from __future__ import annotations

import numpy as np

from barleydem.diagnosis import effects as fx
from barleydem.diagnosis import gap


class LocalMixin:
    """Local surrogate updates (attributes of :class:`~barleydem.diagnosis.flexible.Diagnosis`)."""

    def _relinearised(self, sc: gap.Surrogate, effect: fx.Effect | None, u, m, real, label: str) -> gap.Surrogate:
        """The calibration surrogate with its slopes measured at ``(u, m)``, passing through the run there.

        One forward step per parameter (``opts.step``, backward at an upper bound) and, for a
        continuous effect, one magnitude step of ``opts.relin_m_step`` times its scale; a step
        whose run failed keeps the old slope.  The effect's curvature ``b`` is kept, so its
        linear coefficient is set from the measured slope at ``m``.
        """

        ci, name = self.cal_idx, (effect.name if effect else None)
        u = np.asarray(u, float)
        pts = []
        for j in range(len(self.params)):
            uj = u.copy()
            uj[j] += self.opts.step if u[j] + self.opts.step <= self.bounds[1][j] else -self.opts.step
            pts.append((uj, m))
        dm = 0.0
        if effect is not None and effect.kind != "binary":
            dm = self.opts.relin_m_step * self._m_scale(effect)
            dm = dm if m + dm <= self._m_bounds(effect)[1] else -dm
            pts.append((u, m + dm))
        nc = len(self.cal)
        vals = self.evaluate([(uu, c, effect, mm, f"slopes {label}") for uu, mm in pts for c in self.cal],
                             f"slopes {label}", allow_fail=True)
        J = sc.J.copy()
        effects = dict(sc.effects)
        for k, (uu, mm) in enumerate(pts):
            d = self._combine(vals[k * nc:(k + 1) * nc])[ci] - real
            if k < len(self.params):
                slope = d / (uu[k] - u[k])
                J[:, k] = np.where(np.isfinite(slope), slope, J[:, k])
            else:
                e = sc.effects[name]
                # forward difference of a quadratic: a + b (2 (m - m0) + dm)
                a = d / dm - e.b * (2.0 * (m - e.m0) + dm)
                effects[name] = gap.EffectModel(np.where(np.isfinite(a), a, e.a), e.b, e.m0, e.binary)
        return gap.Surrogate(sc.y0, sc.u0, J, effects).reanchored(u, real, name, m)

    def _m_scale(self, e: fx.Effect | None) -> float:
        """Typical magnitude step of an effect (its widest probe), the metric of the secant update."""
        if e is None or e.kind == "binary":
            return 1.0
        m0 = e.baseline(self.sc)
        return max(abs(p - m0) for p in e.probe) or 1.0

    def _nearest_build_point(self, sc0: gap.Surrogate, e: fx.Effect | None, u, m):
        """The surrogate run nearest ``(u, m)`` (anchor, Jacobian or fingerprint probe) and its real values.

        The surrogate passes exactly through each of these runs, so its values there are the
        runs' own; a binary effect's only such run is its probe (switched on at the anchor).
        """

        name = e.name if e else None
        if e is not None and e.kind == "binary":
            return (self.u0.copy(), 1.0, sc0.predict(self.u0, name, 1.0))
        m0 = e.baseline(self.sc) if e is not None else None
        pts = [(self.u0.copy(), m0)]
        for j in range(len(self.params)):
            uj = self.u0.copy()
            uj[j] += self.opts.step
            pts.append((uj, m0))
        if e is not None:
            pts += [(self.u0.copy(), float(p)) for p in e.probe]
        ms = self._m_scale(e)

        def dist(pt):
            d = float(np.sum(((pt[0] - u) / self.opts.step) ** 2))
            return d + (((pt[1] - m) / ms) ** 2 if e is not None else 0.0)

        ub, mb = min(pts, key=dist)
        return (ub, mb, sc0.predict(ub, name, mb) if e is not None else sc0.predict(ub))

    def _m_bounds(self, e: fx.Effect) -> tuple[float, float]:
        if e.name == "initial_bow":
            q = 0.25 * float(self.sc.params.span_mm)
            for c in self.conds:
                q = min(q, 0.25 * float(c.get("span_mm", self.sc.params.span_mm)))
            return max(e.lo, -q), min(e.hi, q)
        return e.lo, e.hi
