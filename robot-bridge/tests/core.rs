//! The bridge's state machine driven period by period against a simulated robot with a
//! virtual clock: the cycle lifecycle, model swaps only between cycles, teach recording, and
//! each supervisor reaction.

use bridge::{
    BridgeCommand, BridgeCore, BridgeEvent, CommandError, CoreConfig, Fault, Mode, RecordingKind,
    RobotState,
};
use control::{ControllerParams, DmpModel, OperatorInput, TrainOptions, ValidParams, Vec3, train};
use nalgebra::UnitQuaternion;
use sim::scenario::reference_demonstration;
use sim::{
    ArmParams, Plant, SensedPointMass, SimulatedArm, VirtualWrist, WristParams, home, isir,
    limits_set_a,
};

const DT: f64 = 1e-3;

/// Rewrites what the link reports at time t (fault injection).
type Tamper = Box<dyn FnMut(f64, &mut RobotState)>;

/// The person's moment at time t on the orientation and angular velocity, Nm.
type Twist = Box<dyn Fn(f64, &UnitQuaternion<f64>, &Vec3) -> Vec3>;

fn model(duration: f64) -> DmpModel {
    train(&reference_demonstration(duration), &TrainOptions::default()).unwrap()
}

struct Rig {
    core: BridgeCore,
    plant: Box<dyn Plant>,
    t: f64,
    events: Vec<BridgeEvent>,
    /// Force the "person" applies, N.
    push: Vec3,
    /// Overrides of what the link reports (fault injection).
    tamper: Tamper,
    /// The moment the "person" applies.
    twist: Twist,
    /// An obstacle the arm may press on.
    wall: Option<sim::Wall>,
    /// The wall's push in the last period, N.
    contact: Vec3,
    /// A force on the arm that no sensor measures (residual friction, say), N.
    disturbance: Vec3,
    /// Report the plant's Cartesian model to the core (the disturbance observer needs it).
    with_model: bool,
}

impl Rig {
    fn new(plant: Box<dyn Plant>) -> Self {
        Self {
            core: BridgeCore::new(CoreConfig::default(), ValidParams::default()).unwrap(),
            plant,
            t: 0.0,
            events: Vec::new(),
            push: Vec3::zeros(),
            tamper: Box::new(|_, _| {}),
            twist: Box::new(|_, _, _| Vec3::zeros()),
            wall: None,
            contact: Vec3::zeros(),
            disturbance: Vec3::zeros(),
            with_model: false,
        }
    }

    fn point_mass() -> Self {
        Self::new(Box::new(SensedPointMass::at_home(ArmParams {
            force_noise: 0.0,
            force_bias: [0.0; 3],
            ..ArmParams::default()
        })))
    }

    fn step(&mut self) -> bridge::StepOutput {
        let m_h = match self.plant.orientation() {
            Some((q, w)) => (self.twist)(self.t, &q, &w),
            None => Vec3::zeros(),
        };
        let (p, v) = self.plant.state();
        self.contact = self.wall.map_or_else(Vec3::zeros, |w| w.force(&p, &v));
        let external = self.push + self.contact;
        let sensed = self.plant.sense(&external, &m_h);
        let mut state = RobotState {
            t: self.t,
            dt: DT,
            p: sensed.p,
            v: sensed.v,
            f_ext: sensed.f_ext_hat,
            model: self.with_model.then_some(sensed.model),
            pose: sensed.pose,
            link_interrupted: None,
            commandable: true,
            ..RobotState::default()
        };
        (self.tamper)(self.t, &mut state);
        let out = self.core.step(&state);
        self.plant.advance(
            &out.f_c,
            out.pose.as_ref(),
            &(external + self.disturbance),
            &m_h,
            DT,
        );
        self.events.extend(self.core.drain_events());
        self.t += DT;
        out
    }

    /// Loads a model of a `duration`-second movement and starts its cycle.
    fn start_cycle(&mut self, duration: f64) {
        self.core
            .apply(BridgeCommand::LoadModel(Box::new(model(duration)), None))
            .unwrap();
        self.core.apply(BridgeCommand::StartCycle).unwrap();
    }

    fn run(&mut self, seconds: f64) -> bridge::StepOutput {
        let mut out = self.step();
        for _ in 1..(seconds / DT).round() as usize {
            out = self.step();
        }
        out
    }

    fn run_until(
        &mut self,
        limit: f64,
        done: impl Fn(&bridge::StepOutput) -> bool,
    ) -> bridge::StepOutput {
        let end = self.t + limit;
        loop {
            let out = self.step();
            if done(&out) || self.t > end {
                return out;
            }
        }
    }
}

#[test]
fn a_cycle_moves_to_the_start_runs_finishes_and_leaves_its_recording() {
    let mut rig = Rig::point_mass();
    rig.run(0.1);
    assert_eq!(
        rig.core.apply(BridgeCommand::StartCycle),
        Err(CommandError::NoModel)
    );
    // A movement that starts 6 cm from where the robot is.
    let demo = reference_demonstration(4.0);
    let shifted = control::Demonstration::new(
        demo.times().to_vec(),
        demo.positions()
            .iter()
            .map(|p| [p.x, p.y + 0.06, p.z])
            .collect(),
    )
    .unwrap();
    let m = train(&shifted, &TrainOptions::default()).unwrap();
    let start = m.start();
    rig.core
        .apply(BridgeCommand::LoadModel(Box::new(m), None))
        .unwrap();
    let out = rig.step();
    assert_eq!(out.mode, Mode::Idle);
    rig.core.apply(BridgeCommand::StartCycle).unwrap();
    assert_eq!(rig.core.mode(), Mode::MovingToStart);
    let out = rig.run_until(10.0, |o| o.mode == Mode::Running);
    assert_eq!(out.mode, Mode::Running);
    assert!((Vec3::from(out.sample.p) - start).norm() < 0.003);
    // Model swaps and new cycles are refused while running.
    assert_eq!(
        rig.core
            .apply(BridgeCommand::LoadModel(Box::new(model(3.0)), None)),
        Err(CommandError::Busy(Mode::Running))
    );
    assert_eq!(
        rig.core.apply(BridgeCommand::StartCycle),
        Err(CommandError::Busy(Mode::Running))
    );
    let out = rig.run_until(20.0, |o| o.mode != Mode::Running);
    assert_eq!(out.mode, Mode::Idle, "{:?}", rig.core.fault());
    let rec = rig.core.take_finished().expect("the cycle's trajectory");
    assert_eq!(rec.kind, RecordingKind::Cycle);
    assert_eq!(rec.cycle, 1);
    assert!(rec.complete);
    let n = rec.samples.len() as f64;
    assert!(
        (n / 4000.0 - 1.0).abs() < 0.03,
        "{n} samples for a 4 s movement"
    );
    for w in rec.samples.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1, "one sample per period");
    }
    assert!(
        rig.events
            .iter()
            .any(|e| matches!(e, BridgeEvent::CycleStarted { cycle: 1 }))
    );
    assert!(
        rig.events
            .iter()
            .any(|e| matches!(e, BridgeEvent::CycleFinished { cycle: 1, .. }))
    );
    assert!(rig.core.take_finished().is_none(), "handed out once");
    // Without a new buffer the next cycle runs but records nothing; with one it records.
    assert!(!rig.core.has_buffer());
    rig.core.provide_buffer(rec.samples);
    assert!(rig.core.has_buffer());
    // Between cycles a model swap is accepted.
    rig.core
        .apply(BridgeCommand::LoadModel(Box::new(model(3.0)), None))
        .unwrap();
    rig.step();
    assert!(
        rig.events
            .iter()
            .filter(|e| matches!(e, BridgeEvent::ModelSwapped))
            .count()
            == 2
    );
}

