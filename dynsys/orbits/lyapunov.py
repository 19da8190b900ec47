"""Lyapunov exponents of the impact map, for every effect set.

The exponents of the map ``(φ, w⁻) -> (φ', w⁻')`` (per map step, i.e. per impact; a
chatter is one step) by the QR method on the engine's step Jacobians
(:class:`dynsys.step.kernel.MapSteps`).  A step that ends at rest (``S``: the paper's
sticking collision, ``C``: a chatter) has a zero Jacobian — the ball leaves at
tau_s whatever it did before — so a perturbation is forgotten there and, if such
steps recur on the attractor, both exponents are -∞ (a superstable attractor): the
result says how many steps reset.  Between resets the exponents of the bouncing
steps are finite; with restitution and no reset their sum obeys the exact law
``λ₁ + λ₂ = 2 ln r + ln|w⁻_0/w⁻_N|/N`` (``det J_i = r² w⁻_i/w⁻_{i+1}``,
``docs/restitution.md``), reported as ``sum_law`` only then.

Units: exponents per map step (dimensionless, natural log).
"""

from __future__ import annotations

import dataclasses
import math


from dynsys._validate import check_gamma, check_nonnegative_int, check_positive_int
from dynsys.config.effects import Effects
from dynsys.model.records import Start, Status

__all__ = ["Lyapunov", "lyapunov_exponents", "LYAPUNOV_STEPS", "LYAPUNOV_TRANSIENT"]

LYAPUNOV_STEPS: int = 20_000
"""Default map steps averaged by :func:`lyapunov_exponents`."""

