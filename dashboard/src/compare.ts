/** Runs compared: the paths of any runs overlaid in 3-D and 2-D, their k, tau, tank and phase
 * over normalised time, each a click from "retrain from this run"; and the model lineage. */

import uPlot from "uplot";
import { api } from "./api";
import { fmt } from "./format";
import type { Sample } from "./contract";
import type { ModelInfo, RunInfo } from "./rest";
import { el, problem, toast } from "./dom";
import { boundsOf, drawViews } from "./paths2d";
import { GRID, resample } from "./ring";
import { Scene3D } from "./scene3d";

/** One colour per compared run, in selection order. */
export const PALETTE = [
  "#1565c0",
  "#c62828",
  "#2e7d32",
  "#ef6c00",
  "#6a1b9a",
  "#00838f",
  "#5d4037",
  "#ad1457",
];

/** The signals compared over normalised time. */
export const COMPARED: { key: "k" | "tau" | "tank" | "x"; label: string; unit: string }[] = [
  { key: "k", label: "k", unit: "N/m" },
  { key: "tau", label: "tau", unit: "s" },
  { key: "tank", label: "tank p_t", unit: "J" },
  { key: "x", label: "phase x", unit: "" },
];

/** A run and its samples, as the comparison holds them. */
interface Compared {
  run: RunInfo;
  samples: Sample[];
  color: string;
}

/** Draws the comparison of `runs` into `into`; `onRetrained` is told of each model trained. */
export async function compareRuns(
  runs: RunInfo[],
  into: HTMLElement,
  onRetrained: (m: ModelInfo) => void,
): Promise<{ dispose: () => void; probe: () => unknown }> {
  const traces = await Promise.all(runs.map((r) => api<Sample[]>("GET", `/runs/${r.id}/trace?format=json`)));
  const compared: Compared[] = runs.map((run, i) => ({
    run,
    samples: traces[i],
    color: PALETTE[i % PALETTE.length],
  }));
  const legend = el(
    "ul",
    { class: "legend" },
    ...compared.map(({ run, samples, color }) => {
      const b = el("button", { "data-retrain": run.id }, `retrain from run ${run.id}`);
      b.onclick = async () => {
        b.disabled = true;
        try {
          const m = await api<ModelInfo>("POST", `/runs/${run.id}/retrain`);
          toast(`model ${m.id} (version ${m.version}) trained from run ${run.id}`);
          onRetrained(m);
        } catch (e) {
          toast(problem(e), true);
        } finally {
          b.disabled = false;
        }
      };
      return el(
        "li",
        {},
        el("span", { class: "swatch", style: `background:${color}` }),
        `run ${run.id}: ${run.robot}, cycle ${run.cycle}, model ${run.model_id ?? "–"}, ${fmt(run.duration, "s")}, final tau ${fmt(run.final_tau, "s")}, ${samples.length} samples `,
        b,
      );
    }),
  );
  // Paths: 2-D and 3-D, each run in its colour.
  const paths = compared.map(({ samples }) => samples.map((s) => s.p));
  const desired = compared.map(({ samples }) => samples.map((s) => s.p_d));
  const canvas2d = el("canvas", { id: "compare-2d", width: 820, height: 320 }) as HTMLCanvasElement;
  const stride = (n: number) => Math.max(1, Math.floor(n / 2000));
  drawViews(
    canvas2d,
    boundsOf(paths.flat()),
    compared.map(({ color }, i) => ({
      points: paths[i],
      color,
      width: 1.5,
      stride: stride(paths[i].length),
    })),
  );
  const canvas3d = el("canvas", { id: "compare-3d", width: 820, height: 400 }) as HTMLCanvasElement;
  let scene: Scene3D | null = null;
  let view3d: HTMLElement = canvas3d;
  try {
    scene = new Scene3D(canvas3d, { arm: true });
    compared.forEach(({ color, run }, i) => {
      scene!.setPath(`run ${run.id}`, paths[i], color, stride(paths[i].length));
      scene!.setPath(`run ${run.id} desired`, desired[i], color, stride(desired[i].length), 0.35);
    });
    // The arm where the first run started.
    const q0 = compared[0]?.samples.find((s) => s.q)?.q;
    if (q0) scene.setArm(q0);
    scene.render();
    scene.controls.addEventListener("change", () => scene?.render());
  } catch (e) {
    view3d = el("p", { class: "err" }, `no 3-D view: WebGL refused (${e instanceof Error ? e.message : e})`);
  }
  // The signals over normalised time: one chart per signal, one series per run.
  const grid = Array.from({ length: GRID }, (_, i) => i / (GRID - 1));
  const charts = el("div", { class: "charts" });
  const plots = COMPARED.map((sig) => {
    const holder = el("div", { class: "chart", "data-compare": sig.key });
    charts.append(holder);
    const data = [
      grid,
      ...compared.map(({ samples }) =>
        resample(
          samples.map((s) => s.t),
          samples.map((s) => s[sig.key]),
        ),
      ),
    ];
    return new uPlot(
      {
        title: `${sig.label}${sig.unit ? ` (${sig.unit})` : ""} over normalised time`,
        width: 420,
        height: 170,
        scales: { x: { time: false } },
        axes: [{}, { values: (_u, ticks) => ticks.map((v) => fmt(v)), size: 56 }],
        series: [
          {},
          ...compared.map(({ run, color }) => ({ label: `run ${run.id}`, stroke: color, width: 1.5 })),
        ],
        legend: { live: false },
      },
      data as uPlot.AlignedData,
      holder,
    );
  });
  into.replaceChildren(
    el("h3", {}, `${runs.length} runs compared`),
    legend,
    el("h4", {}, "paths: executed (solid), desired (faint in 3-D)"),
    view3d,
    canvas2d,
    el("h4", {}, "k, tau, tank and phase over normalised time (0 = start of the run, 1 = its end)"),
    charts,
  );
  return {
    dispose: () => {
      plots.forEach((p) => p.destroy());
      scene?.dispose();
    },
    probe: () => ({
      runs: runs.map((r) => r.id),
      paths3d: scene?.pathCounts() ?? {},
      series: plots.map((p) => p.series.length - 1),
      points: plots.map((p) => p.data[0].length),
    }),
  };
}

