//! The command thread: the operator's gamepad (or keyboard) read at 30 Hz, the D-pad's presses
//! handed to the supervisor, the sticks turned into a velocity command for the policy.
//!
//! Sources: the Unitree remote that comes with the Go1 (its bytes arrive inside every LowState),
//! any gamepad the Linux joystick driver exposes (`/dev/input/js*`: DualSense, Xbox 360, as on
//! the authors' robot), the keyboard on standard input, and a script (tests, simulation).
//! Sticks pass a dead zone (0.1) and are scaled to the command ranges (transport: 0.5 m/s,
//! 0.25 m/s, pi/4 rad/s).

use std::io::BufRead;
use std::path::Path;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::error::RuntimeError;
use crate::protocol::LowState;
use crate::runtime::{Latest, Read};
use crate::safety::Button;

/// What the operator holds at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct OperatorInput {
    /// The D-pad direction held, if any.
    pub dpad: Option<Button>,
    /// Left stick, x right and y forward, each in [-1, 1].
    pub left: [f32; 2],
    /// Right stick, x right and y forward, each in [-1, 1].
    pub right: [f32; 2],
}

/// Something the operator drives.
pub trait OperatorSource: Send {
    /// The operator's input now (`Ok(None)`: nothing known yet).
    fn poll(&mut self) -> Result<Option<OperatorInput>, RuntimeError>;
}

impl<O: OperatorSource + ?Sized> OperatorSource for Box<O> {
    fn poll(&mut self) -> Result<Option<OperatorInput>, RuntimeError> {
        (**self).poll()
    }
}

/// Command-thread parameters. Defaults are the authors' transport deployment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OperatorConfig {
    /// Polling rate, Hz. Default 30.
    pub rate_hz: f64,
    /// Stick dead zone (fraction of full travel). Default 0.1.
    pub deadzone: f32,
    /// Command at full stick: vx m/s (left stick forward), vy m/s (left stick left),
    /// wz rad/s (right stick left). Default [0.5, 0.25, pi/4].
    pub max_command: [f32; 3],
}

impl Default for OperatorConfig {
    fn default() -> Self {
        Self {
            rate_hz: 30.0,
            deadzone: 0.1,
            max_command: [0.5, 0.25, std::f32::consts::FRAC_PI_4],
        }
    }
}

impl OperatorConfig {
    /// The velocity command for `input`: dead zone, rescaled travel, ranges.
    pub fn command(&self, input: &OperatorInput) -> [f32; 3] {
        let dz = |v: f32| {
            let v = if v.is_finite() {
                v.clamp(-1.0, 1.0)
            } else {
                0.0
            };
            let d = self.deadzone.clamp(0.0, 0.99);
            if v.abs() <= d {
                0.0
            } else {
                v.signum() * (v.abs() - d) / (1.0 - d)
            }
        };
        [
            dz(input.left[1]) * self.max_command[0],
            -dz(input.left[0]) * self.max_command[1],
            -dz(input.right[0]) * self.max_command[2],
        ]
    }

    /// The stick travel in `[-1, 1]` that [`Self::command`] turns into `value` on an axis of
    /// range `max` (through the dead zone; saturating at the range's end; 0 for 0, NaN or a
    /// range that is not positive).
    pub fn stick_for(&self, value: f32, max: f32) -> f32 {
        if max.is_nan() || max <= 0.0 || value == 0.0 || !value.is_finite() {
            return 0.0;
        }
        let d = self.deadzone.clamp(0.0, 0.99);
        value.signum() * (d + (1.0 - d) * (value.abs() / max).min(1.0))
    }
}

/// A scripted operator: inputs that take effect at given times after the first poll.
#[derive(Debug, Clone)]
pub struct ScriptedOperator {
    steps: Vec<(f64, OperatorInput)>,
    started: Option<Instant>,
}

impl ScriptedOperator {
    /// `steps` are `(time s, input)`; each holds until the next.
    pub fn new(mut steps: Vec<(f64, OperatorInput)>) -> Self {
        steps.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self {
            steps,
            started: None,
        }
    }

