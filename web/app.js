// ILC Console front end: plain JavaScript, no build step. Talks to the REST
// API with the bearer token and listens to /api/ws for live events.
"use strict";
const $ = (id) => document.getElementById(id);
const state = { token: sessionStorage.getItem("ilc-token") || "", me: null, session: null, sessions: [], live: [], reference: [], pending: null };

function show(msg, kind) {
  const m = $("message");
  m.textContent = msg;
  m.className = "banner " + (kind || "error");
  m.hidden = !msg;
}

async function api(method, path, body) {
  const opts = { method, headers: { Authorization: "Bearer " + state.token } };
  if (body !== undefined) { opts.headers["Content-Type"] = "application/json"; opts.body = JSON.stringify(body); }
  const r = await fetch(path, opts);
  const text = await r.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = text; }
  if (!r.ok) {
    const msg = data && data.error ? data.error.message : ("HTTP " + r.status);
    throw Object.assign(new Error(msg), { status: r.status });
  }
  return data;
}

// Builds a table row from cells; every server string goes in as text, never as HTML.
function row(cells) {
  const tr = document.createElement("tr");
  for (const c of cells) {
    const td = document.createElement("td");
    if (typeof c === "object" && c !== null) { td.textContent = c.text; if (c.cls) td.className = c.cls; } else td.textContent = String(c);
    tr.appendChild(td);
  }
  return tr;
}

async function imageInto(img, path) {
  const r = await fetch(path, { headers: { Authorization: "Bearer " + state.token } });
  if (!r.ok) { img.removeAttribute("src"); img.alt = "plot unavailable (HTTP " + r.status + ")"; return; }
  const url = URL.createObjectURL(await r.blob());
  if (img.dataset.url) URL.revokeObjectURL(img.dataset.url);
  img.dataset.url = url;
  img.src = url;
}

async function download(path, name) {
  try {
    const r = await fetch(path, { headers: { Authorization: "Bearer " + state.token } });
    if (!r.ok) throw new Error((await r.json()).error.message);
    const a = document.createElement("a");
    a.href = URL.createObjectURL(await r.blob());
    a.download = name;
    a.click();
  } catch (e) { show(e.message); }
}

const isOperator = () => state.me && state.me.role === "operator";

function applyRole() {
  const viewer = !isOperator();
  document.querySelectorAll("[data-op]").forEach((el) => { if (viewer) el.disabled = true; });
  document.querySelectorAll("#new-session input, #new-session select, .controls input, .controls select").forEach((el) => { el.disabled = viewer; });
  const b = $("role-badge");
  b.hidden = false;
  b.textContent = viewer ? "VIEWER · read-only" : "OPERATOR · " + state.me.name;
}

async function refreshStatus() {
  try {
    const s = await api("GET", "/api/status");
    const hw = s.hardware;
    const jitter = hw.jitter_p99_ms != null ? `, p99 ${hw.jitter_p99_ms.toFixed(2)} ms` : "";
    $("link").textContent = `link ${hw.link} · ${hw.control_rate_hz} Hz${jitter}`;
    $("link").className = "pill " + (hw.last_link_error ? "bad" : "ok");
    const gaps = hw.last_mocap_gap_fraction != null ? `, gaps ${(100 * hw.last_mocap_gap_fraction).toFixed(1)} %` : "";
    // Live health where the source reports it (a NatNet stream), else the nominal rate.
    const mh = hw.mocap_health || {};
    const live = mh.frames > 0 ? ` · ${mh.rate_hz.toFixed(0)} Hz measured` : "";
    const latency = mh.latency_ms != null ? `, latency ${mh.latency_ms.toFixed(1)} ms` : "";
    const problems = [mh.untracked_frames ? `${mh.untracked_frames} untracked` : "", mh.malformed ? `${mh.malformed} malformed` : ""].filter(Boolean).join(", ");
    $("mocap").textContent = `mocap ${hw.mocap} · ${hw.mocap_rate_hz} Hz${live}${latency}${gaps}${problems ? " · " + problems : ""}`;
    $("mocap").title = mh.last_error ? `last decode error: ${mh.last_error}` : "motion capture";
    const stale = mh.last_frame_age_ms != null && mh.last_frame_age_ms > 500;
    $("mocap").className = "pill " + (stale ? "bad" : hw.last_mocap_gap_fraction > 0.05 || problems ? "warn" : "ok");
    $("holder").textContent = "control: " + (s.control_holder || "nobody");
    $("estop-latched").hidden = !s.estop_latched;
    state.holder = s.control_holder;
    updateButtons();
  } catch (e) { if (e.status === 401) logout(); }
}

