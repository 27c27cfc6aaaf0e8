//! The paper's experiments and the retraining cycle as reproducible scenarios.
//!
//! A scenario drives a [`Plant`] with the [`control::Controller`] at 1 kHz and, where the
//! scenario has one, a [`VirtualHuman`]; it returns every period as a [`TraceRow`] and the
//! headline figures as a [`Summary`]. No IO: the `phri sim` command writes the files. Each
//! experiment is a module with its own typed figures: [`autonomous`], [`repair`] (and the
//! retraining after it), [`user`] (the faster and the slower user) and [`teach`].

pub mod autonomous;
pub mod reorient;
pub mod repair;
pub mod teach;
pub mod user;

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use control::{
    ControlInput, Controller, ControllerParams, Demonstration, DmpModel, TrainOptions, ValidParams,
    Vec3, train,
};
use nalgebra::UnitQuaternion;
use serde::Serialize;

use crate::arm::ArmParams;
use crate::human::{HandParams, VirtualHuman};
use crate::plant::{Plant, PlantKind, home_position, make_plant};

pub use autonomous::AutonomousFigures;
pub use reorient::ReorientFigures;
pub use repair::{RepairFigures, RetrainFigures};
pub use teach::TeachFigures;
pub use user::{UserFigures, run_user};

/// The trace columns, in order (the contract's: the server exports runs with the same).
pub use contract::TRACE_COLUMNS;

/// One control period of a cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    /// Time since the cycle started, s.
    pub t: f64,
    /// Phase x.
    pub x: f64,
    /// Duration tau, s.
    pub tau: f64,
    /// xi of eq. (6).
    pub xi: f64,
    /// Added stiffness k, N/m.
    pub k: f64,
    /// beta of the tank.
    pub beta: f64,
    /// Tank energy p_t, J.
    pub tank: f64,
    /// Measured end-effector position, m.
    pub p: Vec3,
    /// DMP position y (= p_d), m.
    pub pd: Vec3,
    /// DMP velocity y_dot, m/s.
    pub vd: Vec3,
    /// Measured end-effector velocity, m/s.
    pub v: Vec3,
    /// The force entering eq. (14), after conditioning, N.
    pub f: Vec3,
    /// The true human force, N.
    pub fh: Vec3,
    /// |u_c|, N.
    pub uc_norm: f64,
    /// Measured orientation (the identity for a plant without one).
    pub q: UnitQuaternion<f64>,
    /// Desired orientation `q_d` (the measured one when the controller does not command it).
    pub q_d: UnitQuaternion<f64>,
    /// Measured angular velocity, rad/s (zero for a plant without orientation).
    pub w: Vec3,
    /// Desired angular velocity `omega_d`, rad/s.
    pub w_d: Vec3,
    /// Added rotational stiffness `k_r`, Nm/rad (0 when the controller does not command the
    /// orientation).
    pub k_r: f64,
    /// The true human moment, Nm.
    pub mh: Vec3,
}

impl TraceRow {
    /// The row as the contract's trace point.
    pub fn point(&self) -> contract::TracePoint {
        let a = |v: Vec3| [v.x, v.y, v.z];
        contract::TracePoint {
            t: self.t,
            x: self.x,
            tau: self.tau,
            xi: self.xi,
            k: self.k,
            beta: self.beta,
            tank: self.tank,
            p: a(self.p),
            pd: a(self.pd),
            vd: a(self.vd),
            v: a(self.v),
            f: a(self.f),
            fh: a(self.fh),
            uc_norm: self.uc_norm,
            q: [self.q.w, self.q.i, self.q.j, self.q.k],
            qd: [self.q_d.w, self.q_d.i, self.q_d.j, self.q_d.k],
            err_r: (self.q * self.q_d.inverse()).angle(),
            k_r: self.k_r,
            mh: a(self.mh),
        }
    }

    /// The row's values in the order of [`TRACE_COLUMNS`].
    pub fn values(&self) -> [f64; contract::TRACE_WIDTH] {
        self.point().values()
    }
}

/// One execution cycle (or one teach session).
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    /// Every period.
    pub rows: Vec<TraceRow>,
    /// Whether the movement finished (rather than timing out).
    pub finished: bool,
}

