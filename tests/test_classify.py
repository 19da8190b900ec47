"""Tests of dynsys.orbits.classification: Cases I-IV decided from the computed orbit.

The case definitions are the paper's (period, collisions, sticking pattern);
the expected cases at sample Γ come from the paper's text where it agrees with
the dynamics, and from docs/orbits.md where it does not (Γc1 < Γ < flip: the
paper says Case II, the orbit is 1T:I).
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dynsys import ParameterError, Start
from dynsys.orbits.classification import CASE_DEFINITIONS, CASES, Classification, classify
from dynsys.orbits.search import classify_gamma
from dynsys.model.hybrid import TWO_PI
from dynsys.model.records import Status
from dynsys.orbits.returnmap import PeriodicOrbit, find_orbit


def synthetic(period, pattern, converged=True):
    return PeriodicOrbit(gamma=2.0, converged=converged,
                         status=Status.CONVERGED if converged else Status.NOT_CONVERGED,
                         message="" if converged else "not converged: test", period=period if converged else None,
                         pattern=pattern)


@pytest.mark.parametrize("period,pattern,case", [
    (1, "S", "I"), (2, "IS", "II"), (2, "S", "III"), (4, "IS", "IV"),
    (1, "I", "other"), (2, "II", "other"), (2, "I", "other"), (4, "II", "other"),
    (4, "S", "other"), (3, "IS", "other"), (4, "IIS", "other"), (2, "SS", "other"), (1, "", "other"),
])
def test_definitions(period, pattern, case):
    c = classify(synthetic(period, pattern))
    assert c.case == case
    assert c.signature == f"{period}T:{pattern}"
    assert c.reason


def test_case_table_matches_issue_text():
    assert CASE_DEFINITIONS == {"I": (1, "S"), "II": (2, "IS"), "III": (2, "S"), "IV": (4, "IS")}
    assert set(CASES) == {"I", "II", "III", "IV", "other"}


def test_not_converged_is_other_with_reason():
    c = classify(synthetic(None, "", converged=False))
    assert c.case == "other" and c.signature == "not-converged" and "not converged" in c.reason


def test_bad_input():
    with pytest.raises(ParameterError, match="orbit"):
        classify("2T:IS")
    with pytest.raises(ParameterError, match="case"):
        Classification(case="V", signature="x", reason="y")


def gamma_c(n):
    return math.sqrt((n * math.pi) ** 2 + 1)


@pytest.mark.parametrize("gamma,case", [
    # the paper's ranges where they agree with the dynamics
    (2.0, "I"),            # 1 < Γ < Γc1
    (4.2, "II"),           # Γc1 < Γ < 4.6 (but only above the onset of sticking, 3.857)
    (5.5, "III"),          # 4.6 < Γ < Γc2
    (7.0, "IV"),           # Γc2 < Γ < Γcert
    # where they do not (docs/orbits.md): flight-locked 1T:I and its flip 2T:II
    (3.5, "other"),
    (3.8, "other"),
    (6.45, "other"),       # Γc2 < Γ: 2T:I, not IV
])
def test_cases_from_dynamics(gamma, case):
    assert classify_gamma(gamma).case == case


def test_classifier_ignores_gamma():
    # the same orbit object relabelled with another Γ keeps its case
    import dataclasses
    orb = find_orbit(4.2)
    assert classify(dataclasses.replace(orb, gamma=2.0)).case == "II"


@settings(max_examples=12, deadline=None)
@given(gamma=st.floats(1.05, 7.15), phase=st.floats(0.0, TWO_PI), transient=st.integers(800, 4000),
       height=st.floats(0.0, 2.0))
def test_classification_independent_of_start_and_transient(gamma, phase, transient, height):
    ref = find_orbit(gamma)
    other = find_orbit(gamma, start=Start(phase=phase, height=height, velocity=0.5), transient=transient)
    assert classify(other) == classify(ref)


@settings(max_examples=12, deadline=None)
@given(gamma=st.floats(1.05, 11.0), phase=st.floats(0.0, TWO_PI), k=st.integers(1, 50))
def test_classification_invariant_under_whole_period_shifts(gamma, phase, k):
    # a run started k plate cycles later is the same run shifted by k periods
    a = find_orbit(gamma, start=phase)
    b = find_orbit(gamma, start=phase + TWO_PI * k)
    assert classify(a) == classify(b)
    if a.converged:
        assert a.pattern == b.pattern
        # the equations are 2π-periodic and the engine reduces time exactly:
        # the orbit is the same to rounding
        assert max(abs(x - y) for x, y in zip(a.phases, b.phases)) < 1e-12
        # shifting the recorded window by one motion period (m more transient
        # impacts) gives the same, canonically rotated, orbit
        m = a.impacts_per_period
        c = find_orbit(gamma, start=phase, transient=3000 + m)
        assert c.signature == a.signature and classify(c) == classify(a)


def _closed_form_points():
    """(Γ, orbit below, orbit above) at every closed-form bifurcation point of bands 1-3."""
    from scipy.optimize import brentq

    from dynsys.orbits.returnmap import flip_branch

    pi = math.pi
    pts = []
    graz = lambda k: brentq(lambda g: math.sqrt(g * g - 1) + math.asin(1 / g) - (k + 0.5) * pi,  # noqa: E731
                            1.5, 20, xtol=1e-15)
    for n in (1, 2, 3):
        gc, gf = math.sqrt((n * pi) ** 2 + 1), math.sqrt((n * pi) ** 2 + 4)
        f = lambda d, n=n: (lambda c: c["gamma"] * math.sin(c["phases"][0]) - 1)(flip_branch(d, n))  # noqa: E731
        d0 = brentq(f, 0.1, 0.7, xtol=1e-15)
        go = flip_branch(d0, n)["gamma"]
        pts += [(gc, f"{n}T:S", f"{n}T:I"), (gf, f"{n}T:I", f"{2 * n}T:II"), (go, f"{2 * n}T:II", f"{2 * n}T:IS")]
    pts += [(graz(1), "2T:IS", "2T:S"), (graz(2), "3T:IS", "3T:S"), (graz(3), "4T:IS", "4T:S")]
    return pts


@pytest.mark.parametrize("gamma,below,above", _closed_form_points())
def test_orbit_changes_exactly_at_closed_form_points(gamma, below, above):
    # the attractor changes within 1e-7 of each closed-form point (loss of
    # sticking Γcn, flip sqrt(n²π²+4), onset of sticking on the flip branch,
    # grazing): the classifier's input comes from the dynamics, not from Γ
    # ranges.  1e-7 is well outside the marginal zone of the flips (|λ|-1 ~ 2e-7
    # < MARGINAL_TOL is still decided correctly, see test_near_flip_is_robust).
    assert find_orbit(gamma - 1e-7).signature == below
    assert find_orbit(gamma + 1e-7).signature == above


def test_unstable_orbit_reason():
    from dynsys.orbits.returnmap import flight_locked_orbit, solve_orbit

    orb = solve_orbit(4.0, flight_locked_orbit(4.0)["phase"], 1, 1)  # past the flip: λ < -1
    c = classify(orb)
    assert c.case == "other" and c.signature == "1T:I" and "unstable" in c.reason


@pytest.mark.parametrize("gamma", [2.0, 3.5, 4.2, 5.5, 7.0, 7.44])
def test_orbit_carries_its_classification(gamma):
    # orbit.case / orbit.classification are classify(orbit), computed once
    orb = find_orbit(gamma)
    c = classify(orb)
    assert orb.classification == c and orb.case == c.case
    assert orb.classification is orb.classification
    assert orb.to_dict()["case"] == c.case and orb.to_dict()["reason"] == c.reason
    assert c.to_dict() == {"case": c.case, "signature": c.signature, "reason": c.reason}