#[test]
fn at_the_start_already_the_cycle_begins_at_once() {
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    rig.start_cycle(3.0);
    let out = rig.step();
    assert_eq!(out.mode, Mode::Running);
}

#[test]
fn stop_aborts_a_cycle_and_keeps_its_trajectory() {
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    rig.start_cycle(4.0);
    rig.run(1.0);
    rig.core.apply(BridgeCommand::Stop).unwrap();
    let out = rig.step();
    assert_eq!(out.mode, Mode::Idle);
    let rec = rig.core.take_finished().unwrap();
    assert!(!rec.complete);
    assert!((rec.samples.len() as i64 - 1000).abs() <= 2);
    assert!(
        rig.events
            .iter()
            .any(|e| matches!(e, BridgeEvent::CycleAborted { cycle: 1 }))
    );
}

#[test]
fn teach_records_a_demonstration_with_no_added_stiffness() {
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    rig.core.apply(BridgeCommand::StartTeach).unwrap();
    assert_eq!(
        rig.core.apply(BridgeCommand::StartCycle),
        Err(CommandError::Busy(Mode::Teach))
    );
    // The person pushes gently: with no added stiffness the robot moves freely.
    rig.push = Vec3::new(0.0, 0.5, 0.0);
    let before = rig.plant.state().0;
    let out = rig.run(1.0);
    assert_eq!(out.mode, Mode::Teach, "{:?}", rig.core.fault());
    assert_eq!(out.f_c, Vec3::zeros());
    assert!(
        (rig.plant.state().0 - before).y > 0.05,
        "the robot yields to 0.5 N"
    );
    rig.push = Vec3::zeros();
    rig.core.apply(BridgeCommand::StopTeach).unwrap();
    rig.step();
    let rec = rig.core.take_finished().unwrap();
    assert_eq!(rec.kind, RecordingKind::Teach);
    assert!((rec.samples.len() as i64 - 1000).abs() <= 2);
    assert!(
        rig.events
            .iter()
            .any(|e| matches!(e, BridgeEvent::TeachFinished { samples, .. } if *samples > 900))
    );
    assert_eq!(
        rig.core.apply(BridgeCommand::StopTeach),
        Err(CommandError::NotApplicable(Mode::Idle))
    );
}

/// A point mass 1 s into a cycle of the 4 s reference movement.
fn one_second_into_a_cycle() -> Rig {
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    rig.start_cycle(4.0);
    rig.run(1.0);
    assert_eq!(rig.core.mode(), Mode::Running);
    rig
}

/// Runs a cycle and injects `tamper` from 1 s on; returns the fault.
fn fault_during_cycle(tamper: impl FnMut(f64, &mut RobotState) + 'static) -> (Fault, Rig) {
    let mut rig = one_second_into_a_cycle();
    rig.tamper = Box::new(tamper);
    let out = rig.run_until(2.0, |o| o.mode == Mode::Fault);
    assert_eq!(out.mode, Mode::Fault, "no fault raised");
    assert!(out.stopping, "a fault is a protective stop");
    (rig.core.fault().unwrap().clone(), rig)
}

#[test]
fn each_supervisor_limit_stops_the_cycle() {
    type Expect = fn(&Fault) -> bool;
    let cases: Vec<(Tamper, Expect)> = vec![
        (Box::new(|_, s| s.f_ext = Vec3::new(0.0, 200.0, 0.0)), |f| {
            matches!(f, Fault::ExternalForce { .. })
        }),
        (Box::new(|_, s| s.p.x = f64::NAN), |f| {
            matches!(f, Fault::NonFinite { .. })
        }),
        (Box::new(|_, s| s.p.z = 2.0), |f| {
            matches!(f, Fault::Workspace { axis: 2, .. })
        }),
        (Box::new(|_, s| s.v = Vec3::new(1.0, 0.0, 0.0)), |f| {
            matches!(f, Fault::Speed { .. })
        }),
        (Box::new(|_, s| s.missed = 11), |f| {
            matches!(f, Fault::MissedMeasurements { count: 11 })
        }),
        (
            Box::new(|_, s| s.link_fault = Some("drives powered off")),
            |f| matches!(f, Fault::Link { .. }),
        ),
        (
            Box::new(|_, s| s.link_interrupted = Some("FRI fell back to monitor mode")),
            |f| matches!(f, Fault::Link { reason } if reason == "FRI fell back to monitor mode"),
        ),
        (
            Box::new(|_, s| {
                s.joints = Some(bridge::JointObservation {
                    q: [0.0, 2.1, 0.0, 0.0, 0.0, 0.0, 0.0],
                    ..Default::default()
                })
            }),
            |f| matches!(f, Fault::JointPosition { joint: 1, .. }),
        ),
        (
            Box::new(|_, s| {
                s.joints = Some(bridge::JointObservation {
                    tau: [0.0, 0.0, 0.0, 0.0, 0.0, 31.0, 0.0],
                    ..Default::default()
                })
            }),
            |f| matches!(f, Fault::JointTorque { joint: 5, .. }),
        ),
        // The robot held 20 cm from the reference: the commanded force exceeds the budget
        // before anything else.
        (Box::new(|_, s| s.p.y += 0.2), |f| {
            matches!(f, Fault::CommandForce { .. })
        }),
    ];
    for (tamper, expected) in cases {
        let (fault, mut rig) = fault_during_cycle(tamper);
        assert!(expected(&fault), "unexpected fault {fault:?}");
        assert!(
            rig.events
                .iter()
                .any(|e| matches!(e, BridgeEvent::CycleAborted { .. }))
        );
        assert!(
            rig.events
                .iter()
                .any(|e| matches!(e, BridgeEvent::Faulted { .. }))
        );
        // A fault needs an explicit reset; nothing starts before.
        assert_eq!(
            rig.core.apply(BridgeCommand::StartCycle),
            Err(CommandError::Faulted)
        );
        rig.tamper = Box::new(|_, _| {});
        rig.run(0.2);
        assert_eq!(rig.core.mode(), Mode::Fault);
        rig.core.apply(BridgeCommand::ResetFault).unwrap();
        let out = rig.step();
        assert_eq!(
            out.mode,
            Mode::Idle,
            "{fault:?} then {:?}",
            rig.core.fault()
        );
        assert!(rig.core.fault().is_none());
    }
}

#[test]
fn an_interruption_while_idle_is_no_fault_and_renews_the_link() {
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    // The arm drifts 5 mm while the robot's controller holds it (as after a fall-back).
    let mut once = true;
    rig.tamper = Box::new(move |_, s| {
        s.p.y += 0.005;
        if std::mem::take(&mut once) {
            s.link_interrupted = Some("FRI fell back to monitor mode");
        }
    });
    let out = rig.step();
    assert!(out.renew_link, "the link is asked to renew command mode");
    assert_eq!(out.mode, Mode::Idle);
    assert!(
        rig.events.iter().any(|e| matches!(
            e,
            BridgeEvent::LinkInterrupted { reason } if reason == "FRI fell back to monitor mode"
        )),
        "{:?}",
        rig.events
    );
    // The hold is where the arm is now, not where it was: no spring back.
    assert!(out.f_c.norm() < 1.0, "{}", out.f_c);
    let out = rig.step();
    assert!(!out.renew_link, "renewed once per interruption");
    assert_eq!(rig.core.fault(), None);
    // A cycle starts afterwards as usual.
    rig.start_cycle(4.0);
}

