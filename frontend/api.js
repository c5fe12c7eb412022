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

// A GET that may answer 204: the body (null for 204) and, for 204, how many seconds the server
// says to wait before asking again (Retry-After; null when it is simply empty).
export async function apiMaybe(path) {
  const r = await fetch(`/api${path}`, { headers: { Authorization: `Bearer ${getToken()}` } });
  if (r.status === 204) {
    const wait = Number(r.headers.get("Retry-After"));
    return { data: null, retryAfter: Number.isFinite(wait) && wait > 0 ? wait : null };
  }
  const data = r.headers.get("content-type")?.includes("json") ? await r.json() : await r.text();
  if (!r.ok) {
    const detail = typeof data === "object" && data ? data.detail : data;
    throw new ApiError(r.status, typeof detail === "string" ? detail : JSON.stringify(detail));
  }
  return { data, retryAfter: null };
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
// The cache keeps the newest MEDIA_KEEP; older ones are released unless a player or image on the
// page still shows them (a long session would otherwise hold every clip it ever played).
const mediaCache = new Map(); // key -> Promise of an object URL
const mediaUrls = new Map(); // key -> the object URL, once fetched
const MEDIA_KEEP = 120;

function trimMedia() {
  if (mediaCache.size <= MEDIA_KEEP) return;
  const inUse = new Set([...document.querySelectorAll("video[src], img[src]")].map((e) => e.getAttribute("src")));
  for (const key of [...mediaCache.keys()]) {
    if (mediaCache.size <= MEDIA_KEEP) break;
    const url = mediaUrls.get(key);
    if (url === undefined || inUse.has(url)) continue; // still on its way, or on screen
    mediaCache.delete(key);
    mediaUrls.delete(key);
    URL.revokeObjectURL(url);
  }
}

function fetchMedia(key, path, what) {
  if (!mediaCache.has(key)) {
    const url = fetch(path, { headers: { Authorization: `Bearer ${getToken()}` } }).then(async (r) => {
      if (!r.ok) throw new ApiError(r.status, `no ${what}`);
      const made = URL.createObjectURL(await r.blob());
      mediaUrls.set(key, made);
      return made;
    });
    url.catch(() => mediaCache.delete(key));
    mediaCache.set(key, url);
    trimMedia();
  }
  return mediaCache.get(key);
}

export function media(segmentId, kind) {
  return fetchMedia(`${kind}:${segmentId}`, `/api/segments/${segmentId}/${kind}`, `${kind} for segment ${segmentId}`);
}

// A whole demo's clip (the annotator's lead-in playback), fetched once into an object URL.
export function demoMedia(demoId) {
  return fetchMedia(`demo:${demoId}`, `/api/demos/${demoId}/clip`, `clip for demo ${demoId}`);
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
