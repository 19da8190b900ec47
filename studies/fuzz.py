"""Input fuzz harness: every command and option, and the main API calls, with random inputs (issue 21).

Each case is one child process: a ``dynsys`` command line (``python -m dynsys ...``
in a fresh folder, scene files generated at random) or one public API call
(``python -c`` evaluating an expression such as ``dynsys.simulate(4.0,
n_impacts=10, max_seconds=5)``).  Values are drawn from what a user might type:
mostly valid-looking (log-uniform over realistic ranges), and huge (1e308,
2**63), tiny (5e-324), NaN, inf, negative, zero, non-numeric and wrongly typed
ones, unknown keys and broken TOML.

A case **fails** when (the acceptance of issue 21):

* ``traceback``: a Python traceback on stderr, or an exit status outside the
  documented table (docs/status.md: 0, 1, 2, 3, 130, 143); for an API call any
  exception other than :class:`dynsys.ParameterError`;
* ``slow``: it ran longer than :data:`LIMIT_S` (10 s) of wall time;
* ``memory``: its peak resident memory (``ru_maxrss`` of the child, from
  ``os.wait4``) exceeded :data:`LIMIT_BYTES` (1 GB);
* ``half-written``: it left a temporary (``.dynsys-tmp-*``), a lock file, or an
  output that does not parse (JSON, PNG without its end chunk, unreadable npz);
* ``orphan``: a process of its process group outlived it;
* ``not-one-line``: a refusal (exit 2) whose stderr is not exactly one line
  ``dynsys CMD: error: ...``, or an API refusal whose message does not name the
  argument;
* ``bad-status``: a result whose ``status`` is not a :class:`dynsys.Status` value.

The children run with the documented limits set to the harness's bounds:
``DYNSYS_MAX_SECONDS`` (the commands' default ``--max-seconds``,
:data:`CHILD_SECONDS`) and ``DYNSYS_MAX_MEMORY`` (:data:`CHILD_MEMORY`: the
1 GB bound less the interpreter's and libraries' own ~250 MB); API calls that
take ``max_seconds`` get one (as a careful script would); some cases give
``--max-seconds`` / ``max_seconds`` themselves, valid or not.  ``RLIMIT_AS``
(:data:`CHILD_ADDRESS_SPACE`) stops a runaway child before it can hurt the machine.

Run::

    python studies/fuzz.py --cli 2000 --api 2000 --seed 21 --workers 2 --write-docs

(writes ``docs/fuzz.md``; ``--json FILE`` keeps every case).  ``tests/test_fuzz.py``
runs a small sample in the default suite and a larger one marked ``slow``.
Every failure is printed with its reproducer (the command line or expression).
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures as cf
import json
import math
import os
import platform
import resource
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

LIMIT_S = 10.0
"""A case may take at most this wall time, s (issue 21)."""
LIMIT_BYTES = 1.0e9
"""A case may use at most this peak resident memory, bytes (issue 21)."""
CHILD_SECONDS = 6.0
"""``DYNSYS_MAX_SECONDS`` of the children: the budget of a command without ``--max-seconds``
(start-up, the stop of a pool and the report leave ~3 s of the 10 s)."""
CHILD_MEMORY = 7.5e8
"""``DYNSYS_MAX_MEMORY`` of the children: 1 GB less ~250 MB of interpreter, numpy, heyoka, numba."""
CHILD_ADDRESS_SPACE = 6 * 2**30
"""``RLIMIT_AS`` of a child, bytes (a safety net; heyoka's JIT reserves address space)."""
HARD_TIMEOUT_S = 60.0
"""A child still running after this is killed (its case fails as ``slow``)."""
EXIT_CODES = {0, 1, 2, 3, 130, 143}
"""The documented exit statuses (docs/status.md)."""
DEFAULT_SEED = 21

# -----------------------------------------------------------------------------
# values
# -----------------------------------------------------------------------------

BAD_NUMBERS = ["nan", "NaN", "inf", "-inf", "-1", "0", "-0", "1e308", "1.8e308", "1e-308", "5e-324", "-1e308",
               "abc", "", "1e", "0x10", "1,5", "١", " ", "1e999", "--", "None"]
BAD_INTS = BAD_NUMBERS + ["2.5", "1e30", "-3", "9223372036854775808", "1e18", "1e9"]


def log_uniform(rng, lo, hi):
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


class Opt:
    """One option of a command: its flag and how to draw a valid value (None: a switch)."""

    def __init__(self, flag, valid=None, bad=BAD_NUMBERS, p=0.5):
        self.flag, self.valid, self.bad, self.p = flag, valid, bad, p

    def draw(self, rng) -> list[str]:
        if self.valid is None:
            return [self.flag]
        v = self.valid(rng)
        vals = [str(x) for x in v] if isinstance(v, (list, tuple)) else [str(v)]
        if rng.random() < 0.2:  # one of the values (of a flag that takes several) is a bad one
            vals[int(rng.integers(len(vals)))] = self.bad[int(rng.integers(len(self.bad)))]
        return [self.flag, *vals]


def _gamma(rng):
    r = rng.random()
    if r < 0.85:
        return f"{log_uniform(rng, 1.001, 60.0):.6g}"
    if r < 0.95:
        return f"{log_uniform(rng, 60.0, 1e7):.6g}"
    return f"{log_uniform(rng, 1e7, 1e300):.3g}"


def _int(lo, hi):
    return lambda rng: str(int(log_uniform(rng, lo, hi)))


def _float(lo, hi, fmt=".6g"):
    return lambda rng: format(log_uniform(rng, lo, hi), fmt)


def _choice(*vals):
    return lambda rng: vals[int(rng.integers(len(vals)))]


def _drag(rng):
    return _choice("linear:0.5", "quadratic:0.3", "linear:0.01", "quadratic:2", "foo:1", "linear:", "linear:-1",
                   "linear:nan", "quadratic:1e300", ":", "linear")(rng)


DRIVE = [Opt("--frequency", _float(0.5, 2000.0), p=0.2), Opt("--g", _float(1.0, 30.0), p=0.1)]
EFFECTS = [Opt("--restitution", _choice("0", "0.1", "0.3", "0.5", "0.8", "0.95", "0.99"), p=0.15),
           Opt("--drag", _drag, bad=["", "x"], p=0.1)]

COMMANDS: dict[str, list[Opt]] = {
    "simulate": [Opt("--gamma", _gamma, p=0.97), Opt("--impacts", _int(1, 2e5), BAD_INTS),
                 Opt("--transient", _int(1, 2e5), BAD_INTS, p=0.3), *DRIVE,
                 Opt("--engine", _choice("heyoka", "kernel"), ["lanes", "", "HEYOKA"], p=0.3),
                 Opt("--integrator-tol", _float(1e-16, 1e-6), p=0.1), *EFFECTS, Opt("--json", p=0.4)],
    "orbit": [Opt("--gamma", _gamma, p=0.97), Opt("--max-period", _int(1, 2e4), BAD_INTS, p=0.3),
              Opt("--transient", _int(1, 2e4), BAD_INTS, p=0.3), Opt("--start-phase", _float(1e-3, 10.0), p=0.2),
              Opt("--tol", _float(1e-15, 1e-2), p=0.3), Opt("--engine", _choice("kernel", "heyoka"), ["x"], p=0.15),
              *DRIVE, *EFFECTS, Opt("--json", p=0.4)],
    "cascade": [Opt("--band", _choice("1", "1", "2", "3"), BAD_INTS + ["4", "99"], p=0.9),
                Opt("--grid-step", _float(2e-3, 0.2), p=0.2), Opt("--restitution", _choice("0", "0.5", "0.3", "0.8"), p=0.1),
                Opt("--engine", _choice("kernel", "kernel", "heyoka"), ["x"], p=0.1), Opt("--frequency", _float(1, 100), p=0.05),
                Opt("--drag", _drag, bad=["x"], p=0.05), Opt("--json", p=0.4)],
    "energy": [Opt("--gamma", _gamma, p=0.97),
               Opt("--energy-model", _choice("dissipated", "paper-eq6"), ["x", "", "Dissipated"], p=0.2),
               Opt("--haff-gamma", _float(1e-3, 1e3), p=0.15), *DRIVE, Opt("--e", _float(0.01, 0.99), p=0.2),
               Opt("--lam", _float(1e-9, 1e-2), p=0.2), Opt("--m", _float(1e-12, 1e-3), p=0.2), Opt("--json", p=0.4)],
    "scene": [Opt("--workers", _choice("0", "1", "2"), BAD_INTS, p=0.3), Opt("--no-progress", p=0.5),
              Opt("--plan", p=0.15), Opt("--json", p=0.4), Opt("--resume", p=0.1)],
    "paper": [Opt("--show-scene", p=0.1), Opt("--plan", p=0.3), Opt("--json", p=0.3),
              Opt("--workers", _choice("0", "1", "2"), BAD_INTS, p=0.2), Opt("--no-progress", p=0.5),
              Opt("--resume", p=0.1)],
}
"""Every option of every command (``dynsys CMD --help``), with how to draw its values."""


def _range(lo, hi, width=3.0):
    """Two values LO HI: log-uniform LO in [lo, hi], HI up to ``width`` times it (sometimes reversed)."""
    def draw(rng):
        a = log_uniform(rng, lo, hi)
        b = a * log_uniform(rng, 1.0001, width)
        pair = [f"{a:.6g}", f"{b:.6g}"]
        return pair[::-1] if rng.random() < 0.05 else pair
    return draw


def _unit_range(rng):
    a = float(rng.uniform(0.0, 0.9))
    b = float(rng.uniform(a, 1.0))
    pair = [f"{a:.4g}", f"{b:.4g}"]
    return pair[::-1] if rng.random() < 0.05 else pair


def _grid_arg(rng):
    return [str(int(log_uniform(rng, 1, 40)))] if rng.random() < 0.7 else \
        [str(int(log_uniform(rng, 1, 40))), str(int(log_uniform(rng, 1, 40)))]


COMMANDS.update({
    "attractors": [Opt("--gamma", _gamma, p=0.97), Opt("--restitution", _float(0.01, 0.95, ".4g"), p=0.5),
                   Opt("--starts", _grid_arg, BAD_INTS, p=0.6), Opt("--random", _int(1, 2000), BAD_INTS, p=0.15),
                   Opt("--seed", _int(1, 1e6), BAD_INTS, p=0.1), Opt("--phase-range", _range(1e-3, 6.0), p=0.15),
                   Opt("--velocity-range", _range(1e-3, 6.0), p=0.15), Opt("--steps", _int(1, 2000), BAD_INTS, p=0.3),
                   Opt("--max-period-steps", _int(1, 200), BAD_INTS, p=0.2),
                   Opt("--threads", _choice("1", "2"), BAD_INTS, p=0.2), *DRIVE, Opt("--json", p=0.4)],
    "continue": [Opt("--gamma", _gamma, p=0.97), Opt("--gamma-range", _range(1.0, 8.0, 2.0), p=0.95),
                 Opt("--restitution", _float(0.01, 0.95, ".4g"), p=0.4),
                 Opt("--signature", _choice("1T:I", "1T:S", "2T:IS", "4T:I", "x", "1T", ""), ["", "::"], p=0.2),
                 Opt("--starts", _int(1, 30), BAD_INTS, p=0.6),
                 Opt("--figure", _choice("branches.png", "sub/b.png", "b.svg"), ["", "."], p=0.2), Opt("--json", p=0.4)],
    "chart": [Opt("--restitution-range", _unit_range, p=0.5), Opt("--max-period", _choice("1", "1", "2", "2", "4", "8"),
                                                              BAD_INTS, p=0.8),
              Opt("--boundary-points", _int(2, 12), BAD_INTS, p=0.8),
              Opt("--seed-restitution", _float(0.05, 0.95, ".4g"), p=0.2),
              Opt("--workers", _choice("1", "2"), BAD_INTS, p=0.3),
              Opt("--figure", _choice("chart.png", "c/chart.png"), ["", "."], p=0.2), Opt("--json", p=0.4)],
    "layer": [Opt("--gamma", _gamma, p=0.97), Opt("--grains", _int(1, 60), BAD_INTS, p=0.97),
              Opt("--e", _float(0.05, 1.0, ".4g"), p=0.97), Opt("--restitution", _float(0.01, 1.0, ".4g"), p=0.2),
              Opt("--contact-time", _choice("0", "1e-5", "1e-4", "1e-6", "1e-3"), p=0.2),
              Opt("--lam", _float(1e-9, 1e-2), p=0.15), Opt("--m", _float(1e-12, 1e-3), p=0.1),
              Opt("--diameter", _float(1e-6, 1e-2), p=0.15), Opt("--spread", _float(1e-4, 1.0), p=0.15),
              Opt("--seed", _int(1, 1e6), BAD_INTS, p=0.1), Opt("--cycles", _int(1, 500), BAD_INTS, p=0.5),
              Opt("--transient-cycles", _int(1, 200), BAD_INTS, p=0.3), Opt("--samples", _int(1, 100), BAD_INTS, p=0.2),
              Opt("--max-events", _int(1, 1e8), BAD_INTS, p=0.15), *DRIVE, Opt("--ball", p=0.2),
              Opt("--arrays", p=0.2), Opt("--json", p=0.4)],
})
LAMMPS_OPTIONS = [Opt("--ranks", _choice("1", "1", "2"), BAD_INTS, p=0.3), Opt("--friction", _float(0.01, 1.0, ".3g"), p=0.3),
                  Opt("--work-dir", _choice("lmp", "lmp"), ["", "."], p=0.3), Opt("--resume", p=0.1)]
"""``dynsys layer --engine lammps``'s own options (drawn only with that engine: p = 0.03, it is slow)."""
P_LAMMPS = 0.03

COMMAND_WEIGHTS = {"simulate": 4, "orbit": 3, "cascade": 1, "energy": 3, "scene": 6, "paper": 1,
                   "attractors": 3, "continue": 2, "chart": 1, "layer": 3}

# -- scenes -----------------------------------------------------------------------

_TOML_BAD = ["nan", "inf", "-inf", "-1", "0", "1e308", "9223372036854775807", '"abc"', "true", "[1, 2]", "{}",
             "1.5", "-0.0"]


def _toml_list_gammas(rng):
    n = int(rng.integers(1, 4))
    return "[" + ", ".join(_gamma(rng) if rng.random() < 0.9 else _TOML_BAD[int(rng.integers(len(_TOML_BAD)))]
                           for _ in range(n)) + "]"


def _tv(valid, rng, p_bad=0.12):
    return _TOML_BAD[int(rng.integers(len(_TOML_BAD)))] if rng.random() < p_bad else valid(rng)


def _ti(lo, hi):
    return lambda rng: str(int(log_uniform(rng, lo, hi)))


def _tf(lo, hi):
    return lambda rng: format(log_uniform(rng, lo, hi), ".6g")


def _ts(*vals):
    return lambda rng: json.dumps(vals[int(rng.integers(len(vals)))])


def _raw(*vals):
    return lambda rng: vals[int(rng.integers(len(vals)))]


SCENE_OUTPUTS = {
    "bifurcation": {"quantity": _ts("rebound_velocity", "impact_phase", "impact_velocity", "relative_velocity", "x"),
                    "units": _ts("cm/s", "m/s", "g/omega", "km"), "points": _ti(1, 1e4), "resolution": _ti(1, 3e4),
                    "file": _ts("fig1.png", "fig1.svg", "fig1.pdf", "fig1.txt", "../x.png", ".hidden.png",
                                "report.html")},
    "trajectories": {"cases": _raw('["I"]', '["I", "II"]', '["V"]', '[]'),
                     "cycles": _ti(1, 1e9), "samples_per_cycle": _ti(8, 1e5), "scan_resolution": _ti(1, 2000),
                     "gammas": _toml_list_gammas, "file": _ts("fig2.png", "fig2.jpg")},
    "classification": {"resolution": _ti(1, 3000), "file": _ts("cases.md", "cases.txt")},
    "energy": {"resolution": _ti(1, 3000), "energy_model": _ts("", "dissipated", "paper-eq6", "x"),
               "file": _ts("fig3.png")},
    "stability": {"resolution": _ti(1, 3000), "file": _ts("stab.png")},
    "return_map": {"gammas": _toml_list_gammas, "impacts": _ti(2, 1e7), "transient": _ti(1, 1e9),
                   "file": _ts("rm.png")},
    "impacts": {"gammas": _toml_list_gammas, "impacts": _ti(1, 1e13), "transient": _ti(1, 1e12),
                "file": _ts("impacts.json", "impacts.csv")},
    "cascade": {"bands": _raw("[1]", "[1, 2]", "[3]", "[0]", "[99]"),
                "file": _ts("cascade.md")},
    "family_graph": {"bands": _raw("[1]", "[1, 2]", "[0]"), "file": _ts("fam.png")},
    "restitution_gamma": {"resolution": _ti(1, 2000), "transient": _ti(1, 1e6), "keep": _ti(1, 1e5),
                          "file": _ts("rg.png")},
    "restitution_r": {"gamma": _tf(1.01, 5.0), "r_min": _tf(0.01, 0.5), "r_max": _tf(0.5, 0.99),
                      "resolution": _ti(2, 2000), "transient": _ti(1, 1e6), "keep": _ti(1, 1e5),
                      "file": _ts("rr.png")},
    "restitution_collapse": {"restitutions": _raw("[0.5]", "[0.5, 0.1]", "[0]", "[1.5]"),
                             "file": _ts("rc.png")},
}


def random_scene(rng) -> str:
    """A scene file as a user might write it: mostly valid, with mistakes."""
    r = rng.random()
    if r < 0.04:
        return "[gamma\nvalue = 4"  # broken TOML
    if r < 0.06:
        return "\xff\xfe not utf-8"
    lines = []
    if rng.random() < 0.3:
        lines.append('title = "fuzz"')
    if rng.random() < 0.3:
        lines.append("[system]")
        for k, gen in (("frequency_hz", _tf(0.5, 2000)), ("g", _tf(1, 30)), ("e", _tf(0.01, 0.99)),
                       ("lambda_m", _tf(1e-9, 1e-2)), ("m_kg", _tf(1e-12, 1e-3)),
                       ("energy_model", _ts("dissipated", "paper-eq6", "x")), ("haff_gamma", _tf(0.01, 100))):
            if rng.random() < 0.3:
                lines.append(f"{k} = {_tv(gen, rng)}")
        if rng.random() < 0.05:
            lines.append("colour = 3")
    lines.append("[gamma]")
    if rng.random() < 0.4:
        lines.append(f"value = {_tv(lambda g: _gamma(g), rng)}")
    else:
        lo = log_uniform(rng, 1.01, 20.0)
        hi = lo * log_uniform(rng, 1.0, 3.0)
        lines.append(f"min = {_tv(lambda g: format(lo, '.6g'), rng)}")
        lines.append(f"max = {_tv(lambda g: format(hi, '.6g'), rng)}")
        if rng.random() < 0.8:
            lines.append(f"resolution = {_tv(_ti(1, 5e4), rng)}")
    if rng.random() < 0.5:
        lines.append("[run]")
        for k, gen in (("impacts", _ti(1, 5e4)), ("transient", _ti(1, 1e6)), ("method", _ts("lanes", "engine", "x")),
                       ("chunk_size", _ti(1, 1e4)), ("workers", _ti(1, 3))):
            if rng.random() < 0.4:
                lines.append(f"{k} = {_tv(gen, rng)}")
    if rng.random() < 0.15:
        lines.append("[effects]")
        lines.append(f"restitution = {_tv(_tf(0.05, 0.95), rng)}")
    kinds = list(SCENE_OUTPUTS)
    n = int(rng.integers(0 if rng.random() < 0.03 else 1, 4))
    for kind in rng.choice(kinds, size=n, replace=False):
        lines.append(f"[outputs.{kind}]")
        for k, gen in SCENE_OUTPUTS[kind].items():
            if rng.random() < 0.35:
                lines.append(f"{k} = {_tv(gen, rng)}")
        if rng.random() < 0.03:
            lines.append("bogus = 1")
    return "\n".join(lines) + "\n"


def _drop_values(argv: list[str], flags) -> list[str]:
    """``argv`` without the given one-value flags and their values."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a in flags:
            skip = True
        else:
            out.append(a)
    return out


def cli_case(rng) -> dict:
    """One command line: ``{"argv": [...], "files": {name: text}}``."""
    r = rng.random()
    if r < 0.02:
        return {"argv": _choice(["--version"], [], ["nonsense"], ["simulate"], ["--help"])(rng), "files": {}}
    names = list(COMMAND_WEIGHTS)
    w = np.array([COMMAND_WEIGHTS[n] for n in names], dtype=float)
    cmd = names[int(rng.choice(len(names), p=w / w.sum()))]
    argv = [cmd]
    files = {}
    if cmd == "scene":
        files["scene.toml"] = random_scene(rng)
        argv.append("scene.toml" if rng.random() < 0.97 else "missing.toml")
    if cmd in ("scene", "paper") and rng.random() < 0.9:
        argv += ["--out", "out"]
    for opt in COMMANDS[cmd]:
        if rng.random() < opt.p:
            argv += opt.draw(rng)
    if cmd == "layer" and rng.random() < P_LAMMPS:
        # LAMMPS is slow: a few small layers (the judge's bounds hold for it as for the rest)
        argv = _drop_values(argv, ("--grains", "--cycles", "--transient"))
        # (a 3-D layer of fewer than ~45 grains is refused: at the default depth of 5 layers its
        # periodic box would be narrower than 3 diameters)
        argv += ["--engine", "lammps", "--grains", str(int(rng.integers(1, 150)) if rng.random() < 0.2 else
                                                       int(rng.integers(45, 150))),
                 "--cycles", str(int(rng.integers(1, 4))), "--transient", str(int(rng.integers(0, 3)))]
        for opt in LAMMPS_OPTIONS:
            if rng.random() < opt.p:
                argv += opt.draw(rng)
    if rng.random() < 0.25:
        argv += ["--max-seconds", _choice(f"{log_uniform(rng, 0.3, CHILD_SECONDS):.3g}", "inf", "0", "-1", "nan",
                                          "abc", "1e-300", "1e308", f"{log_uniform(rng, 0.3, CHILD_SECONDS):.3g}")(rng)]
        if argv[-1] in ("inf", "1e308"):  # no limit: fall back to the harness's bound
            argv[-1] = f"{CHILD_SECONDS:g}"
    if rng.random() < 0.02:
        argv.append("--bogus-flag")
    return {"argv": argv, "files": files}


# -- API calls ----------------------------------------------------------------------

def _py_num(rng, valid, bad_p=0.2):
    if rng.random() < bad_p:
        return _choice("float('nan')", "float('inf')", "-1", "0", "1e308", "5e-324", "'4'", "None", "True", "[4.0]",
                       "-1e308", "10**400", "2**63")(rng)
    return valid(rng)


def _py_int(rng, lo, hi, bad_p=0.2):
    if rng.random() < bad_p:
        return _choice("0", "-1", "2.5", "'10'", "None", "True", "10**18", "2**63", "float('nan')", "1e6")(rng)
    return str(int(log_uniform(rng, lo, hi)))


def _py_pair(rng, lo, hi, bad_p=0.1):
    if rng.random() < bad_p:
        return _choice("(float('nan'), 1.0)", "(1.0, 0.5)", "(0.0, float('inf'))", "(-1.0, 1.0)", "3.0", "()",
                       "('a', 'b')")(rng)
    a = float(rng.uniform(lo, hi))
    b = float(rng.uniform(a, hi))
    return f"({a:.4g}, {b:.4g})"


def _starts(rng) -> str:
    """A census's starts: mostly small grids and random sets."""
    return _choice(f"dynsys.Starts.grid({_py_int(rng, 1, 40, 0.1)})",
                   f"dynsys.Starts.grid(({_py_int(rng, 1, 40, 0.1)}, {_py_int(rng, 1, 40, 0.1)}))",
                   f"dynsys.Starts.random({_py_int(rng, 1, 1500, 0.1)}, seed={int(rng.integers(100))})",
                   f"dynsys.Starts.grid({_py_int(rng, 1, 24)}, phase={_py_pair(rng, 0.0, 6.3)}, "
                   f"velocity={_py_pair(rng, 0.0, 6.3)})",
                   f"dynsys.Starts.grid({_py_int(rng, 100, 3000)})")(rng)


def _effects(rng) -> str:
    """An ``Effects`` record: restitution, drag, both (mostly valid)."""
    drag = (f"dynsys.Drag(law={_choice(repr('linear'), repr('quadratic'), repr('linear'), repr('x'))(rng)}, "
            f"coefficient={_py_num(rng, _float(1e-3, 3.0), 0.1)})")
    r = _py_num(rng, _float(0.01, 0.95), 0.1)
    return _choice(f"dynsys.Effects(restitution={r})", f"dynsys.Effects(drag={drag})",
                   f"dynsys.Effects(restitution={r}, drag={drag})", "dynsys.Effects()", "'x'")(rng)


def _r_effects(rng) -> str:
    """``effects=`` with a restitution only (the coexistence regime r > 0), or nothing, for the census calls."""
    return f", effects=dynsys.Effects(restitution={_float(0.05, 0.95, '.4g')(rng)})" if rng.random() < 0.6 else ""


def _some(rng, *options) -> list[str]:
    """The keyword texts of ``options`` ((probability, make) pairs) drawn this time, in order."""
    return [make() for p, make in options if rng.random() < p]


def api_case(rng) -> dict:
    """One API call, as the expression the child evaluates (``dynsys`` and ``np`` in scope)."""
    ms = f"{log_uniform(rng, 0.3, CHILD_SECONDS):.3g}"
    budget = f", max_seconds={ms}" if rng.random() < 0.93 else _choice(
        ", max_seconds=0", ", max_seconds=-1", ", max_seconds=float('nan')", ", max_seconds='5'",
        f", max_seconds=dynsys._budget.Budget({ms})")(rng)
    g = lambda: _py_num(rng, _gamma)  # noqa: E731
    kind = _choice("simulate", "simulate", "simulate", "sweep", "sweep", "energy_report", "energy_report",
                   "find_orbit", "find_orbit", "classify", "cascade", "run_scene", "run_scene", "config", "load",
                   "closed_form", "gamma_grid", "get_engine", "attractors", "attractors", "basins", "basins",
                   "continue_orbit", "continue_orbit", "chart", "layer", "layer")(rng)
    fx = lambda: f", effects={_effects(rng)}" if rng.random() < 0.3 else ""  # noqa: E731
    if kind == "simulate":
        kw = [f"n_impacts={_py_int(rng, 1, 3e5)}"]
        if rng.random() < 0.3:
            kw.append(f"transient={_py_int(rng, 1, 3e5)}")
        if rng.random() < 0.3:
            kw.append(f"engine={_choice(repr('heyoka'), repr('kernel'), repr('lanes'), '3')(rng)}")
        if rng.random() < 0.15:
            kw.append(f"dense={_py_int(rng, 1, 1e4)}")
        if rng.random() < 0.15:
            kw.append(f"max_cycles={_py_num(rng, _float(1, 1e8))}")
        if rng.random() < 0.2:
            kw.append(f"start=dynsys.Start(phase={_py_num(rng, _float(1e-3, 10))}, height={_py_num(rng, _float(1e-6, 5))}, "
                      f"velocity={_py_num(rng, _float(1e-3, 5))})")
        if rng.random() < 0.15:
            kw.append(f"effects=dynsys.Effects(restitution={_py_num(rng, _float(0.05, 0.95))})")
        expr = f"dynsys.simulate({g()}, {', '.join(kw)}{budget})"
    elif kind == "sweep":
        n = _py_int(rng, 1, 5e4, 0.05)
        lo = log_uniform(rng, 1.01, 10)
        gam = _choice(f"dynsys.gamma_grid({lo:.4g}, {lo * 1.5:.4g}, {n})", f"[{g()}, {g()}]", "[]",
                      f"np.linspace({lo:.4g}, {lo * 2:.4g}, {int(log_uniform(rng, 1, 5e4))})")(rng)
        kw = [f"n_impacts={_py_int(rng, 1, 3e4)}", f"transient={_py_int(rng, 1, 3e5)}"]
        if rng.random() < 0.3:
            kw.append(f"method={_choice(repr('lanes'), repr('engine'), repr('x'))(rng)}")
        if rng.random() < 0.3:
            kw.append(f"chunk_size={_py_int(rng, 1, 1e4)}")
        kw.append(f"workers={_choice('1', '1', '2', '0', '-1')(rng)}")
        if rng.random() < 0.3:
            kw.append("store='store'" + (", resume=True" if rng.random() < 0.3 else ""))
        expr = f"dynsys.sweep({gam}, {', '.join(kw)}{fx()}{budget})"
    elif kind == "energy_report":
        kw = _some(rng, (0.3, lambda: f"frequency_hz={_py_num(rng, _float(0.5, 2000))}"),
                   (0.2, lambda: f"energy_model={_choice(repr('dissipated'), repr('paper-eq6'), repr('x'))(rng)}"),
                   (0.2, lambda: f"haff_gamma={_py_num(rng, _float(1e-3, 1e3))}"),
                   (0.2, lambda: f"fallback_impacts={_py_int(rng, 1, 1e6)}"),
                   (0.2, lambda: f"grains=dynsys.Grains(e={_py_num(rng, _float(0.01, 0.99))}, "
                                 f"lam={_py_num(rng, _float(1e-9, 1e-2))}, m={_py_num(rng, _float(1e-12, 1e-3))})"))
        expr = f"dynsys.energy_report({g()}{''.join(', ' + k for k in kw)}{fx()}{budget})"
    elif kind in ("find_orbit", "classify"):
        kw = _some(rng, (0.3, lambda: f"max_period={_py_int(rng, 1, 2e4)}"),
                   (0.3, lambda: f"transient={_py_int(rng, 1, 2e4)}"),
                   (0.3, lambda: f"tol={_py_num(rng, _float(1e-15, 1e-2))}"),
                   (0.15, lambda: f"start={_py_num(rng, _float(1e-3, 10))}"),
                   (0.1, lambda: f"engine={_choice(repr('heyoka'), repr('kernel'))(rng)}"))
        call = f"dynsys.find_orbit({g()}{''.join(', ' + k for k in kw)}{fx()}{budget})"
        expr = call if kind == "find_orbit" else f"dynsys.classify({call})"
    elif kind == "cascade":
        expr = f"dynsys.cascade({_py_int(rng, 1, 3, 0.3)}" + (
            f", grid_step={_py_num(rng, _float(2e-3, 0.2))}" if rng.random() < 0.3 else "") + (
            f", max_period={_py_int(rng, 1, 64)}" if rng.random() < 0.2 else "") + fx() + budget + ")"
    elif kind == "run_scene":
        text = random_scene(rng)
        expr = f"dynsys.run_scene(dynsys.explore.scenes.parse_scene({text!r}), 'out', workers=1, progress=False{budget})"
    elif kind == "config":
        expr = _choice(f"dynsys.Drive(gamma={g()}, frequency_hz={_py_num(rng, _float(0.01, 1e4))}, g={_py_num(rng, _float(0.1, 100))})",
                       f"dynsys.Grains(e={_py_num(rng, _float(0.01, 0.99))}, lam={_py_num(rng, _float(1e-9, 1))}, m={_py_num(rng, _float(1e-12, 1))})",
                       f"dynsys.Effects(restitution={_py_num(rng, _float(0.01, 0.99))})",
                       f"dynsys.Drag(law={_choice(repr('linear'), repr('quadratic'), repr('x'))(rng)}, coefficient={_py_num(rng, _float(1e-3, 10))})",
                       f"dynsys.Start(phase={_py_num(rng, _float(1e-3, 1e13))})",
                       f"dynsys.EngineOptions(tol={_py_num(rng, _float(1e-18, 1e-3))})")(rng)
    elif kind == "load":
        expr = _choice("dynsys.load('missing.npz')", "dynsys.load('garbage.npz')", "dynsys.load('garbage.nc')",
                       "dynsys.load('.')", "dynsys.load(3)")(rng)
    elif kind == "closed_form":
        f = _choice("loss_of_sticking_gamma", "period_doubling_gamma", "onset_of_sticking_gamma", "grazing_gamma")(rng)
        expr = f"dynsys.{f}({_py_int(rng, 1, 1e200)})"
    elif kind == "gamma_grid":
        expr = f"dynsys.gamma_grid({g()}, {g()}, {_py_int(rng, 1, 1e13)})"
    elif kind == "attractors":
        kw = _some(rng, (0.7, lambda: f"starts={_starts(rng)}"), (0.3, lambda: f"n_steps={_py_int(rng, 1, 3000)}"),
                   (0.2, lambda: f"max_period_steps={_py_int(rng, 1, 200)}"),
                   (0.2, lambda: f"workers={_choice('1', '2', '0', '-1', 'None')(rng)}"),
                   (0.15, lambda: f"lyapunov_steps={_py_int(rng, 1, 1e5)}"))
        expr = f"dynsys.attractors({g()}{''.join(', ' + k for k in kw)}{fx() or _r_effects(rng)}{budget})"
    elif kind == "basins":
        res = _choice(f"({_py_int(rng, 1, 48, 0.1)}, {_py_int(rng, 1, 48, 0.1)})", _py_int(rng, 1, 48),
                      f"({_py_int(rng, 1, 48, 0.1)}, {_py_int(rng, 1, 48, 0.1)})",
                      f"({_py_int(rng, 50, 600)}, {_py_int(rng, 50, 600)})")(rng)
        kw = _some(rng, (0.2, lambda: f"phase={_py_pair(rng, 0.0, 6.3)}"),
                   (0.2, lambda: f"velocity={_py_pair(rng, 0.0, 6.3)}"),
                   (0.3, lambda: f"n_steps={_py_int(rng, 1, 2000)}"),
                   (0.2, lambda: f"max_period_steps={_py_int(rng, 1, 200)}"),
                   (0.3, lambda: f"census_resolution={_py_int(rng, 1, 100)}"),
                   (0.2, lambda: f"chunk_size={_py_int(rng, 1, 1e4)}"),
                   (0.2, lambda: f"workers={_choice('1', '2', '0')(rng)}"),
                   (0.2, lambda: "store='store'" + (", resume=True" if rng.random() < 0.3 else "")))
        expr = (f"dynsys.basins({g()}, resolution={res}{''.join(', ' + k for k in kw)}, progress=False"
                f"{fx() or _r_effects(rng)}{budget})")
    elif kind == "continue_orbit":
        # one deadline for the orbit search and the branch (a Budget shared by both calls)
        lo = log_uniform(rng, 1.01, 8.0)
        to = _choice(f"({lo:.4g}, {lo * log_uniform(rng, 1.01, 2.0):.4g})", f"({lo:.4g}, {lo * 1.3:.4g})",
                     f"({lo * 1.3:.4g}, {lo:.4g})", "None", f"{lo:.4g}", "(float('nan'), 3.0)", "(1.0, 1e308)")(rng)
        okw = _some(rng, (0.2, lambda: f"max_period={_py_int(rng, 1, 64)}"),
                    (0.2, lambda: f"engine={_choice(repr('kernel'), repr('heyoka'))(rng)}"))
        ckw = _some(rng, (0.3, lambda: f"direction={_choice(repr('both'), repr('up'), repr('down'), repr('x'))(rng)}"),
                    (0.3, lambda: f"settings=dynsys.ContinuationParameters(ds={_py_num(rng, _float(1e-6, 0.5))}, "
                                  f"max_steps={_py_int(rng, 1, 1e5)})"),
                    (0.15, lambda: f"stop_at=({_py_num(rng, _gamma)},)"))
        param = _choice("'gamma'", "'gamma'", "'gamma'", "'restitution'", "'x'")(rng)
        bexpr = budget[len(", max_seconds="):] if budget else "None"
        expr = (f"dynsys.continue_orbit(dynsys.find_orbit({g()}{''.join(', ' + k for k in okw)}"
                f"{fx() or _r_effects(rng)}, max_seconds=(b := dynsys._budget.as_budget({bexpr}))), {param}, {to}"
                f"{''.join(', ' + k for k in ckw)}, max_seconds=b)")
    elif kind == "chart":
        kw = _some(rng, (0.5, lambda: f"restitution={_py_pair(rng, 0.0, 1.0)}"),
                   (0.85, lambda: f"max_period={_choice('1', '1', '2', '2', '4', '8', '0', '3', '2**40')(rng)}"),
                   (0.85, lambda: f"boundary_points={_py_int(rng, 2, 10)}"),
                   (0.2, lambda: f"seed_restitution={_py_num(rng, _float(0.05, 0.95))}"),
                   (0.3, lambda: f"workers={_choice('1', '2', '0')(rng)}"))
        expr = f"dynsys.explore.chart.chart({', '.join(kw + ['progress=False'])}{budget})"
    elif kind == "layer":
        lammps = rng.random() < P_LAMMPS
        n_lo, n_max, cyc = (45, 150, 4) if lammps else (1, 60, 500)  # (LAMMPS: see cli_case)
        kw = [f"n_grains={_py_int(rng, n_lo, n_max, 0.1)}", f"e={_py_num(rng, _float(0.05, 1.0), 0.1)}"]
        kw += _some(rng, (0.2, lambda: f"restitution={_py_num(rng, _float(0.01, 1.0))}"),
                    (0.5, lambda: f"cycles={_py_int(rng, 1, cyc, 0.1)}"),
                    (0.3, lambda: f"transient_cycles={_py_int(rng, 1, cyc / 2, 0.1)}"),
                    (0.2, lambda: f"samples_per_cycle={_py_int(rng, 1, 100)}"),
                    (0.2, lambda: f"seed={_py_int(rng, 1, 1e6)}"))
        if lammps:
            kw = ["engine='lammps'"] + kw + _some(rng, (0.3, lambda: f"friction={_py_num(rng, _float(0.01, 1.0))}"),
                                                   (0.2, lambda: f"ranks={_choice('1', '2')(rng)}"))
        else:
            kw += _some(rng, (0.2, lambda: f"contact_time={_choice('0', '1e-5', '1e-4', '1e-6', '-1', 'None')(rng)}"),
                        (0.15, lambda: f"diameter={_py_num(rng, _float(1e-6, 1e-2))}"),
                        (0.15, lambda: f"spread={_py_num(rng, _float(1e-4, 1.0))}"),
                        (0.15, lambda: f"lam={_py_num(rng, _float(1e-9, 1e-2))}"),
                        (0.15, lambda: f"profile_bins={_py_int(rng, 1, 100)}"),
                        (0.15, lambda: f"max_events={_py_int(rng, 1, 1e8)}"),
                        (0.1, lambda: f"record_impacts={_py_int(rng, 1, 1e5)}"),
                        (0.1, lambda: f"frequency_hz={_py_num(rng, _float(0.5, 2000))}"))
        expr = f"dynsys.layer.simulate({g()}, {', '.join(kw + ['progress=False'])}{budget})"
    else:
        expr = f"dynsys.get_engine({_choice(repr('heyoka'), repr('kernel'), repr('closed-form'), repr('x'), '3')(rng)})"
    return {"expr": expr, "files": {"garbage.npz": "not a zip", "garbage.nc": "not netcdf"}}


API_RUNNER = r"""
import json, math, sys, traceback
import numpy as np
import dynsys, dynsys._budget, dynsys.explore.scenes, dynsys.explore.chart, dynsys.layer
from dynsys._validate import ParameterError
expr = sys.argv[1]
try:
    res = eval(expr, {"dynsys": dynsys, "np": np, "math": math})
except ParameterError as exc:
    print(json.dumps({"outcome": "refused", "argument": exc.argument, "message": str(exc)[:400]}))
    sys.exit(2)
except Exception:
    traceback.print_exc()
    sys.exit(70)
status = getattr(res, "status", None)
ok = status is None or isinstance(status, dynsys.Status)
if not ok:
    try:
        dynsys.Status(status)
    except Exception:
        pass
print(json.dumps({"outcome": "result", "type": type(res).__name__, "status": None if status is None else str(status),
                  "status_is_member": isinstance(status, dynsys.Status) if status is not None else None}))
"""


# -----------------------------------------------------------------------------
# running one case
# -----------------------------------------------------------------------------

def _limits():
    os.setsid()
    resource.setrlimit(resource.RLIMIT_AS, (CHILD_ADDRESS_SPACE, CHILD_ADDRESS_SPACE))


def child_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    env["DYNSYS_MAX_SECONDS"] = f"{CHILD_SECONDS:g}"
    env["DYNSYS_MAX_MEMORY"] = f"{CHILD_MEMORY:g}"
    env["MPLBACKEND"] = "Agg"
    env["PYTHONFAULTHANDLER"] = "1"  # the stacks of a case killed at HARD_TIMEOUT_S (run_child)
    env.pop("DYNSYS_FUZZ_KEEP", None)
    return env


def run_child(argv: list[str], cwd: str, env: dict) -> dict:
    """Run ``argv`` in ``cwd``: exit status, wall time, peak RSS (bytes), stdout and stderr."""
    out_path, err_path = os.path.join(cwd, ".fuzz-stdout"), os.path.join(cwd, ".fuzz-stderr")
    with open(out_path, "wb") as fo, open(err_path, "wb") as fe:
        t0 = time.monotonic()
        p = subprocess.Popen(argv, cwd=cwd, env=env, stdout=fo, stderr=fe, stdin=subprocess.DEVNULL,
                             preexec_fn=_limits)
        killed = False
        while True:
            pid, status, ru = os.wait4(p.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() - t0 > HARD_TIMEOUT_S:
                # SIGABRT first: faulthandler (PYTHONFAULTHANDLER, child_env) writes every thread's stack
                # of every process of the group to the case's stderr, so a hang says where it hung
                with_suppress(os.killpg, p.pid, signal.SIGABRT)
                for _ in range(200):
                    pid, status, ru = os.wait4(p.pid, os.WNOHANG)
                    if pid:
                        break
                    time.sleep(0.01)
                with_suppress(os.killpg, p.pid, signal.SIGKILL)  # the workers left in the group, or a hang
                killed = True
                if not pid:
                    pid, status, ru = os.wait4(p.pid, 0)
                break
            time.sleep(0.01)
        wall = time.monotonic() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    orphan = False
    try:
        os.killpg(p.pid, 0)
        orphan = True
        with_suppress(os.killpg, p.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    with open(out_path, "rb") as f:
        stdout = f.read().decode("utf-8", "replace")
    with open(err_path, "rb") as f:
        stderr = f.read().decode("utf-8", "replace")
    os.remove(out_path)
    os.remove(err_path)
    return {"exit": p.returncode, "wall_s": wall, "maxrss": ru.ru_maxrss * 1024, "stdout": stdout, "stderr": stderr,
            "killed": killed, "orphan": orphan}


def with_suppress(fn, *a):
    try:
        fn(*a)
    except OSError:
        pass


def check_folder(folder: str) -> list[str]:
    """Half-written files, temporaries or locks left in ``folder`` (recursively)."""
    bad = []
    for dirpath, _, names in os.walk(folder):
        for name in names:
            path = os.path.join(dirpath, name)
            rel = os.path.relpath(path, folder)
            if name.startswith(".dynsys-tmp-"):
                bad.append(f"temporary left: {rel}")
            elif name == ".dynsys.lock":
                bad.append(f"lock left: {rel}")
            elif name.endswith(".json") and ".dynsys-chunks" not in rel:
                try:
                    with open(path, encoding="utf-8") as f:
                        json.load(f)
                except (OSError, ValueError) as exc:
                    bad.append(f"unreadable JSON {rel}: {exc}")
            elif name.endswith(".png"):
                with open(path, "rb") as f:
                    data = f.read()
                if not (data.startswith(b"\x89PNG") and data.rstrip().endswith(b"IEND\xaeB`\x82")):
                    bad.append(f"truncated PNG {rel}")
            elif name.endswith(".npz") and not name.startswith("garbage"):
                try:
                    with np.load(path, allow_pickle=False) as z:
                        list(z.files)
                except Exception as exc:  # noqa: BLE001 - any failure to read is the finding
                    bad.append(f"unreadable npz {rel}: {type(exc).__name__}")
    return bad


def _flags(argv) -> set[str]:
    return {a for a in argv if a.startswith("--")}


def judge(case: dict, res: dict, folder: str) -> list[str]:
    """The failures of one finished case (empty: it passed)."""
    bad = []
    err = res["stderr"]
    if "Traceback (most recent call last)" in err or (case.get("expr") and res["exit"] == 70):
        bad.append("traceback: " + (err.strip().splitlines() or ["?"])[-1][:200])
    elif res["exit"] not in EXIT_CODES:
        bad.append(f"traceback (exit status {res['exit']})")
    if res["wall_s"] > LIMIT_S or res["killed"]:
        bad.append(f"slow ({res['wall_s']:.1f} s)")
    if res["maxrss"] > LIMIT_BYTES:
        bad.append(f"memory ({res['maxrss'] / 1e6:.0f} MB)")
    if res["orphan"]:
        bad.append("orphan")
    bad += [f"half-written: {x}" for x in check_folder(folder)]
    if "argv" in case and res["exit"] == 2 and case["argv"] and case["argv"][0] in COMMANDS:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        if len(lines) != 1 or not lines[0].startswith(f"dynsys {case['argv'][0]}: error: "):
            bad.append("not-one-line: " + " | ".join(lines)[:300])
    if "expr" in case and res["exit"] in (0, 2):
        try:
            doc = json.loads(res["stdout"].strip().splitlines()[-1])
        except (ValueError, IndexError):
            doc = {}
            bad.append("no result line")
        if doc.get("outcome") == "refused" and not doc.get("argument"):
            bad.append("not-one-line: refusal names no argument")
        if doc.get("outcome") == "result" and doc.get("status_is_member") is False:
            bad.append(f"bad-status: {doc.get('status')!r}")
    if "argv" in case and "--json" in case["argv"] and res["exit"] in (0, 1, 3) and res["stdout"].strip():
        try:
            doc = json.loads(res["stdout"])
            st = doc.get("status") if isinstance(doc, dict) else None
            if st is not None and st not in STATUS_VALUES:
                bad.append(f"bad-status: {st!r}")
        except ValueError:
            bad.append("JSON output does not parse")
    return bad


def _status_values():
    sys.path.insert(0, ROOT)
    from dynsys.model.records import Status

    return {s.value for s in Status}


STATUS_VALUES = _status_values()


def run_case(kind: str, i: int, seed: int, keep: str | None = None) -> dict:
    """Generate case ``i`` of ``kind`` ("cli" or "api") from ``seed``, run and judge it."""
    rng = np.random.default_rng([seed, 0 if kind == "cli" else 1, i])
    case = cli_case(rng) if kind == "cli" else api_case(rng)
    folder = tempfile.mkdtemp(prefix=f"dynsys-fuzz-{kind}{i}-")
    try:
        for name, text in case["files"].items():
            with open(os.path.join(folder, name), "w", encoding="utf-8", errors="surrogateescape") as f:
                f.write(text)
        if kind == "cli":
            argv = [sys.executable, "-m", "dynsys", *case["argv"]]
            repro = "dynsys " + shlex.join(case["argv"])
        else:
            argv = [sys.executable, "-c", API_RUNNER, case["expr"]]
            repro = case["expr"]
        res = run_child(argv, folder, child_env())
        bad = judge(case, res, folder)
        outcome = {0: "ok", 1: "failed-status", 2: "refused", 3: "time-limit"}.get(res["exit"], f"exit {res['exit']}")
        return {"kind": kind, "i": i, "seed": seed, "repro": repro, "files": case["files"] if kind == "cli" else {},
                "exit": res["exit"], "outcome": outcome, "wall_s": round(res["wall_s"], 3),
                "maxrss_mb": round(res["maxrss"] / 1e6, 1), "failures": bad,
                "stderr": res["stderr"][-1500:] if bad else res["stderr"][-300:]}
    finally:
        if keep:
            shutil.copytree(folder, os.path.join(keep, os.path.basename(folder)), dirs_exist_ok=True)
        shutil.rmtree(folder, ignore_errors=True)


WARM_UP = """
import dynsys
r5 = dynsys.Effects(restitution=0.5)
dynsys.simulate(4.0, n_impacts=10); dynsys.simulate(4.0, n_impacts=10, engine="kernel")
dynsys.simulate(4.0, n_impacts=10, effects=r5)
dynsys.find_orbit(4.0); dynsys.find_orbit(2.5, effects=r5)
dynsys.sweep([2.0, 3.0], n_impacts=10, transient=10, workers=1, progress=False)
dynsys.attractors(2.5, starts=dynsys.Starts.grid(4)); dynsys.attractors(2.5, starts=dynsys.Starts.grid(4), effects=r5)
dynsys.basins(1.6, resolution=4, census_resolution=4, progress=False, effects=r5)
dynsys.layer.simulate(2.5, n_grains=3, e=0.9, cycles=2, transient_cycles=1, progress=False)
dynsys.energy_report(2.5)
from dynsys.step.compiled import compile_entries; compile_entries()  # the analysis step's group, whole
"""
"""Run once before the cases: numba's ``cache=True`` compiles each kernel once per checkout (into its
``__pycache__``; 10-20 s the first time), and heyoka's JIT caches in ``~/.cache/heyoka``.  The cases
measure what a user's runs cost after the first, not that one-off compilation (timed separately)."""


def warm_up() -> float:
    """Fill the compiled-code caches (:data:`WARM_UP`) in a child process; its wall time, s."""
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-c", WARM_UP], cwd=tempfile.gettempdir(), env=child_env(),
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=600, check=False)
    return time.monotonic() - t0


def run(n_cli: int, n_api: int, seed: int = DEFAULT_SEED, workers: int = 2, progress: bool = True,
        keep: str | None = None, warm: bool = True) -> list[dict]:
    """Run ``n_cli`` command lines and ``n_api`` API calls on ``workers`` threads (each runs child processes),
    after :func:`warm_up` (``warm``)."""
    if warm:
        w = warm_up()
        if progress:
            print(f"  warm-up (compiled-code caches): {w:.1f} s", flush=True)
    jobs = [("cli", i) for i in range(n_cli)] + [("api", i) for i in range(n_api)]
    # interleave the two kinds so that a partial run samples both
    jobs.sort(key=lambda j: (j[1], j[0]))
    out = []
    t0 = time.monotonic()
    with cf.ThreadPoolExecutor(max_workers=workers) as ex:
        futs = [ex.submit(run_case, k, i, seed, keep) for k, i in jobs]
        for n, f in enumerate(cf.as_completed(futs), 1):
            r = f.result()
            out.append(r)
            if r["failures"] and progress:
                print(f"FAIL {r['kind']} #{r['i']}: {r['failures']}\n    {r['repro']}", flush=True)
            if progress and n % 50 == 0:
                print(f"  {n}/{len(jobs)} cases, {time.monotonic() - t0:.0f} s", flush=True)
    out.sort(key=lambda r: (r["kind"], r["i"]))
    return out


# -----------------------------------------------------------------------------
# report
# -----------------------------------------------------------------------------

def summarize(results: list[dict]) -> dict:
    by_kind = collections.Counter(r["kind"] for r in results)
    outcomes = collections.Counter((r["kind"], r["outcome"]) for r in results)
    fails = collections.Counter(f.split(":")[0].split(" (")[0] for r in results for f in r["failures"])
    cmds = collections.Counter(r["repro"].split()[1] if r["kind"] == "cli" and len(r["repro"].split()) > 1 else
                               (r["repro"].split("(")[0] if r["kind"] == "api" else "(none)") for r in results)
    walls = np.array([r["wall_s"] for r in results]) if results else np.zeros(1)
    rss = np.array([r["maxrss_mb"] for r in results]) if results else np.zeros(1)
    return {"n": len(results), "by_kind": dict(by_kind), "outcomes": {f"{k}:{o}": v for (k, o), v in outcomes.items()},
            "failure_kinds": dict(fails), "failed_cases": sum(bool(r["failures"]) for r in results),
            "commands": dict(cmds), "wall_max_s": float(walls.max()), "wall_median_s": float(np.median(walls)),
            "wall_p99_s": float(np.percentile(walls, 99)), "rss_max_mb": float(rss.max()),
            "rss_median_mb": float(np.median(rss))}


def _load_text(load) -> str:
    """The machine's load as the run recorded it (``{"start": [1, 5, 15 min], "end": [...]}``), else now."""
    if not load:
        return f"load average {os.getloadavg()[0]:.1f} when this page was written"
    fmt = lambda v: "/".join(f"{x:.1f}" for x in v)  # noqa: E731
    return f"load averages (1/5/15 min) {fmt(load['start'])} at the start, {fmt(load['end'])} at the end"


def write_markdown(results, summary, path, *, seed, workers, elapsed_s, commit, notes: str = "", load=None):
    lines = [
        "# Fuzz: every command and the main API calls with random inputs",
        "",
        "Generated by `python studies/fuzz.py` (do not edit by hand; the harness and its criteria are in its "
        "docstring; `tests/test_fuzz.py` runs a sample in the default suite and a larger one marked `slow`).",
        "",
        f"**{summary['by_kind'].get('cli', 0)} command lines and {summary['by_kind'].get('api', 0)} API calls, "
        f"seed {seed}: {summary['failed_cases']} failed.**  dynsys at commit {commit}; {workers} cases at a time on "
        f"{platform.node()} ({os.cpu_count()} cores, shared with other sessions; "
        f"{_load_text(load)}); wall time {elapsed_s:.0f} s.",
        "",
        f"Bounds of a case: {LIMIT_S:g} s of wall time and {LIMIT_BYTES / 1e9:g} GB of peak resident memory "
        f"(`ru_maxrss` from `os.wait4`).  The children run with `DYNSYS_MAX_SECONDS={CHILD_SECONDS:g}` (the "
        f"commands' default `--max-seconds`) and `DYNSYS_MAX_MEMORY={CHILD_MEMORY:g}` (the 1 GB less the "
        "interpreter's and libraries' own memory), and API calls that take `max_seconds` get one; a case that "
        "gives `--max-seconds`/`max_seconds` itself keeps its value.  Before the cases one child fills the "
        "compiled-code caches (`WARM_UP` in the harness: numba's `cache=True` kernels, 10-20 s once per "
        "checkout, and heyoka's JIT cache): a case's time is that of a run after the first, not the one-off "
        "compilation.",
        "",
        "| failure | cases |",
        "|---|---|",
    ]
    for k in ("traceback", "slow", "memory", "half-written", "orphan", "not-one-line", "bad-status"):
        lines.append(f"| {k} | {summary['failure_kinds'].get(k, 0)} |")
    other = {k: v for k, v in summary["failure_kinds"].items()
             if k not in ("traceback", "slow", "memory", "half-written", "orphan", "not-one-line", "bad-status")}
    for k, v in sorted(other.items()):
        lines.append(f"| {k} | {v} |")
    lines += ["", "| outcome | command lines | API calls |", "|---|---|---|"]
    for o in ("ok", "refused", "time-limit", "failed-status"):
        lines.append(f"| {o} (exit {dict(ok=0, refused=2, **{'time-limit': 3, 'failed-status': 1})[o]}) | "
                     f"{summary['outcomes'].get('cli:' + o, 0)} | {summary['outcomes'].get('api:' + o, 0)} |")
    rest = sorted({k.split(':', 1)[1] for k in summary["outcomes"]} - {"ok", "refused", "time-limit", "failed-status"})
    for o in rest:
        lines.append(f"| {o} | {summary['outcomes'].get('cli:' + o, 0)} | {summary['outcomes'].get('api:' + o, 0)} |")
    lines += ["", f"Wall time per case: median {summary['wall_median_s']:.2f} s, 99th percentile "
              f"{summary['wall_p99_s']:.2f} s, max {summary['wall_max_s']:.2f} s.  Peak memory per case: median "
              f"{summary['rss_median_mb']:.0f} MB, max {summary['rss_max_mb']:.0f} MB.", "",
              "Cases per command or call:", "", "| command / call | cases |", "|---|---|"]
    for c, n in sorted(summary["commands"].items(), key=lambda kv: -kv[1]):
        lines.append(f"| `{c}` | {n} |")
    failed = [r for r in results if r["failures"]]
    if failed:
        lines += ["", "## Failures (reproducers)", "",
                  "Each reruns alone with `python studies/fuzz.py --seed SEED --only KIND:I`; those in code outside "
                  "issue 21's files are analysed in [fuzz-findings.md](fuzz-findings.md).", ""]
        for r in failed[:200]:
            lines.append(f"* {r['kind']} #{r['i']}: {'; '.join(r['failures'])[:300]} — `{r['repro'][:400]}`")
    if notes:
        lines += ["", notes.strip()]
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")


def _commit() -> str:
    """The commit under test: ``DYNSYS_FUZZ_COMMIT`` (a run from an exported snapshot, so that edits
    made while it runs cannot change the code under test), else this checkout's HEAD."""
    if os.environ.get("DYNSYS_FUZZ_COMMIT"):
        return os.environ["DYNSYS_FUZZ_COMMIT"]
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cli", type=int, default=200, help="command lines (default 200; acceptance: 2000)")
    ap.add_argument("--api", type=int, default=200, help="API calls (default 200; acceptance: 2000)")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=None, help="write every case to this file")
    ap.add_argument("--keep", default=None, help="copy every case's folder here (to inspect outputs)")
    ap.add_argument("--write-docs", action="store_true", help="write docs/fuzz.md")
    ap.add_argument("--only", default=None, help="run one case: cli:I or api:I")
    ap.add_argument("--from-json", default=None, help="write docs/fuzz.md from a saved --json run (no cases run)")
    ap.add_argument("--elapsed", type=float, default=None, help="with --from-json: the run's wall time, s")
    ap.add_argument("--notes", default=None, help="append this markdown file to docs/fuzz.md (e.g. what was "
                                                  "fixed after the run, and on which commit)")
    args = ap.parse_args(argv)
    notes = ""
    if args.notes:
        with open(args.notes, encoding="utf-8") as f:
            notes = f.read()
    if args.from_json:
        with open(args.from_json, encoding="utf-8") as f:
            saved = json.load(f)
        s = summarize(saved["results"])
        write_markdown(saved["results"], s, os.path.join(ROOT, "docs", "fuzz.md"), seed=saved["seed"],
                       workers=saved.get("workers", args.workers),
                       elapsed_s=saved.get("elapsed_s", args.elapsed or float("nan")),
                       commit=saved.get("commit", _commit()), notes=notes, load=saved.get("load"))
        print(json.dumps(s, indent=1, ensure_ascii=False))
        return 1 if s["failed_cases"] else 0
    if args.only:
        kind, i = args.only.split(":")
        r = run_case(kind, int(i), args.seed, args.keep)
        print(json.dumps(r, indent=1, ensure_ascii=False))
        return 1 if r["failures"] else 0
    t0 = time.monotonic()
    load = {"start": list(os.getloadavg())}
    results = run(args.cli, args.api, args.seed, args.workers, keep=args.keep)
    elapsed = time.monotonic() - t0
    load["end"] = list(os.getloadavg())
    s = summarize(results)
    print(json.dumps(s, indent=1, ensure_ascii=False))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"summary": s, "seed": args.seed, "workers": args.workers, "elapsed_s": elapsed,
                       "commit": _commit(), "load": load, "results": results}, f, indent=1, ensure_ascii=False)
    if args.write_docs:
        write_markdown(results, s, os.path.join(ROOT, "docs", "fuzz.md"), seed=args.seed, workers=args.workers,
                       elapsed_s=elapsed, commit=_commit(), notes=notes, load=load)
    return 1 if s["failed_cases"] else 0


if __name__ == "__main__":
    sys.exit(main())
