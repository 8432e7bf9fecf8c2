//! What a researcher with a sensor's data wants in a notebook: the tactile model, f_sym and the
//! gait reward, the recording format, and the discrepancy diagnosis of a recording.

use std::collections::BTreeMap;
use std::io::BufReader;
use std::path::PathBuf;

use locotouch_discrepancy::{DiagnosisConfig, SensorModel, WorldTrace, diagnose};
use locotouch_env::recording::{RecordedFrame, RecordingHeader, RecordingReader, RecordingWriter};
use locotouch_gait::{FsymParams, GaitConfig, GaitReward, GaitState, TaskState};
use locotouch_tactile::nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use locotouch_tactile::{ObjectShape, ReplayConfig, Replayer, TactileModel, TaxelMap, TaxelModel};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::config;
use crate::errors::{discrepancy_err, env_err, gait_err, json_err, tactile_err};

/// A binary map, its forces and the replay's figures (JSON).
type MapForcesInfo<'py> = (
    Bound<'py, PyArray2<bool>>,
    Bound<'py, PyArray2<f64>>,
    String,
);

/// A pose `[x, y, z, qw, qx, qy, qz]` (m; unit quaternion, normalized here) as an isometry.
fn pose7(p: [f64; 7]) -> PyResult<Isometry3<f64>> {
    if p.iter().any(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!("pose {p:?}: not finite")));
    }
    let q = Quaternion::new(p[3], p[4], p[5], p[6]);
    if q.norm() < 1e-9 {
        return Err(PyValueError::new_err(format!(
            "pose {p:?}: the quaternion (qw, qx, qy, qz) is zero"
        )));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// The taxel map of an object resting on the Go1's back (the physics-free replay of
/// `locotouch-tactile`): `shape_json` in the recording format's form
/// (`{"shape": "cylinder", "radius": 0.05, "length": 0.3}`), `object_in_base`
/// `[x, y, z, qw, qx, qy, qz]` (m, base frame), the mass (kg), the taxel model
/// (`intersect`, `filtered`, `expanded`) and the replay's settings (JSON over its defaults).
/// Returns the binary map `(rows, cols)`, the taxel forces `(rows, cols)` (N) and the replay's
/// figures as JSON.
#[pyfunction]
#[pyo3(signature = (shape_json, object_in_base, mass_kg, taxel_model="expanded", replay_json=None))]
pub fn tactile_map<'py>(
    py: Python<'py>,
    shape_json: &str,
    object_in_base: [f64; 7],
    mass_kg: f64,
    taxel_model: &str,
    replay_json: Option<&str>,
) -> PyResult<MapForcesInfo<'py>> {
    let shape: ObjectShape =
        config::from_value("shape", config::parse("shape", Some(shape_json))?)?;
    let shape = shape.validated().map_err(tactile_err)?;
    let model = match taxel_model {
        "intersect" => TaxelModel::Intersect,
        "filtered" => TaxelModel::Filtered,
        "expanded" => TaxelModel::Expanded,
        other => {
            return Err(PyValueError::new_err(format!(
                "unknown taxel model `{other}`: intersect, filtered or expanded"
            )));
        }
    };
    let replay: ReplayConfig = config::defaults_with("replay config", replay_json)?;
    let pose = pose7(object_in_base)?;
    let mut replayer = Replayer::new(TactileModel::go1(model), replay).map_err(tactile_err)?;
    let mut forces = replayer.model().zero_forces();
    let mut map = replayer.model().zero_map();
    let info = replayer
        .replay_map(&shape, &pose, mass_kg, &mut forces, &mut map)
        .map_err(tactile_err)?;
    let (r, c) = (map.rows(), map.cols());
    let bits = PyArray1::from_slice(py, map.bits()).reshape([r, c])?;
    let f = PyArray1::from_slice(py, forces.force_n()).reshape([r, c])?;
    let info = serde_json::json!({
        "sink_depth_m": info.sink_depth_m,
        "contact_area_m2": info.contact_area_m2,
        "load_n": info.load_n,
        "samples_in_contact": info.samples_in_contact,
    });
    Ok((bits, f, info.to_string()))
}

