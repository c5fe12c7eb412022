// The REST API as the app uses it: bearer token, JSON, errors as exceptions with the server's message.

const TOKEN_KEY = "phirl.token";

export function getToken() {
  return localStorage.getItem(TOKEN_KEY);
}

export function setToken(token) {
  if (token) localStorage.setItem(TOKEN_KEY, token);
  else localStorage.removeItem(TOKEN_KEY);
}

export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

export async function api(path, { method = "GET", body, headers = {} } = {}) {
  const init = { method, headers: { Authorization: `Bearer ${getToken()}`, ...headers } };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const r = await fetch(`/api${path}`, init);
  if (r.status === 204) return null;
  const data = r.headers.get("content-type")?.includes("json") ? await r.json() : await r.text();
  if (!r.ok) {
    const detail = typeof data === "object" && data ? data.detail : data;
    throw new ApiError(r.status, typeof detail === "string" ? detail : JSON.stringify(detail));
  }
  return data;
}

// Every row of a paged list: follows the X-Next-After cursor the server sets while rows remain.
export async function apiAll(path) {
  const rows = [];
  let after = null;
  do {
    const sep = path.includes("?") ? "&" : "?";
    const r = await fetch(`/api${path}${after === null ? "" : `${sep}after=${after}`}`, {
      headers: { Authorization: `Bearer ${getToken()}` },
    });
    const data = await r.json();
    if (!r.ok) throw new ApiError(r.status, typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail));
    rows.push(...data);
    after = r.headers.get("X-Next-After");
  } while (after !== null);
  return rows;
}

// Media need the token too, so they are fetched into object URLs (which also preloads them).
const mediaCache = new Map();

export function media(segmentId, kind) {
  const key = `${kind}:${segmentId}`;
  if (!mediaCache.has(key)) {
    const url = fetch(`/api/segments/${segmentId}/${kind}`, {
      headers: { Authorization: `Bearer ${getToken()}` },
    }).then(async (r) => {
      if (!r.ok) throw new ApiError(r.status, `no ${kind} for segment ${segmentId}`);
      return URL.createObjectURL(await r.blob());
    });
    url.catch(() => mediaCache.delete(key));
    mediaCache.set(key, url);
  }
  return mediaCache.get(key);
}

// A whole demo's clip (the annotator's lead-in playback), fetched once into an object URL.
export function demoMedia(demoId) {
  const key = `demo:${demoId}`;
  if (!mediaCache.has(key)) {
    const url = fetch(`/api/demos/${demoId}/clip`, { headers: { Authorization: `Bearer ${getToken()}` } }).then(
      async (r) => {
        if (!r.ok) throw new ApiError(r.status, `no clip for demo ${demoId}`);
        return URL.createObjectURL(await r.blob());
      },
    );
    url.catch(() => mediaCache.delete(key));
    mediaCache.set(key, url);
  }
  return mediaCache.get(key);
}

// Sign-in shared by both pages: a "#token=" link (a fragment: the server, its logs and Referer
// headers never see it; older "?token=" links still work) is stored and dropped from the address
// bar, so it stays out of the history and of screenshots; the form and the sign-out button.
export function takeTokenFromUrl() {
  const params = new URLSearchParams(location.search);
  const fragment = new URLSearchParams(location.hash.slice(1));
  const token = fragment.get("token") || params.get("token");
  if (!token) return;
  setToken(token);
  params.delete("token");
  fragment.delete("token");
  const query = params.size ? `?${params}` : "";
  const hash = fragment.size ? `#${fragment}` : "";
  history.replaceState(null, "", `${location.pathname}${query}${hash}`);
}

export function wireSignIn(start) {
  document.getElementById("sign-in").addEventListener("submit", (e) => {
    e.preventDefault();
    setToken(document.getElementById("token").value.trim());
    start();
  });
  document.getElementById("sign-out").addEventListener("click", () => {
    setToken(null);
    location.reload();
  });
}
