"""A LAMMPS run as the engine-neutral :class:`dynsys.layer.records.LayerResult` (``engine="lammps"``).

:func:`to_layer_result` converts a :class:`~dynsys.layer.lammps.runner.LammpsRun` (SI) into the
record the column fills (dimensionless, per unit grain mass); :func:`simulate` runs and converts
in one call, with the column's argument names where they mean the same thing.

What differs from the column, and how it is filled (also in the record's ``config["lammps_notes"]``):

* the recording starts at plate phase 0, three quarters of a period before the transient ends
  (LAMMPS' wall starts at its lowest point, phase −π/2; the record's cycles run from phase 0);
* heights are above the plate's mean position (LAMMPS' wall is at A(1 − cos ωt'), mean A);
* ``plate_impulse`` (the impulsive part of the plate's momentum) is NaN: soft contacts make no
  impulses, all of ``plate_momentum`` is contact force;
* ``n_collisions`` and ``n_plate_impacts`` are None (soft contacts are not counted as
  events); ``collision_impacts`` holds the largest number of grains touching the plate during
  the collision (sample-window mean);
* a plate collision is a run of sample windows in which some grain touches the plate
  (``config["collision_gap"]`` is one window), its phase the force-weighted circular mean phase;
* ``temperature`` is the local form of :mod:`dynsys.layer.observables` (all three components,
  from the dump of every grain at every sample), ``temperature_com`` the global form;
* ``temperature_profile`` / ``height_profile`` / ``density_profile`` / ``packing_profile``: the
  slab profiles of the snapshots (slabs of :data:`~dynsys.layer.lammps.script.PROFILE_BIN_D`
  diameters above the plate; the packing is the volume fraction), regrouped into
  :data:`RANK_BINS` equal groups of grains ordered by height; ``velocity_hist`` and
  ``velocity_moments``: the vertical velocity about the local mean;
* the dissipations are measured on their own (:func:`dynsys.layer.lammps.measure.energy_balance`):
  ``dissipation_plate`` from the damping law and the tangential wall power (friction on
  spin included), ``dissipation_grains`` from the grain–grain contacts' power;
* ``mean_gap``, ``gap_cv``: not defined for the 3-D layer (NaN).
"""

from __future__ import annotations

import math

import numpy as np

from dynsys._validate import ParameterError
from dynsys.config.params import Drive, Grains
from dynsys.layer.lammps import measure
from dynsys.layer.lammps.runner import LammpsRun, run_layer
from dynsys.layer.lammps.spec import LayerSpec
from dynsys.layer.records import LayerResult
from dynsys.model.records import Status

__all__ = ["to_layer_result", "simulate", "RANK_BINS", "PHASE_BINS"]

RANK_BINS: int = 10
"""Rank bins of the record's temperature and height profiles."""
PHASE_BINS: int = 20
"""Phase bins of the record's ``temperature_phase``."""

_TWO_PI = 2.0 * math.pi


def _rank_profile(run: LammpsRun, R: int, Lsc: float, E: float):
    """The snapshots' slab profiles regrouped into R equal-count rank bins: (local temperature per
    grain, mean height, grains per unit height, volume fraction), dimensionless."""
    p = run.profile
    nan = np.full(R, np.nan)
    if not p:
        return nan, nan, nan, nan
    c, h = np.asarray(p["count"]), np.asarray(p["height_m"])
    t = np.nan_to_num(np.asarray(p["temperature_J"]))
    phi = np.asarray(p["volume_fraction"])
    slab = float(h[1] - h[0]) if h.size > 1 else 1.0
    total = float(c.sum())
    edges = np.linspace(0.0, total, R + 1)
    cum = np.r_[0.0, np.cumsum(c)]
    tp, hp, dp, pp = np.zeros(R), np.zeros(R), np.zeros(R), np.zeros(R)
    for r in range(R):  # the part of every slab that falls in rank bin r
        lo, hi = edges[r], edges[r + 1]
        w = np.clip(np.minimum(cum[1:], hi) - np.maximum(cum[:-1], lo), 0.0, None)
        sw = w.sum()
        frac = np.where(c > 0, w / np.where(c > 0, c, 1.0), 0.0)  # the share of each slab in the bin
        span = float(np.sum(frac)) * slab
        tp[r] = float(np.dot(w, t)) / sw if sw > 0 else np.nan
        hp[r] = float(np.dot(w, h)) / sw if sw > 0 else np.nan
        dp[r] = sw / span if span > 0 else np.nan
        pp[r] = float(np.dot(frac, phi)) * slab / span if span > 0 else np.nan
    return tp / E, hp / Lsc, dp * Lsc, pp