/// An operator sending `force` every period until `last` (s), then nothing: the sample in
/// force ages from then on.
fn operator_until(force: Vec3, last: f64) -> Tamper {
    Box::new(move |t, s| {
        s.operator = Some(OperatorInput {
            force,
            age: (t - last).max(0.0),
        });
        s.operator_delay_ms = Some(3.0);
    })
}

/// A stall longer than the deadman and its ramp (the sample in force jumps from fresh to
/// 200 ms old): the force falls through the rate limit, not in one period, and while it falls
/// each period still names the delay of the sample it comes from.
#[test]
fn a_force_fading_after_a_stall_still_names_its_samples_delay() {
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    let stall = rig.t + 0.5;
    rig.tamper = Box::new(move |t, s| {
        s.operator = Some(OperatorInput {
            force: Vec3::new(20.0, 0.0, 0.0),
            age: if t < stall { 0.0 } else { 0.2 },
        });
        s.operator_delay_ms = Some(3.0);
    });
    let out = rig.run(0.5);
    assert_eq!(out.sample.f_op, [20.0, 0.0, 0.0]);
    let after = rig.step().sample;
    // 40 N over the 50 ms ramp: 0.8 N per 1 ms period.
    assert!((after.f_op[0] - 19.2).abs() < 1e-9, "{:?}", after.f_op);
    assert_eq!(after.op_delay_ms, Some(3.0));
    let fading: Vec<_> = (0..30).map(|_| rig.step().sample).collect();
    let faded = fading
        .iter()
        .position(|v| v.f_op == [0.0; 3])
        .expect("the force faded");
    assert_eq!(
        faded, 23,
        "19.2 N at 0.8 N per period: zero 24 periods later"
    );
    assert!(fading[..faded].iter().all(|v| v.op_delay_ms == Some(3.0)));
    assert!(fading[faded..].iter().all(|v| v.op_delay_ms.is_none()));
}

#[test]
fn an_operator_jogs_the_idle_arm_and_the_deadman_stops_it() {
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    let start = rig.plant.state().0;
    let last = rig.t + 1.0;
    rig.tamper = operator_until(Vec3::new(20.0, 0.0, 0.0), last);
    let out = rig.run(1.0);
    assert_eq!(out.mode, Mode::Idle, "{:?}", rig.core.fault());
    assert_eq!(out.sample.f_op, [20.0, 0.0, 0.0]);
    // The jog moves the hold's set-point: no operator's force inside F_c for the link.
    assert_eq!(out.f_op, Vec3::zeros());
    assert_eq!(out.sample.op_delay_ms, Some(3.0));
    // 20 N / 200 N s/m = 0.1 m/s for 1 s: the set-point moved 10 cm along +x, the arm with it.
    let p_d = Vec3::from(out.sample.p_d) - start;
    assert!((p_d.x - 0.1).abs() < 0.002 && p_d.y.abs() < 1e-9, "{p_d}");
    let moved = rig.plant.state().0 - start;
    assert!(moved.x > 0.09 && moved.y.abs() < 1e-3, "{moved}");
    // The deadman: 100 ms without a sample, then a 50 ms ramp; from then on nothing moves
    // the set-point and the arm comes to rest on it.
    rig.run(0.152);
    let held = rig.step().sample;
    assert_eq!(held.f_op, [0.0; 3]);
    assert_eq!(held.op_delay_ms, None, "no operator sample in force");
    let out = rig.run(0.5);
    assert_eq!(out.sample.p_d, held.p_d);
    assert!(rig.plant.state().1.norm() < 5e-3, "{}", rig.plant.state().1);
    assert!((rig.plant.state().0 - Vec3::from(held.p_d)).norm() < 2e-3);
}

#[test]
fn an_operator_force_above_the_cap_is_scaled_to_it() {
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    rig.tamper = operator_until(Vec3::new(0.0, 60.0, 80.0), f64::INFINITY);
    let out = rig.run(0.2);
    let f = Vec3::from(out.sample.f_op);
    assert!((f.norm() - 40.0).abs() < 1e-9, "{f}");
    // ... and the jog at its speed limit, 0.15 m/s.
    assert!((Vec3::from(out.sample.v_d).norm() - 0.15).abs() < 1e-9);
}

#[test]
fn during_a_cycle_the_operator_pushes_as_a_second_human() {
    let run = |push: bool| {
        let mut rig = one_second_into_a_cycle();
        if push {
            rig.tamper = operator_until(Vec3::new(0.0, 0.0, 15.0), rig.t + 1.0);
        }
        let mut k_min = f64::INFINITY;
        let mut err_max: f64 = 0.0;
        let mut f_op_max: f64 = 0.0;
        for _ in 0..1000 {
            let out = rig.step();
            assert_eq!(out.mode, Mode::Running, "{:?}", rig.core.fault());
            k_min = k_min.min(out.sample.k);
            err_max = err_max.max(out.sample.err);
            f_op_max = f_op_max.max(Vec3::from(out.sample.f_op).norm());
            // The link is told which part of F_c is the operator's (FRI applies it as a hand).
            assert_eq!(out.f_op, Vec3::from(out.sample.f_op));
            assert!(out.sample.op_tank >= 0.0 && out.sample.op_tank <= 10.0);
        }
        (k_min, err_max, f_op_max)
    };
    let (k_alone, err_alone, f_alone) = run(false);
    let (k_pushed, err_pushed, f_pushed) = run(true);
    assert_eq!(f_alone, 0.0);
    assert!(f_pushed > 14.0, "{f_pushed}");
    // The stiffness law yields to it, and the arm leaves the path, as for the person.
    assert!(
        k_pushed < 0.5 * k_alone,
        "k {k_pushed} against {k_alone} without the push"
    );
    assert!(
        err_pushed > 0.01 && err_pushed > 5.0 * err_alone,
        "{err_pushed} against {err_alone}"
    );
}

/// What the dashboard test saw on stop 26's CI: a person (here the operator) still pushes the
/// arm off the path when the cycle ends. The idle hold that follows starts where the arm is,
/// and the jog moves it from there; the DMP's last reference, centimetres away, is no jump.
#[test]
fn an_operator_still_pushing_when_a_cycle_ends_jogs_the_idle_arm_from_where_it_is() {
    for ending in ["stop", "finish"] {
        let mut rig = one_second_into_a_cycle();
        // Along the path: the person leads, and the arm runs ahead of the reference.
        rig.tamper = operator_until(Vec3::new(0.0, 20.0, 0.0), f64::INFINITY);
        // The cycle's last period (its sample is the DMP's), then the idle hold's first.
        let running = if ending == "stop" {
            let out = rig.run(0.7);
            rig.core.apply(BridgeCommand::Stop).unwrap();
            out
        } else {
            rig.run_until(20.0, |o| o.mode != Mode::Running)
        };
        let idle = rig.step();
        assert_eq!(idle.mode, Mode::Idle, "{ending}: {:?}", rig.core.fault());
        // The case the guard must tell apart: the first idle set-point is the arm's
        // position, more than one period's 2 mm from the cycle's last p_d (3.7 mm after the
        // stop, 2.2 cm at the finish).
        let apart = (Vec3::from(running.sample.p_d) - Vec3::from(idle.sample.p_d)).norm();
        assert!(apart > 0.003, "{ending}: {apart} m between the references");
        let anchor = (Vec3::from(idle.sample.p_d) - Vec3::from(idle.sample.p)).norm();
        assert!(
            anchor < 1e-3,
            "{ending}: the hold starts {anchor} m from the arm"
        );
        // The jog goes on from there, 20 N / 200 N s/m, and the guard watches it.
        let out = rig.run(0.5);
        assert_eq!(out.mode, Mode::Idle, "{ending}: {:?}", rig.core.fault());
        assert!(
            (out.sample.v_d[1] - 0.1).abs() < 1e-9,
            "{ending}: {:?}",
            out.sample.v_d
        );
    }
}

