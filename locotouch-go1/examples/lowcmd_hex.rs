//! Prints the 614-byte LowCmd for a position command (mode 0x0A, dq 0, tau 0 for the 12
//! motors; motors 12..19 as the SDK's initial command) as 1228 lowercase hex characters on one
//! line, and nothing else.
//!
//! ```text
//! cargo run -p locotouch-go1 --example lowcmd_hex -- --q 0,0.9,-1.8,0,0.9,-1.8,0,0.9,-1.8,0,0.9,-1.8 --kp 25 --kd 0.5
//! ```

use std::process::ExitCode;

use clap::Parser;
use locotouch_go1::{CrcMode, LowCmd};

/// LowCmd as hex.
#[derive(Parser, Debug)]
struct Args {
    /// 12 joint targets, rad, comma-separated (FR, FL, RR, RL x hip, thigh, calf).
    #[arg(long, allow_hyphen_values = true)]
    q: String,
    /// Position gain, N m / rad.
    #[arg(long, default_value_t = 25.0)]
    kp: f32,
    /// Velocity gain, N m s / rad.
    #[arg(long, default_value_t = 0.5)]
    kd: f32,
    /// Write the "encrypted" CRC (free-dog-sdk style) instead of the SDK's plain one.
    #[arg(long)]
    encrypted_crc: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let parsed: Result<Vec<f32>, _> = args.q.split(',').map(|s| s.trim().parse::<f32>()).collect();
    let q: [f32; 12] = match parsed {
        Ok(v) if v.len() == 12 => v.try_into().unwrap_or([0.0; 12]),
        Ok(v) => {
            eprintln!("lowcmd_hex: --q needs 12 values, got {}", v.len());
            return ExitCode::from(2);
        }
        Err(e) => {
            eprintln!("lowcmd_hex: --q: {e}");
            return ExitCode::from(2);
        }
    };
    let mode = if args.encrypted_crc {
        CrcMode::Encrypted
    } else {
        CrcMode::Plain
    };
    match LowCmd::position(&q, args.kp, args.kd).encode(mode) {
        Ok(bytes) => {
            let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
            println!("{hex}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("lowcmd_hex: {e}");
            ExitCode::from(2)
        }
    }
}
