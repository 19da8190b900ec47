"""The one table of a scene's output kinds and computations.

Every ``[outputs.<kind>]`` is one module of this package; its :class:`~dynsys.explore.scenes.base.OutputKind`
(options, files, effects, plan, writer, report section) is listed here in the order the
documentation gives them, and every computation (:class:`~dynsys.explore.scenes.base.Node`)
under its name.  A new output kind is a new module with a ``KIND`` (and its ``NODES``), added
to :data:`_MODULES`.
"""

from __future__ import annotations

from dynsys.explore.scenes import (
    attractors,
    basins,
    bifurcation,
    branches,
    cascade,
    chart,
    classification,
    energy,
    family_graph,
    impacts,
    layer,
    restitution_collapse,
    restitution_gamma,
    restitution_r,
    return_map,
    scans,
    stability,
    trajectories,
)

__all__ = ["OUTPUTS", "OUTPUT_KINDS", "NODES", "NODE_ENGINES", "ANALYSIS_NODES"]

_MODULES = (bifurcation, trajectories, classification, energy, stability, return_map, impacts, cascade, family_graph,
            restitution_gamma, restitution_r, restitution_collapse, layer, attractors, basins, branches, chart)
"""The output kinds' modules, in the order of ``docs/scenes.md``."""

OUTPUTS = {m.KIND.name: m.KIND for m in _MODULES}
"""kind -> :class:`~dynsys.explore.scenes.base.OutputKind`."""

OUTPUT_KINDS: tuple[str, ...] = tuple(OUTPUTS)
"""Names of the ``[outputs.<kind>]`` tables a scene may request."""

NODES = {}
for _m in (bifurcation, scans, trajectories, return_map, impacts, cascade, family_graph, restitution_gamma, layer,
           attractors, basins, branches, chart):
    NODES.update(getattr(_m, "NODES", {}))
_ORDER = ("sweep", "orbits", "energy", "case_picks", "trajectories", "trajectories_at", "return_map", "impacts",
          "cascades", "family_graph", "restitution_cascades", "restitution_diagram", "layer", "attractors", "follow",
          "basins", "branches", "chart")
NODES = {k: NODES[k] for k in _ORDER} | {k: v for k, v in NODES.items() if k not in _ORDER}
"""node kind -> :class:`~dynsys.explore.scenes.base.Node`: every computation a plan can hold."""

NODE_ENGINES: dict[str, str] = {k: n.engine for k, n in NODES.items()}
"""Engine of each computation of a plan, as ``--plan`` shows it: ``lanes`` (the compiled
closed-form step of the sweeps; ``[run] engine = "heyoka"``: heyoka), ``kernel`` (the orbit
searches and, where no orbit converged, the energy's time-average run), ``heyoka`` (engine
runs), ``heyoka+kernel`` (trajectories at given Γ: the orbit search on the kernel, the run on
heyoka).  The computations that run an engine themselves take it from their Node
(``trajectories``, ``trajectories_at``, ``impacts``: the first name), so the plan cannot say
one engine and the run use another."""

ANALYSIS_NODES = frozenset(k for k, n in NODES.items() if n.analysis)
"""Computations whose engine is the analysis engine built from the scene's effects
(:func:`dynsys.engines.protocol.default_engine_name`: the kernel, heyoka with drag)."""

# the tables as they were before the split (one view each)
_OUTPUTS = {k: v.options for k, v in OUTPUTS.items()}
_SUFFIXES = {k: v.suffixes for k, v in OUTPUTS.items()}
_DERIVED = {k: v.derived for k, v in OUTPUTS.items() if v.derived}
_EFFECTS_SUPPORTED = {k: v.effects for k, v in OUTPUTS.items() if v.effects}
_EFFECTS_REFUSED = {k: v.refused for k, v in OUTPUTS.items() if v.refused}
