// dynsys explore: the page.  A thin client of the JSON API (/api/*): every number drawn here is
// read from a record the server's commands made; nothing is computed in the browser except
// pixel <-> data coordinates and the wrapping of phases for display.
"use strict";

const TWO_PI = 2 * Math.PI;
const S = {
  session: (self.crypto && crypto.randomUUID) ? crypto.randomUUID() : String(Math.random()).slice(2),
  palette: [], unresolved: "#000000", page: {}, settings: {},
  pick: null, census: null, selected: null, basins: null, basinQuery: null, chart: null,
  queries: {}, controllers: {}, trajectories: {}, start: null, seq: 0,
};
window.explore = S; // the browser test reads the state and asks for pixel positions

const $ = (id) => document.getElementById(id);
const fmt = (x, d = 4) => (x === null || x === undefined) ? "–" : (typeof x === "number" ? +x.toPrecision(d) + "" : String(x));
const wrapPhase = (a) => a - TWO_PI * Math.floor((a + Math.PI) / TWO_PI);
const mod2pi = (a) => a - TWO_PI * Math.floor(a / TWO_PI);

// -- the API ---------------------------------------------------------------------------------
async function api(endpoint, params, slot) {
  if (S.controllers[slot]) S.controllers[slot].abort();
  const ctl = new AbortController();
  S.controllers[slot] = ctl;
  const query = new URLSearchParams(params).toString();
  S.queries[slot] = {endpoint, query};
  let resp;
  try {
    resp = await fetch(`/api/${endpoint}?${query}`, {signal: ctl.signal,
      headers: {"X-Dynsys-Session": S.session, "X-Dynsys-Slot": slot}});
  } catch (e) {
    return {aborted: e.name === "AbortError", error: e.name === "AbortError" ? "" : String(e)};
  } finally {
    if (S.controllers[slot] === ctl) delete S.controllers[slot];
  }
  let body = null;
  try { body = await resp.json(); } catch (e) { body = {error: `HTTP ${resp.status}`}; }
  if (ctl.signal.aborted) return {aborted: true};
  return {ok: resp.ok, status: resp.status, body, command: resp.headers.get("X-Dynsys-Command"),
          source: resp.headers.get("X-Dynsys-Source"), query};
}

function setMessage(panel, text, isError = false) {
  const el = $(`${panel}-message`);
  el.textContent = text || "";
  el.classList.toggle("error", !!isError);
}

function effectsText(eff) {
  if (!eff) return "";
  const parts = [`restitution r = ${eff.restitution}`];
  parts.push(eff.drag ? `drag ${eff.drag.law}:${eff.drag.coefficient}` : "no drag");
  return parts.join(", ");
}

function setSource(panel, rec, extra = "") {
  const el = $(`${panel}-source`);
  if (!rec) { el.textContent = ""; return; }
  const bits = [];
  if (rec.engine) bits.push(`engine: ${rec.engine}`);
  if (rec.effects) bits.push(`effects: ${effectsText(rec.effects)}`);
  if (rec.status) bits.push(`status: ${rec.status}`);
  if (typeof rec.elapsed_s === "number") bits.push(`${rec.elapsed_s.toFixed(2)} s`);
  el.textContent = bits.join(" · ") + (extra ? ` · ${extra}` : "");
  el.dataset.engine = rec.engine || "";
}

function failed(panel, res) {
  if (res.aborted) return true;
  if (!res.ok) {
    const b = res.body || {};
    setMessage(panel, b.error || res.error || `HTTP ${res.status}`, true);
    return true;
  }
  return false;
}

// -- server status: the warm-up of the workers shown, not a frozen page ------------------------
async function pollStatus() {
  let st;
  try { st = await (await fetch("/api/status")).json(); } catch (e) { return; }
  S.palette = st.palette; S.unresolved = st.unresolved_colour; S.page = st.page; S.settings = st.settings;
  const ws = st.pool.workers;
  const warming = ws.filter((w) => w.state === "starting" || w.state === "warming");
  const busy = ws.filter((w) => w.state === "busy").length;
  const el = $("server-status");
  if (warming.length) {
    const t = Math.max(...warming.map((w) => w.for_s));
    el.textContent = `starting ${warming.length} of ${ws.length} worker(s): loading the compiled analysis step ` +
      `(${t.toFixed(0)} s; the first time on a machine it compiles, ~20-40 s)…`;
    el.classList.add("busy");
  } else {
    el.textContent = `${ws.length} worker(s) ready, ${busy} busy`;
    el.classList.remove("busy");
  }
  S.ready = warming.length === 0;
  setTimeout(pollStatus, warming.length || busy ? 700 : 3000);
}

