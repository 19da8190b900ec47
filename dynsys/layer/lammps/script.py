"""The LAMMPS input of a layer run, as lists of commands (one list per segment).

A run is a settling segment and then driven segments of whole plate periods, each
started from the restart file the previous one wrote (so an uninterrupted run and
one resumed after an interrupt execute the same commands from the same files and
give the same numbers).  The same command lists run in-process through the ``lammps``
module (one rank) or are written to an input file for ``mpiexec -n K lmp``.

Conventions (see ``docs/layer-3d.md``):

* units ``si``; the plate is ``fix wall/gran ... zplane 0 NULL wiggle z A T``, whose
  position is A(1 − cos ωt') with t' the time since the fix was defined (LAMMPS'
  ``fix_wall_gran.cpp``), i.e. A + A sin(ωt' − π/2): dynsys' plate A sin τ with the
  phase τ = ωt' − π/2 (the drive starts with the plate at rest at its lowest point);
* the wall force on the grains comes from the fix's ``contacts`` per-atom array
  (columns: contact flag, force x, y, z, contact point, radius); its z-sum times the
  wall velocity Aω sin ωt' is the power the plate puts in, summed every step;
* every step (averaged over each sample window): plate power, the power of all
  non-gravitational forces and torques on the grains, the power of the wall forces on
  the grains' own velocities (their difference is what the plate contacts dissipate);
  at each sample instant: the state (centre of mass, kinetic energies, granular
  temperature about the centre-of-mass velocity, contacts with the plate).
"""

from __future__ import annotations

import math

from dynsys.layer.lammps.spec import LayerSpec

__all__ = ["box_top", "PROFILE_BIN_D", "header", "settle_commands", "drive_commands", "NEIGHBOR_SKIN_D"]

NEIGHBOR_SKIN_D: float = 0.3
"""Neighbour-list skin, in grain diameters."""

PROFILE_BIN_D: float = 0.5
"""Width of the height bins of the temperature profile, in grain diameters (height above the plate)."""


SETTLE_VISCOUS_PER_S: float = 20.0
"""Viscous damping rate of the settling stage, 1/s (removed before the drive)."""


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


def _pair(spec: LayerSpec) -> list[str]:
    # the coefficients and the cutoff (two radii) are given again after every read_restart: the
    # restart file does not restore the granular pair's per-type cutoff, which LAMMPS then takes
    # from uninitialised memory (seen as "box size << cutoff" or a failed allocation when several
    # instances run one after another in one process)
    return [f"pair_coeff * * {_model(spec, spec.restitution)} cutoff {_f(spec.diameter_m)}"]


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
    # insertion region at a packing fraction of 0.25 (random sequential insertion reaches ~0.38)
    d, L, n = spec.diameter_m, spec.box_m, spec.n_grains
    return max(2.0 * d, n * math.pi / 6.0 * d**3 / (0.25 * L * L))


def box_top(spec: LayerSpec, amplitude: float, gamma: float) -> float:
    """Height of the box's lid, m: the settled layer's insertion height, the plate's stroke 2A and the
    rise 4.5 Γ A of a grain launched at 3Aω (more than a plate collision can give), plus 10 d."""
    d = spec.diameter_m
    return d + _insert_height(spec) + 2.0 * amplitude + 4.5 * gamma * amplitude + 10.0 * d


