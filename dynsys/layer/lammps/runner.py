"""Running a layer on LAMMPS: segments, restart files, ranks, interrupts, bounds.

:func:`run_layer` settles N spheres on the plate at rest, then drives the plate for
``transient + cycles`` periods in segments of ``checkpoint_every`` periods.  Every
segment starts from the restart file of the one before, so a run that was interrupted
and resumed executes exactly the commands an uninterrupted one does.

Where it runs (``launcher``):

``"module"`` (default for one rank)
    In this process, through the ``lammps`` Python module (commands one by one, the
    ``run`` of a segment cut into pieces of a tenth of a period: an interrupt or the
    wall-clock bound is answered between two pieces).
``"mpiexec"`` (default for ``ranks > 1``)
    ``mpiexec -n K lmp -in seg-NNNNNN.in``, one child process group per segment, in its
    own session (a terminal's Ctrl-C reaches only this process, which then stops the
    group: SIGTERM, SIGKILL after :data:`STOP_TIMEOUT_S`).  The child dies with this
    process (``PR_SET_PDEATHSIG``) even if this one is killed.

Files (``work_dir``): LAMMPS writes every output of a segment under a ``.part`` name;
only when the segment has finished are they renamed to their final names, the restart
file last (a segment whose restart file exists is complete).  An interrupt removes the
``.part`` files of the segment in flight; ``resume=True`` continues from the last
complete segment.  Without ``work_dir`` the run uses a temporary folder, removed at the end.
"""

from __future__ import annotations

import contextlib
import dataclasses
import glob
import hashlib
import json
import math
import os
import shutil
import signal
import subprocess
import tempfile
import time as _time

import numpy as np

from dynsys._interrupt import interrupted, register_children, unregister_children
from dynsys._io import FolderLock, atomic_write_text, check_writable_folder, remove_temporaries
from dynsys._progress import progress_bar
from dynsys._validate import ParameterError, check_choice, check_nonnegative_int, check_positive, check_positive_int
from dynsys.config.params import Drive
from dynsys.layer.lammps import _library, script
from dynsys.layer.lammps.spec import LayerSpec
from dynsys.model.records import Status

__all__ = ["run_layer", "LammpsRun", "clean_partial", "LAUNCHERS", "DEFAULT_CYCLES", "DEFAULT_TRANSIENT", "SAMPLES_PER_CYCLE",
           "CHECKPOINT_EVERY", "SETTLE_S", "STOP_TIMEOUT_S", "SETTLED_KE_PER_GRAIN"]

LAUNCHERS = ("auto", "module", "mpiexec")
DEFAULT_CYCLES: int = 10
"""Driven plate periods measured by default (after the transient)."""
DEFAULT_TRANSIENT: int = 10
"""Driven plate periods discarded by default."""
SAMPLES_PER_CYCLE: int = 50
"""Samples of the state (and windows of the per-step power sums) per plate period."""
CHECKPOINT_EVERY: int = 5
"""Plate periods per segment (one restart file each)."""
SETTLE_S: float = 0.3
"""Settling time before the drive, s (viscous damping for its first 3/4)."""
SETTLED_KE_PER_GRAIN: float = 1e-3
"""Kinetic energy per grain, in units of m g d, below which the layer counts as settled."""
STOP_TIMEOUT_S: float = 3.0
"""Seconds an mpiexec group gets after SIGTERM before SIGKILL."""
_FORMAT = "dynsys-lammps-run-1"


