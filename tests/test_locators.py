"""The public locators and the period-2n branch, checked against values computed without package code.

Oracles (all in mpmath at 50 digits, from the definitions, never from the package's formulas):

* loss of sticking of the period-n sticking orbit: Γ_cn = sqrt((nπ)² + 1)
  (the take-off flight lasts exactly n periods, docs/model.md);
* flip of the flight-locked period-n orbit: sqrt((nπ)² + 4) (λ = 1 - sqrt(Γ² - n²π²) = -1);
* grazing at the end of band k: root of sqrt(Γ² - 1) + arcsin(1/Γ) = (k + ½)π;
* onset of sticking of the period-2n orbit, and the whole period-2n branch: roots of
  the periodicity conditions written with the gap of the independent reference
  implementation (``tests/_reference.py``, :func:`reference_gap`), solved by
  ``mp.findroot``; multipliers by implicit differentiation of that gap (``mp.diff``).

Tolerances: the locators end with brentq to ``ROOT_XTOL`` = 1e-14 on event
functions computed in doubles (their rounding moves the root by a few ulp(Γ)),
so |located - exact| <= ROOT_XTOL + 4 ulp(Γ).
"""

from __future__ import annotations

import math

import mpmath as mp
import pytest

from _reference import reference_gap, reference_run
from dynsys.orbits import bifurcation as bf

PI = mp.pi


def _exact(fun):
    with mp.workdps(50):
        return fun()


def loss_of_sticking_exact(n):
    return _exact(lambda: mp.sqrt((n * PI) ** 2 + 1))


def period_doubling_exact(n):
    return _exact(lambda: mp.sqrt((n * PI) ** 2 + 4))


def grazing_exact(k):
    # the left side increases with Γ: one root; start from the paper-sized guess (k + ½)π
    return _exact(lambda: mp.findroot(lambda G: mp.sqrt(G * G - 1) + mp.asin(1 / G) - (k + mp.mpf(1) / 2) * PI,
                                      (k + 0.5) * math.pi))


def onset_of_sticking_exact(n, guess):
    """Γ where the period-2n orbit's low impact sits at the take-off phase tau_s = asin(1/Γ).

    Unknowns Γ and the first flight d1 (the second is 4πn - d1): both flights,
    from tau_s and from tau_s + d1, land after d1 and 4πn - d1 (gap zero).
    """
    def eqs(G, d1):
        p1 = mp.asin(1 / G)
        p2 = p1 + d1 - 2 * PI * n
        return [reference_gap(G, p1, d1), reference_gap(G, p2, 4 * PI * n - d1)]

    return _exact(lambda: mp.findroot(eqs, (mp.mpf(guess), 2 * PI * n + mp.mpf("0.5")))[0])


def tol(gamma):
    return 1e-14 + 4 * math.ulp(gamma)  # the documented brentq tolerance (docs/cascade.md), not the code's constant


def err(located, exact):
    with mp.workdps(50):
        return float(abs(mp.mpf(located) - exact))


# -----------------------------------------------------------------------------
# the four public locators
# -----------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2])
def test_locate_loss_of_sticking(n):
    p = bf.locate_loss_of_sticking(n)
    assert p.kind == "loss-of-sticking" and (p.before, p.after) == (f"{n}T:S", f"{n}T:I") and p.located
    assert err(p.gamma, loss_of_sticking_exact(n)) <= tol(p.gamma)


@pytest.mark.parametrize("n", [1, 2])
def test_locate_period_doubling(n):
    p = bf.locate_period_doubling(n)
    assert p.kind == "period-doubling" and (p.before, p.after) == (f"{n}T:I", f"{2 * n}T:II") and p.located
    assert err(p.gamma, period_doubling_exact(n)) <= tol(p.gamma)


@pytest.mark.parametrize("n", [1, 2])
def test_locate_onset_of_sticking(n):
    p = bf.locate_onset_of_sticking(n)
    assert p.kind == "onset-of-sticking" and (p.before, p.after) == (f"{2 * n}T:II", f"{2 * n}T:IS") and p.located
    assert err(p.gamma, onset_of_sticking_exact(n, p.gamma)) <= tol(p.gamma)


@pytest.mark.parametrize("k", [1, 2])
def test_locate_grazing(k):
    p = bf.locate_grazing(k)
    assert p.kind == "grazing" and p.after == f"{k + 1}T:S" and p.located
    assert err(p.gamma, grazing_exact(k)) <= tol(p.gamma)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_closed_form_functions_match_the_definitions(n):
    # the package's closed forms (used as references by cascade) agree with the
    # 50-digit values to rounding: 2 ulp for sqrt/hypot, brentq's 1e-15 + 4 eps for grazing
    # and the branch root
    assert err(bf.loss_of_sticking_gamma(n), loss_of_sticking_exact(n)) <= 2 * math.ulp(bf.loss_of_sticking_gamma(n))
    assert err(bf.period_doubling_gamma(n), period_doubling_exact(n)) <= 2 * math.ulp(bf.period_doubling_gamma(n))
    g = bf.grazing_gamma(n)
    assert err(g, grazing_exact(n)) <= 1e-15 + 4 * math.ulp(g)
    g = bf.onset_of_sticking_gamma(n)
    assert err(g, onset_of_sticking_exact(n, g)) <= tol(g)


# -----------------------------------------------------------------------------
# the period-2n branch born at the flip
# -----------------------------------------------------------------------------


def _branch_functions():
    """The package's closed-form period-2n branch (one function once merged; both while two exist)."""
    from dynsys.orbits import returnmap

    fns = [getattr(bf, "doubled_branch", None), getattr(returnmap, "flip_branch", None)]
    return [f for f in fns if f is not None]


