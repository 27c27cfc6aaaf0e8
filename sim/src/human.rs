//! A virtual person who grasps the end-effector, guides it along an intended path, and
//! lets go.

use control::quat_error;
use nalgebra::{UnitQuaternion, Vector3};

/// How the hand behaves. Defaults are those of a relaxed adult hand guiding a light
/// load (an order of magnitude; tune per scenario).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandParams {
    /// Hand stiffness towards the intended position. Unit: N/m. Default 400.
    pub stiffness: f64,
    /// Hand damping towards the intended velocity. Unit: N s/m. Default 40.
    pub damping: f64,
    /// The largest force the person applies. Unit: N. Default 100.
    pub max_force: f64,
    /// Duration of the smooth grasp onset. Unit: s. Default 0.3.
    pub onset: f64,
    /// Duration of the smooth release. Unit: s. Default 0.3.
    pub release: f64,
}

impl Default for HandParams {
    fn default() -> Self {
        Self {
            stiffness: 400.0,
            damping: 40.0,
            max_force: 100.0,
            onset: 0.3,
            release: 0.3,
        }
    }
}

/// Where the person wants the end-effector at time t: position (m) and velocity (m/s).
///
/// Any `Fn(f64) -> (Vector3, Vector3)` is an intention: a hold is a constant position, a
/// faster user is the learned path with time scaled, a repair is the path plus a detour.
pub trait Intention {
    /// Intended position and velocity at time `t` (s).
    fn at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>);
}

impl<F: Fn(f64) -> (Vector3<f64>, Vector3<f64>)> Intention for F {
    fn at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        self(t)
    }
}

/// A hand as a spring-damper pulling the end-effector towards an intended motion,
/// engaged between `grasp` and `release` with C1-smooth onset and release, and limited to
/// `max_force`:
///
/// ```text
/// F_h = s(t) sat( K_h (p_i(t) - p) + D_h (v_i(t) - v) ),   s: 0 -> 1 -> 0
/// ```
#[derive(Debug, Clone)]
pub struct VirtualHuman<I> {
    params: HandParams,
    grasp: f64,
    release: f64,
    intention: I,
}

fn smoothstep(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// How firmly a hand that grasps at `grasp` over `onset` and has let go at `release` after
/// letting go over `letting_go` holds at `t`, in [0, 1] (s throughout).
fn engagement(t: f64, (grasp, onset): (f64, f64), (release, letting_go): (f64, f64)) -> f64 {
    let on = smoothstep((t - grasp) / onset.max(1e-9));
    let off = smoothstep((release - t) / letting_go.max(1e-9));
    on.min(off)
}

impl<I: Intention> VirtualHuman<I> {
    /// A person who grasps at `grasp` (s) and has let go completely at `release` (s).
    pub fn new(params: HandParams, grasp: f64, release: f64, intention: I) -> Self {
        Self {
            params,
            grasp,
            release,
            intention,
        }
    }

    /// How firmly the hand holds at `t`, in [0, 1].
    pub fn engagement(&self, t: f64) -> f64 {
        let p = &self.params;
        engagement(t, (self.grasp, p.onset), (self.release, p.release))
    }

    /// The force (N, base frame) the hand applies at time `t` to an end-effector at `p` (m)
    /// moving at `v` (m/s).
    pub fn force(&self, t: f64, p: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        let s = self.engagement(t);
        if s == 0.0 {
            return Vector3::zeros();
        }
        let (p_i, v_i) = self.intention.at(t);
        let f = (p_i - p) * self.params.stiffness + (v_i - v) * self.params.damping;
        let n = f.norm();
        let f = if n > self.params.max_force {
            f * (self.params.max_force / n)
        } else {
            f
        };
        f * s
    }
}

/// How a wrist twists a tool: the hand's rotational spring-damper, the translational
/// [`HandParams`] seen at a 10 cm lever (stiffness times 0.01 m^2/rad), with a damping low
/// enough for the flange's light roll (7e-5 kg m^2) sampled at 1 kHz (`d T / I < 1`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WristParams {
    /// Towards the intended orientation. Unit: Nm/rad. Default 4.
    pub stiffness: f64,
    /// Towards the intended angular velocity. Unit: Nm s/rad. Default 0.05.
    pub damping: f64,
    /// The largest moment the person applies. Unit: Nm. Default 10.
    pub max_moment: f64,
    /// Duration of the smooth grasp onset. Unit: s. Default 0.3.
    pub onset: f64,
    /// Duration of the smooth release. Unit: s. Default 0.3.
    pub release: f64,
}

impl Default for WristParams {
    fn default() -> Self {
        Self {
            stiffness: 4.0,
            damping: 0.05,
            max_moment: 10.0,
            onset: 0.3,
            release: 0.3,
        }
    }
}

/// A hand that twists the end-effector towards an intended orientation between `grasp` and
/// `release`, as [`VirtualHuman`] pushes it towards an intended position:
///
/// ```text
/// M_h = s(t) sat( K_w log(q_i(t) conj(q)) + D_w (omega_i(t) - omega) )
/// ```
#[derive(Debug, Clone)]
pub struct VirtualWrist<I> {
    params: WristParams,
    grasp: f64,
    release: f64,
    intention: I,
}

