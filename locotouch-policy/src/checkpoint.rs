//! Checkpoints in safetensors: parameters under their hierarchical names, optional extra
//! tensors (optimiser state under `optimizer.*`), string metadata (the config as JSON among
//! it), and the config also written beside the file as `<file>.json`.
//!
//! Loading checks everything: a truncated or corrupt file, a missing or unexpected tensor, a
//! wrong shape or dtype, or a non-finite value is an error naming the file and the tensor;
//! nothing is loaded partially.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::{PolicyError, Result};
use crate::param::Module;

/// The format tag stored in every checkpoint's metadata.
pub const FORMAT: &str = "locotouch-policy";

/// A checkpoint read from disk.
#[derive(Debug, Clone, Default)]
pub struct Checkpoint {
    /// The file it came from.
    pub path: String,
    /// Tensors by name: shape and values.
    pub tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
    /// String metadata (`format`, `kind`, `config`, and whatever the writer added).
    pub metadata: BTreeMap<String, String>,
}

fn err(path: &Path, reason: impl Into<String>) -> PolicyError {
    PolicyError::Checkpoint {
        path: path.display().to_string(),
        reason: reason.into(),
    }
}

/// Writes `module`'s parameters and `extra` tensors with `metadata` to `path` (atomically:
/// a temporary file is renamed into place), and `metadata["config"]` to `<path>.json`.
pub fn save(
    path: &Path,
    module: &dyn ModuleRef,
    extra: &[(String, Vec<usize>, Vec<f32>)],
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let mut owned: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    module.visit_ref(&mut |name, shape, values| {
        owned.push((
            name.to_string(),
            shape.to_vec(),
            values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ));
    });
    for (name, shape, values) in extra {
        owned.push((
            name.clone(),
            shape.clone(),
            values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ));
    }
    let mut views = Vec::with_capacity(owned.len());
    for (name, shape, bytes) in &owned {
        let view = TensorView::new(Dtype::F32, shape.clone(), bytes)
            .map_err(|e| err(path, format!("tensor {name}: {e}")))?;
        views.push((name.clone(), view));
    }
    let mut meta: HashMap<String, String> = metadata
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    meta.insert("format".into(), FORMAT.into());
    let bytes = safetensors::serialize(views, Some(meta)).map_err(|e| err(path, e.to_string()))?;
    let bytes = with_sorted_header(bytes).map_err(|e| err(path, e))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| PolicyError::Io {
            path: dir.display().to_string(),
            source,
        })?;
    }
    let tmp = path.with_extension("safetensors.tmp");
    std::fs::write(&tmp, &bytes).map_err(|source| PolicyError::Io {
        path: tmp.display().to_string(),
        source,
    })?;
    std::fs::rename(&tmp, path).map_err(|source| PolicyError::Io {
        path: path.display().to_string(),
        source,
    })?;
    if let Some(config) = metadata.get("config") {
        let side = config_path(path);
        std::fs::write(&side, config).map_err(|source| PolicyError::Io {
            path: side.display().to_string(),
            source,
        })?;
    }
    Ok(())
}

/// The length of a safetensors file's header-size prefix (a little-endian `u64`), and the
/// multiple the header is padded to.
const HEADER_LEN_BYTES: usize = 8;

/// Writes a serialized safetensors buffer's JSON header again with its keys in sorted order.
///
/// safetensors keeps the metadata in a `HashMap` and writes it in that map's iteration order,
/// which changes from one process to the next: two saves of the same parameters and metadata
/// gave files with the same tensors and differently ordered headers. Sorted, the same
/// checkpoint is the same file, byte for byte (a checksum of a model identifies it). The
/// tensors' data and offsets are untouched; the header is padded with spaces to a multiple of
/// 8 bytes as safetensors pads it.
fn with_sorted_header(bytes: Vec<u8>) -> std::result::Result<Vec<u8>, String> {
    let Some(prefix) = bytes.first_chunk::<HEADER_LEN_BYTES>() else {
        return Err("the serialized buffer is shorter than its header-size prefix".into());
    };
    let header_end = usize::try_from(u64::from_le_bytes(*prefix))
        .ok()
        .and_then(|n| n.checked_add(HEADER_LEN_BYTES))
        .filter(|&end| end <= bytes.len())
        .ok_or("the serialized header's size exceeds the buffer")?;
    let mut header: BTreeMap<String, serde_json::Value> =
        serde_json::from_slice(&bytes[HEADER_LEN_BYTES..header_end])
            .map_err(|e| format!("the serialized header is not a JSON object: {e}"))?;
    if let Some(metadata) = header.get_mut("__metadata__") {
        // Through a BTreeMap, whether or not serde_json keeps its maps in insertion order.
        let sorted: BTreeMap<String, serde_json::Value> =
            serde_json::from_value(metadata.take())
                .map_err(|e| format!("the serialized metadata is not a JSON object: {e}"))?;
        *metadata = serde_json::Value::Object(sorted.into_iter().collect());
    }
    let mut json =
        serde_json::to_vec(&header).map_err(|e| format!("the header could not be written: {e}"))?;
    json.resize(json.len().next_multiple_of(HEADER_LEN_BYTES), b' ');
    let data = &bytes[header_end..];
    let mut out = Vec::with_capacity(HEADER_LEN_BYTES + json.len() + data.len());
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(data);
    Ok(out)
}

/// Where the config of the checkpoint at `path` is written: `<path>.json`.
pub fn config_path(path: &Path) -> std::path::PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".json");
    s.into()
}

