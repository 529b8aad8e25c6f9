"use strict";
(function () {
const D = JSON.parse(document.getElementById("adgt-data").textContent);
const M = D.model, N = M.nodes.length, K = M.graphs.length, R = M.robots;
// a typed model (red's ammo private) has its own panels: drop the other kind's
const TYPED = D.format === "adgt-explorer-typed";
if (TYPED) document.body.classList.add("typed");
document.querySelectorAll(TYPED ? ".plain-only" : ".typed-only").forEach(function (e) {
  e.parentNode.removeChild(e);
});
const SVGNS = "http://www.w3.org/2000/svg";
const BLUE = "#1f5fbf", RED = "#c62828", GOLD = "#ffd54f";
const posIndex = new Map();  // joint position (key) -> local index
(D.positions || []).forEach(function (nodes, i) { posIndex.set(posKey(nodes), i); });
let cur = {nodes: [], k: 0, a: 0};
let shownGraph = null;  // null: the state's graph
let activeRobot = 0;
let play = null, playT = 0;
let typedPlay = 0, typedT = 0;  // the typed page's play and step

function posKey(nodes) {
  const c = nodes.slice();
  if (M.reduced) c.sort(function (x, y) { return x - y; });
  return c.join(",");
}
function el(tag, attrs, text) {
  const e = document.createElement(tag);
  for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
  if (text !== undefined) e.textContent = text;
  return e;
}
function sv(tag, attrs, text) {
  const e = document.createElementNS(SVGNS, tag);
  for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
  if (text !== undefined) e.textContent = text;
  return e;
}
function g3(x) { return x === null ? "n/a" : Number(x.toPrecision(3)).toString(); }
function g10(x) {
  if (x === null) return "n/a";
  return Number(x.toPrecision(10)).toString();
}
function label(i) { return M.nodes[i]; }
function stateKey(s) {
  const i = posIndex.get(posKey(s.nodes));
  return i === undefined ? null : s.a + "," + s.k + "," + i;
}
function fromKey(key) {
  const f = key.split(",").map(Number);
  return {a: f[0], k: f[1], nodes: D.positions[f[2]].slice()};
}
function posText(nodes) { return "[" + nodes.map(label).join(", ") + "]"; }

// ------------------------------------------------------------------ header
(function header() {
  const h = document.getElementById("head");
  h.appendChild(el("h1", {}, M.name + ": equilibrium explorer" +
    (TYPED ? " (red's ammo private)" : "")));
  if (M.description) h.appendChild(el("p", {}, M.description));
  if (TYPED) {
    h.appendChild(el("p", {id: "meta"}, "adgt " + D.adgt_version + " \u00b7 model sha256 " +
      D.model_hash.slice(0, 16) + " \u00b7 " + R + " robot(s), " + D.types.length +
      " red types, discount " + g10(M.discount) + " \u00b7 " + D.solver.method + "/" +
      D.solver.backend + ", " + D.solver.iterations + " trials" +
      (D.converged ? ", converged" : ", NOT CONVERGED (the bracket did not close)")));
    h.appendChild(el("p", {id: "prior"}, "prior: " + D.types.map(function (t) {
      return t.name + " " + g10(t.probability) + " (ammo " + t.ammo + ")";
    }).join(", ") + "; blue knows only the prior, and sees the switches red makes."));
    return;
  }
  const c = D.counts;
  h.appendChild(el("p", {id: "meta"}, "adgt " + D.adgt_version + " \u00b7 model sha256 " +
    D.model_hash.slice(0, 16) + " \u00b7 " + R + " robot(s), ammo " + M.ammo + ", discount " +
    g10(M.discount) + " \u00b7 " + D.solver.method + "/" + D.solver.backend +
    (D.converged ? ", converged" : ", NOT CONVERGED") + " (relative gap " +
    D.solver.relative_gap.toExponential(2) + ")"));
  h.appendChild(el("p", {id: "counts"}, c.all_states ?
    "All " + c.total + " states embedded." :
    c.embedded + " of " + c.total + " states embedded (" + (c.reachable > c.max_states ?
    "the " + c.max_states + " nearest to the start of the " + c.reachable + " reachable" :
    "those reachable from the start") + " under the equilibrium); " + c.left_out +
    " left out."));
})();

// ------------------------------------------------------------------ graph drawing
const L = M.layout;
const xs = L.map(function (p) { return p[0]; }), ys = L.map(function (p) { return p[1]; });
const minX = Math.min.apply(null, xs), maxX = Math.max.apply(null, xs);
const minY = Math.min.apply(null, ys), maxY = Math.max.apply(null, ys);
const RAD = 17;  // node height / 2; long labels get wider ellipses
const RX = M.nodes.map(function (n) { return Math.max(RAD, 4.2 * n.length + 8); });
const maxRX = Math.max.apply(null, RX);
const SC = Math.max(120, 2 * maxRX + 70), SCY = 120, PADX = 20 + maxRX, PADY = 50;
function px(i) { return [PADX + (L[i][0] - minX) * SC, PADY + (maxY - L[i][1]) * SCY]; }
const W = PADX * 2 + (maxX - minX) * SC, H = PADY * 2 + (maxY - minY) * SCY;
function ellipseRim(rx, ex, ey, ry) {  // centre-to-rim distance of an ellipse along (ex, ey)
  const n = Math.hypot(ex, ey) || 1, c = ex / n, s = ey / n, b = ry || 18;
  return 1 / Math.sqrt((c / rx) * (c / rx) + (s / b) * (s / b));
}
function rim(i, ex, ey) { return ellipseRim(RX[i], ex, ey, RAD); }
const twin = new Set(M.edges.map(function (e) { return e[0] + ">" + e[1]; }));
let wlo = Infinity, whi = -Infinity;
M.edges.forEach(function (e) {
  if (e[0] !== e[1]) e[2].forEach(function (w) { wlo = Math.min(wlo, w); whi = Math.max(whi, w); });
});
function wcolor(w) {
  const t = whi > wlo ? (w - wlo) / (whi - wlo) : 0;
  const stops = [[127, 167, 217], [240, 160, 80], [198, 40, 40]];
  const s = t < 0.5 ? 0 : 1, f = t < 0.5 ? t * 2 : (t - 0.5) * 2;
  const c = stops[s].map(function (v, j) { return Math.round(v + f * (stops[s + 1][j] - v)); });
  return "rgb(" + c.join(",") + ")";
}
function geom(u, v) {  // a quadratic curve from u to v (bent when the reverse edge exists)
  const a = px(u), b = px(v);
  const dx = b[0] - a[0], dy = b[1] - a[1], d = Math.hypot(dx, dy) || 1;
  const span = Math.abs(L[v][0] - L[u][0]);
  let bend = twin.has(v + ">" + u) ? 0.18 : (span > 1.5 ? 0.12 : 0);
  const mx = (a[0] + b[0]) / 2 - dy / d * bend * d, my = (a[1] + b[1]) / 2 + dx / d * bend * d;
  // trim both ends to the node ellipses
  function trim(p, q, i) {
    const ex = q[0] - p[0], ey = q[1] - p[1], n = Math.hypot(ex, ey) || 1, r = rim(i, ex, ey);
    return [p[0] + ex / n * (r + 2), p[1] + ey / n * (r + 2)];
  }
  const s = trim(a, [mx, my], u), t = trim(b, [mx, my], v);
  return {d: "M" + s[0] + "," + s[1] + " Q" + mx + "," + my + " " + t[0] + "," + t[1],
          lx: 0.25 * s[0] + 0.5 * mx + 0.25 * t[0], ly: 0.25 * s[1] + 0.5 * my + 0.25 * t[1],
          nx: -dy / d, ny: dx / d};
}
function drawGraph(st, rec) {
  const svg = document.getElementById("graph");
  svg.setAttribute("viewBox", "0 0 " + W + " " + H);
  svg.style.maxWidth = Math.max(W, 420) + "px";  // never scale the text up
  while (svg.firstChild) svg.removeChild(svg.firstChild);
  const defs = sv("defs");
  [["ar-w", "#999"], ["ar-b", BLUE]].forEach(function (m) {
    const mk = sv("marker", {id: m[0], viewBox: "0 0 10 10", refX: "9", refY: "5",
      markerUnits: "userSpaceOnUse", markerWidth: "11", markerHeight: "11", orient: "auto"});
    mk.appendChild(sv("path", {d: "M0,0 L10,5 L0,10 z", fill: m[1]}));
    defs.appendChild(mk);
  });
  svg.appendChild(defs);
  const k = shownGraph === null ? st.k : shownGraph;
  const onState = k === st.k;
  const waits = {};
  M.edges.forEach(function (e) {
    const u = e[0], v = e[1], w = e[2][k];
    if (u === v) { if (u !== M.goal) waits[u] = w; return; }
    const g = geom(u, v);
    svg.appendChild(sv("path", {d: g.d, fill: "none", stroke: wcolor(w),
      "stroke-width": 1.5 + 3 * (whi > wlo ? (w - wlo) / (whi - wlo) : 0),
      "stroke-opacity": rec && onState ? 0.45 : 0.9, "marker-end": "url(#ar-w)"}));
    svg.appendChild(sv("text", {x: g.lx + g.nx * 9, y: g.ly + g.ny * 9 + 4,
      "text-anchor": "middle", "font-size": 12, fill: "#555", class: "wlabel"}, String(w)));
  });
  if (rec && onState) {
    rec.mass.forEach(function (m) {
      const u = m[0], v = m[1], q = m[2];
      if (u === v) {
        if (u === M.goal) return;
        const p = px(u);
        svg.appendChild(sv("text", {x: p[0], y: p[1] + RAD + 14, "text-anchor": "middle",
          "font-size": 12, "font-weight": "bold", fill: BLUE, class: "mass",
          "data-edge": label(u) + "->" + label(v), "data-mass": q}, "wait " + g3(q)));
        return;
      }
      const g = geom(u, v);
      svg.appendChild(sv("path", {d: g.d, fill: "none", stroke: BLUE,
        "stroke-width": 1.5 + 4.5 * Math.min(q / Math.max(R, 1), 1),
        "marker-end": "url(#ar-b)"}));
      svg.appendChild(sv("text", {x: g.lx - g.nx * 12, y: g.ly - g.ny * 12 + 4,
        "text-anchor": "middle", "font-size": 13, "font-weight": "bold", fill: BLUE,
        class: "mass", "data-edge": label(u) + "->" + label(v), "data-mass": q}, g3(q)));
    });
  }
  const count = {};
  st.nodes.forEach(function (v) { count[v] = (count[v] || 0) + 1; });
  for (let i = 0; i < N; i++) {
    const p = px(i);
    const gr = sv("g", {class: "node", "data-node": label(i), style: "cursor:pointer"});
    gr.appendChild(sv("ellipse", {cx: p[0], cy: p[1], rx: RX[i], ry: RAD,
      fill: i === M.goal ? GOLD : (count[i] ? "#cfe0ff" : "#fff"), stroke: "#333",
      "stroke-width": 1.3}));
    gr.appendChild(sv("text", {x: p[0], y: p[1] + 4.5, "text-anchor": "middle",
      "font-size": 13}, label(i)));
    if (waits[i] !== undefined && !(rec && onState))
      gr.appendChild(sv("text", {x: p[0], y: p[1] + RAD + 13, "text-anchor": "middle",
        "font-size": 11, fill: "#777"}, "wait " + waits[i]));
    if (count[i]) {
      gr.appendChild(sv("circle", {cx: p[0] + RX[i] * 0.8, cy: p[1] - RAD * 0.8, r: 8,
        fill: BLUE}));
      gr.appendChild(sv("text", {x: p[0] + RX[i] * 0.8, y: p[1] - RAD * 0.8 + 4,
        "text-anchor": "middle", "font-size": 11, fill: "#fff"}, String(count[i])));
    }
    gr.addEventListener("click", function () { clickNode(i); });
    svg.appendChild(gr);
  }
  svg.appendChild(sv("text", {x: 8, y: 18, "font-size": 13, fill: "#333"},
    "graph " + M.graphs[k] + (onState ? " (current)" : " (the state is on " +
    M.graphs[st.k] + ")")));
}
function drawTabs(st) {
  const box = document.getElementById("graph-tabs");
  box.textContent = "Show weights of: ";
  M.graphs.forEach(function (g, k) {
    const on = (shownGraph === null ? st.k : shownGraph) === k;
    const b = el("button", {class: on ? "on" : "", "data-graph": g}, g + (k === st.k ? " *" : ""));
    b.addEventListener("click", function () { shownGraph = k === st.k ? null : k; render(); });
    box.appendChild(b);
  });
}
(function drawRed() {
  if (TYPED) document.getElementById("redgraph-title").textContent =
    "Red's action graph (every type's moves)";
  const svg = document.getElementById("redgraph");
  const rx = M.graphs.map(function (g) { return Math.max(18, 3.8 * g.length + 8); });
  const big = Math.max.apply(null, rx), r = 50 + big, cx = r + big + 6, cy = r + 24, pts = [];
  for (let k = 0; k < K; k++) {
    const t = -Math.PI / 2 + 2 * Math.PI * k / K;
    pts.push(K === 1 ? [cx, cy] : [cx + r * Math.cos(t), cy + r * Math.sin(t)]);
  }
  svg.setAttribute("viewBox", "0 0 " + 2 * cx + " " + 2 * cy);
  svg.setAttribute("width", String(2 * cx));
  const defs = sv("defs");
  const mk = sv("marker", {id: "ar-r", viewBox: "0 0 10 10", refX: "9", refY: "5",
    markerUnits: "userSpaceOnUse", markerWidth: "9", markerHeight: "9", orient: "auto"});
  mk.appendChild(sv("path", {d: "M0,0 L10,5 L0,10 z", fill: RED}));
  defs.appendChild(mk);
  svg.appendChild(defs);
  M.red_moves.forEach(function (row, k) {
    row.forEach(function (k2) {
      if (k2 === k) return;
      const a = pts[k], b = pts[k2], dx = b[0] - a[0], dy = b[1] - a[1], d = Math.hypot(dx, dy);
      const nx = -dy / d * 5, ny = dx / d * 5;
      const s0 = (ellipseRim(rx[k], dx, dy) + 3) / d, s1 = (ellipseRim(rx[k2], dx, dy) + 3) / d;
      svg.appendChild(sv("line", {x1: a[0] + dx * s0 + nx, y1: a[1] + dy * s0 + ny,
        x2: b[0] - dx * s1 + nx, y2: b[1] - dy * s1 + ny, stroke: RED, "stroke-width": 1.4,
        "marker-end": "url(#ar-r)"}));
    });
  });
  pts.forEach(function (p, k) {
    svg.appendChild(sv("ellipse", {cx: p[0], cy: p[1], rx: rx[k], ry: 18, fill: "#fdecea",
      stroke: RED}));
    svg.appendChild(sv("text", {x: p[0], y: p[1] + 4, "text-anchor": "middle",
      "font-size": 12}, M.graphs[k]));
  });
})();
function drawAmmo() {
  const C = D.ammo_curve, svg = document.getElementById("ammo");
  const w = 300, h = 170, l = 48, b = 28, t = 10, rr = 10;
  svg.setAttribute("viewBox", "0 0 " + w + " " + h);
  svg.setAttribute("width", String(w));
  const vals = C.map(function (c) { return (c.lo + c.up) / 2; });
  let lo = Math.min.apply(null, vals), hi = Math.max.apply(null, vals);
  if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
  const X = function (a) { return l + (C.length > 1 ? a / (C.length - 1) : 0.5) * (w - l - rr); };
  const Y = function (v) { return t + (hi - v) / (hi - lo) * (h - t - b); };
  svg.appendChild(sv("line", {x1: l, y1: h - b, x2: w - rr, y2: h - b, stroke: "#999"}));
  svg.appendChild(sv("line", {x1: l, y1: t, x2: l, y2: h - b, stroke: "#999"}));
  [lo, hi].forEach(function (v) {
    svg.appendChild(sv("text", {x: l - 4, y: Y(v) + 4, "text-anchor": "end",
      "font-size": 10}, g3(v)));
  });
  svg.appendChild(sv("polyline", {points: C.map(function (c, a) { return X(a) + "," + Y(vals[a]); }).join(" "),
    fill: "none", stroke: BLUE, "stroke-width": 2}));
  C.forEach(function (c, a) {
    svg.appendChild(sv("circle", {cx: X(a), cy: Y(vals[a]), r: 3.5, fill: BLUE}));
    svg.appendChild(sv("text", {x: X(a), y: h - b + 14, "text-anchor": "middle",
      "font-size": 10}, String(c.ammo)));
  });
  svg.appendChild(sv("text", {x: (l + w) / 2, y: h - 2, "text-anchor": "middle",
    "font-size": 11}, "red's ammo \u03b1 (start positions and graph)"));
  const tb = document.getElementById("ammo-table");
  tb.appendChild(tr(["ammo", "value", "per robot", "certified bracket"], "th"));
  C.forEach(function (c, a) {
    tb.appendChild(tr([String(c.ammo), g10(vals[a]), g10(vals[a] / R),
      "[" + g10(c.lo) + ", " + g10(c.up) + "]"]));
  });
}
function tr(cells, tag) {
  const r = el("tr");
  cells.forEach(function (c) { r.appendChild(el(tag || "td", {}, c)); });
  return r;
}
function drawCompare() {
  const tb = document.getElementById("compare");
  if (!D.comparison.length) { tb.appendChild(tr(["not computed"])); return; }
  tb.appendChild(tr(["blue", "vs red's best response", "per robot", "vs red's equilibrium"], "th"));
  D.comparison.forEach(function (c) {
    const br = c["best-response"];
    tb.appendChild(tr([c.blue, g10(br), br === null ? "n/a" : g10(br / R), g10(c.equilibrium)]));
  });
}

// ------------------------------------------------------------------ state picker
function buildPicker() {
  const box = document.getElementById("picker");
  for (let m = 0; m < R; m++) {
    const s = el("select", {id: "robot-" + m, class: "robot-pick", title: "robot " + (m + 1)});
    M.nodes.forEach(function (n, i) { s.appendChild(el("option", {value: String(i)}, n)); });
    s.addEventListener("change", function () { cur.nodes[m] = Number(s.value); activeRobot = m; stopPlay(); render(); });
    s.addEventListener("focus", function () { activeRobot = m; markActive(); });
    box.appendChild(document.createTextNode(m === 0 ? "robots " : ""));
    box.appendChild(s);
  }
  box.appendChild(document.createTextNode(" graph "));
  const g = el("select", {id: "graph-pick"});
  M.graphs.forEach(function (n, k) { g.appendChild(el("option", {value: String(k)}, n)); });
  g.addEventListener("change", function () { cur.k = Number(g.value); shownGraph = null; stopPlay(); render(); });
  box.appendChild(g);
  box.appendChild(document.createTextNode(" ammo "));
  const a = el("select", {id: "ammo-pick"});
  for (let i = 0; i <= M.ammo; i++) a.appendChild(el("option", {value: String(i)}, String(i)));
  a.addEventListener("change", function () { cur.a = Number(a.value); stopPlay(); render(); });
  box.appendChild(a);
  const b = el("button", {id: "to-start"}, "start state");
  b.addEventListener("click", function () { goTo(D.start); });
  box.appendChild(b);
}
function markActive() {
  for (let m = 0; m < R; m++)
    document.getElementById("robot-" + m).classList.toggle("on", m === activeRobot && R > 1);
}
function clickNode(i) {
  if (TYPED) return;  // the typed page shows the plays' states only
  cur.nodes[activeRobot] = i; stopPlay(); render(); }
function goTo(key) {
  const s = fromKey(key);
  cur = s; shownGraph = null; stopPlay(); render();
}
function syncPicker() {
  for (let m = 0; m < R; m++) document.getElementById("robot-" + m).value = String(cur.nodes[m]);
  document.getElementById("graph-pick").value = String(cur.k);
  document.getElementById("ammo-pick").value = String(cur.a);
  markActive();
}

// ------------------------------------------------------------------ the state's panels
function render() {
  if (TYPED) { renderTyped(); return; }
  syncPicker();
  const key = stateKey(cur);
  const rec = key === null ? undefined : D.states[key];
  const status = document.getElementById("state-status");
  const info = document.getElementById("state-info");
  const blue = document.getElementById("blue-list"), red = document.getElementById("red-list");
  const next = document.getElementById("next-list");
  [info, blue, red, next].forEach(function (e) { e.textContent = ""; });
  const where = "positions " + posText(cur.nodes) + ", graph " + M.graphs[cur.k] + ", ammo " + cur.a;
  status.dataset.key = rec ? key : "";
  if (!rec) {
    status.className = "missing";
    status.textContent = where + ": not embedded (not reachable from the start under the " +
      "equilibrium" + (key === null ? ", or not a joint position of the game" : "") + ").";
  } else {
    status.className = "";
    status.textContent = where + (key === D.start ? " (the start state)" : "");
    const mid = (rec.lo + rec.up) / 2;
    const kv = function (id, text) { info.appendChild(el("p", {class: "kv", id: id}, text)); };
    kv("value", D.converged ? "value:     " + g10(mid) +
       (R > 1 ? "  (" + g10(mid / R) + " per robot)" : "") : "value:     not converged");
    kv("bracket", "certified: [" + rec.lo.toPrecision(12) + ", " + rec.up.toPrecision(12) + "]");
    kv("bounds", "bounds:    J_lower = " + g10(rec.jl) + ", J_upper = " + g10(rec.ju));
    rec.blue.forEach(function (b) {
      const mv = [];
      for (let i = 0; i < b[1].length; i += 2) mv.push(label(b[1][i]) + "->" + label(b[1][i + 1]));
      blue.appendChild(el("li", {"data-prob": b[0], "data-moves": mv.join(", ")},
        b[0].toFixed(6) + "  " + mv.join(", ")));
    });
    rec.red.forEach(function (r) {
      const row = el("div", {class: "bar", "data-graph": M.graphs[r[0]], "data-prob": r[1]});
      row.appendChild(el("span", {class: "n"}, M.graphs[r[0]] + (r[0] === cur.k ? " (stay)" : "")));
      row.appendChild(el("span", {class: "b", style: "width:" + Math.round(160 * r[1]) + "px"}));
      row.appendChild(el("span", {class: "q"}, r[1].toFixed(6)));
      red.appendChild(row);
    });
    const succ = [];
    rec.blue.forEach(function (b) {
      rec.red.forEach(function (r) {
        const a2 = cur.a - (r[0] !== cur.k ? 1 : 0);
        succ.push({q: b[0] * r[1], key: a2 + "," + r[0] + "," + b[2]});
      });
    });
    const agg = new Map();
    succ.forEach(function (s) { agg.set(s.key, (agg.get(s.key) || 0) + s.q); });
    Array.from(agg.entries()).sort(function (x, y) { return y[1] - x[1]; }).forEach(function (e) {
      const s = fromKey(e[0]);
      const li = el("li", {"data-key": e[0]}, e[1].toFixed(4) + "  " + posText(s.nodes) + ", " +
        M.graphs[s.k] + ", ammo " + s.a + (D.states[e[0]] ? "" : " (not embedded)"));
      li.addEventListener("click", function () { goTo(e[0]); });
      next.appendChild(li);
    });
    if (!agg.size) next.appendChild(el("li", {}, "every robot is at the goal"));
  }
  drawTabs(cur);
  drawGraph(cur, rec);
  renderPlay();
}

// ------------------------------------------------------------------ trajectory stepper
function buildStepper() {
  const box = document.getElementById("stepper");
  const s = el("select", {id: "play-pick"});
  D.plays.forEach(function (p, i) {
    s.appendChild(el("option", {value: String(i)}, p.seed === null ? p.name :
      "sampled, " + p.name));
  });
  box.appendChild(s);
  [["first", "\u00ab first"], ["back", "\u2039 back"], ["fwd", "next \u203a"],
   ["last", "last \u00bb"]].forEach(function (b) {
    const e = el("button", {id: "play-" + b[0], title: b[0]}, b[1]);
    e.addEventListener("click", function () { step(b[0]); });
    box.appendChild(e);
  });
  box.appendChild(el("span", {id: "play-where", class: "kv"}));
  s.addEventListener("change", function () { startPlay(Number(s.value)); });
}
function startPlay(i) { play = D.plays[i]; playT = 0; showPlayState(); }
function stopPlay() { play = null; }
function step(what) {
  if (!play) startPlay(Number(document.getElementById("play-pick").value));
  const n = play.graphs.length - 1;
  playT = what === "first" ? 0 : what === "last" ? n :
    Math.max(0, Math.min(n, playT + (what === "fwd" ? 1 : -1)));
  showPlayState();
}
function showPlayState() {
  const p = play, t = playT;
  cur = {nodes: p.positions[t].slice(), k: p.graphs[t], a: p.ammo[t]};
  shownGraph = null;
  render();
}
function renderPlay() {
  const where = document.getElementById("play-where"), tb = document.getElementById("play-table");
  tb.textContent = "";
  if (!play) { where.textContent = " (pick a play and step through it)"; return; }
  const t = playT, n = play.graphs.length - 1;
  where.textContent = " t = " + t + " of " + n + ", cost so far " + g10(play.cost[t]);
  where.dataset.t = String(t);
  tb.appendChild(tr(["t", "positions", "graph", "ammo", "cost"], "th"));
  for (let i = 0; i <= n; i++) {
    const r = tr([String(i), posText(play.positions[i]), M.graphs[play.graphs[i]],
      String(play.ammo[i]), g10(play.cost[i])]);
    if (i === t) r.className = "cur";
    r.style.cursor = "pointer";
    r.addEventListener("click", function () { playT = i; showPlayState(); });
    tb.appendChild(r);
  }
  if (!play.reached_goal) tb.appendChild(tr([play.end === "cycle" ?
    "(the most likely play cycles from here)" : "(stopped before the goal)"]));
}


// ------------------------------------------------------------------ the typed game
function bracketText(b) { return "[" + b[0].toPrecision(12) + ", " + b[1].toPrecision(12) + "]"; }
function movesText(moves) {
  const out = [];
  moves.forEach(function (row, k) {
    row.forEach(function (k2) { if (k2 !== k) out.push(M.graphs[k] + "\u2192" + M.graphs[k2]); });
  });
  return out.length ? out.join(", ") : "none";
}
function drawTyped() {
  const tb = document.getElementById("types-table");
  const own = D.types.some(function (t) { return movesText(t.moves) !== movesText(M.red_moves); });
  const best = D.best_reply;
  const head = ["type", "probability", "ammo", "full-information bracket"];
  if (own) head.push("moves");
  if (best) head.push("red's best reply to blue" + (best.exact ? "" : " (at most)"));
  tb.appendChild(tr(head, "th"));
  D.types.forEach(function (t, i) {
    const cells = [t.name, g10(t.probability), String(t.ammo), bracketText(t.value_interval)];
    if (own) cells.push(movesText(t.moves));
    if (best) cells.push(g10(best.per_type[i]));
    const r = tr(cells);
    r.dataset.type = t.name;
    tb.appendChild(r);
  });
  const box = document.getElementById("typed-values");
  const kv = function (id, text) { box.appendChild(el("p", {class: "kv", id: id}, text)); };
  const b = D.bracket;
  kv("bayes-value", D.converged ? "value at the prior:   " + g10((b[0] + b[1]) / 2) +
     (R > 1 ? "  (" + g10((b[0] + b[1]) / 2 / R) + " per robot)" : "") :
     "value at the prior:   not converged");
  kv("bayes-bracket", "certified bracket:    " + bracketText(b));
  kv("voi", "value of information: " + bracketText(D.value_of_information) +
     "\n    what blue would pay to be told red's type");
  kv("premium", "worst-type premium:   " + bracketText(D.worst_type_premium) +
     "\n    what planning for the most capable red costs beyond the Bayesian plan");
  if (best) kv("best-reply", "red's best reply to blue's strategy, over the prior: " +
     g10(best.expected) + " (" + best.meaning + ")");
}
function buildTypedStepper() {
  const box = document.getElementById("type-stepper");
  const s = el("select", {id: "type-play-pick"});
  D.plays.forEach(function (p, i) {
    s.appendChild(el("option", {value: String(i)}, "red " + p.name));
  });
  s.addEventListener("change", function () { typedPlay = Number(s.value); typedT = 0; shownGraph = null; render(); });
  box.appendChild(s);
  [["first", "\u00ab first"], ["back", "\u2039 back"], ["fwd", "next \u203a"],
   ["last", "last \u00bb"]].forEach(function (b) {
    const e = el("button", {id: "type-play-" + b[0], title: b[0]}, b[1]);
    e.addEventListener("click", function () {
      const n = D.plays[typedPlay].graphs.length - 1;
      typedT = b[0] === "first" ? 0 : b[0] === "last" ? n :
        Math.max(0, Math.min(n, typedT + (b[0] === "fwd" ? 1 : -1)));
      shownGraph = null;
      render();
    });
    box.appendChild(e);
  });
  box.appendChild(el("p", {id: "type-play-where", class: "kv"}));
}
function renderTyped() {
  const p = D.plays[typedPlay], t = typedT, n = p.graphs.length - 1;
  document.getElementById("type-play-pick").value = String(typedPlay);
  cur = {nodes: p.positions[t].slice(), k: p.graphs[t], a: 0};
  const where = document.getElementById("type-play-where");
  where.textContent = "t = " + t + " of " + n + ": positions " + posText(cur.nodes) +
    ", graph " + M.graphs[cur.k] + ", switches " + p.switches[t] + ", cost so far " +
    g10(p.cost[t]) + (t === n ? (p.reached_goal ? " (goal)" : " (stopped before the goal)") : "");
  where.dataset.t = String(t);
  const bars = document.getElementById("belief-bars");
  bars.textContent = "";
  D.types.forEach(function (ty, i) {
    const q = p.beliefs[t][i];
    const row = el("div", {class: "bar", "data-type": ty.name, "data-prob": q});
    row.appendChild(el("span", {class: "n type"}, ty.name +
      (ty.name === p.red_type ? " (true)" : "")));
    row.appendChild(el("span", {class: "b belief", style: "width:" + Math.round(160 * q) + "px"}));
    row.appendChild(el("span", {class: "q"}, q.toFixed(6)));
    bars.appendChild(row);
  });
  const tb = document.getElementById("type-play-table");
  tb.textContent = "";
  tb.appendChild(tr(["t", "positions", "graph", "switches"].concat(
    D.types.map(function (ty) { return "b(" + ty.name + ")"; }), ["cost"]), "th"));
  for (let i = 0; i <= n; i++) {
    const r = tr([String(i), posText(p.positions[i]), M.graphs[p.graphs[i]],
      String(p.switches[i])].concat(p.beliefs[i].map(function (q) { return q.toFixed(4); }),
      [g10(p.cost[i])]));
    if (i === t) r.className = "cur";
    r.style.cursor = "pointer";
    r.addEventListener("click", function () { typedT = i; shownGraph = null; render(); });
    tb.appendChild(r);
  }
  drawTabs(cur);
  drawGraph(cur, null);
}
// a link can open a step of a play: game.html#play=1&t=3
function openTypedHash() {
  const h = new URLSearchParams(location.hash.slice(1));
  typedPlay = h.has("play") && D.plays[Number(h.get("play"))] ? Number(h.get("play")) : 0;
  typedT = Math.max(0, Math.min(D.plays[typedPlay].graphs.length - 1, Number(h.get("t")) || 0));
  shownGraph = null;
  render();
}

// a link can open a state or a step of a play: game.html#state=5,0,0 or #play=1&t=3
function openHash() {
  const h = new URLSearchParams(location.hash.slice(1));
  if (h.has("play") && D.plays[Number(h.get("play"))]) {
    document.getElementById("play-pick").value = h.get("play");
    startPlay(Number(h.get("play")));
    playT = Math.max(0, Math.min(play.graphs.length - 1, Number(h.get("t")) || 0));
    showPlayState();
  } else if (h.has("state") && D.states[h.get("state")]) {
    goTo(h.get("state"));
  } else {
    goTo(D.start);
  }
}
if (TYPED) {
  drawTyped();
  buildTypedStepper();
  openTypedHash();
  window.addEventListener("hashchange", openTypedHash);
} else {
  drawAmmo();
  drawCompare();
  buildPicker();
  buildStepper();
  openHash();
  window.addEventListener("hashchange", openHash);
}
document.body.dataset.ready = "1";
})();
