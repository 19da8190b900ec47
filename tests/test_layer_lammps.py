"""The 3-D layer on LAMMPS (issue 20): contact law, validation against the ball, energy balance,
determinism, interrupts and resume.

The LAMMPS tests need the extra ``dynsys[lammps]``; without it they are skipped with the reason,
except under ``CI=true`` (``.ci/run`` installs the extra), where a missing LAMMPS fails.
"""

from __future__ import annotations

import glob
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from dynsys._validate import ParameterError
from dynsys.layer.lammps import LayerSpec, _library
from dynsys.layer.lammps.spec import HERTZ_TIME_FACTOR

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def lammps():
    ok, why = _library.available()
    if not ok:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but LAMMPS is not usable: {why}")
        pytest.skip(why)
    return True


# -- without LAMMPS -------------------------------------------------------------------------


def test_missing_extra_is_one_line_naming_it(monkeypatch):
    monkeypatch.setattr(_library, "_dist_file", lambda dist, pred: None)
    _library.mpi_library.cache_clear()
    _library.load_module.cache_clear()
    try:
        with pytest.raises(ParameterError) as ei:
            _library.load_module()
        msg = str(ei.value)
        assert "dynsys[lammps]" in msg and "\n" not in msg and msg.startswith("engine='lammps'")
        ok, why = _library.available()
        assert not ok and "dynsys[lammps]" in why
    finally:
        _library.mpi_library.cache_clear()
        _library.load_module.cache_clear()


@pytest.mark.parametrize("kw, arg", [
    ({"n_grains": 0}, "n_grains"), ({"n_grains": 10, "restitution": 0.0}, "restitution"),
    ({"n_grains": 10, "restitution": 1.0}, "restitution"), ({"n_grains": 10, "wall_restitution": 1.2}, "wall_restitution"),
    ({"n_grains": 10, "friction": -1.0}, "friction"), ({"n_grains": 10, "contact": "jkr"}, "contact"),
    ({"n_grains": 10, "depth": 5.0}, "depth"), ({"n_grains": 10, "stiffness": 0.0}, "stiffness"),
    ({"n_grains": 100, "seed": 0}, "seed"), ({"n_grains": 100, "box_side_m": 1e-4}, "box_side_m"),
])
def test_bad_spec_names_the_argument(kw, arg):
    with pytest.raises(ParameterError) as ei:
        LayerSpec(**kw)
    assert ei.value.argument == arg and "\n" not in str(ei.value)


def _integrate_contact(m, force, v0, dt):
    """Contact duration of a grain hitting a wall at v0 under force(δ, δ̇), by RK4 (independent of the formulas)."""
    x, v, t = 0.0, v0, 0.0

    def acc(x, v):
        return -force(x, v) / m

    for _ in range(10_000_000):  # bounded
        k1x, k1v = v, acc(x, v)
        k2x, k2v = v + 0.5 * dt * k1v, acc(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v)
        k3x, k3v = v + 0.5 * dt * k2v, acc(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v)
        k4x, k4v = v + dt * k3v, acc(x + dt * k3x, v + dt * k3v)
        xn = x + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        vn = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if xn < 0:  # left the wall: interpolate the crossing
            return t + dt * x / (x - xn)
        x, v, t = xn, vn, t + dt
    raise AssertionError("no separation")


def test_contact_times_against_direct_integration():
    # Hertz, elastic: t_c = 2.9432 (5m/(4K))^(2/5) v^(-1/5); Hooke with e: √(m(π² + ln²e)/k)
    s = LayerSpec(n_grains=1, depth=1 / 9, contact_time_s=1e-4)
    K = s.k_n * math.sqrt(s.radius_m)
    t = _integrate_contact(s.mass_kg, lambda x, v: K * max(x, 0.0) ** 1.5, 0.5, 1e-8)
    assert t == pytest.approx(s.contact_time(0.5), rel=2e-4)  # the RK4 step (1e-8 s of 1e-4 s)
    assert s.contact_time(0.5) == pytest.approx(1e-4, rel=1e-12)  # k_n was derived from it
    assert HERTZ_TIME_FACTOR == pytest.approx(2 * 1.4715637, rel=1e-7)
    h = LayerSpec(n_grains=1, depth=1 / 9, contact="hooke", contact_time_s=1e-4, restitution=0.5)
    k, m, e = h.k_n, h.mass_kg, 0.5
    eta = 2 * m * (-math.log(e)) / math.sqrt(math.pi**2 + math.log(e) ** 2) * math.sqrt(k / m)
    t = _integrate_contact(m, lambda x, v: k * x + eta * v, 0.5, 1e-8)
    assert t == pytest.approx(1e-4, rel=2e-4)


def test_timestep_resolves_the_contact_and_the_period():
    s = LayerSpec(n_grains=2000)
    dt, n = s.timestep(0.05)
    assert n * dt == pytest.approx(0.05, rel=1e-15)
    assert dt <= min(s.contact_time(), s.contact_time(pair=True)) / 20 * (1 + 1e-12)


