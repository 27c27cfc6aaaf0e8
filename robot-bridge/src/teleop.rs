//! The remote operator's samples on their way from Zenoh to the loop: checked where they
//! arrive (malformed, out of order, stale), then handed over without locks.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use contract::TeleopSample;
use control::{OperatorInput, Vec3};

use crate::seqlock::SeqCell;

/// Nanoseconds on the monotonic clock since the first call in this process: the one time
/// base of the writer (the subscriber) and the reader (the loop).
pub fn monotonic_ns() -> u64 {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    EPOCH.get_or_init(Instant::now).elapsed().as_nanos() as u64
}

/// Why a sample was not taken.
#[derive(Debug, Clone, PartialEq)]
pub enum Refused {
    /// Not the payload, or a force component out of range.
    Malformed(String),
    /// Its `seq` is not above the last one taken, which arrived less than `max_age` ago.
    OutOfOrder {
        /// Its seq.
        seq: u64,
        /// The last one taken.
        last: u64,
    },
    /// Older than `max_age` when it arrived (or stamped that far ahead).
    Stale {
        /// Arrival minus stamp, ms (negative: stamped in the future).
        age_ms: f64,
    },
    /// The robot does not execute commands now (FRI monitor mode, drives off, no
    /// measurement): a jog would wind the set-point up against an arm that does not follow.
    NotCommandable,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refused::Malformed(why) => write!(f, "teleop: {why}"),
            Refused::OutOfOrder { seq, last } => {
                write!(
                    f,
                    "teleop: seq {seq} is not above the last one taken, {last}"
                )
            }
            Refused::Stale { age_ms } => write!(f, "teleop: stale, {age_ms:.1} ms old"),
            Refused::NotCommandable => f.write_str(
                "teleop: the robot does not execute commands now (FRI monitor mode, drives off or no measurement)",
            ),
        }
    }
}

/// The newest operator sample, written by one thread and read by the loop each period
/// without locks (a sequence lock), and the counters the health report carries.
#[derive(Debug, Default)]
pub struct TeleopSlot {
    /// x, y, z (f64 bits), [`monotonic_ns`] at arrival (0 before the first sample), and the
    /// arrival minus the stamp, ns (f64 bits).
    cell: SeqCell<5>,
    /// Samples taken.
    pub received: AtomicU64,
    /// Samples dropped as stale.
    pub stale: AtomicU64,
    /// Samples dropped as malformed or out of order.
    pub rejected: AtomicU64,
    /// Samples refused because the robot did not execute commands when they arrived.
    pub refused: AtomicU64,
    /// Whether the robot executes commands: the loop sets it every period from the link's
    /// state, and samples arriving while it is false are refused.
    pub commandable: AtomicBool,
}

/// The subscriber's side: the last `seq` taken and the age limit.
#[derive(Debug)]
pub struct TeleopReceiver {
    /// The last `seq` taken and when ([`monotonic_ns`]).
    last: Option<(u64, u64)>,
    max_age_ns: f64,
}

impl TeleopReceiver {
    /// A receiver dropping samples older than `max_age` seconds.
    pub fn new(max_age: f64) -> Self {
        Self {
            last: None,
            max_age_ns: max_age * 1e9,
        }
    }

    /// Checks one payload that arrived at `now_wall_ns` (Unix ns) and hands it to `slot`, or
    /// says why not (and counts it).
    pub fn take(
        &mut self,
        slot: &TeleopSlot,
        payload: &[u8],
        now_wall_ns: u64,
    ) -> Result<(), Refused> {
        let result = self.check(payload, now_wall_ns).and_then(|taken| {
            if slot.commandable.load(Ordering::Acquire) {
                Ok(taken)
            } else {
                Err(Refused::NotCommandable)
            }
        });
        match &result {
            Ok((sample, delay_ns)) => {
                slot.set(sample.force, *delay_ns);
                slot.received.fetch_add(1, Ordering::Relaxed);
                self.last = Some((sample.seq, monotonic_ns()));
            }
            Err(Refused::Stale { .. }) => {
                slot.stale.fetch_add(1, Ordering::Relaxed);
            }
            Err(Refused::NotCommandable) => {
                slot.refused.fetch_add(1, Ordering::Relaxed);
            }
            Err(_) => {
                slot.rejected.fetch_add(1, Ordering::Relaxed);
            }
        }
        result.map(|_| ())
    }

