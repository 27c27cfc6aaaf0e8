/** Paths in two orthographic projections, top (x-y) and side (x-z), side by side in a canvas:
 * the Live view draws this cycle's in it, the run comparison several runs' at once. */

type Point = ArrayLike<number>;

export const VIEWS = [
  { name: "top (x-y)", a: 0, b: 1 },
  { name: "side (x-z)", a: 0, b: 2 },
];

/** A polyline to draw: its points, colour and width in pixels. */
export interface Layer {
  points: Point[];
  color: string;
  width: number;
  /** Draw every `stride`-th point only. */
  stride?: number;
}

export interface Bounds {
  lo: number[];
  hi: number[];
}

/** A box around `points`, at least 0.2 m wide on each axis, with a margin. */
export function boundsOf(points: Iterable<Point>): Bounds {
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (const p of points)
    for (let i = 0; i < 3; i++) {
      lo[i] = Math.min(lo[i], p[i]);
      hi[i] = Math.max(hi[i], p[i]);
    }
  for (let i = 0; i < 3; i++) {
    if (!Number.isFinite(lo[i])) [lo[i], hi[i]] = [-0.5, 0.5];
    const c = (lo[i] + hi[i]) / 2;
    const half = Math.max((hi[i] - lo[i]) / 2, 0.1) * 1.2;
    [lo[i], hi[i]] = [c - half, c + half];
  }
  return { lo, hi };
}

/** Screen position of point p in view vi of the canvas, and back, for bounds `b`. */
export function projector(canvas: HTMLCanvasElement, { lo, hi }: Bounds) {
  const w = canvas.width / 2;
  const h = canvas.height;
  const scale = Math.min(
    ...VIEWS.map((v) => Math.min((w - 40) / (hi[v.a] - lo[v.a]), (h - 40) / (hi[v.b] - lo[v.b]))),
  );
  const to = (vi: number, p: Point) => {
    const v = VIEWS[vi];
    return [vi * w + 20 + (p[v.a] - lo[v.a]) * scale, h - 20 - (p[v.b] - lo[v.b]) * scale];
  };
  const from = (vi: number, x: number, y: number) => {
    const v = VIEWS[vi];
    return [(x - vi * w - 20) / scale + lo[v.a], (h - 20 - y) / scale + lo[v.b]];
  };
  return { to, from, w };
}

/** Clears the canvas and draws the frames of both views and `layers` in each; `each` draws
 * more into view vi. */
export function drawViews(
  canvas: HTMLCanvasElement,
  bounds: Bounds,
  layers: Layer[],
  each?: (g: CanvasRenderingContext2D, vi: number, to: (vi: number, p: Point) => number[]) => void,
) {
  const g = canvas.getContext("2d")!;
  g.clearRect(0, 0, canvas.width, canvas.height);
  const { to, w } = projector(canvas, bounds);
  for (let vi = 0; vi < VIEWS.length; vi++) {
    g.strokeStyle = "#ddd";
    g.strokeRect(vi * w + 4, 4, w - 8, canvas.height - 8);
    g.fillStyle = "#666";
    g.font = "12px sans-serif";
    g.fillText(VIEWS[vi].name, vi * w + 10, 18);
    for (const { points, color, width, stride = 1 } of layers) {
      if (points.length < 2) continue;
      g.strokeStyle = color;
      g.lineWidth = width;
      g.beginPath();
      for (let i = 0; i < points.length; i += stride) {
        const [x, y] = to(vi, points[i]);
        if (i === 0) g.moveTo(x, y);
        else g.lineTo(x, y);
      }
      g.stroke();
    }
    each?.(g, vi, to);
  }
}
