// dcpp-sumo operator console: the page is a view of the run's messages (docs/console.md).
// Hand-written, no build step, nothing loaded from the internet.
"use strict";

const CONFIG = JSON.parse(document.getElementById("config").textContent);
const KINDS = ["car", "ego", "automated", "obstacle", "bus", "truck", "bicycle", "motorcycle"];
const KIND_FILL = {
  car: "#7b8794", ego: "#ffffff", automated: "#2d6cdf", obstacle: "#262626",
  bus: "#4a4f57", truck: "#5a5048", bicycle: "#8e44ad", motorcycle: "#6d4c41",
};
const REC_COLOUR = "#006d2c";
const CAND_COLOURS = ["#1f4e9c", "#9b30d9", "#e6550d", "#00a6b4", "#8c564b", "#f032e6"];
const PHASE_LABEL = {
  blocked: "blocked", requested: "planning candidates", waiting: "waiting for an operator",
  executing: "executing its path", mrm: "minimal-risk manoeuvre", resumed: "hand-back",
};
const $ = (id) => document.getElementById(id);
const nowMs = () => performance.timeOrigin + performance.now();

const st = {
  seat: null, ws: null, ended: false, retry: 500,
  layers: [], solid: null, legend: [], bounds: null,
  vehicles: new Map(), // number → {id, len, wid, kind}
  byId: new Map(), // vehicle id → number
  prev: null, curr: null, currAt: 0, interval: 100, // frames: Map number → [x, y, angle]
  persons: [], t: 0, dirty: true,
  offer: null, shownAt: null, sent: false, hover: null, seen: new Set(),
  asked: null, driving: new Map(), // the answer on its way; vehicle → the approved path
  queue: [], phases: [], stateT: 0,
  view: { cx: 0, cy: 0, s: 2 }, follow: true, drag: null,
};

// --- connection ------------------------------------------------------------------------

function chooseSeat() {
  const given = new URLSearchParams(location.search).get("seat");
  if (given && CONFIG.seats.includes(given)) return given;
  if (CONFIG.seats.length === 1) return CONFIG.seats[0];
  const box = $("seats");
  box.classList.remove("hidden");
  box.innerHTML = "<h2>Choose your seat</h2>";
  for (const name of CONFIG.seats) {
    const b = document.createElement("button");
    b.textContent = name;
    b.onclick = () => {
      const url = new URL(location.href);
      url.searchParams.set("seat", name);
      history.replaceState(null, "", url);
      box.classList.add("hidden");
      st.seat = name;
      connect();
    };
    box.appendChild(b);
  }
  return null;
}

function connect() {
  $("seat").textContent = st.seat;
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const q = new URLSearchParams({ token: CONFIG.token, seat: st.seat });
  const ws = new WebSocket(`${proto}://${location.host}/ws?${q}`);
  st.ws = ws;
  ws.onopen = () => { setLink("live", "ok"); st.retry = 500; };
  ws.onmessage = (e) => handle(JSON.parse(e.data));
  ws.onclose = (e) => {
    if (st.ws !== ws) return;
    if (st.ended) { setLink("ended", "off"); return; }
    if (e.code === 1000 && e.reason) { setLink("taken over", "off"); toast(e.reason, true); return; }
    setLink("reconnecting", "off");
    setTimeout(connect, st.retry);
    st.retry = Math.min(st.retry * 2, 5000);
  };
}

function send(msg) {
  if (st.ws && st.ws.readyState === WebSocket.OPEN) { st.ws.send(JSON.stringify(msg)); return true; }
  toast("not connected: the answer was not sent", true);
  return false;
}

function setLink(text, cls) { const el = $("link"); el.textContent = text; el.className = `fact pill ${cls}`; }

// --- messages --------------------------------------------------------------------------