impl Cycle {
    /// Duration of the cycle, s.
    pub fn duration(&self) -> f64 {
        self.rows.last().map_or(0.0, |r| r.t)
    }

    /// The executed trajectory as a demonstration (t, measured p), for retraining.
    pub fn executed(&self) -> Option<Demonstration> {
        let t = self.rows.iter().map(|r| r.t).collect();
        let p = self.rows.iter().map(|r| [r.p.x, r.p.y, r.p.z]).collect();
        Demonstration::new(t, p).ok()
    }

    /// The executed trajectory with its measured orientation (t, p, q), for retraining the
    /// whole pose.
    pub fn executed_pose(&self) -> Option<Demonstration> {
        let t = self.rows.iter().map(|r| r.t).collect();
        let p = self.rows.iter().map(|r| [r.p.x, r.p.y, r.p.z]).collect();
        let q = self
            .rows
            .iter()
            .map(|r| [r.q.w, r.q.i, r.q.j, r.q.k])
            .collect();
        Demonstration::with_orientation(t, p, q).ok()
    }
}

/// The scenarios of `phri sim`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioName {
    /// Figs. 3-4: the demonstrated movement executed without interaction.
    Autonomous,
    /// Figs. 5-9: the user grasps at 3 s, holds, guides a modified segment and releases.
    Repair,
    /// The user moves along the learned path 1.5 times faster than the DMP.
    FasterUser,
    /// The user moves along the learned path at 0.6 times the DMP's speed.
    SlowerUser,
    /// A kinesthetic demonstration with zero added stiffness, then learned and replayed.
    Teach,
    /// Cycle 1 = repair; a DMP learned from it; cycle 2 runs autonomously.
    Retrain,
    /// Beyond the paper: the user twists the tool by 30 degrees and lets go; the DMP learned
    /// from the cycle's pose runs autonomously (the LWR4+ only).
    Reorient,
}

impl ScenarioName {
    /// Every scenario.
    pub const ALL: [ScenarioName; 7] = [
        ScenarioName::Autonomous,
        ScenarioName::Repair,
        ScenarioName::FasterUser,
        ScenarioName::SlowerUser,
        ScenarioName::Teach,
        ScenarioName::Retrain,
        ScenarioName::Reorient,
    ];

    /// The command-line name.
    pub fn as_str(&self) -> &'static str {
        match self {
            ScenarioName::Autonomous => "autonomous",
            ScenarioName::Repair => "repair",
            ScenarioName::FasterUser => "faster-user",
            ScenarioName::SlowerUser => "slower-user",
            ScenarioName::Teach => "teach",
            ScenarioName::Retrain => "retrain",
            ScenarioName::Reorient => "reorient",
        }
    }
}

impl fmt::Display for ScenarioName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A scenario name that is none of [`ScenarioName::ALL`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownScenario(pub String);

impl fmt::Display for UnknownScenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = ScenarioName::ALL.iter().map(|n| n.as_str()).collect();
        write!(
            f,
            "unknown scenario `{}` (one of {})",
            self.0,
            names.join(", ")
        )
    }
}

impl std::error::Error for UnknownScenario {}

impl FromStr for ScenarioName {
    type Err = UnknownScenario;
    fn from_str(s: &str) -> Result<Self, UnknownScenario> {
        ScenarioName::ALL
            .into_iter()
            .find(|n| n.as_str() == s)
            .ok_or_else(|| UnknownScenario(s.to_string()))
    }
}

/// Everything a scenario run depends on; recorded in the summary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScenarioConfig {
    /// The robot model.
    pub plant: PlantKind,
    /// Controller parameters (TABLE I by default).
    pub controller: ControllerParams,
    /// Simulated arm and sensor settings.
    #[serde(skip)]
    pub arm: ArmParams,
    /// The virtual human's hand.
    #[serde(skip)]
    pub hand: HandParams,
    /// Duration of the demonstration, s. Default 13.7 (the paper's).
    pub tau_s: f64,
    /// Control period, s. Default 0.001.
    pub dt: f64,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self {
            plant: PlantKind::Lwr4,
            controller: ControllerParams::default(),
            arm: ArmParams::default(),
            hand: HandParams::default(),
            tau_s: 13.7,
            dt: 1e-3,
        }
    }
}