// -- the chart -------------------------------------------------------------------------------
const CHART_LAYOUT = {
  margin: {l: 48, r: 10, t: 8, b: 38}, dragmode: false, hovermode: "closest", showlegend: true,
  legend: {font: {size: 10}, x: 1, xanchor: "right", y: 1, bgcolor: "rgba(255,255,255,0.7)"},
  xaxis: {title: {text: "Γ", standoff: 4}, range: [1.0, 4.2], zeroline: false},
  yaxis: {title: {text: "restitution r", standoff: 4}, range: [0, 1], zeroline: false},
};

async function loadChart() {
  setMessage("chart", "computing the (Γ, r) chart (once; then kept on disk)…");
  const t0 = performance.now();
  const res = await api("chart", {}, "chart");
  if (failed("chart", res)) { drawChart(null); return; }
  S.chart = res.body;
  setSource("chart", res.body, res.source === "disk" ? "from the disk cache" : "");
  setMessage("chart", res.body.status === "completed" ? "" : res.body.message);
  drawChart(res.body);
  S.chartMs = performance.now() - t0;
}

function drawChart(ch) {
  const traces = [];
  if (ch) {
    for (const L of ch.loci) {
      const fold = L.kind === "fold";
      traces.push({x: L.points.gamma, y: L.points.restitution, mode: "lines", type: "scatter",
        name: fold ? "fold (period 1)" : `flip (period ${L.period})`, hoverinfo: "name",
        line: {color: fold ? "#ff7f0e" : "#1f77b4", width: fold ? 2 : (L.period == 1 ? 1.6 : 1)}});
    }
    const c = ch.chattering, g = ch.grazing, a = ch.accumulation;
    if (c && c.r.length) traces.push({x: c.gamma, y: c.r, mode: "lines+markers", name: "chattering boundary",
      line: {color: "#2ca02c", dash: "dash", width: 1.2}, marker: {size: 3}, hoverinfo: "name"});
    if (g && g.r.length) traces.push({x: g.gamma, y: g.r, mode: "lines+markers", name: "lower end (grazing / fold)",
      line: {color: "#7f7f7f", dash: "dot", width: 1.2}, marker: {size: 3}, hoverinfo: "name"});
    if (a && a.r.length) traces.push({x: a.gamma, y: a.r, mode: "markers", name: "cascade accumulation Γ∞",
      marker: {color: "#d62728", size: 4, symbol: "x"}, hoverinfo: "name"});
  }
  traces.push({x: [], y: [], mode: "markers", name: "picked (Γ, r)", showlegend: false,
    marker: {color: "#000", size: 11, symbol: "circle-open", line: {width: 2}}, hoverinfo: "skip"});
  Plotly.newPlot("chart-plot", traces, CHART_LAYOUT, {displayModeBar: false, responsive: true}).then(bindChart);
}

function axes() {
  const gd = $("chart-plot"), L = gd._fullLayout;
  return {gd, xa: L.xaxis, ya: L.yaxis, box: gd.querySelector(".nsewdrag"), rect: gd.getBoundingClientRect()};
}

// client (CSS px) -> data, snapped to a step no finer than a screen pixel (a click means no more)
function niceStep(perPixel) {
  const e = Math.pow(10, Math.floor(Math.log10(perPixel)));
  for (const m of [1, 2, 5, 10]) if (m * e >= perPixel) return m * e;
  return 10 * e;
}
function snap(x, step) {
  const d = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  return parseFloat((Math.round(x / step) * step).toFixed(d));
}
// (the plot area starts at the axes' _offset inside the graph's box)
function dataAt(clientX, clientY) {
  const {xa, ya, rect} = axes();
  const gx = xa.p2c(clientX - rect.left - xa._offset), gy = ya.p2c(clientY - rect.top - ya._offset);
  // two screen pixels: what a click can mean
  const sx = niceStep(2 * Math.abs(xa.p2c(1) - xa.p2c(0))), sy = niceStep(2 * Math.abs(ya.p2c(0) - ya.p2c(1)));
  return {gamma: snap(gx, sx), restitution: snap(gy, sy)};
}
// data -> client px (the browser test clicks here)
S.chartPixel = function (gamma, r) {
  const {xa, ya, rect} = axes();
  return {x: rect.left + xa._offset + xa.c2p(gamma), y: rect.top + ya._offset + ya.c2p(r)};
};

