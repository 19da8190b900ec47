"""The explorer (``dynsys explore``, issue 28): a local web application a person clicks through.

* :mod:`dynsys.app.server` — the Starlette application on uvicorn: the page, its assets, the JSON
  API (``/api/orbit``, ``/api/attractors``, ``/api/basins``, ``/api/continue``, ``/api/chart``, and
  the page's ``/api/trajectory``, ``/api/basins.png``, ``/api/python/<endpoint>``,
  ``/api/status``);
* :mod:`dynsys.app.pool` — the bounded pool of warm worker processes, fair between pages, whose
  running jobs can be cancelled;
* :mod:`dynsys.app.cache` — the cache folder, the only place a request can make it read or write;
* :mod:`dynsys.app.images` — the basin image as a PNG, one palette for the image and the legend;
* ``static/`` — the page (plain JavaScript and plotly.js from the ``plotly`` wheel).

A layer above ``explore`` and below the command line: this package knows no command; the command
line hands it an :class:`~dynsys.app.server.Api` (:mod:`dynsys.commands.explore`), so every answer
is made by the command that prints the same record.  Needs ``pip install 'dynsys[explore]'``.
"""
