import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";
import "./style.css";
import { api, ApiError, setToken, streamUrl, token } from "./api";
import { duration, fmt, norm } from "./format";
import { flatten, GAINS, parseValue, setPath, type Gains } from "./gains";
import { Ring } from "./ring";
import type { HealthReport, Sample } from "./contract";
import type {
  DemonstrationFull,
  DemonstrationInfo,
  ModelFull,
  ModelInfo,
  RobotDetail,
  RobotSummary,
  RunInfo,
  Settings,
} from "./rest";
import { RobotStream, type State, type Status } from "./stream";

// ---------------------------------------------------------------- DOM helpers

type Child = Node | string | null | undefined | false;

/** An element; text children become text nodes (user strings are never parsed as HTML). */
/** What `el` takes as attributes: values, or handlers for the `on...` keys. */
type Attrs = Record<string, string | number | boolean | null | undefined | ((ev: Event) => unknown)>;

function el<K extends keyof HTMLElementTagNameMap>(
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

const $ = (id: string) => document.getElementById(id)!;

function toast(text: string, error = false) {
  const t = $("toast");
  t.textContent = text;
  t.className = error ? "show error" : "show";
  window.setTimeout(() => (t.className = ""), 4000);
}

function problem(e: unknown): string {
  return e instanceof ApiError ? e.message : String(e);
}

// ---------------------------------------------------------------- app state

const SIGNALS = [
  { key: "k", label: "k", unit: "N/m", limit: "k_max" },
  { key: "tau", label: "tau", unit: "s", limit: "tau_s" },
  { key: "tank", label: "tank p_t", unit: "J", limit: "tank_max" },
  { key: "x", label: "phase x", unit: "", limit: null },
  { key: "err", label: "|e| = |p - p_d|", unit: "m", limit: null },
  { key: "force", label: "|F_ext|", unit: "N", limit: null },
  { key: "beta", label: "beta", unit: "", limit: null },
] as const;

const app = {
  robot: "",
  stream: null as RobotStream | null,
  ring: new Ring(
    100 * 300,
    SIGNALS.map((s) => s.key),
  ),
  path: { p: [] as number[][], pd: [] as number[][], demo: [] as number[][] },
  latest: null as State | null,
  health: null as HealthReport | null,
  fault: "",
  status: "connecting" as Status,
  limits: { k_max: NaN, tau_s: NaN, tank_max: NaN },
  windowS: 30,
  paused: false,
  force: null as null | number[],
  modelId: null as number | null,
  lastSampleAt: 0,
  drawLatency: [] as number[],
};
/** The app as the browser tests see it (`window.phri`): the state, and two probes. */
const hooks = app as typeof app & { screen?: (vi: number) => number[] | null; frames?: () => number };
(window as unknown as { phri: typeof hooks }).phri = hooks; // for the browser tests and the curious

// ---------------------------------------------------------------- header, robots, token

async function refreshRobots() {
  const sel = $("robot") as HTMLSelectElement;
  try {
    const robots = await api<RobotSummary[]>("GET", "/robots");
    const ids = robots.filter((r) => r.alive).map((r) => r.id);
    const current = sel.value;
    sel.replaceChildren(...ids.map((id) => el("option", { value: id }, id)));
    if (ids.includes(current)) sel.value = current;
    if (sel.value && sel.value !== app.robot) selectRobot(sel.value);
    if (!ids.length) badge("conn", "no robot", "warn");
  } catch {
    badge("conn", "server unreachable", "bad");
  }
}

function badge(id: string, text: string, kind = "") {
  const b = $(id);
  b.textContent = text;
  b.className = `badge ${kind}`;
}

function selectRobot(id: string) {
  app.robot = id;
  app.stream?.close();
  app.ring.clear();
  app.path.p = [];
  app.path.pd = [];
  app.stream = new RobotStream(streamUrl(id, 100), onMessage, (s) => {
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
  });
  loadLimits();
}

async function loadLimits() {
  try {
    const g = await api<Record<string, Record<string, number>>>("GET", `/robots/${app.robot}/gains`);
    app.limits.k_max = g.stiffness.k_max;
    app.limits.tank_max = g.tank.max;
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

async function loadModel(id: number) {
  app.modelId = id;
  const m = await api<ModelFull>("GET", `/models/${id}`);
  app.limits.tau_s = m.tau_s;
  if (m.demonstration_id) {
    const d = await api<DemonstrationFull>("GET", `/demonstrations/${m.demonstration_id}`);
    app.path.demo = d.p.filter((_, i) => i % 10 === 0);
  } else app.path.demo = [];
}

function onMessage(m: import("./stream").Message) {
  if (m.type === "state") {
    const s = m.data;
    app.latest = s;
    app.lastSampleAt = performance.now();
    app.ring.push(s.t, [s.k, s.tau, s.tank, s.x, s.err, norm(s.f_ext), s.beta]);
    if (s.mode === "running" || s.mode === "teach") {
      app.path.p.push(s.p);
      app.path.pd.push(s.p_d);
      if (app.path.p.length > 20000) {
        app.path.p.splice(0, 5000);
        app.path.pd.splice(0, 5000);
      }
    }
    if (s.stamp_ns) app.drawLatency.push(Date.now() - s.stamp_ns / 1e6);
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

const eventLog: string[] = [];
function logEvent(e: { event: string; [k: string]: unknown }) {
  eventLog.unshift(`${new Date().toLocaleTimeString()} ${JSON.stringify(e)}`);
  eventLog.length = Math.min(eventLog.length, 50);
  const log = document.getElementById("events");
  if (log) log.replaceChildren(...eventLog.map((t) => el("div", {}, t)));
}

function renderBadges() {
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

// ---------------------------------------------------------------- views

const views: Record<string, () => HTMLElement> = {
  live: liveView,
  gains: gainsView,
  models: modelsView,
  runs: runsView,
};
let current = "live";
let teardown: (() => void) | null = null;

function show(name: string) {
  current = name;
  teardown?.();
  teardown = null;
  for (const b of $("tabs").children) b.classList.toggle("active", (b as HTMLElement).dataset.view === name);
  $("view").replaceChildren(views[name]());
}

// ---- live

function liveView(): HTMLElement {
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
  teardown = () => {
    cancelAnimationFrame(raf);
    plots.forEach((p) => p.destroy());
  };
  logEvent({ event: "dashboard_opened" });
  return node;
}

function controls(): HTMLElement {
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

const VIEWS = [
  { name: "top (x-y)", a: 0, b: 1 },
  { name: "side (x-z)", a: 0, b: 2 },
];

function bounds(): { lo: number[]; hi: number[] } {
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
function projector(canvas: HTMLCanvasElement) {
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

function drawPath(canvas: HTMLCanvasElement) {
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
function setupDrag(canvas: HTMLCanvasElement) {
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

function gainsView(): HTMLElement {
  const form = el("form", { class: "gains", id: "gains" });
  const status = el("p", { class: "hint" }, "loading the robot's gains…");
  let currentGains: Gains | null = null;
  const load = async () => {
    try {
      currentGains = await api<Gains>("GET", `/robots/${app.robot}/gains`);
      render();
      status.textContent = "current values; change a field to make it pending, then apply";
    } catch (e) {
      status.textContent = `cannot read the gains: ${problem(e)}`;
    }
  };
  const render = () => {
    const rows = flatten(currentGains).map(([path, value]) => {
      const meta = GAINS[path];
      const input = el("input", {
        name: path,
        value: typeof value === "object" ? JSON.stringify(value) : String(value),
      }) as HTMLInputElement;
      input.oninput = () =>
        input.classList.toggle(
          "pending",
          input.value !== (typeof value === "object" ? JSON.stringify(value) : String(value)),
        );
      return el(
        "tr",
        {},
        el("td", {}, el("code", {}, path)),
        el("td", {}, input),
        el("td", {}, meta?.unit ?? ""),
        el("td", { class: "hint" }, meta ? `${meta.range}: ${meta.help}` : ""),
        el("td", { class: "err", "data-error": path }),
      );
    });
    form.replaceChildren(
      el(
        "table",
        {},
        el(
          "tr",
          {},
          el("th", {}, "parameter"),
          el("th", {}, "value"),
          el("th", {}, "unit"),
          el("th", {}, "range"),
          el("th", {}),
        ),
        ...rows,
      ),
      el("button", { type: "submit", id: "apply" }, "apply"),
    );
  };
  form.onsubmit = async (ev) => {
    ev.preventDefault();
    form.querySelectorAll("[data-error]").forEach((c) => (c.textContent = ""));
    if (!currentGains) return;
    const next = structuredClone(currentGains);
    for (const input of form.querySelectorAll("input")) {
      const cur = flatten(currentGains).find(([p]) => p === input.name)?.[1];
      const v = parseValue(input.value, cur);
      if (v === undefined) {
        form.querySelector(`[data-error="${CSS.escape(input.name)}"]`)!.textContent = "not a valid value";
        return;
      }
      setPath(next, input.name, v);
    }
    try {
      currentGains = await api<Gains>("PUT", `/robots/${app.robot}/gains`, next);
      render();
      status.textContent = "applied; the bridge answered the values in effect";
      toast("gains applied");
      loadLimits();
    } catch (e) {
      const field = e instanceof ApiError ? e.field : undefined;
      const cell = field ? form.querySelector(`[data-error="${CSS.escape(field)}"]`) : null;
      if (cell) cell.textContent = problem(e);
      else status.textContent = problem(e);
    }
  };
  load();
  return el("section", {}, el("h2", {}, `gains of ${app.robot || "–"}`), status, form);
}

// ---- demonstrations and models

function modelsView(): HTMLElement {
  const list = el("div", { id: "demos" });
  const msg = el(
    "p",
    { id: "upload-msg", class: "hint" },
    "drop a CSV (t,x,y,z in s and m) here or choose a file",
  );
  const file = el("input", { type: "file", accept: ".csv,text/csv", id: "upload" }) as HTMLInputElement;
  const upload = async (f: File) => {
    msg.className = "hint";
    msg.textContent = `uploading ${f.name}…`;
    try {
      const d = await api<DemonstrationInfo>(
        "POST",
        `/demonstrations?name=${encodeURIComponent(f.name)}`,
        await f.text(),
        "text/csv",
      );
      msg.textContent = `stored demonstration ${d.id}: ${d.samples} samples, ${fmt(d.duration, "s")}`;
      refresh();
    } catch (e) {
      msg.className = "err";
      msg.textContent = `refused: ${problem(e)}`;
    }
  };
  file.onchange = () => file.files?.[0] && upload(file.files[0]);
  const drop = el("div", { class: "drop" }, msg, file);
  drop.ondragover = (e) => e.preventDefault();
  drop.ondrop = (e) => {
    e.preventDefault();
    const f = e.dataTransfer?.files?.[0];
    if (f) upload(f);
  };
  const preview = el("canvas", { width: 600, height: 260, id: "rollout" }) as HTMLCanvasElement;
  const refresh = async () => {
    const [demos, models] = await Promise.all([
      api<DemonstrationInfo[]>("GET", "/demonstrations"),
      api<ModelInfo[]>("GET", "/models"),
    ]);
    const kernels = (id: number) =>
      el("input", {
        type: "number",
        value: 110,
        min: 2,
        max: 5000,
        "data-kernels": id,
        class: "small",
      }) as HTMLInputElement;
    list.replaceChildren(
      el("h3", {}, "demonstrations"),
      el(
        "table",
        {},
        el("tr", {}, ...["id", "name", "source", "samples", "duration", "train"].map((h) => el("th", {}, h))),
        ...demos.map((d) => {
          const k = kernels(d.id);
          const b = el("button", { "data-train": d.id }, "train");
          b.onclick = async () => {
            try {
              const m = await api<ModelInfo>("POST", "/models", {
                demonstration_id: d.id,
                kernels: Number(k.value),
              });
              toast(`model ${m.id} trained (rms ${fmt(m.rms_error, "m")})`);
              refresh();
            } catch (e) {
              toast(problem(e), true);
            }
          };
          return el(
            "tr",
            {},
            el("td", {}, String(d.id)),
            el("td", {}, d.name),
            el("td", {}, d.source),
            el("td", {}, String(d.samples)),
            el("td", {}, fmt(d.duration, "s")),
            el("td", {}, "N ", k, " ", b),
          );
        }),
      ),
      el("h3", {}, "models"),
      el(
        "table",
        { id: "models" },
        el("tr", {}, ...["id", "version", "from", "tau_s", "N", "rms", ""].map((h) => el("th", {}, h))),
        ...models.map((m) => {
          const b = el("button", {}, "rollout");
          b.onclick = () => drawRollout(preview, m.id);
          return el(
            "tr",
            {},
            el("td", {}, String(m.id)),
            el("td", {}, `v${m.version}`),
            el("td", {}, m.demonstration_id ? `demonstration ${m.demonstration_id}` : `run ${m.run_id}`),
            el("td", {}, fmt(m.tau_s, "s")),
            el("td", {}, String(m.kernels)),
            el("td", {}, fmt(m.rms_error, "m")),
            el("td", {}, b),
          );
        }),
      ),
    );
  };
  refresh().catch((e) => toast(problem(e), true));
  return el(
    "section",
    {},
    el("h2", {}, "demonstrations and models"),
    drop,
    list,
    el("h3", {}, "rollout (blue) against its demonstration (grey), y and z against time"),
    preview,
  );
}

/** The fields of a DMP model's JSON (control::DmpModel, schema version 1) the rollout reads. */
interface DmpJson {
  a_z: number;
  b_z: number;
  a_x: number;
  tau_s: number;
  y0: number[];
  goal: number[];
  scale: number[];
  centres: number[];
  widths: number[];
  weights: number[][];
}

/** Integrates the DMP (1)-(4) at a constant tau = tau_s, as `phri dmp rollout` does. */
export function rollout(dmp: DmpJson, dt = 0.002): number[][] {
  const { a_z, b_z, a_x, tau_s, y0, goal, scale, centres, widths, weights } = dmp;
  const y = y0.slice();
  const z = [0, 0, 0];
  let x = 1;
  const out: number[][] = [[0, ...y]];
  for (let t = dt; t <= tau_s; t += dt) {
    let sw = 0;
    const f = [0, 0, 0];
    for (let i = 0; i < centres.length; i++) {
      const psi = Math.exp(-widths[i] * (x - centres[i]) ** 2);
      sw += psi;
      for (let j = 0; j < 3; j++) f[j] += psi * weights[i][j];
    }
    for (let j = 0; j < 3; j++) {
      const forcing = sw > 1e-12 ? (scale[j] * f[j] * x) / sw : 0;
      const zd = (a_z * (b_z * (goal[j] - y[j]) - z[j]) + forcing) / tau_s;
      const yd = z[j] / tau_s;
      z[j] += zd * dt;
      y[j] += yd * dt;
    }
    x += ((-a_x * x) / tau_s) * dt;
    out.push([t, ...y]);
  }
  return out;
}

async function drawRollout(canvas: HTMLCanvasElement, id: number) {
  const m = await api<ModelFull>("GET", `/models/${id}`);
  const demo = m.demonstration_id
    ? await api<DemonstrationFull>("GET", `/demonstrations/${m.demonstration_id}`)
    : null;
  const r = rollout(m.dmp as unknown as DmpJson);
  const g = canvas.getContext("2d")!;
  g.clearRect(0, 0, canvas.width, canvas.height);
  const series: { pts: number[][]; color: string }[] = [];
  if (demo)
    series.push({ pts: demo.t.map((t: number, i: number) => [t - demo.t[0], ...demo.p[i]]), color: "#bbb" });
  series.push({ pts: r, color: "#1565c0" });
  const all = series.flatMap((s) => s.pts);
  const tMax = Math.max(...all.map((p) => p[0]));
  for (const [row, axis] of [
    [0, 2],
    [1, 3],
  ] as const) {
    const vals = all.map((p) => p[axis]);
    const lo = Math.min(...vals) - 1e-3;
    const hi = Math.max(...vals) + 1e-3;
    const top = row * 130;
    for (const s of series) {
      g.strokeStyle = s.color;
      g.lineWidth = s.color === "#bbb" ? 4 : 1.5;
      g.beginPath();
      s.pts.forEach((p, i) => {
        const X = 30 + (p[0] / tMax) * (canvas.width - 40);
        const Y = top + 120 - ((p[axis] - lo) / (hi - lo)) * 110;
        if (i === 0) g.moveTo(X, Y);
        else g.lineTo(X, Y);
      });
      g.stroke();
    }
    g.fillStyle = "#444";
    g.fillText(axis === 2 ? "y" : "z", 8, top + 60);
  }
}

// ---- runs

function runsView(): HTMLElement {
  const table = el("table", { id: "runs" });
  const plot = el("div", { id: "run-plot" });
  let chart: uPlot | null = null;
  const open = async (id: number) => {
    const samples = await api<Sample[]>("GET", `/runs/${id}/trace?format=json`);
    const t0 = samples.length ? samples[0].t : 0;
    const cols = [
      samples.map((s) => s.t - t0),
      samples.map((s) => s.k),
      samples.map((s) => s.tau * 100),
      samples.map((s) => s.tank * 100),
      samples.map((s) => norm(s.f_ext) * 10),
    ];
    chart?.destroy();
    chart = new uPlot(
      {
        title: `run ${id}`,
        width: 900,
        height: 280,
        scales: { x: { time: false } },
        series: [
          {},
          { label: "k (N/m)", stroke: "#1565c0" },
          { label: "tau (cs)", stroke: "#2e7d32" },
          { label: "tank (cJ)", stroke: "#ef6c00" },
          { label: "|F_ext| (dN)", stroke: "#c62828" },
        ],
      },
      cols as uPlot.AlignedData,
      plot,
    );
  };
  api<RunInfo[]>("GET", "/runs")
    .then((runs) => {
      table.replaceChildren(
        el(
          "tr",
          {},
          ...[
            "id",
            "robot",
            "cycle",
            "kind",
            "model",
            "duration",
            "final tau",
            "min k",
            "peak force",
            "tank",
            "intervened",
            "samples",
            "gaps",
            "",
          ].map((h) => el("th", {}, h)),
        ),
        ...runs
          .slice()
          .reverse()
          .map((r) => {
            const b = el("button", { "data-run": r.id }, "plot");
            b.onclick = () => open(r.id).catch((e) => toast(problem(e), true));
            return el(
              "tr",
              {},
              ...[
                String(r.id),
                r.robot,
                String(r.cycle),
                r.kind,
                r.model_id ? String(r.model_id) : "–",
                duration(r.duration),
                fmt(r.final_tau, "s"),
                fmt(r.min_k, "N/m"),
                fmt(r.peak_force, "N"),
                `${fmt(r.tank_min)}–${fmt(r.tank_max, "J")}`,
                r.intervened ? "yes" : "no",
                String(r.samples),
                String(r.gaps),
              ].map((c) => el("td", {}, c)),
              el(
                "td",
                {},
                b,
                " ",
                el(
                  "a",
                  {
                    href: `/api/runs/${r.id}/trace?access_token=${encodeURIComponent(token())}`,
                    download: `run-${r.id}.csv`,
                  },
                  "csv",
                ),
                " ",
                el(
                  "a",
                  { href: `/api/runs/${r.id}/mcap?access_token=${encodeURIComponent(token())}` },
                  "mcap",
                ),
              ),
            );
          }),
      );
    })
    .catch((e) => toast(problem(e), true));
  teardown = () => chart?.destroy();
  return el("section", {}, el("h2", {}, "runs"), table, plot);
}

// ---------------------------------------------------------------- start

function start() {
  const tabs = $("tabs");
  for (const [name, label] of [
    ["live", "Live"],
    ["gains", "Gains"],
    ["models", "Demonstrations & models"],
    ["runs", "Runs"],
  ]) {
    const b = el("button", { "data-view": name }, label);
    b.onclick = () => show(name);
    tabs.append(b);
  }
  const tokenButton = el("button", { id: "token" }, token() ? "token ✓" : "set token");
  tokenButton.onclick = () => {
    const t = prompt(
      "API token (printed by the server at its first start, stored in its data directory)",
      token(),
    );
    if (t !== null) {
      setToken(t);
      tokenButton.textContent = t ? "token ✓" : "set token";
    }
  };
  tabs.append(tokenButton);
  const params = new URLSearchParams(location.search);
  if (params.get("token")) {
    setToken(params.get("token")!);
    history.replaceState(null, "", location.pathname);
  }
  ($("robot") as HTMLSelectElement).onchange = (e) => selectRobot((e.target as HTMLSelectElement).value);
  refreshRobots();
  window.setInterval(refreshRobots, 2000);
  show("live");
}

start();
