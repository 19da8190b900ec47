"""The LAMMPS input of a layer run, as lists of commands (one list per segment), and its start file.

A run is a start segment (the grains from a data file — generated here from the seed, or a
user's — settled on the plate at rest, or a user's restart file taken as it is) and then
driven segments of whole plate periods, each started from the restart file the previous
one wrote (so an uninterrupted run and one resumed after an interrupt execute the same
commands from the same files and give the same numbers).  The same command lists run
in-process through the ``lammps`` module (one rank) or from an input file for
``mpiexec -n K lmp``; the input file of every segment is written to the run's folder
either way.

Conventions (see ``docs/layer-3d.md``):

* units ``si``; the plate is ``fix wall/gran ... zplane 0 NULL wiggle z A T``, whose
  position is A(1 − cos ωt') with t' the time since the fix was defined (LAMMPS'
  ``fix_wall_gran.cpp``), i.e. A + A sin(ωt' − π/2): dynsys' plate A sin τ with the
  phase τ = ωt' − π/2 (the drive starts with the plate at rest at its lowest point);
* the wall's force on each grain comes from the fix's ``contacts`` per-atom array
  (contact flag, force x, y, z, contact point x, y, z, radius); summed every step
  (averaged over each sample window):

  - ``pin``: the plate's power, F_z u with u = Aω sin ωt' the plate's own velocity;
  - ``pwall``: the power of the wall forces and torques on the grains' translation and
    spin (the wall torque is R (F_y, −F_x, 0): LAMMPS' lever arm for a wall is the
    radius, checked against its torques in ``tests/test_layer_lammps.py``);
  - ``pnc``: the power of every non-gravitational force and torque on the grains
    (``pnc − pwall`` is what the grain–grain contacts do: minus their dissipation);
  - ``pdn``: the dissipation of the normal damping at the plate from LAMMPS' own
    damping law, F_d²/η with F_d = F_z − F_el(δ), η = β√(m F_el/δ) and δ from the
    contact point (no velocity enters it, so it is independent of ``pin``);
  - ``ptw``: the power of the tangential wall force on translation and spin (minus the
    friction's dissipation at the plate, rotation included);

  at each sample instant the state (centre of mass, kinetic energies, the global-COM
  temperature, contacts, the plate contacts' elastic energy ``uwall``) and, in the
  dump, every grain (id, type, radius, mass, x, v, ω) for the shared measurements of
  :mod:`dynsys.layer.observables`.
"""

from __future__ import annotations

import math

import numpy as np

from dynsys.layer.lammps.spec import LayerSpec, hertz_damping, hooke_damping

__all__ = ["box_top", "PROFILE_BIN_D", "header", "start_data", "settle_commands", "drive_commands",
           "NEIGHBOR_SKIN_D", "DUMP_COLUMNS", "SETTLE_VISCOUS_PER_S", "STATE_COLUMNS", "POWER_COLUMNS"]

NEIGHBOR_SKIN_D: float = 0.3
"""Neighbour-list skin, in grain diameters."""

PROFILE_BIN_D: float = 0.25
"""Width of the height slabs of the profiles, in mean grain diameters (height above the plate)."""

SETTLE_VISCOUS_PER_S: float = 20.0
"""Viscous damping rate of the settling stage, 1/s (removed before the drive)."""

DUMP_COLUMNS: tuple[str, ...] = ("id", "type", "radius", "mass", "x", "y", "z", "vx", "vy", "vz", "omegax",
                                 "omegay", "omegaz")
"""Per-atom columns of the trajectory dump (``dump custom``, what OVITO reads)."""

STATE_COLUMNS: tuple[str, ...] = ("step", "zw", "vw", "zc", "vzc", "ke", "rke", "tg", "tgz", "nwc", "fwz", "zmax",
                                  "pin", "pwall", "pnc", "uwall", "pdn", "ptw")
"""Columns of a segment's state file (one row per sample)."""

POWER_COLUMNS: tuple[str, ...] = ("step", "pin", "pwall", "pnc", "fwz", "nwc", "pdn", "ptw")
"""Columns of a segment's power file (window means of the per-step values)."""


def _f(x: float) -> str:
    return repr(float(x))


def header(spec: LayerSpec, dt: float, ranks: int) -> list[str]:
    """Commands every segment begins with (before the box exists)."""
    return [
        "units si",
        "atom_style sphere",
        "atom_modify map array",
        "boundary p p f",
        "comm_modify vel yes",
        "newton off",
        # a flat layer: split the plane, never the height (the layer is a few grains deep)
        "processors * * 1" if ranks > 1 else "processors 1 1 1",
    ]