impl<I: Fn(f64) -> (UnitQuaternion<f64>, Vector3<f64>)> VirtualWrist<I> {
    /// A wrist that grasps at `grasp` (s) and has let go completely at `release` (s);
    /// `intention(t)` is the intended orientation and angular velocity (rad/s).
    pub fn new(params: WristParams, grasp: f64, release: f64, intention: I) -> Self {
        Self {
            params,
            grasp,
            release,
            intention,
        }
    }

    /// How firmly the hand holds at `t`, in [0, 1].
    pub fn engagement(&self, t: f64) -> f64 {
        let p = &self.params;
        engagement(t, (self.grasp, p.onset), (self.release, p.release))
    }

    /// The moment (Nm, base frame) at time `t` on an end-effector at orientation `q`
    /// turning at `w` (rad/s).
    pub fn moment(&self, t: f64, q: &UnitQuaternion<f64>, w: &Vector3<f64>) -> Vector3<f64> {
        let s = self.engagement(t);
        if s == 0.0 {
            return Vector3::zeros();
        }
        let (q_i, w_i) = (self.intention)(t);
        let m = quat_error(&q_i, q) * self.params.stiffness + (w_i - w) * self.params.damping;
        let n = m.norm();
        let m = if n > self.params.max_moment {
            m * (self.params.max_moment / n)
        } else {
            m
        };
        m * s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hold_at(x: f64) -> impl Fn(f64) -> (Vector3<f64>, Vector3<f64>) {
        move |_| (Vector3::new(x, 0.0, 0.0), Vector3::zeros())
    }

    #[test]
    fn no_force_outside_the_grasp_and_a_smooth_onset() {
        let h = VirtualHuman::new(HandParams::default(), 1.0, 3.0, hold_at(0.1));
        let p = Vector3::zeros();
        let v = Vector3::zeros();
        assert_eq!(h.force(0.99, &p, &v), Vector3::zeros());
        assert_eq!(h.force(3.01, &p, &v), Vector3::zeros());
        assert!((h.force(2.0, &p, &v) - Vector3::new(40.0, 0.0, 0.0)).norm() < 1e-12);
        // Continuous at the start of the onset and at the end of the release.
        assert!(h.force(1.001, &p, &v).norm() < 1e-2);
        assert!(h.force(2.999, &p, &v).norm() < 1e-2);
        let mid = h.force(1.15, &p, &v).x;
        assert!(
            (mid - 20.0).abs() < 1e-9,
            "half engaged at half the onset: {mid}"
        );
    }

    #[test]
    fn force_is_limited_and_points_at_the_intention() {
        let h = VirtualHuman::new(HandParams::default(), 0.0, 10.0, hold_at(5.0));
        let f = h.force(5.0, &Vector3::zeros(), &Vector3::zeros());
        assert!((f.norm() - 100.0).abs() < 1e-9);
        assert!(f.x > 0.0 && f.y == 0.0);
        // Damping resists moving away from the intended velocity.
        let h = VirtualHuman::new(HandParams::default(), 0.0, 10.0, hold_at(0.0));
        let f = h.force(5.0, &Vector3::zeros(), &Vector3::new(0.0, 1.0, 0.0));
        assert!((f - Vector3::new(0.0, -40.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn a_faster_user_follows_the_path_with_scaled_time() {
        let path = |t: f64| Vector3::new(0.1 * t, 0.0, 0.0);
        let faster = move |t: f64| (path(1.5 * t), Vector3::new(0.15, 0.0, 0.0));
        let h = VirtualHuman::new(HandParams::default(), 0.0, 100.0, faster);
        // At the intended state the hand applies nothing.
        assert!(
            h.force(
                2.0,
                &Vector3::new(0.3, 0.0, 0.0),
                &Vector3::new(0.15, 0.0, 0.0)
            )
            .norm()
                < 1e-12
        );
        // Lagging behind it, the hand pushes forward.
        assert!(
            h.force(
                2.0,
                &Vector3::new(0.2, 0.0, 0.0),
                &Vector3::new(0.1, 0.0, 0.0)
            )
            .x > 0.0
        );
    }

    #[test]
    fn a_wrist_twists_towards_its_intention_and_lets_go() {
        let start = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0);
        let turned = UnitQuaternion::from_scaled_axis(Vector3::z() * 0.2) * start;
        let w = VirtualWrist::new(WristParams::default(), 1.0, 3.0, move |_| {
            (turned, Vector3::zeros())
        });
        assert_eq!(w.moment(0.5, &start, &Vector3::zeros()), Vector3::zeros());
        assert_eq!(w.moment(3.5, &start, &Vector3::zeros()), Vector3::zeros());
        // 0.2 rad short about z: 4 Nm/rad of it, about z.
        let m = w.moment(2.0, &start, &Vector3::zeros());
        assert!((m - Vector3::new(0.0, 0.0, 0.8)).norm() < 1e-12, "{m}");
        // Damping resists turning away from the intended rate; the moment is capped.
        let m = w.moment(2.0, &turned, &Vector3::new(1.0, 0.0, 0.0));
        assert!((m - Vector3::new(-0.05, 0.0, 0.0)).norm() < 1e-12, "{m}");
        let far = UnitQuaternion::from_scaled_axis(Vector3::z() * -3.0) * turned;
        assert!((w.moment(2.0, &far, &Vector3::zeros()).norm() - 10.0).abs() < 1e-9);
    }
}