/// f_sym (the paper's symmetricity function) at every `t` with the pair's last swing time
/// `t_prev` and the other pair's `t_prev_other` (s; equal lengths), for the parameters
/// `params_json` over the defaults.
#[pyfunction]
#[pyo3(signature = (t, t_prev, t_prev_other, params_json=None))]
pub fn f_sym<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f64>,
    t_prev: PyReadonlyArray1<'py, f64>,
    t_prev_other: PyReadonlyArray1<'py, f64>,
    params_json: Option<&str>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let p: FsymParams = config::defaults_with("f_sym params", params_json)?;
    let p = p.validated().map_err(gait_err)?;
    let (t, a, b) = (t.as_array(), t_prev.as_array(), t_prev_other.as_array());
    if t.len() != a.len() || t.len() != b.len() {
        return Err(PyValueError::new_err(format!(
            "f_sym: lengths {}, {}, {} differ",
            t.len(),
            a.len(),
            b.len()
        )));
    }
    let out = t
        .iter()
        .zip(a.iter())
        .zip(b.iter())
        .map(|((&t, &a), &b)| p.f_sym_checked(t, a, b).map_err(gait_err))
        .collect::<PyResult<Vec<f64>>>()?;
    Ok(PyArray1::from_vec(py, out))
}

/// The adaptive symmetricity gait reward of one robot: feed it the feet's contacts at every
/// physics step (`advance`) and evaluate it once per policy step.
#[pyclass(module = "locotouch._locotouch")]
pub struct NativeGaitReward {
    reward: GaitReward,
    state: GaitState,
}

#[pymethods]
impl NativeGaitReward {
    /// The reward with `config_json` (a `GaitConfig`'s fields) over the defaults.
    #[new]
    #[pyo3(signature = (config_json=None))]
    fn new(config_json: Option<&str>) -> PyResult<Self> {
        let config: GaitConfig = config::defaults_with("gait config", config_json)?;
        Ok(Self {
            reward: GaitReward::new(config).map_err(gait_err)?,
            state: GaitState::new(),
        })
    }

    /// The configuration as JSON.
    #[getter]
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(self.reward.config()).map_err(json_err)
    }

    /// One physics step of `dt_s` seconds with the feet's contacts (FR, FL, RR, RL).
    fn advance(&mut self, contacts: [bool; 4], dt_s: f64) -> PyResult<()> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(PyValueError::new_err(format!("dt_s = {dt_s}: must be > 0")));
        }
        self.state.advance(contacts, dt_s);
        Ok(())
    }

    /// One policy step's reward under `command` (vx, vy m/s, wz rad/s) with the tracking
    /// errors (m/s, rad/s) and the object's xy in the yaw frame (m; `None` without an
    /// object), as JSON of its terms.
    #[pyo3(signature = (command, lin_vel_error_xy_m_s, ang_vel_error_z_rad_s, object_xy_in_yaw_frame_m=None))]
    fn evaluate(
        &mut self,
        command: [f64; 3],
        lin_vel_error_xy_m_s: f64,
        ang_vel_error_z_rad_s: f64,
        object_xy_in_yaw_frame_m: Option<[f64; 2]>,
    ) -> PyResult<String> {
        let task = TaskState {
            lin_vel_error_xy_m_s,
            ang_vel_error_z_rad_s,
            object_xy_in_yaw_frame_m,
        };
        let terms = self.reward.evaluate(&mut self.state, command, &task);
        serde_json::to_string(&terms).map_err(json_err)
    }

    /// Each foot's remembered swing time, s (FR, FL, RR, RL).
    #[getter]
    fn memory_s(&self) -> [f64; 4] {
        self.state.memory_s()
    }

    /// Forgets the gait history (a new episode).
    fn reset(&mut self) {
        self.state.reset();
    }
}

