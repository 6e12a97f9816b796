// Page primitives every view uses: the message banner, safe table rows,
// local ISO 8601 times.

export const $ = (id) => document.getElementById(id);
export function fmt(v) { return v == null ? "–" : Number(v).toExponential(3); }

// The banner under the top bar; an empty message hides it.
export function show(msg, kind) {
  const m = $("message");
  m.textContent = msg;
  m.className = "banner " + (kind || "error");
  m.hidden = !msg;
}

// Builds a table row from cells; every server string goes in as text, never as HTML.
export function row(cells) {
  const tr = document.createElement("tr");
  for (const c of cells) {
    const td = document.createElement("td");
    if (typeof c === "object" && c !== null) { td.textContent = c.text; if (c.cls) td.className = c.cls; } else td.textContent = String(c);
    tr.appendChild(td);
  }
  return tr;
}

// ISO 8601 in the viewer's local time, with its offset: 2026-12-14T10:30:05+01:00.
export function isoLocal(unixS) {
  const d = new Date(unixS * 1000), p = (n) => String(Math.abs(n)).padStart(2, "0");
  const off = -d.getTimezoneOffset();
  return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())}T${p(d.getHours())}:${p(d.getMinutes())}:${p(d.getSeconds())}${off >= 0 ? "+" : "-"}${p(Math.trunc(off / 60))}:${p(off % 60)}`;
}

// Runs an action, showing its error (if any) in the banner.
export async function act(fn) { try { show(""); await fn(); } catch (e) { show(e.message); } }
