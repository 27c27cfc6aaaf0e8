//! The simulated LWR4+ as the paper's controller sees it: the rigid-body arm, what the KUKA
//! controller does around it, residual friction, and a noisy external-force estimate.

use control::rotation_error;
use nalgebra::{Matrix3, SMatrix, Vector3};

use crate::chain::{Chain, JointVector, LinkFrames, MassMatrix, N};
use crate::lwr4::JointLimits;
use crate::rng::Rng;

/// Jubien et al.'s identified Coulomb friction per joint (spec 2.5), Nm.
const COULOMB: [f64; N] = [11.9, 11.5, 8.98, 8.35, 8.31, 4.72, 6.04];
/// Jubien et al.'s identified viscous friction per joint (spec 2.5), Nm s/rad.
const VISCOUS: [f64; N] = [14.4, 15.3, 6.55, 11.0, 4.29, 2.26, 1.6];

/// Settings of the simulated arm and of the KUKA controller around it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmParams {
    /// Rotational stiffness holding the end-effector orientation. Unit: Nm/rad. Default 50.
    pub rot_stiffness: f64,
    /// Rotational damping. Unit: Nm s/rad. Default 0.12, about critical for the smallest
    /// inertia it acts on (link 7 about the flange axis, 7e-5 kg m^2): a larger value makes
    /// that mode faster than the integrator can follow.
    pub rot_damping: f64,
    /// Joint damping applied in the null space of the Jacobian (the redundant joint).
    /// Unit: Nm s/rad. Default 1.
    pub null_damping: f64,
    /// Residual joint friction as a fraction of Jubien's identified values (spec 2.5):
    /// what KUKA's torque control leaves uncompensated. Range [0, 1]. Default 0.05.
    pub friction_fraction: f64,
    /// Velocity at which Coulomb friction reaches 76 % of its value (tanh smoothing).
    /// Unit: rad/s. Default 0.02. A joint too light for that slope at the sub-step (the
    /// wrist's roll) is smoothed over the velocity that keeps it stable instead,
    /// `c C_i h (M^-1)_ii` (about 0.5 rad/s for A6 at 10 % friction).
    pub friction_smoothing: f64,
    /// Standard deviation of the white noise on the external force estimate, per axis.
    /// Unit: N. Default 1.5 (spec 3.4).
    pub force_noise: f64,
    /// Constant bias of the external force estimate. Unit: N, base frame. Default (1, -1.5, 0.8).
    pub force_bias: [f64; 3],
    /// Standard deviation of the white noise on the external moment estimate, per axis.
    /// Unit: Nm. Default 0.15: the force's 1.5 N at a 10 cm lever, as the controller's
    /// moment thresholds are (specs/lwr4.md 3.4 gives no separate figure for `estFT`'s
    /// moment).
    pub moment_noise: f64,
    /// Constant bias of the external moment estimate. Unit: Nm, base frame. Default
    /// (0.1, -0.15, 0.08), the force's bias at the same lever.
    pub moment_bias: [f64; 3],
    /// Below this smallest singular value of the translational Jacobian (m) the estimate is
    /// flagged unreliable and reported as zero, as libfranka does near singularities.
    /// Default 0.05.
    pub singular_threshold: f64,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Integration sub-steps per period. Default 8 (0.125 ms at 1 kHz). The wrist's
    /// rotational mode (about 850 rad/s, damped at 1700/s with the defaults) is stable from
    /// 2; the smoothed Coulomb friction near rest, a damper of up to `COULOMB /
    /// friction_smoothing`, needs 8 for the figures to converge: `phri sim report` prints
    /// the same table with 8 and 16, while with 4 the robust law's hold at 10 % friction
    /// read 0.7 % instead of 4.3 % and the literal law's tau 4500 % instead of 375 %.
    pub substeps: usize,
}

impl Default for ArmParams {
    fn default() -> Self {
        Self {
            rot_stiffness: 50.0,
            rot_damping: 0.12,
            null_damping: 1.0,
            friction_fraction: 0.05,
            friction_smoothing: 0.02,
            force_noise: 1.5,
            force_bias: [1.0, -1.5, 0.8],
            moment_noise: 0.15,
            moment_bias: [0.1, -0.15, 0.08],
            singular_threshold: 0.05,
            seed: 1,
            substeps: 8,
        }
    }
}

