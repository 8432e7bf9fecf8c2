//! The recording format, version 1: JSON Lines, a header then one line per frame.
//!
//! Header: `{"format":"locotouch-recording","version":1,"sensor":"go1_back_17x13",
//! "object":{"shape":"cylinder","radius":0.05,"length":0.30,"mass":1.0},"rate_hz":100.0}`.
//! Frame: `{"t":0.01,"object_in_base":[x,y,z,qw,qx,qy,qz],"taxels":"0010...1"}` with the map as
//! 221 characters, row-major, row 1 (front) and column 1 (robot's left) first; optional `q`,
//! `dq`, `q_target` (12 each, FR FL RR RL x hip thigh calf), `base_ang_vel`, `gravity`,
//! `base_lin_vel` (3 each), `foot_contact` (4), `cmd` (3).
//!
//! Reading streams line by line; a malformed line is an error naming its number and field, and
//! an unknown field is an error too: nothing is skipped silently.

use std::io::{BufRead, Write};

use locotouch_tactile::{ObjectShape, TaxelMap};
use serde_json::{Map, Value, json};

use crate::error::{EnvError, Result};

/// The `format` tag of the header.
pub const FORMAT: &str = "locotouch-recording";
/// The version this crate reads and writes.
pub const VERSION: u64 = 1;

/// The first line of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingHeader {
    /// Sensor name (`go1_back_17x13`).
    pub sensor: String,
    /// The carried object.
    pub object: ObjectShape,
    /// Its mass, kg.
    pub mass_kg: f64,
    /// Frame rate, Hz.
    pub rate_hz: f64,
}

impl RecordingHeader {
    /// The taxel grid of the named sensor (`..._<rows>x<cols>`), or 17 x 13.
    pub fn grid(&self) -> (usize, usize) {
        let tail = self.sensor.rsplit('_').next().unwrap_or("");
        let mut it = tail.split('x').map(str::parse::<usize>);
        match (it.next(), it.next()) {
            (Some(Ok(r)), Some(Ok(c))) if r > 0 && c > 0 => (r, c),
            _ => (17, 13),
        }
    }
}

/// One recorded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedFrame {
    /// Time, s.
    pub t_s: f64,
    /// Object pose in the robot base frame: x, y, z (m), qw, qx, qy, qz.
    pub object_in_base: [f64; 7],
    /// The binary tactile map.
    pub taxels: TaxelMap,
    /// Joint positions, rad.
    pub q: Option<[f64; 12]>,
    /// Joint velocities, rad/s.
    pub dq: Option<[f64; 12]>,
    /// Joint position targets, rad.
    pub q_target: Option<[f64; 12]>,
    /// Base angular velocity, rad/s.
    pub base_ang_vel: Option<[f64; 3]>,
    /// Projected gravity.
    pub gravity: Option<[f64; 3]>,
    /// Base linear velocity, m/s.
    pub base_lin_vel: Option<[f64; 3]>,
    /// Foot contacts FR, FL, RR, RL.
    pub foot_contact: Option<[bool; 4]>,
    /// Velocity command.
    pub cmd: Option<[f64; 3]>,
}

fn err(line: usize, field: &str, message: impl Into<String>) -> EnvError {
    EnvError::Recording {
        line,
        field: field.to_string(),
        message: message.into(),
    }
}

fn numbers<const N: usize>(line: usize, field: &str, v: &Value) -> Result<[f64; N]> {
    let arr = v
        .as_array()
        .ok_or_else(|| err(line, field, format!("expected an array of {N} numbers")))?;
    if arr.len() != N {
        return Err(err(
            line,
            field,
            format!("expected {N} numbers, got {}", arr.len()),
        ));
    }
    let mut out = [0.0; N];
    for (i, x) in arr.iter().enumerate() {
        out[i] = x
            .as_f64()
            .filter(|f| f.is_finite())
            .ok_or_else(|| err(line, field, format!("element {i} is not a finite number")))?;
    }
    Ok(out)
}

/// Reads a recording from any buffered reader, one frame at a time.
pub struct RecordingReader<R> {
    input: R,
    line: usize,
    header: RecordingHeader,
    buf: String,
}

