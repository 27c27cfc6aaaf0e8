//! The real-time loop: one thread owns the [`BridgeCore`] and the [`RobotLink`]; everything
//! else talks to it through wait-free single-producer single-consumer queues (rtrb).
//!
//! Inside the loop there is no lock, no logging and no network call. Commands are applied at
//! the period boundary; state samples, events, health reports and finished recordings leave
//! through bounded queues that drop and count when the other side is behind, so the loop keeps
//! its period whatever the publishing side does. Allocation: none per period; recordings use
//! buffers handed back through the `buffers` queue. Commands should be validated before they
//! are sent (a refused command's error is built in the loop).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rtrb::{Consumer, Producer, RingBuffer};

use crate::core::{BridgeCommand, BridgeCore, BridgeEvent, CommandError, Recording, Sample};
use crate::health::{HealthReport, Histogram};
use crate::link::{LinkError, RobotLink};
use crate::teleop::{TeleopSlot, TeleopView, monotonic_ns};

/// Real-time scheduling of the loop thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RealTime {
    /// SCHED_FIFO priority (1-99); `None` keeps the normal scheduler. Default 80.
    pub priority: Option<i32>,
    /// Pin the loop to this CPU. Default none.
    pub cpu: Option<usize>,
    /// Lock all memory (mlockall) so the loop never page-faults. Default true.
    pub lock_memory: bool,
}

impl Default for RealTime {
    fn default() -> Self {
        Self {
            priority: Some(80),
            cpu: None,
            lock_memory: true,
        }
    }
}

/// Settings of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Scheduling; `None` for tests with a virtual clock.
    pub realtime: Option<RealTime>,
    /// State samples the queue to the publisher holds. Default 8192 (8 s at 1 kHz).
    pub sample_queue: usize,
    /// How often a health report is made. Default 1 s.
    pub report_every: Duration,
    /// After a stop request, periods of controlled stop before the loop exits. Default 50.
    pub stop_periods: u32,
    /// The watchdog: a thread of its own that declares the loop hung when it completes no
    /// period for this long ([`LoopExit::Hung`]); `None`: no watchdog. Default 200 ms: two
    /// hundred periods, far beyond the longest stall a shared virtual machine's host imposes
    /// (about 40 ms here, docs/testing.md), and still within what a person holding the arm
    /// notices. Over FRI the KRC has fallen back to its own hold long before (it tolerates a
    /// few missing answers); the watchdog makes the hang a reported, restarting failure.
    pub watchdog: Option<Duration>,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            realtime: Some(RealTime::default()),
            sample_queue: 8192,
            report_every: Duration::from_secs(1),
            stop_periods: 50,
            watchdog: Some(Duration::from_millis(200)),
        }
    }
}

/// How long a command may wait for the loop: older ones are dropped unapplied and answered
/// [`CommandError::Expired`]. The sender waits a little longer than this for the answer, so a
/// command it reports as failed never runs later.
pub const COMMAND_DEADLINE: Duration = Duration::from_secs(1);

/// A command with the id its reply carries.
#[derive(Debug)]
pub struct Request {
    /// Chosen by the sender.
    pub id: u64,
    /// The command.
    pub command: BridgeCommand,
    /// The loop applies it only before this instant.
    pub deadline: Instant,
}

impl Request {
    /// A request due within [`COMMAND_DEADLINE`] from now.
    pub fn new(id: u64, command: BridgeCommand) -> Self {
        Self {
            id,
            command,
            deadline: Instant::now() + COMMAND_DEADLINE,
        }
    }
}

/// Why the loop thread ended without being asked to.
#[derive(Debug)]
pub enum LoopExit {
    /// The robot link failed (a socket error).
    Link(LinkError),
    /// The loop panicked; the message.
    Panicked(String),
    /// The loop completed no period for this long (the watchdog); the thread is left as it is.
    Hung(Duration),
}

impl std::fmt::Display for LoopExit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LoopExit::Link(e) => write!(f, "{e}"),
            LoopExit::Panicked(m) => write!(f, "the control loop panicked: {m}"),
            LoopExit::Hung(d) => write!(
                f,
                "the control loop hung: no period completed for {} ms (watchdog)",
                d.as_millis()
            ),
        }
    }
}

impl std::error::Error for LoopExit {}

/// The result of a [`Request`].
#[derive(Debug)]
pub struct Reply {
    /// The request's id.
    pub id: u64,
    /// What happened.
    pub result: Result<(), CommandError>,
}

