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

Errors: the run is cut into :data:`LYAPUNOV_BLOCKS` consecutive blocks (the QR frame carried
across them); each block gives its own exponents, and the standard error of the mean is the
blocks' standard deviation over √B (batch means; blocks of >= 500 steps are long against the
decorrelation time of a chaotic attractor here, a few steps).  ``standard_errors`` are those;
``sum_standard_error`` is the error of λ₁ + λ₂, against which the area contraction 2 ln r is
checked (``area_check``) when no step resets.

Units: exponents per map step (dimensionless, natural log).
"""

from __future__ import annotations

import dataclasses
import math


from dynsys._results import Plain, Record, Result, Tuple, record_from_dict, record_to_dict
from dynsys._validate import ParameterError, check_gamma, check_nonnegative_int, check_positive_int
from dynsys.config.effects import Effects
from dynsys.model.records import Start, Status

__all__ = ["Lyapunov", "lyapunov_exponents", "exponents_from_state", "LYAPUNOV_STEPS", "LYAPUNOV_TRANSIENT", "LYAPUNOV_BLOCKS",
           "AREA_CHECK_SIGMAS"]

LYAPUNOV_STEPS: int = 20_000
"""Default map steps averaged by :func:`lyapunov_exponents`."""

LYAPUNOV_TRANSIENT: int = 1000
"""Default impacts run (and discarded) before averaging."""

LYAPUNOV_BLOCKS: int = 20
"""Default number of blocks the averaged steps are cut into for the standard errors (batch means)."""

AREA_CHECK_SIGMAS: float = 3.0
"""λ₁ + λ₂ agrees with the area contraction 2 ln r when within this many standard errors of it."""


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Lyapunov(Result):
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
    standard_errors : (float, float)
        Standard errors of λ₁, λ₂ from the blocks (NaN with fewer than 2 blocks, or where a
        block's exponent is infinite).
    blocks : int
        Blocks the steps were cut into (each ``n_steps // blocks`` steps, the last one longer).
    block_exponents : tuple of (float, float)
        λ₁, λ₂ of each block.
    sum_standard_error : float
        Standard error of λ₁ + λ₂ from the blocks.
    area_contraction : float or None
        2 ln r, the mean log area contraction per bouncing step (r > 0), else None.
    area_check : bool or None
        With no reset and r > 0: ``|λ₁ + λ₂ - 2 ln r| <= AREA_CHECK_SIGMAS · sum_standard_error``
        (plus rounding); None where it does not apply.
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
    standard_errors: tuple = (math.nan, math.nan)
    blocks: int = 0
    block_exponents: tuple = ()
    sum_standard_error: float = math.nan
    area_contraction: float | None = None
    area_check: bool | None = None

    @property
    def chattering_steps(self) -> int:
        """Steps that chatter (``C``)."""
        return self.kind_counts.get("C", 0)

    _fields = {"exponents": Tuple(float), "bouncing_exponents": Tuple(float), "standard_errors": Tuple(float),
               "block_exponents": Tuple(Tuple(float)), "kind_counts": Plain(), "effects": Record(Effects),
               "start": Record(Start), "status": Status}

    def to_dict(self) -> dict:
        """Every field (``from_dict`` is its inverse) and ``units``."""
        return record_to_dict(self, units={"exponents": "per map step (natural log)"})

    @classmethod
    def from_dict(cls, d: dict) -> "Lyapunov":
        """The record back from :meth:`to_dict` (a JSON ``null`` exponent reads as -inf: a reset)."""
        if isinstance(d, cls):
            return d
        d = dict(d)
        for k in ("exponents", "bouncing_exponents"):
            if d.get(k) is not None:
                d[k] = [(-math.inf if x is None else x) for x in d[k]]
        return record_from_dict(cls, d)

    def __repr__(self) -> str:
        lam = ", ".join(f"{x:.6g}" + (f" ± {e:.2g}" if math.isfinite(e) else "")
                        for x, e in zip(self.exponents, self.standard_errors))
        return (f"Lyapunov(gamma={self.gamma!r}, exponents=({lam}), {self.n_steps} steps, {self.resets} resets, "
                f"engine={self.engine!r}, status={self.status!s})")


def _finite(x):
    return float(x) if x is not None and math.isfinite(x) else None


def qr_core(J, ends, parts):
    """The QR iteration over 2×2 Jacobians ``J`` (n, 2, 2) in plain arithmetic (compiled by numba when loaded).

    Hand-written Gram-Schmidt; ``ends`` (int64, increasing, last = n) are block ends: the
    sums of log|R_ii| over each block go to ``parts[k]`` (the frame carried across blocks).
    Returns ``(s1, s2, ok)``: the sums over all steps, and ok = 0 when a step's Jacobian
    was zero (a reset: then ``s1 = s2 = -inf`` and the blocks after it are not filled).
    """
    q00, q01, q10, q11 = 1.0, 0.0, 0.0, 1.0
    s1 = 0.0
    s2 = 0.0
    p1 = 0.0
    p2 = 0.0
    k = 0
    n = J.shape[0]
    for i in range(n):
        a00 = J[i, 0, 0] * q00 + J[i, 0, 1] * q10
        a10 = J[i, 1, 0] * q00 + J[i, 1, 1] * q10
        a01 = J[i, 0, 0] * q01 + J[i, 0, 1] * q11
        a11 = J[i, 1, 0] * q01 + J[i, 1, 1] * q11
        r11 = math.hypot(a00, a10)
        if r11 == 0.0:
            return -math.inf, -math.inf, 0
        q00 = a00 / r11
        q10 = a10 / r11
        r12 = q00 * a01 + q10 * a11
        b0 = a01 - r12 * q00
        b1 = a11 - r12 * q10
        r22 = math.hypot(b0, b1)
        l1 = math.log(r11)
        s1 += l1
        p1 += l1
        if r22 == 0.0:
            s2 = -math.inf
            p2 = -math.inf
            q01 = -q10  # any unit vector orthogonal to the first
            q11 = q00
        else:
            l2 = math.log(r22)
            s2 += l2
            p2 += l2
            q01 = b0 / r22
            q11 = b1 / r22
        if k < ends.shape[0] and i + 1 == ends[k]:
            parts[k, 0] = p1
            parts[k, 1] = p2
            p1 = 0.0
            p2 = 0.0
            k += 1
    return s1, s2, 1


_QR: dict = {}


def _qr_fn(n: int):
    """:func:`qr_core`, compiled when the analysis step is (``dynsys.step.compiled.kernels``), else Python."""
    from dynsys.step.compiled import jit, kernels

    if not kernels(n).compiled:
        return qr_core
    fn = _QR.get("jit")
    if fn is None:
        fn = _QR["jit"] = jit(qr_core)
    return fn


def _qr_logs(jacobians, bounds=None):
    """Sums of log|R_ii| of the QR iteration (:func:`qr_core`); with ``bounds`` (0 first, n last) also
    per block: ``(s1, s2, [(s1_k, s2_k), ...])`` ([] after a reset), without: ``(s1, s2)``."""
    import numpy as np

    J = np.ascontiguousarray(np.asarray(jacobians, dtype=float).reshape(-1, 2, 2))
    ends = np.asarray(bounds[1:] if bounds is not None else [J.shape[0]], dtype=np.int64)
    parts = np.zeros((ends.size, 2))
    if J.shape[0] == 0:
        return (0.0, 0.0, []) if bounds is not None else (0.0, 0.0)
    s1, s2, ok = _qr_fn(J.shape[0])(J, ends, parts)
    if bounds is None:
        return s1, s2
    return s1, s2, ([(float(a), float(b)) for a, b in parts] if ok else [])


def _block_bounds(n: int, blocks: int) -> list:
    """Block ends of n steps in ``blocks`` blocks of ``n // blocks`` steps (the last takes the rest)."""
    b = max(1, min(int(blocks), n))
    L = n // b
    return [k * L for k in range(b)] + [n]


