//! The real sensor board: its serial protocol, a frame parser that never panics, the
//! baseline calibration that turns ADC counts into a binary map, and transports.
//!
//! Protocol (the authors' Arduino firmware): the host clears its input, sends `a`; the board
//! scans the array and answers `2 * rows * cols` bytes (442 for 17 x 13), two per taxel,
//! `high = adc >> 5`, `low = adc & 0x1F`, so `value = high * 32 + low` (10-bit ADC). The
//! scan runs columns in the outer loop (13 row-select lines) and rows in the inner loop (17
//! read lines): byte pair `k = col * rows + row`. The link runs at 2,000,000 baud, 8N1.
//! Every valid byte is below 32; anything else marks a corrupt frame.

use std::io;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::error::{Result, TactileError};
use crate::layout::TaxelMap;

/// The request byte the host sends for one frame.
pub const REQUEST_BYTE: u8 = b'a';
/// The serial baud rate of the board.
pub const BAUD_RATE: u32 = 2_000_000;

/// Why a frame was rejected.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum FrameError {
    /// Fewer (or more) bytes than a frame has.
    #[error("frame has {got} bytes, expected {expected}")]
    WrongLength {
        /// Bytes a frame must have.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// A byte that cannot be part of a frame (every valid byte is below 32).
    #[error("corrupt frame: byte {offset} is 0x{byte:02x}, every frame byte must be < 0x20")]
    Corrupt {
        /// Position of the first bad byte.
        offset: usize,
        /// Its value.
        byte: u8,
    },
}

/// One frame of raw ADC counts, row-major (row 1 first, column 1 first), 0..=1023.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawFrame {
    rows: usize,
    cols: usize,
    counts: Vec<u16>,
}

impl RawFrame {
    /// A frame from row-major counts.
    pub fn from_counts(rows: usize, cols: usize, counts: Vec<u16>) -> Result<Self> {
        if counts.len() != rows * cols {
            return Err(TactileError::SizeMismatch {
                what: "raw frame counts",
                expected: rows * cols,
                got: counts.len(),
            });
        }
        Ok(Self { rows, cols, counts })
    }

    /// Row-major counts.
    pub fn counts(&self) -> &[u16] {
        &self.counts
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Encodes the frame as the board sends it (the inverse of [`decode_frame`]).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = vec![0u8; 2 * self.counts.len()];
        for col in 0..self.cols {
            for row in 0..self.rows {
                let k = col * self.rows + row;
                let v = self.counts[row * self.cols + col].min(1023);
                out[2 * k] = (v >> 5) as u8;
                out[2 * k + 1] = (v & 0x1F) as u8;
            }
        }
        out
    }
}

/// Decodes one frame of `2 * rows * cols` bytes. Never panics, whatever the bytes.
pub fn decode_frame(bytes: &[u8], rows: usize, cols: usize) -> Result<RawFrame, FrameError> {
    let expected = 2 * rows * cols;
    if bytes.len() != expected {
        return Err(FrameError::WrongLength {
            expected,
            got: bytes.len(),
        });
    }
    if let Some((offset, &byte)) = bytes.iter().enumerate().find(|&(_, &b)| b >= 0x20) {
        return Err(FrameError::Corrupt { offset, byte });
    }
    let mut counts = vec![0u16; rows * cols];
    for (k, pair) in bytes.chunks_exact(2).enumerate() {
        let (col, row) = (k / rows, k % rows);
        counts[row * cols + col] = u16::from(pair[0]) * 32 + u16::from(pair[1]);
    }
    Ok(RawFrame { rows, cols, counts })
}

/// Turns raw counts into contacts: the baseline is the mean of the first `baseline_frames`
/// frames; a taxel is in contact when `max(raw - baseline, 0) >= contact_counts`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Frames averaged into the baseline. Default 120.
    pub baseline_frames: usize,
    /// Counts above baseline that make a contact. Default 40.
    pub contact_counts: f64,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self {
            baseline_frames: 120,
            contact_counts: 40.0,
        }
    }
}

