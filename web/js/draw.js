// Canvas drawing shared by the preview and the live view: paths in the
// task's plane, equal aspect.

// Points [x, y, z] (m) in the plane's coordinates (cm): along u, along v, off the plane.
export function inPlane(points, plane) {
  const d = (p, a) => (p[0] - plane.origin[0]) * a[0] + (p[1] - plane.origin[1]) * a[1] + (p[2] - plane.origin[2]) * a[2];
  return points.map((p) => [100 * d(p, plane.u), 100 * d(p, plane.v), 100 * d(p, plane.normal)]);
}

export function drawPaths(canvas, series, a, b, names) {
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const pts = series.flatMap((s) => s.points);
  if (!pts.length) return;
  let [x0, x1, y0, y1] = [Infinity, -Infinity, Infinity, -Infinity];
  for (const p of pts) { x0 = Math.min(x0, p[a]); x1 = Math.max(x1, p[a]); y0 = Math.min(y0, p[b]); y1 = Math.max(y1, p[b]); }
  const pad = 24, span = Math.max(x1 - x0, y1 - y0, 1e-3);
  const k = Math.min((canvas.width - 2 * pad) / span, (canvas.height - 2 * pad) / span);
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  const X = (v) => canvas.width / 2 + (v - cx) * k, Y = (v) => canvas.height / 2 - (v - cy) * k;
  for (const s of series) {
    ctx.strokeStyle = s.color; ctx.lineWidth = s.width || 1.5; ctx.setLineDash(s.dash || []);
    ctx.beginPath();
    s.points.forEach((p, i) => (i ? ctx.lineTo(X(p[a]), Y(p[b])) : ctx.moveTo(X(p[a]), Y(p[b]))));
    ctx.stroke();
  }
  ctx.setLineDash([]);
  ctx.fillStyle = "#333"; ctx.font = "12px system-ui";
  const [na, nb] = names || [["x", "y", "z"][a], ["x", "y", "z"][b]];
  ctx.textAlign = "right"; ctx.fillText(na + " →", canvas.width - 6, canvas.height - 6);
  ctx.textAlign = "left"; ctx.fillText(nb + " ↑", 6, 14);
  series.forEach((s, i) => { ctx.fillStyle = s.color; ctx.fillText(s.label, 10, 30 + 14 * i); });
}