/// What the robot reports each period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmMeasurement {
    /// Joint positions, rad.
    pub q: JointVector,
    /// Joint velocities, rad/s.
    pub qd: JointVector,
    /// Flange position. Unit: m, base frame.
    pub p: Vector3<f64>,
    /// Flange velocity. Unit: m/s, base frame.
    pub v: Vector3<f64>,
    /// Estimated external force at the flange, with bias and noise. Unit: N, base frame.
    /// Zero when not reliable.
    pub f_ext_hat: Vector3<f64>,
    /// Flange orientation, base frame.
    pub rotation: Matrix3<f64>,
    /// Flange angular velocity `J_w qd`. Unit: rad/s, base frame.
    pub w: Vector3<f64>,
    /// Estimated external moment at the flange, with bias and noise. Unit: Nm, base frame.
    /// Zero when not reliable (as the force).
    pub m_ext_hat: Vector3<f64>,
    /// Whether the estimate is reliable (away from singularities).
    pub f_ext_reliable: bool,
    /// A joint is beyond its position limit.
    pub position_limit: bool,
    /// A joint is beyond its velocity limit.
    pub velocity_limit: bool,
    /// A commanded joint torque was saturated at its limit during the last period.
    pub torque_saturated: bool,
    /// Task-space inertia of the flange position, `(J_v M^-1 J_v^T)^-1`. Unit: kg.
    pub lambda: Matrix3<f64>,
}

/// The LWR4+ in the paper's set-up: gravity compensated; the commanded Cartesian force
/// of eq. (10) applied through `J_v^T`; the orientation held by a rotational
/// spring-damper; joint damping in the null space for the redundant joint. The KUKA terms
/// are evaluated at every integration sub-step (KUKA's inner loop runs faster than 1 kHz);
/// the commanded and the human force are held over the period.
#[derive(Debug, Clone)]
pub struct SimulatedArm {
    chain: Chain,
    limits: JointLimits,
    params: ArmParams,
    q: JointVector,
    qd: JointVector,
    orientation: Matrix3<f64>,
    rng: Rng,
    /// The moment estimate's noise (see [`SimulatedArm::measure_wrench`]).
    moment_rng: Rng,
    /// The last period's command was [`ArmCommand::Pose`]: a [`ArmCommand::Cartesian`]
    /// after it holds the orientation the flange has then, not the one before.
    oriented: bool,
    saturated: bool,
    substeps: usize,
    /// Link poses, Jacobian and mass matrix at `kinematics.q`, refreshed in place when `q`
    /// has moved: a period's measurement and its frozen quantities need them at the same
    /// joint angles, and moving them by value cost more than their reuse saved.
    kinematics: Kinematics,
}

/// Forward kinematics, the geometric Jacobian and the mass matrix at one joint vector.
#[derive(Debug, Clone)]
struct Kinematics {
    q: JointVector,
    frames: LinkFrames,
    jacobian: SMatrix<f64, 6, N>,
    /// `M^-1`; `None` only for a non-physical parameter set (M not positive definite).
    mass_inverse: Option<MassMatrix>,
    mass_diagonal: JointVector,
}

impl Kinematics {
    fn at(chain: &Chain, q: &JointVector) -> Self {
        let mut k = Self {
            q: *q,
            frames: chain.link_frames(q),
            jacobian: SMatrix::zeros(),
            mass_inverse: None,
            mass_diagonal: JointVector::zeros(),
        };
        k.fill(chain);
        k
    }

    /// Recomputes everything from `self.q`, in place.
    fn fill(&mut self, chain: &Chain) {
        self.frames = chain.link_frames(&self.q);
        let m = chain.mass_matrix_at(&self.frames);
        self.jacobian = chain.jacobian_at(&self.frames);
        self.mass_diagonal = m.diagonal();
        self.mass_inverse = spd_inverse(&m);
    }

    /// Task-space inertia of the flange position, `(J_v M^-1 J_v^T)^-1` (kg), or of its
    /// orientation with `J_w` (kg m^2); the identity for a non-physical parameter set or at
    /// a singularity.
    fn task_space_inertia(&self, jv: &SMatrix<f64, 3, N>) -> Matrix3<f64> {
        self.mass_inverse
            .as_ref()
            .and_then(|m_inv| (jv * m_inv * jv.transpose()).try_inverse())
            .unwrap_or_else(Matrix3::identity)
    }
}

