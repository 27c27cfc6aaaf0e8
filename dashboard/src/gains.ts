/** Units, ranges and help of the controller's parameters: generated from the controller's
 * own table (control/src/params_doc.rs, which its validation and config/controller.toml are
 * checked against), written the way people read it here. */
import { PARAMS, SWITCHING, type Meta } from "./gains_meta";

export type { Meta };
export { SWITCHING };

/** ASCII units and ranges as set in type: `sqrt(N/m)` as `√(N/m)`, `s/m^2` as `s/m²`,
 * `N s/m` as `N·s/m`, `5000 - k_c` as `5000 − k_c`, `<=` as `≤`. */
export function typeset(text: string): string {
  return text
    .replace(/sqrt/g, "√")
    .replace(/\^2/g, "²")
    .replace(/(N|Nm) s\//g, "$1·s/")
    .replace(/ - /g, " − ")
    .replace(/<=/g, "≤")
    .replace(/>=/g, "≥");
}

export const GAINS: Record<string, Meta> = Object.fromEntries(
  Object.entries(PARAMS).map(([path, m]) => [
    path,
    { ...m, unit: typeset(m.unit), range: typeset(m.range), help: typeset(m.help) },
  ]),
);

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
