// The REST API's types, generated from the server's OpenAPI document: do not edit.
// `cargo run -- server openapi --format typescript > dashboard/src/rest.ts`

/** The answer to a command. */
export interface Accepted {
  /** The model, for a cycle. */
  model_id?: number | null;
  /** The robot. */
  robot: string;
  /** What it does now. */
  status: string;
}

/** `POST /api/models`. */
export interface CreateModel {
  /** a_x of eq. (4). Default 3. */
  a_x?: number | null;
  /** a_z of eq. (1). Default 20. */
  a_z?: number | null;
  /** b_z of eq. (1). Default 5. */
  b_z?: number | null;
  /** The demonstration to learn. */
  demonstration_id: number;
  /** Number of kernels N. Default 110. */
  kernels?: number | null;
  /** Width of the differentiation window, s. Default 0.1. */
  smoothing_window?: number | null;
}

/** A demonstration with its samples. */
export type DemonstrationFull = DemonstrationInfo & {
  /** Positions, m. */
  p: number[][];
  /** Orientations, unit quaternions `[w, x, y, z]`, when the demonstration has them. */
  q?: number[][] | null;
  /** Times, s. */
  t: number[];
};

/** A stored demonstration, without its samples. */
export interface DemonstrationInfo {
  /** When it was stored (UTC, RFC 3339). */
  created_at: string;
  /** Last minus first time, s. */
  duration: number;
  /** Its id. */
  id: number;
  /** A name for people. */
  name: string;
  /** The run it was made from, if any. */
  run_id?: number | null;
  /** Number of samples. */
  samples: number;
  /** `upload`, `run` (a cycle's executed trajectory) or `teach` (a teach session). */
  source: string;
}

/** A demonstration as JSON: times, positions and optionally orientations. */
export interface DemonstrationUpload {
  /** A name for people. Default "demonstration". */
  name?: string | null;
  /** Positions, m, robot base frame, one `[x, y, z]` per time. */
  p: number[][];
  /**
   * Orientations, unit quaternions `[w, x, y, z]` in the base frame, one per time
   * (optional): the model then learns the orientation too (docs/control.md).
   */
  q?: number[][] | null;
  /** Times, s, strictly increasing. */
  t: number[];
}

/** A demonstration from a recorded run. */
export interface FromRun {
  /** A name for people. Default "run N" (N the run id). */
  name?: string | null;
  /** The run (a cycle or a teach session). */
  run_id: number;
}

/** `GET /api/health`. */
export interface Health {
  /** Robots whose liveliness token is present. */
  robots_alive: number;
  /** "ok". */
  status: string;
  /** The server's version. */
  version: string;
}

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
export type Mode = "idle" | "moving_to_start" | "running" | "teach" | "fault";

/** A model with its DMP. */
export type ModelFull = ModelInfo & {
  /** The DMP in the model file format (docs/control.md), as `phri dmp` and the bridge read it. */
  dmp: Record<string, unknown>;
};

/** A stored model, without its DMP. */
export interface ModelInfo {
  /** When it was trained (UTC, RFC 3339). */
  created_at: string;
  /** The demonstration it was trained from. */
  demonstration_id?: number | null;
  /** Its id. */
  id: number;
  /** Number of kernels N. */
  kernels: number;
  /** The training options (kernels, gains, smoothing window). */
  options: Record<string, unknown>;
  /** The model whose run this one was retrained from. */
  parent_id?: number | null;
  /** RMS distance between the rollout and the demonstration, m. */
  rms_error?: number | null;
  /** The run it was retrained from. */
  run_id?: number | null;
  /** The demonstration's duration, the DMP's tau_s, s. */
  tau_s: number;
  /**
   * 1 for a model trained from a demonstration; the parent's version + 1 for one
   * retrained from a run of the parent.
   */
  version: number;
}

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

/** The body of every error answer. */
export interface Problem {
  /** What is wrong, in one sentence. */
  detail: string;
  /** Where: a field path (`stiffness.k_max`), a CSV line (`line 7`), a path segment. */
  field?: string | null;
  /**
   * The configuration key of the limit that refused the request (`limits.stream_clients`,
   * `http.body_limit`, ...), when a limit did.
   */
  limit?: string | null;
  /** The HTTP status code. */
  status: number;
  /** The HTTP status's reason, e.g. "Unprocessable Content". */
  title: string;
  /** Always `about:blank`: the status says the class, `title` and `detail` the rest. */
  type: string;
}

/** What a recording holds. */
export type RecordingKind = "cycle" | "teach";

/** A robot: its latest state and health. */
export type RobotDetail = RobotSummary & {
  health?: null | HealthReport;
  /** The model the server last loaded onto it. */
  model_id?: number | null;
  state?: null | Sample;
};

/** A robot in the list. */
export interface RobotSummary {
  /** Its liveliness token is present. */
  alive: boolean;
  /** Its id (the key segment of `phri/<robot>/`). */
  id: string;
  /**
   * The bridge's mode in its latest state, if any arrived: idle, moving_to_start,
   * running, teach or fault.
   */
  mode?: string | null;
  /** Seconds since the latest state arrived. */
  state_age_s?: number | null;
}

