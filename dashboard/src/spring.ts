/** The spring a drag pushes the simulated arm with: pure, for the unit tests. */

import { norm } from "./format";

/** Stiffness of the spring, N/m. */
export const SPRING_N_PER_M = 400;
/** The largest force a drag applies, N.
 *
 * Why 8: a push the robot yields to lowers k towards zero, and what is left is the damping,
 * D_d = 25 N s/m by default, so a steady force F moves the arm at about F / D_d. 8 N is 0.32
 * m/s, a third under the supervisor's 0.5 m/s end-effector limit; a 15 N push held for a second
 * faulted the arm at 0.5 m/s. 8 N is still past the force conditioner's 5 N dead band, so k
 * falls. */
export const MAX_FORCE_N = 8;
/** How often the force is renewed, ms (the bridge drops a force 200 ms after its last renewal). */
export const RENEW_MS = 100;

/** The spring's force on the end-effector at `p` towards `target`, capped at MAX_FORCE_N. */
export function springForce(target: ArrayLike<number>, p: ArrayLike<number>): number[] {
  const f = [0, 1, 2].map((i) => SPRING_N_PER_M * (target[i] - p[i]));
  const n = norm(f);
  return n > MAX_FORCE_N ? f.map((c) => (c * MAX_FORCE_N) / n) : f;
}
