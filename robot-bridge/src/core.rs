//! The paper's workflow as a state machine, one step per control period: idle, moving to
//! the DMP's start, running a cycle, teaching, fault. No IO, no clock, no allocation in
//! [`BridgeCore::step`] (recordings use buffers handed in from outside).

use std::fmt;

use contract::Fault;
pub use contract::{Event as BridgeEvent, Mode, Recording, RecordingKind, Sample};
use control::{
    CartesianModel, ControlInput, Controller, ControllerParams, DmpModel, OperatorInput,
    ParamError, PoseInput, PoseOutput, Teleop, TeleopParams, ValidParams, Vec3, quat_error,
    quat_exp,
};
use nalgebra::UnitQuaternion;

use crate::supervisor::{JointObservation, Limits, Observation, Supervisor};

/// What the robot link reports each period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotState {
    /// Time since the bridge started, s.
    pub t: f64,
    /// Wall-clock time of the measurement (CLOCK_REALTIME, ns since the Unix epoch); 0 when
    /// the link has no clock (virtual time in tests).
    pub stamp_ns: u64,
    /// Time since the previous period, s.
    pub dt: f64,
    /// Measured end-effector position, m, base frame.
    pub p: Vec3,
    /// Measured velocity, m/s.
    pub v: Vec3,
    /// Estimated external force, N.
    pub f_ext: Vec3,
    /// The Cartesian model, when the link has one.
    pub model: Option<CartesianModel>,
    /// The measured orientation, angular velocity and external moment, when the link
    /// reports them: the controller then commands the orientation during a cycle.
    pub pose: Option<PoseInput>,
    /// Joint measurements, when the link has them.
    pub joints: Option<JointObservation>,
    /// Consecutive missing measurements.
    pub missed: u32,
    /// A fault the link reports (drives off while commanding, a simulated torque saturated).
    pub link_fault: Option<&'static str>,
    /// The robot's controller took the arm back this period (FRI fell back to monitor mode,
    /// and holds the arm itself). A fault while a cycle, a teach session or the move to a
    /// start runs; while the bridge only holds the arm (idle), an
    /// [`BridgeEvent::LinkInterrupted`] event, and the link asks for command mode again.
    pub link_interrupted: Option<&'static str>,
    /// Whether the robot executes commands now: FRI command mode with the drives on; always
    /// for the simulator. A cycle, teach session or model swap starts only when it does.
    pub commandable: bool,
    /// The remote operator's newest sample (`teleop`), with its age on the bridge's clock;
    /// none without one. Filled by the loop, not the link.
    pub operator: Option<OperatorInput>,
    /// That sample's delay, arrival minus its stamp, ms.
    pub operator_delay_ms: Option<f64>,
}

/// Requests to the bridge, applied between periods.
#[derive(Debug)]
pub enum BridgeCommand {
    /// Load a DMP for the next cycle.
    LoadModel(Box<DmpModel>, Option<contract::ModelFingerprint>),
    /// Replace the controller parameters.
    SetGains(Box<ValidParams>),
    /// Start a cycle with the loaded model.
    StartCycle,
    /// Stop whatever runs and hold the current pose.
    Stop,
    /// Start a kinesthetic demonstration.
    StartTeach,
    /// End the demonstration.
    StopTeach,
    /// Leave the fault state.
    ResetFault,
}

/// Why a command was refused; nothing changed.
#[derive(Debug, Clone, PartialEq)]
pub enum CommandError {
    /// No model is loaded.
    NoModel,
    /// A cycle or teach session is running.
    Busy(Mode),
    /// The bridge is in fault; reset first.
    Faulted,
    /// The command does not apply in this mode (e.g. stop teach while not teaching).
    NotApplicable(Mode),
    /// Invalid parameters.
    Param(ParamError),
    /// No measurement has arrived yet: the robot's position is unknown.
    NoMeasurement,
    /// The robot does not execute commands now (FRI monitor mode, drives off).
    NotCommandable,
    /// Gains change only between cycles.
    GainsLocked(Mode),
    /// The command waited longer than its deadline before the loop could apply it; it was
    /// dropped, nothing changed.
    Expired {
        /// How long it waited, ms.
        waited_ms: u64,
    },
}

impl fmt::Display for CommandError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CommandError::NoModel => f.write_str("no model loaded: a cycle needs one"),
            CommandError::Busy(m) => write!(f, "not while {}", m.as_str()),
            CommandError::Faulted => f.write_str("the bridge is in fault: reset it first"),
            CommandError::NotApplicable(m) => write!(f, "does not apply while {}", m.as_str()),
            CommandError::Param(e) => write!(f, "{e}"),
            CommandError::NoMeasurement => f.write_str(
                "no measurement from the robot yet: the KRC is not connected (nothing was queued)",
            ),
            CommandError::NotCommandable => f.write_str(
                "the robot is not in command mode (FRI monitor mode or drives off): switch the KRC to command mode first",
            ),
            CommandError::GainsLocked(m) => write!(
                f,
                "gains change only between cycles, not while {}: stop the cycle or wait for it to finish",
                m.as_str()
            ),
            CommandError::Expired { waited_ms } => write!(
                f,
                "the command expired after {waited_ms} ms in the queue and was dropped: nothing changed"
            ),
        }
    }
}

impl std::error::Error for CommandError {}

