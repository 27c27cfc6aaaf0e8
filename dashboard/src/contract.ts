// Generated from the phri-contract crate (contract/src/schema.rs): do not edit.
// `PHRI_BLESS=1 cargo test -p phri-contract --test generated` regenerates it.

/**
 * The answer to an accepted command (`cmd/model`, `cmd/cycle`, `cmd/teach`,
 * `cmd/virtual_force`; `cmd/gains` answers the gains in effect).
 */
export interface Ack {
  /** For a virtual force: how long it holds unless renewed, ms. */
  expires_ms?: number | null;
  /** Always true. */
  ok: boolean;
}

/**
 * The payload of `cmd/acknowledge`: which recording the server has stored, as
 * [`crate::RecordingEntry`] names it.
 */
export interface AcknowledgeRequest {
  /** The bridge process that recorded it. */
  bridge: string;
  /** Its number. */
  cycle: number;
}

/** `cmd/cycle`. */
export type CycleAction =
  /** Start a cycle with the loaded model (a move to its start first if needed). */
  | "start"
  /** Stop whatever runs: a controlled stop, holding the current pose. */
  | "stop"
  /** Leave the fault state. */
  | "reset";

/** The payload of `cmd/cycle`: `{"action": "start" | "stop" | "reset"}`. */
export interface CycleRequest {
  /** What to do. */
  action: CycleAction;
}

/** The body of an error reply of any queryable: nothing was applied. */
export interface ErrorReply {
  /** What was wrong, and where. */
  error: string;
}

/**
 * Something that happened, on `events` (the bridge's) and on the dashboard's stream (the
 * bridge's and the server's).
 */
export type Event =
  /** A model was swapped in. */
  | {
    event: "model_swapped";
  }
  /** Gains were applied. */
  | {
    event: "gains_applied";
  }
  /**
   * The link computes the controller's moment once a period itself (FRI's torque mode),
   * which a light wrist bounds (`fri.rot_stiffness`, `fri.rot_damping`,
   * docs/real-robot.md): the gains of the orientation run scaled into that bound as a
   * whole, stiffnesses by `scale` and the damping and the rates by `sqrt(scale)`, the same
   * damping ratio and time course. Emitted with a model or gains whose rotation does not
   * fit.
   */
  | {
    /** `rotation.d` in force, Nm s/rad. */
    damping: number;
    event: "rotation_scaled";
    /** The stiffnesses' factor, in (0, 1). */
    scale: number;
    /** `rotation.k_c + rotation.k_max` in force, Nm/rad. */
    stiffness: number;
  }
  /** Moving to the DMP's start. */
  | {
    /** Cycle number. */
    cycle: number;
    event: "moving_to_start";
  }
  /** A cycle started. */
  | {
    /** Cycle number. */
    cycle: number;
    event: "cycle_started";
  }
  /** A cycle finished on its own. */
  | {
    /** Cycle number. */
    cycle: number;
    /** Duration, s. */
    duration: number;
    event: "cycle_finished";
  }
  /** A cycle was stopped or faulted. */
  | {
    /** Cycle number. */
    cycle: number;
    event: "cycle_aborted";
  }
  /** A teach session started. */
  | {
    /** Recording number (shares the cycle counter). */
    cycle: number;
    event: "teach_started";
  }
  /** A teach session ended. */
  | {
    /** Recording number. */
    cycle: number;
    event: "teach_finished";
    /** Samples recorded. */
    samples: number;
  }
  /** The supervisor or the link stopped the robot, or the loop ended. */
  | {
    event: "faulted";
    /** Why. */
    fault: Fault;
  }
  /** The fault was reset. */
  | {
    event: "fault_reset";
  }
  /**
   * The robot's controller took the arm back while the bridge only held it (FRI fell back
   * to monitor mode while idle; the KRC holds the arm itself). Nothing was running, so
   * this is not a fault: the hold is re-anchored where the arm is and the link asks for
   * command mode again. The same while a cycle, a teach session or a move runs is a
   * [`Fault::Link`].
   */
  | {
    event: "link_interrupted";
    /** What the link said. */
    reason: string;
  }
  /**
   * The commanded force F_c was above the cap and was scaled down to it before it was
   * sent (once per episode: the first period above the cap).
   */
  | {
    /** The cap, N. */
    cap: number;
    event: "force_limited";
    /** |F_c| as computed, N. */
    force: number;
  }
  /** A finished recording can be fetched from `cycles/<cycle>`. */
  | {
    /** The bridge process (its Zenoh id): cycle numbers restart with a new process. */
    bridge: string;
    /** Its number. */
    cycle: number;
    event: "recording_ready";
    /** Cycle or teach. */
    kind: RecordingKind;
    /** Samples it holds. */
    samples: number;
  }
  /** The server stored a run (server-side, on the stream only). */
  | {
    /** The bridge's cycle number. */
    cycle: number;
    event: "run_stored";
    /** Cycle or teach. */
    kind: RecordingKind;
    /** The run's id under /api/runs. */
    run_id: number;
  }
  /**
   * The server trained a model from a run and loaded it for the next cycle
   * (server-side, on the stream only).
   */
  | {
    event: "model_retrained";
    /** The new model. */
    model_id: number;
    /** The run it learned from. */
    run_id: number;
    /** Its version in the model's lineage. */
    version: number;
  };

