"""How entangled basins are: uncertainty exponent, basin entropy, the Wada test (on a label image).

Functions of a label array ``labels[i, j]`` (phase cell i, velocity cell j; ``-1`` unresolved,
left out of every comparison), as :class:`dynsys.explore.basins.BasinImage` methods call them.
The methods follow Attractors.jl (``uncertainty_exponent``, ``basin_entropy``,
``test_wada_merge``; src/basins/fractality_of_basins.jl, src/basins/wada_test.jl) and the papers
they cite:

* **Uncertainty exponent** (Grebogi, McDonald, Ott & Yorke, Phys. Lett. A 99, 415, 1983): the
  fraction f(ε) of pixels whose neighbours ε pixels away (along either axis, both ways; phase
  periodic) reach another attractor scales as ε^α; α = 1 for a smooth boundary, α < 1 for a
  fractal one (boundary dimension d = 2 - α).  α is the weighted least-squares slope of log f
  against log ε over the small offsets of :data:`UNCERTAINTY_EPS` (1 to ``max(4, n/64)``
  pixels, n the image's shorter side: beyond, f saturates as ε reaches the width of the thinner
  basin bands — at Γ = 1.4, r = 0.5 the local slope is 0.999 at ε = 1-2 pixels of a 512²
  image and 0.64 at 32), with its 95 % confidence interval and the ε interval it was fitted on.
  The weights treat the uncertain pixels at each ε as counts (variance of log f = 1/count);
  the error is scaled up by the fit's reduced χ² when the points scatter more than that
  (curvature), and the interval is Student's t of that error.
* **Basin entropy** (Daza, Wagemakers, Georgeot, Guéry-Odelin & Sanjuán, Sci. Rep. 6, 31416,
  2016): the image cut into boxes of ``box`` × ``box`` pixels; S_b is the mean over all boxes
  of the Gibbs entropy ``-Σ p ln p`` of the labels in a box, S_bb the mean over the boxes that
  hold two labels or more (the boundary boxes).  S_bb > ln 2 is a sufficient condition for a
  fractal boundary.  Each comes with the standard error of its mean over the boxes (a 95 %
  interval ±1.96 of it).
* **Wada test by merging** (Daza, Wagemakers, Sanjuán & Yorke, Sci. Rep. 5, 16579, 2015; as
  Attractors.jl's ``test_wada_merge``): for each attractor the image is merged into "its basin"
  and "the rest"; the boundary of each merged image (pixels at taxicab distance 1 from the
  other side) is compared with every other: ``p`` is the largest share of one boundary's pixels
  farther than ``r`` pixels from another's.  p = 0 at small r means one boundary shared by all
  the basins (Wada); it needs three attractors or more.

Units: ε and boxes in pixels (the image's own cells); entropies in nats.
"""

from __future__ import annotations

import math

import numpy as np

from dynsys._validate import ParameterError, check_positive_int

__all__ = ["UNCERTAINTY_EPS", "BASIN_ENTROPY_BOX", "uncertainty_fraction", "uncertainty_exponent",
           "basin_entropy", "wada_merge"]

UNCERTAINTY_EPS: tuple[int, ...] = (1, 2, 3, 4, 6, 8, 11, 16, 23, 32, 45, 64)
"""Offsets ε (pixels) of the uncertainty exponent, at most an eighth of the image's shorter side."""

BASIN_ENTROPY_BOX: int = 5
"""Default box side of the basin entropy, pixels (Daza et al. 2016 used 5 × 5 pixels)."""


def _labels(labels) -> np.ndarray:
    a = np.asarray(labels)
    if a.ndim != 2 or a.shape[0] < 2 or a.shape[1] < 2 or not np.issubdtype(a.dtype, np.integer):
        raise ParameterError("labels", f"<array {a.shape} {a.dtype}>", "must be a 2-D integer label image "
                                                                      "(at least 2 × 2)")
    return a.astype(np.int64, copy=False)


def _shifted(a, k, axis, periodic):
    """``a`` shifted by k cells along ``axis`` (rolled if periodic, else padded with -1)."""
    if periodic:
        return np.roll(a, k, axis=axis)
    out = np.full_like(a, -1)
    src = [slice(None)] * 2
    dst = [slice(None)] * 2
    n = a.shape[axis]
    if abs(k) >= n:
        return out
    if k > 0:
        src[axis], dst[axis] = slice(0, n - k), slice(k, n)
    else:
        src[axis], dst[axis] = slice(-k, n), slice(0, n + k)
    out[tuple(dst)] = a[tuple(src)]
    return out