/** A stored run. */
export type RunInfo = RunSummary & {
  /** The bridge process (Zenoh session id) that ran it. */
  bridge: string;
  /** When it was stored (UTC, RFC 3339). */
  created_at: string;
  /** The bridge's cycle number. */
  cycle: number;
  /** Its id. */
  id: number;
  /** `cycle` or `teach`. */
  kind: RecordingKind;
  /** The model it executed, when the server loaded it. */
  model_id?: number | null;
  /** The robot. */
  robot: string;
};

/** Summary figures of a run. */
export interface RunSummary {
  /** Whether the cycle ran to its end. */
  complete: boolean;
  /** Samples the bridge could not keep. */
  dropped: number;
  /** Duration of the cycle, s. */
  duration: number;
  /** tau at the end, s. */
  final_tau: number;
  /** Periods missing from the recording (`seq` jumps). */
  gaps: number;
  /**
   * Whether the user intervened: the conditioned force of eq. (14) left its dead band
   * during the movement.
   */
  intervened: boolean;
  /** Smallest added stiffness k, N/m. */
  min_k: number;
  /** Largest |f_ext|, N. */
  peak_force: number;
  /** Samples recorded. */
  samples: number;
  /** Largest tank energy, J. */
  tank_max: number;
  /** Smallest tank energy, J. */
  tank_min: number;
}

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
  f: number[];
  /** The commanded Cartesian force F_c of eq. (10) as sent, after the force cap, N. */
  f_c: number[];
  /** External force estimate, N. */
  f_ext: number[];
  /**
   * The remote operator's force as applied (`teleop`): during a cycle added to F_c and to
   * the force the laws see, idle the force that drives the jog; after the deadman, the cap,
   * the speed fade and the operator tank. N. Zero without an operator.
   */
  f_op?: number[];
  /** Added stiffness k, N/m. */
  k: number;
  /** Added rotational stiffness `k_r`, Nm/rad (0 while not commanded). */
  k_r?: number;
  /** The commanded moment `m_c`, Nm (zero while the link holds the orientation itself). */
  m_c?: number[];
  /** External moment estimate, Nm, when the link reports it. */
  m_ext?: number[];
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
  orientation?: number[] | null;
  /**
   * Desired orientation `q_d` while the controller commands the orientation (a cycle with
   * a link that reports it): the orientation DMP's, or the orientation held since the
   * cycle's start. Absent otherwise.
   */
  orientation_d?: number[] | null;
  /** Measured position, m. */
  p: number[];
  /** Desired position, m. */
  p_d: number[];
  /**
   * Measured joint angles q1..q7 (A1, A2, E1, A3, A4, A5, A6), rad, when the link reports
   * them (the simulator and FRI do): what the arm in 3-D is drawn from. Absent in
   * recordings made before it existed.
   */
  q?: number[] | null;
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
  v: number[];
  /** Desired velocity, m/s. */
  v_d: number[];
  /** Phase x. */
  x: number;
  /** xi of eq. (6). */
  xi: number;
}

/** A session. */
export interface Session {
  /** Seconds it stays valid (`http.session_s`). */
  expires_in_s: number;
}

/** Server-wide settings that can change while it runs. */
export interface Settings {
  /**
   * After a cycle in which the user intervened, train the next model from its executed
   * trajectory and load it onto the robot for the next cycle.
   */
  auto_retrain: boolean;
}

/** `POST /api/robots/{id}/cycles`. */
export interface StartCycle {
  /** The model to execute. */
  model_id: number;
}

/** `POST /api/robots/{id}/teach`. */
export interface TeachAction {
  /** `start` or `stop`. */
  action: string;
}

/** `POST /api/robots/{id}/teleop`. */
export interface TeleopBody {
  /**
   * The remote operator's force, N, base frame; each component finite and within 1000 N
   * (the bridge caps its norm at `teleop.max_force`, 40 N by default).
   */
  force: number[];
}

/** A ticket. */
export interface Ticket {
  /** Seconds it stays valid. */
  expires_in_s: number;
  /** The path it opens. */
  path: string;
  /** Put it in the URL as `?ticket=`; it opens `path` once. */
  ticket: string;
}

/** `POST /api/tickets`. */
export interface TicketRequest {
  /** The path the ticket opens, e.g. `/api/robots/lwr/stream` or `/api/runs/3/trace`. */
  path: string;
}

/** Training options; every field but the source is optional (TABLE I defaults). */
export interface TrainRequest {
  /** a_x of eq. (4). Default 3. */
  a_x?: number | null;
  /** a_z of eq. (1). Default 20. */
  a_z?: number | null;
  /** b_z of eq. (1). Default 5. */
  b_z?: number | null;
  /** Number of kernels N. Default 110. */
  kernels?: number | null;
  /** Width of the differentiation window, s. Default 0.1. */
  smoothing_window?: number | null;
}

/** `POST /api/robots/{id}/virtual-force`. */
export interface VirtualForce {
  /** Force on the simulated end-effector, N, base frame; each component within 200 N. */
  force: number[];
}