/// The headline figures of a run, one type per experiment (units in the names: `_s`, `_mm`,
/// `_n`, `_j`; stiffness in N/m). summary.json holds them as one flat object.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Figures {
    /// `autonomous`.
    Autonomous(AutonomousFigures),
    /// `repair`.
    Repair(RepairFigures),
    /// `retrain`.
    Retrain(RetrainFigures),
    /// `faster-user` and `slower-user`.
    User(UserFigures),
    /// `teach`.
    Teach(TeachFigures),
    /// `reorient`.
    Reorient(ReorientFigures),
}

/// Headline figures and parameters of a run, for summary.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Which scenario.
    pub scenario: ScenarioName,
    /// Every parameter used.
    pub config: ScenarioConfig,
    /// The arm and sensor settings, as text-free numbers.
    pub arm: BTreeMap<&'static str, f64>,
    /// The hand settings.
    pub hand: BTreeMap<&'static str, f64>,
    /// The experiment's figures.
    pub figures: Figures,
}

/// The result of a scenario.
#[derive(Debug, Clone)]
pub struct ScenarioOutput {
    /// The demonstration the first cycle's DMP was learned from.
    pub demonstration: Demonstration,
    /// The cycles in order (the teach session first for `teach`).
    pub cycles: Vec<Cycle>,
    /// Headline figures.
    pub summary: Summary,
}

