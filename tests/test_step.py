"""The one impact step (dynsys.step) and the engines built on it (issue 9).

Oracles: mpmath (tests/_reference.py and direct evaluation of Eq. (3)/(10)), the
cascade points computed by the OLD code before issue 9 (tests/data, a regression
fixture, not hand-typed), finite differences of the map, the heyoka engine (an
independent flow), and the band argument (a landing lies where the ball is inside
the plate's band).
"""

import json
import math
import os

import mpmath as mp
import numpy as np
import pytest

from dynsys import ParameterError, Start
from dynsys.engines.protocol import ENGINES, default_engine_name, get_engine, resolve_engine
from dynsys.model.hybrid import takeoff_phase
from dynsys.orbits import bifurcation as bif
from dynsys.orbits.returnmap import find_orbit, impact_map, iterate_map, orbit_conditioning, solve_orbit
from dynsys.step.flight import gap_and_rate, gap_and_rate_array, land
from dynsys.step.impact import INELASTIC, ImpactLaw
from dynsys.step.kernel import step
from dynsys.step.limits import KERNEL_MAX_GAMMA

FIXTURE = os.path.join(os.path.dirname(__file__), "data", "cascade_points_v1.json")


def _mp_gap(G, t0, h0, w0, s):
    G, t0, h0, w0, s = (mp.mpf(x) for x in (G, t0, h0, w0, s))
    return (G * mp.sin(t0) + h0) + (G * mp.cos(t0) + w0) * s - s * s / 2 - G * mp.sin(t0 + s)


@pytest.mark.parametrize("band", [1, 2, 3])
def test_cascade_points_are_those_of_the_old_code(band):
    """Same kinds, signatures and Γ (≤ 1e-12) as the pre-issue-9 code (fixture written by it)."""
    old = json.load(open(FIXTURE))[str(band)]
    tab = bif.cascade(band)
    assert tab.status == "completed" and old["status"] == "ok" and tab.engine == "kernel"
    assert [p.kind for p in tab.points] == [p["kind"] for p in old["points"]]
    assert [(p.before, p.after) for p in tab.points] == [(p["before"], p["after"]) for p in old["points"]]
    # 1e-12: the acceptance bound; the two landing solvers differ by rounding only
    assert max(abs(p.gamma - q["gamma"]) for p, q in zip(tab.points, old["points"])) <= 1e-12


@pytest.mark.parametrize("kind_gamma", [(1.5, 0.3), (3.3, 1.0), (4.6, 0.7), (7.3, 0.25), (11.5, 1.4)])
def test_array_and_scalar_forms_match_mpmath(kind_gamma):
    """The numpy form of the one gap definition equals Eq. (3)/(10) to rounding of its terms."""
    G, t0 = kind_gamma
    s = np.linspace(0.0, 2 * (G + 1), 301)
    a0 = G * math.sin(t0) - 1.0
    h, dh = gap_and_rate_array(s, 0.0, 0.0, a0, G * math.sin(t0), G * math.cos(t0))
    for x, hx in zip(s, h):
        ref = float(_mp_gap(G, t0, 0, 0, x))
        assert abs(hx - ref) <= 2e-15 * (0.5 * (G + 1) * x * x + G * (x + 2) + 1)
        assert hx == gap_and_rate(float(x), 0.0, 0.0, a0, G * math.sin(t0), G * math.cos(t0))[0]


@pytest.mark.parametrize("gamma", [1e3, 1e6, 1e10, KERNEL_MAX_GAMMA])
def test_large_gamma_landing_is_a_root_inside_the_band(gamma):
    """O(1) landing solve at huge Γ: a root of the exact gap, where the ball is inside [-Γ, Γ]."""
    ts = takeoff_phase(gamma)
    for t0 in (ts, 1.0, 1.5):
        ok, s, w, _, _ = land(gamma, t0, 0.0, 0.0, ts)
        assert ok and s > 0 and w < 0
        y = gamma * math.sin(t0) + gamma * math.cos(t0) * s - 0.5 * s * s
        assert -gamma * (1 + 1e-9) <= y <= gamma * (1 + 1e-9)
        # the gap's terms are ~Γ s: the root is exact to their rounding (mpmath at 40 digits)
        with mp.workdps(40):
            assert abs(float(_mp_gap(gamma, t0, 0, 0, s))) <= 1e-14 * gamma * (s + 1)
    res = get_engine("kernel").run(gamma, n_impacts=3)
    assert res.ok and len(res.impacts) == 3


