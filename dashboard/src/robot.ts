/** The selected robot: its list, its stream, its limits and model. */

import { api, streamUrl } from "./api";
import { fmt, norm } from "./format";
import type { DemonstrationFull, ModelFull, RobotDetail, RobotSummary } from "./rest";
import { RobotStream, type Status } from "./stream";
import { $, el, toast } from "./dom";
import { app, LATENCIES } from "./app";
import { pathError } from "./timing";
import { badge, logEvent } from "./status";
import { current, show } from "./shell";

export async function refreshRobots() {
  const sel = $("robot") as HTMLSelectElement;
  try {
    const robots = await api<RobotSummary[]>("GET", "/robots");
    const live = robots.filter((r) => r.alive);
    const ids = live.map((r) => r.id);
    const chosen = sel.value;
    // Every live robot with its mode; the list is rebuilt only when that text changes (a
    // rebuilt <select> closes under the user's pointer).
    const labels = live.map((r) => `${r.id} (${r.mode ?? "no state yet"})`);
    const now = [...sel.options].map((o) => o.textContent);
    if (labels.join("\n") !== now.join("\n")) {
      sel.replaceChildren(...live.map((r, i) => el("option", { value: r.id }, labels[i])));
      if (ids.includes(chosen)) sel.value = chosen;
    }
    if (sel.value && sel.value !== app.robot) switchRobot(sel.value);
    if (!ids.length) badge("conn", "no robot", "warn");
  } catch {
    badge("conn", "server unreachable", "bad");
  }
}

/** Selects robot `id` and redraws the view on screen for it (the Live view reads the app's
 * state every frame and needs no redraw). */
export function switchRobot(id: string) {
  selectRobot(id);
  if (current !== "live") show(current);
}

export function selectRobot(id: string) {
  app.robot = id;
  app.gains = null;
  app.latest = null;
  app.path.demo = [];
  app.stream?.close();
  app.ring.clear();
  app.path.p = [];
  app.path.pd = [];
  app.stream = new RobotStream(
    () => streamUrl(id, 100),
    onMessage,
    (s) => {
      app.status = s;
      const kinds: Record<Status, string> = {
        live: "good",
        stale: "warn",
        reconnecting: "bad",
        connecting: "warn",
      };
      const text: Record<Status, string> = {
        live: "live",
        stale: "no data (stale)",
        reconnecting: "reconnecting…",
        connecting: "connecting…",
      };
      badge("conn", text[s], kinds[s]);
      if (s === "reconnecting") toast("Lost the live stream; reconnecting", true);
    },
  );
  loadLimits();
}

export async function loadLimits() {
  try {
    const g = await api<Record<string, Record<string, unknown>>>("GET", `/robots/${app.robot}/gains`);
    app.gains = g;
    app.limits.k_max = g.stiffness.k_max as number;
    app.limits.tank_max = g.tank.max as number;
    app.limits.k_r_max = (g.rotation?.k_max as number | undefined) ?? NaN;
  } catch {
    /* shown by the gains view */
  }
  try {
    const r = await api<RobotDetail>("GET", `/robots/${app.robot}`);
    if (r.model_id) await loadModel(r.model_id);
  } catch {
    /* not yet */
  }
}

export async function loadModel(id: number) {
  app.modelId = id;
  const m = await api<ModelFull>("GET", `/models/${id}`);
  app.limits.tau_s = m.tau_s;
  if (m.demonstration_id) {
    const d = await api<DemonstrationFull>("GET", `/demonstrations/${m.demonstration_id}`);
    app.path.demo = d.p.filter((_, i) => i % 10 === 0);
  } else app.path.demo = [];
}

export function onMessage(m: import("./stream").Message) {
  if (m.type === "state") {
    const s = m.data;
    app.latest = s;
    app.lastSampleAt = performance.now();
    const { along, normal } = pathError(s.p, s.p_d, s.v_d);
    // In the order of COLUMNS (app.ts); lengths in mm.
    app.ring.push(s.t, [
      s.k,
      s.tau,
      s.xi,
      along * 1000,
      normal * 1000,
      s.tank,
      s.x,
      s.err * 1000,
      norm(s.f_ext),
      s.beta,
      s.k_r ?? 0,
      ((s.err_r ?? 0) * 180) / Math.PI,
    ]);
    if (s.mode === "running" || s.mode === "teach") {
      app.path.p.push(s.p);
      app.path.pd.push(s.p_d);
      if (app.path.p.length > 20000) {
        app.path.p.splice(0, 5000);
        app.path.pd.splice(0, 5000);
      }
    }
    if (s.stamp_ns) {
      app.drawLatency.push(Date.now() - s.stamp_ns / 1e6);
      if (app.drawLatency.length > LATENCIES) app.drawLatency.splice(0, app.drawLatency.length - LATENCIES);
    }
  } else if (m.type === "health") {
    app.health = m.data;
  } else {
    const e = m.data;
    if (e.event === "faulted") {
      const f = e.fault;
      app.fault = f
        ? Object.entries(f)
            .map(([k, v]) => `${k}: ${typeof v === "number" ? fmt(v) : v}`)
            .join(", ")
        : "fault";
    }
    if (e.event === "fault_reset") app.fault = "";
    if (e.event === "link_interrupted")
      toast(`The robot's controller took the idle arm back (${e.reason}); command mode asked for again`);
    if (e.event === "cycle_started") {
      app.path.p = [];
      app.path.pd = [];
    }
    if (e.event === "run_stored") {
      toast(`Run ${e.run_id} stored (cycle ${e.cycle})`);
      if (current === "runs") show("runs");
    }
    if (e.event === "model_retrained")
      toast(`Model ${e.model_id} (version ${e.version}) retrained from run ${e.run_id}`);
    if (e.event === "model_swapped" || e.event === "cycle_started") loadLimits();
    logEvent(e);
  }
}
