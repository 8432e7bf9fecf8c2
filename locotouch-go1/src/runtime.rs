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
use locotouch_tactile::TaxelMap;

use crate::protocol::LowState;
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

impl<T: Clone> Default for Latest<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Clone> Latest<T> {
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
            Ok(g) => g.clone(),
            Err(TryLockError::Poisoned(p)) => p.into_inner().clone(),
            Err(TryLockError::WouldBlock) => return Read::Busy,
        };
        match value {
            Some((value, at, seq)) => Read::Value { value, at, seq },
            None => Read::Empty,
        }
    }

    /// When the newest value was published and its sequence number, without copying it
    /// (the value part of the answer is `()`).
    pub fn try_stamp(&self) -> Read<()> {
        let stamp = match self.slot.try_lock() {
            Ok(g) => g.as_ref().map(|s| (s.1, s.2)),
            Err(TryLockError::Poisoned(p)) => p.into_inner().as_ref().map(|s| (s.1, s.2)),
            Err(TryLockError::WouldBlock) => return Read::Busy,
        };
        match stamp {
            Some((at, seq)) => Read::Value { value: (), at, seq },
            None => Read::Empty,
        }
    }

    /// The newest value, waiting for a writer if one holds the slot (for threads that may
    /// block: the policy and the recorder, never the 500 Hz loop).
    pub fn read(&self) -> Option<(T, Instant, u64)> {
        self.slot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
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
    /// Median deviation, s (10 us resolution).
    pub p50_jitter_s: f64,
    /// 99th percentile of the deviation, s (10 us resolution).
    pub p99_jitter_s: f64,
    /// Ticks that started more than one period late.
    pub overruns: u64,
    /// The link's counters.
    pub link: LinkStats,
    /// Largest state latency seen (see [`StateClock`]), s.
    pub max_state_latency_s: f64,
    /// Every fault raised, with the tick it happened at and the time since the loop started, s.
    pub faults: Vec<(u64, f64, Fault)>,
    /// The mode at the end.
    pub final_mode: Option<Mode>,
}

/// The 500 Hz loop's timing after a tick, published for recorders and live views.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LoopTiming {
    /// Ticks run so far.
    pub ticks: u64,
    /// The last tick's period (from the previous tick's start), s.
    pub period_s: f64,
    /// Largest deviation of a period from the target so far, s.
    pub max_jitter_s: f64,
    /// Ticks so far that started more than one period late.
    pub overruns: u64,
    /// Age of the newest LowState at this tick (arrival age plus its measured latency), s.
    pub state_age_s: f64,
}

/// The slots the loop reads (actions, buttons, tactile frames) and writes (the newest state,
/// the mode). Clone it to hand the same slots to the other threads.
#[derive(Debug, Clone, Default)]
pub struct LoopSlots {
    /// Raw policy actions (before the 0.25 scale), written by the policy thread.
    pub actions: Latest<[f32; NUM_JOINTS]>,
    /// Operator presses, written by the command thread.
    pub buttons: Latest<Button>,
    /// Tactile maps, written by the tactile thread; `None` for a policy without touch (the
    /// loop only reads their age).
    pub tactile: Option<Latest<TaxelMap>>,
    /// The newest LowState the loop accepted, for the policy thread.
    pub state: Latest<LowState>,
    /// The supervisor's mode after each tick, with the last fault (if any).
    pub mode: Latest<(Mode, Option<Fault>)>,
    /// The object's pose in the base frame `[x, y, z, qw, qx, qy, qz]` from motion capture,
    /// if there is one (only recorded; the student does not see it).
    pub object_in_base: Option<Latest<[f64; 7]>>,
    /// The base's pose in the world `[x, y, z, qw, qx, qy, qz]` from motion capture (or a
    /// simulator's truth), if there is one (only recorded and shown).
    pub base_in_world: Option<Latest<[f64; 7]>>,
    /// The loop's timing after each tick.
    pub timing: Latest<LoopTiming>,
}

/// How late the robot's states arrive, from its `tick` (ms) and the local arrival time.
///
/// The offset `arrival - tick` has a floor (the link's own latency); a state that arrives
/// later than that floor has been delayed by the difference. The floor is the smallest offset
/// seen, allowed to creep up by `drift_s_per_s` so that a slow drift between the two clocks is
/// not read as delay. A delay present from the very first state cannot be seen this way.
#[derive(Debug, Clone, PartialEq)]
pub struct StateClock {
    drift_s_per_s: f64,
    floor: Option<(f64, f64)>,
    last_tick: Option<u32>,
    ticks_s: f64,
}

impl StateClock {
    /// A clock that tolerates `drift_s_per_s` of relative drift (5e-4 is 500 ppm).
    pub fn new(drift_s_per_s: f64) -> Self {
        Self {
            drift_s_per_s,
            floor: None,
            last_tick: None,
            ticks_s: 0.0,
        }
    }