#[test]
fn the_controlled_stop_never_raises_stiffness() {
    // Fault while the person has lowered k: the hold keeps the low stiffness. (The felt
    // force moves nothing here: the arm overshoots the phase the touch stopped, which must
    // not count as a lead that races the DMP into the reference-speed limit.)
    let (fault, mut rig) = fault_during_cycle(|t, s| {
        if t > 1.6 {
            s.missed = 20;
        }
        s.f_ext = Vec3::new(0.0, 30.0, 0.0);
    });
    assert!(
        matches!(fault, Fault::MissedMeasurements { .. }),
        "{fault:?}"
    );
    // Displace the robot: the restoring force reflects the stiffness at the fault (low).
    rig.tamper = Box::new(|_, _| {});
    let p0 = rig.plant.state().0;
    rig.push = Vec3::new(0.0, 0.0, 5.0);
    rig.run(3.0);
    let moved = (rig.plant.state().0 - p0).norm();
    assert!(
        moved > 5.0 / 2010.0 * 3.0,
        "held at full stiffness: moved only {moved} m"
    );
}

#[test]
fn gains_are_validated_and_applied_between_periods() {
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    // Invalid gains cannot reach the core: they do not make a `ValidParams`.
    let mut bad = ControllerParams::default();
    bad.stiffness.k_max = -1.0;
    let err = ValidParams::new(bad).unwrap_err();
    assert!(err.to_string().contains("stiffness.k_max"), "{err}");
    let mut good = ControllerParams::default();
    good.stiffness.k_max = 1500.0;
    good.stiffness.k_init = 800.0;
    rig.core
        .apply(BridgeCommand::SetGains(Box::new(
            ValidParams::new(good).unwrap(),
        )))
        .unwrap();
    assert_eq!(rig.core.params().stiffness.k_max, 1500.0);
}

#[test]
fn a_cycle_on_the_seven_joint_arm() {
    let params = ArmParams {
        friction_fraction: 0.0,
        ..ArmParams::default()
    };
    let arm = SimulatedArm::new(isir(), limits_set_a(), params, home());
    let mut rig = Rig::new(Box::new(arm));
    rig.run(0.05);
    rig.start_cycle(3.0);
    let out = rig.run_until(30.0, |o| o.mode != Mode::Running && o.sample.t > 0.1);
    assert_eq!(out.mode, Mode::Idle, "{:?}", rig.core.fault());
    let rec = rig.core.take_finished().unwrap();
    // The 3 s movement, untouched, lasts 3 s on the seven-joint arm too.
    let n = rec.samples.len() as f64;
    assert!(
        rec.complete && (n / 3000.0 - 1.0).abs() < 0.03,
        "{n} samples"
    );
}

/// The bridge commands the orientation of an arm that reports it (issue 17): a person who
/// twists the tool during a cycle lowers the rotational stiffness, the sample carries the
/// orientation, and when the cycle ends the arm holds the orientation it has then instead of
/// springing back to an earlier one.
#[test]
fn a_twist_during_a_cycle_lowers_the_rotational_stiffness_and_the_arm_keeps_its_new_orientation() {
    let params = ArmParams {
        friction_fraction: 0.0,
        ..ArmParams::default()
    };
    let arm = SimulatedArm::new(isir(), limits_set_a(), params, home());
    let start = sim::quaternion(&arm.flange_rotation());
    let mut rig = Rig::new(Box::new(arm));
    // From 1 s into the run the person turns the tool by 30 degrees about the base's z and
    // keeps it there until 1 s after the 3 s movement has ended.
    let turned = UnitQuaternion::from_scaled_axis(Vec3::z() * 30f64.to_radians()) * start;
    let wrist = VirtualWrist::new(WristParams::default(), 1.0, 5.5, move |_| {
        (turned, Vec3::zeros())
    });
    rig.twist = Box::new(move |t, q, w| wrist.moment(t, q, w));
    rig.run(0.05);
    rig.start_cycle(3.0);
    let mut k_r = (f64::INFINITY, 0.0);
    let mut turned_most: f64 = 0.0;
    let out = rig.run_until(30.0, |o| o.mode != Mode::Running && o.sample.t > 0.1);
    assert_eq!(out.mode, Mode::Idle, "{:?}", rig.core.fault());
    let rec = rig.core.take_finished().unwrap();
    for s in &rec.samples {
        let q_d = s
            .orientation_d
            .expect("a cycle on an arm that reports its orientation");
        assert!(s.orientation.is_some());
        k_r.1 = f64::max(k_r.1, s.k_r);
        if s.t > 2.5 {
            k_r.0 = k_r.0.min(s.k_r);
        }
        let q_d = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q_d[0], q_d[1], q_d[2], q_d[3],
        ));
        // The held orientation is the cycle's first: the start's.
        assert!(
            q_d.angle_to(&start) < 1e-3,
            "q_d moved by {}",
            q_d.angle_to(&start)
        );
        turned_most = turned_most.max(s.err_r);
    }
    // k_r rose from k(0) towards k_max before the twist and fell under it.
    let r = ControllerParams::default().rotation;
    assert!(k_r.1 > r.k_init, "k_r peaked at {}", k_r.1);
    assert!(k_r.0 < 0.2 * r.k_init, "k_r fell only to {}", k_r.0);
    assert!(
        turned_most.to_degrees() > 15.0,
        "turned by {} degrees",
        turned_most.to_degrees()
    );
    // Idle: no orientation command; the person lets go at 5.5 s, and the arm stays where the
    // cycle left it, turned.
    let end = UnitQuaternion::from_quaternion({
        let q = out.sample.orientation.unwrap();
        nalgebra::Quaternion::new(q[0], q[1], q[2], q[3])
    });
    let out = rig.run(2.0);
    assert_eq!(out.sample.orientation_d, None);
    assert_eq!(out.sample.m_c, [0.0; 3]);
    let now = UnitQuaternion::from_quaternion({
        let q = out.sample.orientation.unwrap();
        nalgebra::Quaternion::new(q[0], q[1], q[2], q[3])
    });
    assert!(
        now.angle_to(&start).to_degrees() > 15.0,
        "sprang back to the start"
    );
    assert!(
        now.angle_to(&end).to_degrees() < 2.0,
        "moved by {} degrees in idle",
        now.angle_to(&end).to_degrees()
    );
}

#[test]
fn gains_change_only_between_cycles() {
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    rig.start_cycle(3.0);
    rig.run(0.5);
    assert_eq!(rig.core.mode(), Mode::Running);
    let mut stiffer = ControllerParams::default();
    stiffer.impedance.k_c = 500.0;
    let stiffer = ValidParams::new(stiffer).unwrap();
    let err = rig
        .core
        .apply(BridgeCommand::SetGains(Box::new(stiffer)))
        .unwrap_err();
    assert_eq!(err, CommandError::GainsLocked(Mode::Running));
    assert!(err.to_string().contains("only between cycles"), "{err}");
    assert_eq!(rig.core.params().impedance.k_c, 10.0, "nothing changed");
    rig.run_until(30.0, |o| o.mode == Mode::Idle);
    assert_eq!(rig.core.mode(), Mode::Idle);
    rig.core
        .apply(BridgeCommand::SetGains(Box::new(stiffer)))
        .unwrap();
    assert_eq!(rig.core.params().impedance.k_c, 500.0);
}

