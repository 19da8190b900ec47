"""The scipy baseline integrates the same system: its impacts match the closed-form engine."""

import numpy as np
import pytest

from dynsys import ParameterError
from dynsys.engines.kernel import KernelEngine as ClosedFormEngine
from dynsys.engines.baseline import scipy_impacts
from dynsys.model.hybrid import TWO_PI


@pytest.mark.parametrize("G", [2.0, 4.0, 5.0])
def test_scipy_baseline_matches_the_closed_form_engine(G):
    cyc, ph = scipy_impacts(G, 12, rtol=1e-11)
    ref = ClosedFormEngine().run(G, n_impacts=12).impacts
    assert np.array_equal(cyc, ref.cycle)
    d = np.mod(ph - ref.phase + np.pi, TWO_PI) - np.pi
    # DOP853 at rtol 1e-11 over a few flights: ~1e-10 rad (docs/accuracy.md); these orbits attract
    assert np.max(np.abs(d)) < 1e-8


def test_scipy_baseline_validates():
    with pytest.raises(ParameterError):
        scipy_impacts(1.0, 3)
    with pytest.raises(ParameterError):
        scipy_impacts(2.0, 0)
