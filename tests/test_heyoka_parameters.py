"""heyoka's map step with its parameter columns (∂/∂Γ, ∂/∂drag coefficient), and continuation on them.

References, each independent of heyoka's variational equations:

* vacuum: the kernel engine's closed-form Γ columns (dynsys.step.kernel.flight_derivatives,
  a hand-derived formula on the closed-form parabola);
* linear drag: central differences, in mpmath at 50 digits, of the landing of an
  independent mpmath linear-drag flight (tests/_reference.py: ref_linear_drag_gap,
  ref_linear_drag_window_start); the period-1 orbit, its flip and its onset of
  sticking solved on that flight in mpmath;
* quadratic drag: central differences of heyoka's own map (no closed form);
* the cascade's own bracketing of the flip (probes and brentq on the multiplier).
"""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest

import dynsys
from dynsys import Drag, Effects
from dynsys.engines.heyoka import HeyokaEngine
from dynsys.engines.kernel import KernelEngine
from dynsys.model.hybrid import TWO_PI, wrap_phase
from tests._reference import ref_linear_drag_gap, ref_linear_drag_window_start

B_LINEAR = 0.777  # 1/s: the paper's grain in air (docs/drag.md)
DRAG = Effects(drag=Drag(law="linear", coefficient=B_LINEAR))
DPS = 80
H_MP = mp.mpf("1e-25")
"""Precision and central-difference step of the mpmath references.  The linear-drag formula
cancels ~5 digits at β = b/ω ~ 6e-3 (its 1/β² terms), and the velocity derivative is a nested
difference (w⁻' from the gap, then in Γ): at 80 digits each difference has truncation ~H² =
1e-50 and rounding ~1e-75/H = 1e-50, the nested one ~1e-25, so the references are exact at
double precision (at 50 digits and H = 1e-20 the nested one was off by 3e-8)."""


def _close(a, b, tol):
    """|a - b| <= tol relative to max(1, |b|) (columns range from 0.05 to ~30)."""
    return abs(a - b) <= tol * max(1.0, abs(b))


# -- vacuum: the kernel's exact Γ columns ----------------------------------------------------------

# (Γ, φ): I steps inside the window and S (r = 0) or C (r = 0.5) steps outside it, on both forms
# of heyoka's plate term (Γ - 1 < 0.5: factored and time-explicit; above: the oscillator form),
# with the scaled state (σ = (Γ-1)² < 1 below Γ = 2), near Γ = 1 and next to the grazing
# Γ* = 4.6033 (the S step's columns are ~33 there)
VACUUM_CASES = [(1.01, 1.5), (1.01, 4.0), (1.3, 1.0), (1.3, 3.0), (1.7, 2.0), (1.7, 4.0), (2.5, 1.0), (2.5, 5.5),
                (3.5, 0.3), (3.5, 2.0), (3.5, 4.0), (4.6, 1.0), (4.6, 3.0), (7.0, 0.3), (7.0, 3.0)]


@pytest.mark.parametrize("r", [0.0, 0.5])
def test_gamma_columns_equal_the_kernels_in_vacuum(r):
    # heyoka's Γ columns (variational equations in λ, saltation at the landing, and after a
    # stick the take-off's move dτ_s/dΓ) against the kernel's closed form.  Tolerance 1e-9
    # relative: measured worst 1.2e-13 (heyoka at tol = eps); a wrong formulation is off by
    # O(0.1-1): differentiating Γ at fixed τ_s in the factored form misses 1/Γ in the
    # acceleration, dropping the saltation term changes dw⁻'/dΓ by ẇ dφ'/dΓ ~ Γ
    he, ke = HeyokaEngine(effects=Effects(restitution=r)), KernelEngine(effects=Effects(restitution=r))
    w = -1.3 if r else None
    kinds = set()
    for gamma, phase in VACUUM_CASES:
        a = he.map_step(phase, gamma, relative_velocity=w, parameters=True)
        b = ke.map_step(phase, gamma, relative_velocity=w)
        assert a.ok and b.ok and a.kind == b.kind, (gamma, phase, a, b)
        kinds.add(a.kind)
        assert _close(a.derivative_gamma, b.derivative_gamma, 1e-9), (gamma, phase, a.derivative_gamma, b.derivative_gamma)
        assert _close(a.velocity_derivative_gamma, b.velocity_derivative_gamma, 1e-9), (gamma, phase)
    assert kinds == ({"I", "S"} if r == 0.0 else {"I", "C"})
    # the composition's column, chained through the 2×2 step Jacobians (r > 0: the w⁻ column too)
    ms = ke.map_steps(1.0, 2.5, 4, relative_velocity=-1.3)
    got = he.parameter_derivative((1.0, -1.3), 2.5, 4, "gamma")
    assert np.allclose(got, ms.gamma_derivative, rtol=1e-9, atol=1e-9), (got, ms.gamma_derivative)