/** Why the robot was stopped. Every variant names what and how much. */
export type Fault =
  /** A value was NaN or infinite. */
  | {
    kind: "non_finite";
    /** Which signal. */
    signal: string;
  }
  /** A position left the workspace box. */
  | {
    /** Axis 0, 1, 2. */
    axis: number;
    kind: "workspace";
    /** Which position ("measured" or "desired"). */
    signal: string;
    /** Its value, m. */
    value: number;
  }
  /** The reference moved too fast. */
  | {
    kind: "reference_speed";
    /** Speed, m/s. */
    speed: number;
  }
  /** The end-effector moved too fast. */
  | {
    kind: "speed";
    /** Speed, m/s. */
    speed: number;
  }
  /** The external force was too large. */
  | {
    /** Force, N. */
    force: number;
    kind: "external_force";
  }
  /** The commanded force F_c exceeded the budget. */
  | {
    /** Force, N. */
    force: number;
    kind: "command_force";
  }
  /** The commanded moment M_c exceeded the budget. */
  | {
    kind: "command_moment";
    /** Moment, Nm. */
    moment: number;
  }
  /** The added stiffness rose too fast. */
  | {
    /** Before, N/m. */
    from: number;
    kind: "stiffness_jump";
    /** After, N/m. */
    to: number;
  }
  /** The reference jumped. */
  | {
    /** Distance, m. */
    distance: number;
    kind: "reference_jump";
  }
  /** A joint is near or beyond its position limit. */
  | {
    /** Joint index 0..7. */
    joint: number;
    kind: "joint_position";
    /** Value, rad. */
    value: number;
  }
  /** A joint moved too fast. */
  | {
    /** Joint index. */
    joint: number;
    kind: "joint_velocity";
    /** Value, rad/s. */
    value: number;
  }
  /** A joint torque exceeded its limit. */
  | {
    /** Joint index. */
    joint: number;
    kind: "joint_torque";
    /** Value, Nm. */
    value: number;
  }
  /** Too many measurements missing in a row. */
  | {
    /** How many. */
    count: number;
    kind: "missed_measurements";
  }
  /**
   * The robot link reported a fault (FRI fell back to monitor mode while something ran,
   * the drives powered off while commanding, a simulated joint torque saturated).
   */
  | {
    kind: "link";
    /** What the link said. */
    reason: string;
  }
  /** The operator stopped the robot with the stop command while faults were latched. */
  | {
    kind: "commanded";
  }
  /**
   * The control loop itself ended (a panic, the link failed): the bridge announces it and
   * goes away.
   */
  | {
    kind: "loop_stopped";
    /** How it ended. */
    reason: string;
  };

/** The loop's health over the last reporting interval. */
export interface HealthReport {
  /** Commands dropped because they waited past their deadline (total). */
  commands_expired: number;
  /** Compute time of one period (measurement to command). */
  compute: Percentiles;
  /**
   * Periods in which F_c was scaled down to `limits.max_command_force`, or M_c to
   * `limits.max_command_moment` (total).
   */
  force_limited: number;
  /** FRI quality (0 unacceptable .. 3 perfect), or 3 for the simulator. */
  fri_quality: number;
  /** FRI state: 0 off, 1 monitor, 2 command; 2 for the simulator. */
  fri_state: number;
  /** Periods whose deadline passed before the command was sent. */
  missed_deadlines: number;
  /** Consecutive missing measurements right now (FRI). */
  missed_measurements: number;
  /** State samples dropped because the publishing side was behind (total). */
  queue_drops: number;
  /** Datagrams that did not count as a measurement: foreign, stale or malformed (FRI, total). */
  rejected_datagrams: number;
  /** Period counter at the end of the interval. */
  seq: number;
  /** Time since start, s. */
  t: number;
  /** `teleop` samples taken (total). */
  teleop_received?: number;
  /**
   * `teleop` samples refused because the robot did not execute commands when they arrived
   * (FRI monitor mode, drives off, no measurement): a jog then would wind the set-point up
   * (total).
   */
  teleop_refused?: number;
  /**
   * `teleop` samples dropped as malformed (not the payload, a force component not finite
   * or above 1000 N) or out of order (a `seq` not above the last one) (total).
   */
  teleop_rejected?: number;
  /**
   * `teleop` samples dropped as stale: older than `teleop.max_age` when they arrived, or
   * stamped that far in the future (total).
   */
  teleop_stale?: number;
  /** Periods in which the joint torques were scaled down to `limits.joint_torque` (total). */
  torque_limited: number;
  /** Wake-up latency (actual minus deadline), sim backend. */
  wakeup: Percentiles;
}

