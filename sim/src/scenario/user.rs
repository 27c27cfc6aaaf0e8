//! A user who moves along the learned path faster or slower than the DMP (`faster-user`,
//! `slower-user`, and the sweep's guided points).

use control::{DmpModel, Vec3};
use serde::Serialize;

use super::{
    Cycle, ScenarioConfig, TraceRow, human_fn, intention, k_min, reference_path, run_cycle,
};
use crate::human::VirtualHuman;
use crate::plant::Plant;

/// How a cycle with a user moving along the learned path at a speed ratio went.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct UserFigures {
    /// The user's speed against the demonstrated speed.
    pub user_speed_ratio: f64,
    /// When the user grasps, s.
    pub grasp_s: f64,
    /// When the user lets go, s.
    pub release_s: f64,
    /// Mean of `tau_s / tau` over the middle half of the guided window.
    pub tau_s_over_tau_mean: f64,
    /// The DMP's speed against its demonstrated speed over the same window, from the phase:
    /// `tau_s ln(x(a) / x(b)) / (a_x (b - a))`. Equal to `tau_s / tau` for the laws that
    /// adapt tau; what phase stopping achieves instead.
    pub speed_ratio_mean: f64,
    /// How far `tau_s / tau` is from the user's ratio, %.
    pub ratio_error_percent: f64,
    /// How far the DMP's speed is from the user's, %.
    pub speed_ratio_error_percent: f64,
    /// The cycle's duration, s.
    pub duration_s: f64,
    /// The movement finished.
    pub finished: bool,
    /// The lowest k, N/m.
    pub k_min: f64,
}

/// A user who grasps at 2 s and moves along the learned path at `ratio` times the
/// demonstrated speed until 80 % of the way, then lets go.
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
        intention(move |t| -> Vec3 {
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
    let figures = UserFigures {
        user_speed_ratio: ratio,
        grasp_s: grasp,
        release_s: release,
        tau_s_over_tau_mean: tau_s_over_tau,
        speed_ratio_mean: speed_ratio,
        ratio_error_percent: (tau_s_over_tau / ratio - 1.0) * 100.0,
        speed_ratio_error_percent: (speed_ratio / ratio - 1.0) * 100.0,
        duration_s: c.duration(),
        finished: c.finished,
        k_min: k_min(&c),
    };
    (c, figures)
}
