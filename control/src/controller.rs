//! One control period of the whole method: DMP + duration law + variable stiffness + tank
//! + impedance.

use nalgebra::{UnitQuaternion, Vector6};
use serde::{Deserialize, Serialize};

use crate::dmp::{Dmp, DmpModel, Reference};
use crate::duration::{DurationAdapter, TimingParams};
use crate::error::{Range, check};
use crate::geometry::quat_error;
use crate::impedance::{CartesianImpedance, CartesianModel, ImpedanceParams};
use crate::observer::DisturbanceObserver;
use crate::rotation::RotationParams;
use crate::stiffness::{
    ForceConditioner, ForceFilterParams, StiffnessParams, TouchDetector, VariableStiffness,
};
use crate::tank::{EnergyTank, TankParams};
use crate::{ParamError, Vec3};

/// Longest period [`Controller::step`] accepts, s. Longer gaps are treated as invalid
/// input: the caller has lost the robot and must not integrate across the gap.
pub const MAX_DT: f64 = 0.1;

/// The stiffest translational impedance the LWR4+ holds, N/m: `k_c + k_max` may not exceed
/// it (specs/lwr4.md 3.2, the documented 0-5000 N/m of KUKA's Cartesian impedance).
pub const MAX_TOTAL_STIFFNESS: f64 = 5000.0;

/// The heaviest Cartesian inertia of the LWR4+ at the paper's configuration, kg
/// (specs/lwr4.md 3.3: 7.4 kg along x at q_t).
pub const HEAVIEST_CARTESIAN_INERTIA: f64 = 7.4;

/// The largest damping ratio allowed, at the stiffest setting and the heaviest direction
/// (specs/lwr4.md 3.2: KUKA's normalised Cartesian damping spans 0.1-1.0).
pub const MAX_DAMPING_RATIO: f64 = 1.0;

/// The largest damping `D_d` allowed with the total stiffness `k_total = k_c + k_max`, N s/m:
/// `2 zeta_max sqrt(k_total Lambda_max)`. With TABLE I (2010 N/m) that is 244 N s/m; the
/// 1 kHz loop's own bound (one period of delay on the lightest direction, 2.9 kg:
/// `D T / Lambda < 1`, 2900 N s/m) is an order of magnitude looser.
pub fn max_damping(k_total: f64) -> f64 {
    2.0 * MAX_DAMPING_RATIO * (k_total.max(0.0) * HEAVIEST_CARTESIAN_INERTIA).sqrt()
}

/// The smallest damping ratio allowed, at the stiffest setting and the heaviest direction:
/// half of TABLE I's own (25 N s/m at 2010 N/m on 7.4 kg is 0.10). Below it the arm rings:
/// an oscillation keeps more than `exp(-2 pi 0.05)` = 73 % of its amplitude from one swing to
/// the next, and with the issue's `d_d = 0.001` at 5000 N/m it would ring for minutes.
pub const MIN_DAMPING_RATIO: f64 = 0.05;

/// The smallest damping `D_d` allowed with the total stiffness `k_total = k_c + k_max`,
/// N s/m: `2 zeta_min sqrt(k_total Lambda_max)`, the heaviest direction having the smallest
/// ratio for a given damping. With TABLE I (2010 N/m) that is 12.2 N s/m.
pub fn min_damping(k_total: f64) -> f64 {
    2.0 * MIN_DAMPING_RATIO * (k_total.max(0.0) * HEAVIEST_CARTESIAN_INERTIA).sqrt()
}

/// When a movement counts as finished.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FinishParams {
    /// The reference must be this close to the goal. Unit: m. Range (0, 1]. Default 0.001.
    pub goal_tolerance: f64,
    /// The reference speed must be below this. Unit: m/s. Range (0, 10]. Default 0.005.
    pub speed_tolerance: f64,
}

impl Default for FinishParams {
    fn default() -> Self {
        Self {
            goal_tolerance: 1e-3,
            speed_tolerance: 5e-3,
        }
    }
}