    /// Presses `buttons` in turn at the given times (each held for 0.1 s) with `sticks` held
    /// throughout (left x, left y, right x, right y).
    pub fn presses(buttons: &[(f64, Button)], sticks: [f32; 4]) -> Self {
        let base = OperatorInput {
            dpad: None,
            left: [sticks[0], sticks[1]],
            right: [sticks[2], sticks[3]],
        };
        let mut steps = vec![(0.0, base)];
        for &(t, b) in buttons {
            steps.push((
                t,
                OperatorInput {
                    dpad: Some(b),
                    ..base
                },
            ));
            steps.push((t + 0.1, base));
        }
        Self::new(steps)
    }
}

impl OperatorSource for ScriptedOperator {
    fn poll(&mut self) -> Result<Option<OperatorInput>, RuntimeError> {
        let t = self.started.get_or_insert_with(Instant::now).elapsed();
        let t = t.as_secs_f64();
        Ok(self
            .steps
            .iter()
            .take_while(|(at, _)| *at <= t)
            .last()
            .map(|(_, i)| *i))
    }
}

/// The Go1's own remote, decoded from the `wirelessRemote` bytes of the newest LowState.
#[derive(Debug, Clone)]
pub struct UnitreeRemote {
    state: Latest<LowState>,
}

/// The Unitree remote's 40 bytes (SDK `xRockerBtnDataStruct`): bytes 2-3 a button bitfield,
/// then `lx, rx, ry, L2, ly` as little-endian f32 at offsets 4, 8, 12, 16, 20.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RemoteState {
    /// Button bits: byte 2 bits 0-7 R1, L1, start, select, R2, L2, F1, F2; byte 3 bits 0-7
    /// A, B, X, Y, up, right, down, left.
    pub buttons: u16,
    /// Left stick x.
    pub lx: f32,
    /// Right stick x.
    pub rx: f32,
    /// Right stick y.
    pub ry: f32,
    /// Left stick y.
    pub ly: f32,
}

impl RemoteState {
    /// Decodes the remote's bytes; `None` if fewer than 24 bytes or a stick is not finite.
    pub fn decode(bytes: &[u8]) -> Option<Self> {
        let f = |o: usize| -> Option<f32> {
            let b: [u8; 4] = bytes.get(o..o + 4)?.try_into().ok()?;
            Some(f32::from_le_bytes(b)).filter(|v| v.is_finite())
        };
        let buttons = u16::from_le_bytes(bytes.get(2..4)?.try_into().ok()?);
        Some(Self {
            buttons,
            lx: f(4)?,
            rx: f(8)?,
            ry: f(12)?,
            ly: f(20)?,
        })
    }

    /// The D-pad direction held (up, right, down, left are bits 12-15).
    pub fn dpad(&self) -> Option<Button> {
        [
            (12, Button::Up),
            (13, Button::Right),
            (14, Button::Down),
            (15, Button::Left),
        ]
        .into_iter()
        .find(|(bit, _)| self.buttons & (1 << bit) != 0)
        .map(|(_, b)| b)
    }
}

impl UnitreeRemote {
    /// Reads the remote from the loop's state slot.
    pub fn new(state: Latest<LowState>) -> Self {
        Self { state }
    }
}

impl OperatorSource for UnitreeRemote {
    fn poll(&mut self) -> Result<Option<OperatorInput>, RuntimeError> {
        let Read::Value { value, .. } = self.state.try_read() else {
            return Ok(None);
        };
        Ok(
            RemoteState::decode(&value.wireless_remote).map(|r| OperatorInput {
                dpad: r.dpad(),
                left: [r.lx, r.ly],
                right: [r.rx, r.ry],
            }),
        )
    }
}

/// Axis and button numbers of a Linux joystick device. The default fits the kernel's xpad
/// (Xbox 360) and hid-playstation (DualSense) drivers: sticks on axes 0/1 and 3/4, the D-pad
/// as the hat axes 6 (x) and 7 (y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JoystickMapping {
    /// Left stick x and y axes. Default [0, 1].
    pub left: [u8; 2],
    /// Right stick x and y axes. Default [3, 4].
    pub right: [u8; 2],
    /// D-pad hat x and y axes. Default [6, 7].
    pub hat: [u8; 2],
}