LYAPUNOV_TRANSIENT: int = 1000
"""Default impacts run (and discarded) before averaging."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class Lyapunov:
    """Lyapunov exponents of the impact map from one start (:func:`lyapunov_exponents`).

    Attributes
    ----------
    gamma : float
    exponents : (float, float)
        λ₁ >= λ₂ per map step; -inf when steps that end at rest recur (their
        Jacobian is zero), or λ₂ = -inf for r = 0 (the map forgets w⁻).
    n_steps : int
        Steps averaged.
    kind_counts : dict
        Number of ``I``, ``S``, ``C`` steps among them.
    resets : int
        Steps with a zero Jacobian (``S`` + ``C``).
    bouncing_exponents : (float, float)
        The QR exponents over the steps that do not reset (NaN if none): how fast
        nearby motions separate between resets.
    sum_law : float or None
        ``2 ln r + ln|w⁻_0/w⁻_N|/N``: equal to λ₁ + λ₂ exactly when no step resets
        and r > 0 (Liouville on the impact section); None otherwise (it does not hold).
    status : Status
        ``COMPLETED``, or ``FAILED`` (a step failed; ``message``).
    message : str
    engine : str
    effects : Effects
    start : Start
    """

    gamma: float
    exponents: tuple
    n_steps: int
    kind_counts: dict
    resets: int
    bouncing_exponents: tuple
    sum_law: float | None
    status: Status
    message: str
    engine: str
    effects: Effects
    start: Start

    @property
    def chattering_steps(self) -> int:
        """Steps that chatter (``C``)."""
        return self.kind_counts.get("C", 0)

    def to_dict(self) -> dict:
        return {"gamma": self.gamma, "exponents": [float(x) for x in self.exponents], "n_steps": self.n_steps,
                "kind_counts": dict(self.kind_counts), "resets": self.resets,
                "bouncing_exponents": [float(x) for x in self.bouncing_exponents], "sum_law": self.sum_law,
                "status": self.status.value, "message": self.message, "engine": self.engine,
                "effects": self.effects.to_dict(), "units": {"exponents": "per map step (natural log)"}}

    def __repr__(self) -> str:
        lam = ", ".join(f"{x:.6g}" for x in self.exponents)
        return (f"Lyapunov(gamma={self.gamma!r}, exponents=({lam}), {self.n_steps} steps, {self.resets} resets, "
                f"engine={self.engine!r}, status={self.status!s})")


def _qr_logs(jacobians):
    """Sums of log|R_ii| of the QR iteration over 2×2 Jacobians (hand-written Gram-Schmidt)."""
    q00, q01, q10, q11 = 1.0, 0.0, 0.0, 1.0
    s1 = s2 = 0.0
    for J in jacobians:
        a00 = J[0, 0] * q00 + J[0, 1] * q10
        a10 = J[1, 0] * q00 + J[1, 1] * q10
        a01 = J[0, 0] * q01 + J[0, 1] * q11
        a11 = J[1, 0] * q01 + J[1, 1] * q11
        r11 = math.hypot(a00, a10)
        if r11 == 0.0:
            return -math.inf, -math.inf
        q00, q10 = a00 / r11, a10 / r11
        r12 = q00 * a01 + q10 * a11
        b0, b1 = a01 - r12 * q00, a11 - r12 * q10
        r22 = math.hypot(b0, b1)
        s1 += math.log(r11)
        if r22 == 0.0:
            s2 = -math.inf
            q01, q11 = -q10, q00  # any unit vector orthogonal to the first
        else:
            s2 += math.log(r22)
            q01, q11 = b0 / r22, b1 / r22
    return s1, s2


def lyapunov_exponents(gamma: float, restitution: float | None = None, n_steps: int = LYAPUNOV_STEPS, *,
                       effects: Effects | None = None, transient: int = LYAPUNOV_TRANSIENT, start: Start | None = None,
                       engine=None, impact_law=None) -> Lyapunov:
    """Both Lyapunov exponents of the impact map from ``start`` (QR method, per map step).

    Parameters
    ----------
    gamma : float
        Γ > 1.
    restitution : float, optional
        Shorthand for ``effects=Effects(restitution=...)``.
    n_steps : int, default :data:`LYAPUNOV_STEPS`
        Map steps averaged (after ``transient`` impacts of the engine's run).
    effects : Effects, optional
        The model (default: the paper's).
    start : Start, optional
        Default: at rest on the plate at phase 0.  The exponents are those of the
        attractor reached from this start (others can coexist).
    engine, impact_law
        As :func:`dynsys.orbits.returnmap.impact_map`.

    Returns
    -------
    Lyapunov
    """
    from dynsys.orbits.returnmap import _as_start, mapper

    gamma = check_gamma("gamma", gamma)
    n_steps = check_positive_int("n_steps", n_steps)
    transient = check_nonnegative_int("transient", transient)
    if restitution is not None:
        effects = dataclasses.replace(effects or Effects(), restitution=Effects(restitution=restitution).restitution)
    mp = mapper(engine, impact_law, effects)
    st = _as_start(start)
    res = mp.run(gamma, 1, transient, st)
    nan2 = (math.nan, math.nan)
    if not res.ok or len(res.impacts) == 0:
        return Lyapunov(gamma=gamma, exponents=nan2, n_steps=0, kind_counts={}, resets=0, bouncing_exponents=nan2,
                        sum_law=None, status=Status.FAILED, message=f"run failed: {res.message}", engine=mp.name,
                        effects=mp.effects, start=st)
    x = (float(res.impacts.phase[-1]), float(res.impacts.v_rel[-1]))
    ms = mp.steps(x[0], x[1], gamma, n_steps, jacobians=True)
    counts = {k: ms.kind.count(k) for k in "ISC"}
    resets = counts["S"] + counts["C"]
    status, message = Status.COMPLETED, ""
    if not ms.ok:
        status, message = Status.FAILED, f"map step failed after {ms.n} steps: {ms.message}"
    n = ms.n
    if n == 0:
        return Lyapunov(gamma=gamma, exponents=nan2, n_steps=0, kind_counts=counts, resets=0,
                        bouncing_exponents=nan2, sum_law=None, status=Status.FAILED, message=message, engine=mp.name,
                        effects=mp.effects, start=st)
    J = ms.jacobians
    s1, s2 = _qr_logs(J)
    lam = tuple(sorted((s1 / n, s2 / n), reverse=True))
    bouncing = [J[i] for i in range(n) if ms.kind[i] == "I"]
    b1, b2 = _qr_logs(bouncing) if bouncing else (math.nan, math.nan)
    nb = max(len(bouncing), 1)
    b_lam = tuple(sorted((b1 / nb, b2 / nb), reverse=True)) if bouncing else nan2
    r = mp.restitution
    sum_law = None
    if resets == 0 and r > 0.0 and ms.relative_velocity[-1] != 0.0:
        sum_law = 2.0 * math.log(r) + math.log(abs(x[1] / ms.relative_velocity[-1])) / n
    notes = []
    if resets:
        notes.append(f"{resets} of {n} steps end at rest ({counts['S']} S, {counts['C']} C): their Jacobian is zero, "
                     "a perturbation is forgotten there, so the exponents are -inf (superstable); "
                     "bouncing_exponents are those of the steps in between")
    if r == 0.0 and not resets:
        notes.append("r = 0: the map forgets w⁻ (rank-1 Jacobians), λ₂ = -inf")
    notes.append(f"from {('rest at phase %g rad' % st.phase) if st.on_plate else 'the given start'} after "
                 f"{transient} transient impacts: the exponents of the attractor reached from this start")
    message = "; ".join(([message] if message else []) + notes)
    return Lyapunov(gamma=gamma, exponents=lam, n_steps=n, kind_counts=counts, resets=resets,
                    bouncing_exponents=b_lam, sum_law=sum_law, status=status, message=message, engine=mp.name,
                    effects=mp.effects, start=st)
