//! The loop thread with the simulator: commands in, samples, events, health and recordings
//! out, and a publishing side that stalls without the loop noticing.

use std::time::{Duration, Instant};

use bridge::link::{Pacing, SimLink};
use bridge::runtime::{BridgeHandle, LoopConfig, RealTime, Request, spawn};
use bridge::{BridgeCommand, BridgeCore, BridgeEvent, CoreConfig};
use control::{TrainOptions, ValidParams, train};
use sim::ArmParams;
use sim::scenario::reference_demonstration;

fn start(pacing: Pacing, config: LoopConfig) -> BridgeHandle {
    let core = BridgeCore::new(CoreConfig::default(), ValidParams::default()).unwrap();
    // No residual friction: the lag it causes stretches tau (docs/reproduction.md) and with
    // it the test.
    let params = ArmParams {
        friction_fraction: 0.0,
        ..ArmParams::default()
    };
    let link = SimLink::new(params, Duration::from_millis(1), pacing);
    spawn(core, Box::new(link), config)
}

fn virtual_config() -> LoopConfig {
    LoopConfig {
        realtime: None,
        report_every: Duration::from_millis(50),
        ..LoopConfig::default()
    }
}

fn wait_for(
    h: &mut BridgeHandle,
    limit: Duration,
    mut want: impl FnMut(&BridgeEvent) -> bool,
    samples: &mut Vec<u64>,
) -> bool {
    let end = Instant::now() + limit;
    while Instant::now() < end {
        while let Ok(s) = h.samples.pop() {
            samples.push(s.seq);
        }
        while let Ok(e) = h.events.pop() {
            if want(&e) {
                return true;
            }
        }
        std::thread::yield_now();
    }
    false
}

#[test]
fn a_cycle_through_the_queues() {
    let mut h = start(Pacing::Virtual, virtual_config());
    let model = train(&reference_demonstration(3.0), &TrainOptions::default()).unwrap();
    h.requests
        .push(Request::new(
            1,
            BridgeCommand::LoadModel(Box::new(model), None),
        ))
        .unwrap();
    h.requests
        .push(Request::new(2, BridgeCommand::StartCycle))
        .unwrap();
    let mut seqs = Vec::new();
    assert!(wait_for(
        &mut h,
        Duration::from_secs(60),
        |e| matches!(e, BridgeEvent::CycleFinished { .. }),
        &mut seqs
    ));
    let r1 = h.replies.pop().unwrap();
    let r2 = h.replies.pop().unwrap();
    assert_eq!((r1.id, r2.id), (1, 2));
    assert!(r1.result.is_ok() && r2.result.is_ok(), "{r1:?} {r2:?}");
    let rec = loop {
        if let Ok(r) = h.recordings.pop() {
            break r;
        }
        std::thread::yield_now();
    };
    // The 3 s movement, untouched, lasts 3 s (one sample a period).
    let n = rec.samples.len() as f64;
    assert!(
        rec.complete && (n / 3000.0 - 1.0).abs() < 0.03,
        "{n} samples"
    );
    // The queue kept up: consecutive periods.
    for w in seqs.windows(2) {
        assert_eq!(w[1], w[0] + 1);
    }
    // Hand the buffer back for the next cycle.
    h.buffers.push(rec.samples).unwrap();
    h.stop().unwrap();
}

#[test]
fn a_stalled_publisher_costs_samples_not_periods() {
    let mut h = start(
        Pacing::Virtual,
        LoopConfig {
            sample_queue: 256,
            ..virtual_config()
        },
    );
    // Nobody drains the samples until a health report counts drops, however long the host
    // takes to run the loop that far.
    let end = Instant::now() + Duration::from_secs(30);
    let last = loop {
        if let Ok(r) = h.health.pop()
            && r.queue_drops > 0
        {
            break r;
        }
        assert!(Instant::now() < end, "no drops counted in 30 s");
        std::thread::yield_now();
    };
    // Every period ran and made a sample: the 256 the queue holds, then the dropped ones.
    assert!(
        last.seq >= 256 + last.queue_drops,
        "the loop ran on: {last:?}"
    );
    // Draining again, samples flow with consecutive numbers.
    while h.samples.pop().is_ok() {}
    let mut next = || loop {
        if let Ok(s) = h.samples.pop() {
            break s.seq;
        }
        assert!(Instant::now() < end + Duration::from_secs(30), "no sample");
        std::thread::yield_now();
    };
    let a = next();
    let b = next();
    assert_eq!(b, a + 1);
    h.stop().unwrap();
}