pub(crate) fn min_jerk(s: f64) -> f64 {
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

pub(crate) fn bump(s: f64) -> f64 {
    if (0.0..=1.0).contains(&s) {
        64.0 * (s * (1.0 - s)).powi(3)
    } else {
        0.0
    }
}

/// The demonstrated movement at demonstration time `u` (s) for duration `tau_s`: from the
/// home position, 10 cm along x and 30 cm along y, lifting 10 cm on z and setting down
/// again (so z ends where it starts). Peak speed about 4 cm/s for 13.7 s.
pub fn reference_path(u: f64, tau_s: f64) -> Vec3 {
    let s = (u / tau_s).clamp(0.0, 1.0);
    home_position() + Vec3::new(0.10 * min_jerk(s), 0.30 * min_jerk(s), 0.10 * bump(s))
}

/// The reference path sampled at 1 kHz: the demonstration of the paper's set-up.
pub fn reference_demonstration(tau_s: f64) -> Demonstration {
    let n = (tau_s * 1000.0).round() as usize;
    let t: Vec<f64> = (0..=n).map(|i| i as f64 * tau_s / n as f64).collect();
    let p = t
        .iter()
        .map(|&u| {
            let q = reference_path(u, tau_s);
            [q.x, q.y, q.z]
        })
        .collect();
    Demonstration::new(t, p).expect("the reference path is a valid demonstration")
}

pub(crate) type HumanFn<'a> = dyn Fn(f64, &Vec3, &Vec3) -> Vec3 + 'a;

/// A person's moment (Nm) at time `t` for the end-effector's orientation and angular
/// velocity.
pub(crate) type TwistFn<'a> = dyn Fn(f64, &UnitQuaternion<f64>, &Vec3) -> Vec3 + 'a;

/// Runs one cycle of `model` on `plant` until the movement finishes (and no human is
/// holding) or `max_time` passes.
pub fn run_cycle(
    plant: &mut dyn Plant,
    model: DmpModel,
    params: ControllerParams,
    dt: f64,
    human: Option<&HumanFn<'_>>,
    max_time: f64,
) -> Cycle {
    run_cycle_with_twist(plant, model, params, dt, (human, None), max_time)
}

/// Seconds of rest before a cycle over which the external-force estimate is averaged for the
/// disturbance observer's bias, as the bridge averages it while the arm is held idle.
pub const REST_TARE_S: f64 = 1.0;

/// The external-force estimate's mean over [`REST_TARE_S`] of samples with nobody touching
/// and the arm at rest (the plant is sensed, not advanced).
fn rest_bias(plant: &mut dyn Plant, dt: f64) -> Vec3 {
    let n = (REST_TARE_S / dt).round().max(1.0) as usize;
    let mut sum = Vec3::zeros();
    for _ in 0..n {
        sum += plant.sense(&Vec3::zeros(), &Vec3::zeros()).f_ext_hat;
    }
    sum / n as f64
}

/// [`run_cycle`] with a person who may also apply a moment. The controller commands the
/// orientation whenever the plant reports one (the LWR4+), with or without a moment.
pub(crate) fn run_cycle_with_twist(
    plant: &mut dyn Plant,
    model: DmpModel,
    params: ControllerParams,
    dt: f64,
    (human, twist): (Option<&HumanFn<'_>>, Option<&TwistFn<'_>>),
    max_time: f64,
) -> Cycle {
    // Parameters were validated by the caller (ScenarioConfig comes from validated parts).
    let mut controller = ValidParams::new(params)
        .and_then(|p| Controller::new(model, p))
        .expect("valid controller parameters");
    if params.impedance.observer_hz > 0.0 {
        controller.set_force_bias(rest_bias(plant, dt));
    }
    let mut rows = Vec::with_capacity((max_time / dt) as usize + 1);
    let mut finished = false;
    let steps = (max_time / dt).ceil() as usize;
    for i in 0..=steps {
        let t = i as f64 * dt;
        let (p, v) = plant.state();
        let f_h = human.map_or(Vec3::zeros(), |h| h(t, &p, &v));
        let m_h = match (twist, plant.orientation()) {
            (Some(twist), Some((q, w))) => twist(t, &q, &w),
            _ => Vec3::zeros(),
        };
        let s = plant.sense(&f_h, &m_h);
        let out = controller.step(&ControlInput {
            p: s.p,
            v: s.v,
            f_ext: s.f_ext_hat,
            dt,
            model: Some(s.model),
            pose: s.pose,
        });
        plant.advance(&out.f_c, out.pose.as_ref(), &f_h, &m_h, dt);
        let q = s.pose.map_or(UnitQuaternion::identity(), |p| p.q);
        rows.push(TraceRow {
            t,
            x: out.phase,
            tau: out.tau,
            xi: out.xi,
            k: out.k,
            beta: out.beta,
            tank: out.tank_energy,
            p: s.p,
            pd: out.p_d,
            vd: out.v_d,
            v: s.v,
            f: out.f_cond,
            fh: f_h,
            uc_norm: out.u_c.norm(),
            q,
            q_d: out.pose.map_or(q, |p| p.q_d),
            w: s.pose.map_or(Vec3::zeros(), |p| p.w),
            w_d: out.pose.map_or(Vec3::zeros(), |p| p.w_d),
            k_r: out.pose.map_or(0.0, |p| p.k),
            mh: m_h,
        });
        if out.finished && f_h == Vec3::zeros() && m_h == Vec3::zeros() {
            finished = true;
            break;
        }
    }
    Cycle { rows, finished }
}

/// A kinesthetic demonstration: gravity compensation with no added stiffness (`F_c = 0`),
/// the person guiding along `intention` from `0` to `duration`, recorded every period.
pub fn run_teach(plant: &mut dyn Plant, dt: f64, human: &HumanFn<'_>, duration: f64) -> Cycle {
    let steps = (duration / dt).round() as usize;
    let mut rows = Vec::with_capacity(steps + 1);
    for i in 0..=steps {
        let t = i as f64 * dt;
        let (p, v) = plant.state();
        let f_h = human(t, &p, &v);
        let s = plant.sense(&f_h, &Vec3::zeros());
        plant.advance(&Vec3::zeros(), None, &f_h, &Vec3::zeros(), dt);
        let q = s.pose.map_or(UnitQuaternion::identity(), |p| p.q);
        rows.push(TraceRow {
            t,
            x: 0.0,
            tau: 0.0,
            xi: 0.0,
            k: 0.0,
            beta: 0.0,
            tank: 0.0,
            p: s.p,
            pd: s.p,
            vd: s.v,
            v: s.v,
            f: Vec3::zeros(),
            fh: f_h,
            uc_norm: 0.0,
            q,
            q_d: q,
            w: s.pose.map_or(Vec3::zeros(), |p| p.w),
            w_d: Vec3::zeros(),
            k_r: 0.0,
            mh: Vec3::zeros(),
        });
    }
    Cycle {
        rows,
        finished: true,
    }
}

/// An intention given as a position function of time; velocity by central difference.
pub(crate) fn intention(path: impl Fn(f64) -> Vec3) -> impl Fn(f64) -> (Vec3, Vec3) {
    move |t| {
        let h = 1e-4;
        (path(t), (path(t + h) - path(t - h)) / (2.0 * h))
    }
}

pub(crate) fn human_fn<'a>(
    h: &'a VirtualHuman<impl crate::human::Intention>,
) -> impl Fn(f64, &Vec3, &Vec3) -> Vec3 + 'a {
    move |t, p, v| h.force(t, p, v)
}