/// The non-real-time side's ends of the queues.
pub struct BridgeHandle {
    /// Commands into the loop.
    pub requests: Producer<Request>,
    /// Their replies.
    pub replies: Consumer<Reply>,
    /// One sample per period.
    pub samples: Consumer<Sample>,
    /// Events.
    pub events: Consumer<BridgeEvent>,
    /// Health reports.
    pub health: Consumer<HealthReport>,
    /// Finished cycles and teach sessions.
    pub recordings: Consumer<Recording>,
    /// Empty buffers for the next recordings (hand back what `recordings` gave, emptied).
    pub buffers: Producer<Vec<Sample>>,
    /// Warnings from the real-time set-up (SCHED_FIFO or mlockall refused).
    pub warnings: Vec<String>,
    /// Where a remote operator's samples go: the loop reads the newest each period.
    pub teleop: Arc<TeleopSlot>,
    /// Stops the loop.
    pub control: LoopControl,
}

/// Stops the loop thread.
pub struct LoopControl {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<(), LinkError>>>,
    /// Set by the watchdog when the loop hung: how long it had gone without a period, ms.
    hung: Arc<AtomicU64>,
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

impl LoopControl {
    /// Asks the loop for a controlled stop and waits for it to end. An error when the loop
    /// had ended on its own: the link failed or the loop panicked.
    pub fn stop(mut self) -> Result<(), LoopExit> {
        self.stop.store(true, Ordering::Release);
        // A hung loop is not waited for: it may never end, and the process exits past it. A
        // loop that was ending on its own when the watchdog fired (a panic's unwinding)
        // reports its own end, if it comes within a second.
        if let Some(d) = self.hung() {
            let end = Instant::now() + Duration::from_secs(1);
            while self.thread.as_ref().is_some_and(|t| !t.is_finished()) {
                if Instant::now() >= end {
                    return Err(LoopExit::Hung(d));
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(r)) => r.map_err(LoopExit::Link),
            Some(Err(payload)) => Err(LoopExit::Panicked(panic_message(&*payload))),
            None => Ok(()),
        }
    }

    /// Whether the loop thread is still running, and not hung.
    pub fn is_running(&self) -> bool {
        self.hung().is_none() && self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// How long the loop had gone without a period when the watchdog declared it hung.
    pub fn hung(&self) -> Option<Duration> {
        match self.hung.load(Ordering::Acquire) {
            0 => None,
            ms => Some(Duration::from_millis(ms)),
        }
    }
}

impl BridgeHandle {
    /// Asks the loop for a controlled stop and waits for it to end.
    pub fn stop(self) -> Result<(), LoopExit> {
        self.control.stop()
    }
}

/// Pins the calling thread to `cpu`. It calls `sched_setaffinity` alone, on data of its own
/// stack, so it is also fit to run between `fork` and `exec` (`CommandExt::pre_exec`).
pub fn pin_to_cpu(cpu: usize) -> std::io::Result<()> {
    // SAFETY: cpu_set_t is plain data; CPU_SET writes inside it; 0 is the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

fn set_realtime(rt: &RealTime) -> Vec<String> {
    let mut warnings = Vec::new();
    if rt.lock_memory {
        // SAFETY: mlockall has no memory-safety preconditions.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            warnings.push(format!(
                "mlockall refused ({}): the loop may page-fault",
                std::io::Error::last_os_error()
            ));
        }
    }
    if let Some(priority) = rt.priority {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: 0 is the calling thread; param is valid.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            warnings.push(format!(
                "SCHED_FIFO priority {priority} refused ({}): running with the normal scheduler",
                std::io::Error::last_os_error()
            ));
        }
    }
    if let Some(cpu) = rt.cpu
        && let Err(e) = pin_to_cpu(cpu)
    {
        warnings.push(format!("pinning to CPU {cpu} refused ({e})"));
    }
    // Pre-fault a generous part of the stack.
    let mut stack = [0u8; 256 * 1024];
    std::hint::black_box(&mut stack);
    warnings
}

