/** A gamepad as the remote operator (docs/teleop.md), through the browser's Gamepad API.
 *
 * While a shoulder button (the deadman, L1/LB or R1/RB in the standard mapping) is held, the
 * sticks ask for a force in the base frame: the left stick's vertical for x (up is +x), its
 * horizontal for y (right is -y, so the arm goes where the stick points in the top view seen
 * from behind the robot), the right stick's vertical for z (up is +z). Full deflection is
 * MAX_FORCE_N, as a drag's largest force. The force is sent through the server at the
 * display rate while it lasts; letting go of the deadman, centring the sticks, hiding the tab
 * or unplugging the pad sends one zero force, and if even that is lost the bridge's own
 * deadman ramps the force out 100 ms after the last sample. */

import { MAX_FORCE_N, RENEW_MS } from "./spring";

/** The deadman buttons: L1/LB and R1/RB in the standard mapping. Either one will do. */
export const DEADMAN_BUTTONS = [4, 5];
/** A stick's dead zone, of full deflection: worn sticks rest off centre by several percent. */
export const DEAD_ZONE = 0.12;

/** What the mapping reads of a pad: its axes in [-1, 1] and whether each button is down. */
export interface PadReading {
  axes: readonly number[];
  pressed: readonly boolean[];
}

/** A stick's two axes with the radial dead zone taken out, rescaled so that the edge of the
 * zone is 0 and full deflection 1. */
function stick(x: number, y: number): [number, number] {
  const n = Math.hypot(x, y);
  if (!(n > DEAD_ZONE)) return [0, 0];
  const s = Math.min(1, (n - DEAD_ZONE) / (1 - DEAD_ZONE)) / n;
  return [x * s, y * s];
}

/** The force a pad asks for, N, in the base frame; null while no deadman button is held.
 * Pure, for the unit tests. Its norm is at most MAX_FORCE_N. */
export function padForce(r: PadReading): number[] | null {
  if (!DEADMAN_BUTTONS.some((b) => r.pressed[b])) return null;
  const axis = (i: number) => {
    const v = r.axes[i];
    return Number.isFinite(v) ? Math.max(-1, Math.min(1, v)) : 0;
  };
  const [lx, ly] = stick(axis(0), axis(1));
  const [, ry] = stick(0, axis(3));
  // (+ 0 turns the -0 of a centred axis into 0.)
  const f = [-ly * MAX_FORCE_N + 0, -lx * MAX_FORCE_N + 0, -ry * MAX_FORCE_N + 0];
  const n = Math.hypot(...f);
  return n > MAX_FORCE_N ? f.map((c) => (c * MAX_FORCE_N) / n) : f;
}

/** What the page shows of the pad. */
export interface PadStatus {
  id: string;
  deadman: boolean;
  force: number[] | null;
}

/** Polls the first connected pad every RENEW_MS and sends its force with `send` while the
 * deadman is held and a stick is deflected, one zero force when that ends. `busy()` says a
 * drag is under way: the pad then leaves the operator's channel to it. `show` gets the pad's
 * status after each poll (null without a pad). Returns the function that stops it (sending a
 * zero force if the pad was pushing). */
export function watchGamepad(
  send: (force: number[]) => Promise<unknown>,
  busy: () => boolean,
  show: (s: PadStatus | null) => void,
): () => void {
  let pushing = false;
  // After a refused send the pad stays silent until its deadman is let go: one error, not
  // thirty a second.
  let refused = false;
  const stop = () => {
    if (pushing) send([0, 0, 0]);
    pushing = false;
  };
  const poll = () => {
    const pads = navigator.getGamepads ? Array.from(navigator.getGamepads()) : [];
    const pad = pads.find((p) => p && p.connected) ?? null;
    if (!pad) {
      stop();
      show(null);
      return;
    }
    const reading = { axes: pad.axes, pressed: pad.buttons.map((b) => b.pressed) };
    const asked = document.hidden ? null : padForce(reading);
    if (asked === null) refused = false;
    // A drag under way owns the operator's channel: the pad neither pushes nor sends its zero.
    if (busy()) pushing = false;
    const force = asked && asked.some((c) => c !== 0) && !refused && !busy() ? asked : null;
    if (force) {
      pushing = true;
      send(force).catch(() => {
        refused = true;
        pushing = false;
      });
    } else stop();
    show({ id: pad.id, deadman: asked !== null, force });
  };
  const timer = window.setInterval(poll, RENEW_MS);
  return () => {
    window.clearInterval(timer);
    stop();
  };
}