# -- with LAMMPS ------------------------------------------------------------------------------


def test_one_sphere_reproduces_the_ball_as_the_contact_stiffens(lammps):
    """Landing phases within the contact duration ω t_c of the ball's (restitution as LAMMPS realises
    it), the error shrinking over three stiffnesses (t_c = 4e-4, 1e-4, 2.5e-5 s)."""
    from dynsys.layer.lammps.validate import sphere_vs_ball

    rows = [sphere_vs_ball(2.5, contact_time_s=tc, cycles=4, samples_per_cycle=200) for tc in (4e-4, 1e-4, 2.5e-5)]
    for r in rows:
        assert r["n_compared"] >= 3
        assert r["landing_error_max"] < r["omega_tc"], r
        # every term measured on its own: the damping law's dissipation carries velocity Verlet's O(dt²)
        # (2.7e-3 at e = 0.1 and 20 steps a contact), within the issue's 1 %
        assert r["balance_max_rel"] < 1e-2
    land = [r["landing_error_max"] for r in rows]
    take = [r["takeoff_error_max"] for r in rows]
    tcs = [r["omega_tc"] for r in rows]
    assert land[0] > land[1] > land[2] and take[0] > take[1] > take[2] and tcs[0] > tcs[1] > tcs[2], rows
    assert land[2] < 3e-4  # rad, at ω t_c ≈ 5e-3


def test_plate_work_equals_the_balls_dissipation(lammps):
    """The plate's work F_z·u on one nearly plastic sphere (e_eff ≈ 0.09) per period equals the
    single ball's dissipated energy per period, ½m(V⁻ − u)² (energy_report at the same Γ and m):
    an independent check of the wall force, the wall velocity and their phase."""
    import dynsys
    from dynsys.config.params import Grains, PAPER_GRAINS
    from dynsys.layer.lammps import run_layer
    from dynsys.layer.lammps.measure import energy_balance

    s = LayerSpec(n_grains=1, restitution=0.1, friction=0.0, depth=1 / 9, contact_time_s=5e-5)
    run = run_layer(2.5, s, cycles=3, transient=2, samples_per_cycle=200, checkpoint_every=5, settle_s=0.02)
    w = energy_balance(run).work_in / run.drive.period_s
    ball = dynsys.energy_report(2.5, grains=Grains(e=PAPER_GRAINS.e, lam=PAPER_GRAINS.lam, m=s.mass_kg)).power_W
    # the rebound hop (e_eff ≈ 0.09) moves the last landing by ~1e-3 rad: a per-mille effect
    assert np.allclose(w, ball, rtol=0.01), (w, ball)


def _small(seed=3, n=60, **kw):
    return LayerSpec(n_grains=n, restitution=0.8, friction=0.5, contact_time_s=2e-4, seed=seed, **kw)


@pytest.fixture(scope="module")
def layer_run(lammps):
    """A polydisperse 60-grain layer with friction at Γ = 3.5 (shared by the balance tests)."""
    from dynsys.layer.lammps import run_layer

    run = run_layer(3.5, _small(polydispersity=0.08), cycles=3, transient=1, settle_s=0.1, checkpoint_every=2)
    assert run.ok, run.message
    return run


def test_layer_energy_balance_and_momentum_close(layer_run):
    """W = D_grains + D_plate + ΔE per period to 1 % of W, every term measured on its own (the plate's
    work from its own velocity, the plate's dissipation from LAMMPS' damping law and the tangential
    power with spin, the grains' from the pair contacts' power)."""
    from dynsys.layer.lammps.measure import energy_balance, plate_impulse, summary

    run = layer_run
    bal = energy_balance(run)
    assert np.all(bal.relative <= 0.01), bal.relative  # the issue's bound
    print("energy balance per period (relative):", bal.relative)
    assert np.all(bal.dissipated_plate > 0) and np.all(bal.dissipated_grains > 0)
    assert np.all(bal.dissipated_plate_friction > 0)  # friction at the plate, on spin too, dissipates
    # impulse of the plate over a period = M g T + M ΔV (Newton for the centre of mass: the pair
    # forces cancel); to rounding, as the trapezoid is velocity Verlet's own quadrature
    spc = run.samples_per_cycle
    M = run.total_mass_kg
    d = run.spec.diameters()
    assert M == pytest.approx(np.sum(run.spec.density_kg_m3 * math.pi * d**3 / 6), rel=1e-12)  # polydisperse
    want = np.array([M * run.drive.g * run.drive.period_s + M * (run.com_vz[(k + 1) * spc] - run.com_vz[k * spc])
                     for k in range(run.transient + run.cycles)])
    assert np.allclose(plate_impulse(run), want, rtol=1e-6, atol=0)
    s = summary(run)
    assert s["power_W"] > 0 and s["dissipated_grains_W"] > 0 and s["temperature_J"] > 0
    assert 0 < s["temperature_J"] < s["temperature_com_J"]  # the local form leaves out the collective motion
    assert run.profile["count"].sum() == pytest.approx(run.spec.n_grains, rel=1e-12)  # every grain in a slab
    # the volume profile holds every grain's volume above the plate
    vol = np.sum(run.profile["volume_fraction"]) * run.snapshots.slab_m * run.spec.box_m**2
    assert vol == pytest.approx(np.sum(math.pi * d**3 / 6), rel=0.02)


