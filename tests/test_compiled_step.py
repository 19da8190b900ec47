"""The analysis step compiled by numba is the Python step, bit for bit (dynsys.step.compiled).

The cores of dynsys.step.kernel are plain arithmetic; compiled with fastmath off and the
same libm calls they must give the very same doubles as the Python source.  The test
compares the two forms directly on random inputs (r = 0 and r > 0 with chatters, S, I and
C steps), for every entry point, and a whole job (a cascade, an orbit search) run in
processes forced to each form.  It also checks the tiering: a small job does not import
numba.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from dynsys.model.hybrid import takeoff_phase
from dynsys.step import compiled

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba not installed")


@pytest.fixture(scope="module")
def forms():
    compiled.compile_entries()
    return compiled.kernels(10 ** 9), compiled._PYTHON


def _same(a, b):
    """Equal as doubles, NaN equal to NaN (bit patterns of the returned tuples)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def _cases(n=300, seed=7):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        g = float(rng.uniform(1.02, 9.0))
        r = float(rng.choice([0.0, 0.0, 0.1, 0.5, 0.8, 0.95]))
        ph = float(rng.uniform(0.0, 2 * math.pi))
        w = float(-rng.uniform(0.05, 8.0))
        out.append((g, r, ph, w))
    return out


def test_the_map_step_is_bit_for_bit(forms):
    fast, slow = forms
    kinds = set()
    for g, r, ph, w in _cases():
        ts = takeoff_phase(g)
        hb1, hb2 = compiled.hop_buffer(), compiled.hop_buffer()
        a = fast.map_step(ph, w, g, ts, r, 1e-12, 1000, hb1)
        b = slow.map_step(ph, w, g, ts, r, 1e-12, 1000, hb2)
        assert _same(a, b), (g, r, ph, w, a, b)
        kinds.add(int(a[1]))
    assert len(kinds) == 3  # I, S and C steps were all compared


def test_the_composition_and_the_corrector_are_bit_for_bit(forms):
    fast, slow = forms
    for g, r, ph, w in _cases(60, seed=3):
        ts = takeoff_phase(g)
        o1, o2 = compiled.outputs_compose(6), compiled.outputs_compose(6)
        a = fast.compose(ph, w, g, ts, r, 1e-12, 1000, 6, compiled.hop_buffer(), *o1)
        b = slow.compose(ph, w, g, ts, r, 1e-12, 1000, 6, compiled.hop_buffer(), *o2)
        assert _same(a, b)
        n = int(a[1])
        for x, y in zip(o1, o2):
            assert _same(x[:n], y[:n])
        # one corrector call each, from the same prediction, tangent and parameter
        r1, r2 = np.empty(12), np.empty(12)
        c1, c2 = compiled.outputs_compose(1), compiled.outputs_compose(1)
        ca = fast.correct(ph, w, g, 0.0, 0.0, 1.0, 0, g, r, 1e-12, 1000, 1, 1e-12, 6, compiled.hop_buffer(), *c1, r1)
        cb = slow.correct(ph, w, g, 0.0, 0.0, 1.0, 0, g, r, 1e-12, 1000, 1, 1e-12, 6, compiled.hop_buffer(), *c2, r2)
        assert ca == cb and _same(r1, r2)


def test_the_run_core_is_bit_for_bit(forms):
    fast, slow = forms
    for g, r in ((2.0, 0.0), (3.5, 0.0), (2.0, 0.5), (1.4, 0.8)):
        ts = takeoff_phase(g)
        o1, o2 = compiled.outputs_run((400,)), compiled.outputs_run((400,))
        a = fast.run(g, ts, r, 1e-12, 1000, 0.3, 0, 0.0, 0.0, True, False, 50, 1e6, *o1, np.empty((4, 401)))
        b = slow.run(g, ts, r, 1e-12, 1000, 0.3, 0, 0.0, 0.0, True, False, 50, 1e6, *o2, np.empty((4, 401)))
        assert _same(a, b)
        n = int(a[1])
        assert n == 400
        for x, y in zip(o1, o2):
            assert _same(x[:n], y[:n])


def _job(env_value):
    code = ("import json, dynsys; from dynsys import Effects; "
            "c = dynsys.cascade(1); o = dynsys.find_orbit(2.0, effects=Effects(restitution=0.5)); "
            "import sys; print(json.dumps({'points': [p.gamma.hex() for p in c.points], "
            "'orbit': [float(x).hex() for x in o.phases], 'numba': 'numba' in sys.modules}))")
    env = dict(os.environ, DYNSYS_JIT=env_value)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_whole_job_gives_the_same_bits_compiled_or_not():
    a, b = _job("always"), _job("never")
    assert a["numba"] and not b["numba"]
    assert a["points"] == b["points"] and a["orbit"] == b["orbit"]


def test_a_small_job_does_not_import_numba():
    code = "import sys, dynsys; dynsys.find_orbit(4.0); print('numba' in sys.modules)"
    env = dict(os.environ, DYNSYS_JIT="auto")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stdout + out.stderr
