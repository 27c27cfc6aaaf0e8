/** Numbers for people: a fixed number of significant digits and the unit. */
export function fmt(value: number | null | undefined, unit = "", digits = 3): string {
  if (value === null || value === undefined || Number.isNaN(value)) return "–";
  if (!Number.isFinite(value)) return value > 0 ? "∞" : "-∞";
  const a = Math.abs(value);
  let text: string;
  if (a !== 0 && (a >= 1e6 || a < 1e-3)) text = value.toExponential(digits - 1);
  else text = Number(value.toPrecision(digits)).toString();
  return unit ? `${text} ${unit}` : text;
}

/** Euclidean norm of a 3-vector. */
export function norm(v: ArrayLike<number>): number {
  return Math.hypot(v[0], v[1], v[2]);
}

/** Seconds as m:ss.s for durations. */
export function duration(s: number): string {
  if (!Number.isFinite(s) || s < 0) return "–";
  const m = Math.floor(s / 60);
  return `${m}:${(s - 60 * m).toFixed(1).padStart(4, "0")}`;
}