const HANDLERS = {
  hello(m) {
    st.vehicles.clear(); st.byId.clear(); st.prev = st.curr = null; st.persons = [];
    st.queue = []; st.phases = []; st.ended = false; st.run = m.run;
    st.seen.clear(); st.driving.clear();
    showOffer(null); drawVehicles(); tickTables();
    $("events").innerHTML = "";
    $("paused").classList.add("hidden"); $("ended").classList.add("hidden");
    CONFIG.ego = m.ego;
    $("scenario").textContent = `${m.scenario} · ${m.strategy}`;
    $("pace").textContent = `×${m.speed}${m.fast_forward ? " · fast-forward when idle" : ""}`;
  },
  scene(m) {
    st.bounds = m.bounds;
    const colour = Object.fromEntries(m.legend.map((r) => [r.key, r.colour]));
    st.layers = m.layers.map(([key, rings]) => ({ colour: colour[key] || "#ccc", path: ringsPath(rings) }));
    const present = new Set(m.layers.map(([key]) => key));
    st.legend = m.legend.filter((r) => present.has(r.key));
    const solid = new Path2D();
    for (const line of m.solid) {
      solid.moveTo(line[0] / 10, line[1] / 10);
      for (let i = 2; i < line.length; i += 2) solid.lineTo(line[i] / 10, line[i + 1] / 10);
    }
    st.solid = solid; st.dirty = true;
    drawLegend();
    if (!st.offer) fitBounds(m.bounds);
  },
  vehicles(m) { for (const item of m.items) register(item); },
  frame(m) {
    const map = new Map();
    for (let i = 0; i < m.v.length; i += 4) map.set(m.v[i], [m.v[i + 1] / 10, m.v[i + 2] / 10, m.v[i + 3]]);
    const at = performance.now();
    if (st.curr) st.interval = Math.min(Math.max(at - st.currAt, 16), 500);
    st.prev = st.curr; st.curr = map; st.currAt = at;
    st.persons = m.p; st.t = m.t; st.dirty = true;
    $("clock").textContent = `${m.t.toFixed(1)} s`;
    tickTables();
  },
  state(m) {
    st.dirty = true;
    st.queue = m.queue; st.phases = m.vehicles; st.stateT = m.t;
    const assisted = new Set(m.vehicles.filter((v) => v.phase !== "blocked").map((v) => v.vehicle));
    for (const vid of [...st.driving.keys()]) if (!assisted.has(vid)) st.driving.delete(vid);
    showOffer(m.offers[0] || null);
    drawVehicles(); tickTables();
    const busy = m.offers.length || m.vehicles.some((v) => v.phase !== "blocked");
    $("pace").classList.toggle("busy", !!busy);
  },
  events(m) {
    const list = $("events");
    for (const [t, vid, kind, details] of m.items) {
      const li = document.createElement("li");
      li.innerHTML = `<span class="t">${t.toFixed(1)}</span> <span class="v"></span> <span class="k"></span> <span class="d"></span>`;
      li.querySelector(".v").textContent = vid;
      li.querySelector(".k").textContent = kind;
      li.querySelector(".d").textContent = details;
      list.prepend(li);
    }
    while (list.children.length > 80) list.lastChild.remove();
  },
  accepted(m) {
    if (st.asked && st.asked.request === m.request && m.action === "approve") {
      st.driving.set(st.asked.vehicle, st.asked.cand);
    }
    toast(`request ${m.request}: ${m.action}${m.rank ? ` candidate ${m.rank}` : ""} sent`); },
  refused(m) {
    st.sent = false; setButtons();
    toast(`refused${m.request ? ` (request ${m.request})` : ""}: ${m.reason}`, true);
  },
  pause(m) {
    const what = m.practice ? "a practice scenario (not part of the results)" : `scenario ${m.position} of ${m.sittings - 1}`;
    $("paused-title").textContent = m.practice ? "Practice" : "Short break";
    $("paused-text").textContent = `Next: ${what}. ${m.description || ""} Take a breath; start when you are ready.`;
    $("paused").classList.remove("hidden");
    $("continue").disabled = false;
  },
  end(m) {
    st.ended = true;
    $("ended-text").textContent = `status: ${m.status}. ${m.message || ""}`;
    $("ended").classList.remove("hidden");
    setLink("ended", "off");
  },
};