def _shifted(phase=0.1, spin=True):
    """script.drive_commands with the plate velocity of the balance off by ``phase`` rad (the wall itself
    moves as before), or without the wall torque's power (``spin=False``)."""
    from dynsys.layer.lammps import script

    orig = script.drive_commands

    def cmds(*a, **k):
        out = []
        for c in orig(*a, **k):
            if c.startswith("variable vw ") and phase:
                c = c.replace("*sin(v_ph)", f"*sin(v_ph+{phase!r})")
            if c.startswith("variable ptwa ") and not spin:
                c = c.split("+radius*")[0]
            out.append(c)
        return out

    return cmds


def test_the_energy_balance_fails_on_a_wrong_plate_velocity(lammps, monkeypatch):
    """The balance is no identity: a plate velocity 0.1 rad off in phase opens it, period by period,
    far beyond the 1 % it closes to (the test above)."""
    from dynsys.layer.lammps import run_layer, script
    from dynsys.layer.lammps.measure import energy_balance

    monkeypatch.setattr(script, "drive_commands", _shifted(0.1))
    run = run_layer(3.5, _small(polydispersity=0.08), cycles=3, transient=1, settle_s=0.1, checkpoint_every=2)
    rel = energy_balance(run).relative
    print("balance per period (relative) with the plate's phase off by 0.1 rad:", rel)
    # per period (a phase error changes sign with the collision phase, so sums may cancel)
    assert np.max(rel) > 0.05 and np.count_nonzero(rel > 0.01) >= 2, rel


def _data_file(path, spec, rows):
    """A LAMMPS data file of ``rows`` = (x, y, z, vx, vy, vz, wx, wy, wz) grains of ``spec``'s diameter."""
    L, d = spec.box_m, spec.diameter_m
    lines = ["dynsys test", "", f"{len(rows)} atoms", "1 atom types", "", f"0 {L!r} xlo xhi", f"0 {L!r} ylo yhi",
             f"{-d!r} {30 * d!r} zlo zhi", "", "Atoms # sphere", ""]
    lines += [f"{i + 1} 1 {d!r} {spec.density_kg_m3!r} {r[0]!r} {r[1]!r} {r[2]!r}" for i, r in enumerate(rows)]
    lines += ["", "Velocities", ""] + [f"{i + 1} " + " ".join(repr(x) for x in r[3:]) for i, r in enumerate(rows)]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return str(path)


@pytest.mark.parametrize("spin", [True, False])
def test_the_plates_friction_on_spin_is_in_its_dissipation(lammps, monkeypatch, tmp_path, spin):
    """One sphere spinning and sliding on the driven plate (started from a data file): every bit of
    the plate's friction, on its spin too, is the plate's dissipation, and nothing is left to the
    grain–grain contacts there are none of.  Without the wall torque's power it would be booked as
    grain dissipation."""
    from dynsys.layer.lammps import run_layer, script
    from dynsys.layer.lammps.measure import energy_balance

    if not spin:
        monkeypatch.setattr(script, "drive_commands", _shifted(0.0, spin=False))
    spec = LayerSpec(n_grains=1, restitution=0.5, friction=0.5, contact_time_s=1e-4, depth=1 / 9)
    d = spec.diameter_m
    data = _data_file(tmp_path / "one.data", spec, [(1.5 * d, 1.5 * d, 0.5 * d, 0.05, 0.0, 0.0, 0.0, 100.0, 0.0)])
    run = run_layer(3.0, spec, data_file=data, cycles=2, transient=0, samples_per_cycle=200, checkpoint_every=2)
    assert run.ok, run.message
    bal = energy_balance(run)
    assert np.all(bal.relative < 1e-2), bal.relative  # O(dt²) of the damping law's dissipation: 2.5e-3
    # the first period: the sphere slides and spins up until it rolls (then friction does nothing)
    fr, dg = bal.dissipated_plate_friction[0], bal.dissipated_grains[0]
    print("spin" if spin else "no spin", "plate friction", fr, "grain dissipation", dg)
    if spin:
        assert fr > 0 and abs(dg) < 1e-6 * fr
    else:
        assert abs(dg) > 0.05 * abs(fr)


