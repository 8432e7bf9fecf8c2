//! The low-level loop on its own thread, fed through latest-value slots.
//!
//! The policy, the tactile reader and the gamepad each publish into a [`Latest`] slot; the
//! loop reads the newest value at every tick without waiting for anyone (a busy slot is
//! skipped, the last value kept). Each tick receives the newest LowState, runs the
//! [`Supervisor`], and sends the command. Timing figures come back in a [`LoopReport`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, TryLockError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use locotouch_env::NUM_JOINTS;

use crate::safety::{Button, Fault, Mode, Supervisor, TickInput};
use crate::udp::{LinkStats, UdpLink};

/// A latest-value hand-off: writers replace the value, readers copy the newest one.
#[derive(Debug)]
pub struct Latest<T> {
    slot: Arc<Mutex<Option<(T, Instant, u64)>>>,
}

impl<T> Clone for Latest<T> {
    fn clone(&self) -> Self {
        Self {
            slot: Arc::clone(&self.slot),
        }
    }
}

impl<T: Copy> Default for Latest<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Copy> Latest<T> {
    /// An empty slot.
    pub fn new() -> Self {
        Self {
            slot: Arc::new(Mutex::new(None)),
        }
    }

    /// Replaces the value (stamped now).
    pub fn publish(&self, value: T) {
        let mut g = self
            .slot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let seq = g.as_ref().map_or(0, |s| s.2 + 1);
        *g = Some((value, Instant::now(), seq));
    }

    /// The newest value with its time and sequence number, without blocking.
    pub fn try_read(&self) -> Read<T> {
        let value = match self.slot.try_lock() {
            Ok(g) => *g,
            Err(TryLockError::Poisoned(p)) => *p.into_inner(),
            Err(TryLockError::WouldBlock) => return Read::Busy,
        };
        match value {
            Some((value, at, seq)) => Read::Value { value, at, seq },
            None => Read::Empty,
        }
    }
}

/// What a non-blocking read of a [`Latest`] slot found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Read<T> {
    /// A writer holds the slot right now; keep the last value.
    Busy,
    /// Nothing has been published yet.
    Empty,
    /// The newest value.
    Value {
        /// The value.
        value: T,
        /// When it was published.
        at: Instant,
        /// Its sequence number (increments with every publish).
        seq: u64,
    },
}

/// Timing and outcome of a loop run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoopReport {
    /// Ticks run.
    pub ticks: u64,
    /// Mean absolute deviation of the tick period from the target, s.
    pub mean_jitter_s: f64,
    /// Largest deviation, s.
    pub max_jitter_s: f64,
    /// Ticks that started more than one period late.
    pub overruns: u64,
    /// The link's counters.
    pub link: LinkStats,
    /// Every fault raised, with the tick it happened at.
    pub faults: Vec<(u64, Fault)>,
    /// The mode at the end.
    pub final_mode: Option<Mode>,
}

/// The slots the loop reads.
#[derive(Debug, Clone, Default)]
pub struct LoopInputs {
    /// Raw policy actions (before the 0.25 scale).
    pub actions: Latest<[f32; NUM_JOINTS]>,
    /// Gamepad presses.
    pub buttons: Latest<Button>,
    /// Tactile frames (only their age matters here); `None` for a policy without touch.
    pub tactile: Option<Latest<()>>,
}

/// A running low-level loop.
#[derive(Debug)]
pub struct LoopHandle {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<LoopReport>,
}

impl LoopHandle {
    /// Stops the loop and returns its report.
    pub fn stop(self) -> LoopReport {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

/// Starts the low-level loop at `period` (2 ms for the Go1's 500 Hz) on its own thread.
pub fn spawn_low_level(
    mut link: UdpLink,
    mut supervisor: Supervisor,
    inputs: LoopInputs,
    period: Duration,
) -> LoopHandle {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let thread = std::thread::spawn(move || {
        let mut report = LoopReport::default();
        let start = Instant::now();
        let mut next = start + period;
        let mut last_tick = start;
        let mut last_state_at = start;
        let (mut q, mut dq, mut tau) = (
            [0.0f32; NUM_JOINTS],
            [0.0f32; NUM_JOINTS],
            [0.0f32; NUM_JOINTS],
        );
        let (mut action_seq, mut button_seq) = (None, None);
        let mut jitter_sum = 0.0;
        while !flag.load(Ordering::Relaxed) {
            let now = Instant::now();
            if now < next {
                std::thread::sleep(next - now);
            }
            let tick_at = Instant::now();
            let dev = (tick_at - last_tick).as_secs_f64() - period.as_secs_f64();
            if report.ticks > 0 {
                jitter_sum += dev.abs();
                report.max_jitter_s = report.max_jitter_s.max(dev.abs());
                if dev > period.as_secs_f64() {
                    report.overruns += 1;
                }
            }
            last_tick = tick_at;
            next += period;
            if next < tick_at {
                next = tick_at + period; // fell behind: do not try to catch up in a burst
            }
            if let Ok(Some(state)) = link.recv() {
                last_state_at = Instant::now();
                for i in 0..NUM_JOINTS {
                    q[i] = state.motors[i].q;
                    dq[i] = state.motors[i].dq;
                    tau[i] = state.motors[i].tau_est;
                }
            }
            let mut input = TickInput {
                now_s: (tick_at - start).as_secs_f64(),
                q,
                dq,
                tau_est: tau,
                state_age_s: (tick_at - last_state_at).as_secs_f64(),
                ..TickInput::default()
            };
            if let Read::Value { value: a, seq, .. } = inputs.actions.try_read()
                && action_seq != Some(seq)
            {
                action_seq = Some(seq);
                input.action = Some(a);
            }
            if let Read::Value { value: b, seq, .. } = inputs.buttons.try_read()
                && button_seq != Some(seq)
            {
                button_seq = Some(seq);
                input.button = Some(b);
            }
            if let Some(t) = &inputs.tactile {
                input.tactile_age_s = Some(match t.try_read() {
                    Read::Value { at, .. } => tick_at.saturating_duration_since(at).as_secs_f64(),
                    Read::Empty => f64::INFINITY,
                    Read::Busy => 0.0, // being written right now: fresh
                });
            }
            let out = supervisor.tick(&input);
            if let Some(f) = out.fault {
                report.faults.push((report.ticks, f));
            }
            // A command that cannot be encoded is refused by the link; the supervisor only
            // produces clamped finite targets, so this is a bug guard, not a control path.
            let _ = link.send(&out.cmd);
            report.final_mode = Some(out.mode);
            report.ticks += 1;
        }
        report.mean_jitter_s = if report.ticks > 1 {
            jitter_sum / (report.ticks - 1) as f64
        } else {
            0.0
        };
        report.link = link.stats();
        report
    });
    LoopHandle { stop, thread }
}