function updateButtons() {
  const op = isOperator() && state.holder === state.me.name;
  const st = state.session ? state.session.state : null;
  const set = (id, on) => { $(id).disabled = !on; };
  set("take", isOperator() && state.holder !== state.me.name);
  set("release", op);
  set("plan", op && st === "ready");
  set("approve", op && st === "pending_approval");
  set("reject", op && st === "pending_approval");
  set("abort", op && (st === "executing" || st === "pending_approval"));
  set("apply", op && (st === "ready" || st === "converged"));
  set("estop-reset", op);
  document.querySelector("#new-session button").disabled = !op;
  set("report", !!state.session && !state.session.read_only);
  set("bundle", !!state.session && !state.session.read_only);
  $("session-state").textContent = state.session ? `session ${state.session.id}: ${st}` : "no session";
  $("session-state").className = "pill " + (st === "executing" ? "warn" : st === "converged" ? "ok" : "");
}

async function loadSessions() {
  state.sessions = await api("GET", "/api/sessions");
  const ul = $("sessions");
  ul.replaceChildren();
  for (const s of state.sessions) {
    const li = document.createElement("li");
    li.textContent = `#${s.id} ${s.task} · ${s.settings.law} · ${s.trials.length} trials · ${s.state}`;
    li.dataset.id = s.id;
    if (state.session && state.session.id === s.id) li.className = "sel";
    li.onclick = () => selectSession(s.id);
    ul.appendChild(li);
  }
}

async function selectSession(id) {
  state.session = await api("GET", `/api/sessions/${id}`);
  const s = state.session;
  $("session-title").textContent = `Session ${s.id}: ${s.task}`;
  // A stored session that breaks this console's bounds: shown, never run.
  $("read-only-note").hidden = !s.read_only;
  $("read-only-note").textContent = s.read_only ? `Session ${s.id} is ${s.read_only}` : "";
  $("s-gamma").value = s.settings.gamma[0];
  $("s-cutoff").value = s.settings.filter_cutoff_hz;
  $("s-law").value = s.settings.law;
  renderTrials();
  await loadSessions();
  if (s.state === "pending_approval") await loadPending(); else $("preview").hidden = true;
  if (s.trials.length) imageInto($("convergence"), `/api/sessions/${s.id}/plots/convergence.png?width=640&height=360`);
  updateButtons();
}

function fmt(v) { return v == null ? "–" : Number(v).toExponential(3); }

function renderTrials() {
  const tb = $("trials").querySelector("tbody");
  tb.replaceChildren();
  for (const t of state.session.trials) {
    const tr = row([t.trial, fmt(t.e_norm), fmt(t.max_position_error_m), `${t.outcome}${t.learned_from ? "" : " (not learned)"}`, t.approved_by]);
    tr.className = "clickable" + (t.outcome === "completed" ? "" : " fail");
    tr.onclick = () => showTrial(t.trial);
    tb.appendChild(tr);
  }
}

function showTrial(n) {
  const id = state.session.id;
  $("trial-plots").hidden = false;
  $("tp-trial").textContent = n;
  imageInto($("tp-xy"), `/api/sessions/${id}/plots/path-xy.png?width=640&height=420&trial=${n}`);
  imageInto($("tp-xz"), `/api/sessions/${id}/plots/path-xz.png?width=640&height=420&trial=${n}`);
  imageInto($("tp-errors"), `/api/sessions/${id}/plots/errors.png?width=1200&height=640&trial=${n}`);
  imageInto($("tp-joints"), `/api/sessions/${id}/plots/joints.png?width=1200&height=800&trial=${n}`);
}

function drawPaths(canvas, series, a, b) {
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
  ctx.fillText(["x", "y", "z"][a] + " →", canvas.width - 40, canvas.height - 6);
  ctx.fillText(["x", "y", "z"][b] + " ↑", 6, 14);
  series.forEach((s, i) => { ctx.fillStyle = s.color; ctx.fillText(s.label, 10, 30 + 14 * i); });
}

async function loadPending() {
  const p = await api("GET", `/api/sessions/${state.session.id}/pending`);
  state.pending = p;
  $("preview").hidden = false;
  $("p-trial").textContent = p.trial;
  const series = [
    { label: "reference", points: p.reference_path, color: "#111", width: 2 },
    { label: "predicted (nominal model)", points: p.predicted_path, color: "#0072b2", dash: [6, 4] },
  ];
  state.reference = p.reference_path;
  drawPaths($("p-xy"), series, 0, 1);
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
    const cls = (v) => (v < 0.02 ? "fail" : "");
    tb.appendChild(row([n, { text: lo.toFixed(3), cls: cls(lo) }, { text: hi.toFixed(3), cls: cls(hi) }, p.peak_speed[k].toFixed(3), ch == null ? "–" : ch.toFixed(4)]));
  });
}

