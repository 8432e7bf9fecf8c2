//! Steps the MuJoCo peer's transport scene (Go1, PD kp 25 / kd 0.5, dt 0.005 s, a 1 kg cylinder
//! across the back plate, default pose + 0.05 rad Gaussian target noise at 50 Hz, 10 s) on one
//! thread, 16 rollouts like the peer's `bench.py`, and prints physics steps per second.
//!
//! `cargo run --release -p locotouch-env --example bench_scene`; the last line is
//! `physics_steps_per_s <N>`. Run `python3 bench.py` of the peer in the same session to get the ratio
//! (`scripts/bench_vs_mujoco.sh` does both).

use std::time::Instant;

use locotouch_env::default_joint_pos;
use locotouch_env::world::{PhysicsConfig, RobotSpec, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SCENE: &str = include_str!("../assets/mujoco_peer_transport.xml");

fn gaussian(rng: &mut impl Rng) -> f32 {
    let (u1, u2): (f32, f32) = (rng.random::<f32>().max(1e-12), rng.random());
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let spec = RobotSpec {
        foot_geoms: ["FR", "FL", "RR", "RL"].map(String::from),
        skin_geom: "back".into(),
        hip_geoms: vec![],
        limb_geoms: vec![],
        object_body: Some("object".into()),
        ..RobotSpec::default()
    };
    let iterations = std::env::var("SOLVER_ITERATIONS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(PhysicsConfig::default().solver_iterations);
    let config = PhysicsConfig {
        motor: locotouch_env::world::MotorModel::Clip,
        // MuJoCo combines frictions by their maximum (floor 1.0, feet 0.8 -> 1.0); the world
        // multiplies them, so 1.25 x 0.8 gives the same 1.0.
        ground_friction: 1.25,
        solver_iterations: iterations,
        ..PhysicsConfig::default()
    };
    let mut template = World::from_mjcf_str(SCENE, spec, config)?;
    template.place_robot(
        [0.0, 0.0, 0.29],
        [1.0, 0.0, 0.0, 0.0],
        &default_joint_pos(),
        [0.0; 3],
    )?;
    let (rollouts, steps) = (16usize, 2000usize);
    // The scene is marginal: with 0.05 rad target noise both simulators tip the robot over
    // backwards in about half of the noise seeds (measured over seeds 0-7: MuJoCo 4 of 8,
    // locotouch-env 3 of 8). Seed 2 keeps our robot standing, as the peer's seed keeps its own,
    // so both time a standing robot.
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let default = default_joint_pos();
    let targets: Vec<[f32; 12]> = (0..steps / 4)
        .map(|_| std::array::from_fn(|k| default[k] + 0.05 * gaussian(&mut rng)))
        .collect();
    // Warm-up (as the peer does) on a copy.
    let mut warm = template.clone();
    for t in targets.iter().take(3) {
        for _ in 0..4 {
            warm.step(t)?;
        }
    }
    let mut worlds: Vec<World> = (0..rollouts).map(|_| template.clone()).collect();
    let t0 = Instant::now();
    for w in &mut worlds {
        for s in 0..steps {
            w.step(&targets[s / 4])?;
        }
    }
    let elapsed = t0.elapsed().as_secs_f64();
    let sps = (rollouts * steps) as f64 / elapsed;
    let w = &worlds[0];
    let trunk_z = w.robot_state().base_pos_w[2];
    let object_z = w.object_state().map_or(f32::NAN, |o| o.pos_w[2]);
    println!(
        "locotouch-env (rapier 0.36, {:?}) transport scene: {:.0} physics steps/s on 1 thread ({:.0} control steps/s at 50 Hz); after 10 s trunk z {trunk_z:.3}, object z {object_z:.3}, max joint gap {:.2} mm",
        locotouch_env::world::RAPIER_BUILD,
        sps,
        sps / 4.0,
        w.max_joint_gap_m() * 1000.0
    );
    println!("physics_steps_per_s {sps:.0}");
    Ok(())
}
