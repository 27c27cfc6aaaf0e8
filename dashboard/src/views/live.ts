/** The Live view: strip charts, the read-out, the path in two projections, drag to push. */

import uPlot from "uplot";
import { api } from "../api";
import { fmt, norm } from "../format";
import type { ModelInfo, RunInfo, Settings } from "../rest";
import { el, problem, toast } from "../dom";
import { app, hooks, SIGNALS } from "../app";
import { logEvent, renderBadges } from "../status";
import { onLeave } from "../shell";
import { loadModel } from "../robot";

export function liveView(): HTMLElement {
  const charts = el("div", { class: "charts" });
  const plots: uPlot[] = [];
  for (const sig of SIGNALS) {
    const holder = el("div", { class: "chart", "data-signal": sig.key });
    charts.append(holder);
    const series: uPlot.Series[] = [
      {},
      { label: sig.unit ? `${sig.label} (${sig.unit})` : sig.label, stroke: "#1565c0", width: 1.5 },
    ];
    if (sig.limit) series.push({ label: sig.limit, stroke: "#c62828", dash: [6, 4], width: 1 });
    plots.push(
      new uPlot(
        {
          width: 420,
          height: 150,
          series,
          scales: { x: { time: false } },
          legend: { live: false },
          cursor: { drag: { x: true, y: false } },
        },
        [[], [], ...(sig.limit ? [[]] : [])] as uPlot.AlignedData,
        holder,
      ),
    );
  }
  const windowInput = el("input", {
    type: "number",
    min: 1,
    max: 300,
    value: app.windowS,
    id: "window",
    title: "window, s",
  }) as HTMLInputElement;
  windowInput.onchange = () => {
    const v = Number(windowInput.value);
    if (v >= 1 && v <= 300) app.windowS = v;
  };
  const pause = el("button", { id: "pause" }, app.paused ? "resume" : "pause");
  pause.onclick = () => {
    app.paused = !app.paused;
    pause.textContent = app.paused ? "resume" : "pause";
  };
  const readout = el("div", { class: "readout", id: "readout" });
  const canvas = el("canvas", {
    id: "path",
    width: 820,
    height: 380,
    title: "drag the end-effector to push the simulated robot",
  }) as HTMLCanvasElement;
  setupDrag(canvas);
  // Where the end-effector is drawn in view `vi` (canvas pixels), for the browser tests.
  hooks.screen = (vi: number) => (app.latest ? projector(canvas).to(vi, app.latest.p) : null);
  const node = el(
    "section",
    { class: "live" },
    el(
      "div",
      { class: "row" },
      el("label", {}, "window (s) ", windowInput),
      pause,
      el("span", { class: "hint" }, "drag on a chart to zoom (while paused), double-click to reset"),
    ),
    el(
      "div",
      { class: "row top" },
      charts,
      el(
        "div",
        { class: "side" },
        controls(),
        readout,
        el("h3", {}, "events"),
        el("div", { id: "events", class: "events" }),
      ),
    ),
    el(
      "h3",
      {},
      "path: top (x-y) and side (x-z) views; demonstrated (grey), reference (blue), actual (black)",
    ),
    canvas,
  );
  let raf = 0;
  let frames = 0;
  const frame = () => {
    frames++;
    renderBadges();
    const s = app.latest;
    if (!app.paused) {
      const now = app.ring.lastTime();
      const data = app.ring.window(now - app.windowS, now);
      SIGNALS.forEach((sig, i) => {
        const cols: number[][] = [data[0], data[i + 1]];
        if (sig.limit) cols.push(data[0].map(() => app.limits[sig.limit as keyof typeof app.limits] ?? NaN));
        plots[i].setData(cols as uPlot.AlignedData);
      });
    }
    const live = app.status === "live" && s;
    readout.replaceChildren(
      ...[
        ["k", live ? fmt(s!.k, "N/m") : "–"],
        ["tau", live ? fmt(s!.tau, "s") : "–"],
        ["tank", live ? fmt(s!.tank, "J") : "–"],
        ["|F_ext|", live ? fmt(norm(s!.f_ext), "N") : "–"],
        ["|e|", live ? fmt(s!.err, "m") : "–"],
      ].map(([k, v]) => el("div", {}, el("span", {}, k), el("b", { "data-readout": k }, v))),
    );
    drawPath(canvas);
    raf = requestAnimationFrame(frame);
  };
  raf = requestAnimationFrame(frame);
  hooks.frames = () => frames;
  onLeave(() => {
    cancelAnimationFrame(raf);
    plots.forEach((p) => p.destroy());
  });
  logEvent({ event: "dashboard_opened" });
  return node;
}

