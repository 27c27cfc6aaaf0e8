/** Pushing the arm from the browser, on every backend: a spring from the end-effector to the
 * point a drag holds, sent through the server as the remote operator's force (`teleop`,
 * docs/teleop.md) at the display rate while the drag lasts, and ended at once on release. Idle
 * the arm jogs towards the point; during a cycle it yields as to a second person. */

import { api } from "./api";
import { RENEW_MS, springForce } from "./spring";
import { app } from "./app";
import { problem, toast } from "./dom";

let timer = 0;
let target: number[] | null = null;

/** Sends one operator force; a refusal is shown, then rejects (the caller stops sending). */
export function sendOperatorForce(force: number[]): Promise<unknown> {
  return api("POST", `/robots/${app.robot}/teleop`, { force }).catch((e) => {
    toast(problem(e), true);
    throw e;
  });
}

function send(force: number[]): Promise<unknown> {
  return sendOperatorForce(force).catch(() => endPush(false));
}

function renew() {
  if (!target || !app.latest) return;
  app.force = springForce(target, app.latest.p);
  send(app.force);
}

/** Starts (or moves) the push: the spring now pulls towards `to`. */
export function pushTowards(to: number[]) {
  target = to;
  if (!timer) {
    renew();
    timer = window.setInterval(renew, RENEW_MS);
  } else if (app.latest) app.force = springForce(target, app.latest.p);
}

/** The point the push pulls towards, if one is under way. */
export function pushTarget(): number[] | null {
  return target;
}

/** Ends the push; with `tell`, sends a zero force so that it ends now, not at its expiry. */
export function endPush(tell = true): void {
  const was = timer !== 0;
  window.clearInterval(timer);
  timer = 0;
  target = null;
  app.force = null;
  if (was && tell) {
    app.releasedAt = app.latest?.t ?? null;
    send([0, 0, 0]);
  }
}