/// What one period produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// The commanded force F_c, N, base frame.
    pub f_c: Vec3,
    /// The controller's orientation command during a cycle with a link that reports its
    /// orientation: the link applies the rotational impedance around `q_d` (the simulator
    /// in its KUKA layer). `None`: the link holds the orientation itself, from where it is.
    pub pose: Option<PoseOutput>,
    /// The remote operator's force inside `f_c` (N, base frame; zero when none acts): the
    /// link may apply it as a hand would, holding the flange's orientation too
    /// (`fri::drive::hand_moment`).
    pub f_op: Vec3,
    /// The protective stop is in force (a fault): `f_c` is its brake while the arm moves,
    /// then its hold where the arm came to rest, at no more than the stiffness in force when
    /// it faulted. Every link applies it as any other period's `f_c` (docs/safety.md).
    pub stopping: bool,
    /// The arm has rested in the protective stop for [`CoreConfig::handover_periods`]: a
    /// link to a robot with a position hold of its own hands the arm to it (FRI:
    /// `$FRI_FRM_INT[1] = 3`, the KRL program's protective hold, docs/real-robot.md). The
    /// simulator has none: the core's hold is its hold.
    pub hand_over: bool,
    /// The published sample.
    pub sample: Sample,
    /// The mode after this period.
    pub mode: Mode,
    /// The link should ask the robot for command mode again (after an interruption while
    /// idle), as after a fault reset.
    pub renew_link: bool,
}

/// Seconds of idle rest over which the external-force estimate is averaged for the
/// disturbance observer's bias (`impedance.observer_hz`), as `sim`'s scenarios do
/// (`sim::scenario::REST_TARE_S`).
pub(crate) const REST_TARE_S: f64 = 1.0;

/// Settings of the state machine besides the controller's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreConfig {
    /// Stiffness holding the pose in idle, N/m. Default 2010 (k_c + k_max).
    pub idle_stiffness: f64,
    /// Stiffness of the move to the start, N/m. Default 1010 (k_c + k(0)).
    pub move_stiffness: f64,
    /// Peak speed of the move to the start, m/s. Default 0.1.
    pub move_speed: f64,
    /// Within this distance of the start the cycle begins at once, m. Default 0.002.
    pub start_tolerance: f64,
    /// Peak angular speed of the move's turn to a model's start orientation, rad/s.
    /// Default 0.5.
    pub move_angular_speed: f64,
    /// Within this angle of the model's start orientation the cycle may begin, rad.
    /// Default 0.05 (3 degrees: the wrist's friction against the move's stiffness leaves
    /// about 2 on the simulated LWR4+).
    pub start_tolerance_angle: f64,
    /// Or once the tool turns slower than this after the move, rad/s: friction holds it
    /// short of the tolerance. Default 0.01.
    pub rest_angular_speed: f64,
    /// Damping of the hold, the move and the controlled stop, N s/m. Default 25 (D_d).
    pub damping: f64,
    /// In fault, faster than this the arm is braked with damping only and the hold moves
    /// with it; slower, it is held where it stopped, m/s. Default 0.01.
    pub rest_speed: f64,
    /// Damping of that brake, N s/m. Default 200: a damping ratio of about 0.8 with the hold's
    /// 2010 N/m on the heaviest direction (7.4 kg), and 200 * T / 2.9 kg = 0.07 per period on
    /// the lightest, far inside the loop's stability bound of 1.
    pub brake_damping: f64,
    /// Periods at rest (slower than `rest_speed`) in the protective stop before the arm is
    /// handed to the robot's own position hold ([`StepOutput::hand_over`]). Default 100
    /// (0.1 s: the brake has settled, and the hold took the arm where it stopped).
    pub handover_periods: u32,
    /// Samples a recording holds (a longer cycle is truncated and flagged). Default 300 000
    /// (5 minutes at 1 kHz).
    pub recording_capacity: usize,
    /// Supervisor limits.
    pub limits: Limits,
    /// The remote operator's port.
    pub teleop: TeleopParams,
    /// The stiffest and most damped rotational impedance the link applies stably, when it
    /// computes the controller's moment once a period itself (FRI's torque mode:
    /// `fri.rot_stiffness`, `fri.rot_damping`, docs/real-robot.md). The controller's rotation
    /// then runs scaled into it as a whole ([`control::RotationParams::scaled`]), and
    /// [`BridgeEvent::RotationScaled`] says so. `None` (default): the link evaluates the
    /// impedance at its own rate (the simulator's KUKA layer, FRI's Cartesian mode).
    pub rotation_bound: Option<RotationBound>,
}

/// The share of `limits.max_reference_speed` the controller's speed governor holds a cycle's
/// reference to ([`control::Controller::set_speed_limit`]). The governor's bound is exact to
/// rounding; the margin keeps the supervisor's check, which faults at the limit itself, a
/// backstop rather than a boundary the reference rides on.
pub const GOVERNED_SPEED_SHARE: f64 = 0.9;

/// A bound on the rotational impedance of [`CoreConfig::rotation_bound`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotationBound {
    /// The largest `rotation.k_c + rotation.k_max`, Nm/rad.
    pub stiffness: f64,
    /// The largest `rotation.d`, Nm s/rad.
    pub damping: f64,
}