def test_gamma_beyond_the_kernel_limit_is_refused():
    with pytest.raises(ParameterError, match="KERNEL_MAX_GAMMA") as exc:
        get_engine("kernel").run(1e308, n_impacts=1)
    assert exc.value.argument == "gamma"


@pytest.mark.parametrize("gamma,phase", [(3.5, 0.6), (4.2, 1.1), (6.45, 0.9)])
def test_step_derivatives_match_finite_differences(gamma, phase):
    """dφ'/dφ and dw⁻'/dφ (and the restitution columns) against central differences."""
    ts = takeoff_phase(gamma)
    for law in (INELASTIC, ImpactLaw(restitution=0.4)):
        st = step(phase, gamma, ts, law, -1.3)
        assert not st.stuck
        h = 1e-6
        up, dn = step(phase + h, gamma, ts, law, -1.3), step(phase - h, gamma, ts, law, -1.3)
        # 1e-5 relative: central differences with h = 1e-6 on a smooth map
        assert st.derivative == pytest.approx((up.phase - dn.phase) / (2 * h), rel=1e-5)
        assert st.velocity_derivative == pytest.approx(
            (up.relative_velocity - dn.relative_velocity) / (2 * h), rel=1e-5, abs=1e-7)
        uw, dw = step(phase, gamma, ts, law, -1.3 + h), step(phase, gamma, ts, law, -1.3 - h)
        assert st.derivative_w == pytest.approx((uw.phase - dw.phase) / (2 * h), rel=1e-5, abs=1e-9)
        assert st.velocity_derivative_w == pytest.approx(
            (uw.relative_velocity - dw.relative_velocity) / (2 * h), rel=1e-5, abs=1e-9)


def test_swapping_the_impact_law_changes_every_layer():
    """A law that never lets the ball leave at once reaches maps, itineraries and probes alike."""

    class AlwaysStick(ImpactLaw):
        def departs(self, phase, gamma, tau_s=None):
            return abs(phase - (tau_s if tau_s is not None else takeoff_phase(gamma))) == 0.0

    law = AlwaysStick()
    g = 3.5  # the paper's law gives the flight-locked 1T:I orbit here (no sticking)
    assert bif.probe(g).signature == "1T:I"
    assert impact_map(1.0, g, impact_law=law).stuck
    assert not impact_map(1.0, g).stuck
    assert all(s.stuck for s in iterate_map(1.0, g, 4, impact_law=law)[1:])
    assert bif.itinerary(g, impact_law=law).closed
    assert "S" in bif.probe(g, impact_law=law).signature


@pytest.mark.parametrize("gamma", [2.0, 3.5, 4.0, 6.45, 7.2083, 8.4958, 10.2125, 11.0708])
def test_kernel_and_heyoka_orbits_agree_and_are_labelled(gamma):
    """The two engines' searches are independent (run, Newton and multipliers each their own)."""
    k = find_orbit(gamma)
    h = find_orbit(gamma, engine="heyoka")
    assert k.engine == "kernel" and h.engine == "heyoka"
    assert k.signature == h.signature
    # 1e-12 rad: issue 9's acceptance; event location and the closed form agree to ~1e-14
    assert np.max(np.abs(np.asarray(k.phases) - np.asarray(h.phases))) <= 1e-12
    assert h.multiplier == pytest.approx(k.multiplier, abs=1e-9)