function bindChart() {
  const {box} = axes();
  if (!box || box.dataset.bound) return;
  box.dataset.bound = "1";
  box.style.cursor = "crosshair";
  let dragging = false, last = 0;
  box.addEventListener("mousedown", (ev) => { if (ev.button === 0) { dragging = true; ev.preventDefault(); } });
  window.addEventListener("mousemove", (ev) => {
    if (!dragging) return;
    const now = performance.now();
    if (now - last < 120) return;
    last = now;
    const p = dataAt(ev.clientX, ev.clientY);
    if (valid(p)) pick(p.gamma, p.restitution, {light: true});
  });
  window.addEventListener("mouseup", (ev) => {
    if (!dragging) return;
    dragging = false;
    const p = dataAt(ev.clientX, ev.clientY);
    if (valid(p)) pick(p.gamma, p.restitution);
  });
}

const valid = (p) => p.gamma > 1 && p.restitution >= 0 && p.restitution < 1;

function markPick() {
  const gd = $("chart-plot");
  if (!gd.data) return;
  const i = gd.data.length - 1;
  Plotly.restyle(gd, {x: [[S.pick.gamma]], y: [[S.pick.restitution]]}, [i]);
  $("gamma-input").value = S.pick.gamma;
  $("restitution-input").value = S.pick.restitution;
}

// -- a pick: every panel asks for its record ---------------------------------------------------
function pick(gamma, restitution, opts = {}) {
  S.pick = {gamma, restitution};
  S.seq += 1;
  // everything asked for the previous point is stale now: give it up (the server stops its work)
  for (const [slot, ctl] of Object.entries(S.controllers)) if (slot !== "chart") ctl.abort();
  markPick();
  loadCensus(S.seq);
  if (!opts.light) loadBasins(64);
}

async function loadCensus(seq) {
  const {gamma, restitution} = S.pick;
  setMessage("census", `census of 64 × 64 starts at Γ = ${gamma}, r = ${restitution}…`);
  const t0 = performance.now();
  const res = await api("attractors", {gamma, restitution}, "census");
  if (res.aborted || seq !== S.seq) return;
  if (failed("census", res)) return;
  S.census = res.body;
  S.censusMs = performance.now() - t0;
  setSource("census", res.body, `${res.body.n_starts} starts`);
  setMessage("census", res.body.status === "completed" ? "" : res.body.message);
  drawCensus(res.body);
  const periodic = res.body.attractors.findIndex((a) => a.orbit);
  select(periodic >= 0 ? periodic : 0, seq);
  loadOrbits(seq);
}

const colour = (k) => S.palette[k % S.palette.length] || "#888";