/** The bridge's mode. */
export type Mode =
  /** Holding the current pose, stiff. */
  | "idle"
  /** A smooth, speed-limited move to the DMP's start. */
  | "moving_to_start"
  /** A DMP execution cycle with synchronization, variable stiffness and the tank. */
  | "running"
  /** Kinesthetic demonstration: gravity compensation, no added stiffness, recording. */
  | "teach"
  /** Controlled stop after a fault; needs an explicit reset. */
  | "fault";

/** FNV-1a (64 bit) of the model's JSON, 16 hex digits */
export type ModelFingerprint = string;

/** Percentiles of a latency histogram, microseconds. */
export interface Percentiles {
  /** Samples. */
  count: number;
  /** Largest value, us (exact). */
  max_us: number;
  /** Mean, us. */
  mean_us: number;
  /** Median, us (bucket upper bound). */
  p50_us: number;
  /** 99.9th percentile, us. */
  p999_us: number;
  /** 99th percentile, us. */
  p99_us: number;
}

/** A recording as `cycles/<n>` answers it. */
export interface Recording {
  /** The bridge process (its Zenoh id): cycle numbers restart with a new process. */
  bridge: string;
  /** Finished on its own (false: stopped, faulted or the buffer was full). */
  complete: boolean;
  /** Its number. */
  cycle: number;
  /** Samples that did not fit in the bridge's buffer. */
  dropped: number;
  /** Cycle or teach. */
  kind: RecordingKind;
  /**
   * The model the cycle ran, as the bridge had it at the cycle's start (none for a teach
   * session).
   */
  model?: ModelFingerprint | null;
  /** Every period. */
  samples: Sample[];
}

/** One recording in [`RecordingIndex`]. */
export interface RecordingEntry {
  /**
   * The server acknowledged it: the bridge's copy on disk is gone (it stays readable
   * while it is among the last ones kept in memory).
   */
  acknowledged: boolean;
  /**
   * The bridge process that recorded it (an earlier process of this bridge, for a
   * recording kept on disk across a restart).
   */
  bridge: string;
  /** Finished on its own. */
  complete: boolean;
  /** Its number (unique for the robot across the bridge's restarts). */
  cycle: number;
  /** Cycle or teach. */
  kind: RecordingKind;
  /** Samples it holds. */
  samples: number;
}

/**
 * What `cycles/index` answers: the recordings the bridge keeps (in memory, or on disk until
 * the server acknowledges them), oldest first.
 */
export interface RecordingIndex {
  /** The bridge process (its Zenoh id). */
  bridge: string;
  /** The recordings. */
  cycles: RecordingEntry[];
}

/** What a recording holds. */
export type RecordingKind =
  /** An execution cycle. */
  | "cycle"
  /** A teach session. */
  | "teach";

/**
 * One control period of the robot bridge, as published on `state` and recorded for
 * retraining: metres, m/s and newtons in the robot's base frame.
 * Fields a newer bridge adds are ignored by an older reader; a missing field is an error.
 */
