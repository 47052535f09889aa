// treesynth report: the table of designs and the 3D views (plotly.js).  Every number
// comes from the page's data (report/page.py): the views only move the reference points
// by the frames' motions computed in Python (report/scene.py).
"use strict";
const D = JSON.parse(document.getElementById("data").textContent);
const F = D.ks.length;
const state = { A: 0, B: null, frame: 0, timer: null, sortKey: null, sortDir: 1, rows: [] };

function i16(s) {                // int16 over 32767 of a scale (report/scene.py: q16)
  const b = atob(s), u = new Uint8Array(b.length);
  for (let i = 0; i < b.length; i++) u[i] = b.charCodeAt(i);
  return new Int16Array(u.buffer);
}

function decoded(d) {            // on first show: a 100-design page opens without decoding all
  if (!d.refA) {
    const r = i16(d.ref), T = i16(d.T), Q = 32767;
    d.refA = Float64Array.from(r, (v) => v * d.ref_scale / Q);
    d.TA = Float64Array.from(T, (v, i) => (i % 4 === 3 ? v * d.t_scale : v) / Q);
  }
  return d;
}

function points(d, f) {
  const P = d.on.length, T = d.TA, r = d.refA, out = new Float64Array(3 * P), base = f * d.K * 12;
  for (let i = 0; i < P; i++) {
    const o = base + 12 * d.on[i], x = r[3 * i], y = r[3 * i + 1], z = r[3 * i + 2];
    out[3 * i] = T[o] * x + T[o + 1] * y + T[o + 2] * z + T[o + 3];
    out[3 * i + 1] = T[o + 4] * x + T[o + 5] * y + T[o + 6] * z + T[o + 7];
    out[3 * i + 2] = T[o + 8] * x + T[o + 9] * y + T[o + 10] * z + T[o + 11];
  }
  return out;
}

function segments(p, list) {
  const x = [], y = [], z = [];
  for (const s of list) {
    x.push(p[3 * s[0]], p[3 * s[1]], null);
    y.push(p[3 * s[0] + 1], p[3 * s[1] + 1], null);
    z.push(p[3 * s[0] + 2], p[3 * s[1] + 2], null);
  }
  return { x, y, z };
}

const colour = (e) => (e < 0 ? D.shared : D.colours[e % D.colours.length]);
const nearest = (f) => Math.min(D.m, Math.max(1, Math.round(D.ks[f])));

function traces(d, f) {
  const p = points(d, f), out = [];
  for (let g = -1; g < D.ees.length; g++) {          // the links as bodies, a colour per path
    const s = segments(p, d.links.filter((l) => l[2] === g));
    out.push({ type: "scatter3d", mode: "lines", x: s.x, y: s.y, z: s.z, hoverinfo: "skip",
               line: { width: 10, color: colour(g) } });
  }
  const a = segments(p, d.axes);                      // the joint axes, thin, with a direction
  out.push({ type: "scatter3d", mode: "lines", x: a.x, y: a.y, z: a.z, hoverinfo: "skip",
             line: { width: 3, color: "#111" } });
  const cx = [], cy = [], cz = [], cu = [], cv = [], cw = [], lx = [], ly = [], lz = [], lt = [];
  for (const s of d.axes) {
    const i = 3 * s[0], j = 3 * s[1];
    cx.push(p[j]); cy.push(p[j + 1]); cz.push(p[j + 2]);
    cu.push(p[j] - p[i]); cv.push(p[j + 1] - p[i + 1]); cw.push(p[j + 2] - p[i + 2]);
    lx.push((p[i] + p[j]) / 2); ly.push((p[i + 1] + p[j + 1]) / 2); lz.push((p[i + 2] + p[j + 2]) / 2);
    lt.push(s[2]);
  }
  out.push({ type: "cone", x: cx, y: cy, z: cz, u: cu, v: cv, w: cw, anchor: "tail",
             sizemode: "absolute", sizeref: 0.05 * d.half, showscale: false, hoverinfo: "skip",
             colorscale: [[0, "#111"], [1, "#111"]] });
  out.push({ type: "scatter3d", mode: "text", x: lx, y: ly, z: lz, text: lt, hoverinfo: "text",
             textfont: { size: 11, color: "#000" } });
  const tx = [], ty = [], tz = [], tt = [], tc = [];
  for (const [i, e] of d.tips) {
    tx.push(p[3 * i]); ty.push(p[3 * i + 1]); tz.push(p[3 * i + 2]); tt.push(D.ees[e]); tc.push(colour(e));
  }
  out.push({ type: "scatter3d", mode: "markers+text", x: tx, y: ty, z: tz, text: tt,
             textposition: "top center", marker: { size: 5, color: tc }, hoverinfo: "text",
             textfont: { size: 12, color: tc } });
  out.push({ type: "scatter3d", mode: "markers+text", x: [0], y: [0], z: [0], text: ["base"],
             textposition: "bottom center", marker: { size: 6, color: "#444", symbol: "square" },
             hoverinfo: "text" });
  const k = nearest(f), size = 0.12 * d.half;        // the task frames of that position
  const targets = D.targets[k - 1];                   // a ring in its tip's colour: whose it is
  const framed = D.framed || D.ees.map((_, i) => i);  // the tips with task frames (a loop's
                                                      // closing end has none)
  out.push({ type: "scatter3d", mode: "markers", x: targets.map((t) => t[3]),
             y: targets.map((t) => t[7]), z: targets.map((t) => t[11]), hoverinfo: "text",
             text: framed.map((i) => `${D.ees[i]}'s task frame, position ${k}`),
             marker: { size: 7, symbol: "circle-open", color: framed.map((i) => colour(i)) } });
  for (let c = 0; c < 3; c++) {
    const x = [], y = [], z = [];
    for (const t of D.targets[k - 1]) {
      x.push(t[3], t[3] + size * t[c], null);
      y.push(t[7], t[7] + size * t[4 + c], null);
      z.push(t[11], t[11] + size * t[8 + c], null);
    }
    out.push({ type: "scatter3d", mode: "lines", x, y, z, hoverinfo: "skip",
               line: { width: 4, color: D.axes_colours[c] } });
  }
  return out;
}