def branch_exact(delta, n, guess_gamma, guess_phase):
    """The period-2n orbit with flights 2πn ± δ solved from the reference gap.

    Returns Γ, the two impact phases, the landing relative velocities (at the
    low, high phase; g/ω) and the multiplier a1·a2 with a_i = 1 - (∂h/∂p)/(∂h/∂s)
    (implicit differentiation of the landing condition h_p(s) = 0).
    """
    with mp.workdps(50):
        D = mp.mpf(delta)
        L = 2 * PI * n

        def eqs(G, mid):
            return [reference_gap(G, mid - D / 2, L + D), reference_gap(G, mid + D / 2, L - D)]

        G, mid = mp.findroot(eqs, (mp.mpf(guess_gamma), mp.mpf(guess_phase) + D / 2))
        p1, p2 = mid - D / 2, mid + D / 2

        def slope(p, s):
            # 120 digits inside: mp.diff's small steps must not be rounded away by the gap's own precision
            h = lambda q, t: reference_gap(G, q, t, dps=120)  # noqa: E731
            hp = mp.diff(lambda q: h(q, s), p)
            hs = mp.diff(lambda t: h(p, t), s)
            return 1 - hp / hs, hs

        a1, w_at_p2 = slope(p1, L + D)
        a2, w_at_p1 = slope(p2, L - D)
        return G, (p1, p2), (w_at_p1, w_at_p2), a1 * a2


@pytest.mark.parametrize("n", [1, 2])
@pytest.mark.parametrize("delta", [1e-3, 0.1, 0.3, 0.6, 1.2])
def test_period_2n_branch_against_reference_gap(n, delta):
    # 1e-14: the closed form is a 2×2 linear solve with entries up to (2πn)² + δ² ≈ 160;
    # a few rounding errors of such sums, divided by a determinant of order 1.
    # Measured: <= 2e-15 for all quantities.
    for fn in _branch_functions():
        b = fn(delta, n)
        G, phases, w, lam = branch_exact(delta, n, b["gamma"], b["phases"][0])
        assert err(b["gamma"], G) <= 1e-14, fn.__name__
        assert all(err(x, y) <= 1e-14 for x, y in zip(b["phases"], phases)), fn.__name__
        assert all(err(x, y) <= 1e-14 for x, y in zip(b["relative_velocities"], w)), fn.__name__
        assert err(b["multiplier"], lam) <= 1e-14, fn.__name__


@pytest.mark.parametrize("n,delta", [(1, 0.3), (2, 0.2)])
def test_period_2n_branch_is_an_orbit_of_the_reference_dynamics(n, delta):
    # below the onset of sticking the branch is the motion itself: the reference
    # engine, started with an impact at the low phase, lands at the high phase after
    # 2πn + δ and back at the low phase after 2πn - δ (first landings, both instantaneous).
    # 1e-12 rad: the branch's doubles (~1e-15) moved by the flights' sensitivities (< 1e2)
    for fn in _branch_functions():
        b = fn(delta, n)
        ref = reference_run(b["gamma"], 3, phase=b["phases"][0], height=0.0, velocity=-1.0)
        assert ref.ok and [r.stuck for r in ref.impacts] == [False, False, False]
        t0, t1, t2 = (r.time for r in ref.impacts)
        assert err(t1 - t0, mp.mpf(b["flights"][0])) <= 1e-12
        assert err(t2 - t1, mp.mpf(b["flights"][1])) <= 1e-12
        assert err(t2 - t0, 4 * PI * n) <= 1e-12


# the documented band-2 chain between 4T:III and 5T:IIIS (docs/cascade.md, italic rows):
# each located value with the orbit on either side of it, 1e-8 away (far outside the
# 1e-14 location error, inside the 2.7e-6-wide 5T:IIII window)
BAND2_CHAIN = [
    (7.220102905088, "4T:IIS", "4T:III"),
    (7.220355255578, "4T:III", "8T:IIIIII"),
    (7.220439469429, "8T:IIIIII", "8T:IIIIIS"),
    (7.259350506430, "5T:IIII", "5T:IIIS"),
]


@pytest.mark.parametrize("gamma,below,above", BAND2_CHAIN)
def test_band2_chain_after_4T_III(gamma, below, above):
    from dynsys.orbits.returnmap import find_orbit

    assert find_orbit(gamma - 1e-8).signature == below
    assert find_orbit(gamma + 1e-8).signature == above


def test_band2_4T_III_flips_and_5T_IIII_is_born_in_a_saddle_node():
    # the kinds in the table, from the multiplier's law near each point (δ = distance in Γ):
    # a flip has λ + 1 ∝ δ (×100 for δ ×100), a saddle-node 1 - λ ∝ √δ (×10 for δ ×100);
    # 5 %: the next order of each expansion at these δ
    from dynsys.orbits.returnmap import find_orbit

    g_flip, g_sn = 7.220355255578, 7.259347835618
    near, far = (find_orbit(g_flip - d) for d in (1e-8, 1e-6))
    assert near.signature == far.signature == "4T:III" and -1.0 < near.multiplier < far.multiplier < 0.0
    assert (far.multiplier + 1.0) / (near.multiplier + 1.0) == pytest.approx(100.0, rel=0.05)
    near, far = (find_orbit(g_sn + d) for d in (1e-10, 1e-8))
    assert near.signature == far.signature == "5T:IIII" and 0.0 < far.multiplier < near.multiplier < 1.0
    assert (1.0 - far.multiplier) / (1.0 - near.multiplier) == pytest.approx(10.0, rel=0.05)
    assert find_orbit(g_sn - 1e-8).signature != "5T:IIII"
