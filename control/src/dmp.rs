//! The DMP of eqs. (1)-(4): parameters, the learned model (serializable), and its runtime.

use serde::{Deserialize, Serialize};

use crate::error::{Range, check};
use crate::kernels::KernelBasis;
use crate::{ParamError, Vec3};

/// Version of the model JSON this crate writes and reads.
pub const MODEL_SCHEMA_VERSION: u32 = 1;

/// Gains of the transformation system (1) and the canonical system (4), and the number of
/// kernels. Defaults: TABLE I of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DmpParams {
    /// `a_z` of eq. (1). Unit: 1. Range (0, inf). Default 20.
    pub a_z: f64,
    /// `b_z` of eq. (1); `a_z = 4 b_z` is critically damped. Unit: 1. Range (0, inf). Default 5.
    pub b_z: f64,
    /// `a_x` of eq. (4); the phase reaches `exp(-a_x)` at `t = tau`. Unit: 1. Range (0, 50]. Default 3.
    pub a_x: f64,
    /// Number of Gaussian kernels N of eq. (2). Range [2, 5000]. Default 110.
    pub kernels: usize,
}

impl Default for DmpParams {
    fn default() -> Self {
        Self {
            a_z: 20.0,
            b_z: 5.0,
            a_x: 3.0,
            kernels: 110,
        }
    }
}

impl DmpParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check("dmp.a_z", self.a_z, Range::POSITIVE)?;
        check("dmp.b_z", self.b_z, Range::POSITIVE)?;
        check("dmp.a_x", self.a_x, Range::open_closed(0.0, 50.0))?;
        check(
            "dmp.kernels",
            self.kernels as f64,
            Range::closed(2.0, 5000.0),
        )
    }
}

/// How a model was trained; kept with it so every model says where it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct TrainingInfo {
    /// Samples in the demonstration.
    pub samples: usize,
    /// Full width of the differentiation window, s.
    pub smoothing_window: f64,
    /// RMS distance between the demonstration and the model's rollout, m.
    pub rms_error: f64,
}

/// A learned DMP: everything needed to reproduce the movement, and nothing else.
///
/// The forcing term of eq. (2) is `F_j(x) = s_j * mix_j(x) * x` per axis j, where `mix` is
/// the normalised kernel mixture and `s_j` the spatial scale. Normally `s_j = g_j - y0_j`
/// as in eq. (2). **Fallback for `g == y0`:** when an axis ends (almost) where it starts,
/// `g_j - y0_j` would multiply that axis's forcing by zero and the axis could not be
/// reproduced, so such an axis uses `s_j = 1` (its weights are in metres, not relative
/// units). An axis uses the fallback when `|g_j - y0_j|` is below 10 % of the axis's
/// range in the demonstration or below 1 mm. With the trained start and goal both choices
/// reproduce the demonstration exactly; they differ only if the goal is moved.
#[derive(Debug, Clone, PartialEq)]
pub struct DmpModel {
    pub(crate) params: DmpParams,
    pub(crate) tau_s: f64,
    pub(crate) y0: Vec3,
    pub(crate) goal: Vec3,
    pub(crate) scale: Vec3,
    pub(crate) basis: KernelBasis,
    pub(crate) weights: Vec<Vec3>,
    pub(crate) training: TrainingInfo,
}

/// The JSON form of [`DmpModel`]: what is written, and what is read before validation.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    schema_version: u32,
    a_z: f64,
    b_z: f64,
    a_x: f64,
    /// Demonstrated duration, s.
    tau_s: f64,
    /// Start, m.
    y0: [f64; 3],
    /// Goal, m.
    goal: [f64; 3],
    scale: [f64; 3],
    centres: Vec<f64>,
    widths: Vec<f64>,
    weights: Vec<[f64; 3]>,
    #[serde(default)]
    training: TrainingInfo,
}

