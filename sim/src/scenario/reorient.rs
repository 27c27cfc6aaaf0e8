//! `reorient` (issue 17, beyond the paper): during the movement a person twists the tool by
//! 30 degrees about the base's vertical and lets go; the cycle's executed pose is learned,
//! orientation included, and the new DMP runs untouched on a fresh arm.

use control::{DmpModel, TrainOptions, Vec3, train};
use nalgebra::UnitQuaternion;
use serde::Serialize;

use super::{Cycle, ScenarioConfig, decimate, path_distance_rms, run_cycle_with_twist};
use crate::human::{VirtualWrist, WristParams};
use crate::plant::{Plant, make_plant};

/// When the person grasps, s.
const GRASP_S: f64 = 3.0;
/// How long the intended turn takes, s.
const TURN_S: f64 = 1.5;
/// When the person has let go, s.
const RELEASE_S: f64 = 7.0;
/// The intended twist, degrees about the base's z.
const TWIST_DEG: f64 = 30.0;

/// What the reorientation and its retraining show.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReorientFigures {
    /// The cycle's duration, s.
    pub duration_s: f64,
    /// The cycle finished.
    pub finished: bool,
    /// The largest angle between the measured and the start orientation, degrees.
    pub twist_peak_deg: f64,
    /// The largest moment of the person, Nm.
    pub moment_peak_nm: f64,
    /// The rotational stiffness k_r at the grasp, Nm/rad.
    pub k_r_at_grasp: f64,
    /// The lowest k_r while the person twists, Nm/rad.
    pub k_r_min: f64,
    /// k_r at the cycle's end, Nm/rad.
    pub k_r_final: f64,
    /// The translational stiffness's lowest value in the cycle, N/m.
    pub k_min: f64,
    /// The tank's lowest energy, J.
    pub tank_min_j: f64,
    /// The tank's highest energy, J.
    pub tank_max_j: f64,
    /// The largest orientation error `|e_r|` against the controller's reference, degrees.
    pub orientation_error_peak_deg: f64,
    /// The new DMP's duration: the cycle's, s.
    pub new_tau_s: f64,
    /// RMS angle of cycle 2's orientation from cycle 1's at the same time, degrees.
    pub cycle2_rms_to_cycle1_orientation_deg: f64,
    /// RMS distance of cycle 2's path from cycle 1's, mm.
    pub cycle2_rms_to_cycle1_path_mm: f64,
    /// Cycle 2's largest angle from its start orientation, degrees.
    pub cycle2_twist_peak_deg: f64,
    /// Cycle 2's duration, s.
    pub cycle2_duration_s: f64,
    /// Cycle 2 finished.
    pub cycle2_finished: bool,
}

/// The person's wrist: a firm grip (10 Nm/rad) that turns the tool by [`TWIST_DEG`] about
/// the base's z over [`TURN_S`], from [`GRASP_S`] until it lets go at [`RELEASE_S`].
fn wrist(start: UnitQuaternion<f64>) -> VirtualWrist<impl Fn(f64) -> (UnitQuaternion<f64>, Vec3)> {
    let params = WristParams {
        stiffness: 10.0,
        ..WristParams::default()
    };
    let angle = TWIST_DEG.to_radians();
    VirtualWrist::new(params, GRASP_S, RELEASE_S, move |t: f64| {
        let s = ((t - GRASP_S) / TURN_S).clamp(0.0, 1.0);
        let m = super::min_jerk(s);
        let rate = if (0.0..1.0).contains(&s) {
            angle * 30.0 * s * s * (1.0 - s) * (1.0 - s) / TURN_S
        } else {
            0.0
        };
        (
            UnitQuaternion::from_scaled_axis(Vec3::z() * (angle * m)) * start,
            Vec3::z() * rate,
        )
    })
}