@dataclasses.dataclass(frozen=True, kw_only=True)
class LammpsRun:
    """What one LAMMPS run of the layer measured (SI units; times in s since the drive began).

    Sample arrays (one entry per sample instant, ``samples_per_cycle`` per period, the first
    at the start of the drive): ``time``, ``plate_z`` (m), ``plate_v`` (m/s), ``com_z`` (m),
    ``com_vz`` (m/s), ``ke`` (translational kinetic energy, J), ``rke`` (rotational, J),
    ``temp`` and ``temp_z`` (Σ ½m|v − V|² and Σ ½m(v_z − V_z)², J, about the
    centre-of-mass velocity V), ``wall_contacts`` (grains touching the plate),
    ``wall_force`` (z force of the plate on the grains, N), ``top`` (highest grain, m),
    ``p_in_now``, ``p_wall_now``, ``p_nc_now`` (the powers below at the instant, W).

    Window arrays (``time`` of the window's end, averages over every step of the window
    ending at that sample; one entry fewer than the samples): ``p_in`` (plate power
    F_z u, W), ``p_wall`` (power of the plate forces on the grains' velocities, W),
    ``p_nc`` (power of all non-gravitational forces and torques on the grains, W),
    ``f_wall_mean`` (N), ``contacts_mean``.

    ``profile``: the height profile over the measured periods (dict of arrays:
    ``height`` above the plate (m, bin centres), ``count`` (mean grains in the bin),
    ``temp`` and ``temp_z`` (mean ½m|v − V|², ½m(v_z − V_z)² per grain in the bin, J)).
    """

    spec: LayerSpec
    drive: Drive
    status: Status
    message: str
    cycles: int
    transient: int
    samples_per_cycle: int
    dt: float
    steps_per_cycle: int
    ranks: int
    launcher: str
    time: np.ndarray
    plate_z: np.ndarray
    plate_v: np.ndarray
    com_z: np.ndarray
    com_vz: np.ndarray
    ke: np.ndarray
    rke: np.ndarray
    temp: np.ndarray
    temp_z: np.ndarray
    wall_contacts: np.ndarray
    wall_force: np.ndarray
    top: np.ndarray
    p_in_now: np.ndarray
    p_wall_now: np.ndarray
    p_nc_now: np.ndarray
    window_time: np.ndarray
    p_in: np.ndarray
    p_wall: np.ndarray
    p_nc: np.ndarray
    f_wall_mean: np.ndarray
    contacts_mean: np.ndarray
    profile: dict
    settled: dict
    n_grains_created: int
    segments_run: int
    segments_resumed: int
    elapsed_s: float
    lammps_version: int

    @property
    def ok(self) -> bool:
        return self.status == Status.COMPLETED

    @property
    def steps(self) -> int:
        """Driven time steps computed (all segments, resumed ones included)."""
        return int(round(self.time[-1] / self.dt)) if self.time.size else 0

    @property
    def phase(self) -> np.ndarray:
        """Plate phase τ = ωt − π/2 of the samples (dynsys' A sin τ plate), rad, unwrapped."""
        return self.drive.omega * self.time - 0.5 * math.pi

    @property
    def measured(self) -> np.ndarray:
        """Boolean mask of the samples after the transient (the measured periods, ends included)."""
        return self.time >= self.transient * self.drive.period_s - 0.25 * self.dt

    def __repr__(self) -> str:
        return (f"LammpsRun(status={self.status!s}, Γ={self.drive.gamma:g}, N={self.spec.n_grains}, "
                f"e={self.spec.restitution:g}, cycles={self.cycles}+{self.transient}, ranks={self.ranks}, "
                f"{self.time.size} samples, elapsed {self.elapsed_s:.3g} s"
                + (f", message={self.message!r}" if self.message else "") + ")")


# -----------------------------------------------------------------------------


def _segments(transient: int, cycles: int, every: int) -> list[tuple[int, int, bool]]:
    """(first period, periods, measured?) of each segment; the transient ends on a segment boundary."""
    out, c = [], 0
    for total, measured in ((transient, False), (cycles, True)):
        end = c + total
        while c < end:  # bounded: one segment per pass
            n = min(every, end - c)
            out.append((c, n, measured))
            c += n
    return out


