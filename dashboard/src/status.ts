/** The badges and the event log. */

import { fmt } from "./format";
import { $, el } from "./dom";
import { app } from "./app";

export function badge(id: string, text: string, kind = "") {
  const b = $(id);
  b.textContent = text;
  b.className = `badge ${kind}`;
}

export const eventLog: string[] = [];
export function logEvent(e: { event: string; [k: string]: unknown }) {
  eventLog.unshift(`${new Date().toLocaleTimeString()} ${JSON.stringify(e)}`);
  eventLog.length = Math.min(eventLog.length, 50);
  const log = document.getElementById("events");
  if (log) log.replaceChildren(...eventLog.map((t) => el("div", {}, t)));
}

export function renderBadges() {
  const s = app.latest;
  const h = app.health;
  const live = app.status === "live";
  const parts: [string, string][] = [
    [`mode ${live && s ? s.mode : "–"}`, s?.mode === "fault" ? "bad" : s?.mode === "running" ? "good" : ""],
    [`cycle ${s?.cycle ?? "–"}`, ""],
  ];
  if (h) {
    const q = ["unacceptable", "bad", "ok", "perfect"][h.fri_quality] ?? "?";
    parts.push([`FRI ${q}`, h.fri_quality >= 2 ? "good" : "bad"]);
    parts.push([`missed ${h.missed_deadlines}`, h.missed_deadlines ? "warn" : "good"]);
    parts.push([`p99 ${fmt(h.wakeup?.p99_us, "µs")}`, ""]);
  }
  if (app.fault) parts.push([`fault: ${app.fault}`, "bad"]);
  $("badges").replaceChildren(...parts.map(([t, k]) => el("span", { class: `badge ${k}` }, t)));
}
