"""Branches through nonsmooth events, events that are verified, precision that bounds the error (issue 26).

Every reference is independent of the code under test: the closed forms of the paper's
ball and of the r > 0 period-1 orbit (oracles), ``tests/_bounce_reference.py`` (its own
flight and gap, Newton at fixed Γ), the attractor ``find_orbit`` reaches by iterating
the map from a start, and brentq on a gap written out here.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

import dynsys
from dynsys import Effects
from dynsys._validate import ParameterError
from dynsys.orbits import closed_forms as CF
from dynsys.orbits.branch import Branch
from dynsys.orbits.continuation import ContinuationParameters, continue_orbit, switch_at_flip
from dynsys.orbits.returnmap import find_orbit, solve_orbit
from dynsys.model.records import Status
from tests import _bounce_reference as REF

TWO_PI = 2.0 * math.pi


def _wrap(x):
    return math.remainder(x, TWO_PI)


def _orbit_r(gamma, r, n=1, branch=1):
    cf = CF.period_n_orbit(gamma, r, n, branch=branch)
    orb = solve_orbit(gamma, cf["phase"], n, 1, relative_velocity=cf["w_minus"], effects=Effects(restitution=r))
    assert orb.converged and orb.pattern == "I"
    return orb


def _least_interior_gap(gamma, phi, w_plus, s_end):
    """The least interior local minimum of the gap of a flight (REF's gap), or +inf: grid + brentq on h'."""
    s = np.linspace(0.0, s_end, 400001)[1:-1]
    h = REF._gap(s, gamma, phi, w_plus)
    i = np.flatnonzero((h[1:-1] < h[:-2]) & (h[1:-1] <= h[2:])) + 1
    if not len(i):
        return math.inf
    rate = lambda x: w_plus - x + gamma * (math.cos(phi) - math.cos(phi + x))  # noqa: E731

    best = math.inf
    for k in i:
        a, b = s[k - 1], s[k + 1]
        x = brentq(rate, a, b, xtol=1e-15) if rate(a) * rate(b) < 0 else s[k]
        best = min(best, float(REF._gap(x, gamma, phi, w_plus)))
    return best


# -----------------------------------------------------------------------------
# the reproducers of the issue
# -----------------------------------------------------------------------------


def test_a_corrector_failure_is_no_event():
    # newton_tol = 1e-17 is below the map's rounding: the corrector fails at every step.  Before,
    # the bisection "located" grazings at 1.29965 and 1.30000 with precision 1e-12 (none exists)
    sad = _orbit_r(1.3, 0.5, branch=-1)
    br = continue_orbit(sad, "gamma", (1.0, 2.0), settings=ContinuationParameters(newton_tol=1e-17))
    assert br.end == "newton" and br.status == Status.PARTIAL
    assert [sp.kind for sp in br.special_points if sp.kind != "range-end"] == []
    assert "not an event" in br.message or "not a verified event" in br.message


@pytest.mark.parametrize("gamma", [263.658, 264.149, 265.04, 267.367, 299.0])
def test_the_node_branch_to_300_has_no_false_grazing(node300, gamma):
    # the r = 0.5 node continued up from Γ = 1.3 "grazed" at 263.658, 264.149, 265.04 and 267.367 (a
    # rounding floor of |w⁻| ~ Γ taken for an event); it now reaches Γ = 300 without a grazing, and the
    # independent map confirms a regular flight there (REF: first landing after a full cycle, gap > 0)
    br = node300
    assert br.end == "range" and br.range[1] == 300.0 and not br.of_kind("grazing")
    (o,) = br.at(gamma)
    r = 0.5
    phi, w = float(o.phases[0]), float(o.relative_velocities[0])
    phi1, w1, _ = REF.step(gamma, r, phi, w, s_max=TWO_PI + 0.5)  # a grid of 3e-4 rad: the landing's dip
    assert abs(phi1 - phi - TWO_PI) <= 1e-9 and abs(w1 - w) <= 1e-9 * abs(w)
    assert _least_interior_gap(gamma, phi, -r * w, TWO_PI) > 1.0


@pytest.fixture(scope="module")
def node300():
    return continue_orbit(_orbit_r(1.3, 0.5), "gamma", (1.3, 300.0), direction="up", nonsmooth="stop")


def test_the_saddle_grazing_at_n2_is_its_own():
    # n = 2, r = 0.05: the saddle continued up ends where its flight grazes the plate, 6.050256674201502
    # (independently: brentq on the least interior gap of the closed-form saddle's flight, REF's gap).
    # Before, the bisection strayed onto the node and reported a grazing at 6.429 with the node's orbit
    r, n = 0.05, 2
    br = continue_orbit(_orbit_r(5.9, r, n, branch=-1), "gamma", (5.5, 7.5), direction="up", nonsmooth="stop")
    (end,) = [sp for sp in br.special_points if sp.kind != "range-end"]

    def least(g):
        cf = CF.period_n_orbit(g, r, n, branch=-1)
        return _least_interior_gap(g, cf["phase"], cf["w_plus"], TWO_PI * n)

    g_ref = brentq(least, 6.04, 6.06, xtol=1e-14)
    assert abs(g_ref - 6.050256674201502) <= 1e-10
    assert end.kind == "grazing" and abs(end.parameter - g_ref) <= 1e-10 and end.precision <= 1e-10
    cf = CF.period_n_orbit(end.parameter, r, n, branch=-1)  # the saddle's own state, not the node's
    assert abs(_wrap(end.state[0] - cf["phase"])) <= 1e-6 and abs(end.state[1] - cf["w_minus"]) <= 1e-6


@pytest.mark.parametrize("r", [0.05, 0.1, 0.2, 0.3, 0.45])
def test_fold_precision_bounds_the_true_error(r):
    # at a fold the bracket of a sign change collapses in the parameter (p is extremal along the
    # branch); the fold is refined on its own equations and its precision bounds the error against
    # the closed form π(1-r)/(1+r) (before: 4.8e-13 off at r = 0.05 with a stated precision of 4.4e-16)
    g0 = CF.saddle_node_gamma(r) * 1.05 + 0.02
    br = continue_orbit(_orbit_r(g0, r), "gamma", (1.0, g0 + 0.01), direction="down", nonsmooth="stop")
    (fold,) = br.of_kind("fold")
    err = abs(fold.parameter - CF.saddle_node_gamma(r))
    assert err <= fold.precision <= 1e-12, (err, fold.precision)
    assert fold.interval[0] <= CF.saddle_node_gamma(r) <= fold.interval[1]


def test_the_fold_locus_reaches_its_codimension_two_end():
    # the period-1 fold locus stopped at r = 0.0204586986 ("grazing") while one-parameter branches
    # still found folds at r = 0.020458; its true end is where the fold's own orbit grazes the plate,
    # located to 1e-9 and checked on both sides by one-parameter continuation in Γ
    from dynsys.orbits.loci import continue_locus

    casc = dynsys.cascade(effects=Effects(restitution=0.5), max_period=2)
    p = next(p for p in casc.points if p.kind == "saddle-node")
    br = casc.branches[p.branch]
    (sp,) = br.of_kind("fold")
    L = continue_locus(br, sp, to=(0.01, 0.95))
    assert L.end["down"] == "event"
    end = min(L.ends, key=lambda e: e.parameter)
    assert end.kind == "grazing" and end.parameter <= 0.020458 and end.precision <= 1e-9
    assert L.status == Status.COMPLETED
    r_end = end.parameter

    # independent: the closed-form fold orbit's flight (REF's gap) touches the plate at r_end —
    # its least interior gap is positive above (a genuine fold) and negative below (no such orbit)
    def least(r):
        g = CF.saddle_node_gamma(r)
        cf = CF.period_n_orbit(g, r, 1)
        return _least_interior_gap(g, cf["phase"], cf["w_plus"], TWO_PI)

    assert least(r_end + 1e-7) > 0.0 > least(r_end - 1e-7)
    r_ref = brentq(least, r_end - 1e-6, r_end + 1e-6, xtol=1e-15)
    assert abs(r_end - r_ref) <= 1e-9, (r_end, r_ref)
    # and one-parameter continuation in Γ just above the end finds the fold where the closed form has it
    r = r_end + 3e-8
    g0 = CF.saddle_node_gamma(r) + 0.01
    b = continue_orbit(_orbit_r(g0, r), "gamma", (2.9, g0), direction="down", nonsmooth="stop")
    (fold,) = b.of_kind("fold")
    assert abs(fold.parameter - CF.saddle_node_gamma(r)) <= 1e-10


# -----------------------------------------------------------------------------
# the r = 0 diagram from one seed
# -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def seed_r0():
    return continue_orbit(find_orbit(2.0), "gamma", (2.0, 8.0))


def test_one_seed_covers_the_r0_diagram_from_2_to_8(seed_r0):
    br = seed_r0
    assert br.status == Status.COMPLETED and br.end == "range"
    segs = br.segments
    assert segs[0].signature == "1T:S" and len(segs) >= 5
    # every segment but the seed's is joined to its parent by an event of the parent, at its first point
    for k, s in enumerate(segs[1:], start=1):
        sp = br.special_points[s.joined_by]
        assert sp.segment == s.parent and s.first_end == "join"
        assert abs(br.values[s.start] - sp.parameter) <= max(sp.precision, 1e-12) * 10 + 1e-13, (k, s, sp)
    # the segments' Γ ranges cover [2, 8]
    spans = sorted((float(br.values[s.start:s.stop].min()), float(br.values[s.start:s.stop].max())) for s in segs)
    reach = spans[0][1]
    assert spans[0][0] == 2.0
    for lo, hi in spans[1:]:
        assert lo <= reach + 1e-9, (lo, reach)
        reach = max(reach, hi)
    assert reach == 8.0


def test_one_seed_locates_the_bands_events_at_their_closed_forms(seed_r0):
    br = seed_r0
    want = [("loss-of-sticking", CF.loss_of_sticking_gamma(1)), ("flip", CF.period_doubling_gamma(1)),
            ("branch-point", CF.period_doubling_gamma(1)), ("onset-of-sticking", CF.onset_of_sticking_gamma(1)),
            ("grazing", CF.grazing_gamma(1)), ("loss-of-sticking", CF.loss_of_sticking_gamma(2)),
            ("flip", CF.period_doubling_gamma(2)), ("onset-of-sticking", CF.onset_of_sticking_gamma(2))]
    for kind, g in want:
        near = [sp for sp in br.of_kind(kind) if abs(sp.parameter - g) <= 1e-10]
        assert near, (kind, g, [(s.kind, s.parameter) for s in br.special_points])
        assert all(sp.located and sp.precision <= 1e-10 for sp in near)


def test_one_seed_joins_meet(seed_r0):
    # each join: the parent's last orbit and the child's first, on the two sides of the event; at a
    # loss or onset of sticking and at a flip they are equal to 1e-10.  At the grazings of the take-off
    # flight at a window end (Γ*_1 = 4.6033: 2T:IS -> 2T:S) the orbits meet with a cube-root law:
    # (checked on the itinerary) the distance falls as d^(1/3) in the distance d from the event
    br = seed_r0
    for s in br.segments[1:]:
        sp = br.special_points[s.joined_by]
        (c,) = [c for c in sp.continuations if c.get("followed")] or [None]
        assert c is not None
        if sp.kind in ("loss-of-sticking", "onset-of-sticking"):
            assert c["join_distance"] <= 1e-10, (sp.kind, sp.parameter, c)
        elif sp.kind == "flip":
            # the doubled segment starts at its branch point: the parent's flip orbit run twice
            i = s.start
            assert abs(br.values[i] - sp.parameter) == 0.0
            assert abs(_wrap(br.phase[i] - sp.state[0])) <= 1e-10
    from dynsys.orbits.bifurcation import itinerary

    g = CF.grazing_gamma(1)
    dist = []
    for d in (1e-8, 1e-11, 1e-14):
        a, b = itinerary(g - d), itinerary(g + d)
        assert (a.signature, b.signature) == ("2T:IS", "2T:S")
        dist.append(abs(a.landings[-1].phase - b.landings[-1].phase))
    slopes = np.diff(np.log(dist)) / np.log(1e-3)
    assert np.all(np.abs(slopes - 1.0 / 3.0) < 0.08), (dist, slopes)


def test_past_each_event_the_segment_is_the_attractor_found_from_a_start_near_it(seed_r0):
    # 1e-3 past each followed join the segment's orbit equals the attractor find_orbit reaches there
    # from a start next to it (where that orbit is stable)
    br = seed_r0
    checked = 0
    for k, s in enumerate(br.segments[1:], start=1):
        sp = br.special_points[s.joined_by]
        vals = br.values[s.start:s.stop]
        up = vals[-1] > vals[0]
        g = sp.parameter + (1e-3 if up else -1e-3)
        if not (vals.min() <= g <= vals.max()):
            continue
        mine = [o for o in br.at(g) if o.signature == s.signature]
        assert len(mine) == 1, (k, s.signature, g)
        o = mine[0]
        if not o.stable:
            continue
        ref = find_orbit(g, start=dynsys.Start(phase=float(o.phases[0]) + 1e-3))
        assert ref.converged and ref.signature == o.signature, (k, ref.signature, o.signature)
        d = min(abs(_wrap(float(p) - float(o.phases[0]))) for p in ref.phases)
        assert d <= 1e-9, (k, s.signature, d)
        checked += 1
    assert checked >= 5


def test_the_r05_chattering_orbit_ends_where_its_hops_leave():
    # r = 0.5: the chattering orbit 1T:C continued up from Γ = 1.2 ends in a verified chatter end
    # (its own landing's hops stop accumulating: the steps from it change C -> I across the bracket),
    # 1.5973488312 (before: a "grazing" the classifier fell back to).  Past it the orbit that meets it
    # has 29 small hops per cycle; with max_impacts raised the branch follows it, and in the middle of
    # that segment its orbit is the attractor find_orbit reaches from a start next to it
    orb = find_orbit(1.2, effects=Effects(restitution=0.5))
    assert orb.signature == "1T:C"
    br = continue_orbit(orb, "gamma", (1.2, 2.0), direction="up", max_impacts=32, max_segments=3)
    sp = br.of_kind("chatter-end")[0]
    assert abs(sp.parameter - 1.5973488312) <= 1e-10 and sp.precision <= 1e-10
    followed = [c for c in sp.continuations if c.get("followed")]
    assert followed and followed[0]["pattern"] == "I" * 29
    s = br.segments[1]
    assert s.parent == 0 and s.pattern == "I" * 29
    vals = br.values[s.start:s.stop]
    g = 0.5 * (vals.min() + vals.max())
    (o,) = [o for o in br.at(g) if o.signature == s.signature]
    assert o.stable
    ref = find_orbit(g, effects=Effects(restitution=0.5),
                     start=dynsys.Start(phase=float(o.phases[0]), velocity=0.0))
    assert ref.converged and ref.signature == o.signature
    d = min(abs(_wrap(float(p) - float(o.phases[0]))) + abs(float(w) - float(o.relative_velocities[0]))
            for p, w in zip(ref.phases, ref.relative_velocities))
    assert d <= 1e-9
    # by default the 29-hop continuation is listed with why it is not followed
    plain = continue_orbit(orb, "gamma", (1.2, 2.0), direction="up")
    (c,) = plain.of_kind("chatter-end")[0].continuations
    assert not c["followed"] and "max_impacts" in c["why"]


# -----------------------------------------------------------------------------
# what a branch holds
# -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def r05():
    return continue_orbit(_orbit_r(1.2, 0.5), "gamma", (1.0, 2.0))


def test_smooth_special_points_are_bracketed_by_their_index(r05, seed_r0):
    # values[index] and values[index + 1] bracket every smooth special point but a fold (whose branch
    # turns there); an index off by one fails this
    n = 0
    for br in (r05, seed_r0):
        for sp in br.special_points:
            if sp.kind in ("flip", "neimark-sacker", "branch-point"):
                a, b = sorted(br.values[sp.index:sp.index + 2])
                assert a - sp.precision <= sp.parameter <= b + sp.precision, (sp.kind, sp.index, a, sp.parameter, b)
                assert br.segment[sp.index] == br.segment[sp.index + 1] == sp.segment
                n += 1
    assert n >= 6


def test_branch_points_are_not_flips(r05):
    # the doubled branch's vertex is a branch-point (where it meets its parent, at the parent's flip);
    # of_kind("flip") on the doubled segment returns its own flip, and switch_at_flip works from it
    two = [s for s in r05.segments if s.signature == "2T:II"]
    assert two
    (bp,) = r05.of_kind("branch-point", signature="2T:II")
    (parent_flip,) = r05.of_kind("flip", signature="1T:I")
    assert bp.parameter == parent_flip.parameter and abs(bp.parameter - CF.flip_gamma(0.5)) <= 1e-10
    own = r05.of_kind("flip", signature="2T:II")[0]
    assert own.parameter > bp.parameter + 0.1
    o4, q = switch_at_flip(r05, own)
    assert o4.signature == "4T:IIII" and abs(q - own.parameter) < 1e-2
    with pytest.raises(ParameterError):
        switch_at_flip(r05, bp)


def test_branch_as_data_round_trips_field_by_field(r05):
    br = r05
    d = json.loads(json.dumps(br.to_dict()))
    back = Branch.from_dict(d)
    for f in ("values", "phase", "relative_velocity", "stable", "newton_iterations", "step", "arclength",
              "fold_test", "flip_test", "segment", "n_unstable"):
        np.testing.assert_array_equal(getattr(back, f), getattr(br, f), err_msg=f)
    for f in ("impact_phases", "impact_velocities"):
        np.testing.assert_array_equal(getattr(back, f), getattr(br, f), err_msg=f)
    np.testing.assert_allclose(back.multipliers, br.multipliers, rtol=0, atol=1e-14 * np.abs(br.multipliers).max())
    assert back.segments == br.segments and back.settings == br.settings and back.effects == br.effects
    for a, b in zip(back.special_points, br.special_points):
        for f in ("kind", "index", "parameter", "interval", "precision", "state", "test_values", "located",
                  "detail", "tangent", "segment", "continuations"):
            va, vb = getattr(a, f), getattr(b, f)
            assert va == vb or (isinstance(va, tuple) and all(
                (x == y) or (isinstance(x, float) and math.isnan(x) and math.isnan(y)) for x, y in zip(va, vb))), f
    for f in ("parameter", "pattern", "period", "status", "end", "message", "gamma", "engine", "algorithm"):
        assert getattr(back, f) == getattr(br, f), f
    # the number of unstable multipliers and the arclength are what a ContResult user looks for
    assert set(np.unique(br.n_unstable)) <= {0, 1, 2} and np.any(br.n_unstable == 1)
    assert np.all(np.isfinite(br.arclength))
    seed = br.points_of(0)
    assert br.arclength[seed][0] < 0.0 < br.arclength[seed][-1]  # signed from the seed, down side negative
    assert np.all(np.diff(br.arclength[seed]) > 0.0)
    assert all(len(sp.tangent) == 3 and abs(np.linalg.norm(sp.tangent) - 1) < 1e-12
               for sp in br.special_points if sp.kind in ("fold", "flip"))
    # a reloaded branch continues and switches exactly as the original
    i = int(np.flatnonzero(br.segment == 0)[len(np.flatnonzero(br.segment == 0)) // 3])
    o1, o2 = br.orbit(i), back.orbit(i)
    assert np.array_equal(o1.phases, o2.phases)
    c1 = continue_orbit(o1, "gamma", (1.02, 1.6), nonsmooth="stop")
    c2 = continue_orbit(o2, "gamma", (1.02, 1.6), nonsmooth="stop")
    assert np.array_equal(c1.values, c2.values) and np.array_equal(c1.phase, c2.phase)
    f1, f2 = br.of_kind("flip")[0], back.of_kind("flip")[0]
    s1, s2 = switch_at_flip(br, f1), switch_at_flip(back, f2)
    assert s1[1] == s2[1] and np.array_equal(s1[0].phases, s2[0].phases)
    ds = br.to_xarray()
    assert ds.attrs["Conventions"].startswith("CF") and ds["n_unstable"].attrs["units"] == "1"
    assert all("long_name" in ds[v].attrs for v in list(ds.data_vars) + list(ds.coords))
    assert json.loads(ds.attrs["segments"])[0]["signature"] == "1T:I"
    assert ds.attrs["status"] == br.status.value and ds.attrs["engine"] == br.engine
    assert json.loads(ds.attrs["effects"])["restitution"] == 0.5
    np.testing.assert_array_equal(ds["n_unstable"].values, br.n_unstable)
    np.testing.assert_array_equal(ds["arclength"].values, br.arclength)
    tangents = [sp["tangent"] for sp in json.loads(ds.attrs["special_points"])]
    assert tangents == [list(sp.tangent) for sp in br.special_points]
    assert Branch.from_xarray(ds) == br


def test_a_branch_is_a_result_and_continues_when_reloaded(r05, tmp_path):
    # the dynsys.results contract: == field by field (directly, through JSON, through save -> dynsys.load),
    # the figure drawn into the given Axes without a file; and continue_orbit takes the branch itself
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    br = r05
    back = Branch.from_dict(json.loads(json.dumps(br.to_dict())))
    assert back == br and back.solver is None
    p = br.save(tmp_path / "branch")
    assert dynsys.load(p) == br
    changed = br.to_dict()
    changed["special_points"][1]["tangent"][0] += 1e-15  # the comparison sees one changed digit of a tangent
    assert Branch.from_dict(changed) != br
    ax = Figure().subplots()
    assert br.plot(ax=ax) is ax and len(ax.lines) > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["branch.json"]
    # continued again over a wider range, from its seed with its own settings: the original and the reloaded
    # branch give the same points (bit for bit), which include the original's points and go past its range
    lo, hi = 1.0, br.range[1]  # the range r05 was continued over (its fold at 1.0472 turns it back up)
    a = continue_orbit(br, "gamma", (lo, hi + 0.05), nonsmooth="stop")
    b = continue_orbit(back, "gamma", (lo, hi + 0.05), nonsmooth="stop")
    for f in ("values", "phase", "relative_velocity", "stable", "arclength"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert [(s.kind, s.parameter) for s in a.special_points] == [(s.kind, s.parameter) for s in b.special_points]
    assert a.settings == br.settings and a.range[1] == hi + 0.05
    # the original's seed segment inside its range is among the new seed segment's points (same seed, same
    # settings: the same steps), and the new one goes on past the old range end
    old = (br.segment == 0) & (br.values > lo) & (br.values < hi)
    new = a.segment == 0
    assert np.count_nonzero(old) > 10
    dist = np.hypot(br.values[old][:, None] - a.values[new][None, :], br.phase[old][:, None] - a.phase[new][None, :])
    assert np.max(np.min(dist, axis=1)) <= 1e-9
    assert np.any(a.values[new] > hi)
    with pytest.raises(ParameterError) as e:
        continue_orbit(br, "restitution", (0.4, 0.6))
    assert e.value.argument == "parameter"


def test_small_input_errors_name_the_argument():
    orb = _orbit_r(1.2, 0.5)
    br = continue_orbit(orb, "gamma", (1.1, 1.6), stop_at="flip", direction="up")
    assert br.end == "stop" and br.of_kind("flip")  # one kind as a string (was read as 'f', 'l', ...)
    for to, words in (((math.nan, 2.0), "finite"), ((1.1, math.inf), "finite"), ("ab", "a pair")):
        with pytest.raises(ParameterError) as e:
            continue_orbit(orb, "gamma", to)
        assert e.value.argument == "to" and words in str(e.value), str(e.value)
    with pytest.raises(ParameterError) as e:
        continue_orbit(orb, "gamma", (1.1, 1.6), nonsmooth="skip")
    assert e.value.argument == "nonsmooth"


# -----------------------------------------------------------------------------
# nonsmooth loci: the chart's boundaries as continued curves
# -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def chattering_locus():
    from dynsys.explore.chart import _boundary_locus

    return _boundary_locus("chattering", 0.5, 0.95, 4.0, None)


def _check_curve(L, lo=0.01, hi=0.95):
    # the locus holds its seed (the event it was started from) and has no gap larger than ds_max
    assert np.min(np.hypot(L.gamma - L.seed[0], L.values - L.seed[1])) <= 1e-12, L.seed
    inside = (L.values >= lo) & (L.values <= hi)
    assert np.count_nonzero(inside) >= 50
    steps = np.hypot(np.diff(L.gamma), np.diff(L.values))
    assert np.all(steps <= L.settings.ds_max * (1 + 1e-12)) and np.all(steps > 0.0)
    assert np.all(L.precision <= 1e-9), np.max(L.precision)  # every point a located event
    assert L.values.min() <= lo and L.values.max() >= hi


def test_the_chattering_boundary_is_a_continued_curve(chattering_locus):
    # the chattering orbit's end (a chatter end) followed in r: every point a located event, at most
    # ds_max apart, equal to the one-parameter event (a branch from Γ = 1.02 at that r) to 1e-9
    from dynsys.explore.chart import _chatter_end

    L = chattering_locus
    assert L.kind == "chatter-end" and L.signature == "1T:C" and L.method == "event"
    _check_curve(L)
    # a locus is a result: equal through JSON, CF-labelled
    from dynsys.orbits.loci import Locus

    assert Locus.from_dict(json.loads(json.dumps(L.to_dict()))) == L
    ds = L.to_xarray()
    assert all("long_name" in ds[v].attrs for v in list(ds.data_vars) + list(ds.coords))
    for r in (0.05, 0.2, 0.35, 0.6, 0.9):
        (g,) = L.at(r)
        g1, kind, prec, sig = _chatter_end(r, 4.0, None)
        assert kind == "chatter-end" and sig == "1T:C"
        assert abs(g - g1) <= 1e-9, (r, g, g1)
    # at r = 0 (the paper's plate) the chattering orbit is the sticking one, and its end its loss of sticking
    assert L.values.min() == 0.0
    assert abs(L.gamma[np.argmin(L.values)] - CF.loss_of_sticking_gamma(1)) <= 1e-9


def test_the_band1_grazing_locus_reaches_the_papers_plate():
    # the chattering 2T:IC's flight grazing at the window end, followed from r = 0.001 down to r = 0,
    # where it is the paper's grazing Γ*_1 of band 1 (the take-off flight lands at tau_e), and up to r = 0.95
    from dynsys.explore.chart import _boundary_locus

    L = _boundary_locus("band-1 grazing", 0.001, 0.95, 4.0, None)
    assert L.kind == "grazing" and L.signature == "2T:IC"
    _check_curve(L)
    i0 = int(np.argmin(L.values))
    assert L.values[i0] == 0.0 and abs(L.gamma[i0] - CF.grazing_gamma(1)) <= 1e-9
    # at 5 r against the one-parameter event: the 2T:IC orbit solved afresh (Newton at fixed Γ, 1e-3 on its valid
    # side, from the locus point's state) and continued in Γ to its grazing.  Both against the closed form too:
    # the take-off of 2T:IC is from sticking (its flight does not depend on r), so its grazing at the window end
    # is Γ*_1 at every r.  The landing there is tangential at tau_e (a triple root of the gap): bisection alone
    # placed it 1.2e-8 .. 6.8e-8 off with a stated precision of 1e-10; the event is now located on the window-end
    # gap of the landing flight (docs/continuation.md, "Precision"), and its precision must bound its error
    for r in (0.02, 0.15, 0.3, 0.5, 0.7):
        j = int(np.argmin(np.abs(L.values - r)))
        r_j, g_j = float(L.values[j]), float(L.gamma[j])
        g0 = g_j - L.towards * 1e-3
        orb = solve_orbit(g0, float(L.phase[j]), L.period, len(L.pattern), keep_pattern=True,
                          relative_velocity=float(L.relative_velocity[j]), effects=Effects(restitution=r_j))
        assert orb.converged and orb.signature == "2T:IC", (r_j, orb.signature)
        br = continue_orbit(orb, "gamma", (g0, g0 + 0.05) if L.towards > 0 else (g0 - 0.05, g0), nonsmooth="stop",
                            direction="up" if L.towards > 0 else "down")
        (sp,) = [q for q in br.special_points if q.kind != "range-end"]
        assert sp.kind == "grazing"
        assert abs(sp.parameter - g_j) <= 1e-9 and abs(g_j - CF.grazing_gamma(1)) <= 1e-9, (r_j, g_j, sp.parameter)
        assert abs(sp.parameter - CF.grazing_gamma(1)) <= max(sp.precision, 1e-14), (sp.parameter, sp.precision)
        assert abs(g_j - CF.grazing_gamma(1)) <= max(L.precision[j], 1e-14), (g_j, L.precision[j])


def test_the_chart_lists_its_codimension_two_points(tmp_path):
    # where the fold and flip loci end on the grazing loci of their own orbits, and where the chattering
    # boundary crosses the period-1 flip locus and the bouncing orbit's lower end (each named with both curves)
    from dynsys.explore.chart import chart

    ch = chart(restitution=(0.01, 0.6), max_period=1, boundary_points=3, workers=1)
    assert ch.status == Status.COMPLETED, ch.message
    kinds = {c["kind"] for c in ch.codim2}
    assert "fold-grazing" in kinds and "crossing" in kinds
    fold_end = next(c for c in ch.codim2 if c["kind"] == "fold-grazing")
    assert abs(fold_end["r"] - 0.0204576) <= 1e-6 and fold_end["curves"][1].startswith("grazing")
    cross = sorted(c["r"] for c in ch.codim2 if c["kind"] == "crossing")
    assert any(0.13 < r < 0.18 for r in cross) and any(0.41 < r < 0.46 for r in cross), cross
    assert {B.kind for B in ch.boundaries} >= {"chatter-end", "grazing"}
    d = json.loads(json.dumps(ch.to_dict(), default=float))
    assert d["boundaries"] and d["codim2"]
    # the chart is a result: equal through JSON (NaN kept) and through save -> dynsys.load, CF-labelled,
    # drawn into the given Axes
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from dynsys.explore.chart import Chart

    assert Chart.from_dict(d) == ch
    assert dynsys.load(ch.save(tmp_path / "chart")) == ch
    ds = ch.to_xarray()
    assert all("long_name" in ds[v].attrs for v in list(ds.data_vars) + list(ds.coords))
    assert ds.attrs["status"] == ch.status.value and json.loads(ds.attrs["codim2"]) == json.loads(
        json.dumps(list(ch.codim2)))
    ax = Figure().subplots()
    assert ch.plot(ax=ax) is ax and len(ax.lines) >= len(ch.loci) + len(ch.boundaries)


def test_a_nonsmooth_event_being_verified_ends_at_the_budget_not_after_it():
    # fuzz api #503 of seed 9001: cascade(1, effects=Effects(restitution=0.0275, drag=Drag('linear',
    # 0.792)), max_seconds=4.9) ran 59-98 s: verifying a chatter's event (the orbits past it, Newton on
    # heyoka steps with their hops) never looked at the deadline. Now the march ends on the budget,
    # and an event search cut by it is no verdict (no special point, end 'time', not 'newton')
    import time

    import dynsys

    eff = dynsys.Effects(restitution=0.0375153, drag=dynsys.Drag(law="linear", coefficient=0.692133))
    dynsys.find_orbit(3.0, effects=eff)  # heyoka's compile for these effects, outside the measured call
    import scipy.optimize  # noqa: F401  (its first import, 0.3-0.9 s and not stoppable, outside it too: load 8)
    t0 = time.monotonic()
    table = dynsys.cascade(1, effects=eff, max_seconds=2.0)
    wall = time.monotonic() - t0
    assert table.status == "time-limit" and "budget" in table.message, (table.status, table.message)
    # was 25-33 s; then 3.6 s (idle): far_side's Newton solves, the smooth locator's brentq and the seed's
    # Newton did not poll the deadline. Now 2.00-2.01 s idle: what is left is one Newton iteration
    assert wall < 2.0 + 1.0, wall
    for br in table.branches:
        assert br.end != "newton" or "budget" not in br.message
    # the seed orbit's Newton keeps the deadline too: a budget spent inside it is said, not "not found"
    tiny = dynsys.cascade(1, effects=eff, max_seconds=1e-6)
    assert tiny.status == "time-limit" and "budget" in tiny.message, (tiny.status, tiny.message)
