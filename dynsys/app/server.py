"""The explorer's web server: a Starlette application on uvicorn, its JSON API and its page.

Why Starlette on uvicorn (``docs/explore.md``): the explorer is a JSON API with a small static
page, and the API's answers must be the command line's records, refused with the command
line's messages.  Starlette is a small, well-kept ASGI toolkit that adds nothing between a
query string and a handler (FastAPI's pydantic validation would be a second vocabulary with its
own error texts; Dash and Panel/Bokeh own the page's state on the server, which makes "the same
record as ``--json``" and cancelling a running computation awkward).  Async handlers wait on
the worker pool without a thread each, and see a client that went away.  The plots are drawn by
plotly.js, which the ``plotly`` wheel ships (``plotly/package_data/plotly.min.js``) and this
server serves itself: the page needs no internet.

What the server does not know: which commands exist.  The command line layer hands it an
:class:`Api` (:mod:`dynsys.commands.explore`) — how a query becomes a command's arguments, the
picklable function a worker runs to make the record, the "copy as Python" text — so this
package stays below the command line in the layers.

Routes: ``/`` (the page), ``/static/<asset>`` (the page's scripts, from memory: a request never
names a file), ``/api/<endpoint>`` (a record), ``/api/basins.png`` (the basin image of the
same query), ``/api/python/<endpoint>`` (the Python call and the command line that give the
same record), ``/api/status`` (workers, warm-up, settings, the palette).
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import dataclasses
import json
import pathlib
import time
from typing import Callable

from dynsys.app.cache import RecordCache
from dynsys.app.images import PALETTE, UNRESOLVED_COLOUR, basin_rgb, png_rgb
from dynsys.app.pool import WorkerPool

__all__ = ["Api", "Refused", "Request", "Settings", "create_app", "serve", "SESSION_HEADER", "SLOT_HEADER"]

SESSION_HEADER = "x-dynsys-session"
"""A page's id (random per page load): its requests share a queue and cancel each other by slot."""

SLOT_HEADER = "x-dynsys-slot"
"""The panel a request is for: a newer request of the same page and slot cancels the older one."""

MEMORY_RECORDS = 32
"""Finished records kept in memory (the image of a basin record is drawn from its record)."""


class Refused(ValueError):
    """A request the command line would refuse: ``message`` is its one-line error."""

    def __init__(self, message: str, status: int = 400):
        super().__init__(message)
        self.message = message
        self.status = status


@dataclasses.dataclass(frozen=True, kw_only=True)
class Request:
    """A parsed API request: the command's arguments (``argv``, ``--json`` and the budget included)."""

    endpoint: str
    prog: str  # "dynsys orbit": the name the command line's messages start with
    argv: tuple
    max_seconds: float
    command: str  # the command line that prints the same record
    cache_argv: tuple  # what the record depends on (argv without the budget and the workers)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Settings:
    """How the server runs (``dynsys explore``'s options)."""

    host: str = "127.0.0.1"
    port: int = 0
    workers: int = 2
    cache_dir: pathlib.Path = pathlib.Path(".")
    request_seconds: float = 5.0  # default budget of an interactive request
    long_seconds: float = 120.0  # default budget of the chart and of refined images
    max_request_seconds: float = 600.0  # the most a request may ask for


@dataclasses.dataclass(frozen=True, kw_only=True)
class Api:
    """What the command line layer tells the server (see the module docstring).

    parse(endpoint, items, settings) -> Request, raising Refused; run(endpoint, argv, started) ->
    dict with ``exit_code`` and ``record`` or ``error`` (picklable: it runs in a worker);
    python(endpoint, argv) -> str; initializer: run once per worker (warm-up), picklable.
    """

    endpoints: tuple
    parse: Callable
    run: Callable
    python: Callable
    initializer: Callable | None = None
    disk_cached: frozenset = frozenset()
    image_endpoint: str | None = None
    page: dict = dataclasses.field(default_factory=dict)  # defaults the page starts from


_STATIC = pathlib.Path(__file__).resolve().parent / "static"
_ASSETS = {"explore.js": "text/javascript; charset=utf-8", "explore.css": "text/css; charset=utf-8"}


def _load_assets() -> dict:
    """Every asset the page uses, read once at start-up (a request never opens a file by name)."""
    out = {name: ((_STATIC / name).read_bytes(), kind) for name, kind in _ASSETS.items()}
    out["index.html"] = ((_STATIC / "index.html").read_bytes(), "text/html; charset=utf-8")
    try:
        import plotly

        js = pathlib.Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"
        out["plotly.min.js"] = (js.read_bytes(), "text/javascript; charset=utf-8")
    except (ImportError, OSError) as exc:  # pragma: no cover - the extra is incomplete
        raise RuntimeError("plotly (dynsys[explore]) is needed for the explorer's page: "
                           "pip install 'dynsys[explore]'") from exc
    return out


