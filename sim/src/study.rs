//! Studies over the scenarios: the reproduction report (every timing law at several
//! residual-friction levels, the figures docs/reproduction.md tabulates) and the parameter
//! sweep of `phri sim sweep`. Each case is one pure function of its parameters; running
//! cases in parallel and writing files is the command line's business.

use control::{
    Demonstration, Dmp, DmpModel, TimingLaw, TrainOptions, Vec3, quat_exp, train,
    train_and_evaluate,
};
use nalgebra::UnitQuaternion;

use crate::plant::make_plant;
use crate::rng::Rng;
use crate::scenario::{
    self, AutonomousFigures, Cycle, Figures, ReorientFigures, RetrainFigures, ScenarioConfig,
    ScenarioName, TeachFigures, UserFigures, autonomous, bump, min_jerk, path_distance_rms,
    reference_demonstration, reference_path, repair, run_cycle, run_user, teach,
};

/// A scenario configuration with the given law, residual friction and `n_y`.
pub fn configured(law: TimingLaw, friction: f64, n_y: f64) -> ScenarioConfig {
    let mut c = ScenarioConfig::default();
    c.controller.timing.law = law;
    c.controller.timing.n_y = n_y;
    c.arm.friction_fraction = friction;
    c
}

fn learned(config: &ScenarioConfig) -> (DmpModel, Vec<Vec3>) {
    let demo = reference_demonstration(config.tau_s);
    // The reference demonstration is valid by construction, the options are the defaults.
    let model = train(&demo, &TrainOptions::default()).expect("default training options");
    let path = demo.positions().iter().step_by(10).copied().collect();
    (model, path)
}

fn autonomous(model: &DmpModel, config: &ScenarioConfig) -> Cycle {
    let mut plant = make_plant(config.plant, config.arm);
    run_cycle(
        plant.as_mut(),
        model.clone(),
        config.controller,
        config.dt,
        None,
        3.0 * model.tau_s(),
    )
}

/// The figures of one timing law at one residual-friction level (docs/reproduction.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawFigures {
    /// The timing law.
    pub law: TimingLaw,
    /// Residual joint friction, fraction of the identified values.
    pub friction: f64,
    /// Autonomous: the largest `|tau / tau_s - 1|` over the cycle, %.
    pub autonomous_tau_percent: f64,
    /// Autonomous: the cycle's duration, s.
    pub autonomous_duration_s: f64,
    /// Autonomous: whether it finished within 3 tau_s.
    pub autonomous_finished: bool,
    /// Faster user (1.5x): the DMP's speed ratio while guided (phase-based).
    pub faster_speed_ratio: f64,
    /// Slower user (0.6x): the DMP's speed ratio while guided.
    pub slower_speed_ratio: f64,
    /// Repair: how far the phase moved in the hold's last second, % of free motion.
    pub hold_phase_percent: f64,
    /// Repair: the lowest k, N/m.
    pub k_min: f64,
    /// Repair: k at the end, N/m.
    pub k_final: f64,
    /// Repair: the tank's lowest and highest energy, J.
    pub tank_j: (f64, f64),
    /// Repair: the modified run's duration, s.
    pub repair_duration_s: f64,
    /// The untouched autonomous run retrained: the new model's tau_s, s.
    pub retrained_tau_s: f64,
    /// The retrained model's run: RMS distance from the demonstrated path, mm.
    pub retrained_rms_mm: f64,
    /// Five untouched cycles, each retrained from the last: last duration / first - 1, %.
    pub five_cycle_drift_percent: f64,
}