def _model(spec: LayerSpec, e: float) -> str:
    kt = 2.0 / 7.0 * spec.k_n
    if spec.contact == "hertz":
        return (f"hertz {_f(spec.k_n)} {_f(e)} damping coeff_restitution "
                f"tangential mindlin {_f(kt)} 0.0 {_f(spec.friction)}")
    return (f"hooke {_f(spec.k_n)} {_f(e)} damping coeff_restitution "
            f"tangential linear_history {_f(kt)} 0.0 {_f(spec.friction)} limit_damping")


def _cutoff(spec: LayerSpec) -> float:
    return spec.diameter_range_m[1]


def _pair(spec: LayerSpec) -> list[str]:
    # the coefficients and the cutoff (two of the largest radii) are given again after every read_restart:
    # the restart file does not restore the granular pair's per-type cutoff, which LAMMPS then takes
    # from uninitialised memory (seen as "box size << cutoff" or a failed allocation when several
    # instances run one after another in one process)
    return [f"pair_coeff * * {_model(spec, spec.restitution)} cutoff {_f(_cutoff(spec))}"]


def _common(spec: LayerSpec, dt: float, g: float) -> list[str]:
    d = spec.diameter_m
    return [
        f"neighbor {_f(NEIGHBOR_SKIN_D * d)} bin",
        "neigh_modify delay 0 every 1 check yes",
        f"timestep {_f(dt)}",
        f"fix grav all gravity {_f(g)} vector 0 0 -1",
        "fix integ all nve/sphere",
        "thermo_modify lost error",
        # a lid that reflects (never reached in practice: box_top; the highest grain is recorded)
        "fix lid all wall/reflect zhi EDGE",
        "thermo 0",
    ]


def _insert_height(spec: LayerSpec) -> float:
    # the start lattice at a packing fraction of ~0.25 (see start_data)
    d, L, n = spec.diameter_range_m[1], spec.box_m, spec.n_grains
    return max(2.0 * d, n * math.pi / 6.0 * spec.diameter_m**3 / (0.25 * L * L))


def box_top(spec: LayerSpec, amplitude: float, gamma: float) -> float:
    """Height of the box's lid, m: the start's height, the plate's stroke 2A and the rise 4.5 Γ A of
    a grain launched at 3Aω (more than a plate collision can give), plus 10 diameters."""
    d = spec.diameter_range_m[1]
    return 1.2 * d + 1.1 * _insert_height(spec) + 2.0 * amplitude + 4.5 * gamma * amplitude + 10.0 * d