/// Starts the loop thread.
pub fn spawn(
    mut core: BridgeCore,
    mut link: Box<dyn RobotLink>,
    config: LoopConfig,
) -> BridgeHandle {
    let (req_tx, mut req_rx) = RingBuffer::<Request>::new(64);
    let (mut rep_tx, rep_rx) = RingBuffer::<Reply>::new(64);
    let (mut sample_tx, sample_rx) = RingBuffer::<Sample>::new(config.sample_queue.max(16));
    let (mut event_tx, event_rx) = RingBuffer::<BridgeEvent>::new(1024);
    let (mut health_tx, health_rx) = RingBuffer::<HealthReport>::new(64);
    let (mut rec_tx, rec_rx) = RingBuffer::<Recording>::new(16);
    let (buf_tx, mut buf_rx) = RingBuffer::<Vec<Sample>>::new(16);
    let stop = Arc::new(AtomicBool::new(false));
    let stop_flag = stop.clone();
    let teleop = Arc::new(TeleopSlot::default());
    let mut operator = TeleopView::new(teleop.clone());
    let (warn_tx, warn_rx) = std::sync::mpsc::channel();
    // The loop's heartbeat: one more each time round, whatever the round did.
    let beat = Arc::new(AtomicU64::new(0));
    let heart = beat.clone();
    let hung = Arc::new(AtomicU64::new(0));
    let watchdog = config.watchdog;
    let tid = Arc::new(AtomicU64::new(0));
    let loop_tid = tid.clone();
    let thread_done = Arc::new(AtomicBool::new(false));
    let done = SetOnDrop(thread_done.clone());
    let thread = std::thread::Builder::new()
        .name("phri-loop".into())
        .spawn(move || {
            // Set when this thread ends, by a return or a panic: the watchdog then ends too.
            let _done = done;
            // SAFETY: gettid has no preconditions.
            loop_tid.store(unsafe { libc::gettid() } as u64, Ordering::Release);
            let warnings = config
                .realtime
                .as_ref()
                .map(set_realtime)
                .unwrap_or_default();
            let _ = warn_tx.send(warnings);
            let mut wakeup = Histogram::default();
            let mut compute = Histogram::default();
            let mut missed_deadlines = 0u64;
            let mut drops = 0u64;
            let mut last_report = Instant::now();
            let mut stopping: Option<u32> = None;
            let mut expired = 0u64;
            loop {
                heart.fetch_add(1, Ordering::Relaxed);
                let period = match link.next() {
                    Ok(p) => p,
                    Err(LinkError::NotConnected) => {
                        if stop_flag.load(Ordering::Acquire) {
                            return Ok(());
                        }
                        // Nothing is queued while the robot is unknown: what would move it
                        // is refused at once, the rest applies now.
                        while let Ok(req) = req_rx.pop() {
                            let result = match req.command {
                                BridgeCommand::LoadModel(..)
                                | BridgeCommand::StartCycle
                                | BridgeCommand::StartTeach => Err(CommandError::NoMeasurement),
                                command => core.apply(command),
                            };
                            let _ = rep_tx.push(Reply { id: req.id, result });
                        }
                        continue;
                    }
                    Err(e) => return Err(e),
                };
                let t0 = Instant::now();
                if stopping.is_none() && stop_flag.load(Ordering::Acquire) {
                    let _ = core.apply(BridgeCommand::Stop);
                    stopping = Some(config.stop_periods);
                }
                while !core.has_buffer() {
                    match buf_rx.pop() {
                        Ok(b) => core.provide_buffer(b),
                        Err(_) => break,
                    }
                }
                let mut state = period.state;
                // The receiver refuses the operator's samples while the robot does not
                // execute commands (a jog would wind up against an arm that does not follow).
                operator
                    .slot()
                    .commandable
                    .store(state.commandable, Ordering::Release);
                if let Some((input, delay_ms)) = operator.get(monotonic_ns()) {
                    state.operator = Some(input);
                    state.operator_delay_ms = Some(delay_ms);
                }
                let out = core.step(&state);
                link.send(&out)?;
                if out.renew_link {
                    link.reset();
                }
                let done = Instant::now();
                // Commands take effect between this period and the next, after the answer has
                // gone out.
                if stopping.is_none() {
                    while let Ok(req) = req_rx.pop() {
                        if done > req.deadline {
                            expired += 1;
                            let waited = done - (req.deadline - COMMAND_DEADLINE);
                            let _ = rep_tx.push(Reply {
                                id: req.id,
                                result: Err(CommandError::Expired {
                                    waited_ms: waited.as_millis() as u64,
                                }),
                            });
                            continue;
                        }
                        let reset = matches!(req.command, BridgeCommand::ResetFault);
                        let result = core.apply(req.command);
                        if reset && result.is_ok() {
                            link.reset();
                        }
                        let _ = rep_tx.push(Reply { id: req.id, result });
                    }
                }
                compute.record((done - t0).as_secs_f64() * 1e6);
                wakeup.record(period.wakeup_us);
                if done > period.deadline {
                    missed_deadlines += 1;
                }
                if sample_tx.push(out.sample).is_err() {
                    drops += 1;
                }
                for e in core.drain_events() {
                    let _ = event_tx.push(e);
                }
                if let Some(r) = core.take_finished() {
                    let _ = rec_tx.push(r);
                }
                if done.duration_since(last_report) >= config.report_every {
                    last_report = done;
                    let status = link.status();
                    let _ = health_tx.push(HealthReport {
                        seq: out.sample.seq,
                        t: out.sample.t,
                        wakeup: wakeup.percentiles(),
                        compute: compute.percentiles(),
                        missed_deadlines,
                        queue_drops: drops,
                        missed_measurements: period.state.missed,
                        fri_quality: status.quality,
                        fri_state: status.state,
                        force_limited: core.force_limited(),
                        torque_limited: status.torque_limited,
                        commands_expired: expired,
                        rejected_datagrams: status.rejected,
                        teleop_received: operator.slot().received.load(Ordering::Relaxed),
                        teleop_stale: operator.slot().stale.load(Ordering::Relaxed),
                        teleop_rejected: operator.slot().rejected.load(Ordering::Relaxed),
                        teleop_refused: operator.slot().refused.load(Ordering::Relaxed),
                    });
                    wakeup.reset();
                    compute.reset();
                }
                if let Some(n) = stopping.as_mut() {
                    if *n == 0 {
                        return Ok(());
                    }
                    *n -= 1;
                }
            }
        })
        .expect("spawn the loop thread");
    let warnings = warn_rx
        .recv_timeout(Duration::from_secs(5))
        .unwrap_or_default();
    if let Some(bound) = watchdog {
        let (hung, stop) = (hung.clone(), stop.clone());
        let finished = thread_done.clone();
        let _ = std::thread::Builder::new()
            .name("phri-watchdog".into())
            .spawn(move || {
                watch(beat, tid, bound, hung, stop, || {
                    !finished.load(Ordering::Acquire)
                })
            });
    }
    BridgeHandle {
        requests: req_tx,
        replies: rep_rx,
        samples: sample_rx,
        events: event_rx,
        health: health_rx,
        recordings: rec_rx,
        buffers: buf_tx,
        warnings,
        teleop,
        control: LoopControl {
            stop,
            thread: Some(thread),
            hung,
        },
    }
}