impl<R: BufRead> RecordingReader<R> {
    /// Reads and checks the header.
    pub fn new(mut input: R) -> Result<Self> {
        let mut buf = String::new();
        if input.read_line(&mut buf)? == 0 {
            return Err(err(1, "-", "empty recording: no header"));
        }
        let v: Value =
            serde_json::from_str(buf.trim()).map_err(|e| err(1, "-", format!("not JSON: {e}")))?;
        let o = v
            .as_object()
            .ok_or_else(|| err(1, "-", "the header must be a JSON object"))?;
        for key in o.keys() {
            if !["format", "version", "sensor", "object", "rate_hz"].contains(&key.as_str()) {
                return Err(err(1, key, "unknown header field"));
            }
        }
        if o.get("format").and_then(Value::as_str) != Some(FORMAT) {
            return Err(err(1, "format", format!("expected \"{FORMAT}\"")));
        }
        if o.get("version").and_then(Value::as_u64) != Some(VERSION) {
            return Err(err(
                1,
                "version",
                format!("only version {VERSION} is supported"),
            ));
        }
        let sensor = o
            .get("sensor")
            .and_then(Value::as_str)
            .ok_or_else(|| err(1, "sensor", "missing or not a string"))?
            .to_string();
        let rate_hz = o
            .get("rate_hz")
            .and_then(Value::as_f64)
            .filter(|r| r.is_finite() && *r > 0.0)
            .ok_or_else(|| err(1, "rate_hz", "missing or not a positive number"))?;
        let mut object = o
            .get("object")
            .and_then(Value::as_object)
            .cloned()
            .ok_or_else(|| err(1, "object", "missing or not an object"))?;
        let mass_kg = object
            .remove("mass")
            .and_then(|m| m.as_f64())
            .filter(|m| m.is_finite() && *m > 0.0)
            .ok_or_else(|| err(1, "object.mass", "missing or not a positive number"))?;
        let shape: ObjectShape = serde_json::from_value(Value::Object(object))
            .map_err(|e| err(1, "object", e.to_string()))?;
        let shape = shape
            .validated()
            .map_err(|e| err(1, "object", e.to_string()))?;
        Ok(Self {
            input,
            line: 1,
            header: RecordingHeader {
                sensor,
                object: shape,
                mass_kg,
                rate_hz,
            },
            buf,
        })
    }

    /// The header.
    pub fn header(&self) -> &RecordingHeader {
        &self.header
    }

    fn parse_frame(&self, text: &str) -> Result<RecordedFrame> {
        let line = self.line;
        let v: Value =
            serde_json::from_str(text).map_err(|e| err(line, "-", format!("not JSON: {e}")))?;
        let o = v
            .as_object()
            .ok_or_else(|| err(line, "-", "a frame must be a JSON object"))?;
        const KNOWN: [&str; 11] = [
            "t",
            "object_in_base",
            "taxels",
            "q",
            "dq",
            "q_target",
            "base_ang_vel",
            "gravity",
            "base_lin_vel",
            "foot_contact",
            "cmd",
        ];
        if let Some(k) = o.keys().find(|k| !KNOWN.contains(&k.as_str())) {
            return Err(err(line, k, "unknown frame field"));
        }
        let t_s = o
            .get("t")
            .and_then(Value::as_f64)
            .filter(|t| t.is_finite())
            .ok_or_else(|| err(line, "t", "missing or not a finite number"))?;
        let object_in_base = numbers::<7>(
            line,
            "object_in_base",
            o.get("object_in_base")
                .ok_or_else(|| err(line, "object_in_base", "missing"))?,
        )?;
        let (rows, cols) = self.header.grid();
        let bits = o
            .get("taxels")
            .and_then(Value::as_str)
            .ok_or_else(|| err(line, "taxels", "missing or not a string"))?;
        if bits.len() != rows * cols {
            return Err(err(
                line,
                "taxels",
                format!("expected {} characters, got {}", rows * cols, bits.len()),
            ));
        }
        let taxels = TaxelMap::from_bit_string(rows, cols, bits)
            .map_err(|e| err(line, "taxels", e.to_string()))?;
        let opt12 = |k: &str| o.get(k).map(|v| numbers::<12>(line, k, v)).transpose();
        let opt3 = |k: &str| o.get(k).map(|v| numbers::<3>(line, k, v)).transpose();
        let foot_contact = match o.get("foot_contact") {
            None => None,
            Some(v) => {
                let arr = v
                    .as_array()
                    .filter(|a| a.len() == 4)
                    .ok_or_else(|| err(line, "foot_contact", "expected 4 booleans"))?;
                let mut fc = [false; 4];
                for (i, x) in arr.iter().enumerate() {
                    fc[i] = match x {
                        Value::Bool(b) => *b,
                        Value::Number(n) if n.as_f64() == Some(0.0) || n.as_f64() == Some(1.0) => {
                            n.as_f64() == Some(1.0)
                        }
                        _ => {
                            return Err(err(
                                line,
                                "foot_contact",
                                format!("element {i} is not a boolean or 0/1"),
                            ));
                        }
                    };
                }
                Some(fc)
            }
        };
        Ok(RecordedFrame {
            t_s,
            object_in_base,
            taxels,
            q: opt12("q")?,
            dq: opt12("dq")?,
            q_target: opt12("q_target")?,
            base_ang_vel: opt3("base_ang_vel")?,
            gravity: opt3("gravity")?,
            base_lin_vel: opt3("base_lin_vel")?,
            foot_contact,
            cmd: opt3("cmd")?,
        })
    }
}

