"""One impact-map step with its derivative (the scalar form of the step).

The state just after an impact is its phase φ and, with restitution, the landing
velocity w⁻ it bounced from.  :func:`step` applies the impact law
(:class:`dynsys.step.impact.ImpactLaw`), then the flight
(:func:`dynsys.step.flight.land`), and returns the next impact.

Derivatives (implicit differentiation of the landing condition h(Δ; φ, w0) = 0,
Eq. (3)/(10); w0 = w⁺ = -r w⁻ is the departure's relative velocity, w⁻' the
next landing's, Δ the flight time)::

    a = dφ'/dφ   = (w0 + Δ (Γ sin φ - 1)) / w⁻'       (= Δ (1 - Γ sin φ)/(-w⁻') for w0 = 0)
    dw⁻'/dφ      = -Γ sin φ - (a - 1) + Γ sin φ' a
    dφ'/dw⁻      = r Δ / w⁻'
    dw⁻'/dw⁻     = -r (1 - (Γ sin φ' - 1) Δ / w⁻')

All four are 0 after a stick: the take-off phase tau_s does not depend on where
the ball stuck.  Units: phases rad, velocities g/ω.
"""

from __future__ import annotations

import dataclasses
import math

from dynsys.model.hybrid import TWO_PI, excess_acceleration, next_takeoff_split, reduce_phase
from dynsys.step.flight import land
from dynsys.step.impact import INELASTIC

__all__ = ["MapStep", "failed_step", "step", "step_raw", "derivatives"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class MapStep:
    """One application of the impact map (result of :func:`impact_map`).

    Attributes
    ----------
    ok : bool
        False if the landing solve or the engine run failed (see ``message``).
    phase : float
        Phase of the next impact, mod 2π, rad.
    cycles : int
        Whole plate cycles from the input impact to the next one: the next impact
        is at absolute phase ``2π·cycles + phase`` when the input impact is at
        its phase in [0, 2π).
    relative_velocity : float
        Landing relative velocity ``w⁻ = V⁻ - u`` of the next impact (<= 0), g/ω.
    flight_time : float
        Duration Δ of the flight that ends at the next impact, rad.
    stuck : bool
        True if the *input* collision sticks (the ball waits for the take-off
        instant tau_s, Eq. (1)); False if it is instantaneous.
    stick_time : float
        Time spent stuck after the input collision, rad (0 if instantaneous).
    departure_phase : float
        Phase of the departure (mod 2π), rad: the input phase, or tau_s.
    derivative : float
        dφ_{i+1}/dφ_i = Δ (1 - Γ sin φ_i)/(-w⁻) (0 after sticking); ±inf at a
        grazing landing (w⁻ = 0).
    velocity_derivative : float
        dw⁻_{i+1}/dφ_i, g/ω per rad (0 after sticking).
    derivative_w, velocity_derivative_w : float
        dφ_{i+1}/dw⁻_i (rad per g/ω) and dw⁻_{i+1}/dw⁻_i: zero for the completely
        inelastic impact (it forgets w⁻); nonzero with restitution r > 0.
    message : str
    """

    ok: bool
    phase: float
    cycles: int
    relative_velocity: float
    flight_time: float
    stuck: bool
    stick_time: float
    departure_phase: float
    derivative: float
    velocity_derivative: float
    derivative_w: float = 0.0
    velocity_derivative_w: float = 0.0
    message: str = ""

    @property
    def jacobian(self):
        """2x2 Jacobian of (φ, w⁻) -> (φ', w⁻') (rows: φ', w⁻'; columns: φ, w⁻).

        For the completely inelastic impact the pre-impact velocity is destroyed,
        so the second column is zero and the multipliers are {0, derivative}.
        """
        import numpy as np

        return np.array([[self.derivative, self.derivative_w], [self.velocity_derivative, self.velocity_derivative_w]])


def failed_step(message: str, *, stuck: bool = False, stick_time: float = math.nan,
                departure_phase: float = math.nan) -> MapStep:
    """A :class:`MapStep` with ``ok=False`` and NaN numbers (one place for the failure shape)."""
    nan = math.nan
    return MapStep(ok=False, phase=nan, cycles=0, relative_velocity=nan, flight_time=nan, stuck=stuck,
                   stick_time=stick_time, departure_phase=departure_phase, derivative=nan,
                   velocity_derivative=nan, message=message)



def derivatives(gamma: float, dep: float, delta: float, w: float, w0: float = 0.0, r: float = 0.0):
    """(dφ'/dφ, dw⁻'/dφ, dφ'/dw⁻, dw⁻'/dw⁻) of a flight from ``dep`` (w0 = w⁺) landing with ``w`` after ``delta``."""
    excess = excess_acceleration(dep, gamma)  # Γ sin φ - 1
    if w == 0.0:
        a = -math.copysign(math.inf, excess) if delta > 0 else math.nan
        return a, math.nan, (math.nan if r else 0.0), (math.nan if r else 0.0)
    a = (w0 + delta * excess) / w
    # w⁻(φ) = w0 + Γ cos φ - Δ - Γ cos(φ + Δ) with Δ = Δ(φ), dΔ/dφ = a - 1
    land_ph = dep + delta
    b = -gamma * math.sin(dep) - (a - 1.0) + gamma * math.sin(land_ph) * a
    if r == 0.0:
        return a, b, 0.0, 0.0
    return a, b, r * delta / w, -r * (1.0 - excess_acceleration(land_ph, gamma) * delta / w)


def step_raw(phase: float, gamma: float, tau_s: float, law=INELASTIC, w_minus: float = -1.0):
    """The step without its derivative, as a tuple (the hot loop of probes and itineraries).

    Returns
    -------
    tuple
        ``(ok, phase', cycles, w⁻', flight_time, stuck, stick_time, departure_phase, w0, message)``;
        ``phase`` must be reduced to [0, 2π).
    """
    w0 = law.rebound(w_minus) if law.restitution else 0.0
    k0 = 0
    if w0 > 0.0:
        dep, stuck, stick = phase, False, 0.0
    elif law.departs(phase, gamma, tau_s):
        dep, stuck, stick = phase, False, 0.0
        w0 = 0.0
    else:
        k0, dep = next_takeoff_split(phase, gamma, tau_s)
        stuck = True
        stick = (k0 * TWO_PI - phase) + dep
        w0 = 0.0
    ok, s, w, grazing, msg = land(gamma, dep, 0.0, w0, tau_s)
    if not ok:
        return False, math.nan, 0, math.nan, math.nan, stuck, stick, dep, w0, msg
    k1, nxt = reduce_phase(dep + s)
    return True, nxt, k0 + k1, w, s, stuck, stick, dep, w0, ("grazing landing" if grazing else "")


def step(phase: float, gamma: float, tau_s: float, law=INELASTIC, w_minus: float = -1.0) -> MapStep:
    """One impact-map step from an impact at ``phase`` (reduced, rad) with landing velocity ``w_minus`` (g/ω)."""
    ok, nxt, cyc, w, s, stuck, stick, dep, w0, msg = step_raw(phase, gamma, tau_s, law, w_minus)
    if not ok:
        return failed_step(msg, stuck=stuck, stick_time=stick, departure_phase=dep)
    if stuck:
        a = b = aw = bw = 0.0
    else:
        a, b, aw, bw = derivatives(gamma, dep, s, w, w0, law.restitution)
    return MapStep(ok=True, phase=nxt, cycles=cyc, relative_velocity=w, flight_time=s, stuck=stuck,
                   stick_time=stick, departure_phase=dep, derivative=a, velocity_derivative=b,
                   derivative_w=aw, velocity_derivative_w=bw, message=msg)
