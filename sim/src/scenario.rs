//! The paper's experiments and the retraining cycle as reproducible scenarios.
//!
//! A scenario drives a [`Plant`] with the [`control::Controller`] at 1 kHz and, where the
//! scenario has one, a [`VirtualHuman`]; it returns every period as a [`TraceRow`] and the
//! headline figures as a [`Summary`]. No IO: the `phri sim` command writes the files.

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use control::{
    ControlInput, Controller, ControllerParams, Demonstration, DmpModel, TrainOptions, ValidParams,
    Vec3, train,
};
use serde::Serialize;

use crate::arm::ArmParams;
use crate::human::{HandParams, VirtualHuman};
use crate::plant::{Plant, PlantKind, home_position, make_plant};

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
        }
    }

    /// The row's values in the order of [`TRACE_COLUMNS`].
    pub fn values(&self) -> [f64; 26] {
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
}

impl ScenarioName {
    /// Every scenario.
    pub const ALL: [ScenarioName; 6] = [
        ScenarioName::Autonomous,
        ScenarioName::Repair,
        ScenarioName::FasterUser,
        ScenarioName::SlowerUser,
        ScenarioName::Teach,
        ScenarioName::Retrain,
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
        }
    }
}

impl fmt::Display for ScenarioName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ScenarioName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        ScenarioName::ALL
            .into_iter()
            .find(|n| n.as_str() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = ScenarioName::ALL.iter().map(|n| n.as_str()).collect();
                format!("unknown scenario `{s}` (one of {})", names.join(", "))
            })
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
    /// Named figures (units in the names: `_s`, `_mm`, `_n`, `_j`).
    pub figures: BTreeMap<&'static str, f64>,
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

fn min_jerk(s: f64) -> f64 {
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

fn bump(s: f64) -> f64 {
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

type HumanFn<'a> = dyn Fn(f64, &Vec3, &Vec3) -> Vec3 + 'a;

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
    // Parameters were validated by the caller (ScenarioConfig comes from validated parts).
    let mut controller = ValidParams::new(params)
        .and_then(|p| Controller::new(model, p))
        .expect("valid controller parameters");
    let mut rows = Vec::with_capacity((max_time / dt) as usize + 1);
    let mut finished = false;
    let steps = (max_time / dt).ceil() as usize;
    for i in 0..=steps {
        let t = i as f64 * dt;
        let (p, v) = plant.state();
        let f_h = human.map_or(Vec3::zeros(), |h| h(t, &p, &v));
        let s = plant.sense(&f_h);
        let out = controller.step(&ControlInput {
            p: s.p,
            v: s.v,
            f_ext: s.f_ext_hat,
            dt,
            model: Some(s.model),
        });
        plant.advance(&out.f_c, &f_h, dt);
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
        });
        if out.finished && f_h == Vec3::zeros() {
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
        let s = plant.sense(&f_h);
        plant.advance(&Vec3::zeros(), &f_h, dt);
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
        });
    }
    Cycle {
        rows,
        finished: true,
    }
}

/// An intention given as a position function of time; velocity by central difference.
fn intention(path: impl Fn(f64) -> Vec3) -> impl Fn(f64) -> (Vec3, Vec3) {
    move |t| {
        let h = 1e-4;
        (path(t), (path(t + h) - path(t - h)) / (2.0 * h))
    }
}

fn human_fn<'a>(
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

fn decimate(points: impl Iterator<Item = Vec3>, every: usize) -> Vec<Vec3> {
    points.step_by(every.max(1)).collect()
}

