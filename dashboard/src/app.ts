/** The dashboard's state: the signals it charts and what it knows of the robot. */

import { Ring } from "./ring";
import type { HealthReport } from "./contract";
import { RobotStream, type State, type Status } from "./stream";

export const SIGNALS = [
  { key: "k", label: "k", unit: "N/m", limit: "k_max" },
  { key: "tau", label: "tau", unit: "s", limit: "tau_s" },
  { key: "tank", label: "tank p_t", unit: "J", limit: "tank_max" },
  { key: "x", label: "phase x", unit: "", limit: null },
  { key: "err", label: "|e| = |p - p_d|", unit: "m", limit: null },
  { key: "force", label: "|F_ext|", unit: "N", limit: null },
  { key: "beta", label: "beta", unit: "", limit: null },
] as const;

export const app = {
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
export const hooks = app as typeof app & { screen?: (vi: number) => number[] | null; frames?: () => number };
(window as unknown as { phri: typeof hooks }).phri = hooks; // for the browser tests and the curious
