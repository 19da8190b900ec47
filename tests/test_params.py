"""Parameter records: validation names the argument and value; conversions are exact."""

import math

import pytest

import dynsys
from dynsys import Drive, Grains, ParameterError
from dynsys.config.params import critical_gamma


@pytest.mark.parametrize(
    "kwargs, arg",
    [
        ({"gamma": 1.0}, "gamma"),
        ({"gamma": 0.5}, "gamma"),
        ({"gamma": float("nan")}, "gamma"),
        ({"gamma": float("inf")}, "gamma"),
        ({"gamma": 3.0, "frequency_hz": 0.0}, "frequency_hz"),
        ({"gamma": 3.0, "frequency_hz": -20.0}, "frequency_hz"),
        ({"gamma": 3.0, "frequency_hz": float("nan")}, "frequency_hz"),
        ({"gamma": 3.0, "g": 0.0}, "g"),
        ({"gamma": 3.0, "g": -9.8}, "g"),
        ({"gamma": "3"}, "gamma"),
        ({"gamma": True}, "gamma"),
    ],
)
def test_drive_rejects_bad_input(kwargs, arg):
    with pytest.raises(ParameterError) as ei:
        Drive(**kwargs)
    assert ei.value.argument == arg
    assert arg in str(ei.value) and repr(kwargs[arg]) in str(ei.value)


def test_gamma_at_most_one_says_the_ball_never_leaves():
    with pytest.raises(ParameterError, match="never leaves"):
        Drive(gamma=1.0)


@pytest.mark.parametrize(
    "kwargs, arg",
    [
        ({"e": 1.0, "lam": 1e-6, "m": 1e-7}, "e"),
        ({"e": -0.1, "lam": 1e-6, "m": 1e-7}, "e"),
        ({"e": float("nan"), "lam": 1e-6, "m": 1e-7}, "e"),
        ({"e": 0.9, "lam": 0.0, "m": 1e-7}, "lam"),
        ({"e": 0.9, "lam": -1e-6, "m": 1e-7}, "lam"),
        ({"e": 0.9, "lam": 1e-6, "m": 0.0}, "m"),
        ({"e": 0.9, "lam": 1e-6, "m": float("inf")}, "m"),
    ],
)
def test_grains_reject_bad_input(kwargs, arg):
    with pytest.raises(ParameterError) as ei:
        Grains(**kwargs)
    assert ei.value.argument == arg


def test_records_are_frozen_and_keyword_only():
    d = Drive(gamma=3.0)
    with pytest.raises(Exception):
        d.gamma = 4.0  # frozen
    with pytest.raises(TypeError):
        Drive(3.0)  # keyword-only


def test_amplitude_and_scales_from_definitions():
    # Γ = 4π²f²A/g  =>  A = Γ g / (2πf)²; exact up to rounding of a few flops
    d = Drive(gamma=4.2, frequency_hz=20.0, g=9.80665)
    assert d.amplitude_m == pytest.approx(4.2 * 9.80665 / (2 * math.pi * 20.0) ** 2, rel=4e-16)
    assert 4 * math.pi**2 * d.frequency_hz**2 * d.amplitude_m / d.g == pytest.approx(4.2, rel=1e-15)
    assert d.velocity_scale_m_s == pytest.approx(9.80665 / (2 * math.pi * 20.0), rel=4e-16)
    assert d.period_s == 0.05
    # round trips
    assert d.velocity_from_si(d.velocity_to_si(1.2345)) == pytest.approx(1.2345, rel=4e-16)
    assert d.length_from_si(d.length_to_si(0.75)) == pytest.approx(0.75, rel=4e-16)
    assert d.time_from_si(d.time_to_si(2 * math.pi)) == pytest.approx(2 * math.pi, rel=4e-16)
    assert d.time_to_si(2 * math.pi) == pytest.approx(d.period_s, rel=4e-16)


def test_paper_defaults():
    g = dynsys.PAPER_GRAINS
    assert (g.e, g.lam, g.m) == (0.95, 1e-6, 9e-8)
    assert dynsys.Drive(gamma=3.0).frequency_hz == 20.0


def test_critical_gamma_matches_its_definition():
    """Γ_cn is where the take-off flight (from tau_s = asin(1/Γ), leaving with the
    plate's velocity) lands exactly n periods later (docs/model.md).  Reference:
    the root in Γ of the mpmath reference gap h(2πn) (tests/_reference.py, 50
    digits), not the formula; 1 ulp: critical_gamma is one correctly rounded hypot."""
    import mpmath as mp
    from _reference import reference_gap

    for n in (1, 2, 3):
        with mp.workdps(50):
            exact = mp.findroot(lambda G: reference_gap(G, mp.asin(1 / G), 2 * mp.pi * n), 1 + 3.2 * n)
            assert abs(mp.mpf(critical_gamma(n)) - exact) <= math.ulp(critical_gamma(n))
    with pytest.raises(ParameterError):
        critical_gamma(0)


def test_default_g_reproduces_the_papers_well_velocity():
    """The paper: at Γ ≈ 4.6 ball and plate move at -35.035 cm/s (f = 20 Hz).

    That is the grazing landing at the end of band 1 (docs/model.md): the package's
    Γ* (:func:`dynsys.orbits.bifurcation.grazing_gamma`), the plate velocity at
    that landing from a closed-form engine run just below Γ*, and the Drive's
    velocity scale g/ω.  With g = 9.80665 m/s² this is -35.066 cm/s; the paper
    rounds Γ* to 4.6 and does not state g, so agreement to 0.1 % is what can be asked.
    """
    from dynsys.orbits.bifurcation import grazing_gamma

    gs = grazing_gamma(1) - 1e-9
    rec = dynsys.simulate(gs, n_impacts=1, engine="closed-form").impacts
    v = float(rec.v_plate[0]) * Drive(gamma=gs).velocity_scale_m_s * 100
    assert v == pytest.approx(-35.035, rel=1e-3)


def test_an_impact_law_and_effects_with_different_restitutions_are_refused_by_kernel_and_lanes():
    # both take a law or effects (step.impact.check_same_restitution): naming two restitutions is one
    # line naming both, never a silent choice of one; the same restitution twice is accepted
    from dynsys import Effects, ParameterError
    from dynsys.engines.kernel import KernelEngine
    from dynsys.explore.sweeps import lane_law
    from dynsys.step.impact import ImpactLaw

    law = ImpactLaw(restitution=0.5)
    for make in (lambda e: KernelEngine(law, effects=e), lambda e: lane_law(law, e)):
        with pytest.raises(ParameterError, match=r"impact_law=.*has restitution 0.5 but effects .* have 0.3"):
            make(Effects(restitution=0.3))
        make(Effects(restitution=0.5))