/// RMS over `a` of the distance to the nearest point of the polyline `b`, m.
pub fn path_distance_rms(a: &[Vec3], b: &[Vec3]) -> f64 {
    if a.is_empty() || b.len() < 2 {
        return f64::NAN;
    }
    let mut sum = 0.0;
    for p in a {
        let mut best = f64::INFINITY;
        for i in 0..b.len() - 1 {
            let (s0, s1) = (b[i], b[i + 1]);
            let d = s1 - s0;
            let u = if d.norm_squared() > 0.0 {
                ((p - s0).dot(&d) / d.norm_squared()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            best = best.min((p - (s0 + d * u)).norm_squared());
        }
        sum += best;
    }
    (sum / a.len() as f64).sqrt()
}

pub(crate) fn decimate(points: impl Iterator<Item = Vec3>, every: usize) -> Vec<Vec3> {
    points.step_by(every.max(1)).collect()
}

/// Runs `name` with `config`.
pub fn run(name: ScenarioName, config: &ScenarioConfig) -> ScenarioOutput {
    let demo = reference_demonstration(config.tau_s);
    // The reference demonstration is valid by construction, TrainOptions are the defaults.
    let model = train(&demo, &TrainOptions::default()).expect("default training options");
    let mut plant = make_plant(config.plant, config.arm);
    let (cycles, figures) = match name {
        ScenarioName::Autonomous => {
            let (c, f) = autonomous::run(plant.as_mut(), &model, config);
            (vec![c], Figures::Autonomous(f))
        }
        ScenarioName::Repair => {
            let (c, f) = repair::run(plant.as_mut(), &model, config);
            (vec![c], Figures::Repair(f))
        }
        ScenarioName::Retrain => {
            let (cycles, f) = repair::retrain(plant.as_mut(), &model, &demo, config);
            (cycles, Figures::Retrain(f))
        }
        ScenarioName::FasterUser | ScenarioName::SlowerUser => {
            let ratio = if name == ScenarioName::FasterUser {
                1.5
            } else {
                0.6
            };
            let (c, f) = run_user(plant.as_mut(), &model, config, ratio);
            (vec![c], Figures::User(f))
        }
        ScenarioName::Teach => {
            let (cycles, f) = teach::run(plant.as_mut(), config);
            (cycles, Figures::Teach(f))
        }
        ScenarioName::Reorient => {
            let (cycles, f) = reorient::run(plant.as_mut(), &model, config);
            (cycles, Figures::Reorient(f))
        }
    };
    let arm = config.arm;
    let hand = config.hand;
    ScenarioOutput {
        demonstration: demo,
        cycles,
        summary: Summary {
            scenario: name,
            config: *config,
            arm: BTreeMap::from([
                ("rot_stiffness", arm.rot_stiffness),
                ("rot_damping", arm.rot_damping),
                ("null_damping", arm.null_damping),
                ("friction_fraction", arm.friction_fraction),
                ("force_noise_n", arm.force_noise),
                ("force_bias_x_n", arm.force_bias[0]),
                ("force_bias_y_n", arm.force_bias[1]),
                ("force_bias_z_n", arm.force_bias[2]),
                ("substeps", arm.substeps as f64),
                ("seed", arm.seed as f64),
            ]),
            hand: BTreeMap::from([
                ("stiffness", hand.stiffness),
                ("damping", hand.damping),
                ("max_force_n", hand.max_force),
                ("onset_s", hand.onset),
                ("release_s", hand.release),
            ]),
            figures,
        },
    }
}

/// The lowest k of a cycle, N/m.
pub(crate) fn k_min(c: &Cycle) -> f64 {
    c.rows.iter().map(|r| r.k).fold(f64::INFINITY, f64::min)
}

/// The largest tau of a cycle, s.
pub(crate) fn tau_max(c: &Cycle) -> f64 {
    c.rows.iter().map(|r| r.tau).fold(0.0, f64::max)
}