def _mean_se(x):
    """Mean and standard error of the mean of finite block values (NaN if fewer than 2 or any infinite)."""
    import numpy as np

    x = np.asarray(x, dtype=float)
    if x.size < 2 or not np.all(np.isfinite(x)):
        return (float(x.mean()) if x.size else math.nan), math.nan
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size))


LYAPUNOV_BYTES_PER_STEP: int = 160
"""Bytes :func:`lyapunov_exponents` holds per map step at its peak (the composed steps, their
Jacobians and the QR's copy): 154 B measured with tracemalloc at 4e5 steps (Γ = 4, kernel)."""


def lyapunov_exponents(gamma: float, *legacy, n_steps: int = LYAPUNOV_STEPS, effects: Effects | None = None,
                       transient: int = LYAPUNOV_TRANSIENT, start: Start | None = None, engine=None, impact_law=None,
                       blocks: int = LYAPUNOV_BLOCKS, restitution: float | None = None) -> Lyapunov:
    """Both Lyapunov exponents of the impact map from ``start`` (QR method, per map step), with block errors.

    Parameters
    ----------
    gamma : float
        Γ > 1.
    n_steps : int, default :data:`LYAPUNOV_STEPS`
        Map steps averaged (after ``transient`` impacts of the engine's run).
    effects : Effects, optional
        The model (default: the paper's), as everywhere else in dynsys.
    transient : int, default :data:`LYAPUNOV_TRANSIENT`
    start : Start, optional
        Default: at rest on the plate at phase 0.  The exponents are those of the
        attractor reached from this start (others can coexist).
    engine, impact_law
        As :func:`dynsys.orbits.returnmap.impact_map`.
    blocks : int, default :data:`LYAPUNOV_BLOCKS`
        Blocks of the standard errors (module docstring).
    restitution : float, optional
        Deprecated shorthand for ``effects=Effects(restitution=...)`` (a ``DeprecationWarning``;
        removed in the next release).  The old positional form
        ``lyapunov_exponents(Γ, r[, n_steps])`` is accepted the same way.

    Returns
    -------
    Lyapunov
    """
    from dynsys.orbits.returnmap import _as_start, mapper

    if legacy or restitution is not None:
        import warnings

        if len(legacy) > 2:
            raise ParameterError("lyapunov_exponents", f"{len(legacy) + 1} positional arguments",
                                 "takes gamma alone positionally (effects=, n_steps= by keyword)")
        if legacy and restitution is not None:
            raise ParameterError("restitution", restitution, "given twice (positionally and by keyword)")
        r = legacy[0] if legacy else restitution
        if len(legacy) == 2:
            if n_steps != LYAPUNOV_STEPS:
                raise ParameterError("n_steps", n_steps, "given twice (positionally and by keyword)")
            n_steps = legacy[1]
        warnings.warn("lyapunov_exponents(gamma, r, ...) and restitution= are deprecated: pass "
                      "effects=dynsys.Effects(restitution=r) (and n_steps= by keyword)", DeprecationWarning,
                      stacklevel=2)
        if effects is not None and effects.restitution not in (0.0, r):
            raise ParameterError("restitution", r, f"disagrees with effects={effects!r}")
        effects = dataclasses.replace(effects or Effects(), restitution=Effects(restitution=r).restitution)
    gamma = check_gamma("gamma", gamma)
    n_steps = check_positive_int("n_steps", n_steps)
    transient = check_nonnegative_int("transient", transient)
    blocks = check_positive_int("blocks", blocks)
    mp = mapper(engine, impact_law, effects)
    from dynsys._limits import check_run_length

    # the steps and their Jacobians are all held: refused up front, not by numpy's allocation
    check_run_length("n_steps", n_steps, engine=mp.name, impacts=n_steps + transient, records=n_steps,
                     record_bytes=LYAPUNOV_BYTES_PER_STEP, what="the map steps with their Jacobians, all held")
    st = _as_start(start)
    res = mp.run(gamma, 1, transient, st)
    nan2 = (math.nan, math.nan)
    if not res.ok or len(res.impacts) == 0:
        return Lyapunov(gamma=gamma, exponents=nan2, n_steps=0, kind_counts={}, resets=0, bouncing_exponents=nan2,
                        sum_law=None, status=Status.FAILED, message=f"run failed: {res.message}", engine=mp.name,
                        effects=mp.effects, start=st)
    x = (float(res.impacts.phase[-1]), float(res.impacts.v_rel[-1]))
    return exponents_from_state(mp, gamma, x, n_steps, blocks=blocks, start=st, transient=transient)


