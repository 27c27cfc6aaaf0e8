//! The control laws of phri: the method of shared/paper.md as plain, real-time-safe Rust.
//!
//! Each law is a struct holding its validated parameters and state, with a `step` that
//! cannot fail, does not allocate and reads no clock (time enters as `dt`):
//!
//! | law | equations | type |
//! |---|---|---|
//! | DMP transformation and canonical systems | (1)-(4) | [`Dmp`], learned by [`train`] into a [`DmpModel`] |
//! | duration adaptation | (5)-(6) | [`DurationAdapter`] |
//! | variable stiffness | (12)-(15) | [`VariableStiffness`], fed by [`ForceConditioner`] |
//! | energy tank | (16)-(19) | [`EnergyTank`] |
//! | Cartesian impedance | (10) | [`CartesianImpedance`] |
//! | all of them, one period | | [`Controller`] |
//!
//! What this crate is not: it opens no file or socket, spawns no thread, logs nothing and
//! knows no robot. The simulator, the robot bridge and the command-line tool are callers
//! of the same `step`s. Parameters default to TABLE I of the paper and are validated once,
//! at construction, with a [`ParamError`] naming the field and its allowed range.

mod controller;
mod demonstration;
mod dmp;
mod duration;
mod error;
mod impedance;
mod kernels;
mod stiffness;
mod tank;
mod train;

/// A 3-vector in the robot's base frame.
pub type Vec3 = nalgebra::Vector3<f64>;

pub use controller::{
    ControlInput, ControlOutput, Controller, ControllerParams, FinishParams, MAX_DT, StepStatus,
};
pub use demonstration::{DemoError, Demonstration, MIN_SAMPLES, Row};
pub use dmp::{
    Dmp, DmpModel, DmpParams, MODEL_SCHEMA_VERSION, ModelError, Reference, TrainingInfo,
};
pub use duration::{DurationAdapter, TimingLaw, TimingParams};
pub use error::ParamError;
pub use impedance::{CartesianImpedance, CartesianModel, ImpedanceParams};
pub use kernels::KernelBasis;
pub use stiffness::{ForceConditioner, ForceFilterParams, StiffnessParams, VariableStiffness};
pub use tank::{EnergyTank, TankFlow, TankParams, TankSwitching};
pub use train::{TrainOptions, rms_error, train, train_and_evaluate};