/// The quantities held over a period's sub-steps, all at the period's start `q0`. Over
/// 1 ms the joints move by about 1e-4 rad, so the geometry changes by far less than the
/// integration error: the sub-steps take the poses to first order in `q - q0` through the
/// Jacobian, which keeps the stiff orientation spring a spring, and hold the rest. The
/// KUKA layer's torque is then affine in the state: `c + A (q - q0) + B qd`.
struct Frozen {
    /// `M^-1` (zero for a non-physical parameter set, whose arm does not move).
    mass_inverse: MassMatrix,
    /// The command's torque at `q0` and zero velocity, Nm.
    command: JointVector,
    /// Its stiffness, `d tau / d q`, Nm/rad.
    stiffness: MassMatrix,
    /// Its damping, `d tau / d qd`, Nm s/rad.
    damping: MassMatrix,
    /// What acts beside the command: the human force through `J_v^T`, less the Coriolis
    /// and centrifugal torques at `q0` and the period's starting velocity, Nm.
    external: JointVector,
    /// Per joint, `1 / s_i` with `s_i` the velocity over which the Coulomb friction's tanh
    /// rises (see [`ArmParams::friction_smoothing`] and [`SimulatedArm::step_wrench`]).
    inv_smoothing: [f64; N],
}

/// Mixed into the seed of the moment estimate's noise.
const MOMENT_SEED: u64 = 0x6d6f_6d65_6e74_5f5f;

/// What KUKA's controller is asked to do over a period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArmCommand {
    /// The paper's set-up: a Cartesian force (N) through `J_v^T`, orientation held by the
    /// rotational spring-damper of [`ArmParams`], null-space damping.
    Cartesian(Vector3<f64>),
    /// The controller's command over the whole pose: the Cartesian force (N) through
    /// `J_v^T`, and the rotational impedance (10) of the controller around its desired
    /// orientation, `m = -k e_r - d (omega - omega_d)` with `e_r` the rotation vector of
    /// `R R_d^T`, evaluated by the KUKA layer at its sub-steps (as its Cartesian impedance
    /// is); null-space damping.
    Pose {
        /// Cartesian force, N.
        force: Vector3<f64>,
        /// Desired orientation `R_d`.
        rotation: Matrix3<f64>,
        /// Desired angular velocity, rad/s.
        w_d: Vector3<f64>,
        /// Rotational stiffness, Nm/rad.
        stiffness: f64,
        /// Rotational damping, Nm s/rad.
        damping: f64,
    },
    /// Joint impedance (FRI strategy 30): `tau = k (q_d - q) - D qd + tau_add` with
    /// `D = 2 xi sqrt(k M_ii)`; zero stiffness and damping make it torque control.
    JointImpedance {
        /// Set-point, rad.
        q_d: [f64; N],
        /// Stiffness, Nm/rad.
        stiffness: [f64; N],
        /// Normalised damping xi.
        damping: [f64; N],
        /// Additional torque, Nm.
        torque: [f64; N],
    },
    /// Cartesian impedance (FRI strategy 20): spring-damper to a pose, damping from a ratio
    /// and the Cartesian inertia, plus an additional wrench; null-space damping.
    CartesianImpedance {
        /// Set-point orientation.
        rotation: Matrix3<f64>,
        /// Set-point position, m.
        translation: [f64; 3],
        /// Stiffness: x, y, z (N/m), about x, y, z (Nm/rad).
        stiffness: [f64; 6],
        /// Normalised damping, same order.
        damping: [f64; 6],
        /// Additional force, N.
        force: [f64; 3],
        /// Additional moment, Nm.
        moment: [f64; 3],
    },
}

