//! The control laws of phri: the method of shared/paper.md as plain, real-time-safe Rust.
//!
//! Each law is a struct holding its validated parameters and state, with a `step` that
//! cannot fail, does not allocate and reads no clock (time enters as `dt`):
//!
//! | law | equations | type |
//! |---|---|---|
//! | DMP transformation and canonical systems | (1)-(4) | [`Dmp`], learned by [`train`] into a [`DmpModel`] |
//! | orientation DMP (beyond the paper: Koutras and Doulgeri 2019) | (1)-(4) over `log(q conj(q_g))` | [`OrientationModel`] |
//! | duration adaptation | (5)-(6) | [`DurationAdapter`] |
//! | variable stiffness | (12)-(15) | [`VariableStiffness`], fed by [`ForceConditioner`] |
//! | energy tank | (16)-(19) | [`EnergyTank`] |
//! | Cartesian impedance | (10) | [`CartesianImpedance`] |
//! | the same laws for the orientation (beyond the paper) | (10), (12)-(19) | [`RotationParams`], [`PoseInput`] |
//! | all of them, one period | | [`Controller`] |
//!
//! What this crate is not: it opens no file or socket, spawns no thread, logs nothing and
//! knows no robot. The simulator, the robot bridge and the command-line tool are callers
//! of the same `step`s. Parameters default to TABLE I of the paper and are validated once,
//! at construction, with a [`ParamError`] naming the field and its allowed range.
//!
//! ```
//! use control::{ControlInput, Controller, ValidParams, Demonstration, TrainOptions, Vec3};
//!
//! // A 2 s demonstration at 100 Hz: 20 cm along x, lifting 5 cm on z and back.
//! let t: Vec<f64> = (0..=200).map(|i| i as f64 * 0.01).collect();
//! let p: Vec<[f64; 3]> = t
//!     .iter()
//!     .map(|t| {
//!         let s = t / 2.0;
//!         let m = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
//!         [0.4 + 0.2 * m, 0.0, 0.3 + 0.05 * 64.0 * (s * (1.0 - s)).powi(3)]
//!     })
//!     .collect();
//! let demo = Demonstration::new(t, p)?;
//! let model = control::train(&demo, &TrainOptions::default())?;
//!
//! // Execute it: each period, hand the controller what the robot measured.
//! let mut controller = Controller::new(model, ValidParams::default())?;
//! let mut finished = false;
//! for _ in 0..3000 {
//!     let r = controller.reference(); // a perfectly tracking robot
//!     let out = controller.step(&ControlInput {
//!         p: r.y,
//!         v: r.y_dot,
//!         f_ext: Vec3::zeros(),
//!         dt: 1e-3,
//!         model: None,
//!         pose: None,
//!     });
//!     finished |= out.finished;
//! }
//! assert!(finished);
//! assert!((controller.tau() - 2.0).abs() < 1e-3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod controller;
mod demonstration;
mod dmp;
mod duration;
mod error;
mod geometry;
mod impedance;
mod kernels;
mod observer;
mod params_doc;
mod rotation;
mod stiffness;
mod tank;
mod teleop;
mod train;

/// A 3-vector in the robot's base frame.
pub type Vec3 = nalgebra::Vector3<f64>;

pub use controller::{
    ControlInput, ControlOutput, Controller, ControllerParams, FinishParams,
    HEAVIEST_CARTESIAN_INERTIA, MAX_DAMPING_RATIO, MAX_DT, MAX_TOTAL_STIFFNESS, MIN_DAMPING_RATIO,
    PoseInput, PoseOutput, StepStatus, ValidParams, max_damping, min_damping,
};
pub use demonstration::{DemoError, Demonstration, MIN_SAMPLES, QUATERNION_NORM_TOLERANCE, Row};
pub use dmp::{
    Dmp, DmpModel, DmpParams, MODEL_SCHEMA_OLDEST, MODEL_SCHEMA_VERSION, ModelError,
    OrientationModel, Reference, TrainingInfo,
};
pub use duration::{Advance, DurationAdapter, TAU_SUBSTEPS, TimingLaw, TimingParams};
pub use error::ParamError;
pub use geometry::{
    exp_and_left_jacobian_times, left_jacobian, left_jacobian_times, quat_error, quat_exp,
    quat_log, rotation_error,
};
pub use impedance::{CartesianImpedance, CartesianModel, ImpedanceParams};
pub use kernels::{BasisError, KernelBasis};
pub use observer::{DisturbanceObserver, FALLBACK_TARE};
pub use params_doc::{
    BandDoc, PARAM_DOCS, ParamDoc, SWITCHING_BANDS, SWITCHING_KINDS, param_doc,
    param_docs_typescript, toml_comment,
};
pub use rotation::{
    LIGHTEST_WRIST_INERTIA, MAX_ROTATIONAL_DAMPING, MAX_TOTAL_ROTATIONAL_STIFFNESS, ROTATION_SCALE,
    RotationParams, SAMPLED_SPRING_RATE,
};
pub use stiffness::{
    ForceConditioner, ForceFilterParams, StiffnessParams, TOUCH_BASELINE_FELT_HZ,
    TOUCH_BASELINE_HZ, TOUCH_FREEZE_S, TOUCH_SIGNAL_HZ, TOUCH_TARE_S, TouchDetector,
    VariableStiffness,
};
pub use tank::{EnergyTank, TankFlow, TankParams, TankSwitching};
pub use teleop::{OperatorInput, Teleop, TeleopFlow, TeleopParams, refill_share};
pub use train::{
    TrainOptions, rms_error, rms_orientation_error, train, train_and_evaluate,
    train_and_evaluate_until,
};