def start_data(spec: LayerSpec, *, top: float, hot_speed_m_s: float = 0.0) -> str:
    """A LAMMPS data file (``atom_style sphere``) of the start: the N grains (diameters
    :meth:`LayerSpec.diameters`) on a jittered cubic lattice of spacing 1.02 × the largest
    diameter above the plate (places, jitter and velocities from ``seed``: the same file on
    any rank count), at rest or (``hot_speed_m_s`` > 0) with Gaussian velocities of that
    standard deviation per component (the hot start)."""
    n = spec.n_grains
    L = spec.box_m
    dmax = spec.diameter_range_m[1]
    s = 1.02 * dmax
    per_row = max(1, int(L // s))
    per_layer = per_row * per_row
    layers = -(-n // per_layer)
    rng = np.random.default_rng([spec.seed, 2])
    k = np.arange(n)
    ix, iy, iz = k % per_row, (k // per_row) % per_row, k // per_layer
    a = L / per_row
    jit = 0.5 * (min(a, s) - dmax) * 0.98
    x = (ix + 0.5) * a + rng.uniform(-jit, jit, n)
    y = (iy + 0.5) * a + rng.uniform(-jit, jit, n)
    z = 0.5 * dmax * 1.01 + iz * s + rng.uniform(-jit, jit, n) + jit
    if layers * s + dmax > top:
        raise ValueError("the start lattice does not fit under the lid")
    d = spec.diameters()
    v = rng.normal(0.0, hot_speed_m_s, (n, 3)) if hot_speed_m_s > 0 else np.zeros((n, 3))
    lines = ["LAMMPS data file: dynsys layer start (jittered lattice)", "", f"{n} atoms", "1 atom types", "",
             f"0.0 {_f(L)} xlo xhi", f"0.0 {_f(L)} ylo yhi", f"{_f(-dmax)} {_f(top)} zlo zhi", "",
             "Atoms # sphere", ""]
    rho = spec.density_kg_m3
    lines += [f"{i + 1} 1 {_f(d[i])} {_f(rho)} {_f(x[i])} {_f(y[i])} {_f(z[i])}" for i in range(n)]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} {_f(v[i, 0])} {_f(v[i, 1])} {_f(v[i, 2])} 0.0 0.0 0.0" for i in range(n)]
    return "\n".join(lines) + "\n"


def _wall(spec: LayerSpec, extra: str = "") -> str:
    return f"fix wall all wall/gran granular {_model(spec, spec.wall_restitution)} zplane 0.0 NULL{extra}"


def _runs(steps: int, chunk: int | None) -> list[str]:
    """``run steps`` as pieces of at most ``chunk`` steps (None: one piece), each after the first with
    ``pre no``: the same trajectory as one run (no setup, no re-neighbouring at a boundary), and the
    runner checks its deadline between pieces (a budget holds during a long settle)."""
    if steps <= 0:
        return []
    chunk = steps if chunk is None else max(1, int(chunk))
    out, done = [], 0
    while done < steps:  # bounded: steps / chunk pieces
        k = min(chunk, steps - done)
        out.append(f"run {k}" if done == 0 else f"run {k} pre no post no")
        done += k
    return out


def settle_commands(spec: LayerSpec, *, dt: float, g: float, settle_steps: int, data: str, restart: str,
                    ranks: int, ke_file: str, steps_per_chunk: int | None = None) -> list[str]:
    """Read the start from the data file ``data``, let it settle on the plate at rest for
    ``settle_steps`` (viscous damping for their first 3/4; 0: no settling), reset the clock,
    write ``restart``; ``ke_file`` receives the kinetic energies, the grain count, the centre
    of mass and the highest grain.  Each part of the settling runs in pieces of at most
    ``steps_per_chunk`` steps (between which the runner checks its deadline)."""
    cmds = header(spec, dt, ranks) + [f"read_data {data}", f"pair_style granular {_f(_cutoff(spec))}"]
    cmds += _pair(spec) + _common(spec, dt, g) + [_wall(spec)]
    if settle_steps > 0:
        cmds += [f"fix visc all viscous {_f(SETTLE_VISCOUS_PER_S * spec.mass_kg)}"]
        cmds += _runs(int(0.75 * settle_steps), steps_per_chunk)
        cmds += ["unfix visc"]
        cmds += _runs(settle_steps - int(0.75 * settle_steps), steps_per_chunk)
    cmds += [
        "compute ke all ke",
        "compute rke all erotate/sphere",
        "variable natoms equal count(all)",
        "variable zc equal xcm(all,z)",
        "run 0 post no",
        f"print \"$(c_ke:%.17g) $(c_rke:%.17g) $(v_natoms) $(v_zc:%.17g) $(bound(all,zmax):%.17g)\" "
        f"file {ke_file} screen no",
        "reset_timestep 0",
        f"write_restart {restart}",
    ]
    return cmds


def _energy_terms(spec: LayerSpec) -> list[str]:
    """Per-atom variables of the plate contacts: overlap, elastic force and energy, damping coefficient."""
    kn = _f(spec.k_n)
    if spec.contact == "hertz":
        beta = _f(hertz_damping(spec.wall_restitution))
        return [
            "variable dl atom f_wall[1]*(radius-(z-f_wall[7]))",
            f"variable fel atom {kn}*sqrt(radius*v_dl)*v_dl",
            f"variable eta atom {beta}*sqrt(mass*{kn}*sqrt(radius*v_dl))+(1-f_wall[1])",
            f"variable uel atom 0.4*{kn}*sqrt(radius*v_dl)*v_dl*v_dl",
        ]
    beta = _f(hooke_damping(spec.wall_restitution))
    return [
        "variable dl atom f_wall[1]*(radius-(z-f_wall[7]))",
        f"variable fel atom {kn}*v_dl",
        f"variable eta atom {beta}*sqrt(mass*{kn})+(1-f_wall[1])",
        f"variable uel atom 0.5*{kn}*v_dl*v_dl",
    ]


def drive_commands(spec: LayerSpec, *, dt: float, g: float, amplitude: float, period: float, start_step: int, steps: int, steps_per_sample: int, steps_per_chunk: int, restart_in: str,
                   restart_out: str, power_file: str, state_file: str, dump_file: str | None, ranks: int,
                   data_out: str | None = None) -> list[str]:
    """One driven segment: ``steps`` steps from ``restart_in`` (at ``start_step``, a whole number of
    periods after the drive began: the plate's phase restarts at 0 there), writing the power and
    state series, the dump (every sample, if ``dump_file``), ``restart_out`` and (``data_out``)
    a data file of the end state.  ``run`` is cut into pieces of ``steps_per_chunk`` (an
    in-process run answers an interrupt between two pieces)."""
    A, w = amplitude, 2.0 * math.pi / period
    S = steps_per_sample
    cmds = header(spec, dt, ranks) + [f"read_restart {restart_in}"] + _pair(spec) + _common(spec, dt, g) + [
        _wall(spec, f" wiggle z {_f(A)} {_f(period)} contacts"),
        # the wall's phase, exactly as fix_wall_gran.cpp computes it (time since the fix was defined)
        f"variable ph equal {_f(w)}*(step-{start_step})*dt",
        f"variable zw equal {_f(A)}-{_f(A)}*cos(v_ph)",
        f"variable vw equal {_f(A * w)}*sin(v_ph)",
        "compute fwz all reduce sum f_wall[4]",
        "compute nwc all reduce sum f_wall[1]",
        "variable pin equal c_fwz*v_vw",
    ] + _energy_terms(spec) + [
        "compute rot all property/atom tqx tqy tqz omegax omegay omegaz",
        # the damping force F_d works on LAMMPS' half-step relative velocity w_½ = −F_d/η (the damping
        # law); its power on the full-step one, w = w_½ + (F_z/m − a_plate) dt/2, is velocity Verlet's
        # own: without the correction the dissipation is off by O(dt/t_c) (3 % at 20 steps a contact)
        "variable fda atom f_wall[4]-v_fel",
        f"variable pdna atom f_wall[1]*v_fda*(v_fda/v_eta-(fz/mass-{_f(A * w * w)}*cos(v_ph))*{_f(0.5 * dt)})",
        "variable ptwa atom f_wall[2]*vx+f_wall[3]*vy+radius*(f_wall[3]*c_rot[4]-f_wall[2]*c_rot[5])",
        "variable pwa atom f_wall[4]*vz+v_ptwa",
        "compute pwall all reduce sum v_pwa",
        "compute pdn all reduce sum v_pdna",
        "compute ptw all reduce sum v_ptwa",
        "compute uwall all reduce sum v_uel",
        f"variable pnca atom fx*vx+fy*vy+fz*vz+c_rot[1]*c_rot[4]+c_rot[2]*c_rot[5]+c_rot[3]*c_rot[6]"
        f"+mass*{_f(g)}*vz",
        "compute pnc all reduce sum v_pnca",
        "compute ke all ke",
        "compute rke all erotate/sphere",
        "variable zc equal xcm(all,z)",
        "variable vxc equal vcm(all,x)",
        "variable vyc equal vcm(all,y)",
        "variable vzc equal vcm(all,z)",
        "variable tka atom 0.5*mass*((vx-v_vxc)^2+(vy-v_vyc)^2+(vz-v_vzc)^2)",
        "variable tkza atom 0.5*mass*(vz-v_vzc)^2",
        "compute tg all reduce sum v_tka",
        "compute tgz all reduce sum v_tkza",
        "variable zmax equal bound(all,zmax)",
        f"fix pw all ave/time 1 {S} {S} v_pin c_pwall c_pnc c_fwz c_nwc c_pdn c_ptw file {power_file} "
        "format \" %.17g\"",
        f"fix st all ave/time {S} 1 {S} v_zw v_vw v_zc v_vzc c_ke c_rke c_tg c_tgz c_nwc c_fwz v_zmax v_pin c_pwall "
        f"c_pnc c_uwall c_pdn c_ptw file {state_file} format \" %.17g\"",
    ]
    if dump_file is not None:
        cmds += [f"dump snap all custom {S} {dump_file} {' '.join(DUMP_COLUMNS)}",
                 "dump_modify snap sort id format float %.17g"]
    done = 0
    while done < steps:  # bounded: steps / steps_per_chunk pieces
        k = min(steps_per_chunk, steps - done)
        cmds.append(f"run {k} start {start_step} stop {start_step + steps} pre {'yes' if done == 0 else 'no'} "
                    "post no")
        done += k
    cmds += ["unfix pw", "unfix st"] + (["undump snap"] if dump_file is not None else [])
    if data_out is not None:
        cmds += [f"write_data {data_out} nofix"]
    cmds += [f"write_restart {restart_out}"]
    return cmds