impl Default for CoreConfig {
    fn default() -> Self {
        Self {
            idle_stiffness: 2010.0,
            move_stiffness: 1010.0,
            move_speed: 0.1,
            start_tolerance: 0.002,
            move_angular_speed: 0.5,
            start_tolerance_angle: 0.05,
            rest_angular_speed: 0.01,
            damping: 25.0,
            rest_speed: 0.01,
            brake_damping: 200.0,
            handover_periods: 100,
            recording_capacity: 300_000,
            limits: Limits::default(),
            teleop: TeleopParams::default(),
            rotation_bound: None,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Move {
    from: Vec3,
    to: Vec3,
    duration: f64,
    t: f64,
    /// The tool's turn to the model's start orientation, when the model has one and the link
    /// reports the orientation: from where, and the rotation vector to go (rad, base frame).
    turn: Option<(UnitQuaternion<f64>, Vec3)>,
}

fn min_jerk(s: f64) -> (f64, f64) {
    let s = s.clamp(0.0, 1.0);
    (
        s * s * s * (10.0 - 15.0 * s + 6.0 * s * s),
        30.0 * s * s * (1.0 - s) * (1.0 - s),
    )
}

fn hold_force(s: &RobotState, at: Vec3, stiffness: f64, damping: f64) -> Vec3 {
    (at - s.p) * stiffness - s.v * damping
}

/// Where the state machine is, with what that state needs. The loaded model's controller
/// belongs to the core while idle and to the cycle while one is under way, so a cycle cannot
/// run without one.
#[derive(Debug)]
enum State {
    /// Holding a pose, stiff: `(position, stiffness)`, or none yet (the next measured pose).
    Idle { hold: Option<(Vec3, f64)> },
    /// A smooth move to the DMP's start, then the cycle.
    MovingToStart {
        motion: Move,
        controller: Controller,
    },
    /// A cycle; it began at `started_at` (the bridge's time, s; set by its first period).
    Running {
        controller: Controller,
        started_at: Option<f64>,
    },
    /// Kinesthetic teaching.
    Teach,
    /// Controlled stop after `fault`, holding `(position, stiffness)`, the arm at rest for
    /// `rest` periods; needs a reset.
    Fault {
        fault: Fault,
        hold: (Vec3, f64),
        rest: u32,
    },
}

impl State {
    fn mode(&self) -> Mode {
        match self {
            State::Idle { .. } => Mode::Idle,
            State::MovingToStart { .. } => Mode::MovingToStart,
            State::Running { .. } => Mode::Running,
            State::Teach => Mode::Teach,
            State::Fault { .. } => Mode::Fault,
        }
    }
}

/// The bridge's state machine. See the module documentation.
#[derive(Debug)]
pub struct BridgeCore {
    config: CoreConfig,
    params: ValidParams,
    /// The loaded model's controller, while no cycle holds it.
    controller: Option<Controller>,
    supervisor: Supervisor,
    state: State,
    cycle: u64,
    seq: u64,
    recording: Option<Recording>,
    spare: Option<Vec<Sample>>,
    finished: Option<Recording>,
    events: [Option<BridgeEvent>; 8],
    last_p: Vec3,
    /// The number of the state entered last: each state's reference is a new one for the
    /// supervisor's jump checks.
    reference: u64,
    commandable: bool,
    force_limited: u64,
    limiting: bool,
    /// The loaded model's identity, as the command that loaded it gave it.
    model_fingerprint: Option<contract::ModelFingerprint>,
    /// The remote operator's port.
    teleop: Teleop,
    /// The reference velocity of the last period (the operator's port meters against it).
    last_v_d: Vec3,
    /// The last orientation the link reported.
    last_q: Option<UnitQuaternion<f64>>,
    /// The idle hold's set-point is being jogged, in this direction (a unit vector).
    jogging: Option<Vec3>,
    /// The external-force estimate at rest while idle, for the disturbance observer's bias:
    /// seconds of continuous rest and the estimate's running mean over the last second.
    rest_force: (f64, Vec3),
}

impl BridgeCore {
    /// A bridge in idle with validated controller parameters and no model.
    pub fn new(config: CoreConfig, params: ValidParams) -> Result<Self, ParamError> {
        let teleop = Teleop::new(config.teleop)?;
        Ok(Self {
            config,
            params,
            controller: None,
            supervisor: Supervisor::new(config.limits),
            state: State::Idle { hold: None },
            cycle: 0,
            seq: 0,
            recording: None,
            spare: Some(Vec::with_capacity(config.recording_capacity)),
            finished: None,
            events: [const { None }; 8],
            last_p: Vec3::zeros(),
            reference: 0,
            commandable: false,
            force_limited: 0,
            limiting: false,
            model_fingerprint: None,
            teleop,
            last_v_d: Vec3::zeros(),
            last_q: None,
            jogging: None,
            rest_force: (0.0, Vec3::zeros()),
        })
    }

    /// Numbers the next cycle or teach session after `last` (the highest number a previous
    /// process of this bridge left on disk), so that a robot's recordings never share one.
    pub fn continue_numbering_after(&mut self, last: u64) {
        self.cycle = self.cycle.max(last);
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.state.mode()
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<&Fault> {
        match &self.state {
            State::Fault { fault, .. } => Some(fault),
            _ => None,
        }
    }

    /// The parameters in force.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// The loaded model.
    pub fn model(&self) -> Option<&DmpModel> {
        match &self.state {
            State::MovingToStart { controller, .. } | State::Running { controller, .. } => {
                Some(controller.model())
            }
            _ => self.controller.as_ref().map(|c| c.model()),
        }
    }

    /// Enters `next`; a cycle's controller goes back to the core.
    fn enter(&mut self, next: State) {
        self.reference += 1;
        self.jogging = None;
        match std::mem::replace(&mut self.state, next) {
            State::MovingToStart { controller, .. } | State::Running { controller, .. } => {
                self.controller = Some(controller);
            }
            State::Idle { .. } | State::Teach | State::Fault { .. } => {}
        }
    }

    /// The number of the current or last cycle.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    /// Periods in which F_c was scaled down to the force cap, since start.
    pub fn force_limited(&self) -> u64 {
        self.force_limited
    }

    /// The parameters the controller runs with: `params`, with the rotation scaled into the
    /// link's [`CoreConfig::rotation_bound`] when it does not fit, and then the event that
    /// says so.
    fn in_force(
        &self,
        params: ValidParams,
    ) -> Result<(ValidParams, Option<BridgeEvent>), CommandError> {
        let Some(bound) = self.config.rotation_bound else {
            return Ok((params, None));
        };
        let scale = params.rotation.scale_within(bound.stiffness, bound.damping);
        if scale >= 1.0 {
            return Ok((params, None));
        }
        let rotation = params.rotation.scaled(scale);
        let scaled = ValidParams::new(ControllerParams {
            rotation,
            ..*params.get()
        })
        .map_err(CommandError::Param)?;
        Ok((
            scaled,
            Some(BridgeEvent::RotationScaled {
                scale,
                stiffness: rotation.k_c + rotation.k_max,
                damping: rotation.d,
            }),
        ))
    }

    fn emit(&mut self, e: BridgeEvent) {
        if let Some(slot) = self.events.iter_mut().find(|s| s.is_none()) {
            *slot = Some(e);
        }
    }

    /// Events since the last call (at most 8 per period).
    pub fn drain_events(&mut self) -> impl Iterator<Item = BridgeEvent> + '_ {
        self.events.iter_mut().filter_map(Option::take)
    }

    /// A finished recording, once, for the non-real-time side to store.
    pub fn take_finished(&mut self) -> Option<Recording> {
        self.finished.take()
    }

    /// Hands in an empty buffer for the next recording (its capacity is kept).
    pub fn provide_buffer(&mut self, mut buffer: Vec<Sample>) {
        buffer.clear();
        if self.spare.is_none() {
            self.spare = Some(buffer);
        }
    }

    /// Whether the next recording has a buffer.
    pub fn has_buffer(&self) -> bool {
        self.spare.is_some()
    }

    fn begin_recording(&mut self, kind: RecordingKind) {
        self.recording = self.spare.take().map(|samples| Recording {
            // The recordings thread names the bridge; an empty String does not allocate.
            bridge: String::new(),
            kind,
            cycle: self.cycle,
            samples,
            complete: false,
            dropped: 0,
            model: match kind {
                RecordingKind::Cycle => self.model_fingerprint,
                RecordingKind::Teach => None,
            },
        });
    }

    fn end_recording(&mut self, complete: bool) -> usize {
        match self.recording.take() {
            // Stopped before its first period: nothing to keep, the buffer is kept.
            Some(r) if r.samples.is_empty() => {
                self.spare = Some(r.samples);
                0
            }
            Some(mut r) => {
                r.complete = complete && r.dropped == 0;
                let n = r.samples.len();
                // The previous finished recording, if nobody took it, is replaced: the
                // non-real-time side keeps the history (the last several cycles).
                self.finished = Some(r);
                n
            }
            None => 0,
        }
    }

    /// Applies a command between periods. Refused commands change nothing.
    pub fn apply(&mut self, command: BridgeCommand) -> Result<(), CommandError> {
        let mode = self.mode();
        match command {
            BridgeCommand::LoadModel(model, fingerprint) => {
                if matches!(mode, Mode::Running | Mode::MovingToStart) {
                    return Err(CommandError::Busy(mode));
                }
                self.ready_to_command()?;
                let (params, scaled) = self.in_force(self.params)?;
                let mut controller =
                    Controller::new(*model, params).map_err(CommandError::Param)?;
                // The reference is governed under the supervisor's limit: a person who leads
                // fast meets the spring, not a fault.
                controller
                    .set_speed_limit(GOVERNED_SPEED_SHARE * self.config.limits.max_reference_speed);
                self.controller = Some(controller);
                self.model_fingerprint = fingerprint;
                self.emit(BridgeEvent::ModelSwapped);
                if let Some(e) = scaled {
                    self.emit(e);
                }
                Ok(())
            }
            BridgeCommand::SetGains(params) => {
                // Refused, not ramped: a gain change mid-cycle changes the closed loop the
                // person is holding (docs/safety.md).
                if matches!(mode, Mode::Running | Mode::MovingToStart) {
                    return Err(CommandError::GainsLocked(mode));
                }
                let params = *params;
                let (in_force, scaled) = self.in_force(params)?;
                if let Some(c) = self.controller.as_mut() {
                    c.set_params(in_force).map_err(CommandError::Param)?;
                }
                self.params = params;
                self.emit(BridgeEvent::GainsApplied);
                if let Some(e) = scaled {
                    self.emit(e);
                }
                Ok(())
            }
            BridgeCommand::StartCycle => {
                match mode {
                    Mode::Fault => return Err(CommandError::Faulted),
                    Mode::Idle => {}
                    m => return Err(CommandError::Busy(m)),
                }
                self.ready_to_command()?;
                let Some(controller) = self.controller.take() else {
                    return Err(CommandError::NoModel);
                };
                let start = controller.model().start();
                self.cycle += 1;
                let distance = (start - self.last_p).norm();
                // A model with an orientation starts the tool in its start orientation: the
                // move turns it there too, or the cycle's first period would spring the
                // wrist across the difference (a run retrained after a twist ends where the
                // person left the tool and starts where the cycle began).
                let turn = match (controller.model().orientation(), self.last_q) {
                    (Some(o), Some(q)) => Some((q, quat_error(&o.start(), &q))),
                    _ => None,
                };
                let angle = turn.map_or(0.0, |(_, t)| t.norm());
                if distance <= self.config.start_tolerance
                    && angle <= self.config.start_tolerance_angle
                {
                    self.begin_cycle(controller);
                } else {
                    // Min-jerk peak speed is 1.875 d / T: the duration keeps it at move_speed,
                    // and the turn's at move_angular_speed.
                    let duration = (1.875 * distance / self.config.move_speed)
                        .max(1.875 * angle / self.config.move_angular_speed)
                        .max(1.0);
                    let motion = Move {
                        from: self.last_p,
                        to: start,
                        duration,
                        t: 0.0,
                        turn,
                    };
                    self.enter(State::MovingToStart { motion, controller });
                    self.emit(BridgeEvent::MovingToStart { cycle: self.cycle });
                }
                Ok(())
            }
            BridgeCommand::Stop => {
                match mode {
                    Mode::Running | Mode::MovingToStart => {
                        self.end_recording(false);
                        self.emit(BridgeEvent::CycleAborted { cycle: self.cycle });
                    }
                    Mode::Teach => {
                        let samples = self.end_recording(true);
                        self.emit(BridgeEvent::TeachFinished {
                            cycle: self.cycle,
                            samples,
                        });
                    }
                    Mode::Idle | Mode::Fault => {}
                }
                if mode != Mode::Fault {
                    self.enter(State::Idle { hold: None });
                }
                Ok(())
            }
            BridgeCommand::StartTeach => {
                match mode {
                    Mode::Fault => return Err(CommandError::Faulted),
                    Mode::Idle => {}
                    m => return Err(CommandError::Busy(m)),
                }
                self.ready_to_command()?;
                self.cycle += 1;
                self.enter(State::Teach);
                self.begin_recording(RecordingKind::Teach);
                self.emit(BridgeEvent::TeachStarted { cycle: self.cycle });
                Ok(())
            }
            BridgeCommand::StopTeach => {
                if mode != Mode::Teach {
                    return Err(CommandError::NotApplicable(mode));
                }
                let samples = self.end_recording(true);
                self.enter(State::Idle { hold: None });
                self.emit(BridgeEvent::TeachFinished {
                    cycle: self.cycle,
                    samples,
                });
                Ok(())
            }
            BridgeCommand::ResetFault => {
                if mode != Mode::Fault {
                    return Err(CommandError::NotApplicable(mode));
                }
                self.enter(State::Idle { hold: None });
                self.emit(BridgeEvent::FaultReset);
                Ok(())
            }
        }
    }

    /// A measurement has arrived and the robot executes commands.
    fn ready_to_command(&self) -> Result<(), CommandError> {
        if self.seq == 0 {
            return Err(CommandError::NoMeasurement);
        }
        if !self.commandable {
            return Err(CommandError::NotCommandable);
        }
        Ok(())
    }

    fn begin_cycle(&mut self, mut controller: Controller) {
        controller.reset();
        // The observer's bias (`impedance.observer_hz`): the estimate's mean over the last
        // second of the idle rest, if the arm rested that long.
        if self.rest_force.0 >= REST_TARE_S {
            controller.set_force_bias(self.rest_force.1);
        }
        self.teleop.refill();
        self.last_v_d = Vec3::zeros();
        self.enter(State::Running {
            controller,
            started_at: None,
        });
        self.begin_recording(RecordingKind::Cycle);
        self.emit(BridgeEvent::CycleStarted { cycle: self.cycle });
    }

    /// One control period. Cannot fail, allocates nothing, reads no clock.
    pub fn step(&mut self, s: &RobotState) -> StepOutput {
        self.seq += 1;
        self.commandable = s.commandable;
        // The hold after a fault uses the position from before the faulting period: the
        // faulting measurement itself is suspect.
        let trusted = self.last_p;
        if s.p.iter().all(|c| c.is_finite()) {
            self.last_p = s.p;
        }
        if let Some(p) = s.pose
            && (p.q.quaternion().norm() - 1.0).abs() <= 1e-3
        {
            self.last_q = Some(p.q);
        }
        let mut sample = Sample {
            seq: self.seq,
            mode: self.mode(),
            t: s.t,
            stamp_ns: s.stamp_ns,
            cycle: self.cycle,
            p: s.p.into(),
            v: s.v.into(),
            f_ext: s.f_ext.into(),
            p_d: s.p.into(),
            x: 0.0,
            tau: 0.0,
            xi: 0.0,
            k: 0.0,
            beta: 0.0,
            tank: 0.0,
            v_d: [0.0; 3],
            f: [0.0; 3],
            err: 0.0,
            uc_norm: 0.0,
            f_c: [0.0; 3],
            q: s.joints.map(|j| j.q),
            orientation: s.pose.map(|p| [p.q.w, p.q.i, p.q.j, p.q.k]),
            m_ext: s.pose.map_or([0.0; 3], |p| p.m_ext.into()),
            orientation_d: None,
            err_r: 0.0,
            k_r: 0.0,
            m_c: [0.0; 3],
            f_op: [0.0; 3],
            op_tank: self.teleop.tank(),
            op_delay_ms: None,
        };
        // The operator's force after the deadman, the cap and the rate limit; what of it acts
        // depends on the mode (idle: the jog; a cycle: metered by the operator tank;
        // otherwise nothing).
        let requested = s
            .operator
            .map_or_else(Vec3::zeros, |o| self.teleop.requested(&o));
        let operator = self.teleop.shape(&requested, s.dt);
        // The sample in force: inside its deadman and ramp, or its force still falling through
        // the rate limit (after a stall longer than both, the force fades over `ramp`).
        sample.op_delay_ms = s
            .operator
            .filter(|o| {
                o.age <= self.config.teleop.deadman + self.config.teleop.ramp
                    || operator != Vec3::zeros()
            })
            .and(s.operator_delay_ms);
        let mut f_op = Vec3::zeros();
        let mut observation = Observation {
            p: s.p,
            v: s.v,
            f_ext: s.f_ext,
            p_d: s.p,
            joints: s.joints,
            missed: s.missed,
            link_fault: s.link_fault,
            ..Observation::default()
        };
        // The reference this period's state follows (a state entered in it starts the next).
        let reference = self.reference;
        let mut stopping = false;
        let mut hand_over = false;
        let mut renew_link = false;
        let mut pose = None;
        // The robot's controller took the arm back: what runs must stop (a fault); an idle
        // hold loses nothing, so it is re-anchored where the arm is and command mode is asked
        // for again.
        if let Some(reason) = s.link_interrupted {
            match &mut self.state {
                State::Idle { hold } => {
                    *hold = None;
                    renew_link = true;
                    self.emit(BridgeEvent::LinkInterrupted {
                        reason: reason.into(),
                    });
                }
                State::Fault { .. } => {}
                _ => observation.link_fault = Some(reason),
            }
        }
        let stiffness_in_force: f64;

        let (idle_k, damping) = (self.config.idle_stiffness, self.config.damping);
        // What this period ends, decided in the match and done after it.
        let mut arrived = false;
        let mut finished = None;
        let f_c = match &mut self.state {
            State::Idle { hold } => {
                let (at, k) = hold.get_or_insert((s.p, idle_k));
                let finite = s.p.iter().all(|c| c.is_finite());
                let mut jog = if s.commandable {
                    // The operator jogs: the held set-point moves with the admittance, inside
                    // the workspace, and the hold is an impedance about the moving set-point.
                    self.teleop.jog_velocity(&operator)
                } else {
                    // While the robot does not listen (FRI monitor mode, drives off, no
                    // measurement), nothing is wound up: the hold is re-seated at the
                    // measured pose every period and the jog does not move it, so the first
                    // period the robot listens again commands the pose it is at (a bumpless
                    // transfer).
                    if finite {
                        *at = s.p;
                        self.reference += 1;
                    }
                    Vec3::zeros()
                };
                let margin = 0.02;
                let lo = self.config.limits.workspace_min;
                let hi = self.config.limits.workspace_max;
                for i in 0..3 {
                    let next = at[i] + jog[i] * s.dt;
                    if !(next.is_finite() && next >= lo[i] + margin && next <= hi[i] - margin) {
                        jog[i] = 0.0;
                    }
                }
                // The velocity of the set-point, which the hold's damping tracks.
                let mut v_ref = jog;
                if jog != Vec3::zeros() {
                    let along = jog / jog.norm();
                    self.jogging = Some(along);
                    if s.dt.is_finite() && s.dt > 0.0 {
                        *at += jog * s.dt;
                    }
                    // The leash: along the jog, the set-point never leads the measured pose
                    // by more than `teleop.jog_lead`, nor by more than the operator's own
                    // force at the hold's stiffness, so that against an obstacle the jog
                    // presses with at most that force (docs/teleop.md). Free, the jog's lead
                    // stays inside it (about v / omega = f / (d_j omega), 0.6 f / k on the
                    // LWR4+). Held at the leash, the set-point moves only as the arm does.
                    // Across the jog nothing is leashed: the set-point stays and the hold
                    // resists being pushed aside, as when idle (a leash on the whole lead
                    // would let the set-point follow the arm's small lateral errors, period
                    // after period, and the jog would drift across).
                    let lead_max = self.config.teleop.jog_lead.min(operator.norm() / *k);
                    let ahead = (*at - s.p).dot(&along);
                    if finite && ahead > lead_max {
                        *at -= along * (ahead - lead_max);
                        v_ref = Vec3::zeros();
                    }
                } else if let Some(along) = self.jogging.take() {
                    // The jog is over (the deadman, or the operator let go): the hold's
                    // set-point is re-seated where the arm is along the jog, so nothing keeps
                    // pressing on what the jog pushed against. Across the jog it stays: were
                    // it re-seated there too, a jog in bursts (a stalled browser or network
                    // ends it each time) would adopt the arm's lateral error at each burst
                    // and drift across. A new reference: the next jog starts from here.
                    if finite {
                        *at -= along * (*at - s.p).dot(&along);
                        self.reference += 1;
                    }
                }
                let resting = jog == Vec3::zeros()
                    && s.commandable
                    && s.v.norm() < self.config.rest_speed
                    && s.f_ext.iter().all(|c| c.is_finite())
                    && s.dt.is_finite()
                    && s.dt > 0.0;
                self.rest_force = if resting {
                    let (t, mean) = self.rest_force;
                    let a = (s.dt / REST_TARE_S).min(1.0);
                    (
                        t + s.dt,
                        if t == 0.0 {
                            s.f_ext
                        } else {
                            mean + (s.f_ext - mean) * a
                        },
                    )
                } else {
                    (0.0, Vec3::zeros())
                };
                let (at, k) = (*at, *k);
                if jog != Vec3::zeros() {
                    sample.f_op = operator.into();
                    sample.v_d = v_ref.into();
                    observation.v_d = v_ref;
                    observation.reference = Some(reference);
                }
                sample.p_d = at.into();
                observation.p_d = at;
                observation.spring = (at - s.p) * k;
                stiffness_in_force = k;
                (at - s.p) * k + (v_ref - s.v) * damping
            }
            State::Fault { hold, rest, .. } => {
                stopping = true;
                let (at, k) = hold;
                // While the arm still moves (pushed, or coasting), brake it with damping only
                // and move the hold with it: a faulted arm yields and never springs back
                // towards where the fault happened. At rest, it holds where it stopped. While
                // the robot does not listen (its own controller holds the arm), the hold
                // follows the arm too, so nothing is wound up for when it listens again.
                let moving = s.v.norm() > self.config.rest_speed;
                if (moving || !s.commandable) && s.p.iter().all(|c| c.is_finite()) {
                    *at = s.p;
                }
                *rest = if moving { 0 } else { rest.saturating_add(1) };
                hand_over = *rest >= self.config.handover_periods;
                sample.p_d = (*at).into();
                stiffness_in_force = *k;
                if moving {
                    -s.v * self.config.brake_damping
                } else {
                    hold_force(s, *at, *k, damping)
                }
            }
            State::Teach => {
                stiffness_in_force = 0.0;
                Vec3::zeros()
            }
            State::MovingToStart {
                motion: m,
                controller,
            } => {
                // Start-up of a cycle: a min-jerk move, then the cycle itself.
                m.t += s.dt;
                let (u, du) = min_jerk(m.t / m.duration);
                let p_ref = m.from + (m.to - m.from) * u;
                let v_ref = (m.to - m.from) * (du / m.duration);
                sample.p_d = p_ref.into();
                sample.v_d = v_ref.into();
                observation.p_d = p_ref;
                observation.v_d = v_ref;
                observation.spring = (p_ref - s.p) * self.config.move_stiffness;
                observation.reference = Some(reference);
                stiffness_in_force = self.config.move_stiffness;
                // The cycle starts once the move is over and the robot has arrived; until
                // then the end of the move is held.
                arrived = m.t >= m.duration && (s.p - m.to).norm() <= self.config.start_tolerance;
                // The turn, on the same min-jerk profile about one axis, at the rotational
                // stiffness a cycle starts with (`k_c + k(0)` of the rotation in force, as
                // move_stiffness is the translation's) and the rotation's damping.
                if let (Some((from, turn)), Some(p)) = (m.turn, s.pose) {
                    let q_ref = quat_exp(&(turn * u)) * from;
                    let w_ref = turn * (du / m.duration);
                    let r = controller.params().rotation;
                    let (k, d) = (r.k_c + r.k_init, r.d);
                    let e_r = quat_error(&p.q, &q_ref);
                    let w_err = p.w - w_ref;
                    let m_c = -e_r * k - w_err * d;
                    pose = Some(PoseOutput {
                        q_d: q_ref,
                        w_d: w_ref,
                        m_c,
                        m_u: Vec3::zeros(),
                        e_r,
                        w_err,
                        m_cond: Vec3::zeros(),
                        k: 0.0,
                        stiffness: k,
                        damping: d,
                        power_damping: 0.0,
                        power_stiffness: 0.0,
                    });
                    sample.orientation_d = Some([q_ref.w, q_ref.i, q_ref.j, q_ref.k]);
                    sample.err_r = e_r.norm();
                    sample.m_c = m_c.into();
                    // The move's last reference is the cycle's first q_d, at the same
                    // stiffness, so the hand-over is continuous however far the tool still
                    // is; the wait is for the DMP to start where it was demonstrated. A
                    // wrist that friction holds short of the tolerance (a soft, scaled
                    // rotation in FRI torque mode) starts once it is at rest.
                    arrived &= e_r.norm() <= self.config.start_tolerance_angle
                        || p.w.norm() <= self.config.rest_angular_speed;
                }
                (p_ref - s.p) * self.config.move_stiffness + (v_ref - s.v) * damping
            }
            State::Running {
                controller: c,
                started_at,
            } => {
                let started_at = *started_at.get_or_insert(s.t);
                // The operator acts as a second human: its force, metered by the operator
                // tank, is added to F_c and to the force the stiffness and duration laws see.
                let impedance = self.params.impedance;
                let flow = self.teleop.meter(
                    &operator,
                    &s.v,
                    &(s.v - self.last_v_d),
                    &impedance.d_d,
                    impedance.k_c + self.params.stiffness.k_max,
                    s.dt,
                );
                let out = c.step(&ControlInput {
                    p: s.p,
                    v: s.v,
                    f_ext: s.f_ext + flow.applied,
                    dt: s.dt,
                    model: s.model,
                    pose: s.pose,
                });
                pose = out.pose;
                if let Some(p) = &out.pose {
                    sample.orientation_d = Some([p.q_d.w, p.q_d.i, p.q_d.j, p.q_d.k]);
                    sample.err_r = p.e_r.norm();
                    sample.k_r = p.k;
                    sample.m_c = p.m_c.into();
                }
                self.teleop.book(&out.e);
                self.last_v_d = out.v_d;
                sample.f_op = flow.applied.into();
                sample.op_tank = flow.tank;
                sample.x = out.phase;
                sample.tau = out.tau;
                sample.xi = out.xi;
                sample.k = out.k;
                sample.beta = out.beta;
                sample.tank = out.tank_energy;
                sample.p_d = out.p_d.into();
                sample.v_d = out.v_d.into();
                sample.f = out.f_cond.into();
                sample.uc_norm = out.u_c.norm();
                observation.p_d = out.p_d;
                observation.v_d = out.v_d;
                observation.u_c = out.u_c;
                observation.spring = out.e * self.params.impedance.k_c;
                observation.k = out.k;
                observation.reference = Some(reference);
                stiffness_in_force = self.params.impedance.k_c + out.beta * out.k;
                if out.finished {
                    finished = Some(s.t - started_at);
                }
                f_op = flow.applied;
                out.f_c + flow.applied
            }
        };
        if arrived {
            match std::mem::replace(&mut self.state, State::Idle { hold: None }) {
                State::MovingToStart { controller, .. } => self.begin_cycle(controller),
                other => self.state = other,
            }
        }
        if let Some(duration) = finished {
            self.end_recording(true);
            self.enter(State::Idle {
                hold: Some((s.p, idle_k)),
            });
            self.emit(BridgeEvent::CycleFinished {
                cycle: self.cycle,
                duration,
            });
        }

        let mut f_c = f_c;
        observation.f_c = f_c;
        observation.m_c = pose.map_or_else(Vec3::zeros, |p| p.m_c);
        let verdict = self.supervisor.check(&observation);
        let mode = self.mode();
        if mode != Mode::Fault
            && let Some(fault) = verdict
        {
            // Controlled stop: hold the measured pose with damping, never raising stiffness.
            if matches!(mode, Mode::Running | Mode::MovingToStart) {
                self.end_recording(false);
                self.emit(BridgeEvent::CycleAborted { cycle: self.cycle });
            } else if mode == Mode::Teach {
                self.end_recording(false);
            }
            let k = stiffness_in_force.min(idle_k);
            // Borrowed texts only: the clone does not allocate.
            self.enter(State::Fault {
                fault: fault.clone(),
                hold: (trusted, k),
                rest: 0,
            });
            f_c = -s.v * self.config.brake_damping;
            stopping = true;
            self.emit(BridgeEvent::Faulted { fault });
        }

        // Whatever went wrong, the command stays finite: damping only, or nothing.
        if !f_c.iter().all(|c| c.is_finite()) {
            f_c = if s.v.iter().all(|c| c.is_finite()) {
                -s.v * self.config.damping
            } else {
                Vec3::zeros()
            };
        }
        // One force budget: whatever the mode, |F_c| never leaves the bridge above the cap
        // (the supervisor faults on it; this bounds the faulting period and the stop too).
        let cap = self.config.limits.max_command_force;
        let force = f_c.norm();
        if force > cap {
            f_c *= cap / force;
            f_op *= cap / force;
            self.force_limited += 1;
            if !self.limiting {
                self.emit(BridgeEvent::ForceLimited { force, cap });
            }
            self.limiting = true;
        } else {
            self.limiting = false;
        }
        sample.f_c = f_c.into();
        let e = Vec3::from(sample.p) - Vec3::from(sample.p_d);
        sample.err = e.norm();
        sample.mode = self.mode();
        if let Some(r) = self.recording.as_mut() {
            if r.samples.len() < r.samples.capacity() {
                r.samples.push(sample);
            } else {
                r.dropped += 1;
            }
        }
        // A stop or a fault hands the orientation back to the link, which holds it where it is.
        if stopping || !matches!(self.mode(), Mode::Running | Mode::MovingToStart) {
            pose = None;
            sample.m_c = [0.0; 3];
        }
        // The moment's budget, as the force's: |M_c| never leaves the bridge above the cap
        // (the supervisor faults on it; this bounds what a non-finite or faulting period
        // could still carry).
        if let Some(p) = pose.as_mut() {
            let cap = self.config.limits.max_command_moment;
            let moment = p.m_c.norm();
            if !moment.is_finite() {
                p.m_c = Vec3::zeros();
            } else if moment > cap {
                p.m_c *= cap / moment;
                self.force_limited += 1;
            }
            sample.m_c = p.m_c.into();
        }
        if stopping || self.mode() != Mode::Running {
            f_op = Vec3::zeros();
        }
        StepOutput {
            f_c,
            f_op,
            pose,
            stopping,
            hand_over,
            sample,
            mode: self.mode(),
            renew_link,
        }
    }
}