function handle(m) { const h = HANDLERS[m.type]; if (h) h(m); }

function register([number, id, len, wid, kind]) {
  st.vehicles.set(number, { id, len: len / 10, wid: wid / 10, kind: KINDS[kind] || "car" });
  st.byId.set(id, number);
}

function ringsPath(rings) {
  const p = new Path2D();
  for (const r of rings) {
    p.moveTo(r[0] / 10, r[1] / 10);
    for (let i = 2; i < r.length; i += 2) p.lineTo(r[i] / 10, r[i + 1] / 10);
    p.closePath();
  }
  return p;
}

// --- the request -----------------------------------------------------------------------

function candColour(c, i) { return c.recommended ? REC_COLOUR : CAND_COLOURS[i % CAND_COLOURS.length]; }

function showOffer(offer) {
  const same = st.offer && offer && st.offer.request === offer.request;
  if (same) return;
  st.offer = offer; st.sent = false; st.hover = null;
  $("request-card").classList.toggle("active", !!offer);
  $("request").classList.toggle("hidden", !offer);
  $("request-none").classList.toggle("hidden", !!offer);
  $("request-id").textContent = offer ? `#${offer.request}` : "";
  if (!offer) { document.title = "dcpp-sumo operator console"; return; }
  $("request-vehicle").textContent = offer.vehicle;
  offer.candidates.forEach((c, i) => { c.colour = candColour(c, i); c.path2d = pathOf(c.path); });
  offer.obstaclePaths = offer.obstacles.map((ring) => ringsPath([ring.map((v) => v * 10)]));
  const body = $("candidates").querySelector("tbody");
  body.innerHTML = "";
  for (const c of offer.candidates) {
    const tr = document.createElement("tr");
    tr.dataset.rank = c.rank;
    if (c.recommended) tr.classList.add("recommended");
    const mods = c.modifications.length
      ? c.modifications.map((m) => `<span class="mod">${escapeHtml(m.label)}</span>`).join("")
      : '<span class="mod none">nominal ODD</span>';
    const clear = c.min_clearance_m == null ? "–" : `${c.min_clearance_m.toFixed(2)} m`;
    tr.innerHTML = `<td><span class="swatch line" style="background:${c.colour};width:18px"></span></td>`
      + `<td class="rank">${c.rank}</td><td class="cost">${c.cost.toFixed(1)}</td>`
      + `<td class="length">${c.length_m.toFixed(1)} m</td><td class="mods">${mods}</td>`
      + `<td class="clearance">${clear}</td>`
      + `<td><button class="approve" data-rank="${c.rank}" title="approve candidate ${c.rank}${c.rank <= 9 ? ` (key ${c.rank})` : ""}">Approve</button></td>`;
    tr.onmouseenter = () => { st.hover = c.rank; st.dirty = true; };
    tr.onmouseleave = () => { st.hover = null; st.dirty = true; };
    tr.querySelector("button").onclick = (e) => { e.stopPropagation(); answer("approve", c.rank); };
    body.appendChild(tr);
  }
  setButtons();
  const key = `shown:${st.run}:${offer.request}`;
  const stored = Number(sessionStorage.getItem(key));
  // on screen from the second frame on (the paint); until then from now: an answer before the
  // paint never takes the previous request's time, nor none
  st.shownAt = stored || nowMs();
  requestAnimationFrame(() => requestAnimationFrame(() => {
    if (st.offer !== offer) return;
    if (!stored && !st.sent) st.shownAt = nowMs();
    sessionStorage.setItem(key, String(st.shownAt));
  }));
  if (!st.seen.has(offer.request)) { st.seen.add(offer.request); alertRequest(); }
  st.follow = true; $("follow").classList.add("on");
  fitOffer(offer);
}