#[test]
fn nothing_starts_unless_the_robot_takes_commands() {
    let mut rig = Rig::point_mass();
    assert_eq!(
        rig.core
            .apply(BridgeCommand::LoadModel(Box::new(model(3.0)), None)),
        Err(CommandError::NoMeasurement),
        "no measurement yet"
    );
    // Measured, but in FRI monitor mode.
    rig.tamper = Box::new(|_, s| s.commandable = false);
    rig.run(0.05);
    for command in [
        BridgeCommand::LoadModel(Box::new(model(3.0)), None),
        BridgeCommand::StartTeach,
    ] {
        assert_eq!(rig.core.apply(command), Err(CommandError::NotCommandable));
    }
    rig.tamper = Box::new(|_, _| {});
    rig.run(0.01);
    rig.core
        .apply(BridgeCommand::LoadModel(Box::new(model(3.0)), None))
        .unwrap();
    rig.tamper = Box::new(|_, s| s.commandable = false);
    rig.run(0.01);
    let err = rig.core.apply(BridgeCommand::StartCycle).unwrap_err();
    assert_eq!(err, CommandError::NotCommandable);
    assert!(err.to_string().contains("command mode"), "{err}");
    rig.run(0.5);
    assert_eq!(rig.core.mode(), Mode::Idle, "nothing started by itself");
}

#[test]
fn the_commanded_force_never_leaves_above_the_cap() {
    // A person drags the arm 20 cm from the pose it holds at 2010 N/m: 402 N asked.
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    let held = rig.plant.state().0;
    rig.tamper = Box::new(move |_, s| s.p = held + Vec3::new(0.0, 0.2, 0.0));
    let out = rig.step();
    assert_eq!(out.mode, Mode::Fault);
    assert!(matches!(
        rig.core.fault(),
        Some(Fault::CommandForce { force }) if (force - 2010.0 * 0.2).abs() < 1.0
    ));
    // In the fault the arm is held at the pose from before, still 20 cm away: the hold asks
    // 402 N again and 280 N leave.
    let out = rig.step();
    let cap = bridge::Limits::default().max_command_force;
    assert_eq!(cap, 280.0);
    assert!((out.f_c.norm() - cap).abs() < 1e-9, "{}", out.f_c.norm());
    assert!((Vec3::from(out.sample.f_c) - out.f_c).norm() < 1e-12);
    // Its direction is kept: towards the held pose.
    assert!(out.f_c.y < 0.0 && out.f_c.x.abs() < 1e-6 * cap);
    let limited: Vec<_> = rig
        .events
        .iter()
        .filter_map(|e| match e {
            BridgeEvent::ForceLimited { force, cap } => Some((*force, *cap)),
            _ => None,
        })
        .collect();
    assert_eq!(limited.len(), 1, "one event per episode: {limited:?}");
    assert!((limited[0].0 - 402.0).abs() < 1.0 && limited[0].1 == 280.0);
    for _ in 0..100 {
        let out = rig.step();
        assert!(out.f_c.norm() <= cap + 1e-9, "{}", out.f_c.norm());
    }
    assert!(rig.core.force_limited() >= 1);
}

#[test]
fn a_stop_right_after_a_start_from_the_start_position_runs_nothing() {
    // Already at the DMP's start, a cycle begins at once, without a move; a stop before its
    // first period cancels it: no period runs, and no empty recording is left behind.
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    rig.start_cycle(3.0);
    assert_eq!(
        rig.core
            .apply(BridgeCommand::LoadModel(Box::new(model(2.0)), None)),
        Err(CommandError::Busy(Mode::Running)),
        "the cycle is under way: no model swap under it"
    );
    rig.core.apply(BridgeCommand::Stop).unwrap();
    for _ in 0..200 {
        assert_eq!(rig.step().mode, Mode::Idle);
    }
    assert!(rig.core.take_finished().is_none());
    assert!(
        rig.events
            .iter()
            .any(|e| matches!(e, BridgeEvent::CycleAborted { cycle: 1 })),
        "{:?}",
        rig.events
    );
    // The model stays loaded: the next start runs it.
    rig.core.apply(BridgeCommand::StartCycle).unwrap();
    assert_eq!(rig.step().mode, Mode::Running);
}

