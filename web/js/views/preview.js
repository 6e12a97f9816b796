// The approval preview: the predicted tool path over the reference in the
// task's own plane and in x–z, the IK's outcome, and per joint the limit
// margins, peak speed and change from the last command.

import { drawPaths, inPlane } from "../draw.js";
import { $, row } from "../ui.js";

// `p`: the body of GET /api/sessions/{id}/pending.
export function renderPreview(p) {
  $("preview").hidden = false;
  $("p-trial").textContent = p.trial;
  const series = [
    { label: "reference", points: p.reference_path, color: "#111", width: 2 },
    { label: "predicted (the session's model)", points: p.predicted_path, color: "#0072b2", dash: [6, 4] },
  ];
  // The task's own plane first: the writing task's figure eight lies in y–z.
  if (p.plane) {
    const planar = series.map((s) => ({ ...s, points: inPlane(s.points, p.plane) }));
    drawPaths($("p-xy"), planar, 0, 1, [`along ${p.plane.u_name} (cm)`, `along ${p.plane.v_name} (cm)`]);
    $("p-xy").setAttribute("aria-label", "predicted path in the task plane");
  } else drawPaths($("p-xy"), series, 0, 1);
  drawPaths($("p-xz"), series, 0, 2);
  const ik = $("p-ik");
  const jumps = p.ik_jumps || [];
  let ikText = p.ik_failures.length ? `IK failed at ${p.ik_failures.length} samples (first: sample ${p.ik_failures[0].sample}, ${p.ik_failures[0].status})` : `IK solved every sample in ${(p.ik_seconds * 1000).toFixed(1)} ms`;
  if (jumps.length) ikText += `; ${jumps.length} samples move a joint faster than its limit (first: sample ${jumps[0].sample}, ${jumps[0].joint} at ${jumps[0].rate.toFixed(2)} of ${jumps[0].limit.toFixed(2)})`;
  ik.textContent = ikText;
  ik.className = p.ik_failures.length || jumps.length ? "fail" : "muted";
  const tb = $("p-joints").querySelector("tbody");
  tb.replaceChildren();
  p.joint_names.forEach((n, k) => {
    const lo = p.limit_margin_lower[k], hi = p.limit_margin_upper[k];
    const ch = p.change_from_previous ? p.change_from_previous[k] : null;
    // The server says which joints come near a limit (one definition, shared with the 3D view).
    const cls = (v) => (p.near_limit[k] && v === Math.min(lo, hi) ? "fail" : "");
    tb.appendChild(row([n, { text: lo.toFixed(3), cls: cls(lo) }, { text: hi.toFixed(3), cls: cls(hi) }, p.peak_speed[k].toFixed(3), ch == null ? "–" : ch.toFixed(4)]));
  });
}

