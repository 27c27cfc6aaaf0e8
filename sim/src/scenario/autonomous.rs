//! Figs. 3-4: the demonstrated movement executed with nobody touching the arm.

use control::DmpModel;
use serde::Serialize;

use super::{Cycle, ScenarioConfig, run_cycle, tau_max};
use crate::plant::Plant;

/// What the autonomous cycle shows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AutonomousFigures {
    /// RMS of |p - p_d| over the cycle, mm.
    pub tracking_error_rms_mm: f64,
    /// The largest |p - p_d|, mm.
    pub tracking_error_max_mm: f64,
    /// When k first reached k_max, s (none if it never did).
    pub k_max_reached_s: Option<f64>,
    /// The smallest tau, s.
    pub tau_min_s: f64,
    /// The largest tau, s.
    pub tau_max_s: f64,
    /// The cycle's duration, s.
    pub duration_s: f64,
    /// The movement finished (rather than timing out).
    pub finished: bool,
    /// Distance of the last measured position from the goal, mm.
    pub goal_error_mm: f64,
}

/// Runs the DMP of `model` once, untouched, for up to three times its duration.
pub fn run(
    plant: &mut dyn Plant,
    model: &DmpModel,
    config: &ScenarioConfig,
) -> (Cycle, AutonomousFigures) {
    let c = run_cycle(
        plant,
        model.clone(),
        config.controller,
        config.dt,
        None,
        3.0 * config.tau_s,
    );
    let f = figures(&c, model, config);
    (c, f)
}

fn figures(c: &Cycle, model: &DmpModel, config: &ScenarioConfig) -> AutonomousFigures {
    let errors: Vec<f64> = c.rows.iter().map(|r| (r.p - r.pd).norm()).collect();
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt();
    let k_max = config.controller.stiffness.k_max;
    AutonomousFigures {
        tracking_error_rms_mm: rms * 1e3,
        tracking_error_max_mm: errors.iter().fold(0.0f64, |a, &b| a.max(b)) * 1e3,
        k_max_reached_s: c.rows.iter().find(|r| r.k >= k_max).map(|r| r.t),
        tau_min_s: c.rows.iter().map(|r| r.tau).fold(f64::INFINITY, f64::min),
        tau_max_s: tau_max(c),
        duration_s: c.duration(),
        finished: c.finished,
        goal_error_mm: c
            .rows
            .last()
            .map_or(f64::NAN, |last| (last.p - model.goal()).norm() * 1e3),
    }
}