function gammaInput() {
  const vals = $("per-axis").checked ? [...document.querySelectorAll(".g6")].map((e) => Number(e.value)) : [Number($("gamma").value)];
  for (const v of vals) {
    if (!(v > 0 && v <= 1)) throw new Error(`γ = ${v} is out of range: each γ must satisfy 0 < γ ≤ 1`);
  }
  return vals.length === 1 ? vals[0] : vals;
}

function parseCsv(text) {
  const lines = text.split(/\r?\n/).filter((l) => l.trim() && !l.startsWith("#"));
  const head = lines.shift().split(",").map((s) => s.trim().toLowerCase()).join(",");
  if (head !== "t,x,y,z,qx,qy,qz,qw") throw new Error("the CSV header must be t,x,y,z,qx,qy,qz,qw");
  return lines.map((l, i) => {
    const row = l.split(",").map(Number);
    if (row.length !== 8 || row.some((v) => !Number.isFinite(v))) throw new Error(`CSV line ${i + 2} is not 8 numbers`);
    return row;
  });
}

async function createSession(ev) {
  ev.preventDefault();
  try {
    const body = { task: $("task").value, law: $("law").value, gamma: gammaInput(), filter_cutoff_hz: Number($("cutoff").value) };
    if (body.task === "custom") {
      const f = $("csv").files[0];
      if (!f) throw new Error("choose a CSV of timed poses first");
      body.points = parseCsv(await f.text());
    }
    const s = await api("POST", "/api/sessions", body);
    show("");
    await selectSession(s.id);
  } catch (e) { show(e.message); }
}

function drawLive() {
  const c = $("live-canvas"), ctx = c.getContext("2d");
  ctx.clearRect(0, 0, c.width, c.height);
  const pts = state.live;
  if (!pts.length) return;
  const t1 = Math.max(...pts.map((p) => p.t), 1);
  const all = pts.flatMap((p) => [p.ref[0], p.ref[2], ...(p.tool ? [p.tool[0], p.tool[2]] : [])]);
  const lo = Math.min(...all) - 0.01, hi = Math.max(...all) + 0.01;
  const X = (t) => 40 + (t / t1) * (c.width - 60), Y = (v) => c.height - 20 - ((v - lo) / (hi - lo)) * (c.height - 40);
  const line = (get, color, dash) => {
    ctx.strokeStyle = color; ctx.setLineDash(dash || []); ctx.beginPath();
    let started = false;
    for (const p of pts) { const v = get(p); if (v == null) { started = false; continue; } started ? ctx.lineTo(X(p.t), Y(v)) : ctx.moveTo(X(p.t), Y(v)); started = true; }
    ctx.stroke();
  };
  ctx.lineWidth = 1.6;
  line((p) => p.ref[0], "#111"); line((p) => (p.tool ? p.tool[0] : null), "#0072b2", [5, 3]);
  line((p) => p.ref[2], "#555"); line((p) => (p.tool ? p.tool[2] : null), "#d55e00", [5, 3]);
  ctx.setLineDash([]); ctx.fillStyle = "#333"; ctx.font = "12px system-ui";
  ctx.fillText("x and z (m): reference solid, measured dashed", 44, 14);
}