/// Every figure of `law` at `friction` (TABLE I otherwise): autonomous, both users, the
/// repair, and five untouched cycles each retrained from the last.
pub fn law_figures(law: TimingLaw, friction: f64) -> LawFigures {
    let config = configured(
        law,
        friction,
        ScenarioConfig::default().controller.timing.n_y,
    );
    let (model, demonstrated) = learned(&config);
    let tau_s = model.tau_s();

    let mut cycles = vec![autonomous(&model, &config)];
    let mut retrained_tau_s = f64::NAN;
    for n in 1..5 {
        let Some(executed) = cycles[n - 1].executed() else {
            break;
        };
        let Ok(next) = train(&executed, &TrainOptions::default()) else {
            break;
        };
        if n == 1 {
            retrained_tau_s = next.tau_s();
        }
        cycles.push(autonomous(&next, &config));
    }
    let first = &cycles[0];
    let retrained_rms_mm = cycles.get(1).map_or(f64::NAN, |c| {
        let p: Vec<Vec3> = c.rows.iter().step_by(10).map(|r| r.p).collect();
        path_distance_rms(&p, &demonstrated) * 1e3
    });
    let durations: Vec<f64> = cycles.iter().map(Cycle::duration).collect();

    let user = |ratio: f64| {
        let mut plant = make_plant(config.plant, config.arm);
        run_user(plant.as_mut(), &model, &config, ratio)
            .1
            .speed_ratio_mean
    };
    let repair = {
        let mut plant = make_plant(config.plant, config.arm);
        repair::run(plant.as_mut(), &model, &config).1
    };

    LawFigures {
        law,
        friction,
        autonomous_tau_percent: first
            .rows
            .iter()
            .map(|r| (r.tau / tau_s - 1.0).abs() * 100.0)
            .fold(0.0, f64::max),
        autonomous_duration_s: first.duration(),
        autonomous_finished: first.finished,
        faster_speed_ratio: user(1.5),
        slower_speed_ratio: user(0.6),
        hold_phase_percent: repair.hold_phase_percent,
        k_min: repair.k_min,
        k_final: repair.k_final,
        tank_j: (repair.tank_min_j, repair.tank_max_j),
        repair_duration_s: repair.duration_s,
        retrained_tau_s,
        retrained_rms_mm,
        five_cycle_drift_percent: (durations[durations.len() - 1] / durations[0] - 1.0) * 100.0,
    }
}

/// The orientation DMP learned from a hidden pose profile through noisy samples, and
/// replayed against the profile itself (issue 17; docs/reproduction.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationFigures {
    /// Position noise of the samples, standard deviation per axis, mm.
    pub noise_mm: f64,
    /// Orientation noise of the samples, standard deviation per axis, degrees.
    pub noise_deg: f64,
    /// The replay's RMS angle from the hidden profile, degrees.
    pub replay_deg: f64,
    /// The replay's RMS angle from the noisy samples (what training reports), degrees.
    pub samples_deg: f64,
    /// The replay's RMS distance from the hidden path, mm.
    pub position_mm: f64,
}

/// The hidden orientation of [`orientation_figures`] at demonstration time `u` of `tau_s`:
/// from a tilted start, 60 degrees about a fixed tilted axis by the path's minimum-jerk
/// profile, and an excursion of 20 degrees about a second axis that returns.
pub fn reference_orientation(u: f64, tau_s: f64) -> UnitQuaternion<f64> {
    let s = (u / tau_s).clamp(0.0, 1.0);
    let start = UnitQuaternion::from_euler_angles(3.0, 0.2, -0.4);
    let turn = Vec3::new(0.2, -0.5, 0.8).normalize() * (60f64.to_radians() * min_jerk(s));
    let detour = Vec3::new(1.0, 0.3, 0.0).normalize() * (20f64.to_radians() * bump(s));
    quat_exp(&detour) * quat_exp(&turn) * start
}

