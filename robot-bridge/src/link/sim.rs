//! The in-process LWR4+ simulator as a [`RobotLink`], paced on the monotonic clock or on a
//! virtual one, with the virtual force a browser applies to its end-effector.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use control::{CartesianModel, PoseInput, Vec3};
use nalgebra::Matrix3;
use sim::{ArmCommand, ArmParams, SimulatedArm, home, isir, limits_set_a, quaternion};

use super::clock::{sleep_until, wall_clock_ns};
use super::{InjectedFault, LinkError, LinkStatus, Period, RobotLink, limit_torques};
use crate::core::{RobotState, StepOutput};
use crate::seqlock::SeqCell;
use crate::supervisor::JointObservation;

/// A force a browser applies to the simulated end-effector; it expires unless refreshed.
/// Written by one thread, read by the loop, without locks.
#[derive(Debug, Default)]
pub struct VirtualForce {
    /// x, y, z (f64 bits) and the expiry (ns since the link started).
    cell: SeqCell<4>,
    now_ns: AtomicU64,
}

impl VirtualForce {
    /// Sets the force (N) until `expires` (ns since the link started).
    pub fn set(&self, f: [f64; 3], expires_ns: u64) {
        self.cell
            .write([f[0].to_bits(), f[1].to_bits(), f[2].to_bits(), expires_ns]);
    }

    /// Sets the force (N) for `ttl` from the link's current time.
    pub fn set_for(&self, f: [f64; 3], ttl: Duration) {
        let now = self.now_ns.load(Ordering::Acquire);
        self.set(f, now + ttl.as_nanos() as u64);
    }

    /// The link's clock, ns (written by the link each period).
    pub fn tick(&self, now_ns: u64) {
        self.now_ns.store(now_ns, Ordering::Release);
    }

    /// The force in effect at `now_ns`, zero when expired.
    pub fn get(&self, now_ns: u64) -> Vec3 {
        let Some([x, y, z, expires]) = self.cell.read() else {
            return Vec3::zeros();
        };
        let f = Vec3::new(f64::from_bits(x), f64::from_bits(y), f64::from_bits(z));
        if now_ns < expires && f.iter().all(|c| c.is_finite()) {
            f
        } else {
            Vec3::zeros()
        }
    }
}

/// How the simulator is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// Absolute deadlines on the monotonic clock, one per period.
    RealTime,
    /// As fast as possible with a virtual clock (tests).
    Virtual,
}

/// The in-process LWR4+ simulator.
pub struct SimLink {
    arm: SimulatedArm,
    period: Duration,
    pacing: Pacing,
    start: Instant,
    deadline: Instant,
    periods: u64,
    push: Arc<VirtualForce>,
    f_h: Vec3,
    last_tau: [f64; 7],
    torque_limits: [f64; 7],
    torque_limited: u64,
    inject: (InjectedFault, u64),
}

impl SimLink {
    /// The simulator at home with `params`, paced as `pacing`.
    pub fn new(params: ArmParams, period: Duration, pacing: Pacing) -> Self {
        let now = Instant::now();
        Self {
            arm: SimulatedArm::new(isir(), limits_set_a(), params, home()),
            period,
            pacing,
            start: now,
            deadline: now,
            periods: 0,
            push: Arc::new(VirtualForce::default()),
            f_h: Vec3::zeros(),
            last_tau: [0.0; 7],
            torque_limits: limits_set_a().torque,
            torque_limited: 0,
            inject: (InjectedFault::None, 0),
        }
    }

    /// The joint torques the link sends at most (Nm; default the simulated arm's own).
    pub fn with_torque_limits(mut self, limits: [f64; 7]) -> Self {
        self.torque_limits = limits;
        self
    }

    /// Injects `fault` once `after` periods have run (tests of the loop's death).
    pub fn with_injected_fault(mut self, fault: InjectedFault, after: u64) -> Self {
        self.inject = (fault, after);
        self
    }

    /// The virtual force applied to the end-effector (for `cmd/virtual_force`).
    pub fn virtual_force(&self) -> Arc<VirtualForce> {
        self.push.clone()
    }