#[test]
fn the_real_time_pacing_reports_its_health() {
    let mut h = start(
        Pacing::RealTime,
        LoopConfig {
            realtime: Some(RealTime {
                lock_memory: false,
                ..RealTime::default()
            }),
            report_every: Duration::from_millis(200),
            ..LoopConfig::default()
        },
    );
    // Three reports, however long the host takes to make them.
    let end = Instant::now() + Duration::from_secs(30);
    let mut reports = Vec::new();
    while reports.len() < 3 {
        while h.samples.pop().is_ok() {}
        if let Ok(r) = h.health.pop() {
            reports.push(r);
        }
        assert!(Instant::now() < end, "{} reports in 30 s", reports.len());
        std::thread::yield_now();
    }
    // Every period between two reports was timed once, as the period counter says (how many
    // fit in a report is the machine's business: counts, not timing, are asserted).
    for w in reports.windows(2) {
        let periods = w[1].seq - w[0].seq;
        assert!(
            periods > 0 && w[1].wakeup.count == periods && w[1].compute.count == periods,
            "{periods} periods between {:?} and {:?}",
            w[0],
            w[1]
        );
    }
    assert_eq!(reports[2].fri_state, 2);
    h.stop().unwrap();
}

#[test]
fn invalid_commands_are_refused_with_a_reply() {
    let mut h = start(Pacing::Virtual, virtual_config());
    h.requests
        .push(Request::new(7, BridgeCommand::StartCycle))
        .unwrap();
    let reply = loop {
        if let Ok(r) = h.replies.pop() {
            break r;
        }
        std::thread::yield_now();
    };
    assert_eq!(reply.id, 7);
    assert_eq!(
        reply.result.unwrap_err().to_string(),
        "no model loaded: a cycle needs one"
    );
    h.stop().unwrap();
}

fn reply(h: &mut BridgeHandle) -> bridge::runtime::Reply {
    let end = Instant::now() + Duration::from_secs(30);
    loop {
        if let Ok(r) = h.replies.pop() {
            return r;
        }
        assert!(Instant::now() < end, "no reply");
        std::thread::yield_now();
    }
}

#[test]
fn a_command_past_its_deadline_is_dropped_unapplied() {
    let mut h = start(Pacing::Virtual, virtual_config());
    let model = train(&reference_demonstration(3.0), &TrainOptions::default()).unwrap();
    // As if it had waited in the queue while the loop was held off for 1.5 s.
    let mut late = Request::new(1, BridgeCommand::LoadModel(Box::new(model), None));
    late.deadline = Instant::now() - Duration::from_millis(500);
    h.requests.push(late).unwrap();
    let r = reply(&mut h);
    assert_eq!(r.id, 1);
    let err = r.result.unwrap_err();
    assert!(
        matches!(err, bridge::CommandError::Expired { waited_ms } if waited_ms >= 1500),
        "{err}"
    );
    // Nothing was swapped in: a cycle still has no model.
    h.requests
        .push(Request::new(2, BridgeCommand::StartCycle))
        .unwrap();
    let r = reply(&mut h);
    assert_eq!(r.result.unwrap_err(), bridge::CommandError::NoModel);
    // The positive control, on the same queue: a model in time is applied, and the loop's
    // events up to its cycle's start hold one swap, its own.
    let model = train(&reference_demonstration(3.0), &TrainOptions::default()).unwrap();
    h.requests
        .push(Request::new(
            3,
            BridgeCommand::LoadModel(Box::new(model), None),
        ))
        .unwrap();
    assert_eq!(reply(&mut h).result, Ok(()));
    h.requests
        .push(Request::new(4, BridgeCommand::StartCycle))
        .unwrap();
    assert_eq!(reply(&mut h).result, Ok(()));
    let (mut seqs, mut swaps) = (Vec::new(), 0);
    assert!(wait_for(
        &mut h,
        Duration::from_secs(60),
        |e| {
            swaps += usize::from(matches!(e, BridgeEvent::ModelSwapped));
            matches!(e, BridgeEvent::CycleStarted { .. })
        },
        &mut seqs
    ));
    assert_eq!(swaps, 1, "one model swapped in: the one in time");
    h.stop().unwrap();
}

/// A robot link whose controller never connects.
struct Unconnected;

