//! The remote operator's port: what reaches the arm of a force an operator sends over the
//! network, whatever the network's delay (docs/control.md, "The remote operator").
//!
//! Two regimes. **Idle**, the operator jogs: the held set-point moves with the admittance
//! `p_s_dot = f_o / d_j` (at most `max_jog_speed`), and the hold is an impedance about the
//! moving set-point, which is a reference moved from outside, as the DMP's is. **During a
//! cycle**, the operator's force acts as a second human's: it is added to the commanded
//! force and to the force the stiffness and duration laws see. That force is a source the
//! paper's tank never saw, so it is metered by a tank of its own, `p_o`:
//!
//! ```text
//! p_o_dot = eta e_dot^T D_d e_dot - alpha f_o^T e_dot,    0 <= p_o <= budget
//! ```
//!
//! with `alpha` in [0, 1] the share of `f_o` applied: 1 while the tank can pay, less when it
//! cannot. The first term takes a share `eta <= 1/2` of the damping's dissipation, out of the
//! half (26) leaves over ([`refill_share`]); with it, `W = V + p_o` obeys
//! `W_dot <= F_p^T e_dot`: the arm stays passive towards the person at the robot whatever the
//! operator sends, and however late.

use serde::{Deserialize, Serialize};

use crate::ParamError;
use crate::Vec3;
use crate::error::{Range, check};

/// The operator's limits and the jog's admittance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TeleopParams {
    /// Largest operator force; a larger one is scaled down to it. Unit: N. Range (0, 140]
    /// (the supervisor's external-force limit). Default 40.
    pub max_force: f64,
    /// Deadman: with no new sample for this long the force ramps to zero. Unit: s. Range
    /// (0, 1]. Default 0.1.
    pub deadman: f64,
    /// The ramp to zero after the deadman. Unit: s. Range (0, 1]. Default 0.05.
    pub ramp: f64,
    /// The jog's admittance damping `d_j`: idle, the set-point moves at `f_o / d_j`. Unit:
    /// N s/m. Range [10, 1e4]. Default 200 (20 N jog at 0.1 m/s).
    pub jog_damping: f64,
    /// Largest jog speed. Unit: m/s. Range (0, 0.25] (the reduced speed of hand guiding).
    /// Default 0.15.
    pub max_jog_speed: f64,
    /// The jog's leash: the idle set-point never leads the measured pose along the jog by
    /// more than this (nor by more than the operator's own force over the hold's stiffness),
    /// so the jog presses on an obstacle with at most the hold's stiffness times it. Unit: m. Range
    /// (0, 0.05]. Default 0.015: 30 N at the idle hold's 2010 N/m, under the 40 N cap, and
    /// above the lead of a free jog (about `v / omega`, 7 mm at 0.15 m/s), so it binds only
    /// against an obstacle.
    pub jog_lead: f64,
    /// The operator tank's content at the start of each cycle, and its capacity. Unit: J.
    /// Range (0, 100]. Default 10.
    pub budget: f64,
    /// During a cycle the operator's force fades out with the arm's speed, linearly from this
    /// speed. Unit: m/s. Range (0, fade_to). Default 0.15.
    pub fade_from: f64,
    /// ... to nothing at this speed (below the supervisor's 0.5 m/s). Unit: m/s. Range
    /// (fade_from, 0.5]. Default 0.25.
    pub fade_to: f64,
    /// A sample older than this when it arrives (its stamp against the bridge's wall clock)
    /// is stale and dropped where it arrives. Unit: s. Range (0, 10]. Default 0.25.
    pub max_age: f64,
}

impl Default for TeleopParams {
    fn default() -> Self {
        Self {
            max_force: 40.0,
            deadman: 0.1,
            ramp: 0.05,
            jog_damping: 200.0,
            max_jog_speed: 0.15,
            jog_lead: 0.015,
            budget: 10.0,
            fade_from: 0.15,
            fade_to: 0.25,
            max_age: 0.25,
        }
    }
}