#[test]
fn a_link_that_bounds_the_rotation_runs_the_law_scaled_into_it_and_says_so() {
    // FRI's torque mode's bound (docs/real-robot.md), here on the simulated arm.
    let params = ArmParams {
        friction_fraction: 0.0,
        ..ArmParams::default()
    };
    let arm = SimulatedArm::new(isir(), limits_set_a(), params, home());
    let mut rig = Rig::new(Box::new(arm));
    let bound = bridge::RotationBound {
        stiffness: 10.0,
        damping: 0.05,
    };
    rig.core = BridgeCore::new(
        CoreConfig {
            rotation_bound: Some(bound),
            ..CoreConfig::default()
        },
        ValidParams::default(),
    )
    .unwrap();
    rig.run(0.05);
    rig.core
        .apply(BridgeCommand::LoadModel(Box::new(model(3.0)), None))
        .unwrap();
    rig.run(0.01);
    let scaled = |events: &[BridgeEvent]| {
        events
            .iter()
            .filter_map(|e| match e {
                BridgeEvent::RotationScaled {
                    scale,
                    stiffness,
                    damping,
                } => Some((*scale, *stiffness, *damping)),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    let found = scaled(&rig.events);
    assert_eq!(found.len(), 1, "{:?}", rig.events);
    let (scale, stiffness, damping) = found[0];
    // The requested gains stay what they were; the controller runs the scaled ones.
    let requested = rig.core.params().rotation;
    assert_eq!(requested, ControllerParams::default().rotation);
    let in_force = requested.scaled(scale);
    assert!(stiffness <= bound.stiffness && damping <= bound.damping + 1e-12);
    assert_eq!(
        (in_force.k_c + in_force.k_max, in_force.d),
        (stiffness, damping)
    );
    rig.core.apply(BridgeCommand::StartCycle).unwrap();
    let out = rig.run_until(30.0, |o| o.mode != Mode::Running && o.sample.t > 0.1);
    assert_eq!(out.mode, Mode::Idle, "{:?}", rig.core.fault());
    let rec = rig.core.take_finished().unwrap();
    let k_r = rec.samples.iter().map(|s| s.k_r).fold(0.0, f64::max);
    assert!(
        k_r > in_force.k_init && k_r <= in_force.k_max + 1e-9,
        "k_r reached {k_r}, in force ({}, {}]",
        in_force.k_init,
        in_force.k_max
    );
    // Gains that fit the bound run as they are: no event.
    let mut soft = ControllerParams::default();
    soft.rotation = soft.rotation.scaled(0.1);
    rig.events.clear();
    rig.core
        .apply(BridgeCommand::SetGains(Box::new(
            ValidParams::new(soft).unwrap(),
        )))
        .unwrap();
    rig.run(0.01);
    assert!(scaled(&rig.events).is_empty(), "{:?}", rig.events);
    // Gains that do not fit are scaled again, and said so again.
    rig.core
        .apply(BridgeCommand::SetGains(Box::default()))
        .unwrap();
    rig.run(0.01);
    assert_eq!(scaled(&rig.events).len(), 1, "{:?}", rig.events);
}

/// A model whose demonstration held the tool 30 degrees about the base's z from where it is
/// now (a run retrained after a twist starts where its cycle began, and the arm is where the
/// person left it), started on the 7-joint arm at 5 % friction with the rotation bound
/// `bound`. The periods the move took, how far (degrees) the tool was from the start at the
/// cycle's first period, and the peak angular speed of the move, rad/s; the cycle runs to
/// its end.
fn start_turned(bound: Option<bridge::RotationBound>) -> (usize, f64, f64) {
    let arm = SimulatedArm::new(isir(), limits_set_a(), ArmParams::default(), home());
    let now = sim::quaternion(&arm.flange_rotation());
    let start = UnitQuaternion::from_scaled_axis(Vec3::z() * 30f64.to_radians()) * now;
    let demo = reference_demonstration(3.0);
    let positions: Vec<[f64; 3]> = demo.positions().iter().map(|p| [p.x, p.y, p.z]).collect();
    let q = [start.w, start.i, start.j, start.k];
    let turned = control::Demonstration::with_orientation(
        demo.times().to_vec(),
        positions,
        vec![q; demo.len()],
    )
    .unwrap();
    let model = train(&turned, &TrainOptions::default()).unwrap();
    let mut rig = Rig::new(Box::new(arm));
    rig.core = BridgeCore::new(
        CoreConfig {
            rotation_bound: bound,
            ..CoreConfig::default()
        },
        ValidParams::default(),
    )
    .unwrap();
    rig.run(0.05);
    rig.core
        .apply(BridgeCommand::LoadModel(Box::new(model), None))
        .unwrap();
    rig.core.apply(BridgeCommand::StartCycle).unwrap();
    let mut periods = 0;
    let mut peak: f64 = 0.0;
    loop {
        let out = rig.step();
        if out.mode == Mode::Running {
            break;
        }
        assert_eq!(out.mode, Mode::MovingToStart, "{:?}", rig.core.fault());
        periods += 1;
        assert!(periods < 20_000, "the move did not arrive");
        let (_, w) = rig.plant.orientation().unwrap();
        peak = peak.max(w.norm());
    }
    let (q, _) = rig.plant.orientation().unwrap();
    let off = control::quat_error(&q, &start).norm().to_degrees();
    let out = rig.run_until(30.0, |o| o.mode != Mode::Running);
    assert_eq!(out.mode, Mode::Idle, "{:?}", rig.core.fault());
    (periods, off, peak)
}

#[test]
fn a_model_that_starts_turned_is_turned_to_in_the_move_before_the_cycle() {
    // The move to the start turns the tool, on the min-jerk profile at 0.5 rad/s at most, and
    // the cycle's first period finds it within 3 degrees of the model's start: no spring
    // across 30 degrees at the cycle's start.
    let (periods, off, peak) = start_turned(None);
    let limit = CoreConfig::default().move_angular_speed;
    eprintln!(
        "turned in {periods} periods to {off:.2} degrees from the start, at {peak:.3} rad/s at most"
    );
    assert!(
        off < 3.0,
        "{off} degrees from the start orientation after {periods} periods"
    );
    assert!(
        peak > 0.6 * limit && peak < 1.2 * limit,
        "the turn's peak angular speed {peak} rad/s"
    );
    // FRI torque mode's bound: the rotation runs at a sixth of the stiffness, which the
    // wrist's friction holds further off; the move still ends, once the tool is at rest.
    let bound = bridge::RotationBound {
        stiffness: 10.0,
        damping: 0.05,
    };
    let (periods, off, _) = start_turned(Some(bound));
    eprintln!("with FRI torque mode's bound: {periods} periods, {off:.2} degrees from the start");
    assert!(
        off < 15.0,
        "{off} degrees from the start orientation after {periods} periods"
    );
}

/// A person who leads along the path with a steady 10 N (light hand guiding) drives tau down
/// until the reference would pass the supervisor's 0.25 m/s; the governor holds it at 90 % of
/// that instead, the person meets the spring, and the cycle ends with no fault. Without
/// the governor the same push faults the cycle (`reference speed 0.250 m/s`).
#[test]
fn a_person_leading_fast_is_governed_under_the_reference_speed_limit_not_faulted() {
    let arm = SimulatedArm::new(isir(), limits_set_a(), ArmParams::default(), home());
    let mut rig = Rig::new(Box::new(arm));
    rig.run(0.05);
    rig.start_cycle(4.0);
    let limit = CoreConfig::default().limits.max_reference_speed;
    let (mut v_d_max, mut tau_min, mut started): (f64, f64, Option<f64>) =
        (0.0, f64::INFINITY, None);
    for _ in 0..20_000 {
        let t = rig.t;
        // Along the path (the reference movement runs along +y), from 0.5 s into the cycle
        // for 1.5 s.
        rig.push = match started {
            Some(s) if t - s >= 0.5 && t - s < 2.0 => Vec3::new(0.0, 10.0, 0.0),
            _ => Vec3::zeros(),
        };
        let out = rig.step();
        if out.mode == Mode::Running {
            started.get_or_insert(t);
            v_d_max = v_d_max.max(Vec3::from(out.sample.v_d).norm());
            tau_min = tau_min.min(out.sample.tau);
        } else if started.is_some() {
            break;
        }
    }
    assert_eq!(rig.core.mode(), Mode::Idle, "{:?}", rig.core.fault());
    // The lead was felt: tau fell to two thirds of tau_s and less. (After the release the
    // phase pauses for about a second while the arm falls back onto the path, so the whole
    // cycle is no shorter: docs/control.md.)
    assert!(tau_min < 3.0, "tau at least {tau_min} s");
    // And the reference's speed stayed at the governor's bound, to within one period's change.
    let bound = bridge::GOVERNED_SPEED_SHARE * limit;
    assert!(
        v_d_max > 0.95 * bound && v_d_max < 1.01 * bound,
        "reference at most {v_d_max} m/s against the governor's {bound}"
    );
}

/// A rig whose supervisor faults above `max_speed` (m/s), with the point mass at home.
fn with_max_speed(max_speed: f64) -> Rig {
    with_max_speed_on(max_speed, Rig::point_mass())
}

fn with_max_speed_on(max_speed: f64, mut rig: Rig) -> Rig {
    let mut config = CoreConfig::default();
    config.limits.max_speed = max_speed;
    rig.core = BridgeCore::new(config, ValidParams::default()).unwrap();
    rig
}

/// The point mass's inertia at home, the oracle of the brake's stopping distance.
fn home_inertia() -> nalgebra::Matrix3<f64> {
    let mut arm = SimulatedArm::new(isir(), limits_set_a(), ArmParams::default(), home());
    let lambda = arm.measure(&Vec3::zeros()).lambda;
    (lambda + lambda.transpose()) * 0.5
}

#[test]
fn a_fault_at_jog_speed_brakes_the_arm_then_holds_it_then_hands_it_to_the_robots_hold() {
    // A 40 N jog drives the set-point at the jog's 0.15 m/s; the supervisor faults once the
    // arm passes 0.12 m/s.
    let mut rig = with_max_speed(0.12);
    rig.run(0.05);
    rig.tamper = operator_until(Vec3::new(40.0, 0.0, 0.0), f64::INFINITY);
    let faulted = rig.run_until(2.0, |o| o.mode == Mode::Fault);
    assert_eq!(faulted.mode, Mode::Fault, "no fault");
    assert!(matches!(rig.core.fault(), Some(Fault::Speed { .. })));
    assert!(faulted.stopping && !faulted.hand_over);
    // The faulting period's measurement: where and how fast the arm was.
    let (at_fault, v0) = (Vec3::from(faulted.sample.p), Vec3::from(faulted.sample.v));
    assert!(v0.norm() > 0.12, "{v0}");
    // Braked with damping only (200 N s/m): the force opposes the motion, and no operator's
    // force acts in a fault.
    assert!(faulted.f_c.dot(&v0) < 0.0 && faulted.f_op == Vec3::zeros());
    // Then at rest: held, and after 100 periods at rest handed to the robot's hold.
    let mut rest_at = None;
    for i in 0..2000 {
        let out = rig.step();
        assert!(out.stopping, "the protective stop stays in force");
        assert!(out.f_c.norm() <= 280.0);
        let v = rig.plant.state().1;
        if rest_at.is_none() && out.sample.v.iter().map(|c| c * c).sum::<f64>().sqrt() <= 0.01 {
            rest_at = Some(i);
        }
        if out.hand_over {
            let rest = rest_at.expect("handed over only at rest");
            assert!(
                i >= rest + 99,
                "handed over {i} periods in, at rest from {rest}"
            );
            assert!(v.norm() <= 0.01, "{v}");
            break;
        }
        assert!(i < 1999, "never handed over");
    }
    // The stopping distance under damping alone, Lambda v0 / d, is the oracle: the hold takes
    // over at 0.01 m/s, so the arm travels about that and no more than 10 mm.
    let travel = (rig.plant.state().0 - at_fault).norm();
    let braked = (home_inertia() * v0).norm() / 200.0;
    assert!(travel <= 0.010, "{travel} m after the fault");
    assert!(
        (travel - braked).abs() <= 0.0015,
        "travelled {travel} m, damping alone stops in {braked} m"
    );
}

#[test]
fn a_jog_while_the_robot_does_not_execute_commands_winds_nothing_up() {
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    // 40 N, the whole time; the robot does not listen for a second (FRI monitor mode).
    let (from, to) = (rig.t + 0.2, rig.t + 1.2);
    rig.tamper = Box::new(move |t, s| {
        s.operator = Some(OperatorInput {
            force: Vec3::new(40.0, 0.0, 0.0),
            age: 0.0,
        });
        s.operator_delay_ms = Some(3.0);
        s.commandable = !(from..to).contains(&t);
    });
    rig.run(0.2);
    let mut listening_again = None;
    while rig.t < to + 0.5 {
        let t = rig.t;
        let out = rig.step();
        if (from..to).contains(&t) {
            // Nothing accumulates: the set-point is the measured pose, no jog acts.
            assert_eq!(out.sample.p_d, out.sample.p, "at {t}");
            assert_eq!(out.sample.v_d, [0.0; 3]);
            assert_eq!(out.sample.f_op, [0.0; 3]);
        } else if t >= to && listening_again.is_none() {
            listening_again = Some(out);
        }
        assert_eq!(out.mode, Mode::Idle, "{:?}", rig.core.fault());
    }
    // The first period it listens again commands the pose the arm is at.
    let first = listening_again.unwrap();
    let p = Vec3::from(first.sample.p);
    assert!(first.f_c.norm() < 5.0, "{}", first.f_c);
    assert!((Vec3::from(first.sample.p_d) - p).norm() < 0.2e-3);
    assert!(rig.core.force_limited() == 0);
}

#[test]
fn the_protective_stop_follows_the_arm_while_the_robot_holds_it_itself() {
    // A fault, then the robot's own hold (the link handed the arm over): whatever moves the
    // arm meanwhile, the core's hold is where the arm is when the robot listens again.
    let mut rig = with_max_speed(0.12);
    rig.run(0.05);
    rig.tamper = operator_until(Vec3::new(40.0, 0.0, 0.0), f64::INFINITY);
    rig.run_until(2.0, |o| o.mode == Mode::Fault);
    rig.run(0.5);
    rig.tamper = Box::new(|_, s| s.commandable = false);
    rig.push = Vec3::new(0.0, 10.0, 0.0);
    rig.run(0.3);
    rig.push = Vec3::zeros();
    let out = rig.run(0.5);
    assert_eq!(out.sample.p_d, out.sample.p);
    rig.tamper = Box::new(|_, _| {});
    let out = rig.step();
    assert!(out.f_c.norm() < 5.0, "{}", out.f_c);
}

#[test]
fn a_jog_against_a_wall_presses_with_at_most_the_cap_and_lets_go_at_the_deadman() {
    // A wall 3 cm ahead along +x; the operator jogs into it with 40 N (0.15 m/s) for 2 s.
    let mut rig = Rig::point_mass();
    rig.run(0.05);
    let x0 = rig.plant.state().0.x;
    rig.wall = Some(sim::Wall::across(0, x0 + 0.03, true));
    let last = rig.t + 2.0;
    rig.tamper = operator_until(Vec3::new(40.0, 0.0, 0.0), last);
    let mut touched = None;
    let mut peak = 0.0f64;
    let mut held = 0.0f64;
    while rig.t < last {
        let out = rig.step();
        assert_eq!(out.mode, Mode::Idle, "{:?}", rig.core.fault());
        let f = rig.contact.norm();
        if f > 0.0 && touched.is_none() {
            touched = Some(rig.t);
        }
        peak = peak.max(f);
        // After the impact's transient (0.3 s), what the jog holds against the wall.
        if touched.is_some_and(|t| rig.t > t + 0.3) {
            held = held.max(f);
        }
        // The leash is along the jog (+x).
        let lead = out.sample.p_d[0] - out.sample.p[0];
        assert!(lead <= 0.015 + 1e-9, "the set-point led by {lead} m");
    }
    assert!(touched.is_some(), "the arm never reached the wall");
    eprintln!("against the wall: peak {peak:.1} N at the impact, {held:.1} N held");
    assert!(
        held <= 40.0 && held > 20.0,
        "held against the wall with {held} N"
    );
    // The deadman expires 0.1 s after the last sample; within 0.1 s of it the set-point is
    // re-seated where the arm is and the wall is let go of.
    let deadman = last + 0.1;
    while rig.t < deadman + 0.1 {
        rig.step();
    }
    let after = rig.contact.norm();
    eprintln!("100 ms after the deadman: {after:.2} N");
    assert!(
        after < 5.0,
        "still {after} N on the wall 100 ms after the deadman"
    );
    // And it stays let go of: the hold is where the arm came to rest.
    for _ in 0..500 {
        let out = rig.step();
        assert!(rig.contact.norm() < 5.0, "{}", rig.contact.norm());
        assert_eq!(out.mode, Mode::Idle);
    }
}

/// The moment has a budget as the force has (`limits.max_command_moment`): a twist that makes
/// the controller's moment exceed a tightened 1 Nm is a fault naming the moment, and no period
/// before it sent a moment above the cap.
#[test]
fn a_moment_above_its_budget_is_a_fault() {
    let params = ArmParams {
        friction_fraction: 0.0,
        ..ArmParams::default()
    };
    let arm = SimulatedArm::new(isir(), limits_set_a(), params, home());
    let start = sim::quaternion(&arm.flange_rotation());
    let mut rig = Rig::new(Box::new(arm));
    let mut config = CoreConfig::default();
    config.limits.max_command_moment = 1.0;
    rig.core = BridgeCore::new(config, ValidParams::default()).unwrap();
    let turned = UnitQuaternion::from_scaled_axis(Vec3::z() * 30f64.to_radians()) * start;
    let wrist = VirtualWrist::new(WristParams::default(), 0.5, 5.5, move |_| {
        (turned, Vec3::zeros())
    });
    rig.twist = Box::new(move |t, q, w| wrist.moment(t, q, w));
    rig.run(0.05);
    rig.start_cycle(3.0);
    let mut largest: f64 = 0.0;
    let mut out = rig.step();
    for _ in 0..30_000 {
        out = rig.step();
        if let Some(p) = &out.pose {
            largest = largest.max(p.m_c.norm());
        }
        if out.mode == Mode::Fault || (out.mode == Mode::Idle && out.sample.t > 1.0) {
            break;
        }
    }
    for e in &rig.events {
        if let BridgeEvent::Faulted { fault } = e {
            assert!(
                matches!(fault, Fault::CommandMoment { moment } if *moment > 1.0),
                "{fault:?}"
            );
        }
    }
    assert_eq!(out.mode, Mode::Fault, "{:?}", rig.events);
    assert!(largest <= 1.0 + 1e-9, "a moment of {largest} Nm was sent");
}

/// The same fault on the simulated LWR4+ (the in-process simulator's arm, with its KUKA layer
/// and residual friction): the arm stops within 10 mm of where it faulted, at rest, held.
#[test]
fn a_fault_at_jog_speed_on_the_simulated_lwr4_stops_the_arm_within_10_mm() {
    let arm = SimulatedArm::new(isir(), limits_set_a(), ArmParams::default(), home());
    let mut rig = with_max_speed_on(0.12, Rig::new(Box::new(arm)));
    rig.run(0.05);
    rig.tamper = operator_until(Vec3::new(40.0, 0.0, 0.0), f64::INFINITY);
    let faulted = rig.run_until(2.0, |o| o.mode == Mode::Fault);
    assert!(
        matches!(rig.core.fault(), Some(Fault::Speed { .. })),
        "{:?}",
        rig.core.fault()
    );
    let at_fault = Vec3::from(faulted.sample.p);
    let out = rig.run_until(2.0, |o| o.hand_over);
    assert!(out.hand_over && out.stopping, "never at rest");
    let travel = (rig.plant.state().0 - at_fault).norm();
    eprintln!(
        "the simulated LWR4+ travelled {:.1} mm after the fault",
        travel * 1e3
    );
    assert!(travel <= 0.010, "{travel} m after the fault");
    let held = rig.plant.state().0;
    rig.run(0.5);
    assert!(
        (rig.plant.state().0 - held).norm() < 1e-3,
        "held where it stopped"
    );
}

/// An operator sending `force` in bursts: fresh samples for 0.2 s, then none for 0.2 s (longer
/// than the deadman and its ramp), as a stalled browser or network delivers them.
fn operator_in_bursts(force: Vec3) -> Tamper {
    Box::new(move |t, s| {
        let since = t % 0.4;
        s.operator = Some(OperatorInput {
            force,
            age: (since - 0.2).max(0.0),
        });
        s.operator_delay_ms = Some(3.0);
    })
}

/// A jog on the simulated LWR4+ (its coupled joint dynamics and KUKA layer, with which the
/// arm's small lateral errors are real) goes where it is pushed: along the operator's force,
/// not across it, also while the jog's leash binds at its start and when the operator's
/// samples come in bursts, each ending the jog and re-seating its hold.
#[test]
fn a_jog_on_the_simulated_lwr4_goes_along_the_operators_force() {
    for bursts in [false, true] {
        let arm = SimulatedArm::new(isir(), limits_set_a(), ArmParams::default(), home());
        let mut rig = Rig::new(Box::new(arm));
        rig.run(0.3);
        let mut worst: f64 = 0.0;
        for force in [
            Vec3::new(20.0, 0.0, 0.0),
            Vec3::new(0.0, -20.0, 0.0),
            Vec3::new(0.0, 0.0, 20.0),
        ] {
            let from = rig.plant.state().0;
            let along = force.normalize();
            let seconds = if bursts { 2.0 } else { 0.5 };
            rig.tamper = if bursts {
                operator_in_bursts(force)
            } else {
                operator_until(force, rig.t + seconds)
            };
            for _ in 0..(seconds / DT) as usize {
                rig.step();
                let d = rig.plant.state().0 - from;
                worst = worst.max((d - along * d.dot(&along)).norm());
            }
            let d = rig.plant.state().0 - from;
            assert!(d.dot(&along) > 0.03, "the jog along {along} moved {d}");
            rig.tamper = Box::new(|_, _| {});
            rig.run(1.0);
        }
        eprintln!(
            "the simulated LWR4+'s jogs{} strayed at most {:.2} mm across their force",
            if bursts { " in bursts" } else { "" },
            worst * 1e3
        );
        // Over 5 to 15 cm of jog: the hold's own lateral error on this arm is up to about
        // 2 mm (re-seating the whole set-point at each burst's end made it 6.8 mm).
        assert!(worst < 3e-3, "{worst} m across the jog");
    }
}

/// With the disturbance observer on (`impedance.observer_hz`), the bridge tares the force
/// estimate over the idle rest before a cycle, so a disturbance no sensor sees (2 N against
/// +x, as residual friction would be) is cancelled and the cycle tracks its reference; started
/// without that rest, the observer's fallback tare on the cycle's first periods takes the
/// disturbance for the estimate's bias, and the arm lags by the analytic `d / (k_c + k)`.
#[test]
fn the_observer_is_tared_over_the_idle_rest_and_cancels_an_unmeasured_disturbance() {
    let lag = |rest: f64| {
        let mut rig = Rig::new(Box::new(SensedPointMass::at_home(ArmParams {
            force_noise: 0.0,
            force_bias: [1.0, -1.5, 0.8],
            ..ArmParams::default()
        })));
        rig.with_model = true;
        rig.disturbance = Vec3::new(-2.0, 0.0, 0.0);
        let mut gains = ControllerParams::default();
        gains.impedance.observer_hz = 2.0;
        rig.core
            .apply(BridgeCommand::SetGains(Box::new(
                ValidParams::new(gains).unwrap(),
            )))
            .unwrap();
        rig.run(rest);
        rig.start_cycle(4.0);
        let mut worst: f64 = 0.0;
        let mut k = 0.0;
        while rig.t < rest + 8.0 {
            let out = rig.step();
            if out.mode == Mode::Running && out.sample.tau > 0.0 && rig.t > rest + 3.0 {
                let e = Vec3::from(out.sample.p) - Vec3::from(out.sample.p_d);
                worst = worst.max(e.x.abs());
                k = out.sample.k;
            }
        }
        assert!(k > 0.0, "the cycle ran: {:?}", rig.events);
        (worst, k)
    };
    let (tared, _) = lag(1.5);
    let (untared, k) = lag(0.05);
    let analytic = 2.0 / (ControllerParams::default().impedance.k_c + k);
    eprintln!(
        "an unmeasured 2 N: {:.3} mm behind after the idle rest's tare, {:.3} mm without it (d / (k_c + k) = {:.3} mm)",
        tared * 1e3,
        untared * 1e3,
        analytic * 1e3
    );
    assert!(tared < 0.2 * analytic, "{tared} m with the rest's tare");
    assert!(
        (untared - analytic).abs() < 0.3 * analytic,
        "{untared} m without it, against {analytic} m"
    );
}