function drawCensus(c) {
  const traces = c.attractors.map((a, k) => ({type: "bar", orientation: "h", y: ["basins"], x: [a.fraction],
    name: a.signature, marker: {color: colour(k)}, hovertemplate: `${a.signature}: %{x:.4f}<extra></extra>`}));
  if (c.unresolved && c.unresolved.fraction > 0) traces.push({type: "bar", orientation: "h", y: ["basins"],
    x: [c.unresolved.fraction], name: "unresolved", marker: {color: S.unresolved},
    hovertemplate: "unresolved: %{x:.4f}<extra></extra>"});
  Plotly.react("census-bar", traces, {barmode: "stack", showlegend: false, margin: {l: 4, r: 4, t: 2, b: 18},
    xaxis: {range: [0, 1], tickformat: ".0%", fixedrange: true}, yaxis: {visible: false, fixedrange: true}},
    {displayModeBar: false, responsive: true});
  const tb = $("census-table").querySelector("tbody");
  tb.innerHTML = "";
  c.attractors.forEach((a, k) => {
    const tr = document.createElement("tr");
    tr.dataset.signature = a.signature;
    tr.dataset.fraction = String(a.fraction); // full precision (the browser test compares it)
    tr.dataset.index = String(k);
    const what = a.multipliers ? "μ = " + a.multipliers.map(mult).join(", ")
      : (a.lyapunov_exponents ? "λ = " + a.lyapunov_exponents.map((x) => fmt(x, 4)).join(", ") : "–");
    const cells = [`<span class="swatch" style="background:${colour(k)}"></span>`, a.signature, a.kind,
      `${(100 * a.fraction).toFixed(2)} %`, a.orbit ? a.orbit.case : "–", what];
    cells.forEach((html, i) => { const td = document.createElement("td"); td.innerHTML = html;
      if (i === 3 || i === 5) td.className = "num"; tr.appendChild(td); });
    tr.addEventListener("click", () => select(k, S.seq));
    tb.appendChild(tr);
  });
  if (c.unresolved && c.unresolved.count) {
    const tr = document.createElement("tr");
    tr.innerHTML = `<td><span class="swatch" style="background:${S.unresolved}"></span></td><td>unresolved</td>` +
      `<td></td><td class="num">${(100 * c.unresolved.fraction).toFixed(2)} %</td><td></td>` +
      `<td>${Object.entries(c.unresolved.reasons).map(([k, v]) => `${v} ${k}`).join("; ")}</td>`;
    tb.appendChild(tr);
  }
}

function mult(z) {
  if (Array.isArray(z)) return `${fmt(z[0], 4)}${z[1] < 0 ? "−" : "+"}${fmt(Math.abs(z[1]), 4)}i`;
  return fmt(z, 4);
}

function select(k, seq) {
  S.selected = k;
  for (const tr of $("census-table").querySelectorAll("tbody tr")) tr.classList.toggle("selected", tr.dataset.index === String(k));
  const a = S.census && S.census.attractors[k];
  if (!a) return;
  drawHeight();
  loadBranch(a, seq);
}

// -- orbits: each attractor in the (phase, w⁻) plane, and the selected one's height over time ----
function trajectoryParams(a) {
  const rep = a.representative;
  const n = a.orbit ? Math.min(400, Math.max(8, 3 * a.orbit.pattern.length)) : 300;
  return {gamma: S.pick.gamma, restitution: S.pick.restitution, start_phase: rep.phase,
    start_velocity: rep.velocity, start_height: rep.height, transient: S.census.n_steps, impacts: n, samples: 48};
}

async function loadOrbits(seq) {
  const c = S.census;
  S.trajectories = {};
  setMessage("orbit", "");
  drawOrbitPlane();
  await Promise.all(c.attractors.map(async (a, k) => {
    const res = await api("trajectory", trajectoryParams(a), `trajectory-${k}`);
    if (res.aborted || seq !== S.seq) return;
    if (!res.ok) { setMessage("orbit", (res.body || {}).error || "trajectory failed", true); return; }
    S.trajectories[k] = res.body;
    if (k === S.selected) drawHeight();
  }));
  if (seq !== S.seq) return;
  const any = Object.values(S.trajectories)[0];
  setSource("orbit", {engine: c.engine, effects: c.effects, status: c.status},
    "periodic: Newton-solved impacts; chaotic: impacts of a kernel run from its representative start");
  if (any) setSource("height", {engine: any.engine, effects: any.effects, status: any.status},
    "dense kernel trajectory (closed-form flights)");
  drawOrbitPlane();
}

function drawOrbitPlane() {
  const c = S.census, traces = [];
  if (c) c.attractors.forEach((a, k) => {
    if (a.orbit) {
      traces.push({x: a.orbit.phases.map(mod2pi), y: a.orbit.relative_velocities, mode: "markers", type: "scatter",
        name: a.signature, marker: {color: colour(k), size: 9, symbol: "circle-open", line: {width: 2}},
        hovertemplate: `${a.signature}<br>φ=%{x:.6f} rad<br>w⁻=%{y:.6f} g/ω<extra></extra>`});
    } else if (S.trajectories[k]) {
      const im = S.trajectories[k].impacts;
      traces.push({x: im.phase.map(mod2pi), y: im.v_rel, mode: "markers", type: "scattergl", name: a.signature,
        marker: {color: colour(k), size: 3}, hovertemplate: `${a.signature}<extra></extra>`});
    }
  });
  if (S.start && S.start.run) {
    const im = S.start.run.impacts;
    traces.push({x: im.phase.map(mod2pi), y: im.v_rel, mode: "lines+markers", type: "scatter",
      name: "clicked start", line: {color: "#000", width: 0.6}, marker: {size: 4, color: "#000"}});
  }
  Plotly.react("orbit-plane", traces, {margin: {l: 50, r: 8, t: 6, b: 36}, showlegend: true,
    legend: {font: {size: 10}}, xaxis: {title: {text: "impact phase φ mod 2π (rad)", standoff: 2}, range: [0, TWO_PI]},
    yaxis: {title: {text: "w⁻ = V⁻ − u (g/ω)", standoff: 2}}}, {displayModeBar: false, responsive: true});
}