def test_gamma_columns_are_filled_only_when_asked_and_are_not_zero():
    # the default (parameters=False) runs the variational integrator of the initial state only:
    # NaN columns; parameters=True fills them (the option is honoured), and they are far from 0
    # here, so a zeroed column fails
    he, ke = HeyokaEngine(), KernelEngine()
    for phase in (1.0, 4.0):  # an I step and an S step at Γ = 3.5
        off = he.map_step(phase, 3.5)
        assert math.isnan(off.derivative_gamma) and math.isnan(off.velocity_derivative_gamma)
        on, ref = he.map_step(phase, 3.5, parameters=True), ke.map_step(phase, 3.5)
        # the same flight (two integrators: heyoka's step control sees every variable, so the
        # Taylor steps, and the last bits, may differ)
        assert abs(off.phase - on.phase) < 1e-14 and _close(off.derivative, on.derivative, 1e-12)
        assert abs(ref.derivative_gamma) > 0.5 and abs(ref.velocity_derivative_gamma) > 0.5
        assert _close(on.derivative_gamma, ref.derivative_gamma, 1e-9)
    # the composition's column, chained through the step Jacobians (a stick on the way: its
    # take-off term is chained too), equals the kernel's
    ms_k = ke.map_steps(1.0, 3.5, 5)
    assert ms_k.kind == "ISIII"
    pd = he.parameter_derivative((1.0, -1.0), 3.5, 5, "gamma")
    assert np.allclose(pd, ms_k.gamma_derivative, rtol=1e-9, atol=1e-9), (pd, ms_k.gamma_derivative)


# -- linear drag: an independent mpmath flight ----------------------------------------------------


def _ref_step(gamma, beta, phase, stuck, s_guess):
    """(φ' absolute rad, w⁻' g/ω) of the map step in mpmath: departure at φ (an I step) or at the
    drag window start ws(Γ, β) (after a stick), landing at the root of the reference gap."""
    with mp.workdps(DPS):
        dep = ref_linear_drag_window_start(gamma, beta, DPS) if stuck else mp.mpf(phase)

        def gap(s):
            return ref_linear_drag_gap(gamma, beta, dep, s, DPS)

        s = mp.findroot(gap, mp.mpf(s_guess))
        w = (gap(s + H_MP) - gap(s - H_MP)) / (2 * H_MP)
        return dep + s, w


def _ref_columns(gamma, beta, phase, stuck, s_guess, which):
    """Central differences of :func:`_ref_step` in Γ or β (mpmath)."""
    with mp.workdps(DPS):
        g, b = mp.mpf(gamma), mp.mpf(beta)
        dg, db = (H_MP, 0) if which == "gamma" else (0, H_MP)
        p1, w1 = _ref_step(g + dg, b + db, phase, stuck, s_guess)
        p0, w0 = _ref_step(g - dg, b - db, phase, stuck, s_guess)
        return float((p1 - p0) / (2 * H_MP)), float((w1 - w0) / (2 * H_MP))


@pytest.mark.parametrize("gamma,phase,kind", [(1.3, 1.2, "I"), (1.3, 4.0, "S"), (2.0, 2.0, "I"), (2.0, 0.5, "S"),
                                              (3.5, 0.5, "I"), (3.5, 4.0, "S"), (4.2, 1.2, "I")])