    /// Feeds a state with `tick` (ms) that arrived at `arrival_s` (local, s); returns its
    /// latency above the floor, s.
    pub fn observe(&mut self, tick: u32, arrival_s: f64) -> f64 {
        // Unwrap the u32 millisecond counter into seconds.
        if let Some(last) = self.last_tick {
            self.ticks_s += f64::from(tick.wrapping_sub(last) as i32) * 1e-3;
        }
        self.last_tick = Some(tick);
        let offset = arrival_s - self.ticks_s;
        let floor = match self.floor {
            None => offset,
            Some((f, at)) => (f + self.drift_s_per_s * (arrival_s - at).max(0.0)).min(offset),
        };
        self.floor = Some((floor, arrival_s));
        (offset - floor).max(0.0)
    }
}

/// A thread of the runtime with a stop flag. [`Worker::stop`] ends it and returns what it
/// reports; dropping the handle without stopping (a panic unwinding) still ends the thread.
#[derive(Debug)]
pub struct Worker<R> {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<R>>,
}

impl<R: Default + Send + 'static> Worker<R> {
    /// Runs `body` on a new thread; it should return soon after its flag turns true.
    pub(crate) fn spawn(body: impl FnOnce(&AtomicBool) -> R + Send + 'static) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::spawn(move || body(&flag));
        Self {
            stop,
            thread: Some(thread),
        }
    }

    /// Stops the thread and returns its report (the default if the thread panicked).
    pub fn stop(mut self) -> R {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }

    /// Whether the thread is still running.
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }
}

impl<R> Drop for Worker<R> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// A running low-level loop: [`Worker::stop`] ends it and returns its report.
pub type LoopHandle = Worker<LoopReport>;

/// Width of one bin of the jitter histogram, s.
const JITTER_BIN_S: f64 = 10e-6;
/// Bins of the jitter histogram (10 us each, up to 200 ms; later ones land in the last).
const JITTER_BINS: usize = 20_000;

/// Timing figures of a periodic loop, shared by the low-level and the policy loops.
#[derive(Debug, Clone, Default)]
pub(crate) struct Jitter {
    pub ticks: u64,
    pub sum_s: f64,
    pub max_s: f64,
    pub overruns: u64,
    /// The last period measured, s.
    pub last_period_s: f64,
    last: Option<Instant>,
    /// Deviations in 10 us bins (allocated once, before the loop starts).
    histogram: Vec<u32>,
}

impl Jitter {
    /// A recorder with its histogram allocated.
    pub fn new() -> Self {
        Self {
            histogram: vec![0; JITTER_BINS],
            ..Self::default()
        }
    }

    /// Records a tick that started at `at` for a loop of `period`.
    pub fn tick(&mut self, at: Instant, period: Duration) {
        if let Some(last) = self.last {
            self.last_period_s = (at - last).as_secs_f64();
            let dev = (self.last_period_s - period.as_secs_f64()).abs();
            let bin = ((dev / JITTER_BIN_S) as usize).min(JITTER_BINS - 1);
            if let Some(b) = self.histogram.get_mut(bin) {
                *b += 1;
            }
            self.sum_s += dev;
            self.max_s = self.max_s.max(dev);
            if (at - last) > 2 * period {
                self.overruns += 1;
            }
        }
        self.last = Some(at);
        self.ticks += 1;
    }

    /// The `q` quantile (0..1) of the absolute period deviation, s (upper edge of its bin).
    pub fn quantile_s(&self, q: f64) -> f64 {
        let total: u64 = self.histogram.iter().map(|&c| u64::from(c)).sum();
        if total == 0 {
            return 0.0;
        }
        let want = (q.clamp(0.0, 1.0) * total as f64).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (k, &c) in self.histogram.iter().enumerate() {
            seen += u64::from(c);
            if seen >= want {
                return (k + 1) as f64 * JITTER_BIN_S;
            }
        }
        self.max_s
    }

    /// Mean absolute deviation of the period, s.
    pub fn mean_s(&self) -> f64 {
        if self.ticks > 1 {
            self.sum_s / (self.ticks - 1) as f64
        } else {
            0.0
        }
    }
}

/// Sleeps until `next`, then advances it by `period` (without bursts after falling behind).
pub(crate) fn wait_for(next: &mut Instant, period: Duration) -> Instant {
    let now = Instant::now();
    if now < *next {
        std::thread::sleep(*next - now);
    }
    let at = Instant::now();
    *next += period;
    if *next < at {
        *next = at + period;
    }
    at
}