function drawHeight() {
  const useStart = S.start && S.start.run && S.start.fresh;
  const k = S.selected;
  const run = useStart ? S.start.run : S.trajectories[k];
  const a = S.census && S.census.attractors[k];
  $("height-title").textContent = useStart ? "height over the plate: the clicked start"
    : `height over the plate: ${a ? a.signature : ""}`;
  if (!run || !run.trajectory) { Plotly.react("height-plot", [], {margin: {t: 6}}, {displayModeBar: false}); return; }
  const tr = run.trajectory;
  // the first cycles of the record (the orbit after its transient, or the start from its beginning)
  const t0 = tr.time[0], cycles = useStart ? 12 : (a && a.orbit ? Math.max(2, 2 * (a.orbit.period || 1)) : 8);
  const keep = tr.time.map((t) => (t - t0) <= cycles * TWO_PI);
  const x = tr.time.filter((_, i) => keep[i]).map((t) => (t - t0) / TWO_PI);
  const yb = tr.ball_position.filter((_, i) => keep[i]), yp = tr.plate_position.filter((_, i) => keep[i]);
  Plotly.react("height-plot", [
    {x, y: yp, mode: "lines", name: "plate", line: {color: "#7f7f7f", width: 1.2}},
    {x, y: yb, mode: "lines", name: "ball", line: {color: useStart ? "#000" : colour(k), width: 1.6}},
  ], {margin: {l: 50, r: 8, t: 6, b: 36}, legend: {font: {size: 10}},
      xaxis: {title: {text: "time (plate cycles from the first recorded impact)", standoff: 2}},
      yaxis: {title: {text: "height (g/ω²)", standoff: 2}}}, {displayModeBar: false, responsive: true});
  setMessage("height", useStart ? `from φ = ${fmt(S.start.phase, 6)} rad, w = ${fmt(S.start.velocity, 6)} g/ω (no transient)`
    : (a ? `after ${S.census.n_steps} impacts from its representative start` : ""));
}

// -- basins ------------------------------------------------------------------------------------
async function loadBasins(resolution) {
  const {gamma, restitution} = S.pick;
  const seq = S.seq;
  const params = {gamma, restitution, resolution};
  // 64²: in the worker's own process (no pool start-up for 4096 pixels), a budget a loaded machine can
  // keep (its census and its one chunk of pixels); 256²: the command's pool of all cores, the long budget
  if (resolution <= 64) { params.workers = 1; params.max_seconds = 20; }
  else params.max_seconds = S.settings.long_seconds || 120;
  setMessage("basins", `basin image ${resolution} × ${resolution} at Γ = ${gamma}, r = ${restitution}…`);
  const t0 = performance.now();
  const res = await api("basins", params, "basins");
  if (res.aborted || seq !== S.seq) return;
  if (failed("basins", res)) return;
  const b = res.body;
  S.basins = b;
  S.basinQuery = res.query;
  setSource("basins", b, `${b.shape[0]} × ${b.shape[1]} pixels`);
  setMessage("basins", b.status === "completed" ? "" : b.message);
  const img = $("basin-image");
  await new Promise((ok) => { img.onload = ok; img.onerror = ok; img.src = `/api/basins.png?${res.query}`; });
  S.basinMs = performance.now() - t0;
  $("basin-x").textContent = `take-off phase φ: ${fmt(b.phase[0], 3)} … ${fmt(b.phase[1], 3)} rad (pixel centres) →`;
  $("basin-y").textContent = `take-off velocity w: ${fmt(b.velocity[0], 3)} … ${fmt(b.velocity[1], 3)} g/ω →`;
  const lg = $("basin-legend");
  lg.innerHTML = b.attractors.map((a, k) => `<span><span class="swatch" style="background:${colour(k)}"></span> ` +
    `${a.signature} ${(100 * a.fraction).toFixed(1)} %</span>`).join("") +
    (b.unresolved.count ? `<span><span class="swatch" style="background:${S.unresolved}"></span> unresolved ` +
      `${(100 * b.unresolved.fraction).toFixed(1)} %</span>` : "");
}

