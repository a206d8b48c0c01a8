// deltamap console: plain JavaScript against the REST API of the server that
// serves it (same origin, no CDN, no build step). The key lives in
// sessionStorage only (this tab); a "#key=..." in the URL is moved there and
// removed from the address bar. "#map=NAME&session=ID" preselects a map and a
// session to watch.
"use strict";

const KEY = "deltamap.key";
const state = { map: null, maps: [], session: null, since: 0, trace: [], route: null, counters: null };

function $(id) { return document.getElementById(id); }

function svgEl(name, attrs) {
  const e = document.createElementNS("http://www.w3.org/2000/svg", name);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  return e;
}

async function api(path, opts) {
  const headers = Object.assign({ Accept: "application/json" }, (opts && opts.headers) || {});
  const key = sessionStorage.getItem(KEY);
  if (key) headers.Authorization = "Bearer " + key;
  const r = await fetch(path, Object.assign({}, opts, { headers }));
  const text = await r.text();
  if (!r.ok) {
    let msg = text;
    try { msg = JSON.parse(text).error.message; } catch (e) { /* not JSON */ }
    const err = new Error(r.status + ": " + msg);
    err.status = r.status;
    throw err;
  }
  return r.headers.get("Content-Type").startsWith("application/json") ? JSON.parse(text) : text;
}

// ---- key --------------------------------------------------------------
function readHash() {
  const h = new URLSearchParams(location.hash.slice(1));
  if (h.has("key")) {
    sessionStorage.setItem(KEY, h.get("key"));
    h.delete("key");
    history.replaceState(null, "", location.pathname + (h.toString() ? "#" + h.toString() : ""));
  }
  if (h.has("map")) state.map = h.get("map");
  if (h.has("session")) watch(h.get("session"));
}

function showKeyState() {
  $("key-state").textContent = sessionStorage.getItem(KEY) ? "key set for this tab" : "no key";
}

$("key-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const v = $("key").value.trim();
  if (v) sessionStorage.setItem(KEY, v); else sessionStorage.removeItem(KEY);
  $("key").value = "";
  showKeyState();
  refresh();
});

// ---- maps -------------------------------------------------------------
function renderMaps() {
  const body = $("maps").tBodies[0];
  body.replaceChildren();
  for (const m of state.maps) {
    const tr = document.createElement("tr");
    tr.dataset.map = m.name;
    if (m.name === state.map) tr.classList.add("selected");
    const build = m.state === "building" ? `<progress max="1" value="${m.progress}"></progress> ${m.phase}` :
                  (m.builds_queued ? m.builds_queued + " queued" : "");
    tr.innerHTML = `<td></td><td class="state-${m.state}">${m.state}</td><td>${build}</td>` +
                   `<td>${m.frames}</td><td></td>`;
    tr.cells[0].textContent = m.name;  // names are user data: never as HTML
    tr.cells[4].textContent = m.traverses.map((t) => t.name + " (" + t.frames + ")").join(", ");
    tr.addEventListener("click", () => { state.map = m.name; state.route = null; renderMaps(); loadRoute(); });
    body.appendChild(tr);
  }
}

async function loadMaps() {
  try {
    state.maps = (await api("/v1/maps")).maps;
    $("maps-error").hidden = true;
    renderMaps();
    if (state.map && !state.route) loadRoute();
  } catch (e) {
    $("maps-error").hidden = false;
    $("maps-error").textContent = e.status === 401 || e.status === 403 ? "this needs a key: " + e.message : e.message;
  }
}

// ---- route ------------------------------------------------------------
async function loadRoute() {
  const m = state.maps.find((x) => x.name === state.map);
  if (!m || !m.traverses.length) return;
  const t = m.traverses[0];
  $("route-title").textContent = m.name + " / " + t.name;
  let pts = null;
  if (t.has_positions) {
    try {
      pts = (await api(`/v1/maps/${encodeURIComponent(m.name)}/traverses/${encodeURIComponent(t.name)}/positions`)).positions;
    } catch (e) { pts = null; }
  }
  if (!pts) {  // no positions: the route as a line of frame indices
    pts = [];
    for (let i = 0; i < t.frames; ++i) pts.push([i, 0]);
    $("route-note").textContent = "no positions uploaded: frames along a line";
  } else {
    $("route-note").textContent = t.frames + " frames at their uploaded positions";
  }
  state.route = { traverse: 0, points: pts };
  drawRoute();
}

function scaler(points, w, h, pad) {
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const [x, y] of points) { x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y); }
  const s = Math.min((w - 2 * pad) / Math.max(x1 - x0, 1e-9), (h - 2 * pad) / Math.max(y1 - y0, 1e-9));
  const ox = (w - s * (x1 - x0)) / 2, oy = (h - s * (y1 - y0)) / 2;
  return ([x, y]) => [ox + s * (x - x0), h - (oy + s * (y - y0))];
}