/// The reference path with [`reference_orientation`], 13.7 s at 1 kHz, sampled with white
/// noise of `noise_mm` (per axis) on position and a random rotation of `noise_deg` (per
/// axis) on orientation; trained with the defaults and replayed at 1 kHz.
pub fn orientation_figures(noise_mm: f64, noise_deg: f64) -> OrientationFigures {
    let tau_s = ScenarioConfig::default().tau_s;
    let n = (tau_s * 1000.0).round() as usize;
    let mut rng = Rng::new(17);
    let (mut t, mut p, mut q) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..=n {
        let u = i as f64 * tau_s / n as f64;
        let mut noise = || Vec3::new(rng.normal(), rng.normal(), rng.normal());
        let y = reference_path(u, tau_s) + noise() * (noise_mm * 1e-3);
        let r = quat_exp(&(noise() * noise_deg.to_radians())) * reference_orientation(u, tau_s);
        t.push(u);
        p.push([y.x, y.y, y.z]);
        q.push([r.w, r.i, r.j, r.k]);
    }
    let demo = Demonstration::with_orientation(t, p, q).expect("the samples are valid");
    let model = train_and_evaluate(&demo, &TrainOptions::default()).expect("default options");
    let mut dmp = Dmp::new(model.clone());
    let (mut angle, mut distance) = (0.0, 0.0);
    for i in 0..=n {
        if i > 0 {
            dmp.advance(tau_s, 1.0, 1e-3);
        }
        let u = i as f64 * 1e-3;
        let r = dmp.orientation().expect("trained with orientation");
        angle += r.angle_to(&reference_orientation(u, tau_s)).powi(2);
        distance += (dmp.position() - reference_path(u, tau_s)).norm_squared();
    }
    let samples = (n + 1) as f64;
    OrientationFigures {
        noise_mm,
        noise_deg,
        replay_deg: (angle / samples).sqrt().to_degrees(),
        samples_deg: model.training().rms_orientation_error.to_degrees(),
        position_mm: (distance / samples).sqrt() * 1e3,
    }
}

/// The `reorient` scenario (issue 17) with the robust law and `friction` residual joint
/// friction on the LWR4+ (docs/reproduction.md).
pub fn reorient_figures(friction: f64) -> ReorientFigures {
    let n_y = ScenarioConfig::default().controller.timing.n_y;
    let config = configured(TimingLaw::Robust, friction, n_y);
    match scenario::run(ScenarioName::Reorient, &config)
        .summary
        .figures
    {
        Figures::Reorient(f) => f,
        _ => unreachable!("the reorient scenario gives its own figures"),
    }
}

/// The repair with the default sensing against a perfect force sensor (no noise, no bias)
/// with no dead band: how much the force conditioning reshapes Fig. 6.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensingFigures {
    /// Perfect sensor and `force_filter.dead_band = 0`.
    pub perfect: bool,
    /// First time after the grasp (3 s) that k is below half of k_max, s.
    pub k_below_half_s: f64,
    /// k at 5 s, N/m.
    pub k_at_5_s: f64,
    /// The lowest k, N/m.
    pub k_min: f64,
    /// The run's duration, s.
    pub duration_s: f64,
}

/// The repair (default law, no residual friction) with the default or a perfect sensor.
pub fn sensing_figures(perfect: bool) -> SensingFigures {
    let mut config = configured(TimingLaw::default(), 0.0, 1e5);
    if perfect {
        config.arm.force_noise = 0.0;
        config.arm.force_bias = [0.0; 3];
        config.controller.force_filter.dead_band = 0.0;
    }
    let (model, _) = learned(&config);
    let mut plant = make_plant(config.plant, config.arm);
    let (_, repair) = repair::run(plant.as_mut(), &model, &config);
    SensingFigures {
        perfect,
        k_below_half_s: repair.k_below_half_s,
        k_at_5_s: repair.k_at_5_s,
        k_min: repair.k_min,
        duration_s: repair.duration_s,
    }
}

/// The paper's figures, with its law taken literally (`synchronized`), at one residual
/// friction level: the scenarios' own summaries, as `summary.json` has them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperFigures {
    /// Residual joint friction, fraction of the identified values.
    pub friction: f64,
    /// `autonomous` (Figs. 3-4).
    pub autonomous: AutonomousFigures,
    /// `retrain`: the repair (Figs. 5-9), then cycle 2 from the DMP learned from it.
    pub retrain: RetrainFigures,
    /// `faster-user` (1.5x) and `slower-user` (0.6x).
    pub users: (UserFigures, UserFigures),
    /// `teach`: a kinesthetic demonstration recorded and replayed.
    pub teach: TeachFigures,
}

