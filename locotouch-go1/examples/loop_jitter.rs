//! How well the deployment's loops hold 500 Hz and 50 Hz on this machine: the full stack
//! (low-level loop, policy with the tactile student, tactile and command threads) against the
//! simulated Go1, side by side with a bare reference thread that only sleeps 2 ms at a time,
//! so that the machine's own stalls are not mistaken for the runtime's.
//!
//! ```text
//! cargo run --release -p locotouch-go1 --features sim --example loop_jitter -- --seconds 10
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::Parser;
use locotouch_go1::{
    Button, DeployConfig, DeployParts, Deployment, Mode, SafetyConfig, ScriptedOperator, SimGo1,
    SimGo1Config, StudentController, UdpConfig, UdpLink,
};
use locotouch_policy::{Student, StudentConfig};

/// Loop timing on this machine.
#[derive(Parser, Debug)]
struct Args {
    /// How long to run the policy, s.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
}

/// A thread that sleeps to a 2 ms grid and records how late it wakes: the machine's floor.
fn reference(stop: Arc<AtomicBool>) -> std::thread::JoinHandle<(u64, Vec<f64>)> {
    std::thread::spawn(move || {
        let period = Duration::from_millis(2);
        let start = Instant::now();
        let (mut next, mut last) = (start + period, start);
        let mut n = 0u64;
        let mut devs = Vec::with_capacity(1 << 16);
        while !stop.load(Ordering::Relaxed) {
            let now = Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            }
            let t = Instant::now();
            let dev = ((t - last).as_secs_f64() - 0.002).abs();
            if n > 0 {
                devs.push(dev);
            }
            last = t;
            n += 1;
            next += period;
            if next < t {
                next = t + period;
            }
        }
        (n, devs)
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let sim = SimGo1::start(SimGo1Config::default())?;
    let link = UdpLink::open(UdpConfig {
        robot: sim.addr(),
        local: ([127, 0, 0, 1], 0).into(),
        recv_timeout: Duration::from_micros(500),
        ..UdpConfig::default()
    })?;
    let stand_s = 1.0;
    let config = DeployConfig {
        safety: SafetyConfig {
            interpolation_s: stand_s,
            // A stall of this machine stops the simulated robot too; do not call it a fault.
            state_timeout_s: 0.3,
            tactile_timeout_s: 0.3,
            action_timeout_s: 0.3,
            ..SafetyConfig::default()
        },
        ..DeployConfig::default()
    };
    let operator = ScriptedOperator::presses(
        &[(0.1, Button::Up), (stand_s + 0.3, Button::Right)],
        [0.0; 4],
    );
    let student = StudentController::new(Student::new(StudentConfig::default())?)?;
    let d = Deployment::start_on(
        link,
        config,
        DeployParts::new(student, Some(sim.tactile_source()), operator),
    )?;
    while d.mode() != Some(Mode::ZeroCommandPolicy) {
        std::thread::sleep(Duration::from_millis(10));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let reference = reference(Arc::clone(&stop));
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(args.seconds));
    let before = d.mode();
    stop.store(true, Ordering::Relaxed);
    let (n_ref, mut devs) = reference.join().unwrap_or_default();
    devs.sort_by(f64::total_cmp);
    let q = |p: f64| {
        devs.get(((p * devs.len() as f64) as usize).min(devs.len().saturating_sub(1)))
            .copied()
            .unwrap_or(0.0)
    };
    let ref_mean = devs.iter().sum::<f64>() / devs.len().max(1) as f64;
    let elapsed = t0.elapsed().as_secs_f64();
    let r = d.stop();
    sim.stop()?;
    let (l, p) = (&r.low_level, &r.policy);
    println!("mode at the end: {before:?}, faults {:?}", l.faults);
    println!(
        "low-level (500 Hz): |dT - 2 ms| mean {:.0} us, median {:.0} us, p99 {:.0} us, max {:.1} ms, {} overruns",
        l.mean_jitter_s * 1e6,
        l.p50_jitter_s * 1e6,
        l.p99_jitter_s * 1e6,
        l.max_jitter_s * 1e3,
        l.overruns
    );
    println!(
        "policy (50 Hz):     |dT - 20 ms| mean {:.0} us, median {:.0} us, p99 {:.0} us, max {:.1} ms, {} deadline misses in {} steps, compute mean {:.2} ms max {:.2} ms",
        p.mean_jitter_s * 1e6,
        p.p50_jitter_s * 1e6,
        p.p99_jitter_s * 1e6,
        p.max_jitter_s * 1e3,
        p.deadline_misses,
        p.steps,
        p.mean_compute_s * 1e3,
        p.max_compute_s * 1e3
    );
    println!(
        "reference sleeper:  |dT - 2 ms| mean {:.0} us, median {:.0} us, p99 {:.0} us, max {:.1} ms, {:.1} Hz over {elapsed:.1} s",
        ref_mean * 1e6,
        q(0.5) * 1e6,
        q(0.99) * 1e6,
        q(1.0) * 1e3,
        n_ref as f64 / elapsed
    );
    println!(
        "states received {} of {} commands, timeouts {}",
        l.link.received, l.link.sent, l.link.timeouts
    );
    Ok(())
}
