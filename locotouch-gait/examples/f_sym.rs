//! Reads CSV from standard input (a header line, then rows `t_curr,t_prev,t_prev_other` in
//! seconds) and prints one f_sym value per row, nothing else. Default parameters
//! (alpha_1 4 1/s, alpha_tol 0.2, f_ub 1, f_lb -5).
//!
//! ```text
//! printf 't_curr,t_prev,t_prev_other\n0.1,0.25,0.2\n' | cargo run --release -p locotouch-gait --example f_sym
//! ```

use std::io::{BufRead, Write};
use std::process::ExitCode;

use locotouch_gait::FsymParams;

fn main() -> ExitCode {
    let params = FsymParams::default();
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    for (n, line) in stdin.lock().lines().enumerate() {
        let line = match line {
            Ok(l) => l,
            Err(e) => {
                eprintln!("f_sym: reading line {}: {e}", n + 1);
                return ExitCode::from(2);
            }
        };
        if n == 0 || line.trim().is_empty() {
            continue; // the header, or a blank line
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let parsed: Result<Vec<f64>, _> = fields.iter().map(|f| f.parse::<f64>()).collect();
        let value = match parsed {
            Ok(v) if v.len() == 3 => params
                .f_sym_checked(v[0], v[1], v[2])
                .map_err(|e| e.to_string()),
            Ok(v) => Err(format!("expected 3 fields, got {}", v.len())),
            Err(e) => Err(e.to_string()),
        };
        match value {
            Ok(f) => {
                if writeln!(out, "{f}").is_err() {
                    return ExitCode::from(2);
                }
            }
            Err(e) => {
                let _ = out.flush();
                eprintln!("f_sym: line {}: {e}", n + 1);
                return ExitCode::from(2);
            }
        }
    }
    if out.flush().is_err() {
        return ExitCode::from(2);
    }
    ExitCode::SUCCESS
}
