"""One impact-map step with its derivatives: the one map for every closed-form effect.

The state is the impact itself, ``x = (φ, w⁻)``: the phase (rad) at which the ball
meets the plate and its landing relative velocity ``w⁻ = V⁻ - u`` (g/ω, <= 0).
:func:`step_core` applies the impact law ``w⁺ = -r w⁻`` and the take-off window
rule (:func:`dynsys.model.hybrid.departs_immediately`), the chatter rule
(:mod:`dynsys.model.chatter`) and the closed-form flight
(:func:`dynsys.step.flight.land_core`), and returns the next impact.  A step is
one of (its letter in orbit patterns):

* ``I`` — the ball leaves at ``φ`` with ``w0 = w⁺`` (inside the take-off window,
  Γ sin φ > 1: the paper's *instantaneous* collision; or, for r > 0, a rebound whose
  hops do not accumulate before the next take-off instant);
* ``S`` — it sticks at once (``w⁺ = 0`` outside the window: r = 0, the paper's
  sticking collision) and leaves at the next take-off instant tau_s, Eq. (1);
* ``C`` — r > 0, outside the window: its hops accumulate before tau_s (a Zeno
  sequence; the jump to the accumulation point is rigorous to
  :data:`dynsys.model.chatter.CHATTER_TOL`), then it sticks and leaves at tau_s.

The paper's completely inelastic map (r = 0) is the same map on the subspace
where ``w⁺ = 0``: nothing depends on w⁻ there, so its second Jacobian column is 0.

Derivatives
-----------
Implicit differentiation of the landing condition ``h(Δ; φ0, w0, Γ) = 0``
(Eqs. (3)/(10), gap form of :mod:`dynsys.step.flight`) for a flight from departure
phase φ0 with relative velocity w0, flight time Δ, landing velocity w' (< 0),
``a0 = Γ sin φ0 - 1`` and ``a1 = Γ sin(φ0 + Δ) - 1``::

    ∂φ'/∂φ0 = (w0 + Δ a0)/w'                 ∂φ'/∂w0 = -Δ/w'
    ∂φ'/∂Γ  = -(sin φ0 (1 - cos Δ) + cos φ0 (Δ - sin Δ))/w'
    ∂w'/∂φ0 = Γ(sin φ' - sin φ0) + a1 (∂φ'/∂φ0 - 1)
    ∂w'/∂w0 = 1 + a1 ∂φ'/∂w0                 ∂w'/∂Γ  = cos φ0 - cos φ' + a1 ∂φ'/∂Γ

For an ``I`` step φ0 = φ and w0 = -r w⁻, so the Jacobian of (φ, w⁻) -> (φ', w⁻') is
``[[∂φ'/∂φ0, -r ∂φ'/∂w0], [∂w'/∂φ0, -r ∂w'/∂w0]]`` (``det = r² w⁻/w⁻'``: Liouville on
the section h = 0), and the derivative with respect to r is ``-w⁻ (∂φ'/∂w0,
∂w'/∂w0)``.  ``S`` and ``C`` steps leave at tau_s whatever the input: their
Jacobian is zero; their Γ-derivative follows tau_s(Γ) = arcsin(1/Γ)
(``d tau_s/dΓ = -1/(Γ sqrt(Γ²-1))``, and ∂φ'/∂φ0 = 0 there since a0 = 0 = w0).
Units: phases and times rad, velocities g/ω; derivatives in those units.

Forms
-----
:func:`step_core`, :func:`compose_core` and :func:`run_core` are plain float
arithmetic with bounded loops, so the same source runs as Python and compiled
(:mod:`dynsys.step.compiled` jits it unchanged with numba); :func:`step` wraps
the core into a :class:`MapStep`.
"""

from __future__ import annotations

import dataclasses
import math

from dynsys._forms import rebind
from dynsys.model.chatter import CHATTER_TOL, HOPS_BOUND, HOPS_CHATTER, HOPS_LEFT, MAX_CHATTER_IMPACTS, hops_core
from dynsys.model.hybrid import TWO_PI, excess_acceleration, next_takeoff_split, reduce_phase, takeoff_phase
from dynsys.model.hybrid import departs_immediately as departs
from dynsys.step.flight import NO_LANDING, land_core, s_minus_sin
from dynsys.step.impact import INELASTIC

__all__ = [
    "KIND_I",
    "KIND_S",
    "KIND_C",
    "KIND_HOP",
    "KIND_LETTERS",
    "STEP_OK",
    "STEP_NO_LANDING",
    "STEP_CHATTER_BOUND",
    "STEP_HOP_FAILED",
    "STEP_MESSAGES",
    "MapStep",
    "MapSteps",
    "correct_core",
    "map_steps_record",
    "steps_record",
    "failed_step",
    "flight_derivatives",
    "no_derivatives",
    "step_core",
    "compose_core",
    "run_core",
    "lanes_core",
    "starts_core",
    "settle_core",
    "advance",
    "first_impact",
    "kernel_hops",
    "kernel_hop",
    "step",
    "derivatives",
    "pattern_of",
]

KIND_I: int = 0
"""Step kind ``I``: leaves at the impact phase (instantaneous, or a rebound that does not chatter)."""
KIND_S: int = 1
"""Step kind ``S``: sticks at once (w⁺ = 0 outside the take-off window), leaves at tau_s."""
KIND_C: int = 2
"""Step kind ``C``: the rebound's hops accumulate (chatter), then it sticks and leaves at tau_s."""
KIND_HOP: int = 3
"""Impact kind in run records only: an exact hop inside a chatter (letter ``c``)."""
KIND_LETTERS: str = "ISCc"
"""Letter of each kind code (orbit patterns use I, S, C; run records also c)."""

STEP_OK: int = 0
"""Outcome code of :func:`step_core`: the step is computed."""
STEP_NO_LANDING: int = 1
"""Outcome code: the landing solve found no landing (never expected; reported)."""
STEP_CHATTER_BOUND: int = 2
"""Outcome code: a chatter reached its bound of exact hops."""
STEP_HOP_FAILED: int = 3
"""Outcome code: a hop's flight failed."""
STEP_MESSAGES: tuple[str, ...] = ("", "no landing found before the parabola passed -Γ",
                                  "chatter bound of exact hops reached", "a hop's landing solve failed")
