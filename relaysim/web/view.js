// relaysim live view: draws the frames the server streams at /stream (relaysim/live.py).
// The server sends numbers; everything is drawn here, on two kinds of canvas: the map and one
// small chart a series. window.relaysim exposes what a test needs (frames seen, where the relay
// was drawn).
"use strict";

const RELAY_COLOURS = ["#1f5fbf", "#c0392b", "#27864a", "#8e44ad", "#d35400", "#6d4c41"];
const SERIES_NAMES = {
  psi: "psi, throughput (bit/s)", flow: "end-to-end flow (bit/s)", fair: "max-min fair (bit/s)",
  altitude_m: "relay altitude (m)", soc: "state of charge", solar_w: "solar power (W)",
  wind_mps: "wind speed (m/s)",
};
const MAX_TRAIL = 6000;
const MAX_POINTS = 8000;

const view = {
  hello: null, latest: null, points: [], trails: [], nodeTrails: [], bounds: null, dirty: false,
  ws: null, paused: false,
};
window.relaysim = { frames: 0, relayPx: [], drawn: 0, done: false };

function $(id) { return document.getElementById(id); }

function clockText(t) {
  const s = Math.floor(t), h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60);
  return `t = ${h}:${String(m).padStart(2, "0")}:${String(s % 60).padStart(2, "0")}`;
}

function paceText(p) {
  if (p === null || p === undefined) return "pace –";
  return p >= 100 ? `pace ${Math.round(p).toLocaleString()}×` : `pace ${p.toPrecision(3)}×`;
}

function thin(list, cap) { return list.length > cap ? list.filter((_, i) => i % 2 === 0) : list; }

function grow(x, y) {
  if (x === null || y === null || !isFinite(x) || !isFinite(y)) return;
  const b = view.bounds;
  if (!b) { view.bounds = { x0: x, x1: x, y0: y, y1: y }; return; }
  b.x0 = Math.min(b.x0, x); b.x1 = Math.max(b.x1, x); b.y0 = Math.min(b.y0, y); b.y1 = Math.max(b.y1, y);
}

function take(frame) {
  view.latest = frame;
  window.relaysim.frames += 1;
  window.relaysim.done = !!frame.done;
  frame.nodes.forEach((xy, i) => {
    const trail = view.nodeTrails[i] || (view.nodeTrails[i] = []);
    trail.push(xy); grow(xy[0], xy[1]);
    view.nodeTrails[i] = thin(trail, MAX_TRAIL);
  });
  frame.relays.forEach((r, i) => {
    const trail = view.trails[i] || (view.trails[i] = []);
    trail.push([r.x, r.y]); grow(r.x, r.y);
    view.trails[i] = thin(trail, MAX_TRAIL);
    if (r.target) grow(r.target[0], r.target[1]);
  });
  view.points.push({ t: frame.t, relays: frame.relays });
  view.points = thin(view.points, MAX_POINTS);
  view.dirty = true;
}

function start(hello) {
  view.hello = hello;
  view.points = []; view.trails = []; view.nodeTrails = []; view.bounds = null;
  $("title").textContent = hello.title;
  document.title = `relaysim: ${hello.title}`;
  const gs = hello.ground_station; grow(gs[0], gs[1]);
  const box = $("series"); box.innerHTML = "";
  for (const name of hello.series) {
    const div = document.createElement("div"); div.className = "chart";
    div.innerHTML = `<h2>${SERIES_NAMES[name] || name}</h2><canvas data-series="${name}"></canvas>`;
    box.appendChild(div);
  }
  const legend = hello.labels.map((l, i) =>
    `<span style="background:${RELAY_COLOURS[i % RELAY_COLOURS.length]}"></span>${l}`).join("");
  $("legend").innerHTML = `${legend}<br>links: <span style="background:#bbb"></span>none` +
    `<span style="background:${rateColour(0.15)}"></span>low rate` +
    `<span style="background:${rateColour(1)}"></span>top rate`;
  (hello.history || []).forEach(take);
  view.dirty = true;
}

function rateColour(f) {
  // A link's rate as a fraction of the rate table's top one: 0 grey, low orange, top green.
  if (!(f > 0)) return "#bbb";
  const lerp = (a, b) => Math.round(a + (b - a) * Math.min(1, f));
  return `rgb(${lerp(230, 26)},${lerp(150, 152)},${lerp(40, 80)})`;
}