/// Reads and validates a checkpoint file (f32 tensors, finite values, known format).
pub fn read(path: &Path) -> Result<Checkpoint> {
    let bytes = std::fs::read(path).map_err(|source| PolicyError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let (_, header) = SafeTensors::read_metadata(&bytes)
        .map_err(|e| err(path, format!("not a readable safetensors file: {e}")))?;
    let metadata: BTreeMap<String, String> = header
        .metadata()
        .clone()
        .unwrap_or_default()
        .into_iter()
        .collect();
    if metadata.get("format").map(String::as_str) != Some(FORMAT) {
        return Err(err(
            path,
            format!(
                "not a {FORMAT} checkpoint (metadata format = {:?})",
                metadata.get("format")
            ),
        ));
    }
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| err(path, format!("corrupt safetensors data: {e}")))?;
    let mut tensors = HashMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(err(
                path,
                format!("tensor {name} has dtype {:?}, expected F32", view.dtype()),
            ));
        }
        let values: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(err(
                path,
                format!("tensor {name} holds a non-finite value at element {i}"),
            ));
        }
        tensors.insert(name, (view.shape().to_vec(), values));
    }
    Ok(Checkpoint {
        path: path.display().to_string(),
        tensors,
        metadata,
    })
}

impl Checkpoint {
    /// Copies the stored parameters into `module`. Every parameter must be present with its
    /// exact shape; any other tensor must be under `optimizer.`. Nothing is changed on error.
    pub fn load_into(&self, module: &mut dyn ModuleMut) -> Result<()> {
        let path = Path::new(&self.path);
        let mut expected: Vec<(String, Vec<usize>)> = Vec::new();
        module.visit_shapes(&mut |name, shape| expected.push((name.to_string(), shape.to_vec())));
        for (name, shape) in &expected {
            match self.tensors.get(name) {
                None => return Err(err(path, format!("missing tensor {name}"))),
                Some((s, _)) if s != shape => {
                    return Err(err(
                        path,
                        format!("tensor {name} has shape {s:?}, the network needs {shape:?}"),
                    ));
                }
                Some(_) => {}
            }
        }
        for name in self.tensors.keys() {
            if !name.starts_with("optimizer.") && !expected.iter().any(|(n, _)| n == name) {
                return Err(err(
                    path,
                    format!("unexpected tensor {name}: the checkpoint is of another network"),
                ));
            }
        }
        module.load_values(&self.tensors);
        Ok(())
    }

    /// A stored tensor's values.
    pub fn tensor(&self, name: &str) -> Option<&[f32]> {
        self.tensors.get(name).map(|(_, v)| v.as_slice())
    }
}

/// A visitor of `(name, shape, values)` of each parameter.
pub type ParamVisitor<'a> = dyn FnMut(&str, &[usize], &[f32]) + 'a;

/// Read access to named parameters, implemented for every [`Module`].
pub trait ModuleRef {
    /// Calls `f(name, shape, values)` for every parameter.
    fn visit_ref(&self, f: &mut ParamVisitor<'_>);
}

/// Write access to named parameters, implemented for every [`Module`].
pub trait ModuleMut {
    /// Calls `f(name, shape)` for every parameter.
    fn visit_shapes(&self, f: &mut dyn FnMut(&str, &[usize]));
    /// Replaces each parameter's values from `tensors` (same length, checked by the caller).
    fn load_values(&mut self, tensors: &HashMap<String, (Vec<usize>, Vec<f32>)>);
}

impl<M: Module> ModuleRef for M {
    fn visit_ref(&self, f: &mut ParamVisitor<'_>) {
        self.visit(&mut |p| f(&p.name, &p.shape, &p.value));
    }
}

impl<M: Module> ModuleMut for M {
    fn visit_shapes(&self, f: &mut dyn FnMut(&str, &[usize])) {
        self.visit(&mut |p| f(&p.name, &p.shape));
    }
    fn load_values(&mut self, tensors: &HashMap<String, (Vec<usize>, Vec<f32>)>) {
        self.visit_mut(&mut |p| {
            if let Some((_, v)) = tensors.get(&p.name) {
                p.value.copy_from_slice(v);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_checkpoint_is_the_same_file() {
        let dir = std::env::temp_dir().join(format!("locotouch-ck-bytes-{}", std::process::id()));
        use rand::SeedableRng;
        let net = crate::mlp::Mlp::new(
            "net",
            &[3, 5, 2],
            crate::layers::Activation::Elu,
            crate::layers::Activation::Identity,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(7),
        );
        let metadata: BTreeMap<String, String> = (0..24)
            .map(|i| (format!("key{i:02}"), format!("value {i}")))
            .collect();
        let mut files = Vec::new();
        // Each save builds a fresh HashMap, whose iteration order is seeded anew.
        for k in 0..4 {
            let path = dir.join(format!("net{k}.safetensors"));
            save(&path, &net, &[], &metadata).unwrap();
            files.push(std::fs::read(&path).unwrap());
            let back = read(&path).unwrap();
            let mut want = metadata.clone();
            want.insert("format".into(), FORMAT.into());
            assert_eq!(back.metadata, want);
        }
        for f in &files[1..] {
            assert_eq!(f, &files[0], "two saves of one checkpoint differ");
        }
        let header_len = u64::from_le_bytes(files[0][..8].try_into().unwrap()) as usize;
        assert_eq!(header_len % 8, 0, "the header keeps its 8-byte alignment");
        let header = std::str::from_utf8(&files[0][8..8 + header_len]).unwrap();
        let keys: Vec<usize> = (0..24)
            .map(|i| header.find(&format!("\"key{i:02}\"")).unwrap())
            .collect();
        assert!(keys.windows(2).all(|w| w[0] < w[1]), "{header}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
