"""Sweeps of the 3-D layer over (Γ, N, e): one LAMMPS run per task, on any executor, resumable.

:func:`sweep_layer_3d` makes one task per point of the grid Γ × N × e and hands the
tasks to :func:`dynsys.explore.sweeps.map_tasks` (a local process pool by default, or
any ``submit``-style executor: ``dask.distributed.Client`` for a cluster,
``docs/layer-cluster.md``).  Each task is :func:`dynsys.layer.lammps.run_layer` with
its own ``work_dir`` inside ``store`` (restart files every ``checkpoint_every`` periods)
and writes its summary ``task-NNNN.json`` atomically when it ends; ``resume=True`` skips
the finished tasks and continues the unfinished ones from their last restart file.
An interrupt stops the pool (and with it every LAMMPS run: no rank is left) and keeps
what was finished.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os

import numpy as np

from dynsys._interrupt import interrupted
from dynsys._io import atomic_write_text, check_writable_folder
from dynsys._validate import ParameterError, check_gamma, check_positive_int
from dynsys.explore.sweeps import map_tasks

__all__ = ["sweep_layer_3d", "layer_task"]


def layer_task(gamma, n_grains, e, spec_kw, run_kw, work_dir, summary_path):
    """One task (module level: it pickles): run the layer, write and return its summary dict."""
    from dynsys.layer.lammps import LayerSpec, run_layer
    from dynsys.layer.lammps.measure import summary

    spec = LayerSpec(n_grains=int(n_grains), restitution=float(e), **spec_kw)
    resume = work_dir is not None and os.path.exists(os.path.join(work_dir, "manifest.json"))
    run = run_layer(float(gamma), spec, work_dir=work_dir, resume=resume, progress=False, **run_kw)
    out = {"gamma": float(gamma), "n_grains": int(n_grains), "e": float(e), "status": str(run.status),
           "message": run.message, "elapsed_s": run.elapsed_s, "steps": run.steps, "dt_s": run.dt,
           "spec": spec.to_dict(), "settled": run.settled}
    if run.ok:
        out.update(summary(run))
        prof = run.profile
        out["profile"] = {k: np.asarray(v).tolist() if not np.isscalar(v) else v for k, v in prof.items()}
        spc = run.samples_per_cycle
        out["strobe_com_z_m"] = run.com_z[::spc].tolist()
    if summary_path is not None and run.ok:
        atomic_write_text(summary_path, json.dumps(out, allow_nan=True))
    return out


def sweep_layer_3d(gammas, *, n_grains=(2000,), restitutions=(0.8,), spec_kw=None, run_kw=None, store=None,
                   resume: bool = False, executor=None, workers: int | None = None, progress: bool | None = None):
    """Run the layer at every (Γ, N, e) of the grid; return the task summaries in grid order.

    Parameters
    ----------
    gammas, n_grains, restitutions : sequence of float, sequence of int, sequence of float
        The grid (Γ > 1, N >= 1, e in (0, 1)).
    spec_kw : dict, optional
        Further :class:`dynsys.layer.lammps.LayerSpec` fields (friction, contact, contact_time_s, ...).
    run_kw : dict, optional
        Further :func:`dynsys.layer.lammps.run_layer` arguments (cycles, transient, ranks, max_seconds, ...).
    store : str or os.PathLike, optional
        Folder of the tasks' restart files and summaries (needed to resume).
    resume : bool
        Continue the sweep in ``store`` (finished tasks are read back).
    executor, workers, progress
        As :func:`dynsys.explore.sweeps.map_tasks`.  Each task is one LAMMPS run of
        ``run_kw.get("ranks", 1)`` ranks: workers × ranks should not exceed the cores.
    """
    gs = [check_gamma("gammas", float(g)) for g in np.atleast_1d(gammas)]
    ns = [check_positive_int("n_grains", int(n)) for n in np.atleast_1d(n_grains)]
    es = [float(e) for e in np.atleast_1d(restitutions)]
    if not gs or not ns or not es:
        raise ParameterError("gammas", gammas, "the grid must not be empty")
    spec_kw, run_kw = dict(spec_kw or {}), dict(run_kw or {})
    from dynsys.layer.lammps import LayerSpec

    for n, e in itertools.product(ns, es):  # validate every spec here, not in a worker
        LayerSpec(n_grains=n, restitution=e, **spec_kw)
    grid = list(itertools.product(gs, ns, es))
    done, todo, args = {}, [], []
    if store is not None:
        store = check_writable_folder("store", store)
        man = os.path.join(store, "sweep.json")
        want = {"grid": grid, "spec_kw": spec_kw, "run_kw": run_kw}
        if os.path.exists(man):
            with open(man, encoding="utf-8") as f:
                have = json.load(f)
            if not resume:
                raise ParameterError("store", store, "holds a layer sweep already: resume it (resume=True) or "
                                     "remove the folder; it is never overwritten")
            if json.loads(json.dumps(want)) != have:
                raise ParameterError("store", store, "cannot resume: the stored sweep has another grid or settings")
        else:
            atomic_write_text(man, json.dumps(want))
    for i, (g, n, e) in enumerate(grid):
        sp = None if store is None else os.path.join(store, f"task-{i:04d}.json")
        if sp is not None and os.path.exists(sp):
            with open(sp, encoding="utf-8") as f:
                done[i] = json.load(f)
            continue
        wd = None if store is None else os.path.join(store, f"task-{i:04d}")
        todo.append(i)
        args.append((g, n, e, spec_kw, run_kw, wd, sp))
    out = dict(done)

    def take(k, res):
        out[todo[k]] = res

    try:
        map_tasks(layer_task, args, executor=executor, workers=workers, progress=progress,
                  desc="LAMMPS layer sweep", unit="run", on_result=take)
    except KeyboardInterrupt as exc:
        # the pool's workers are stopped (SIGTERM): drop the outputs their LAMMPS runs had in flight
        from dynsys.layer.lammps.runner import clean_partial

        for a in args:
            if a[5] is not None and os.path.isdir(a[5]):
                clean_partial(a[5])
        note = (f"layer sweep interrupted: {len(out)} of {len(grid)} runs finished"
                + ("" if store is None else f", kept in {store}; resume with resume=True"))
        raise interrupted(exc, note) from None
    return [out[i] for i in range(len(grid))]