impl TeleopParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check(
            "teleop.max_force",
            self.max_force,
            Range::open_closed(0.0, 140.0),
        )?;
        check("teleop.deadman", self.deadman, Range::open_closed(0.0, 1.0))?;
        check("teleop.ramp", self.ramp, Range::open_closed(0.0, 1.0))?;
        check(
            "teleop.jog_damping",
            self.jog_damping,
            Range::closed(10.0, 1e4),
        )?;
        check(
            "teleop.max_jog_speed",
            self.max_jog_speed,
            Range::open_closed(0.0, 0.25),
        )?;
        check(
            "teleop.jog_lead",
            self.jog_lead,
            Range::open_closed(0.0, 0.05),
        )?;
        check("teleop.budget", self.budget, Range::open_closed(0.0, 100.0))?;
        check(
            "teleop.max_age",
            self.max_age,
            Range::open_closed(0.0, 10.0),
        )?;
        check("teleop.fade_to", self.fade_to, Range::open_closed(0.0, 0.5))?;
        check(
            "teleop.fade_from",
            self.fade_from,
            Range::open(0.0, self.fade_to),
        )?;
        Ok(())
    }
}

/// The operator's newest sample as the loop sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorInput {
    /// The force the operator asks for. Unit: N, base frame.
    pub force: Vec3,
    /// Time since the sample arrived, on the bridge's clock. Unit: s.
    pub age: f64,
}

/// What the operator's port did this period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TeleopFlow {
    /// The force after the deadman and the cap. Unit: N.
    pub requested: Vec3,
    /// The force applied to the arm (a cycle) or driving the jog (idle). Unit: N.
    pub applied: Vec3,
    /// `alpha`, the share of the requested force applied (the speed fade and the tank).
    pub alpha: f64,
    /// `alpha f_o^T e_dot`, the power the operator put into the error dynamics. Unit: W.
    pub power: f64,
    /// The operator tank after the period. Unit: J.
    pub tank: f64,
}

/// The operator's port: the deadman, the cap, the jog's admittance and the operator tank.
#[derive(Debug, Clone)]
pub struct Teleop {
    params: TeleopParams,
    tank: f64,
    /// What a period's exact cost exceeded the tank by, J: repaid from the refill before the
    /// operator's force acts again, so that nothing is injected unpaid.
    debt: f64,
    /// The force applied over the period that ends at the next [`Teleop::book`], and what
    /// [`Teleop::meter`] charged for it, J.
    pending: Option<(Vec3, f64)>,
    /// The same for the period [`Teleop::meter`] just began (it ends a booking later).
    next: Option<(Vec3, f64)>,
    /// The error `e` at the last booking.
    last_e: Option<Vec3>,
    /// The force [`Teleop::shape`] let through last period.
    shaped: Vec3,
}

