// Session comparison: pick sessions, overlay their convergence (rendered by
// the server) and tabulate trials-to-target and final errors; the overlay
// and table export as a report section.

import { api, download, imageInto } from "../api.js";
import { $, fmt } from "../ui.js";

// Checkboxes for the sessions the console lists.
export function renderPicker(sessions) {
  const box = $("cmp-sessions");
  const picked = new Set(selected());
  box.replaceChildren();
  for (const s of sessions) {
    const label = document.createElement("label");
    label.className = "inline";
    const input = document.createElement("input");
    input.type = "checkbox";
    input.value = String(s.id);
    input.checked = picked.has(s.id);
    label.append(input, ` #${s.id} ${s.task} (${s.settings.law})`);
    box.appendChild(label);
  }
}

function selected() {
  return [...document.querySelectorAll("#cmp-sessions input:checked")].map((i) => Number(i.value));
}

function query() {
  const ids = selected();
  if (ids.length < 2) throw new Error("pick at least 2 sessions to compare");
  const target = $("cmp-target").value.trim();
  return `sessions=${ids.join(",")}` + (target ? `&target=${encodeURIComponent(target)}` : "");
}

export async function compare() {
  const q = query();
  const c = await api("GET", `/api/compare?${q}`);
  const tb = $("cmp-table").querySelector("tbody");
  tb.replaceChildren();
  for (const s of c.sessions) {
    const tr = document.createElement("tr");
    const g = s.settings.gamma;
    const gamma = g.every((v) => v === g[0]) ? String(g[0]) : g.join(", ");
    const cells = [`#${s.id}`, s.task, s.settings.law, gamma, String(s.trials),
      s.trials_to_target == null ? "not reached" : String(s.trials_to_target), fmt(s.best_e_norm), fmt(s.final_e_norm),
      s.final_max_position_error_m == null ? "–" : (s.final_max_position_error_m * 1000).toFixed(2)];
    for (const text of cells) { const td = document.createElement("td"); td.textContent = text; tr.appendChild(td); }
    tb.appendChild(tr);
  }
  $("cmp-target-note").textContent = `target e_norm ${fmt(c.target_e_norm)}`;
  $("cmp-result").hidden = false;
  await imageInto($("cmp-plot"), `/api/compare/convergence.png?${q}`);
  $("cmp-result").scrollIntoView({ block: "start" });
}

export function close() {
  $("cmp-result").hidden = true;
}

export async function exportSection() {
  await download(`/api/compare/report.html?${query()}`, "comparison.html");
}
