// ILC Console front end: ES modules, no build step. This module signs in,
// wires the page's controls and keeps the session views current; the API
// client, the event dispatch table and the larger views are modules of their own.

import { api, auth, download, estopRoute, foxgloveUrl, imageInto, resumeSignIn, sendEstop, signIn, signOut } from "./api.js";
import { listen } from "./events.js";
import { $, act, fmt, isoLocal, show } from "./ui.js";
import * as comparison from "./views/compare.js";
import { drawLive } from "./views/live.js";
import { renderPreview } from "./views/preview.js";
import { CommandPlayer, RobotView } from "./views/robot3d.js";
import { renderChanges, renderNotes, renderTrials } from "./views/session.js";
import * as tuning from "./views/tuning.js";

const state = { me: null, session: null, sessions: [], live: [], pending: null, floor: null, robot: null };
let robotView = null;
let player = null;

const isOperator = () => state.me && state.me.role === "operator";

function applyRole() {
  const viewer = !isOperator();
  document.querySelectorAll("[data-op]").forEach((el) => { if (viewer) el.disabled = true; });
  document.querySelectorAll("#new-session input, #new-session select, .controls input, .controls select").forEach((el) => { el.disabled = viewer; });
  const b = $("role-badge");
  b.hidden = false;
  b.textContent = viewer ? `VIEWER · ${state.me.name} · read-only` : "OPERATOR · " + state.me.name;
}