def test_the_wall_torque_of_the_balance_is_lammps_own(lammps):
    """The balance's wall torque R (F_y, −F_x, 0) is the torque LAMMPS applies: one sphere sliding and
    spinning on the plate with friction, no other contact, its torque from LAMMPS against the formula."""
    lmp_mod = _library.load_module()
    lmp = lmp_mod.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    R = 2e-3
    try:
        for c in ["units si", "atom_style sphere", "atom_modify map array", "boundary p p f", "comm_modify vel yes",
                  "region box block 0 0.02 0 0.02 -0.004 0.05", "create_box 1 box",
                  f"create_atoms 1 single 0.01 0.01 {R * 0.999}", f"set type 1 diameter {2 * R}",
                  "set type 1 density 2500", "velocity all set 0.1 0.05 0.0", f"pair_style granular {2 * R}",
                  f"pair_coeff * * hertz 1e8 0.8 damping coeff_restitution tangential mindlin 2.8e7 0.0 0.5 cutoff {2 * R}",
                  "timestep 1e-6", "fix grav all gravity 9.80665 vector 0 0 -1", "fix integ all nve/sphere",
                  "fix wall all wall/gran granular hertz 1e8 0.8 damping coeff_restitution tangential mindlin "
                  "2.8e7 0.0 0.5 zplane 0.0 NULL contacts", "run 100"]:
            lmp.command(c)
        fw = np.array(lmp.numpy.extract_fix("wall", lmp_mod.LMP_STYLE_ATOM, lmp_mod.LMP_TYPE_ARRAY)[0])
        tq = np.array(lmp.numpy.extract_atom("torque")[0])
    finally:
        lmp.close()
    assert fw[0] == 1.0 and abs(fw[1]) > 0  # in contact and sliding
    np.testing.assert_allclose(tq, [R * fw[2], -R * fw[1], 0.0], rtol=1e-12, atol=1e-300)


def test_same_seed_one_rank_same_series(lammps):
    from dynsys.layer.lammps import run_layer

    a = run_layer(3.0, _small(seed=5), cycles=1, transient=0, settle_s=0.05)
    b = run_layer(3.0, _small(seed=5), cycles=1, transient=0, settle_s=0.05)
    c = run_layer(3.0, _small(seed=6), cycles=1, transient=0, settle_s=0.05)
    assert np.array_equal(a.com_z, b.com_z) and np.array_equal(a.com_vz, b.com_vz)
    assert not np.array_equal(a.com_z, c.com_z)  # the seed is used


_CHILD = textwrap.dedent("""
    import sys
    sys.path.insert(0, {root!r})
    from dynsys._interrupt import handle_signals, Interrupted
    from dynsys.layer.lammps import LayerSpec, run_layer
    spec = LayerSpec(n_grains=60, restitution=0.8, friction=0.5, contact_time_s=2e-4, seed=3)
    try:
        with handle_signals():
            run_layer(3.0, spec, cycles=4, transient=0, checkpoint_every=1, settle_s=0.05, work_dir={wd!r},
                      launcher="mpiexec", ranks={ranks})
    except Interrupted as exc:
        print("NOTES", exc.notes, flush=True)
        sys.exit(exc.exit_code)
""")


def _ours(wd):
    """Processes still running in the work folder (LAMMPS ranks, mpiexec, proxies)."""
    import psutil

    out = []
    for p in psutil.process_iter(["pid", "name"]):
        try:
            if p.cwd() == wd:
                out.append(p.info)
        except (psutil.Error, OSError):
            pass
    return out