def test_linear_drag_columns_equal_mpmath_differences(gamma, phase, kind):
    # tolerance 1e-10 relative (the brief's bound is 1e-8): measured worst 1.3e-15; the mpmath
    # differences are exact to double precision (H_MP); an error in the chain-rule factor of
    # the SI coefficient (1/ω = 8e-3) or a missing take-off term would be O(1) wrong
    eng = HeyokaEngine(effects=DRAG, frequency_hz=20.0)
    beta = eng.drag_coefficient  # b/ω as the engine holds it (a double, taken exactly)
    st = eng.map_step(phase, gamma, parameters=True)
    assert st.ok and st.kind == kind
    # the reference lands where heyoka does (the root found is this step's landing)
    p_ref, w_ref = _ref_step(gamma, beta, phase, kind == "S", st.flight_time)
    assert abs(wrap_phase(float(p_ref) - st.phase)) < 1e-12 and abs(float(w_ref) - st.relative_velocity) < 1e-12
    gp, gw = _ref_columns(gamma, beta, phase, kind == "S", st.flight_time, "gamma")
    assert _close(st.derivative_gamma, gp, 1e-10), (st.derivative_gamma, gp)
    assert _close(st.velocity_derivative_gamma, gw, 1e-10), (st.velocity_derivative_gamma, gw)
    # the drag column is per unit of the SI coefficient b (1/s): times ω = dβ/db⁻¹ it is the
    # reference's β column (O(1); measured worst 6e-17 per unit b, 1e-14 relative)
    bp, bw = _ref_columns(gamma, beta, phase, kind == "S", st.flight_time, "drag")
    got = eng.parameter_derivative((phase, st.relative_velocity), gamma, 1, "drag") * (TWO_PI * 20.0)
    assert _close(got[0], bp, 1e-10) and _close(got[1], bw, 1e-10), (got, bp, bw)


def test_window_start_derivatives_equal_mpmath_differences():
    # the take-off's move after a stick, dws/dΓ and dws/dβ (implicit differentiation of the
    # window condition), against the mpmath window start differenced; vacuum: d asin(1/Γ)/dΓ
    from dynsys.model.drag import window_start_derivatives

    for gamma, beta in ((1.3, 0.0062), (3.5, 0.0062), (3.5, 0.5), (7.0, 2.0)):
        with mp.workdps(DPS):
            g, b = mp.mpf(gamma), mp.mpf(beta)
            dg = (ref_linear_drag_window_start(g + H_MP, b, DPS) - ref_linear_drag_window_start(g - H_MP, b, DPS)) / (2 * H_MP)
            db = (ref_linear_drag_window_start(g, b + H_MP, DPS) - ref_linear_drag_window_start(g, b - H_MP, DPS)) / (2 * H_MP)
        got = window_start_derivatives(gamma, "linear", beta)
        assert _close(got[0], float(dg), 1e-13) and _close(got[1], float(db), 1e-13), (got, dg, db)
    assert window_start_derivatives(2.0)[0] == pytest.approx(-1.0 / (2.0 * math.sqrt(3.0)), rel=1e-15)
    # quadratic drag: against central differences of the bisected window (to ~1e-15 rad: h = 1e-6, 1e-8)
    from dynsys.model.drag import takeoff_window

    k = 2e-3
    got = window_start_derivatives(3.5, "quadratic", k)
    fd_g = (takeoff_window(3.5 + 1e-6, "quadratic", k)[0] - takeoff_window(3.5 - 1e-6, "quadratic", k)[0]) / 2e-6
    fd_k = (takeoff_window(3.5, "quadratic", k + 1e-8)[0] - takeoff_window(3.5, "quadratic", k - 1e-8)[0]) / 2e-8
    assert abs(got[0] - fd_g) < 1e-8 and abs(got[1] - fd_k) < 1e-6, (got, fd_g, fd_k)


