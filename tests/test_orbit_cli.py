"""Tests of ``dynsys orbit``: the JSON contract of issue 3, text output, errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dynsys.cli import main
from dynsys.orbits.returnmap import PeriodicOrbit, find_orbit, flight_locked_orbit

REQUIRED = {"gamma", "converged", "period", "impacts_per_period", "pattern", "case", "phases",
            "relative_velocities", "multipliers"}


def run_json(capsys, *argv):
    rc = main(["orbit", *argv, "--json"])
    return rc, json.loads(capsys.readouterr().out)


def test_json_contract_flight_locked(capsys):
    rc, d = run_json(capsys, "--gamma", "3.5")
    assert rc == 0
    assert REQUIRED <= set(d) and {"signature", "residual", "message", "units"} <= set(d)
    assert d["converged"] is True and d["period"] == 1 and d["impacts_per_period"] == 1
    assert d["pattern"] == "I" and d["case"] == "other" and d["signature"] == "1T:I"
    cf = flight_locked_orbit(3.5)
    # closed form: Γ cos φ* = π, V⁻ - u = -2π, λ = 1 - sqrt(Γ² - π²); JSON keeps all digits
    assert d["phases"][0] == pytest.approx(cf["phase"], abs=1e-13)
    assert d["relative_velocities"][0] == pytest.approx(-2 * math.pi, abs=1e-12)
    assert d["multipliers"] == [0.0, pytest.approx(cf["multiplier"], abs=1e-12)]
    assert all(isinstance(x, float) for x in d["multipliers"])
    assert d["residual"] <= 1e-12


def test_json_case_two(capsys):
    rc, d = run_json(capsys, "--gamma", "4.2")
    assert rc == 0 and d["case"] == "II" and d["pattern"] == "IS" and d["period"] == 2
    assert len(d["phases"]) == len(d["relative_velocities"]) == 2
    assert all(0 <= p < 2 * math.pi for p in d["phases"])
    assert all(v < 0 for v in d["relative_velocities"])


def test_json_not_converged(capsys):
    rc, d = run_json(capsys, "--gamma", "7.44")
    assert rc == 1
    assert d["converged"] is False and d["period"] is None and d["case"] == "other"
    assert "not converged" in d["message"]


def test_text_output(capsys):
    assert main(["orbit", "--gamma", "5.5"]) == 0
    out = capsys.readouterr().out
    assert "2T:S" in out and "case III" in out


@pytest.mark.parametrize("argv,name", [
    (["--gamma", "0.9"], "gamma"),
    (["--gamma", "nan"], "gamma"),
    (["--gamma", "3", "--max-period", "0"], "--max-period"),
    (["--gamma", "3", "--transient", "-1"], "--transient"),
    (["--gamma", "3", "--tol", "0"], "--tol"),
    (["--gamma", "3", "--start-phase", "inf"], "--start-phase"),
])
def test_bad_input(capsys, argv, name):
    assert main(["orbit", *argv]) == 2
    err = capsys.readouterr().err
    assert name in err and err.count("\n") == 1


def test_multipliers_real_when_real_and_pairs_when_complex():
    # exactly real eigenvalues (zero imaginary part) are stored and written as floats
    real = PeriodicOrbit(gamma=2.0, converged=True, status="converged", multipliers=np.array([0j, -0.5 + 0j]))
    assert real.multipliers.dtype == float and real.to_dict()["multipliers"] == [0.0, -0.5]
    # a complex pair (a 2-D map's focus) stays complex, one [re, im] pair each
    cplx = PeriodicOrbit(gamma=2.0, converged=True, status="converged",
                         multipliers=np.array([0.3 + 0.4j, 0.3 - 0.4j]))
    assert cplx.multipliers.dtype == complex
    assert cplx.to_dict()["multipliers"] == [[0.3, 0.4], [0.3, -0.4]]


def test_cli_json_is_the_orbit_to_dict(capsys):
    # the command adds only its parameters to PeriodicOrbit.to_dict()
    rc, d = run_json(capsys, "--gamma", "4.0")
    assert rc == 0
    ref = json.loads(json.dumps(find_orbit(4.0).to_dict()))
    assert set(d) - set(ref) == {"parameters"}
    for k in ("phases", "relative_velocities", "multipliers", "case", "signature", "status", "reason"):
        assert d[k] == ref[k], k


def test_cascade_band_1_on_heyoka_locates_the_closed_forms(capsys):
    """Issue 9: ``dynsys cascade --band 1 --engine heyoka --json`` runs the whole analysis on
    heyoka's flow (variational map steps) and names it; every located point against its
    closed form (docs/orbits.md).  1e-9 is the issue's bound; measured <= 8.9e-16."""
    from dynsys import grazing_gamma, loss_of_sticking_gamma, onset_of_sticking_gamma, period_doubling_gamma

    rc = main(["cascade", "--band", "1", "--engine", "heyoka", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and d["engine"] == "heyoka" and d["status"] == "completed"
    got = {p["kind"]: p["gamma"] for p in d["points"]}
    closed = {"loss-of-sticking": loss_of_sticking_gamma(1), "period-doubling": period_doubling_gamma(1),
              "onset-of-sticking": onset_of_sticking_gamma(1), "grazing": grazing_gamma(1)}
    for kind, g in closed.items():
        assert abs(got[kind] - g) <= 1e-9, (kind, got[kind], g)
