//! The DMP of eqs. (1)-(4): parameters, the learned model (serializable), and its runtime.

use nalgebra::{Quaternion, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::error::{Range, check};
use crate::geometry::{exp_and_left_jacobian_times, left_jacobian_times, quat_error, quat_exp};
use crate::kernels::KernelBasis;
use crate::{ParamError, Vec3};

/// Version of the model JSON this crate writes. Version 2 added the optional
/// `orientation`; version 1 files (position only) are still read.
pub const MODEL_SCHEMA_VERSION: u32 = 2;
/// The oldest model JSON version this crate reads.
pub const MODEL_SCHEMA_OLDEST: u32 = 1;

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
    /// RMS angle between the demonstration's orientations and the rollout's, rad; 0 for a
    /// model without orientation.
    #[serde(skip_serializing_if = "is_zero")]
    pub rms_orientation_error: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// The orientation part of a [`DmpModel`]: a second transformation system (1), driven by
/// the same phase and tau, over the orientation error `e = log(q conj(q_g))` (rad, base
/// frame), whose goal is `e = 0`. This is the formulation of Koutras and Doulgeri (CoRL
/// 2019); docs/control.md says why it and not Ude et al.'s (ICRA 2014).
#[derive(Debug, Clone, PartialEq)]
pub struct OrientationModel {
    pub(crate) goal: UnitQuaternion<f64>,
    /// `e` at the start, rad.
    pub(crate) e0: Vec3,
    pub(crate) scale: Vec3,
    pub(crate) weights: Vec<Vec3>,
}

impl OrientationModel {
    /// The goal orientation `q_g`.
    pub fn goal(&self) -> UnitQuaternion<f64> {
        self.goal
    }

    /// The start orientation, `exp(e0) q_g`.
    pub fn start(&self) -> UnitQuaternion<f64> {
        quat_exp(&self.e0) * self.goal
    }

    /// The orientation error at the start, `e0 = log(q_0 conj(q_g))`, rad.
    pub fn start_error(&self) -> Vec3 {
        self.e0
    }

    /// Spatial scale per axis (`-e0`, or 1 where the fallback applies, as for position).
    pub fn scale(&self) -> Vec3 {
        self.scale
    }

    /// Weight columns, one per kernel (of the model's basis).
    pub fn weights(&self) -> &[Vec3] {
        &self.weights
    }

    /// The orientation at the error `e`: `exp(e) q_g`.
    pub fn orientation_at(&self, e: &Vec3) -> UnitQuaternion<f64> {
        quat_exp(e) * self.goal
    }

    /// The error `e` of an orientation `q` relative to the goal, rad.
    pub fn error_of(&self, q: &UnitQuaternion<f64>) -> Vec3 {
        quat_error(q, &self.goal)
    }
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
    pub(crate) orientation: Option<OrientationModel>,
    pub(crate) training: TrainingInfo,
}

/// The JSON form of [`OrientationModel`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct OrientationFile {
    /// Goal quaternion `[w, x, y, z]`.
    goal: [f64; 4],
    /// `log(q_0 conj(q_g))`, rad.
    start_error: [f64; 3],
    scale: [f64; 3],
    weights: Vec<[f64; 3]>,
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
    #[serde(default, skip_serializing_if = "Option::is_none")]
    orientation: Option<OrientationFile>,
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
    #[error(
        "model schema_version {found} is not supported (this build reads {oldest} to {supported})"
    )]
    SchemaVersion {
        /// Version in the file.
        found: u32,
        /// The oldest version this build reads.
        oldest: u32,
        /// The newest version this build reads.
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

    /// The orientation part, if the model was trained with orientation.
    pub fn orientation(&self) -> Option<&OrientationModel> {
        self.orientation.as_ref()
    }

    /// Forcing term of the orientation system at phase `x` (zero without orientation).
    /// Allocation-free.
    pub fn orientation_forcing(&self, x: f64) -> Vec3 {
        match &self.orientation {
            Some(o) => self.basis.mixture(&o.weights, x).component_mul(&o.scale) * x,
            None => Vec3::zeros(),
        }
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
            orientation: self.orientation.as_ref().map(|o| OrientationFile {
                goal: [o.goal.w, o.goal.i, o.goal.j, o.goal.k],
                start_error: o.e0.into(),
                scale: o.scale.into(),
                weights: o.weights.iter().map(|w| (*w).into()).collect(),
            }),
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
        if !(MODEL_SCHEMA_OLDEST..=MODEL_SCHEMA_VERSION).contains(&f.schema_version) {
            return Err(ModelError::SchemaVersion {
                found: f.schema_version,
                oldest: MODEL_SCHEMA_OLDEST,
                supported: MODEL_SCHEMA_VERSION,
            });
        }
        if f.schema_version < 2 && f.orientation.is_some() {
            return Err(ModelError::Invalid {
                field: "orientation",
                reason: "schema_version 1 has no orientation; version 2 added it".into(),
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
        let weights = checked_weights("weights", &f.weights, basis.len())?;
        let orientation = match &f.orientation {
            None => None,
            Some(o) => {
                let g = o.goal;
                let norm = Quaternion::new(g[0], g[1], g[2], g[3]).norm();
                if !(norm.is_finite() && (norm - 1.0).abs() <= 1e-6) {
                    return Err(ModelError::Invalid {
                        field: "orientation.goal",
                        reason: format!(
                            "a unit quaternion [w, x, y, z] is needed; its norm is {norm}"
                        ),
                    });
                }
                let e0 = finite3("orientation.start_error", &o.start_error)?;
                if e0.norm() > std::f64::consts::PI + 1e-9 {
                    return Err(ModelError::Invalid {
                        field: "orientation.start_error",
                        reason: format!("{} rad is more than a half turn", e0.norm()),
                    });
                }
                let scale = finite3("orientation.scale", &o.scale)?;
                if scale.iter().any(|s| *s == 0.0) {
                    return Err(ModelError::Invalid {
                        field: "orientation.scale",
                        reason: "a zero scale cannot reproduce its axis".into(),
                    });
                }
                Some(OrientationModel {
                    goal: UnitQuaternion::new_normalize(Quaternion::new(g[0], g[1], g[2], g[3])),
                    e0,
                    scale,
                    weights: checked_weights("orientation.weights", &o.weights, basis.len())?,
                })
            }
        };
        Ok(Self {
            params,
            tau_s: f.tau_s,
            y0,
            goal,
            scale,
            basis,
            weights,
            orientation,
            training: f.training,
        })
    }

    /// Integrates the DMP with no interaction (`tau = tau_s`) from `t = 0` to `t_end`
    /// at step `dt`, returning `(t, y)` samples including both ends.
    pub fn rollout(&self, dt: f64, t_end: f64) -> Vec<(f64, Vec3)> {
        self.rollout_pose(dt, t_end)
            .into_iter()
            .map(|(t, y, _)| (t, y))
            .collect()
    }

    /// [`DmpModel::rollout`] with the orientation, for a model that has one.
    pub fn rollout_pose(
        &self,
        dt: f64,
        t_end: f64,
    ) -> Vec<(f64, Vec3, Option<UnitQuaternion<f64>>)> {
        let mut dmp = Dmp::new(self.clone());
        let steps = (t_end / dt).round() as usize;
        let mut out = Vec::with_capacity(steps + 1);
        out.push((0.0, dmp.position(), dmp.orientation()));
        for i in 1..=steps {
            dmp.advance(self.tau_s, 1.0, dt);
            out.push((i as f64 * dt, dmp.position(), dmp.orientation()));
        }
        out
    }
}

/// Weight columns read from a file: one per kernel, finite and bounded.
fn checked_weights(
    field: &'static str,
    weights: &[[f64; 3]],
    kernels: usize,
) -> Result<Vec<Vec3>, ModelError> {
    if weights.len() != kernels {
        return Err(ModelError::Invalid {
            field,
            reason: format!("{} weights for {} kernels", weights.len(), kernels),
        });
    }
    weights
        .iter()
        .enumerate()
        .map(|(i, w)| {
            if w.iter().all(|c| c.is_finite() && c.abs() < 1e12) {
                Ok(Vec3::from(*w))
            } else {
                Err(ModelError::Invalid {
                    field,
                    reason: format!("{field}[{i}] is not finite or exceeds 1e12"),
                })
            }
        })
        .collect()
}

/// The DMP's state and its integration. Allocation-free after construction.
///
/// State: position `y` (m), scaled velocity `z = tau y_dot` (m), phase `x`.
/// Eq. (1): `tau z_dot = a_z (b_z (g - y) - z) + F(x)`, `tau y_dot = z`;
/// eq. (4): `tau x_dot = -a_x x` (optionally slowed by phase stopping).
/// With orientation, a second system of the same form over the orientation error `e`
/// (rad) with goal 0, driven by the same phase and tau: see [`OrientationModel`].
#[derive(Debug, Clone)]
pub struct Dmp {
    model: DmpModel,
    position: Channel,
    orientation: Option<Channel>,
    x: f64,
    /// The phase's decay over the last step: `(a_x rate / tau, dt)` and the factors
    /// `exp(-decay dt / 2)`, `exp(-decay dt)`. Tau is constant while nobody interacts, so
    /// most periods reuse them (bit for bit the same values).
    decay: ((f64, f64), (f64, f64)),
}

/// One transformation system (1): its state and the forcing at the current phase, cached
/// so that each step evaluates the forcing twice.
#[derive(Debug, Clone, Copy)]
struct Channel {
    y: Vec3,
    z: Vec3,
    f_x: Vec3,
}

impl Channel {
    fn z_dot_times_tau(p: &DmpParams, goal: &Vec3, y: Vec3, z: Vec3, f: Vec3) -> Vec3 {
        (goal - y) * (p.a_z * p.b_z) - z * p.a_z + f
    }

    /// Classical Runge-Kutta 4 over `dt` with the forcing at the start, middle and end.
    #[allow(clippy::too_many_arguments)]
    fn advance(&mut self, p: &DmpParams, goal: &Vec3, f_mid: Vec3, f_end: Vec3, tau: f64, dt: f64) {
        let (y, z) = (self.y, self.z);
        let k1y = z / tau;
        let k1z = Self::z_dot_times_tau(p, goal, y, z, self.f_x) / tau;
        let y2 = y + k1y * (0.5 * dt);
        let z2 = z + k1z * (0.5 * dt);
        let k2y = z2 / tau;
        let k2z = Self::z_dot_times_tau(p, goal, y2, z2, f_mid) / tau;
        let y3 = y + k2y * (0.5 * dt);
        let z3 = z + k2z * (0.5 * dt);
        let k3y = z3 / tau;
        let k3z = Self::z_dot_times_tau(p, goal, y3, z3, f_mid) / tau;
        let y4 = y + k3y * dt;
        let z4 = z + k3z * dt;
        let k4y = z4 / tau;
        let k4z = Self::z_dot_times_tau(p, goal, y4, z4, f_end) / tau;

        self.y = y + (k1y + k2y * 2.0 + k3y * 2.0 + k4y) * (dt / 6.0);
        self.z = z + (k1z + k2z * 2.0 + k3z * 2.0 + k4z) * (dt / 6.0);
        self.f_x = f_end;
    }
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
        let position = Channel {
            y: model.y0,
            z: Vec3::zeros(),
            f_x: model.forcing(1.0),
        };
        let orientation = model.orientation.as_ref().map(|o| Channel {
            y: o.e0,
            z: Vec3::zeros(),
            f_x: model.orientation_forcing(1.0),
        });
        Self {
            model,
            position,
            orientation,
            x: 1.0,
            decay: ((f64::NAN, f64::NAN), (1.0, 1.0)),
        }
    }

    /// Back to the start. Allocation-free.
    pub fn reset(&mut self) {
        self.position = Channel {
            y: self.model.y0,
            z: Vec3::zeros(),
            f_x: self.model.forcing(1.0),
        };
        if let (Some(c), Some(o)) = (&mut self.orientation, &self.model.orientation) {
            *c = Channel {
                y: o.e0,
                z: Vec3::zeros(),
                f_x: self.model.orientation_forcing(1.0),
            };
        }
        self.x = 1.0;
    }

    /// The model being executed.
    pub fn model(&self) -> &DmpModel {
        &self.model
    }

    /// Current position `y`, m.
    pub fn position(&self) -> Vec3 {
        self.position.y
    }

    /// Current orientation `exp(e) q_g`, if the model has orientation.
    pub fn orientation(&self) -> Option<UnitQuaternion<f64>> {
        let o = self.model.orientation.as_ref()?;
        Some(o.orientation_at(&self.orientation.as_ref()?.y))
    }

    /// Current orientation error `e` (rad) and its rate `e_dot = z_e / tau` (rad/s), if the
    /// model has orientation.
    pub fn orientation_error(&self, tau: f64) -> Option<(Vec3, Vec3)> {
        self.orientation.as_ref().map(|c| (c.y, c.z / tau))
    }

    /// [`Dmp::orientation`] and [`Dmp::angular_velocity`] together, at the cost of one.
    pub fn orientation_and_angular_velocity(
        &self,
        tau: f64,
    ) -> Option<(UnitQuaternion<f64>, Vec3)> {
        let (o, c) = (self.model.orientation.as_ref()?, self.orientation.as_ref()?);
        Some(exp_and_left_jacobian_times(&c.y, &o.goal, &(c.z / tau)))
    }

    /// The desired angular velocity for duration `tau`, base frame (rad/s), if the model has
    /// orientation: `omega_d = J_l(e) e_dot` (see [`crate::left_jacobian`]).
    pub fn angular_velocity(&self, tau: f64) -> Option<Vec3> {
        self.orientation
            .as_ref()
            .map(|c| left_jacobian_times(&c.y, &(c.z / tau)))
    }

    /// Current phase `x`.
    pub fn phase(&self) -> f64 {
        self.x
    }

    /// The velocity state `z = tau y_dot` of (1), m.
    pub fn velocity_state(&self) -> Vec3 {
        self.position.z
    }

    /// The reference at the current state for duration `tau` and its rate `tau_dot`
    /// (eq. (1) solved for the derivatives; the `tau_dot` term makes `y_ddot` consistent
    /// while tau varies).
    pub fn reference(&self, tau: f64, tau_dot: f64) -> Reference {
        let c = &self.position;
        let y_dot = c.z / tau;
        let z_dot =
            Channel::z_dot_times_tau(&self.model.params, &self.model.goal, c.y, c.z, c.f_x) / tau;
        Reference {
            y: c.y,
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
        if self.decay.0 != (decay, dt) {
            self.decay = (
                (decay, dt),
                ((-decay * 0.5 * dt).exp(), (-decay * dt).exp()),
            );
        }
        let (half, full) = self.decay.1;
        let x_mid = self.x * half;
        let x_end = self.x * full;
        let m = &self.model;
        match (&mut self.orientation, &m.orientation) {
            (Some(c), Some(o)) => {
                // One evaluation of the kernels for both systems.
                let forcing = |x: f64| {
                    let (fp, fo) = m.basis.mixture_pair(&m.weights, &o.weights, x);
                    (
                        fp.component_mul(&m.scale) * x,
                        fo.component_mul(&o.scale) * x,
                    )
                };
                let ((p_mid, o_mid), (p_end, o_end)) = (forcing(x_mid), forcing(x_end));
                self.position
                    .advance(&m.params, &m.goal, p_mid, p_end, tau, dt);
                c.advance(&m.params, &Vec3::zeros(), o_mid, o_end, tau, dt);
            }
            _ => {
                let (f_mid, f_end) = (m.forcing(x_mid), m.forcing(x_end));
                self.position
                    .advance(&m.params, &m.goal, f_mid, f_end, tau, dt);
            }
        }
        self.x = x_end;
    }
}