export interface Sample {
  /** Tank beta. */
  beta: number;
  /** Cycle number (0 before the first). */
  cycle: number;
  /** |p - p_d|, m. */
  err: number;
  /** Orientation error `|log(q conj(q_d))|`, rad (0 while not commanded). */
  err_r?: number;
  /** The conditioned force entering eq. (14), N. */
  f: [number, number, number];
  /** The commanded Cartesian force F_c of eq. (10) as sent, after the force cap, N. */
  f_c: [number, number, number];
  /** External force estimate, N. */
  f_ext: [number, number, number];
  /**
   * The remote operator's force as applied (`teleop`): during a cycle added to F_c and to
   * the force the laws see, idle the force that drives the jog; after the deadman, the cap,
   * the speed fade and the operator tank. N. Zero without an operator.
   */
  f_op?: [number, number, number];
  /** Added stiffness k, N/m. */
  k: number;
  /** Added rotational stiffness `k_r`, Nm/rad (0 while not commanded). */
  k_r?: number;
  /** The commanded moment `m_c`, Nm (zero while the link holds the orientation itself). */
  m_c?: [number, number, number];
  /** External moment estimate, Nm, when the link reports it. */
  m_ext?: [number, number, number];
  /** The bridge's mode. */
  mode: Mode;
  /**
   * The delay of the operator's sample in use: its arrival on the bridge's wall clock minus
   * its `stamp_ns`, ms. Absent while no operator sample is in force (none inside its
   * deadman and ramp, and no force of one still fading).
   */
  op_delay_ms?: number | null;
  /** The operator tank p_o, J (docs/control.md, "The remote operator"). */
  op_tank?: number;
  /**
   * Measured end-effector orientation, unit quaternion `[w, x, y, z]` in the base frame,
   * when the link reports it (the simulator does). Absent in older recordings.
   */
  orientation?: [number, number, number, number] | null;
  /**
   * Desired orientation `q_d` while the controller commands the orientation (a cycle with
   * a link that reports it): the orientation DMP's, or the orientation held since the
   * cycle's start. Absent otherwise.
   */
  orientation_d?: [number, number, number, number] | null;
  /** Measured position, m. */
  p: [number, number, number];
  /** Desired position, m. */
  p_d: [number, number, number];
  /**
   * Measured joint angles q1..q7 (A1, A2, E1, A3, A4, A5, A6), rad, when the link reports
   * them (the simulator and FRI do): what the arm in 3-D is drawn from. Absent in
   * recordings made before it existed.
   */
  q?: [number, number, number, number, number, number, number] | null;
  /** Period counter, +1 per period. */
  seq: number;
  /**
   * Wall-clock time of the period's measurement, ns since the Unix epoch (0 in virtual
   * time). Lets a subscriber on another machine line samples up with its own clock.
   */
  stamp_ns: number;
  /** Time since the bridge started, s. */
  t: number;
  /** Tank energy, J. */
  tank: number;
  /** Duration tau, s. */
  tau: number;
  /** |u_c|, N. */
  uc_norm: number;
  /** Measured velocity, m/s. */
  v: [number, number, number];
  /** Desired velocity, m/s. */
  v_d: [number, number, number];
  /** Phase x. */
  x: number;
  /** xi of eq. (6). */
  xi: number;
}

/** One message: `{"type": "state" | "health" | "event", "data": ...}`. */
export type StreamMessage =
  /** The latest state, decimated to the stream's rate. */
  | {
    data: Sample;
    type: "state";
  }
  /** The latest health report. */
  | {
    data: HealthReport;
    type: "health";
  }
  /** An event of the robot's bridge or of the server, as it happens. */
  | {
    data: Event;
    type: "event";
  };

/** `cmd/teach`. */
export type TeachAction =
  /** Start a kinesthetic demonstration. */
  | "start"
  /** End it; the recording becomes a run of kind `teach`. */
  | "stop";

/** The payload of `cmd/teach`: `{"action": "start" | "stop"}`. */
export interface TeachRequest {
  /** What to do. */
  action: TeachAction;
}

/** One sample of a remote operator on `teleop`: `{"seq": n, "stamp_ns": t, "force": [x, y, z]}`. */
export interface TeleopSample {
  /**
   * The force the operator asks for, N, base frame; each component finite and within
   * [`TELEOP_FORCE_MAX`].
   */
  force: [number, number, number];
  /**
   * Counts up by one per sample from each operator session; an older or repeated one is
   * dropped (reordered by the network) unless the last one taken is older than
   * `teleop.max_age` (a new session may count from 1 again).
   */
  seq: number;
  /**
   * When the operator sent it, ns since the Unix epoch on the operator's clock (keep it
   * synchronised, NTP or PTP): a sample older than `teleop.max_age` when it arrives is
   * stale and dropped.
   */
  stamp_ns: number;
}

/** The payload of `cmd/virtual_force`: a force on the simulated end-effector. */
export interface VirtualForceRequest {
  /** N, base frame; each component finite and within [`VIRTUAL_FORCE_MAX`]. */
  force: [number, number, number];
}
