// The REST client: every call carries the bearer token, or, signed in with
// a password, the HttpOnly cookie (sent by the browser) and on writes the
// CSRF token the sign-in returned; a failed call throws an Error with the
// server's message and the HTTP status.

export const auth = { token: sessionStorage.getItem("ilc-token") || "", csrf: "" };

const headers = () => {
  if (auth.token) return { Authorization: "Bearer " + auth.token };
  return auth.csrf ? { "X-CSRF-Token": auth.csrf } : {};
};

export async function api(method, path, body) {
  const opts = { method, headers: headers(), credentials: "same-origin" };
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

// The e-stop goes to the console's own listener and, when the status names
// one, to the e-stop's dedicated listener (its own thread on the server):
// whichever answers first confirms it, so no busy main listener delays it.
export const estopRoute = { port: null, onFailure: null };

export async function sendEstop() {
  const tries = [api("POST", "/api/estop")];
  if (estopRoute.port) {
    const url = `${location.protocol}//${location.hostname}:${estopRoute.port}/api/estop`;
    tries.push(fetch(url, { method: "POST", headers: headers(), credentials: "include" }).then((r) => {
      if (!r.ok) throw Object.assign(new Error("HTTP " + r.status), { status: r.status });
      return r.json();
    }).catch((e) => {
      // Said, not swallowed: the operator must know the second path is down.
      if (estopRoute.onFailure) estopRoute.onFailure(e, estopRoute.port);
      throw e;
    }));
  }
  return Promise.any(tries).catch((e) => { throw e.errors ? e.errors[0] : e; });
}

// A PNG the server renders, into an <img> (the token cannot go in a URL).
export async function imageInto(img, path) {
  const r = await fetch(path, { headers: headers() });
  if (!r.ok) { img.removeAttribute("src"); img.alt = "plot unavailable (HTTP " + r.status + ")"; return; }
  const url = URL.createObjectURL(await r.blob());
  if (img.dataset.url) URL.revokeObjectURL(img.dataset.url);
  img.dataset.url = url;
  img.src = url;
}

// Saves a response as a file; throws with the server's message.
export async function download(path, name) {
  const r = await fetch(path, { headers: headers() });
  if (!r.ok) throw new Error((await r.json()).error.message);
  const a = document.createElement("a");
  a.href = URL.createObjectURL(await r.blob());
  a.download = name;
  a.click();
}

// A single-use WebSocket ticket, so the token never appears in a URL.
export async function openEvents() {
  const { ticket } = await api("POST", "/api/ws-ticket");
  return new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/ws?ticket=${encodeURIComponent(ticket)}`);
}

// Signs in with a name and password: the cookie is set by the answer, the
// CSRF token kept in memory (a reload asks /api/me for it again).
export async function signIn(name, password) {
  const s = await api("POST", "/api/login", { name, password });
  auth.token = "";
  auth.csrf = s.csrf_token;
  return s;
}

// The sign-in this page's cookie stands for, if any.
export async function resumeSignIn() {
  try {
    const me = await api("GET", "/api/me");
    if (me.via !== "sign_in" && me.via !== "proxy") return null;
    auth.csrf = me.csrf_token || "";
    return me;
  } catch { return null; }
}

export async function signOut() {
  if (!auth.token) await api("POST", "/api/logout").catch(() => {});
  sessionStorage.removeItem("ilc-token");
}

// A Foxglove link for the console's live feed, with a fresh single-use ticket.
export async function foxgloveUrl() {
  const { ticket } = await api("POST", "/api/ws-ticket?for=foxglove");
  const ws = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/foxglove?ticket=${encodeURIComponent(ticket)}`;
  return { ws, app: `https://app.foxglove.dev/~/view?ds=foxglove-websocket&ds.url=${encodeURIComponent(ws)}` };
}
