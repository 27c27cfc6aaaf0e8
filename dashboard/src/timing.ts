/** What drives tau, for people: the tracking error split along and across the path, and the
 * timing law in force explained from the gains (control/src/duration.rs, docs/control.md). */

/** The tracking error `e = p - p_d` split along the reference's direction of travel
 * `v_d / |v_d|` (`along`: positive when the arm leads its reference, negative when it lags)
 * and across it (`normal`, the length of the rest), m. The law's coupling `e^T z` is
 * `along · |z|`. At rest (`|v_d|` below 1 µm/s) there is no direction: `along` is 0 and
 * `normal` is the whole `|e|`. */
export function pathError(
  p: ArrayLike<number>,
  pd: ArrayLike<number>,
  vd: ArrayLike<number>,
): { along: number; normal: number } {
  const e = [p[0] - pd[0], p[1] - pd[1], p[2] - pd[2]];
  const speed = Math.hypot(vd[0], vd[1], vd[2]);
  const whole = Math.hypot(e[0], e[1], e[2]);
  if (!(speed > 1e-6)) return { along: 0, normal: whole };
  const along = (e[0] * vd[0] + e[1] * vd[1] + e[2] * vd[2]) / speed;
  return { along, normal: Math.sqrt(Math.max(whole * whole - along * along, 0)) };
}

type Timing = Record<string, unknown>;

const num = (t: Timing, k: string) => (typeof t[k] === "number" ? (t[k] as number) : NaN);
const mm = (m: number) => `${+(m * 1000).toPrecision(3)} mm`;

/** What moves tau under the timing law of `timing` (the gains' `timing` section). */
export function explainTiming(timing: Timing | null | undefined): string {
  if (!timing) return "tau: the robot's gains are not loaded yet.";
  const law = String(timing.law);
  const rate = `tau follows tau_s / xi at a_tau = ${num(timing, "a_tau")}/s (eq. 5)`;
  switch (law) {
    case "robust":
      return (
        `Law "robust" (the default). ${rate}, with xi = 1 + n_y (e·z) / tau_s (eq. 6, n_y = ${num(timing, "n_y")} s/m²). ` +
        `Only the along-path lead or lag beyond ±${mm(num(timing, "lag_band"))} (timing.lag_band) counts while nobody ` +
        `touches the arm, so friction and tracking lag inside that band leave tau at tau_s. ` +
        `While a person's force is felt (past the dead band, or a change of more than ${num(timing, "touch_force")} N ` +
        `from the tared estimate: timing.touch_force), and ${num(timing, "touch_hold")} s after (timing.touch_hold), every lag counts: ` +
        `a person who leads shortens tau, a person who holds the arm stops the phase (xi ≤ 0).`
      );
    case "synchronized":
      return (
        `Law "synchronized" (the paper's eqs. 5-6 literally). ${rate}, with xi = 1 + n_y (e·z) / tau ` +
        `(n_y = ${num(timing, "n_y")} s/m²). Every along-path error moves tau, whoever caused it: ` +
        `friction that makes the arm lag lengthens tau just as a person holding it does.`
      );
    case "phase_stopping":
      return (
        `Law "phase_stopping" (section III.A's baseline). tau stays at tau_s; the phase slows as the ` +
        `tracking error grows, tau ẋ = -a_x x / (1 + n_x |p - y|), n_x = ${num(timing, "n_x")}/m.`
      );
    case "fixed":
      return `Law "fixed" (plain DMP, eq. 4). tau stays at tau_s: nothing the arm or a person does changes it.`;
    default:
      return `tau: unknown timing law "${law}".`;
  }
}