def create_app(api: Api, settings: Settings, *, pool: WorkerPool | None = None):
    """The Starlette application (the pool is started with it and closed when it stops)."""
    from starlette.applications import Starlette
    from starlette.responses import Response
    from starlette.routing import Route

    assets = _load_assets()
    cache = RecordCache(settings.cache_dir)
    memory: collections.OrderedDict = collections.OrderedDict()
    pool = pool or WorkerPool(settings.workers, initializer=api.initializer)
    started_at = time.time()

    def session_of(request) -> str:
        s = request.headers.get(SESSION_HEADER)
        if s:
            return "page:" + s[:64]
        c = request.client
        return f"conn:{c.host}:{c.port}" if c else "conn:?"

    def slot_of(request):
        s = request.headers.get(SLOT_HEADER)
        return s[:64] if s else None

    def json_response(obj, status=200, headers=None):
        body = json.dumps(obj, allow_nan=False, ensure_ascii=False)
        return Response(body, status_code=status, media_type="application/json", headers=headers)

    def refused(exc: Refused):
        return json_response({"error": exc.message, "status": "invalid-input", "exit_code": 2}, exc.status)

    async def until_disconnected(request):
        while True:
            msg = await request.receive()
            if msg["type"] == "http.disconnect":
                return

    async def compute(request, req: Request, slot):
        """(record, exit code, source) of a request: disk, memory or a worker (raced with the client)."""
        mkey = (req.endpoint, req.argv)  # the record names its budget and workers: the whole argv
        if req.endpoint in api.disk_cached:
            rec = cache.get(cache.key(req.endpoint, req.cache_argv))
            if rec is not None:
                return {"record": rec, "exit_code": 0}, "disk"
        if mkey in memory:
            memory.move_to_end(mkey)
            return memory[mkey], "memory"
        started = time.monotonic()
        job = asyncio.ensure_future(pool.run(api.run, (req.endpoint, list(req.argv), started),
                                             session=session_of(request), slot=slot,
                                             deadline=started + req.max_seconds))
        gone = asyncio.ensure_future(until_disconnected(request))
        done, _ = await asyncio.wait({job, gone}, return_when=asyncio.FIRST_COMPLETED)
        if job not in done:
            job.cancel()  # the pool stops the worker's job
            with contextlib.suppress(asyncio.CancelledError):
                await job
            return None, "gone"
        gone.cancel()
        out = job.result()
        if out.kind != "result":
            return out, "pool"
        res = out.value
        rec = res.get("record")
        if rec is not None and res.get("exit_code") in (0, 1) and rec.get("status") != "time-limit":
            memory[mkey] = res
            while len(memory) > MEMORY_RECORDS:
                memory.popitem(last=False)
            if req.endpoint in api.disk_cached and rec.get("status") == "completed":
                with contextlib.suppress(OSError):
                    cache.put(cache.key(req.endpoint, req.cache_argv), rec)
        return res, "worker"

    def answer(res, source, req: Request):
        if source == "gone":
            return Response(status_code=499)
        headers = {"X-Dynsys-Source": source}
        if req.command.isascii():
            headers["X-Dynsys-Command"] = req.command
        if source == "pool":  # the pool's own outcome: cancelled, stopped past its deadline, died, busy
            out = res
            code = {"cancelled": 409, "time-limit": 504, "busy": 503, "closed": 503}.get(out.kind, 500)
            body = {"error": out.message, "status": out.kind, "exit_code": 3 if out.kind == "time-limit" else None}
            if out.kind == "time-limit":
                body["error"] = f"{req.prog}: wall-clock budget reached: --max-seconds={req.max_seconds:g} s; " \
                                f"{out.message}"
            if out.detail:
                body["detail"] = out.detail
            return json_response(body, code, headers)
        headers["X-Dynsys-Exit-Code"] = str(res.get("exit_code"))
        notes = " | ".join((res.get("notes") or "").splitlines())
        if notes and notes.isascii():  # what the command line said on stderr (an old option's name)
            headers["X-Dynsys-Notes"] = notes[:2000]
        if res.get("record") is not None:
            return json_response(res["record"], 200, headers)
        code = res.get("exit_code")
        status = {2: 400, 3: 504}.get(code, 500)
        return json_response({"error": res.get("error", ""), "status": res.get("status", "failed"),
                              "exit_code": code}, status, headers)

    async def api_endpoint(request):
        name = request.path_params["endpoint"]
        if name not in api.endpoints:
            return json_response({"error": f"no such endpoint: /api/{name} (endpoints: "
                                           f"{', '.join('/api/' + e for e in api.endpoints)})"}, 404)
        try:
            req = api.parse(name, list(request.query_params.multi_items()), settings)
        except Refused as exc:
            return refused(exc)
        res, source = await compute(request, req, slot_of(request))
        return answer(res, source, req)

    async def basin_png(request):
        name = api.image_endpoint
        if name is None:
            return json_response({"error": "no image endpoint"}, 404)
        try:
            req = api.parse(name, list(request.query_params.multi_items()), settings)
        except Refused as exc:
            return refused(exc)
        slot = slot_of(request)
        res, source = await compute(request, req, None if slot is None else slot + ".png")
        rec = res.get("record") if isinstance(res, dict) else None
        if rec is None or rec.get("labels") is None:
            return answer(res, source, req)
        img = basin_rgb(rec["labels"], [a["label"] for a in rec.get("attractors", [])])
        return Response(png_rgb(img), media_type="image/png", headers={"Cache-Control": "no-store"})

    async def python_endpoint(request):
        name = request.path_params["endpoint"]
        if name not in api.endpoints:
            return json_response({"error": f"no such endpoint: /api/{name}"}, 404)
        try:
            req = api.parse(name, list(request.query_params.multi_items()), settings)
        except Refused as exc:
            return refused(exc)
        return json_response({"python": api.python(name, req.argv), "command": req.command})

    async def status(request):
        return json_response({
            "pool": pool.status(), "endpoints": list(api.endpoints), "palette": list(PALETTE),
            "unresolved_colour": UNRESOLVED_COLOUR, "page": api.page, "uptime_s": time.time() - started_at,
            "settings": {"request_seconds": settings.request_seconds, "long_seconds": settings.long_seconds,
                         "max_request_seconds": settings.max_request_seconds, "workers": settings.workers}})

    async def page(request):
        body, kind = assets["index.html"]
        return Response(body, media_type=kind, headers={"Cache-Control": "no-store"})

    async def static(request):
        name = request.path_params["name"]
        if name not in assets or name == "index.html":
            return Response("not found", status_code=404)
        body, kind = assets[name]
        return Response(body, media_type=kind, headers={"Cache-Control": "max-age=3600"})

    async def favicon(request):
        return Response(status_code=204)

    @contextlib.asynccontextmanager
    async def lifespan(app):
        pool.start(asyncio.get_running_loop())
        try:
            yield
        finally:
            pool.close()

    app = Starlette(routes=[
        Route("/", page), Route("/favicon.ico", favicon), Route("/static/{name}", static),
        Route("/api/status", status), Route("/api/basins.png", basin_png),
        Route("/api/python/{endpoint}", python_endpoint), Route("/api/{endpoint}", api_endpoint),
    ], lifespan=lifespan)
    app.state.pool = pool
    return app


