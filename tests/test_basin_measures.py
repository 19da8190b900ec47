"""Basin boundaries quantified (issue 27, point 4): uncertainty exponent, basin entropy, Wada, basin stability.

Oracles: synthetic images with known boundaries (a smooth curve: α = 1; independent random pixels:
α = 0; hand-made boxes whose entropies are closed forms; interleaved stripes that share one
boundary, Wada, against blocks that do not), a basin image of a known smooth coexistence (Γ = 1.4,
r = 0.5: the bouncing and the chattering period-1 orbits), and a fresh census of the perturbed
starts for basin stability.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import dynsys
from dynsys import Effects, ParameterError
from dynsys.explore import basin_measures as M
from dynsys.orbits.stability import basin_stability, wilson_interval

R5 = Effects(restitution=0.5)


def _grid(n):
    x = (np.arange(n) + 0.5) / n * 2 * np.pi
    return np.meshgrid(x, x, indexing="ij")


def test_a_smooth_boundary_has_exponent_one_and_random_pixels_zero():
    P, V = _grid(512)
    smooth = (V > 3 + np.sin(P)).astype(np.int64)
    u = M.uncertainty_exponent(smooth)
    lo, hi = u["interval"]
    assert lo <= 1.0 <= hi and abs(u["exponent"] - 1) < 1e-9 and u["fit_interval"] == (1, 8)
    assert u["boundary_dimension"] == pytest.approx(1.0, abs=1e-9)
    # the fraction itself: a curve crossing every phase column once: 2ε of 512 pixels per column
    assert u["fraction"][0] == pytest.approx(2 / 512)
    rnd = np.random.default_rng(1).integers(0, 2, (512, 512))
    ur = M.uncertainty_exponent(rnd)
    assert abs(ur["exponent"]) < 0.05 and ur["interval"][0] < 0 < ur["interval"][1] + 0.05
    one = np.zeros((64, 64), dtype=np.int64)
    assert math.isnan(M.uncertainty_exponent(one)["exponent"])  # one attractor: no boundary


def test_a_known_smooth_coexistence_has_exponent_one_within_its_interval():
    img = dynsys.basins(1.4, effects=R5, resolution=256, progress=False)
    assert {a.signature for a in img.attractors} == {"1T:I", "1T:C"}
    u = img.uncertainty_exponent()
    lo, hi = u["interval"]
    assert lo <= 1.0 <= hi and hi - lo < 0.2, u
    e = img.basin_entropy()
    assert e["boundary_entropy"] < math.log(2) and e["entropy_interval"][0] <= e["entropy"] <= e["entropy_interval"][1]


def test_the_chaotic_image_is_fractal():
    img = dynsys.basins(1.6, effects=R5, resolution=128, progress=False)
    u = img.uncertainty_exponent()
    assert u["interval"][1] < 0.6, u  # far from a smooth boundary
    e = img.basin_entropy()
    assert e["entropy"] > 0.2 and e["boundary_boxes"] > 0.5 * e["boxes"]
    w = img.wada(r=1)
    assert len(w["attractors"]) >= 3 and 0.0 <= w["p"] <= 1.0 and "chaotic" in w["signatures"]


def test_basin_entropy_of_hand_made_boxes():
    a = np.zeros((10, 10), dtype=np.int64)
    a[:5, :5] = np.array([0, 1] * 12 + [0])[:25].reshape(5, 5)  # 13 zeros and 12 ones in one box
    a[5:, 5:] = 2
    d = M.basin_entropy(a, 5)
    p = np.array([13, 12]) / 25
    h = float(-(p * np.log(p)).sum())
    assert d["boxes"] == 4 and d["boundary_boxes"] == 1
    assert d["entropy"] == pytest.approx(h / 4, abs=1e-15) and d["boundary_entropy"] == pytest.approx(h, abs=1e-15)
    assert d["max_entropy"] == pytest.approx(math.log(3))
    three = np.tile(np.arange(3), (6, 2))  # every 6 × 6 box holds three labels equally
    assert M.basin_entropy(three, 6)["entropy"] == pytest.approx(math.log(3))
    with pytest.raises(ParameterError, match="box"):
        M.basin_entropy(a, 11)


def test_wada_merge_tells_one_shared_boundary_from_several():
    stripes = np.tile(np.arange(90) % 3, (60, 1)).astype(np.int64)  # every label touches both others
    w = M.wada_merge(stripes, 1, periodic=(False, False))
    assert w["wada"] and w["p"] == 0.0 and w["attractors"] == [0, 1, 2]
    blocks = np.zeros((60, 90), dtype=np.int64)
    blocks[:, 30:60] = 1
    blocks[:, 60:] = 2  # the boundary 0|1 is 30 pixels from the boundary 1|2
    wb = M.wada_merge(blocks, 1, periodic=(False, False))
    assert not wb["wada"] and wb["p"] > 0.3
    assert M.wada_merge(blocks, 40, periodic=(False, False))["wada"]  # within 40 pixels they are one
    with pytest.raises(ParameterError, match="three"):
        M.wada_merge((np.arange(60)[:, None] > 30).astype(np.int64) * np.ones((1, 40), dtype=np.int64))


def test_wilson_interval_closed_form():
    lo, hi = wilson_interval(50, 100)  # p = 1/2: half-width z·sqrt(p(1-p)/n) / sqrt(1 + z²/n)
    assert (lo + hi) / 2 == pytest.approx(0.5)
    assert hi - lo == pytest.approx(2 * 1.96 * math.sqrt(0.25 / 100) / math.sqrt(1 + 1.96 ** 2 / 100), rel=1e-12)
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(20, 20)[1] == 1.0


def test_basin_stability_against_a_fresh_census_of_the_same_starts():
    c = dynsys.attractors(1.6, effects=R5, starts=32)
    tiny = basin_stability(c, "2T:II", 1e-3, n=200, seed=1)
    assert tiny["basin_stability"] == 1.0 and tiny["interval"][0] > 0.98  # a stable orbit keeps a small kick
    big = basin_stability(c, "3T:III", 0.3, n=300, seed=2)
    assert 0.0 < big["basin_stability"] < 1.0 and big["interval"][0] <= big["basin_stability"] <= big["interval"][1]
    assert sum(big["to"].values()) == pytest.approx(1.0)
    # the same perturbed starts through an independent fresh census: the same shares by signature
    rng = np.random.default_rng(2)
    a = next(x for x in c.attractors if x.signature == "3T:III")
    pts = a.takeoff_points(1.6, 0.5)
    base = pts[:, rng.integers(0, pts.shape[1], 300)]
    ph = base[0] + rng.uniform(-0.3, 0.3, 300)
    v = base[1] + rng.uniform(-0.3, 0.3, 300)
    for _ in range(20):
        bad = v < 0
        if not bad.any():
            break
        v[bad] = base[1, bad] + rng.uniform(-0.3, 0.3, int(bad.sum()))
    fresh = dynsys.attractors(1.6, effects=R5, starts=list(zip(np.mod(ph, 2 * np.pi), v)))
    assert fresh.fractions.get("3T:III", 0.0) == pytest.approx(big["basin_stability"], abs=0.02)
    with pytest.raises(ParameterError, match="size"):
        basin_stability(c, "2T:II", 0.0)
    with pytest.raises(ParameterError, match="attractor"):
        basin_stability(c, "9T:X", 0.1)
