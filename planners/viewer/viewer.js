// trajdyn's plan viewer: a scene graph of the embedded frames and a Canvas 2D renderer.
//
// Every pose comes from the page's data (trajdyn.fkine in Python); this script
// picks the frame for a time, interpolates between two neighbouring frames
// (positions linearly, rotations by the normalised linear blend) and draws.
// Poses are 3x4 row-major [R | p]. The projection is orthographic, as CAD
// viewers use: under it a capsule's outline is exactly a line of its diameter
// with round caps and a sphere's a circle, so the links are drawn exactly.
(function () {
  "use strict";

  const D = JSON.parse(document.getElementById("trajdyn-data").textContent);

  function bytes(s) {
    const b = atob(s);
    const u = new Uint8Array(b.length);
    for (let i = 0; i < b.length; i++) u[i] = b.charCodeAt(i);
    return u.buffer;
  }
  const f64 = (s) => new Float64Array(bytes(s));
  const f32 = (s) => new Float32Array(bytes(s));
  const u32 = (s) => new Uint32Array(bytes(s));

  const n = D.n;
  const N = D.frames;
  const times = f64(D.times);
  const POSES = f64(D.poses); // (N, n, 12)
  const TOOL = f64(D.tool); // (N, 12)
  const Q = f64(D.q); // (N, n)
  const UTIL = {};
  for (const k of Object.keys(D.utilisation)) UTIL[k] = f32(D.utilisation[k]);

  // ------------------------------------------------------------ small linear algebra
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const norm = (a) => Math.hypot(a[0], a[1], a[2]);
  const unit = (a) => { const l = norm(a) || 1; return [a[0] / l, a[1] / l, a[2] / l]; };
  // x' = R x + p for a 3x4 pose M
  const apply = (M, x) => [
    M[0] * x[0] + M[1] * x[1] + M[2] * x[2] + M[3],
    M[4] * x[0] + M[5] * x[1] + M[6] * x[2] + M[7],
    M[8] * x[0] + M[9] * x[1] + M[10] * x[2] + M[11],
  ];
  const rotate = (M, x) => [
    M[0] * x[0] + M[1] * x[1] + M[2] * x[2],
    M[4] * x[0] + M[5] * x[1] + M[6] * x[2],
    M[8] * x[0] + M[9] * x[1] + M[10] * x[2],
  ];
  // the pose A B of two 3x4 poses
  const compose = (A, Bm) => {
    const out = new Float64Array(12);
    for (let r = 0; r < 3; r++) {
      for (let c = 0; c < 4; c++) {
        out[4 * r + c] = A[4 * r] * Bm[c] + A[4 * r + 1] * Bm[4 + c] + A[4 * r + 2] * Bm[8 + c] + (c === 3 ? A[4 * r + 3] : 0);
      }
    }
    return out;
  };
  const from16 = (m) => Float64Array.from([m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8], m[9], m[10], m[11]]);

  // blend of two 3x4 poses with weight w of b; exact copies at w = 0 and w = 1
  function blend(out, src, ia, ib, w) {
    if (w === 0) { for (let k = 0; k < 12; k++) out[k] = src[ia + k]; return out; }
    if (w === 1) { for (let k = 0; k < 12; k++) out[k] = src[ib + k]; return out; }
    for (let k = 0; k < 12; k++) out[k] = (1 - w) * src[ia + k] + w * src[ib + k];
    // re-orthonormalise the rotation (columns x, y; z = x cross y)
    let x = unit([out[0], out[4], out[8]]);
    let y = [out[1], out[5], out[9]];
    y = unit(sub(y, scale(x, dot(x, y))));
    const z = cross(x, y);
    out[0] = x[0]; out[4] = x[1]; out[8] = x[2];
    out[1] = y[0]; out[5] = y[1]; out[9] = y[2];
    out[2] = z[0]; out[6] = z[1]; out[10] = z[2];
    return out;
  }

  // ------------------------------------------------------------ the scene graph
  // node: {name, kind, matrix (3x4 world pose), geometry: [{type, ...} in the node frame]}
  const scene = { nodes: [], time: 0, frame: 0, weight: 0 };
  function visual(v) {
    if (v.type !== "mesh") return Object.assign({}, v);
    return { type: "mesh", vertices: f32(v.vertices), faces: u32(v.faces), color: v.color, doubleSided: true };
  }
  function bodyGeometry(b) {
    const g = b.segments.map((s) => ({ type: "capsule", p0: s[0], p1: s[1], r: b.radius }));
    if (b.joint) g.push({ type: "sphere", c: b.joint, r: 1.25 * b.radius, joint: true });
    if (b.visuals) for (const v of b.visuals) g.push(visual(v));
    return g;
  }
  const links = D.bodies.map((b, j) => ({ name: b.name, kind: "link", index: j, matrix: new Float64Array(12), geometry: bodyGeometry(b) }));
  const I34 = Float64Array.from([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0]);
  const baseNode = { name: "base", kind: "base", matrix: I34, geometry: bodyGeometry(D.base) };
  if (D.base.pedestal) {
    baseNode.geometry.push({ type: "cylinder", c: D.base.pedestal.centre, axis: D.base.pedestal.axis,
      r: D.base.pedestal.radius, h: D.base.pedestal.height, color: [90, 96, 106], alpha: 1 });
  }
  const toolNode = { name: "tool", kind: "tool", matrix: new Float64Array(12),
    geometry: [{ type: "axes", len: 2.5 * D.bodies[0].radius }] };
  const obstacleNodes = D.obstacles.map((o) => {
    const d = o.dimensions;
    let g;
    if (o.kind === "box") g = { type: "box", size: d };
    else if (o.kind === "sphere") g = { type: "sphere", c: [0, 0, 0], r: d[0] };
    else if (o.kind === "capsule") g = { type: "capsule", p0: [0, 0, -d[0] / 2], p1: [0, 0, d[0] / 2], r: d[1] };
    else if (o.kind === "cylinder") g = { type: "cylinder", c: [0, 0, 0], axis: [0, 0, 1], r: d[1], h: d[0] };
    else g = { type: "mesh", vertices: f32(o.vertices), faces: u32(o.faces) };
    g.color = [104, 142, 196]; g.alpha = 0.55;
    return { name: o.name, kind: "obstacle", shape: o.kind, matrix: from16(o.pose), geometry: [g] };
  });
  scene.nodes = [baseNode, ...links, toolNode, ...obstacleNodes];
  const toolPath = [];
  for (let i = 0; i < N; i++) toolPath.push([TOOL[12 * i + 3], TOOL[12 * i + 7], TOOL[12 * i + 11]]);
  const commanded = D.commanded.map(from16);

  function frameAt(t) {
    if (!(t > 0)) return [0, 0];
    if (t >= times[N - 1]) return [N - 2, 1];
    let lo = 0, hi = N - 1; // times[lo] <= t < times[hi]
    while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (times[mid] <= t) lo = mid; else hi = mid; }
    return [lo, (t - times[lo]) / (times[hi] - times[lo])];
  }

  function setSceneTime(t) {
    t = Math.min(Math.max(+t || 0, 0), times[N - 1]);
    const [i, w] = frameAt(t);
    for (const L of links) blend(L.matrix, POSES, 12 * (i * n + L.index), 12 * ((i + 1) * n + L.index), w);
    blend(toolNode.matrix, TOOL, 12 * i, 12 * (i + 1), w);
    scene.time = t; scene.frame = w < 0.5 ? i : i + 1; scene.weight = w;
    return t;
  }

  // ------------------------------------------------------------ camera and renderer
  const canvas = document.getElementById("scene3d");
  const ctx = canvas.getContext("2d");
  const cam = { az: -0.9, el: 0.45, s: 100, target: [0, 0, 0], w: 1, h: 1 };
  const BG = "#f4f5f7";
  const ARM = [224, 123, 57];

  function basis() {
    const ce = Math.cos(cam.el), se = Math.sin(cam.el);
    const e = [ce * Math.cos(cam.az), ce * Math.sin(cam.az), se]; // toward the viewer
    const r = [-Math.sin(cam.az), Math.cos(cam.az), 0];
    const u = cross(e, r);
    return { e, r, u };
  }
  let B = basis();
  function project(p) {
    const d = sub(p, cam.target);
    return [cam.w / 2 + cam.s * dot(d, B.r), cam.h / 2 - cam.s * dot(d, B.u), dot(d, B.e)];
  }

  let BOUNDS = null;
  function bounds() {
    if (BOUNDS) return BOUNDS;
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    const grow = (p, r) => { for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p[k] - r); hi[k] = Math.max(hi[k], p[k] + r); } };
    const r = D.bodies[0].radius;
    grow([0, 0, 0], 0);
    if (D.base.pedestal) grow(D.base.pedestal.centre, D.base.pedestal.radius);
    for (const p of D.base.hull) grow(p, r);
    for (let i = 0; i < N; i += Math.max(1, Math.floor(N / 200))) {
      for (let j = 0; j < n; j++) {
        const M = POSES.subarray(12 * (i * n + j), 12 * (i * n + j) + 12);
        grow([M[3], M[7], M[11]], r);
        for (const p of D.bodies[j].hull) grow(apply(M, p), r);
      }
      grow(toolPath[i], 2 * r);
    }
    for (const o of obstacleNodes) {
      const g = o.geometry[0];
      if (g.type === "mesh") {
        const V = g.vertices, step = 3 * Math.max(1, Math.floor(V.length / 3000));
        for (let i = 0; i < V.length; i += step) grow(apply(o.matrix, [V[i], V[i + 1], V[i + 2]]), 0);
      } else {
        grow([o.matrix[3], o.matrix[7], o.matrix[11]], norm(g.size || [0, 0, 0]) / 2 + (g.r || 0) + (g.h || 0) / 2);
      }
    }
    BOUNDS = [lo, hi];
    return BOUNDS;
  }

  function fit() {
    const [lo, hi] = bounds();
    cam.target = scale(add(lo, hi), 0.5);
    const diag = Math.max(norm(sub(hi, lo)), 1e-3);
    cam.s = 1.05 * Math.min(cam.w, cam.h) / diag;
  }

  const shade = (c, k, a) => `rgba(${Math.round(c[0] * k)},${Math.round(c[1] * k)},${Math.round(c[2] * k)},${a})`;
  function lambert(nrm, L) { return 0.45 + 0.55 * Math.max(0, dot(nrm, L)); }

  function render() {
    B = basis();
    const L = unit(add(add(B.e, scale(B.u, 0.6)), scale(B.r, -0.4)));
    const dpr = window.devicePixelRatio || 1;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = BG;
    ctx.fillRect(0, 0, cam.w, cam.h);
    drawGrid();
    const items = []; // [depth, draw()] painted far to near
    for (const node of scene.nodes) for (const g of node.geometry) collect(node, g, L, items);
    for (let i = 0; i + 1 < N; i += 4) {
      const j = Math.min(i + 4, N - 1);
      const pts = toolPath.slice(i, j + 1).map(project);
      items.push([pts[pts.length >> 1][2], () => {
        ctx.strokeStyle = "rgba(30,100,220,0.9)"; ctx.lineWidth = 2; ctx.lineCap = "round";
        ctx.beginPath(); ctx.moveTo(pts[0][0], pts[0][1]);
        for (const p of pts) ctx.lineTo(p[0], p[1]);
        ctx.stroke();
      }]);
    }
    for (const w of D.waypoints) {
      const p = project(w);
      items.push([p[2], () => {
        ctx.fillStyle = "#fff"; ctx.strokeStyle = "rgb(30,100,220)"; ctx.lineWidth = 2;
        ctx.beginPath(); ctx.arc(p[0], p[1], 5, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      }]);
    }
    for (const M of commanded) collect({ matrix: M }, { type: "axes", len: 1.5 * D.bodies[0].radius, thin: true }, L, items);
    items.sort((a, b) => a[0] - b[0]);
    for (const it of items) it[1](it);
    scene.renders += 1;
  }
  scene.renders = 0;

  function drawGrid() {
    const [lo, hi] = bounds();
    const span = Math.max(hi[0] - lo[0], hi[1] - lo[1], 0.2);
    const step = Math.pow(10, Math.floor(Math.log10(span / 2))) * (span / Math.pow(10, Math.floor(Math.log10(span))) > 5 ? 2 : 1);
    const z = Math.min(0, lo[2]);
    const c = 0.8 * span;
    const x0 = Math.floor((cam.target[0] - c) / step) * step, y0 = Math.floor((cam.target[1] - c) / step) * step;
    ctx.lineWidth = 1;
    ctx.strokeStyle = "rgba(150,155,165,0.45)";
    ctx.beginPath();
    for (let x = x0; x <= cam.target[0] + c; x += step) {
      const a = project([x, y0, z]), b = project([x, cam.target[1] + c, z]);
      ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
    }
    for (let y = y0; y <= cam.target[1] + c; y += step) {
      const a = project([x0, y, z]), b = project([cam.target[0] + c, y, z]);
      ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
    }
    ctx.stroke();
    // world axes at the origin: x red, y green, z blue
    const o = project([0, 0, 0]);
    [[1, 0, 0, "#d33"], [0, 1, 0, "#3a3"], [0, 0, 1, "#33d"]].forEach((a) => {
      const p = project(scale([a[0], a[1], a[2]], 0.15 * span));
      ctx.strokeStyle = a[3]; ctx.lineWidth = 1.5;
      ctx.beginPath(); ctx.moveTo(o[0], o[1]); ctx.lineTo(p[0], p[1]); ctx.stroke();
    });
  }

  function faceNormals(V, F) {
    const out = new Float32Array(F.length);
    for (let f = 0; f < F.length; f += 3) {
      const a = 3 * F[f], b = 3 * F[f + 1], c = 3 * F[f + 2];
      const u = [V[b] - V[a], V[b + 1] - V[a + 1], V[b + 2] - V[a + 2]];
      const v = [V[c] - V[a], V[c + 1] - V[a + 1], V[c + 2] - V[a + 2]];
      const nr = cross(u, v), l = norm(nr);
      if (l > 0) { out[f] = nr[0] / l; out[f + 1] = nr[1] / l; out[f + 2] = nr[2] / l; }
    }
    return out;
  }
  const STYLES = new Map();
  function styleCache(color, alpha) {
    const key = `${color}|${alpha}`;
    let s = STYLES.get(key);
    if (!s) {
      s = [];
      for (let k = 0; k < 32; k++) s.push(shade(color, 0.45 + 0.55 * k / 31, alpha));
      STYLES.set(key, s);
    }
    return s;
  }
  function drawTriangle(it) {
    const X = it[2], a = it[3], b = it[4], c = it[5];
    ctx.fillStyle = it[6];
    ctx.beginPath();
    ctx.moveTo(X[a], X[a + 1]); ctx.lineTo(X[b], X[b + 1]); ctx.lineTo(X[c], X[c + 1]);
    ctx.closePath(); ctx.fill();
  }

  function face(pts, normal, color, alpha, L, items, doubleSided) {
    if (dot(normal, B.e) <= 0) { // back face
      if (!doubleSided) return;
      normal = scale(normal, -1);
    }
    const P = pts.map(project);
    let depth = 0;
    for (const p of P) depth += p[2];
    const k = lambert(normal, L);
    items.push([depth / P.length, () => {
      ctx.fillStyle = shade(color, k, alpha);
      ctx.beginPath(); ctx.moveTo(P[0][0], P[0][1]);
      for (let i = 1; i < P.length; i++) ctx.lineTo(P[i][0], P[i][1]);
      ctx.closePath(); ctx.fill();
      if (alpha === 1) { ctx.strokeStyle = ctx.fillStyle; ctx.lineWidth = 0.5; ctx.stroke(); }
    }]);
  }

  function collect(node, g, L, items) {
    const M = g.local ? compose(node.matrix, g.local) : node.matrix;
    const color = g.color || ARM, alpha = g.alpha === undefined ? 1 : g.alpha;
    if (g.type === "capsule") {
      const a = project(apply(M, g.p0)), b = project(apply(M, g.p1));
      const w = 2 * g.r * cam.s;
      // highlight toward the light, across the capsule's screen direction
      const dx = b[0] - a[0], dy = b[1] - a[1], len = Math.hypot(dx, dy) || 1;
      let nx = -dy / len, ny = dx / len;
      const lx = dot(L, B.r), ly = -dot(L, B.u);
      if (nx * lx + ny * ly < 0) { nx = -nx; ny = -ny; }
      items.push([(a[2] + b[2]) / 2, () => {
        ctx.lineCap = "round";
        ctx.strokeStyle = shade(color, 0.72, alpha); ctx.lineWidth = w;
        ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
        ctx.strokeStyle = shade(color, 1.0, alpha); ctx.lineWidth = 0.6 * w;
        const ox = 0.14 * w * nx, oy = 0.14 * w * ny;
        ctx.beginPath(); ctx.moveTo(a[0] + ox, a[1] + oy); ctx.lineTo(b[0] + ox, b[1] + oy); ctx.stroke();
      }]);
    } else if (g.type === "sphere") {
      const c = project(apply(M, g.c));
      const r = g.r * cam.s;
      const col = g.joint ? [70, 74, 82] : color;
      items.push([c[2] + (g.joint ? 1e-6 : 0), () => {
        const gr = ctx.createRadialGradient(c[0] - 0.35 * r, c[1] - 0.35 * r, 0.1 * r, c[0], c[1], r);
        gr.addColorStop(0, shade(col, 1.35, alpha)); gr.addColorStop(1, shade(col, 0.8, alpha));
        ctx.fillStyle = gr; ctx.beginPath(); ctx.arc(c[0], c[1], r, 0, 2 * Math.PI); ctx.fill();
      }]);
    } else if (g.type === "box") {
      const [sx, sy, sz] = g.size.map((v) => v / 2);
      const corner = (i, j, k) => apply(M, [i * sx, j * sy, k * sz]);
      const sides = [
        [[1, 0, 0], [[1, -1, -1], [1, 1, -1], [1, 1, 1], [1, -1, 1]]],
        [[-1, 0, 0], [[-1, -1, -1], [-1, -1, 1], [-1, 1, 1], [-1, 1, -1]]],
        [[0, 1, 0], [[-1, 1, -1], [-1, 1, 1], [1, 1, 1], [1, 1, -1]]],
        [[0, -1, 0], [[-1, -1, -1], [1, -1, -1], [1, -1, 1], [-1, -1, 1]]],
        [[0, 0, 1], [[-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]]],
        [[0, 0, -1], [[-1, -1, -1], [-1, 1, -1], [1, 1, -1], [1, -1, -1]]],
      ];
      for (const [nl, cs] of sides) face(cs.map((c) => corner(...c)), rotate(M, nl), color, alpha, L, items);
    } else if (g.type === "cylinder") {
      const ax = unit(rotate(M, g.axis));
      const c = apply(M, g.c);
      const t1 = unit(cross(ax, Math.abs(ax[0]) < 0.9 ? [1, 0, 0] : [0, 1, 0])), t2 = cross(ax, t1);
      const K = 24, h = g.h / 2;
      const ring = (s) => { const out = []; for (let i = 0; i < K; i++) { const a = 2 * Math.PI * i / K; out.push(add(add(c, scale(ax, s * h)), add(scale(t1, g.r * Math.cos(a)), scale(t2, g.r * Math.sin(a))))); } return out; };
      const top = ring(1), bot = ring(-1);
      for (let i = 0; i < K; i++) {
        const j = (i + 1) % K;
        const mid = 2 * Math.PI * (i + 0.5) / K;
        face([bot[i], bot[j], top[j], top[i]], add(scale(t1, Math.cos(mid)), scale(t2, Math.sin(mid))), color, alpha, L, items);
      }
      face(top, ax, color, alpha, L, items);
      face(bot.slice().reverse(), scale(ax, -1), color, alpha, L, items);
    } else if (g.type === "mesh") {
      // every vertex projected once; a triangle is an array item drawn by drawTriangle
      const V = g.vertices, F = g.faces, nv = V.length / 3;
      if (!g.normals) g.normals = faceNormals(V, F);
      const X = new Float64Array(3 * nv);
      const tx = cam.target, s = cam.s, w2 = cam.w / 2, h2 = cam.h / 2;
      for (let i = 0; i < nv; i++) {
        const x = V[3 * i], y = V[3 * i + 1], z = V[3 * i + 2];
        const wx = M[0] * x + M[1] * y + M[2] * z + M[3] - tx[0];
        const wy = M[4] * x + M[5] * y + M[6] * z + M[7] - tx[1];
        const wz = M[8] * x + M[9] * y + M[10] * z + M[11] - tx[2];
        X[3 * i] = w2 + s * (wx * B.r[0] + wy * B.r[1] + wz * B.r[2]);
        X[3 * i + 1] = h2 - s * (wx * B.u[0] + wy * B.u[1] + wz * B.u[2]);
        X[3 * i + 2] = wx * B.e[0] + wy * B.e[1] + wz * B.e[2];
      }
      const Nm = g.normals, styles = styleCache(color, alpha);
      for (let f = 0, t = 0; f < F.length; f += 3, t += 3) {
        const nx = Nm[t], ny = Nm[t + 1], nz = Nm[t + 2];
        if (nx === 0 && ny === 0 && nz === 0) continue;
        const n = [M[0] * nx + M[1] * ny + M[2] * nz, M[4] * nx + M[5] * ny + M[6] * nz, M[8] * nx + M[9] * ny + M[10] * nz];
        let facing = dot(n, B.e), lit = dot(n, L);
        if (facing <= 0) {
          if (!g.doubleSided) continue;
          lit = -lit;
        }
        const a = 3 * F[f], b = 3 * F[f + 1], c = 3 * F[f + 2];
        const level = Math.round(31 * Math.max(0, lit));
        items.push([(X[a + 2] + X[b + 2] + X[c + 2]) / 3, drawTriangle, X, a, b, c, styles[level]]);
      }
    } else if (g.type === "axes") {
      const o = project([M[3], M[7], M[11]]);
      [[0, "#d33"], [1, "#3a3"], [2, "#33d"]].forEach(([k, col]) => {
        const p = project([M[3] + g.len * M[k], M[7] + g.len * M[4 + k], M[11] + g.len * M[8 + k]]);
        items.push([(o[2] + p[2]) / 2 + 1e-6, () => {
          ctx.strokeStyle = col; ctx.lineWidth = g.thin ? 1.5 : 2.5; ctx.lineCap = "round";
          ctx.beginPath(); ctx.moveTo(o[0], o[1]); ctx.lineTo(p[0], p[1]); ctx.stroke();
        }]);
      });
    }
  }

  // ------------------------------------------------------------ the chart
  const chart = document.getElementById("chart");
  const cctx = chart.getContext("2d");
  const JOINT_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
  const kinds = ["velocity", "torque"].filter((k) => UTIL[k]);
  const plot = { left: 44, right: 0, panels: [], w: 1, h: 1 };
  const CURSOR = "rgb(20,20,20)";
  let chartImage = null;

  function layoutChart() {
    plot.right = plot.w - 10;
    plot.panels = [];
    const top0 = 8, gap = 30, bottom = plot.h - 24;
    const k = Math.max(kinds.length, 1);
    const ph = (bottom - top0 - gap * (k - 1)) / k;
    kinds.forEach((kind, i) => {
      const u = UTIL[kind];
      let peak = 0;
      for (let m = 0; m < u.length; m++) if (u[m] > peak) peak = u[m];
      const top = top0 + i * (ph + gap);
      plot.panels.push({ kind, top, bottom: top + ph, ymax: Math.max(1.1, 1.05 * peak), peak });
    });
  }
  const tx = (t) => plot.left + (plot.right - plot.left) * t / D.duration;

  function drawChartBase() {
    const dpr = window.devicePixelRatio || 1;
    cctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    cctx.fillStyle = "#fff"; cctx.fillRect(0, 0, plot.w, plot.h);
    cctx.font = "11px system-ui, sans-serif";
    if (!kinds.length) {
      cctx.fillStyle = "#777"; cctx.fillText("no velocity or torque limits to compare with", 10, 20);
    }
    for (const P of plot.panels) {
      const ty = (v) => P.bottom - (P.bottom - P.top) * v / P.ymax;
      cctx.strokeStyle = "#ccc"; cctx.lineWidth = 1;
      cctx.strokeRect(plot.left, P.top, plot.right - plot.left, P.bottom - P.top);
      cctx.fillStyle = "#555"; cctx.textAlign = "right";
      for (let v = 0; v <= P.ymax + 1e-9; v += P.ymax > 2.2 ? 1 : 0.5) {
        cctx.fillText(`${Math.round(100 * v)}%`, plot.left - 4, ty(v) + 4);
      }
      cctx.textAlign = "left";
      cctx.fillStyle = "#222";
      const label = P.kind === "velocity" ? "|velocity| / limit" : "|torque| / limit";
      cctx.fillText(`${label}   peak ${(100 * P.peak).toFixed(1)}%`, plot.left + 4, P.top + 12);
      cctx.strokeStyle = "rgba(214,39,40,0.9)"; cctx.setLineDash([5, 4]); cctx.lineWidth = 1.2;
      cctx.beginPath(); cctx.moveTo(plot.left, ty(1)); cctx.lineTo(plot.right, ty(1)); cctx.stroke();
      cctx.setLineDash([]);
      const u = UTIL[P.kind];
      const stride = Math.max(1, Math.floor(N / (2 * (plot.right - plot.left))));
      for (let j = 0; j < n; j++) {
        if (Number.isNaN(u[j])) continue; // no limit on this joint
        cctx.strokeStyle = JOINT_COLORS[j % JOINT_COLORS.length]; cctx.lineWidth = 1.3;
        cctx.beginPath();
        for (let i = 0; i < N; i += stride) {
          const x = tx(times[i]), y = ty(u[i * n + j]);
          if (i === 0) cctx.moveTo(x, y); else cctx.lineTo(x, y);
        }
        cctx.stroke();
      }
    }
    cctx.fillStyle = "#555"; cctx.textAlign = "center";
    cctx.fillText("0", plot.left, plot.h - 8);
    cctx.fillText(`${D.duration.toFixed(2)} s`, plot.right - 16, plot.h - 8);
    chartImage = cctx.getImageData(0, 0, chart.width, chart.height);
  }

  function drawCursor() {
    if (chartImage) cctx.putImageData(chartImage, 0, 0);
    const x = Math.round(tx(scene.time)) + 0.5;
    scene.cursorX = x;
    cctx.strokeStyle = CURSOR; cctx.lineWidth = 1;
    cctx.beginPath();
    for (const P of plot.panels) { cctx.moveTo(x, P.top); cctx.lineTo(x, P.bottom); }
    cctx.stroke();
  }

  if (D.missing.length) {
    const m = document.getElementById("missing");
    m.textContent = `drawn as capsules (meshes not found): ${D.missing.length}`;
    m.title = D.missing.join("\n");
  }
  const legend = document.getElementById("legend");
  legend.innerHTML = D.joint_names.map((nm, j) => `<span><i style="background:${JOINT_COLORS[j % JOINT_COLORS.length]}"></i>${nm.replace(/[<>&]/g, "")}</span>`).join("")
    + '<span><i style="background:rgba(214,39,40,0.9)"></i>limit (100%)</span>';

  // ------------------------------------------------------------ controls
  const slider = document.getElementById("slider");
  const playBtn = document.getElementById("play");
  const speedSel = document.getElementById("speed");
  const loopBox = document.getElementById("loop");
  const clock = document.getElementById("clock");
  slider.max = String(N - 1);
  let playing = false, last = null;

  function show(t) {
    setSceneTime(t);
    slider.value = String(scene.frame);
    clock.textContent = `t = ${scene.time.toFixed(3)} / ${D.duration.toFixed(3)} s`;
    render();
    drawCursor();
    return scene.time;
  }
  function showFrame(k) {
    k = Math.min(Math.max(Math.round(+k || 0), 0), N - 1);
    return show(times[k]);
  }
  slider.addEventListener("input", () => { pause(); showFrame(slider.value); });
  function tick(now) {
    if (!playing) return;
    if (last !== null) {
      let t = scene.time + (now - last) / 1000 * parseFloat(speedSel.value);
      if (t >= D.duration) {
        if (loopBox.checked) t = t % D.duration; else { t = D.duration; pause(); }
      }
      show(t);
    }
    last = now;
    if (playing) requestAnimationFrame(tick);
  }
  function play() {
    if (playing) return;
    if (scene.time >= D.duration) show(0);
    playing = true; last = null; playBtn.textContent = "Pause";
    requestAnimationFrame(tick);
  }
  function pause() { playing = false; playBtn.textContent = "Play"; }
  playBtn.addEventListener("click", () => (playing ? pause() : play()));
  document.addEventListener("keydown", (ev) => {
    if (ev.code === "Space" && !["SELECT", "BUTTON", "INPUT"].includes(ev.target.tagName)) { ev.preventDefault(); playing ? pause() : play(); }
  });

  let drag = null;
  canvas.addEventListener("pointerdown", (ev) => { drag = { x: ev.clientX, y: ev.clientY, pan: ev.shiftKey || ev.button === 2 }; canvas.setPointerCapture(ev.pointerId); });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("contextmenu", (ev) => ev.preventDefault());
  canvas.addEventListener("pointermove", (ev) => {
    if (!drag) return;
    const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
    drag.x = ev.clientX; drag.y = ev.clientY;
    if (drag.pan) {
      cam.target = add(cam.target, add(scale(B.r, -dx / cam.s), scale(B.u, dy / cam.s)));
    } else {
      cam.az -= 0.01 * dx;
      cam.el = Math.min(Math.max(cam.el + 0.01 * dy, -1.55), 1.55);
    }
    render();
  });
  canvas.addEventListener("wheel", (ev) => { ev.preventDefault(); cam.s *= Math.exp(-0.001 * ev.deltaY); render(); }, { passive: false });
  canvas.addEventListener("dblclick", () => { fit(); render(); });

  function resize() {
    const dpr = window.devicePixelRatio || 1;
    const r = canvas.getBoundingClientRect();
    cam.w = Math.max(1, r.width); cam.h = Math.max(1, r.height);
    canvas.width = Math.round(cam.w * dpr); canvas.height = Math.round(cam.h * dpr);
    const rc = chart.getBoundingClientRect();
    plot.w = Math.max(1, rc.width); plot.h = Math.max(1, rc.height);
    chart.width = Math.round(plot.w * dpr); chart.height = Math.round(plot.h * dpr);
    layoutChart();
    drawChartBase();
  }
  let fitted = false;
  window.addEventListener("resize", () => { resize(); if (!fitted) fit(); show(scene.time); });

  resize();
  fit(); fitted = true;
  show(0);

  // ------------------------------------------------------------ the page's API (tests, scripts)
  const pos = (M) => [M[3], M[7], M[11]];
  window.trajdyn = {
    ready: true,
    /** When the page became interactive: ms since navigation began (performance.now()). */
    readyMs: performance.now(),
    duration: D.duration,
    frames: N,
    scene,
    /** Show time t (s, clamped to [0, duration]); returns the time shown. */
    setTime: (t) => { pause(); return show(t); },
    /** Show frame k (the slider's positions); returns its time. */
    setFrame: (k) => { pause(); return showFrame(k); },
    time: () => scene.time,
    frameTimes: () => Array.from(times),
    /** The tool point (m, world) as the scene graph holds it now. */
    toolPosition: () => pos(toolNode.matrix),
    toolPose: () => Array.from(toolNode.matrix),
    /** The scene graph's bodies: the links (kind "link"), the base, the tool, obstacles. */
    bodies: () => scene.nodes.map((b) => ({ name: b.name, kind: b.kind, shape: b.shape, position: pos(b.matrix), matrix: Array.from(b.matrix) })),
    /** The chart cursor's x (CSS px in the chart canvas) and the time axis ends. */
    cursorX: () => scene.cursorX,
    chartAxis: () => ({ left: plot.left, right: plot.right, top: plot.panels.length ? plot.panels[0].top : 0, bottom: plot.panels.length ? plot.panels[plot.panels.length - 1].bottom : 0 }),
    /** A world point's position in the 3-D canvas (CSS px) and its depth toward the viewer. */
    project: (p) => project(p),
    play, pause,
    playing: () => playing,
    setSpeed: (s) => { speedSel.value = String(s); },
    renders: () => scene.renders,
  };
})();
