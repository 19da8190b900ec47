"""The recurrence-based finder (issue 27, point 3): attractors found and told apart by their state-grid cells.

Oracles: the default census (start by start, by signature), single-start runs of the engine from
the representative starts (find_orbit), long independent runs of the map (a chaotic transient's
ends on one set), and the Python form of the compiled core bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

import dynsys
from dynsys import Effects
from dynsys.orbits import attractors as A
from dynsys.orbits import recurrences as R
from dynsys.orbits.search import find_orbit

R5 = Effects(restitution=0.5)


def _signatures(c):
    return np.array([c.attractors[k].signature if k >= 0 else "-" for k in c.labels])


def test_the_recurrence_census_at_1_6_is_the_default_census_start_for_start():
    rec = dynsys.attractors(1.6, effects=R5, finder="recurrences")
    ref = dynsys.attractors(1.6, effects=R5)
    assert rec.tolerances["finder"] == "recurrences" and rec.status == "completed"
    assert len(rec.attractors) == 5 and set(rec.signatures) == set(ref.signatures)
    assert np.mean(_signatures(rec) == _signatures(ref)) >= 0.99
    for a in rec.attractors:  # the same records: orbits by Newton, chaos measured
        assert "convergence_steps" in a.evidence and a.evidence["convergence_steps"]["max"] <= R.MAX_STEPS
        if a.orbit is not None:
            assert find_orbit(1.6, effects=R5, start=a.representative).signature == a.signature
        else:
            assert a.kind == "chaotic" and a.lyapunov.exponents[0] > 3 * a.lyapunov.standard_errors[0]
    assert sum(a.fraction for a in rec.attractors) + rec.unresolved_fraction == pytest.approx(1.0)


def test_a_chaotic_transient_around_an_attractor_is_not_an_attractor():
    # r = 0.9, Γ = 1.3: a wide chaotic set (w⁻ from -11 to -0.1) holds the starts for ~10⁴ steps, then falls
    # onto the chaotic attractor in w⁻ ∈ [-7.42, -5.61] inside it; the recurrence finder first finds both
    # (their cells differ), the transient test sends the wide one's starts on (its late run never leaves the
    # small one's extent), and one chaotic attractor remains
    r9 = Effects(restitution=0.9)
    rec = dynsys.attractors(1.3, effects=r9, starts=24, finder="recurrences")
    ch = [a for a in rec.attractors if a.orbit is None]
    assert len(ch) == 1 and ch[0].kind == "chaotic" and ch[0].fraction > 0.95
    lo, hi = ch[0].extent["relative_velocity"]
    assert -7.5 < lo < hi < -5.5
    # independent: long runs of the engine's map from members' own starts end on that set
    mp = A.mapper(None, None, r9)
    members = np.flatnonzero(rec.labels == ch[0].label)
    for i in members[:: max(1, members.size // 6)][:6]:
        res = mp.run(1.3, 1, 1000, rec.starts.start(int(i)))
        x = (float(res.impacts.phase[-1]), float(res.impacts.v_rel[-1]))
        ms = mp.steps(x[0], x[1], 1.3, 150_000, jacobians=False)
        tail = ms.relative_velocity[-20_000:]
        assert lo - 0.05 <= tail.min() and tail.max() <= hi + 0.05, (i, tail.min(), tail.max())
    # and the settle census's own chaos test keeps its chaotic set chaotic
    assert all(a.kind in ("chaotic", "periodic", "chattering") for a in
               dynsys.attractors(1.3, effects=r9, starts=8).attractors)


def test_a_strongly_chaotic_set_coarsens_the_grid():
    # Γ = 2.7, r = 0.8 (λ₁ ≈ 1.3): on 1024² cells the starts revisit too few of their own cells to decide
    c = dynsys.attractors(2.7, effects=Effects(restitution=0.8), starts=16, finder="recurrences")
    assert c.signatures == ["chaotic"] and c.attractors[0].fraction > 0.95
    assert c.tolerances["final_grid_cells"][0] < R.GRID_CELLS[0]
    assert "then" in c.message


def test_the_compiled_core_is_the_python_core_bit_for_bit():
    pytest.importorskip("numba")
    from dynsys.model.chatter import CHATTER_TOL, MAX_CHATTER_IMPACTS
    from dynsys.model.hybrid import takeoff_phase
    from dynsys.step import recurrence as RC
    from dynsys.step.compiled import hop_buffer, jit

    st = A.Starts.grid(6)
    ph0, h0, w0 = st.arrays(1.6)
    got = []
    for fn in (RC.RECURRENCE_STATES, jit(RC.RECURRENCE_STATES)):
        i64 = np.int64
        cells = np.zeros(128 * 128, dtype=i64)
        att = [np.zeros((8, 200)), np.zeros((8, 200)), np.zeros((8, 200), dtype=i64), np.zeros((8, 200), dtype=i64)]
        att_n = np.zeros(8, dtype=i64)
        outs = [np.zeros(len(st), dtype=i64) for _ in range(4)]
        counters = np.zeros(3, dtype=i64)
        fn(1.6, takeoff_phase(1.6), 0.5, CHATTER_TOL, MAX_CHATTER_IMPACTS, ph0, h0, w0, 3000, 128, 128, -9.0, 50,
           200, 2, 20, hop_buffer(), cells, np.zeros(3001, dtype=i64), *att, att_n, *outs, counters)
        got.append((cells, att, att_n, outs, counters))
    (c1, a1, n1, o1, k1), (c2, a2, n2, o2, k2) = got
    assert np.array_equal(c1, c2) and np.array_equal(n1, n2) and np.array_equal(k1, k2)
    assert all(np.array_equal(x, y) for x, y in zip(a1, a2)) and all(np.array_equal(x, y) for x, y in zip(o1, o2))
    assert k1[0] >= 2 and np.all(o1[2] == RC.RC_ATTRACTOR)


def test_bad_finder_inputs():
    with pytest.raises(dynsys.ParameterError, match="finder"):
        dynsys.attractors(1.6, effects=R5, starts=4, finder="boxes")
    with pytest.raises(dynsys.ParameterError, match="seeds"):
        dynsys.attractors(1.6, effects=R5, starts=4, finder="recurrences", seeds=[(1.0, 1.0)])
    with pytest.raises(dynsys.ParameterError, match="grid"):
        R.recurrence_census(1.6, R5, A.Starts.grid(4), grid=(0, 10))
