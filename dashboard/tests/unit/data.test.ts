import { readFileSync } from "node:fs";
import { describe, expect, it } from "vitest";
import { duration, fmt, norm } from "../../src/format";
import { flatten, GAINS, setPath, SWITCHING, typeset } from "../../src/gains";
import { decimate, envelope, resample, Ring } from "../../src/ring";
import { MAX_FORCE_N, springForce } from "../../src/spring";
import { DEAD_ZONE, padForce } from "../../src/gamepad";
import { explainTiming, pathError } from "../../src/timing";
import { decode } from "../../src/stream";

describe("Ring", () => {
  it("keeps the newest samples in order when full", () => {
    const r = new Ring(3, ["a", "b"]);
    for (let i = 1; i <= 5; i++) r.push(i, [i * 10, -i]);
    expect(r.length).toBe(3);
    expect(r.window(-Infinity, Infinity)).toEqual([
      [3, 4, 5],
      [30, 40, 50],
      [-3, -4, -5],
    ]);
    expect(r.window(4, 5)).toEqual([
      [4, 5],
      [40, 50],
      [-4, -5],
    ]);
    expect(r.lastTime()).toBe(5);
  });
  it("starts over when time goes back (a restarted bridge)", () => {
    const r = new Ring(10, ["a"]);
    r.push(5, [1]);
    r.push(6, [2]);
    r.push(0.001, [3]);
    expect(r.window(-Infinity, Infinity)).toEqual([[0.001], [3]]);
  });
  it("refuses a wrong number of values and a bad capacity", () => {
    const r = new Ring(2, ["a", "b"]);
    expect(() => r.push(1, [1])).toThrow(/expected 2 values/);
    expect(() => new Ring(0, ["a"])).toThrow(/capacity/);
  });
});

describe("envelope", () => {
  // A noisy 3000-sample window (30 s at 100 Hz) with one spike, and a constant limit column.
  let seed = 7;
  const rand = () => (seed = (seed * 16807) % 2147483647) / 2147483647 - 0.5;
  const t = Array.from({ length: 3000 }, (_, i) => i / 100);
  const y = t.map((x, i) => Math.sin(x) + 0.1 * rand() + (i === 1234 ? 5 : 0));
  const lim = t.map(() => NaN);
  const out = envelope([t, y, lim], 360);
  it("keeps at most two points per bucket, in time order", () => {
    expect(out[0].length).toBeLessThanOrEqual(720);
    for (let i = 1; i < out[0].length; i++) expect(out[0][i]).toBeGreaterThanOrEqual(out[0][i - 1]);
  });
  it("keeps each run's extremes, found here by brute force over its time span", () => {
    for (let r = 0; r < out[0].length / 2; r++) {
      const [t0, t1] = [out[0][2 * r], out[0][2 * r + 1]];
      const span = y.filter((_, i) => t[i] >= t0 && t[i] <= t1);
      const got = [out[1][2 * r], out[1][2 * r + 1]];
      expect(Math.min(...got)).toBe(Math.min(...span));
      expect(Math.max(...got)).toBe(Math.max(...span));
    }
    expect(Math.max(...out[1])).toBe(Math.max(...y)); // the spike
    expect(out[2].every(Number.isNaN)).toBe(true);
  });
  it("returns a short window as it is", () => {
    const short = [t.slice(0, 500), y.slice(0, 500)];
    expect(envelope(short, 360)).toBe(short);
  });
});

describe("decimate", () => {
  it("keeps the newest sample of each slot", () => {
    const t = [0, 0.004, 0.009, 0.011, 0.019, 0.02, 0.05];
    expect(decimate(t, 0.01)).toEqual([2, 4, 5, 6]);
    expect(decimate([], 0.01)).toEqual([]);
  });
});

describe("decode", () => {
  const state = { seq: 1, t: 0.001, mode: "idle", p: [0, 0, 0.5], p_d: [0, 0, 0.5], f_ext: [0, 0, 0] };
  it("reads the three message kinds", () => {
    expect(decode(JSON.stringify({ type: "state", data: state }))?.type).toBe("state");
    expect(decode(JSON.stringify({ type: "health", data: { seq: 1 } }))?.type).toBe("health");
    expect(decode(JSON.stringify({ type: "event", data: { event: "cycle_started", cycle: 2 } }))).toEqual({
      type: "event",
      data: { event: "cycle_started", cycle: 2 },
    });
  });
  it("returns null for anything malformed, never throws", () => {
    for (const bad of [
      "",
      "{",
      "null",
      "[]",
      '{"type":"state"}',
      JSON.stringify({ type: "state", data: { ...state, p: [0, 0] } }),
      JSON.stringify({ type: "state", data: { ...state, seq: "1" } }),
      JSON.stringify({ type: "event", data: { cycle: 1 } }),
      JSON.stringify({ type: "other", data: {} }),
    ]) {
      expect(decode(bad)).toBeNull();
    }
  });
});

