//! The tactile acquisition thread: reads maps from a [`TactileSource`] as fast as it answers
//! and publishes each into a [`Latest`] slot. A source that fails (the sensor unplugged, a
//! corrupt frame) is counted and retried; the slot then goes stale, and the supervisor moves
//! the robot out of the policy once it is older than its tactile timeout.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use locotouch_tactile::{
    CalibrationConfig, Calibrator, RawFrame, SensorReader, SerialTransport, TaxelMap,
};

use crate::error::RuntimeError;
use crate::runtime::Latest;

/// Something that yields binary tactile maps.
pub trait TactileSource: Send {
    /// Rows and columns of the maps.
    fn shape(&self) -> (usize, usize);
    /// Reads the next map into `map`. `Ok(false)`: no map yet (calibrating, or nothing new).
    fn next_map(&mut self, map: &mut TaxelMap) -> Result<bool, RuntimeError>;
}

/// The real sensor board over a serial transport: frames from locotouch-tactile's
/// [`SensorReader`], contacts from its baseline [`Calibrator`] (the authors' 120-frame mean and
/// 40-count threshold by default). Maps come out once the baseline is complete.
#[derive(Debug)]
pub struct SerialSensor<T> {
    reader: SensorReader<T>,
    calibrator: Calibrator,
    rows: usize,
    cols: usize,
}

impl<T: SerialTransport> SerialSensor<T> {
    /// A `rows x cols` board on `transport`; `frame_timeout` bounds one frame's read.
    pub fn new(
        transport: T,
        rows: usize,
        cols: usize,
        frame_timeout: Duration,
        calibration: CalibrationConfig,
    ) -> Result<Self, RuntimeError> {
        Ok(Self {
            reader: SensorReader::new(transport, rows, cols, frame_timeout),
            calibrator: Calibrator::new(calibration, rows * cols)?,
            rows,
            cols,
        })
    }

    /// Frames read, short and corrupt so far.
    pub fn stats(&self) -> locotouch_tactile::ReaderStats {
        self.reader.stats()
    }

    /// Whether the baseline is complete.
    pub fn is_calibrated(&self) -> bool {
        self.calibrator.is_ready()
    }
}

#[cfg(feature = "serial")]
impl SerialSensor<locotouch_tactile::SerialPortTransport> {
    /// Opens the board on a serial device (`/dev/ttyUSB0` on the authors' robot) at
    /// 2,000,000 baud: 17 x 13 taxels, a 1 s frame timeout, the default calibration.
    pub fn open(path: &str) -> Result<Self, RuntimeError> {
        let transport = locotouch_tactile::SerialPortTransport::open(path)?;
        Self::new(
            transport,
            17,
            13,
            Duration::from_secs(1),
            CalibrationConfig::default(),
        )
    }
}

impl<T: SerialTransport + Send> TactileSource for SerialSensor<T> {
    fn shape(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    fn next_map(&mut self, map: &mut TaxelMap) -> Result<bool, RuntimeError> {
        let frame: RawFrame = self.reader.read_frame()?;
        Ok(self.calibrator.update(&frame, map)?)
    }
}

/// Tactile-thread parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TactileConfig {
    /// Wait after a failed read before the next, s. Default 0.01.
    pub retry_s: f64,
    /// Shortest time between reads, s (0: as fast as the source answers). Default 0.
    pub min_period_s: f64,
}

impl Default for TactileConfig {
    fn default() -> Self {
        Self {
            retry_s: 0.01,
            min_period_s: 0.0,
        }
    }
}

/// What the tactile thread did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TactileReport {
    /// Maps published.
    pub maps: u64,
    /// Reads that gave no map (calibrating or nothing new).
    pub empty: u64,
    /// Failed reads.
    pub errors: u64,
    /// The last failure, as text.
    pub last_error: Option<String>,
    /// Maps per second over the run.
    pub rate_hz: f64,
    /// Longest gap between two published maps, s.
    pub max_gap_s: f64,
}

/// A running tactile thread: [`crate::Worker::stop`] ends it (after the read in progress) and returns its report.
pub type TactileHandle = crate::runtime::Worker<TactileReport>;

/// Starts the tactile thread publishing into `slot`.
pub fn spawn_tactile<S: TactileSource + 'static>(
    mut source: S,
    config: TactileConfig,
    slot: Latest<TaxelMap>,
) -> TactileHandle {
    crate::runtime::Worker::spawn(move |flag| {
        let (rows, cols) = source.shape();
        let mut map = TaxelMap::zeros(rows, cols);
        let mut report = TactileReport::default();
        let start = Instant::now();
        let mut last: Option<Instant> = None;
        let retry = Duration::from_secs_f64(config.retry_s.max(0.0));
        let min_period = Duration::from_secs_f64(config.min_period_s.max(0.0));
        while !flag.load(Ordering::Relaxed) {
            let began = Instant::now();
            match source.next_map(&mut map) {
                Ok(true) => {
                    slot.publish(map.clone());
                    let now = Instant::now();
                    if let Some(l) = last {
                        report.max_gap_s = report.max_gap_s.max((now - l).as_secs_f64());
                    }
                    last = Some(now);
                    report.maps += 1;
                }
                Ok(false) => report.empty += 1,
                Err(e) => {
                    report.errors += 1;
                    report.last_error = Some(e.to_string());
                    std::thread::sleep(retry);
                }
            }
            let spent = began.elapsed();
            if spent < min_period {
                std::thread::sleep(min_period - spent);
            }
        }
        let secs = start.elapsed().as_secs_f64();
        report.rate_hz = if secs > 0.0 {
            report.maps as f64 / secs
        } else {
            0.0
        };
        report
    })
}

impl<S: TactileSource + ?Sized> TactileSource for Box<S> {
    fn shape(&self) -> (usize, usize) {
        (**self).shape()
    }

    fn next_map(&mut self, map: &mut TaxelMap) -> Result<bool, RuntimeError> {
        (**self).next_map(map)
    }
}