function pathOf(flat) {
  const p = new Path2D();
  p.moveTo(flat[0], flat[1]);
  for (let i = 2; i < flat.length; i += 2) p.lineTo(flat[i], flat[i + 1]);
  return p;
}

function answer(action, rank = null) {
  if (!st.offer || st.sent) return;
  if (action === "approve" && !st.offer.candidates.some((c) => c.rank === rank)) {
    toast(`there is no candidate ${rank}`, true); return;
  }
  const msg = { type: "answer", request: st.offer.request, action, rank,
    shown_ms: st.shownAt || nowMs(), answered_ms: nowMs() };
  if (send(msg)) {
    st.sent = true; setButtons();
    const cand = st.offer.candidates.find((c) => c.rank === rank);
    st.asked = { request: st.offer.request, vehicle: st.offer.vehicle, cand };
  }
}

function setButtons() {
  for (const b of document.querySelectorAll("#request button")) b.disabled = st.sent;
}

function alertRequest() {
  const el = $("alert");
  el.classList.remove("hidden");
  el.style.animation = "none"; void el.offsetWidth; el.style.animation = "";
  setTimeout(() => el.classList.add("hidden"), 4000);
  document.title = "● Request — dcpp-sumo operator console";
  try {
    const ctx = new (window.AudioContext || window.webkitAudioContext)();
    const osc = ctx.createOscillator(); const gain = ctx.createGain();
    osc.frequency.value = 880; gain.gain.value = 0.08;
    osc.connect(gain); gain.connect(ctx.destination);
    osc.start(); osc.stop(ctx.currentTime + 0.25);
  } catch (e) { /* no sound before the first click: the banner alerts */ }
}

document.addEventListener("keydown", (e) => {
  if (e.target.tagName === "INPUT" || e.ctrlKey || e.metaKey || e.altKey) return;
  if (e.key >= "1" && e.key <= "9") answer("approve", Number(e.key));
  else if (e.key === "r" || e.key === "R") answer("reject");
  else if (e.key === "p" || e.key === "P") answer("replan");
  else if (e.key === "f" || e.key === "F") toggleFollow(true);
  else if (e.key === "+" || e.key === "=") zoom(1.25);
  else if (e.key === "-") zoom(0.8);
});
$("continue").onclick = () => { if (send({ type: "continue" })) $("continue").disabled = true; };
$("reject").onclick = () => answer("reject");
$("replan").onclick = () => answer("replan");

// --- side panels -----------------------------------------------------------------------

function tickTables() {
  if (st.offer) {
    const simWait = Math.max(0, st.t - st.offer.assigned_s);
    const wall = st.shownAt ? (nowMs() - st.shownAt) / 1000 : 0;
    $("request-shown").textContent = `${wall.toFixed(1)} s`;
    $("request-age").textContent = `${simWait.toFixed(1)} s`;
  }
  const body = $("queue").querySelector("tbody");
  body.innerHTML = st.queue.length ? "" : '<tr><td colspan="5" class="muted">nobody waits</td></tr>';
  for (const q of st.queue) {
    const tr = document.createElement("tr");
    const wait = Math.max(0, st.t - q.requested_s);
    tr.innerHTML = `<td>${q.request}</td><td></td><td>${q.state}</td><td>${wait.toFixed(0)} s</td><td></td>`;
    tr.children[1].textContent = q.vehicle;
    tr.children[4].textContent = q.operator == null ? "–" : String(q.operator);
    body.appendChild(tr);
  }
}

function drawVehicles() {
  const list = $("vehicles");
  list.innerHTML = st.phases.length ? "" : '<li class="muted">none</li>';
  for (const v of st.phases) {
    let label = PHASE_LABEL[v.phase] || v.phase; let cls = v.phase;
    if (v.phase === "executing" && v.last === "deadlock") { label = "deadlock recovery"; cls = "recovery"; }
    if (v.phase === "executing" && v.last === "reversing") { label = "reversing out"; cls = "recovery"; }
    const li = document.createElement("li");
    li.innerHTML = '<span class="vid"></span><span class="phase"></span>';
    li.children[0].textContent = v.vehicle;
    li.children[1].textContent = label;
    li.children[1].classList.add(cls);
    list.appendChild(li);
  }
}