    fn check(&self, payload: &[u8], now_wall_ns: u64) -> Result<(TeleopSample, f64), Refused> {
        let sample: TeleopSample = serde_json::from_slice(payload).map_err(|e| {
            Refused::Malformed(format!(
                "{e}; expected {{\"seq\": n, \"stamp_ns\": t, \"force\": [x, y, z]}}"
            ))
        })?;
        if let Some((i, c)) = sample.invalid_component() {
            return Err(Refused::Malformed(format!(
                "force[{i}] = {c}: each component finite and within {} N",
                contract::TELEOP_FORCE_MAX
            )));
        }
        // Order counts within the time a sample stays fresh: after a pause that long, a new
        // operator session (a restarted sender counting from 1 again) is taken as it comes.
        if let Some((last, at)) = self.last
            && sample.seq <= last
            && ((monotonic_ns().saturating_sub(at)) as f64) < self.max_age_ns
        {
            return Err(Refused::OutOfOrder {
                seq: sample.seq,
                last,
            });
        }
        let delay_ns = (i128::from(now_wall_ns) - i128::from(sample.stamp_ns)) as f64;
        if delay_ns.abs() > self.max_age_ns {
            return Err(Refused::Stale {
                age_ms: delay_ns / 1e6,
            });
        }
        Ok((sample, delay_ns))
    }
}

impl TeleopSlot {
    fn set(&self, f: [f64; 3], delay_ns: f64) {
        self.cell.write([
            f[0].to_bits(),
            f[1].to_bits(),
            f[2].to_bits(),
            monotonic_ns().max(1),
            delay_ns.to_bits(),
        ]);
    }

    /// The newest sample at `now_ns` ([`monotonic_ns`]), with its delay in ms; none before
    /// the first, or while the writer is mid-update (the loop reads through a
    /// [`TeleopView`], which keeps the sample it read before).
    pub fn get(&self, now_ns: u64) -> Option<(OperatorInput, f64)> {
        decode(self.cell.read()?, now_ns)
    }
}

/// The sample in `words` as seen at `now_ns`: its force, its age and its delay in ms.
fn decode(words: [u64; 5], now_ns: u64) -> Option<(OperatorInput, f64)> {
    let [x, y, z, arrived, delay] = words;
    if arrived == 0 {
        return None;
    }
    let force = Vec3::new(f64::from_bits(x), f64::from_bits(y), f64::from_bits(z));
    let age = now_ns.saturating_sub(arrived) as f64 * 1e-9;
    Some((OperatorInput { force, age }, f64::from_bits(delay) / 1e6))
}

/// The loop's view of a [`TeleopSlot`]: the newest whole sample it has read.
///
/// A read that a write keeps overlapping (the receiving thread preempted in the middle of
/// its update, which a loaded host does for milliseconds) keeps the sample read before, whose
/// age goes on growing: the deadman, not the collision, ends an operator's force. Before, such
/// a period saw no operator at all, so the force faded by a rate-limit step and the state
/// named no delay for a force still acting (zenoh.rs's late operator under load).
#[derive(Debug)]
pub struct TeleopView {
    slot: std::sync::Arc<TeleopSlot>,
    last: Option<[u64; 5]>,
}

impl TeleopView {
    /// A view of `slot`, with nothing read yet.
    pub fn new(slot: std::sync::Arc<TeleopSlot>) -> Self {
        Self { slot, last: None }
    }

    /// The slot viewed (its counters).
    pub fn slot(&self) -> &TeleopSlot {
        &self.slot
    }

