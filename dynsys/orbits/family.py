"""The orbit equations of one step pattern with a parameter free: G(x, p) = P^m(x; p) - x on an engine.

The continuation's numerical core (:mod:`dynsys.orbits.continuation`, the loci of
:mod:`dynsys.orbits.loci`): the family's map at a parameter, its residual and
Jacobian ``[M - I | ∂P^m/∂p]`` (the engine's own derivatives: the kernel's closed
forms, heyoka's variational equations), the compiled corrector on the kernel
(:func:`dynsys.step.kernel.correct_core`), the tangent and the checks that a
corrected point is on the same branch (``_strayed()``, ``_continuous()``).
Units: Γ and r dimensionless, phases rad, velocities g/ω, the drag coefficient SI.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from dynsys.config.effects import Drag
from dynsys.model.hybrid import reduce_phase, wrap_phase as _wrap

class _Family:
    """The orbit equations of one pattern, with the parameter free."""

    def __init__(self, parameter, gamma, effects, engine, pattern, period, m):
        self.parameter = parameter
        self.gamma = gamma
        self.effects = effects
        self.engine_spec = engine
        self.pattern = pattern
        self.period = period
        self.m = m
        self._maps = {}
        self._buf = None

    @classmethod
    def of_branch(cls, br, segment: int = 0):
        """The family of a branch's segment (default its seed's)."""
        spec = br.solver if br.solver is not None else br.engine
        seg = br.segments[segment] if getattr(br, "segments", ()) else None
        pattern, period = (seg.pattern, seg.period) if seg is not None else (br.pattern, br.period)
        return cls(br.parameter, br.gamma, br.effects, spec, pattern, period, len(pattern))

    def like(self, pattern, period):
        """The family of another pattern on the same model, parameter and engine."""
        return _Family(self.parameter, self.gamma, self.effects, self.engine_spec, pattern, period, len(pattern))

    @property
    def signature(self) -> str:
        return f"{self.period}T:{self.pattern}"

    def map_at(self, p):
        """The returnmap.Map of the model at parameter p (cached per value)."""
        from dynsys.orbits.returnmap import mapper

        key = p if self.parameter != "gamma" else None
        mp = self._maps.get(key)
        if mp is None:
            if self.parameter == "gamma":
                eff = self.effects
            elif self.parameter == "restitution":
                if not 0.0 <= p < 1.0:
                    return None
                eff = dataclasses.replace(self.effects, restitution=p)
            else:
                if p < 0.0:
                    return None
                eff = dataclasses.replace(self.effects, drag=Drag(law=self.effects.drag.law, coefficient=p))
            spec = self.engine_spec
            if isinstance(spec, str):
                mp = mapper(spec, None, eff)
            elif hasattr(spec, "with_effects"):
                mp = mapper(spec.with_effects(eff), None, eff)
            else:
                mp = mapper(spec.name, None, eff)
            if len(self._maps) > 64:
                self._maps.clear()
            self._maps[key] = mp
        return mp

    def gamma_of(self, p):
        return p if self.parameter == "gamma" else self.gamma

    def evaluate(self, x, p):
        """(F (2,), J (2, 3), MapSteps) of G at (x, p), or None if the map fails or leaves the pattern."""
        if (self.parameter == "gamma" and not p > 1.0) or not (x[1] <= 0.0 and math.isfinite(x[0])):
            return None  # no model there (Γ <= 1), or not an impact (w⁻ > 0): the corrector steps back
        mp = self.map_at(p)
        if mp is None:
            return None
        g = self.gamma_of(p)
        raw = getattr(mp.engine, "compose_raw", None)
        if raw is not None and not mp._kw:
            ms = self._fast(raw, x, g, mp)
            if ms is None:
                return None
        else:
            ms = mp.steps(x[0], x[1], g, self.m, jacobians=False)
            if not ms.ok:
                return None
        end = ms.end
        F = np.array([_wrap(end[0] - x[0]), end[1] - x[1]])
        M = ms.monodromy
        if self.parameter == "gamma":
            dp = ms.gamma_derivative
            own = getattr(mp.engine, "parameter_derivative", None)
            if own is not None and not np.isfinite(dp).all():  # steps without their Γ column (heyoka's)
                dp = own(x, g, self.m, "gamma")
        elif self.parameter == "restitution":
            dp = ms.r_derivative
        else:
            dp = _drag_derivative(mp, x, g, self.m)
        J = np.array([[M[0, 0] - 1.0, M[0, 1], dp[0]], [M[1, 0], M[1, 1] - 1.0, dp[1]]])
        return F, J, ms

    def _fast(self, raw, x, g, mp):
        """The kernel's composition into this family's own arrays: a light record (no MapSteps)."""
        from dynsys.step import compiled
        from dynsys.step.kernel import STEP_OK, pattern_of

        if self._buf is None:
            self._buf = compiled.outputs_compose(self.m, False)
        out = self._buf
        code, n, m00, m01, m10, m11, p0, p1, q0, q1, cyc = raw(x[0], x[1], g, self.m, out, mp.law)
        if code != STEP_OK:
            return None
        return _Raw(out, self.m, (m00, m01, m10, m11), (p0, p1), (q0, q1), cyc, pattern_of(out[4][:self.m]))

    def corrector(self):
        """The compiled corrector for this family (kernel engine, Γ or r free, plain window rule), or None."""
        if self.parameter == "drag":
            return None
        c = getattr(self, "_corr", False)
        if c is not False:
            return c
        self._corr = None
        mp = self.map_at(0.0 if self.parameter == "gamma" else self.effects.restitution)  # Γ: p unused
        if mp is not None and getattr(mp.engine, "compose_raw", None) is not None and not mp._kw \
                and not _custom(mp.law):
            self._corr = _Corrector(self, mp.engine, mp.law, 0 if self.parameter == "gamma" else 1)
        return self._corr

    def valid(self, ms, x=None) -> bool:
        """Same step pattern and period (cycles counted across the 0/2π cut of the phases)."""
        if ms.kind != self.pattern:
            return False
        if x is None:
            return ms.total_cycles == self.period
        from dynsys.orbits.returnmap import period_of

        return period_of(x[0], ms) == self.period

    def orbit(self, x, p):
        from dynsys.orbits.returnmap import ORBIT_TOL, _solve

        mp = self.map_at(p)
        return _solve(mp, self.gamma_of(p), x, self.period, self.m, ORBIT_TOL, keep_pattern=True)

    def solve_at(self, x, p):
        """Newton at fixed parameter p from x (the orbit, or None)."""
        orb = self.orbit(x, p)
        if not orb.converged or orb.pattern != self.pattern:
            return None
        return orb


def _custom(law) -> bool:
    from dynsys.step.kernel import custom_departs

    return custom_departs(law)


class _Corrector:
    """The compiled Newton corrector (:func:`dynsys.step.kernel.correct_core`) of one family."""

    def __init__(self, fam, engine, law, which):
        from dynsys.step import compiled

        self.fam, self.engine, self.which = fam, engine, which
        self.r = law.restitution
        self.out = compiled.outputs_compose(fam.m, False)
        self.res = np.empty(12)
        self.hop = compiled.hop_buffer()
        self.fn = compiled.kernels(engine._work(fam.m * 40, law)).correct

    def __call__(self, u_pred, t, tol, max_iter):
        from dynsys.step.kernel import CORRECT_CONVERGED, pattern_of

        fam, out, res = self.fam, self.out, self.res
        t0, t1, t2 = (0.0, 0.0, 0.0) if t is None else (float(t[0]), float(t[1]), float(t[2]))
        g = fam.gamma if self.which == 1 else 0.0
        code, it = self.fn(float(u_pred[0]), float(u_pred[1]), float(u_pred[2]), t0, t1, t2, self.which, g, self.r,
                           self.engine.chatter_tol, self.engine.max_chatter, fam.m, tol, max_iter, self.hop, *out, res)
        if code != CORRECT_CONVERGED:
            return None
        u0, u1, u2, f0, f1, m00, m01, m10, m11, c0, c1, cyc = res.tolist()
        nan2 = (math.nan, math.nan)
        ms = _Raw(out, fam.m, (m00, m01, m10, m11), (c0, c1) if self.which == 0 else nan2,
                  (c0, c1) if self.which == 1 else nan2, cyc, pattern_of(out[4][:fam.m]))
        J = np.array(((m00 - 1.0, m01, c0), (m10, m11 - 1.0, c1)))
        return np.array((u0, u1, u2)), np.array((f0, f1)), J, ms, int(it)


class _Raw:
    """What the continuation reads of an m-step composition (copies of the family's reused arrays)."""

    __slots__ = ("phase", "relative_velocity", "cycles", "flight_time", "departure", "kind", "total_cycles",
                 "monodromy", "gamma_derivative", "r_derivative", "n", "ok", "_pd")

    def __init__(self, out, m, mono, pcol, rcol, cyc, kind):
        self.phase = out[0][:m].copy()
        self.relative_velocity = out[1][:m].copy()
        self.cycles = out[2][:m].copy()
        self.flight_time = out[3][:m].copy()
        self.departure = out[7][:m].copy()
        self.kind = kind
        self.total_cycles = int(cyc)
        self.monodromy = np.array(((mono[0], mono[1]), (mono[2], mono[3])))
        self.gamma_derivative = np.array(pcol)
        self.r_derivative = np.array(rcol)
        self.n = m
        self.ok = True
        self._pd = None

    @property
    def end(self):
        return float(self.phase[-1]), float(self.relative_velocity[-1])


def _drag_derivative(mp, x, gamma, m):
    """∂P^m/∂(drag coefficient, SI) at x: the engine's variational column (heyoka's parameter_derivative; NaN without one)."""
    own = getattr(mp.engine, "parameter_derivative", None)
    if own is None:
        return np.array([math.nan, math.nan])
    return own(x, gamma, m, "drag")


def _norm_F(F, x, gamma=1.0, M=None) -> float:
    """The corrector's residual norm: the phase residual (rad), the velocity residual relative to the
    velocity scale of the map, max(1, |w⁻|, Γ) g/ω (the plate moves at up to Γ g/ω: the landing
    velocity is a difference of O(Γ) terms and carries their rounding), both relative to the
    composition's conditioning max(1, ‖M‖/100) (its rounding grows with the monodromy M:
    a strongly unstable orbit's residual cannot be computed below ~eps ‖M‖)."""
    cond = 1.0 if M is None else max(1.0, float(np.max(np.abs(M))) / 100.0)
    return max(abs(float(F[0])), abs(float(F[1])) / max(1.0, abs(float(x[1])), float(gamma))) / cond


def _tangent(J, prev=None):
    """Unit null vector of the 2×3 Jacobian (the cross product of its rows), oriented like ``prev``."""
    # on Python floats (the same IEEE operations as on numpy scalars, without their per-operation cost)
    (a0, a1, a2), (b0, b1, b2) = J.tolist() if isinstance(J, np.ndarray) else J
    t0, t1, t2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    n = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    if not math.isfinite(n) or n == 0.0:
        return None
    t0, t1, t2 = t0 / n, t1 / n, t2 / n
    if prev is not None:
        p0, p1, p2 = prev.tolist() if isinstance(prev, np.ndarray) else prev
        if t0 * p0 + t1 * p1 + t2 * p2 < 0.0:
            t0, t1, t2 = -t0, -t1, -t2
    return np.array((t0, t1, t2))


def _correct(fam, u_pred, t, tol, max_iter):
    """Newton on [G(u); t·(u - u_pred)] = 0 from u_pred: (u, F, J, ms, iterations) or None.

    ``t`` None corrects at fixed parameter (natural continuation on p = u_pred[2]).
    On the kernel engine (Γ or r free, the paper's window rule) the whole corrector is
    one compiled call (:func:`dynsys.step.kernel.correct_core`); otherwise the loop
    runs here on the engine's compositions.
    """
    fast = fam.corrector()
    if fast is not None:
        return fast(u_pred, t, tol, max_iter)
    u = np.array(u_pred, dtype=float)
    for it in range(1, max_iter + 1):
        ev = fam.evaluate((u[0], u[1]), u[2])
        if ev is None:
            return None
        F, J, ms = ev
        res = _norm_F(F, u, fam.gamma_of(u[2]), ms.monodromy)
        if t is None:
            A = J[:, :2]
            rhs = -F
            try:
                d = np.linalg.solve(A, rhs)
            except np.linalg.LinAlgError:
                return None
            d = np.array([d[0], d[1], 0.0])
        else:
            A = np.vstack([J, t])
            diff = u - u_pred
            diff[0] = _wrap(diff[0])  # phases are reduced mod 2π: the arclength condition must not see the wrap
            rhs = np.array([-F[0], -F[1], -float(t @ diff)])
            try:
                d = np.linalg.solve(A, rhs)
            except np.linalg.LinAlgError:
                return None
        if not np.all(np.isfinite(d)):
            return None
        if res <= tol and np.max(np.abs(d)) <= 1e3 * tol:
            return u, F, J, ms, it
        u = u + d
        u[0] = reduce_phase(u[0])[1]
    ev = fam.evaluate((u[0], u[1]), u[2])
    if ev is not None and _norm_F(ev[0], u, fam.gamma_of(u[2]), ev[2].monodromy) <= tol:
        return u, ev[0], ev[1], ev[2], max_iter
    return None


def _point_data(J, ms):
    """(multipliers, fold test det(M - I), flip test det(M + I), det M, complex?), kept on ``ms``."""
    hit = getattr(ms, "_pd", None)
    if hit is not None:
        return hit
    from dynsys.orbits.returnmap import multipliers_of

    M = ms.monodromy
    mult = multipliers_of(M)
    a, b, c, d = float(M[0, 0]), float(M[0, 1]), float(M[1, 0]), float(M[1, 1])
    tr = a + d
    det = a * d - b * c
    out = (mult, 1.0 - tr + det, 1.0 + tr + det, det, np.iscomplexobj(mult))
    try:
        ms._pd = out
    except (AttributeError, TypeError, dataclasses.FrozenInstanceError):
        pass
    return out



CORRECTOR_REACH: float = 0.5
"""Largest distance from the prediction, in steps, a corrected point may lie (max norm, phase wrapped).

The corrector moves orthogonally to the tangent, by O(h²) times the branch's curvature;
a point farther than this is a solution of another branch (e.g. an orbit of half the
period run twice) and the step is halved."""


def _strayed(u, pred, h) -> bool:
    d = max(abs(_wrap(float(u[0]) - float(pred[0]))), abs(float(u[1]) - float(pred[1])),
            abs(float(u[2]) - float(pred[2])))
    return d > CORRECTOR_REACH * h + 1e-10


def _continuous(prev_ms, ms, h) -> bool:
    """No flight of the orbit jumps between two branch points (a landing appeared or vanished)."""
    a, b = ms.flight_time, prev_ms.flight_time
    if len(a) <= 8:
        jump = max(abs(float(x) - float(y)) for x, y in zip(a, b))
    else:
        jump = float(np.max(np.abs(np.asarray(a) - np.asarray(b))))
    return jump <= max(0.05, 50.0 * h)



def _point_data_at(run):
    """The last point's (multipliers, fold test, flip test, det M, complex?)."""
    last = getattr(run, "last", None)
    if last is not None:
        return last
    i = len(run.u) - 1
    mult = run.mult[i]
    cplx = bool(np.any(np.abs(mult.imag) > 0.0))
    return mult, run.fold[i], run.flip[i], complex(mult[0] * mult[1]).real, cplx



def _corrected_at(fam, u, t, s, params):
    """The branch point at arclength s from u along t (corrector on the hyperplane through u + s t)."""
    pred = u + s * t
    pred[0] = reduce_phase(pred[0])[1]
    return _correct(fam, pred, t, params.newton_tol, params.newton_max_iter)


# -----------------------------------------------------------------------------
# the augmented system of a fold or flip: (G, det(M ∓ I)) with two parameters
# -----------------------------------------------------------------------------

FD_STEP: float = 1e-6
"""Relative step of the central differences of the monodromy in the test function's gradient."""


class _Augmented:
    """(G, g)(φ, w⁻, Γ, r) of one pattern, with its 3×4 Jacobian."""

    def __init__(self, kind, effects, engine, pattern, period, parameter="restitution"):
        self.kind = kind
        self.sign = 1.0 if kind == "flip" else -1.0
        self.parameter = parameter
        self.fam = _Family(parameter, math.nan, effects, engine, pattern, period, len(pattern))
        self.pattern, self.period, self.m = pattern, period, len(pattern)

    def _raw(self, u):
        """(F (2,), [M - I | ∂Γ | ∂p] (2×4), steps) or None."""
        x0, x1, g, r = (float(v) for v in u)
        ok_p = (0.0 <= r < 1.0) if self.parameter == "restitution" else r >= 0.0
        if not (g > 1.0 and ok_p and x1 <= 0.0 and math.isfinite(x0)):
            return None
        fam = self.fam
        mp = fam.map_at(r)
        if mp is None:
            return None
        raw = getattr(mp.engine, "compose_raw", None)
        if raw is not None and self.parameter == "restitution":
            ms = fam._fast(raw, (x0, x1), g, mp)
            if ms is None:
                return None
            dg, dr = ms.gamma_derivative, ms.r_derivative
        else:
            # an engine without closed forms (heyoka, drag): its composition and its variational columns
            ms = mp.steps(x0, x1, g, self.m)
            if not ms.ok:
                return None
            own = mp.engine.parameter_derivative
            dg = own((x0, x1), g, self.m, "gamma")
            dr = own((x0, x1), g, self.m, "drag") if self.parameter == "drag" else ms.r_derivative
        end = ms.end
        F = np.array([_wrap(end[0] - x0), end[1] - x1])
        M = ms.monodromy
        A = np.array([[M[0, 0] - 1.0, M[0, 1], dg[0], dr[0]], [M[1, 0], M[1, 1] - 1.0, dg[1], dr[1]]])
        return F, A, ms

    def _test(self, ms) -> float:
        M = ms.monodromy
        return 1.0 + self.sign * (M[0, 0] + M[1, 1]) + (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0])

    def evaluate(self, u):
        """(R (3,), J (3×4), steps) at u = (φ, w⁻, Γ, r), or None (no orbit step of the pattern there).

        The test row's gradient is central differences of the exact monodromy, with steps of
        :data:`FD_STEP` relative, shrunk by 10 (to 1e-11) while a perturbed composition leaves the
        pattern or its flights jump: next to a grazing a step of 1e-6 makes a landing appear and
        the differences would mix two maps."""
        e = self._raw(u)
        if e is None:
            return None
        F, A, ms = e
        gv = self._test(ms)
        grad = np.empty(4)
        for j in range(4):
            for k in range(6):  # bounded: the step shrinks to FD_STEP·1e-5
                h = FD_STEP * 10.0 ** -k * max(1.0, abs(float(u[j])))
                up, um = np.array(u, dtype=float), np.array(u, dtype=float)
                up[j] += h
                um[j] -= h
                ep, em = self._same(self._raw(up), ms), self._same(self._raw(um), ms)
                if ep is not None and em is not None:
                    grad[j] = (self._test(ep[2]) - self._test(em[2])) / (2.0 * h)
                    break
                if (k == 5 or (em is None and j == 3 and float(u[3]) - h < 0.0)) and (ep is not None or em is not None):
                    grad[j] = (self._test(ep[2]) - gv) / h if ep is not None else (gv - self._test(em[2])) / h
                    break
            else:
                return None
        return np.array([F[0], F[1], gv]), np.vstack([A, grad]), ms

    def _same(self, e, ms):
        """``e`` if its composition has the pattern of ``ms`` and no flight jumping from it, else None."""
        if e is None or e[2].kind != ms.kind:
            return None
        return e if _continuous(ms, e[2], 0.0) else None

    def valid(self, ms, u) -> bool:
        from dynsys.orbits.returnmap import period_of

        return ms.kind == self.pattern and period_of(float(u[0]), ms) == self.period

    def correct(self, u_pred, t, settings, fixed: int = 3):
        """Newton on [(G, g); t·(u - u_pred)] = 0; ``t`` None: the unknown ``fixed`` (3: r, 2: Γ) is held
        at ``u_pred``'s value and the other three solved.  (u, R, J, ms, it) or None."""
        u = np.array(u_pred, dtype=float)
        tol = settings.newton_tol
        free = [i for i in range(4) if i != fixed]
        for it in range(1, settings.newton_max_iter + 1):
            ev = self.evaluate(u)
            if ev is None:
                return None
            R, J, ms = ev
            res = self.residual(R, u, ms)
            if t is None:
                try:
                    d3 = np.linalg.solve(J[:, free], -R)
                except np.linalg.LinAlgError:
                    return None
                d = np.zeros(4)
                d[free] = d3
            else:
                diff = u - u_pred
                diff[0] = _wrap(diff[0])
                A = np.vstack([J, t])
                try:
                    d = np.linalg.solve(A, np.concatenate([-R, [-float(t @ diff)]]))
                except np.linalg.LinAlgError:
                    return None
            if not np.all(np.isfinite(d)):
                return None
            if res <= tol and np.max(np.abs(d)) <= 1e3 * tol:
                return u, R, J, ms, it
            u = u + d
            u[0] = reduce_phase(u[0])[1]
        ev = self.evaluate(u)
        if ev is not None and self.residual(ev[0], u, ev[2]) <= tol:
            return u, ev[0], ev[1], ev[2], settings.newton_max_iter
        return None

    def residual(self, R, u, ms) -> float:
        """The augmented residual norm: the orbit's (``_norm_F()``, its conditioning included) and the
        test function's relative to its rounding, which grows with the m steps the monodromy is the
        product of and with (1 + ‖M‖)² above 100 (det(M ∓ I) is a difference of products: at the 16T flip
        of r = 0.5 it stalls at 1.5e-12 where the orbit's residual is 1e-16)."""
        Mn = float(np.max(np.abs(ms.monodromy)))
        scale = max(1.0, float(self.m)) * max(1.0, (1.0 + Mn) ** 2 / 1e4)
        return max(_norm_F(R[:2], u, u[2], ms.monodromy), abs(float(R[2])) / scale)


def _null(J, prev=None):
    """Unit null vector of the 3×4 Jacobian (its last right singular vector), oriented like ``prev``."""
    if not np.all(np.isfinite(J)):
        return None
    _, s, vt = np.linalg.svd(J)  # J is 3×4: three singular values, the fourth right vector spans the null space
    if not s[-1] > 1e-13 * s[0]:
        return None  # rank < 3: the locus's tangent is not unique (a codimension-two degeneracy)
    t = vt[-1]
    if prev is not None and float(t @ prev) < 0.0:
        t = -t
    return t
