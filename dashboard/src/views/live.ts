/** The Live view: strip charts, the read-out, the arm in 3-D, the path in two projections;
 * dragging the end-effector in either pushes the arm as a remote operator (docs/teleop.md). */

import uPlot from "uplot";
import { api } from "../api";
import { fmt, norm } from "../format";
import type { ModelInfo, RunInfo, Settings } from "../rest";
import { el, problem, toast } from "../dom";
import { app, CHARTS, hooks } from "../app";
import type { State } from "../stream";
import { endPush, pushTarget, pushTowards, sendOperatorForce } from "../push";
import { watchGamepad, type PadStatus } from "../gamepad";
import { Scene3D } from "../scene3d";
import { boundsOf, drawViews, projector, VIEWS, type Bounds, type Layer } from "../paths2d";
import { explainTiming, pathError } from "../timing";
import { logEvent, renderBadges } from "../status";
import { onLeave } from "../shell";
import { loadModel } from "../robot";
import { envelope } from "../ring";

/** A chart's width, px, and the buckets its window is reduced to (about its plot area). */
const CHART_WIDTH = 420;
const CHART_BUCKETS = 360;
/** The 3-D view's frame rate, at most. */
const ARM3D_HZ = 30;

export function liveView(): HTMLElement {
  const charts = el("div", { class: "charts" });
  const plots: uPlot[] = [];
  const why = el("p", { class: "hint why", id: "timing-why" });
  for (const chart of CHARTS) {
    const holder = el("div", { class: "chart", "data-signal": chart.key });
    if (chart.timing) holder.classList.add("timing");
    charts.append(holder);
    const unit = chart.unit ? ` (${chart.unit})` : "";
    const series: uPlot.Series[] = [
      {},
      ...chart.series.map((s) => ({ label: `${s.label}${unit}`, stroke: s.color, width: 1.5 })),
    ];
    if (chart.limit) series.push({ label: chart.limit, stroke: "#c62828", dash: [6, 4], width: 1 });
    plots.push(
      new uPlot(
        {
          width: CHART_WIDTH,
          height: 150,
          series,
          scales: { x: { time: false } },
          // The axis in the chart's own unit, never rounded away (mm, not "0.001 m").
          axes: [{}, { values: (_u, ticks) => ticks.map((v) => fmt(v)), size: 56 }],
          legend: { live: false },
          cursor: { drag: { x: true, y: false } },
        },
        series.map(() => []) as unknown as uPlot.AlignedData,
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
  const cells = READOUT.map(([k]) => el("b", { "data-readout": k }, "–"));
  readout.append(...READOUT.map(([k], i) => el("div", {}, el("span", {}, k), cells[i])));
  const canvas = el("canvas", {
    id: "path",
    width: 820,
    height: 380,
    title:
      "drag the end-effector: idle the arm jogs towards the pointer, during a cycle it yields as to a person",
  }) as HTMLCanvasElement;
  setupDrag(canvas);
  const pad = el("p", { class: "hint", id: "gamepad" }, padText(null));
  let padPushing = false;
  const stopPad = watchGamepad(
    sendOperatorForce,
    () => pushTarget() !== null,
    (st) => {
      const text = padText(st);
      if (pad.textContent !== text) pad.textContent = text;
      // The pad's force is drawn as a drag's is; a drag draws its own.
      if (st?.force) app.force = st.force;
      else if (padPushing && pushTarget() === null) app.force = null;
      padPushing = Boolean(st?.force);
    },
  );
  // Where the end-effector is drawn in view `vi` (canvas pixels), for the browser tests.
  hooks.screen = (vi: number, p?: ArrayLike<number>) =>
    app.latest ? projector(canvas, liveBounds()).to(vi, p ?? app.latest.p) : null;
  const view3d = armView();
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
      el("div", {}, charts, why),
      el(
        "div",
        { class: "side" },
        controls(),
        readout,
        pad,
        el("h3", {}, "events"),
        el("div", { id: "events", class: "events" }),
      ),
    ),
    el(
      "h3",
      {},
      "the arm in 3-D: demonstrated (grey), reference (blue), actual (black); drag to orbit, wheel to zoom, drag the orange ball to push",
    ),
    view3d.node,
    el(
      "h3",
      {},
      "path: top (x-y) and side (x-z) views; demonstrated (grey), reference (blue), actual (black)",
    ),
    canvas,
  );
  let raf = 0;
  let frames = 0;
  let explained = "";
  // Where a frame's time goes, ms summed over the frames (the benchmark reports it).
  const cost = { charts: 0, arm3d: 0, paths: 0 };
  let t = 0;
  const lap = (part: keyof typeof cost) => {
    const now = performance.now();
    cost[part] += now - t;
    t = now;
  };
  const frame = () => {
    frames++;
    renderBadges();
    const s = app.latest;
    t = performance.now();
    if (!app.paused) {
      const now = app.ring.lastTime();
      // About two points per pixel of a chart's width: a 30 s window at 100 Hz is 3000
      // samples, and drawing them all costs more than the rest of the frame.
      const data = envelope(app.ring.window(now - app.windowS, now), CHART_BUCKETS);
      let col = 1;
      CHARTS.forEach((chart, i) => {
        const cols: ArrayLike<number>[] = [data[0]];
        for (let j = 0; j < chart.series.length; j++) cols.push(data[col++]);
        if (chart.limit) {
          const lim = app.limits[chart.limit];
          cols.push(data[0].map(() => lim ?? NaN));
        }
        plots[i].setData(cols as uPlot.AlignedData);
      });
    }
    lap("charts");
    const text = explainTiming(app.gains?.timing as Record<string, unknown> | undefined);
    if (text !== explained) {
      explained = text;
      why.textContent = `What drives tau: ${text}`;
      charts.querySelectorAll(".timing").forEach((c) => c.setAttribute("title", text));
    }
    const live = app.status === "live" && s ? s : null;
    READOUT.forEach(([, f], i) => {
      const v = live ? f(live) : "–";
      if (cells[i].textContent !== v) cells[i].textContent = v;
    });
    t = performance.now();
    view3d.draw();
    lap("arm3d");
    drawPath(canvas);
    lap("paths");
    raf = requestAnimationFrame(frame);
  };
  raf = requestAnimationFrame(frame);
  hooks.frames = () => frames;
  hooks.frameCost = () => ({ ...cost });
  onLeave(() => {
    cancelAnimationFrame(raf);
    endPush();
    stopPad();
    plots.forEach((p) => p.destroy());
    view3d.dispose();
  });
  logEvent({ event: "dashboard_opened" });
  return node;
}

/** The gamepad's line under the read-out. */
function padText(s: PadStatus | null): string {
  if (!s)
    return "gamepad: none seen (connect one and press a button; then hold L1 or R1 and move the sticks to push)";
  const what = s.force
    ? `pushing ${fmt(norm(s.force), "N")}`
    : s.deadman
      ? "deadman held"
      : "hold L1 or R1 to push";
  return `gamepad ${s.id}: ${what}`;
}

/** The read-out: a name and its text from a live state. */
const READOUT: [string, (s: State) => string][] = [
  ["k", (s) => fmt(s.k, "N/m")],
  ["tau", (s) => fmt(s.tau, "s")],
  ["xi", (s) => fmt(s.xi)],
  ["tank", (s) => fmt(s.tank, "J")],
  ["|F_ext|", (s) => fmt(norm(s.f_ext), "N")],
  ["|e|", (s) => fmt(s.err * 1000, "mm")],
  ["along path", (s) => fmt(pathError(s.p, s.p_d, s.v_d).along * 1000, "mm")],
];

/** The Live view's 3-D scene: the arm at the latest joint angles, this cycle's paths and the
 * demonstration, the reference point, the force; dragging the end-effector pushes the arm. */
function armView(): { node: HTMLElement; draw: () => void; dispose: () => void } {
  const canvas = el("canvas", { id: "arm3d", width: 820, height: 460 }) as HTMLCanvasElement;
  let scene: Scene3D;
  try {
    scene = new Scene3D(canvas, { arm: true });
  } catch (e) {
    hooks.arm3d = () => null;
    const reason = `the 3-D view needs WebGL, which this browser refused: ${e instanceof Error ? e.message : e}`;
    return {
      node: el("p", { class: "err", id: "arm3d-missing" }, reason),
      draw: () => {},
      dispose: () => {},
    };
  }
  hooks.arm3d = () => scene;
  let drawn = { p: -1, pd: -1, demo: null as number[][] | null };
  let dragging = false;
  // In the capture phase: before OrbitControls' own listener, which must not start an orbit.
  canvas.addEventListener(
    "pointerdown",
    (ev) => {
      const s = app.latest;
      if (!s || !scene.hits("handle", ev.clientX, ev.clientY)) return;
      dragging = true;
      scene.controls.enabled = false;
      canvas.setPointerCapture(ev.pointerId);
      const to = scene.onViewPlane(ev.clientX, ev.clientY, s.p);
      if (to) pushTowards(to);
    },
    { capture: true },
  );
  canvas.addEventListener("pointermove", (ev) => {
    if (!dragging) return;
    // The plane through the point held, facing the camera: the pointer moves the point in it.
    const held = pushTarget() ?? app.latest?.p;
    const to = held && scene.onViewPlane(ev.clientX, ev.clientY, held);
    if (to) pushTowards(to);
  });
  const release = () => {
    if (!dragging) return;
    dragging = false;
    scene.controls.enabled = true;
    endPush();
  };
  canvas.addEventListener("pointerup", release);
  canvas.addEventListener("pointercancel", release);
  canvas.addEventListener("lostpointercapture", release);
  // At most ARM3D_HZ: RViz's default frame rate, enough for an arm that moves at hand speed,
  // and without a GPU the scene costs more than the rest of the page.
  let lastDraw = -Infinity;
  const draw = () => {
    const now = performance.now();
    // 2 ms of slack: on a 60 Hz display every other frame draws, not every third.
    if (now - lastDraw < 1000 / ARM3D_HZ - 2) return;
    lastDraw = now;
    const s = app.latest;
    if (s?.q) scene.setArm(s.q, s.p);
    // Paths are redrawn only when they changed: the executed and desired paths grow, the
    // demonstration changes with the model.
    if (app.path.p.length !== drawn.p) scene.setPath("executed", app.path.p, 0x111111, 5);
    if (app.path.pd.length !== drawn.pd) scene.setPath("desired", app.path.pd, 0x1565c0, 5);
    if (app.path.demo !== drawn.demo) scene.setPath("demonstrated", app.path.demo, 0x9e9e9e, 1, 0.8);
    drawn = { p: app.path.p.length, pd: app.path.pd.length, demo: app.path.demo };
    scene.setMarker("reference", s ? s.p_d : null, 0x1565c0, 0.012);
    // The grab handle: over the flange, larger than the last link, never hidden by it.
    scene.setMarker("handle", s ? s.p : null, app.status === "live" ? 0xd84315 : 0x999999, 0.075, 0.45, true);
    scene.setMarker("target", pushTarget(), 0xd81b60, 0.01);
    // The force the person (here: the drag) applies as it is measured, and the drag's spring.
    scene.setForce(s ? s.p : null, app.force ?? (s ? s.f_ext : null));
    scene.render();
  };
  return {
    node: el("div", { class: "arm3d" }, canvas),
    draw,
    dispose: () => {
      release();
      scene.dispose();
      hooks.arm3d = () => null;
    },
  };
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

// ---- path view and the operator's drag

/** The box the Live view's projections show: the demonstration, this cycle, the arm. */
function liveBounds(): Bounds {
  return boundsOf([...app.path.demo, ...app.path.p.slice(-5000), ...(app.latest ? [app.latest.p] : [])]);
}

export function drawPath(canvas: HTMLCanvasElement) {
  const layers: Layer[] = [
    { points: app.path.demo, color: "#bbb", width: 4 },
    { points: app.path.pd, color: "#1565c0", width: 1.5, stride: 5 },
    { points: app.path.p, color: "#111", width: 1.5, stride: 5 },
  ];
  drawViews(canvas, liveBounds(), layers, (g, vi, to) => {
    if (!app.latest) return;
    const [x, y] = to(vi, app.latest.p);
    g.fillStyle = app.status === "live" ? "#e65100" : "#999";
    g.beginPath();
    g.arc(x, y, 7, 0, 2 * Math.PI);
    g.fill();
    if (app.force) {
      const v = VIEWS[vi];
      g.strokeStyle = "#d81b60";
      g.lineWidth = 3;
      g.beginPath();
      g.moveTo(x, y);
      g.lineTo(x + app.force[v.a] * 2, y - app.force[v.b] * 2);
      g.stroke();
    }
  });
}

/** Dragging from the end-effector pulls it with push.ts's spring towards the pointer, in the
 * plane of the view the drag started in. */
export function setupDrag(canvas: HTMLCanvasElement) {
  let dragging = -1;
  // The projection the drag started in, held while it lasts: the view's bounds follow the arm,
  // and a pointer held still must not map to a point that runs ahead of it.
  let held: ReturnType<typeof projector> | null = null;
  const update = (ev: MouseEvent) => {
    if (dragging < 0 || !app.latest || !held) return;
    const r = canvas.getBoundingClientRect();
    const { from } = held;
    const x = (ev.clientX - r.left) * (canvas.width / r.width);
    const y = (ev.clientY - r.top) * (canvas.height / r.height);
    const [a, b] = from(dragging, x, y);
    const v = VIEWS[dragging];
    const target = app.latest.p.slice();
    target[v.a] = a;
    target[v.b] = b;
    pushTowards(target);
  };
  const stop = () => {
    if (dragging < 0) return;
    dragging = -1;
    held = null;
    endPush();
  };
  canvas.onmousedown = (ev) => {
    const r = canvas.getBoundingClientRect();
    const x = (ev.clientX - r.left) * (canvas.width / r.width);
    dragging = x < canvas.width / 2 ? 0 : 1;
    held = projector(canvas, liveBounds());
    update(ev);
  };
  canvas.onmousemove = update;
  canvas.onmouseup = stop;
  canvas.onmouseleave = stop;
}
