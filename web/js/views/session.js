// The selected session's own lists: notes, the settings history, the trial
// table, and a past trial's plots against trial 1.

import { imageInto } from "../api.js";
import { $, fmt, isoLocal, row } from "../ui.js";

export function renderNotes(session) {
  const ul = $("notes");
  ul.replaceChildren();
  for (const n of session.notes || []) {
    const li = document.createElement("li");
    li.textContent = `${isoLocal(n.at_unix_s)} · ${n.by} · ${n.trial ? "trial " + n.trial : "session"}: ${n.text}`;
    ul.appendChild(li);
  }
  const sel = $("note-trial"), keep = sel.value;
  sel.replaceChildren(new Option("the session", ""));
  for (const t of session.trials) sel.appendChild(new Option(`trial ${t.trial}`, String(t.trial)));
  sel.value = [...sel.options].some((o) => o.value === keep) ? keep : "";
}

// The settings history, inline: every change with the trial it applies from.
export function renderChanges(session) {
  const tb = $("changes").querySelector("tbody");
  tb.replaceChildren();
  const changes = session.changes || [];
  $("changes-count").textContent = changes.length;
  for (const c of changes) tb.appendChild(row([c.before_trial, c.change.field, JSON.stringify(c.change.value), c.by, isoLocal(c.at_unix_s)]));
}


export function renderTrials(session) {
  const tb = $("trials").querySelector("tbody");
  tb.replaceChildren();
  for (const t of session.trials) {
    const tr = row([t.trial, fmt(t.e_norm), fmt(t.max_position_error_m), `${t.outcome}${t.learned_from ? "" : " (not learned)"}`, t.approved_by]);
    tr.className = "clickable" + (t.outcome === "completed" ? "" : " fail");
    tr.onclick = () => showTrial(session.id, t.trial);
    tb.appendChild(tr);
  }
}

export function showTrial(id, n) {
  $("trial-plots").hidden = false;
  $("tp-trial").textContent = n;
  imageInto($("tp-xy"), `/api/sessions/${id}/plots/path.png?width=640&height=420&trial=${n}`);
  imageInto($("tp-xz"), `/api/sessions/${id}/plots/path-xz.png?width=640&height=420&trial=${n}`);
  imageInto($("tp-errors"), `/api/sessions/${id}/plots/errors.png?width=1200&height=640&trial=${n}`);
  imageInto($("tp-joints"), `/api/sessions/${id}/plots/joints.png?width=1200&height=800&trial=${n}`);
}
