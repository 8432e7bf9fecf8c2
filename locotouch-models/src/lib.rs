//! # locotouch-models
//!
//! The trained LocoTouch policies, as data: the transport teacher (PPO, object state in its
//! input) and the tactile student (BC + DAgger, proprioception and the 17 x 13 taxel map), the
//! two rows of the paper's table this project reproduces. Each is a directory of files in the
//! format the rest of the collection reads (`config.json`, a safetensors checkpoint, the
//! evaluation that measured it), embedded in the crate so that a crates.io user has them
//! without a download.
//!
//! The crate depends on nothing but `thiserror`: [`ShippedModel::unpack`] writes a model's files into a
//! directory, and the loaders of `locotouch-env` (feature `policy`) read them from there
//! (`TrainRecipe::load` and `load_actor_critic` for the teacher, `DistillRecipe::load` and
//! `load_student` for the student), as they read a model a user trained.
//!
//! ## Quick start
//!
//! ```
//! let dir = std::env::temp_dir().join("locotouch-models-doctest");
//! let teacher = locotouch_models::TEACHER.unpack(&dir.join("teacher"))?;
//! assert!(teacher.join("config.json").is_file());
//! assert!(teacher.join(locotouch_models::TEACHER.checkpoint_file()).is_file());
//! // Then, with locotouch-env (feature `policy`):
//! //   let recipe = locotouch_env::training::TrainRecipe::load(&teacher)?;
//! //   let net = locotouch_env::training::load_actor_critic(
//! //       &recipe, &teacher.join("ppo_last.safetensors"))?;
//! println!("{}", locotouch_models::TEACHER.summary());
//! # Ok::<(), locotouch_models::ModelsError>(())
//! ```
//!
//! ## What is in it
//! | model | repository directory | checkpoint | measured (8,000 trajectories a task) |
//! | --- | --- | --- | --- |
//! | [`TEACHER`] | `models/table_teacher` | `ppo_last.safetensors`: actor, critic and action std of the last PPO iteration, without the optimizer's state (1.07 MB) | B-5s 100.00, B-10s 100.00, T-5s 100.00, T-10s 100.00 % |
//! | [`STUDENT`] | `models/table_student` | `student.safetensors`: the Conv-GRU student (5.69 MB) | B-5s 100.00, B-10s 99.99, T-5s 100.00, T-10s 99.97 % |
//!
//! Both come from one run of the repository's `scripts/train_table.sh` from nothing (its
//! defaults, on a 2-core CPU: locomotion 20 min, the teacher 20 min from it, the student 23 min
//! from the teacher). Until 2026-12-25 the crate shipped the paper recipe's `models/teacher_warm`
//! and `models/student` (99.01 and 96.65 % T-10s), which stay in the repository. The optimizer's
//! state is left out of the teacher (a resumed training run needs the full checkpoint of the
//! repository's `models/table_teacher`); the policy's tensors are the same bytes. The evaluations were measured with the repository's rapier fork; the docs of
//! `locotouch-env` give the figures on the released rapier beside them.

#![cfg_attr(docsrs, feature(doc_cfg))]

use std::path::{Path, PathBuf};

/// Why a model could not be unpacked.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelsError {
    /// Creating the directory or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The path that failed.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// What a model is trained to be, which decides the loader that reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// A PPO actor-critic whose `config.json` is a `locotouch_env::training::TrainRecipe`.
    Teacher,
    /// A tactile student whose `config.json` is a `locotouch_env::distill::DistillRecipe`.
    Student,
}

/// One file of a model directory.
#[derive(Debug, Clone, Copy)]
pub struct ModelFile {
    /// The file's name in the directory.
    pub name: &'static str,
    /// Its bytes.
    pub bytes: &'static [u8],
}

/// A trained policy shipped in this crate: the files of its model directory.
#[derive(Debug)]
pub struct ShippedModel {
    name: &'static str,
    kind: ModelKind,
    checkpoint: &'static str,
    evaluation: &'static str,
    files: &'static [ModelFile],
}

