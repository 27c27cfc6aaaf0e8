/** DOM helpers: elements from data (never from HTML strings), toasts, problems as text. */

import { ApiError } from "./api";

export type Child = Node | string | null | undefined | false;

/** What `el` takes as attributes: values, or handlers for the `on...` keys. */
export type Attrs = Record<string, string | number | boolean | null | undefined | ((ev: Event) => unknown)>;

/** An element; text children become text nodes (user strings are never parsed as HTML). */
export function el<K extends keyof HTMLElementTagNameMap>(
  tag: K,
  attrs: Attrs = {},
  ...children: Child[]
): HTMLElementTagNameMap[K] {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (typeof v === "function") e.addEventListener(k.slice(2).toLowerCase(), v);
    else if (k === "class") e.className = String(v);
    else e.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children) if (c !== null && c !== undefined && c !== false) e.append(c);
  return e;
}

export const $ = (id: string) => document.getElementById(id)!;

export function toast(text: string, error = false) {
  const t = $("toast");
  t.textContent = text;
  t.className = error ? "show error" : "show";
  window.setTimeout(() => (t.className = ""), 4000);
}

export function problem(e: unknown): string {
  return e instanceof ApiError ? e.message : String(e);
}