/// The running baseline and the contact decision of [`CalibrationConfig`].
#[derive(Debug, Clone)]
pub struct Calibrator {
    config: CalibrationConfig,
    sum: Vec<f64>,
    seen: usize,
    baseline: Vec<f64>,
}

impl Calibrator {
    /// A calibrator for `taxels` taxels.
    pub fn new(config: CalibrationConfig, taxels: usize) -> Result<Self> {
        if config.baseline_frames == 0 {
            return Err(TactileError::InvalidParameter {
                name: "baseline_frames",
                value: 0.0,
                reason: "must be >= 1",
            });
        }
        crate::error::non_negative("contact_counts", config.contact_counts)?;
        Ok(Self {
            config,
            sum: vec![0.0; taxels],
            seen: 0,
            baseline: vec![0.0; taxels],
        })
    }

    /// True once the baseline is complete.
    pub fn is_ready(&self) -> bool {
        self.seen >= self.config.baseline_frames
    }

    /// The baseline, counts (zeros until ready).
    pub fn baseline(&self) -> &[f64] {
        &self.baseline
    }

    /// Feeds one frame. While the baseline is being collected returns `Ok(false)` and leaves
    /// `map` untouched; afterwards writes the contacts into `map` and returns `Ok(true)`.
    pub fn update(&mut self, frame: &RawFrame, map: &mut TaxelMap) -> Result<bool> {
        let n = self.sum.len();
        if frame.counts.len() != n || map.bits().len() != n {
            return Err(TactileError::SizeMismatch {
                what: "calibrated frame",
                expected: n,
                got: frame.counts.len(),
            });
        }
        if !self.is_ready() {
            for (s, &c) in self.sum.iter_mut().zip(&frame.counts) {
                *s += f64::from(c);
            }
            self.seen += 1;
            if self.is_ready() {
                let k = self.seen as f64;
                for (b, s) in self.baseline.iter_mut().zip(&self.sum) {
                    *b = s / k;
                }
            }
            return Ok(false);
        }
        for ((bit, &c), &b) in map
            .bits_mut()
            .iter_mut()
            .zip(&frame.counts)
            .zip(&self.baseline)
        {
            *bit = (f64::from(c) - b).max(0.0) >= self.config.contact_counts;
        }
        Ok(true)
    }
}

/// A byte link to the sensor board.
pub trait SerialTransport {
    /// Discards whatever has been received and not read.
    fn clear_input(&mut self) -> io::Result<()>;
    /// Sends all of `bytes`.
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()>;
    /// Reads into `buf` until it is full or `timeout` has passed; returns the bytes read.
    fn read_with_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize>;
}

/// Counts of what the reader has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReaderStats {
    /// Frames decoded.
    pub frames_ok: u64,
    /// Frames dropped for being short (timeout) or long.
    pub frames_short: u64,
    /// Frames dropped for a corrupt byte.
    pub frames_corrupt: u64,
}

/// Polls the board for frames over any [`SerialTransport`].
#[derive(Debug)]
pub struct SensorReader<T> {
    transport: T,
    rows: usize,
    cols: usize,
    timeout: Duration,
    buf: Vec<u8>,
    stats: ReaderStats,
}

impl<T: SerialTransport> SensorReader<T> {
    /// A reader for a `rows x cols` board; `timeout` bounds one frame's read (the authors use 1 s).
    pub fn new(transport: T, rows: usize, cols: usize, timeout: Duration) -> Self {
        Self {
            transport,
            rows,
            cols,
            timeout,
            buf: vec![0; 2 * rows * cols],
            stats: ReaderStats::default(),
        }
    }

