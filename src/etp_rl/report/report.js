// etp-rl evaluation report: renders the inlined data (report-data) into the page. Vanilla JS, no network.
"use strict";
const D = JSON.parse(document.getElementById("report-data").textContent);
const RUN_COLORS = ["#2563eb", "#ea580c", "#9333ea", "#0891b2", "#be123c", "#4d7c0f"];
const KIND_KEYS = Object.keys(D.kinds);
const M = D.metrics;                       // labels: SR, OSR, SPL, nDTW, SDTW, NE, PL, steps
const MI = Object.fromEntries(M.map((m, i) => [m, i]));
const TABLE_METRICS = ["SR", "SPL", "nDTW", "NE", "PL", "steps"];
const SVGNS = "http://www.w3.org/2000/svg";
const state = { listRun: 0, sortKey: "id", sortDir: 1, selected: null, detailRun: 0, step: null };

function el(tag, attrs, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v; else if (k === "text") e.textContent = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v); else e.setAttribute(k, v);
  }
  for (const k of kids) if (k != null) e.append(k);
  return e;
}
function sv(tag, attrs, text) {
  const e = document.createElementNS(SVGNS, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (text != null) e.textContent = text;
  return e;
}
const fmt = (v, d = 3) => (v == null || Number.isNaN(v)) ? "–" : Number(v).toFixed(d);
const fmtM = (label, v) => label === "steps" ? fmt(v, Number.isInteger(v) ? 0 : 2)
  : (label === "NE" || label === "PL") ? fmt(v, 2) : fmt(v, label === "SR" || label === "OSR" ? 0 : 3);
const SHORT = { success: "success", missed_stop: "missed stop", stopped_early: "stopped early", never_near: "never near" };
const kindBadge = (k, short) => el("span", { class: "kind " + k, title: D.kinds[k] || k,
  text: short ? (SHORT[k] || k) : (D.kinds[k] || k) });

// ---------------------------------------------------------------------------------------------- summary
function renderSummary() {
  document.getElementById("generated").textContent = "generated " + D.generated + " · world: " + D.world;
  const t = document.getElementById("metrics-table");
  const keys = D.metric_keys;
  t.append(el("thead", {}, el("tr", {}, el("th", { text: "run" }), ...M.map(m => el("th", { text: m })),
    el("th", { text: "episodes" }))));
  const body = el("tbody");
  D.runs.forEach((r, ri) => {
    const tr = el("tr", { "data-run": String(ri) }, el("td", {},
      el("span", { style: `color:${RUN_COLORS[ri % RUN_COLORS.length]}`, text: "● " }), r.name));
    keys.forEach((k, i) => tr.append(el("td", { "data-metric": k, "data-value": String(r.metrics[k]),
      text: fmt(r.metrics[k], 3) })));
    tr.append(el("td", { "data-metric": "num_episodes", "data-value": String(r.metrics.num_episodes),
      text: String(r.metrics.num_episodes) }));
    body.append(tr);
  });
  t.append(body);
  const info = document.getElementById("run-info");
  D.runs.forEach((r, ri) => {
    const i = r.info || {};
    const dl = el("dl", { class: "kv" });
    const add = (k, v) => { if (v != null && v !== "") dl.append(el("dt", { text: k }), el("dd", { text: String(v) })); };
    if (D.runs.length > 1) add("run", r.name);
    add("checkpoint", i.checkpoint); add("split", i.split); add("policy", i.policy);
    add("world", [i.env, i.world].filter(Boolean).join(" / "));
    add("shuffled instructions", i.shuffle_instructions ? "yes (the instruction shown is the episode's own)" : "no");
    add("folder", r.folder);
    if (!r.traced) add("trace", "none (eval.trace=false): no paths, steps or D0");
    info.append(dl);
    if (r.config) info.append(el("details", {}, el("summary", { text: "config" }), el("pre", { text: r.config })));
  });
  renderKindBars();
}

function renderKindBars() {
  const box = document.getElementById("kind-bars");
  box.replaceChildren();
  const ri = state.listRun;
  const eps = D.episodes.filter(e => e.runs[ri]);
  if (D.runs.length > 1) box.append(el("div", { class: "count", text: "run " + D.runs[ri].name }));
  for (const k of KIND_KEYS) {
    const n = eps.filter(e => e.runs[ri].kind === k).length;
    const pct = eps.length ? 100 * n / eps.length : 0;
    box.append(el("div", { class: "bar " + k, "data-kind": k, title: "filter: " + D.kinds[k],
      onclick: () => { document.getElementById("kind-filter").value = k; applyFilters(); } },
      el("span", { class: "lab", text: D.kinds[k] }),
      el("span", { class: "track" }, el("div", { class: "fill", style: `width:${pct.toFixed(1)}%` })),
      el("span", { class: "n", text: `${n} (${pct.toFixed(0)} %)` })));
  }
  if (D.panorama_note) box.append(el("p", { class: "hint", text: D.panorama_note }));
}

// ---------------------------------------------------------------------------------------------- episode list
const ROWS = new Map();   // episode id -> tr
function renderList() {
  const sel = document.getElementById("list-run");
  if (D.runs.length > 1) {
    document.getElementById("list-run-label").hidden = false;
    D.runs.forEach((r, i) => sel.append(el("option", { value: String(i), text: r.name })));
    sel.addEventListener("change", () => { state.listRun = +sel.value; renderKindBars(); fillRows(); });
  }
  const kf = document.getElementById("kind-filter");
  KIND_KEYS.forEach(k => kf.append(el("option", { value: k, text: D.kinds[k] })));
  const mf = document.getElementById("metric-filter");
  mf.append(el("option", { value: "", text: "—" }));
  M.forEach(m => mf.append(el("option", { value: m, text: m })));
  for (const id of ["kind-filter", "metric-filter", "metric-op", "metric-value", "search"])
    document.getElementById(id).addEventListener("input", applyFilters);
  const head = el("tr", {}, el("th", { "data-sort": "id", text: "episode" }),
    el("th", { text: "instruction", style: "text-align:left" }),
    ...TABLE_METRICS.map(m => el("th", { "data-sort": m, text: m })), el("th", { "data-sort": "kind", text: "kind" }));
  head.querySelectorAll("th[data-sort]").forEach(th => th.addEventListener("click", () => {
    const k = th.dataset.sort;
    state.sortDir = state.sortKey === k ? -state.sortDir : (k === "id" || k === "kind" ? 1 : -1);
    state.sortKey = k; sortRows();
  }));
  document.querySelector("#episodes thead").append(head);
  const body = document.querySelector("#episodes tbody");
  for (const e of D.episodes) {
    const tr = el("tr", { "data-id": e.id, onclick: () => selectEpisode(e.id) });
    ROWS.set(e.id, tr); body.append(tr);
  }
  fillRows();
}

function fillRows() {
  const ri = state.listRun;
  for (const e of D.episodes) {
    const tr = ROWS.get(e.id), r = e.runs[ri];
    tr.replaceChildren(el("td", {}, e.id, r && r.pano ? el("span", { class: "cam", title: "has panorama strips", text: "pano" }) : null),
      el("td", { class: "instr", text: e.instr || "", title: e.instr || "" }));
    for (const m of TABLE_METRICS) tr.append(el("td", { "data-m": m, text: r ? fmtM(m, r.m[MI[m]]) : "–" }));
    tr.append(el("td", {}, r ? kindBadge(r.kind, true) : ""));
  }
  applyFilters(); sortRows();
}

function rowValue(e, key) {
  const r = e.runs[state.listRun];
  if (key === "id") { const n = Number(e.id); return Number.isNaN(n) ? e.id : n; }
  if (!r) return -Infinity;
  if (key === "kind") return KIND_KEYS.indexOf(r.kind);
  return r.m[MI[key]];
}
function sortRows() {
  const k = state.sortKey, d = state.sortDir;
  const eps = [...D.episodes].sort((a, b) => { const x = rowValue(a, k), y = rowValue(b, k);
    return (x < y ? -1 : x > y ? 1 : 0) * d; });
  const body = document.querySelector("#episodes tbody");
  const frag = document.createDocumentFragment();
  eps.forEach(e => frag.append(ROWS.get(e.id)));
  body.append(frag);
  document.querySelectorAll("#episodes th[data-sort]").forEach(th => {
    th.classList.toggle("asc", th.dataset.sort === k && d > 0); th.classList.toggle("desc", th.dataset.sort === k && d < 0);
  });
}
function applyFilters() {
  const kind = document.getElementById("kind-filter").value;
  const metric = document.getElementById("metric-filter").value;
  const op = document.getElementById("metric-op").value;
  const raw = document.getElementById("metric-value").value;
  const val = raw === "" ? null : Number(raw);
  const q = document.getElementById("search").value.trim().toLowerCase();
  let shown = 0;
  for (const e of D.episodes) {
    const r = e.runs[state.listRun];
    let ok = !!r;
    if (ok && kind) ok = r.kind === kind;
    if (ok && metric && val != null) {
      const v = r.m[MI[metric]];
      ok = op === "ge" ? v >= val - 1e-9 : op === "le" ? v <= val + 1e-9 : Math.abs(v - val) < 1e-6;
    }
    if (ok && q) ok = e.id.toLowerCase().includes(q) || (e.instr || "").toLowerCase().includes(q);
    ROWS.get(e.id).hidden = !ok;
    shown += ok;
  }
  document.getElementById("row-count").textContent = `${shown} of ${D.episodes.length} episodes`;
}

// ---------------------------------------------------------------------------------------------- paired view
function renderPaired() {
  if (D.runs.length < 2) return;
  const sec = document.getElementById("paired");
  sec.hidden = false;
  const both = D.episodes.filter(e => e.runs.every(r => r));
  const names = D.runs.map(r => r.name);
  const sum = document.getElementById("paired-summary");
  const winners = e => names.filter((_, i) => e.runs[i].m[MI.SR] >= 0.5);
  const counts = {};
  for (const e of both) { const w = winners(e); const k = w.length === 0 ? "none" : w.length === names.length ? "all" : w.join(" + ");
    counts[k] = (counts[k] || 0) + 1; }
  const dl = el("dl", { class: "kv", id: "paired-counts" });
  dl.append(el("dt", { text: "episodes in every run" }), el("dd", { text: String(both.length) }));
  for (const [k, n] of Object.entries(counts).sort((a, b) => b[1] - a[1]))
    dl.append(el("dt", { text: k === "all" ? "all succeeded" : k === "none" ? "none succeeded" : "only " + k + " succeeded" }),
      el("dd", { "data-key": k, text: String(n) }));
  for (let i = 1; i < names.length; i++) {
    const d = both.map(e => e.runs[i].m[MI.SR] - e.runs[0].m[MI.SR]);
    const mean = d.reduce((a, b) => a + b, 0) / Math.max(d.length, 1);
    const sd = Math.sqrt(d.reduce((a, b) => a + (b - mean) ** 2, 0) / Math.max(d.length - 1, 1));
    dl.append(el("dt", { text: `ΔSR ${names[i]} − ${names[0]}` }),
      el("dd", { text: `${mean >= 0 ? "+" : ""}${mean.toFixed(3)} ± ${(sd / Math.sqrt(Math.max(d.length, 1))).toFixed(3)} (s.e.)` }));
  }
  sum.append(dl);
  const t = document.getElementById("paired-table");
  t.append(el("thead", {}, el("tr", {}, el("th", { text: "episode" }), el("th", { text: "instruction", style: "text-align:left" }),
    ...names.flatMap(n => [el("th", { text: "SR " + n }), el("th", { text: "SPL " + n })]), el("th", { text: "succeeded" }))));
  const body = el("tbody");
  for (const e of both) {
    const w = winners(e);
    const differ = w.length > 0 && w.length < names.length;
    const tr = el("tr", { "data-id": e.id, "data-differ": differ ? "1" : "0", onclick: () => selectEpisode(e.id) },
      el("td", { text: e.id }), el("td", { class: "instr", text: e.instr || "", title: e.instr || "" }));
    e.runs.forEach(r => tr.append(el("td", { text: fmt(r.m[MI.SR], 0) }), el("td", { text: fmt(r.m[MI.SPL]) })));
    tr.append(el("td", { class: w.length ? "ok" : "bad", text: w.length === names.length ? "all" : w.length ? w.join(", ") : "none" }));
    body.append(tr);
  }
  t.append(body);
  const cb = document.getElementById("paired-differ");
  const apply = () => { let n = 0; body.querySelectorAll("tr").forEach(tr => { tr.hidden = cb.checked && tr.dataset.differ !== "1"; n += !tr.hidden; });
    document.getElementById("paired-count").textContent = `${n} of ${both.length} episodes` +
      (n === 0 && cb.checked ? " (success is the same in every run on every episode)" : ""); };
  cb.addEventListener("change", apply); apply();
}

// ---------------------------------------------------------------------------------------------- episode view
function selectEpisode(id) {
  state.selected = id; state.step = null;
  const e = D.episodes.find(x => x.id === id);
  if (!e.runs[state.detailRun]) state.detailRun = e.runs.findIndex(r => r);
  document.querySelectorAll(".rows tbody tr.sel").forEach(tr => tr.classList.remove("sel"));
  document.querySelectorAll(`.rows tbody tr[data-id="${CSS.escape(id)}"]`).forEach(tr => tr.classList.add("sel"));
  renderDetail();
}

function mapFrame(e, mp) {
  // bounds in metres (x right, z down): the house image's extent, or the episode's paths plus a margin
  if (mp && mp.type === "image") { const [x0, x1, z0, z1] = mp.extent; return { x0, x1, z0, z1 }; }
  const pts = [...(e.ref || [])];
  e.runs.forEach(r => { if (r && r.path) r.path.forEach(p => pts.push([p[0], p[1]])); });
  if (e.goal) pts.push([e.goal[0], e.goal[2]]);
  if (!pts.length) pts.push([0, 0]);
  const xs = pts.map(p => p[0]), zs = pts.map(p => p[1]);
  const pad = 3.5;
  return { x0: Math.min(...xs) - pad, x1: Math.max(...xs) + pad, z0: Math.min(...zs) - pad, z1: Math.max(...zs) + pad };
}

function drawMap(e) {
  const mp = D.maps[e.scene];
  const f = mapFrame(e, mp);
  const W = f.x1 - f.x0, H = f.z1 - f.z0, u = Math.max(W, H) / 100;   // u: one "pixel" of a 100-px-wide map
  const svg = sv("svg", { class: "map", viewBox: `${f.x0} ${f.z0} ${W} ${H}`, id: "map" });
  if (mp && mp.type === "image") {
    svg.append(sv("image", { href: mp.src, x: f.x0, y: f.z0, width: W, height: H, preserveAspectRatio: "none" }));
  } else if (mp && mp.type === "graph") {
    const ys = [];
    e.runs.forEach(r => { if (r && r.steps) r.steps.forEach(s => ys.push(s.pos[1])); });
    if (e.goal) ys.push(e.goal[1]);
    const ylo = Math.min(...ys) - 1.5, yhi = Math.max(...ys) + 1.5;
    const on = mp.nodes.map(n => n[1] >= ylo && n[1] <= yhi);
    const g = sv("g", { stroke: "#cbd5e1", "stroke-width": 0.6 * u });
    for (const [i, j] of mp.edges) if (on[i] && on[j])
      g.append(sv("line", { x1: mp.nodes[i][0], y1: mp.nodes[i][2], x2: mp.nodes[j][0], y2: mp.nodes[j][2] }));
    svg.append(g);
    const gn = sv("g", { fill: "#94a3b8" });
    mp.nodes.forEach((n, i) => { if (on[i]) gn.append(sv("circle", { cx: n[0], cy: n[2], r: 0.9 * u })); });
    svg.append(gn);
  }
  if (e.goal) {
    svg.append(sv("circle", { cx: e.goal[0], cy: e.goal[2], r: 3.0, fill: "rgba(22,163,74,0.10)", stroke: "#16a34a",
      "stroke-width": 0.5 * u, "stroke-dasharray": `${2 * u} ${1.5 * u}` }));
  }
  if (e.ref && e.ref.length) {
    svg.append(sv("polyline", { points: e.ref.map(p => p.join(",")).join(" "), fill: "none", stroke: "#16a34a",
      "stroke-width": 1.6 * u, "stroke-linejoin": "round", opacity: 0.9 }));
  }
  e.runs.forEach((r, ri) => {
    if (!r || !r.path) return;
    const col = RUN_COLORS[ri % RUN_COLORS.length], main = ri === state.detailRun;
    svg.append(sv("polyline", { points: r.path.map(p => p[0] + "," + p[1]).join(" "), fill: "none", stroke: col,
      "stroke-width": (main ? 1.6 : 1.0) * u, opacity: main ? 1 : 0.6, "stroke-linejoin": "round" }));
  });
  const r = e.runs[state.detailRun];
  if (r && r.steps) {
    const col = RUN_COLORS[state.detailRun % RUN_COLORS.length];
    if (state.step != null) {
      const st = r.steps[state.step];
      st.cands.forEach((c, k) => {
        const p = c[3] == null ? 0.15 : c[3];
        svg.append(sv("line", { x1: st.pos[0], y1: st.pos[2], x2: c[0], y2: c[1], stroke: "#f59e0b", "stroke-width": 0.4 * u }));
        svg.append(sv("circle", { cx: c[0], cy: c[1], r: (1.2 + 5 * Math.sqrt(p)) * u,
          fill: st.action === k + 1 ? "rgba(239,68,68,0.8)" : "rgba(245,158,11,0.55)",
          stroke: st.expert === k + 1 ? "#16a34a" : "none", "stroke-width": 0.8 * u }));
        if (c[3] != null && c[3] >= 0.02) svg.append(sv("text", { x: c[0] + 2 * u, y: c[1] - 2 * u, "font-size": 3.2 * u, fill: "#111827" }, c[3].toFixed(2)));
      });
    }
    r.steps.forEach((st, t) => {
      const g = sv("g", { style: "cursor:pointer" });
      g.addEventListener("click", () => { state.step = t; renderDetail(); });
      g.append(sv("circle", { cx: st.pos[0], cy: st.pos[2], r: (t === state.step ? 2.6 : 2.0) * u, fill: "#fff", stroke: col, "stroke-width": 0.7 * u }));
      g.append(sv("text", { x: st.pos[0], y: st.pos[2] + 1.1 * u, "font-size": 2.8 * u, "text-anchor": "middle", fill: col }, String(t + 1)));
      svg.append(g);
    });
    const s0 = r.path && r.path[0];
    if (s0) svg.append(sv("rect", { x: s0[0] - 1.6 * u, y: s0[1] - 1.6 * u, width: 3.2 * u, height: 3.2 * u, fill: col }));
  }
  if (e.goal) svg.append(sv("text", { x: e.goal[0], y: e.goal[2] + 2.2 * u, "font-size": 7 * u, "text-anchor": "middle", fill: "#15803d" }, "★"));
  return svg;
}

function drawDistance(e) {
  // distance to the goal along the walked path, per run; the 3 m success radius dashed
  const runs = e.runs.map((r, i) => [r, i]).filter(([r]) => r && r.path);
  if (!runs.length) return null;
  const series = runs.map(([r, i]) => { let s = 0; return [i, r.path.map((p, k) => { if (k) s += Math.hypot(p[0] - r.path[k - 1][0], p[1] - r.path[k - 1][1]); return [s, p[2]]; })]; });
  const xmax = Math.max(1, ...series.flatMap(([, pts]) => pts.map(p => p[0])));
  const ymax = Math.max(4, ...series.flatMap(([, pts]) => pts.map(p => p[1])).filter(Number.isFinite));
  const Wd = 300, Hd = 170, L = 30, B = 22, T = 8, R = 8;
  const X = x => L + (Wd - L - R) * x / xmax, Y = y => T + (Hd - T - B) * (1 - Math.min(y, ymax) / ymax);
  const svg = sv("svg", { class: "chart", viewBox: `0 0 ${Wd} ${Hd}`, id: "dist-chart" });
  svg.append(sv("line", { x1: L, y1: Y(0), x2: Wd - R, y2: Y(0), stroke: "#9ca3af" }));
  svg.append(sv("line", { x1: L, y1: T, x2: L, y2: Y(0), stroke: "#9ca3af" }));
  svg.append(sv("line", { x1: L, y1: Y(3), x2: Wd - R, y2: Y(3), stroke: "#16a34a", "stroke-dasharray": "4 3" }));
  svg.append(sv("text", { x: Wd - R, y: Y(3) - 3, "font-size": 9, "text-anchor": "end", fill: "#16a34a" }, "3 m"));
  for (const y of [0, Math.round(ymax / 2), Math.round(ymax)]) svg.append(sv("text", { x: L - 4, y: Y(y) + 3, "font-size": 9, "text-anchor": "end", fill: "#6b7280" }, String(y)));
  svg.append(sv("text", { x: Wd - R, y: Hd - 6, "font-size": 9, "text-anchor": "end", fill: "#6b7280" }, `top-down path length ${xmax.toFixed(1)} m`));
  svg.append(sv("text", { x: L + 4, y: T + 8, "font-size": 9, fill: "#6b7280" }, "geodesic distance to goal [m]"));
  for (const [i, pts] of series)
    svg.append(sv("polyline", { points: pts.filter(p => Number.isFinite(p[1])).map(p => X(p[0]) + "," + Y(p[1])).join(" "), fill: "none",
      stroke: RUN_COLORS[i % RUN_COLORS.length], "stroke-width": i === state.detailRun ? 2 : 1.2 }));
  return svg;
}

function stepTable(r) {
  const t = el("table", { class: "steps rows", id: "steps-table" });
  const probs = r.steps.some(s => s.p_stop != null);
  t.append(el("thead", {}, el("tr", {}, ...["step", "dist [m]", "action", "p(action)", "p(STOP)", "candidates", "expert"].map(h => el("th", { text: h })))));
  const body = el("tbody");
  r.steps.forEach((s, t2) => {
    const pa = s.action === 0 ? s.p_stop : (s.cands[s.action - 1] || [])[3];
    const tr = el("tr", { class: t2 === state.step ? "sel" : "", onclick: () => { state.step = t2; renderDetail(); } },
      el("td", { text: String(t2 + 1) }), el("td", { text: fmt(s.dist, 2) }),
      el("td", { text: s.action === 0 ? "STOP" : "ghost " + s.action }),
      el("td", { text: probs ? fmt(pa, 3) : "–" }), el("td", { text: probs ? fmt(s.p_stop, 3) : "–" }),
      el("td", { text: String(s.cands.length) }),
      el("td", { class: s.expert === s.action ? "ok" : "bad", text: (s.expert === 0 ? "STOP" : "ghost " + s.expert) + (s.expert === s.action ? " ✓" : "") }));
    body.append(tr);
  });
  t.append(body);
  return t;
}

function probBars(st) {
  const box = el("div", { class: "probs", id: "prob-bars" });
  const items = [["STOP", st.p_stop, st.action === 0, st.expert === 0],
    ...st.cands.map((c, k) => ["ghost " + (k + 1), c[3], st.action === k + 1, st.expert === k + 1])];
  if (items.every(i => i[1] == null)) { box.append(el("p", { class: "hint", text: "no action probabilities recorded (the policy writes no logits)" })); return box; }
  items.sort((a, b) => (b[1] || 0) - (a[1] || 0));
  const top = items.filter((it, k) => k < 8 || it[2] || it[3]);  // the 8 most likely, the chosen and the expert's
  for (const [lab, p, chosen, expert] of top)
    box.append(el("div", { class: "row" + (chosen ? " chosen" : "") + (expert ? " expert" : "") },
      el("span", { class: "lab", text: lab + (expert ? " (expert)" : "") }),
      el("span", { class: "track" }, el("div", { class: "fill", style: `width:${(100 * (p || 0)).toFixed(1)}%` })),
      el("span", { text: fmt(p, 3) })));
  if (top.length < items.length) box.append(el("div", { class: "hint", text: `${items.length - top.length} more below ${fmt(top[top.length - 1][1], 3)}` }));
  return box;
}

function renderDetail() {
  const box = document.getElementById("detail");
  const e = D.episodes.find(x => x.id === state.selected);
  if (!e) return;
  const ri = state.detailRun, r = e.runs[ri];
  box.replaceChildren(el("h2", { text: `Episode ${e.id} · ${e.scene || ""}` }));
  if (D.runs.length > 1) {
    const tabs = el("div", { class: "tabs" });
    D.runs.forEach((run, i) => tabs.append(el("button", { class: i === ri ? "on" : "", style: `border-color:${RUN_COLORS[i % RUN_COLORS.length]}`,
      text: run.name, onclick: () => { if (e.runs[i]) { state.detailRun = i; state.step = null; renderDetail(); } } })));
    box.append(tabs);
  }
  box.append(el("div", { class: "instr-box", id: "detail-instruction", text: e.instr || "(no trace: instruction not recorded)" }));
  if (r) {
    const chips = el("div", { class: "chips" }, kindBadge(r.kind));
    for (const m of M) chips.append(el("span", { class: "chip" }, m + " ", el("b", { text: fmtM(m, r.m[MI[m]]) })));
    if (e.d0 != null) chips.append(el("span", { class: "chip" }, "D0 ", el("b", { text: fmt(e.d0, 2) })));
    if (r.stop != null) chips.append(el("span", { class: "chip", text: r.stop ? "called STOP" : "step limit" }));
    box.append(chips);
  }
  const legend = el("div", { class: "legend" }, el("span", {}, el("i", { style: "background:#16a34a" }), "reference"),
    ...e.runs.map((x, i) => x ? el("span", {}, el("i", { style: `background:${RUN_COLORS[i % RUN_COLORS.length]}` }), "trajectory " + (D.runs.length > 1 ? D.runs[i].name : "")) : null),
    el("span", { text: "★ goal, dashed: 3 m · ■ start · numbered: decisions (click one)" }));
  const maps = el("div", { class: "maps" }, el("div", {}, drawMap(e), legend), el("div", {}, drawDistance(e)));
  box.append(maps);
  if (!r || !r.steps) return;
  box.append(el("h2", { text: "High-level steps" }), stepTable(r));
  if (state.step != null) {
    box.append(el("h2", { text: `Step ${state.step + 1}: action probabilities` }), probBars(r.steps[state.step]));
  }
  if (r.pano) {
    const n = r.steps.length;
    const wrap = el("div", { class: "pano" });
    wrap.append(el("img", { src: r.pano, alt: "panoramas", id: "pano-img" }));
    if (state.step != null) wrap.append(el("div", { class: "hl", style: `top:${100 * state.step / n}%;height:${100 / n}%` }));
    box.append(el("h2", { text: "Panorama at each step (view 0 = heading, counter-clockwise)" }),
      el("div", { class: "legend", text: "red: chosen ghost (frame: STOP) · yellow: other candidates · green ▲: expert" }), wrap);
  } else if (D.world === "house") {
    box.append(el("p", { class: "hint", text: "No panorama strip for this episode (only the episodes marked ‘pano’ have one; raise --panoramas)." }));
  }
}

renderSummary();
renderList();
renderPaired();
if (D.episodes.length) selectEpisode((D.episodes.find(e => e.runs[0] && e.runs[0].pano) || D.episodes[0]).id);