impl Teleop {
    /// A port with a full tank.
    pub fn new(params: TeleopParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self {
            params,
            tank: params.budget,
            debt: 0.0,
            pending: None,
            next: None,
            last_e: None,
            shaped: Vec3::zeros(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &TeleopParams {
        &self.params
    }

    /// The operator tank's content. Unit: J.
    pub fn tank(&self) -> f64 {
        self.tank
    }

    /// The energy the port holds for the storage function: the tank less its debt. Unit: J.
    pub fn stored(&self) -> f64 {
        self.tank - self.debt
    }

    /// Fills the tank to its budget (at the start of a cycle, as the paper's tank restarts
    /// from `p_t(0)`).
    pub fn refill(&mut self) {
        self.tank = self.params.budget;
        self.debt = 0.0;
        self.pending = None;
        self.next = None;
        self.last_e = None;
    }

    /// The force the operator asks for after the deadman (full up to `deadman` after the
    /// sample arrived, then a linear ramp to zero over `ramp`) and the cap (the norm scaled
    /// down to `max_force`). Zero for a non-finite force or age.
    pub fn requested(&self, input: &OperatorInput) -> Vec3 {
        let p = &self.params;
        if !(input.force.iter().all(|c| c.is_finite()) && input.age.is_finite()) {
            return Vec3::zeros();
        }
        let gain = ((p.deadman + p.ramp - input.age.max(0.0)) / p.ramp).clamp(0.0, 1.0);
        let f = input.force * gain;
        let n = f.norm();
        if n > p.max_force {
            f * (p.max_force / n)
        } else {
            f
        }
    }

    /// The force the port lets through this period: `requested` (see [`Teleop::requested`]),
    /// changed by at most `max_force / ramp * dt` from the last period's, so it rises from
    /// nothing to the cap, and falls back, over `ramp` at the fastest (50 ms by default).
    /// Why: in torque mode the flange's force acts through a soft orientation hold, and a
    /// step of it whips the wrist. A 40 N step across the path drove the simulated LWR4+'s
    /// joint 6 past its 184 deg/s limit within 6 ms, and the KRC fell back to monitor mode
    /// (tests/bridge_fri.rs). A non-finite or non-positive `dt` lets nothing through.
    pub fn shape(&mut self, requested: &Vec3, dt: f64) -> Vec3 {
        let p = &self.params;
        if !(dt.is_finite() && dt > 0.0 && requested.iter().all(|c| c.is_finite())) {
            self.shaped = Vec3::zeros();
            return self.shaped;
        }
        let step = p.max_force / p.ramp * dt;
        let change = requested - self.shaped;
        let n = change.norm();
        self.shaped += if n > step {
            change * (step / n)
        } else {
            change
        };
        self.shaped
    }

    /// Idle: the set-point's velocity for a requested force, `f / jog_damping`, at most
    /// `max_jog_speed`.
    pub fn jog_velocity(&self, requested: &Vec3) -> Vec3 {
        let v = requested / self.params.jog_damping;
        let n = v.norm();
        if n > self.params.max_jog_speed {
            v * (self.params.max_jog_speed / n)
        } else {
            v
        }
    }

    /// During a cycle: meters the requested force through the operator tank. `v` is the
    /// arm's velocity, `e_dot` the error velocity `p_dot - p_d_dot`, `d_d` the damping's
    /// diagonal, `dt` the period. The force fades with the arm's speed, then the tank pays
    /// `f^T e_dot dt` if it can; if it cannot, the share it can pay is applied. A force that
    /// takes energy out of the error dynamics (`f^T e_dot < 0`) fills the tank, up to its
    /// budget.
    pub fn meter(
        &mut self,
        requested: &Vec3,
        v: &Vec3,
        e_dot: &Vec3,
        d_d: &[f64; 3],
        stiffness: f64,
        dt: f64,
    ) -> TeleopFlow {
        let p = &self.params;
        let speed = v.norm();
        let mut alpha = if speed.is_finite() {
            ((p.fade_to - speed) / (p.fade_to - p.fade_from)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let dissipation: f64 = (0..3).map(|i| d_d[i] * e_dot[i] * e_dot[i]).sum();
        let share = refill_share(d_d, stiffness, dt);
        let refill = if dissipation.is_finite() && dt.is_finite() && dt > 0.0 {
            share * dissipation * dt
        } else {
            0.0
        };
        // A debt is repaid first, from the tank and this period's refill.
        let funds = self.tank + refill;
        let repaid = self.debt.min(funds);
        self.debt -= repaid;
        let available = funds - repaid;
        let full = requested.dot(e_dot) * dt;
        if !full.is_finite() {
            alpha = 0.0;
        } else if alpha * full > available {
            // full > 0 here: pay exactly what the tank holds.
            alpha = (available / full).clamp(0.0, alpha);
            while alpha > 0.0 && alpha * full > available {
                alpha = alpha.next_down();
            }
        }
        let spent = if full.is_finite() { alpha * full } else { 0.0 };
        self.tank = (available - spent).clamp(0.0, p.budget);
        self.next = Some((requested * alpha, spent));
        TeleopFlow {
            requested: *requested,
            applied: requested * alpha,
            alpha,
            power: if dt > 0.0 { spent / dt } else { 0.0 },
            tank: self.tank,
        }
    }
}

/// The share of the damping's dissipation `e_dot^T D_d e_dot` the operator tank may take.
/// (26) leaves half of it over, in continuous time. Sampled at `dt` with a zero-order hold, a
/// spring of stiffness `k` costs about `k dt / 2` of the damping (Colgate and Schenkel,
/// 1997): that much less, so the paper's tank and this one together never take more than
/// the arm dissipates. Zero when the damping has no margin left.
pub fn refill_share(d_d: &[f64; 3], stiffness: f64, dt: f64) -> f64 {
    let d_min = d_d.iter().copied().fold(f64::INFINITY, f64::min);
    let share = 0.5 - stiffness * dt / (2.0 * d_min);
    if share.is_finite() {
        share.clamp(0.0, 0.5)
    } else {
        0.0
    }
}

impl Teleop {
    /// Books the period that just ended at its exact cost, once the error `e = p - p_d` at
    /// its end is known (call it after each period's controller step, with that step's
    /// `e`: it settles the previous period's force, metered a period earlier).
    /// [`Teleop::meter`] charged a prediction, `f^T e_dot dt` with the velocity at the period's start; the force held
    /// over the period did `f^T (e - e_prev)`, which replaces it. (An accelerating arm does
    /// more work over a period than its starting velocity says: the prediction alone let a
    /// 40 N push inject 20 % more than it paid.)
    pub fn book(&mut self, e: &Vec3) {
        if let (Some((f, charged)), Some(e0)) = (self.pending.take(), self.last_e) {
            let exact = f.dot(&(e - e0));
            if exact.is_finite() {
                let after = self.tank + charged - exact;
                if after < 0.0 {
                    self.debt += -after;
                }
                self.tank = after.clamp(0.0, self.params.budget);
            }
        }
        self.pending = self.next.take();
        self.last_e = e.iter().all(|c| c.is_finite()).then_some(*e);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn port() -> Teleop {
        Teleop::new(TeleopParams::default()).unwrap()
    }

    #[test]
    fn the_deadman_holds_then_ramps_to_zero() {
        let t = port();
        let f = |age| {
            t.requested(&OperatorInput {
                force: Vec3::new(20.0, 0.0, 0.0),
                age,
            })
            .x
        };
        assert_eq!(f(0.0), 20.0);
        assert_eq!(f(0.1), 20.0);
        assert!((f(0.125) - 10.0).abs() < 1e-9);
        assert!(f(0.15).abs() < 1e-9);
        assert_eq!(f(0.2), 0.0);
        assert_eq!(f(f64::INFINITY), 0.0);
    }

    #[test]
    fn the_force_rises_and_falls_at_most_at_the_caps_rate() {
        let mut t = port();
        let push = Vec3::new(0.0, 100.0, 0.0);
        let asked = t.requested(&OperatorInput {
            force: push,
            age: 0.0,
        });
        // 40 N over the 50 ms ramp: 0.8 N per 1 ms period, up and down.
        let mut last = Vec3::zeros();
        for i in 1..=60 {
            let f = t.shape(&asked, 1e-3);
            let expected = (0.8 * f64::from(i)).min(40.0);
            assert!(
                (f.y - expected).abs() < 1e-9 && f.x == 0.0,
                "period {i}: {f:?}"
            );
            assert!((f - last).norm() <= 0.8 + 1e-12);
            last = f;
        }
        for i in 1..=60 {
            let f = t.shape(&Vec3::zeros(), 1e-3);
            assert!(
                (f.y - (40.0 - 0.8 * f64::from(i)).max(0.0)).abs() < 1e-9,
                "period {i}"
            );
        }
        // A small change passes at once; a broken period lets nothing through.
        assert_eq!(
            t.shape(&Vec3::new(0.5, 0.0, 0.0), 1e-3),
            Vec3::new(0.5, 0.0, 0.0)
        );
        assert_eq!(t.shape(&Vec3::new(0.5, 0.0, 0.0), f64::NAN), Vec3::zeros());
        assert_eq!(t.shape(&Vec3::new(f64::NAN, 0.0, 0.0), 1e-3), Vec3::zeros());
    }

    #[test]
    fn the_cap_scales_the_norm() {
        let f = port().requested(&OperatorInput {
            force: Vec3::new(60.0, 80.0, 0.0),
            age: 0.0,
        });
        assert!((f.norm() - 40.0).abs() < 1e-9);
        assert!((f.x / f.y - 0.75).abs() < 1e-12, "the direction is kept");
        let nan = port().requested(&OperatorInput {
            force: Vec3::new(f64::NAN, 0.0, 0.0),
            age: 0.0,
        });
        assert_eq!(nan, Vec3::zeros());
    }

    #[test]
    fn the_jog_is_an_admittance_with_a_speed_limit() {
        let t = port();
        assert!((t.jog_velocity(&Vec3::new(20.0, 0.0, 0.0)).x - 0.1).abs() < 1e-12);
        assert!((t.jog_velocity(&Vec3::new(0.0, 40.0, 0.0)).norm() - 0.15).abs() < 1e-12);
    }

    #[test]
    fn an_empty_tank_applies_only_what_it_can_pay() {
        let mut t = Teleop::new(TeleopParams {
            budget: 0.01,
            ..TeleopParams::default()
        })
        .unwrap();
        let f = Vec3::new(20.0, 0.0, 0.0);
        let e_dot = Vec3::new(0.1, 0.0, 0.0);
        let mut paid = 0.0;
        for _ in 0..100 {
            let flow = t.meter(&f, &e_dot, &e_dot, &[25.0; 3], 0.0, 1e-3);
            paid += flow.power * 1e-3;
            assert!(flow.tank >= 0.0 && flow.tank <= 0.01);
        }
        // 100 ms at 2 W would be 0.2 J; the tank held 0.01 J and refilled 0.5 * 25 * 0.01 W.
        let refilled = 0.5 * 25.0 * 0.01 * 0.1;
        assert!(paid <= 0.01 + refilled + 1e-12, "{paid}");
        assert!(paid > 0.01, "{paid}");
        // Absorbing fills it again.
        let flow = t.meter(&-f, &e_dot, &e_dot, &[25.0; 3], 0.0, 1e-3);
        assert_eq!(flow.alpha, 1.0);
        assert!(flow.tank > 0.0);
    }

    #[test]
    fn the_force_fades_with_the_arms_speed() {
        let mut t = port();
        let f = Vec3::new(20.0, 0.0, 0.0);
        let z = Vec3::zeros();
        assert_eq!(
            t.meter(&f, &Vec3::new(0.1, 0.0, 0.0), &z, &[25.0; 3], 0.0, 1e-3)
                .alpha,
            1.0
        );
        let half = t
            .meter(&f, &Vec3::new(0.2, 0.0, 0.0), &z, &[25.0; 3], 0.0, 1e-3)
            .alpha;
        assert!((half - 0.5).abs() < 1e-9, "{half}");
        assert_eq!(
            t.meter(&f, &Vec3::new(0.3, 0.0, 0.0), &z, &[25.0; 3], 0.0, 1e-3)
                .alpha,
            0.0
        );
    }

    #[test]
    fn parameters_are_checked() {
        let e = Teleop::new(TeleopParams {
            max_force: 500.0,
            ..TeleopParams::default()
        })
        .unwrap_err();
        assert_eq!(e.field, "teleop.max_force");
        let e = Teleop::new(TeleopParams {
            fade_from: 0.3,
            ..TeleopParams::default()
        })
        .unwrap_err();
        assert_eq!(e.field, "teleop.fade_from");
    }
}
