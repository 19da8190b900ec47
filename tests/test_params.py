"""Parameter records: validation names the argument and value; conversions are exact."""

import math

import pytest

import dynsys
from dynsys import Drive, Grains, ParameterError, critical_gamma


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
    assert dynsys.paper_drive(3.0).frequency_hz == 20.0


def test_critical_gamma_matches_its_definition():
    for n in (1, 2, 3):
        assert critical_gamma(n) == pytest.approx(math.sqrt((n * math.pi) ** 2 + 1), rel=2e-16)
    with pytest.raises(ParameterError):
        critical_gamma(0)


def test_default_g_reproduces_the_papers_well_velocity():
    """The paper: at Γ ≈ 4.6 ball and plate move at -35.035 cm/s (f = 20 Hz).

    The well is the grazing point sqrt(Γ²-1) + arcsin(1/Γ) = 3π/2 (docs/model.md), where the
    velocity is -sqrt(Γ²-1) g/ω.  With g = 9.80665 m/s² this is -35.066 cm/s; the paper
    rounds Γ* to 4.6 and does not state g, so agreement to 0.1 % is what can be asked.
    """
    from scipy.optimize import brentq

    gs = brentq(lambda G: math.sqrt(G * G - 1) + math.asin(1 / G) - 1.5 * math.pi, 4, 5, xtol=1e-14)
    v = -math.sqrt(gs * gs - 1) * Drive(gamma=gs).velocity_scale_m_s * 100
    assert v == pytest.approx(-35.035, rel=1e-3)