    /// Requests and reads one frame. A short or corrupt frame is counted in [`ReaderStats`] and
    /// returned as [`TactileError::Frame`]; the next call starts cleanly.
    pub fn read_frame(&mut self) -> Result<RawFrame> {
        let io_err = |context| {
            move |e: io::Error| TactileError::Io {
                context,
                message: e.to_string(),
            }
        };
        self.transport
            .clear_input()
            .map_err(io_err("clearing input"))?;
        self.transport
            .write_all(&[REQUEST_BYTE])
            .map_err(io_err("sending the request"))?;
        let got = self
            .transport
            .read_with_timeout(&mut self.buf, self.timeout)
            .map_err(io_err("reading a frame"))?;
        match decode_frame(&self.buf[..got.min(self.buf.len())], self.rows, self.cols) {
            Ok(frame) => {
                self.stats.frames_ok += 1;
                Ok(frame)
            }
            Err(e) => {
                match e {
                    FrameError::WrongLength { .. } => self.stats.frames_short += 1,
                    FrameError::Corrupt { .. } => self.stats.frames_corrupt += 1,
                }
                Err(e.into())
            }
        }
    }

    /// What has been read so far.
    pub fn stats(&self) -> ReaderStats {
        self.stats
    }

    /// The transport, for inspection.
    pub fn transport(&self) -> &T {
        &self.transport
    }
}

/// An in-memory stand-in for the board: answers each `a` with the next scripted response and
/// then, like the firmware, a `w`. For tests and replays; no hardware needed.
#[derive(Debug, Default, Clone)]
pub struct MemoryTransport {
    responses: std::collections::VecDeque<Vec<u8>>,
    input: std::collections::VecDeque<u8>,
    /// Every byte the host sent.
    pub sent: Vec<u8>,
}

impl MemoryTransport {
    /// An empty board with no scripted responses.
    pub fn new() -> Self {
        Self::default()
    }

    /// Queues the raw bytes of the next response (a frame, a truncated frame, garbage...).
    pub fn push_response(&mut self, bytes: Vec<u8>) {
        self.responses.push_back(bytes);
    }

    /// Queues a well-formed frame.
    pub fn push_frame(&mut self, frame: &RawFrame) {
        self.push_response(frame.encode());
    }

    /// Puts bytes into the receive buffer as if they arrived unrequested.
    pub fn inject_unrequested(&mut self, bytes: &[u8]) {
        self.input.extend(bytes);
    }
}

impl SerialTransport for MemoryTransport {
    fn clear_input(&mut self) -> io::Result<()> {
        self.input.clear();
        Ok(())
    }

    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        for &b in bytes {
            self.sent.push(b);
            if b == REQUEST_BYTE
                && let Some(r) = self.responses.pop_front()
            {
                self.input.extend(r);
                self.input.push_back(b'w');
            }
        }
        Ok(())
    }

    fn read_with_timeout(&mut self, buf: &mut [u8], _timeout: Duration) -> io::Result<usize> {
        // Whatever is buffered arrives at once; when it runs out, the read times out.
        let n = buf.len().min(self.input.len());
        for (slot, byte) in buf.iter_mut().zip(self.input.drain(..n)) {
            *slot = byte;
        }
        Ok(n)
    }
}

/// The board over a real serial port (feature `serial`).
#[cfg(feature = "serial")]
pub struct SerialPortTransport {
    port: Box<dyn serialport::SerialPort>,
}

#[cfg(feature = "serial")]
impl SerialPortTransport {
    /// Opens `path` (for example `/dev/ttyUSB0`) at [`BAUD_RATE`], 8N1.
    pub fn open(path: &str) -> Result<Self> {
        let port = serialport::new(path, BAUD_RATE)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .timeout(Duration::from_millis(100))
            .open()
            .map_err(|e| TactileError::Io {
                context: "opening the serial port",
                message: e.to_string(),
            })?;
        Ok(Self { port })
    }
}