def serve(api: Api, settings: Settings, *, open_browser: bool = False, announce=lambda line, url: print(line),
          max_seconds: float | None = None) -> str:
    """Run the server until SIGINT/SIGTERM (uvicorn's graceful shutdown stops the pool).

    Binds ``settings.host:settings.port`` (port 0: a free one) before anything starts, says where
    with ``announce(line, url)``, and returns when the server has stopped: ``"max-seconds"`` when
    ``max_seconds`` ended it, else ``"stopped"`` (after SIGINT/SIGTERM uvicorn raises the captured
    signal again once it has shut down, which the command line turns into exit 130).
    """
    import socket

    import uvicorn

    settings.cache_dir.mkdir(parents=True, exist_ok=True)
    family = socket.AF_INET6 if ":" in settings.host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((settings.host, settings.port))
    sock.listen(64)
    sock.set_inheritable(False)
    port = sock.getsockname()[1]
    host = f"[{settings.host}]" if family == socket.AF_INET6 else settings.host
    url = f"http://{host}:{port}/"
    app = create_app(api, settings)
    config = uvicorn.Config(app, log_level="warning", lifespan="on", timeout_graceful_shutdown=2,
                            access_log=False)
    server = uvicorn.Server(config)
    announce(f"dynsys explore: serving on {url} (cache {settings.cache_dir}; {settings.workers} worker(s); "
             f"Ctrl-C stops)", url)
    import threading

    timers = []
    if open_browser:
        import webbrowser

        timers.append(threading.Timer(0.5, webbrowser.open, (url,)))
    ended = {"by": "stopped"}
    if max_seconds is not None:
        def stop():
            ended["by"] = "max-seconds"
            server.should_exit = True  # uvicorn's graceful shutdown, as on Ctrl-C

        timers.append(threading.Timer(max_seconds, stop))
    for t in timers:
        t.daemon = True
        t.start()
    try:
        server.run(sockets=[sock])
    finally:
        for t in timers:
            t.cancel()
        app.state.pool.close()  # idempotent: the lifespan closed it unless start-up failed
        with contextlib.suppress(OSError):
            sock.close()
    return ended["by"]