def _key(spec, drive, plan) -> str:
    blob = json.dumps({"spec": spec.to_dict(), "drive": drive.to_dict(), "plan": plan}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _load_table(path: str) -> np.ndarray:
    a = np.loadtxt(path, comments="#", ndmin=2)
    return a


def _load_profile(path: str) -> np.ndarray | None:
    """The last block of a ``fix ave/chunk`` file: rows (chunk, count, values...)."""
    with open(path, encoding="utf-8") as f:
        lines = [ln.split() for ln in f if ln.strip() and not ln.startswith("#")]
    i, last = 0, None
    while i < len(lines):  # bounded: blocks of 1 + n lines
        n = int(lines[i][1])
        last = np.array(lines[i + 1:i + 1 + n], dtype=float)
        i += 1 + n
    return last


def _deathsig():  # pragma: no cover - runs in the child before exec
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})  # the parent holds them back
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def _stop_group(proc: subprocess.Popen) -> None:
    """SIGTERM the child's process group, SIGKILL after :data:`STOP_TIMEOUT_S`; reap it."""
    if proc.poll() is None:
        with contextlib.suppress(OSError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            pass
    with contextlib.suppress(OSError):
        os.killpg(proc.pid, signal.SIGKILL)  # stragglers of the group (ranks, proxies)
    with contextlib.suppress(Exception):
        proc.wait(STOP_TIMEOUT_S)


class _Deadline(Exception):
    pass


class _LammpsError(Exception):
    pass


class _Module:
    """One in-process LAMMPS instance for a whole run: each segment begins with ``clear``
    (a fresh instance per segment leaves LAMMPS' neighbour binning intermittently broken,
    "box size << cutoff", when several instances live one after another in a process)."""

    def __init__(self, cwd: str, deadline: float | None):
        self.cwd, self.deadline, self.lmp = cwd, deadline, None

    def __call__(self, cmds: list[str], name: str) -> None:
        lammps = _library.load_module()
        old = os.getcwd()
        os.chdir(self.cwd)
        try:
            if self.lmp is None:
                self.lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
            else:
                self.lmp.command("clear")
            for c in cmds:
                if self.deadline is not None and c.startswith("run ") and _time.monotonic() > self.deadline:
                    raise _Deadline()
                try:
                    self.lmp.command(c)
                except Exception as exc:  # the lammps module raises Exception on a LAMMPS error
                    raise _LammpsError(f"LAMMPS error in {c.split()[0]!r}: {exc}") from None
        finally:
            os.chdir(old)

    def close(self):
        if self.lmp is not None:
            with contextlib.suppress(Exception):
                self.lmp.close()
            self.lmp = None


def _run_mpiexec(cmds: list[str], cwd: str, name: str, ranks: int, deadline: float | None) -> None:
    inp = os.path.join(cwd, f"{name}.in")
    atomic_write_text(inp, "\n".join(cmds) + "\n")
    argv = [_library.mpiexec_binary(), "-n", str(ranks), _library.lmp_binary(), "-in", os.path.basename(inp),
            "-log", f"{name}.log.part", "-screen", "none", "-nocite"]
    # an interrupt between starting mpiexec and watching it would leave it running unseen: SIGINT and
    # SIGTERM are held back (and then delivered) until the child is registered and watched
    held = {signal.SIGINT, signal.SIGTERM}
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    proc = None
    try:
        proc = subprocess.Popen(argv, cwd=cwd, env=_library.child_environment(), stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
                                preexec_fn=_deathsig)
        register_children([proc.pid])
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        while True:  # bounded by the deadline (or the child's end)
            try:
                proc.wait(0.2)
                break
            except subprocess.TimeoutExpired:
                if deadline is not None and _time.monotonic() > deadline:
                    raise _Deadline() from None
    except BaseException:
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        if proc is not None:
            _stop_group(proc)
        raise
    finally:
        if proc is not None:
            unregister_children([proc.pid])
    if proc.returncode != 0:
        err = (proc.stderr.read() or b"").decode(errors="replace").strip().splitlines() if proc.stderr else []
        log = os.path.join(cwd, f"{name}.log.part")
        lines = []
        with contextlib.suppress(OSError):
            with open(log, encoding="utf-8", errors="replace") as f:
                lines = [ln.strip() for ln in f if "ERROR" in ln]
        why = (lines or err or [f"exit status {proc.returncode}"])[-1]
        raise _LammpsError(f"mpiexec -n {ranks} lmp failed: {why}")
    if proc.stderr:
        proc.stderr.close()
    with contextlib.suppress(OSError):
        os.replace(os.path.join(cwd, f"{name}.log.part"), os.path.join(cwd, f"{name}.log"))


def clean_partial(folder: str) -> None:
    """Remove the ``.part`` outputs of an unfinished segment (and dynsys temporaries) from ``folder``."""
    for p in glob.glob(os.path.join(folder, "*.part")):
        with contextlib.suppress(OSError):
            os.remove(p)
    remove_temporaries(folder)


def run_layer(
    gamma: float,
    spec: LayerSpec,
    *,
    drive: Drive | None = None,
    cycles: int = DEFAULT_CYCLES,
    transient: int = DEFAULT_TRANSIENT,
    samples_per_cycle: int = SAMPLES_PER_CYCLE,
    checkpoint_every: int = CHECKPOINT_EVERY,
    settle_s: float = SETTLE_S,
    ranks: int = 1,
    launcher: str = "auto",
    work_dir=None,
    resume: bool = False,
    max_seconds: float | None = None,
    progress: bool | None = None,
) -> LammpsRun:
    """Drive a layer of ``spec.n_grains`` spheres at Γ on LAMMPS and return what it measured.

    Parameters
    ----------
    gamma : float
        Γ = 4π²f²A/g (> 1); the drive's frequency and g come from ``drive`` (default 20 Hz,
        9.80665 m/s²; a given ``drive`` must have this Γ).
    spec : LayerSpec
        Grains, contact law, box, seed.
    cycles, transient : int
        Driven plate periods measured, and discarded before (default
        :data:`DEFAULT_CYCLES`, :data:`DEFAULT_TRANSIENT`).
    samples_per_cycle : int, default :data:`SAMPLES_PER_CYCLE`
    checkpoint_every : int, default :data:`CHECKPOINT_EVERY`
        Plate periods per segment (one LAMMPS restart file each).
    settle_s : float, default :data:`SETTLE_S`
        Settling time on the plate at rest before the drive, s.
    ranks : int, default 1
        MPI ranks (``ranks > 1`` runs ``mpiexec -n ranks lmp``).
    launcher : {"auto", "module", "mpiexec"}
        See the module docstring; ``"module"`` needs ``ranks == 1``.
    work_dir : str or os.PathLike, optional
        Folder of the restart files and raw outputs (locked while the run lasts); needed to resume.
    resume : bool
        Continue the run in ``work_dir`` from its last complete segment (same parameters
        required); without it a ``work_dir`` holding a run is an error.
    max_seconds : float, optional
        Wall-clock bound: the run stops (status ``TIME_LIMIT``, resumable) when it is passed.
    progress : bool, optional
        A progress bar over the periods (default: when stderr is a terminal).

    Returns
    -------
    LammpsRun

    Raises
    ------
    ParameterError
        Bad arguments (one line naming the argument); the extra ``dynsys[lammps]`` missing.
    dynsys._interrupt.Interrupted
        On SIGINT/SIGTERM: no LAMMPS process is left, no partial file; its notes say what was kept.
    """
    if not isinstance(spec, LayerSpec):
        raise ParameterError("spec", spec, "must be a dynsys.layer.lammps.LayerSpec")
    if drive is None:
        drive = Drive(gamma=gamma)
    elif not isinstance(drive, Drive) or drive.gamma != gamma:
        raise ParameterError("drive", drive, f"must be a dynsys.Drive with gamma={gamma!r}")
    cycles = check_positive_int("cycles", cycles)
    transient = check_nonnegative_int("transient", transient)
    samples_per_cycle = check_positive_int("samples_per_cycle", samples_per_cycle)
    checkpoint_every = check_positive_int("checkpoint_every", checkpoint_every)
    settle_s = check_positive("settle_s", settle_s)
    ranks = check_positive_int("ranks", ranks)
    launcher = check_choice("launcher", launcher, LAUNCHERS)
    if launcher == "auto":
        launcher = "module" if ranks == 1 else "mpiexec"
    if launcher == "module" and ranks != 1:
        raise ParameterError("launcher", launcher, f"runs one rank in this process; ranks={ranks} needs 'mpiexec'")
    from dynsys._budget import as_budget

    budget = as_budget(max_seconds)  # seconds, a shared Budget (the command line's), or None
    _library.load_module() if launcher == "module" else (_library.lmp_binary(), _library.mpiexec_binary())
    version = _library.lammps_version() if launcher == "module" else 0

    dt, spc = spec.timestep(drive.period_s)
    spc = -(-spc // samples_per_cycle) * samples_per_cycle  # whole samples per period
    dt = drive.period_s / spc
    sps = spc // samples_per_cycle
    chunk = max(sps, (spc // 10) // sps * sps)
    settle_steps = max(10, int(math.ceil(settle_s / dt)))
    plan = {"cycles": cycles, "transient": transient, "samples_per_cycle": samples_per_cycle,
            "checkpoint_every": checkpoint_every, "settle_steps": settle_steps, "ranks": ranks, "dt": dt,
            "launcher": launcher, "format": _FORMAT}
    segs = _segments(transient, cycles, checkpoint_every)

    t0 = _time.monotonic()
    deadline = t0 + budget.remaining() if budget.limited else None
    own_tmp = work_dir is None
    folder = tempfile.mkdtemp(prefix="dynsys-lammps-") if own_tmp else check_writable_folder("work_dir", work_dir)
    lock = None if own_tmp else FolderLock("work_dir", folder, what=f"dynsys LAMMPS layer run Γ={gamma:g}")
    try:
        if lock is not None:
            lock.acquire()
        man_path = os.path.join(folder, "manifest.json")
        key = _key(spec, drive, plan)
        if os.path.exists(man_path):
            with open(man_path, encoding="utf-8") as f:
                man = json.load(f)
            if not resume:
                raise ParameterError("work_dir", folder, f"holds a LAMMPS run already (status {man.get('status')}): "
                                     "resume it (resume=True, --resume) or remove the folder; it is never overwritten")
            if man.get("key") != key:
                raise ParameterError("work_dir", folder, "cannot resume: the stored run has other parameters; "
                                     "remove the folder to start again")
        elif not own_tmp and os.listdir(folder) and set(os.listdir(folder)) - {os.path.basename(lock.path)}:
            raise ParameterError("work_dir", folder, "exists, is not empty and holds no LAMMPS run manifest")
        clean_partial(folder)
        atomic_write_text(man_path, json.dumps({"key": key, "status": Status.RUNNING.value, "plan": plan,
                                                "spec": spec.to_dict(), "drive": drive.to_dict()}, indent=1))
        status, message = Status.COMPLETED, ""
        done = [i for i in range(len(segs)) if os.path.exists(os.path.join(folder, f"seg-{i:06d}.restart"))]
        n_resumed = 0
        while done and done[-1] != len(done) - 1:  # keep the complete prefix only
            done.pop()
        n_resumed = len(done)
        have_settled = os.path.exists(os.path.join(folder, "settled.restart"))
        bar = progress_bar(progress, total=transient + cycles, desc=f"LAMMPS layer Γ={gamma:g}", unit="period")
        if bar is not None and n_resumed:
            bar.update(sum(segs[i][1] for i in done))
        module = _Module(folder, deadline) if launcher == "module" else None
        run_seg = module if module is not None else (lambda cmds, name: _run_mpiexec(cmds, folder, name, ranks,
                                                                                       deadline))
        segments_run = 0
        try:
            if not have_settled:
                cmds = script.settle_commands(spec, dt=dt, g=drive.g, settle_steps=settle_steps,
                                              restart="settled.restart.part", ranks=ranks, ke_file="settled.txt.part",
                                              top=script.box_top(spec, drive.amplitude_m, drive.gamma))
                run_seg(cmds, "settle")
                os.replace(os.path.join(folder, "settled.txt.part"), os.path.join(folder, "settled.txt"))
                os.replace(os.path.join(folder, "settled.restart.part"), os.path.join(folder, "settled.restart"))
            for i, (c0, n, measured) in enumerate(segs):
                if i < n_resumed:
                    continue
                name = f"seg-{i:06d}"
                prev = "settled.restart" if i == 0 else f"seg-{i - 1:06d}.restart"
                cmds = script.drive_commands(
                    spec, dt=dt, g=drive.g, amplitude=drive.amplitude_m, period=drive.period_s, start_step=c0 * spc,
                    steps=n * spc, steps_per_sample=sps, steps_per_chunk=chunk, restart_in=prev,
                    restart_out=f"{name}.restart.part", power_file=f"{name}.power.part",
                    state_file=f"{name}.state.part", profile_file=f"{name}.profile.part" if measured else None,
                    steps_per_cycle=spc, ranks=ranks, top=script.box_top(spec, drive.amplitude_m, drive.gamma))
                run_seg(cmds, name)
                for ext in ("power", "state") + (("profile",) if measured else ()):
                    os.replace(os.path.join(folder, f"{name}.{ext}.part"), os.path.join(folder, f"{name}.{ext}.txt"))
                os.replace(os.path.join(folder, f"{name}.restart.part"), os.path.join(folder, f"{name}.restart"))
                segments_run += 1
                if bar is not None:
                    bar.update(n)
        except _Deadline:
            status, message = Status.TIME_LIMIT, (f"{budget.argument}={budget.max_seconds:g} s reached; the complete segments are kept"
                                                 + ("" if own_tmp else f" in {folder} (resume=True continues)"))
        except _LammpsError as exc:
            status, message = Status.FAILED, str(exc)
        except KeyboardInterrupt as exc:
            clean_partial(folder)
            note = ("LAMMPS run interrupted: no rank left running, partial files removed; "
                    + ("nothing kept (pass work_dir= to make it resumable)" if own_tmp else
                       f"complete segments kept in {folder}; resume with resume=True"))
            with contextlib.suppress(Exception):
                atomic_write_text(man_path, json.dumps({"key": key, "status": Status.INTERRUPTED.value, "plan": plan,
                                                        "spec": spec.to_dict(), "drive": drive.to_dict()}, indent=1))
            raise interrupted(exc, note) from None
        finally:
            if module is not None:
                module.close()
            if bar is not None:
                bar.close()
        clean_partial(folder)
        res = _collect(folder, spec, drive, segs, plan, status, message, spc, sps, segments_run, n_resumed,
                       _time.monotonic() - t0, version, launcher)
        with contextlib.suppress(Exception):
            atomic_write_text(man_path, json.dumps({"key": key, "status": str(res.status), "message": res.message,
                                                    "plan": plan, "spec": spec.to_dict(),
                                                    "drive": drive.to_dict()}, indent=1))
        return res
    finally:
        if lock is not None:
            lock.release()
        if own_tmp:
            shutil.rmtree(folder, ignore_errors=True)


def _collect(folder, spec, drive, segs, plan, status, message, spc, sps, segments_run, n_resumed, elapsed, version,
             launcher) -> LammpsRun:
    dt = plan["dt"]
    st_rows, pw_rows, prof = [], [], []
    for i, (_c0, _n, measured) in enumerate(segs):
        base = os.path.join(folder, f"seg-{i:06d}")
        if not os.path.exists(base + ".restart"):
            break
        st_rows.append(_load_table(base + ".state.txt"))
        pw_rows.append(_load_table(base + ".power.txt"))
        if measured:
            p = _load_profile(base + ".profile.txt")
            if p is not None:
                prof.append((_n, p))
    settled = {}
    sp = os.path.join(folder, "settled.txt")
    if os.path.exists(sp):
        ke, rke, natoms, zc, zmax = np.loadtxt(sp, ndmin=1)[:5]
        mgd = spec.mass_kg * drive.g * spec.diameter_m
        settled = {"ke_per_grain_mgd": float(ke + rke) / max(1.0, natoms) / mgd, "com_z_m": float(zc),
                   "top_m": float(zmax), "n_grains": int(natoms)}
        if status == Status.COMPLETED and settled["ke_per_grain_mgd"] > SETTLED_KE_PER_GRAIN:
            message = (f"the layer had not settled before the drive: kinetic energy "
                       f"{settled['ke_per_grain_mgd']:.3g} m g d per grain > {SETTLED_KE_PER_GRAIN:g} "
                       "(raise settle_s)")
        if status == Status.COMPLETED and int(natoms) != spec.n_grains:
            status, message = Status.FAILED, (f"LAMMPS placed {int(natoms)} of {spec.n_grains} grains "
                                              "(insertion region too full)")
    empty = np.zeros((0, 15))
    st = np.concatenate(st_rows) if st_rows else empty
    if st.size:
        _, first = np.unique(st[:, 0], return_index=True)  # a segment's first sample repeats the last one
        st = st[np.sort(first)]
    pw = np.concatenate(pw_rows) if pw_rows else np.zeros((0, 6))
    profile = {}
    if prof:
        w = np.array([n for n, _ in prof], dtype=float)
        rows = [p for _, p in prof]
        nb = min(r.shape[0] for r in rows)
        count = sum(wi * r[:nb, 1] for wi, r in zip(w, rows)) / w.sum()
        with np.errstate(invalid="ignore", divide="ignore"):
            tk = sum(wi * r[:nb, 1] * r[:nb, 2] for wi, r in zip(w, rows)) / (w.sum() * count)
            tkz = sum(wi * r[:nb, 1] * r[:nb, 3] for wi, r in zip(w, rows)) / (w.sum() * count)
        binw = script.PROFILE_BIN_D * spec.diameter_m
        profile = {"height": (np.arange(nb) + 0.5) * binw, "count": count, "temp": np.where(count > 0, tk, np.nan),
                   "temp_z": np.where(count > 0, tkz, np.nan), "bin_m": binw}
    if status == Status.COMPLETED and len(st_rows) < len(segs):
        status, message = Status.FAILED, "a segment's output is missing"
    t = st[:, 0] * dt
    col = lambda j: st[:, j] if st.size else np.zeros(0)  # noqa: E731
    return LammpsRun(
        spec=spec, drive=drive, status=status, message=message, cycles=plan["cycles"], transient=plan["transient"],
        samples_per_cycle=plan["samples_per_cycle"], dt=dt, steps_per_cycle=spc, ranks=plan["ranks"],
        launcher=launcher, time=t, plate_z=col(1), plate_v=col(2), com_z=col(3), com_vz=col(4), ke=col(5),
        rke=col(6), temp=col(7), temp_z=col(8), wall_contacts=col(9), wall_force=col(10), top=col(11),
        p_in_now=col(12), p_wall_now=col(13), p_nc_now=col(14),
        window_time=pw[:, 0] * dt if pw.size else np.zeros(0), p_in=pw[:, 1] if pw.size else np.zeros(0),
        p_wall=pw[:, 2] if pw.size else np.zeros(0), p_nc=pw[:, 3] if pw.size else np.zeros(0),
        f_wall_mean=pw[:, 4] if pw.size else np.zeros(0), contacts_mean=pw[:, 5] if pw.size else np.zeros(0),
        profile=profile, settled=settled, n_grains_created=int(settled.get("n_grains", 0)),
        segments_run=segments_run, segments_resumed=n_resumed, elapsed_s=elapsed, lammps_version=version,
    )
