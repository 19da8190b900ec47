"""The paper's Cases I-IV, decided from a computed periodic orbit.

Definitions (Miao, Sui & Wei, PRE 63, 031304; motion period T_p in plate
periods T, collisions per period, and which collisions stick):

=======  ======  ===========================  ==========
case     T_p     collisions per period        pattern
=======  ======  ===========================  ==========
I        T       one, sticking                ``S``
II       2T      two, one instantaneous       ``IS``
III      2T      one, sticking                ``S``
IV       4T      two, one instantaneous       ``IS``
=======  ======  ===========================  ==========

Patterns are one letter per collision (``S`` sticks, ``I`` instantaneous),
rotated so that a sticking collision comes last (:class:`dynsys.orbits.returnmap.PeriodicOrbit`).
A computed orbit carries its classification: ``orbit.classification`` (computed
once by :func:`classify`) and ``orbit.case``.
Every other orbit, and every non-converged result, is ``"other"`` with its
signature.  The classifier never looks at Γ: only at the orbit.  (The paper
assigns cases by Γ ranges; ``docs/orbits.md`` lists where the dynamics differ.)

The cases are orbits of the paper's completely inelastic ball (r = 0); drag
changes the flight, not the definitions, so a drag orbit is classified the same
way.  An orbit with restitution r > 0 is ``"other"``: its reason names the case
its pattern would be if every chatter (``C``, hops that accumulate and end at
rest) counted as a sticking collision, when there is one.
"""

from __future__ import annotations

import dataclasses

from dynsys._validate import ParameterError

__all__ = ["CASES", "CASE_DEFINITIONS", "Classification", "classify"]

CASE_DEFINITIONS: dict[str, tuple[int, str]] = {
    "I": (1, "S"),
    "II": (2, "IS"),
    "III": (2, "S"),
    "IV": (4, "IS"),
}
"""Case -> (motion period in plate cycles, collision pattern)."""

CASES: tuple[str, ...] = ("I", "II", "III", "IV", "other")
"""All values of :attr:`Classification.case`."""

_DESCRIPTIONS = {
    "I": "period T, one sticking collision",
    "II": "period 2T, two collisions, one instantaneous",
    "III": "period 2T, one sticking collision",
    "IV": "period 4T, two collisions, one instantaneous",
}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Classification:
    """Result of :func:`classify`.

    Attributes
    ----------
    case : str
        "I", "II", "III", "IV" or "other".
    signature : str
        The orbit's signature ``"<period>T:<pattern>"`` (e.g. ``"2T:IS"``), or
        ``"not-converged"``.
    reason : str
        Why this case: the matching definition, or why none matches.
    """

    case: str
    signature: str
    reason: str

    def __post_init__(self):
        if self.case not in CASES:
            raise ParameterError("case", self.case, f"must be one of {list(CASES)}")

    def to_dict(self) -> dict:
        """``{"case", "signature", "reason"}`` (JSON-ready)."""
        return {"case": self.case, "signature": self.signature, "reason": self.reason}


def classify(orbit) -> Classification:
    """Classify a :class:`dynsys.orbits.returnmap.PeriodicOrbit` (any effects) as Case I-IV or "other".

    Parameters
    ----------
    orbit : PeriodicOrbit
        A result of :func:`dynsys.orbits.returnmap.find_orbit` (or ``solve_orbit``).

    Returns
    -------
    Classification
    """
    # duck-typed (no import of dynsys.orbits.returnmap: the orbit record imports this module)
    if not all(hasattr(orbit, k) for k in ("signature", "converged", "period", "pattern", "effects", "multipliers")):
        raise ParameterError("orbit", f"<{type(orbit).__name__}>", "must be a dynsys.PeriodicOrbit")
    sig = orbit.signature
    if not orbit.converged or orbit.period is None:
        return Classification(case="other", signature=sig,
                              reason=f"no periodic orbit: {orbit.message or orbit.status}")
    # an orbit from solve_orbit may be unstable: still classified (the case is a
    # property of the orbit), but the reason says it is not an attractor
    note = "" if orbit.stable or len(orbit.multipliers) == 0 else (
        f" (unstable: |λ| = {orbit.spectral_radius:.6g}, not an attractor)")
    r = orbit.effects.restitution
    if r > 0.0:
        as_sticking = orbit.pattern.replace("C", "S")
        analogue = [c for c, (p, pat) in CASE_DEFINITIONS.items() if orbit.period == p and as_sticking == pat]
        like = (f"; with each chatter counted as a sticking collision its pattern is Case {analogue[0]}'s"
                if analogue and "C" in orbit.pattern else "")
        return Classification(case="other", signature=sig,
                              reason=f"Cases I-IV are orbits of the completely inelastic ball (r = 0); this orbit "
                                     f"has restitution r = {r:g}{like}{note}")
    for case, (period, pattern) in CASE_DEFINITIONS.items():
        if orbit.period == period and orbit.pattern == pattern:
            return Classification(case=case, signature=sig, reason=f"Case {case}: {_DESCRIPTIONS[case]}{note}")
    n_stick = orbit.pattern.count("S")
    return Classification(
        case="other",
        signature=sig,
        reason=(f"period {orbit.period}T with {len(orbit.pattern)} collision(s) per period, "
                f"{n_stick} sticking: none of Cases I-IV{note}"),
    )