/// The transport teacher (the repository's `models/table_teacher`): PPO with the object's
/// state in the actor's input, [256, 128, 64] networks.
pub static TEACHER: ShippedModel = ShippedModel {
    name: "teacher",
    kind: ModelKind::Teacher,
    checkpoint: "ppo_last.safetensors",
    evaluation: "eval_teacher_8000.json",
    files: &[
        ModelFile {
            name: "config.json",
            bytes: include_bytes!("../models/teacher/config.json"),
        },
        ModelFile {
            name: "ppo_last.safetensors",
            bytes: include_bytes!("../models/teacher/ppo_last.safetensors"),
        },
        ModelFile {
            name: "eval_teacher_8000.json",
            bytes: include_bytes!("../models/teacher/eval_teacher_8000.json"),
        },
    ],
};

/// The tactile student (the repository's `models/table_student`): a Conv-GRU on proprioception and
/// the taxel map, distilled from [`TEACHER`] by BC + DAgger.
pub static STUDENT: ShippedModel = ShippedModel {
    name: "student",
    kind: ModelKind::Student,
    checkpoint: "student.safetensors",
    evaluation: "eval_student_8000.json",
    files: &[
        ModelFile {
            name: "config.json",
            bytes: include_bytes!("../models/student/config.json"),
        },
        ModelFile {
            name: "student.safetensors",
            bytes: include_bytes!("../models/student/student.safetensors"),
        },
        ModelFile {
            name: "eval_student_8000.json",
            bytes: include_bytes!("../models/student/eval_student_8000.json"),
        },
    ],
};

/// Every shipped model.
pub fn all() -> [&'static ShippedModel; 2] {
    [&TEACHER, &STUDENT]
}

/// The shipped model of this name (`teacher` or `student`).
pub fn by_name(name: &str) -> Option<&'static ShippedModel> {
    all().into_iter().find(|m| m.name == name)
}

impl ShippedModel {
    /// The model's name (`teacher`, `student`).
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// What it is, which decides its loader.
    pub fn kind(&self) -> ModelKind {
        self.kind
    }

