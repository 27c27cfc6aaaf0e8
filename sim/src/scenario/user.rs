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
    /// The smoothness of the synchronization over the same window, from the phase of each
    /// period: the ratio's standard deviation, % of the user's ratio.
    pub speed_ratio_std_percent: f64,
    /// The lowest ratio of a period against the user's (1: never slower than the user).
    pub speed_ratio_min: f64,
    /// Share of the window's periods with the phase stopped (ratio under 0.05), %.
    pub stopped_percent: f64,
    /// Share of the window's periods at full speed (ratio over 0.95) with a slower user, %
    /// (0 for a user at or above the demonstrated speed).
    pub full_speed_percent: f64,
    /// The person's force `|F_h|` over the window, mean and standard deviation, N.
    pub force_n: (f64, f64),
}

/// The DMP's speed against its demonstrated speed in each period of `rows`, from the phase
/// alone: `tau_s ln(x_i / x_(i+1)) / (a_x (t_(i+1) - t_i))`, which is `tau_s / tau` of the
/// period for every law (the canonical system (4) integrated exactly over it).
pub fn period_speed_ratios(rows: &[&TraceRow], tau_s: f64, a_x: f64) -> Vec<f64> {
    rows.windows(2)
        .filter(|w| w[1].t > w[0].t && w[0].x > 0.0 && w[1].x > 0.0)
        .map(|w| tau_s * (w[0].x / w[1].x).ln() / (a_x * (w[1].t - w[0].t)))
        .collect()
}

/// Mean and standard deviation.
fn mean_std(values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = values.clone().count().max(1) as f64;
    let mean = values.clone().sum::<f64>() / n;
    let var = values.map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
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
    let ratios = period_speed_ratios(&window, tau_s, model.params().a_x);
    let (_, ratio_std) = mean_std(ratios.iter().copied());
    let share = |f: &dyn Fn(f64) -> bool| {
        100.0 * ratios.iter().filter(|&&r| f(r)).count() as f64 / ratios.len().max(1) as f64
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
        speed_ratio_std_percent: ratio_std / ratio * 100.0,
        speed_ratio_min: ratios.iter().copied().fold(f64::INFINITY, f64::min) / ratio,
        stopped_percent: share(&|r| r < 0.05),
        full_speed_percent: if ratio < 1.0 {
            share(&|r| r > 0.95)
        } else {
            0.0
        },
        force_n: mean_std(window.iter().map(|r| r.fh.norm())),
    };
    (c, figures)
}