function basinCell(ev) {
  const b = S.basins;
  if (!b || !b.labels) return null;
  const img = $("basin-image"), r = img.getBoundingClientRect();
  const [n, m] = b.shape;
  const i = Math.min(n - 1, Math.max(0, Math.floor((ev.clientX - r.left) / r.width * n)));
  const j = Math.min(m - 1, Math.max(0, Math.floor((r.bottom - ev.clientY) / r.height * m)));
  const [p0, p1] = b.phase, [v0, v1] = b.velocity;
  const phase = n > 1 ? p0 + (p1 - p0) * i / (n - 1) : p0;
  const velocity = m > 1 ? v0 + (v1 - v0) * j / (m - 1) : v0;
  const label = b.labels[i][j];
  const k = b.attractors.findIndex((a) => a.label === label);
  return {i, j, phase, velocity, label, name: k >= 0 ? b.attractors[k].signature : "unresolved"};
}

function bindBasins() {
  const img = $("basin-image"), hv = $("basin-hover");
  img.addEventListener("mousemove", (ev) => {
    const c = basinCell(ev);
    hv.textContent = c ? `φ = ${fmt(c.phase, 4)}, w = ${fmt(c.velocity, 4)}: ${c.name}` : "";
  });
  img.addEventListener("mouseleave", () => { hv.textContent = ""; });
  img.addEventListener("click", async (ev) => {
    const c = basinCell(ev);
    if (!c) return;
    S.start = {phase: c.phase, velocity: c.velocity, name: c.name, fresh: true};
    const res = await api("trajectory", {gamma: S.pick.gamma, restitution: S.pick.restitution, start_phase: c.phase,
      start_velocity: c.velocity, impacts: 60, samples: 48}, "trajectory-start");
    if (res.aborted) return;
    if (failed("height", res)) return;
    S.start.run = res.body;
    S.queries["height"] = {endpoint: "trajectory", query: res.query};
    setSource("height", res.body, `the start of pixel (${c.i}, ${c.j}), which reaches ${c.name}`);
    drawHeight();
    drawOrbitPlane();
  });
  $("refine").addEventListener("click", () => { if (S.pick) loadBasins(S.page.basin_refined || 256); });
}

// -- the branch through the selected orbit -------------------------------------------------------
async function loadBranch(a, seq) {
  const {gamma, restitution} = S.pick;
  if (!a.orbit) {
    setMessage("branch", `${a.signature} is not a periodic orbit: no branch to continue (pick a periodic attractor)`);
    Plotly.react("branch-plot", [], {margin: {t: 6}}, {displayModeBar: false});
    return;
  }
  const [lo0, hi0] = S.page.branch_range || [1.0, 6.0];
  const range = `${Math.min(lo0, gamma)},${Math.max(hi0, gamma + 1)}`;
  $("branch-title").textContent = `branch of ${a.signature} in Γ at r = ${restitution}`;
  setMessage("branch", `continuing ${a.signature} in Γ ∈ [${range.replace(",", ", ")}]…`);
  const res = await api("continue", {gamma, restitution, gamma_range: range, signature: a.signature}, "branch");
  if (res.aborted || seq !== S.seq) return;
  if (failed("branch", res)) return;
  const rec = res.body;
  setSource("branch", rec, `${rec.branches.length} branch(es)`);
  setMessage("branch", rec.branches.length ? "" : `no orbit ${a.signature} in the continuation's own census ` +
    `(${rec.census ? rec.census.starts : "?"} starts): nothing to continue`);
  drawBranch(rec, a);
}

