"""Named accuracy presets: what an accuracy setting buys and what it costs.

A preset is an engine plus its options.  The error and cost figures quoted
here are *measured* by ``studies/work_precision.py`` against a 50-digit mpmath
reference (docs/accuracy.md has the figure, the tables and the method); they
are documentation of the numerics, not constants of the model.

===============  ============================  ====================================  =======================
preset           engine / options              max impact-phase error (rad)          cost per impact
===============  ============================  ====================================  =======================
``"fast"``       heyoka, tol = 1e-8            2.3e-10 (Γ ≤ 6.5)                     ≈ default
``"default"``    heyoka, tol = 2.2e-16         1.7e-15 (Γ ≤ 6.5); 4.6e-15 at Γ = 8;  1× (~6 µs at Γ ≤ 4,
                                               9e-14 at Γ = 100                      ~90 µs at Γ = 100)
``"reference"``  kernel (closed form)          1.7e-15 (Γ ≤ 6.5); 8e-15 at Γ = 100   ~1.7× default
===============  ============================  ====================================  =======================

(Measured on a quiet 2-core machine, studies/work_precision.py, 15 Dec 2026.)

Why so little spread in cost: heyoka's time per impact is dominated by the
fixed price of one propagate call per flight, the event detection of each step
and the Python bookkeeping of the impact, not by the number of Taylor steps, so
a looser tolerance saves nothing; and a tighter one (tol < 2.2e-16, or
``high_accuracy=True``) buys nothing measurable.  A loose tolerance also
integrates the plate's sin/cos (state variables of the oscillator form) to that
tolerance, hence ``"fast"``'s 2.3e-10.  The closed-form engine evaluates the gap
once, in closed form, at the landing, so its error stays ~1e-14 up to Γ = 100;
choose ``"reference"`` when phases must be right to 1e-14 at Γ ≳ 64, or to
cross-check.

Errors are per impact on attracting orbits; on chaotic orbits any method's
error grows with the Lyapunov exponent (a property of the problem, not of the
method).
"""

from __future__ import annotations

import dataclasses

from dynsys._validate import ParameterError
from dynsys.engines.engine import DEFAULT_TOL, EngineOptions, simulate
from dynsys.model.records import RunResult

__all__ = ["AccuracyPreset", "PRESETS", "DEFAULT_ACCURACY", "accuracy_preset", "simulate_with_accuracy"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class AccuracyPreset:
    """An accuracy setting: which engine, with which options, and what it was measured to give.

    Attributes
    ----------
    name : str
    engine : {"heyoka", "kernel"}
    options : EngineOptions or None
        heyoka options (None for the kernel).
    phase_error : str
        Measured maximum impact-phase error (rad), as documented.
    cost : str
        Measured cost relative to ``"default"``.
    """

    name: str
    engine: str
    options: EngineOptions | None
    phase_error: str
    cost: str

    def __post_init__(self):
        if self.engine not in ("heyoka", "kernel", "closed-form"):
            raise ParameterError("engine", self.engine, "must be 'heyoka' or 'kernel'")
        if self.engine == "heyoka" and not isinstance(self.options, EngineOptions):
            raise ParameterError("options", self.options, "a heyoka preset needs EngineOptions")


FAST_TOL: float = 1e-8
"""heyoka tolerance of the ``"fast"`` preset."""

PRESETS: dict[str, AccuracyPreset] = {
    "fast": AccuracyPreset(
        name="fast", engine="heyoka", options=EngineOptions(tol=FAST_TOL),
        phase_error="2.3e-10 for Γ ≤ 6.5", cost="about the default's"),
    "default": AccuracyPreset(
        name="default", engine="heyoka", options=EngineOptions(tol=DEFAULT_TOL),
        phase_error="1.7e-15 for Γ ≤ 6.5; 4.6e-15 at Γ = 8; 9e-14 at Γ = 100",
        cost="1 (~6 µs per impact at Γ ≤ 4; ~90 µs at Γ = 100)"),
    "reference": AccuracyPreset(
        name="reference", engine="kernel", options=None,
        phase_error="1.7e-15 for Γ ≤ 6.5; 8e-15 at Γ = 100", cost="~1.7× default"),
}
"""The presets, by name (see the module docstring for the measured figures)."""

DEFAULT_ACCURACY: str = "default"
"""Name of the preset :func:`simulate_with_accuracy` uses by default."""


def accuracy_preset(name: str) -> AccuracyPreset:
    """The preset called ``name`` ("fast", "default" or "reference")."""
    if not isinstance(name, str) or name not in PRESETS:
        raise ParameterError("accuracy", name, f"must be one of {sorted(PRESETS)}")
    return PRESETS[name]


def simulate_with_accuracy(gamma: float, *, accuracy: str = DEFAULT_ACCURACY, **kwargs) -> RunResult:
    """:func:`dynsys.simulate` with the engine and options of a named preset.

    Parameters
    ----------
    gamma : float
        Γ > 1 (dimensionless).
    accuracy : {"fast", "default", "reference"}, default :data:`DEFAULT_ACCURACY`
    **kwargs
        Any other argument of :func:`dynsys.simulate` except ``engine`` and
        ``options`` (the preset sets them).

    Returns
    -------
    RunResult
        Phases in rad, velocities in g/ω.
    """
    for k in ("engine", "options"):
        if k in kwargs:
            raise ParameterError(k, kwargs[k], "is set by the accuracy preset; use simulate() to set it directly")
    p = accuracy_preset(accuracy)
    return simulate(gamma, engine=p.engine, options=p.options, **kwargs)
