/** Units and ranges of the controller's parameters (config/controller.toml, docs/control.md). */
export interface Meta {
  unit: string;
  range: string;
  help: string;
  /** The choices, for a parameter that is one of a few words. */
  options?: string[];
  /** Constant bounds of a number (what the range's other-parameter bounds leave out is the
   * server's to check). */
  min?: number;
  max?: number;
}

/** The tank's switching kinds and the smooth kind's bands with their defaults, J and W
 * (control/src/tank.rs). */
export const SWITCHING = {
  kinds: ["hard", "smooth"],
  bands: [
    { key: "band_low", unit: "J", default: 0.01, help: "below this the tank is treated as empty" },
    { key: "band_high", unit: "J", default: 0.5, help: "this far below the top it is treated as full" },
    { key: "band_power", unit: "W", default: 1e-3, help: "power band of beta's blend" },
  ],
};

export const GAINS: Record<string, Meta> = {
  "timing.law": {
    unit: "",
    range: "robust | synchronized | phase_stopping | fixed",
    help: "which law drives the DMP's time",
    options: ["robust", "synchronized", "phase_stopping", "fixed"],
  },
  "timing.lag_band": {
    unit: "m",
    range: "[0, 0.05]",
    help: "along-path lead or lag the robust law ignores (friction, tracking lag)",
    min: 0,
    max: 0.05,
  },
  "timing.touch_hold": {
    unit: "s",
    range: "[0, 10]",
    help: "the band is closed for a lag while a person's force is felt and this long after",
    min: 0,
    max: 10,
  },
  "timing.touch_force": {
    unit: "N",
    range: "[0, 100]",
    help: "a change of the force estimate this large from its tared level is a touch too, under the dead band (0: off)",
    min: 0,
    max: 100,
  },
  "timing.a_tau": {
    unit: "1/s",
    range: "(0, 1e5]",
    help: "how fast tau follows its target (5)",
    min: 0,
    max: 1e5,
  },
  "timing.n_y": { unit: "s/m²", range: "[0, 1e9]", help: "gain of xi (6)", min: 0, max: 1e9 },
  "timing.eps": { unit: "1", range: "(0, 1e-3]", help: "epsilon of (5)", min: 0, max: 1e-3 },
  "timing.tau_min_ratio": { unit: "1", range: "(0, 1)", help: "tau ≥ ratio · tau_s", min: 0, max: 1 },
  "timing.tau_max_ratio": { unit: "1", range: "(1, 1e9]", help: "tau ≤ ratio · tau_s", min: 1, max: 1e9 },
  "timing.n_x": { unit: "1/m", range: "[0, 1e6]", help: "phase-stopping gain", min: 0, max: 1e6 },
  "stiffness.k_max": { unit: "N/m", range: "(0, 5000 − k_c]", help: "largest added stiffness (13)", min: 0 },
  "stiffness.k_f": { unit: "√(N/m)/s", range: "[0, 1e4]", help: "rate gain (14)", min: 0, max: 1e4 },
  "stiffness.w_min": { unit: "√(N/m)", range: "[0, 1e4]", help: "minimum rise rate (15)", min: 0, max: 1e4 },
  "stiffness.lambda_1": {
    unit: "m",
    range: "(0, 10]",
    help: "tracking-error threshold (14)",
    min: 0,
    max: 10,
  },
  "stiffness.lambda_2": { unit: "N", range: "(0, 1e4]", help: "force threshold (14)", min: 0, max: 1e4 },
  "stiffness.k_init": { unit: "N/m", range: "[0, k_max]", help: "k at the start of a cycle", min: 0 },
  "force_filter.cutoff_hz": {
    unit: "Hz",
    range: "[0, 1000]",
    help: "low-pass of the force, 0 = off",
    min: 0,
    max: 1000,
  },
  "force_filter.dead_band": { unit: "N", range: "[0, 100]", help: "radial dead band", min: 0, max: 100 },
  "tank.initial": { unit: "J", range: "[0, max]", help: "p_t(0)", min: 0 },
  "tank.max": { unit: "J", range: "(0, 1e4]", help: "upper bound of p_t", min: 0, max: 1e4 },
  "impedance.k_c": { unit: "N/m", range: "(0, 5000 − k_max]", help: "constant stiffness K_c (10)", min: 0 },
  "impedance.d_d": {
    unit: "N·s/m",
    range: "each ≤ 2√((k_c + k_max)·7.4 kg)",
    help: "diagonal of D_d (10)",
    min: 0,
  },
  "impedance.feedforward": { unit: "", range: "true | false", help: "inertial feed-forward" },
  "finish.goal_tolerance": {
    unit: "m",
    range: "(0, 1]",
    help: "end: reference this close to the goal",
    min: 0,
    max: 1,
  },
  "finish.speed_tolerance": { unit: "m/s", range: "(0, 10]", help: "end: and this slow", min: 0, max: 10 },
  // The orientation (beyond the paper; docs/control.md "The orientation through the whole controller").
  "rotation.k_c": {
    unit: "Nm/rad",
    range: "(0, 300 − k_max]",
    help: "constant rotational stiffness (10)",
    min: 0,
  },
  "rotation.d": {
    unit: "N·m·s/rad",
    range: "(0, 0.14]",
    help: "rotational damping (link 7 at 1 kHz)",
    min: 0,
    max: 0.14,
  },
  "rotation.k_max": {
    unit: "Nm/rad",
    range: "(0, 300), k_c + k_max ≤ 2000 d",
    help: "largest added rotational stiffness (13)",
    min: 0,
    max: 300,
  },
  "rotation.k_f": { unit: "√(Nm/rad)/s", range: "[0, 1e4]", help: "rate gain (14)", min: 0, max: 1e4 },
  "rotation.w_min": {
    unit: "√(Nm/rad)",
    range: "[0, 1e4]",
    help: "minimum rise rate (15)",
    min: 0,
    max: 1e4,
  },
  "rotation.lambda_1": {
    unit: "rad",
    range: "(0, 3.2]",
    help: "orientation-error threshold (14)",
    min: 0,
    max: 3.2,
  },
  "rotation.lambda_2": { unit: "Nm", range: "(0, 1e3]", help: "moment threshold (14)", min: 0, max: 1e3 },
  "rotation.k_init": { unit: "Nm/rad", range: "[0, k_max]", help: "k_r at the start of a cycle", min: 0 },
  "rotation.dead_band": { unit: "Nm", range: "[0, 100]", help: "the moment's dead band", min: 0, max: 100 },
  "rotation.weight": {
    unit: "m/rad",
    range: "[0, 10]",
    help: "a radian along the turn counts as this along the path in xi (6)",
    min: 0,
    max: 10,
  },
};

/** Flattens nested gains to dotted paths (arrays and objects with `kind` stay whole). */
export function flatten(obj: unknown, prefix = ""): [string, unknown][] {
  const out: [string, unknown][] = [];
  for (const [k, v] of Object.entries(obj ?? {})) {
    const path = prefix ? `${prefix}.${k}` : k;
    if (v && typeof v === "object" && !Array.isArray(v) && !("kind" in (v as object)))
      out.push(...flatten(v, path));
    else out.push([path, v]);
  }
  return out;
}

/** Sets a dotted path in a nested object. */
export function setPath(obj: Gains, path: string, value: unknown) {
  const keys = path.split(".");
  let o = obj;
  for (const k of keys.slice(0, -1)) o = (o[k] ??= {}) as Gains;
  o[keys[keys.length - 1]] = value;
}

/** The controller's parameters as JSON: nested sections of values (config/controller.toml). */
export type Gains = { [key: string]: unknown };
