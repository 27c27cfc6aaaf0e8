/** The spring a drag pushes the arm with: pure, for the unit tests. */

import { norm } from "./format";

/** Stiffness of the spring, N/m. */
export const SPRING_N_PER_M = 400;
/** The largest force a drag applies, N.
 *
 * Why 20: idle, the operator's force jogs the held position at F / 200 N s/m (the bridge's
 * `teleop.jog_damping`), 0.1 m/s at 20 N; during a cycle it acts as a second person's push,
 * and the bridge fades it out between 0.15 and 0.25 m/s of the arm's speed, so that a yielded
 * arm (only D_d = 25 N s/m left resisting) settles near 0.22 m/s, under the supervisor's
 * 0.5 m/s. (Sent as a simulated person's push, as the drag once was, 15 N held for a second
 * faulted the arm at 0.5 m/s.) 20 N is half the bridge's operator cap, 40 N. */
export const MAX_FORCE_N = 20;
/** How often the force is renewed while a drag lasts, ms: about the display rate, well inside
 * the bridge's deadman (it obeys a sample for 100 ms). */
export const RENEW_MS = 33;

/** The spring's force on the end-effector at `p` towards `target`, capped at MAX_FORCE_N. */
export function springForce(target: ArrayLike<number>, p: ArrayLike<number>): number[] {
  const f = [0, 1, 2].map((i) => SPRING_N_PER_M * (target[i] - p[i]));
  const n = norm(f);
  return n > MAX_FORCE_N ? f.map((c) => (c * MAX_FORCE_N) / n) : f;
}
