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


# -- start-up: only the command that runs is imported; a signal at any moment is one line -----------

import os  # noqa: E402
import pathlib  # noqa: E402
import signal  # noqa: E402
import time  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _modules_after(argv) -> set:
    code = ("import sys\nfrom dynsys.cli import main\n"
            f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
            "print(' '.join(sorted(m for m in sys.modules if m.startswith(('dynsys', 'numpy', 'scipy', 'matplotlib',"
            " 'numba', 'heyoka')))), file=sys.stderr)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=120)
    return set(p.stderr.strip().splitlines()[-1].split())


def test_help_imports_no_command_module():
    """``dynsys --help`` lists every command from the registry without importing one (nor numpy);
    ``dynsys orbit --help`` imports the orbit command only."""
    from dynsys.commands import REGISTRY

    top = _modules_after(["--help"])
    assert not {m for m in top if m.startswith("dynsys.commands.")}, top
    assert not {m for m in top if m.split(".")[0] in ("numpy", "scipy", "matplotlib", "numba", "heyoka")}, top
    one = _modules_after(["orbit", "--help"])
    commands = {m for m in one if m.startswith("dynsys.commands.")}
    assert commands == {"dynsys.commands.orbit"}, commands
    # every registered command has a module that runs it
    for name, cmd in REGISTRY.items():
        assert (ROOT / "dynsys" / "commands" / f"{cmd.module}.py").exists(), name


_SLOW_IMPORT = r'''
import importlib.abc, sys, time
class Slow(importlib.abc.MetaPathFinder):
    """Holds the import of one module (a stand-in for numba or heyoka loading) and says so."""
    def find_spec(self, name, path, target=None):
        if name == sys.argv[1]:
            sys.meta_path.remove(self)
            print("importing " + name, file=sys.stderr, flush=True)
            for _ in range(600):
                time.sleep(0.1)
        return None
sys.meta_path.insert(0, Slow())
from dynsys.cli import main
sys.exit(main(sys.argv[2:]))
'''


def _signal_while_importing(module, argv, signum=signal.SIGINT):
    p = subprocess.Popen([sys.executable, "-c", _SLOW_IMPORT, module, *argv], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        first = p.stderr.readline()  # the import is under way (the process is held there)
        assert first.strip() == f"importing {module}", first
        p.send_signal(signum)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode, out, err


@pytest.mark.parametrize("module, argv", [
    ("dynsys.commands.orbit", ["orbit", "--gamma", "4"]),        # the command module itself
    ("numpy", ["orbit", "--gamma", "4"]),                         # a dependency it imports
    ("dynsys.orbits.search", ["orbit", "--gamma", "4", "--json"]),
    ("dynsys.commands.attractors", ["attractors", "--help"]),    # also before --help could print
    # heyoka's C++ import of sympy turned the KeyboardInterrupt into an AttributeError traceback, exit 1
    ("sympy", ["simulate", "--gamma", "3", "--impacts", "3"]),
])
def test_sigint_while_the_command_module_imports_is_one_line_and_130(module, argv):
    code, out, err = _signal_while_importing(module, argv)
    assert code == 130, (code, err)
    assert err.strip().splitlines() == [f"dynsys {argv[0]}: interrupted (SIGINT)"], err
    assert "Traceback" not in err and out == ""


def test_sigterm_while_importing_is_143():
    code, out, err = _signal_while_importing("dynsys.commands.simulate", ["simulate", "--gamma", "3"],
                                             signal.SIGTERM)
    assert code == 143 and err.strip().splitlines() == ["dynsys simulate: interrupted (SIGTERM)"], (code, err)


def test_sigint_while_running_is_one_line_and_130():
    """After the import, while the command computes (a long run: 1e6 impacts on heyoka, ~15 s on an idle core)."""
    p = subprocess.Popen([sys.executable, "-m", "dynsys", "simulate", "--gamma", "6.5", "--impacts", "1e6",
                          "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        time.sleep(0.5)
        deadline = time.monotonic() + 60
        # wait until the run is under way: the engine module is loaded (its heyoka import takes a while)
        while time.monotonic() < deadline and p.poll() is None:
            maps = pathlib.Path(f"/proc/{p.pid}/maps").read_text()
            if "heyoka" in maps:
                break
            time.sleep(0.1)
        time.sleep(2.0)  # past heyoka's import of sympy (a signal there is swallowed: reported after the run)
        assert p.poll() is None, "the run ended before the signal"
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, (p.returncode, err)
    lines = err.strip().splitlines()
    assert lines[0] == "dynsys simulate: interrupted (SIGINT)" and "Traceback" not in err, err
