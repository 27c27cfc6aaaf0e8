/** The Runs view: the stored runs, a run's signals, its CSV and MCAP, runs compared, and the
 * model lineage. */

import uPlot from "uplot";
import { api, download } from "../api";
import { duration, fmt, norm } from "../format";
import type { Sample } from "../contract";
import type { ModelInfo, RunInfo } from "../rest";
import { hooks } from "../app";
import { compareRuns, lineage } from "../compare";
import { el, problem, toast } from "../dom";
import { onLeave } from "../shell";

/** A link that downloads `/api<path>` through a single-use ticket (the token stays out of URLs). */
function fileButton(label: string, path: string, name: string): HTMLElement {
  const a = el("a", { href: "#", class: "download", "data-file": label }, label);
  a.onclick = (e) => {
    e.preventDefault();
    download(path, name).catch((err) => toast(problem(err), true));
  };
  return a;
}

export function runsView(): HTMLElement {
  const table = el("table", { id: "runs" });
  const plot = el("div", { id: "run-plot" });
  const comparison = el("div", { id: "comparison" });
  const tree = el("div", {}, el("p", { class: "hint" }, "loading…"));
  let chart: uPlot | null = null;
  let compared: { dispose: () => void; probe: () => unknown } | null = null;
  let runs: RunInfo[] = [];
  const picked = new Set<number>();
  const compareButton = el(
    "button",
    { id: "compare", disabled: true },
    "compare selected",
  ) as HTMLButtonElement;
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
  const refreshLineage = async () => {
    try {
      const models = await api<ModelInfo[]>("GET", "/models");
      tree.replaceChildren(lineage(models, runs));
    } catch (e) {
      tree.replaceChildren(el("p", { class: "err" }, `cannot read the models: ${problem(e)}`));
    }
  };
  compareButton.onclick = async () => {
    const chosen = runs.filter((r) => picked.has(r.id));
    compareButton.disabled = true;
    try {
      compared?.dispose();
      compared = await compareRuns(chosen, comparison, () => refreshLineage());
      hooks.compare = compared.probe;
      comparison.scrollIntoView();
    } catch (e) {
      toast(problem(e), true);
    } finally {
      compareButton.disabled = picked.size === 0;
    }
  };
  const header = el(
    "tr",
    {},
    ...[
      "compare",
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
  );
  table.replaceChildren(header, el("tr", {}, el("td", { colspan: 15, class: "hint" }, "loading the runs…")));
  api<RunInfo[]>("GET", "/runs")
    .then((all) => {
      runs = all;
      refreshLineage();
      if (!runs.length) {
        table.replaceChildren(
          header,
          el(
            "tr",
            {},
            el(
              "td",
              { colspan: 15, class: "hint empty", id: "no-runs" },
              "No runs yet. A run is stored when a cycle ends (start one under Live) or a teach session stops.",
            ),
          ),
        );
        return;
      }
      table.replaceChildren(
        header,
        ...runs
          .slice()
          .reverse()
          .map((r) => {
            const b = el("button", { "data-run": r.id }, "plot");
            b.onclick = () => open(r.id).catch((e) => toast(problem(e), true));
            const pick = el("input", {
              type: "checkbox",
              "data-pick": r.id,
              title: "compare this run",
            }) as HTMLInputElement;
            pick.onchange = () => {
              if (pick.checked) picked.add(r.id);
              else picked.delete(r.id);
              compareButton.disabled = picked.size === 0;
            };
            return el(
              "tr",
              {},
              el("td", {}, pick),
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
                fileButton("csv", `/runs/${r.id}/trace`, `run-${r.id}.csv`),
                " ",
                fileButton("mcap", `/runs/${r.id}/mcap`, `run-${r.id}.mcap`),
              ),
            );
          }),
      );
    })
    .catch((e) => toast(problem(e), true));
  onLeave(() => {
    chart?.destroy();
    compared?.dispose();
    hooks.compare = undefined;
  });
  return el(
    "section",
    {},
    el("h2", {}, "runs"),
    table,
    el(
      "div",
      { class: "row" },
      compareButton,
      el("span", { class: "hint" }, "tick runs to overlay their paths and signals"),
    ),
    plot,
    comparison,
    el("h3", {}, "model lineage: which run trained which model"),
    tree,
  );
}