    /// Nanoseconds of simulated time since start (what `VirtualForce` expiry counts in).
    pub fn now_ns(&self) -> u64 {
        self.periods * self.period.as_nanos() as u64
    }
}

impl RobotLink for SimLink {
    fn next(&mut self) -> Result<Period, LinkError> {
        let mut wakeup_us = 0.0;
        if self.pacing == Pacing::RealTime {
            if self.periods == 0 {
                self.start = Instant::now();
                self.deadline = self.start;
            }
            self.deadline += self.period;
            sleep_until(self.deadline);
            wakeup_us = Instant::now()
                .saturating_duration_since(self.deadline)
                .as_secs_f64()
                * 1e6;
        }
        self.push.tick(self.now_ns());
        self.f_h = self.push.get(self.now_ns());
        let m = self.arm.measure(&self.f_h);
        self.periods += 1;
        let state = RobotState {
            t: self.periods as f64 * self.period.as_secs_f64(),
            stamp_ns: if self.pacing == Pacing::RealTime {
                wall_clock_ns()
            } else {
                0
            },
            dt: self.period.as_secs_f64(),
            p: m.p,
            v: m.v,
            f_ext: m.f_ext_hat,
            model: Some(CartesianModel {
                lambda: m.lambda,
                coriolis: Matrix3::zeros(),
            }),
            pose: Some(PoseInput {
                q: quaternion(&m.rotation),
                w: m.w,
                m_ext: m.m_ext_hat,
            }),
            joints: Some(JointObservation {
                q: m.q.into(),
                qd: m.qd.into(),
                tau: self.last_tau,
            }),
            missed: 0,
            link_fault: m.torque_saturated.then_some("a joint torque saturated"),
            link_interrupted: None,
            commandable: true,
            operator: None,
            operator_delay_ms: None,
        };
        let deadline = if self.pacing == Pacing::RealTime {
            self.deadline + self.period
        } else {
            Instant::now() + self.period
        };
        Ok(Period {
            state,
            deadline,
            wakeup_us,
        })
    }

    fn send(&mut self, out: &StepOutput) -> Result<(), LinkError> {
        match self.inject {
            (InjectedFault::Panic, after) if self.periods > after => {
                panic!("injected fault (sim.inject_fault = \"panic\") after {after} periods")
            }
            (InjectedFault::SendError, after) if self.periods > after => {
                return Err(LinkError::Io(std::io::Error::other(
                    "injected fault (sim.inject_fault = \"send_error\")",
                )));
            }
            (InjectedFault::Hang, after) if self.periods > after => loop {
                std::thread::sleep(std::time::Duration::from_secs(1));
            },
            _ => {}
        }
        let j = isir().jacobian(self.arm.q());
        let mut tau = j.fixed_rows::<3>(0).transpose() * out.f_c;
        let mut torque = [0.0; 7];
        for (o, t) in torque.iter_mut().zip(tau.iter()) {
            *o = *t;
        }
        // The joint torques F_c asks for stay inside the limit set: F_c is scaled, its
        // direction kept.
        let mut f_c = out.f_c;
        if let Some(scale) = limit_torques(&mut torque, &self.torque_limits) {
            self.torque_limited += 1;
            f_c *= scale;
        }
        let command = match &out.pose {
            Some(pose) => {
                // The torque record carries the moment as the KUKA layer starts the period.
                tau = j.fixed_rows::<3>(3).transpose() * pose.m_c;
                for (o, t) in torque.iter_mut().zip(tau.iter()) {
                    *o += *t;
                }
                ArmCommand::Pose {
                    force: f_c,
                    rotation: pose.q_d.to_rotation_matrix().into_inner(),
                    w_d: pose.w_d,
                    stiffness: pose.stiffness,
                    damping: pose.damping,
                }
            }
            // The arm holds the orientation it has when the command stops.
            None => ArmCommand::Cartesian(f_c),
        };
        self.last_tau = torque;
        self.arm
            .step_command(&command, &self.f_h, self.period.as_secs_f64());
        Ok(())
    }

    fn status(&self) -> LinkStatus {
        LinkStatus {
            quality: 3,
            state: 2,
            torque_limited: self.torque_limited,
            rejected: 0,
        }
    }

    fn is_simulated(&self) -> bool {
        true
    }
}
