/** Demonstrations and models: upload, train, and the DMP's rollout against its demonstration. */

import { api } from "../api";
import { fmt } from "../format";
import type { DemonstrationFull, DemonstrationInfo, ModelFull, ModelInfo } from "../rest";
import { el, problem, toast } from "../dom";

export function modelsView(): HTMLElement {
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
export interface DmpJson {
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

export async function drawRollout(canvas: HTMLCanvasElement, id: number) {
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
