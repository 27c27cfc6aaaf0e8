//! A kinesthetic demonstration with zero added stiffness, learned and replayed.

use control::{Demonstration, TrainOptions, Vec3, train};
use serde::Serialize;

use super::{
    Cycle, ScenarioConfig, TraceRow, bump, decimate, human_fn, intention, path_distance_rms,
    reference_path, run_cycle, run_teach,
};
use crate::human::VirtualHuman;
use crate::plant::{Plant, make_plant};

/// What the teach session and its replay show.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TeachFigures {
    /// Samples the session recorded up to the end of the intended motion.
    pub samples: usize,
    /// RMS distance of the recorded path from the person's intended one, mm.
    pub recorded_rms_to_intended_mm: f64,
    /// RMS distance of the replayed path from the recorded one, mm.
    pub replay_rms_to_recorded_mm: f64,
    /// The replay's duration, s.
    pub replay_duration_s: f64,
    /// The replay finished.
    pub replay_finished: bool,
}

/// The person demonstrates the reference path with a 5 cm sideways detour; the DMP learned
/// from the recording runs on a fresh arm.
pub fn run(plant: &mut dyn Plant, config: &ScenarioConfig) -> (Vec<Cycle>, TeachFigures) {
    let tau_s = config.tau_s;
    let path = move |u: f64| reference_path(u, tau_s);
    let taught = move |u: f64| path(u) + Vec3::new(-0.05 * bump(u / tau_s), 0.0, 0.0);
    let duration = tau_s + 1.0;
    let h = VirtualHuman::new(
        config.hand,
        -1.0,
        duration,
        intention(move |t| taught(t.min(tau_s))),
    );
    let f = human_fn(&h);
    let session = run_teach(plant, config.dt, &f, duration);
    // Learn from the recorded session up to the end of the intended motion.
    let rows: Vec<&TraceRow> = session.rows.iter().filter(|r| r.t <= tau_s).collect();
    let recorded = Demonstration::new(
        rows.iter().map(|r| r.t).collect(),
        rows.iter().map(|r| [r.p.x, r.p.y, r.p.z]).collect(),
    )
    .expect("a teach session is a valid demonstration");
    let taught_model = train(&recorded, &TrainOptions::default()).expect("default options");
    let mut plant2 = make_plant(config.plant, config.arm);
    let replay = run_cycle(
        plant2.as_mut(),
        taught_model,
        config.controller,
        config.dt,
        None,
        3.0 * tau_s,
    );
    let intended: Vec<Vec3> = (0..=1370)
        .map(|i| taught(i as f64 * tau_s / 1370.0))
        .collect();
    let executed: Vec<Vec3> = decimate(replay.rows.iter().map(|r| r.p), 10);
    let rec: Vec<Vec3> = decimate(recorded.positions().iter().copied(), 10);
    let figures = TeachFigures {
        samples: recorded.len(),
        recorded_rms_to_intended_mm: path_distance_rms(&rec, &intended) * 1e3,
        replay_rms_to_recorded_mm: path_distance_rms(&executed, &rec) * 1e3,
        replay_duration_s: replay.duration(),
        replay_finished: replay.finished,
    };
    (vec![session, replay], figures)
}