function layout(d) {
  const axis = (i, name) => ({ range: [d.centre[i] - d.half, d.centre[i] + d.half],
                               title: { text: name + (D.units ? ` (${D.units})` : "") } });
  return { margin: { l: 0, r: 0, t: 0, b: 0 }, showlegend: false, uirevision: "keep",
           scene: { aspectmode: "cube", uirevision: "keep", xaxis: axis(0, "x"),
                    yaxis: axis(1, "y"), zaxis: axis(2, "z"),
                    camera: { eye: { x: 1.4, y: 1.4, z: 0.9 } } } };
}

const fmt = (v) => (v === null || v === undefined ? "–" :
  (v !== 0 && (Math.abs(v) < 1e-3 || Math.abs(v) >= 1e5)) ? v.toExponential(2) : +v.toPrecision(4) + "");

function caption(d) {
  const v = d.values, parts = [];
  for (const c of D.columns.slice(0, 6)) if (v[c.key] !== undefined && v[c.key] !== null) parts.push(`${c.label} ${fmt(v[c.key])}`);
  return `design ${d.n}` + (parts.length ? ": " + parts.join(", ") : "");
}

function draw(which) {
  const i = state[which];
  if (i === null) return Promise.resolve();
  const d = decoded(D.designs[i]);
  document.getElementById("caption" + which).textContent = caption(d);
  return Plotly.react("view" + which, traces(d, state.frame), layout(d), { displaylogo: false, responsive: true });
}

function drawAll() {
  const k = D.ks[state.frame];
  document.getElementById("where").textContent =
    `position ${Number.isInteger(k) ? k : k.toFixed(2)} of ${D.m}; task frames of position ${nearest(state.frame)}`;
  return Promise.all([draw("A"), document.getElementById("compare").checked ? draw("B") : null]);
}

function show(which, i) {
  state[which] = i;
  if (which === "B") {
    document.getElementById("compare").checked = true;
    document.getElementById("figureB").hidden = false;
  }
  markRows();
  return drawAll().then(() => { if (which === "B") Plotly.Plots.resize("viewB"); Plotly.Plots.resize("viewA"); });
}

function markRows() {
  for (const tr of document.querySelectorAll("#designs tbody tr")) {
    const i = +tr.dataset.index;
    tr.classList.toggle("shownA", i === state.A);
    tr.classList.toggle("shownB", i === state.B && document.getElementById("compare").checked);
  }
}

// -- the table ---------------------------------------------------------------------
function header() {
  const tr = document.createElement("tr");
  const cells = [["n", "#", "design number in the solutions file"], [null, "at position 1", ""]]
    .concat(D.columns.map((c) => [c.key, c.label, c.title + (c.better === "high" ? " (larger is better)" : " (smaller is better)")]))
    .concat([[null, "B", "show this design in the second view"]]);
  for (const [key, label, title] of cells) {
    const th = document.createElement("th");
    th.textContent = label; th.title = title;
    if (key) { th.dataset.key = key; th.addEventListener("click", () => sortBy(key)); }
    tr.appendChild(th);
  }
  document.querySelector("#designs thead").appendChild(tr);
}

function body() {
  const tb = document.querySelector("#designs tbody");
  for (const [i, d] of D.designs.entries()) {
    const tr = document.createElement("tr");
    tr.className = "design"; tr.dataset.index = i;
    let html = `<td>${d.n}</td><td class="thumb">${d.thumb}</td>`;
    for (const c of D.columns) {
      const v = d.values[c.key];
      html += `<td data-key="${c.key}">${c.key === "meets" && v !== null && v !== undefined ? (v ? "yes" : "no") : fmt(v)}</td>`;
    }
    html += `<td class="pick" title="show in the second view">B</td>`;
    tr.innerHTML = html;
    tr.addEventListener("click", (ev) => {
      if (ev.target.classList.contains("pick") || ev.shiftKey) show("B", i); else show("A", i);
    });
    tb.appendChild(tr);
  }
}

function value(i, key) { return key === "n" ? D.designs[i].n : D.designs[i].values[key]; }

