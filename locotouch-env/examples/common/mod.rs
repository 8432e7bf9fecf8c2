//! Positional arguments shared by the environment benchmarks (`env_throughput`,
//! `physics_fingerprint`).

use locotouch_env::EnvConfig;

/// Argument `i` (0-based) as a count, `default` when absent.
pub fn count(args: &[String], i: usize, default: usize) -> Result<usize, String> {
    args.get(i).map_or(Ok(default), |a| {
        a.parse()
            .map_err(|_| format!("argument {}: {a:?} is not a count", i + 1))
    })
}

/// Argument `i` as an environment configuration: `teacher` (the default: the transport
/// teacher's, tactile pipeline off), `student` (the distillation's: tactile on) or
/// `locomotion` (no object).
pub fn config(args: &[String], i: usize) -> Result<EnvConfig, String> {
    match args.get(i).map_or("teacher", String::as_str) {
        "teacher" => Ok(EnvConfig::teacher()),
        "student" => Ok(EnvConfig::student_of(&EnvConfig::teacher())),
        "locomotion" => Ok(EnvConfig::locomotion_only()),
        other => Err(format!(
            "unknown configuration {other:?} (teacher, student or locomotion)"
        )),
    }
}