/// The scenarios of the paper's figures with `--law synchronized --friction friction`, each on
/// a fresh plant, as `phri sim --scenario` runs them.
pub fn paper_figures(friction: f64) -> PaperFigures {
    let config = configured(
        TimingLaw::Synchronized,
        friction,
        ScenarioConfig::default().controller.timing.n_y,
    );
    let demo = reference_demonstration(config.tau_s);
    let (model, _) = learned(&config);
    let plant = || make_plant(config.plant, config.arm);
    let user = |ratio| run_user(plant().as_mut(), &model, &config, ratio).1;
    PaperFigures {
        friction,
        autonomous: autonomous::run(plant().as_mut(), &model, &config).1,
        retrain: repair::retrain(plant().as_mut(), &model, &demo, &config).1,
        users: (user(1.5), user(0.6)),
        teach: teach::run(plant().as_mut(), &config).1,
    }
}

/// One point of the sweep's grid. `user_ratio = None` is the autonomous cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepPoint {
    /// The timing law.
    pub law: TimingLaw,
    /// Residual joint friction, fraction of the identified values.
    pub friction: f64,
    /// `n_y` of eq. (6), s/m^2.
    pub n_y: f64,
    /// The user's speed ratio, or none for the autonomous cycle.
    pub user_ratio: Option<f64>,
}

/// The figures of merit of one sweep point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepResult {
    /// The point.
    pub point: SweepPoint,
    /// The cycle's duration, s.
    pub duration_s: f64,
    /// Whether it finished within its time limit.
    pub finished: bool,
    /// Autonomous: the duration's error against tau_s, %.
    pub duration_error_percent: f64,
    /// With a user: the DMP's speed ratio while guided.
    pub speed_ratio: f64,
    /// With a user: its error against the user's ratio, %.
    pub sync_error_percent: f64,
    /// With a user: the ratio's standard deviation over the periods, % of the user's ratio.
    pub speed_ratio_std_percent: f64,
    /// With a user: the share of periods with the phase stopped, %.
    pub stopped_percent: f64,
    /// With a user: the person's mean force, N.
    pub force_mean_n: f64,
    /// Simulated time, s (for the throughput figure).
    pub simulated_s: f64,
}

/// The model every sweep point runs: the reference demonstration, learned. No swept
/// parameter changes it, so a sweep learns it once ([`sweep_point_with`]).
pub fn sweep_model() -> DmpModel {
    learned(&ScenarioConfig::default()).0
}

/// Runs one sweep point, learning its model first (see [`sweep_point_with`]).
pub fn sweep_point(point: SweepPoint) -> SweepResult {
    sweep_point_with(&sweep_model(), point)
}

/// Runs one sweep point with `model`, the one [`sweep_model`] returns.
pub fn sweep_point_with(model: &DmpModel, point: SweepPoint) -> SweepResult {
    let config = configured(point.law, point.friction, point.n_y);
    match point.user_ratio {
        None => {
            let c = autonomous(model, &config);
            SweepResult {
                point,
                duration_s: c.duration(),
                finished: c.finished,
                duration_error_percent: (c.duration() / model.tau_s() - 1.0) * 100.0,
                speed_ratio: f64::NAN,
                sync_error_percent: f64::NAN,
                speed_ratio_std_percent: f64::NAN,
                stopped_percent: f64::NAN,
                force_mean_n: f64::NAN,
                simulated_s: c.duration(),
            }
        }
        Some(ratio) => {
            let mut plant = make_plant(config.plant, config.arm);
            let (c, user) = run_user(plant.as_mut(), model, &config, ratio);
            SweepResult {
                point,
                duration_s: c.duration(),
                finished: c.finished,
                duration_error_percent: f64::NAN,
                speed_ratio: user.speed_ratio_mean,
                sync_error_percent: user.speed_ratio_error_percent,
                speed_ratio_std_percent: user.speed_ratio_std_percent,
                stopped_percent: user.stopped_percent,
                force_mean_n: user.force_n.0,
                simulated_s: c.duration(),
            }
        }
    }
}