def test_quadratic_drag_columns_equal_central_differences():
    # no closed form: central differences of heyoka's own map (an independent method: the
    # flow's finite differences, not its variational equations), through the apex where the
    # sign of |v| v flips.  Steps h_Γ = 1e-5, h_k = 1e-3 k: truncation ~h² ~ 1e-10, rounding
    # ~1e-15/h ~ 1e-10 (Γ) and ~1e-15 / (h_k dκ/dk) ~ 1e-9 relative (k); tolerance 1e-7
    k = 0.41
    eng = HeyokaEngine(effects=Effects(drag=Drag(law="quadratic", coefficient=k)))
    hk = 1e-3 * k
    ep = eng.with_effects(Effects(drag=Drag(law="quadratic", coefficient=k + hk)))
    em = eng.with_effects(Effects(drag=Drag(law="quadratic", coefficient=k - hk)))
    for gamma, phase, kind in ((2.0, 1.2, "I"), (2.0, 4.0, "S"), (3.5, 2.0, "I"), (4.2, 4.0, "S")):
        st = eng.map_step(phase, gamma, parameters=True)
        assert st.kind == kind
        hg = 1e-5
        a, b = eng.map_step(phase, gamma + hg), eng.map_step(phase, gamma - hg)
        assert _close(st.derivative_gamma, wrap_phase(a.phase - b.phase) / (2 * hg), 1e-7)
        assert _close(st.velocity_derivative_gamma, (a.relative_velocity - b.relative_velocity) / (2 * hg), 1e-7)
        a, b = ep.map_step(phase, gamma), em.map_step(phase, gamma)
        got = eng.parameter_derivative((phase, -1.0), gamma, 1, "drag")
        assert _close(got[0], wrap_phase(a.phase - b.phase) / (2 * hk), 1e-7)
        assert _close(got[1], (a.relative_velocity - b.relative_velocity) / (2 * hk), 1e-7)


def test_parameter_derivative_refuses_what_it_cannot_do():
    with pytest.raises(dynsys.ParameterError, match="name"):
        HeyokaEngine().parameter_derivative((1.0, -1.0), 3.5, 1, "drag")  # no drag in the model
    with pytest.raises(dynsys.ParameterError, match="name"):
        HeyokaEngine(effects=DRAG).parameter_derivative((1.0, -1.0), 3.5, 1, "restitution")
    with pytest.raises(dynsys.ParameterError, match="m"):
        HeyokaEngine(effects=DRAG).parameter_derivative((1.0, -1.0), 3.5, 0, "drag")


# -- the period-1 orbit with linear drag in mpmath ---------------------------------------------------


def _ref_orbit_phase(gamma, beta, guess):
    """The period-1 orbit's impact phase with linear drag: the flight from contact at φ lands 2π later."""
    with mp.workdps(DPS):
        return mp.findroot(lambda p: ref_linear_drag_gap(gamma, beta, p, 2 * mp.pi, DPS), mp.mpf(guess))


def _ref_multiplier(gamma, beta, phi):
    """dφ'/dφ of the 1-D map at the orbit: 1 - (∂gap/∂φ)/(∂gap/∂s) at s = 2π (implicit function)."""
    with mp.workdps(DPS):
        two_pi = 2 * mp.pi
        def gap(p, s):
            return ref_linear_drag_gap(gamma, beta, p, s, DPS)

        d_phi = gap(phi + H_MP, two_pi) - gap(phi - H_MP, two_pi)
        d_s = gap(phi, two_pi + H_MP) - gap(phi, two_pi - H_MP)
        return 1 - d_phi / d_s


@pytest.fixture(scope="module")
def drag_orbit():
    eng = HeyokaEngine(effects=DRAG, frequency_hz=20.0)
    orb = dynsys.find_orbit(3.5, effects=DRAG, engine=eng)
    assert orb.converged and orb.signature == "1T:I" and orb.engine == "heyoka"
    return eng, orb


