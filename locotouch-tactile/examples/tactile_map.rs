//! Prints the noise-free binary map of a cylinder lying across the back: exactly `rows` lines
//! of `cols` characters `0`/`1`, row 1 (front) first, column 1 (robot's left) first.
//!
//! ```text
//! cargo run --release -p locotouch-tactile --example tactile_map -- \
//!     --model expanded --radius 0.05 --length 0.30 --x 0.01 --y 0 --yaw-deg 0
//! ```

use std::process::ExitCode;

use clap::Parser;
use locotouch_tactile::{
    ObjectShape, ReplayConfig, Replayer, TactileModel, TaxelModel, pose_xyz_yaw,
};

/// Noise-free tactile map of a resting cylinder (axis along base y at yaw 0).
#[derive(Parser, Debug)]
struct Args {
    /// Taxel model: intersect, filtered or expanded.
    #[arg(long, default_value = "expanded")]
    model: String,
    /// Cylinder radius, m.
    #[arg(long, default_value_t = 0.05, allow_hyphen_values = true)]
    radius: f64,
    /// Cylinder length, m.
    #[arg(long, default_value_t = 0.30, allow_hyphen_values = true)]
    length: f64,
    /// Cylinder mass, kg.
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    mass: f64,
    /// Centre x in the base frame, m (forward).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    x: f64,
    /// Centre y in the base frame, m (left).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    y: f64,
    /// Yaw about base z, degrees.
    #[arg(long = "yaw-deg", default_value_t = 0.0, allow_hyphen_values = true)]
    yaw_deg: f64,
}

fn run(args: &Args) -> Result<String, locotouch_tactile::TactileError> {
    let model: TaxelModel = args.model.parse()?;
    let mut replayer = Replayer::new(TactileModel::go1(model), ReplayConfig::default())?;
    let mut forces = replayer.model().zero_forces();
    let mut map = replayer.model().zero_map();
    let shape = ObjectShape::Cylinder {
        radius_m: args.radius,
        length_m: args.length,
    };
    // The height is found by the resting placement; the value here only needs to be finite.
    let pose = pose_xyz_yaw(
        args.x,
        args.y,
        0.093 + args.radius.abs(),
        args.yaw_deg.to_radians(),
    );
    replayer.replay_map(&shape, &pose, args.mass, &mut forces, &mut map)?;
    Ok(map.to_string())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(text) => {
            print!("{text}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("tactile_map: {e}");
            ExitCode::from(2)
        }
    }
}
