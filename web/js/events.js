// Live events from /api/ws: one handler per type of the server's `Event`
// enum (server/src/console/events.rs; a test checks the two lists agree).
// `app` is what the handlers act on: the state and the views.

import { openEvents } from "./api.js";

export function dispatchTable(app) {
  const mine = (e) => app.state.session && e.session === app.state.session.id;
  return {
    session_state: (e) => {
      if (mine(e)) app.sessionState(e.state);
      app.loadSessions();
    },
    trial_started: (e) => { if (mine(e)) app.trialStarted(e); },
    sample: (e) => { if (mine(e)) app.sample(e); },
    trial_completed: (e) => { if (mine(e)) app.trialCompleted(e); },
    settings_changed: (e) => { if (mine(e)) app.reloadSession(); },
    emergency_stop: () => app.refreshStatus(),
    control: () => app.refreshStatus(),
    note_added: (e) => { if (mine(e)) app.reloadSession(); },
    sweep: (e) => app.sweep(e),
  };
}

// The socket's own messages (server/src/http/ws.rs), not console events.
// `hello` opens every connection: what was missed while disconnected is
// fetched again. `lagged`: this viewer fell behind and lost messages.
export function socketTable(app) {
  return {
    hello: async () => { await app.refreshStatus(); await app.reloadSession(); },
    lagged: (e) => app.lagged(e.missed),
  };
}

// Connects, dispatches every event by its type and reconnects after a drop.
// `status(connected)` reports the connection.
export async function listen(app, status) {
  const table = { ...dispatchTable(app), ...socketTable(app) };
  const again = () => setTimeout(() => app.signedIn() && listen(app, status), 1500);
  let ws;
  try { ws = await openEvents(); } catch { again(); return; }
  ws.onopen = () => status(true);
  ws.onclose = () => { status(false); again(); };
  ws.onmessage = async (m) => {
    const e = JSON.parse(m.data);
    const handler = table[e.type];
    if (!handler) { console.warn("unknown event", e.type); return; }
    try { await handler(e); } catch (err) { console.error(`handling ${e.type}`, err); }
  };
}