function drawRoute() {
  const svg = $("route");
  svg.replaceChildren();
  if (!state.route) return;
  const f = scaler(state.route.points, 600, 300, 12);
  const d = state.route.points.map((p, i) => (i ? "L" : "M") + f(p).map((v) => v.toFixed(1)).join(",")).join("");
  svg.appendChild(svgEl("path", { d, class: "route" }));
  const last = [...state.trace].reverse().find((t) => t.frame >= 0 && t.traverse === state.route.traverse);
  if (last && last.frame < state.route.points.length) {
    const [x, y] = f(state.route.points[last.frame]);
    svg.appendChild(svgEl("circle", { cx: x, cy: y, r: 6, class: "here", "data-frame": last.frame }));
  }
}

// ---- session trace ----------------------------------------------------
function watch(id) {
  state.session = id;
  state.since = 0;
  state.trace = [];
  $("session-title").textContent = id;
  pollTrace();
}

$("session-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const id = $("session-id").value.trim() || $("sessions").value;
  if (id) watch(id);
});

async function loadSessions() {
  try {
    const list = (await api("/v1/sessions")).sessions;
    const sel = $("sessions");
    const keep = sel.value;
    sel.replaceChildren(new Option(list.length + " open session(s)", ""));
    for (const s of list) sel.appendChild(new Option(s.map + " · " + s.session_id + " · " + s.next_seq + " frames", s.session_id));
    sel.value = keep;
  } catch (e) { /* listing needs the admin key; a pasted id still works */ }
}

async function pollTrace() {
  if (!state.session) return;
  try {
    const t = await api(`/v1/sessions/${encodeURIComponent(state.session)}/trace?since=${state.since}`);
    for (const p of t.trace) state.trace.push(p);
    if (state.trace.length > 4096) state.trace.splice(0, state.trace.length - 4096);
    state.since = t.next_seq;
    if (!state.map || state.map !== t.map) { state.map = t.map; state.route = null; renderMaps(); loadRoute(); }
    $("trace-note").textContent = state.trace.length + " answers, next seq " + t.next_seq;
    drawTrace();
    drawRoute();
  } catch (e) {
    $("trace-note").textContent = e.message;
  }
}

function drawTrace() {
  const svg = $("trace");
  svg.replaceChildren();
  const pts = state.trace.filter((t) => t.frame >= 0 && t.centre >= 0);
  if (!pts.length) return;
  const W = 600, H = 300, P = 30;
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const t of pts) { x0 = Math.min(x0, t.centre); x1 = Math.max(x1, t.centre); y0 = Math.min(y0, t.frame); y1 = Math.max(y1, t.frame); }
  const sx = (v) => P + (W - 2 * P) * (v - x0) / Math.max(x1 - x0, 1);
  const sy = (v) => H - P - (H - 2 * P) * (v - y0) / Math.max(y1 - y0, 1);
  svg.appendChild(svgEl("line", { x1: P, y1: H - P, x2: W - P, y2: H - P, class: "axis" }));
  svg.appendChild(svgEl("line", { x1: P, y1: P, x2: P, y2: H - P, class: "axis" }));
  for (const [v, x, y, a] of [[x0, P, H - P + 14, "start"], [x1, W - P, H - P + 14, "end"]]) {
    const e = svgEl("text", { x, y, class: "tick", "text-anchor": a }); e.textContent = v; svg.appendChild(e);
  }
  for (const [v, y] of [[y0, H - P], [y1, P + 8]]) {
    const e = svgEl("text", { x: P - 4, y, class: "tick", "text-anchor": "end" }); e.textContent = v; svg.appendChild(e);
  }
  for (const t of pts) {
    const c = Math.max(0, Math.min(1, t.confidence));
    svg.appendChild(svgEl("circle", {
      cx: sx(t.centre).toFixed(1), cy: sy(t.frame).toFixed(1), r: t.revised ? 2 : 3, class: "pt",
      fill: `hsl(${Math.round(120 * c)}, 70%, 42%)`, "data-seq": t.seq, "data-centre": t.centre, "data-frame": t.frame,
      "data-confidence": c.toFixed(3),
    }));
  }
}

// ---- rates from the server's own counters -----------------------------
function sumSeries(text, name) {
  let s = 0;
  for (const line of text.split("\n")) {
    if (line.startsWith(name + "{") || line.startsWith(name + " ")) s += parseFloat(line.slice(line.lastIndexOf(" ") + 1));
  }
  return s;
}

async function loadRates() {
  try {
    const text = await api("/metrics", { headers: { Accept: "text/plain" } });
    const now = { t: performance.now(), req: sumSeries(text, "deltamap_http_requests_total"),
                  frames: sumSeries(text, "deltamap_frames_total"), sessions: sumSeries(text, "deltamap_sessions_active") };
    if (state.counters) {
      const dt = (now.t - state.counters.t) / 1000;
      $("req-rate").textContent = ((now.req - state.counters.req) / dt).toFixed(1) + " req/s";
      $("frame-rate").textContent = ((now.frames - state.counters.frames) / dt).toFixed(1) + " frames/s";
    }
    $("sessions-open").textContent = now.sessions + " sessions";
    state.counters = now;
  } catch (e) { $("req-rate").textContent = "metrics: " + e.message; }
}

function refresh() { loadMaps(); loadSessions(); loadRates(); }

readHash();
showKeyState();
refresh();
setInterval(refresh, 2000);
setInterval(pollTrace, 1000);
