"""Scenes: a TOML file says what to compute; a planner runs only that.

A scene declares the system (drive and grains), the Γ range and what the user
wants to see (``[outputs.<kind>]`` tables).  :func:`load_scene` parses and
validates it (every error is a :class:`~dynsys.ParameterError` naming the key
and, where it can be found, the line and column in the file);
:func:`build_plan` turns the requested outputs into a ``networkx`` DAG of
computations, and :meth:`Plan.run` executes the nodes in topological order.
Only nodes that some requested output depends on are in the graph, so a scene
that asks for a bifurcation diagram runs one lane sweep and nothing else: no
dense trajectories, no periodic-orbit solves (no multipliers), no thermal
cycles.  Each run counts what it executed (:attr:`SceneReport.counts`).

Format (every key optional except where noted; ``docs/scenes.md`` has the
reference and examples)::

    title = "..."
    [system]      frequency_hz, g, e, lambda_m, m_kg, energy_model, haff_gamma
    [gamma]       value = 4.2   or   min, max, resolution   (or both: value inside the range)
    [run]         impacts, transient, engine ("kernel"|"heyoka"|"cfunc"|"numpy": how the sweep runs,
                  dynsys.sweep's engine; the former method = "lanes"|"engine" still reads), chunk_size, workers
    [effects]     restitution (r in [0, 1)), drag = {law, coefficient}   (docs/restitution.md; every
                  output computes with them or is refused in one line: _EFFECTS_SUPPORTED)
    [outputs.bifurcation]    quantity, units, points, resolution, file  (Fig. 1)
    [outputs.trajectories]   cases, cycles, samples_per_cycle, scan_resolution, gammas, file  (Fig. 2)
    [outputs.classification] resolution, file                       (Case I-IV table)
    [outputs.energy]         resolution, energy_model, file         (Fig. 3: P and E₀)
    [outputs.stability]      resolution, file                       (multipliers vs Γ)
    [outputs.return_map]     gammas, impacts, transient, file
    [outputs.impacts]        gammas, impacts, transient, file       (impact records)
    [outputs.cascade]        bands, file                            (bifurcation cascade table)
    [outputs.family_graph]   bands, file                            (orbit-family graph)
    [outputs.restitution_gamma]    resolution, transient, keep, file  (attractor over Γ at [effects].restitution)
    [outputs.restitution_r]        gamma, r_min, r_max, resolution, transient, keep, file  (over r at fixed Γ)
    [outputs.restitution_collapse] restitutions, file                 (cascade flips against r)
    [outputs.layer]          resolution, n_grains, e, cycles, transient_cycles, seeds, restitution,
                             contact_time_s, spread_m_s, file    (the layer itself: dynsys.layer, P and E₀ vs Γ)
    [outputs.attractors]     gammas, resolution, steps, follow, file  (census of coexisting attractors)
    [outputs.basins]         gamma, phase, velocity, resolution, steps, file  (basin image)
    [outputs.branches]       gamma, range, starts, signature, y, file  (census at Γ, each orbit continued in Γ)
    [outputs.chart]          restitution, max_period, boundary_points, seed_restitution, file
                             (the (Γ, r) chart; it spans r: [effects] restitution does not enter it)

Units: Γ dimensionless, f in Hz, g in m/s², λ in m, m in kg; figures carry
their units on the axes.

The package: :mod:`~dynsys.explore.scenes.schema` (the file, :class:`Scene`,
:func:`parse_scene`), one module per output kind (``bifurcation``, ``trajectories``, ...,
``chart``: its options, files, effects, plan, writer and report section side by side),
:mod:`~dynsys.explore.scenes.scans` (the orbit scan and energies several outputs share),
:mod:`~dynsys.explore.scenes.registry` (the one table of kinds and computations),
:mod:`~dynsys.explore.scenes.base` (keys, the registry's records, the run's context),
:mod:`~dynsys.explore.scenes.plan` (:class:`Plan`, :func:`build_plan`, :func:`run_scene`) and
:mod:`~dynsys.explore.scenes.sections` (the sections of ``report.html``; the page itself is
:mod:`dynsys.explore.report`).
"""

from __future__ import annotations

# the names below are the package's API and the constants other modules and tests read from it
# ruff: noqa: F401
from dynsys.explore.scenes.attractors import FOLLOW_BRANCHES_BOUND, attractor_rows
from dynsys.explore.scenes.base import CHUNKS_DIR, _store_path
from dynsys.explore.scenes.bifurcation import FIG_BYTES_PER_POINT
from dynsys.explore.scenes.branches import BRANCH_PERIOD_BOUND, BRANCH_POINT_BYTES
from dynsys.explore.scenes.classification import case_table
from dynsys.explore.scenes.impacts import IMPACT_JSON_BYTES, _node_impacts  # noqa: F401
from dynsys.explore.scenes.plan import FIGURE_RESERVE_S, Plan, SceneReport, build_plan, run_scene
from dynsys.explore.scenes.registry import ANALYSIS_NODES, NODE_ENGINES, NODES, OUTPUT_KINDS, OUTPUTS
from dynsys.explore.scenes.scans import ORBIT_ROW_BYTES
from dynsys.explore.scenes.schema import (DEFAULT_SCENE, REPORT_NAME, Scene, default_scene_text, load_scene,
                                          output_files, parse_scene)
from dynsys.explore.scenes.trajectories import SAMPLE_BYTES, TRAJECTORY_TRANSIENT
from dynsys.config.effects import Effects
from dynsys.model.records import Status

__all__ = [
    "OUTPUT_KINDS",
    "DEFAULT_SCENE",
    "Scene",
    "Plan",
    "SceneReport",
    "load_scene",
    "parse_scene",
    "default_scene_text",
    "build_plan",
    "run_scene",
]