#[cfg(feature = "serial")]
impl SerialTransport for SerialPortTransport {
    fn clear_input(&mut self) -> io::Result<()> {
        self.port
            .clear(serialport::ClearBuffer::Input)
            .map_err(io::Error::other)
    }

    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        io::Write::write_all(&mut self.port, bytes)
    }

    fn read_with_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        let deadline = std::time::Instant::now() + timeout;
        let mut n = 0;
        while n < buf.len() {
            let now = std::time::Instant::now();
            if now >= deadline {
                break;
            }
            self.port
                .set_timeout(deadline - now)
                .map_err(io::Error::other)?;
            match io::Read::read(&mut self.port, &mut buf[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) if e.kind() == io::ErrorKind::TimedOut => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            }
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_with(value_at: impl Fn(usize, usize) -> u16) -> RawFrame {
        let mut counts = vec![0u16; 17 * 13];
        for r in 0..17 {
            for c in 0..13 {
                counts[r * 13 + c] = value_at(r, c);
            }
        }
        RawFrame::from_counts(17, 13, counts).unwrap()
    }

    #[test]
    fn bytes_follow_the_firmware_scan_order() {
        let f = frame_with(|r, c| (r * 13 + c) as u16);
        let bytes = f.encode();
        assert_eq!(bytes.len(), 442);
        // Pair k = col * 17 + row: pair 1 is (row 2, col 1) = value 13 -> (0, 13).
        assert_eq!(&bytes[2..4], &[0, 13]);
        // Pair 17 is (row 1, col 2) = value 1.
        assert_eq!(&bytes[34..36], &[0, 1]);
        assert_eq!(decode_frame(&bytes, 17, 13).unwrap(), f);
        let big = frame_with(|_, _| 1023);
        assert!(big.encode().iter().all(|&b| b == 31));
    }

    #[test]
    fn short_and_corrupt_frames_are_dropped_and_counted() {
        let good = frame_with(|r, c| (100 + r + c) as u16);
        let mut t = MemoryTransport::new();
        t.push_frame(&good);
        let mut short = good.encode();
        short.truncate(300);
        t.push_response(short);
        let mut corrupt = good.encode();
        corrupt[10] = 0xFF;
        t.push_response(corrupt);
        t.push_frame(&good);
        let mut reader = SensorReader::new(t, 17, 13, Duration::from_millis(5));
        assert_eq!(reader.read_frame().unwrap(), good);
        assert!(reader.read_frame().is_err());
        assert!(matches!(
            reader.read_frame(),
            Err(TactileError::Frame(FrameError::Corrupt {
                offset: 10,
                byte: 0xFF
            }))
        ));
        reader.transport.inject_unrequested(b"w");
        assert_eq!(reader.read_frame().unwrap(), good);
        // No response at all: a timeout is a short frame.
        assert!(reader.read_frame().is_err());
        assert_eq!(
            reader.stats(),
            ReaderStats {
                frames_ok: 2,
                frames_short: 2,
                frames_corrupt: 1
            }
        );
        assert_eq!(reader.transport().sent, b"aaaaa");
    }

    #[test]
    fn baseline_then_contacts_at_40_counts() {
        let mut cal = Calibrator::new(CalibrationConfig::default(), 221).unwrap();
        let mut map = TaxelMap::zeros(17, 13);
        let rest = frame_with(|_, _| 200);
        for _ in 0..119 {
            assert!(!cal.update(&rest, &mut map).unwrap());
        }
        assert!(!cal.update(&rest, &mut map).unwrap());
        assert!(cal.is_ready());
        let pressed = frame_with(|r, c| match (r, c) {
            (0, 0) => 240,
            (0, 1) => 239,
            (0, 2) => 100,
            _ => 200,
        });
        assert!(cal.update(&pressed, &mut map).unwrap());
        assert!(map.get0(0, 0));
        assert!(!map.get0(0, 1));
        assert!(!map.get0(0, 2));
        assert_eq!(map.count_active(), 1);
    }
}