impl Default for JoystickMapping {
    fn default() -> Self {
        Self {
            left: [0, 1],
            right: [3, 4],
            hat: [6, 7],
        }
    }
}

/// One `struct js_event` of the Linux joystick API: time (ms), value, type, number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JsEvent {
    /// Event time, ms.
    pub time_ms: u32,
    /// Axis position (-32767..32767) or button state (0/1).
    pub value: i16,
    /// 1 button, 2 axis; bit 0x80 marks the initial state.
    pub kind: u8,
    /// Axis or button number.
    pub number: u8,
}

impl JsEvent {
    /// Decodes the 8 bytes of one event (little-endian, as the kernel writes them on x86 and
    /// ARM).
    pub fn decode(b: &[u8; 8]) -> Self {
        Self {
            time_ms: u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            value: i16::from_le_bytes([b[4], b[5]]),
            kind: b[6],
            number: b[7],
        }
    }
}

/// The axes of a joystick, folded from its events.
#[derive(Debug, Clone, Default, PartialEq)]
struct Axes {
    values: [i16; 32],
}

impl Axes {
    fn apply(&mut self, e: &JsEvent) {
        if e.kind & 0x7F == 2
            && let Some(v) = self.values.get_mut(usize::from(e.number))
        {
            *v = e.value;
        }
    }

    fn get(&self, axis: u8) -> f32 {
        self.values
            .get(usize::from(axis))
            .map_or(0.0, |&v| f32::from(v) / 32767.0)
    }

    fn input(&self, m: &JoystickMapping) -> OperatorInput {
        // Joystick y axes grow downwards; the operator's forward is up.
        let (hx, hy) = (self.get(m.hat[0]), self.get(m.hat[1]));
        let dpad = if hy < -0.5 {
            Some(Button::Up)
        } else if hy > 0.5 {
            Some(Button::Down)
        } else if hx < -0.5 {
            Some(Button::Left)
        } else if hx > 0.5 {
            Some(Button::Right)
        } else {
            None
        };
        OperatorInput {
            dpad,
            left: [self.get(m.left[0]), -self.get(m.left[1])],
            right: [self.get(m.right[0]), -self.get(m.right[1])],
        }
    }
}

/// A gamepad through the Linux joystick device (`/dev/input/js0`): a reader thread folds its
/// events; polls read the folded state. If the device goes away, polls fail.
#[derive(Debug)]
pub struct LinuxJoystick {
    axes: Arc<Mutex<(Axes, Option<String>)>>,
    mapping: JoystickMapping,
}

impl LinuxJoystick {
    /// Opens `path` with `mapping`.
    pub fn open(path: &Path, mapping: JoystickMapping) -> Result<Self, RuntimeError> {
        let file = std::fs::File::open(path)
            .map_err(|e| RuntimeError::io(format!("opening the gamepad {}", path.display()), e))?;
        Ok(Self::from_reader(file, mapping))
    }

    /// Reads `js_event`s from any byte stream (a device, a pipe, a replay).
    pub fn from_reader<R: std::io::Read + Send + 'static>(
        mut reader: R,
        mapping: JoystickMapping,
    ) -> Self {
        let axes = Arc::new(Mutex::new((Axes::default(), None)));
        let shared = Arc::clone(&axes);
        std::thread::spawn(move || {
            let mut b = [0u8; 8];
            loop {
                let r = reader.read_exact(&mut b);
                let mut g = shared
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                match r {
                    Ok(()) => g.0.apply(&JsEvent::decode(&b)),
                    Err(e) => {
                        g.1 = Some(e.to_string());
                        return;
                    }
                }
            }
        });
        Self { axes, mapping }
    }
}

impl OperatorSource for LinuxJoystick {
    fn poll(&mut self) -> Result<Option<OperatorInput>, RuntimeError> {
        let g = self
            .axes
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(e) = &g.1 {
            return Err(RuntimeError::io(
                "reading the gamepad",
                std::io::Error::other(e.clone()),
            ));
        }
        Ok(Some(g.0.input(&self.mapping)))
    }
}

