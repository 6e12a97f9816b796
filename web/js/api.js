// The REST client: every call carries the bearer token; a failed call throws
// an Error with the server's message and the HTTP status.

export const auth = { token: sessionStorage.getItem("ilc-token") || "" };

const headers = () => ({ Authorization: "Bearer " + auth.token });

export async function api(method, path, body) {
  const opts = { method, headers: headers() };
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
