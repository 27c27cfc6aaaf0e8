// Generated from control/src/params_doc.rs: do not edit.
// `PHRI_BLESS=1 cargo test -p phri-control --test params_doc` regenerates it.

/** Unit, range and help of a controller parameter, by its dotted path. */
export interface Meta {
  unit: string;
  range: string;
  help: string;
  /** The choices, for a parameter that is one of a few words. */
  options?: string[];
  /** Constant bounds of a number (what the range's other-parameter bounds leave out is
   * the server's to check). */
  min?: number;
  max?: number;
}

export const PARAMS: Record<string, Meta> = {
  "timing.law": { unit: "", range: "robust | synchronized | phase_stopping | fixed", help: "which law drives the DMP's time", options: ["robust", "synchronized", "phase_stopping", "fixed"] },
  "timing.a_tau": { unit: "1/s", range: "(0, 1e5]", help: "how fast tau follows its target (5)", min: 0.0, max: 100000.0 },
  "timing.n_y": { unit: "s/m^2", range: "[0, 1e9]", help: "gain of xi (6); 0.1 mm lag at 5 cm/s moves xi by 0.5", min: 0.0, max: 1000000000.0 },
  "timing.eps": { unit: "1", range: "(0, 1e-3]", help: "epsilon of (5)", min: 0.0, max: 0.001 },
  "timing.lag_band": { unit: "m", range: "[0, 0.05]", help: "along-path lead or lag the robust law ignores", min: 0.0, max: 0.05 },
  "timing.touch_hold": { unit: "s", range: "[0, 10]", help: "the band is closed for a lag while a person's force is felt and this long after", min: 0.0, max: 10.0 },
  "timing.touch_force": { unit: "N", range: "[0, 100]", help: "a change of the force estimate this large from its tared level is a touch too, and of the moment estimate at lambda_2's ratio (0: off)", min: 0.0, max: 100.0 },
  "timing.tau_min_ratio": { unit: "1", range: "(0, 1)", help: "tau >= ratio tau_s (0.1: at most 10x faster than demonstrated)", min: 0.0, max: 1.0 },
  "timing.tau_max_ratio": { unit: "1", range: "(1, 1e9]", help: "tau <= ratio tau_s (1e4: the phase practically stopped)", min: 1.0, max: 1000000000.0 },
  "timing.n_x": { unit: "1/m", range: "[0, 1e6]", help: "phase-stopping gain, used only by \"phase_stopping\"", min: 0.0, max: 1000000.0 },
  "stiffness.k_max": { unit: "N/m", range: "(0, 5000 - k_c]", help: "largest added stiffness (13)", min: 0.0 },
  "stiffness.k_f": { unit: "sqrt(N/m)/s", range: "[0, 1e4]", help: "rate gain (14)", min: 0.0, max: 10000.0 },
  "stiffness.w_min": { unit: "sqrt(N/m)", range: "[0, 1e4]", help: "minimum rise rate at k = 0 (15)", min: 0.0, max: 10000.0 },
  "stiffness.lambda_1": { unit: "m", range: "(0, 10]", help: "tracking-error threshold (14)", min: 0.0, max: 10.0 },
  "stiffness.lambda_2": { unit: "N", range: "(0, 1e4]", help: "force threshold (14)", min: 0.0, max: 10000.0 },
  "stiffness.k_init": { unit: "N/m", range: "[0, k_max]", help: "k at the start of a cycle", min: 0.0 },
  "force_filter.cutoff_hz": { unit: "Hz", range: "[0, 1000]", help: "first-order low-pass, 0 = off", min: 0.0, max: 1000.0 },
  "force_filter.dead_band": { unit: "N", range: "[0, 100]", help: "radial dead band", min: 0.0, max: 100.0 },
  "tank.initial": { unit: "J", range: "[0, max]", help: "p_t(0)", min: 0.0 },
  "tank.max": { unit: "J", range: "(0, 1e4]", help: "upper bound of p_t", min: 0.0, max: 10000.0 },
  "impedance.k_c": { unit: "N/m", range: "(0, 5000 - k_max]", help: "k_c + k_max at most 5000 (LWR4+)", min: 0.0 },
  "impedance.d_d": { unit: "N s/m", range: "each (0, 2 sqrt((k_c + k_max) 7.4 kg)] and >= 0.1 sqrt((k_c + k_max) 7.4 kg)", help: "damping ratio 0.05 to 1", min: 0.0 },
  "impedance.feedforward": { unit: "", range: "true | false", help: "add Lambda p_d_ddot + C p_d_dot when a model is given" },
  "impedance.observer_hz": { unit: "Hz", range: "[0, 20]", help: "disturbance observer's bandwidth; 0 is off", min: 0.0, max: 20.0 },
  "impedance.observer_cap": { unit: "N", range: "(0, 40]", help: "largest force the observer commands", min: 0.0, max: 40.0 },
  "finish.goal_tolerance": { unit: "m", range: "(0, 1]", help: "reference this close to the goal ...", min: 0.0, max: 1.0 },
  "finish.speed_tolerance": { unit: "m/s", range: "(0, 10]", help: "... and this slow, with the phase at exp(-a_x)", min: 0.0, max: 10.0 },
  "rotation.k_c": { unit: "Nm/rad", range: "(0, 300 - k_max]", help: "constant rotational stiffness (10)", min: 0.0 },
  "rotation.d": { unit: "Nm s/rad", range: "(0, 0.14]", help: "rotational damping (link 7 sampled at 1 kHz)", min: 0.0, max: 0.14 },
  "rotation.k_max": { unit: "Nm/rad", range: "(0, 300) and k_c + k_max <= 2000 d", help: "largest added stiffness (13)", min: 0.0, max: 300.0 },
  "rotation.k_f": { unit: "sqrt(Nm/rad)/s", range: "[0, 1e4]", help: "rate gain (14)", min: 0.0, max: 10000.0 },
  "rotation.w_min": { unit: "sqrt(Nm/rad)", range: "[0, 1e4]", help: "minimum rise rate at k = 0 (15)", min: 0.0, max: 10000.0 },
  "rotation.lambda_1": { unit: "rad", range: "(0, 3.2]", help: "orientation-error threshold (14)", min: 0.0, max: 3.2 },
  "rotation.lambda_2": { unit: "Nm", range: "(0, 1e3]", help: "moment threshold (14)", min: 0.0, max: 1000.0 },
  "rotation.k_init": { unit: "Nm/rad", range: "[0, k_max]", help: "k at the start of a cycle", min: 0.0 },
  "rotation.dead_band": { unit: "Nm", range: "[0, 100]", help: "the moment's dead band (after force_filter's low-pass)", min: 0.0, max: 100.0 },
  "rotation.weight": { unit: "m/rad", range: "[0, 10]", help: "a rad along the turn counts as this along the path (6)", min: 0.0, max: 10.0 },
};

/** The tank's switching kinds and the smooth kind's bands with their defaults
 * (control::TankSwitching). */
export const SWITCHING = {
  kinds: ["hard", "smooth"],
  bands: [
    { key: "band_low", unit: "J", range: "(0, max)", default: 0.01, help: "below this the tank is treated as empty" },
    { key: "band_high", unit: "J", range: "(0, max)", default: 0.5, help: "this far below the top it is treated as full" },
    { key: "band_power", unit: "W", range: "(0, 1e3]", default: 0.001, help: "power band of beta's blend" },
  ],
};