@pytest.mark.parametrize("ranks", [2])
def test_interrupt_leaves_nothing_and_resume_continues(lammps, tmp_path, ranks):
    from dynsys.layer.lammps import run_layer

    wd = str(tmp_path / "run")
    child = subprocess.Popen([sys.executable, "-c", _CHILD.format(root=ROOT, wd=wd, ranks=ranks)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 600  # generous: a 2-rank run crawls on an oversubscribed machine
    while not os.path.exists(os.path.join(wd, "seg-000001.restart")):  # bounded by the deadline
        assert child.poll() is None, child.communicate()
        assert time.monotonic() < deadline, "the run made no progress"
        time.sleep(0.05)
    child.send_signal(signal.SIGINT)
    out, err = child.communicate(timeout=120)
    assert child.returncode == 130, (out, err)
    assert "no rank left running" in out
    time.sleep(0.5)
    assert _ours(wd) == []
    assert glob.glob(os.path.join(wd, "*.part")) == []
    with open(os.path.join(wd, "manifest.json")) as f:
        assert json.load(f)["status"] == "interrupted"
    kept = sorted(glob.glob(os.path.join(wd, "seg-*.restart")))
    assert 2 <= len(kept) < 4
    res = run_layer(3.0, LayerSpec(n_grains=60, restitution=0.8, friction=0.5, contact_time_s=2e-4, seed=3),
                    cycles=4, transient=0, checkpoint_every=1, settle_s=0.05, work_dir=wd, resume=True,
                    launcher="mpiexec", ranks=ranks)
    assert res.ok and res.segments_resumed == len(kept) and res.segments_run == 4 - len(kept)
    # the same commands from the same files: an uninterrupted run gives the same numbers
    ref = run_layer(3.0, LayerSpec(n_grains=60, restitution=0.8, friction=0.5, contact_time_s=2e-4, seed=3),
                    cycles=4, transient=0, checkpoint_every=1, settle_s=0.05, launcher="mpiexec", ranks=ranks)
    assert np.array_equal(res.com_z, ref.com_z) and np.array_equal(res.p_in, ref.p_in)
    with pytest.raises(ParameterError, match="work_dir"):
        run_layer(3.0, _small(), cycles=4, transient=0, work_dir=wd)  # never overwritten without resume


def _cli(*args, cwd=ROOT, timeout=600):
    return subprocess.run([sys.executable, "-m", "dynsys", "layer", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, env={**os.environ, "PYTHONPATH": ROOT})


def test_cli_layer_engine_lammps_fills_the_layer_record(lammps):
    """``dynsys layer --engine lammps --json --arrays``: the column's record, filled by LAMMPS (two
    ranks through the API: the interrupt test; here one, as a shared machine makes an MPI pair spin)."""
    out = _cli("--gamma", "3.5", "--grains", "60", "--e", "0.8", "--engine", "lammps", "--ranks", "1", "--cycles", "2",
               "--transient-cycles", "1", "--samples", "40", "--json", "--arrays", timeout=300)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    s, a, cfg = d["summary"], d["arrays"], d["config"]
    assert s["engine"] == "lammps" and s["status"] == "completed" and cfg["ranks"] == 1 and s["n_grains"] == 60
    assert s["n_collisions"] is None and s["n_plate_impacts"] is None  # soft contacts are not counted (not 0)
    from dynsys.layer import LayerResult

    res = LayerResult.from_dict(d)  # the CLI's record (NaN written as null) reads back as the record
    eff = json.loads(res.to_xarray().attrs["effects"])
    assert eff["contact"] == "hertz" and eff["friction"] == d["config"]["spec"]["friction"] and eff["e"] == 0.8
    assert len(a["sample_time"]) == 2 * 40 and a["sample_time"][0] == 0.0
    assert len(a["plate_work"]) == 2 and len(a["temperature_profile"]) == 10
    assert 0 < s["temperature"] < s["temperature_com"]  # about the local mean / about the centre of mass
    w = np.array(a["plate_work"])
    dis = np.array(a["dissipation_grains"]) + np.array(a["dissipation_plate"])
    # (the grains' dissipation includes the change of the pair contacts' elastic energy: slightly negative
    # in a cycle the layer spends resting on the plate)
    assert np.all(dis > -1e-2 * np.max(w)) and np.sum(dis) > 0 and np.sum(w) > 0
    assert s["power_input_W"] == pytest.approx(np.sum(w) / (2 * 2 * math.pi) * d["units"]["power_scale_W"], rel=1e-12)
    assert all(0 <= p < 2 * math.pi for p in a["collision_phase"])
    bad = _cli("--gamma", "3.5", "--grains", "40", "--e", "0.8", "--ranks", "2")
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "--ranks" in bad.stderr


@pytest.mark.parametrize("args, flag", [
    (["--engine", "lammps", "--m", "1e-7"], "--m"), (["--engine", "lammps", "--lam", "1e-6"], "--lam"),
    (["--engine", "lammps", "--spread", "0.1"], "--spread"), (["--engine", "lammps", "--max-events", "100"],
                                                               "--max-events"),
    (["--dump", "x.lammpstrj"], "--dump"), (["--data", "x.data"], "--data"), (["--restart", "x.restart"], "--restart"),
    (["--contact", "hooke"], "--contact"), (["--oversubscribe"], "--oversubscribe"), (["--friction", "0.3"], "--friction"),
    (["--polydispersity", "0.05"], "--polydispersity"),
    (["--engine", "lammps", "--ranks", "1000"], "--ranks"),
])
def test_an_option_the_engine_does_not_use_is_refused_in_one_line(args, flag):
    """Each of these was silently ignored (or, --ranks, accepted without a cap) before issue 29."""
    from dynsys.cli import main

    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["layer", "--gamma", "3", "--grains", "200", "--e", "0.9", *args])
    msg = err.getvalue().strip()
    assert code == 2 and msg.count("\n") == 0 and flag in msg, msg


def test_cli_explicit_contact_time_and_contact_law_are_used(lammps, tmp_path):
    """--contact-time 1e-5 is the LAMMPS contact time asked for (it was replaced by 1e-4 when it equalled the
    column's default), --contact hooke the Hooke law, and every segment's input is in --work-dir on one rank."""
    out = _cli("--gamma", "3", "--grains", "60", "--e", "0.8", "--engine", "lammps", "--contact-time", "1e-5",
               "--contact", "hooke", "--cycles", "1", "--transient-cycles", "1", "--work-dir", str(tmp_path / "w"),
               "--json", timeout=300)
    assert out.returncode == 0, out.stderr
    spec = json.loads(out.stdout)["config"]["spec"]
    assert spec["contact"] == "hooke" and spec["contact_time_s"] == pytest.approx(1e-5, rel=1e-9)
    inputs = sorted(os.path.basename(p) for p in glob.glob(str(tmp_path / "w" / "*.in")))
    assert inputs == ["seg-000000.in", "seg-000001.in", "settle.in"]
    text = (tmp_path / "w" / "seg-000001.in").read_text()
    assert "pair_coeff * * hooke" in text and "limit_damping" in text and "read_restart seg-000000.restart" in text


def _read_frames(path):
    from dynsys.layer.lammps.runner import read_dump

    return read_dump(path)


def test_cli_dump_writes_frames_that_parse(lammps, tmp_path):
    """``--dump``: a ``dump custom`` trajectory, one frame per sample (ITEM: TIMESTEP / NUMBER OF ATOMS / BOX
    BOUNDS / ATOMS id type radius mass x y z vx vy vz omegax omegay omegaz), each with every grain once."""
    path = tmp_path / "out.lammpstrj"
    out = _cli("--engine", "lammps", "--gamma", "3", "--grains", "300", "--e", "0.9", "--cycles", "3",
               "--transient-cycles", "1", "--samples", "8", "--dump", str(path), timeout=900)
    assert out.returncode == 0, out.stderr
    text = path.read_text()
    assert text.startswith("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n300\nITEM: BOX BOUNDS pp pp f")
    head = [ln for ln in text.splitlines() if ln.startswith("ITEM: ATOMS")][0].split()[2:]
    assert head[:10] == ["id", "type", "radius", "mass", "x", "y", "z", "vx", "vy", "vz"]
    frames = _read_frames(str(path))
    steps = [s for s, _ in frames]
    assert len(frames) == 4 * 8 + 1 and steps == sorted(set(steps))  # every sample once, the segments joined
    for _s, cols in frames:
        assert sorted(cols["id"].astype(int)) == list(range(1, 301))
        assert np.all(cols["z"] - cols["radius"] > -0.1 * cols["radius"])  # above the plate (a contact overlaps)


@pytest.mark.slow
def test_cli_dump_the_issues_command(lammps, tmp_path):
    """The acceptance command of issue 29 as written (default transient, 40 samples a period)."""
    path = tmp_path / "out.lammpstrj"
    out = _cli("--engine", "lammps", "--gamma", "3", "--grains", "300", "--e", "0.9", "--cycles", "3", "--dump",
               str(path), cwd=str(tmp_path), timeout=3600)
    assert out.returncode == 0, out.stderr
    frames = _read_frames(str(path))
    assert len(frames) == 13 * 40 + 1 and all(c["id"].size == 300 for _s, c in frames)


def test_restart_file_round_trip_is_bit_for_bit(lammps, tmp_path):
    """A run restarted from its own restart file (after its first period) equals the uninterrupted run's
    later periods bit for bit on one rank; its data file holds the same grains (positions, velocities,
    spins to the last bit; radii and masses, kept as diameters and densities, to rounding)."""
    from dynsys.layer.lammps import run_layer

    kw = dict(samples_per_cycle=20, checkpoint_every=1)
    a = run_layer(3.0, _small(seed=4, polydispersity=0.05), cycles=2, transient=1, settle_s=0.05,
                  work_dir=str(tmp_path / "a"), **kw)
    assert a.ok, a.message
    b = run_layer(3.0, _small(seed=4, polydispersity=0.05), cycles=2, transient=0,
                  restart_file=str(tmp_path / "a" / "seg-000000.restart"), **kw)
    assert b.ok, b.message
    spc = a.samples_per_cycle
    for k in ("com_z", "com_vz", "ke", "rke", "temp", "temp_com", "p_in_now", "p_dn_now", "u_wall"):
        assert np.array_equal(getattr(a, k)[spc:], getattr(b, k)), k
    for k in ("p_in", "p_wall", "p_nc", "p_dn", "p_tw"):
        assert np.array_equal(getattr(a, k)[spc:], getattr(b, k)), k
    assert np.allclose(a.time[spc:] - a.time[spc], b.time, rtol=0, atol=1e-15)  # its clock starts at the restart
    # the end state's data file (write_data) against the restart file, atom by atom
    lmp_mod = _library.load_module()
    got = []
    for cmd in ("read_restart " + str(tmp_path / "a" / "seg-000002.restart"),
                "read_data " + str(tmp_path / "a" / "seg-000002.data")):
        lmp = lmp_mod.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        try:
            for c in ("units si", "atom_style sphere", "atom_modify map array", "boundary p p f", cmd):
                lmp.command(c)
            n = lmp.get_natoms()
            order = np.argsort(lmp.numpy.extract_atom("id")[:n])
            got.append({k: np.array(lmp.numpy.extract_atom(k)[:n])[order] for k in ("x", "v", "omega", "radius",
                                                                                     "rmass")})
        finally:
            lmp.close()
    for k in ("x", "v", "omega"):  # to the bit
        assert np.array_equal(got[0][k], got[1][k]), k
    for k in ("radius", "rmass"):  # a data file keeps diameters and densities: the last bit may move
        np.testing.assert_allclose(got[0][k], got[1][k], rtol=1e-15, atol=0)


def test_a_settled_layers_restart_file_is_a_start(lammps, tmp_path):
    """A layer settled on the plate overlaps it by its contacts' deformation: its own restart file is a valid
    start (it was refused as 'a grain below the plate', so bench_lammps could not time the settled layer); a
    grain sunk half into the plate is still refused in one line."""
    from dynsys.layer.lammps import run_layer
    from dynsys.layer.lammps.runner import probe_state

    spec = _small(seed=4)
    wd = tmp_path / "s"
    run_layer(3.0, spec, cycles=1, transient=0, checkpoint_every=1, settle_s=0.1, work_dir=str(wd))
    settled = str(wd / "settled.restart")
    low = probe_state(settled, "restart")["lowest_m"]
    assert -0.05 * spec.diameter_m < low < 0.0  # resting grains overlap the plate
    run = run_layer(3.0, spec, cycles=1, transient=0, checkpoint_every=1, restart_file=settled)
    assert run.ok, run.message
    d = spec.diameter_m
    sunk = _data_file(tmp_path / "sunk.data", LayerSpec(n_grains=1, restitution=0.8, contact_time_s=2e-4, depth=1 / 9),
                      [(d, d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)])
    with pytest.raises(ParameterError, match="data_file.*overlapping"):
        run_layer(3.0, LayerSpec(n_grains=1, restitution=0.8, contact_time_s=2e-4, depth=1 / 9), data_file=sunk,
                  cycles=1, transient=0)


def test_data_file_start_and_its_refusals(lammps, tmp_path):
    """--data: a user's data file is the start (grain count and box from it); a file of another count or
    not LAMMPS' is refused in one line naming the option."""
    spec = LayerSpec(n_grains=9, restitution=0.8, friction=0.5, contact_time_s=2e-4, depth=1.0)
    d = spec.diameter_m
    rows = [((i % 3 + 0.5) * spec.box_m / 3, (i // 3 + 0.5) * spec.box_m / 3, 0.6 * d, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0)
            for i in range(9)]
    data = _data_file(tmp_path / "nine.data", spec, rows)
    out = _cli("--engine", "lammps", "--gamma", "2", "--e", "0.8", "--data", data, "--cycles", "1",
               "--transient-cycles", "1", "--json", "--contact-time", "2e-4", timeout=300)
    assert out.returncode == 0, out.stderr
    d_ = json.loads(out.stdout)
    assert d_["summary"]["n_grains"] == 9 and d_["config"]["settled"]["start"] == "data"
    bad = _cli("--engine", "lammps", "--gamma", "2", "--e", "0.8", "--grains", "10", "--data", data)
    assert bad.returncode == 2 and "--grains" in bad.stderr and bad.stderr.strip().count("\n") == 0
    junk = tmp_path / "junk.data"
    junk.write_text("not a data file\n")
    bad = _cli("--engine", "lammps", "--gamma", "2", "--e", "0.8", "--data", str(junk))
    assert bad.returncode == 2 and "--data" in bad.stderr and bad.stderr.strip().count("\n") == 0


def test_local_temperature_of_a_linear_velocity_field_in_lammps(lammps, tmp_path):
    """A 3-D layer moving as a rigid body with a velocity linear in height (shear, compression), no
    contacts: its local temperature (from LAMMPS' own dump, through the shared observables) is ≤ 1e-12 of
    its kinetic energy, its global-COM temperature is not."""
    from dynsys.layer.lammps import run_layer

    spec = LayerSpec(n_grains=64, restitution=0.8, friction=0.5, contact_time_s=2e-4, depth=1.0)
    d, L = spec.diameter_m, spec.box_m
    rows = []
    for k in range(64):  # 4 x 4 in the plane, 4 heights, well apart: no contact
        z = (4 + 3 * (k // 16)) * d
        rows.append(((k % 4 + 0.5) * L / 4, ((k // 4) % 4 + 0.5) * L / 4, z, 0.3 + 20 * z, -0.1 + 5 * z, 0.8 + 3 * z,
                     0.0, 0.0, 0.0))
    data = _data_file(tmp_path / "flow.data", spec, rows)
    run = run_layer(1.5, spec, data_file=data, cycles=1, transient=0, samples_per_cycle=40, checkpoint_every=1)
    assert run.ok, run.message
    early = slice(0, 5)  # before any grain meets another or the plate
    ke = run.ke[early]
    assert np.all(run.temp[early] <= 1e-12 * ke), run.temp[early] / ke
    assert np.all(run.temp_com[early] > 1e-3 * ke)


def test_sweep_over_gamma_and_e_is_resumable(lammps, tmp_path):
    """sweep_layer_3d: one LAMMPS run per (Γ, N, e) task; a finished sweep in its store is read back,
    not run again; another grid in the same store is refused."""
    from dynsys.explore.lammps_sweep import sweep_layer_3d

    kw = dict(n_grains=(60,), restitutions=(0.7, 0.9), spec_kw={"contact_time_s": 4e-4, "seed": 2},
              run_kw={"cycles": 1, "transient": 0, "settle_s": 0.05}, store=str(tmp_path / "sw"), workers=1,
              progress=False)
    a = sweep_layer_3d([3.0], **kw)
    assert [(r["gamma"], r["e"], r["status"]) for r in a] == [(3.0, 0.7, "completed"), (3.0, 0.9, "completed")]
    assert a[0]["power_W"] != a[1]["power_W"]  # e is passed through
    t0 = time.monotonic()
    b = sweep_layer_3d([3.0], resume=True, **kw)
    assert time.monotonic() - t0 < 1.0 and b == json.loads(json.dumps(a))
    with pytest.raises(ParameterError, match="store"):
        sweep_layer_3d([3.5], resume=True, **kw)


def test_cli_time_limit_says_how_to_resume_on_the_command_line(lammps, tmp_path):
    """A LAMMPS run stopped by --max-seconds tells a command-line user to use --resume (it said resume=True),
    and --resume then continues it."""
    wd = str(tmp_path / "w")
    args = ("--engine", "lammps", "--gamma", "3", "--grains", "60", "--e", "0.8", "--cycles", "40",
            "--transient-cycles", "0", "--work-dir", wd)
    out = _cli(*args, "--max-seconds", "20", timeout=600)
    text = out.stdout + out.stderr
    assert out.returncode == 3, text
    assert "--resume" in text and "resume=True" not in text, text


def test_spec_docstring_and_script_name_the_same_tangential_model():
    """The spec's docstring named linear_history for every contact law while Hertz used Mindlin (issue 29)."""
    from dynsys.layer.lammps import script, spec as spec_mod

    doc = spec_mod.__doc__
    assert "``tangential mindlin`` (the Hertz–Mindlin model) with ``\"hertz\"``" in doc
    assert "linear_history`` with ``\"hooke\"``" in doc
    hertz = script._model(LayerSpec(n_grains=100), 0.8)
    hooke = script._model(LayerSpec(n_grains=100, contact="hooke"), 0.8)
    assert "tangential mindlin" in hertz and "linear_history" not in hertz
    assert "tangential linear_history" in hooke


def test_settling_in_pieces_is_one_run_bit_for_bit(lammps, tmp_path):
    # the settle runs in pieces so that a deadline is checked between them; the pieces (pre no) must
    # give the one long run's state to the last bit (kinetic and rotational energy, centre of mass, top)
    from dynsys.layer.lammps import runner, script

    spec = _small(seed=4, polydispersity=0.08)
    dt = spec.timestep(0.05)[0]
    top = script.box_top(spec, 1e-3, 3.0)
    out = {}
    for chunk in (None, 37):
        wd = tmp_path / f"c{chunk}"
        wd.mkdir()
        (wd / "start.data").write_text(script.start_data(spec, top=top, hot_speed_m_s=0.0))
        cmds = script.settle_commands(spec, dt=dt, g=9.80665, settle_steps=1000, data="start.data",
                                      restart="s.restart", ranks=1, ke_file="ke.txt", steps_per_chunk=chunk)
        assert sum(c.startswith("run ") and c != "run 0 post no" for c in cmds) == (2 if chunk is None else 28)
        m = runner._Module(str(wd), None)
        try:
            m(cmds, "settle")
        finally:
            m.close()
        out[chunk] = (wd / "ke.txt").read_text().split()
    assert out[None] == out[37] and float(out[None][0]) > 0.0, out


def test_a_cold_start_keeps_its_budget_while_it_settles(lammps, tmp_path):
    # the settle was one LAMMPS run: a cold 1000-grain layer under --max-seconds 8 ran 18-20 s (its
    # 72 180 settle steps at once); now the deadline is checked between pieces of a tenth of a period
    from dynsys import Status
    from dynsys.layer.lammps import run_layer

    t0 = time.monotonic()
    run = run_layer(3.0, _small(seed=4), cycles=2, transient=0, settle_s=30.0, max_seconds=1.5,
                    work_dir=str(tmp_path / "w"))
    wall = time.monotonic() - t0
    assert run.status == Status.TIME_LIMIT, run.message
    # 30 s of settling is minutes of work for 60 grains; the margin covers a piece and the start-up at load 8
    assert wall < 1.5 + 4.0, wall
    assert not glob.glob(str(tmp_path / "w" / "*.part"))


def test_a_run_too_long_for_memory_is_refused_before_it_starts(lammps, monkeypatch):
    # fuzz api #760 of seed 9001: layer.simulate(1.87e88, engine='lammps', n_grains=134,
    # transient_cycles=10**18, max_seconds=0.809) built its segment list until a MemoryError (6.2 GB, 49 s)
    from dynsys.layer.lammps import run_layer

    monkeypatch.setenv("DYNSYS_MAX_MEMORY", "7.5e8")
    t0 = time.monotonic()
    with pytest.raises(ParameterError, match=r"transient=1000000000000000000: needs about .* of memory"):
        run_layer(3.0, _small(n=134), transient=10**18, cycles=1, max_seconds=0.8)
    # fuzz api #1689 of seed 9001: n_grains=10**18 reached numpy's allocation of 6.9 EiB (a traceback)
    with pytest.raises(ParameterError, match=r"n_grains=1000000000000000000: needs about .* of memory"):
        run_layer(3.0, _small(n=10**18), cycles=1, max_seconds=0.5)
    assert time.monotonic() - t0 < 5.0  # refused before any LAMMPS step