describe("format", () => {
  it("formats with units and significant digits", () => {
    expect(fmt(1234.5678, "N/m")).toBe("1230 N/m");
    expect(fmt(0.0123456, "m")).toBe("0.0123 m");
    expect(fmt(0.00001234, "m")).toBe("1.23e-5 m");
    expect(fmt(NaN)).toBe("–");
    expect(fmt(undefined)).toBe("–");
    expect(fmt(Infinity)).toBe("∞");
    expect(fmt(0, "J")).toBe("0 J");
  });
  it("norms and durations", () => {
    expect(norm([3, 4, 12])).toBe(13);
    expect(duration(75.25)).toBe("1:15.3");
    expect(duration(-1)).toBe("–");
  });
});

describe("gains", () => {
  it("has a unit and range for every parameter of config/controller.toml", () => {
    const toml = readFileSync(new URL("../../../config/controller.toml", import.meta.url), "utf8");
    let section = "";
    const keys: string[] = [];
    for (const line of toml.split("\n")) {
      const s = line.match(/^\[(\w+)\]/);
      if (s) section = s[1];
      const k = line.match(/^(\w+)\s*=/);
      if (k && section) keys.push(`${section}.${k[1]}`);
    }
    expect(keys.length).toBeGreaterThan(15);
    for (const k of keys.filter((k) => k !== "tank.switching")) expect(GAINS[k], k).toBeDefined();
  });
  it("is the controller's own table, typeset", () => {
    expect(GAINS["stiffness.k_f"].unit).toBe("√(N/m)/s");
    expect(GAINS["impedance.d_d"].unit).toBe("N·s/m");
    expect(GAINS["rotation.d"].unit).toBe("Nm·s/rad");
    expect(GAINS["timing.n_y"].unit).toBe("s/m²");
    expect(GAINS["impedance.k_c"].range).toBe("(0, 5000 − k_max]");
    expect(GAINS["rotation.k_max"].range).toBe("(0, 300) and k_c + k_max ≤ 2000 d");
    expect(GAINS["rotation.d"].max).toBe(0.14);
    expect(GAINS["timing.law"].options).toEqual(["robust", "synchronized", "phase_stopping", "fixed"]);
    expect(typeset("a >= b - c")).toBe("a ≥ b − c");
    expect(SWITCHING.kinds).toEqual(["hard", "smooth"]);
    expect(SWITCHING.bands.map((b) => [b.key, b.default])).toEqual([
      ["band_low", 0.01],
      ["band_high", 0.5],
      ["band_power", 0.001],
    ]);
  });
  it("flattens, sets and parses", () => {
    const g = {
      stiffness: { k_max: 2000 },
      tank: { switching: { kind: "hard" } },
      impedance: { d_d: [25, 25, 25] },
    };
    expect(flatten(g)).toEqual([
      ["stiffness.k_max", 2000],
      ["tank.switching", { kind: "hard" }],
      ["impedance.d_d", [25, 25, 25]],
    ]);
    setPath(g, "stiffness.k_max", 1500);
    expect(g.stiffness.k_max).toBe(1500);
  });
});

describe("pathError", () => {
  it("splits the error along the reference's direction of travel and across it", () => {
    // Moving along +y; the arm 3 mm behind and 4 mm to the side: a 3 mm lag, 4 mm across.
    const e = pathError([0.004, -0.003, 0], [0, 0, 0], [0, 0.05, 0]);
    expect(e.along).toBeCloseTo(-0.003, 12);
    expect(e.normal).toBeCloseTo(0.004, 12);
    // Ahead along a diagonal: all of it along, nothing across.
    const d = pathError([0.01, 0.01, 0], [0, 0, 0], [1, 1, 0]);
    expect(d.along).toBeCloseTo(Math.SQRT2 * 0.01, 12);
    expect(d.normal).toBeCloseTo(0, 9);
  });
  it("has no direction at rest: the whole error is across", () => {
    expect(pathError([0, 0.003, 0.004], [0, 0, 0], [0, 0, 0])).toEqual({ along: 0, normal: 0.005 });
  });
});

