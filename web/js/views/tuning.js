// Mocap registration, calibrated models and the offline tuning sweep: the
// left column's tools.

import { api, download } from "../api.js";
import { $, act, fmt, row } from "../ui.js";

// The sweep shown last (its recommendation starts a session).
let sweep = null;
// What this view asks of the page: whether the caller is an operator.
const ctx = { isOperator: () => false };
export function setContext(c) { Object.assign(ctx, c); }

// Mocap registration: held poses and, once they determine it, the settings to paste.
export function showRegistration(v) {
  const sol = v.solution;
  $("reg-status").textContent = sol
    ? `${v.poses} poses: residual ${(sol.rms_position_m * 1000).toFixed(2)} mm, ${sol.rms_rotation_deg.toFixed(2)}° rms (worst ${(sol.max_position_m * 1000).toFixed(2)} mm, ${sol.max_rotation_deg.toFixed(2)}°); conditioning ${sol.condition.toExponential(1)}`
    : `${v.poses} poses. ${v.unsolved || ""}`;
  $("reg-toml").hidden = !sol;
  $("reg-toml").textContent = sol ? sol.toml : "";
}

// Calibrated models: the table, the active one, each report.
export async function loadModels() {
  const v = await api("GET", "/api/models");
  const tb = $("models").querySelector("tbody");
  tb.replaceChildren();
  const sel = $("model-active");
  sel.replaceChildren(new Option("the robot config's model", ""));
  for (const m of v.models) {
    const held = m.held_out_after_m == null ? "–" : `${(m.held_out_before_m * 1000).toFixed(1)} → ${(m.held_out_after_m * 1000).toFixed(1)}`;
    const tr = row([`#${m.id}${v.active === m.id ? " (active)" : ""}`, m.trials, held, `${m.identified}/${m.parameters}`, ""]);
    const b = document.createElement("button");
    b.textContent = "Report";
    b.onclick = () => act(() => download(`/api/models/${m.id}/report.html`, `model-${m.id}-calibration.html`));
    tr.lastChild.appendChild(b);
    tb.appendChild(tr);
    sel.appendChild(new Option(`model #${m.id} (sessions ${m.sessions.join(", ")})`, String(m.id)));
  }
  sel.value = v.active == null ? "" : String(v.active);
}

export function numbers(text, what) {
  const v = text.split(",").map((x) => x.trim()).filter(Boolean).map(Number);
  if (!v.length || v.some((x) => !Number.isFinite(x))) throw new Error(`${what}: give comma-separated numbers`);
  return v;
}

export function showSweep(v) {
  $("sweep-progress").max = v.total || 1;
  $("sweep-progress").value = v.done;
  $("sweep-status").textContent = `sweep ${v.id}: ${v.state}, ${v.done}/${v.total} sessions` + (v.error ? ` (${v.error})` : "");
  const tb = $("sweep-rows").querySelector("tbody");
  tb.replaceChildren();
  v.rows.forEach((r, i) => {
    const tr = row([r.law, r.gamma, r.cutoff_hz, r.median_trials_to_target, fmt(r.median_final_e_norm)]);
    if (i === v.recommended) tr.className = "sel";
    tb.appendChild(tr);
  });
  sweep = v;
  $("sweep-use").disabled = !ctx.isOperator() || v.recommended == null;
}

export async function startSweep(ev) {
  ev.preventDefault();
  await act(async () => {
    const laws = ["paper", "secant"].filter((l) => $("sw-" + l).checked);
    const body = { task: $("sw-task").value, laws, gammas: numbers($("sw-gammas").value, "γ values"), cutoffs_hz: numbers($("sw-cutoffs").value, "cutoffs"), seeds: Number($("sw-seeds").value), max_trials: Number($("sw-trials").value) };
    showSweep(await api("POST", "/api/sweeps", body));
  });
}

export async function useRecommended(selectSession) {
  await act(async () => {
    const v = sweep, r = v.rows[v.recommended];
    const body = { task: v.request.task, law: r.law, gamma: r.gamma };
    if (r.cutoff_hz === 0) body.filter_enabled = false; else body.filter_cutoff_hz = r.cutoff_hz;
    const s = await api("POST", "/api/sessions", body);
    await selectSession(s.id);
  });
}