def test_ill_conditioned_orbit_both_engines_within_rounding_of_mpmath():
    """10T:IIIIS at Γ = 10.6417: four instantaneous impacts in a row multiply a landing's
    error by ~300 before the stick resets it, so two double-precision engines need not
    agree to 1e-12 here (measured 1.4e-12).  Each is checked against the 50-digit
    reference instead: within conditioning × 4e-15 rad, 4e-15 being a few ulp of a
    landing (both engines' first landings are within 2.4e-15 of mpmath)."""
    from _reference import reference_run

    g = 10.6417
    k = find_orbit(g)
    h = find_orbit(g, engine="heyoka")
    assert k.signature == h.signature == "10T:IIIIS"
    cond = orbit_conditioning(k)
    assert 100.0 < cond < 1000.0  # the reason this orbit is tested apart
    ref = reference_run(g, 5, phase=takeoff_phase(g))
    ref_ph = [float(mp.fmod(x.time, 2 * mp.pi)) for x in ref.impacts]
    for o in (k, h):
        err = max(min(abs(p - r) for r in ref_ph) for p in o.phases)
        assert err <= cond * 4e-15, (o.engine, err, cond)


def test_registry_and_default_engine():
    assert default_engine_name() == "kernel"
    assert {"kernel", "heyoka"} <= set(ENGINES)
    assert resolve_engine("closed-form").name == "kernel"
    with pytest.raises(ParameterError):
        resolve_engine("nope")
    orb = solve_orbit(3.5, 0.5, 1, 1, engine=get_engine("kernel"))
    assert orb.converged and orb.engine == "kernel"


def test_find_orbit_raises_its_period_bound():
    """Γ = 101 has a 61T orbit (issue 10): found after doubling the bound; checked by exact recurrence."""
    orb = find_orbit(101.0)
    assert orb.converged and orb.period == 61 and "raising the period bound" in orb.message
    m = orb.impacts_per_period
    rec = get_engine("kernel").run(101.0, n_impacts=2 * m, transient=3000).impacts
    np.testing.assert_allclose(rec.phase[m:], rec.phase[:m], atol=1e-12)
    assert rec.cycle[m] - rec.cycle[0] == 61
    # an explicit bound is kept, and the message names the bound that ended the search
    short = find_orbit(101.0, max_period=32)
    assert not short.converged and "max_period = 32" in short.message


def test_closed_form_event_leaves_the_global_precision_alone():
    before = mp.mp.dps
    pt = bif.locate_loss_of_sticking(1)
    g = bif.closed_form_event("edge-s", "S", pt.gamma, cycles=1)
    assert mp.mp.dps == before
    assert g == pytest.approx(bif.loss_of_sticking_gamma(1), abs=1e-12)


def test_energy_report_passes_the_frequency_to_the_drive():
    from dynsys.physics.energy import energy_report

    r30 = energy_report(3.0, frequency_hz=30.0)
    r20 = energy_report(3.0)
    assert r30.drive.frequency_hz == 30.0 and r30.signature == r20.signature
    with pytest.raises(ParameterError, match="frequency_hz"):
        energy_report(3.0, frequency_hz=30.0, drive=r20.drive)


def test_start_from_height_runs_on_the_kernel():
    """A start above the plate: the first landing is the first root of the closed-form gap (mpmath)."""
    st = Start(phase=0.4, height=2.0, velocity=1.5)
    res = get_engine("kernel").run(4.0, n_impacts=2, start=st)
    s = res.impacts.time[0] - 0.4
    assert abs(float(_mp_gap(4.0, 0.4, 2.0, 1.5, s))) <= 1e-13
    assert all(_mp_gap(4.0, 0.4, 2.0, 1.5, s * j / 400) > 0 for j in range(1, 400))


def test_cascade_grid_bounds():
    coarse = bif.cascade(1, grid_step=0.05)  # coarser than GRID_STEP_MAX, fine enough not to be refused
    assert coarse.status == "partial" and "GRID_STEP_MAX" in coarse.message
    with pytest.raises(ParameterError, match="MAX_GRID_POINTS"):
        bif.cascade(1, grid_step=1e-300)


@pytest.mark.parametrize("engine", ["kernel", "heyoka"])
def test_orbit_cli_names_its_engine(engine):
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "dynsys.cli", "orbit", "--gamma", "4", "--json", "--engine", engine],
                         capture_output=True, text=True, check=True).stdout
    d = json.loads(out)
    assert d["engine"] == engine and d["signature"] == "2T:IS"