function drawLegend() {
  const el = $("legend");
  el.innerHTML = "";
  const rows = [...st.legend].reverse().map((r) => [r.colour, r.label, false]);
  rows.push(["#ffffff", "ego", false], [KIND_FILL.automated, "automated vehicle", false],
    [KIND_FILL.car, "human-driven vehicle", false], [KIND_FILL.obstacle, "obstacle", false],
    [REC_COLOUR, "recommended candidate (dashed: being driven)", true]);
  for (const [colour, label, line] of rows) {
    const div = document.createElement("div");
    div.className = "row";
    div.innerHTML = `<span class="swatch${line ? " line" : ""}" style="background:${colour}"></span><span></span>`;
    div.lastChild.textContent = label;
    el.appendChild(div);
  }
}

let toastTimer = null;
function toast(text, bad = false) {
  const el = $("toast");
  el.textContent = text; el.className = bad ? "bad" : "";
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => el.classList.add("hidden"), bad ? 6000 : 2500);
}

function escapeHtml(s) { return String(s).replace(/[&<>"']/g, (c) => `&#${c.charCodeAt(0)};`); }

// --- the map ---------------------------------------------------------------------------

const canvas = $("view");
const ctx = canvas.getContext("2d");

function fitBox(x0, y0, x1, y1) {
  const w = canvas.clientWidth || 800, h = canvas.clientHeight || 600;
  st.view.cx = (x0 + x1) / 2; st.view.cy = (y0 + y1) / 2;
  st.view.s = Math.min(w / Math.max(x1 - x0, 1), h / Math.max(y1 - y0, 1)) * 0.9;
  st.dirty = true;
}
function fitBounds(b) { if (b) fitBox(b[0], b[1], b[2], b[3]); }
function fitOffer(offer) {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (const c of offer.candidates) for (let i = 0; i < c.path.length; i += 2) {
    x0 = Math.min(x0, c.path[i]); x1 = Math.max(x1, c.path[i]);
    y0 = Math.min(y0, c.path[i + 1]); y1 = Math.max(y1, c.path[i + 1]);
  }
  if (Number.isFinite(x0)) fitBox(x0 - 25, y0 - 25, x1 + 25, y1 + 25);
}
function zoom(f, px, py) {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  px = px ?? w / 2; py = py ?? h / 2;
  const [wx, wy] = toWorld(px, py);
  st.view.s = Math.min(Math.max(st.view.s * f, 0.02), 80);
  st.view.cx = wx - (px - w / 2) / st.view.s;
  st.view.cy = wy + (py - h / 2) / st.view.s;
  st.dirty = true;
}
function toWorld(px, py) {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  return [st.view.cx + (px - w / 2) / st.view.s, st.view.cy - (py - h / 2) / st.view.s];
}
function toggleFollow(on) { st.follow = on; st.dirty = true; $("follow").classList.toggle("on", on); }
$("zoom-in").onclick = () => zoom(1.25);
$("zoom-out").onclick = () => zoom(0.8);
$("follow").onclick = () => toggleFollow(!st.follow);
canvas.addEventListener("wheel", (e) => { e.preventDefault(); zoom(e.deltaY < 0 ? 1.15 : 1 / 1.15, e.offsetX, e.offsetY); }, { passive: false });
canvas.addEventListener("mousedown", (e) => { st.drag = [e.clientX, e.clientY]; canvas.classList.add("dragging"); });
window.addEventListener("mouseup", () => { st.drag = null; canvas.classList.remove("dragging"); });
window.addEventListener("mousemove", (e) => {
  if (!st.drag) return;
  const [x, y] = st.drag;
  st.view.cx -= (e.clientX - x) / st.view.s; st.view.cy += (e.clientY - y) / st.view.s;
  st.drag = [e.clientX, e.clientY];
  toggleFollow(false);
});

function focusId() {
  if (st.offer) return st.offer.vehicle;
  const busy = st.phases.find((v) => v.phase === "executing") || st.phases[0];
  return busy ? busy.vehicle : CONFIG.ego;
}

function pose(number, alpha) {
  const c = st.curr.get(number);
  const p = st.prev && st.prev.get(number);
  if (!p) return c;
  let da = c[2] - p[2];
  if (da > 180) da -= 360; else if (da < -180) da += 360;
  return [p[0] + (c[0] - p[0]) * alpha, p[1] + (c[1] - p[1]) * alpha, p[2] + da * alpha];
}

const SMOOTH_MS = 80;
// Frames closer than this are drawn as they come; sparser ones (a slow pace) are interpolated.

function render() {
  requestAnimationFrame(render);
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr); st.dirty = true;
  }
  const smooth = st.interval > SMOOTH_MS;
  const alpha = st.curr && smooth ? Math.min(1, (performance.now() - st.currAt) / st.interval) : 1;
  if (!st.dirty && !(smooth && alpha < 1)) return; // nothing new to draw
  st.dirty = false;
  if (st.follow && st.curr) {
    const n = st.byId.get(focusId());
    const at = n != null && st.curr.has(n) ? pose(n, alpha) : null;
    if (at) { st.view.cx = at[0]; st.view.cy = at[1]; }
  }
  const { cx, cy, s } = st.view;
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#f7f8f9"; ctx.fillRect(0, 0, canvas.width, canvas.height);
  drawMap(w, h, dpr);
  ctx.setTransform(s * dpr, 0, 0, -s * dpr, (w / 2 - cx * s) * dpr, (h / 2 + cy * s) * dpr);
  drawDriving(s);
  if (st.offer) drawOffer(s);
  if (st.curr) drawRoadUsers(alpha, s);
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  drawScale(w);
}

// The static map is drawn once into a bitmap 1.5 times the view's size and copied while the view
// stays inside it at the same scale (a city's thousands of lanes are not filled every frame).
const mapCache = { canvas: document.createElement("canvas"), s: 0, layers: null, x0: 0, y1: 0, w: 0, h: 0 };

function drawMap(w, h, dpr) {
  const { cx, cy, s } = st.view;
  const c = mapCache;
  const left = cx - w / 2 / s, top = cy + h / 2 / s; // the view's corner [m]
  const inside = c.s === s && c.layers === st.layers && left >= c.x0 && top <= c.y1
    && left + w / s <= c.x0 + c.w / s && top - h / s >= c.y1 - c.h / s;
  if (!inside) {
    c.w = 1.5 * w; c.h = 1.5 * h; c.s = s; c.layers = st.layers;
    c.x0 = cx - c.w / 2 / s; c.y1 = cy + c.h / 2 / s;
    c.canvas.width = Math.round(c.w * dpr); c.canvas.height = Math.round(c.h * dpr);
    const m = c.canvas.getContext("2d");
    m.setTransform(s * dpr, 0, 0, -s * dpr, -c.x0 * s * dpr, c.y1 * s * dpr);
    for (const layer of st.layers) {
      m.fillStyle = layer.colour; m.globalAlpha = 0.75; m.fill(layer.path); m.globalAlpha = 1;
      if (s > 1.5) { m.strokeStyle = "rgba(40,50,60,0.35)"; m.lineWidth = 1 / s; m.stroke(layer.path); }
    }
    if (st.solid) { m.strokeStyle = "#111"; m.lineWidth = Math.max(0.15, 1.6 / s); m.stroke(st.solid); }
  }
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.drawImage(c.canvas, Math.round((c.x0 - left) * s * dpr), Math.round((top - c.y1) * s * dpr));
}

function drawDriving(s) {
  for (const c of st.driving.values()) {
    ctx.strokeStyle = c.colour; ctx.globalAlpha = 0.8; ctx.lineWidth = 3 / s;
    ctx.setLineDash([8 / s, 5 / s]); ctx.stroke(c.path2d);
    ctx.setLineDash([]); ctx.globalAlpha = 1;
  }
}

function drawOffer(s) {
  ctx.fillStyle = "#262626";
  for (const p of st.offer.obstaclePaths) ctx.fill(p);
  const order = [...st.offer.candidates].sort((a, b) => (a.rank === st.hover) - (b.rank === st.hover) || b.rank - a.rank);
  for (const c of order) {
    const hot = st.hover === c.rank;
    if (hot) { ctx.strokeStyle = "rgba(255,255,255,0.9)"; ctx.lineWidth = 9 / s; ctx.stroke(c.path2d); }
    ctx.strokeStyle = c.colour;
    ctx.lineWidth = (hot ? 6 : c.recommended ? 4 : 2.5) / s;
    ctx.globalAlpha = st.hover == null || hot ? 1 : 0.35;
    ctx.setLineDash(c.reverse.length ? [6 / s, 3 / s] : []);
    ctx.stroke(c.path2d);
    ctx.setLineDash([]); ctx.globalAlpha = 1;
  }
}

// One path per kind of road user (a fill and a stroke each), not a few calls per vehicle: a
// city's thousand vehicles cost a dozen canvas calls.
function drawRoadUsers(alpha, s) {
  const focus = st.byId.get(focusId());
  const paths = new Map();
  let ring = null;
  for (const [number] of st.curr) {
    const v = st.vehicles.get(number);
    if (!v) continue;
    const [x, y, angle] = pose(number, alpha);
    const yaw = (90 - angle) * Math.PI / 180;
    const c = Math.cos(yaw), sn = Math.sin(yaw), hw = v.wid / 2;
    let p = paths.get(v.kind);
    if (!p) { p = new Path2D(); paths.set(v.kind, p); }
    p.moveTo(x - sn * hw, y + c * hw);
    p.lineTo(x + sn * hw, y - c * hw);
    p.lineTo(x + sn * hw - c * v.len, y - c * hw - sn * v.len);
    p.lineTo(x - sn * hw - c * v.len, y + c * hw - sn * v.len);
    p.closePath();
    if (number === focus) ring = [x - c * v.len / 2, y - sn * v.len / 2, Math.max(v.len, 6 / s)];
  }
  for (const [kind, p] of paths) {
    ctx.fillStyle = KIND_FILL[kind]; ctx.fill(p);
    ctx.strokeStyle = kind === "obstacle" ? "#ff8c00" : "#1d2733";
    ctx.lineWidth = (kind === "ego" ? 2 : 0.8) / s; ctx.stroke(p);
  }
  if (ring) {
    ctx.strokeStyle = "#c62828"; ctx.lineWidth = 2 / s;
    ctx.beginPath(); ctx.arc(ring[0], ring[1], ring[2], 0, 2 * Math.PI); ctx.stroke();
  }
  const people = new Path2D();
  const r = Math.max(0.35, 2 / s);
  for (let i = 0; i < st.persons.length; i += 2) {
    const px = st.persons[i] / 10, py = st.persons[i + 1] / 10;
    people.moveTo(px + r, py); people.arc(px, py, r, 0, 2 * Math.PI);
  }
  ctx.fillStyle = "#c2185b"; ctx.fill(people);
}

function drawScale(w) {
  const target = (w / 5) / st.view.s;
  const mag = Math.pow(10, Math.floor(Math.log10(Math.max(target, 1e-3))));
  const metres = [5, 2, 1].map((m) => m * mag).find((m) => m <= target) || mag;
  $("scale-bar").style.width = `${metres * st.view.s}px`;
  $("scale-label").textContent = metres >= 1000 ? `${metres / 1000} km` : `${metres} m`;
}

st.seat = chooseSeat();
if (st.seat) connect();
requestAnimationFrame(render);