/** The model lineage as nested lists: each model with how it was made (a demonstration, or a
 * run of its parent), the runs that executed it, and under each run the models retrained from
 * it. */
export function lineage(models: ModelInfo[], runs: RunInfo[]): HTMLElement {
  const byParentRun = new Map<number, ModelInfo[]>();
  for (const m of models)
    if (m.run_id != null) byParentRun.set(m.run_id, [...(byParentRun.get(m.run_id) ?? []), m]);
  const runsOf = new Map<number, RunInfo[]>();
  for (const r of runs)
    if (r.model_id != null) runsOf.set(r.model_id, [...(runsOf.get(r.model_id) ?? []), r]);
  const seen = new Set<number>();
  const modelItem = (m: ModelInfo): HTMLElement => {
    seen.add(m.id);
    const made =
      m.run_id != null
        ? `retrained from run ${m.run_id}`
        : m.demonstration_id != null
          ? `trained from demonstration ${m.demonstration_id}`
          : "trained";
    const ran = runsOf.get(m.id) ?? [];
    return el(
      "li",
      { "data-model": m.id },
      el("b", {}, `model ${m.id} (v${m.version})`),
      ` ${made}, tau_s ${fmt(m.tau_s, "s")}`,
      ran.length
        ? el(
            "ul",
            {},
            ...ran.map((r) => {
              const children = (byParentRun.get(r.id) ?? []).filter((c) => !seen.has(c.id));
              return el(
                "li",
                { "data-lineage-run": r.id },
                `run ${r.id} (${r.robot}, cycle ${r.cycle}, ${r.intervened ? "changed by a person" : "untouched"})`,
                children.length ? el("ul", {}, ...children.map(modelItem)) : null,
              );
            }),
          )
        : null,
    );
  };
  // Roots: models not retrained from a run that is listed under its own model.
  const listed = new Set(runs.filter((r) => r.model_id != null).map((r) => r.id));
  const roots = models.filter((m) => m.run_id == null || !listed.has(m.run_id));
  const items = roots.map(modelItem);
  // A cycle of ids cannot occur (a model's run ran an older model), but never drop a model.
  for (const m of models) if (!seen.has(m.id)) items.push(modelItem(m));
  return models.length
    ? el("ul", { class: "lineage", id: "lineage" }, ...items)
    : el("p", { class: "hint", id: "lineage" }, "no models yet: train one under Demonstrations & models");
}
