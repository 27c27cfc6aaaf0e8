/** The REST API: JSON in and out; a refused request throws an ApiError with the problem. */

import type { Problem, Session } from "./rest";

export class ApiError extends Error {
  constructor(
    public status: number,
    public detail: string,
    public field?: string,
  ) {
    super(field ? `${detail} (${field})` : detail);
  }
}

// Earlier versions kept the token in the page (localStorage, then sessionStorage).
const TOKEN_KEY = "phri.token";

/**
 * Signs in with the API token: the server answers a session cookie (HttpOnly, SameSite=Strict,
 * Secure over TLS) that stands for the token until it expires (`http.session_s`). The token
 * itself is sent once, in a header, and kept nowhere: the page cannot read its cookie either.
 */
export async function signIn(t: string): Promise<Session> {
  sessionStorage.removeItem(TOKEN_KEY);
  localStorage.removeItem(TOKEN_KEY);
  const r = await fetch("/api/session", {
    method: "POST",
    headers: { Authorization: `Bearer ${t.trim()}` },
  });
  const json: unknown = await r.json().catch(() => null);
  if (!r.ok) {
    const p = (json ?? {}) as Partial<Problem>;
    throw new ApiError(r.status, p.detail ?? `${r.status} ${r.statusText}`, p.field ?? undefined);
  }
  return json as Session;
}

/** Whether this page has a valid session (its cookie is not readable from here). */
export async function signedIn(): Promise<boolean> {
  const r = await fetch("/api/session");
  return r.ok;
}

/** Ends the session and clears its cookie. */
export async function signOut(): Promise<void> {
  await fetch("/api/session", { method: "DELETE" });
}

/** One request; `T` is the answer's type from `rest.ts` (generated from the OpenAPI document). */
export async function api<T>(
  method: string,
  path: string,
  body?: unknown,
  contentType = "application/json",
): Promise<T> {
  // The session's cookie goes with every request of this origin; no token is kept here.
  const headers: Record<string, string> = {};
  let payload: BodyInit | undefined;
  if (body !== undefined) {
    headers["Content-Type"] = contentType;
    payload = typeof body === "string" ? body : JSON.stringify(body);
  }
  const r = await fetch(`/api${path}`, { method, headers, body: payload });
  const text = await r.text();
  let json: unknown = null;
  try {
    json = text ? JSON.parse(text) : null;
  } catch {
    json = null;
  }
  if (!r.ok) {
    const p = (json ?? {}) as Partial<Problem>;
    throw new ApiError(r.status, p.detail ?? `${r.status} ${r.statusText}`, p.field ?? undefined);
  }
  return json as T;
}

/**
 * `/api<path>` with `query`: what a browser opens by URL (a WebSocket, a download) carries the
 * session's cookie like any request, so no token or ticket goes into a URL.
 */
export function ticketed(path: string, query = ""): string {
  const full = `/api${path}`;
  return query ? `${full}?${query}` : full;
}

/** The stream's URL, with a fresh ticket: ask again for every connection. */
export async function streamUrl(robot: string, hz: number): Promise<string> {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const path = ticketed(`/robots/${encodeURIComponent(robot)}/stream`, `hz=${hz}`);
  return `${proto}://${location.host}${path}`;
}

/** Downloads `/api<path>` (a run's CSV or MCAP) as `name`, through a ticket. */
export async function download(path: string, name: string): Promise<void> {
  const a = document.createElement("a");
  a.href = ticketed(path);
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
}