/// The optional per-frame fields of a recording: name and width.
const OPTIONAL: [(&str, usize); 7] = [
    ("q", 12),
    ("dq", 12),
    ("q_target", 12),
    ("base_ang_vel", 3),
    ("gravity", 3),
    ("base_lin_vel", 3),
    ("cmd", 3),
];

fn optional(f: &RecordedFrame, name: &str) -> Option<Vec<f64>> {
    match name {
        "q" => f.q.map(|v| v.to_vec()),
        "dq" => f.dq.map(|v| v.to_vec()),
        "q_target" => f.q_target.map(|v| v.to_vec()),
        "base_ang_vel" => f.base_ang_vel.map(|v| v.to_vec()),
        "gravity" => f.gravity.map(|v| v.to_vec()),
        "base_lin_vel" => f.base_lin_vel.map(|v| v.to_vec()),
        "cmd" => f.cmd.map(|v| v.to_vec()),
        _ => None,
    }
}

fn read_frames(path: &PathBuf) -> PyResult<(RecordingHeader, Vec<RecordedFrame>)> {
    let file = std::fs::File::open(path)
        .map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))?;
    let reader = RecordingReader::new(BufReader::new(file)).map_err(env_err)?;
    let header = reader.header().clone();
    let frames = reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| PyValueError::new_err(format!("{}: {e}", path.display())))?;
    Ok((header, frames))
}

fn header_json(h: &RecordingHeader) -> PyResult<String> {
    let object = serde_json::to_value(h.object).map_err(json_err)?;
    Ok(serde_json::json!({
        "sensor": h.sensor, "object": object, "mass_kg": h.mass_kg, "rate_hz": h.rate_hz,
    })
    .to_string())
}

/// Reads a recording (the format of `locotouch_env::recording`, JSON lines) into its header
/// (JSON) and columns: `t_s` `(F,)`, `object_in_base` `(F, 7)`, `taxels` `(F, rows, cols)`
/// bool, and each optional field (`q`, `dq`, `q_target` `(F, 12)`; `base_ang_vel`,
/// `gravity`, `base_lin_vel`, `cmd` `(F, 3)`; `foot_contact` `(F, 4)`) that some frame has;
/// where only some frames have it, their rows are NaN (False for `foot_contact`) and
/// `<field>_present` `(F,)` says which.
#[pyfunction]
pub fn read_recording(py: Python<'_>, path: PathBuf) -> PyResult<(String, Bound<'_, PyDict>)> {
    let (header, frames) = py.detach(|| read_frames(&path))?;
    let (rows, cols) = header.grid();
    let n = frames.len();
    let out = PyDict::new(py);
    let t: Vec<f64> = frames.iter().map(|f| f.t_s).collect();
    out.set_item("t_s", PyArray1::from_vec(py, t))?;
    let pose: Vec<f64> = frames.iter().flat_map(|f| f.object_in_base).collect();
    out.set_item(
        "object_in_base",
        PyArray1::from_vec(py, pose).reshape([n, 7])?,
    )?;
    let mut bits = Vec::with_capacity(n * rows * cols);
    for (i, f) in frames.iter().enumerate() {
        if f.taxels.rows() != rows || f.taxels.cols() != cols {
            return Err(PyValueError::new_err(format!(
                "frame {i}: a {}x{} map in a {rows}x{cols} recording",
                f.taxels.rows(),
                f.taxels.cols()
            )));
        }
        bits.extend_from_slice(f.taxels.bits());
    }
    out.set_item(
        "taxels",
        PyArray1::from_vec(py, bits).reshape([n, rows, cols])?,
    )?;
    let put_mask = |name: &str, present: Vec<bool>| -> PyResult<()> {
        if present.iter().any(|p| !p) {
            out.set_item(format!("{name}_present"), PyArray1::from_vec(py, present))?;
        }
        Ok(())
    };
    for (name, width) in OPTIONAL {
        let rows: Vec<Option<Vec<f64>>> = frames.iter().map(|f| optional(f, name)).collect();
        let present: Vec<bool> = rows.iter().map(Option::is_some).collect();
        if !present.iter().any(|p| *p) {
            continue;
        }
        let values: Vec<f64> = rows
            .into_iter()
            .flat_map(|r| r.unwrap_or_else(|| vec![f64::NAN; width]))
            .collect();
        out.set_item(name, PyArray1::from_vec(py, values).reshape([n, width])?)?;
        put_mask(name, present)?;
    }
    let present: Vec<bool> = frames.iter().map(|f| f.foot_contact.is_some()).collect();
    if present.iter().any(|p| *p) {
        let values: Vec<bool> = frames
            .iter()
            .flat_map(|f| f.foot_contact.unwrap_or([false; 4]))
            .collect();
        out.set_item(
            "foot_contact",
            PyArray1::from_vec(py, values).reshape([n, 4])?,
        )?;
        put_mask("foot_contact", present)?;
    }
    Ok((header_json(&header)?, out))
}