impl bridge::link::RobotLink for Unconnected {
    fn next(&mut self) -> Result<bridge::link::Period, bridge::link::LinkError> {
        std::thread::sleep(Duration::from_millis(1));
        Err(bridge::link::LinkError::NotConnected)
    }
    fn send(&mut self, _: &bridge::StepOutput) -> Result<(), bridge::link::LinkError> {
        unreachable!("nothing is sent before a measurement")
    }
    fn status(&self) -> bridge::link::LinkStatus {
        bridge::link::LinkStatus::default()
    }
    fn is_simulated(&self) -> bool {
        false
    }
}

#[test]
fn without_a_measurement_motion_commands_are_refused_at_once_not_queued() {
    let core = BridgeCore::new(CoreConfig::default(), ValidParams::default()).unwrap();
    let mut h = spawn(core, Box::new(Unconnected), virtual_config());
    let model = train(&reference_demonstration(3.0), &TrainOptions::default()).unwrap();
    let commands = [
        BridgeCommand::LoadModel(Box::new(model), None),
        BridgeCommand::StartCycle,
        BridgeCommand::StartTeach,
    ];
    for (id, command) in (1..).zip(commands) {
        h.requests.push(Request::new(id, command)).unwrap();
        let r = reply(&mut h);
        assert_eq!(r.id, id);
        assert_eq!(r.result, Err(bridge::CommandError::NoMeasurement));
    }
    // What does not move the robot applies.
    h.requests
        .push(Request::new(9, BridgeCommand::Stop))
        .unwrap();
    assert_eq!(reply(&mut h).result, Ok(()));
    h.stop().unwrap();
}

#[test]
fn a_loop_that_dies_says_why() {
    for (fault, expected) in [
        (
            bridge::link::InjectedFault::Panic,
            "panicked: injected fault",
        ),
        (bridge::link::InjectedFault::SendError, "injected fault"),
        // Alive but stuck: the watchdog (200 ms by default) declares it hung.
        (
            bridge::link::InjectedFault::Hang,
            "the control loop hung: no period completed for",
        ),
    ] {
        let core = BridgeCore::new(CoreConfig::default(), ValidParams::default()).unwrap();
        let link = SimLink::new(
            ArmParams::default(),
            Duration::from_millis(1),
            Pacing::Virtual,
        )
        .with_injected_fault(fault, 100);
        let h = spawn(core, Box::new(link), virtual_config());
        let end = Instant::now() + Duration::from_secs(30);
        while h.control.is_running() {
            assert!(Instant::now() < end, "the loop did not end");
            std::thread::yield_now();
        }
        let err = h.stop().unwrap_err().to_string();
        assert!(err.contains(expected), "{fault:?}: {err}");
    }
}

/// The watchdog trips on a hung loop only: a loop that keeps its periods runs on past many
/// times the bound (the positive control), one stuck in its link is declared hung.
#[test]
fn the_watchdog_trips_on_a_hung_loop_and_not_on_a_running_one() {
    let bound = Duration::from_millis(50);
    let config = LoopConfig {
        watchdog: Some(bound),
        ..virtual_config()
    };
    let core = BridgeCore::new(CoreConfig::default(), ValidParams::default()).unwrap();
    let link = SimLink::new(
        ArmParams::default(),
        Duration::from_millis(1),
        Pacing::RealTime,
    );
    let mut h = spawn(core, Box::new(link), config);
    // Ten times the bound of periods, in robot time.
    let mut last = 0;
    let end = Instant::now() + Duration::from_secs(30);
    while last < 500 && Instant::now() < end {
        while let Ok(s) = h.samples.pop() {
            last = s.seq;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(last >= 500, "{last} periods");
    assert!(h.control.is_running() && h.control.hung().is_none());
    h.stop().unwrap();

    let core = BridgeCore::new(CoreConfig::default(), ValidParams::default()).unwrap();
    let link = SimLink::new(
        ArmParams::default(),
        Duration::from_millis(1),
        Pacing::RealTime,
    )
    .with_injected_fault(bridge::link::InjectedFault::Hang, 100);
    let h = spawn(core, Box::new(link), config);
    let end = Instant::now() + Duration::from_secs(30);
    while h.control.is_running() {
        assert!(Instant::now() < end, "the hung loop was not caught");
        std::thread::sleep(Duration::from_millis(5));
    }
    let hung = h.control.hung().expect("declared hung");
    assert!(hung >= bound, "{hung:?}");
    assert!(matches!(h.stop(), Err(bridge::runtime::LoopExit::Hung(_))));
}