async function connectWs() {
  // A single-use ticket, so the token never appears in a URL.
  let ticket;
  try { ticket = (await api("POST", "/api/ws-ticket")).ticket; } catch { setTimeout(() => state.token && connectWs(), 1500); return; }
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/ws?ticket=${encodeURIComponent(ticket)}`);
  ws.onopen = () => { $("conn").textContent = "connected"; $("conn").className = "pill ok"; };
  ws.onclose = () => { $("conn").textContent = "offline"; $("conn").className = "pill bad"; setTimeout(() => state.token && connectWs(), 1500); };
  ws.onmessage = async (m) => {
    const e = JSON.parse(m.data);
    const mine = state.session && e.session === state.session.id;
    if (e.type === "sample" && mine) {
      state.live.push({ t: e.index / 120, tool: e.tool, ref: e.reference });
      $("live-status").textContent = `trial ${e.trial}, sample ${e.index}`;
      if (state.live.length % 3 === 0) drawLive();
    } else if (e.type === "trial_started" && mine) {
      state.live = [];
      $("live-status").textContent = `trial ${e.trial} started (approved by ${e.approved_by})`;
    } else if (e.type === "trial_completed" && mine) {
      $("live-status").textContent = `trial ${e.trial} ${e.outcome}` + (e.e_norm != null ? `, e_norm ${fmt(e.e_norm)}` : "");
      drawLive();
      await selectSession(state.session.id);
    } else if (e.type === "session_state") {
      if (mine) { state.session.state = e.state; updateButtons(); if (e.state === "pending_approval") loadPending().catch(() => {}); }
      loadSessions().catch(() => {});
    } else if (e.type === "emergency_stop" || e.type === "control") {
      refreshStatus();
    } else if (e.type === "settings_changed" && mine) {
      selectSession(state.session.id);
    }
  };
}

async function act(fn) { try { show(""); await fn(); } catch (e) { show(e.message); } }

async function login() {
  state.token = $("token").value.trim() || state.token;
  try {
    const s = await api("GET", "/api/status");
    state.me = s.caller;
    sessionStorage.setItem("ilc-token", state.token);
    $("login").hidden = true;
    $("app").hidden = false;
    applyRole();
    await refreshStatus();
    await loadSessions();
    connectWs();
    setInterval(refreshStatus, 2000);
  } catch (e) { show(e.status === 401 ? "That token is not valid." : e.message); }
}

// Mocap registration: held poses and, once they determine it, the settings to paste.
function showRegistration(v) {
  const sol = v.solution;
  $("reg-status").textContent = sol
    ? `${v.poses} poses: residual ${(sol.rms_position_m * 1000).toFixed(2)} mm, ${sol.rms_rotation_deg.toFixed(2)}° rms (worst ${(sol.max_position_m * 1000).toFixed(2)} mm, ${sol.max_rotation_deg.toFixed(2)}°); conditioning ${sol.condition.toExponential(1)}`
    : `${v.poses} poses. ${v.unsolved || ""}`;
  $("reg-toml").hidden = !sol;
  $("reg-toml").textContent = sol ? sol.toml : "";
}

function logout() { sessionStorage.removeItem("ilc-token"); location.reload(); }

window.addEventListener("DOMContentLoaded", () => {
  $("login-btn").onclick = login;
  $("token").addEventListener("keydown", (e) => e.key === "Enter" && login());
  $("estop").onclick = () => act(async () => { await api("POST", "/api/estop"); show("Emergency stop sent: the robot holds.", "danger"); refreshStatus(); });
  $("estop-reset").onclick = () => act(async () => { await api("POST", "/api/estop/reset"); refreshStatus(); });
  $("reg-capture").onclick = () => act(async () => { $("reg-status").textContent = "Capturing…"; showRegistration(await api("POST", "/api/registration/poses")); });
  $("reg-clear").onclick = () => act(async () => showRegistration(await api("DELETE", "/api/registration/poses")));
  $("registration").addEventListener("toggle", () => $("registration").open && act(async () => showRegistration(await api("GET", "/api/registration"))));
  $("take").onclick = () => act(async () => { await api("POST", "/api/control/take"); refreshStatus(); });
  $("release").onclick = () => act(async () => { await api("POST", "/api/control/release"); refreshStatus(); });
  $("new-session").onsubmit = createSession;
  $("task").onchange = () => { $("csv").hidden = $("task").value !== "custom"; };
  $("per-axis").onchange = () => { $("gamma-one").hidden = $("per-axis").checked; $("gamma-six").hidden = !$("per-axis").checked; };
  $("gamma-slider").oninput = () => { $("gamma").value = $("gamma-slider").value; };
  $("gamma").oninput = () => { $("gamma-slider").value = $("gamma").value; };
  $("plan").onclick = () => act(async () => { await api("POST", `/api/sessions/${state.session.id}/plan`); await selectSession(state.session.id); });
  $("approve").onclick = () => act(async () => { await api("POST", `/api/sessions/${state.session.id}/approve`, { plan_id: state.pending ? state.pending.plan_id : undefined }); $("preview").hidden = true; });
  $("reject").onclick = () => act(async () => { await api("POST", `/api/sessions/${state.session.id}/reject`, {}); await selectSession(state.session.id); });
  $("abort").onclick = () => act(async () => { await api("POST", `/api/sessions/${state.session.id}/abort`); });
  $("apply").onclick = () => act(async () => {
    const g = Number($("s-gamma").value);
    if (!(g > 0 && g <= 1)) throw new Error(`γ = ${g} is out of range: each γ must satisfy 0 < γ ≤ 1`);
    await api("PATCH", `/api/sessions/${state.session.id}/settings`, { gamma: g, filter_cutoff_hz: Number($("s-cutoff").value), law: $("s-law").value });
    await selectSession(state.session.id);
  });
  $("report").onclick = () => download(`/api/sessions/${state.session.id}/report.html`, `session-${state.session.id}-report.html`);
  $("bundle").onclick = () => download(`/api/sessions/${state.session.id}/bundle.zip`, `session-${state.session.id}.zip`);
  if (state.token) { $("token").value = state.token; login(); }
});
