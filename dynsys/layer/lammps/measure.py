"""What a LAMMPS run of the layer measures, from its sampled series (SI units).

* **Energy** E = translational + rotational kinetic energy + N m g z_cm + the elastic energy
  of the plate contacts (J; that of the grain–grain contacts is not included: LAMMPS tallies
  none for granular pairs, lammps/lammps#3928; it is bounded in ``docs/layer-3d.md``).
* **Energy balance per period** (:func:`energy_balance`), every term measured on its own:
  the plate's work W = ∫ F_z u dt (F_z the z-force of the plate on the grains from ``fix
  wall/gran``'s ``contacts`` array, u the plate's own velocity Aω sin ωt', summed every step);
  the grains' dissipation D_grains = −∫ (P_nc − P_wall) dt (P_nc the power of every
  non-gravitational force and torque on the grains, P_wall that of the plate's forces and
  torques: the rest is the grain–grain contacts'); the plate's dissipation D_plate =
  ∫ F_d²/η dt − ∫ P_t dt (the normal damping from LAMMPS' damping law, F_d = F_z − F_el(δ),
  with δ from the contact point, and the tangential wall force's power on translation and
  spin: friction on spin included); ΔE from the state at the period's ends.  The residual
  W − D_grains − D_plate − ΔE is then a test of the plate's velocity, the wall force, the
  damping law and of nothing left out (it is of order one for a plate phase off by 0.1 rad:
  ``tests/test_layer_lammps.py``), not an identity.
* **Plate collisions of the layer** (:func:`plate_collisions`): episodes in which some
  grain touches the plate, their onset (to a sample window; refined to the exact contact
  instant for one sphere, whose flight between samples is an exact parabola), their end, the
  momentum the plate gives (∫ F_z dt) and the centre of mass' velocity relative to the plate
  before the onset.
* **Centre-of-mass period** (:func:`com_period`): the smallest p <= :data:`MAX_PERIOD`
  periods for which the stroboscopic centre-of-mass height repeats to
  :data:`PERIOD_TOL` of its excursion; the spectral f/2 order parameter
  (:func:`dynsys.layer.observables.subharmonic`) in :func:`summary`.
* **Granular temperature** per grain: about the local mean velocity (``LammpsRun.temp``,
  :mod:`dynsys.layer.observables`), the global-COM form ``temp_com`` beside it; their time
  averages and height profiles.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from dynsys.layer.lammps.runner import LammpsRun

__all__ = ["energy", "energy_balance", "EnergyBalance", "plate_impulse", "plate_collisions", "PlateCollisions", "com_period",
           "summary", "MAX_PERIOD", "PERIOD_TOL", "CONTACT_FORCE_TOL"]

MAX_PERIOD: int = 8
"""Longest centre-of-mass period looked for, plate periods."""
PERIOD_TOL: float = 0.05
"""Repeat tolerance of the stroboscopic centre-of-mass height, relative to its excursion over the run."""
CONTACT_FORCE_TOL: float = 0.0
"""A sample window counts as a plate contact when its mean number of grains touching exceeds this."""


def energy(run: LammpsRun) -> np.ndarray:
    """Mechanical energy of the grains at each sample, J (kinetic + rotational + M g z_cm + the plate
    contacts' elastic energy; M the total mass, from the grains' own masses)."""
    M = run.total_mass_kg
    return run.ke + run.rke + M * run.drive.g * run.com_z + run.u_wall


@dataclasses.dataclass(frozen=True)
class EnergyBalance:
    """Per measured period (arrays, J): the plate's work ``work_in``, the dissipation between grains
    ``dissipated_grains`` and at the plate ``dissipated_plate`` (its friction part, rotation
    included, ``dissipated_plate_friction``), the energy change ``delta_e``, and ``residual`` =
    W − D_grains − D_plate − ΔE; ``relative`` = |residual| / the mean plate work per period."""

    work_in: np.ndarray
    dissipated_grains: np.ndarray
    dissipated_plate: np.ndarray
    dissipated_plate_friction: np.ndarray
    delta_e: np.ndarray
    residual: np.ndarray

    @property
    def dissipated(self) -> np.ndarray:
        """D_grains + D_plate per period, J."""
        return self.dissipated_grains + self.dissipated_plate

    @property
    def relative(self) -> np.ndarray:
        scale = float(np.mean(np.abs(self.work_in))) if self.work_in.size else 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.abs(self.residual) / scale


def _cycle_index(run: LammpsRun):
    spc = run.samples_per_cycle
    n_cyc = (run.time.size - 1) // spc
    return spc, n_cyc


def period_integral(run: LammpsRun, window: np.ndarray, now: np.ndarray, a: int, b: int) -> float:
    """∫ of a per-step quantity from sample a to sample b (whole windows), J or N s: the windows sum
    P(t_{n+1}) dt over the steps; velocity Verlet's own quadrature is the trapezoid, which differs
    by dt/2 (P(end) − P(start)): corrected with the instantaneous values."""
    w = run.dt * (run.steps_per_cycle // run.samples_per_cycle)  # seconds per window
    return float(np.sum(window[a:b]) * w) - 0.5 * run.dt * (now[b] - now[a])


def energy_balance(run: LammpsRun, *, measured_only: bool = True) -> EnergyBalance:
    """The energy balance of every plate period (see the module docstring)."""
    spc, n_cyc = _cycle_index(run)
    E = energy(run)
    first = run.transient if measured_only else 0
    W, Dg, Dp, Df, dE = [], [], [], [], []
    for k in range(first, n_cyc):
        a, b = k * spc, (k + 1) * spc

        def integral(win, now):
            return period_integral(run, win, now, a, b)

        wk = integral(run.p_in, run.p_in_now)
        nc = integral(run.p_nc, run.p_nc_now)
        pw = integral(run.p_wall, run.p_wall_now)
        dn = integral(run.p_dn, run.p_dn_now)
        tw = integral(run.p_tw, run.p_tw_now)
        W.append(wk)
        Dg.append(pw - nc)
        Dp.append(dn - tw)
        Df.append(-tw)
        dE.append(float(E[b] - E[a]))
    W, Dg, Dp, Df, dE = (np.array(x) for x in (W, Dg, Dp, Df, dE))
    return EnergyBalance(work_in=W, dissipated_grains=Dg, dissipated_plate=Dp, dissipated_plate_friction=Df,
                         delta_e=dE, residual=W - Dg - Dp - dE)


@dataclasses.dataclass(frozen=True)
class PlateCollisions:
    """The layer's plate collisions (arrays, one entry per collision).

    ``onset``, ``end``: s since the drive began; ``phase``: plate phase τ = ωt − π/2 of the
    onset, mod 2π (dynsys' convention, plate A sin τ); ``impulse``: ∫ F_z dt over the
    episode per grain, N s; ``v_rel``, ``v_rel_after``: centre-of-mass velocity minus plate
    velocity just before the onset and just after the end, m/s; ``flight``: s of free flight
    before the onset (NaN for the first).
    """

    onset: np.ndarray
    end: np.ndarray
    phase: np.ndarray
    impulse: np.ndarray
    v_rel: np.ndarray
    flight: np.ndarray
    v_rel_after: np.ndarray


def _plate(run: LammpsRun, t):
    A, w = run.drive.amplitude_m, run.drive.omega
    return A * (1.0 - np.cos(w * t)), A * w * np.sin(w * t)


def _refine(run: LammpsRun, i: int, forward: bool) -> float:
    """One sphere: the exact instant between samples i and i±1 where the free parabola through
    sample i meets the plate (Brent, bounded)."""
    R, g = run.spec.radius_m, run.drive.g
    t0, z0, v0 = run.time[i], run.com_z[i], run.com_vz[i]
    t1 = run.time[i + 1] if forward else run.time[i - 1]

    def gap(t):
        s = t - t0
        return z0 + v0 * s - 0.5 * g * s * s - R - _plate(run, t)[0]

    lo, hi = (t0, t1) if forward else (t1, t0)
    if gap(lo) * gap(hi) > 0:
        return t1
    from scipy.optimize import brentq

    return float(brentq(gap, lo, hi, xtol=1e-16, rtol=4 * np.finfo(float).eps, maxiter=200))


def plate_impulse(run: LammpsRun) -> np.ndarray:
    """∫ F_z dt of the plate over every period (trapezoid, as velocity Verlet integrates), N s."""
    spc, n_cyc = _cycle_index(run)
    w = run.dt * (run.steps_per_cycle // spc)
    h = 0.5 * run.dt
    return np.array([float(np.sum(run.f_wall_mean[k * spc:(k + 1) * spc]) * w)
                     - h * (run.wall_force[(k + 1) * spc] - run.wall_force[k * spc]) for k in range(n_cyc)])


def plate_collisions(run: LammpsRun) -> PlateCollisions:
    """Contact episodes of the layer with the plate (see :class:`PlateCollisions`)."""
    c = run.contacts_mean > CONTACT_FORCE_TOL  # window j spans samples j .. j+1
    w = run.dt * (run.steps_per_cycle // run.samples_per_cycle)
    N = run.spec.n_grains
    on = np.flatnonzero(c & ~np.r_[True, c[:-1]])  # a free window before (the settled start is no collision)
    onset, end, imp, vrel, vafter = [], [], [], [], []
    for j in on:
        k = j
        while k + 1 < c.size and c[k + 1]:  # bounded by the run
            k += 1
        if k + 1 >= c.size:
            break  # the run ended in contact
        if N == 1:
            t_on = _refine(run, j, True) if run.wall_contacts[j] == 0 else run.time[j]
            t_off = _refine(run, k + 1, False) if run.wall_contacts[k + 1] == 0 else run.time[k + 1]
        else:
            t_on, t_off = run.time[j], run.time[k + 1]
        s = t_on - run.time[j]
        v_cm = run.com_vz[j] - run.drive.g * s
        vrel.append(v_cm - _plate(run, t_on)[1])
        v_end = run.com_vz[k + 1] + run.drive.g * (run.time[k + 1] - t_off)
        vafter.append(v_end - _plate(run, t_off)[1])
        onset.append(t_on)
        end.append(t_off)
        imp.append(float(np.sum(run.f_wall_mean[j:k + 1]) * w) / N)
    onset, end = np.array(onset), np.array(end)
    flight = np.r_[np.nan, onset[1:] - end[:-1]] if onset.size else np.zeros(0)
    phase = np.mod(run.drive.omega * onset - 0.5 * math.pi, 2.0 * math.pi)
    return PlateCollisions(onset=onset, end=end, phase=phase, impulse=np.array(imp), v_rel=np.array(vrel),
                           flight=flight, v_rel_after=np.array(vafter))


def com_period(run: LammpsRun) -> tuple[int, float]:
    """(p, residual): smallest period p <= :data:`MAX_PERIOD` (plate periods) of the stroboscopic
    centre-of-mass height over the measured periods, and its repeat residual relative to the
    excursion; p = 0 when none repeats to :data:`PERIOD_TOL` (or too few periods were measured)."""
    spc, n_cyc = _cycle_index(run)
    strobe = run.com_z[run.transient * spc:n_cyc * spc + 1:spc]
    meas = run.com_z[run.transient * spc:]
    scale = float(np.ptp(meas)) if meas.size else 0.0
    best = (0, math.inf)
    for p in range(1, MAX_PERIOD + 1):
        if strobe.size < 2 * p + 1 or scale == 0.0:
            break
        r = float(np.max(np.abs(strobe[p:] - strobe[:-p]))) / scale
        if r < best[1]:
            best = (p, r) if r <= PERIOD_TOL else (0, r) if best[0] == 0 else best
        if r <= PERIOD_TOL:
            return p, r
    return 0, best[1]


def per_period(run: LammpsRun) -> dict:
    """Per measured period (SI, per grain): ``work_J`` (the plate's work), ``dissipated_grains_J``,
    ``dissipated_plate_J``, ``residual_rel`` (the balance's residual over the mean work),
    ``temperature_J`` (local) and ``temperature_com_J`` (global form), their means over the
    period's samples, and ``strobe_z_m`` (the centre of mass at the period's start, plate phase −π/2)."""
    N = run.spec.n_grains
    spc, n_cyc = _cycle_index(run)
    bal = energy_balance(run)
    ks = range(run.transient, run.transient + bal.work_in.size)
    tl = [float(np.mean(run.temp[k * spc:(k + 1) * spc])) / N for k in ks]
    tc = [float(np.mean(run.temp_com[k * spc:(k + 1) * spc])) / N for k in ks]
    return {"work_J": (bal.work_in / N).tolist(), "dissipated_grains_J": (bal.dissipated_grains / N).tolist(),
            "dissipated_plate_J": (bal.dissipated_plate / N).tolist(),
            "dissipated_plate_friction_J": (bal.dissipated_plate_friction / N).tolist(),
            "residual_rel": (bal.residual / (np.mean(np.abs(bal.work_in)) or 1.0)).tolist(),
            "temperature_J": tl, "temperature_com_J": tc,
            "strobe_z_m": [float(run.com_z[k * spc]) for k in ks]}


def summary(run: LammpsRun) -> dict:
    """The run's measurements per grain over the measured periods (SI), as a JSON-ready dict.

    ``power_W``: plate work per grain per second; ``dissipated_grains_W``, ``dissipated_plate_W``
    (each measured on its own, :func:`energy_balance`); ``temperature_J``: time average of the
    local temperature per grain (about the local mean velocity, :mod:`dynsys.layer.observables`:
    the layer's E₀), ``temperature_z_J`` its vertical part, ``temperature_com_J`` the global-COM
    form; ``balance_max_rel``: the worst period's |W − D_grains − D_plate − ΔE|/W;
    ``com_period``: see :func:`com_period`; ``f2``: the subharmonic order parameter of the
    centre-of-mass height with its noise floor (:func:`dynsys.layer.observables.subharmonic`);
    ``stationarity`` of the per-period work, temperature and stroboscopic height
    (:func:`dynsys.layer.observables.stationarity`); ``kurtosis_z``, ``kurtosis_h`` of the velocity
    distributions; ``collisions_per_period``; ``flight_fraction``: time with no grain on the plate;
    standard errors over the measured periods (``*_sem``, from block means).
    """
    from dynsys.layer import observables as ob

    N = run.spec.n_grains
    T = run.drive.period_s
    bal = energy_balance(run)
    spc = run.samples_per_cycle
    m = run.measured
    n_cyc = bal.work_in.size
    pp = per_period(run) if n_cyc else {}
    sem = lambda x: ob.block_sem(x, 5) if len(x) >= 10 else (  # noqa: E731
        float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else math.nan)
    col = plate_collisions(run)
    t_meas = run.transient * T
    per = com_period(run)
    win_m = run.window_time > t_meas + 0.5 * run.dt
    meas_z = run.com_z[m][:-1] if m.any() else np.zeros(0)
    f2 = ob.subharmonic(meas_z, spc)
    stat = ob.stationarity({"work": pp.get("work_J", []), "temperature": pp.get("temperature_J", []),
                            "strobe_z": pp.get("strobe_z_m", [])}, period=2 if f2.state == "f/2" else 1) \
        if n_cyc else ob.Stationarity(False, {}, {}, 0, "no measured period")
    kz, kh = run.snapshots.kurtosis() if run.snapshots is not None else (math.nan, math.nan)
    work = np.asarray(pp.get("work_J", []))
    return {
        "power_W": float(np.mean(work)) / T if n_cyc else math.nan,
        "power_W_sem": sem(work / T) if n_cyc else math.nan,
        "dissipated_grains_W": float(np.mean(bal.dissipated_grains)) / (N * T) if n_cyc else math.nan,
        "dissipated_plate_W": float(np.mean(bal.dissipated_plate)) / (N * T) if n_cyc else math.nan,
        "dissipated_plate_friction_W": float(np.mean(bal.dissipated_plate_friction)) / (N * T) if n_cyc else math.nan,
        "temperature_J": float(np.mean(run.temp[m])) / N if m.any() else math.nan,
        "temperature_J_sem": sem(pp.get("temperature_J", [])) if n_cyc else math.nan,
        "temperature_z_J": float(np.mean(run.temp_z[m])) / N if m.any() else math.nan,
        "temperature_com_J": float(np.mean(run.temp_com[m])) / N if m.any() else math.nan,
        "balance_max_rel": float(np.max(bal.relative)) if n_cyc else math.nan,
        "com_period": per[0],
        "com_period_residual": per[1],
        "f2": f2.to_dict(),
        "stationarity": stat.to_dict(),
        "kurtosis_z": kz, "kurtosis_h": kh,
        "collisions_per_period": float(np.count_nonzero(col.onset >= t_meas)) / max(1, run.cycles),
        "collision_phases": col.phase[col.onset >= t_meas].tolist(),
        "flight_fraction": float(np.mean(run.contacts_mean[win_m] <= CONTACT_FORCE_TOL)) if win_m.any() else math.nan,
        "cycles_measured": n_cyc,
    }