/// Sets its flag when dropped.
struct SetOnDrop(Arc<AtomicBool>);

impl Drop for SetOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

/// The loop's watchdog, on a thread of its own: it declares the loop hung (`hung`, in ms)
/// when the heartbeat does not move for `bound` and the loop thread (`tid`) is not merely
/// waiting for a CPU. A thread that is runnable and got almost no CPU time over the stall is
/// starved (a loaded host, a normal-priority loop behind busy processes), not hung: the count
/// starts again. One that sleeps or blocks (a deadlock, a call that never returns) or spins
/// through the stall is hung. A round in which the watchdog itself was held off longer than a
/// quarter of the bound (the host stalled the whole process) starts the count again too. It
/// ends when the loop ends or is asked to stop.
fn watch(
    beat: Arc<AtomicU64>,
    tid: Arc<AtomicU64>,
    bound: Duration,
    hung: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    running: impl Fn() -> bool,
) {
    let tick = (bound / 8).max(Duration::from_millis(1));
    let mut last = beat.load(Ordering::Relaxed);
    let mut since = Instant::now();
    let mut cpu_since = thread_cpu(tid.load(Ordering::Acquire));
    let mut woke = Instant::now();
    while running() && !stop.load(Ordering::Acquire) {
        std::thread::sleep(tick);
        let now = Instant::now();
        let late = now.duration_since(woke).saturating_sub(tick);
        woke = now;
        let b = beat.load(Ordering::Relaxed);
        if b != last || late > bound / 4 {
            last = b;
            since = now;
            cpu_since = thread_cpu(tid.load(Ordering::Acquire));
        } else if now.duration_since(since) >= bound {
            let (state, cpu) = thread_cpu(tid.load(Ordering::Acquire));
            let spun = cpu.saturating_sub(cpu_since.1) >= bound / 4;
            if state == Some('R') && !spun {
                // Runnable, waiting for a CPU: starved, not hung.
                since = now;
                cpu_since = (state, cpu);
                continue;
            }
            let ms = u64::try_from(now.duration_since(since).as_millis()).unwrap_or(u64::MAX);
            hung.store(ms.max(1), Ordering::Release);
            return;
        }
    }
}

/// A thread's scheduler state (`R` runnable, `S` sleeping, `D` blocked, ...) and the CPU time
/// it has used, from /proc; `(None, 0)` when it cannot be read (the thread is gone).
fn thread_cpu(tid: u64) -> (Option<char>, Duration) {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/self/task/{tid}/stat")) else {
        return (None, Duration::ZERO);
    };
    // "tid (name) S ppid ...": the fields after the name, whose parentheses may nest.
    let Some(rest) = stat.rfind(')').map(|i| &stat[i + 1..]) else {
        return (None, Duration::ZERO);
    };
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let state = fields.first().and_then(|f| f.chars().next());
    // utime and stime, fields 14 and 15 of the whole line: 11 and 12 after the state.
    let ticks: u64 = fields
        .get(11..13)
        .map_or(0, |f| f.iter().filter_map(|v| v.parse::<u64>().ok()).sum());
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
    (state, Duration::from_millis(ticks * 1000 / hz))
}