    /// The checkpoint's file name in the directory.
    pub fn checkpoint_file(&self) -> &'static str {
        self.checkpoint
    }

    /// The files of the model directory.
    pub fn files(&self) -> &'static [ModelFile] {
        self.files
    }

    /// One file's bytes by name.
    pub fn file(&self, name: &str) -> Option<&'static [u8]> {
        self.files.iter().find(|f| f.name == name).map(|f| f.bytes)
    }

    /// The model's `config.json` (its recipe) as text.
    pub fn config_json(&self) -> &'static str {
        self.text("config.json")
    }

    /// The evaluation that measured the model (the paper's protocol, 8,000 trajectories per
    /// task, `evaluate`'s JSON) as text.
    pub fn evaluation_json(&self) -> &'static str {
        self.text(self.evaluation)
    }

    fn text(&self, name: &str) -> &'static str {
        self.file(name)
            .and_then(|b| std::str::from_utf8(b).ok())
            .unwrap_or_default()
    }

    /// The measured success rates B-5s, B-10s, T-5s, T-10s in percent, read from
    /// [`Self::evaluation_json`] (`None` if it does not hold them).
    pub fn success_pct(&self) -> Option<[f64; 4]> {
        let text = self.evaluation_json();
        let pair = |task: &str| -> Option<[f64; 2]> {
            let at = text.find(&format!("\"{task}\""))?;
            let rest = &text[at..];
            let start = rest.find("\"success_pct\"")?;
            let rest = &rest[start..];
            let open = rest.find('[')?;
            let close = rest.find(']')?;
            let mut values = rest[open + 1..close]
                .split(',')
                .map(|v| v.trim().parse::<f64>());
            Some([values.next()?.ok()?, values.next()?.ok()?])
        };
        let [b5, b10] = pair("balance")?;
        let [t5, t10] = pair("transport")?;
        Some([b5, b10, t5, t10])
    }

    /// One line: the name, the checkpoint's size and the measured success.
    pub fn summary(&self) -> String {
        let size = self.file(self.checkpoint).map_or(0, <[u8]>::len);
        let success = self.success_pct().map_or_else(
            || "not measured".to_string(),
            |[b5, b10, t5, t10]| {
                format!("B-5s {b5:.2} %, B-10s {b10:.2} %, T-5s {t5:.2} %, T-10s {t10:.2} %")
            },
        );
        format!(
            "{} ({:?}): {} ({:.2} MB); {success}",
            self.name,
            self.kind,
            self.checkpoint,
            size as f64 / 1e6
        )
    }

    /// Writes the model's files into `dir` (created if missing) and returns `dir`. A file
    /// already there with the same bytes is left as it is; one with other bytes is replaced.
    pub fn unpack(&self, dir: &Path) -> Result<PathBuf, ModelsError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| ModelsError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        for f in self.files {
            let path = dir.join(f.name);
            if std::fs::read(&path).is_ok_and(|old| old == f.bytes) {
                continue;
            }
            std::fs::write(&path, f.bytes).map_err(io(&path))?;
        }
        Ok(dir.to_path_buf())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_model_holds_its_recipe_checkpoint_and_evaluation() {
        for m in all() {
            assert!(
                m.config_json().trim_start().starts_with('{'),
                "{}",
                m.name()
            );
            let ck = m.file(m.checkpoint_file()).expect("checkpoint");
            // A safetensors file: an 8-byte little-endian header length, then JSON.
            let n = u64::from_le_bytes(ck[..8].try_into().expect("8 bytes")) as usize;
            assert!(n + 8 < ck.len(), "{}: header of {n} bytes", m.name());
            assert_eq!(ck[8], b'{', "{}", m.name());
            assert!(m.success_pct().is_some(), "{}", m.name());
        }
    }

    #[test]
    fn the_measured_success_is_read_from_the_evaluation() {
        let [b5, b10, t5, t10] = TEACHER.success_pct().expect("teacher evaluation");
        assert_eq!((b5, b10, t5, t10), (100.0, 100.0, 100.0, 100.0));
        let s = STUDENT.success_pct().expect("student evaluation");
        assert_eq!(s[3], 99.975);
    }

    #[test]
    fn unpacking_writes_every_file_and_is_idempotent() {
        let dir =
            std::env::temp_dir().join(format!("locotouch-models-test-{}", std::process::id()));
        let out = STUDENT.unpack(&dir).expect("unpack");
        for f in STUDENT.files() {
            assert_eq!(std::fs::read(out.join(f.name)).expect("read"), f.bytes);
        }
        std::fs::write(out.join("config.json"), b"changed").expect("write");
        STUDENT.unpack(&dir).expect("unpack again");
        assert_eq!(
            std::fs::read(out.join("config.json")).expect("read"),
            STUDENT.file("config.json").expect("config")
        );
        std::fs::remove_dir_all(&dir).expect("clean up");
    }

    #[test]
    fn an_unwritable_directory_is_an_error_naming_it() {
        let file =
            std::env::temp_dir().join(format!("locotouch-models-file-{}", std::process::id()));
        std::fs::write(&file, b"x").expect("write");
        let err = TEACHER
            .unpack(&file.join("teacher"))
            .expect_err("a file is not a directory");
        assert!(err.to_string().contains("locotouch-models-file"), "{err}");
        std::fs::remove_file(&file).expect("clean up");
    }

    #[test]
    fn models_are_found_by_name() {
        assert_eq!(
            by_name("student").map(ShippedModel::kind),
            Some(ModelKind::Student)
        );
        assert!(by_name("locomotion").is_none());
    }
}

/// The README's examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