function fitCanvas(c) {
  const dpr = window.devicePixelRatio || 1, w = c.clientWidth, h = c.clientHeight;
  if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
    c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
  }
  const ctx = c.getContext("2d"); ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  return [ctx, w, h];
}

function drawMap() {
  const c = $("map"), [ctx, w, h] = fitCanvas(c), hello = view.hello, f = view.latest;
  ctx.clearRect(0, 0, w, h);
  const b = view.bounds;
  if (!b) return;
  const span = Math.max(b.x1 - b.x0, b.y1 - b.y0, 10000) * 1.12;
  const cx = (b.x0 + b.x1) / 2, cy = (b.y0 + b.y1) / 2, scale = Math.min(w, h) / span;
  const X = (x) => w / 2 + (x - cx) * scale, Y = (y) => h / 2 - (y - cy) * scale;
  ctx.lineWidth = 1;
  // Scale bar.
  const km = Math.pow(10, Math.floor(Math.log10(span / 4000))) * 1000;
  ctx.strokeStyle = "#444"; ctx.fillStyle = "#444"; ctx.font = "12px system-ui";
  ctx.beginPath(); ctx.moveTo(w - 20 - km * scale, h - 20); ctx.lineTo(w - 20, h - 20); ctx.stroke();
  ctx.fillText(`${km / 1000} km`, w - 20 - km * scale, h - 26);
  // Node paths, as dots where they were seen (frames can be far apart in a replay: lines
  // between them would cut across the paths), and the relays' trails.
  ctx.fillStyle = "rgba(0,0,0,0.25)";
  for (const t of view.nodeTrails.slice(1)) for (const p of t) ctx.fillRect(X(p[0]) - 0.75, Y(p[1]) - 0.75, 1.5, 1.5);
  view.trails.forEach((t, i) => {
    ctx.strokeStyle = RELAY_COLOURS[i % RELAY_COLOURS.length] + "88"; polyline(ctx, t, X, Y);
  });
  const gs = hello.ground_station;
  ctx.fillStyle = "#222"; ctx.fillRect(X(gs[0]) - 5, Y(gs[1]) - 5, 10, 10);
  ctx.fillText(hello.node_ids[0], X(gs[0]) + 8, Y(gs[1]) - 6);
  if (!f) return;
  window.relaysim.relayPx = [];
  f.relays.forEach((r, i) => {
    const colour = RELAY_COLOURS[i % RELAY_COLOURS.length], rx = X(r.x), ry = Y(r.y);
    ring(ctx, rx, ry, hello.range_m, scale, [6, 4], "rgba(0,0,0,0.35)");
    ring(ctx, rx, ry, hello.horizon_m, scale, [2, 3], "rgba(120,0,120,0.45)");
    f.nodes.forEach((xy, k) => { // links, coloured by their rate
      const frac = (r.rates[k] || 0) / hello.top_rate;
      ctx.strokeStyle = rateColour(frac); ctx.lineWidth = frac > 0 ? 2 : 1;
      ctx.setLineDash(frac > 0 ? [] : [3, 3]);
      ctx.beginPath(); ctx.moveTo(rx, ry); ctx.lineTo(X(xy[0]), Y(xy[1])); ctx.stroke();
    });
    ctx.setLineDash([]); ctx.lineWidth = 1;
    if (r.target) {
      const tx = X(r.target[0]), ty = Y(r.target[1]);
      ctx.strokeStyle = colour; ctx.beginPath();
      ctx.moveTo(tx - 6, ty - 6); ctx.lineTo(tx + 6, ty + 6); ctx.moveTo(tx - 6, ty + 6); ctx.lineTo(tx + 6, ty - 6);
      ctx.stroke();
    }
    const a = (r.heading_deg * Math.PI) / 180;
    ctx.fillStyle = colour; ctx.beginPath(); ctx.arc(rx, ry, 7, 0, 2 * Math.PI); ctx.fill();
    ctx.strokeStyle = colour; ctx.lineWidth = 2; ctx.beginPath();
    ctx.moveTo(rx, ry); ctx.lineTo(rx + 16 * Math.cos(a), ry - 16 * Math.sin(a)); ctx.stroke();
    ctx.lineWidth = 1;
    window.relaysim.relayPx.push([rx, ry]);
  });
  f.nodes.slice(1).forEach((xy, k) => { // mission UAVs: triangles
    const x = X(xy[0]), y = Y(xy[1]);
    ctx.fillStyle = "#333"; ctx.beginPath();
    ctx.moveTo(x, y - 6); ctx.lineTo(x + 5, y + 4); ctx.lineTo(x - 5, y + 4); ctx.closePath(); ctx.fill();
    ctx.fillText(hello.node_ids[k + 1], x + 7, y - 5);
  });
  window.relaysim.drawn += 1;
}

