"""Finding LAMMPS: the ``lammps`` Python module, the ``lmp`` executable and ``mpiexec``.

The optional extra ``dynsys[lammps]`` installs the ``lammps`` wheel (GRANULAR and
OPENMP built in) and the ``mpich`` wheel.  The ``lammps`` wheel's shared library
is linked against the MPICH wheel's ``libmpi.so.12`` without an rpath, so the MPI
library is loaded first, with ``RTLD_GLOBAL``, from the ``mpich`` distribution's own
file list (:func:`load_module`).  The ``lmp`` binary and ``mpiexec`` run as child
processes with ``LD_LIBRARY_PATH`` pointing at that folder (:func:`child_environment`).

Without the extra every entry point fails with one line naming it
(:class:`LammpsMissing`, a :class:`dynsys._validate.ParameterError`).
"""

from __future__ import annotations

import ctypes
import functools
import os
import shutil

from dynsys._validate import ParameterError

__all__ = ["EXTRA", "LammpsMissing", "mpi_library", "load_module", "lmp_binary", "mpiexec_binary",
           "child_environment", "lammps_version", "available"]

EXTRA = "dynsys[lammps]"
"""The optional extra that installs LAMMPS (``pip install 'dynsys[lammps]'``)."""

_HINT = f"the LAMMPS engine needs the optional extra: pip install '{EXTRA}' (the lammps and mpich wheels)"


class LammpsMissing(ParameterError):
    """LAMMPS (or its MPI) is not installed; the message names the extra."""

    def __init__(self, what: str):
        super().__init__("engine", "lammps", f"{what}: {_HINT}")


def _dist_file(dist: str, predicate) -> str | None:
    from importlib import metadata

    try:
        files = metadata.files(dist) or []
    except metadata.PackageNotFoundError:
        return None
    for f in files:
        if predicate(str(f)):
            p = str(f.locate())
            if os.path.exists(p):
                return os.path.realpath(p)
    return None


@functools.cache
def mpi_library() -> str:
    """Path of the MPICH wheel's ``libmpi.so.12`` (:class:`LammpsMissing` without it)."""
    p = _dist_file("mpich", lambda s: os.path.basename(s) == "libmpi.so.12")
    if p is None:
        raise LammpsMissing("the mpich wheel (libmpi.so.12) is not installed")
    return p


@functools.cache
def load_module():
    """The ``lammps`` Python module, its MPI library loaded first (``RTLD_GLOBAL``)."""
    ctypes.CDLL(mpi_library(), mode=ctypes.RTLD_GLOBAL)
    try:
        import lammps
    except ImportError:
        raise LammpsMissing("the lammps Python module is not installed") from None
    return lammps


@functools.cache
def lmp_binary() -> str:
    """The ``lmp`` executable shipped inside the lammps wheel (not its Python wrapper script)."""
    p = _dist_file("lammps", lambda s: s.replace("\\", "/").endswith("lammps/lmp"))
    if p is None:
        raise LammpsMissing("the lammps wheel's lmp executable is not installed")
    return p


@functools.cache
def mpiexec_binary() -> str:
    """``mpiexec`` of the mpich wheel (beside its Python), else the one on PATH."""
    p = _dist_file("mpich", lambda s: s.replace("\\", "/").endswith("bin/mpiexec.hydra"))
    if p is None:
        p = shutil.which("mpiexec")
    if p is None:
        raise LammpsMissing("mpiexec (of the mpich wheel) is not installed")
    return p


def child_environment() -> dict:
    """Environment of an ``lmp``/``mpiexec`` child: the MPI library's folder on ``LD_LIBRARY_PATH``,
    one OpenMP thread per rank (ranks, not threads, are the unit of parallelism here)."""
    env = dict(os.environ)
    lib = os.path.dirname(mpi_library())
    env["LD_LIBRARY_PATH"] = lib + (os.pathsep + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    env["OMP_NUM_THREADS"] = "1"
    return env


@functools.cache
def lammps_version() -> int:
    """LAMMPS version number (e.g. 20250722)."""
    return int(getattr(load_module(), "__version__", 0))


def available() -> tuple[bool, str]:
    """(True, "") if the extra is usable, else (False, the one-line reason)."""
    try:
        load_module()
        lmp_binary()
        mpiexec_binary()
    except LammpsMissing as exc:
        return False, str(exc)
    return True, ""