def test_the_orbits_gamma_derivative_is_the_implicit_function_of_the_mpmath_orbit(drag_orbit):
    # dφ*/dΓ = -(∂P/∂Γ)/(λ - 1) (r = 0: the map is 1-D) from heyoka's step at the orbit,
    # against the mpmath orbit differenced in Γ; fails if the Γ column were NaN or zeroed
    # (dφ*/dΓ = 0.25 here).  Tolerance 1e-10: the orbit is solved to ~1e-15
    eng, orb = drag_orbit
    st = eng.map_step(float(orb.phases[0]), 3.5, parameters=True)
    slope = -st.derivative_gamma / (st.derivative - 1.0)
    beta = eng.drag_coefficient
    with mp.workdps(DPS):
        ref = (_ref_orbit_phase(3.5 + H_MP, beta, orb.phases[0]) - _ref_orbit_phase(3.5 - H_MP, beta, orb.phases[0]))
        ref = float(ref / (2 * H_MP))
    assert abs(ref) > 0.1 and abs(slope - ref) <= 1e-10, (slope, ref)
    # the same through the composition continuation reads (m = 1 here)
    pd = eng.parameter_derivative((orb.phases[0], orb.relative_velocities[0]), 3.5, 1, "gamma")
    assert np.allclose(pd, (st.derivative_gamma, st.velocity_derivative_gamma), rtol=1e-12)


@pytest.fixture(scope="module")
def drag_branch(drag_orbit):
    eng, orb = drag_orbit
    br = dynsys.continue_orbit(orb, "gamma", (3.3, 4.0), engine=eng)
    assert br.engine == "heyoka" and br.signature == "1T:I"
    # the branch switches at its events (issue 26: 1T:I -> 2T:II at the flip, ...): the seed's own flip
    flips = br.of_kind("flip", "1T:I")
    assert len(flips) == 1 and flips[0].located
    return br, flips[0].parameter


