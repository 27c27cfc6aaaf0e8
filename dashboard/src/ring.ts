/** A fixed-capacity ring of samples: one time column and named value columns. */
export class Ring {
  readonly capacity: number;
  readonly names: string[];
  private t: Float64Array;
  private cols: Float64Array[];
  private start = 0;
  private count = 0;

  constructor(capacity: number, names: string[]) {
    if (!(capacity >= 1)) throw new Error(`ring capacity ${capacity} must be at least 1`);
    this.capacity = Math.floor(capacity);
    this.names = names;
    this.t = new Float64Array(this.capacity);
    this.cols = names.map(() => new Float64Array(this.capacity));
  }

  get length(): number {
    return this.count;
  }

  /** Appends one sample; the oldest is dropped when full. A time not after the last clears
   * the ring first (the bridge restarted, or a new cycle's clock). */
  push(t: number, values: number[]): void {
    if (values.length !== this.cols.length) {
      throw new Error(`expected ${this.cols.length} values, got ${values.length}`);
    }
    if (this.count > 0 && !(t > this.lastTime())) this.clear();
    const i = (this.start + this.count) % this.capacity;
    this.t[i] = t;
    for (let c = 0; c < this.cols.length; c++) this.cols[c][i] = values[c];
    if (this.count < this.capacity) this.count++;
    else this.start = (this.start + 1) % this.capacity;
  }

  lastTime(): number {
    return this.count ? this.t[(this.start + this.count - 1) % this.capacity] : NaN;
  }

  clear(): void {
    this.start = 0;
    this.count = 0;
  }

  /** The samples with time in [from, to], oldest first, as uPlot's columns. */
  window(from: number, to: number): number[][] {
    const out: number[][] = [[], ...this.cols.map(() => [])];
    for (let k = 0; k < this.count; k++) {
      const i = (this.start + k) % this.capacity;
      const t = this.t[i];
      if (t < from || t > to) continue;
      out[0].push(t);
      for (let c = 0; c < this.cols.length; c++) out[c + 1].push(this.cols[c][i]);
    }
    return out;
  }
}

/** Keeps at most one sample per `period` seconds (the newest of each slot). */
export function decimate(t: number[], period: number): number[] {
  const keep: number[] = [];
  let slot = -Infinity;
  for (let i = 0; i < t.length; i++) {
    const s = Math.floor(t[i] / period);
    if (s !== slot) {
      keep.push(i);
      slot = s;
    } else {
      keep[keep.length - 1] = i;
    }
  }
  return keep;
}

/** Points of normalised time a run is resampled to for the run comparison. */
export const GRID = 200;

/** `values` (at times `t`, increasing) at GRID points of normalised time s = (t - t0) / (t1 -
 * t0) in [0, 1], linearly interpolated. A run of one sample is constant. */
export function resample(t: ArrayLike<number>, values: ArrayLike<number>, points = GRID): number[] {
  const n = t.length;
  const out = new Array<number>(points);
  if (n === 0) return out.fill(NaN);
  const t0 = t[0];
  const span = t[n - 1] - t0;
  let j = 0;
  for (let i = 0; i < points; i++) {
    const at = t0 + (span * i) / (points - 1);
    while (j < n - 2 && t[j + 1] < at) j++;
    if (n === 1 || span <= 0) {
      out[i] = values[0];
      continue;
    }
    const w = (at - t[j]) / (t[j + 1] - t[j] || 1);
    out[i] = values[j] + Math.min(Math.max(w, 0), 1) * (values[j + 1] - values[j]);
  }
  return out;
}

/** uPlot columns (time first) reduced to at most `2 * buckets` points, for a chart about
 * `buckets` pixels wide: the samples are cut into `buckets` runs of consecutive samples, and
 * each run gives two points, at its first and last time, carrying each column's smallest and
 * largest value in the order they occurred. Every peak survives, moved in time by less than
 * one run (under a pixel); short columns come back as they are. */
export function envelope(cols: number[][], buckets: number): number[][] {
  const n = cols[0].length;
  const runs = Math.max(1, Math.floor(buckets));
  if (n <= 2 * runs) return cols;
  const out: number[][] = cols.map(() => new Array<number>(2 * runs));
  for (let r = 0; r < runs; r++) {
    const a = Math.floor((r * n) / runs);
    const b = Math.floor(((r + 1) * n) / runs); // exclusive; b - a >= 2 since n > 2 runs
    out[0][2 * r] = cols[0][a];
    out[0][2 * r + 1] = cols[0][b - 1];
    for (let c = 1; c < cols.length; c++) {
      const v = cols[c];
      let lo = a;
      let hi = a;
      for (let i = a + 1; i < b; i++) {
        // NaN (a gap, or a limit not set) is neither smaller nor larger: kept only if all are.
        if (v[i] < v[lo] || Number.isNaN(v[lo])) lo = i;
        if (v[i] > v[hi] || Number.isNaN(v[hi])) hi = i;
      }
      const [first, second] = lo <= hi ? [lo, hi] : [hi, lo];
      out[c][2 * r] = v[first];
      out[c][2 * r + 1] = v[second];
    }
  }
  return out;
}