function sortBy(key) {
  state.sortDir = state.sortKey === key ? -state.sortDir : 1;
  state.sortKey = key;
  const tb = document.querySelector("#designs tbody");
  const trs = [...tb.children];
  trs.sort((a, b) => {
    const x = value(+a.dataset.index, key), y = value(+b.dataset.index, key);
    if (x === null || x === undefined) return 1;
    if (y === null || y === undefined) return -1;
    return state.sortDir * (x - y) || (+a.dataset.index - +b.dataset.index);
  });
  for (const tr of trs) tb.appendChild(tr);
  for (const th of document.querySelectorAll("#designs th")) {
    th.classList.toggle("sorted-up", th.dataset.key === key && state.sortDir > 0);
    th.classList.toggle("sorted-down", th.dataset.key === key && state.sortDir < 0);
  }
}

function column(name) {
  const n = name.trim().toLowerCase();
  if (n === "#" || n === "n") return "n";
  const hit = D.columns.find((c) => c.key === n || c.label.toLowerCase() === n) ||
              D.columns.find((c) => c.key.includes(n) || c.label.toLowerCase().includes(n));
  return hit ? hit.key : null;
}

function applyFilter() {
  const text = document.getElementById("filter").value.trim();
  const err = document.getElementById("filterError");
  const tests = [];
  err.textContent = "";
  for (const term of text ? text.split(/,|\band\b/) : []) {
    const m = term.match(/^\s*([^<>=!]+?)\s*(<=|>=|!=|==|=|<|>)\s*([-+0-9.eE]+)\s*$/);
    const key = m && column(m[1]);
    if (!m || !key || isNaN(+m[3])) {
      err.textContent = `not understood: "${term.trim()}" (a column, one of < <= > >= = !=, a number)`;
      return;
    }
    tests.push([key, m[2], +m[3]]);
  }
  const ops = { "<": (a, b) => a < b, "<=": (a, b) => a <= b, ">": (a, b) => a > b, ">=": (a, b) => a >= b,
                "=": (a, b) => a === b, "==": (a, b) => a === b, "!=": (a, b) => a !== b };
  let shown = 0;
  for (const tr of document.querySelectorAll("#designs tbody tr")) {
    const i = +tr.dataset.index;
    const ok = tests.every(([k, op, v]) => { const x = value(i, k); return x !== null && x !== undefined && ops[op](x, v); });
    tr.hidden = !ok;
    shown += ok;
  }
  document.getElementById("count").textContent = `${shown} of ${D.designs.length} designs`;
}

// -- the controls ------------------------------------------------------------------
function legend() {
  let html = "";
  D.ees.forEach((e, i) => { html += `<b style="background:${colour(i)}"></b>${e}'s path`; });
  html += `<b style="background:${D.shared}"></b>shared links` +
          `<b style="background:#111;height:2px"></b>joint axes (cone: direction)` +
          `<b style="background:${D.axes_colours[0]}"></b>task frame x, y, z at the nearest position (ring: its tip's colour)`;
  document.getElementById("legend").innerHTML = html;
}

function setFrame(f) {
  state.frame = Math.max(0, Math.min(F - 1, f));
  document.getElementById("slider").value = state.frame;
  return drawAll();
}

function play() {
  const button = document.getElementById("play");
  if (state.timer) { clearInterval(state.timer); state.timer = null; button.innerHTML = "&#9654; play"; return; }
  if (state.frame >= F - 1) state.frame = 0;
  button.innerHTML = "&#10073;&#10073; pause";
  let busy = false;
  state.timer = setInterval(() => {
    if (busy) return;                   // a slow machine drops frames, it does not queue them
    if (state.frame >= F - 1) { play(); return; }
    busy = true;
    setFrame(state.frame + 1).then(() => { busy = false; });
  }, 40);
}

function main() {
  document.getElementById("title").textContent = D.title;
  document.getElementById("about").textContent =
    `${D.designs.length} designs of ${D.topology} on ${D.m} task positions` +
    (D.units ? `, lengths in ${D.units}` : "") + (D.source ? `. Task: ${D.source}` : "") +
    `. Click a row to show it, B (or shift-click) to show it beside; click a heading to sort. ${D.made}.`;
  header(); body(); legend(); applyFilter();
  const slider = document.getElementById("slider");
  slider.max = F - 1;
  slider.addEventListener("input", () => setFrame(+slider.value));
  document.getElementById("play").addEventListener("click", play);
  document.getElementById("filter").addEventListener("input", applyFilter);
  document.getElementById("compare").addEventListener("change", (ev) => {
    document.getElementById("figureB").hidden = !ev.target.checked;
    if (ev.target.checked && state.B === null) state.B = Math.min(1, D.designs.length - 1);
    markRows();
    drawAll().then(() => { Plotly.Plots.resize("viewA"); if (ev.target.checked) Plotly.Plots.resize("viewB"); });
  });
  markRows();
  drawAll().then(() => { document.body.dataset.ready = "1"; });
}

window.treesynthReport = { state, show, setFrame, sortBy, data: D };
main();
