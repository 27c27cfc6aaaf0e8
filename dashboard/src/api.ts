/** The REST API: JSON in and out; a refused request throws an ApiError with the problem. */

import type { Problem } from "./rest";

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

export function token(): string {
  return localStorage.getItem(TOKEN_KEY) ?? "";
}

export function setToken(t: string) {
  localStorage.setItem(TOKEN_KEY, t.trim());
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

export function streamUrl(robot: string, hz: number): string {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const t = token();
  const q = `hz=${hz}` + (t ? `&access_token=${encodeURIComponent(t)}` : "");
  return `${proto}://${location.host}/api/robots/${encodeURIComponent(robot)}/stream?${q}`;
}
