"""The OLD pure-Python step (before issue 9), loaded from git for the benchmark's baseline only.

``dynsys/model/flight.py``'s landing solve (brentq per piece, a breakpoint list per
plate cycle) as it was at commit :data:`OLD_REV` is read with ``git show`` and
executed as a module, so ``bench_step.py`` can time the old step, the kernel and
heyoka in one process without a second copy of the old solver in the tree.  Not
part of the package; nothing imports it but the benchmark (which needs a git
checkout with history: a shallow clone without that commit cannot run it).
"""

from __future__ import annotations

import subprocess
import sys
import types
from pathlib import Path

OLD_REV = "d4e84b0"
"""Last commit before the one impact step (issue 9)."""

_ROOT = Path(__file__).resolve().parents[2]


def _load_old_flight() -> types.ModuleType:
    try:
        src = subprocess.run(["git", "-C", str(_ROOT), "show", f"{OLD_REV}:dynsys/model/flight.py"],
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:  # pragma: no cover - needs git history
        raise SystemExit(f"bench_step: cannot read the old step from git ({OLD_REV}): {exc}")
    mod = types.ModuleType("_old_flight")
    mod.__file__ = f"<git {OLD_REV}:dynsys/model/flight.py>"
    sys.modules[mod.__name__] = mod  # dataclasses look their module up while the class is built
    exec(compile(src, mod.__file__, "exec"), mod.__dict__)  # noqa: S102 - our own history
    return mod


_old = _load_old_flight()
Flight, find_landing = _old.Flight, _old.find_landing


def old_map(phase, gamma, tau_s):
    """returnmap._map_closed_form as of d4e84b0: (next phase, cycles, w⁻, stuck)."""
    from dynsys.model.hybrid import departs_immediately, next_takeoff_split, reduce_phase

    k0 = 0
    if departs_immediately(phase, gamma, tau_s):
        dep, stuck = phase, False
    else:
        k0, dep = next_takeoff_split(phase, gamma, tau_s)
        stuck = True
    land = find_landing(Flight(gamma, dep), tau_s)
    k1, nxt = reduce_phase(dep + land.duration)
    return nxt, k0 + k1, land.relative_velocity, stuck