/// The inverse of a symmetric positive definite 7 x 7 matrix through its Cholesky factor
/// `M = L L^T`: `M^-1 = L^-T L^-1`, written out for the fixed size (nalgebra's generic
/// solves cost twice as much here); `None` when `M` is not positive definite.
fn spd_inverse(m: &MassMatrix) -> Option<MassMatrix> {
    let mut l = MassMatrix::zeros();
    for j in 0..N {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        for i in j + 1..N {
            let mut v = m[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / d;
        }
    }
    // L^-1, lower triangular, column by column.
    let mut li = MassMatrix::zeros();
    for j in 0..N {
        li[(j, j)] = 1.0 / l[(j, j)];
        for i in j + 1..N {
            let mut v = 0.0;
            for k in j..i {
                v -= l[(i, k)] * li[(k, j)];
            }
            li[(i, j)] = v / l[(i, i)];
        }
    }
    let mut inv = MassMatrix::zeros();
    for i in 0..N {
        for j in 0..=i {
            let mut v = 0.0;
            for k in i..N {
                v += li[(k, i)] * li[(k, j)];
            }
            inv[(i, j)] = v;
            inv[(j, i)] = v;
        }
    }
    Some(inv)
}

/// The damped null-space projector of a 6 x 7 Jacobian, `P = I - J^T (J J^T + l2 I)^-1 J`.
/// With the Cholesky factor `J J^T + l2 I = L L^T` and `Y = L^-1 J` it is `I - Y^T Y`, which
/// needs one triangular solve and no inverse; `None` when `J J^T + l2 I` is not positive
/// definite (a non-finite Jacobian).
// Index loops over the small fixed-size arrays say the factorisation as it is written.
#[allow(clippy::needless_range_loop)]
fn null_space_projector(j: &SMatrix<f64, 6, N>, l2: f64) -> Option<MassMatrix> {
    // The rows of J, each contiguous.
    let mut rows = [[0.0; N]; 6];
    for (k, column) in j.column_iter().enumerate() {
        for r in 0..6 {
            rows[r][k] = column[r];
        }
    }
    let mut a = [[0.0; 6]; 6];
    for r in 0..6 {
        for c in 0..=r {
            let mut v = if r == c { l2 } else { 0.0 };
            for k in 0..N {
                v += rows[r][k] * rows[c][k];
            }
            a[r][c] = v;
        }
    }
    // In place: the lower triangle of `a` becomes L; `inv_d` holds 1 / L_ii.
    let mut inv_d = [0.0; 6];
    for c in 0..6 {
        let mut d = a[c][c];
        for k in 0..c {
            d -= a[c][k] * a[c][k];
        }
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let d = d.sqrt();
        a[c][c] = d;
        inv_d[c] = 1.0 / d;
        for r in c + 1..6 {
            let mut v = a[r][c];
            for k in 0..c {
                v -= a[r][k] * a[c][k];
            }
            a[r][c] = v * inv_d[c];
        }
    }
    // Y = L^-1 J by forward substitution, all seven columns at once.
    let mut y = [[0.0; N]; 6];
    for r in 0..6 {
        let mut row = rows[r];
        for m in 0..r {
            let l = a[r][m];
            for k in 0..N {
                row[k] -= l * y[m][k];
            }
        }
        for k in 0..N {
            y[r][k] = row[k] * inv_d[r];
        }
    }
    let mut p = MassMatrix::identity();
    for c in 0..N {
        for r in 0..=c {
            let mut v = 0.0;
            for m in 0..6 {
                v += y[m][r] * y[m][c];
            }
            p[(r, c)] -= v;
            if r != c {
                p[(c, r)] -= v;
            }
        }
    }
    Some(p)
}

/// Where `tanh` is 1 in f64: `exp(-2 * 19.1) = 2.6e-17`, below `2^-54`.
const TANH_ONE: f64 = 19.1;

/// `tanh(x)` from one `exp`, `sign(x) (1 - e) / (1 + e)` with `e = exp(-2 |x|)`: a third of
/// libm's `tanh`, which the friction of every joint needs at every sub-step. Within 1e-16
/// of it (absolute; the friction torque is a multiple of it). From `|x| = TANH_ONE` on,
/// `e < 2^-54` and both `1 - e` and `1 + e` round to 1: the result is `sign(x)` exactly,
/// without the `exp`.
fn tanh(x: f64) -> f64 {
    if x.abs() >= TANH_ONE {
        return 1.0f64.copysign(x);
    }
    let e = (-2.0 * x.abs()).exp();
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

/// Smallest eigenvalue of a symmetric 3 x 3 matrix (closed form, Smith 1961).
fn smallest_eigenvalue(a: &Matrix3<f64>) -> f64 {
    let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let q = a.trace() / 3.0;
    let p2 = (a[(0, 0)] - q).powi(2) + (a[(1, 1)] - q).powi(2) + (a[(2, 2)] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if p == 0.0 {
        return q;
    }
    let b = (a - Matrix3::identity() * q) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos()
}

impl SimulatedArm {
    /// An arm at rest at `q0`, holding the flange orientation it has there.
    pub fn new(chain: Chain, limits: JointLimits, params: ArmParams, q0: JointVector) -> Self {
        let orientation = chain.flange(&q0).rotation;
        let kinematics = Kinematics::at(&chain, &q0);
        Self {
            chain,
            limits,
            rng: Rng::new(params.seed),
            moment_rng: Rng::new(params.seed ^ MOMENT_SEED),
            oriented: false,
            params,
            q: q0,
            qd: JointVector::zeros(),
            orientation,
            saturated: false,
            substeps: params.substeps.max(1),
            kinematics,
        }
    }

    /// Makes the orientation [`ArmCommand::Cartesian`] holds the flange's current one. The
    /// hand-over from an [`ArmCommand::Pose`] does this by itself.
    pub fn hold_orientation(&mut self) {
        self.orientation = self.flange_rotation();
    }

    /// True flange orientation.
    pub fn flange_rotation(&self) -> Matrix3<f64> {
        match self.cached() {
            Some(k) => k.frames.poses[N - 1].rotation,
            None => self.chain.flange(&self.q).rotation,
        }
    }

    /// True flange angular velocity, rad/s.
    pub fn angular_velocity(&self) -> Vector3<f64> {
        let j = match self.cached() {
            Some(k) => k.jacobian,
            None => self.chain.jacobian(&self.q),
        };
        j.fixed_rows::<3>(3) * self.qd
    }

    /// The rigid-body model.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Joint positions, rad.
    pub fn q(&self) -> &JointVector {
        &self.q
    }

    /// Joint velocities, rad/s.
    pub fn qd(&self) -> &JointVector {
        &self.qd
    }

    /// The cached kinematics, if they are at the current joint angles.
    fn cached(&self) -> Option<&Kinematics> {
        Some(&self.kinematics).filter(|k| k.q == self.q)
    }

    /// True flange position, m.
    pub fn position(&self) -> Vector3<f64> {
        match self.cached() {
            Some(k) => k.frames.poses[N - 1].translation,
            None => self.chain.flange(&self.q).translation,
        }
    }

    /// True flange velocity, m/s.
    pub fn velocity(&self) -> Vector3<f64> {
        let j = match self.cached() {
            Some(k) => k.jacobian,
            None => self.chain.jacobian(&self.q),
        };
        j.fixed_rows::<3>(0) * self.qd
    }

    /// The measurement of this period, given the true external force `f_h` (N) acting
    /// at the flange.
    pub fn measure(&mut self, f_h: &Vector3<f64>) -> ArmMeasurement {
        self.measure_wrench(f_h, &Vector3::zeros())
    }

    /// The measurement of this period, given the true external force `f_h` (N) and moment
    /// `m_h` (Nm) acting at the flange. The moment's noise has its own generator, so a seed
    /// gives the force the same noise whether or not anyone reads the moment.
    pub fn measure_wrench(&mut self, f_h: &Vector3<f64>, m_h: &Vector3<f64>) -> ArmMeasurement {
        self.refresh_kinematics();
        let noise = Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal())
            * self.params.force_noise;
        let moment_noise = if self.params.moment_noise > 0.0 {
            let r = &mut self.moment_rng;
            Vector3::new(r.normal(), r.normal(), r.normal()) * self.params.moment_noise
        } else {
            Vector3::zeros()
        };
        let k = &self.kinematics;
        let (poses, j) = (&k.frames.poses, &k.jacobian);
        let jv: SMatrix<f64, 3, N> = j.fixed_rows::<3>(0).into_owned();
        let sigma_min = smallest_eigenvalue(&(jv * jv.transpose())).max(0.0).sqrt();
        let reliable = sigma_min >= self.params.singular_threshold;
        let (f_ext_hat, m_ext_hat) = if reliable {
            (
                f_h + Vector3::from(self.params.force_bias) + noise,
                m_h + Vector3::from(self.params.moment_bias) + moment_noise,
            )
        } else {
            (Vector3::zeros(), Vector3::zeros())
        };
        // Lambda = (J_v M^-1 J_v^T)^-1.
        let lambda = k.task_space_inertia(&jv);
        let p = poses[N - 1].translation;
        ArmMeasurement {
            q: self.q,
            qd: self.qd,
            p,
            v: jv * self.qd,
            f_ext_hat,
            rotation: poses[N - 1].rotation,
            w: j.fixed_rows::<3>(3) * self.qd,
            m_ext_hat,
            f_ext_reliable: reliable,
            position_limit: (0..N).any(|i| self.q[i].abs() > self.limits.position[i]),
            velocity_limit: (0..N).any(|i| self.qd[i].abs() > self.limits.velocity[i]),
            torque_saturated: self.saturated,
            lambda,
        }
    }

    /// Joint acceleration at state (q, qd): the KUKA controller's torques (Cartesian force
    /// through `J_v^T`, orientation spring-damper through `J_w^T`, null-space damping; see
    /// [`Frozen`]) saturated at the torque limits, residual friction and the human force.
    /// Gravity is compensated exactly, so only the Coriolis/centrifugal bias remains.
    fn acceleration(
        &self,
        dq: &JointVector,
        qd: &JointVector,
        frozen: &Frozen,
    ) -> (JointVector, bool) {
        // tau = c + A dq + B qd, column by column (the matrices are column-major).
        let (a, b) = (frozen.stiffness.as_slice(), frozen.damping.as_slice());
        let mut tau = [0.0; N];
        tau.copy_from_slice(frozen.command.as_slice());
        for col in 0..N {
            let (x, v) = (dq[col], qd[col]);
            let (a, b) = (&a[col * N..col * N + N], &b[col * N..col * N + N]);
            for r in 0..N {
                tau[r] += a[r] * x + b[r] * v;
            }
        }
        let mut saturated = false;
        let c = self.params.friction_fraction;
        let inv_smoothing = &frozen.inv_smoothing;
        for i in 0..N {
            let limit = self.limits.torque[i];
            if tau[i].abs() > limit {
                tau[i] = tau[i].clamp(-limit, limit);
                saturated = true;
            }
            tau[i] += frozen.external[i]
                - c * (COULOMB[i] * tanh(qd[i] * inv_smoothing[i]) + VISCOUS[i] * qd[i]);
        }
        // M^-1 tau.
        let m_inv = frozen.mass_inverse.as_slice();
        let mut qdd = JointVector::zeros();
        for col in 0..N {
            let t = tau[col];
            let m = &m_inv[col * N..col * N + N];
            for r in 0..N {
                qdd[r] += m[r] * t;
            }
        }
        (qdd, saturated)
    }

    /// Brings the cached kinematics to the current `q`, if they are not there.
    fn refresh_kinematics(&mut self) {
        if self.kinematics.q != self.q {
            self.kinematics.q = self.q;
            self.kinematics.fill(&self.chain);
        }
    }

    /// The period's frozen quantities at the current `q`; the caller has refreshed the
    /// kinematics.
    fn freeze(
        &self,
        command: &ArmCommand,
        (f_h, m_h): (&Vector3<f64>, &Vector3<f64>),
        h: f64,
    ) -> Frozen {
        let k = &self.kinematics;
        let j = &k.jacobian;
        let jv: SMatrix<f64, 3, N> = j.fixed_rows::<3>(0).into_owned();
        let jw: SMatrix<f64, 3, N> = j.fixed_rows::<3>(3).into_owned();
        let flange = &k.frames.poses[N - 1];
        // Null-space damping, -d P qd with P = I - J^T (J J^T + l^2 I)^-1 J.
        let null_damping = || match null_space_projector(j, 1e-6) {
            Some(p) => p * -self.params.null_damping,
            None => MassMatrix::zeros(),
        };
        let (command, stiffness, damping) = match command {
            ArmCommand::Cartesian(f_c) => {
                // Moment -k_r (r0 + J_w dq) - d_r J_w qd through J_w^T.
                let jwtjw = jw.transpose() * jw;
                let r0 = rotation_error(&flange.rotation, &self.orientation);
                (
                    jv.transpose() * f_c - jw.transpose() * r0 * self.params.rot_stiffness,
                    jwtjw * -self.params.rot_stiffness,
                    jwtjw * -self.params.rot_damping + null_damping(),
                )
            }
            ArmCommand::Pose {
                force,
                rotation,
                w_d,
                stiffness,
                damping,
            } => {
                // Moment -k (r0 + J_w dq) - d (J_w qd - omega_d) through J_w^T.
                let jwtjw = jw.transpose() * jw;
                let r0 = rotation_error(&flange.rotation, rotation);
                (
                    jv.transpose() * force + jw.transpose() * (w_d * *damping - r0 * *stiffness),
                    jwtjw * -*stiffness,
                    jwtjw * -*damping + null_damping(),
                )
            }
            ArmCommand::JointImpedance {
                q_d,
                stiffness,
                damping,
                torque,
            } => {
                let mut c = JointVector::from(*torque);
                let (mut a, mut b) = (MassMatrix::zeros(), MassMatrix::zeros());
                for i in 0..N {
                    let m_ii = k.mass_diagonal[i];
                    c[i] += stiffness[i] * (q_d[i] - self.q[i]);
                    a[(i, i)] = -stiffness[i];
                    b[(i, i)] = -2.0 * damping[i] * (stiffness[i] * m_ii).max(0.0).sqrt();
                }
                (c, a, b)
            }
            ArmCommand::CartesianImpedance {
                rotation,
                translation,
                stiffness,
                damping,
                force,
                moment,
            } => {
                let lambda = k.task_space_inertia(&jv);
                let lambda_r = k.task_space_inertia(&jw);
                let r0 = rotation_error(&flange.rotation, rotation);
                let p0 = flange.translation;
                let (mut f, mut m) = (Vector3::from(*force), Vector3::from(*moment));
                let (mut k_lin, mut d_lin) = (Matrix3::zeros(), Matrix3::zeros());
                let (mut k_rot, mut d_rot) = (Matrix3::zeros(), Matrix3::zeros());
                for i in 0..3 {
                    f[i] += stiffness[i] * (translation[i] - p0[i]);
                    m[i] -= stiffness[3 + i] * r0[i];
                    k_lin[(i, i)] = stiffness[i];
                    d_lin[(i, i)] =
                        2.0 * damping[i] * (stiffness[i] * lambda[(i, i)]).max(0.0).sqrt();
                    k_rot[(i, i)] = stiffness[3 + i];
                    // Rotational damping from the same ratio and the rotational inertia
                    // `(J_w M^-1 J_w^T)^-1`, as the translational one.
                    d_rot[(i, i)] = 2.0
                        * damping[3 + i]
                        * (stiffness[3 + i] * lambda_r[(i, i)]).max(0.0).sqrt();
                }
                (
                    jv.transpose() * f + jw.transpose() * m,
                    -(jv.transpose() * k_lin * jv + jw.transpose() * k_rot * jw),
                    -(jv.transpose() * d_lin * jv + jw.transpose() * d_rot * jw) + null_damping(),
                )
            }
        };
        let mass_inverse = k.mass_inverse.unwrap_or_else(MassMatrix::zeros);
        // The smoothed Coulomb friction is a damper of slope `c C_i / s` near rest, taken
        // explicitly at each sub-step: it stays stable while `slope h (M^-1)_ii < 1`. The
        // lightest joint (A6, the flange's roll, 7e-5 kg m^2) needs about 0.5 rad/s where the
        // others keep `friction_smoothing`; with 0.02 it chattered at the sub-step rate, at
        // 0.4 rad/s, which the flange's position did not show but its angular velocity did.
        let friction = self.params.friction_fraction;
        let inv_smoothing = std::array::from_fn(|i| {
            let stable = friction * COULOMB[i] * h * mass_inverse[(i, i)];
            1.0 / self.params.friction_smoothing.max(stable)
        });
        Frozen {
            mass_inverse,
            inv_smoothing,
            command,
            stiffness,
            damping,
            external: jv.transpose() * f_h + jw.transpose() * m_h
                - self.chain.coriolis_torques_at(&k.frames, &self.qd),
        }
    }

    /// Advances by `dt` (s) under the commanded force `f_c` and the human force `f_h`
    /// (N, base frame, at the flange), both held over the period. Semi-implicit
    /// (symplectic) Euler in `substeps` pieces: stable for the wrist's stiff, damped
    /// rotational mode where explicit schemes of the same cost are not, and free of the
    /// energy drift of explicit Euler.
    pub fn step(&mut self, f_c: &Vector3<f64>, f_h: &Vector3<f64>, dt: f64) {
        self.step_command(&ArmCommand::Cartesian(*f_c), f_h, dt);
    }

    /// Advances by `dt` under a joint-level or Cartesian-impedance command as KUKA's
    /// controller executes it (evaluated at every sub-step, gravity compensated), and the
    /// human force `f_h`.
    pub fn step_command(&mut self, command: &ArmCommand, f_h: &Vector3<f64>, dt: f64) {
        self.step_wrench(command, f_h, &Vector3::zeros(), dt);
    }

    /// [`SimulatedArm::step_command`] with a human moment `m_h` (Nm, base frame, at the
    /// flange) beside the force.
    pub fn step_wrench(
        &mut self,
        command: &ArmCommand,
        f_h: &Vector3<f64>,
        m_h: &Vector3<f64>,
        dt: f64,
    ) {
        let h = dt / self.substeps as f64;
        self.refresh_kinematics();
        let oriented = matches!(command, ArmCommand::Pose { .. });
        if std::mem::replace(&mut self.oriented, oriented) && !oriented {
            self.hold_orientation();
        }
        let frozen = self.freeze(command, (f_h, m_h), h);
        let q0 = self.q;
        let mut saturated = false;
        for _ in 0..self.substeps {
            let (a, sat) = self.acceleration(&(self.q - q0), &self.qd, &frozen);
            self.qd += a * h;
            self.q += self.qd * h;
            saturated |= sat;
        }
        self.saturated = saturated;
        // The next period's state, measurement and frozen quantities are all at this `q`.
        self.refresh_kinematics();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spd_inverse_inverts_and_refuses_what_is_not_positive_definite() {
        let chain = crate::lwr4::isir();
        let m = chain.mass_matrix(&JointVector::from([0.3, 0.6, -0.2, -1.4, 0.5, 0.7, 0.1]));
        let inv = spd_inverse(&m).unwrap();
        let reference = m.try_inverse().unwrap();
        assert!((inv - reference).norm() < 1e-9 * reference.norm());
        assert!((inv * m - MassMatrix::identity()).norm() < 1e-9);
        let mut indefinite = m;
        indefinite[(3, 3)] = -1.0;
        assert!(spd_inverse(&indefinite).is_none());
        assert!(spd_inverse(&MassMatrix::from_element(f64::NAN)).is_none());
    }

    #[test]
    fn the_null_space_projector_is_the_damped_pseudo_inverse_s() {
        let chain = crate::lwr4::isir();
        let j = chain.jacobian(&JointVector::from([0.3, 0.6, -0.2, -1.4, 0.5, 0.7, 0.1]));
        let p = null_space_projector(&j, 1e-6).unwrap();
        let jjt: nalgebra::Matrix6<f64> = j * j.transpose() + nalgebra::Matrix6::identity() * 1e-6;
        let reference = MassMatrix::identity() - j.transpose() * jjt.try_inverse().unwrap() * j;
        assert!((p - reference).norm() < 1e-9, "{p} vs {reference}");
        // What the arm's task cannot see: J P is zero and P idempotent, up to the damping.
        assert!((j * p).norm() < 1e-3, "{}", (j * p).norm());
        assert!((p * p - p).norm() < 1e-3, "{}", (p * p - p).norm());
        // The undamped limit is the rank-one projector on J's null vector.
        let exact = null_space_projector(&j, 0.0).unwrap();
        assert!((exact.trace() - 1.0).abs() < 1e-9 && (j * exact).norm() < 1e-9);
        assert!(null_space_projector(&SMatrix::from_element(f64::NAN), 1e-6).is_none());
    }

    #[test]
    fn tanh_from_exp_is_libm_s_within_rounding() {
        for i in -8000..=8000 {
            let x = f64::from(i) * 5e-3;
            assert!(
                (tanh(x) - x.tanh()).abs() < 4e-16,
                "{x}: {} {}",
                tanh(x),
                x.tanh()
            );
        }
        for x in [TANH_ONE, 19.5, 25.0, 1e300, f64::INFINITY] {
            assert_eq!(tanh(x), x.tanh(), "{x}");
            assert_eq!(tanh(-x), (-x).tanh(), "{x}");
        }
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(1e3), 1.0);
        assert_eq!(tanh(-1e3), -1.0);
        assert!(tanh(f64::NAN).is_nan());
    }

    #[test]
    fn closed_form_eigenvalue_matches_the_iterative_one() {
        let m = Matrix3::new(2.0, 0.3, -0.1, 0.3, 1.5, 0.2, -0.1, 0.2, 0.4);
        let expected = m.symmetric_eigenvalues().min();
        assert!((smallest_eigenvalue(&m) - expected).abs() < 1e-12);
        assert_eq!(smallest_eigenvalue(&Matrix3::identity()), 1.0);
    }
}
