"""The command line: JSON contract of `dynsys simulate`, and clean errors."""

import json
import subprocess
import sys

import pytest

from dynsys.cli import main


def run_cli(*args):
    """Run the console entry point in a subprocess (real exit code and streams)."""
    p = subprocess.run([sys.executable, "-m", "dynsys.cli", *args], capture_output=True, text=True, timeout=120)
    return p.returncode, p.stdout, p.stderr


def test_simulate_json_includes_parameters_and_records(capsys):
    # multiplier 1 - sqrt(Γ²-π²) = -0.54 at Γ = 3.5: 80 impacts bring the transient below 1e-20
    assert main(["simulate", "--gamma", "3.5", "--impacts", "5", "--transient", "80", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    par = out["parameters"]
    assert par["gamma"] == 3.5 and par["frequency_hz"] == 20.0 and par["g_m_s2"] == 9.80665
    assert par["impacts"] == 5 and par["transient"] == 80 and par["engine"] == "heyoka"
    assert out["status"] == "completed"
    rec = out["impacts"]
    assert len(rec["phase"]) == 5
    # flight-locked period-T orbit (Γc1 < 3.5 < first flip): V- - u = -2π exactly (docs/model.md)
    assert all(abs(v + 2 * 3.141592653589793) < 1e-12 for v in rec["v_rel"])


@pytest.mark.parametrize(
    "args, needle",
    [
        (["simulate", "--gamma", "1.0"], "gamma=1.0"),
        (["simulate", "--gamma", "0.3"], "never leaves"),
        (["simulate", "--gamma", "nan"], "gamma=nan"),
        (["simulate", "--gamma", "3", "--impacts", "0"], "--impacts=0"),
        (["simulate", "--gamma", "3", "--frequency", "-20"], "--frequency=-20.0"),  # the flag, not the parameter
        (["simulate", "--gamma", "3", "--g", "0"], "--g=0.0"),
    ],
)
def test_bad_input_is_one_clear_line(args, needle):
    code, out, err = run_cli(*args)
    assert code == 2
    assert needle in err
    assert "Traceback" not in err


def test_human_output_has_units():
    code, out, err = run_cli("simulate", "--gamma", "2.0", "--impacts", "3")
    assert code == 0
    assert "g/ω" in out and "rad" in out and "cm/s" in out