describe("explainTiming", () => {
  it("names the law in force and its gains' values", () => {
    const robust = explainTiming({ law: "robust", a_tau: 800, n_y: 1e5, lag_band: 0.003, touch_hold: 1 });
    expect(robust).toContain('"robust"');
    expect(robust).toContain("±3 mm");
    expect(robust).toContain("1 s");
    expect(explainTiming({ law: "synchronized", a_tau: 800, n_y: 1e5 })).toContain("whoever caused it");
    expect(explainTiming({ law: "phase_stopping", n_x: 100 })).toContain("n_x = 100/m");
    expect(explainTiming({ law: "fixed" })).toContain("tau stays at tau_s");
    expect(explainTiming({ law: "wobbly" })).toContain('unknown timing law "wobbly"');
    expect(explainTiming(null)).toContain("not loaded");
  });
});

describe("resample", () => {
  it("is exact for a linear signal over normalised time, whatever the spacing", () => {
    const t = [2, 2.1, 2.5, 3.7, 4];
    const v = t.map((x) => 3 * x - 1);
    const r = resample(t, v, 5);
    // s = 0, 0.25, 0.5, 0.75, 1 of [2, 4].
    [2, 2.5, 3, 3.5, 4].forEach((x, i) => expect(r[i]).toBeCloseTo(3 * x - 1, 12));
  });
  it("keeps a one-sample run constant and an empty one NaN", () => {
    expect(resample([1], [7], 3)).toEqual([7, 7, 7]);
    expect(resample([], [], 2).every(Number.isNaN)).toBe(true);
  });
});

describe("springForce", () => {
  it("pulls towards the target at 400 N/m and never beyond the cap", () => {
    expect(springForce([0.01, 0, 0], [0, 0, 0])).toEqual([4, 0, 0]);
    // Idle, the jog: F / 200 N s/m at most the bridge's 0.15 m/s; within its 40 N cap.
    expect(MAX_FORCE_N / 200).toBeLessThanOrEqual(0.15);
    expect(MAX_FORCE_N).toBeLessThanOrEqual(40);
    // During a cycle, against D_d = 25 N s/m with the fade from 0.15 to 0.25 m/s: the speed
    // where the faded force meets the damping, under the 0.5 m/s limit.
    const v = (MAX_FORCE_N * 0.25) / 0.1 / (MAX_FORCE_N / 0.1 + 25);
    expect(v).toBeLessThan(0.5 * 0.7);
    const f = springForce([1, 1, 0], [0, 0, 0]);
    expect(Math.hypot(f[0], f[1], f[2])).toBeCloseTo(MAX_FORCE_N, 9);
    expect(f[0]).toBeCloseTo(f[1], 12);
  });
});

describe("padForce", () => {
  const pressed = (...down: number[]) => Array.from({ length: 17 }, (_, i) => down.includes(i));
  it("asks for nothing without the deadman, whatever the sticks say", () => {
    expect(padForce({ axes: [1, -1, 0, -1], pressed: pressed() })).toBeNull();
    expect(padForce({ axes: [1, -1, 0, -1], pressed: pressed(0, 1, 2, 3, 6, 7) })).toBeNull();
  });
  it("maps the sticks to the base frame with either shoulder button held", () => {
    // Left stick up: +x at full force; right: -y; right stick up: +z.
    expect(padForce({ axes: [0, -1, 0, 0], pressed: pressed(4) })).toEqual([MAX_FORCE_N, 0, 0]);
    expect(padForce({ axes: [1, 0, 0, 0], pressed: pressed(5) })).toEqual([0, -MAX_FORCE_N, 0]);
    expect(padForce({ axes: [0, 0, 0, -1], pressed: pressed(4) })).toEqual([0, 0, MAX_FORCE_N]);
  });
  it("ignores a stick resting inside its dead zone and rises from zero at its edge", () => {
    expect(padForce({ axes: [0.08, 0.08, 0, 0.1], pressed: pressed(4) })).toEqual([0, 0, 0]);
    const [x] = padForce({ axes: [0, -(DEAD_ZONE + 0.01), 0, 0], pressed: pressed(4) })!;
    expect(x).toBeGreaterThan(0);
    expect(x).toBeLessThan(0.02 * MAX_FORCE_N);
  });
  it("never asks for more than the cap, and nothing of a broken axis", () => {
    const f = padForce({ axes: [1, -1, 0, -1], pressed: pressed(4) })!;
    expect(Math.hypot(...f)).toBeCloseTo(MAX_FORCE_N, 9);
    expect(padForce({ axes: [NaN, -5, 0, Infinity], pressed: pressed(4) })).toEqual([MAX_FORCE_N, 0, 0]);
  });
});
