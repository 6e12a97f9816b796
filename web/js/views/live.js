// The live view during a trial: the tool path in the task plane, the six
// error components (cm, degrees) as they arrive, a running e_norm estimate.

import { drawPaths, inPlane } from "../draw.js";
import { $, fmt } from "../ui.js";

// The plane to draw live paths in: the preview's, else the coordinate plane
// the streamed reference spreads over most.
function livePlane(pts, pending) {
  if (pending && pending.plane) return pending.plane;
  const refs = pts.map((p) => p.ref);
  const sd = [0, 1, 2].map((k) => { const m = refs.reduce((a, r) => a + r[k], 0) / refs.length; return refs.reduce((a, r) => a + (r[k] - m) ** 2, 0); });
  const [a, b] = [0, 1, 2].sort((i, j) => sd[j] - sd[i]);
  const e = (k) => [0, 1, 2].map((i) => (i === k ? 1 : 0));
  const names = ["+x", "+y", "+z"];
  return { origin: refs[0] || [0, 0, 0], u: e(a), v: e(b), normal: [0, 0, 0], u_name: names[a], v_name: names[b] };
}

// `pts`: [{t, tool, ref, err}] in arrival order; `pending`: the preview, if any.
export function drawLive(pts, pending) {
  if (!pts.length) return;
  const plane = livePlane(pts, pending);
  const series = [
    { label: "reference", points: inPlane(pts.map((p) => p.ref), plane), color: "#111", width: 2 },
    { label: "measured (live)", points: inPlane(pts.filter((p) => p.tool).map((p) => p.tool), plane), color: "#d55e00", dash: [5, 3] },
  ];
  drawPaths($("live-canvas"), series, 0, 1, [`along ${plane.u_name} (cm)`, `along ${plane.v_name} (cm)`]);
  const c = $("live-errors"), ctx = c.getContext("2d");
  ctx.clearRect(0, 0, c.width, c.height);
  const labels = ["x (cm)", "y (cm)", "z (cm)", "θx (°)", "θy (°)", "θz (°)"];
  const scale = [100, 100, 100, 180 / Math.PI, 180 / Math.PI, 180 / Math.PI];
  const t1 = Math.max(...pts.map((p) => p.t), 1e-3);
  const h = c.height / 6;
  ctx.font = "11px system-ui";
  for (let k = 0; k < 6; k++) {
    const vals = pts.filter((p) => p.err).map((p) => [p.t, p.err[k] * scale[k]]);
    const lim = Math.max(1e-3, ...vals.map((v) => Math.abs(v[1])));
    const y0 = k * h + h / 2;
    ctx.strokeStyle = "#e3e5ea"; ctx.beginPath(); ctx.moveTo(60, y0); ctx.lineTo(c.width - 4, y0); ctx.stroke();
    ctx.strokeStyle = k < 3 ? "#0072b2" : "#009e73"; ctx.beginPath();
    vals.forEach(([t, v], i) => { const X = 60 + (t / t1) * (c.width - 66), Y = y0 - (v / lim) * (h / 2 - 3); i ? ctx.lineTo(X, Y) : ctx.moveTo(X, Y); });
    ctx.stroke();
    ctx.fillStyle = "#333"; ctx.fillText(`${labels[k]} ±${lim.toPrecision(2)}`, 2, y0 + 4);
  }
  // The running e_norm (eq. 5) over the samples seen so far.
  const errs = pts.filter((p) => p.err).map((p) => p.err);
  if (errs.length) $("live-enorm").textContent = `· running e_norm ≈ ${fmt(errs.reduce((a, e) => a + e.reduce((b, v) => b + v * v, 0), 0) / errs.length)} (live estimate)`;
}
