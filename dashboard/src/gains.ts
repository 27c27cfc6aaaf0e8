/** Units and ranges of the controller's parameters (config/controller.toml, docs/control.md). */
export interface Meta {
  unit: string;
  range: string;
  help: string;
}

export const GAINS: Record<string, Meta> = {
  "timing.law": {
    unit: "",
    range: "robust | synchronized | phase_stopping | fixed",
    help: "which law drives the DMP's time",
  },
  "timing.lag_band": {
    unit: "m",
    range: "[0, 0.05]",
    help: "along-path lead or lag the robust law ignores (friction, tracking lag)",
  },
  "timing.touch_hold": {
    unit: "s",
    range: "[0, 10]",
    help: "the band is closed for a lag while a person's force is felt and this long after",
  },
  "timing.a_tau": { unit: "1/s", range: "(0, 1e5]", help: "how fast tau follows its target (5)" },
  "timing.n_y": { unit: "s/m²", range: "[0, 1e9]", help: "gain of xi (6)" },
  "timing.eps": { unit: "1", range: "(0, 1e-3]", help: "epsilon of (5)" },
  "timing.tau_min_ratio": { unit: "1", range: "(0, 1)", help: "tau ≥ ratio · tau_s" },
  "timing.tau_max_ratio": { unit: "1", range: "(1, 1e9]", help: "tau ≤ ratio · tau_s" },
  "timing.n_x": { unit: "1/m", range: "[0, 1e6]", help: "phase-stopping gain" },
  "stiffness.k_max": { unit: "N/m", range: "(0, 5000 − k_c]", help: "largest added stiffness (13)" },
  "stiffness.k_f": { unit: "√(N/m)/s", range: "[0, 1e4]", help: "rate gain (14)" },
  "stiffness.w_min": { unit: "√(N/m)", range: "[0, 1e4]", help: "minimum rise rate (15)" },
  "stiffness.lambda_1": { unit: "m", range: "(0, 10]", help: "tracking-error threshold (14)" },
  "stiffness.lambda_2": { unit: "N", range: "(0, 1e4]", help: "force threshold (14)" },
  "stiffness.k_init": { unit: "N/m", range: "[0, k_max]", help: "k at the start of a cycle" },
  "force_filter.cutoff_hz": { unit: "Hz", range: "[0, 1000]", help: "low-pass of the force, 0 = off" },
  "force_filter.dead_band": { unit: "N", range: "[0, 100]", help: "radial dead band" },
  "tank.initial": { unit: "J", range: "[0, max]", help: "p_t(0)" },
  "tank.max": { unit: "J", range: "(0, 1e4]", help: "upper bound of p_t" },
  "impedance.k_c": { unit: "N/m", range: "(0, 5000 − k_max]", help: "constant stiffness K_c (10)" },
  "impedance.d_d": { unit: "N·s/m", range: "each ≤ 2√((k_c + k_max)·7.4 kg)", help: "diagonal of D_d (10)" },
  "impedance.feedforward": { unit: "", range: "true | false", help: "inertial feed-forward" },
  "finish.goal_tolerance": { unit: "m", range: "(0, 1]", help: "end: reference this close to the goal" },
  "finish.speed_tolerance": { unit: "m/s", range: "(0, 10]", help: "end: and this slow" },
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

/** Parses an input's text as the type of the current value; `undefined` if it does not fit. */
export function parseValue(text: string, current: unknown): unknown {
  const s = text.trim();
  if (typeof current === "number") {
    if (s === "") return undefined;
    const n = Number(s);
    return Number.isFinite(n) ? n : undefined;
  }
  if (typeof current === "boolean") return s === "true" ? true : s === "false" ? false : undefined;
  if (Array.isArray(current) || (current && typeof current === "object")) {
    try {
      return JSON.parse(s);
    } catch {
      return undefined;
    }
  }
  return s;
}