function drawBranch(rec, a) {
  const traces = [], seen = new Set();
  rec.branches.forEach((br, bi) => {
    const P = br.points, n = P.values.length, col = colour(S.selected || 0);
    const m = P.impact_phases.length ? P.impact_phases[0].length : 0;
    let i = 0;
    while (i < n) {
      let j = i;
      while (j + 1 < n && P.stable[j + 1] === P.stable[i]) j++;
      const lo = Math.max(0, i - 1), stable = P.stable[i];
      for (let k = 0; k < m; k++) {
        const x = [], y = [];
        for (let q = lo; q <= j; q++) {
          const v = wrapPhase(P.impact_phases[q][k]);
          if (y.length && Math.abs(v - y[y.length - 1]) > Math.PI) { x.push(null); y.push(null); }
          x.push(P.values[q]); y.push(v);
        }
        const name = stable ? `${br.signature} stable` : `${br.signature} unstable`;
        traces.push({x, y, mode: "lines", name, legendgroup: name, showlegend: !seen.has(name) && k === 0,
          line: {color: col, dash: stable ? "solid" : "dash", width: stable ? 2 : 1.2}, hoverinfo: "x+y+name"});
        if (k === 0) seen.add(name);
      }
      i = j + 1;
    }
    const sp = br.special_points.filter((s) => s.kind !== "range-end");
    if (sp.length) traces.push({x: sp.map((s) => s.parameter), y: sp.map((s) => wrapPhase(s.state[0])), mode: "markers",
      name: "special points", showlegend: bi === 0, marker: {symbol: "diamond-open", size: 9, color: "#000", line: {width: 1.5}},
      text: sp.map((s) => `${s.kind} at Γ = ${s.parameter}<br>${s.detail || ""}`), hovertemplate: "%{text}<extra></extra>"});
  });
  Plotly.react("branch-plot", traces, {margin: {l: 50, r: 8, t: 6, b: 36}, legend: {font: {size: 10}},
    xaxis: {title: {text: "Γ", standoff: 2}}, yaxis: {title: {text: "impact phase φ (rad, wrapped to (−π, π])", standoff: 2}},
    shapes: [{type: "line", xref: "x", yref: "paper", x0: S.pick.gamma, x1: S.pick.gamma, y0: 0, y1: 1,
      line: {color: "#d62728", width: 1, dash: "dot"}}],
    annotations: [{xref: "x", yref: "paper", x: S.pick.gamma, y: 1, text: ` picked Γ = ${S.pick.gamma}`, showarrow: false,
      font: {size: 10, color: "#d62728"}, xanchor: "left", yanchor: "top"}]}, {displayModeBar: false, responsive: true});
}

// -- copy as Python ----------------------------------------------------------------------------
const PANEL_SLOTS = {chart: "chart", census: "census", orbit: "census", height: "height", basins: "basins", branch: "branch"};

async function copyPython(panel) {
  let q = S.queries[PANEL_SLOTS[panel]];
  if (panel === "height" && !q && S.selected !== null) q = S.queries[`trajectory-${S.selected}`];
  if (!q) { setMessage(panel, "nothing computed yet: pick a point on the chart"); return; }
  let body;
  try { body = await (await fetch(`/api/python/${q.endpoint}?${q.query}`)).json(); } catch (e) { return; }
  $("python-code").textContent = body.python || body.error || "";
  $("python-cli").textContent = body.command || "";
  $("python-box").hidden = false;
  try { await navigator.clipboard.writeText(body.python); setMessage(panel, "copied the Python to the clipboard"); }
  catch (e) { setMessage(panel, "select the code in the box to copy it (the clipboard is not available here)"); }
}

// -- start -------------------------------------------------------------------------------------
function init() {
  for (const b of document.querySelectorAll("button.copy")) b.addEventListener("click", () => copyPython(b.dataset.panel));
  $("python-close").addEventListener("click", () => { $("python-box").hidden = true; });
  $("pick-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    const g = parseFloat($("gamma-input").value), r = parseFloat($("restitution-input").value);
    if (valid({gamma: g, restitution: r})) pick(g, r);
    else setMessage("census", `Γ must be > 1 and r in [0, 1): got Γ = ${$("gamma-input").value}, r = ${$("restitution-input").value}`, true);
  });
  bindBasins();
  setMessage("census", "click or drag on the chart to pick (Γ, r)");
  pollStatus().then(loadChart);
}

document.addEventListener("DOMContentLoaded", init);
