//! Figs. 5-9: the user grasps at 3 s, holds the arm still until 4.5 s, guides a modified
//! segment for 5 s and lets go; and `retrain`: the DMP learned from that cycle, run again.

use control::{Demonstration, DmpModel, TrainOptions, Vec3, train};
use serde::Serialize;

use super::{
    Cycle, ScenarioConfig, bump, decimate, human_fn, intention, k_min, path_distance_rms,
    reference_path, run_cycle, tau_max,
};
use crate::human::VirtualHuman;
use crate::plant::{Plant, make_plant};

/// What the repair shows (Figs. 5-9).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RepairFigures {
    /// The cycle's duration, s.
    pub duration_s: f64,
    /// The movement finished.
    pub finished: bool,
    /// The largest tau, s.
    pub tau_max_s: f64,
    /// The phase at 3.5 s (in the hold).
    pub phase_at_3_5_s: f64,
    /// The phase at 4.5 s (the hold's end).
    pub phase_at_4_5_s: f64,
    /// How far the phase moved in the hold's last second, as a share of its free motion, %.
    pub hold_phase_percent: f64,
    /// The lowest k, N/m.
    pub k_min: f64,
    /// k at the release (10 s), N/m.
    pub k_at_release: f64,
    /// k at the end, N/m.
    pub k_final: f64,
    /// k at 5 s, N/m.
    pub k_at_5_s: f64,
    /// First time after the grasp that k is below half of its maximum (1000 N/m), s.
    pub k_below_half_s: f64,
    /// Mean k while guiding (5-9.5 s), N/m.
    pub k_mean_guiding: f64,
    /// The tank's lowest energy, J.
    pub tank_min_j: f64,
    /// The tank's highest energy, J.
    pub tank_max_j: f64,
    /// The largest human force, N.
    pub force_peak_n: f64,
    /// The largest |p - p_d|, mm.
    pub error_peak_mm: f64,
    /// The executed path's largest distance from the demonstrated one, mm.
    pub detour_peak_mm: f64,
}

/// The repair, then a DMP learned from it and run untouched (`retrain`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RetrainFigures {
    /// The first cycle, the repair.
    #[serde(flatten)]
    pub repair: RepairFigures,
    /// The new DMP's duration: the repaired cycle's, s.
    pub new_tau_s: f64,
    /// RMS distance of cycle 2's path from cycle 1's, mm.
    pub cycle2_rms_to_cycle1_path_mm: f64,
    /// RMS distance of cycle 2's path from the original demonstration, mm.
    pub cycle2_rms_to_original_path_mm: f64,
    /// Cycle 2's duration, s.
    pub cycle2_duration_s: f64,
    /// Cycle 2 finished.
    pub cycle2_finished: bool,
}

/// The repair cycle of `model`.
pub fn run(
    plant: &mut dyn Plant,
    model: &DmpModel,
    config: &ScenarioConfig,
) -> (Cycle, RepairFigures) {
    let tau_s = config.tau_s;
    let path = move |u: f64| reference_path(u, tau_s);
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
    let c = run_cycle(
        plant,
        model.clone(),
        config.controller,
        config.dt,
        Some(&f),
        3.0 * tau_s,
    );
    let figures = figures(&c, model, &path, tau_s);
    (c, figures)
}

/// The repair, a DMP learned from its executed path, and that DMP's cycle on a fresh arm.
pub fn retrain(
    plant: &mut dyn Plant,
    model: &DmpModel,
    demo: &Demonstration,
    config: &ScenarioConfig,
) -> (Vec<Cycle>, RetrainFigures) {
    let (c1, repair) = run(plant, model, config);
    let executed = c1.executed().expect("a cycle is a valid demonstration");
    let model2 = train(&executed, &TrainOptions::default()).expect("default options");
    let new_tau_s = model2.tau_s();
    let mut plant2 = make_plant(config.plant, config.arm);
    let c2 = run_cycle(
        plant2.as_mut(),
        model2,
        config.controller,
        config.dt,
        None,
        3.0 * model.tau_s().max(c1.duration()),
    );
    let p1: Vec<Vec3> = decimate(c1.rows.iter().map(|r| r.p), 10);
    let p2: Vec<Vec3> = decimate(c2.rows.iter().map(|r| r.p), 10);
    let original: Vec<Vec3> = decimate(demo.positions().iter().copied(), 10);
    let figures = RetrainFigures {
        repair,
        new_tau_s,
        cycle2_rms_to_cycle1_path_mm: path_distance_rms(&p2, &p1) * 1e3,
        cycle2_rms_to_original_path_mm: path_distance_rms(&p2, &original) * 1e3,
        cycle2_duration_s: c2.duration(),
        cycle2_finished: c2.finished,
    };
    (vec![c1, c2], figures)
}

fn figures(c: &Cycle, model: &DmpModel, path: &impl Fn(f64) -> Vec3, tau_s: f64) -> RepairFigures {
    let during = |a: f64, b: f64| c.rows.iter().filter(move |r| r.t >= a && r.t <= b);
    let x_at = |t: f64| c.rows.iter().find(|r| r.t >= t).map_or(f64::NAN, |r| r.x);
    let k_at = |t: f64| c.rows.iter().find(|r| r.t >= t).map_or(f64::NAN, |r| r.k);
    let (x0, x1) = (x_at(3.5), x_at(4.5));
    // How far the phase moved in the hold's last second, as a share of free motion.
    let free = x0 * (1.0 - (-model.params().a_x / tau_s).exp());
    let original: Vec<Vec3> = (0..=1370)
        .map(|i| path(i as f64 * tau_s / 1370.0))
        .collect();
    let executed: Vec<Vec3> = decimate(c.rows.iter().map(|r| r.p), 50);
    let detour = executed
        .iter()
        .map(|p| path_distance_rms(std::slice::from_ref(p), &original))
        .fold(0.0, f64::max);
    RepairFigures {
        duration_s: c.duration(),
        finished: c.finished,
        tau_max_s: tau_max(c),
        phase_at_3_5_s: x0,
        phase_at_4_5_s: x1,
        hold_phase_percent: (x0 - x1) / free * 100.0,
        k_min: k_min(c),
        k_at_release: k_at(10.0),
        k_final: c.rows.last().map_or(f64::NAN, |r| r.k),
        k_at_5_s: k_at(5.0),
        k_below_half_s: c
            .rows
            .iter()
            .find(|r| r.t >= 3.0 && r.k < 1000.0)
            .map_or(f64::NAN, |r| r.t),
        k_mean_guiding: {
            let v: Vec<f64> = during(5.0, 9.5).map(|r| r.k).collect();
            v.iter().sum::<f64>() / v.len().max(1) as f64
        },
        tank_min_j: c.rows.iter().map(|r| r.tank).fold(f64::INFINITY, f64::min),
        tank_max_j: c.rows.iter().map(|r| r.tank).fold(0.0, f64::max),
        force_peak_n: c.rows.iter().map(|r| r.fh.norm()).fold(0.0, f64::max),
        error_peak_mm: c
            .rows
            .iter()
            .map(|r| (r.p - r.pd).norm())
            .fold(0.0, f64::max)
            * 1e3,
        detour_peak_mm: detour * 1e3,
    }
}