/// Every parameter of the controller, grouped by law. Defaults: TABLE I of the paper.
///
/// This is also the shape of the `gains` the bridge reads and sets, and of the
/// `[controller]` section of its configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerParams {
    /// Duration law (5)-(6) and its guards.
    pub timing: TimingParams,
    /// Variable stiffness (12)-(15).
    pub stiffness: StiffnessParams,
    /// Conditioning of the force entering (14).
    pub force_filter: ForceFilterParams,
    /// Energy tank (16)-(19).
    pub tank: TankParams,
    /// Impedance law (10).
    pub impedance: ImpedanceParams,
    /// End-of-movement criterion.
    pub finish: FinishParams,
    /// The orientation's impedance, variable stiffness and weight in the duration law
    /// (beyond the paper; used when the robot reports its orientation, [`PoseInput`]).
    pub rotation: RotationParams,
}

impl ControllerParams {
    /// Checks every parameter; the error names the first offending field.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.timing.validate()?;
        self.stiffness.validate()?;
        self.force_filter.validate()?;
        self.tank.validate()?;
        self.impedance.validate()?;
        self.check_envelope()?;
        self.rotation.validate()?;
        check(
            "finish.goal_tolerance",
            self.finish.goal_tolerance,
            Range::open_closed(0.0, 1.0),
        )?;
        check(
            "finish.speed_tolerance",
            self.finish.speed_tolerance,
            Range::open_closed(0.0, 10.0),
        )
    }
}

/// Controller parameters that passed [`ControllerParams::validate`]. The only ways to make
/// one are [`ValidParams::new`] and deserializing (which validates), so whoever holds one
/// need not check again: a gains update is validated once where it enters a process, not at
/// every layer it passes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct ValidParams(ControllerParams);

impl ValidParams {
    /// Checks `params`; the error names the first offending field.
    pub fn new(params: ControllerParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self(params))
    }

    /// The parameters.
    pub fn get(&self) -> &ControllerParams {
        &self.0
    }
}

impl Default for ValidParams {
    /// TABLE I's values (tested valid: `control/tests/controller.rs`).
    fn default() -> Self {
        Self(ControllerParams::default())
    }
}

impl std::ops::Deref for ValidParams {
    type Target = ControllerParams;
    fn deref(&self) -> &ControllerParams {
        &self.0
    }
}

impl TryFrom<ControllerParams> for ValidParams {
    type Error = ParamError;
    fn try_from(params: ControllerParams) -> Result<Self, ParamError> {
        Self::new(params)
    }
}

impl<'de> Deserialize<'de> for ValidParams {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Self::new(ControllerParams::deserialize(d)?).map_err(serde::de::Error::custom)
    }
}

impl ControllerParams {
    /// The LWR4+'s safe envelope across laws: the stiffness the arm's impedance holds and a
    /// damping ratio between [`MIN_DAMPING_RATIO`] and [`MAX_DAMPING_RATIO`] (see
    /// [`min_damping`], [`max_damping`]).
    fn check_envelope(&self) -> Result<(), ParamError> {
        let k_max = self.stiffness.k_max;
        let room = MAX_TOTAL_STIFFNESS - k_max;
        if room <= 0.0 {
            return Err(ParamError {
                field: "stiffness.k_max",
                value: k_max,
                allowed: format!(
                    "(0, {MAX_TOTAL_STIFFNESS}): k_c + k_max is at most {MAX_TOTAL_STIFFNESS} N/m, the stiffest impedance of the LWR4+"
                ),
            });
        }
        if self.impedance.k_c > room {
            return Err(ParamError {
                field: "impedance.k_c",
                value: self.impedance.k_c,
                allowed: format!(
                    "(0, {room}]: k_c + stiffness.k_max ({k_max}) is at most {MAX_TOTAL_STIFFNESS} N/m, the stiffest impedance of the LWR4+"
                ),
            });
        }
        let k_total = self.impedance.k_c + k_max;
        let d_max = max_damping(k_total);
        let d_min = min_damping(k_total);
        const NAMES: [&str; 3] = ["impedance.d_d[0]", "impedance.d_d[1]", "impedance.d_d[2]"];
        for (field, d) in NAMES.into_iter().zip(self.impedance.d_d) {
            if !(d_min..=d_max).contains(&d) {
                return Err(ParamError {
                    field,
                    value: d,
                    allowed: format!(
                        "[{d_min:.1}, {d_max:.0}]: a damping ratio of at least {MIN_DAMPING_RATIO} and at most {MAX_DAMPING_RATIO} at k_c + k_max = {k_total} N/m on {HEAVIEST_CARTESIAN_INERTIA} kg"
                    ),
                });
            }
        }
        Ok(())
    }
}