    /// The newest whole sample at `now_ns` ([`monotonic_ns`]) with its delay in ms: the one
    /// in the slot, or, while a write is half done, the one read before. Allocation-free.
    pub fn get(&mut self, now_ns: u64) -> Option<(OperatorInput, f64)> {
        if let Some(words) = self.slot.cell.read() {
            self.last = Some(words);
        }
        decode(self.last?, now_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NOW: u64 = 1_700_000_000_000_000_000;

    /// A slot of a robot that executes commands.
    fn listening() -> TeleopSlot {
        let slot = TeleopSlot::default();
        slot.commandable.store(true, Ordering::Release);
        slot
    }

    fn payload(seq: u64, stamp_ns: u64, force: &str) -> Vec<u8> {
        format!("{{\"seq\": {seq}, \"stamp_ns\": {stamp_ns}, \"force\": {force}}}").into_bytes()
    }

    #[test]
    fn a_sample_is_taken_and_read_with_its_delay() {
        let slot = listening();
        assert_eq!(slot.get(monotonic_ns()), None);
        let mut r = TeleopReceiver::new(0.25);
        r.take(&slot, &payload(1, NOW - 5_000_000, "[20, 0, 0]"), NOW)
            .unwrap();
        let (input, delay_ms) = slot.get(monotonic_ns()).unwrap();
        assert_eq!(input.force, Vec3::new(20.0, 0.0, 0.0));
        assert!((delay_ms - 5.0).abs() < 1e-9);
        assert!(input.age >= 0.0 && input.age < 1.0);
        assert_eq!(slot.received.load(Ordering::Relaxed), 1);
    }

    #[test]
    fn the_loop_keeps_the_sample_it_read_while_a_write_is_half_done() {
        let slot = std::sync::Arc::new(listening());
        let mut view = TeleopView::new(slot.clone());
        assert_eq!(
            view.get(monotonic_ns()),
            None,
            "nothing before the first sample"
        );
        let mut r = TeleopReceiver::new(0.25);
        r.take(&slot, &payload(1, NOW - 5_000_000, "[20, 0, 0]"), NOW)
            .unwrap();
        let (first, _) = view.get(monotonic_ns()).unwrap();
        // The writer stopped between its two version steps: the slot reads as nothing.
        slot.cell.begin_write_for_test();
        assert_eq!(slot.get(monotonic_ns()), None);
        // The loop's view still has the sample, older now (the deadman counts from its
        // arrival), with its delay.
        let later = monotonic_ns() + 50_000_000;
        let (held, delay_ms) = view.get(later).unwrap();
        assert_eq!(held.force, Vec3::new(20.0, 0.0, 0.0));
        assert!(
            held.age >= first.age + 0.05 - 1e-9,
            "{} then {}",
            first.age,
            held.age
        );
        assert!((delay_ms - 5.0).abs() < 1e-9);
    }

    #[test]
    fn malformed_late_and_reordered_samples_are_dropped_and_counted() {
        let slot = listening();
        let mut r = TeleopReceiver::new(0.25);
        r.take(&slot, &payload(5, NOW, "[1, 2, 3]"), NOW).unwrap();
        let e = r.take(&slot, b"{\"force\": [1, 2, 3]}", NOW).unwrap_err();
        assert!(e.to_string().contains("missing field `seq`"), "{e}");
        let e = r
            .take(&slot, &payload(6, NOW, "[1e9, 0, 0]"), NOW)
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "teleop: force[0] = 1000000000: each component finite and within 1000 N"
        );
        let e = r
            .take(&slot, &payload(5, NOW, "[0, 0, 0]"), NOW)
            .unwrap_err();
        assert_eq!(e, Refused::OutOfOrder { seq: 5, last: 5 });
        let e = r
            .take(&slot, &payload(7, NOW - 300_000_000, "[0, 0, 0]"), NOW)
            .unwrap_err();
        assert_eq!(e.to_string(), "teleop: stale, 300.0 ms old");
        let e = r
            .take(&slot, &payload(8, NOW + 300_000_000, "[0, 0, 0]"), NOW)
            .unwrap_err();
        assert!(matches!(e, Refused::Stale { .. }), "{e}");
        assert_eq!(slot.rejected.load(Ordering::Relaxed), 3);
        assert_eq!(slot.stale.load(Ordering::Relaxed), 2);
        // The taken sample is still the one in force.
        assert_eq!(
            slot.get(monotonic_ns()).unwrap().0.force,
            Vec3::new(1.0, 2.0, 3.0)
        );
        // A sender that starts again from 1 after a pause of max_age is a new session.
        let mut r = TeleopReceiver::new(0.02);
        r.take(&slot, &payload(9, NOW, "[0, 0, 0]"), NOW).unwrap();
        assert!(r.take(&slot, &payload(1, NOW, "[0, 0, 0]"), NOW).is_err());
        std::thread::sleep(std::time::Duration::from_millis(25));
        r.take(&slot, &payload(1, NOW, "[4, 5, 6]"), NOW).unwrap();
        assert_eq!(
            slot.get(monotonic_ns()).unwrap().0.force,
            Vec3::new(4.0, 5.0, 6.0)
        );
    }

    #[test]
    fn a_sample_is_refused_and_counted_while_the_robot_does_not_execute_commands() {
        let slot = listening();
        let mut r = TeleopReceiver::new(0.25);
        r.take(&slot, &payload(1, NOW, "[20, 0, 0]"), NOW).unwrap();
        slot.commandable.store(false, Ordering::Release);
        let e = r
            .take(&slot, &payload(2, NOW, "[30, 0, 0]"), NOW)
            .unwrap_err();
        assert_eq!(e, Refused::NotCommandable);
        assert!(e.to_string().contains("monitor mode"), "{e}");
        assert_eq!(slot.refused.load(Ordering::Relaxed), 1);
        assert_eq!(slot.received.load(Ordering::Relaxed), 1);
        // The refused sample never reached the loop.
        assert_eq!(
            slot.get(monotonic_ns()).unwrap().0.force,
            Vec3::new(20.0, 0.0, 0.0)
        );
        // Listening again, the next sample is taken (its seq is above the last taken).
        slot.commandable.store(true, Ordering::Release);
        r.take(&slot, &payload(3, NOW, "[5, 0, 0]"), NOW).unwrap();
        assert_eq!(slot.received.load(Ordering::Relaxed), 2);
    }
}
