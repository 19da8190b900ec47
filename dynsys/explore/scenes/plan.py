"""The plan of a scene: a ``networkx`` DAG of the computations its outputs need (each once),
checked against the memory, run-length and Γ limits before anything runs, then run in
topological order with every output written as soon as its inputs are done (:class:`Plan`),
and what the run did (:class:`SceneReport`)."""

from __future__ import annotations

import collections
import dataclasses
import os
import time as _time

import networkx as nx

from dynsys._validate import ParameterError
from dynsys.explore.report import REPORT_FILE as REPORT_NAME  # noqa: F401  (re-exported)
from dynsys.explore.scenes.base import _Ctx, _eff_suffix, _store_path
from dynsys.explore.scenes.registry import NODES, OUTPUTS
from dynsys.explore.scenes.schema import Scene, load_scene
from dynsys.model.records import Status

__all__ = ["Plan", "SceneReport", "build_plan", "run_scene"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class SceneReport:
    """What :meth:`Plan.run` did.

    Attributes
    ----------
    files : list of (path, description)
    counts : dict
        Node kind -> number of executions (``"sweep"``, ``"orbits"``, ...,
        ``"out:<kind>"``).
    work : dict
        Work units: ``lane_sweeps``, ``impacts``, ``orbit_solves`` (each computes
        Floquet multipliers), ``thermal_cycles``, ``dense_trajectories``,
        ``engine_runs``, ``cascades``, ``family_graphs``.
    timings : dict
        Node -> wall time, s.
    notes : list of str
        Things that could not be produced and why.
    elapsed_s : float
    out_dir : str
    results : dict
        Node -> its result (sweeps, orbit rows, picks, ...), for use from Python.
    report : str
        Path of the HTML report of the run (:mod:`dynsys.explore.report`; "" if
        none was written).
    status : Status
        ``COMPLETED``; ``TIME_LIMIT`` (the budget ``max_seconds`` ended the run: the
        outputs finished are written, a sweep's finished chunks are kept for
        ``--resume``, the notes say what was not run); ``PARTIAL`` (a computation
        failed, the independent outputs were written); ``FAILED`` (nothing could be
        written).
    """

    files: list
    counts: dict
    work: dict
    timings: dict
    notes: list
    elapsed_s: float
    out_dir: str
    results: dict = dataclasses.field(default_factory=dict, repr=False)
    replaced: list = dataclasses.field(default_factory=list)
    failures: list = dataclasses.field(default_factory=list)
    report: str = ""
    status: Status = Status.COMPLETED

    def __post_init__(self):
        object.__setattr__(self, "status", Status(self.status))

    @property
    def ok(self) -> bool:
        """Every computation succeeded and every output was written (:attr:`Status.COMPLETED`)."""
        return self.status == Status.COMPLETED and not self.failures

    def __repr__(self) -> str:
        extra = f", {len(self.failures)} failed" if self.failures else ""
        return (f"SceneReport(status={self.status!s}, {len(self.files) + bool(self.report)} files in "
                f"{self.out_dir!r}, {sum(self.counts.values())} computations, {len(self.notes)} notes{extra}, "
                f"elapsed {self.elapsed_s:.3g} s)")

    def summary(self) -> str:
        n = len(self.files) + (1 if self.report else 0)
        lines = [f"wrote {n} file{'s' if n != 1 else ''} to {self.out_dir} in {self.elapsed_s:.1f} s"
                 f" (status {self.status}):"]
        for p, what in self.files:
            lines.append(f"  {p}  —  {what}" + ("  (replaced the previous file)" if p in self.replaced else ""))
        if self.report:
            lines.append(f"  {self.report}  —  HTML report of this run (one file, open in a browser)")
        for n in self.notes:
            lines.append(f"  note: {n}")
        for n in self.failures:
            lines.append(f"  FAILED: {n}")
        return "\n".join(lines)


class Plan:
    """A DAG of computations for a scene (``networkx.DiGraph``).

    Nodes are tuples: computations ``(kind, *params)`` with attributes
    ``fn`` and ``kw``, and outputs ``("out", kind)``.  An edge ``a -> b`` means
    b needs a's result.  Build with :func:`build_plan`; only nodes some output
    needs are present, and equal computations requested by two outputs are one
    node.
    """

    def __init__(self, scene: Scene):
        self.scene = scene
        self.graph = nx.DiGraph()

    def _add(self, node, fn, kw, deps=()):
        if node not in self.graph:
            self.graph.add_node(node, fn=fn, kw=kw)
        for d in deps:
            self.graph.add_edge(d, node)
        return node

    def computations(self) -> list:
        """Computation nodes in execution order."""
        return [n for n in nx.topological_sort(self.graph) if n[0] != "out"]

    def run(self, out_dir: str = ".", *, executor=None, workers: int | None = None,
            progress: bool | None = None, resume: bool = False, out_argument: str = "out_dir",
            report: bool = True, max_seconds=None) -> SceneReport:
        """Execute the plan in topological order, write the outputs into ``out_dir``.

        Before any computation the plan's memory and Γ limits are checked
        (:meth:`check_limits`), the folder is created and proved writable, and a
        lock is taken on it (:class:`dynsys._io.FolderLock`: a second run into the
        same folder is refused).  Policy for an existing folder: files this run
        writes replace their previous versions atomically (listed in
        ``SceneReport.replaced``); other files are left alone.

        Parameters
        ----------
        out_dir : str
            Folder for the files (created).
        executor : concurrent.futures-style executor, optional
            Runs the parallel parts (sweeps, orbit scans); default a process pool.
        workers : int, optional
            Processes of the default pool (default ``[run].workers`` or all cores).
        progress : bool, optional
            Progress bars (default: only on a terminal).
        resume : bool, default False
            Continue sweeps an interrupted run left in ``out_dir`` (their finished
            chunks are read back; the result equals an uninterrupted run bit for bit).
        out_argument : str
            Name of ``out_dir`` in error messages (``--out`` from the command line).
        report : bool, default True
            Also write ``out_dir/report.html`` (:mod:`dynsys.explore.report`).
        max_seconds : float, Budget or None, default None
            Wall-clock budget of the whole run (:mod:`dynsys._budget`; None: no
            limit while running).  Every computation is checked against it before
            the run starts (:meth:`check_limits`); when it expires the run stops,
            writes the outputs already finished and the report, keeps a sweep's
            finished chunks in ``out_dir/.dynsys-chunks`` and returns with status
            ``TIME_LIMIT`` (``resume=True`` continues).

        Raises
        ------
        ParameterError
            Limits exceeded, folder not writable or locked by another run.
        dynsys._io.OutputError
            An output could not be written (full disk, folder made read-only):
            names the folder, the file and the outputs finished before it (every
            file is written atomically: nothing half-written is left).
        dynsys._interrupt.Interrupted
            On SIGINT/SIGTERM; its notes list what was finished and written.
        """
        from dynsys._budget import OutOfTime, as_budget
        from dynsys._interrupt import interrupted
        from dynsys._io import WRITE_ERRNOS, FolderLock, OutputError, check_writable_folder, remove_temporaries

        budget = as_budget(max_seconds)
        self.check_limits(budget=budget)
        check_writable_folder(out_argument, out_dir)
        ctx = _Ctx(self.scene, out_dir, executor, workers, progress, budget)
        ctx.resume = bool(resume)
        results: dict = {}
        counts = collections.Counter()
        timings = {}
        t_all = _time.perf_counter()
        with FolderLock(out_argument, out_dir, what=f"scene {self.scene.source}") as lock:
            if lock.stale:
                ctx.notes.append(f"took over a stale lock of pid {lock.stale.get('pid')} (no longer running)")
            remove_temporaries(out_dir)  # left by a killed run (the lock says none is running)
            failed: set = set()
            node = None
            status = Status.COMPLETED

            def kept_chunks():
                return any(n[0] == "sweep" and os.path.isdir(_store_path(ctx, n)) for n in self.graph
                           if n not in results)

            def output_error(exc, where):
                name = exc.filename or where
                return OutputError(exc.errno, exc.strerror or str(exc), folder=os.path.abspath(out_dir),
                                   file=os.fspath(name), written=[p for p, _ in ctx.files])

            try:
                # an output is written as soon as its computations are done, so that an
                # interrupt or the budget keeps every file whose inputs were finished
                for node in nx.lexicographical_topological_sort(self.graph, key=_outputs_first):
                    a = self.graph.nodes[node]
                    preds = list(self.graph.predecessors(node))
                    if any(d in failed for d in preds):
                        failed.add(node)
                        continue
                    if budget.expired():
                        raise OutOfTime(budget)
                    if node[0] == "out" and budget.remaining() < _output_reserve(node[1]):
                        # drawing a figure cannot be stopped part-way: not started this close to the end
                        raise OutOfTime(budget, [f"output {node[1]} not started: it needs about "
                                                 f"{_output_reserve(node[1]):g} s, {budget.remaining():.2g} s "
                                                 f"were left"])
                    deps = {d: results[d] for d in preds}
                    t0 = _time.perf_counter()
                    try:
                        results[node] = a["fn"](ctx, deps, **a["kw"])
                    except (ParameterError, OutOfTime, OutputError):
                        raise
                    except OSError as exc:
                        if exc.errno in WRITE_ERRNOS:  # the folder, not the computation: stop here
                            raise output_error(exc, _node_name(node)) from None
                        failed.add(node)
                        ctx.failures.append(f"{_node_name(node)}: {type(exc).__name__}: {exc}")
                        continue
                    except Exception as exc:  # one failed computation does not stop the independent ones
                        failed.add(node)
                        ctx.failures.append(f"{_node_name(node)}: {type(exc).__name__}: {exc}")
                        continue
                    timings[node] = _time.perf_counter() - t0
                    counts["out:" + node[1] if node[0] == "out" else node[0]] += 1
            except OutOfTime as exc:
                status = Status.TIME_LIMIT
                not_run = [_node_name(n) for n in self.graph if n not in results and n not in failed and n != node]
                ctx.notes.extend(exc.notes)
                ctx.notes.append(f"{budget.message()} during {_node_name(node)} (stopped); "
                                 f"not run: {', '.join(not_run) or 'nothing'}"
                                 + ("; the finished sweep chunks are kept: run again with --resume to continue"
                                    if kept_chunks() else ""))
            except KeyboardInterrupt as exc:
                from dynsys.explore.sweeps import RESUME_NOTE

                done = [_node_name(n) for n in results]
                note = (f"scene interrupted during {_node_name(node)}; finished: {', '.join(done) or 'nothing'}; "
                        f"files written: {', '.join(os.path.basename(p) for p, _ in ctx.files) or 'none'}")
                if kept_chunks():
                    note += "; finished sweep chunks are kept: run again with --resume (API: resume=True) to continue"
                exc = interrupted(exc)
                exc.notes = [n.replace(f"; {RESUME_NOTE}", "") for n in exc.notes]  # said once, below, for --resume
                raise interrupted(exc, note) from None
            if status == Status.COMPLETED and ctx.failures:
                status = Status.PARTIAL if ctx.files else Status.FAILED
            rep = SceneReport(files=ctx.files, counts=dict(counts), work=dict(ctx.work), timings=timings,
                              notes=ctx.notes, elapsed_s=_time.perf_counter() - t_all, out_dir=out_dir,
                              results={n: r for n, r in results.items() if n[0] != "out"},
                              replaced=ctx.replaced, failures=ctx.failures, status=status)
            if report:  # the HTML report of everything above (explore/report.py), written atomically
                from dynsys.explore.report import write_report
                from dynsys.explore.scenes.sections import report_data

                path = os.path.join(out_dir, REPORT_NAME)
                existed = os.path.exists(path)
                try:
                    written = write_report(report_data(self, rep), path)
                except OSError as exc:
                    if exc.errno in WRITE_ERRNOS:
                        raise output_error(exc, path) from None
                    raise
                if existed:
                    ctx.replaced.append(path)
                rep = dataclasses.replace(rep, report=written, elapsed_s=_time.perf_counter() - t_all)
        return rep

    def memory_estimate(self) -> dict:
        """Bytes each computation of the plan will hold at its peak: ``{node name: bytes}``.

        A sweep holds its arrays (:func:`dynsys.explore.sweeps.sweep_memory`); its
        figure computes the plotted quantity over every recorded impact (three
        float64 temporaries: cos, Γ cos, the selection) and hands matplotlib x
        and y of every plotted point (float64, copied twice on the way to the
        Agg path: :data:`FIG_BYTES_PER_POINT`).  Orbit scans hold the Γ grid
        and one row per Γ (:data:`ORBIT_ROW_BYTES`).  Engine runs (impacts,
        trajectories) hold their log (:data:`dynsys._limits.RECORD_BYTES_PER_IMPACT`
        per impact), the impacts output its JSON (:data:`IMPACT_JSON_BYTES`), the
        trajectories their samples (:data:`SAMPLE_BYTES`); a return map its lanes.
        ``studies/bench/bench_memory.py`` compares these with measured peaks.
        """
        out = {}
        for node in self.graph:
            cost = self._cost(node)
            if cost is not None and cost["bytes"]:
                out[_node_name(node)] = cost["bytes"]
        return out

    def _cost(self, node) -> dict | None:
        """What a computation will do, estimated before it runs (worst case over what it may meet):
        ``argument`` and ``value`` (the input that sets its length, as the scene names it),
        ``engine``, ``impacts`` (computed; divided among the workers where it runs on a pool),
        ``bytes`` (held at its peak), ``what``.  None for computations without a length of
        their own (cascade tables and the family graph are bounded inside dynsys.orbits).
        Each computation's estimate is its module's (:attr:`Node.cost`)."""
        from dynsys.explore.sweeps import available_workers

        spec = NODES.get(node[0])
        if spec is None or spec.cost is None:
            return None
        sc = self.scene
        nw = sc.run["workers"] or available_workers()
        return spec.cost(self, node, self.graph.nodes[node]["kw"], nw, sc.gamma["max"])

    def _resolution_key(self, node) -> str:
        """The scene key that set a computation's Γ resolution: ``gamma.resolution``, or the
        ``outputs.<kind>.resolution`` (``scan_resolution``) of an output that needs it."""
        res = self.graph.nodes[node]["kw"].get("resolution")
        if res == self.scene.gamma["resolution"]:
            return "gamma.resolution"
        for kind, o in self.scene.outputs.items():
            for key in ("resolution", "scan_resolution"):
                if o.get(key) == res:
                    return f"outputs.{kind}.{key}"
        return "gamma.resolution"  # pragma: no cover - every resolution comes from one of these

    def check_limits(self, *, budget=None) -> None:
        """Refuse, before computing, a plan that cannot fit in memory or time, or asks an engine for a Γ it cannot serve.

        Memory: the sum of :meth:`memory_estimate` (the computations' results are
        held until the run ends).  Time: every computation's impacts
        (``Plan._cost``) at the floor :data:`dynsys._limits.MIN_SECONDS_PER_IMPACT`,
        one by one and all together, against ``budget`` (:mod:`dynsys._budget`;
        None: a day, :data:`dynsys._limits.UNBUDGETED_SECONDS`).  Every error names
        the scene key that sets the length (``outputs.impacts.impacts``,
        ``gamma.resolution``, ...).
        """
        from dynsys._limits import MIN_SECONDS_PER_IMPACT, check_memory, check_run_length, format_bytes

        gmax = self.scene.gamma["max"]
        for node in self.graph:  # Γ first: a Γ no engine serves is the first thing to fix
            spec = NODES.get(node[0])
            if spec is not None and spec.limits is not None:
                spec.limits(self, node, self.graph.nodes[node]["kw"], gmax)
        costs = {n: c for n in self.graph if (c := self._cost(n)) is not None}
        for n, c in costs.items():  # each one alone: the error names its own key
            check_run_length(c["argument"], c["value"], engine=c["engine"], impacts=c["impacts"],
                             records=c["bytes"], record_bytes=1, budget=budget, what=c["what"])
        if costs:
            total = sum(c["bytes"] for c in costs.values())
            big = max(costs, key=lambda n: costs[n]["bytes"])
            check_memory(costs[big]["argument"], costs[big]["value"], total,
                         f"the whole scene; largest part: {_node_name(big)}, {format_bytes(costs[big]['bytes'])}")
            seconds = {n: c["impacts"] * MIN_SECONDS_PER_IMPACT[c["engine"]] for n, c in costs.items()}
            slow = max(seconds, key=seconds.get)
            c = costs[slow]
            check_run_length(c["argument"], c["value"], engine=c["engine"],
                             impacts=sum(seconds.values()) / MIN_SECONDS_PER_IMPACT[c["engine"]], budget=budget,
                             what="the whole scene")


FIGURE_RESERVE_S: float = 2.0
"""Seconds of the budget an output that draws a figure needs left to be started: matplotlib's
import and one figure take ~0.5-1.5 s on the reference machine (several times that under
load), and cannot be stopped part-way.  Text outputs (tables, JSON) need none."""


def _output_reserve(kind: str) -> float:
    return FIGURE_RESERVE_S if OUTPUTS[kind].figure else 0.0


def _outputs_first(node) -> str:
    """Sort key among nodes ready to run: outputs first, then computations (stable by name)."""
    return ("0" if node[0] == "out" else "1") + repr(node)


def _node_name(node) -> str:
    if node is None:
        return "start"
    if node[0] == "out":
        return f"output {node[1]}"
    return node[0] + ("(" + ", ".join(str(x) for x in node[1:]) + ")" if len(node) > 1 else "")


def build_plan(scene: Scene) -> Plan:
    """The minimal DAG of computations for the scene's requested outputs."""
    plan = Plan(scene)
    E = _eff_suffix(scene.effects)  # two scenes with different effects share no node (nor chunk store)

    for kind, o in scene.outputs.items():
        key, deps = OUTPUTS[kind].plan(plan, scene, o, E)
        plan._add(("out", kind), OUTPUTS[kind].write, {"key": key, "opts": o}, deps)
    return plan


def run_scene(scene: Scene | str, out_dir: str, **run_kw) -> SceneReport:
    """Load (if a path), plan and run a scene; see :meth:`Plan.run` (``resume=True`` continues
    an interrupted run's sweeps)."""
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    return build_plan(scene).run(out_dir, **run_kw)