/// What the robot measured this period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlInput {
    /// End-effector position `p`. Unit: m, base frame.
    pub p: Vec3,
    /// End-effector velocity `p_dot`. Unit: m/s, base frame.
    pub v: Vec3,
    /// Estimated external force `F_p` on the end-effector. Unit: N, base frame.
    pub f_ext: Vec3,
    /// Time since the previous period. Unit: s, in (0, [`MAX_DT`]].
    pub dt: f64,
    /// The Cartesian model, for the optional feedforward of (10).
    pub model: Option<CartesianModel>,
    /// The orientation, when the robot reports it: the controller then commands the
    /// orientation too ([`PoseOutput`]). Without it the robot holds its orientation itself,
    /// as in the paper.
    pub pose: Option<PoseInput>,
}

/// What the robot measured of its orientation this period (beyond the paper).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseInput {
    /// End-effector orientation `q`, base frame. Its norm must be 1 within 1e-3.
    pub q: UnitQuaternion<f64>,
    /// Angular velocity `omega`. Unit: rad/s, base frame.
    pub w: Vec3,
    /// Estimated external moment `M_p` on the end-effector. Unit: Nm, base frame.
    pub m_ext: Vec3,
}

/// The orientation half of a period's output, when the input had a [`PoseInput`].
///
/// ```text
/// e_r = log(q conj(q_d))                 rad, base frame
/// w~  = omega - omega_d                  rad/s
/// m_c = -k_c e_r - D_r w~ + m_u          (10) for rotation
/// m_u = -beta k_r e_r                    (16) for rotation, the tank's beta for the pose
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseOutput {
    /// Desired orientation `q_d`: the orientation DMP's, or the orientation held since the
    /// cycle's first period when the model has none.
    pub q_d: UnitQuaternion<f64>,
    /// Desired angular velocity `omega_d`. Unit: rad/s, base frame.
    pub w_d: Vec3,
    /// Commanded moment `m_c`. Unit: Nm, base frame.
    pub m_c: Vec3,
    /// Variable-stiffness moment `m_u = -beta k_r e_r`. Unit: Nm.
    pub m_u: Vec3,
    /// Orientation error `e_r`. Unit: rad.
    pub e_r: Vec3,
    /// Angular velocity error `w~`. Unit: rad/s.
    pub w_err: Vec3,
    /// The moment entering (14) after conditioning. Unit: Nm.
    pub m_cond: Vec3,
    /// Added rotational stiffness `k_r`. Unit: Nm/rad.
    pub k: f64,
    /// The rotational stiffness `m_c` amounts to, `k_c + beta k_r`: what an impedance layer
    /// that evaluates the moment itself (KUKA's Cartesian impedance) is set to. Unit: Nm/rad.
    pub stiffness: f64,
    /// The rotational damping `d` of `m_c`. Unit: Nm s/rad.
    pub damping: f64,
    /// The rotational part of the tank's damping power, `mu/2 w~^T D_r w~`. Unit: W.
    pub power_damping: f64,
    /// The rotational part of the variable-stiffness power, `beta k_r e_r^T w~`. Unit: W.
    pub power_stiffness: f64,
}

/// Whether the period was computed from valid input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepStatus {
    /// Normal period.
    Ok,
    /// An input was NaN or infinite, or `dt` was outside (0, MAX_DT]. The state was not
    /// advanced and the output is the safe command: damping only.
    InvalidInput,
}