/// The reorientation cycle of `model`, the DMP learned from its executed pose, and that
/// DMP's cycle on a fresh arm. Meaningful on a plant with an orientation (the LWR4+).
pub fn run(
    plant: &mut dyn Plant,
    model: &DmpModel,
    config: &ScenarioConfig,
) -> (Vec<Cycle>, ReorientFigures) {
    // A plant without orientation (the point mass) feels no twist: the cycle runs untouched
    // (`phri sim` refuses the combination).
    let start = plant
        .orientation()
        .map_or(UnitQuaternion::identity(), |(q, _)| q);
    let w = wrist(start);
    let twist = |t: f64, q: &UnitQuaternion<f64>, omega: &Vec3| w.moment(t, q, omega);
    let c1 = run_cycle_with_twist(
        plant,
        model.clone(),
        config.controller,
        config.dt,
        (None, Some(&twist)),
        3.0 * config.tau_s,
    );
    let executed = c1
        .executed_pose()
        .expect("a cycle with orientation is a valid demonstration");
    let model2 = train(&executed, &TrainOptions::default()).expect("default options");
    let new_tau_s = model2.tau_s();
    let mut plant2 = make_plant(config.plant, config.arm);
    let c2 = run_cycle_with_twist(
        plant2.as_mut(),
        model2,
        config.controller,
        config.dt,
        (None, None),
        3.0 * c1.duration().max(config.tau_s),
    );
    let figures = figures(&c1, &c2, new_tau_s);
    (vec![c1, c2], figures)
}

fn figures(c1: &Cycle, c2: &Cycle, new_tau_s: f64) -> ReorientFigures {
    let start = |c: &Cycle| c.rows.first().map_or(UnitQuaternion::identity(), |r| r.q);
    let twist_peak = |c: &Cycle| {
        let s = start(c);
        c.rows
            .iter()
            .map(|r| r.q.angle_to(&s))
            .fold(0.0, f64::max)
            .to_degrees()
    };
    let k_r_at = |t: f64| {
        c1.rows
            .iter()
            .find(|r| r.t >= t)
            .map_or(f64::NAN, |r| r.k_r)
    };
    let twisting = c1
        .rows
        .iter()
        .filter(|r| r.t >= GRASP_S && r.t <= RELEASE_S);
    // Cycle 2 against cycle 1 at the same time since the start, over the shorter one.
    let n = c1.rows.len().min(c2.rows.len());
    let rms_angle = (c1.rows[..n]
        .iter()
        .zip(&c2.rows[..n])
        .map(|(a, b)| a.q.angle_to(&b.q).powi(2))
        .sum::<f64>()
        / n.max(1) as f64)
        .sqrt();
    let p1: Vec<Vec3> = decimate(c1.rows.iter().map(|r| r.p), 10);
    let p2: Vec<Vec3> = decimate(c2.rows.iter().map(|r| r.p), 10);
    ReorientFigures {
        duration_s: c1.duration(),
        finished: c1.finished,
        twist_peak_deg: twist_peak(c1),
        moment_peak_nm: c1.rows.iter().map(|r| r.mh.norm()).fold(0.0, f64::max),
        k_r_at_grasp: k_r_at(GRASP_S),
        k_r_min: twisting.map(|r| r.k_r).fold(f64::INFINITY, f64::min),
        k_r_final: c1.rows.last().map_or(f64::NAN, |r| r.k_r),
        k_min: c1.rows.iter().map(|r| r.k).fold(f64::INFINITY, f64::min),
        tank_min_j: c1.rows.iter().map(|r| r.tank).fold(f64::INFINITY, f64::min),
        tank_max_j: c1.rows.iter().map(|r| r.tank).fold(0.0, f64::max),
        orientation_error_peak_deg: c1
            .rows
            .iter()
            .map(|r| r.q.angle_to(&r.q_d))
            .fold(0.0, f64::max)
            .to_degrees(),
        new_tau_s,
        cycle2_rms_to_cycle1_orientation_deg: rms_angle.to_degrees(),
        cycle2_rms_to_cycle1_path_mm: path_distance_rms(&p2, &p1) * 1e3,
        cycle2_twist_peak_deg: twist_peak(c2),
        cycle2_duration_s: c2.duration(),
        cycle2_finished: c2.finished,
    }
}
