/** The Runs view: the stored runs, a run's signals, its CSV and MCAP. */

import uPlot from "uplot";
import { api, download } from "../api";
import { duration, fmt, norm } from "../format";
import type { Sample } from "../contract";
import type { RunInfo } from "../rest";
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
                fileButton("csv", `/runs/${r.id}/trace`, `run-${r.id}.csv`),
                " ",
                fileButton("mcap", `/runs/${r.id}/mcap`, `run-${r.id}.mcap`),
              ),
            );
          }),
      );
    })
    .catch((e) => toast(problem(e), true));
  onLeave(() => chart?.destroy());
  return el("section", {}, el("h2", {}, "runs"), table, plot);
}