/// Why a model file was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// Not JSON of the model's shape.
    #[error("model JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A schema version this build does not read.
    #[error("model schema_version {found} is not supported (this build reads {supported})")]
    SchemaVersion {
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        supported: u32,
    },
    /// A parameter out of range.
    #[error("model {0}")]
    Param(#[from] ParamError),
    /// Any other inconsistency, described.
    #[error("model {field}: {reason}")]
    Invalid {
        /// The JSON field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
}

impl DmpModel {
    /// Parameters the model was trained with.
    pub fn params(&self) -> &DmpParams {
        &self.params
    }

    /// Demonstrated duration `tau_s`, s.
    pub fn tau_s(&self) -> f64 {
        self.tau_s
    }

    /// Start position `y0`, m.
    pub fn start(&self) -> Vec3 {
        self.y0
    }

    /// Goal `g`, m.
    pub fn goal(&self) -> Vec3 {
        self.goal
    }

    /// Spatial scale per axis (`g - y0`, or 1 where the fallback applies).
    pub fn scale(&self) -> Vec3 {
        self.scale
    }

    /// The kernel basis.
    pub fn basis(&self) -> &KernelBasis {
        &self.basis
    }

    /// Weight columns `W^i`, one per kernel.
    pub fn weights(&self) -> &[Vec3] {
        &self.weights
    }

    /// How the model was trained.
    pub fn training(&self) -> &TrainingInfo {
        &self.training
    }

    /// Forcing term `F(x)` of eq. (2). Allocation-free.
    pub fn forcing(&self, x: f64) -> Vec3 {
        self.basis
            .mixture(&self.weights, x)
            .component_mul(&self.scale)
            * x
    }

    /// Serializes to JSON with `schema_version`.
    pub fn to_json(&self) -> String {
        let file = ModelFile {
            schema_version: MODEL_SCHEMA_VERSION,
            a_z: self.params.a_z,
            b_z: self.params.b_z,
            a_x: self.params.a_x,
            tau_s: self.tau_s,
            y0: self.y0.into(),
            goal: self.goal.into(),
            scale: self.scale.into(),
            centres: self.basis.centres().to_vec(),
            widths: self.basis.widths().to_vec(),
            weights: self.weights.iter().map(|w| (*w).into()).collect(),
            training: self.training.clone(),
        };
        // Serializing plain numbers and vectors cannot fail; non-finite values are excluded
        // by construction (every model is validated or trained from validated data).
        serde_json::to_string_pretty(&file).expect("model serializes")
    }

    /// Parses and validates model JSON. Everything a malformed file could break (lengths,
    /// ranges, non-finite numbers, the basis ordering) is checked here, so a model that
    /// loads can be executed.
    pub fn from_json(text: &str) -> Result<Self, ModelError> {
        let f: ModelFile = serde_json::from_str(text)?;
        if f.schema_version != MODEL_SCHEMA_VERSION {
            return Err(ModelError::SchemaVersion {
                found: f.schema_version,
                supported: MODEL_SCHEMA_VERSION,
            });
        }
        let params = DmpParams {
            a_z: f.a_z,
            b_z: f.b_z,
            a_x: f.a_x,
            kernels: f.centres.len(),
        };
        params.validate()?;
        check("tau_s", f.tau_s, Range::open_closed(0.0, 1e5))?;
        let finite3 = |field: &'static str, v: &[f64; 3]| {
            if v.iter().all(|c| c.is_finite()) {
                Ok(Vec3::from(*v))
            } else {
                Err(ModelError::Invalid {
                    field,
                    reason: "non-finite value".into(),
                })
            }
        };
        let y0 = finite3("y0", &f.y0)?;
        let goal = finite3("goal", &f.goal)?;
        let scale = finite3("scale", &f.scale)?;
        if scale.iter().any(|s| *s == 0.0) {
            return Err(ModelError::Invalid {
                field: "scale",
                reason: "a zero scale cannot reproduce its axis".into(),
            });
        }
        let basis =
            KernelBasis::from_parts(f.centres, f.widths).map_err(|e| ModelError::Invalid {
                field: "centres/widths",
                reason: e.to_string(),
            })?;
        if f.weights.len() != basis.len() {
            return Err(ModelError::Invalid {
                field: "weights",
                reason: format!("{} weights for {} kernels", f.weights.len(), basis.len()),
            });
        }
        let mut weights = Vec::with_capacity(f.weights.len());
        for (i, w) in f.weights.iter().enumerate() {
            if !w.iter().all(|c| c.is_finite() && c.abs() < 1e12) {
                return Err(ModelError::Invalid {
                    field: "weights",
                    reason: format!("weights[{i}] is not finite or exceeds 1e12"),
                });
            }
            weights.push(Vec3::from(*w));
        }
        Ok(Self {
            params,
            tau_s: f.tau_s,
            y0,
            goal,
            scale,
            basis,
            weights,
            training: f.training,
        })
    }

    /// Integrates the DMP with no interaction (`tau = tau_s`) from `t = 0` to `t_end`
    /// at step `dt`, returning `(t, y)` samples including both ends.
    pub fn rollout(&self, dt: f64, t_end: f64) -> Vec<(f64, Vec3)> {
        let mut dmp = Dmp::new(self.clone());
        let steps = (t_end / dt).round() as usize;
        let mut out = Vec::with_capacity(steps + 1);
        out.push((0.0, dmp.position()));
        for i in 1..=steps {
            dmp.advance(self.tau_s, 1.0, dt);
            out.push((i as f64 * dt, dmp.position()));
        }
        out
    }
}