/// Everything one period computed: the command and every internal signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Desired position `p_d = y`. Unit: m, base frame.
    pub p_d: Vec3,
    /// Desired velocity `p_d_dot = y_dot`. Unit: m/s.
    pub v_d: Vec3,
    /// Desired acceleration `p_d_ddot = y_ddot`. Unit: m/s^2.
    pub a_d: Vec3,
    /// Commanded force `F_c` of (10). Unit: N, base frame.
    pub f_c: Vec3,
    /// Variable-stiffness input `u_c = -beta K_v p~` of (16). Unit: N.
    pub u_c: Vec3,
    /// Tracking error `p~ = p - p_d`. Unit: m.
    pub e: Vec3,
    /// Error velocity `p~_dot = p_dot - p_d_dot`. Unit: m/s.
    pub e_dot: Vec3,
    /// The force entering (14) after conditioning. Unit: N.
    pub f_cond: Vec3,
    /// Phase x of (4).
    pub phase: f64,
    /// Duration tau of (5). Unit: s.
    pub tau: f64,
    /// Its rate over this period, `(tau(t + dt) - tau(t)) / dt`. Unit: s/s.
    pub tau_dot: f64,
    /// `xi` of (6).
    pub xi: f64,
    /// Added stiffness k of (12). Unit: N/m.
    pub k: f64,
    /// `beta(p_t)` actually applied.
    pub beta: f64,
    /// `mu(p_t)`.
    pub mu: f64,
    /// Tank energy `p_t` after the period. Unit: J.
    pub tank_energy: f64,
    /// Power stored from damping in (17), translation and rotation. Unit: W.
    pub power_damping: f64,
    /// Power exchanged with the variable stiffness in (17), translation and rotation. Unit: W.
    pub power_stiffness: f64,
    /// The movement has finished: phase at or below `exp(-a_x)`, reference within the goal
    /// and speed tolerances.
    pub finished: bool,
    /// Whether the input was valid.
    pub status: StepStatus,
    /// The orientation's command and signals, when the input had a [`PoseInput`].
    pub pose: Option<PoseOutput>,
}

/// The paper's controller for one DMP: composes [`Dmp`], [`DurationAdapter`],
/// [`ForceConditioner`], [`VariableStiffness`], [`EnergyTank`] and [`CartesianImpedance`].
///
/// Order within [`Controller::step`] for measurements at time t:
/// 1. reference `y(t)`, `y_dot(t)` from the DMP state; `p~ = p - y`;
/// 2. `xi` (6) and the implicit step of tau (5); `y_ddot` with its tau_dot term;
/// 3. conditioned force; tank switches and flow with `k(t)`; `u_c` (16); `F_c` (10);
/// 4. advance k (13) and the DMP to t + dt with the new tau.
///
/// The output's reference is the one the command was computed against, `y(t)`.
#[derive(Debug, Clone)]
pub struct Controller {
    params: ValidParams,
    dmp: Dmp,
    timing: DurationAdapter,
    filter: ForceConditioner,
    touch: TouchDetector,
    stiffness: VariableStiffness,
    tank: EnergyTank,
    impedance: CartesianImpedance,
    last: Reference,
    rotation: Rotation,
    /// The reference's speed governor, m/s ([`Controller::set_speed_limit`]).
    speed_limit: f64,
    /// The impedance layer's disturbance observer (`impedance.observer_hz`).
    observer: DisturbanceObserver,
}

/// The orientation's laws and state.
#[derive(Debug, Clone)]
struct Rotation {
    filter: ForceConditioner,
    /// The touch detector on the moment estimate, at `timing.touch_force` taken to a moment
    /// at lambda_2's ratio (0.2 Nm by default).
    touch: TouchDetector,
    stiffness: VariableStiffness,
    /// The orientation held when the model has none: the first measured one of the cycle.
    hold: Option<UnitQuaternion<f64>>,
}

impl Rotation {
    fn new(params: &ControllerParams) -> Result<Self, ParamError> {
        let r = &params.rotation;
        Ok(Self {
            filter: ForceConditioner::new(ForceFilterParams {
                cutoff_hz: params.force_filter.cutoff_hz,
                dead_band: r.dead_band,
            })?,
            touch: TouchDetector::new(params.timing.touch_force / moment_as_force(params)),
            stiffness: VariableStiffness::new(r.stiffness(), r.k_c)?,
            hold: None,
        })
    }
}

