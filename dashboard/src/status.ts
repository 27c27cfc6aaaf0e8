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

/** What the "missed" badge counts, on hover. */
export const MISSED =
  "Missed deadlines: control periods whose command left after the period's deadline (1 ms at 1 kHz), " +
  "counted since the bridge started (health.missed_deadlines). The loop carries on with the next " +
  "period's measurement; a miss is not a fault. On a real-time kernel with SCHED_FIFO there should be " +
  "none; on a shared or virtual machine without real-time scheduling a few per second are usual " +
  "(docs/benchmarks.md). What stops the arm is the link: 10 FRI measurements missed in a row (docs/safety.md).";

let shown = "";

export function renderBadges() {
  const s = app.latest;
  const h = app.health;
  const live = app.status === "live";
  const parts: [string, string, string?][] = [
    [`mode ${live && s ? s.mode : "–"}`, s?.mode === "fault" ? "bad" : s?.mode === "running" ? "good" : ""],
    [`cycle ${s?.cycle ?? "–"}`, ""],
  ];
  if (h) {
    const q = ["unacceptable", "bad", "ok", "perfect"][h.fri_quality] ?? "?";
    parts.push([`FRI ${q}`, h.fri_quality >= 2 ? "good" : "bad"]);
    parts.push([`missed ${h.missed_deadlines}`, h.missed_deadlines ? "warn" : "good", MISSED]);
    parts.push([`p99 ${fmt(h.wakeup?.p99_us, "µs")}`, ""]);
  }
  if (app.fault) parts.push([`fault: ${app.fault}`, "bad"]);
  // Rebuilt only when a text changes, so that a badge's explanation stays up while hovered.
  const key = parts.map(([t, k]) => `${t}|${k}`).join("\n");
  if (key === shown) return;
  shown = key;
  $("badges").replaceChildren(
    ...parts.map(([t, k, title]) =>
      el("span", { class: `badge ${k}`, title, "data-badge": t.split(" ")[0] }, t),
    ),
  );
}