/// Starts the low-level loop at `period` (2 ms for the Go1's 500 Hz) on its own thread.
///
/// Each tick takes the newest LowState (draining the socket), measures its age and latency
/// ([`StateClock`]), runs the [`Supervisor`] on the newest action, button and tactile age, and
/// sends the command. It never waits for another thread.
pub fn spawn_low_level(
    mut link: UdpLink,
    mut supervisor: Supervisor,
    slots: LoopSlots,
    period: Duration,
) -> LoopHandle {
    Worker::spawn(move |flag| {
        let mut report = LoopReport::default();
        let start = Instant::now();
        let mut next = start + period;
        let mut jitter = Jitter::new();
        let mut clock = StateClock::new(5e-4);
        let mut last_state_at = start;
        let mut latency_s = 0.0f64;
        let (mut q, mut dq, mut tau) = (
            [0.0f32; NUM_JOINTS],
            [0.0f32; NUM_JOINTS],
            [0.0f32; NUM_JOINTS],
        );
        let mut gravity = None;
        let (mut action_seq, mut button_seq, mut tactile_seq) = (None, None, None);
        while !flag.load(Ordering::Relaxed) {
            let tick_at = wait_for(&mut next, period);
            jitter.tick(tick_at, period);
            if let Ok(Some(state)) = link.recv_latest() {
                last_state_at = Instant::now();
                latency_s = clock.observe(state.tick, (last_state_at - start).as_secs_f64());
                report.max_state_latency_s = report.max_state_latency_s.max(latency_s);
                (q, dq, tau) = (
                    state.joint_positions(),
                    state.joint_velocities(),
                    state.joint_torques(),
                );
                gravity = Some(state.imu.projected_gravity());
                slots.state.publish(state);
            }
            let now = Instant::now();
            let mut input = TickInput {
                now_s: (now - start).as_secs_f64(),
                q,
                dq,
                tau_est: tau,
                projected_gravity_in_base: gravity,
                state_age_s: (now - last_state_at).as_secs_f64() + latency_s,
                ..TickInput::default()
            };
            match slots.actions.try_read() {
                Read::Value { value, at, seq } => {
                    if action_seq != Some(seq) {
                        action_seq = Some(seq);
                        input.action = Some(value);
                    }
                    input.action_age_s = Some(now.saturating_duration_since(at).as_secs_f64());
                }
                Read::Empty => input.action_age_s = Some(f64::INFINITY),
                Read::Busy => input.action_age_s = Some(0.0),
            }
            if let Read::Value { value: b, seq, .. } = slots.buttons.try_read()
                && button_seq != Some(seq)
            {
                button_seq = Some(seq);
                input.button = Some(b);
            }
            if let Some(t) = &slots.tactile
                && supervisor.mode() == Mode::LieDown
                && let Read::Value { value, seq, .. } = t.try_read()
                && tactile_seq != Some(seq)
            {
                tactile_seq = Some(seq);
                input.contact_centroid_in_base = supervisor.contact_centroid(&value);
            }
            if let Some(t) = &slots.tactile {
                input.tactile_age_s = Some(match t.try_stamp() {
                    Read::Value { at, .. } => now.saturating_duration_since(at).as_secs_f64(),
                    Read::Empty => f64::INFINITY,
                    Read::Busy => 0.0, // being written right now: fresh
                });
            }
            let state_age_s = input.state_age_s;
            let out = supervisor.tick(&input);
            if let Some(f) = out.fault {
                report.faults.push((report.ticks, input.now_s, f));
            }
            slots
                .mode
                .publish((out.mode, out.fault.or(supervisor.last_fault())));
            // A command that cannot be encoded is refused by the link; the supervisor only
            // produces clamped finite targets, so this is a bug guard, not a control path.
            let _ = link.send(&out.cmd);
            report.final_mode = Some(out.mode);
            report.ticks += 1;
            slots.timing.publish(LoopTiming {
                ticks: report.ticks,
                period_s: jitter.last_period_s,
                max_jitter_s: jitter.max_s,
                overruns: jitter.overruns,
                state_age_s,
            });
        }
        report.mean_jitter_s = jitter.mean_s();
        report.max_jitter_s = jitter.max_s;
        report.p50_jitter_s = jitter.quantile_s(0.5);
        report.p99_jitter_s = jitter.quantile_s(0.99);
        report.overruns = jitter.overruns;
        report.link = link.stats();
        report
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_state_clock_sees_a_delay_that_starts_mid_stream_and_forgives_drift() {
        let mut c = StateClock::new(5e-4);
        // A steady stream, 2 ms apart, 0.3 ms of link latency.
        let mut latency = 0.0;
        for k in 0..500u32 {
            latency = c.observe(2 * k, 10.0 + f64::from(2 * k) * 1e-3 + 0.0003);
        }
        assert!(latency < 1e-6, "{latency}");
        // From now on every state arrives 80 ms late.
        for k in 500..510u32 {
            latency = c.observe(2 * k, 10.0 + f64::from(2 * k) * 1e-3 + 0.0803);
        }
        assert!((latency - 0.08).abs() < 1e-3, "{latency}");
        // A robot clock 200 ppm slow over 100 s is drift, not delay.
        let mut c = StateClock::new(5e-4);
        for k in 0..50_000u32 {
            let t = f64::from(2 * k) * 1e-3;
            latency = c.observe(2 * k, t * (1.0 + 2e-4));
        }
        assert!(latency < 1e-3, "{latency}");
        // The u32 millisecond counter wraps without a jump.
        let mut c = StateClock::new(5e-4);
        c.observe(u32::MAX - 1, 0.0);
        assert!(c.observe(2, 0.004) < 1e-9);
    }
}
