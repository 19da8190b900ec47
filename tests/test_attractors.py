"""Coexisting attractors and their basins (issue 18): censuses, basin images, up/down diagrams, scenes.

Oracles: the closed form of the multipliers' product (``det M = r^{2m}`` over a period of
an orbit of m bouncing steps: Liouville on the impact section, ``docs/restitution.md``),
the exact reset rule (a step that ends at rest forgets its input), independent
single-start runs (``find_orbit`` / ``lyapunov_exponents`` from the representative
starts, through the engine's run loop, not the census's core), a Monte-Carlo estimate
against the grid's, and the Python form of the compiled core bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import dynsys
from dynsys import Starts
from dynsys.model.records import Status
from dynsys import Effects, ParameterError, Start
from dynsys.orbits import attractors as A
from dynsys.orbits.lyapunov import lyapunov_exponents
from dynsys.orbits.search import find_orbit

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENV = {**os.environ, "PYTHONPATH": ROOT, "MPLBACKEND": "Agg"}
R5 = Effects(restitution=0.5)


@pytest.fixture(scope="module")
def census16():
    """The acceptance census: Γ = 1.6, r = 0.5, 64 × 64 take-off starts."""
    return dynsys.attractors(1.6, effects=R5, starts=64)


def _dphi(a, b):
    d = abs(a - b) % (2 * math.pi)
    return min(d, 2 * math.pi - d)


# -----------------------------------------------------------------------------
# the compiled core
# -----------------------------------------------------------------------------


@pytest.mark.parametrize("gamma,r", [(1.6, 0.5), (1.4, 0.5), (3.3, 0.0), (1.75, 0.5), (7.5, 0.0)])
def test_settle_core_compiled_equals_python_bit_for_bit(gamma, r):
    pytest.importorskip("numba")
    from dynsys.model.chatter import CHATTER_TOL, MAX_CHATTER_IMPACTS
    from dynsys.model.hybrid import takeoff_phase
    from dynsys.step import kernel as K
    from dynsys.step.compiled import compile_entries, hop_buffer, kernels

    compile_entries()
    rng = np.random.default_rng(7)
    n, K_, max_m = 20, A.ring_size(8), 8
    ph = rng.uniform(0, 2 * np.pi, n)
    w = rng.uniform(0, 4, n)
    h = np.where(rng.uniform(size=n) < 0.3, rng.uniform(0.1, 2, n), 0.0)
    got = []
    for fn in (K.settle_core, kernels(10 ** 9).settle):
        i64 = np.int64
        o = [np.empty((n, K_)), np.empty((n, K_)), np.empty((n, K_), dtype=i64), np.empty((n, K_), dtype=i64),
             np.empty(n, dtype=i64), np.empty(n, dtype=i64), np.empty(n, dtype=i64)]
        done = fn(gamma, takeoff_phase(gamma), r, CHATTER_TOL, MAX_CHATTER_IMPACTS, ph, h, w, 120, max_m,
                  A.SETTLE_TOL, A.SETTLE_MIN, hop_buffer(), np.zeros(max_m + 1, dtype=i64), *o, np.zeros(1, dtype=i64))
        got.append((done, [A._unroll(a, o[5], np.nan if a.dtype == float else 0) for a in o[:4]] + o[4:]))
    (d1, a1), (d2, a2) = got
    assert d1 == d2
    for x, y in zip(a1, a2):
        assert np.array_equal(x, y, equal_nan=x.dtype == float)


def test_a_start_stops_only_once_periodic():
    # a start that settled repeats exactly (reset rule) or to SETTLE_TOL (recurrence); one that did
    # not ran the whole bound; continuing from the last state with the engine's map reproduces it
    st = A.Starts.grid(12)
    mp = A.mapper(None, None, R5)
    for gamma in (1.4, 1.6):
        rec, n_run = A.run_starts(gamma, 0.5, *st.arrays(gamma), n_steps=200)
        assert n_run == len(st)
        settled = np.flatnonzero(rec.period > 0)
        assert settled.size and np.all(rec.steps[rec.period == 0] == 200)
        for i in settled[:25]:
            m = int(rec.period[i])
            x = (rec.phase[i, -1], rec.w[i, -1])
            ms = mp.steps(x[0], x[1], gamma, m, jacobians=False)
            d = max(_dphi(ms.phase[-1], x[0]), abs(ms.relative_velocity[-1] - x[1]))
            if "C" in ms.kind or "S" in ms.kind:
                assert d == 0.0  # through a step that ends at rest: exactly periodic
            else:
                assert d <= 10 * A.SETTLE_TOL


# -----------------------------------------------------------------------------
# the census
# -----------------------------------------------------------------------------


def test_census_at_1_6_finds_the_period_2_orbit_and_the_others(census16):
    c = census16
    assert isinstance(c.status, dynsys.Status) and c.status == "completed"
    sigs = c.signatures
    assert sigs.count("2T:II") == 1  # reached from ~1450 starts, merged into one attractor
    p2 = next(a for a in c.attractors if a.signature == "2T:II")
    # Liouville: over one period of m bouncing steps det M = r^(2m) (the w ratios telescope)
    assert abs(complex(np.prod(p2.multipliers)) - 0.5 ** 4) <= 1e-9
    assert np.allclose(sorted(p2.multipliers, key=lambda z: z.imag), [-0.0276 - 0.2485j, -0.0276 + 0.2485j],
                       atol=1e-4)  # the pair quoted in the issue
    for a in c.periodic():
        m = len(a.orbit.pattern)
        if "C" not in a.orbit.pattern and "S" not in a.orbit.pattern:
            assert abs(complex(np.prod(a.multipliers)) - 0.5 ** (2 * m)) <= 1e-9 * max(1.0, 0.5 ** (2 * m)), a
    # the other attractor(s): the chaotic one the default start falls into, and more orbits
    assert len(c.attractors) >= 2
    chaos = [a for a in c.attractors if a.kind == "chaotic"]
    lam = chaos[0].lyapunov
    assert chaos and lam.exponents[0] > 3 * lam.standard_errors[0] > 0  # measured: λ₁ > 0 beyond its error
    assert lam.sum_law is not None and abs(sum(lam.exponents) - lam.sum_law) < 1e-6  # no resets: Liouville
    assert lam.area_check and chaos[0].evidence["same_set_overlap"] >= 0.5
    # the fractions partition the starts, the unresolved share is stated
    assert sum(a.fraction for a in c.attractors) + c.unresolved_fraction == pytest.approx(1.0, abs=1e-12)
    assert sum(a.count for a in c.attractors) + c.unresolved_count == c.n_starts == 4096
    d = c.to_dict()
    assert d["unresolved"]["fraction"] == c.unresolved_fraction and "unresolved" in c.message
    assert abs(d["fractions_sum"] - 1.0) < 1e-12
    json.dumps(d)
    assert len(repr(c)) < 400 and "2T:II" in repr(c)


def test_representative_starts_reproduce_each_attractor_alone(census16):
    # independent single-start runs: find_orbit (the engine's run loop, its own detection) and
    # lyapunov_exponents from the representative start reach the same attractor
    for a in census16.attractors:
        if a.orbit is not None:
            o = find_orbit(1.6, effects=R5, start=a.representative)
            assert o.signature == a.signature, a
            assert max(_dphi(p, q) for p, q in zip(o.phases, a.orbit.phases)) <= 1e-9
        else:
            lam = lyapunov_exponents(1.6, effects=R5, n_steps=10_000, start=a.representative)
            assert lam.exponents[0] > 3 * lam.standard_errors[0] > 0 and lam.resets == 0


def test_every_start_lies_on_its_attractor(census16):
    # a start labelled with an orbit, continued 300 steps further, is on the orbit's points
    c = census16
    mp = A.mapper(None, None, R5)
    rng = np.random.default_rng(0)
    for a in c.periodic():
        members = np.flatnonzero(c.labels == a.label)
        for i in rng.choice(members, size=min(6, members.size), replace=False):
            s = c.starts.start(int(i))
            o = find_orbit(1.6, effects=R5, start=s)
            assert o.signature == a.signature, (i, s)
    del mp


@pytest.mark.parametrize("gamma,r", [(1.4, 0.5), (1.9, 0.3)])
def test_bouncing_period_1_and_chattering_orbit_coexist(gamma, r):
    c = dynsys.attractors(gamma, effects=Effects(restitution=r), starts=32)
    sigs = {a.signature: a for a in c.attractors}
    assert "1T:I" in sigs and "1T:C" in sigs
    assert sigs["1T:C"].kind == "chattering" and np.all(sigs["1T:C"].multipliers == 0)  # forgets its input
    assert abs(complex(np.prod(sigs["1T:I"].multipliers)) - r ** 2) <= 1e-9
    for a in (sigs["1T:I"], sigs["1T:C"]):
        assert find_orbit(gamma, effects=Effects(restitution=r), start=a.representative).signature == a.signature


def test_random_starts_estimate_the_grid_fractions(census16):
    # a seeded Monte-Carlo census estimates the same basin fractions (binomial error, 4 sigma)
    rnd = dynsys.attractors(1.6, effects=R5, starts=dynsys.Starts.random(2048, seed=3))
    again = dynsys.attractors(1.6, effects=R5, starts=dynsys.Starts.random(2048, seed=3))
    assert np.array_equal(rnd.labels, again.labels)
    other = dynsys.Starts.random(2048, seed=4)
    assert not np.array_equal(other.phase, rnd.starts.phase)
    for sig in ("2T:II", "chaotic"):
        p = census16.fractions[sig]
        assert abs(rnd.fractions.get(sig, 0.0) - p) <= 4 * math.sqrt(p * (1 - p) / 2048), sig


def test_drops_from_heights():
    st = dynsys.Starts.drops(10, height=(0.2, 3.0))
    c = dynsys.attractors(1.4, effects=R5, starts=st)
    assert {"1T:I", "1T:C"} <= set(c.signatures)
    a = c.attractors[0]
    rep = a.representative
    assert rep.height > 0 and rep.velocity == pytest.approx(-1.4 * math.cos(rep.phase))
    assert find_orbit(1.4, effects=R5, start=rep).signature == a.signature


def test_bounds_and_honest_unresolved(monkeypatch):
    # the seed bound ends the placement: the rest is unresolved, counted with its reason
    from dynsys.orbits import classifier

    monkeypatch.setattr(classifier, "MAX_SEEDS", 1)
    c = dynsys.attractors(1.6, effects=R5, starts=16)
    assert c.status == "partial" and c.unresolved_fraction > 0
    assert any("bound of 1 seeds" in k for k in c.unresolved)
    assert sum(a.fraction for a in c.attractors) + c.unresolved_fraction == pytest.approx(1.0, abs=1e-12)
    monkeypatch.undo()
    t = dynsys.attractors(1.6, effects=R5, starts=64, max_seconds=1e-9)
    assert t.status == Status.TIME_LIMIT and "max_seconds" in t.message
    assert sum(a.fraction for a in t.attractors) + t.unresolved_fraction == pytest.approx(1.0, abs=1e-12)


def test_bad_census_inputs_name_the_argument(monkeypatch):
    for kw, arg in (({"starts": 0}, "resolution"), ({"starts": dynsys.Starts.grid if False else (4, -1)},
                                                    "resolution"), ({"n_steps": 0}, "n_steps"),
                    ({"effects": Effects(drag=dynsys.Drag(law="linear", coefficient=0.5))}, "effects")):
        with pytest.raises(ParameterError) as e:
            dynsys.attractors(1.6, **kw)
        assert e.value.argument == arg
    with pytest.raises(ParameterError, match="phase"):
        dynsys.Starts.grid(8, phase=(2.0, 1.0))
    with pytest.raises(ParameterError, match="velocity"):
        dynsys.Starts.grid(8, velocity=(-1.0, 1.0))
    with pytest.raises(ParameterError, match="height"):
        dynsys.Starts.drops(8, height=(0.0, 1.0))
    monkeypatch.setenv("DYNSYS_MAX_MEMORY", "1000")
    with pytest.raises(ParameterError) as e:
        dynsys.attractors(1.6, starts=64)
    assert e.value.argument == "starts" and "memory" in e.value.reason


def test_find_orbit_with_several_starts_is_honest_about_the_largest_basin(census16):
    # at Γ = 1.6 the chaotic attractor holds the largest basin: no orbit is "the" answer, the record
    # names the chaotic attractor and the periodic one with the largest basin (issue 27, point 5)
    o = find_orbit(1.6, effects=R5, starts=32)
    c = o.census
    assert c is not None and not o.converged and o.status == "not-periodic" and o.status.exit_code == 1
    counts = np.bincount(c.labels[c.labels >= 0])  # the largest basin counted from the labels themselves
    top = c.attractor(int(np.argmax(counts)))
    assert top.kind == "chaotic" and o.largest_basin["kind"] == "chaotic"
    assert o.largest_basin["fraction"] == pytest.approx(counts.max() / c.n_starts, abs=1e-15)
    assert "2T:II" in o.message and "chaotic" in o.message and "unresolved" in o.message
    assert c.periodic()[0].signature == "2T:II"  # still there, with its fraction
    d = o.to_dict()
    assert d["census"]["n_starts"] == 1024 and d["largest_basin"]["signature"] == "chaotic"
    # at Γ = 1.4 the chattering orbit holds the largest basin: it is returned, and named
    o14 = find_orbit(1.4, effects=R5, starts=16)
    assert o14.converged and o14.signature == "1T:C" and o14.largest_basin["signature"] == "1T:C"
    counts = np.bincount(o14.census.labels[o14.census.labels >= 0])
    assert o14.census.attractor(int(np.argmax(counts))).signature == "1T:C"
    single = find_orbit(1.6, effects=R5)  # from rest at phase 0: the chaotic attractor, and it says so
    assert single.census is None and single.to_dict()["census"] is None and single.largest_basin is None
    assert not single.converged and "other starts can reach other attractors" in single.message
    assert "other starts can reach other attractors" in find_orbit(1.4, effects=R5).message
    with pytest.raises(ParameterError, match="starts"):
        find_orbit(1.6, effects=R5, starts=8, start=0.3)


def test_no_import_circle_among_the_orbit_modules():
    # the census consumes the return map; find_orbit(starts=) goes through orbits.search, above both
    import networkx as nx

    sys.path.insert(0, os.path.join(ROOT, "tests"))
    try:
        import test_layers as TL
    finally:
        sys.path.pop(0)
    mods = ["returnmap", "attractors", "classification", "lyapunov", "census", "settle", "starts", "search",
            "diagrams"]
    G = nx.DiGraph()
    for m in mods:
        path = TL.PACKAGE / "orbits" / f"{m}.py"
        for _line, imp in TL.imports_of(path):
            parts = imp.split(".")
            if len(parts) >= 3 and parts[1] == "orbits" and parts[2] in mods:
                G.add_edge(m, parts[2])
    assert G.number_of_edges() > 5
    assert list(nx.simple_cycles(G)) == []
    assert not G.has_edge("returnmap", "attractors") and not G.has_edge("classification", "returnmap")
    for m in ("attractors", "census", "settle", "starts", "search"):
        with open(TL.PACKAGE / "orbits" / f"{m}.py", encoding="utf-8") as f:
            assert sum(1 for _ in f) <= 1000, m


def test_cli_attractors_json(capsys):
    from dynsys.cli import main

    rc = main(["attractors", "--gamma", "1.6", "--restitution", "0.5", "--starts", "24", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == (0 if d["status"] == "completed" else 1)
    assert d["n_starts"] == 576 and "2T:II" in [a["signature"] for a in d["attractors"]]
    assert abs(d["fractions_sum"] - 1.0) < 1e-12 and d["engine"] == "kernel"
    assert d["parameters"]["restitution"] == 0.5
    for args, flag in ((["--phase-range", "1", "0"], "--phase-range"), (["--starts", "0"], "--starts"),
                       (["--velocity-range", "-1", "2"], "--velocity-range"), (["--restitution", "1.5"], "--restitution"),
                       (["--random", "10", "--starts", "4"], "--random")):
        assert main(["attractors", "--gamma", "1.6", *args]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and flag in err, err


def test_cli_orbit_with_starts(capsys):
    from dynsys.cli import main

    assert main(["orbit", "--gamma", "1.6", "--restitution", "0.5", "--json"]) == 1  # one start: chaotic
    assert json.loads(capsys.readouterr().out)["census"] is None
    # 16 × 16 starts: the chaotic attractor holds the largest basin, so no orbit (exit 1), and it is named
    assert main(["orbit", "--gamma", "1.6", "--restitution", "0.5", "--starts", "16", "--json"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert not d["converged"] and d["largest_basin"]["kind"] == "chaotic" and d["census"]["n_starts"] == 256
    assert "2T:II" in [a["signature"] for a in d["census"]["attractors"]] and "2T:II" in d["message"]
    assert main(["orbit", "--gamma", "1.4", "--restitution", "0.5", "--starts", "16", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["signature"] == "1T:C" and d["largest_basin"]["signature"] == "1T:C"
    assert main(["orbit", "--gamma", "1.6", "--starts", "8", "--engine", "heyoka"]) == 2
    assert "--starts" in capsys.readouterr().err


def test_cli_attractors_in_a_fresh_process():
    p = subprocess.run([sys.executable, "-m", "dynsys", "attractors", "--gamma", "1.4", "--restitution", "0.5",
                        "--starts", "8"], capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "1T:C" in p.stdout and "1T:I" in p.stdout and "unresolved" in p.stdout


# -----------------------------------------------------------------------------
# basin images
# -----------------------------------------------------------------------------

IMG = {"effects": R5, "resolution": (40, 36), "census_resolution": 20, "chunk_size": 256, "progress": False}


@pytest.fixture(scope="module")
def image1():
    return dynsys.basins(1.6, workers=1, **IMG)


def test_basin_image_is_the_same_on_every_executor(image1):
    import concurrent.futures as cf

    two = dynsys.basins(1.6, workers=2, **IMG)
    assert two.equal(image1)
    with cf.ProcessPoolExecutor(2) as ex:
        pool = dynsys.basins(1.6, executor=ex, **IMG)
    assert pool.equal(image1)
    # another chunk layout, the same bits
    assert dynsys.basins(1.6, workers=1, **{**IMG, "chunk_size": 1000}).equal(image1)


@pytest.mark.parametrize("processes", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_basin_image_on_a_dask_cluster(image1, processes):
    distributed = pytest.importorskip("distributed")
    kw = {"n_workers": 2, "threads_per_worker": 1} if processes else {"n_workers": 1, "threads_per_worker": 2}
    with distributed.LocalCluster(processes=processes, dashboard_address=None, **kw) as cluster, \
            distributed.Client(cluster) as client:
        remote = dynsys.basins(1.6, executor=client, **IMG)
    assert remote.equal(image1)


def test_interrupted_image_resumes_to_the_identical_array(tmp_path, image1):
    st = tmp_path / "basin-chunks"
    full = dynsys.basins(1.6, workers=2, store=st, **IMG)
    assert full.equal(image1)
    n_chunks = len(list(st.glob("chunk-*.npz")))
    for cid in (0, 2, 5):  # as if interrupted before these chunks were written
        os.remove(st / f"chunk-{cid:06d}.npz")
    with pytest.raises(ParameterError, match="resume"):
        dynsys.basins(1.6, workers=1, store=st, **IMG)
    back = dynsys.basins(1.6, workers=1, store=st, resume=True, **IMG)
    assert back.equal(image1) and f"{n_chunks - 3} of {n_chunks} chunks read back" in back.message
    with pytest.raises(ParameterError, match="differs"):
        dynsys.basins(1.6, workers=1, store=st, resume=True, **{**IMG, "resolution": (40, 37)})


def test_basin_image_labels_and_attractors(image1):
    img = image1
    assert img.status == "completed" and img.labels.shape == (40, 36)
    assert sum(img.fractions.values()) == pytest.approx(1.0, abs=1e-12)
    assert {"2T:II", "chaotic"} <= {a.signature for a in img.attractors}
    # the attractors' own take-off points (drawn on the figure) lie in their own basins
    from dynsys.explore.attractor_plots import takeoff_points

    for a in img.attractors:
        pts = takeoff_points(a, 1.6, 0.5)[:, :20]
        c = dynsys.attractors(1.6, effects=R5, starts=[(float(p), float(v)) for p, v in pts.T])
        got = {b.signature for b in c.attractors}
        assert got == {a.signature}, (a, got)
    xr = pytest.importorskip("xarray")
    da = img.to_xarray()
    assert isinstance(da, xr.DataArray) and da.dims == ("phase", "velocity")
    assert da.attrs["flag_values"].tolist() == [a.label for a in img.attractors] + [-1]
    table = json.loads(da.attrs["attractors"])
    assert [t["signature"] for t in table] == [a.signature for a in img.attractors]
    assert da.coords["phase"].attrs["units"] == "rad"


def test_basin_pixel_label_is_the_census_of_its_own_start(image1):
    # the transpose test: pixel (i, j) is the start (phase[i], velocity[j]); a census of that single
    # start (its own run, Newton and continuation) reaches the attractor the image labels it with
    img = image1
    rng = np.random.default_rng(27)
    n, m = img.shape
    assert n != m  # a transposed image would not even have this shape
    for k in rng.choice(n * m, size=20, replace=False):
        i, j = divmod(int(k), m)
        lab = int(img.labels[i, j])
        assert lab != A.UNRESOLVED
        one = dynsys.attractors(1.6, effects=R5, starts=[(float(img.phase[i]), float(img.velocity[j]))])
        assert one.n_starts == 1 and one.labels[0] == 0
        assert one.attractors[0].signature == img.attractors[lab].signature, (i, j)


def test_census_and_image_starts_are_the_cell_centres(image1):
    # the grid of starts is the cell centres lo + (k + 1/2)·Δ, never the edges lo + k·Δ
    st = dynsys.Starts.grid((4, 3), phase=(1.0, 3.0), velocity=(0.5, 2.0))
    assert np.allclose(st.phase, np.repeat([1.25, 1.75, 2.25, 2.75], 3), rtol=0, atol=1e-15)
    assert np.allclose(st.velocity, np.tile([0.75, 1.25, 1.75], 4), rtol=0, atol=1e-15)
    k = np.arange(40)
    assert np.allclose(image1.phase, (k + 0.5) * 2 * math.pi / 40, rtol=0, atol=1e-14)
    assert np.allclose(image1.velocity, (np.arange(36) + 0.5) * 2 * math.pi / 36, rtol=0, atol=1e-14)
    cs = image1.census.starts  # the census of the image: 20 × 20 centres of the same ranges
    assert np.allclose(np.unique(cs.phase), (np.arange(20) + 0.5) * 2 * math.pi / 20, rtol=0, atol=1e-14)
    c = dynsys.attractors(1.6, effects=R5, starts=8)
    assert np.allclose(np.unique(c.starts.phase), (np.arange(8) + 0.5) * math.pi / 4, rtol=0, atol=1e-15)
    assert c.starts.phase.min() > 0 and c.starts.velocity.min() > 0  # no start on an edge (rest at phase 0)


def test_merge_step_keeps_same_signature_orbits_apart_and_merges_one_orbit(census16):
    # two solves of one signature 0.05 rad apart are two attractors; one orbit solved twice is one
    p2 = next(a for a in census16.attractors if a.signature == "2T:II").orbit
    cls = A._Classifier(A.mapper(None, None, R5), 1.6, census16.grid, A.MAX_PERIOD_STEPS)
    first = cls._add_orbit(p2, 0)
    again = cls._add_orbit(dataclasses.replace(p2), 1)
    assert again is first and len(cls.found) == 1
    rec = p2.impacts
    shifted = dataclasses.replace(rec, phase=rec.phase + 0.05)
    other = cls._add_orbit(dataclasses.replace(p2, impacts=shifted), 2)
    assert other is not first and len(cls.found) == 2 and other.signature == first.signature
    close = dataclasses.replace(rec, phase=rec.phase + 0.5 * A.MERGE_TOL)
    assert cls._add_orbit(dataclasses.replace(p2, impacts=close), 3) is first


def test_bad_basin_inputs_are_one_line_errors(monkeypatch):
    for kw, arg in (({"phase": (1.0, 0.0)}, "phase"), ({"velocity": (-1.0, 2.0)}, "velocity"),
                    ({"resolution": (0, 5)}, "resolution"), ({"resolution": "big"}, "resolution"),
                    ({"chunk_size": 0}, "chunk_size"), ({"n_steps": -1}, "n_steps"), ({"gamma": 0.5}, "gamma")):
        args = {"gamma": 1.6, **kw}
        with pytest.raises(ParameterError) as e:
            dynsys.basins(args.pop("gamma"), **args)
        assert e.value.argument == arg and "\n" not in str(e.value)
    monkeypatch.setenv("DYNSYS_MAX_MEMORY", "1e6")
    with pytest.raises(ParameterError) as e:
        dynsys.basins(1.6, resolution=512)
    assert e.value.argument == "resolution" and "memory" in e.value.reason


def test_basin_time_limit_leaves_chunks_out(tmp_path):
    img = dynsys.basins(1.6, max_seconds=1e-9, store=tmp_path / "s", **{**IMG, "chunk_size": 200})
    assert img.status == Status.TIME_LIMIT and img.unresolved_fraction == 1.0
    assert any("time limit" in k for k in img.unresolved)


def test_basin_figure(tmp_path, image1):
    from dynsys.explore.attractor_plots import basin_figure

    p = basin_figure(image1, tmp_path / "b.png")
    assert os.path.getsize(p) > 10_000


# -----------------------------------------------------------------------------
# attractors followed up and down in Γ
# -----------------------------------------------------------------------------


def test_up_down_diagram_shows_coexistence_checked_by_single_starts():
    gs = np.linspace(1.3, 1.8, 26)
    d = dynsys.hysteresis_diagram(gs, effects=R5)
    co = d.coexistence()
    first = co[0]
    # the chattering family beside the bouncing period-1 orbit from Γ = 1.3, then beside period 2
    assert first["gamma"][0] == pytest.approx(1.3) and set(first["signatures"]) == {"1T:I", "chattering"}
    assert first["gamma"][1] >= 1.5
    assert any(set(c["signatures"]) == {"2T:II", "chattering"} for c in co)
    # the census at Γ = 1.4 agrees: both attractors are there
    at14 = d.signatures()[int(np.argmin(np.abs(gs - 1.4)))]
    assert at14 <= set(dynsys.attractors(1.4, effects=R5, starts=16).signatures)
    # independent single-start runs from the representative starts find the same orbits
    checked = 0
    for c in co:
        for b in d.branches:
            for g, sig, rep in zip(b.gammas, b.signatures, b.representatives):
                if c["gamma"][0] <= g <= c["gamma"][1] and ":" in sig and rep is not None:
                    assert find_orbit(float(g), effects=R5, start=rep).signature == sig, (b, g)
                    checked += 1
    assert checked >= 20
    assert d.status == "completed" and "branches" in repr(d)
    json.dumps(d.to_dict())


def test_following_starts_each_gamma_from_the_previous_state():
    # the old single-branch diagram and the new follower are one loop: same numbers
    from dynsys.orbits.diagrams import _follow, attractor_diagram, diagram_start

    gs = np.linspace(1.3, 1.5, 6)
    st = diagram_start(1.3, 0.5)
    a = attractor_diagram(gs, lambda g: (g, 0.5), st, transient=50, keep=10)
    mp = A.mapper(None, None, R5)
    x = st
    for (p, ws, _k), g in zip(a, gs):
        ms = mp.steps(x[0], x[1], g, 60, jacobians=False)
        assert np.array_equal(ws, ms.relative_velocity[50:])
        x = ms.end
    assert len(list(_follow(gs, lambda g: (g, 0.5), st, 50, 10))) == 6


# -----------------------------------------------------------------------------
# scenes
# -----------------------------------------------------------------------------


def test_scene_outputs_attractors_and_basins(tmp_path):
    text = """
        title = "coexistence"
        [gamma]
        min = 1.35
        max = 1.65
        resolution = 7
        [effects]
        restitution = 0.5
        [outputs.attractors]
        gammas = [1.4]
        resolution = 12
        follow = true
        [outputs.basins]
        gamma = 1.6
        resolution = [24, 20]
    """
    rep = dynsys.run_scene(dynsys.explore.scenes.parse_scene(text), str(tmp_path), workers=2, progress=False)
    names = {os.path.basename(p) for p, _ in rep.files}
    assert {"attractors.md", "attractors.json", "attractors.png", "attractors_follow.png", "basins.png",
            "basins.json", "basins.npz"} <= names
    md = (tmp_path / "attractors.md").read_text()
    assert "1T:C" in md and "1T:I" in md and "unresolved" in md and "coexistence" in md
    html = (tmp_path / "report.html").read_text()
    assert "Coexisting attractors" in html and "Basins of attraction" in html and "coexistence-table" in html
    z = np.load(tmp_path / "basins.npz")
    assert z["labels"].shape == (24, 20)
    assert not (tmp_path / ".dynsys-chunks").exists() or not any((tmp_path / ".dynsys-chunks").iterdir())


@pytest.mark.parametrize("body,needle", [
    ("[gamma]\nmin = 1.3\nmax = 1.8\n[outputs.basins]\n", "outputs.basins.gamma"),
    ("[gamma]\nvalue = 1.6\n[outputs.attractors]\nfollow = true\n", "outputs.attractors.follow"),
    ("[gamma]\nvalue = 1.6\n[outputs.basins]\nresolution = [0, 3]\n", "outputs.basins.resolution"),
    ("[gamma]\nvalue = 1.6\n[outputs.basins]\nphase = [2.0, 1.0]\n", "outputs.basins.phase"),
    ("[gamma]\nvalue = 1.6\n[effects]\ndrag = {law = 'linear', coefficient = 0.5}\n[outputs.attractors]\n",
     "outputs.attractors"),
])
def test_scene_validation(body, needle):
    with pytest.raises(ParameterError) as e:
        dynsys.explore.scenes.parse_scene(body)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_scene_memory_refused_before_computing(tmp_path, monkeypatch):
    monkeypatch.setenv("DYNSYS_MAX_MEMORY", "1e6")
    sc = dynsys.explore.scenes.parse_scene("[gamma]\nvalue = 1.6\n[outputs.basins]\nresolution = 512\n")
    with pytest.raises(ParameterError) as e:
        dynsys.run_scene(sc, str(tmp_path / "o"))
    assert e.value.argument == "outputs.basins.resolution"
    assert not (tmp_path / "o" / "basins.png").exists()


# -----------------------------------------------------------------------------
# slow: the acceptance image size, a real interrupt
# -----------------------------------------------------------------------------


@pytest.mark.slow
def test_sigint_stops_a_basin_image_and_resume_completes_it(tmp_path):
    import signal
    import textwrap
    import time

    st = tmp_path / "st"
    script = textwrap.dedent(f"""
        import sys, dynsys
        from dynsys._interrupt import Interrupted
        if __name__ == "__main__":
            try:
                dynsys.basins(1.6, effects=dynsys.Effects(restitution=0.5), resolution=256, chunk_size=1024,
                              workers=2, progress=False, store={str(st)!r})
            except Interrupted as exc:
                print("|".join(exc.notes), flush=True)
                sys.exit(130)
    """)
    (tmp_path / "run.py").write_text(script)
    proc = subprocess.Popen([sys.executable, str(tmp_path / "run.py")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    t0 = time.monotonic()
    while not (st.exists() and any(f.name.startswith("chunk-") for f in st.iterdir())):
        assert time.monotonic() - t0 < 300, "no chunk written"
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert "chunks kept in" in out and "resume=True" in out
    kw = {"effects": R5, "resolution": 256, "chunk_size": 1024, "progress": False}
    back = dynsys.basins(1.6, workers=2, store=st, resume=True, **kw)
    assert "chunks read back" in back.message
    assert back.equal(dynsys.basins(1.6, workers=2, **kw))


@pytest.mark.parametrize("make, argument", [
    (lambda: Starts.random(10**18), "count"),
    (lambda: Starts.grid(2**40), "resolution"),
    (lambda: Starts.grid((10**9, 10**9)), "resolution"),
    (lambda: Starts.drops(10**8, height=(0.1, 1.0)), "resolution"),
])
def test_starts_too_many_to_hold_are_refused_before_allocating(make, argument, monkeypatch):
    """Starts.random(10**18) raised numpy's MemoryError (a traceback; fuzz api #25): the count is
    checked against the memory limit first, naming the argument."""
    monkeypatch.setenv("DYNSYS_MAX_MEMORY", "1e9")
    with pytest.raises(ParameterError, match="memory") as e:
        make()
    assert e.value.argument == argument
    assert len(Starts.random(1000)) == 1000  # a small set is built as before


def test_basin_budget_covers_its_census():
    """basins() ran its census without the budget: max_seconds=1.07 took 12.6 s at Γ = 49, r = 0.77
    (a 64 × 64 census, fuzz seed 23 api #56).  The census now shares the image's deadline."""
    import time

    eff = dynsys.Effects(restitution=0.7663)
    dynsys.basins(49.0837, resolution=(4, 4), effects=eff, progress=False)  # load the compiled step
    t0 = time.monotonic()
    img = dynsys.basins(49.0837, resolution=(163, 303), workers=2, progress=False, effects=eff, max_seconds=0.5)
    wall = time.monotonic() - t0
    assert img.status == Status.TIME_LIMIT
    assert wall < 0.5 + 1.0, wall


def test_basin_pool_is_stopped_at_the_deadline_and_keeps_finished_chunks(tmp_path):
    """basins() gave map_tasks no budget: the chunks had deadlines but the pool was waited for to the
    end (241 × 451 one-start chunks under max_seconds=0.31: 34 s, fuzz api #623).  Now the pool stops
    at the deadline, the chunks not run are counted out and no temporary is left in the store."""
    import time

    eff = dynsys.Effects(restitution=0.1681)
    dynsys.basins(19.695, resolution=(4, 4), effects=eff, progress=False)  # load the compiled step
    t0 = time.monotonic()
    img = dynsys.basins(19.695, resolution=(241, 451), chunk_size=1, progress=False, effects=eff, max_seconds=0.5,
                        store=tmp_path / "s", workers=2)
    wall = time.monotonic() - t0
    assert img.status == Status.TIME_LIMIT and "chunks out" in img.message
    assert wall < 0.5 + 4.0, wall  # + loading the census's compiled kernels (~2-3 s once per process)
    assert not [p for p in (tmp_path / "s").rglob(".dynsys-tmp-*")]


def test_basin_budget_may_be_a_shared_budget_object():
    """max_seconds=Budget(0.725) raised TypeError (the message formatted the argument with :g; fuzz
    seed 21 api #1484): a shared Budget is accepted and named in the message."""
    from dynsys._budget import Budget

    img = dynsys.basins(1.6, max_seconds=Budget(1e-9), **{**IMG, "chunk_size": 200})
    assert img.status == Status.TIME_LIMIT and "max_seconds = 1e-09 s left" in img.message, img.message


def test_a_basin_chunk_written_after_the_deadline_is_in_the_image(tmp_path, monkeypatch, image1):
    # as for sweeps: a chunk a worker finished writing after the deadline stopped the collection is
    # read back from the store, so the time-limited image holds every finished chunk
    import dynsys.explore.sweeps as S
    from dynsys._budget import OutOfTime

    def late(fn, args, **kw):
        fn(*args[0])  # chunk 0 is computed and written; its result is never collected
        raise OutOfTime(kw["max_seconds"], done=())

    monkeypatch.setattr(S, "map_tasks", late)
    img = dynsys.basins(1.6, workers=1, store=tmp_path / "b", max_seconds=300.0, **IMG)
    monkeypatch.undo()
    # labels index each image's own attractor list (by decreasing fraction): compared as signatures
    def named(im):
        sig = np.array([a.signature for a in im.attractors] + ["unresolved"], dtype=object)
        return sig[np.where(im.labels.ravel() < 0, len(im.attractors), im.labels.ravel())]

    n0 = IMG["chunk_size"]
    mine, ref = named(img), named(image1)
    assert (mine[:n0] == ref[:n0]).all()  # chunk 0, read back, as computed by the full image
    assert (img.labels.ravel()[n0:] == dynsys.orbits.attractors.UNRESOLVED).all()
    assert img.status == Status.TIME_LIMIT or img.status == Status.PARTIAL