export function controls(): HTMLElement {
  const models = el("select", { id: "model" }) as HTMLSelectElement;
  api<ModelInfo[]>("GET", "/models")
    .then((ms) => {
      models.replaceChildren(
        ...ms
          .slice()
          .reverse()
          .map((m) => el("option", { value: m.id }, `model ${m.id} (v${m.version}, ${fmt(m.tau_s, "s")})`)),
      );
    })
    .catch(() => {});
  const act = (label: string, id: string, f: () => Promise<unknown>) => {
    const b = el("button", { id }, label);
    b.onclick = async () => {
      b.disabled = true;
      try {
        await f();
        toast(`${label}: done`);
      } catch (e) {
        toast(`${label}: ${problem(e)}`, true);
      } finally {
        b.disabled = false;
      }
    };
    return b;
  };
  const auto = el("input", { type: "checkbox", id: "auto-retrain" }) as HTMLInputElement;
  api<Settings>("GET", "/settings")
    .then((s) => (auto.checked = s.auto_retrain))
    .catch(() => {});
  auto.onchange = () =>
    api("PUT", "/settings", { auto_retrain: auto.checked }).catch((e) => toast(problem(e), true));
  return el(
    "div",
    { class: "controls" },
    el(
      "div",
      {},
      models,
      act("start cycle", "start", async () => {
        const id = Number(models.value);
        if (!id) throw new Error("no model: train one under Models");
        await api("POST", `/robots/${app.robot}/cycles`, { model_id: id });
        await loadModel(id);
      }),
    ),
    el(
      "div",
      {},
      act("stop", "stop", () => api("POST", `/robots/${app.robot}/stop`)),
      act("reset fault", "reset", () => api("POST", `/robots/${app.robot}/reset`)),
    ),
    el(
      "div",
      {},
      act("teach start", "teach-start", () => api("POST", `/robots/${app.robot}/teach`, { action: "start" })),
      act("teach stop", "teach-stop", () => api("POST", `/robots/${app.robot}/teach`, { action: "stop" })),
    ),
    el(
      "div",
      {},
      act("retrain from last run", "retrain", async () => {
        const runs = await api<RunInfo[]>("GET", "/runs");
        const last = runs.filter((r) => r.robot === app.robot && r.kind === "cycle").pop();
        if (!last) throw new Error("no run of this robot yet");
        const m = await api<ModelInfo>("POST", `/runs/${last.id}/retrain`);
        models.prepend(el("option", { value: m.id }, `model ${m.id} (v${m.version}, ${fmt(m.tau_s, "s")})`));
        models.value = String(m.id);
      }),
      el("label", {}, auto, " auto-retrain"),
    ),
  );
}

// ---- path view and the virtual force

export const VIEWS = [
  { name: "top (x-y)", a: 0, b: 1 },
  { name: "side (x-z)", a: 0, b: 2 },
];

export function bounds(): { lo: number[]; hi: number[] } {
  const pts = [...app.path.demo, ...app.path.p.slice(-5000), ...(app.latest ? [app.latest.p] : [])];
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (const p of pts)
    for (let i = 0; i < 3; i++) {
      lo[i] = Math.min(lo[i], p[i]);
      hi[i] = Math.max(hi[i], p[i]);
    }
  for (let i = 0; i < 3; i++) {
    if (!Number.isFinite(lo[i])) [lo[i], hi[i]] = [-0.5, 0.5];
    const c = (lo[i] + hi[i]) / 2;
    const half = Math.max((hi[i] - lo[i]) / 2, 0.1) * 1.2;
    [lo[i], hi[i]] = [c - half, c + half];
  }
  return { lo, hi };
}