def settle_commands(spec: LayerSpec, *, dt: float, g: float, settle_steps: int, restart: str, ranks: int,
                    ke_file: str, top: float) -> list[str]:
    """Create N spheres at random non-overlapping places above the plate at rest, let them settle
    (viscous damping for the first 3/4 of ``settle_steps``), reset the clock, write ``restart``."""
    d, L, n = spec.diameter_m, spec.box_m, spec.n_grains
    height = _insert_height(spec)
    cmds = header(spec, dt, ranks) + [
        f"region box block 0 {_f(L)} 0 {_f(L)} {_f(-d)} {_f(top)}",
        "create_box 1 box",
        f"region ins block 0 {_f(L)} 0 {_f(L)} {_f(0.6 * d)} {_f(d + height)}",
        f"create_atoms 1 random {n} {spec.seed} ins overlap {_f(1.0001 * d)} maxtry 1000",
        f"set type 1 diameter {_f(d)}",
        f"set type 1 density {_f(spec.density_kg_m3)}",
        # an explicit cutoff (two radii): LAMMPS' own estimate from the radii is not used
        f"pair_style granular {_f(d)}",
    ] + _pair(spec) + _common(spec, dt, g) + [
        f"fix wall all wall/gran granular {_model(spec, spec.wall_restitution)} zplane 0.0 NULL",
        f"fix visc all viscous {_f(SETTLE_VISCOUS_PER_S * spec.mass_kg)}",
        f"run {int(0.75 * settle_steps)}",
        "unfix visc",
        f"run {settle_steps - int(0.75 * settle_steps)}",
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


def drive_commands(spec: LayerSpec, *, dt: float, g: float, amplitude: float, period: float, start_step: int,
                   steps: int, steps_per_sample: int, steps_per_chunk: int, restart_in: str, restart_out: str,
                   power_file: str, state_file: str, profile_file: str | None, steps_per_cycle: int,
                   ranks: int, top: float) -> list[str]:
    """One driven segment: ``steps`` steps from ``restart_in`` (at ``start_step``, a whole number of
    periods), writing the power and state series, the temperature profile (if ``profile_file``)
    and ``restart_out``.  The profile's bins reach the lid at ``top`` (every grain is in one).  ``run`` is cut into pieces of ``steps_per_chunk`` (an in-process run
    answers an interrupt between two pieces)."""
    A, w = amplitude, 2.0 * math.pi / period
    S = steps_per_sample
    binw = PROFILE_BIN_D * spec.diameter_m
    cmds = header(spec, dt, ranks) + [f"read_restart {restart_in}"] + _pair(spec) + _common(spec, dt, g) + [
        f"fix wall all wall/gran granular {_model(spec, spec.wall_restitution)} zplane 0.0 NULL "
        f"wiggle z {_f(A)} {_f(period)} contacts",
        # the wall's phase, exactly as fix_wall_gran.cpp computes it (time since the fix was defined)
        f"variable ph equal {_f(w)}*(step-{start_step})*dt",
        f"variable zw equal {_f(A)}-{_f(A)}*cos(v_ph)",
        f"variable vw equal {_f(A * w)}*sin(v_ph)",
        "compute fwz all reduce sum f_wall[4]",
        "compute nwc all reduce sum f_wall[1]",
        "variable pin equal c_fwz*v_vw",
        "variable pwa atom f_wall[2]*vx+f_wall[3]*vy+f_wall[4]*vz",
        "compute pwall all reduce sum v_pwa",
        "compute rot all property/atom tqx tqy tqz omegax omegay omegaz",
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
        f"fix pw all ave/time 1 {S} {S} v_pin c_pwall c_pnc c_fwz c_nwc file {power_file} format \" %.17g\"",
        f"fix st all ave/time {S} 1 {S} v_zw v_vw v_zc v_vzc c_ke c_rke c_tg c_tgz c_nwc c_fwz v_zmax v_pin c_pwall c_pnc "
        f"file {state_file} format \" %.17g\"",
    ]
    if profile_file is not None:
        spc = steps_per_cycle
        cmds += [
            f"variable hb atom floor((z-v_zw)/{_f(binw)})+1",
            f"compute hch all chunk/atom v_hb nchunk once limit {math.ceil(top / binw) + 1} exact discard yes "
            "compress no",
            f"fix prof all ave/chunk {S} {spc // S} {spc} hch v_tka v_tkza ave running "
            f"file {profile_file} format \" %.17g\"",
        ]
    done = 0
    while done < steps:  # bounded: steps / steps_per_chunk pieces
        k = min(steps_per_chunk, steps - done)
        cmds.append(f"run {k} start {start_step} stop {start_step + steps} pre {'yes' if done == 0 else 'no'} "
                    "post no")
        done += k
    cmds += ["unfix pw", "unfix st"] + (["unfix prof"] if profile_file is not None else []) + [
        f"write_restart {restart_out}"]
    return cmds