/// Runs `name` with `config`.
pub fn run(name: ScenarioName, config: &ScenarioConfig) -> ScenarioOutput {
    let tau_s = config.tau_s;
    let dt = config.dt;
    let demo = reference_demonstration(tau_s);
    // The reference demonstration is valid by construction, TrainOptions are the defaults.
    let model = train(&demo, &TrainOptions::default()).expect("default training options");
    let path = move |u: f64| reference_path(u, tau_s);
    let max_time = 3.0 * tau_s;
    let mut figures = BTreeMap::new();
    let mut plant = make_plant(config.plant, config.arm);

    let cycles = match name {
        ScenarioName::Autonomous => {
            let c = run_cycle(
                plant.as_mut(),
                model.clone(),
                config.controller,
                dt,
                None,
                max_time,
            );
            autonomous_figures(&c, &model, config, &mut figures);
            vec![c]
        }
        ScenarioName::Repair | ScenarioName::Retrain => {
            let c1 = run_repair(plant.as_mut(), &model, config, &path);
            repair_figures(&c1, &path, tau_s, &mut figures);
            // How far the phase moved in the hold's last second, as a share of free motion.
            let (x0, x1) = (figures["phase_at_3_5_s"], figures["phase_at_4_5_s"]);
            let free = x0 * (1.0 - (-model.params().a_x / tau_s).exp());
            figures.insert("hold_phase_percent", (x0 - x1) / free * 100.0);
            if name == ScenarioName::Repair {
                vec![c1]
            } else {
                let executed = c1.executed().expect("a cycle is a valid demonstration");
                let model2 = train(&executed, &TrainOptions::default()).expect("default options");
                figures.insert("new_tau_s", model2.tau_s());
                let mut plant2 = make_plant(config.plant, config.arm);
                let c2 = run_cycle(
                    plant2.as_mut(),
                    model2,
                    config.controller,
                    dt,
                    None,
                    3.0 * model.tau_s().max(c1.duration()),
                );
                let p1: Vec<Vec3> = decimate(c1.rows.iter().map(|r| r.p), 10);
                let p2: Vec<Vec3> = decimate(c2.rows.iter().map(|r| r.p), 10);
                let original: Vec<Vec3> = decimate(demo.positions().iter().copied(), 10);
                figures.insert(
                    "cycle2_rms_to_cycle1_path_mm",
                    path_distance_rms(&p2, &p1) * 1e3,
                );
                figures.insert(
                    "cycle2_rms_to_original_path_mm",
                    path_distance_rms(&p2, &original) * 1e3,
                );
                figures.insert("cycle2_duration_s", c2.duration());
                figures.insert("cycle2_finished", f64::from(u8::from(c2.finished)));
                vec![c1, c2]
            }
        }
        ScenarioName::FasterUser | ScenarioName::SlowerUser => {
            let ratio = if name == ScenarioName::FasterUser {
                1.5
            } else {
                0.6
            };
            let (c, user) = run_user(plant.as_mut(), &model, config, ratio);
            figures.insert("user_speed_ratio", ratio);
            figures.insert("tau_s_over_tau_mean", user.tau_s_over_tau);
            figures.insert("speed_ratio_mean", user.speed_ratio);
            figures.insert(
                "ratio_error_percent",
                (user.tau_s_over_tau / ratio - 1.0) * 100.0,
            );
            figures.insert(
                "speed_ratio_error_percent",
                (user.speed_ratio / ratio - 1.0) * 100.0,
            );
            figures.insert("grasp_s", user.grasp);
            figures.insert("release_s", user.release);
            figures.insert("duration_s", c.duration());
            figures.insert("finished", f64::from(u8::from(c.finished)));
            figures.insert(
                "k_min",
                c.rows.iter().map(|r| r.k).fold(f64::INFINITY, f64::min),
            );
            vec![c]
        }
        ScenarioName::Teach => {
            // The person demonstrates the reference path with a 5 cm sideways detour.
            let taught = move |u: f64| path(u) + Vec3::new(-0.05 * bump(u / tau_s), 0.0, 0.0);
            let duration = tau_s + 1.0;
            let h = VirtualHuman::new(
                config.hand,
                -1.0,
                duration,
                intention(move |t| taught(t.min(tau_s))),
            );
            let f = human_fn(&h);
            let session = run_teach(plant.as_mut(), dt, &f, duration);
            // Learn from the recorded session up to the end of the intended motion.
            let rows: Vec<&TraceRow> = session.rows.iter().filter(|r| r.t <= tau_s).collect();
            let recorded = Demonstration::new(
                rows.iter().map(|r| r.t).collect(),
                rows.iter().map(|r| [r.p.x, r.p.y, r.p.z]).collect(),
            )
            .expect("a teach session is a valid demonstration");
            let taught_model = train(&recorded, &TrainOptions::default()).expect("default options");
            let mut plant2 = make_plant(config.plant, config.arm);
            let c2 = run_cycle(
                plant2.as_mut(),
                taught_model,
                config.controller,
                dt,
                None,
                max_time,
            );
            let intended: Vec<Vec3> = (0..=1370)
                .map(|i| taught(i as f64 * tau_s / 1370.0))
                .collect();
            let executed: Vec<Vec3> = decimate(c2.rows.iter().map(|r| r.p), 10);
            let rec: Vec<Vec3> = decimate(recorded.positions().iter().copied(), 10);
            figures.insert("samples", recorded.len() as f64);
            figures.insert(
                "recorded_rms_to_intended_mm",
                path_distance_rms(&rec, &intended) * 1e3,
            );
            figures.insert(
                "replay_rms_to_recorded_mm",
                path_distance_rms(&executed, &rec) * 1e3,
            );
            figures.insert("replay_duration_s", c2.duration());
            figures.insert("replay_finished", f64::from(u8::from(c2.finished)));
            vec![session, c2]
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

/// How a cycle with a user moving along the learned path at a speed ratio went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UserFigures {
    /// When the user grasps, s.
    pub grasp: f64,
    /// When the user lets go, s.
    pub release: f64,
    /// Mean of `tau_s / tau` over the middle half of the guided window.
    pub tau_s_over_tau: f64,
    /// The DMP's speed against its demonstrated speed over the same window, from the phase:
    /// `tau_s ln(x(a) / x(b)) / (a_x (b - a))`. Equal to `tau_s / tau` for the laws that
    /// adapt tau; what phase stopping achieves instead.
    pub speed_ratio: f64,
}

/// A user who grasps at 2 s and moves along the learned path at `ratio` times the
/// demonstrated speed until 80 % of the way, then lets go (the `faster-user` and
/// `slower-user` scenarios, and the sweep).
pub fn run_user(
    plant: &mut dyn Plant,
    model: &DmpModel,
    config: &ScenarioConfig,
    ratio: f64,
) -> (Cycle, UserFigures) {
    let tau_s = config.tau_s;
    let path = move |u: f64| reference_path(u, tau_s);
    let grasp = 2.0;
    let end_u = 0.8 * tau_s;
    let release = grasp + (end_u - grasp) / ratio;
    let h = VirtualHuman::new(
        config.hand,
        grasp,
        release,
        intention(move |t| {
            path(if t < grasp {
                t
            } else {
                grasp + ratio * (t - grasp)
            })
        }),
    );
    let f = human_fn(&h);
    let max_time = 3.0 * tau_s.max(end_u / ratio + grasp);
    let c = run_cycle(
        plant,
        model.clone(),
        config.controller,
        config.dt,
        Some(&f),
        max_time,
    );
    // The middle half of the guided window.
    let (a, b) = (
        grasp + 0.25 * (release - grasp),
        grasp + 0.75 * (release - grasp),
    );
    let window: Vec<&TraceRow> = c.rows.iter().filter(|r| r.t >= a && r.t <= b).collect();
    let tau_s_over_tau =
        window.iter().map(|r| tau_s / r.tau).sum::<f64>() / window.len().max(1) as f64;
    let speed_ratio = match (window.first(), window.last()) {
        (Some(first), Some(last)) if last.t > first.t && first.x > 0.0 && last.x > 0.0 => {
            tau_s * (first.x / last.x).ln() / (model.params().a_x * (last.t - first.t))
        }
        _ => f64::NAN,
    };
    (
        c,
        UserFigures {
            grasp,
            release,
            tau_s_over_tau,
            speed_ratio,
        },
    )
}

fn run_repair(
    plant: &mut dyn Plant,
    model: &DmpModel,
    config: &ScenarioConfig,
    path: &(impl Fn(f64) -> Vec3 + Copy + 'static),
) -> Cycle {
    let path = *path;
    let (t_c, hold_end, guide) = (3.0, 4.5, 5.0);
    let release = hold_end + guide + 0.5;
    let modified = move |t: f64| {
        if t < hold_end {
            path(t_c)
        } else {
            let u = t_c + (t - hold_end);
            path(u) + Vec3::new(0.0, -0.04, 0.06) * bump((u - t_c) / guide)
        }
    };
    let h = VirtualHuman::new(config.hand, t_c, release, intention(modified));
    let f = human_fn(&h);
    run_cycle(
        plant,
        model.clone(),
        config.controller,
        config.dt,
        Some(&f),
        3.0 * config.tau_s,
    )
}

fn autonomous_figures(
    c: &Cycle,
    model: &DmpModel,
    config: &ScenarioConfig,
    figures: &mut BTreeMap<&'static str, f64>,
) {
    let errors: Vec<f64> = c.rows.iter().map(|r| (r.p - r.pd).norm()).collect();
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    figures.insert("tracking_error_rms_mm", rms * 1e3);
    figures.insert(
        "tracking_error_max_mm",
        errors.iter().fold(0.0f64, |a, &b| a.max(b)) * 1e3,
    );
    let k_max = config.controller.stiffness.k_max;
    if let Some(r) = c.rows.iter().find(|r| r.k >= k_max) {
        figures.insert("k_max_reached_s", r.t);
    }
    figures.insert(
        "tau_min_s",
        c.rows.iter().map(|r| r.tau).fold(f64::INFINITY, f64::min),
    );
    figures.insert(
        "tau_max_s",
        c.rows.iter().map(|r| r.tau).fold(0.0, f64::max),
    );
    figures.insert("duration_s", c.duration());
    figures.insert("finished", f64::from(u8::from(c.finished)));
    if let Some(last) = c.rows.last() {
        figures.insert("goal_error_mm", (last.p - model.goal()).norm() * 1e3);
    }
}

fn repair_figures(
    c: &Cycle,
    path: &impl Fn(f64) -> Vec3,
    tau_s: f64,
    figures: &mut BTreeMap<&'static str, f64>,
) {
    let during = |a: f64, b: f64| c.rows.iter().filter(move |r| r.t >= a && r.t <= b);
    figures.insert("duration_s", c.duration());
    figures.insert("finished", f64::from(u8::from(c.finished)));
    figures.insert(
        "tau_max_s",
        c.rows.iter().map(|r| r.tau).fold(0.0, f64::max),
    );
    let x_at = |t: f64| c.rows.iter().find(|r| r.t >= t).map_or(f64::NAN, |r| r.x);
    figures.insert("phase_at_3_5_s", x_at(3.5));
    figures.insert("phase_at_4_5_s", x_at(4.5));
    figures.insert(
        "k_min",
        c.rows.iter().map(|r| r.k).fold(f64::INFINITY, f64::min),
    );
    figures.insert(
        "k_at_release",
        x_or_nan(c.rows.iter().find(|r| r.t >= 10.0).map(|r| r.k)),
    );
    figures.insert("k_final", x_or_nan(c.rows.last().map(|r| r.k)));
    figures.insert(
        "k_at_5_s",
        x_or_nan(c.rows.iter().find(|r| r.t >= 5.0).map(|r| r.k)),
    );
    figures.insert(
        "k_below_half_s",
        x_or_nan(
            c.rows
                .iter()
                .find(|r| r.t >= 3.0 && r.k < 1000.0)
                .map(|r| r.t),
        ),
    );
    figures.insert("k_mean_guiding", {
        let v: Vec<f64> = during(5.0, 9.5).map(|r| r.k).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    });
    figures.insert(
        "tank_min_j",
        c.rows.iter().map(|r| r.tank).fold(f64::INFINITY, f64::min),
    );
    figures.insert(
        "tank_max_j",
        c.rows.iter().map(|r| r.tank).fold(0.0, f64::max),
    );
    figures.insert(
        "force_peak_n",
        c.rows.iter().map(|r| r.fh.norm()).fold(0.0, f64::max),
    );
    figures.insert(
        "error_peak_mm",
        c.rows
            .iter()
            .map(|r| (r.p - r.pd).norm())
            .fold(0.0, f64::max)
            * 1e3,
    );
    let original: Vec<Vec3> = (0..=1370)
        .map(|i| path(i as f64 * tau_s / 1370.0))
        .collect();
    let executed: Vec<Vec3> = decimate(c.rows.iter().map(|r| r.p), 50);
    let peak = executed
        .iter()
        .map(|p| path_distance_rms(std::slice::from_ref(p), &original))
        .fold(0.0, f64::max);
    figures.insert("detour_peak_mm", peak * 1e3);
}

fn x_or_nan(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}