/// The grid: every law x friction x n_y, each with the autonomous cycle and one run per
/// user ratio.
pub fn sweep_grid(
    laws: &[TimingLaw],
    frictions: &[f64],
    n_ys: &[f64],
    ratios: &[f64],
) -> Vec<SweepPoint> {
    let mut points = Vec::new();
    for &law in laws {
        for &friction in frictions {
            for &n_y in n_ys {
                for user_ratio in std::iter::once(None).chain(ratios.iter().map(|&r| Some(r))) {
                    points.push(SweepPoint {
                        law,
                        friction,
                        n_y,
                        user_ratio,
                    });
                }
            }
        }
    }
    points
}

/// A timing law and the impedance layer's disturbance observer (Hz, 0 for none): one
/// candidate of the synchronization study (issue 31, docs/reproduction.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The timing law.
    pub law: TimingLaw,
    /// `impedance.observer_hz`.
    pub observer_hz: f64,
}

impl Candidate {
    /// Its name in the tables: the law's, with ` + observer f Hz` when there is one.
    pub fn name(&self) -> String {
        if self.observer_hz > 0.0 {
            format!("{} + observer {} Hz", self.law.as_str(), self.observer_hz)
        } else {
            self.law.as_str().to_string()
        }
    }
}

/// The user ratios of the synchronization study: slower and faster users, 0.4 to 3 times
/// the demonstrated speed.
pub const STUDY_RATIOS: [f64; 7] = [0.4, 0.6, 0.8, 1.25, 1.5, 2.0, 3.0];

/// How smoothly a candidate follows users at every [`STUDY_RATIOS`] and how long its
/// untouched cycle lasts, at one residual friction and `n_y` (docs/reproduction.md).
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothnessFigures {
    /// The candidate.
    pub candidate: Candidate,
    /// Residual joint friction, fraction of the identified values.
    pub friction: f64,
    /// The untouched cycle's duration against tau_s, %.
    pub free_duration_error_percent: f64,
    /// Each user's figures, in [`STUDY_RATIOS`] order.
    pub users: Vec<UserFigures>,
}

impl SmoothnessFigures {
    /// The largest `|mean speed ratio / user ratio - 1|` over the users, %.
    pub fn worst_mean_error_percent(&self) -> f64 {
        self.users
            .iter()
            .map(|u| u.speed_ratio_error_percent.abs())
            .fold(0.0, f64::max)
    }

    /// The largest standard deviation of the ratio over the users, % of the user's ratio.
    pub fn worst_std_percent(&self) -> f64 {
        self.users
            .iter()
            .map(|u| u.speed_ratio_std_percent)
            .fold(0.0, f64::max)
    }

    /// The lowest period's ratio against the user's, over the users.
    pub fn lowest_ratio(&self) -> f64 {
        self.users
            .iter()
            .map(|u| u.speed_ratio_min)
            .fold(f64::INFINITY, f64::min)
    }

    /// The largest share of periods with the phase stopped, %.
    pub fn most_stopped_percent(&self) -> f64 {
        self.users
            .iter()
            .map(|u| u.stopped_percent)
            .fold(0.0, f64::max)
    }
}

/// The synchronization study's figures of `candidate` at `friction` and `n_y` (TABLE I
/// otherwise), each case on a fresh plant.
pub fn smoothness_figures(candidate: Candidate, friction: f64, n_y: f64) -> SmoothnessFigures {
    let mut config = configured(candidate.law, friction, n_y);
    config.controller.impedance.observer_hz = candidate.observer_hz;
    let (model, _) = learned(&config);
    let free = autonomous(&model, &config);
    let users = STUDY_RATIOS
        .iter()
        .map(|&ratio| {
            let mut plant = make_plant(config.plant, config.arm);
            run_user(plant.as_mut(), &model, &config, ratio).1
        })
        .collect();
    SmoothnessFigures {
        candidate,
        friction,
        free_duration_error_percent: (free.duration() / model.tau_s() - 1.0) * 100.0,
        users,
    }
}