def uncertainty_fraction(labels, eps: int, *, periodic=(True, False)) -> float:
    """Share of the resolved pixels with a resolved neighbour ``eps`` pixels away (either axis, either way)
    on another attractor; ``periodic`` says which axes wrap (the phase axis does)."""
    a = _labels(labels)
    ok = a >= 0
    unsure = np.zeros(a.shape, dtype=bool)
    for axis in (0, 1):
        for k in (eps, -eps):
            b = _shifted(a, k, axis, bool(periodic[axis]))
            unsure |= ok & (b >= 0) & (b != a)
    n = int(np.count_nonzero(ok))
    return float(np.count_nonzero(unsure)) / n if n else math.nan


def uncertainty_exponent(labels, eps=None, *, periodic=(True, False)) -> dict:
    """α of f(ε) ∝ ε^α (module docstring), with its 95 % interval and the ε interval of the fit.

    Parameters
    ----------
    labels : numpy.ndarray
    eps : sequence of int, optional
        Offsets (pixels) to fit; default the members of :data:`UNCERTAINTY_EPS` up to
        ``max(4, n // 64)`` (n: the image's shorter side), never beyond ``n // 8``.
    periodic : (bool, bool)
        Which axes wrap (phase does; velocity does not).

    Returns
    -------
    dict
        ``exponent``, ``interval`` (95 %), ``standard_error``, ``eps`` (pixels used),
        ``fraction`` (f at each), ``counts`` (uncertain pixels at each), ``fit_interval``
        (ε lo, hi), ``boundary_dimension`` (2 - α), ``points``, ``reduced_chi2``.
        ``exponent`` is NaN (with ``note``) when fewer than three ε have f > 0 (no boundary).
    """
    from scipy import stats

    a = _labels(labels)
    n = min(a.shape)
    cap = max(1, n // 8)
    top = min(cap, max(4, n // 64))
    pool = UNCERTAINTY_EPS if eps is None else [check_positive_int("eps", e) for e in eps]
    eps = sorted({int(e) for e in pool if 1 <= int(e) <= (top if eps is None else cap)})
    resolved = int(np.count_nonzero(a >= 0))
    f = np.array([uncertainty_fraction(a, e, periodic=periodic) for e in eps]) if eps else np.zeros(0)
    counts = np.round(f * resolved)
    keep = np.isfinite(f) & (counts > 0)
    out = {"eps": eps, "fraction": f.tolist(), "counts": counts.astype(int).tolist(), "periodic": list(periodic),
           "points": int(keep.sum())}
    if keep.sum() < 3:
        return {**out, "exponent": math.nan, "interval": (math.nan, math.nan), "standard_error": math.nan,
                "fit_interval": (math.nan, math.nan), "boundary_dimension": math.nan, "reduced_chi2": math.nan,
                "note": "no boundary to measure (fewer than three offsets with uncertain pixels)"}
    x = np.log(np.asarray(eps, dtype=float)[keep])
    y = np.log(f[keep])
    w = counts[keep]  # 1 / variance of log f for a count
    X = np.vstack([np.ones_like(x), x]).T
    A = X.T @ (w[:, None] * X)
    coef = np.linalg.solve(A, X.T @ (w * y))
    res = y - X @ coef
    dof = int(keep.sum()) - 2
    chi2 = float(np.sum(w * res ** 2) / dof) if dof > 0 else math.nan
    cov = np.linalg.inv(A) * max(1.0, chi2 if math.isfinite(chi2) else 1.0)
    alpha, se = float(coef[1]), float(math.sqrt(cov[1, 1]))
    t = float(stats.t.ppf(0.975, max(dof, 1)))
    e_used = np.asarray(eps)[keep]
    return {**out, "exponent": alpha, "interval": (alpha - t * se, alpha + t * se), "standard_error": se,
            "fit_interval": (int(e_used.min()), int(e_used.max())), "boundary_dimension": 2.0 - alpha,
            "intercept": float(coef[0]), "reduced_chi2": chi2}


def basin_entropy(labels, box: int = BASIN_ENTROPY_BOX) -> dict:
    """Basin entropy S_b and boundary basin entropy S_bb over boxes of ``box`` × ``box`` pixels (module docstring).

    Boxes that do not fit at the far edges are left out; unresolved pixels are left out of
    their box (a box of only unresolved pixels is skipped).

    Returns
    -------
    dict
        ``entropy`` (S_b), ``entropy_interval`` (95 %), ``boundary_entropy`` (S_bb),
        ``boundary_entropy_interval``, ``boxes``, ``boundary_boxes``, ``box``,
        ``fractal_by_entropy`` (S_bb > ln 2: sufficient for a fractal boundary), ``max_entropy``
        (ln of the number of attractors).
    """
    a = _labels(labels)
    box = check_positive_int("box", box)
    n0, n1 = a.shape[0] // box, a.shape[1] // box
    if n0 < 1 or n1 < 1:
        raise ParameterError("box", box, f"is larger than the image {a.shape}")
    tiles = a[:n0 * box, :n1 * box].reshape(n0, box, n1, box).transpose(0, 2, 1, 3).reshape(n0 * n1, box * box)
    labs = np.unique(a[a >= 0])
    counts = np.stack([(tiles == k).sum(axis=1) for k in labs], axis=1).astype(float) if labs.size else \
        np.zeros((tiles.shape[0], 0))
    tot = counts.sum(axis=1)
    use = tot > 0
    p = counts[use] / tot[use, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -np.where(p > 0, p * np.log(p), 0.0).sum(axis=1)
    bnd = (p > 0).sum(axis=1) >= 2

    def mean_ci(x):
        if x.size == 0:
            return 0.0, (0.0, 0.0), 0.0
        m = float(x.mean())
        se = float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else math.nan
        return m, (m - 1.96 * se, m + 1.96 * se), se

    sb, sb_ci, sb_se = mean_ci(h)
    sbb, sbb_ci, sbb_se = mean_ci(h[bnd])
    return {"entropy": sb, "entropy_interval": sb_ci, "entropy_standard_error": sb_se,
            "boundary_entropy": sbb, "boundary_entropy_interval": sbb_ci, "boundary_entropy_standard_error": sbb_se,
            "boxes": int(use.sum()), "boundary_boxes": int(bnd.sum()), "box": box,
            "fractal_by_entropy": bool(sbb > math.log(2.0)), "max_entropy": math.log(max(1, labs.size)),
            "units": "nats"}


def _boundary(mask: np.ndarray, periodic) -> np.ndarray:
    """Pixels of either side with a 4-neighbour on the other side (taxicab distance 1)."""
    out = np.zeros(mask.shape, dtype=bool)
    for axis in (0, 1):
        for k in (1, -1):
            b = _shifted(mask.astype(np.int64), k, axis, bool(periodic[axis]))
            out |= (b >= 0) & (b != mask)
    return out


def wada_merge(labels, r: int = 1, *, periodic=(True, False), attractors=None) -> dict:
    """The merging test of the Wada property (module docstring); needs three or more attractors.

    Parameters
    ----------
    labels : numpy.ndarray
    r : int, default 1
        Distance (pixels, taxicab) within which two boundaries count as one.
    attractors : sequence of int, optional
        The labels to test (default: every label present with a boundary).

    Returns
    -------
    dict
        ``p`` (the largest share of a boundary farther than r from another), ``pairs`` (each
        pair's share), ``attractors``, ``r``, ``wada`` (p == 0), ``boundary_pixels``.
    """
    from scipy import ndimage

    a = _labels(labels)
    r = check_positive_int("r", r)
    labs = [int(k) for k in (np.unique(a[a >= 0]) if attractors is None else attractors)]
    bnds = {}
    for k in labs:
        b = _boundary(a == k, periodic) & (a >= 0)
        if b.any():
            bnds[k] = b
    if len(bnds) < 3:
        raise ParameterError("labels", f"{len(bnds)} attractor(s) with a boundary",
                             "the Wada test needs three or more attractors that share boundaries")
    dist = {k: ndimage.distance_transform_cdt(~b, metric="taxicab") for k, b in bnds.items()}
    pairs = {}
    keys = sorted(bnds)
    for i, k in enumerate(keys):
        for j in keys[i + 1:]:
            far_kj = float(np.count_nonzero(dist[k][bnds[j]] > r)) / max(1, int(bnds[j].sum()))
            far_jk = float(np.count_nonzero(dist[j][bnds[k]] > r)) / max(1, int(bnds[k].sum()))
            pairs[f"{k}-{j}"] = max(far_kj, far_jk)
    p = max(pairs.values())
    return {"p": p, "pairs": pairs, "attractors": keys, "r": r, "wada": bool(p == 0.0),
            "boundary_pixels": {str(k): int(b.sum()) for k, b in bnds.items()}}