/// The DMP's state and its integration. Allocation-free after construction.
///
/// State: position `y` (m), scaled velocity `z = tau y_dot` (m), phase `x`.
/// Eq. (1): `tau z_dot = a_z (b_z (g - y) - z) + F(x)`, `tau y_dot = z`;
/// eq. (4): `tau x_dot = -a_x x` (optionally slowed by phase stopping).
#[derive(Debug, Clone)]
pub struct Dmp {
    model: DmpModel,
    y: Vec3,
    z: Vec3,
    x: f64,
    /// `F(x)` at the current phase, cached so that each step evaluates the forcing twice.
    f_x: Vec3,
}

/// The DMP's outputs at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Position `y`, m.
    pub y: Vec3,
    /// Velocity `y_dot = z / tau`, m/s.
    pub y_dot: Vec3,
    /// Acceleration `y_ddot = (z_dot - tau_dot y_dot) / tau`, m/s^2.
    pub y_ddot: Vec3,
}

impl Dmp {
    /// A DMP at the model's start: `y = y0`, `z = 0`, `x = 1`.
    pub fn new(model: DmpModel) -> Self {
        let f_x = model.forcing(1.0);
        let y0 = model.y0;
        Self {
            model,
            y: y0,
            z: Vec3::zeros(),
            x: 1.0,
            f_x,
        }
    }

    /// Back to the start.
    pub fn reset(&mut self) {
        self.y = self.model.y0;
        self.z = Vec3::zeros();
        self.x = 1.0;
        self.f_x = self.model.forcing(1.0);
    }

    /// The model being executed.
    pub fn model(&self) -> &DmpModel {
        &self.model
    }

    /// Current position `y`, m.
    pub fn position(&self) -> Vec3 {
        self.y
    }

    /// Current phase `x`.
    pub fn phase(&self) -> f64 {
        self.x
    }

    fn z_dot_times_tau(&self, y: Vec3, z: Vec3, f: Vec3) -> Vec3 {
        let p = &self.model.params;
        (self.model.goal - y) * (p.a_z * p.b_z) - z * p.a_z + f
    }

    /// The velocity state `z = tau y_dot` of (1), m.
    pub fn velocity_state(&self) -> Vec3 {
        self.z
    }

    /// The reference at the current state for duration `tau` and its rate `tau_dot`
    /// (eq. (1) solved for the derivatives; the `tau_dot` term makes `y_ddot` consistent
    /// while tau varies).
    pub fn reference(&self, tau: f64, tau_dot: f64) -> Reference {
        let y_dot = self.z / tau;
        let z_dot = self.z_dot_times_tau(self.y, self.z, self.f_x) / tau;
        Reference {
            y: self.y,
            y_dot,
            y_ddot: (z_dot - y_dot * tau_dot) / tau,
        }
    }

    /// Advances the state by `dt` with `tau` held over the step.
    ///
    /// The phase is advanced exactly for constant tau, `x <- x exp(-a_x rate dt / tau)`
    /// where `rate` is 1, or `1 / (1 + n_x |p - y|)` with phase stopping; because tau is an
    /// input of every step this is numerical integration in time, never a closed form in
    /// t. `(y, z)` use classical Runge-Kutta 4 with the forcing taken at the phase of each
    /// stage.
    pub fn advance(&mut self, tau: f64, rate: f64, dt: f64) {
        let decay = self.model.params.a_x * rate / tau;
        let x_mid = self.x * (-decay * 0.5 * dt).exp();
        let x_end = self.x * (-decay * dt).exp();
        let f_mid = self.model.forcing(x_mid);
        let f_end = self.model.forcing(x_end);

        let (y, z) = (self.y, self.z);
        let k1y = z / tau;
        let k1z = self.z_dot_times_tau(y, z, self.f_x) / tau;
        let y2 = y + k1y * (0.5 * dt);
        let z2 = z + k1z * (0.5 * dt);
        let k2y = z2 / tau;
        let k2z = self.z_dot_times_tau(y2, z2, f_mid) / tau;
        let y3 = y + k2y * (0.5 * dt);
        let z3 = z + k2z * (0.5 * dt);
        let k3y = z3 / tau;
        let k3z = self.z_dot_times_tau(y3, z3, f_mid) / tau;
        let y4 = y + k3y * dt;
        let z4 = z + k3z * dt;
        let k4y = z4 / tau;
        let k4z = self.z_dot_times_tau(y4, z4, f_end) / tau;

        self.y = y + (k1y + k2y * 2.0 + k3y * 2.0 + k4y) * (dt / 6.0);
        self.z = z + (k1z + k2z * 2.0 + k3z * 2.0 + k4z) * (dt / 6.0);
        self.x = x_end;
        self.f_x = f_end;
    }
}
