/** The dashboard's state: the signals it charts and what it knows of the robot. */

import { Ring } from "./ring";
import type { HealthReport } from "./contract";
import { RobotStream, type State, type Status } from "./stream";

/** One line of a chart: a ring column, in the chart's unit. */
export interface Series {
  key: string;
  label: string;
  color: string;
}

/** A live chart: its series, unit, the limit drawn with it, and its explanation on hover. */
export interface Chart {
  key: string;
  label: string;
  unit: string;
  series: Series[];
  limit: "k_max" | "k_r_max" | "tau_s" | "tank_max" | null;
  /** Whether hovering it explains what drives tau (the law in force). */
  timing?: boolean;
}

const one = (key: string, label: string): Series[] => [{ key, label, color: "#1565c0" }];

export const CHARTS: Chart[] = [
  { key: "k", label: "k", unit: "N/m", series: one("k", "k"), limit: "k_max" },
  { key: "tau", label: "tau", unit: "s", series: one("tau", "tau"), limit: "tau_s", timing: true },
  { key: "xi", label: "xi (eq. 6)", unit: "", series: one("xi", "xi"), limit: null, timing: true },
  {
    key: "path_error",
    label: "error along / across the path",
    unit: "mm",
    series: [
      { key: "along", label: "along (+ leads)", color: "#1565c0" },
      { key: "normal", label: "across", color: "#6a1b9a" },
    ],
    limit: null,
    timing: true,
  },
  { key: "tank", label: "tank p_t", unit: "J", series: one("tank", "tank p_t"), limit: "tank_max" },
  { key: "x", label: "phase x", unit: "", series: one("x", "phase x"), limit: null },
  { key: "err", label: "|e| = |p - p_d|", unit: "mm", series: one("err", "|e|"), limit: null },
  { key: "force", label: "|F_ext|", unit: "N", series: one("force", "|F_ext|"), limit: null },
  { key: "beta", label: "beta", unit: "", series: one("beta", "beta"), limit: null },
  // The orientation (beyond the paper): zero while the controller does not command it.
  { key: "k_r", label: "k_r (rotation)", unit: "Nm/rad", series: one("k_r", "k_r"), limit: "k_r_max" },
  { key: "err_r", label: "|e_r| orientation error", unit: "deg", series: one("err_r", "|e_r|"), limit: null },
];

/** The ring's columns: every chart's series, in order. */
export const COLUMNS = CHARTS.flatMap((c) => c.series.map((s) => s.key));

/** How many bridge-to-page latencies are kept (the newest). */
export const LATENCIES = 4000;

export const app = {
  robot: "",
  stream: null as RobotStream | null,
  ring: new Ring(100 * 300, COLUMNS),
  path: { p: [] as number[][], pd: [] as number[][], demo: [] as number[][] },
  latest: null as State | null,
  health: null as HealthReport | null,
  fault: "",
  status: "connecting" as Status,
  limits: { k_max: NaN, k_r_max: NaN, tau_s: NaN, tank_max: NaN },
  windowS: 30,
  paused: false,
  force: null as null | number[],
  /** The bridge's time `t` of the latest state when a push was released. */
  releasedAt: null as number | null,
  /** The robot's gains, as last read. */
  gains: null as Record<string, Record<string, unknown>> | null,
  modelId: null as number | null,
  lastSampleAt: 0,
  /** Bridge period to page, ms: the newest LATENCIES. */
  drawLatency: [] as number[],
};
/** The app as the browser tests see it (`window.phri`): the state, and two probes. */
export const hooks = app as typeof app & {
  screen?: (vi: number, p?: ArrayLike<number>) => number[] | null;
  frames?: () => number;
  /** ms spent drawing the charts, the 3-D view and the path views, summed over the frames. */
  frameCost?: () => { charts: number; arm3d: number; paths: number };
  arm3d?: () => import("./scene3d").Scene3D | null;
  compare?: () => unknown;
};
(window as unknown as { phri: typeof hooks }).phri = hooks; // for the browser tests and the curious
