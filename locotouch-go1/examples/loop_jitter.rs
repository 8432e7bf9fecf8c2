//! Runs the 500 Hz low-level loop against the loopback echo robot, with a 50 Hz thread
//! publishing policy actions, and prints the loop's timing figures.
//!
//! ```text
//! cargo run --release -p locotouch-go1 --example loop_jitter -- --seconds 5
//! ```

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use clap::Parser;
use locotouch_go1::{
    Button, CrcMode, EchoRobot, LoopInputs, SafetyConfig, Supervisor, UdpConfig, UdpLink,
    spawn_low_level,
};

/// Loop timing on this machine.
#[derive(Parser, Debug)]
struct Args {
    /// How long to run, s.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let robot = EchoRobot::start(CrcMode::Plain)?;
    let link = UdpLink::open(UdpConfig {
        robot: robot.addr(),
        local: SocketAddr::from(([127, 0, 0, 1], 0)),
        recv_timeout: Duration::from_micros(300),
        crc: CrcMode::Plain,
    })?;
    let inputs = LoopInputs::default();
    let handle = spawn_low_level(
        link,
        Supervisor::new(SafetyConfig::default()),
        inputs.clone(),
        Duration::from_millis(2),
    );
    inputs.buttons.publish(Button::Up);
    std::thread::sleep(Duration::from_millis(2100));
    inputs.buttons.publish(Button::Right);
    // The 50 Hz policy side: publish an action every 20 ms and measure its own jitter.
    let start = Instant::now();
    let mut next = start;
    let (mut worst, mut sum, mut n) = (0.0f64, 0.0f64, 0u64);
    let mut last = start;
    while start.elapsed().as_secs_f64() < args.seconds {
        next += Duration::from_millis(20);
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        }
        let t = Instant::now();
        if n > 0 {
            let dev = ((t - last).as_secs_f64() - 0.02).abs();
            worst = worst.max(dev);
            sum += dev;
        }
        last = t;
        n += 1;
        inputs.actions.publish([0.0; 12]);
    }
    let r = handle.stop();
    println!("low_level_ticks {}", r.ticks);
    println!("low_level_mean_jitter_us {:.1}", r.mean_jitter_s * 1e6);
    println!("low_level_max_jitter_us {:.1}", r.max_jitter_s * 1e6);
    println!("low_level_overruns {}", r.overruns);
    println!(
        "policy_mean_jitter_us {:.1}",
        sum / (n.max(2) - 1) as f64 * 1e6
    );
    println!("policy_max_jitter_us {:.1}", worst * 1e6);
    println!(
        "states_received {} timeouts {} faults {}",
        r.link.received,
        r.link.timeouts,
        r.faults.len()
    );
    Ok(())
}
