"""What a layer measures, computed one way for both engines (issue 29).

The 1-D column (:mod:`dynsys.layer.column`) and the 3-D LAMMPS layer
(:mod:`dynsys.layer.lammps`) sample the same things from their grains' states;
this module holds the one definition of each, so a number means the same thing
whichever engine produced it (``docs/layer.md``, ``docs/layer-3d.md``):

Per snapshot of the grains (heights z, velocities v, masses m)
    * **local temperature** — the kinetic energy of the motion about the *local*
      mean velocity: the grains ordered by height are split into equal-count bins
      (:func:`local_bins`: at least :data:`MIN_BIN_GRAINS` a bin), and in each bin
      the mean velocity field is the mass-weighted least-squares line v ≈ a + b z of
      every velocity component (:func:`fit_bin`); the temperature is
      ½ Σ m r² over the residuals r, with the degrees of freedom the fit used
      restored (×n/(n − 2), exact for equal masses and independent velocities).  Fewer
      than :data:`MIN_BIN_GRAINS` grains have no local mean but the global one (the
      local form is then the global form, without a correction).
      A layer moving as a rigid body, or with any velocity linear in height, has
      zero local temperature; a collective compression or a bulk motion counts as
      temperature only in the *global* form ½ Σ m |v − V|² (V the centre of mass),
      which the records keep as a second, named quantity (``temperature_com``);
    * the **velocity distribution** of the residuals in units of their bin's rms
      (:func:`accumulate_distribution`: a histogram and the moments that give the
      kurtosis ⟨c⁴⟩/⟨c²⟩², 3 for a Gaussian);
    * **profiles against height** above the plate: 3-D volume fraction per slab
      (:func:`slab_volume_fraction`, exact sphere–slab intersections), 1-D line
      density per rank bin (the column accumulates it in its loop).

Per run (time series)
    * the **subharmonic (f/2) order parameter** of the centre-of-mass height
      (:func:`subharmonic`): the amplitude at half the drive frequency over the
      amplitude at the drive frequency, with its noise floor (the same ratio over the
      non-harmonic frequencies of the window);
    * **stationarity** (:func:`stationarity`): drift of the per-cycle series
      (work, temperature, the stroboscopic height on each branch of a period-2 state)
      against their block-averaged standard errors; a window that drifts says so;
    * **uncertainty**: :func:`bootstrap_ci` (percentile intervals), :func:`well_fit`
      (the energy well's location from a local quadratic, bootstrapped over seeds and
      periods), :func:`onset_fit` (where the f/2 order parameter leaves its floor).

The per-snapshot cores (:func:`fit_bin`, :func:`accumulate_distribution`,
:func:`local_temperature_sorted`, :func:`snapshot_reduce`) are plain scalar Python:
the column's event loop calls them compiled by :func:`dynsys.step.compiled.jit`,
the LAMMPS reduction compiled or not, with the same bits.

Units are the caller's (dimensionless per unit grain mass in the column, SI for
LAMMPS); every function says what it returns.  Imports: numpy only (scipy lazily
in the fits).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["MIN_BIN_GRAINS", "DEFAULT_LOCAL_BINS", "HIST_BINS", "HIST_RANGE", "local_bins", "fit_bin",
           "accumulate_distribution", "local_temperature_sorted", "snapshot_reduce", "SnapshotSums",
           "reduce_snapshots", "slab_volume_fraction", "kurtosis", "subharmonic", "Subharmonic",
           "stationarity", "Stationarity", "block_sem", "bootstrap_ci", "well_fit", "onset_fit",
           "F2_SIGNIFICANT", "F2_WITHIN_FLOOR", "STATIONARY_T", "STATIONARY_REL", "PROFILE_PHASES"]

MIN_BIN_GRAINS: int = 8
"""Fewest grains of a bin of the local mean (a line through fewer would follow the noise)."""

DEFAULT_LOCAL_BINS: int = 10
"""Equal-count height bins of the local mean velocity (fewer when N < 10 × MIN_BIN_GRAINS)."""

HIST_BINS: int = 120
"""Bins of the velocity distribution, over :data:`HIST_RANGE` bin-rms units."""

HIST_RANGE: float = 6.0
"""The velocity distribution spans ±6 rms (values beyond land in the end bins)."""

F2_SIGNIFICANT: float = 10.0
"""An f/2 amplitude this many times its noise floor is an f/2 state."""

F2_WITHIN_FLOOR: float = 3.0
"""An f/2 amplitude below this many times its noise floor is no f/2 state (noise)."""

PROFILE_PHASES: int = 16
"""Phase bins of the 3-D profiles, over two plate periods (8 a period)."""

STATIONARY_T: float = 3.0
"""Largest |drift| / standard error of a stationary window (per series)."""

STATIONARY_REL: float = 0.05
"""Largest change over the window, relative to the series' mean magnitude, of a stationary window: a
drift both significant (> :data:`STATIONARY_T` standard errors) and larger than this fails."""


# -----------------------------------------------------------------------------
# per snapshot: plain scalar code (compiled for the column's loop)
# -----------------------------------------------------------------------------


def local_bins(n: int, requested: int) -> int:
    """Equal-count bins for n grains: ``requested`` capped so that each holds >= MIN_BIN_GRAINS (>= 1 bin)."""
    b = requested
    if b > n // MIN_BIN_GRAINS:
        b = n // MIN_BIN_GRAINS
    if b < 1:
        b = 1
    return b


def fit_bin(z, v, m, lo, hi, res, linear):
    """The local mean of one bin over grains lo..hi−1: with ``linear``, the mass-weighted
    least-squares line v ≈ a + b (z − z̄); without, the mass-weighted mean alone.

    Writes the residuals into ``res[lo:hi]`` and returns (energy, Σ m, p): the residual kinetic
    energy ½ Σ m r², with ``linear`` multiplied by n/(n − p) to restore the p = 2 fitted degrees
    of freedom (p = 1 when the heights do not spread); without ``linear`` as it is (a column
    of fewer than :data:`MIN_BIN_GRAINS` grains has no local mean but the global one: its local
    temperature is the global form, ½ Σ m (v − V)²).
    """
    n = hi - lo
    if n <= 0:
        return 0.0, 0.0, 0
    sm = 0.0
    smz = 0.0
    smv = 0.0
    for i in range(lo, hi):
        sm += m[i]
        smz += m[i] * z[i]
        smv += m[i] * v[i]
    if n == 1 or not sm > 0.0:
        for i in range(lo, hi):
            res[i] = 0.0
        return 0.0, sm, n
    zb = smz / sm
    vb = smv / sm
    p = 1
    b = 0.0
    if linear:
        szz = 0.0
        szv = 0.0
        for i in range(lo, hi):
            dz = z[i] - zb
            szz += m[i] * dz * dz
            szv += m[i] * dz * (v[i] - vb)
        if n >= 3 and szz > 0.0:
            b = szv / szz
            p = 2
    e = 0.0
    for i in range(lo, hi):
        r = (v[i] - vb) - b * (z[i] - zb)
        res[i] = r
        e += m[i] * r * r
    if linear:
        return 0.5 * e * n / (n - p), sm, p
    return 0.5 * e, sm, p


def accumulate_distribution(res, m, lo, hi, energy, hist, mom):
    """Add the residuals of one bin, in units of the bin's rms, to the velocity distribution.

    ``energy`` is the bin's DOF-restored residual energy (:func:`fit_bin`), so the rms is
    √(2 energy / Σm).  ``hist`` (:data:`HIST_BINS`) counts c = r/rms over ±:data:`HIST_RANGE`
    (clamped into the end bins); ``mom`` accumulates [count, Σc², Σc⁴], the fourth powers times
    (n + 1)/(n − 1): a sample's own rms makes the kurtosis of n Gaussian values 3(n − 1)/(n + 1) on
    average (exact for a mean-only bin; a fitted line lowers it by O(1/n²) more), so that the pooled
    kurtosis of Gaussian residuals is 3 whatever the bins' size.  A bin without spread adds nothing.
    """
    sm = 0.0
    for i in range(lo, hi):
        sm += m[i]
    if not (sm > 0.0 and energy > 0.0):
        return
    s = math.sqrt(2.0 * energy / sm)
    n = hi - lo
    f4 = (n + 1.0) / (n - 1.0) if n > 1 else 1.0
    nb = hist.shape[0]
    w = 2.0 * HIST_RANGE / nb
    for i in range(lo, hi):
        c = res[i] / s
        k = int(math.floor((c + HIST_RANGE) / w))
        if k < 0:
            k = 0
        elif k >= nb:
            k = nb - 1
        hist[k] += 1.0
        c2 = c * c
        mom[0] += 1.0
        mom[1] += c2
        mom[2] += c2 * c2 * f4


def local_temperature_sorted(z, v, m, nbins, res, hist, mom, bin_energy):
    """Local temperature of one velocity component of grains sorted by height: Σ over ``nbins``
    equal-count bins of :func:`fit_bin`'s energy (the total, not per grain).

    Also adds each bin's energy to ``bin_energy[b]`` and its residuals to the distribution
    (:func:`accumulate_distribution`); ``res`` receives every grain's residual.
    """
    n = z.shape[0]
    total = 0.0
    linear = n >= MIN_BIN_GRAINS
    for b in range(nbins):
        lo = (b * n) // nbins
        hi = ((b + 1) * n) // nbins
        e, _sm, _p = fit_bin(z, v, m, lo, hi, res, linear)
        bin_energy[b] += e
        total += e
        accumulate_distribution(res, m, lo, hi, e, hist, mom)
    return total


def snapshot_reduce(z, vel, m, radius, plate_z, nbins, slab, nslab, area, out_t, out_tz, out_tcom, hist_z, mom_z,
                    hist_h, mom_h, bin_energy, prof_count, prof_volume, prof_energy, prof_energy_z, order, zs, vs, ms,
                    res, k, pb):
    """Reduce snapshot k of a 3-D layer (SI) into the run's sums (the LAMMPS path of :func:`reduce_snapshots`).

    ``z`` (N,) heights, ``vel`` (N, 3), ``m``, ``radius`` (N,), ``plate_z`` the plate's
    height; ``order`` the grains sorted by height (argsort of z).  Writes the local
    temperature (all components) ``out_t[k]``, its vertical part ``out_tz[k]`` and the
    global-COM form ``out_tcom[k]`` (J, totals over the grains); accumulates the vertical
    and horizontal velocity distributions and the profiles per slab of width ``slab``
    above the plate (count, grain volume inside the slab — the sphere–slab intersection —,
    local-temperature energy and its vertical part of the grains whose centre is in it), in
    row ``pb`` (the snapshot's phase bin) of the (phase bin, slab) profile arrays.
    """
    n = z.shape[0]
    for j in range(n):
        i = order[j]
        zs[j] = z[i]
        ms[j] = m[i]
    tot = 0.0
    tz = 0.0
    for c in range(3):
        for j in range(n):
            vs[j] = vel[order[j], c]
        if c == 2:
            e = local_temperature_sorted(zs, vs, ms, nbins, res, hist_z, mom_z, bin_energy)
            tz = e
        else:
            e = local_temperature_sorted(zs, vs, ms, nbins, res, hist_h, mom_h, bin_energy)
        tot += e
        # the residual energy of each grain into its slab (centre height above the plate)
        for j in range(n):
            h = zs[j] - plate_z
            s = int(math.floor(h / slab))
            if 0 <= s < nslab:
                en = 0.5 * ms[j] * res[j] * res[j]
                prof_energy[pb, s] += en
                if c == 2:
                    prof_energy_z[pb, s] += en
    out_t[k] = tot
    out_tz[k] = tz
    # the global form: about the centre-of-mass velocity
    M = 0.0
    px = 0.0
    py = 0.0
    pz = 0.0
    for i in range(n):
        M += m[i]
        px += m[i] * vel[i, 0]
        py += m[i] * vel[i, 1]
        pz += m[i] * vel[i, 2]
    vx, vy, vz = px / M, py / M, pz / M
    tc = 0.0
    for i in range(n):
        dx = vel[i, 0] - vx
        dy = vel[i, 1] - vy
        dz = vel[i, 2] - vz
        tc += 0.5 * m[i] * (dx * dx + dy * dy + dz * dz)
    out_tcom[k] = tc
    # counts and sphere volume per slab (exact intersection of each sphere with each slab it crosses)
    for i in range(n):
        h = z[i] - plate_z
        r = radius[i]
        s = int(math.floor(h / slab))
        if 0 <= s < nslab:
            prof_count[pb, s] += 1.0
        s0 = int(math.floor((h - r) / slab))
        s1 = int(math.floor((h + r) / slab))
        for s in range(s0, s1 + 1):
            if s < 0 or s >= nslab:
                continue
            a = s * slab - h
            b = (s + 1) * slab - h
            if a < -r:
                a = -r
            if b > r:
                b = r
            if b > a:
                prof_volume[pb, s] += math.pi * (r * r * (b - a) - (b * b * b - a * a * a) / 3.0)


@dataclasses.dataclass(frozen=True)
class SnapshotSums:
    """What :func:`reduce_snapshots` made of a run's snapshots (SI; totals over the grains, not per grain).

    ``temperature``, ``temperature_z``, ``temperature_com`` (S,): local temperature (all
    components), its vertical part, and the global-COM form, J; ``hist_z``, ``hist_h``
    (:data:`HIST_BINS`,) and ``mom_z``, ``mom_h`` ([count, Σc², Σc⁴]): vertical and
    horizontal velocity distributions about the local mean in bin-rms units; per phase bin
    (:data:`PROFILE_PHASES` bins over two plate periods: a period-2 layer shows both) and slab
    (``slab_m`` wide, from the plate up), shape (phase bin, slab): ``count`` (grain centres,
    summed over the snapshots), ``volume`` (m³ of grain inside the slab, summed), ``energy`` and
    ``energy_z`` (J, summed); ``phase_snapshots`` the snapshots per phase bin; ``snapshots``
    and ``area`` (m², the slab's cross-section).
    """

    temperature: np.ndarray
    temperature_z: np.ndarray
    temperature_com: np.ndarray
    hist_z: np.ndarray
    hist_h: np.ndarray
    mom_z: np.ndarray
    mom_h: np.ndarray
    count: np.ndarray
    volume: np.ndarray
    energy: np.ndarray
    energy_z: np.ndarray
    slab_m: float
    area: float
    snapshots: int
    phase_snapshots: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))

    def profile(self, phase_bin: int | None = None) -> dict:
        """Mean profiles per slab (over every snapshot, or those of one phase bin): height of the
        slab's centre (m), grains, volume fraction, local temperature per grain (J) and its vertical
        part (NaN where no grain was)."""
        if phase_bin is None:
            cnt, vol, en, enz = (x.sum(axis=0) for x in (self.count, self.volume, self.energy, self.energy_z))
            n = max(self.snapshots, 1)
        else:
            cnt, vol, en, enz = (x[phase_bin] for x in (self.count, self.volume, self.energy, self.energy_z))
            n = max(int(self.phase_snapshots[phase_bin]), 1)
        h = (np.arange(cnt.size) + 0.5) * self.slab_m
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(cnt > 0, en / cnt, np.nan)
            tz = np.where(cnt > 0, enz / cnt, np.nan)
        return {"height_m": h, "count": cnt / n, "volume_fraction": vol / (n * self.area * self.slab_m),
                "temperature_J": t, "temperature_z_J": tz}

    def kurtosis(self) -> tuple[float, float]:
        """(vertical, horizontal) kurtosis of the velocity distribution about the local mean."""
        return kurtosis(self.mom_z), kurtosis(self.mom_h)


def reduce_snapshots(frames, *, plate_z, nbins: int = DEFAULT_LOCAL_BINS, slab_m: float, height_m: float,
                     area_m2: float, phase=None, compiled: bool = True) -> SnapshotSums:
    """Reduce 3-D snapshots (SI) to :class:`SnapshotSums`.

    ``frames``: a sequence of (z (N,), vel (N, 3), mass (N,), radius (N,)) arrays, one per
    snapshot; ``plate_z`` the plate's height at each (m); ``phase`` the plate phase at each
    (rad, counted from a whole period: it selects the profile's phase bin over two periods;
    None: all in bin 0); profiles in slabs of ``slab_m`` up to ``height_m`` above the plate,
    cross-section ``area_m2``.  ``compiled=False`` runs the same source as Python (identical
    numbers, slower).
    """
    frames = list(frames)
    S = len(frames)
    nslab = max(1, int(math.ceil(height_m / slab_m)))
    out_t, out_tz, out_tc = np.zeros(S), np.zeros(S), np.zeros(S)
    hist_z, hist_h = np.zeros(HIST_BINS), np.zeros(HIST_BINS)
    mom_z, mom_h = np.zeros(3), np.zeros(3)
    cnt, vol, en, enz = (np.zeros((PROFILE_PHASES, nslab)) for _ in range(4))
    nph = np.zeros(PROFILE_PHASES)
    if phase is None:
        pbs = np.zeros(S, dtype=np.int64)
    else:
        ph = np.mod(np.asarray(phase, dtype=float), 4.0 * math.pi)
        pbs = np.minimum((ph / (4.0 * math.pi) * PROFILE_PHASES).astype(np.int64), PROFILE_PHASES - 1)
    fn = snapshot_reduce
    if compiled:
        from dynsys.step.compiled import available, jit

        if available():
            fn = jit(snapshot_reduce)
    for k, (z, vel, m, rad) in enumerate(frames):
        z = np.ascontiguousarray(z, dtype=np.float64)
        vel = np.ascontiguousarray(vel, dtype=np.float64)
        m = np.ascontiguousarray(m, dtype=np.float64)
        rad = np.ascontiguousarray(rad, dtype=np.float64)
        n = z.size
        nb = local_bins(n, nbins)
        order = np.argsort(z, kind="stable")
        scratch = [np.zeros(n) for _ in range(4)]
        bin_energy = np.zeros(nb)
        fn(z, vel, m, rad, float(plate_z[k]), nb, float(slab_m), nslab, float(area_m2), out_t, out_tz, out_tc,
           hist_z, mom_z, hist_h, mom_h, bin_energy, cnt, vol, en, enz, order, *scratch, k, int(pbs[k]))
        nph[pbs[k]] += 1
    return SnapshotSums(temperature=out_t, temperature_z=out_tz, temperature_com=out_tc, hist_z=hist_z,
                        hist_h=hist_h, mom_z=mom_z, mom_h=mom_h, count=cnt, volume=vol, energy=en, energy_z=enz,
                        slab_m=float(slab_m), area=float(area_m2), snapshots=S, phase_snapshots=nph)


def slab_volume_fraction(z, radius, plate_z, slab_m, nslab, area_m2) -> np.ndarray:
    """Volume fraction of spheres (centres ``z``, radii ``radius``) in slabs of ``slab_m`` above
    ``plate_z`` (one snapshot; the exact sphere–slab intersections): the reference form of
    :func:`snapshot_reduce`'s volume profile."""
    z, radius = np.asarray(z, float), np.asarray(radius, float)
    out = np.zeros(nslab)
    edges = np.arange(nslab + 1) * slab_m
    for zi, r in zip(z - plate_z, radius):
        a = np.clip(edges[:-1] - zi, -r, r)
        b = np.clip(edges[1:] - zi, -r, r)
        out += np.pi * (r * r * (b - a) - (b**3 - a**3) / 3.0)
    return out / (area_m2 * slab_m)


def kurtosis(mom) -> float:
    """⟨c⁴⟩/⟨c²⟩² from [count, Σc², Σc⁴] (3 for a Gaussian; NaN without data)."""
    n, s2, s4 = (float(x) for x in mom)
    if n <= 0 or s2 <= 0:
        return math.nan
    return (s4 / n) / (s2 / n) ** 2


# -----------------------------------------------------------------------------
# time series: f/2 order parameter, stationarity
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Subharmonic:
    """The f/2 order parameter of a series sampled ``samples_per_cycle`` times per plate cycle.

    ``order``: |X(f/2)| / |X(f)| (the amplitude at half the drive frequency over the one
    at the drive frequency); ``floor``: the rms of the same ratio over the window's
    frequencies between f/4 and 3f/4 that are not f/2 (its noise floor); ``ratio`` =
    order/floor; ``cycles``: the (even) number of cycles analysed.  ``state``: ``"f/2"``
    (ratio >= :data:`F2_SIGNIFICANT`), ``"none"`` (ratio <= :data:`F2_WITHIN_FLOOR`) or
    ``"marginal"``; ``"unresolved"`` when the window is too short (< 8 cycles) or flat.
    """

    order: float
    floor: float
    ratio: float
    cycles: int
    state: str

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def subharmonic(x, samples_per_cycle: int) -> Subharmonic:
    """f/2 order parameter of ``x`` (e.g. the centre-of-mass height) with its noise floor.

    The last even number of whole cycles is analysed without a window (f/2 and f are then
    exact frequencies of the discrete Fourier transform, bins C/2 and C of C cycles); the
    mean is removed.  The floor is the rms over the bins k in [C/4, 3C/4], k ≠ C/2, each
    normalised by |X(f)| like the order parameter: for a period-2 motion those bins hold
    only rounding, for a noisy layer its noise at frequencies near f/2.
    """
    x = np.asarray(x, dtype=float)
    S = int(samples_per_cycle)
    C = x.size // S
    C -= C % 2
    if C < 8 or S < 2:
        return Subharmonic(math.nan, math.nan, math.nan, max(C, 0), "unresolved")
    y = x[x.size - C * S:]
    y = y - y.mean()
    X = np.abs(np.fft.rfft(y))
    af = X[C]
    if not af > 0.0:
        return Subharmonic(math.nan, math.nan, math.nan, C, "unresolved")
    k = np.arange(C // 4, 3 * C // 4 + 1)
    k = k[k != C // 2]
    # the floor is never below the transform's rounding (an exactly periodic series has exact zeros)
    rounding = 4.0 * np.finfo(float).eps * math.sqrt(y.size) * float(np.max(np.abs(X))) / af
    floor = max(float(np.sqrt(np.mean(X[k] ** 2)) / af), rounding)
    order = float(X[C // 2] / af)
    ratio = order / floor
    state = "f/2" if ratio >= F2_SIGNIFICANT else "none" if ratio <= F2_WITHIN_FLOOR else "marginal"
    return Subharmonic(order, floor, ratio, C, state)


def block_sem(y, blocks: int = 5) -> float:
    """Standard error of the mean of ``y`` from ``blocks`` consecutive block means (robust to
    correlations shorter than a block); NaN for fewer than 2 values a block."""
    y = np.asarray(y, dtype=float)
    n = y.size // blocks
    if n < 2 or blocks < 2:
        return math.nan
    b = y[y.size - n * blocks:].reshape(blocks, n).mean(axis=1)
    return float(b.std(ddof=1) / math.sqrt(blocks))


@dataclasses.dataclass(frozen=True)
class Stationarity:
    """The stationarity verdict of a measured window (per-cycle series).

    ``stationary``: no series drifts both significantly (by more than :data:`STATIONARY_T`
    standard errors) and relevantly (by more than :data:`STATIONARY_REL` of its mean
    magnitude over the window); ``drift``: per series, the change over the window of a
    least-squares line divided by its standard error (from block means, :func:`block_sem`,
    which also sees slow wandering); ``halves``: per series, (mean of the second half − first
    half) over the standard error of that difference; ``change``: per series, the larger of
    the line's change over the window and the halves' difference, relative to the mean
    magnitude; ``reason``: the first series that failed and how.
    """

    stationary: bool
    drift: dict
    halves: dict
    cycles: int
    reason: str
    change: dict = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _drift_t(y) -> tuple[float, float, float]:
    """(drift t, halves t, relative change) of one per-cycle series.

    The drift's standard error is least squares' (the residual scatter about the line, n − 2 degrees of
    freedom), inflated by (1 + ρ)/(1 − ρ) for a positive lag-1 autocorrelation ρ of the residuals (ρ
    clipped to [0, 0.9]).  It used the scatter of 2 or 4 block means of the residuals, which the fitted
    line itself removes (with 2 blocks their difference is the slope's own): that underestimated the error
    five-fold on 10 cycles and flagged 29 % of white-noise series as drifting (``tests/test_layer_observables``).
    """
    y = np.asarray(y, dtype=float)
    n = y.size
    k = np.arange(n) - 0.5 * (n - 1)
    slope = float(np.dot(k, y - y.mean()) / np.dot(k, k))
    resid = y - y.mean() - slope * k
    ss = float(np.dot(resid, resid))
    rho = float(np.dot(resid[:-1], resid[1:]) / ss) if ss > 0 else 0.0
    rho = min(max(rho, 0.0), 0.9)
    se_slope = math.sqrt(ss / max(n - 2, 1) * (1.0 + rho) / (1.0 - rho) / float(np.dot(k, k)))
    scale = float(np.std(y)) + 1e-300
    if se_slope <= 1e-12 * scale / max(n, 1):
        se_slope = 1e-12 * scale / max(n, 1) + 1e-300
    t_drift = slope / se_slope
    h = n // 2
    a, c = y[:h], y[n - h:]
    sa = block_sem(a, 4) if h >= 8 else float(a.std(ddof=1) / math.sqrt(h)) if h > 1 else math.nan
    sc = block_sem(c, 4) if h >= 8 else float(c.std(ddof=1) / math.sqrt(h)) if h > 1 else math.nan
    se = math.hypot(sa, sc)
    if not se > 1e-12 * scale:
        se = 1e-12 * scale + 1e-300
    mag = float(np.mean(np.abs(y))) + 1e-300
    change = max(abs(slope) * (n - 1), abs(float(c.mean() - a.mean()))) / mag
    return float(t_drift), float((c.mean() - a.mean()) / se), float(change)


def stationarity(series: dict, *, period: int = 1, limit: float = STATIONARY_T,
                 rel: float = STATIONARY_REL) -> Stationarity:
    """Is the measured window stationary?  ``series``: name → per-cycle values (work, temperature,
    stroboscopic height, ...).  With ``period`` = 2 the series are tested on each branch
    (even and odd cycles: a dying period-2 transient drifts on its branches while their mean
    may not).  Needs >= 8 cycles (else not stationary, "too short")."""
    drift, halves, change = {}, {}, {}
    reason = ""
    n = min((np.asarray(v).size for v in series.values()), default=0)
    if n < 8:
        return Stationarity(False, {}, {}, n, f"too short: {n} cycles (< 8)", {})
    for name, y in series.items():
        y = np.asarray(y, dtype=float)[-n:]
        parts = {name: y}
        if period == 2:
            parts = {f"{name}[even]": y[0::2], f"{name}[odd]": y[1::2]}
        for key, yy in parts.items():
            if yy.size < 4 or not np.all(np.isfinite(yy)):
                drift[key], halves[key] = math.nan, math.nan
                if not reason:
                    reason = f"{key}: too few or non-finite values"
                continue
            t1, t2, ch = _drift_t(yy) if yy.size >= 8 else (0.0, 0.0, 0.0)
            drift[key], halves[key], change[key] = t1, t2, ch
            if not reason and (abs(t1) > limit or abs(t2) > limit) and ch > rel:
                which = "drift" if abs(t1) > limit else "halves"
                reason = (f"{key}: {'linear drift' if which == 'drift' else 'second half vs first'} "
                          f"{t1 if which == 'drift' else t2:+.2f} standard errors, a change of {100 * ch:.1f} % "
                          "over the window")
    return Stationarity(not reason, drift, halves, n, reason, change)


# -----------------------------------------------------------------------------
# uncertainty: bootstrap, the well and the f/2 onset
# -----------------------------------------------------------------------------


def bootstrap_ci(samples, level: float = 0.95) -> list[float]:
    """Percentile interval [lo, hi] of bootstrap ``samples`` at ``level`` (finite values only)."""
    s = np.asarray(samples, dtype=float)
    s = s[np.isfinite(s)]
    if s.size < 10:
        return [math.nan, math.nan]
    a = 0.5 * (1.0 - level)
    return [float(np.quantile(s, a)), float(np.quantile(s, 1.0 - a))]


def _quadratic_vertex(g, y, w=None):
    A = np.vstack([g * g, g, np.ones_like(g)]).T
    if w is not None:
        A = A * w[:, None]
        y = y * w
    (a, b, _c), *_ = np.linalg.lstsq(A, y, rcond=None)
    if not a > 0:
        return math.nan, a
    return -b / (2.0 * a), a


def well_fit(points: dict, *, window: float = 0.35, draws: int = 2000, seed: int = 0, level: float = 0.95) -> dict:
    """Location of the energy well: the vertex of a quadratic fitted to P(Γ) near its minimum.

    ``points``: Γ → list of runs, each a 1-D array of per-period powers (one entry per
    measured period of that run).  The point estimate fits the run means (every run
    weighted alike) within ``window`` of the Γ of the lowest mean; the bootstrap resamples,
    at every Γ, the runs (seeds, starts) with replacement and, inside each run, its periods
    in blocks (moving blocks of 4), refits and takes the vertex.  A draw whose vertex falls beyond
    the Γ fitted counts at the window's edge (it widens the interval, it is not dropped); the
    fraction of draws whose quadratic has no minimum is added to the level.  When more than
    1 − ``level`` of the draws have no minimum the well is not resolved and the interval is the
    whole window.  Returns ``gamma``, the ``confidence_interval`` at ``level``, its ``width``,
    ``resolved`` (False, with a ``reason``, when unresolved or when the interval reaches the
    window's edge), the Γ used, the draws outside them (``outside``) and without a minimum
    (``no_minimum``), and the grid minimum.
    """
    gs = np.array(sorted(points), dtype=float)
    means = np.array([np.mean([np.mean(r) for r in points[g]]) for g in gs])
    gmin = float(gs[int(np.argmin(means))])
    use = gs[np.abs(gs - gmin) <= window + 1e-9]
    if use.size < 3:
        return {"gamma": math.nan, "confidence_interval": [math.nan, math.nan], "width": math.nan,
                "gammas_used": use.tolist(), "grid_min_gamma": gmin, "reason": "fewer than 3 Γ in the window"}

    def fit(gvals, yvals):
        return _quadratic_vertex(np.asarray(gvals), np.asarray(yvals))[0]

    gx, yx = [], []
    for g in use:
        for r in points[g]:
            gx.append(g)
            yx.append(float(np.mean(r)))
    est = fit(gx, yx)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(draws):
        gx, yx = [], []
        for g in use:
            runs = points[g]
            for j in rng.integers(0, len(runs), len(runs)):
                r = np.asarray(runs[j], dtype=float)
                n = r.size
                L = min(4, n)
                starts = rng.integers(0, n - L + 1, max(1, int(math.ceil(n / L))))
                sample = np.concatenate([r[s:s + L] for s in starts])[:n]
                gx.append(g)
                yx.append(float(sample.mean()))
        out.append(fit(gx, yx))
    out = np.array(out)
    lo_g, hi_g = float(use.min()), float(use.max())
    inside = np.isfinite(out) & (out >= lo_g) & (out <= hi_g)
    concave = ~np.isfinite(out)  # a resample whose quadratic has no minimum: no well in it
    frac_concave = float(np.mean(concave))
    # a vertex beyond the Γ fitted says the well is at least that far: clipped to the window's edge (kept, not
    # dropped, so such draws widen the interval instead of vanishing); resamples without a minimum widen the level
    clipped = np.clip(out[~concave], lo_g, hi_g)
    resolved = frac_concave <= 1.0 - level
    if resolved:
        ci = bootstrap_ci(clipped, min(level + frac_concave, 1.0 - 1e-9))
        if not np.all(np.isfinite(ci)):
            resolved, ci = False, [lo_g, hi_g]
    else:
        ci = [lo_g, hi_g]
    edge = resolved and (ci[0] <= lo_g or ci[1] >= hi_g)
    reason = "" if resolved and not edge else (
        f"the interval reaches the edge of the Γ fitted ({lo_g:g}-{hi_g:g}): the well is not bounded by them"
        if resolved else f"{100 * frac_concave:.0f} % of the resamples have no minimum: no well resolved; the interval "
                         f"is the whole window {lo_g:g}-{hi_g:g}")
    runs_per_gamma = [len(points[g]) for g in use]
    if min(runs_per_gamma) < 2:
        note = ("one run at some Γ: the interval holds the scatter of its periods only, not the spread between "
                "seeds or starts")
        reason = f"{reason}; {note}" if reason else note
    return {"gamma": float(est), "confidence_interval": [float(ci[0]), float(ci[1])], "width": float(ci[1] - ci[0]),
            "level": level, "resolved": bool(resolved and not edge), "reason": reason,
            "runs_per_gamma": runs_per_gamma,
            "gammas_used": use.tolist(), "draws": draws, "outside": int(np.count_nonzero(~inside)),
            "no_minimum": int(np.count_nonzero(concave)),
            "grid_min_gamma": gmin, "method": f"quadratic vertex within ±{window} of the grid minimum; "
                                             "bootstrap over runs at each Γ and moving blocks of 4 periods; vertices "
                                             "beyond the window clipped to its edge, fits without a minimum widen "
                                             "the level"}


def onset_fit(points: dict, *, draws: int = 2000, seed: int = 0, level: float = 0.95, threshold: float = 1.0) -> dict:
    """Where the f/2 order parameter leaves its noise floor, with a bootstrap interval.

    ``points``: Γ → list of per-run values of log10(order/floor) (the f/2 ratio in decades).
    The onset is the first crossing of ``threshold`` decades (10× the floor, the
    :data:`F2_SIGNIFICANT` level) by the mean over runs, linearly interpolated between the
    neighbouring Γ; the bootstrap resamples the runs at every Γ.  Returns ``gamma``,
    ``confidence_interval``, ``width`` (NaN and a ``reason`` when no crossing).
    """
    gs = np.array(sorted(points), dtype=float)

    def crossing(vals):
        for i in range(len(gs) - 1):
            a, b = vals[i], vals[i + 1]
            if a < threshold <= b:
                return float(gs[i] + (threshold - a) * (gs[i + 1] - gs[i]) / (b - a))
        return math.nan

    base = [float(np.mean(points[g])) for g in gs]
    est = crossing(base)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(draws):
        vals = []
        for g in gs:
            r = np.asarray(points[g], dtype=float)
            vals.append(float(np.mean(r[rng.integers(0, r.size, r.size)])))
        out.append(crossing(vals))
    out = np.asarray(out, dtype=float)
    frac_none = float(np.mean(~np.isfinite(out)))
    # resamples without a crossing are not dropped silently: they widen the level, and past 1 - level the onset
    # is not resolved on this grid
    ci = bootstrap_ci(out, min(level + frac_none, 1.0 - 1e-9)) if frac_none <= 1.0 - level else [math.nan, math.nan]
    d = {"gamma": est, "confidence_interval": ci, "width": float(ci[1] - ci[0]) if np.all(np.isfinite(ci)) else math.nan,
         "level": level, "draws": draws, "no_crossing_draws": int(np.count_nonzero(~np.isfinite(out))),
         "method": f"first Γ where the mean log10(order/floor) over runs crosses {threshold} (linear interpolation); "
                   "bootstrap over runs at each Γ"}
    if not math.isfinite(est):
        if all(b >= threshold for b in base):
            d["reason"] = (f"the mean is above the threshold at every Γ measured: the onset lies below Γ = {gs[0]:g} "
                           "(or the grid starts inside the f/2 state)")
            d["below"] = float(gs[0])
        elif all(b < threshold for b in base):
            d["reason"] = f"the mean is below the threshold at every Γ measured: no onset up to Γ = {gs[-1]:g}"
            d["above"] = float(gs[-1])
        else:
            d["reason"] = "the mean never crosses the threshold upwards on the grid"
    elif frac_none > 1.0 - level:
        d["reason"] = f"{100 * frac_none:.0f} % of the resamples do not cross: the onset is not resolved on this grid"
    return d
