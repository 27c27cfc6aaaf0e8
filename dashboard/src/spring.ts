/** The spring a drag pushes the simulated arm with: pure, for the unit tests. */

import { norm } from "./format";

/** Stiffness of the spring, N/m. */
export const SPRING_N_PER_M = 400;
/** The largest force a drag applies, N. */
export const MAX_FORCE_N = 60;
/** How often the force is renewed, ms (the bridge drops a force 200 ms after its last renewal). */
export const RENEW_MS = 100;

/** The spring's force on the end-effector at `p` towards `target`, capped at MAX_FORCE_N. */
export function springForce(target: ArrayLike<number>, p: ArrayLike<number>): number[] {
  const f = [0, 1, 2].map((i) => SPRING_N_PER_M * (target[i] - p[i]));
  const n = norm(f);
  return n > MAX_FORCE_N ? f.map((c) => (c * MAX_FORCE_N) / n) : f;
}
