"""Continuation of branches, loci in (Γ, r) and the chart (issue 17's acceptance).

References are independent of the code under test: closed forms of the r > 0
period-1 orbit (its fold nπ(1-r)/(1+r), its flip sqrt(K² + S²), its exact 2×2
Jacobian), the r = 0 closed forms of the paper's ball, and a separate method —
``tests/_bounce_reference.py``: its own flight, landing and hand-derived Jacobian,
Newton at fixed Γ and brentq on det(M + I) — for the flips of the cascade.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import dynsys
from dynsys.model.records import Status
from dynsys import Effects
from dynsys._validate import ParameterError
from dynsys.orbits import closed_forms as CF
from dynsys.orbits.continuation import ContinuationParameters, continue_orbit
from dynsys.orbits.loci import continue_locus
from dynsys.orbits.returnmap import solve_orbit
from tests import _bounce_reference as REF

TWO_PI = 2.0 * math.pi


def _period1(gamma, r):
    """The stable period-1 bouncing orbit at (Γ, r), solved by Newton from a perturbed closed form."""
    cf = CF.period_n_orbit(gamma, r, 1)
    orb = solve_orbit(gamma, cf["phase"] + 0.01, 1, 1, relative_velocity=cf["w_minus"] * 1.01,
                      effects=Effects(restitution=r))
    assert orb.converged and orb.pattern == "I"
    return orb


@pytest.fixture(scope="module")
def branch_r05():
    return continue_orbit(_period1(1.2, 0.5), "gamma", (1.0, 2.0))


def test_the_period1_branch_passes_its_fold_and_carries_the_flip(branch_r05):
    r = 0.5
    br = branch_r05
    assert br.status == "completed" and br.end == "range"  # both ways to the range's end (through the fold)
    (fold,) = br.of_kind("fold", signature="1T:I")
    (flip,) = br.of_kind("flip", signature="1T:I")
    # located by brentq on the arclength, to 1e-10 of the closed forms (oracles, not inputs)
    assert abs(fold.parameter - math.pi * (1 - r) / (1 + r)) <= 1e-10 and fold.located
    K, S = math.pi * (1 - r) / (1 + r), 2 * (1 + r * r) / (1 + r) ** 2
    assert abs(flip.parameter - math.hypot(K, S)) <= 1e-10 and flip.located
    # the fold joins the node/focus branch (stable) and the saddle branch (unstable): both at Γ = 1.3
    orbs = br.at(1.3)
    assert len(orbs) == 2
    stab = sorted(o.stable for o in orbs)
    assert stab == [False, True]
    # the branch turns at the fold: Γ decreases to it and increases after it
    i = int(np.argmin(br.values))
    assert 0 < i < len(br) - 1 and abs(br.values[i] - fold.parameter) < 1e-2


def test_the_saddle_multipliers_are_the_exact_jacobians(branch_r05):
    # at Γ = 1.3 the saddle (sin φ < 0) has the Jacobian of the closed-form orbit: trace
    # 1 + r² - Γ sin φ (1 + r)², det r² (docs/restitution.md); its multipliers to 1e-10,
    # and the independent hand-derived Jacobian of tests/_bounce_reference agrees
    r, g = 0.5, 1.3
    saddle = next(o for o in branch_r05.at(g) if not o.stable)
    cf = CF.period_n_orbit(g, r, 1, branch=-1)
    assert abs(math.remainder(saddle.phases[0] - cf["phase"], TWO_PI)) <= 1e-11
    tr, det = 1 + r * r - g * math.sin(cf["phase"]) * (1 + r) ** 2, r * r
    exact = np.sort(np.roots([1.0, -tr, det]).real)
    assert np.max(np.abs(np.sort(saddle.multipliers.real) - exact)) <= 1e-10
    _, _, J = REF.step(g, r, cf["phase"], cf["w_minus"])
    assert np.max(np.abs(np.sort(np.linalg.eigvals(J).real) - exact)) <= 1e-10


@pytest.mark.parametrize("r", [0.3, 0.5, 0.8])
def test_flips_to_period_64_against_the_independent_method(r):
    table = dynsys.cascade(effects=Effects(restitution=r))
    flips = [p for p in table.points if p.kind == "period-doubling"]
    periods = [int(p.after.split("T")[0]) for p in flips]
    assert periods == [2, 4, 8, 16, 32, 64]
    ref = []
    for k, p in enumerate(flips):
        m = periods[k] // 2
        gap = min(abs(p.gamma - q.gamma) for q in flips if q is not p)
        half = min(1e-6, 0.25 * gap)  # a bracket that holds only this flip
        g_ref = REF.flip_gamma(r, m, (p.gamma - half, p.gamma + half), (p.phase, p.relative_velocity))
        assert abs(p.gamma - g_ref) <= 1e-9, (k, p.gamma, g_ref)
        ref.append(g_ref)
    # δ estimates from the located flips, against those of the reference flips: each flip is
    # within 1e-9 and the smallest interval is ~1e-5 (r = 0.8) to ~6e-5, so 1e-3 bounds the difference
    d_ref = [(ref[k + 1] - ref[k]) / (ref[k + 2] - ref[k + 1]) for k in range(len(ref) - 2)]
    assert len(table.deltas) == len(d_ref)
    assert np.max(np.abs(np.array(table.deltas) - d_ref)) <= 1e-3


@pytest.mark.parametrize("r", [0.9, 0.95])
def test_the_cascade_near_r_one_reaches_period_64(r):
    # the doubled branch's range came from a fixed factor of (flip - seed): for r >= 0.9 the 2 -> 4
    # flip lies ~50 times farther and the cascade ended PARTIAL "without a flip"; the range now comes
    # from the flip sequence.  The flips through 4 -> 8 against the independent method (REF), to 1e-9
    table = dynsys.cascade(effects=Effects(restitution=r))
    assert table.status == "completed"
    flips = [p for p in table.points if p.kind == "period-doubling"]
    assert [int(p.after.split("T")[0]) for p in flips] == [2, 4, 8, 16, 32, 64]
    for k, p in enumerate(flips[:3]):
        m = 2 ** k
        half = min(1e-6, 0.25 * min(abs(p.gamma - q.gamma) for q in flips if q is not p))
        g_ref = REF.flip_gamma(r, m, (p.gamma - half, p.gamma + half), (p.phase, p.relative_velocity))
        assert abs(p.gamma - g_ref) <= 1e-9, (r, k, p.gamma, g_ref)


@pytest.mark.parametrize("r", [0.05, 0.2, 0.7, 0.97, 0.99])
def test_the_cascade_reaches_period_32_across_r(r):
    table = dynsys.cascade(effects=Effects(restitution=r), max_period=32)
    periods = [int(p.after.split("T")[0]) for p in table.points if p.kind == "period-doubling"]
    assert periods == [2, 4, 8, 16, 32] and table.status == "completed", (r, periods, table.message)


@pytest.fixture(scope="module")
def seed_cascade():
    return dynsys.cascade(effects=Effects(restitution=0.5), max_period=4)


def _flip_of_period(table, period):
    p = next(p for p in table.points if p.kind == "period-doubling" and p.before.startswith(f"{period}T"))
    br = table.branches[p.branch]
    return br, next(sp for sp in br.of_kind("flip") if abs(sp.parameter - p.gamma) < 1e-9)


def test_the_flip_locus_of_the_period1_orbit_is_the_closed_form(seed_cascade):
    br, sp = _flip_of_period(seed_cascade, 1)
    L = continue_locus(br, sp, to=(0.01, 0.95))
    assert L.kind == "flip" and L.status == "completed" and L.end == {"down": "range", "up": "range"}
    assert L.r_range == (0.01, 0.95)
    for r in np.linspace(0.01, 0.95, 50):
        (g,) = L.at(float(r))
        assert abs(g - CF.flip_gamma(float(r))) <= 1e-10, r
    # every point has a multiplier -1 (the augmented system's own equation)
    assert np.max(np.min(np.abs(L.multipliers + 1.0), axis=1)) <= 1e-8
    _check_seed_and_gaps(L)


def _check_seed_and_gaps(L):
    """A locus holds the point it was started from and has no gap in (Γ, r) larger than ds_max."""
    assert np.min(np.hypot(L.gamma - L.seed[0], L.values - L.seed[1])) <= 1e-12, L.seed
    assert np.all(np.hypot(np.diff(L.gamma), np.diff(L.values)) <= L.settings.ds_max * (1 + 1e-12))


def test_the_second_flip_locus_agrees_with_one_parameter_locations(seed_cascade):
    br, sp = _flip_of_period(seed_cascade, 2)
    L = continue_locus(br, sp, to=(0.2, 0.9))
    for r in (0.25, 0.4, 0.55, 0.7, 0.85):
        one = dynsys.cascade(effects=Effects(restitution=r), max_period=4)
        f = [p for p in one.points if p.kind == "period-doubling"][1]
        (g,) = L.at(r)
        assert abs(g - f.gamma) <= 1e-9, (r, g, f.gamma)


def test_the_fold_locus_is_the_closed_form_and_ends_at_gamma_one(seed_cascade):
    p = next(p for p in seed_cascade.points if p.kind == "saddle-node")
    br = seed_cascade.branches[p.branch]
    (sp,) = br.of_kind("fold")
    L = continue_locus(br, sp, to=(0.1, 0.95))
    # up in r the fold reaches Γ = 1 at (π - 1)/(π + 1) (the model needs Γ > 1): a stated end
    assert L.end["up"] == "domain"
    assert abs(L.r_range[1] - (math.pi - 1) / (math.pi + 1)) <= 1e-8
    for r in (0.1, 0.2, 0.3, 0.45):
        (g,) = L.at(r)
        assert abs(g - CF.saddle_node_gamma(r)) <= 1e-10
    _check_seed_and_gaps(L)


def test_the_r0_bands_points_lie_on_branches():
    # bands 1-3 of the paper's ball: the loss of sticking sqrt((nπ)² + 1), the flip
    # sqrt((nπ)² + 4), the onset of sticking and the grazing (closed forms) each found as a
    # special point of a continued branch to 1e-10; unstable branches are listed
    for n in (1, 2, 3):
        table = dynsys.cascade(n)
        sps = [sp for b in table.branches for sp in b.special_points if sp.kind != "range-end"]
        for kind, g_cf in (("loss-of-sticking", CF.loss_of_sticking_gamma(n)), ("flip", CF.period_doubling_gamma(n)),
                           ("onset-of-sticking", CF.onset_of_sticking_gamma(n)), ("grazing", CF.grazing_gamma(n))):
            near = [sp for sp in sps if abs(sp.parameter - g_cf) <= 1e-10]
            assert near, (n, kind, g_cf, sorted((sp.kind, sp.parameter) for sp in sps))
        # the flight-locked orbit past its flip: unstable, on the branch, invisible to a scan from rest
        locked = next(b for b in table.branches if b.signature == f"{n}T:I")
        past = locked.values > CF.period_doubling_gamma(n) + 1e-6
        assert past.any() and not locked.stable[past].any()
        listed = [b for b in table.to_dict()["branches"] if b["signature"] == f"{n}T:I"]
        assert listed and listed[0]["unstable_points"] > 0
        lo_u, hi_u = listed[0]["unstable_ranges"][-1]
        assert abs(lo_u - CF.period_doubling_gamma(n)) < 0.05 and hi_u > lo_u


def test_branches_are_data(branch_r05):
    d = json.loads(json.dumps(branch_r05.to_dict()))
    assert d["signature"] == "1T:I" and d["parameter"] == "gamma"
    assert len(d["points"]["values"]) == len(branch_r05)
    assert {sp["kind"] for sp in d["special_points"]} >= {"fold", "flip"}
    ds = branch_r05.to_xarray()
    assert ds.sizes["point"] == len(branch_r05) and ds["gamma"].attrs["units"] == "1"
    assert ds["gamma"].attrs["long_name"].startswith("dimensionless plate acceleration")
    assert json.loads(ds.attrs["special_points"])[0]["kind"] in ("fold", "flip", "range-end")


def test_every_continuation_loop_is_bounded_and_says_why():
    orb = _period1(1.2, 0.5)
    br = continue_orbit(orb, "gamma", (1.0, 2.0), settings=ContinuationParameters(max_steps=5))
    assert br.end == "steps" and br.status == "partial" and "max_steps" in br.message
    br = continue_orbit(orb, "gamma", (1.0, 2.0), max_seconds=1e-9)
    assert br.end == "time" and br.status == Status.TIME_LIMIT


def test_bad_input_is_one_line_naming_the_argument():
    orb = _period1(1.2, 0.5)
    for call, name in ((lambda: continue_orbit(orb, "gama", (1, 2)), "parameter"),
                       (lambda: continue_orbit(orb, "gamma", (2, 1)), "to"),
                       (lambda: continue_orbit(orb, "gamma", (1.5, 2)), "to"),
                       (lambda: continue_orbit("x", "gamma", (1, 2)), "orbit"),
                       (lambda: ContinuationParameters(ds=-1), "ds"),
                       (lambda: continue_locus(orb, None), "branch")):
        with pytest.raises(ParameterError) as e:
            call()
        assert e.value.argument == name and "\n" not in str(e.value)


def test_the_chart_small():
    from dynsys.explore.chart import chart

    ch = chart(restitution=(0.3, 0.7), max_period=2, boundary_points=3, workers=1)
    assert ch.status == "completed"
    kinds = sorted((L.kind, L.period) for L in ch.loci)
    assert kinds == [("flip", 1), ("flip", 2), ("fold", 1)]
    # the grazing/lower-end boundary at r = 0.3 and 0.5 is the fold (closed form as oracle)
    for r, g, k in zip(ch.grazing["r"], ch.grazing["gamma"], ch.grazing["kind"]):
        if r < 0.5:
            assert k == "fold" and abs(g - CF.saddle_node_gamma(r)) <= 1e-10
    # the chattering orbit's branch ends at each r, located
    assert all(k != "not-found" for k in ch.chattering["kind"])
    assert all(p <= 1e-10 for p in ch.chattering["precision"])
    d = json.loads(json.dumps(ch.to_dict()))
    assert len(d["loci"]) == 3 and d["units"]["r"]


def test_cli_chart_takes_the_papers_plate():
    # `dynsys chart` refused r = 0 (the paper's plate); at r = 0 its chattering boundary is the sticking
    # orbit's end, the loss of sticking sqrt(π² + 1) (closed form), and its loci reach r = 0
    out = subprocess.run([sys.executable, "-m", "dynsys", "chart", "--restitution-range", "0", "0.3", "--seed-restitution", "0.2", "--max-period",
                          "1", "--boundary-points", "2", "--workers", "1", "--json"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["restitution_range"] == [0.0, 0.3] and d["chattering"]["r"][0] == 0.0
    assert abs(d["chattering"]["gamma"][0] - CF.loss_of_sticking_gamma(1)) <= 1e-10, d["chattering"]
    assert any(min(B["points"]["restitution"]) == 0.0 for B in d["boundaries"])


def test_cli_chart_json():
    out = subprocess.run([sys.executable, "-m", "dynsys", "chart", "--restitution-range", "0.4", "0.6", "--max-period",
                          "1", "--boundary-points", "2", "--workers", "1", "--json"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert {L["kind"] for L in d["loci"]} == {"fold", "flip"} and d["status"] == "completed"
    bad = subprocess.run([sys.executable, "-m", "dynsys", "chart", "--restitution-range", "0.6", "0.4"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--restitution-range" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_the_flip_locus_in_gamma_and_drag():
    # the period-1 flip of the ball with linear drag, continued in (Γ, b) on heyoka (its
    # variational Γ and drag columns): at b = 0 it is the vacuum flip sqrt(π² + 4) (closed form),
    # at the seed b it is the one-parameter flip located on the Γ-branch
    from dynsys import Drag
    from dynsys.commands import drag_engine
    from dynsys.config.params import Drive

    eff = Effects(drag=Drag(law="linear", coefficient=0.777))
    orb = dynsys.find_orbit(3.5, effects=eff, engine=drag_engine(eff, Drive(gamma=3.5)))
    br = continue_orbit(orb, "gamma", (3.4, 3.9), direction="up", stop_at=("flip",))
    (flip,) = br.of_kind("flip")
    L = continue_locus(br, flip, parameter="drag", to=(0.0, 2.0))
    assert L.engine == "heyoka" and L.parameter == "drag" and L.status == "completed"
    (g0,) = L.at(0.0)
    assert abs(g0 - CF.period_doubling_gamma(1)) <= 1e-10
    (g1,) = L.at(0.777)
    assert abs(g1 - flip.parameter) <= 1e-9
    # more drag, a later flip (the drag takes energy out of each flight)
    (g2,) = L.at(1.5)
    assert g2 > g1 > g0


def test_a_branch_does_not_jump_onto_another_solution():
    # r = 0.005: the 4T branch born at the second flip ends where its flight grazes the plate
    # (3.951809, the separate r > 0 stack of the first round); a corrector that converges from
    # its prediction onto the 2T orbit run twice (another solution of P^4(x) = x) is refused, so
    # the branch does not run on to 4.011 as that orbit
    table = dynsys.cascade(effects=Effects(restitution=0.005))
    end = table.points[-1]
    assert end.kind == "grazing" and abs(end.gamma - 3.951808594) < 1e-8
    b4 = next(b for b in table.branches if b.signature == "4T:IIII")
    assert all(sp.located for sp in b4.special_points)
    ph = np.asarray(b4.impact_phases)
    assert np.min(np.abs(ph[:, 0] - ph[:, 2]) + np.abs(ph[:, 1] - ph[:, 3])) > 1e-3  # never the 2T orbit twice


def test_cli_continue_finds_the_census_and_continues_every_orbit(tmp_path):
    """Issue 17, point 5: ``dynsys continue --restitution 0.5 --gamma 1.2 --range 1.0 2.0 --json``:
    the orbits come from a census (never one start), each branch is continued both ways inside the
    range, and the special points are in the JSON: the 1T:I branch's fold at π(1−r)/(1+r) and
    flip at √(K²+S²) (closed forms, the test's oracles, to 1e-10)."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "dynsys", "continue", "--restitution", "0.5", "--gamma", "1.2",
                          "--gamma-range", "1.0", "2.0", "--starts", "12", "--json",
                          "--figure", str(tmp_path / "b.png")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    r = 0.5
    K, S = math.pi * (1 - r) / (1 + r), 2 * (1 + r * r) / (1 + r) ** 2
    assert d["status"] == "completed" and d["effects"]["restitution"] == 0.5
    assert {a["signature"] for a in d["census"]["attractors"]} >= {"1T:I", "1T:C"}  # coexisting at Γ = 1.2
    (b,) = [b for b in d["branches"] if b["signature"] == "1T:I"]
    kinds = {s["kind"]: s["parameter"] for s in b["special_points"] if s["kind"] != "range-end" and s["segment"] == 0}
    assert abs(kinds["fold"] - K) <= 1e-10 and abs(kinds["flip"] - math.hypot(K, S)) <= 1e-10
    assert min(b["points"]["values"]) >= 1.0 - 1e-12 and max(b["points"]["values"]) <= 2.0 + 1e-12
    assert (tmp_path / "b.png").stat().st_size > 10_000
    bad = subprocess.run([sys.executable, "-m", "dynsys", "continue", "--gamma", "1.2", "--gamma-range", "1.5", "2.0"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--gamma-range" in bad.stderr


@pytest.mark.parametrize("max_seconds", [0.3, 2.0])
def test_the_chart_stops_near_its_budget(max_seconds):
    """chart() ran its seed cascade and both pools without the budget (the tasks had their own
    deadlines, but the cascade, the compile-ahead and the pool did not): dynsys chart --max-period 2
    --boundary-points 2 --max-seconds 1.34 took 5.7 s (fuzz).  It now ends near its budget with
    TIME_LIMIT, the boundary points it did not reach marked "time"."""
    import time

    from dynsys.explore.chart import chart

    t0 = time.monotonic()
    # the whole chart (24 boundary r, periods 1-8) takes 3.8 s on two free cores, more under load:
    # 0.3 s always ends it; 2.0 s ends it on this machine, but a faster one may finish in time, and
    # then the chart must be complete (no task marked "time"): either way it ends near its budget
    ch = chart(max_period=8, workers=2, max_seconds=max_seconds)
    wall = time.monotonic() - t0
    assert wall < max_seconds + 1.5, wall
    marked = "time" in ch.chattering["kind"] + ch.grazing["kind"] or "loci not computed" in ch.message
    if max_seconds < 1.0:
        assert ch.status == Status.TIME_LIMIT, ch.status
    if ch.status == Status.TIME_LIMIT:  # what the budget cut is said: a task marked, or the seed cascade
        assert marked or ch.seed["status"] == Status.TIME_LIMIT.value, (ch.message, ch.seed["status"])
    else:
        assert ch.status == Status.COMPLETED and not marked, (ch.status, ch.message)


def test_figure_paths_are_checked_before_computing(tmp_path):
    """dynsys continue --figure sub/b.png ended, after computing, in a FileNotFoundError traceback
    (the folder did not exist; fuzz seed 21 cli #1091).  The folder is now made, and a path that
    cannot be written is refused in one line naming --figure before any computation."""
    run = lambda *a: subprocess.run([sys.executable, "-m", "dynsys", *a], capture_output=True, text=True,  # noqa
                                    timeout=300, cwd=tmp_path)
    ok = run("continue", "--gamma", "2.5", "--gamma-range", "2", "3", "--starts", "4", "--figure", "sub/b.png")
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "sub" / "b.png").read_bytes().startswith(b"\x89PNG")
    (tmp_path / "afile").write_text("")
    for cmd in (["continue", "--gamma", "2.5", "--gamma-range", "2", "3"], ["chart", "--max-period", "1"]):
        for fig in ("afile/x.png", "."):
            bad = run(*cmd, "--figure", fig)
            lines = bad.stderr.strip().splitlines()
            assert bad.returncode == 2 and len(lines) == 1 and "--figure" in lines[0], bad.stderr


def _band_range_of(table):
    ends = [sp.parameter for b in table.branches for sp in b.special_points if sp.kind == "range-end"]
    return table.gamma_range[0], max(ends)


def test_cascade_branches_end_where_plain_continuation_ends():
    # the r = 0 cascade hands its located points to its branches (continuation.KNOWN_EVENTS,
    # checked on the branch instead of bisected for) and steps its sticking branches up to
    # STICKING_DS_MAX: every special point must be where a plain continuation with the default
    # settings and no known events puts it (its own bisection and itinerary refinement), to the
    # located precision (2e-12 relative: LOCATE_RTOL on each side)
    from dynsys.orbits.continuation import KNOWN_EVENTS

    assert KNOWN_EVENTS.get() == ()  # the cascade's points do not leak out of it
    for n in (1, 2):
        table = dynsys.cascade(n)
        lo, hi = _band_range_of(table)
        for br in table.branches:
            plain = continue_orbit(br.orbit(len(br) // 2), "gamma", (lo, hi), nonsmooth="stop")
            assert plain.signature == br.signature and plain.end == br.end, (n, br, plain)
            mine = sorted((sp.kind, sp.parameter) for sp in br.special_points if sp.kind != "range-end")
            theirs = sorted((sp.kind, sp.parameter) for sp in plain.special_points if sp.kind != "range-end")
            assert [k for k, _ in mine] == [k for k, _ in theirs], (n, br.signature, mine, theirs)
            for (_, a), (_, b) in zip(mine, theirs):
                if a < 1.0 + 1e-6:
                    continue  # the sticking branch's end as Γ -> 1, where its flight vanishes: no event to locate
                assert abs(a - b) <= 2e-12 * a, (n, br.signature, a, b)


def test_a_known_event_is_checked_not_assumed(monkeypatch):
    # a known event is the branch's end only if the branch has its orbit just before it and none
    # just after: a wrong one (1e-7 before or after the true loss of sticking of 1T:S) is refused
    # and the branch locates its end itself; the right one is taken without the bisection
    from types import SimpleNamespace

    from dynsys.orbits import continuation as C
    from dynsys.orbits import events as E

    table = dynsys.cascade(1, branches=False)
    true = next(p for p in table.points if p.kind == "loss-of-sticking")
    assert abs(true.gamma - CF.loss_of_sticking_gamma(1)) <= 1e-10
    orb = dynsys.find_orbit(2.5)
    assert orb.signature == "1T:S"
    plain = continue_orbit(orb, "gamma", (2.0, 3.5), nonsmooth="stop")
    own = plain.of_kind("loss-of-sticking")[0].parameter
    calls = []
    real = E._correct  # the bisection's corrector (dynsys.orbits.events)
    monkeypatch.setattr(E, "_correct", lambda *a: calls.append(1) or real(*a))
    for shift in (-1e-7, 1e-7, 0.0):
        ev = SimpleNamespace(gamma=true.gamma + shift, kind="loss-of-sticking", before="1T:S", after="1T:I",
                             uncertainty=1e-14, located=True, detail="test event")
        calls.clear()
        token = C.KNOWN_EVENTS.set((ev,))
        try:
            br = continue_orbit(orb, "gamma", (2.0, 3.5), nonsmooth="stop")
        finally:
            C.KNOWN_EVENTS.reset(token)
        end = br.of_kind("loss-of-sticking")[0]
        assert abs(end.parameter - own) <= 2e-12 * own, (shift, end.parameter, own)
        if shift:
            assert calls, "a wrong known event must leave the branch to its own bisection"
            assert end.parameter != ev.gamma
        else:
            assert not calls and end.parameter == ev.gamma and end.precision <= 2.0 * C.LOCATE_RTOL * own * (1 + 1e-9)


def test_census_branches_json_names_the_engines_that_made_it():
    # the JSON's engine is read from the census and the branches, not written as a literal: a
    # branch made on another engine shows up in it
    import dataclasses

    from dynsys.orbits.continuation import census_branches

    cb = census_branches(1.2, (1.1, 1.3), effects=Effects(restitution=0.5), starts=4)
    assert cb.to_dict()["engine"] == "kernel" and cb.census.engine == "kernel"
    other = dataclasses.replace(cb, branches=cb.branches[:1] + (dataclasses.replace(cb.branches[0], engine="heyoka"),))
    assert other.to_dict()["engine"] == ["heyoka", "kernel"]