async function refreshStatus() {
  try {
    const s = await api("GET", "/api/status");
    const hw = s.hardware;
    const jitter = hw.jitter_p99_ms != null ? `, p99 ${hw.jitter_p99_ms.toFixed(2)} ms` : "";
    // ROS 2: what discovery matched on each topic, so a QoS mismatch or a
    // stopped controller shows before anything moves.
    const topics = (hw.link_topics || []).map((t) => {
      const rate = t.rate_hz != null ? ` ${t.rate_hz.toFixed(0)} Hz` : "";
      const age = t.last_message_age_ms != null ? `, ${t.last_message_age_ms.toFixed(0)} ms ago` : "";
      const peers = t.direction === "publish" ? "subscriber" : "publisher";
      return `${t.topic}: ${t.matched} ${peers}${t.matched === 1 ? "" : "s"}${rate}${age}${t.unmatched.length ? " · " + t.unmatched.join("; ") : ""}`;
    });
    const notReady = hw.link_not_ready ? ` · ${hw.link_not_ready}` : "";
    $("link").textContent = `link ${hw.link} · ${hw.control_rate_hz} Hz${jitter}${notReady}`;
    $("link").title = topics.length ? topics.join("\n") : "robot link";
    $("link").className = "pill " + (hw.last_link_error || !hw.link_alive && topics.length ? "bad" : hw.link_not_ready ? "warn" : "ok");
    const gaps = hw.last_mocap_gap_fraction != null ? `, gaps ${(100 * hw.last_mocap_gap_fraction).toFixed(1)} %` : "";
    // Live health where the source reports it (a NatNet stream), else the nominal rate.
    const mh = hw.mocap_health || {};
    const live = mh.frames > 0 ? ` · ${mh.rate_hz.toFixed(0)} Hz measured` : "";
    const latency = mh.latency_ms != null ? `, latency ${mh.latency_ms.toFixed(1)} ms` : "";
    const unmatched = mh.topic && mh.topic.matched === 0 && mh.topic.unmatched.length ? `${mh.topic.topic}: ${mh.topic.unmatched.join("; ")}` : "";
    const problems = [mh.untracked_frames ? `${mh.untracked_frames} untracked` : "", mh.malformed ? `${mh.malformed} malformed` : "", unmatched].filter(Boolean).join(", ");
    $("mocap").textContent = `mocap ${hw.mocap} · ${hw.mocap_rate_hz} Hz${live}${latency}${gaps}${problems ? " · " + problems : ""}`;
    $("mocap").title = mh.last_error ? `last decode error: ${mh.last_error}` : "motion capture";
    const stale = mh.last_frame_age_ms != null && mh.last_frame_age_ms > 500;
    $("mocap").className = "pill " + (stale ? "bad" : hw.last_mocap_gap_fraction > 0.05 || problems ? "warn" : "ok");
    $("holder").textContent = "control: " + (s.control_holder || "nobody");
    $("estop-latched").hidden = !s.estop_latched;
    estopRoute.port = s.estop_port;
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
  comparison.renderPicker(state.sessions);
}

async function selectSession(id) {
  state.session = await api("GET", `/api/sessions/${id}`);
  const s = state.session;
  $("session-title").textContent = `Session ${s.id}: ${s.task}`;
  $("session-title").title = `created ${isoLocal(s.created_unix_s)} by ${s.created_by}`;
  // A stored session that breaks this console's bounds: shown, never run.
  $("read-only-note").hidden = !s.read_only;
  $("read-only-note").textContent = s.read_only ? `Session ${s.id} is ${s.read_only}` : "";
  $("s-gamma").value = s.settings.gamma[0];
  const g = s.settings.gamma, uniform = g.every((v) => v === g[0]);
  $("s-per-axis").checked = !uniform;
  $("s-gamma-six").hidden = uniform;
  $("s-gamma").disabled = !uniform || !isOperator();
  document.querySelectorAll(".s-g6").forEach((el, i) => { el.value = g[i]; });
  $("s-patience").value = s.settings.patience;
  $("s-budget").value = s.settings.max_trials;
  renderChanges(s);
  renderNotes(s);
  $("s-cutoff").value = s.settings.filter_cutoff_hz;
  $("s-law").value = s.settings.law;
  $("s-repeat").checked = !!s.settings.repeat;
  $("floor-measure").disabled = false;
  $("floor-result").textContent = "";
  state.floor = null;
  $("floor-use").disabled = true;
  renderTrials(s);
  // Learning progress against the repeatability floor, when one is set.
  const floor = s.settings.floor;
  $("floor-note").hidden = !floor;
  if (floor) {
    const best = s.best_e_norm;
    $("floor-note").textContent = `Floor ${fmt(floor.e_norm)} (stops at ×${floor.factor})` + (best != null ? `; best e_norm ${fmt(best)} = ${(best / floor.e_norm).toFixed(1)}× the floor` : "");
  }
  await loadSessions();
  if (s.state === "pending_approval") await loadPending(); else hidePreview();
  // No plot before the first trial: a note instead of a broken image.
  $("convergence").hidden = !s.trials.length;
  $("convergence-none").hidden = !!s.trials.length;
  if (s.trials.length) imageInto($("convergence"), `/api/sessions/${s.id}/plots/convergence.png?width=640&height=360`);
  updateButtons();
}

async function loadPending() {
  const p = await api("GET", `/api/sessions/${state.session.id}/pending`);
  state.pending = p;
  renderPreview(p);
  if (player) player.load(p);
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
    if ($("floor").value !== "") body.floor = { e_norm: Number($("floor").value), factor: Number($("floor-factor").value) };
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

function hidePreview() {
  $("preview").hidden = true;
  if (player) player.clear();
}

// The 3D view: built once from the robot's link tree, shown at its reference pose.
async function setUpRobot() {
  if (robotView) return;
  state.robot = await api("GET", "/api/robot");
  try {
    robotView = new RobotView($("robot3d"));
  } catch (e) {
    $("r3d-caption").textContent = `no 3D view: ${e.message}`;
    return;
  }
  robotView.setRobot(state.robot);
  player = new CommandPlayer(robotView, $("r3d-scrub"), $("r3d-play"), $("r3d-caption"));
  $("r3d-reference").onclick = () => { player.stop(); robotView.showReference(); $("r3d-caption").textContent = "reference pose"; };
}

// What the event handlers act on (events.js holds the dispatch table).
const app = {
  state,
  signedIn: () => !!state.me,
  loadSessions: () => loadSessions().catch(() => {}),
  reloadSession: () => state.session && selectSession(state.session.id),
  refreshStatus: () => refreshStatus(),
  sessionState(s) {
    const finished = state.session.state === "executing" && s !== "executing";
    state.session.state = s;
    updateButtons();
    // A trial ended: its row and figures come with the session, even if
    // the trial_completed event was among messages this viewer missed.
    if (finished) selectSession(state.session.id).catch(() => {});
    if (s === "pending_approval") loadPending().catch(() => {});
  },
  trialStarted(e) {
    state.live = [];
    $("live-enorm").textContent = "";
    $("live-status").textContent = `trial ${e.trial} started (approved by ${e.approved_by})`;
    if (player) player.stop();
  },
  sample(e) {
    // The session's own sample period, not a constant.
    state.live.push({ t: e.index * state.session.sample_period_s, tool: e.tool, ref: e.reference, err: e.error });
    $("live-status").textContent = `trial ${e.trial}, sample ${e.index}`;
    if (state.live.length % 3 === 0) drawLive(state.live, state.pending);
    if (robotView && !(player && player.playing)) {
      robotView.pose(e.joints, "measured");
      $("r3d-caption").textContent = `measured joints, trial ${e.trial}, t = ${(e.index * state.session.sample_period_s).toFixed(2)} s`;
    }
  },
  async trialCompleted(e) {
    $("live-status").textContent = `trial ${e.trial} ${e.outcome}` + (e.e_norm != null ? `, e_norm ${fmt(e.e_norm)}` : "");
    drawLive(state.live, state.pending);
    await selectSession(state.session.id);
  },
  lagged(missed) {
    // Only the live view lost messages: the trial's record is kept by the server.
    $("live-status").textContent = `live view skipped ${missed} messages (slow connection); the recorded trial is complete`;
    // What was missed may include a state change: fetch the session again, at most once a second.
    if (state.session && !state.lagReload) {
      state.lagReload = setTimeout(() => { state.lagReload = null; selectSession(state.session.id).catch(() => {}); }, 1000);
    }
  },
  sweep(e) {
    if (e.state === "running") { $("sweep-progress").max = e.total; $("sweep-progress").value = e.done; $("sweep-status").textContent = `sweep ${e.id}: ${e.done}/${e.total} sessions`; }
    else api("GET", "/api/sweeps/current").then(tuning.showSweep).catch(() => {});
  },
};


// Enters the console once the caller is known (any way of signing in).
async function enter() {
  const s = await api("GET", "/api/status");
  state.me = s.caller;
  $("login").hidden = true;
  $("app").hidden = false;
  $("logout").hidden = false;
  $("foxglove").hidden = false;
  applyRole();
  tuning.setContext({ isOperator });
  await refreshStatus();
  await loadSessions();
  await setUpRobot();
  listen(app, (up) => { $("conn").textContent = up ? "connected" : "offline"; $("conn").className = "pill " + (up ? "ok" : "bad"); });
  setInterval(refreshStatus, 2000);
}

async function login() {
  try {
    const s = await signIn($("login-name").value.trim(), $("login-password").value);
    $("login-password").value = "";
    // Warned ten minutes before the sign-in's lifetime ends (the e-stop needs one).
    setTimeout(() => show("Your sign-in ends in 10 minutes: sign out and in again to keep the e-stop working.", "danger"), Math.min(2 ** 31 - 1, Math.max(0, s.max_age_s - 600) * 1000));
    await enter();
  } catch (e) {
    show(e.status === 401 ? "Wrong name or password." : e.status === 429 ? e.message : e.message);
  }
}

async function tokenLogin() {
  auth.token = $("token").value.trim() || auth.token;
  try {
    await enter();
    sessionStorage.setItem("ilc-token", auth.token);
  } catch (e) { auth.token = ""; show(e.status === 401 ? "That token is not valid." : e.message); }
}

async function logout() { await signOut(); location.reload(); }

window.addEventListener("DOMContentLoaded", () => {
  $("login-form").onsubmit = (e) => { e.preventDefault(); login(); };
  $("token-form").onsubmit = (e) => { e.preventDefault(); tokenLogin(); };
  $("logout").onclick = logout;
  estopRoute.onFailure = (e, port) => show(`The e-stop's own listener (port ${port}) did not answer (${e.message}); the stop went to the main listener. Over HTTPS with a self-signed certificate, open ${location.protocol}//${location.hostname}:${port}/ once to accept it, or set a fixed [server] estop_bind.`, "danger");
  // A fresh single-use ticket per click: the link is worth one connection.
  $("foxglove").onclick = (e) => {
    e.preventDefault();
    act(async () => {
      const { ws, app: appUrl } = await foxgloveUrl();
      $("foxglove").dataset.ws = ws;
      show(`Foxglove: open a WebSocket connection to ${ws} (valid 30 s, once)`, "info");
      window.open(appUrl, "_blank", "noopener");
    });
  };
  const estop = () => act(async () => { await sendEstop(); show("Emergency stop sent: the robot holds.", "danger"); refreshStatus(); });
  $("estop").onclick = estop;
  // Escape stops from anywhere, focus in a field included (capture phase, before any handler).
  document.addEventListener("keydown", (e) => { if (e.key === "Escape" && state.me) { e.preventDefault(); estop(); } }, true);
  $("estop-reset").onclick = () => act(async () => { await api("POST", "/api/estop/reset"); refreshStatus(); });
  $("reg-capture").onclick = () => act(async () => { $("reg-status").textContent = "Capturing…"; tuning.showRegistration(await api("POST", "/api/registration/poses")); });
  $("reg-clear").onclick = () => act(async () => tuning.showRegistration(await api("DELETE", "/api/registration/poses")));
  $("registration").addEventListener("toggle", () => $("registration").open && act(async () => tuning.showRegistration(await api("GET", "/api/registration"))));
  $("tuning").addEventListener("toggle", () => $("tuning").open && act(async () => {
    await tuning.loadModels();
    try { tuning.showSweep(await api("GET", "/api/sweeps/current")); } catch (e) { if (e.status !== 404) throw e; }
  }));
  $("cal-run").onclick = () => act(async () => {
    const m = await api("POST", "/api/models", { sessions: tuning.numbers($("cal-sessions").value, "sessions") });
    show(`Model #${m.id} calibrated from ${m.trials} trials: ${m.identified} of ${m.parameters} parameters identified.`, "info");
    await tuning.loadModels();
  });
  $("model-apply").onclick = () => act(async () => { const v = $("model-active").value; await api("PUT", "/api/models/active", { model: v === "" ? null : Number(v) }); await tuning.loadModels(); });
  $("sweep-form").onsubmit = tuning.startSweep;
  $("sweep-cancel").onclick = () => act(async () => tuning.showSweep(await api("DELETE", "/api/sweeps/current")));
  $("sweep-use").onclick = () => tuning.useRecommended(selectSession);
  $("take").onclick = () => act(async () => { await api("POST", "/api/control/take"); refreshStatus(); });
  $("release").onclick = () => act(async () => { await api("POST", "/api/control/release"); refreshStatus(); });
  $("new-session").onsubmit = createSession;
  $("task").onchange = () => { $("csv").hidden = $("task").value !== "custom"; };
  $("per-axis").onchange = () => { $("gamma-one").hidden = $("per-axis").checked; $("gamma-six").hidden = !$("per-axis").checked; };
  $("gamma-slider").oninput = () => { $("gamma").value = $("gamma-slider").value; };
  $("gamma").oninput = () => { $("gamma-slider").value = $("gamma").value; };
  $("plan").onclick = () => act(async () => { await api("POST", `/api/sessions/${state.session.id}/plan`); await selectSession(state.session.id); });
  $("approve").onclick = () => act(async () => { await api("POST", `/api/sessions/${state.session.id}/approve`, { plan_id: state.pending ? state.pending.plan_id : undefined }); hidePreview(); });
  $("reject").onclick = () => act(async () => { await api("POST", `/api/sessions/${state.session.id}/reject`, {}); await selectSession(state.session.id); });
  $("abort").onclick = () => act(async () => { await api("POST", `/api/sessions/${state.session.id}/abort`); });
  $("s-per-axis").onchange = () => { $("s-gamma-six").hidden = !$("s-per-axis").checked; $("s-gamma").disabled = $("s-per-axis").checked; };
  $("apply").onclick = () => act(async () => {
    const s = state.session.settings;
    const gamma = $("s-per-axis").checked ? [...document.querySelectorAll(".s-g6")].map((el) => Number(el.value)) : Number($("s-gamma").value);
    const bad = [].concat(gamma).find((g) => !(g > 0 && g <= 1));
    if (bad !== undefined) throw new Error(`γ = ${bad} is out of range: each γ must satisfy 0 < γ ≤ 1`);
    // Only what changed is sent, so the history shows only real changes.
    const patch = {};
    const six = [].concat(gamma).length === 6 ? gamma : Array(6).fill(gamma);
    if (six.some((v, i) => v !== s.gamma[i])) patch.gamma = gamma;
    if (Number($("s-cutoff").value) !== s.filter_cutoff_hz) patch.filter_cutoff_hz = Number($("s-cutoff").value);
    if ($("s-law").value !== s.law) patch.law = $("s-law").value;
    if (Number($("s-patience").value) !== s.patience) patch.patience = Number($("s-patience").value);
    if (Number($("s-budget").value) !== s.max_trials) patch.max_trials = Number($("s-budget").value);
    if (!Object.keys(patch).length) throw new Error("nothing changed");
    await api("PATCH", `/api/sessions/${state.session.id}/settings`, patch);
    await selectSession(state.session.id);
  });
  $("note-add").onclick = () => act(async () => {
    const body = { text: $("note-text").value };
    if ($("note-trial").value) body.trial = Number($("note-trial").value);
    await api("POST", `/api/sessions/${state.session.id}/notes`, body);
    $("note-text").value = "";
    await selectSession(state.session.id);
  });
  $("cmp-run").onclick = () => act(comparison.compare);
  $("cmp-export").onclick = () => act(comparison.exportSection);
  $("cmp-close").onclick = comparison.close;
  $("report").onclick = () => act(() => download(`/api/sessions/${state.session.id}/report.html`, `session-${state.session.id}-report.html`));
  $("bundle").onclick = () => act(() => download(`/api/sessions/${state.session.id}/bundle.zip`, `session-${state.session.id}.zip`));
  if (auth.token) { $("token").value = auth.token; tokenLogin(); }
  else resumeSignIn().then((me) => me && enter().catch((e) => show(e.message)));
});