def to_layer_result(run: LammpsRun) -> LayerResult:
    """The run as a :class:`~dynsys.layer.records.LayerResult` (module docstring)."""
    if not isinstance(run, LammpsRun):
        raise ParameterError("run", run, "must be a dynsys.layer.lammps.LammpsRun")
    spc = run.samples_per_cycle
    if spc % 4:
        raise ParameterError("samples_per_cycle", spc, "must be a multiple of 4 for the layer record "
                             "(its cycles start at plate phase 0, a quarter period after LAMMPS' wall phase)")
    if run.transient < 1 and run.ok:
        raise ParameterError("transient", run.transient, "must be >= 1 for the layer record (its recording "
                             "starts three quarters of a period before the transient ends)")
    dr, sp = run.drive, run.spec
    N = sp.n_grains
    m = run.total_mass_kg / N if math.isfinite(run.total_mass_kg) else sp.mass_kg  # the grains' mean mass
    U, Lsc, w = dr.velocity_scale_m_s, dr.length_scale_m, dr.omega
    E = m * U * U  # J per (g/ω)² per grain
    notes = __doc__.split("What differs from the column, and how it is filled")[1].strip()
    config = {"gamma": dr.gamma, "n_grains": N, "e": sp.restitution, "restitution": sp.wall_restitution,
              "contact_time": w * sp.contact_time(), "diameter": sp.diameter_m / Lsc,
              "transient_cycles": run.transient, "cycles": run.cycles, "samples_per_cycle": spc,
              "collision_gap": w * run.dt * (run.steps_per_cycle // spc), "spec": sp.to_dict(),
              "ranks": run.ranks, "launcher": run.launcher, "dt_s": run.dt, "steps_per_cycle": run.steps_per_cycle,
              "settled": run.settled, "lammps_version": run.lammps_version, "lammps_notes": notes}
    grains = Grains(e=sp.restitution, lam=sp.diameter_m, m=m)
    bound = "seconds" if run.status == Status.TIME_LIMIT else ""
    base = dict(engine="lammps", config=config, drive=dr, grains=grains, status=run.status, message=run.message,
                bound_reached=bound, elapsed_s=run.elapsed_s)
    n_cyc_avail = (run.time.size - 1) // spc
    i0 = run.transient * spc - 3 * spc // 4
    C = min(run.cycles, (run.time.size - 1 - i0) // spc) if run.time.size else 0
    if C <= 0 or i0 < 0 or n_cyc_avail <= 0:
        return LayerResult(**base, cycles=0.0)
    sl = slice(i0, i0 + C * spc)
    A = dr.amplitude_m
    t0 = run.time[i0]
    # per-cycle sums on windows aligned to phase 0 (trapezoid end corrections as measure.energy_balance)
    win = run.dt * (run.steps_per_cycle // spc)
    h = 0.5 * run.dt

    def csum(win_arr, now_arr, k):
        a, b = i0 + k * spc, i0 + (k + 1) * spc
        return float(np.sum(win_arr[a:b]) * win) - h * (now_arr[b] - now_arr[a])

    work, nc, pw, dn, tw, mom = (np.array([csum(x, y, k) for k in range(C)]) for x, y in
                                 ((run.p_in, run.p_in_now), (run.p_nc, run.p_nc_now), (run.p_wall, run.p_wall_now),
                                  (run.p_dn, run.p_dn_now), (run.p_tw, run.p_tw_now),
                                  (run.f_wall_mean, run.wall_force)))
    diss_grains = pw - nc
    diss_plate = dn - tw
    strobe = np.arange(C) * spc + i0
    # plate collisions inside the recording
    col = measure.plate_collisions(run)
    inside = (col.onset >= t0) & (col.onset < t0 + C * dr.period_s)
    phases, works, peaks = [], [], []
    for on, off in zip(col.onset[inside], col.end[inside]):
        j = (run.window_time > on) & (run.window_time <= off + 1e-12 * dr.period_s)
        f = run.f_wall_mean[j]
        ph = w * (run.window_time[j] - 0.5 * win) - 0.5 * math.pi
        z = np.sum(np.clip(f, 0.0, None) * np.exp(1j * ph))
        phases.append(float(np.mod(np.angle(z), _TWO_PI)) if abs(z) > 0 else float(np.mod(w * on - math.pi / 2,
                                                                                              _TWO_PI)))
        works.append(float(np.sum(run.p_in[j]) * win))
        peaks.append(int(round(float(np.max(run.contacts_mean[j])))) if j.any() else 0)
    tau = w * (run.time[sl] - t0)
    phase_bins = np.floor(np.mod(tau, _TWO_PI) / (_TWO_PI / PHASE_BINS)).astype(int)
    temp = run.temp[sl] / (N * E)
    temp_com = run.temp_com[sl] / (N * E)
    tphase = np.array([float(np.mean(temp[phase_bins == b])) if np.any(phase_bins == b) else np.nan
                       for b in range(PHASE_BINS)])
    tprof, hprof, dprof, pprof = _rank_profile(run, RANK_BINS, Lsc, E)
    snaps = run.snapshots
    return LayerResult(
        **base, cycles=float(C), n_collisions=None, n_plate_impacts=None,
        sample_time=tau, com_height=(run.com_z[sl] - A) / Lsc, com_velocity=run.com_vz[sl] / U,
        temperature=temp, temperature_com=temp_com, kinetic=run.ke[sl] / (N * E),
        plate_momentum=mom / (N * m * U), plate_impulse=np.full(C, np.nan), plate_work=work / (N * E),
        dissipation_grains=diss_grains / (N * E), dissipation_plate=diss_plate / (N * E),
        strobe_height=(run.com_z[strobe] - A) / Lsc, strobe_velocity=run.com_vz[strobe] / U,
        collision_start=w * (col.onset[inside] - t0), collision_end=w * (col.end[inside] - t0),
        collision_phase=np.array(phases), collision_momentum=col.impulse[inside] / (m * U),
        collision_work=np.array(works) / (N * E), collision_impacts=np.array(peaks, dtype=np.int64),
        collision_v_before=(col.v_rel[inside] + (np.array([A * w * math.sin(w * t) for t in col.onset[inside]])
                                                  if inside.any() else 0.0)) / U,
        temperature_phase=tphase, temperature_profile=tprof, height_profile=hprof, density_profile=dprof,
        packing_profile=pprof, velocity_hist=np.zeros(0) if snaps is None else snaps.hist_z,
        velocity_moments=np.zeros(0) if snaps is None else snaps.mom_z,
    )


def simulate(gamma: float, *, n_grains: int, e: float, restitution: float | None = None, friction: float = 0.5,
             contact_time: float | None = None, diameter: float | None = None, frequency_hz: float | None = None,
             g: float | None = None, cycles: int = 10, transient_cycles: int = 10, samples_per_cycle: int = 40,
             seed: int = 1, ranks: int = 1, oversubscribe: bool = False, launcher: str = "auto", work_dir=None,
             resume: bool = False, max_seconds: float | None = None, progress: bool | None = None, dump=None,
             data_file=None, restart_file=None, start: str = "cold", settle_s: float | None = None,
             resume_hint: str = "resume=True", **spec_kw) -> LayerResult:
    """A 3-D layer of ``n_grains`` spheres on LAMMPS at Γ, as a :class:`~dynsys.layer.records.LayerResult`.

    SI at the edge like the column's :func:`dynsys.layer.engine.simulate`: ``restitution`` is the
    grain-plate e (default ``e``), ``contact_time`` s (default
    :data:`~dynsys.layer.lammps.spec.CONTACT_TIME_S`), ``diameter`` m (default: the paper's grain
    mass at glass density).  ``ranks``, ``oversubscribe``, ``launcher``, ``work_dir``, ``resume``,
    ``max_seconds``, ``dump``, ``data_file``, ``restart_file``, ``start``, ``settle_s``:
    :func:`~dynsys.layer.lammps.runner.run_layer`; further :class:`LayerSpec` fields by keyword
    (``contact``, ``polydispersity``, ``depth``, ...).
    """
    kw = dict(spec_kw)
    if contact_time is not None:
        kw["contact_time_s"] = contact_time
    if diameter is not None:
        kw["diameter_m"] = diameter
    spec = LayerSpec(n_grains=n_grains, restitution=e, wall_restitution=restitution, friction=friction, seed=seed,
                     **kw)
    dkw = {"gamma": gamma}
    if frequency_hz is not None:
        dkw["frequency_hz"] = frequency_hz
    if g is not None:
        dkw["g"] = g
    drive = Drive(**dkw)
    run = run_layer(drive.gamma, spec, drive=drive, cycles=cycles, transient=transient_cycles,
                    samples_per_cycle=samples_per_cycle, ranks=ranks, oversubscribe=oversubscribe, launcher=launcher,
                    work_dir=work_dir, resume=resume, max_seconds=max_seconds, progress=progress, dump=dump,
                    data_file=data_file, restart_file=restart_file, start=start, settle_s=settle_s,
                    resume_hint=resume_hint)
    return to_layer_result(run)
