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