fn row<const N: usize>(
    a: &PyReadonlyArray2<'_, f64>,
    i: usize,
    name: &str,
) -> PyResult<Option<[f64; N]>> {
    let v = a.as_array();
    if v.shape()[1] != N {
        return Err(PyValueError::new_err(format!(
            "{name}: {} columns, expected {N}",
            v.shape()[1]
        )));
    }
    let r: Vec<f64> = v.row(i).to_vec();
    if r.iter().all(|x| x.is_nan()) {
        return Ok(None);
    }
    if let Some(k) = r.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: frame {i}, column {k} is {} (a frame without the field has a whole row of NaN)",
            r[k]
        )));
    }
    let mut out = [0.0; N];
    out.copy_from_slice(&r);
    Ok(Some(out))
}

/// Writes a recording from a header (JSON: `sensor`, `object` as a shape, `mass_kg`,
/// `rate_hz`) and columns as `read_recording` returns them (`t_s`, `object_in_base`,
/// `taxels` required; an optional field's row of NaN leaves it out of that frame).
/// Returns the number of frames written.
#[pyfunction]
pub fn write_recording(
    path: PathBuf,
    header_json: &str,
    columns: &Bound<'_, PyDict>,
) -> PyResult<usize> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Header {
        sensor: String,
        object: ObjectShape,
        mass_kg: f64,
        rate_hz: f64,
    }
    let h: Header = config::from_value(
        "recording header",
        config::parse("recording header", Some(header_json))?,
    )?;
    let header = RecordingHeader {
        sensor: h.sensor,
        object: h.object,
        mass_kg: h.mass_kg,
        rate_hz: h.rate_hz,
    };
    let get = |name: &str| -> PyResult<Bound<'_, PyAny>> {
        columns
            .get_item(name)?
            .ok_or_else(|| PyValueError::new_err(format!("columns: `{name}` is missing")))
    };
    let t: PyReadonlyArray1<'_, f64> = get("t_s")?.extract()?;
    let pose: PyReadonlyArray2<'_, f64> = get("object_in_base")?.extract()?;
    let taxels: PyReadonlyArray3<'_, bool> = get("taxels")?.extract()?;
    let n = t.len();
    let (rows, cols) = header.grid();
    if pose.shape() != [n, 7] || taxels.shape() != [n, rows, cols] {
        return Err(PyValueError::new_err(format!(
            "columns: t_s {:?}, object_in_base {:?} (expected ({n}, 7)), taxels {:?} (expected ({n}, {rows}, {cols}))",
            t.shape(),
            pose.shape(),
            taxels.shape()
        )));
    }
    let mut opt: BTreeMap<&str, PyReadonlyArray2<'_, f64>> = BTreeMap::new();
    for (name, _) in OPTIONAL {
        if let Some(v) = columns.get_item(name)? {
            let a: PyReadonlyArray2<'_, f64> = v.extract()?;
            if a.shape()[0] != n {
                return Err(PyValueError::new_err(format!(
                    "{name}: {} rows for {n} frames",
                    a.shape()[0]
                )));
            }
            opt.insert(name, a);
        }
    }
    let contact: Option<PyReadonlyArray2<'_, bool>> = match columns.get_item("foot_contact")? {
        Some(v) => Some(v.extract()?),
        None => None,
    };
    let contact_present: Option<PyReadonlyArray1<'_, bool>> =
        match columns.get_item("foot_contact_present")? {
            Some(v) => Some(v.extract()?),
            None => None,
        };
    let file = std::fs::File::create(&path)
        .map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))?;
    let mut w = RecordingWriter::new(std::io::BufWriter::new(file), &header).map_err(env_err)?;
    let (t, pose, taxels) = (t.as_array(), pose.as_array(), taxels.as_array());
    for i in 0..n {
        let mut p = [0.0; 7];
        for (k, v) in p.iter_mut().enumerate() {
            *v = pose[[i, k]];
        }
        let bits: Vec<bool> = taxels
            .index_axis(numpy::ndarray::Axis(0), i)
            .iter()
            .copied()
            .collect();
        let map = TaxelMap::from_bits(rows, cols, bits).map_err(tactile_err)?;
        let o3 = |name: &str| -> PyResult<Option<[f64; 3]>> {
            opt.get(name).map_or(Ok(None), |a| row::<3>(a, i, name))
        };
        let o12 = |name: &str| -> PyResult<Option<[f64; 12]>> {
            opt.get(name).map_or(Ok(None), |a| row::<12>(a, i, name))
        };
        let foot_contact = match &contact {
            Some(c) => {
                let c = c.as_array();
                let present = contact_present
                    .as_ref()
                    .is_none_or(|m| m.as_array().get(i).copied().unwrap_or(true));
                present.then(|| [c[[i, 0]], c[[i, 1]], c[[i, 2]], c[[i, 3]]])
            }
            None => None,
        };
        let frame = RecordedFrame {
            t_s: t[i],
            object_in_base: p,
            taxels: map,
            q: o12("q")?,
            dq: o12("dq")?,
            q_target: o12("q_target")?,
            base_ang_vel: o3("base_ang_vel")?,
            gravity: o3("gravity")?,
            base_lin_vel: o3("base_lin_vel")?,
            foot_contact,
            cmd: o3("cmd")?,
        };
        w.write(&frame).map_err(env_err)?;
    }
    w.finish().map_err(env_err)?;
    Ok(n)
}