function polyline(ctx, pts, X, Y) {
  if (pts.length < 2) return;
  ctx.beginPath(); ctx.moveTo(X(pts[0][0]), Y(pts[0][1]));
  for (let i = 1; i < pts.length; i++) ctx.lineTo(X(pts[i][0]), Y(pts[i][1]));
  ctx.stroke();
}

function ring(ctx, x, y, radius, scale, dash, colour) {
  if (!radius) return;
  ctx.strokeStyle = colour; ctx.setLineDash(dash);
  ctx.beginPath(); ctx.arc(x, y, radius * scale, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
}

function drawSeries() {
  for (const c of document.querySelectorAll("#series canvas")) {
    const name = c.dataset.series, [ctx, w, h] = fitCanvas(c), pts = view.points;
    ctx.clearRect(0, 0, w, h);
    if (pts.length < 1) continue;
    let lo = Infinity, hi = -Infinity;
    for (const p of pts) for (const r of p.relays) {
      const v = r[name]; if (v !== null && v !== undefined) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    }
    if (!isFinite(lo)) continue;
    if (hi === lo) { hi += 1; lo -= 1; }
    const t0 = pts[0].t, t1 = Math.max(pts[pts.length - 1].t, t0 + 1e-9);
    const X = (t) => 40 + ((t - t0) / (t1 - t0)) * (w - 48), Y = (v) => h - 14 - ((v - lo) / (hi - lo)) * (h - 22);
    ctx.fillStyle = "#777"; ctx.font = "11px system-ui";
    ctx.fillText(label(hi), 2, 12); ctx.fillText(label(lo), 2, h - 14);
    ctx.fillText(clockText(t1).slice(4), w - 52, h - 2);
    const n = pts[pts.length - 1].relays.length;
    for (let i = 0; i < n; i++) {
      ctx.strokeStyle = RELAY_COLOURS[i % RELAY_COLOURS.length]; ctx.beginPath();
      let started = false;
      for (const p of pts) {
        const r = p.relays[i]; if (!r || r[name] === null || r[name] === undefined) { started = false; continue; }
        if (!started) { ctx.moveTo(X(p.t), Y(r[name])); started = true; } else ctx.lineTo(X(p.t), Y(r[name]));
      }
      ctx.stroke();
    }
  }
}

function label(v) { return Math.abs(v) >= 1000 ? Math.round(v).toLocaleString() : v.toPrecision(3); }

function draw() {
  if (view.dirty && view.hello) {
    view.dirty = false;
    drawMap(); drawSeries();
    const f = view.latest;
    if (f) {
      $("clock").textContent = clockText(f.t);
      if (f.pace !== null && f.pace !== undefined) $("pace").textContent = paceText(f.pace);
      view.paused = f.paused;
      $("state").textContent = f.done ? "finished" : f.paused ? "paused" : "running";
      $("toggle").textContent = f.paused ? "resume" : "pause";
      $("toggle").disabled = !!f.done;
      showPace(f.pace_set);
    }
  }
  requestAnimationFrame(draw);
}

function showPace(pace) {
  // The pace asked for (by --pace, or by another tab) in the selector, when it is one of its own.
  if (pace === undefined) return;
  const want = pace === null ? "max" : String(pace), sel = $("pace-select");
  if ([...sel.options].some((o) => o.value === want) && sel.value !== want) sel.value = want;
}

function send(msg) { if (view.ws && view.ws.readyState === 1) view.ws.send(JSON.stringify(msg)); }

function connect() {
  const ws = new WebSocket(`ws://${location.host}/stream`);
  view.ws = ws;
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "hello") { start(msg); showPace(msg.pace); } else if (msg.type === "frame") take(msg);
  };
  ws.onclose = () => { $("state").textContent = window.relaysim.done ? "finished (server gone)" : "disconnected"; };
}

$("toggle").onclick = () => send({ cmd: view.paused ? "resume" : "pause" });
$("pace-select").onchange = (ev) => {
  const v = ev.target.value; send({ cmd: "pace", value: v === "max" ? null : Number(v) });
};
window.addEventListener("resize", () => { view.dirty = true; });
connect();
requestAnimationFrame(draw);