/// The keyboard on standard input, one key per line (then Enter): `w`/`s` forward/back,
/// `a`/`d` left/right, `q`/`e` turn left/right (each press adds a quarter of the range,
/// `x` stops), `i` stand up, `k` lie down, `j` policy, `l` zero-command policy.
#[derive(Debug)]
pub struct Keyboard {
    lines: mpsc::Receiver<String>,
    sticks: [f32; 4],
    pending: Option<Button>,
}

impl Keyboard {
    /// Starts reading standard input on its own thread.
    pub fn stdin() -> Self {
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::stdin().lock().lines() {
                let Ok(line) = line else { return };
                if tx.send(line).is_err() {
                    return;
                }
            }
        });
        Self::from_lines(rx)
    }

    /// Reads keys from a channel of lines (for tests or another front end).
    pub fn from_lines(lines: mpsc::Receiver<String>) -> Self {
        Self {
            lines,
            sticks: [0.0; 4],
            pending: None,
        }
    }

    fn key(&mut self, k: char) {
        let step = 0.25;
        let mut nudge = |i: usize, d: f32| self.sticks[i] = (self.sticks[i] + d).clamp(-1.0, 1.0);
        match k {
            'w' => nudge(1, step),
            's' => nudge(1, -step),
            'a' => nudge(0, -step),
            'd' => nudge(0, step),
            'q' => nudge(2, -step),
            'e' => nudge(2, step),
            'x' => self.sticks = [0.0; 4],
            'i' => self.pending = Some(Button::Up),
            'k' => self.pending = Some(Button::Down),
            'j' => self.pending = Some(Button::Left),
            'l' => self.pending = Some(Button::Right),
            _ => {}
        }
    }
}

impl OperatorSource for Keyboard {
    fn poll(&mut self) -> Result<Option<OperatorInput>, RuntimeError> {
        while let Ok(line) = self.lines.try_recv() {
            for k in line.trim().chars() {
                self.key(k.to_ascii_lowercase());
            }
        }
        Ok(Some(OperatorInput {
            dpad: self.pending.take(),
            left: [self.sticks[0], self.sticks[1]],
            right: [self.sticks[2], self.sticks[3]],
        }))
    }
}

/// What the command thread did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OperatorReport {
    /// Polls.
    pub polls: u64,
    /// D-pad presses handed on.
    pub presses: u64,
    /// Failed polls.
    pub errors: u64,
    /// The last failure, as text.
    pub last_error: Option<String>,
}

/// A running command thread: [`crate::Worker::stop`] ends it and returns its report.
pub type OperatorHandle = crate::runtime::Worker<OperatorReport>;

/// Starts the command thread: D-pad presses (on the edge) into `buttons`, the velocity
/// command into `command`. A failing source publishes a zero command.
pub fn spawn_operator<O: OperatorSource + 'static>(
    mut source: O,
    config: OperatorConfig,
    buttons: Latest<Button>,
    command: Latest<[f32; 3]>,
) -> Result<OperatorHandle, RuntimeError> {
    if !(config.rate_hz > 0.0 && config.rate_hz.is_finite()) {
        return Err(RuntimeError::config(
            "operator rate_hz",
            format!("{} must be positive", config.rate_hz),
        ));
    }
    let period = Duration::from_secs_f64(1.0 / config.rate_hz);
    let worker = crate::runtime::Worker::spawn(move |flag| {
        let mut report = OperatorReport::default();
        let mut held: Option<Button> = None;
        let mut next = Instant::now() + period;
        while !flag.load(Ordering::Relaxed) {
            crate::runtime::wait_for(&mut next, period);
            report.polls += 1;
            match source.poll() {
                Ok(Some(input)) => {
                    if let Some(b) = input.dpad
                        && input.dpad != held
                    {
                        buttons.publish(b);
                        report.presses += 1;
                    }
                    held = input.dpad;
                    command.publish(config.command(&input));
                }
                Ok(None) => {}
                Err(e) => {
                    report.errors += 1;
                    report.last_error = Some(e.to_string());
                    command.publish([0.0; 3]);
                }
            }
        }
        report
    });
    Ok(worker)
}
