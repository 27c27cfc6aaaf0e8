/** The REST API: JSON in and out; a refused request throws an ApiError with the problem. */

import type { Problem, Ticket } from "./rest";

export class ApiError extends Error {
  constructor(
    public status: number,
    public detail: string,
    public field?: string,
  ) {
    super(field ? `${detail} (${field})` : detail);
  }
}

const TOKEN_KEY = "phri.token";

/** The API token: this tab's only (sessionStorage), never in a URL the server sees. */
export function token(): string {
  return sessionStorage.getItem(TOKEN_KEY) ?? "";
}

export function setToken(t: string) {
  sessionStorage.setItem(TOKEN_KEY, t.trim());
  // Earlier versions kept it in localStorage, for every tab and page of the origin.
  localStorage.removeItem(TOKEN_KEY);
}

/** One request; `T` is the answer's type from `rest.ts` (generated from the OpenAPI document). */
export async function api<T>(
  method: string,
  path: string,
  body?: unknown,
  contentType = "application/json",
): Promise<T> {
  const headers: Record<string, string> = {};
  const t = token();
  if (t) headers["Authorization"] = `Bearer ${t}`;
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
 * `/api<path>` with a single-use ticket (`POST /api/tickets`) when a token is set: what a
 * browser opens by URL (a WebSocket, a download) cannot carry the header, and the token
 * itself never goes into a URL. Without a token (reads open on loopback) the plain path.
 */
export async function ticketed(path: string, query = ""): Promise<string> {
  const full = `/api${path}`;
  const params = new URLSearchParams(query);
  if (token()) {
    const t = await api<Ticket>("POST", "/tickets", { path: full });
    params.set("ticket", t.ticket);
  }
  const q = params.toString();
  return q ? `${full}?${q}` : full;
}

/** The stream's URL, with a fresh ticket: ask again for every connection. */
export async function streamUrl(robot: string, hz: number): Promise<string> {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const path = await ticketed(`/robots/${encodeURIComponent(robot)}/stream`, `hz=${hz}`);
  return `${proto}://${location.host}${path}`;
}

/** Downloads `/api<path>` (a run's CSV or MCAP) as `name`, through a ticket. */
export async function download(path: string, name: string): Promise<void> {
  const a = document.createElement("a");
  a.href = await ticketed(path);
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
}