def test_gamma_continuation_with_drag_locates_the_flip_mpmath_and_the_cascades_locator_find(drag_orbit, drag_branch):
    eng, _ = drag_orbit
    br, g_flip = drag_branch
    beta = eng.drag_coefficient
    # the flip in mpmath: the multiplier of the reference orbit passes -1
    with mp.workdps(DPS):
        g_ref = float(mp.findroot(lambda g: _ref_multiplier(g, beta, _ref_orbit_phase(g, beta, 0.57)) + 1,
                                  mp.mpf(g_flip)))
    # the cascade's own location of it (what cascade() calls between two scan points: brentq
    # on the multiplier of the orbit followed from the 1T:I side); the full cascade: the slow test
    from dynsys.orbits import bifurcation as B

    ctx = B._Maps(eng, None, DRAG)
    pa, pb = B.probe(3.755, _ctx=ctx), B.probe(3.77, _ctx=ctx)
    pt = B.locate_transition(3.755, 3.77, pa, pb, _ctx=ctx)
    assert (pa.signature, pb.signature, pt.kind) == ("1T:I", "2T:II", "period-doubling")
    # 1e-8 (the brief's bound): measured |continuation - locator| 8e-16, both within 1e-15 of mpmath
    assert abs(g_flip - pt.gamma) <= 1e-8 and abs(g_flip - g_ref) <= 1e-8, (g_flip, pt.gamma, g_ref)
    # and the drag moved it: the vacuum flip is at sqrt(π² + 4) = 3.7242
    assert abs(g_flip - math.sqrt(math.pi ** 2 + 4.0)) > 0.03
    # the seed segment's points are the mpmath orbit (phases to 1e-12 rad), stable below the flip only
    seed = br.points_of(0)
    assert br.segments[0].signature == "1T:I"
    for i in (seed.start, (seed.start + seed.stop) // 2, seed.stop - 1):
        ph = _ref_orbit_phase(float(br.values[i]), beta, br.phase[i])
        assert abs(float(ph) - br.phase[i]) < 1e-12
        assert bool(br.stable[i]) == (br.values[i] < g_flip)


@pytest.mark.slow
def test_the_heyoka_cascade_with_drag_finds_the_continuations_flip(drag_orbit, drag_branch):
    # the whole cascade on heyoka (scan from rest, its bracketing; ~15-25 s at load 6-7 on
    # 2 shared cores): its period-doubling point is the continuation's flip, and the cascade's
    # own branches, continued on heyoka now that its steps have Γ columns, carry it
    eng, _ = drag_orbit
    _, g_flip = drag_branch
    table = dynsys.cascade(1, effects=DRAG, engine=eng, progress=False)
    assert table.engine == "heyoka" and table.status == dynsys.Status.COMPLETED, table.message
    pd = [p for p in table.points if p.kind == "period-doubling"]
    assert len(pd) == 1 and abs(pd[0].gamma - g_flip) <= 1e-8, (pd, g_flip)
    assert pd[0].branch is not None and table.branches[pd[0].branch].signature == "1T:I"


def test_drag_continuation_ends_at_the_onset_of_sticking_mpmath_finds(drag_orbit):
    eng, orb = drag_orbit
    br = dynsys.continue_orbit(orb, "drag", (0.0, 50.0), engine=eng)
    assert br.parameter == "drag" and br.engine == "heyoka"
    # down: to the range end b = 0, where the orbit is the vacuum one, cos φ* = π/Γ
    lo = int(np.argmin(br.values))
    assert br.values[lo] == 0.0 and abs(br.phase[lo] - math.acos(math.pi / 3.5)) < 1e-12
    # up: the impact reaches the drag window's start (onset of sticking), the branch says so and
    # switches there to the sticking orbit (issue 26: branches go on through nonsmooth events)
    onset = br.of_kind("onset-of-sticking", "1T:I")
    assert len(onset) == 1 and onset[0].located, br.message
    assert "1T:S" in br.signatures, br.signatures
    b_on = onset[0].parameter
    seed = br.points_of(0)
    # in mpmath: the take-off flight from ws(Γ, β) lands 2π later, β = b/ω
    with mp.workdps(DPS):
        omega = mp.mpf(2) * mp.pi * 20
        def landing_gap(b):  # the take-off flight from ws(Γ, β) one cycle later
            beta = b / omega
            return ref_linear_drag_gap(3.5, beta, ref_linear_drag_window_start(3.5, beta, DPS), 2 * mp.pi, DPS)

        b_ref = mp.findroot(landing_gap, mp.mpf(b_on))
        # the branch's points are the mpmath orbit at their coefficient
        for i in (seed.start + (seed.stop - seed.start) // 3, seed.start + 2 * (seed.stop - seed.start) // 3):
            ph = _ref_orbit_phase(3.5, mp.mpf(float(br.values[i])) / omega, br.phase[i])
            assert abs(float(ph) - br.phase[i]) < 1e-12
    assert abs(b_on - float(b_ref)) <= 1e-8 * float(b_ref), (b_on, b_ref)


def test_drag_continuation_keeps_the_engines_frequency():
    # the continuation rebuilds the engine for each coefficient (engine.with_effects): at 30 Hz
    # the same dimensionless β = b/ω is reached at 1.5 times the SI coefficient (fails if the
    # rebuilt engine fell back to the default 20 Hz)
    out = {}
    for f in (20.0, 30.0):
        eng = HeyokaEngine(effects=DRAG, frequency_hz=f)
        orb = dynsys.find_orbit(3.5, effects=DRAG, engine=eng)
        br = dynsys.continue_orbit(orb, "drag", (B_LINEAR, 50.0), engine=eng, direction="up")
        onset = br.of_kind("onset-of-sticking", "1T:I")
        assert len(onset) == 1 and onset[0].located, br.message
        out[f] = onset[0].parameter
    assert abs(out[30.0] / out[20.0] - 1.5) < 1e-9, out


@pytest.mark.slow
def test_a_continuation_stays_on_the_orbits_own_drive():
    # a drag orbit found at 30 Hz continues on the 30 Hz model without engine= (the drag coefficient
    # is SI: the engine made dimensionless with the orbit's frequency); rebuilding heyoka from the
    # engine's name would use 20 Hz and put the onset of sticking at 6.129 1/s instead of ~9.19
    from dynsys.commands import drag_engine
    from dynsys.config.params import Drive

    eff = dynsys.Effects(drag=dynsys.Drag(law="linear", coefficient=0.777))
    eng = drag_engine(eff, Drive(gamma=3.5, frequency_hz=30.0))
    orb = dynsys.find_orbit(3.5, effects=eff, engine=eng)
    own = dynsys.continue_orbit(orb, "drag", (0.0, 20.0), direction="up")
    given = dynsys.continue_orbit(orb, "drag", (0.0, 20.0), direction="up", engine=eng)
    a, b = own.of_kind("onset-of-sticking"), given.of_kind("onset-of-sticking")
    assert a and b and a[0].parameter == b[0].parameter and a[0].parameter > 9.0