/// The sensor tier of the discrepancy workflow on a recording: the object's poses replayed
/// through `baseline_json` (a `SensorModel`, over the paper's baseline) and compared with the
/// recorded maps; the effects it names, their parameters and the gap before and after, as
/// JSON (a `Diagnosis`). `config_json`: a `DiagnosisConfig`'s fields over the defaults.
/// Runs without the GIL.
#[pyfunction]
#[pyo3(signature = (path, config_json=None, baseline_json=None))]
pub fn diagnose_recording(
    py: Python<'_>,
    path: PathBuf,
    config_json: Option<&str>,
    baseline_json: Option<&str>,
) -> PyResult<String> {
    let config: DiagnosisConfig = config::defaults_with("diagnosis config", config_json)?;
    let baseline: SensorModel = config::defaults_with("sensor model", baseline_json)?;
    let d = py.detach(|| -> PyResult<_> {
        let (header, frames) = read_frames(&path)?;
        let trace = WorldTrace::from_frames(&header, &frames).map_err(discrepancy_err)?;
        let maps: Vec<TaxelMap> = frames.into_iter().map(|f| f.taxels).collect();
        diagnose(&trace, &maps, header.rate_hz, &baseline, &config).map_err(discrepancy_err)
    })?;
    serde_json::to_string(&d).map_err(json_err)
}