"""The message of each outcome code."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class MapStep:
    """One application of the impact map ``(φ, w⁻) -> (φ', w⁻')`` (every engine's ``map_step``).

    Attributes
    ----------
    ok : bool
        False if the landing solve, a chatter or the engine run failed (``message``).
    phase : float
        Phase of the next impact, mod 2π, rad.
    cycles : int
        Whole plate cycles from the input impact to the next one (the next impact is
        at absolute phase ``2π·cycles + phase`` when the input is at its phase in [0, 2π)).
    relative_velocity : float
        Landing relative velocity ``w⁻' = V⁻ - u`` of the next impact (<= 0), g/ω.
    flight_time : float
        Duration Δ of the flight that ends at the next impact, rad.
    kind : str
        ``"I"``, ``"S"`` or ``"C"`` (module docstring).
    stuck : bool
        The input collision ends at rest on the plate (``S`` or ``C``).
    stick_time : float
        Time from the input impact to the departure that follows, rad: 0 for ``I``;
        for ``C`` it includes the chatter (``accumulation_time``) and the rest after it.
    departure_phase : float
        Phase of the departure (mod 2π), rad: the input phase, or tau_s.
    derivative, derivative_w : float
        ∂φ'/∂φ (rad/rad) and ∂φ'/∂w⁻ (rad per g/ω).
    velocity_derivative, velocity_derivative_w : float
        ∂w⁻'/∂φ (g/ω per rad) and ∂w⁻'/∂w⁻.
    derivative_gamma, velocity_derivative_gamma : float
        ∂φ'/∂Γ (rad) and ∂w⁻'/∂Γ (g/ω) at fixed (φ, w⁻).
    derivative_r, velocity_derivative_r : float
        ∂φ'/∂r (rad) and ∂w⁻'/∂r (g/ω) at fixed (φ, w⁻) (nonzero only for ``I``).
    hops : int
        Exact hops computed before a chatter's jump (0 unless ``C``).
    accumulation_time : float
        Time from the input impact to the accumulation point, rad (NaN unless ``C``).
    accumulation_error : float
        Rigorous bound (C2) on it, rad (NaN unless ``C``).
    grazing : bool
        The next landing is tangential (w⁻' = 0 to rounding, or at a minimum of the gap).
    message : str
    """

    ok: bool
    phase: float
    cycles: int
    relative_velocity: float
    flight_time: float
    stuck: bool
    stick_time: float
    departure_phase: float
    derivative: float
    velocity_derivative: float
    derivative_w: float = 0.0
    velocity_derivative_w: float = 0.0
    derivative_gamma: float = math.nan
    velocity_derivative_gamma: float = math.nan
    derivative_r: float = 0.0
    velocity_derivative_r: float = 0.0
    kind: str = ""
    hops: int = 0
    accumulation_time: float = math.nan
    accumulation_error: float = math.nan
    grazing: bool = False
    message: str = ""

    def __post_init__(self):
        if not self.kind:
            object.__setattr__(self, "kind", "S" if self.stuck else "I")

    @property
    def jacobian(self):
        """2x2 Jacobian of (φ, w⁻) -> (φ', w⁻') (rows φ', w⁻'; columns φ, w⁻)."""
        import numpy as np

        return np.array([[self.derivative, self.derivative_w], [self.velocity_derivative, self.velocity_derivative_w]])

    @property
    def state(self) -> tuple[float, float]:
        """The next impact as a map state ``(phase rad, w⁻ g/ω)``."""
        return (self.phase, self.relative_velocity)

    def __repr__(self) -> str:
        if not self.ok:
            return f"MapStep(failed: {self.message})"
        extra = f", {self.hops} hops" if self.kind == "C" else ""
        return (f"MapStep({self.kind}{extra} -> phase {self.phase:.12g} rad (+{self.cycles} cycles), "
                f"w⁻ {self.relative_velocity:.12g} g/ω, dφ'/dφ {self.derivative:.6g})")


def failed_step(message: str, *, stuck: bool = False, stick_time: float = math.nan,
                departure_phase: float = math.nan, kind: str = "") -> MapStep:
    """A :class:`MapStep` with ``ok=False`` and NaN numbers (one place for the failure shape)."""
    nan = math.nan
    return MapStep(ok=False, phase=nan, cycles=0, relative_velocity=nan, flight_time=nan, stuck=stuck,
                   stick_time=stick_time, departure_phase=departure_phase, derivative=nan,
                   velocity_derivative=nan, kind=kind, message=message)


# -----------------------------------------------------------------------------
# the core (plain arithmetic: runs as Python and compiled)
# -----------------------------------------------------------------------------


def flight_derivatives(gamma, dep, w0, delta, w1):
    """Derivatives of one flight's landing (module docstring), plain arithmetic.

    Returns ``(φ'_φ0, φ'_w0, φ'_Γ, w'_φ0, w'_w0, w'_Γ)`` for a flight from phase
    ``dep`` (rad) with relative velocity ``w0`` (g/ω), landing after ``delta`` (rad)
    with ``w1`` (g/ω).  A grazing landing (w1 = 0) is not differentiable: ±inf and NaN.
    """
    a0 = excess_acceleration(dep, gamma)
    if w1 == 0.0:
        inf = -math.copysign(math.inf, w0 + delta * a0) if delta > 0.0 else math.nan
        return inf, math.inf, math.inf, math.nan, math.nan, math.nan
    land_ph = dep + delta
    a = (w0 + delta * a0) / w1
    sin_d, cos_d = math.sin(dep), math.cos(dep)
    half = math.sin(0.5 * delta)
    h_gamma = sin_d * 2.0 * half * half + cos_d * s_minus_sin(delta)  # ∂h/∂Γ, cancellation-free
    a_w0 = -delta / w1
    a_gamma = -h_gamma / w1
    a1 = excess_acceleration(land_ph, gamma)
    b = -gamma * sin_d - (a - 1.0) + gamma * math.sin(land_ph) * a
    b_w0 = 1.0 + a1 * a_w0
    b_gamma = cos_d - math.cos(land_ph) + a1 * a_gamma
    return a, a_w0, a_gamma, b, b_w0, b_gamma


def no_derivatives(gamma, dep, w0, delta, w1):
    """Six zeros in place of :func:`flight_derivatives`, for iterations that want only the states.

    ``rebind(settle_core, flight_derivatives=no_derivatives)`` (the census core of
    :mod:`dynsys.step.compiled`) is the same source with the derivative columns left at 0:
    the states, kinds and outcomes are those of :func:`step_core` bit for bit (no state
    depends on a derivative), at ~20 % less cost per step.
    """
    return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


def kernel_hop(t, w0, gamma, tau_s):
    """One exact hop of the closed-form flight from contact at phase t (rad, reduced): (ok, Δ, w⁻')."""
    code, s, w, _grazing = land_core(gamma, t, 0.0, w0, tau_s)
    return code != NO_LANDING, s, min(w, 0.0)


kernel_hops = rebind(hops_core, hop=kernel_hop)
"""The chatter rule's hops on the closed-form flight (:func:`~dynsys.model.chatter.hops_core` with
``hop`` = :func:`kernel_hop`)."""

HOP_BUFFER: int = 64
"""Hops of a sequence that leaves kept for the map steps after it (:func:`compose_core`): with
r > 0 an impact outside the window can start a run of hops that do not accumulate; the step
from each of them would follow the rest of the run again (quadratic cost), so the iterating
cores take them from the first scan (the same numbers: :func:`~dynsys.model.chatter.hops_core`
restarts every hop from its own impact)."""

def step_core(phase, w_minus, gamma, tau_s, r, tol, max_hops, hopbuf):
    """One step of the impact map as plain arithmetic (the one definition; module docstring).

    The take-off window rule is the global ``departs(phase, gamma, tau_s) -> bool``
    (:func:`~dynsys.model.hybrid.departs_immediately`; a custom
    :class:`~dynsys.step.impact.ImpactLaw` rebinds it, ``dynsys._forms.rebind``).

    Parameters
    ----------
    phase : float
        Impact phase φ in [0, 2π), rad.
    w_minus : float
        Landing relative velocity w⁻ (g/ω); used only with r > 0.
    gamma, tau_s : float
        Γ and its take-off phase (rad).
    r : float
        Restitution in [0, 1).
    tol : float
        Chatter error bound accepted, rad.
    max_hops : int
        Bound on exact hops of one chatter.
    hopbuf : ndarray
        Shape (4, H): the hops of a sequence that leaves are written there
        (:func:`~dynsys.model.chatter.hops_core`); H = 0 keeps none.

    Returns
    -------
    tuple
        ``(code, kind, phase', cycles, w⁻', Δ, stick_time, departure_phase,
        J00, J01, J10, J11, G0, G1, R0, R1, hops, accumulation_time,
        accumulation_error, grazing, sequence)``: outcome code (:data:`STEP_OK`,
        ...), kind code (:data:`KIND_I`, ...), the next impact, the Jacobian rows
        (φ', w⁻') by columns (φ, w⁻), the Γ and r derivative columns, the chatter
        data, and the number of hops of a sequence that leaves now in ``hopbuf``
        (0 if none is there to reuse).
    """
    nan = math.nan
    w_plus = -r * w_minus if (r > 0.0 and w_minus < 0.0) else 0.0
    kind = KIND_I
    k0 = 0
    dep = phase
    stick = 0.0
    w0 = 0.0
    hops = 0
    acc = nan
    err = nan
    seq = 0
    if departs(phase, gamma, tau_s):
        w0 = w_plus
    elif w_plus > 0.0:
        out, n, cyc, t_last, _, acc_t, e, first_d, first_w = kernel_hops(phase, w_minus, gamma, tau_s, r, tol,
                                                                         max_hops, hopbuf, 0)
        if out == HOPS_LEFT:
            # the step is the first hop, already solved (the same landing solve, the same bits)
            w0 = w_plus
            if 1 < n <= hopbuf.shape[1]:
                seq = n
            return _finish(KIND_I, phase, w_minus, gamma, r, 0, phase, 0.0, w0, first_d, first_w,
                           first_w == 0.0, 0, nan, nan, seq)
        if out == HOPS_CHATTER:
            kind = KIND_C
            k, ts = next_takeoff_split(t_last, gamma, tau_s)
            k0, dep = cyc + k, ts
            stick = (k0 * TWO_PI + ts) - phase  # impact to departure (the records' convention)
            hops, acc, err = n, (cyc * TWO_PI + acc_t) - phase, e
        else:
            code = STEP_CHATTER_BOUND if out == HOPS_BOUND else STEP_HOP_FAILED
            return (code, KIND_C, nan, 0, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan,
                    n, nan, nan, False, 0)
    else:
        kind = KIND_S
        k0, dep = next_takeoff_split(phase, gamma, tau_s)
        stick = (k0 * TWO_PI - phase) + dep
    code, s, w, grazing = land_core(gamma, dep, 0.0, w0, tau_s)
    if code == NO_LANDING:
        return (STEP_NO_LANDING, kind, nan, 0, nan, nan, stick, dep, nan, nan, nan, nan, nan, nan, nan, nan,
                hops, acc, err, False, 0)
    return _finish(kind, phase, w_minus, gamma, r, k0, dep, stick, w0, s, w, grazing, hops, acc, err, 0)


def _finish(kind, phase, w_minus, gamma, r, k0, dep, stick, w0, s, w, grazing, hops, acc, err, seq):
    """The step's tuple from its flight (departure dep with w0, duration s, landing w): derivatives."""
    k1, nxt = reduce_phase(dep + s)
    a, a_w0, a_g, b, b_w0, b_g = flight_derivatives(gamma, dep, w0, s, w)
    if kind == KIND_I:
        j00, j01, j10, j11 = a, -r * a_w0, b, -r * b_w0
        if r == 0.0:
            j01, j11 = 0.0, 0.0
        g0, g1 = a_g, b_g
        r0, r1 = -w_minus * a_w0, -w_minus * b_w0
    else:
        # leaves at tau_s(Γ): the input is forgotten; Γ moves the departure too
        dts = -1.0 / (gamma * math.sqrt((gamma - 1.0) * (gamma + 1.0)))
        j00 = j01 = j10 = j11 = 0.0
        g0, g1 = a_g + a * dts, b_g + b * dts
        r0 = r1 = 0.0
    graze = grazing or w == 0.0
    return (STEP_OK, kind, nxt, k0 + k1, w, s, stick, dep, j00, j01, j10, j11, g0, g1, r0, r1,
            hops, acc, err, graze, seq)


def cached_step(hopbuf, j, gamma, r):
    """The map step from hop j - 1 of the sequence in ``hopbuf`` to hop j (j >= 1): :func:`step_core`'s tuple.

    Exactly what :func:`step_core` computes from that impact: the hop starts at its
    impact's reduced phase, and the rest of the sequence is the same scan
    (:func:`~dynsys.model.chatter.hops_core`), which leaves at its end.
    """
    ph = hopbuf[0, j - 1]
    wm = hopbuf[1, j - 1]
    wl = hopbuf[1, j]
    return _finish(KIND_I, ph, wm, gamma, r, 0, ph, 0.0, -r * wm, hopbuf[3, j], wl, wl == 0.0, 0, math.nan,
                   math.nan, 0)


def advance(ph, w, gamma, tau_s, r, tol, max_hops, hopbuf, pend, pend_n):
    """The next step of an iteration of the map: ``(step_core's tuple, pend, pend_n)``.

    ``pend`` is the next cached hop of a sequence that leaves (:data:`HOP_BUFFER`), and
    ``pend_n`` the hops in the buffer: while one is pending its step is taken from the
    buffer (:func:`cached_step`, the same numbers), else :func:`step_core` runs (and may
    fill the buffer).  Start an iteration with ``pend = pend_n = 0``.
    """
    if pend > 0 and pend < pend_n:
        return cached_step(hopbuf, pend, gamma, r), pend + 1, pend_n
    out = step_core(ph, w, gamma, tau_s, r, tol, max_hops, hopbuf)
    if out[20] > 1:
        return out, 1, out[20]
    return out, 0, 0


def first_impact(gamma, tau_s, phase, height, w0):
    """The first impact of a ball at ``phase`` (rad, reduced) with gap ``height`` and relative velocity ``w0``.

    ``height <= 0`` with ``w0 <= 0`` is at rest on the plate (it leaves at once inside
    the take-off window, else at the next take-off instant).  Returns ``(code, phase',
    w⁻')``: :data:`STEP_OK` or :data:`STEP_NO_LANDING`, the impact's phase mod 2π (rad)
    and landing relative velocity (g/ω).
    """
    p, h, wp = phase, height, w0
    if h <= 0.0 and wp <= 0.0:
        h, wp = 0.0, 0.0
        if not departs(p, gamma, tau_s):
            _k, p = next_takeoff_split(p, gamma, tau_s)
    code, s, w, _g = land_core(gamma, p, h, wp, tau_s)
    if code == NO_LANDING:
        return STEP_NO_LANDING, math.nan, math.nan
    _, ph = reduce_phase(p + s)
    return STEP_OK, ph, min(w, 0.0)


def compose_core(phase, w_minus, gamma, tau_s, r, tol, max_hops, m, hopbuf,
                 out_ph, out_w, out_cy, out_fl, out_kind, out_hops, out_stick, out_dep, out_grz, out_jac):
    """``m`` steps of the map from (phase, w⁻) with the product of their derivatives (plain arithmetic).

    Step ``i`` writes the impact it reaches to ``out_ph[i]`` (phase mod 2π, rad),
    ``out_w[i]`` (w⁻, g/ω), ``out_cy[i]`` (cycles of the step), ``out_fl[i]``
    (flight, rad), ``out_kind[i]``, ``out_hops[i]``, ``out_stick[i]`` (rad),
    ``out_dep[i]`` (departure phase, rad), ``out_grz[i]``, and its own Jacobian
    entries to ``out_jac[i, 0:8]`` (J00, J01, J10, J11, G0, G1, R0, R1; an array of
    shape (0, 8) skips them).  ``hopbuf`` (4, :data:`HOP_BUFFER`) holds the hops of
    a sequence that leaves, whose steps are taken from it.

    Returns
    -------
    tuple
        ``(code, n_done, M00, M01, M10, M11, P0, P1, Q0, Q1, total_cycles)``: the
        outcome of the last step computed, the steps done, the monodromy matrix
        M = J_m ··· J_1, and the Γ and r derivative columns of the m-fold map
        (``P_i = J_i P_{i-1} + G_i``).
    """
    m00, m01, m10, m11 = 1.0, 0.0, 0.0, 1.0
    p0 = p1 = q0 = q1 = 0.0
    cycles = 0
    ph, w = phase, w_minus
    keep_jac = out_jac.shape[0] > 0
    pend, pend_n = 0, 0  # the next cached hop, and the hops in the buffer
    for i in range(m):
        out, pend, pend_n = advance(ph, w, gamma, tau_s, r, tol, max_hops, hopbuf, pend, pend_n)
        (code, kind, nxt, cyc, wn, fl, stick, dep, j00, j01, j10, j11, g0, g1, r0, r1, hops, _acc, _err,
         grz, _seq) = out
        if code != STEP_OK:
            return code, i, m00, m01, m10, m11, p0, p1, q0, q1, cycles
        out_ph[i] = nxt
        out_w[i] = wn
        out_cy[i] = cyc
        out_fl[i] = fl
        out_kind[i] = kind
        out_hops[i] = hops
        out_stick[i] = stick
        out_dep[i] = dep
        out_grz[i] = grz
        if keep_jac:
            out_jac[i, 0] = j00
            out_jac[i, 1] = j01
            out_jac[i, 2] = j10
            out_jac[i, 3] = j11
            out_jac[i, 4] = g0
            out_jac[i, 5] = g1
            out_jac[i, 6] = r0
            out_jac[i, 7] = r1
        n00 = j00 * m00 + j01 * m10
        n01 = j00 * m01 + j01 * m11
        n10 = j10 * m00 + j11 * m10
        n11 = j10 * m01 + j11 * m11
        m00, m01, m10, m11 = n00, n01, n10, n11
        p0, p1 = j00 * p0 + j01 * p1 + g0, j10 * p0 + j11 * p1 + g1
        q0, q1 = j00 * q0 + j01 * q1 + r0, j10 * q0 + j11 * q1 + r1
        cycles += cyc
        ph, w = nxt, wn
    return STEP_OK, m, m00, m01, m10, m11, p0, p1, q0, q1, cycles


def run_core(gamma, tau_s, r, tol, max_hops, ph0, k0, h0, w0, on_plate, landing_start, transient,
             max_cycles, out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, hopbuf):
    """Impacts of one run from a start (plain arithmetic; the kernel engine's run and the lanes).

    Every landing is an impact, including each exact hop of a chatter (kind
    :data:`KIND_HOP`, letter ``c``; the first impact of the chatter is ``C``).

    Parameters
    ----------
    gamma, tau_s, r, tol, max_hops
        As :func:`step_core` (and its window rule ``departs``).
    ph0, k0 : float, int
        Start phase in [0, 2π) (rad) and its whole cycles.
    h0, w0 : float
        Start gap (g/ω²) and relative velocity (g/ω) of a flying start.
    on_plate : bool
        At rest on the plate (departs at once, or sticks until tau_s).
    landing_start : bool
        The start is an impact (h0 = 0, w0 < 0): the law applies at once.
    transient : int
        Impacts computed and not recorded.
    max_cycles : float
        Bound on plate cycles from the start.
    out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep : ndarray
        Filled for recorded impact i: phase mod 2π (rad), cycle, w⁻ (g/ω), kind
        code, the flight ending there (rad; NaN for a landing start), the time
        from the impact to the departure that follows (rad: 0 for ``I``, to tau_s
        for ``S``, the ``C`` of a chatter without exact hops and a chatter's last
        hop), and that departure's phase (rad).
    out_ch : ndarray
        Shape (n, 4); row i for a recorded ``C`` impact: hops, accumulation phase
        (absolute, rad), its bound (rad), take-off phase (absolute, rad); else NaN.
    hopbuf : ndarray
        Shape (4, n + 1): scratch for the hops of a sequence (written at the run's
        own indices, then copied into the records).

    Returns
    -------
    tuple
        ``(code, n_recorded, computed, cycles_elapsed, bound)``: outcome code
        (:data:`STEP_OK` or the failing one), impacts recorded, impacts computed,
        plate cycles from the start to the last impact, and ``1`` if ``max_cycles``
        ended the run.
    """
    nan = math.nan
    n_out = out_ph.shape[0]
    total = transient + n_out
    done = 0  # impacts computed (the index of the next one)
    t, cyc = ph0, k0  # the pending departure (frame: cycle cyc, phase t)
    dep_h, dep_w = h0, w0
    t_start = k0 * TWO_PI + ph0
    pending_impact = False
    imp_ph, imp_w = 0.0, 0.0
    last_fl = nan
    if landing_start:
        pending_impact, imp_ph, imp_w = True, ph0, w0
    elif on_plate:
        dep_h, dep_w = 0.0, 0.0
        if not departs(t, gamma, tau_s):
            k, t = next_takeoff_split(t, gamma, tau_s)
            cyc += k
    for _ in range(2 * total + 2):  # bounded: every pass records at least one impact
        if done >= total:
            break
        if not pending_impact:
            # fly from the pending departure
            if (cyc * TWO_PI + t - t_start) / TWO_PI > max_cycles:
                return STEP_OK, _n_rec(done, transient, n_out), done, max_cycles, 1
            code, s, wl, _g = land_core(gamma, t, dep_h, dep_w, tau_s)
            if code == NO_LANDING:
                return (STEP_NO_LANDING, _n_rec(done, transient, n_out), done,
                        (cyc * TWO_PI + t - t_start) / TWO_PI, 0)
            k, ph = reduce_phase(t + s)
            if ((cyc + k) * TWO_PI + ph - t_start) / TWO_PI > max_cycles:
                return STEP_OK, _n_rec(done, transient, n_out), done, max_cycles, 1
            cyc += k
            imp_ph, imp_w, last_fl = ph, min(wl, 0.0), s
        # the impact at (cyc, imp_ph) with w⁻ = imp_w: the law
        pending_impact = False
        w_plus = -r * imp_w if (r > 0.0 and imp_w < 0.0) else 0.0
        i = done - transient
        if departs(imp_ph, gamma, tau_s):
            _record(out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, i,
                    imp_ph, cyc, imp_w, KIND_I, last_fl, 0.0, imp_ph)
            done += 1
            t, dep_h, dep_w = imp_ph, 0.0, w_plus
        elif w_plus > 0.0:
            # the hops go to the run's own indices after this impact: i+1, i+2, ...
            out, n, c_last, t_last, w_last, acc_t, e, _, _ = kernel_hops(imp_ph, imp_w, gamma, tau_s, r, tol,
                                                                         max_hops, hopbuf, i + 1)
            if out == HOPS_LEFT:
                # every hop of a sequence that leaves is an ordinary impact (their scans would
                # end at the same hop): record them at once; the last one is the next impact
                _record(out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, i,
                        imp_ph, cyc, imp_w, KIND_I, last_fl, 0.0, imp_ph)
                done += 1
                _copy_hops(hopbuf, out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, i + 1,
                           n - 1, cyc, KIND_I, -1.0, 0.0)
                done += n - 1
                cyc += c_last
                pending_impact, imp_ph, imp_w = True, t_last, w_last
                last_fl = hopbuf[3, i + n] if 0 <= i + n < hopbuf.shape[1] else nan
                continue
            if out != HOPS_CHATTER:
                _record(out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, i,
                        imp_ph, cyc, imp_w, KIND_C, last_fl, nan, nan)
                done += 1
                _copy_hops(hopbuf, out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, i + 1, n,
                           cyc, KIND_HOP, -1.0, 0.0)
                done += n
                code = STEP_CHATTER_BOUND if out == HOPS_BOUND else STEP_HOP_FAILED
                return (code, min(_n_rec(done, transient, n_out), n_out), min(done, total),
                        ((cyc + c_last) * TWO_PI + t_last - t_start) / TWO_PI, 0)
            k, ts = next_takeoff_split(t_last, gamma, tau_s)
            takeoff = (c_last + k) * TWO_PI + ts  # in the frame of the impact's cycle
            _record(out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, i,
                    imp_ph, cyc, imp_w, KIND_C, last_fl, takeoff - imp_ph if n == 0 else 0.0,
                    ts if n == 0 else imp_ph)
            if 0 <= i < n_out:
                out_ch[i, 0] = n
                out_ch[i, 1] = (cyc + c_last) * TWO_PI + acc_t
                out_ch[i, 2] = e
                out_ch[i, 3] = (cyc + c_last + k) * TWO_PI + ts
            done += 1
            _copy_hops(hopbuf, out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, i + 1, n,
                       cyc, KIND_HOP, takeoff, ts)
            done += n
            cyc += c_last + k
            t, dep_h, dep_w = ts, 0.0, 0.0
            last_fl = nan
        else:
            k, ts = next_takeoff_split(imp_ph, gamma, tau_s)
            _record(out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, i,
                    imp_ph, cyc, imp_w, KIND_S, last_fl, (k * TWO_PI - imp_ph) + ts, ts)
            done += 1
            cyc += k
            t, dep_h, dep_w = ts, 0.0, 0.0
    n_rec = _n_rec(done, transient, n_out)
    elapsed = (cyc * TWO_PI + t - t_start) / TWO_PI
    if n_rec > 0:
        # plate cycles up to the last impact (not the departure after it)
        elapsed = ((out_cy[n_rec - 1] * TWO_PI + out_ph[n_rec - 1]) - t_start) / TWO_PI
    return STEP_OK, n_rec, min(done, total), elapsed, 0


def _n_rec(done, transient, n_out):
    return min(max(done - transient, 0), n_out)


def lanes_core(gammas, r, tol, max_hops, ph0, k0, h0, w0, on_plate, landing_start, transient, max_cycles,
               out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, out_code, out_n, out_cycles,
               hopbuf):
    """:func:`run_core` for every lane (row i of the 2-D outputs at Γ = ``gammas[i]``), lane after lane.

    ``out_code``, ``out_n`` and ``out_cycles`` (length n_lanes) receive each lane's
    outcome code, impacts recorded and plate cycles; ``hopbuf`` (4, n + 1) is the
    lanes' shared scratch.  Returns the impacts computed.
    """
    done = 0
    for i in range(gammas.shape[0]):
        g = gammas[i]
        code, n_rec, computed, cycles, _bound = run_core(
            g, takeoff_phase(g), r, tol, max_hops, ph0, k0, h0, w0, on_plate, landing_start, transient, max_cycles,
            out_ph[i], out_cy[i], out_w[i], out_kind[i], out_fl[i], out_stick[i], out_dep[i], out_ch[i], hopbuf)
        out_code[i] = code
        out_n[i] = n_rec
        out_cycles[i] = cycles
        done += computed
    return done


def _wrapped(d):
    """A phase difference wrapped to [-π, π) (rad; numba has no math.fmod)."""
    return d - TWO_PI * math.floor((d + math.pi) / TWO_PI)


CORRECT_CONVERGED, CORRECT_STEP_FAILED, CORRECT_SINGULAR, CORRECT_NOT_CONVERGED, CORRECT_DOMAIN = 0, 1, 2, 3, 4
"""Outcomes of :func:`correct_core`."""


def correct_core(x0, x1, p, t0, t1, t2, which, gamma, r, tol_chatter, max_hops, m, tol, max_iter, hopbuf,
                 out_ph, out_w, out_cy, out_fl, out_kind, out_hops, out_stick, out_dep, out_grz, out_jac, res):
    """Newton corrector of pseudo-arclength continuation on ``P^m(x; p) - x = 0`` (plain arithmetic).

    The unknowns are u = (φ, w⁻, p), p = Γ (``which`` 0; ``gamma`` unused) or r
    (``which`` 1; ``r`` unused).  From the predicted point ``(x0, x1, p)`` Newton
    solves the periodicity equations with the arclength condition
    ``t·(u - u_pred) = 0`` (phase differences wrapped), or with p fixed when the
    tangent ``(t0, t1, t2)`` is zero.  The Jacobian is the composition's own
    (:func:`compose_core`: monodromy and Γ/r columns).  Converged when
    ``max(|F_φ|, |F_w|/max(1, |w⁻|)) <= tol`` and the last update is below ``1e3 tol``.

    ``res`` (12,) receives u (0:3), F (3:5), M (5:9), the parameter column (9:11)
    and the total cycles (11); the ``out_*`` arrays hold the m steps at u.

    Returns
    -------
    (int, int)
        The outcome (``CORRECT_*``) and the iterations taken.
    """
    fixed = t0 == 0.0 and t1 == 0.0 and t2 == 0.0
    u0, u1, u2 = x0, x1, p
    g, rr = gamma, r
    for it in range(max_iter + 1):
        if which == 0:
            g = u2
            if not g > 1.0:
                return CORRECT_DOMAIN, it
        else:
            rr = u2
            if not (rr >= 0.0 and rr < 1.0):
                return CORRECT_DOMAIN, it
        if not (u1 <= 0.0 and math.isfinite(u0) and math.isfinite(u1)):
            return CORRECT_DOMAIN, it
        ts = takeoff_phase(g)
        code, n, m00, m01, m10, m11, p0, p1, q0, q1, cyc = compose_core(
            u0, u1, g, ts, rr, tol_chatter, max_hops, m, hopbuf, out_ph, out_w, out_cy, out_fl, out_kind, out_hops,
            out_stick, out_dep, out_grz, out_jac)
        if code != STEP_OK:
            return CORRECT_STEP_FAILED, it
        f0 = _wrapped(out_ph[m - 1] - u0)
        f1 = out_w[m - 1] - u1
        c0, c1 = (p0, p1) if which == 0 else (q0, q1)
        res[0], res[1], res[2], res[3], res[4] = u0, u1, u2, f0, f1
        res[5], res[6], res[7], res[8], res[9], res[10], res[11] = m00, m01, m10, m11, c0, c1, cyc
        norm = max(abs(f0), abs(f1) / max(1.0, abs(u1)))
        if it == max_iter:
            return (CORRECT_CONVERGED if norm <= tol else CORRECT_NOT_CONVERGED), it
        a00, a01, a02 = m00 - 1.0, m01, c0
        a10, a11, a12 = m10, m11 - 1.0, c1
        if fixed:
            det = a00 * a11 - a01 * a10
            if det == 0.0 or not math.isfinite(det):
                return CORRECT_SINGULAR, it
            d0 = (-f0 * a11 + f1 * a01) / det
            d1 = (-f1 * a00 + f0 * a10) / det
            d2 = 0.0
        else:
            e = _wrapped(u0 - x0)
            b0, b1, b2 = -f0, -f1, -(t0 * e + t1 * (u1 - x1) + t2 * (u2 - p))
            # Cramer's rule on the 3×3 bordered system [J; t]
            det = (a00 * (a11 * t2 - a12 * t1) - a01 * (a10 * t2 - a12 * t0) + a02 * (a10 * t1 - a11 * t0))
            if det == 0.0 or not math.isfinite(det):
                return CORRECT_SINGULAR, it
            d0 = (b0 * (a11 * t2 - a12 * t1) - a01 * (b1 * t2 - a12 * b2) + a02 * (b1 * t1 - a11 * b2)) / det
            d1 = (a00 * (b1 * t2 - a12 * b2) - b0 * (a10 * t2 - a12 * t0) + a02 * (a10 * b2 - b1 * t0)) / det
            d2 = (a00 * (a11 * b2 - b1 * t1) - a01 * (a10 * b2 - b1 * t0) + b0 * (a10 * t1 - a11 * t0)) / det
        if not (math.isfinite(d0) and math.isfinite(d1) and math.isfinite(d2)):
            return CORRECT_SINGULAR, it
        if norm <= tol and max(abs(d0), abs(d1), abs(d2)) <= 1e3 * tol:
            return CORRECT_CONVERGED, it + 1
        _, u0 = reduce_phase(u0 + d0)
        u1 = u1 + d1
        u2 = u2 + d2
    return CORRECT_NOT_CONVERGED, max_iter


def starts_core(gamma, tau_s, r, tol, max_hops, ph0, w0, transient, hopbuf, out_ph, out_w, out_cy, out_kind,
                out_code):
    """Map states of many starts at one Γ (plain arithmetic; attractor censuses and basin images).

    Start i leaves the plate at phase ``ph0[i]`` (rad, reduced) with upward relative
    velocity ``w0[i] >= 0`` (g/ω; 0: at rest, leaving at once or at the next take-off).
    Its first landing is the first impact; ``transient`` map steps follow
    (:func:`step_core`, hop sequences reused as in :func:`compose_core`), then the
    next ``n`` states are written to row i: ``out_ph`` (phase mod 2π, rad),
    ``out_w`` (w⁻, g/ω), ``out_cy`` (cycles of the step that reached it),
    ``out_kind`` (kind code of that step).  ``out_code[i]`` is :data:`STEP_OK` or
    the first failure's code.  Returns the map steps computed.
    """
    n_starts = ph0.shape[0]
    n_rec = out_ph.shape[1]
    done = 0
    for i in range(n_starts):
        code, ph, w = first_impact(gamma, tau_s, ph0[i], 0.0, w0[i])
        if code != STEP_OK:
            out_code[i] = code
            _blank(out_ph, out_w, out_cy, out_kind, i, 0)
            continue
        out_code[i] = STEP_OK
        pend, pend_n = 0, 0
        for j in range(transient + n_rec):
            out, pend, pend_n = advance(ph, w, gamma, tau_s, r, tol, max_hops, hopbuf, pend, pend_n)
            done += 1
            if out[0] != STEP_OK:
                out_code[i] = out[0]
                _blank(out_ph, out_w, out_cy, out_kind, i, max(j - transient, 0))
                break
            ph, w = out[2], out[4]
            q = j - transient
            if q >= 0:
                out_ph[i, q] = ph
                out_w[i, q] = w
                out_cy[i, q] = out[3]
                out_kind[i, q] = out[1]
    return done


NOT_RUN: int = -1
"""``out_code`` of a start :func:`settle_core` did not run (or stopped, its ``stop`` flag set)."""

STOP_POLL: int = 1024
"""Map steps between two polls of :func:`settle_core`'s ``stop`` flag (~0.3 ms compiled)."""


def settle_core(gamma, tau_s, r, tol, max_hops, ph0, h0, w0, n_steps, max_m, settle_tol, settle_min, hopbuf, runs,
                out_ph, out_w, out_cy, out_kind, out_code, out_steps, out_period, stop):
    """Many starts at one Γ, each run until it repeats to rounding or for ``n_steps`` map steps (plain arithmetic).

    The per-start on-line reduction behind attractor censuses and basin images
    (:mod:`dynsys.orbits.attractors`): a start that has settled on a periodic
    orbit stops there (every further step would repeat it), and only the last
    ``K`` map states of each start are kept.

    Start i is the ball at phase ``ph0[i]`` (rad, reduced) with gap ``h0[i] >= 0``
    (g/ω²) and relative velocity ``w0[i]`` (g/ω); ``h0 == 0`` with ``w0 <= 0`` is at
    rest on the plate (it leaves at once inside the take-off window, else at the
    next take-off instant), as in :func:`starts_core`.  Its first landing is state
    0; map steps (:func:`step_core`, hop sequences reused as in
    :func:`compose_core`) follow.  After step j, ``runs[m]`` (m = 1 .. ``max_m``)
    counts the consecutive steps whose state lies within ``settle_tol`` of the state
    m steps earlier (phase difference wrapped to [0, π], rad; and
    ``|Δw⁻|/max(1, |w⁻|)``); the start stops at the first step where the smallest
    such m has ``runs[m] >= max(2m, settle_min)`` (three periods that agree), or
    after ``n_steps`` steps.  A step that ends at rest (``S``, ``C``) forgets its input
    (the ball leaves at tau_s at rest), so when two of them reach the same state
    (bit for bit) the motion from there is periodic exactly, with the steps between
    them as its period (which may exceed ``max_m``): the start stops then too.

    The states of row i are a ring: state j is at column ``j % K`` of ``out_ph``
    (phase mod 2π, rad), ``out_w`` (w⁻, g/ω), ``out_cy`` (cycles of the step that
    reached it; 0 for state 0) and ``out_kind`` (its kind code), with
    ``K = out_ph.shape[1] > max_m``.  ``out_steps[i]`` is the index of the last
    state (the steps taken), ``out_period[i]`` the period it settled with (0: it did
    not), ``out_code[i]`` :data:`STEP_OK` or the first failure's code (the states
    up to the failure are kept).  ``runs`` is scratch of length ``max_m + 1``.
    ``stop`` (an int64 array of length >= 1) is polled every :data:`STOP_POLL` steps: once
    another thread sets ``stop[0] != 0`` (a deadline, an interrupt) the start running and
    every later one get ``out_code`` = :data:`NOT_RUN` (nothing of them is kept).
    Returns the map steps computed.
    """
    n_starts = ph0.shape[0]
    K = out_ph.shape[1]
    pi = math.pi
    done = 0
    for i in range(n_starts):
        out_period[i] = 0
        out_steps[i] = 0
        if stop[0] != 0:
            for k in range(i, n_starts):
                out_code[k] = NOT_RUN
                out_steps[k] = 0
                out_period[k] = 0
            return done
        code, ph, w = first_impact(gamma, tau_s, ph0[i], h0[i], w0[i])
        if code != STEP_OK:
            out_code[i] = code
            _blank(out_ph, out_w, out_cy, out_kind, i, 0)
            continue
        out_code[i] = STEP_OK
        out_ph[i, 0] = ph
        out_w[i, 0] = w
        out_cy[i, 0] = 0
        out_kind[i, 0] = KIND_I
        for m in range(max_m + 1):
            runs[m] = 0
        reset_j, reset_ph, reset_w = -1, 0.0, 0.0
        pend, pend_n = 0, 0
        for j in range(1, n_steps + 1):
            if j % STOP_POLL == 0 and stop[0] != 0:
                for k in range(i, n_starts):
                    out_code[k] = NOT_RUN
                    out_steps[k] = 0
                    out_period[k] = 0
                return done
            out, pend, pend_n = advance(ph, w, gamma, tau_s, r, tol, max_hops, hopbuf, pend, pend_n)
            done += 1
            if out[0] != STEP_OK:
                out_code[i] = out[0]
                break
            ph, w = out[2], out[4]
            c = j % K
            out_ph[i, c] = ph
            out_w[i, c] = w
            out_cy[i, c] = out[3]
            out_kind[i, c] = out[1]
            out_steps[i] = j
            settled = 0
            if out[1] != KIND_I:
                if reset_j >= 0 and ph == reset_ph and w == reset_w:
                    settled = j - reset_j
                reset_j, reset_ph, reset_w = j, ph, w
            scale = max(1.0, -w)
            for m in range(1, max_m + 1):
                if m > j:
                    break
                q = c - m
                if q < 0:
                    q += K
                d = abs(ph - out_ph[i, q])
                if d > pi:
                    d = 2.0 * pi - d
                if d <= settle_tol and abs(w - out_w[i, q]) <= settle_tol * scale:
                    runs[m] += 1
                    if settled == 0 and runs[m] >= max(2 * m, settle_min):
                        settled = m
                else:
                    runs[m] = 0
            if settled > 0:
                out_period[i] = settled
                break
    return done


def _blank(out_ph, out_w, out_cy, out_kind, i, q0):
    for q in range(q0, out_ph.shape[1]):
        out_ph[i, q] = math.nan
        out_w[i, q] = math.nan
        out_cy[i, q] = 0
        out_kind[i, q] = 0


def _record(out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, i, ph, cyc, w, kind, fl,
            stick, dep):
    """Write recorded impact i (skipped when i is a transient impact or past the end)."""
    if 0 <= i < out_ph.shape[0]:
        out_ph[i] = ph
        out_cy[i] = cyc
        out_w[i] = w
        out_kind[i] = kind
        out_fl[i] = fl
        out_stick[i] = stick
        out_dep[i] = dep
        out_ch[i, 0] = math.nan
        out_ch[i, 1] = math.nan
        out_ch[i, 2] = math.nan
        out_ch[i, 3] = math.nan


def _copy_hops(hopbuf, out_ph, out_cy, out_w, out_kind, out_fl, out_stick, out_dep, out_ch, i0, n, cyc0,
               kind, takeoff, ts):
    """Records i0 .. i0+n-1 from the hops :func:`~dynsys.model.chatter.hops_core` wrote at those columns.

    The last hop of a chatter (``takeoff >= 0``: the take-off instant in the frame of
    the impact's cycle ``cyc0``) rests until it and departs at ``ts``.
    """
    n_out = out_ph.shape[0]
    for j in range(n):
        idx = i0 + j
        if idx >= n_out:
            break
        if idx < 0:
            continue
        ph = hopbuf[0, idx]
        c = hopbuf[2, idx]
        out_ph[idx] = ph
        out_cy[idx] = cyc0 + int(c)
        out_w[idx] = hopbuf[1, idx]
        out_kind[idx] = kind
        out_fl[idx] = hopbuf[3, idx]
        last = takeoff >= 0.0 and j == n - 1
        out_stick[idx] = takeoff - (c * TWO_PI + ph) if last else 0.0
        out_dep[idx] = ts if last else ph
        out_ch[idx, 0] = math.nan
        out_ch[idx, 1] = math.nan
        out_ch[idx, 2] = math.nan
        out_ch[idx, 3] = math.nan


# -----------------------------------------------------------------------------
# the Python face
# -----------------------------------------------------------------------------


_LETTER_CODES = None


_PATTERNS: dict = {}


def pattern_of(kinds) -> str:
    """Letters of a sequence of kind codes (``"ISC"``, ``"c"`` for a hop)."""
    raw = getattr(kinds, "tobytes", None)
    if raw is not None and len(kinds) <= 64:
        # the inner loops see the same few patterns over and over: remembered by their bytes
        key = (kinds.dtype.char, raw())
        hit = _PATTERNS.get(key)
        if hit is None:
            hit = _pattern_letters(kinds)
            if len(_PATTERNS) < 4096:
                _PATTERNS[key] = hit
        return hit
    return _pattern_letters(kinds)


def _pattern_letters(kinds) -> str:
    if len(kinds) <= 4:  # short patterns (most orbits): indexing a string beats the array round trip
        return "".join([KIND_LETTERS[int(k)] for k in kinds])
    import numpy as np

    global _LETTER_CODES
    if _LETTER_CODES is None:
        _LETTER_CODES = np.frombuffer(KIND_LETTERS.encode(), dtype=np.uint8)
    return _LETTER_CODES[np.asarray(kinds, dtype=np.intp)].tobytes().decode()


def step(phase: float, gamma: float, tau_s: float, law=INELASTIC, w_minus: float = -1.0, *,
         tol: float = CHATTER_TOL, max_hops: int = MAX_CHATTER_IMPACTS, core=None) -> MapStep:
    """One impact-map step from an impact at ``phase`` (reduced, rad) with landing velocity ``w_minus`` (g/ω).

    ``law`` is an :class:`~dynsys.step.impact.ImpactLaw` (its ``restitution`` and
    ``departs``); ``core`` the compiled :func:`step_core` when the caller has one
    (:mod:`dynsys.step.compiled`), else this module's Python source runs.
    """
    import numpy as np

    fn = core_for(law, step_core) if core is None or custom_departs(law) else core
    return step_record(fn(phase, w_minus, gamma, tau_s, law.restitution, tol, max_hops, np.empty((4, 0))))


def custom_departs(law) -> bool:
    """Does ``law`` (an ImpactLaw) replace the paper's window rule with its own ``departs``?"""
    return type(law).departs is not type(INELASTIC).departs


def core_for(law, fn):
    """``fn`` (a core of this module) with ``law``'s window rule: ``fn`` itself for the paper's rule."""
    if not custom_departs(law):
        return fn
    return rebind(fn, departs=law.departs)


def step_record(out) -> MapStep:
    """The :class:`MapStep` of a :func:`step_core` tuple."""
    (code, kind, nxt, cyc, w, s, stick, dep, j00, j01, j10, j11, g0, g1, r0, r1, hops, acc, err, graze, _seq) = out
    letter = KIND_LETTERS[kind]
    if code != STEP_OK:
        msg = STEP_MESSAGES[code]
        if code == STEP_CHATTER_BOUND:
            msg = f"chatter bound of {hops} exact hops reached"
        return failed_step(msg, stuck=kind != KIND_I, stick_time=stick, departure_phase=dep, kind=letter)
    return MapStep(ok=True, phase=nxt, cycles=int(cyc), relative_velocity=w, flight_time=s, stuck=kind != KIND_I,
                   stick_time=stick, departure_phase=dep, derivative=j00, velocity_derivative=j10,
                   derivative_w=j01, velocity_derivative_w=j11, derivative_gamma=g0, velocity_derivative_gamma=g1,
                   derivative_r=r0, velocity_derivative_r=r1, kind=letter, hops=int(hops), accumulation_time=acc,
                   accumulation_error=err, grazing=bool(graze), message="grazing landing" if graze else "")


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class MapSteps:
    """``m`` successive steps of the impact map and the derivatives of their composition.

    Columnar (one entry per step; step i goes from impact i to impact i+1, impact 0
    being the input): what Newton's method, continuation and the locators need from
    an engine in one call (``engine.map_steps``).

    Attributes
    ----------
    ok : bool
        All ``m`` steps computed (else ``n`` says how many, ``message`` why not).
    n : int
        Steps computed.
    phase, relative_velocity : ndarray
        The impact each step reaches: phase mod 2π (rad), w⁻ (g/ω).
    cycles : ndarray
        Plate cycles of each step.
    flight_time, stick_time, departure_phase : ndarray
        As :class:`MapStep` (rad).
    kind : str
        Letters of the steps (``I``, ``S``, ``C``).
    hops : ndarray
        Exact hops of each ``C`` step.
    grazing : ndarray
    jacobians : ndarray or None
        Each step's Jacobian (rows φ', w⁻'; columns φ, w⁻).
    gamma_columns, r_columns : ndarray or None
        Each step's derivative with respect to Γ (rad, g/ω) and to r.
    monodromy : ndarray
        ``J_n ··· J_1``: the Jacobian of the n-fold map.
    gamma_derivative, r_derivative : ndarray
        Derivative of the n-fold map's (φ, w⁻) with respect to Γ and to r, at fixed input.
    total_cycles : int
    message : str
    engine : str
        The engine whose steps these are.
    """

    ok: bool
    n: int
    phase: object
    relative_velocity: object
    cycles: object
    flight_time: object
    stick_time: object
    departure_phase: object
    kind: str
    hops: object
    grazing: object
    jacobians: object
    gamma_columns: object
    r_columns: object
    monodromy: object
    gamma_derivative: object
    r_derivative: object
    total_cycles: int
    message: str = ""
    engine: str = ""

    @property
    def end(self) -> tuple[float, float]:
        """The impact the last step reaches, ``(phase rad mod 2π, w⁻ g/ω)``."""
        return float(self.phase[-1]), float(self.relative_velocity[-1])

    def __len__(self) -> int:
        return self.n

    def __repr__(self) -> str:
        head = f"MapSteps({self.n} steps {self.kind!r}, {self.total_cycles} cycles, engine {self.engine!r}"
        return head + (f", failed: {self.message})" if not self.ok else ")")


def map_steps_record(code, n, out, mono, pcol, rcol, total_cycles, *, engine="", with_jacobians=True,
                     message="") -> MapSteps:
    """A :class:`MapSteps` from the outputs of :func:`compose_core` (its arrays ``out``)."""
    import numpy as np

    # the output arrays are the call's own: views, no copies
    ph, w, cy, fl, kind, hops, stick, dep, grz, jac = out
    n = int(n)
    jacobians = gcol = rcols = None
    if with_jacobians and jac.shape[0]:
        j = jac[:n]
        jacobians = j[:, 0:4].reshape(n, 2, 2)
        gcol, rcols = j[:, 4:6], j[:, 6:8]
    if code != STEP_OK and not message:
        message = f"step {n + 1} failed: {STEP_MESSAGES[int(code)]}"
    cols = np.array((mono[0], mono[1], mono[2], mono[3], pcol[0], pcol[1], rcol[0], rcol[1]))
    # the inner loops (Newton, continuation, locators, the scan) build one record per call:
    # the fields are set without the frozen dataclass's per-field __init__ (a third of the
    # record's cost); the record is the same MapSteps, still frozen for its users
    rec = object.__new__(MapSteps)
    rec.__dict__.update(ok=code == STEP_OK, n=n, phase=ph[:n], relative_velocity=w[:n], cycles=cy[:n],
                        flight_time=fl[:n], stick_time=stick[:n], departure_phase=dep[:n], kind=pattern_of(kind[:n]),
                        hops=hops[:n], grazing=grz[:n], jacobians=jacobians, gamma_columns=gcol, r_columns=rcols,
                        monodromy=cols[0:4].reshape(2, 2), gamma_derivative=cols[4:6], r_derivative=cols[6:8],
                        total_cycles=int(total_cycles), message=message, engine=engine)
    return rec


def steps_record(steps, *, engine="", message="") -> MapSteps:
    """A :class:`MapSteps` composed from a list of :class:`MapStep` (engines without a compiled composition)."""
    import numpy as np

    n = len(steps)
    ok = n > 0 and all(st.ok for st in steps)
    good = [st for st in steps if st.ok]
    k = len(good)
    M = np.eye(2)
    P = np.zeros(2)
    Q = np.zeros(2)
    jac = np.zeros((k, 2, 2))
    gc = np.zeros((k, 2))
    rc = np.zeros((k, 2))
    for i, st in enumerate(good):
        J = st.jacobian
        jac[i] = J
        gc[i] = (st.derivative_gamma, st.velocity_derivative_gamma)
        rc[i] = (st.derivative_r, st.velocity_derivative_r)
        M = J @ M
        P = J @ P + gc[i]
        Q = J @ Q + rc[i]
    if not ok and not message:
        message = steps[-1].message if steps else "no step"
    f = np.array
    return MapSteps(ok=ok, n=k, phase=f([st.phase for st in good]), relative_velocity=f([st.relative_velocity for st in good]),
                    cycles=f([st.cycles for st in good], dtype=np.int64), flight_time=f([st.flight_time for st in good]),
                    stick_time=f([st.stick_time for st in good]), departure_phase=f([st.departure_phase for st in good]),
                    kind="".join(st.kind for st in good), hops=f([st.hops for st in good], dtype=np.int64),
                    grazing=f([st.grazing for st in good], dtype=bool), jacobians=jac, gamma_columns=gc, r_columns=rc,
                    monodromy=M, gamma_derivative=P, r_derivative=Q, total_cycles=int(sum(st.cycles for st in good)),
                    message=message, engine=engine)


def derivatives(gamma: float, dep: float, delta: float, w: float, w0: float = 0.0, r: float = 0.0):
    """(dφ'/dφ, dw⁻'/dφ, dφ'/dw⁻, dw⁻'/dw⁻) of an instantaneous step (from :func:`flight_derivatives`)."""
    a, a_w0, _, b, b_w0, _ = flight_derivatives(gamma, dep, w0, delta, w)
    if r == 0.0:
        return a, b, 0.0, 0.0
    return a, b, -r * a_w0, -r * b_w0