/// The force a moment counts as in the duration law's touch, per Nm: the ratio of the
/// stiffness laws' thresholds, `lambda_2 / rotation.lambda_2` (10 N per Nm by default).
fn moment_as_force(params: &ControllerParams) -> f64 {
    params.stiffness.lambda_2 / params.rotation.lambda_2
}

/// The orientation's quantities at a period's start.
#[derive(Debug, Clone, Copy)]
struct Turn {
    q_d: UnitQuaternion<f64>,
    w_d: Vec3,
    e_r: Vec3,
    w_err: Vec3,
    m_cond: Vec3,
}

/// `[a; b]`.
fn stack(a: &Vec3, b: &Vec3) -> Vector6<f64> {
    Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

impl Controller {
    /// A controller at the start of `model`'s movement.
    pub fn new(model: DmpModel, params: ValidParams) -> Result<Self, ParamError> {
        let tau_s = model.tau_s();
        let dmp = Dmp::new(model);
        let last = dmp.reference(tau_s, 0.0);
        Ok(Self {
            timing: DurationAdapter::new(params.timing, tau_s)?,
            filter: ForceConditioner::new(params.force_filter)?,
            touch: TouchDetector::new(params.timing.touch_force),
            stiffness: VariableStiffness::new(params.stiffness, params.impedance.k_c)?,
            tank: EnergyTank::new(params.tank)?,
            impedance: CartesianImpedance::new(params.impedance)?,
            rotation: Rotation::new(&params)?,
            params,
            dmp,
            last,
            speed_limit: f64::INFINITY,
            observer: DisturbanceObserver::new(
                params.impedance.observer_hz,
                params.impedance.observer_cap,
            )?,
        })
    }

    /// Governs the reference's speed: at the end of each period tau is raised to at least
    /// `|z| / limit` for the DMP's new `z`, and the next period's steps of tau stay above it,
    /// so `|y_dot| = |z| / tau` is at most `limit` (m/s) however far a person leads, and a
    /// movement demonstrated faster runs slower. It acts through tau: the laws that hold tau
    /// at tau_s (`phase_stopping`, `fixed`) run at the demonstrated speed whatever the limit.
    /// `f64::INFINITY`, the default, is no governor; the paper has none.
    /// The bridge sets one under its supervisor's reference speed limit (docs/safety.md).
    /// Kept across [`Controller::reset`] and [`Controller::set_params`].
    pub fn set_speed_limit(&mut self, limit: f64) {
        self.speed_limit = if limit > 0.0 { limit } else { f64::INFINITY };
    }

    /// The speed governor's limit, m/s (`f64::INFINITY` for none).
    pub fn speed_limit(&self) -> f64 {
        self.speed_limit
    }

    /// Back to the start of the movement with every law's initial state.
    pub fn reset(&mut self) {
        self.dmp.reset();
        self.timing.reset();
        self.filter.reset();
        self.touch.reset();
        self.stiffness.reset();
        self.tank.reset();
        self.rotation.filter.reset();
        self.rotation.touch.reset();
        self.rotation.stiffness.reset();
        self.rotation.hold = None;
        self.observer.reset();
        self.last = self.dmp.reference(self.timing.tau(), 0.0);
    }

    /// Replaces the parameters, keeping the movement's progress. k and the tank energy
    /// are kept and clamped into their new ranges (never raised); the force filter restarts.
    /// Call between periods.
    pub fn set_params(&mut self, params: ValidParams) -> Result<(), ParamError> {
        let tau = self.timing.tau();
        let k = self.stiffness.k();
        let energy = self.tank.energy();
        let mut timing = DurationAdapter::new(params.timing, self.dmp.model().tau_s())?;
        let (lo, hi) = timing.bounds();
        timing.set_tau(tau.clamp(lo, hi));
        let mut stiffness = VariableStiffness::new(params.stiffness, params.impedance.k_c)?;
        stiffness.set_k(k.min(params.stiffness.k_max));
        let mut tank = EnergyTank::new(params.tank)?;
        tank.set_energy(energy.min(params.tank.max));
        self.filter = ForceConditioner::new(params.force_filter)?;
        self.touch = TouchDetector::new(params.timing.touch_force);
        self.impedance = CartesianImpedance::new(params.impedance)?;
        let mut observer =
            DisturbanceObserver::new(params.impedance.observer_hz, params.impedance.observer_cap)?;
        if let Some(bias) = self.observer.bias() {
            observer.set_bias(bias);
        }
        self.observer = observer;
        let mut rotation = Rotation::new(&params)?;
        rotation
            .stiffness
            .set_k(self.rotation.stiffness.k().min(params.rotation.k_max));
        rotation.hold = self.rotation.hold;
        self.rotation = rotation;
        self.timing = timing;
        self.stiffness = stiffness;
        self.tank = tank;
        self.params = params;
        Ok(())
    }

    /// The parameters in force.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// The model being executed.
    pub fn model(&self) -> &DmpModel {
        self.dmp.model()
    }

    /// The external-force estimate's reading with nobody touching (N), for the disturbance
    /// observer (`impedance.observer_hz`): the caller's mean over a rest before the cycle.
    /// Kept across [`Controller::reset`] and [`Controller::set_params`].
    pub fn set_force_bias(&mut self, bias: Vec3) {
        self.observer.set_bias(bias);
    }

    /// The force the arm was actually sent in the last period, when the caller changed the
    /// controller's `f_c` (a cap, an operator's push): the disturbance observer takes the
    /// arm's response to be to it.
    pub fn sent(&mut self, f: &Vec3) {
        self.observer.sent(f);
    }

    /// The disturbance observer's estimate, N (zero while it is off).
    pub fn disturbance(&self) -> Vec3 {
        self.observer.estimate()
    }

    /// Current phase x.
    pub fn phase(&self) -> f64 {
        self.dmp.phase()
    }

    /// The reference the next [`Controller::step`] will command against: `y`, `y_dot`
    /// at the current state (its `y_ddot` omits the tau_dot term, which depends on the
    /// next measurement).
    pub fn reference(&self) -> Reference {
        self.dmp.reference(self.timing.tau(), 0.0)
    }

    /// Current tau, s.
    pub fn tau(&self) -> f64 {
        self.timing.tau()
    }

    /// Current added stiffness k, N/m.
    pub fn k(&self) -> f64 {
        self.stiffness.k()
    }

    /// Current tank energy p_t, J.
    pub fn tank_energy(&self) -> f64 {
        self.tank.energy()
    }

    /// Current added rotational stiffness k_r, Nm/rad.
    pub fn k_rotation(&self) -> f64 {
        self.rotation.stiffness.k()
    }

    /// The desired orientation of the next [`Controller::step`] with a [`PoseInput`]: the
    /// orientation DMP's, else the orientation held since the cycle's first period (`None`
    /// before it).
    pub fn orientation_reference(&self) -> Option<UnitQuaternion<f64>> {
        self.dmp.orientation().or(self.rotation.hold)
    }

    fn input_is_valid(input: &ControlInput) -> bool {
        let finite = |v: &Vec3| v.iter().all(|c| c.is_finite());
        let model_ok = input.model.is_none_or(|m| {
            m.lambda.iter().all(|c| c.is_finite()) && m.coriolis.iter().all(|c| c.is_finite())
        });
        let pose_ok = input.pose.is_none_or(|pose| {
            let n = pose.q.quaternion().norm();
            (n - 1.0).abs() <= 1e-3 && finite(&pose.w) && finite(&pose.m_ext)
        });
        finite(&input.p)
            && finite(&input.v)
            && finite(&input.f_ext)
            && input.dt.is_finite()
            && input.dt > 0.0
            && input.dt <= MAX_DT
            && model_ok
            && pose_ok
    }

    /// One control period. Cannot fail, does not allocate, reads no clock.
    pub fn step(&mut self, input: &ControlInput) -> ControlOutput {
        if !Self::input_is_valid(input) {
            return self.safe_output(input);
        }
        let dt = input.dt;
        let tau = self.timing.tau();
        let r0 = self.dmp.reference(tau, 0.0);
        let e = input.p - r0.y;
        let e_dot = input.v - r0.y_dot;

        let f_cond = self.filter.step(&input.f_ext, dt);
        // The orientation's error and conditioned moment, before the tank and the duration
        // law, which both take the pose.
        let turn = input
            .pose
            .map(|pose| self.orientation_error(&pose, tau, dt));
        let m_cond = turn.map_or(Vec3::zeros(), |t| t.m_cond);
        // A touch is the conditioned force or moment, or a lighter force or moment the touch
        // detectors feel. A moment counts as the force it would be at lambda_2's ratio.
        let pushed = f_cond != Vec3::zeros() || m_cond != Vec3::zeros();
        let twisted = input.pose.map_or(0.0, |pose| {
            self.rotation.touch.step(&pose.m_ext, dt, pushed)
        });
        let felt = f_cond.norm()
            + self.touch.step(&input.f_ext, dt, pushed)
            + (m_cond.norm() + twisted) * moment_as_force(&self.params);
        let r = &self.params.rotation;
        let k = self.stiffness.k();
        let k_r = self.rotation.stiffness.k();
        let damping = self.params.impedance.damping();
        let mut damping_power = e_dot.dot(&damping.component_mul(&e_dot));
        let mut stiffness_power = k * e.dot(&e_dot);
        let (mut damping_power_r, mut stiffness_power_r) = (0.0, 0.0);
        if let Some(t) = &turn {
            // e_r^T J^-1(e_r) = e_r^T: the spring's power is k_r e_r^T w~ exactly
            // (docs/control.md).
            damping_power_r = r.d * t.w_err.norm_squared();
            stiffness_power_r = k_r * t.e_r.dot(&t.w_err);
            damping_power += damping_power_r;
            stiffness_power += stiffness_power_r;
        }
        let flow = self.tank.step(damping_power, stiffness_power, dt);

        // (6) with y_dot = z / tau, and the step of (5) (control/src/duration.rs); with an
        // orientation, over the pose vectors [p~; w_r e_r].
        let z = self.dmp.velocity_state();
        let advance = match (&turn, input.pose) {
            (Some(t), Some(pose)) => self.timing.advance(
                &stack(&e, &(t.e_r * r.weight)),
                &stack(&input.v, &(pose.w * r.weight)),
                &stack(&z, &(t.w_d * (tau * r.weight))),
                (flow.beta, felt),
                dt,
            ),
            _ => self.timing.advance(&e, &input.v, &z, (flow.beta, felt), dt),
        };
        let tau_next = advance.tau;
        let xi = self.timing.xi_at(advance.coupling, tau);
        let tau_dot = (tau_next - tau) / dt;
        let reference = self.dmp.reference(tau, tau_dot);
        let u_c = -e * (flow.beta * k);
        // The feedforward uses the DMP's acceleration at the current tau (`r0`), not the
        // output's `y_ddot`: its tau_dot term is the reference reacting to the robot through
        // (5)-(6), and feeding it forward closes a positive loop of stiffness about
        // Lambda a_tau n_y |y_dot|^2 along the path (millions of N/m with TABLE I).
        // With the observer (off by default), what else moves the arm is cancelled: in free
        // motion the arm then tracks y and eq. (6) sees the person's error alone.
        let f_c = self
            .impedance
            .force(&e, &e_dot, &u_c, &r0, input.model.as_ref())
            + self
                .observer
                .step(&input.v, &input.f_ext, input.model.as_ref(), dt);
        self.observer.commanded(&input.v, &f_c);
        let pose = turn.map(|t| {
            let m_u = -t.e_r * (flow.beta * k_r);
            PoseOutput {
                q_d: t.q_d,
                w_d: t.w_d,
                m_c: -t.e_r * r.k_c - t.w_err * r.d + m_u,
                m_u,
                e_r: t.e_r,
                w_err: t.w_err,
                m_cond: t.m_cond,
                k: k_r,
                stiffness: r.k_c + flow.beta * k_r,
                damping: r.d,
                power_damping: 0.5 * flow.mu * damping_power_r,
                power_stiffness: flow.beta * stiffness_power_r,
            }
        });

        let e_norm = e.norm();
        self.stiffness.step(f_cond.norm(), e_norm, dt);
        if let Some(t) = &turn {
            self.rotation
                .stiffness
                .step(m_cond.norm(), t.e_r.norm(), dt);
        }
        // Over the period tau moved from `tau` to `tau_next`: the DMP integrates with the
        // constant tau that scales time as tau's path did.
        self.dmp
            .advance(advance.tau_effective, self.timing.phase_rate(e_norm), dt);
        // The governor: tau at least |z| / limit for the DMP's new z, so that the next
        // period's reference speed |z| / tau is at most the limit.
        self.timing
            .set_floor(self.dmp.velocity_state().norm() / self.speed_limit);
        self.last = reference;

        let a_x = self.dmp.model().params().a_x;
        let finished = self.dmp.phase() <= (-a_x).exp()
            && (reference.y - self.dmp.model().goal()).norm() <= self.params.finish.goal_tolerance
            && reference.y_dot.norm() <= self.params.finish.speed_tolerance;

        ControlOutput {
            p_d: reference.y,
            v_d: reference.y_dot,
            a_d: reference.y_ddot,
            f_c,
            u_c,
            e,
            e_dot,
            f_cond,
            phase: self.dmp.phase(),
            tau,
            tau_dot,
            xi,
            k,
            beta: flow.beta,
            mu: flow.mu,
            tank_energy: flow.energy,
            power_damping: flow.power_damping,
            power_stiffness: flow.power_stiffness,
            finished,
            status: StepStatus::Ok,
            pose,
        }
    }

    /// The orientation's reference, error and conditioned moment at the period's start.
    fn orientation_error(&mut self, pose: &PoseInput, tau: f64, dt: f64) -> Turn {
        let (q_d, w_d) = match self.dmp.orientation_and_angular_velocity(tau) {
            Some(reference) => reference,
            None => (*self.rotation.hold.get_or_insert(pose.q), Vec3::zeros()),
        };
        Turn {
            q_d,
            w_d,
            e_r: quat_error(&pose.q, &q_d),
            w_err: pose.w - w_d,
            m_cond: self.rotation.filter.step(&pose.m_ext, dt),
        }
    }

    /// The command for invalid input: damping on the measured velocity (and angular
    /// velocity) where it is finite, otherwise no force; no stiffness, state unchanged.
    fn safe_output(&self, input: &ControlInput) -> ControlOutput {
        let v_ok = input.v.iter().all(|c| c.is_finite());
        let f_c = if v_ok {
            -self.params.impedance.damping().component_mul(&input.v)
        } else {
            Vec3::zeros()
        };
        ControlOutput {
            p_d: self.last.y,
            v_d: Vec3::zeros(),
            a_d: Vec3::zeros(),
            f_c,
            u_c: Vec3::zeros(),
            e: Vec3::zeros(),
            e_dot: Vec3::zeros(),
            f_cond: Vec3::zeros(),
            phase: self.dmp.phase(),
            tau: self.timing.tau(),
            tau_dot: 0.0,
            xi: 1.0,
            k: self.stiffness.k(),
            beta: 0.0,
            mu: 0.0,
            tank_energy: self.tank.energy(),
            power_damping: 0.0,
            power_stiffness: 0.0,
            finished: false,
            status: StepStatus::InvalidInput,
            pose: input.pose.map(|pose| {
                let w_ok = pose.w.iter().all(|c| c.is_finite());
                PoseOutput {
                    q_d: self
                        .orientation_reference()
                        .unwrap_or_else(UnitQuaternion::identity),
                    w_d: Vec3::zeros(),
                    m_c: if w_ok {
                        -pose.w * self.params.rotation.d
                    } else {
                        Vec3::zeros()
                    },
                    m_u: Vec3::zeros(),
                    e_r: Vec3::zeros(),
                    w_err: Vec3::zeros(),
                    m_cond: Vec3::zeros(),
                    k: self.rotation.stiffness.k(),
                    stiffness: 0.0,
                    damping: self.params.rotation.d,
                    power_damping: 0.0,
                    power_stiffness: 0.0,
                }
            }),
        }
    }
}