impl<R: BufRead> Iterator for RecordingReader<R> {
    type Item = Result<RecordedFrame>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            self.buf.clear();
            match self.input.read_line(&mut self.buf) {
                Ok(0) => return None,
                Ok(_) => {
                    self.line += 1;
                    let text = self.buf.trim();
                    if text.is_empty() {
                        continue; // a trailing newline or blank line carries no frame
                    }
                    return Some(self.parse_frame(text));
                }
                Err(e) => return Some(Err(e.into())),
            }
        }
    }
}

/// The header as its line of the format (JSON, no newline): what [`RecordingWriter`] writes
/// first, and what another container (an MCAP channel) carries to hold the same recording.
pub fn header_line(header: &RecordingHeader) -> Result<String> {
    let mut object =
        serde_json::to_value(header.object).map_err(|e| err(1, "object", e.to_string()))?;
    if let Value::Object(m) = &mut object {
        m.insert("mass".into(), json!(header.mass_kg));
    }
    let h = json!({"format": FORMAT, "version": VERSION, "sensor": header.sensor, "object": object, "rate_hz": header.rate_hz});
    Ok(h.to_string())
}

/// A frame as its line of the format (JSON, no newline; numbers in their shortest exact form,
/// so reading the line gives the same `f64`s back).
pub fn frame_line(f: &RecordedFrame) -> String {
    let mut m = Map::new();
    m.insert("t".into(), json!(f.t_s));
    m.insert("object_in_base".into(), json!(f.object_in_base));
    m.insert("taxels".into(), json!(f.taxels.to_bit_string()));
    for (k, v) in [("q", f.q), ("dq", f.dq), ("q_target", f.q_target)] {
        if let Some(v) = v {
            m.insert(k.into(), json!(v));
        }
    }
    for (k, v) in [
        ("base_ang_vel", f.base_ang_vel),
        ("gravity", f.gravity),
        ("base_lin_vel", f.base_lin_vel),
        ("cmd", f.cmd),
    ] {
        if let Some(v) = v {
            m.insert(k.into(), json!(v));
        }
    }
    if let Some(fc) = f.foot_contact {
        m.insert("foot_contact".into(), json!(fc));
    }
    Value::Object(m).to_string()
}

/// Writes a recording: the header at construction, then one frame per call.
pub struct RecordingWriter<W: Write> {
    out: W,
}

impl<W: Write> RecordingWriter<W> {
    /// Writes the header.
    pub fn new(mut out: W, header: &RecordingHeader) -> Result<Self> {
        writeln!(out, "{}", header_line(header)?)?;
        Ok(Self { out })
    }

    /// Writes one frame.
    pub fn write(&mut self, f: &RecordedFrame) -> Result<()> {
        writeln!(self.out, "{}", frame_line(f))?;
        Ok(())
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_come_back_to_the_bit() {
        // Values the default float parser of serde_json reads one ulp off.
        let tricky = [
            -195.78187973660954,
            0.1 + 0.2,
            1e-300,
            5e-324,
            123_456.789_012_345_68,
        ];
        let frame = RecordedFrame {
            t_s: 0.1 + 0.2,
            object_in_base: [
                tricky[0], tricky[1], tricky[2], tricky[3], tricky[4], -0.0, 1.0,
            ],
            taxels: TaxelMap::zeros(17, 13),
            q: Some(std::array::from_fn(|k| {
                tricky[k % 5] * (k as f64 + 1.0).sqrt()
            })),
            dq: None,
            q_target: None,
            base_ang_vel: None,
            gravity: None,
            base_lin_vel: None,
            foot_contact: None,
            cmd: None,
        };
        let header = RecordingHeader {
            sensor: "go1_back_17x13".into(),
            object: ObjectShape::Sphere { radius_m: 0.05 },
            mass_kg: 1.0,
            rate_hz: 50.0,
        };
        let text = format!(
            "{}\n{}\n",
            header_line(&header).unwrap(),
            frame_line(&frame)
        );
        let back: Vec<_> = RecordingReader::new(std::io::Cursor::new(text))
            .unwrap()
            .map(|f| f.unwrap())
            .collect();
        assert_eq!(back.len(), 1);
        for (a, b) in back[0].object_in_base.iter().zip(frame.object_in_base) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        assert_eq!(back[0].q, frame.q);
        assert_eq!(back[0].t_s.to_bits(), frame.t_s.to_bits());
    }
}