/** Screen position of point p in view v of the canvas; and back. */
export function projector(canvas: HTMLCanvasElement) {
  const { lo, hi } = bounds();
  const w = canvas.width / 2;
  const h = canvas.height;
  const scale = Math.min(
    ...VIEWS.map((v) => Math.min((w - 40) / (hi[v.a] - lo[v.a]), (h - 40) / (hi[v.b] - lo[v.b]))),
  );
  const to = (vi: number, p: number[]) => {
    const v = VIEWS[vi];
    return [vi * w + 20 + (p[v.a] - lo[v.a]) * scale, h - 20 - (p[v.b] - lo[v.b]) * scale];
  };
  const from = (vi: number, x: number, y: number) => {
    const v = VIEWS[vi];
    return [(x - vi * w - 20) / scale + lo[v.a], (h - 20 - y) / scale + lo[v.b]];
  };
  return { to, from, w };
}

export function drawPath(canvas: HTMLCanvasElement) {
  const g = canvas.getContext("2d")!;
  g.clearRect(0, 0, canvas.width, canvas.height);
  const { to, w } = projector(canvas);
  for (let vi = 0; vi < VIEWS.length; vi++) {
    g.strokeStyle = "#ddd";
    g.strokeRect(vi * w + 4, 4, w - 8, canvas.height - 8);
    g.fillStyle = "#666";
    g.font = "12px sans-serif";
    g.fillText(VIEWS[vi].name, vi * w + 10, 18);
    const line = (pts: number[][], color: string, width: number) => {
      if (pts.length < 2) return;
      g.strokeStyle = color;
      g.lineWidth = width;
      g.beginPath();
      pts.forEach((p, i) => {
        const [x, y] = to(vi, p);
        if (i === 0) g.moveTo(x, y);
        else g.lineTo(x, y);
      });
      g.stroke();
    };
    line(app.path.demo, "#bbb", 4);
    line(
      app.path.pd.filter((_, i) => i % 5 === 0),
      "#1565c0",
      1.5,
    );
    line(
      app.path.p.filter((_, i) => i % 5 === 0),
      "#111",
      1.5,
    );
    if (app.latest) {
      const [x, y] = to(vi, app.latest.p);
      g.fillStyle = app.status === "live" ? "#e65100" : "#999";
      g.beginPath();
      g.arc(x, y, 7, 0, 2 * Math.PI);
      g.fill();
      if (app.force) {
        const v = VIEWS[vi];
        const fx = app.force[v.a];
        const fy = app.force[v.b];
        g.strokeStyle = "#d81b60";
        g.lineWidth = 3;
        g.beginPath();
        g.moveTo(x, y);
        g.lineTo(x + fx * 2, y - fy * 2);
        g.stroke();
      }
    }
  }
}

/** Dragging from the end-effector pulls it with a spring: 400 N/m, at most 60 N, sent every
 * 100 ms (the bridge drops a force after 200 ms without renewal). */
export function setupDrag(canvas: HTMLCanvasElement) {
  let dragging = -1;
  let timer = 0;
  let target: number[] | null = null;
  const send = () => {
    if (!app.force) return;
    api("POST", `/robots/${app.robot}/virtual-force`, { force: app.force }).catch((e) => {
      toast(problem(e), true);
      stop();
    });
  };
  const update = (ev: MouseEvent) => {
    if (dragging < 0 || !app.latest) return;
    const r = canvas.getBoundingClientRect();
    const { from } = projector(canvas);
    const x = (ev.clientX - r.left) * (canvas.width / r.width);
    const y = (ev.clientY - r.top) * (canvas.height / r.height);
    const [a, b] = from(dragging, x, y);
    const v = VIEWS[dragging];
    target = app.latest.p.slice();
    target[v.a] = a;
    target[v.b] = b;
    const f = [0, 1, 2].map((i) => 400 * (target![i] - app.latest!.p[i]));
    const n = norm(f);
    app.force = n > 60 ? f.map((c) => (c * 60) / n) : f;
  };
  const stop = () => {
    dragging = -1;
    app.force = null;
    window.clearInterval(timer);
  };
  canvas.onmousedown = (ev) => {
    const r = canvas.getBoundingClientRect();
    const x = (ev.clientX - r.left) * (canvas.width / r.width);
    dragging = x < canvas.width / 2 ? 0 : 1;
    update(ev);
    send();
    timer = window.setInterval(send, 100);
  };
  canvas.onmousemove = update;
  canvas.onmouseup = stop;
  canvas.onmouseleave = stop;
}

// ---- gains
