"""One impact map for every effect (issue 16): effects reach every layer, engines agree, nothing is pasted.

References: the closed forms of dynsys.orbits.closed_forms (oracles only), an
independent mpmath linear-drag flight (tests/_reference.py), the kernel engine
against heyoka (independent methods: closed-form flight vs integrated flow).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import dynsys
from dynsys import Drag, Effects, ParameterError, PeriodicOrbit, Start
from dynsys.engines.heyoka import HeyokaEngine
from dynsys.engines.kernel import KernelEngine
from dynsys.model.hybrid import TWO_PI, wrap_phase
from dynsys.orbits import bifurcation as B
from dynsys.step.impact import ImpactLaw
from tests._reference import ref_linear_drag_gap, ref_linear_drag_window_start

DRAG = Effects(drag=Drag(law="linear", coefficient=0.777))


class AlwaysStick(ImpactLaw):
    """A custom window rule: the ball never leaves at once (it sticks until tau_s)."""

    def departs(self, phase, gamma, tau_s=None):
        return False


def _cli(*args):
    out = subprocess.run([sys.executable, "-m", "dynsys.cli", *args], capture_output=True, text=True, timeout=600)
    return out.returncode, out.stdout, out.stderr


# -- a custom impact law reaches every engine ---------------------------------------------------


@pytest.mark.parametrize("engine", ["kernel", "heyoka"])
def test_a_custom_window_rule_is_honoured_by_every_engine(engine):
    # Γ = 3.5: the paper's law gives 1T:I (never stuck); AlwaysStick sticks at every impact,
    # in runs and in map steps, on both engines (heyoka dropped the law at r = 0)
    eng = dynsys.get_engine(engine)
    run = eng.run(3.5, n_impacts=20, impact_law=AlwaysStick())
    assert run.ok and run.impacts.stuck.all() and len(run.impacts) == 20
    paper = eng.run(3.5, n_impacts=20)
    assert not paper.impacts.stuck.any()
    st = eng.map_step(float(paper.impacts.phase[-1]), 3.5, impact_law=AlwaysStick())
    assert st.stuck and st.kind == "S"
    orb = dynsys.find_orbit(3.5, engine=engine, impact_law=AlwaysStick())
    assert orb.converged and orb.pattern == "S" and orb.engine == engine


def test_an_impact_law_with_restitution_is_the_restitution_model():
    a = dynsys.find_orbit(1.3, impact_law=ImpactLaw(0.5))
    b = dynsys.find_orbit(1.3, effects=Effects(restitution=0.5))
    assert a.signature == b.signature == "1T:C"
    assert np.array_equal(a.phases, b.phases) and np.array_equal(a.relative_velocities, b.relative_velocities)
    assert a.effects == b.effects == Effects(restitution=0.5)


def test_the_orbit_type_is_one_for_every_effect_set():
    orb = dynsys.find_orbit(2.0, effects=Effects(restitution=0.5))
    assert type(orb) is PeriodicOrbit
    d = orb.to_dict()
    assert d["effects"]["restitution"] == 0.5 and "C" in d["pattern"] and d["engine"] == "kernel"
    cls = dynsys.classify(orb)
    assert cls.case == "other" and "r = 0.5" in cls.reason
    assert len(repr(orb)) < 400  # a compact repr, not a dump
    # a bad argument to classify names the type, not a multi-kilobyte repr
    with pytest.raises(ParameterError) as exc:
        dynsys.classify("x" * 5000)
    assert len(str(exc.value)) < 200


# -- engines are built from the call's effects ----------------------------------------------------


def test_an_engine_instance_built_for_other_effects_is_refused():
    with pytest.raises(ParameterError, match="effects") as exc:
        dynsys.find_orbit(3.0, effects=DRAG, engine=HeyokaEngine())
    msg = str(exc.value)
    assert "drag=None" in msg and "linear" in msg and len(msg) < 400  # names both models, briefly
    with pytest.raises(ParameterError, match="effects"):
        dynsys.find_orbit(2.0, effects=Effects(restitution=0.5), engine=KernelEngine())
    # the same instance with the same effects is used (and says so)
    eng = HeyokaEngine(effects=DRAG)
    assert dynsys.find_orbit(3.0, effects=DRAG, engine=eng).engine == "heyoka"


@pytest.mark.parametrize("gamma", [1.4, 1.9, 2.5])
def test_heyoka_with_restitution_is_heyoka_and_agrees_with_the_kernel(gamma):
    # --engine heyoka with --restitution used to run the kernel silently
    rc, out, err = _cli("orbit", "--gamma", str(gamma), "--restitution", "0.5", "--engine", "heyoka", "--json")
    d = json.loads(out)
    rck, outk, _ = _cli("orbit", "--gamma", str(gamma), "--restitution", "0.5", "--json")
    k = json.loads(outk)
    assert d["engine"] == "heyoka" and k["engine"] == "kernel", err
    assert d["signature"] == k["signature"] and d["converged"]
    # phases to 1e-11 rad: both solve the same map, by a closed form and by integration
    dp = [abs(wrap_phase(a - b)) for a, b in zip(d["phases"], k["phases"])]
    assert max(dp) <= 1e-11


# -- locators evaluate the engine's own flow and window -------------------------------------------


def test_the_drag_loss_of_sticking_is_at_the_drag_window():
    # the take-off flight from the drag window's start lands one cycle later at that same
    # phase: checked with an independent mpmath linear-drag flight (the vacuum window's
    # take-off phase, where the old locator put it, gives a clearly nonzero gap)
    ctx = B._Maps(None, None, DRAG)
    pa, pb = B.probe(3.31, _ctx=ctx), B.probe(3.33, _ctx=ctx)
    assert (pa.signature, pb.signature) == ("1T:S", "1T:I")
    pt = B.locate_transition(3.31, 3.33, pa, pb, _ctx=ctx)
    assert pt.kind == "loss-of-sticking" and pt.uncertainty <= 1e-12
    beta = HeyokaEngine(effects=DRAG).drag_coefficient
    ws = ref_linear_drag_window_start(pt.gamma, beta)
    assert abs(float(ws) - ctx.window(pt.gamma)[0]) < 1e-14
    gap = float(ref_linear_drag_gap(pt.gamma, beta, ws, TWO_PI))
    assert abs(gap) < 1e-9  # |dgap/dΓ| ~ 6: Γ to ~2e-10
    vac = float(ref_linear_drag_gap(pt.gamma, beta, math.asin(1 / pt.gamma), TWO_PI))
    assert abs(vac) > 1e-3


@pytest.mark.slow
def test_the_drag_cascade_completes_without_spurious_points():
    t = dynsys.cascade(1, effects=DRAG)
    assert t.status == dynsys.Status.COMPLETED and t.engine == "heyoka", t.message
    assert [p.kind for p in t.points] == ["lift-off", "loss-of-sticking", "period-doubling", "onset-of-sticking",
                                          "grazing"]
    # the band of the drag model ends at its own grazing (the take-off flight reaches the window end)
    lo, hi = t.gamma_range
    assert t.points[-1].gamma == pytest.approx(hi, abs=1e-12) and hi > dynsys.grazing_gamma(1)


def test_the_heyoka_cascade_grazing_comes_from_heyoka(monkeypatch):
    # the grazing locator asks the engine for the flight's minimum gap; on heyoka it is
    # heyoka's flow (the closed-form flight must not be consulted)
    def forbidden(*a, **k):
        raise AssertionError("the kernel's flight was consulted during a heyoka location")

    monkeypatch.setattr(KernelEngine, "flight_minimum", forbidden)
    ctx = B._Maps("heyoka")
    g0 = dynsys.grazing_gamma(1)
    pa, pb = B.probe(g0 - 0.004, _ctx=ctx), B.probe(g0 + 0.004, _ctx=ctx)
    pt = B.locate_transition(pa.gamma, pb.gamma, pa, pb, _ctx=ctx)
    assert pt.kind == "grazing" and abs(pt.gamma - g0) <= 1e-9
    # the heyoka flight minimum itself equals the closed form's to rounding
    ts = math.asin(1 / 4.6)
    a = HeyokaEngine().flight_minimum(ts, 4.6, 0.0, TWO_PI, TWO_PI + math.pi - 2 * ts)
    monkeypatch.undo()
    b = KernelEngine().flight_minimum(ts, 4.6, 0.0, TWO_PI, TWO_PI + math.pi - 2 * ts)
    assert abs(a[0] - b[0]) < 1e-12 and abs(a[1] - b[1]) < 1e-7


# -- Lyapunov exponents say when the map resets -------------------------------------------------


def test_lyapunov_is_honest_when_steps_chatter():
    L = dynsys.lyapunov_exponents(2.0, effects=dynsys.Effects(restitution=0.5), n_steps=2000)
    assert L.exponents == (-math.inf, -math.inf) and L.resets > 0 and L.chattering_steps > 0
    assert L.sum_law is None and "superstable" in L.message  # the sum law does not hold there
    # a chaotic bouncing attractor: no reset, the sum law holds exactly
    L = dynsys.lyapunov_exponents(1.75, effects=dynsys.Effects(restitution=0.5), n_steps=5000, start=Start(phase=0.3, height=0.0, velocity=3.0))
    assert L.resets == 0 and L.exponents[0] > 0.2
    assert sum(L.exponents) == pytest.approx(L.sum_law, abs=1e-12)


def test_the_energy_command_takes_the_effects():
    # --restitution reaches the energy report (a swap that is ignored would give the r = 0 numbers)
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "dynsys", "energy", "--gamma", "2.5", "--restitution", "0.5",
                          "--json"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    rep = dynsys.energy_report(2.5, effects=dynsys.Effects(restitution=0.5))
    assert d["effects"]["restitution"] == 0.5 and d["power_W"] == rep.power_W
    assert abs(d["power_W"] - dynsys.energy_report(2.5).power_W) > 1e-3 * abs(rep.power_W)