def exponents_from_state(mp, gamma: float, x, n_steps: int, *, blocks: int = LYAPUNOV_BLOCKS, start=None,
                         transient: int = 0) -> Lyapunov:
    """The exponents of ``n_steps`` map steps from the map state ``x`` = (φ rad, w⁻ g/ω) on the map ``mp``
    (:func:`dynsys.orbits.returnmap.mapper`), with block errors (module docstring)."""
    st = start if start is not None else Start(phase=float(x[0]))
    nan2 = (math.nan, math.nan)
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
    bounds = _block_bounds(n, blocks)
    s1, s2, parts = _qr_logs(J, bounds)
    first = s1 >= s2  # which R diagonal is the larger exponent (sorted, as the overall pair)
    lam = tuple(sorted((s1 / n, s2 / n), reverse=True))
    blk = tuple(((p1, p2) if first else (p2, p1)) for p1, p2 in parts)
    lengths = [bounds[k + 1] - bounds[k] for k in range(len(bounds) - 1)]
    blk = tuple((a / L, b / L) for (a, b), L in zip(blk, lengths))
    se = nan2
    sum_se = math.nan
    if len(blk) >= 2:
        se = (_mean_se([b[0] for b in blk])[1], _mean_se([b[1] for b in blk])[1])
        sum_se = _mean_se([b[0] + b[1] for b in blk])[1]
    import numpy as np

    bounce = np.frombuffer(ms.kind.encode("ascii"), dtype=np.uint8) == ord("I")
    nb = int(np.count_nonzero(bounce))
    if nb == n:
        b_lam = lam
    elif nb:
        b1, b2 = _qr_logs(np.asarray(J)[bounce])
        b_lam = tuple(sorted((b1 / nb, b2 / nb), reverse=True))
    else:
        b_lam = nan2
    r = mp.restitution
    sum_law = None
    area = 2.0 * math.log(r) if r > 0.0 else None
    check = None
    if resets == 0 and r > 0.0 and ms.relative_velocity[-1] != 0.0:
        sum_law = 2.0 * math.log(r) + math.log(abs(x[1] / ms.relative_velocity[-1])) / n
        if math.isfinite(sum_se):
            check = bool(abs(lam[0] + lam[1] - area) <= AREA_CHECK_SIGMAS * sum_se + 1e-12 * abs(area))
    notes = []
    if resets:
        notes.append(f"{resets} of {n} steps end at rest ({counts['S']} S, {counts['C']} C): their Jacobian is zero, "
                     "a perturbation is forgotten there, so the exponents are -inf (superstable); "
                     "bouncing_exponents are those of the steps in between")
    if r == 0.0 and not resets:
        notes.append("r = 0: the map forgets w⁻ (rank-1 Jacobians), λ₂ = -inf")
    if math.isfinite(se[0]):
        notes.append(f"standard errors from {len(blk)} blocks of {lengths[0]} steps: λ₁ ± {se[0]:.2g}"
                     + (f", λ₂ ± {se[1]:.2g}" if math.isfinite(se[1]) else ""))
    if check is not None:
        notes.append(f"λ₁ + λ₂ = {lam[0] + lam[1]:.6g} ± {sum_se:.2g} against the area contraction 2 ln r = "
                     f"{area:.6g}: {'agrees' if check else 'DISAGREES'}")
    notes.append(f"from {('rest at phase %g rad' % st.phase) if st.on_plate else 'the given start'} after "
                 f"{transient} transient impacts: the exponents of the attractor reached from this start")
    message = "; ".join(([message] if message else []) + notes)
    return Lyapunov(gamma=gamma, exponents=lam, n_steps=n, kind_counts=counts, resets=resets,
                    bouncing_exponents=b_lam, sum_law=sum_law, status=status, message=message, engine=mp.name,
                    effects=mp.effects, start=st, standard_errors=se, blocks=len(blk), block_exponents=blk,
                    sum_standard_error=sum_se, area_contraction=area, area_check=check)
