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

Starts (``start``): ``"cold"`` (default) — the grains of :meth:`LayerSpec.diameters` on a
seeded jittered lattice, settled on the plate at rest for ``settle_s``; ``"hot"`` — the same
lattice with Gaussian velocities of ``hot_speed_m_s`` per component, not settled; a user's
LAMMPS data file (``data_file``, ``atom_style sphere``, driven as it is unless ``settle_s``
is given) or restart file (``restart_file``: a dynsys restart continues with the same
timestep numbering, so a run restarted from its own restart file equals the uninterrupted
run bit for bit on one rank).

Measurements: the per-step power sums and the state series of :mod:`~dynsys.layer.lammps.script`,
and a dump of every grain at every sample, reduced segment by segment by
:func:`dynsys.layer.observables.reduce_snapshots` (local temperature, velocity
distributions, profiles) into ``seg-NNNNNN.snap.npz``; the dumps are removed after
reduction unless ``dump=`` asks for the trajectory (then concatenated into that file, one
frame per sample, ``dump custom`` that OVITO reads).  More ``cycles`` on ``resume=True``
extend a finished run (its segments are a prefix of the longer run's).

Files (``work_dir``): the input of every segment (``*.in``), on every rank count; LAMMPS writes every output of a segment under a ``.part`` name;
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

__all__ = ["run_layer", "LammpsRun", "clean_partial", "LAUNCHERS", "STARTS", "DEFAULT_CYCLES", "DEFAULT_TRANSIENT",
           "SAMPLES_PER_CYCLE", "CHECKPOINT_EVERY", "SETTLE_S", "STOP_TIMEOUT_S", "SETTLED_KE_PER_GRAIN",
           "HOT_SPEED_M_S", "probe_state", "read_dump", "max_ranks"]

STARTS = ("cold", "hot")
HOT_SPEED_M_S: float = 0.3
"""Default standard deviation of the hot start's velocity components, m/s (≈ the plate's Aω at Γ = 4, 20 Hz)."""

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
_FORMAT = "dynsys-lammps-run-2"


@dataclasses.dataclass(frozen=True, kw_only=True)
class LammpsRun:
    """What one LAMMPS run of the layer measured (SI units; times in s since the drive began).

    Sample arrays (one entry per sample instant, ``samples_per_cycle`` per period, the first
    at the start of the drive): ``time``, ``plate_z`` (m), ``plate_v`` (m/s), ``com_z`` (m),
    ``com_vz`` (m/s), ``ke`` (translational kinetic energy, J), ``rke`` (rotational, J),
    ``temp_com`` and ``temp_com_z`` (Σ ½m|v − V|² and Σ ½m(v_z − V_z)², J, about the
    centre-of-mass velocity V: the *global* form), ``wall_contacts`` (grains touching the
    plate), ``wall_force`` (z force of the plate on the grains, N), ``top`` (highest grain, m),
    ``u_wall`` (elastic energy of the plate contacts, J), and the instantaneous powers
    ``p_in_now``, ``p_wall_now``, ``p_nc_now``, ``p_dn_now``, ``p_tw_now`` (W, below).

    Window arrays (``window_time`` of the window's end, averages over every step of the window
    ending at that sample; one entry fewer than the samples): ``p_in`` (plate power F_z u, W),
    ``p_wall`` (power of the plate forces and torques on the grains' translation and spin, W),
    ``p_nc`` (power of all non-gravitational forces and torques on the grains, W), ``p_dn``
    (dissipation of the plate contacts' normal damping from the damping law, W), ``p_tw``
    (power of the plate's tangential forces on translation and spin, W), ``f_wall_mean`` (N),
    ``contacts_mean``.

    Snapshot arrays (from the dump of every grain at every sample, reduced by
    :func:`dynsys.layer.observables.reduce_snapshots`; one entry per sample like ``time``):
    ``temp`` (the local temperature: Σ ½m r² about the local mean velocity, J, all
    components) and ``temp_z`` (its vertical part).  ``snapshots``: the
    :class:`~dynsys.layer.observables.SnapshotSums` of the measured periods (profiles,
    velocity distributions), None when not reduced.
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
    start: str
    time: np.ndarray
    plate_z: np.ndarray
    plate_v: np.ndarray
    com_z: np.ndarray
    com_vz: np.ndarray
    ke: np.ndarray
    rke: np.ndarray
    temp_com: np.ndarray
    temp_com_z: np.ndarray
    wall_contacts: np.ndarray
    wall_force: np.ndarray
    top: np.ndarray
    u_wall: np.ndarray
    p_in_now: np.ndarray
    p_wall_now: np.ndarray
    p_nc_now: np.ndarray
    p_dn_now: np.ndarray
    p_tw_now: np.ndarray
    window_time: np.ndarray
    p_in: np.ndarray
    p_wall: np.ndarray
    p_nc: np.ndarray
    p_dn: np.ndarray
    p_tw: np.ndarray
    f_wall_mean: np.ndarray
    contacts_mean: np.ndarray
    temp: np.ndarray
    temp_z: np.ndarray
    snapshots: object
    settled: dict
    n_grains_created: int
    segments_run: int
    segments_resumed: int
    elapsed_s: float
    lammps_version: int
    total_mass_kg: float = math.nan
    work_dir: str | None = None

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

    @property
    def profile(self) -> dict:
        """Mean profiles of the measured periods per slab above the plate (:meth:`SnapshotSums.profile`), or {}."""
        return {} if self.snapshots is None else self.snapshots.profile()

    def __repr__(self) -> str:
        return (f"LammpsRun(status={self.status!s}, Γ={self.drive.gamma:g}, N={self.spec.n_grains}, "
                f"e={self.spec.restitution:g}, cycles={self.cycles}+{self.transient}, ranks={self.ranks}, "
                f"{self.time.size} samples, elapsed {self.elapsed_s:.3g} s"
                + (f", message={self.message!r}" if self.message else "") + ")")


# -----------------------------------------------------------------------------


LAYER_SAMPLE_BYTES = 400
"""Memory of one stored sample of a run (its series of the state and the power, ~25 doubles, and the
per-period reductions), for the check before a run."""
GRAIN_BYTES = 2000
"""Memory of one grain: LAMMPS' per-atom arrays and neighbour lists, the generated start's line and
the snapshot reductions (an estimate for the check before a run)."""
SEGMENT_BYTES = 300
"""Memory of one segment's entry (the plan and the manifest)."""


def _check_length(transient, cycles, samples_per_cycle, checkpoint_every, n_grains):
    """Refuse before it starts a run that cannot fit in memory: its grains, and the segments and
    samples it keeps (naming ``transient`` or ``cycles``, whichever is larger).  A run longer than
    its budget is not refused: it stops at the budget with its finished segments, resumable."""
    from dynsys._limits import MEMORY_CHECK_MIN_BYTES, check_memory

    if n_grains * GRAIN_BYTES > MEMORY_CHECK_MIN_BYTES:
        check_memory("n_grains", n_grains, float(n_grains) * GRAIN_BYTES,
                     f"{float(n_grains):.3g} grains × {GRAIN_BYTES} B (LAMMPS' atoms and neighbour lists, the start data)")
    periods = float(transient) + float(cycles)
    arg, val = ("transient", transient) if transient > cycles else ("cycles", cycles)
    need = periods * samples_per_cycle * LAYER_SAMPLE_BYTES + periods / checkpoint_every * SEGMENT_BYTES
    if need > MEMORY_CHECK_MIN_BYTES:
        check_memory(arg, val, need, f"{periods:.3g} periods × {samples_per_cycle} samples × {LAYER_SAMPLE_BYTES} B and "
                     f"their segments of {checkpoint_every} periods")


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
    # without the split into transient and measured periods: a longer run extends a shorter one
    # (its segments are a prefix), and the measured window may move
    keep = {k: v for k, v in plan.items() if k not in ("cycles", "transient")}
    blob = json.dumps({"spec": spec.to_dict(), "drive": drive.to_dict(), "plan": keep}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _load_table(path: str) -> np.ndarray:
    a = np.loadtxt(path, comments="#", ndmin=2)
    return a


def read_dump(path: str):
    """The frames of a LAMMPS ``dump custom`` text file: a list of (timestep, {column: array}).

    Raises ValueError naming the file when a frame is malformed."""
    with open(path, encoding="utf-8") as f:
        lines = f.read().split("\n")
    frames, i = [], 0
    while i < len(lines) and lines[i].strip():  # bounded: one frame per pass
        if lines[i] != "ITEM: TIMESTEP" or not lines[i + 2].startswith("ITEM: NUMBER OF ATOMS"):
            raise ValueError(f"{path}: line {i + 1} does not start a dump frame")
        step = int(lines[i + 1])
        n = int(lines[i + 3])
        cols = lines[i + 8].split()[2:]
        if not lines[i + 8].startswith("ITEM: ATOMS"):
            raise ValueError(f"{path}: line {i + 9} is not the ATOMS header")
        block = np.array(" ".join(lines[i + 9:i + 9 + n]).split(), dtype=float)
        if block.size != n * len(cols):
            raise ValueError(f"{path}: frame at step {step} holds {block.size} numbers, not {n} x {len(cols)}")
        block = block.reshape(n, len(cols))
        frames.append((step, {c: block[:, j] for j, c in enumerate(cols)}))
        i += 9 + n
    return frames


def probe_state(path: str, kind: str) -> dict:
    """Grains, box and timestep of a LAMMPS ``kind`` = "data" or "restart" file (read in-process):
    ``n_grains``, ``box`` ((xlo, xhi), (ylo, yhi), (zlo, zhi)), ``periodic`` (the boundary flags),
    ``timestep``, ``mean_diameter_m``, ``diameter_range_m``, ``mean_density_kg_m3``, ``lowest_m``
    (lowest grain bottom z - r)."""
    lammps = _library.load_module()
    lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        for c in ("units si", "atom_style sphere", "atom_modify map array"):
            lmp.command(c)
        if kind == "data":  # a data file has no boundary: the run's (a restart keeps its own)
            lmp.command("boundary p p f")
        lmp.command(f"read_{kind} {path}")
        boxlo, boxhi, _xy, _yz, _xz, periodicity, _ = lmp.extract_box()
        n = int(lmp.get_natoms())
        if n == 0:
            raise ValueError("it holds no atoms")
        r = np.array(lmp.numpy.extract_atom("radius")[:n], dtype=float)
        m = np.array(lmp.numpy.extract_atom("rmass")[:n], dtype=float)
        x = np.array(lmp.numpy.extract_atom("x")[:n], dtype=float)
        step = int(lmp.extract_global("ntimestep"))
    finally:
        with contextlib.suppress(Exception):
            lmp.close()
    rho = m / (4.0 / 3.0 * math.pi * r**3)
    return {"n_grains": n, "box": [(float(boxlo[k]), float(boxhi[k])) for k in range(3)],
            "periodic": [bool(p) for p in periodicity], "timestep": step, "mean_diameter_m": float(2 * r.mean()),
            "diameter_range_m": (float(2 * r.min()), float(2 * r.max())), "mean_density_kg_m3": float(rho.mean()),
            "lowest_m": float(np.min(x[:, 2] - r))}


def max_ranks() -> int:
    """Cores this process may use (its CPU affinity): the cap of ``ranks`` without ``oversubscribe``."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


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
        atomic_write_text(os.path.join(self.cwd, f"{name}.in"), "\n".join(cmds) + "\n")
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


def _file_hash(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


START_OVERLAP = 0.05
"""Largest overlap of a start file's grain with the plate, in diameters, taken as a contact (more: below it)."""


def _check_start_file(argument: str, path, spec: LayerSpec, kind: str) -> tuple[str, dict]:
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ParameterError(argument, path, "is not a file")
    try:
        info = probe_state(os.path.abspath(path), kind)
    except Exception as exc:  # LAMMPS' own error, one line
        raise ParameterError(argument, path, f"LAMMPS cannot read it as a {kind} file: "
                             f"{str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__}") from None
    if info["n_grains"] != spec.n_grains:
        raise ParameterError(argument, path, f"holds {info['n_grains']} grains, the run asks for n_grains={spec.n_grains}")
    if not (info["periodic"][0] and info["periodic"][1]) or info["periodic"][2]:
        raise ParameterError(argument, path, "needs a box periodic in x and y and not in z (boundary p p f)")
    (x0, x1), (y0, y1), (z0, _z1) = info["box"]
    # a grain resting on the plate overlaps it by its contact's deformation (a settled layer's bottom grains by
    # ~0.2 % of d under the weight above them): up to START_OVERLAP of the diameter is a contact, more is a grain
    # below the plate
    if not z0 < 0.0 <= info["lowest_m"] + START_OVERLAP * spec.diameter_m:
        raise ParameterError(argument, path, "needs the plate plane z = 0 inside the box (zlo < 0) and every grain "
                             f"above it, overlapping it by at most {START_OVERLAP:g} of a diameter (lowest grain "
                             f"bottom at {info['lowest_m']:.6g} m)")
    if abs((x1 - x0) - spec.box_m) > 1e-9 * spec.box_m or abs((y1 - y0) - spec.box_m) > 1e-9 * spec.box_m:
        raise ParameterError(argument, path, f"has a lateral box {x1 - x0:.9g} x {y1 - y0:.9g} m; the spec's is "
                             f"{spec.box_m:.9g} m square (give box_side_m=)")
    return os.path.abspath(path), info


def run_layer(
    gamma: float,
    spec: LayerSpec,
    *,
    drive: Drive | None = None,
    cycles: int = DEFAULT_CYCLES,
    transient: int = DEFAULT_TRANSIENT,
    samples_per_cycle: int = SAMPLES_PER_CYCLE,
    checkpoint_every: int = CHECKPOINT_EVERY,
    settle_s: float | None = None,
    start: str = "cold",
    hot_speed_m_s: float | None = None,
    data_file=None,
    restart_file=None,
    dump=None,
    ranks: int = 1,
    oversubscribe: bool = False,
    launcher: str = "auto",
    work_dir=None,
    resume: bool = False,
    max_seconds: float | None = None,
    progress: bool | None = None,
    local_bins: int | None = None,
    resume_hint: str = "resume=True",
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
        :data:`DEFAULT_CYCLES`, :data:`DEFAULT_TRANSIENT`).  ``resume=True`` with more ``cycles``
        extends a finished run.
    samples_per_cycle : int, default :data:`SAMPLES_PER_CYCLE`
    checkpoint_every : int, default :data:`CHECKPOINT_EVERY`
        Plate periods per segment (one LAMMPS restart file each).
    settle_s : float, optional
        Settling time on the plate at rest before the drive, s (default :data:`SETTLE_S` for the
        cold start, 0 for the hot start and a ``data_file``; not used with ``restart_file``).
    start : {"cold", "hot"}, default "cold"
        The generated start (module docstring); not used with ``data_file`` or ``restart_file``.
    hot_speed_m_s : float, optional
        ``start="hot"``: standard deviation of the start velocities' components (default
        :data:`HOT_SPEED_M_S`).
    data_file, restart_file : str or os.PathLike, optional
        Start from a LAMMPS data file (``atom_style sphere``) or restart file instead (box
        periodic in x and y, the lateral side of ``spec``, the plate plane z = 0 below every grain).
    dump : str or os.PathLike, optional
        Write the trajectory there: one frame per sample, ``dump custom`` with the columns
        :data:`~dynsys.layer.lammps.script.DUMP_COLUMNS` (OVITO reads it).
    ranks : int, default 1
        MPI ranks (``ranks > 1`` runs ``mpiexec -n ranks lmp``); at most the cores available
        (:func:`max_ranks`) unless ``oversubscribe``.
    oversubscribe : bool
        Allow more ranks than cores (MPICH's ranks busy-wait: they then slow each other down).
    launcher : {"auto", "module", "mpiexec"}
        See the module docstring; ``"module"`` needs ``ranks == 1``.
    work_dir : str or os.PathLike, optional
        Folder of the inputs, restart files and raw outputs (locked while the run lasts); needed to
        resume.
    resume : bool
        Continue (or extend) the run in ``work_dir`` from its last complete segment (same parameters
        required); without it a ``work_dir`` holding a run is an error.
    max_seconds : float, optional
        Wall-clock bound: the run stops (status ``TIME_LIMIT``, resumable) when it is passed.
    progress : bool, optional
        A progress bar over the periods (default: when stderr is a terminal).
    local_bins : int, optional
        Equal-count height bins of the local mean velocity
        (:data:`dynsys.layer.observables.DEFAULT_LOCAL_BINS`).
    resume_hint : str, default "resume=True"
        How the caller resumes a run, for the messages (the command line passes ``"--resume"``).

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
    from dynsys.layer import observables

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
    start = check_choice("start", start, STARTS)
    ranks = check_positive_int("ranks", ranks)
    if ranks > max_ranks() and not oversubscribe:
        raise ParameterError("ranks", ranks, f"exceeds the {max_ranks()} cores available to this process "
                             "(oversubscribe=True, --oversubscribe, runs anyway; MPICH ranks busy-wait, so "
                             "more ranks than cores slow every rank down)")
    launcher = check_choice("launcher", launcher, LAUNCHERS)
    if launcher == "auto":
        launcher = "module" if ranks == 1 else "mpiexec"
    if launcher == "module" and ranks != 1:
        raise ParameterError("launcher", launcher, f"runs one rank in this process; ranks={ranks} needs 'mpiexec'")
    if data_file is not None and restart_file is not None:
        raise ParameterError("restart_file", restart_file, "a run starts from one file: data_file or restart_file")
    if (data_file is not None or restart_file is not None) and start != "cold":
        raise ParameterError("start", start, "is the generated start; a data or restart file is the start itself")
    if hot_speed_m_s is not None and start != "hot":
        raise ParameterError("hot_speed_m_s", hot_speed_m_s, "is used by start='hot' only")
    hot = 0.0
    if start == "hot":
        hot = check_positive("hot_speed_m_s", HOT_SPEED_M_S if hot_speed_m_s is None else hot_speed_m_s)
    if restart_file is not None and settle_s is not None:
        raise ParameterError("settle_s", settle_s, "is not used with restart_file (the restart is the settled state)")
    if settle_s is None:
        settle_s = SETTLE_S if (start == "cold" and data_file is None and restart_file is None) else 0.0
    settle_s = float(settle_s)
    if not (math.isfinite(settle_s) and settle_s >= 0.0):
        raise ParameterError("settle_s", settle_s, "must be a finite number of seconds >= 0")
    nbins = observables.DEFAULT_LOCAL_BINS if local_bins is None else check_positive_int("local_bins", local_bins)
    dump = None if dump is None else os.path.abspath(os.fspath(dump))
    if dump is not None:
        from dynsys._io import check_output_file

        check_output_file("dump", dump)
    from dynsys._budget import as_budget

    budget = as_budget(max_seconds)  # seconds, a shared Budget (the command line's), or None
    _library.load_module() if launcher == "module" else (_library.lmp_binary(), _library.mpiexec_binary())
    version = _library.lammps_version() if launcher == "module" else 0
    start_info: dict = {}
    if data_file is not None:
        data_file, start_info = _check_start_file("data_file", data_file, spec, "data")
    if restart_file is not None:
        restart_file, start_info = _check_start_file("restart_file", restart_file, spec, "restart")

    dt, spc = spec.timestep(drive.period_s)
    spc = -(-spc // samples_per_cycle) * samples_per_cycle  # whole samples per period
    dt = drive.period_s / spc
    _check_length(transient, cycles, samples_per_cycle, checkpoint_every, spec.n_grains)
    sps = spc // samples_per_cycle
    chunk = max(sps, (spc // 10) // sps * sps)
    settle_steps = int(math.ceil(settle_s / dt)) if settle_s > 0 else 0
    origin = 0
    if restart_file is not None and start_info["timestep"] % spc == 0:
        origin = start_info["timestep"]  # a dynsys restart: keep its numbering (the run continues bit for bit)
    top = script.box_top(spec, drive.amplitude_m, drive.gamma)
    kind = "restart" if restart_file is not None else "data" if data_file is not None else start
    plan = {"transient": transient, "samples_per_cycle": samples_per_cycle, "cycles": cycles,
            "checkpoint_every": checkpoint_every, "settle_steps": settle_steps, "ranks": ranks, "dt": dt,
            "launcher": launcher, "format": _FORMAT, "start": kind, "hot_speed_m_s": hot, "origin": origin,
            "local_bins": nbins,
            "start_file": None if kind in STARTS else _file_hash(data_file or restart_file)}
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
                                     f"resume it ({resume_hint}) or remove the folder; it is never overwritten")
            if man.get("key") != key:
                raise ParameterError("work_dir", folder, "cannot resume: the stored run has other parameters; "
                                     "remove the folder to start again")
            old = [tuple(x[:2]) for x in man.get("segments", [])]
            new = [tuple(x[:2]) for x in segs]
            common = min(len(old), len(new))
            if old[:common] != new[:common]:
                raise ParameterError("cycles", cycles, "cannot continue the stored run: its segments are not a prefix "
                                     "of this run's (give transient and cycles as multiples of checkpoint_every)")
        elif not own_tmp and os.listdir(folder) and set(os.listdir(folder)) - {os.path.basename(lock.path)}:
            raise ParameterError("work_dir", folder, "exists, is not empty and holds no LAMMPS run manifest")
        clean_partial(folder)

        def manifest(status, message=""):
            atomic_write_text(man_path, json.dumps({"key": key, "status": status, "message": message, "plan": plan,
                                                    "segments": [list(x) for x in segs], "spec": spec.to_dict(),
                                                    "drive": drive.to_dict()}, indent=1))

        manifest(Status.RUNNING.value)
        status, message = Status.COMPLETED, ""
        done = [i for i in range(len(segs)) if os.path.exists(os.path.join(folder, f"seg-{i:06d}.restart"))]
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
                if restart_file is not None:
                    shutil.copyfile(restart_file, os.path.join(folder, "settled.restart.part"))
                    atomic_write_text(os.path.join(folder, "settled.txt"), "nan nan {} nan nan\n".format(spec.n_grains))
                else:
                    if data_file is not None:
                        shutil.copyfile(data_file, os.path.join(folder, "start.data"))
                    else:
                        atomic_write_text(os.path.join(folder, "start.data"), script.start_data(spec, top=top,
                                                                                                hot_speed_m_s=hot))
                    cmds = script.settle_commands(spec, dt=dt, g=drive.g, settle_steps=settle_steps, data="start.data",
                                                  restart="settled.restart.part", ranks=ranks,
                                                  ke_file="settled.txt.part", steps_per_chunk=chunk)
                    run_seg(cmds, "settle")
                    os.replace(os.path.join(folder, "settled.txt.part"), os.path.join(folder, "settled.txt"))
                os.replace(os.path.join(folder, "settled.restart.part"), os.path.join(folder, "settled.restart"))
            for i, (c0, n, _measured) in enumerate(segs):
                if i < n_resumed:
                    continue
                name = f"seg-{i:06d}"
                prev = "settled.restart" if i == 0 else f"seg-{i - 1:06d}.restart"
                first = origin + c0 * spc
                cmds = script.drive_commands(
                    spec, dt=dt, g=drive.g, amplitude=drive.amplitude_m, period=drive.period_s, start_step=first,
                    steps=n * spc, steps_per_sample=sps, steps_per_chunk=chunk, restart_in=prev,
                    restart_out=f"{name}.restart.part", power_file=f"{name}.power.part",
                    state_file=f"{name}.state.part", dump_file=f"{name}.dump.part", ranks=ranks,
                    data_out=f"{name}.data.part")
                run_seg(cmds, name)
                for ext in ("power", "state", "dump", "data"):
                    os.replace(os.path.join(folder, f"{name}.{ext}.part"), os.path.join(folder, f"{name}.{ext}"))
                _reduce_segment(folder, name, spec, drive, first, dt, nbins=nbins, top=top,
                                keep_dump=dump is not None, origin=origin)
                if i > 0:  # only the end state is kept as a data file
                    with contextlib.suppress(OSError):
                        os.remove(os.path.join(folder, f"seg-{i - 1:06d}.data"))
                os.replace(os.path.join(folder, f"{name}.restart.part"), os.path.join(folder, f"{name}.restart"))
                segments_run += 1
                if bar is not None:
                    bar.update(n)
        except _Deadline:
            status, message = Status.TIME_LIMIT, (f"{budget.argument}={budget.max_seconds:g} s reached; the complete segments are kept"
                                                 + ("" if own_tmp else f" in {folder} ({resume_hint} continues)"))
        except _LammpsError as exc:
            status, message = Status.FAILED, str(exc)
        except KeyboardInterrupt as exc:
            clean_partial(folder)
            note = ("LAMMPS run interrupted: no rank left running, partial files removed; "
                    + ("nothing kept (pass work_dir= to make it resumable)" if own_tmp else
                       f"complete segments kept in {folder}; resume with {resume_hint}"))
            with contextlib.suppress(Exception):
                manifest(Status.INTERRUPTED.value)
            raise interrupted(exc, note) from None
        finally:
            if module is not None:
                module.close()
            if bar is not None:
                bar.close()
        clean_partial(folder)
        res = _collect(folder, spec, drive, segs, plan, status, message, spc, sps, segments_run, n_resumed,
                       _time.monotonic() - t0, version, launcher, None if own_tmp else folder)
        if dump is not None:
            res = _write_dump(folder, segs, dump, res)
        with contextlib.suppress(Exception):
            manifest(str(res.status), res.message)
        return res
    finally:
        if lock is not None:
            lock.release()
        if own_tmp:
            shutil.rmtree(folder, ignore_errors=True)


def _reduce_segment(folder, name, spec, drive, first, dt, *, nbins, top, keep_dump, origin):
    """The segment's dump reduced by :func:`dynsys.layer.observables.reduce_snapshots` into ``name.snap.npz``.

    The segment's last frame is the next segment's first (the same state, read back from the restart
    file): it is reduced on its own (``tail_*``), used only when this segment is the run's last, so
    that every sample comes from the same computation whether a run was restarted there or not.
    """
    from dynsys.layer import observables

    path = os.path.join(folder, f"{name}.dump")
    frames = read_dump(path)
    A, w = drive.amplitude_m, drive.omega
    kw = dict(nbins=nbins, slab_m=script.PROFILE_BIN_D * spec.diameter_m, height_m=top, area_m2=spec.box_m**2)

    def reduce(fr):
        steps = np.array([s for s, _ in fr], dtype=np.int64)
        vel = [np.stack([c["vx"], c["vy"], c["vz"]], axis=1) for _, c in fr]
        sums = observables.reduce_snapshots(
            ((c["z"], v, c["mass"], c["radius"]) for (_, c), v in zip(fr, vel)),
            plate_z=A * (1.0 - np.cos(w * (steps - first) * dt)), phase=w * (steps - origin) * dt, **kw)
        return steps, sums

    steps, sums = reduce(frames[:-1])
    tail_steps, tail = reduce(frames[-1:])
    tmp = os.path.join(folder, f"{name}.snap.part.npz")
    np.savez(tmp, steps=steps, **{k: getattr(sums, k) for k in ("temperature", "temperature_z", "temperature_com",
                                                                 "hist_z", "hist_h", "mom_z", "mom_h", "count",
                                                                 "volume", "energy", "energy_z")},
             slab_m=sums.slab_m, area=sums.area, snapshots=sums.snapshots, phase_snapshots=sums.phase_snapshots,
             total_mass_kg=float(np.sum(frames[0][1]["mass"])) if frames else math.nan,
             tail_steps=tail_steps, tail_temperature=tail.temperature, tail_temperature_z=tail.temperature_z)
    os.replace(tmp, os.path.join(folder, f"{name}.snap.npz"))
    if not keep_dump:
        os.remove(path)


def _load_snap(path):
    from dynsys.layer.observables import SnapshotSums

    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    steps = d.pop("steps")
    # files of format 2 before the tail (a segment's own first frame dropped instead of its last): None
    tail = (d["tail_steps"], d["tail_temperature"], d["tail_temperature_z"]) if "tail_steps" in d else None
    sums = SnapshotSums(**{k: d[k] for k in ("temperature", "temperature_z", "temperature_com", "hist_z", "hist_h",
                                             "mom_z", "mom_h", "count", "volume", "energy", "energy_z")},
                        slab_m=float(d["slab_m"]), area=float(d["area"]), snapshots=int(d["snapshots"]),
                        phase_snapshots=d["phase_snapshots"])
    return steps, sums, float(d.get("total_mass_kg", math.nan)), tail


def _add_sums(a, b):
    if a is None:
        return b
    from dynsys.layer.observables import SnapshotSums

    n = max(a.count.shape[1], b.count.shape[1])

    def pad(x):
        return np.pad(x, ((0, 0), (0, n - x.shape[1])))

    return SnapshotSums(temperature=np.r_[a.temperature, b.temperature],
                        temperature_z=np.r_[a.temperature_z, b.temperature_z],
                        temperature_com=np.r_[a.temperature_com, b.temperature_com], hist_z=a.hist_z + b.hist_z,
                        hist_h=a.hist_h + b.hist_h, mom_z=a.mom_z + b.mom_z, mom_h=a.mom_h + b.mom_h,
                        count=pad(a.count) + pad(b.count), volume=pad(a.volume) + pad(b.volume),
                        energy=pad(a.energy) + pad(b.energy), energy_z=pad(a.energy_z) + pad(b.energy_z),
                        slab_m=a.slab_m, area=a.area, snapshots=a.snapshots + b.snapshots,
                        phase_snapshots=a.phase_snapshots + b.phase_snapshots)


def _write_dump(folder, segs, path, res):
    """Concatenate the segments' dumps (each segment's first frame repeats the previous one's last) into ``path``."""
    from dynsys._io import atomic_open

    missing = [i for i in range(len(segs)) if os.path.exists(os.path.join(folder, f"seg-{i:06d}.restart"))
               and not os.path.exists(os.path.join(folder, f"seg-{i:06d}.dump"))]
    with atomic_open(path, "w") as out:
        last = None
        for i in range(len(segs)):
            p = os.path.join(folder, f"seg-{i:06d}.dump")
            if not os.path.exists(p):
                continue
            with open(p, encoding="utf-8") as f:
                text = f.read()
            if last is not None:
                head = f"ITEM: TIMESTEP\n{last}\n"
                if text.startswith(head):  # drop the repeated frame
                    k = text.find("ITEM: TIMESTEP", len(head))
                    text = text[k:] if k >= 0 else ""
            out.write(text)
            j = text.rfind("ITEM: TIMESTEP\n")
            if j >= 0:
                last = text[j + 15:text.index("\n", j + 15)]
    if missing:
        note = f"the dump lacks segments {missing} (run before dump= was asked for)"
        res = dataclasses.replace(res, message=(res.message + "; " if res.message else "") + note)
    return res


def _collect(folder, spec, drive, segs, plan, status, message, spc, sps, segments_run, n_resumed, elapsed, version,
             launcher, work_dir) -> LammpsRun:
    dt = plan["dt"]
    origin = plan["origin"]
    st_rows, pw_rows, temps, snaps = [], [], [], None
    total_mass = math.nan
    nst, npw = len(script.STATE_COLUMNS), len(script.POWER_COLUMNS)
    have = [i for i in range(len(segs)) if os.path.exists(os.path.join(folder, f"seg-{i:06d}.restart"))]
    while have and have[-1] != len(have) - 1:
        have.pop()
    for i in have:
        measured = segs[i][2]
        base = os.path.join(folder, f"seg-{i:06d}")
        st = _load_table(base + ".state")
        last = i == have[-1]
        steps, sums, mass, tail = _load_snap(base + ".snap.npz")
        # a segment's last sample is the next one's first, computed again after read_restart: the
        # next one's is kept (so a run restarted there has the same samples)
        if tail is None:  # the earlier layout: the segment's first sample dropped
            st_rows.append(st if i == 0 else st[1:])
        else:
            st_rows.append(st if last else st[:-1])
        pw_rows.append(_load_table(base + ".power"))
        if i == 0:
            total_mass = mass
        temps.append((steps, sums))
        if last and tail is not None:
            from dynsys.layer.observables import SnapshotSums

            temps.append((tail[0], SnapshotSums(temperature=tail[1], temperature_z=tail[2],
                                                temperature_com=np.zeros(tail[1].size), hist_z=np.zeros(0),
                                                hist_h=np.zeros(0), mom_z=np.zeros(3), mom_h=np.zeros(3),
                                                count=np.zeros((0, 0)), volume=np.zeros((0, 0)),
                                                energy=np.zeros((0, 0)), energy_z=np.zeros((0, 0)), slab_m=0.0,
                                                area=0.0, snapshots=0)))
        if measured:
            snaps = _add_sums(snaps, sums)
    settled = {}
    sp = os.path.join(folder, "settled.txt")
    if os.path.exists(sp):
        ke, rke, natoms, zc, zmax = np.loadtxt(sp, ndmin=1)[:5]
        mgd = spec.mass_kg * drive.g * spec.diameter_m
        settled = {"ke_per_grain_mgd": float(ke + rke) / max(1.0, natoms) / mgd, "com_z_m": float(zc),
                   "top_m": float(zmax), "n_grains": int(natoms), "settle_steps": plan["settle_steps"],
                   "start": plan["start"]}
        if (status == Status.COMPLETED and plan["start"] == "cold"
                and settled["ke_per_grain_mgd"] > SETTLED_KE_PER_GRAIN):
            message = (f"the layer had not settled before the drive: kinetic energy "
                       f"{settled['ke_per_grain_mgd']:.3g} m g d per grain > {SETTLED_KE_PER_GRAIN:g} "
                       "(raise settle_s)")
        if status == Status.COMPLETED and int(natoms) != spec.n_grains:
            status, message = Status.FAILED, f"LAMMPS holds {int(natoms)} of {spec.n_grains} grains"
    st = np.concatenate(st_rows) if st_rows else np.zeros((0, nst))
    pw = np.concatenate(pw_rows) if pw_rows else np.zeros((0, npw))
    if status == Status.COMPLETED and len(st_rows) < len(segs):
        status, message = Status.FAILED, "a segment's output is missing"
    tloc = np.concatenate([s.temperature for _, s in temps]) if temps else np.zeros(0)
    tlocz = np.concatenate([s.temperature_z for _, s in temps]) if temps else np.zeros(0)
    snap_steps = np.concatenate([s for s, _ in temps]) if temps else np.zeros(0, dtype=np.int64)
    if st.size and (snap_steps.size != st.shape[0] or np.any(snap_steps != st[:, 0].astype(np.int64))):
        status, message = Status.FAILED, "the dump's frames do not match the state samples"
    c = {k: (st[:, j] if st.size else np.zeros(0)) for j, k in enumerate(script.STATE_COLUMNS)}
    p = {k: (pw[:, j] if pw.size else np.zeros(0)) for j, k in enumerate(script.POWER_COLUMNS)}
    t = (c["step"] - origin) * dt
    return LammpsRun(
        spec=spec, drive=drive, status=status, message=message, cycles=plan["cycles"], transient=plan["transient"],
        samples_per_cycle=plan["samples_per_cycle"], dt=dt, steps_per_cycle=spc, ranks=plan["ranks"],
        launcher=launcher, start=plan["start"], time=t, plate_z=c["zw"], plate_v=c["vw"], com_z=c["zc"],
        com_vz=c["vzc"], ke=c["ke"], rke=c["rke"], temp_com=c["tg"], temp_com_z=c["tgz"], wall_contacts=c["nwc"],
        wall_force=c["fwz"], top=c["zmax"], u_wall=c["uwall"], p_in_now=c["pin"], p_wall_now=c["pwall"],
        p_nc_now=c["pnc"], p_dn_now=c["pdn"], p_tw_now=c["ptw"],
        window_time=(p["step"] - origin) * dt, p_in=p["pin"], p_wall=p["pwall"], p_nc=p["pnc"], p_dn=p["pdn"],
        p_tw=p["ptw"], f_wall_mean=p["fwz"], contacts_mean=p["nwc"], temp=tloc, temp_z=tlocz, snapshots=snaps,
        settled=settled, n_grains_created=int(settled.get("n_grains", 0)), segments_run=segments_run,
        segments_resumed=n_resumed, elapsed_s=elapsed, lammps_version=version, total_mass_kg=total_mass,
        work_dir=work_dir,
    )
