//! A UDP proxy that injects network faults between the deployment and a robot (real or
//! simulated): dropped, delayed, duplicated, corrupted and reordered datagrams, or a blackout,
//! switched at run time. Faults are seeded: the same seed and plan give the same choices.

use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::RuntimeError;

/// What the proxy does to the robot's states (robot -> deployment). Probabilities are per
/// datagram; all zero (the default) passes everything through unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultPlan {
    /// Probability of dropping a state.
    pub drop: f64,
    /// Probability of sending a state twice.
    pub duplicate: f64,
    /// Probability of flipping one bit of a state, outside its last 8 bytes (a LowState's CRC
    /// and the reserved bytes before it, which the CRC does not cover).
    pub corrupt: f64,
    /// Probability of holding a state back and sending it after the next one.
    pub reorder: f64,
    /// Delay added to every state, s.
    pub delay_s: f64,
    /// Drop everything (a cable pulled out).
    pub blackout: bool,
}

/// Counts of what the proxy did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ProxyStats {
    /// States received from the robot.
    pub states_in: u64,
    /// States passed on (duplicates included).
    pub states_out: u64,
    /// Dropped (including the blackout).
    pub dropped: u64,
    /// Duplicated.
    pub duplicated: u64,
    /// Corrupted.
    pub corrupted: u64,
    /// Reordered.
    pub reordered: u64,
    /// Commands passed to the robot.
    pub commands: u64,
}

struct Shared {
    stop: AtomicBool,
    plan: Mutex<FaultPlan>,
    stats: Mutex<ProxyStats>,
    commands: AtomicU64,
    client: Mutex<Option<SocketAddr>>,
}

/// A running fault proxy: point the link at [`FaultProxy::addr`].
pub struct FaultProxy {
    addr: SocketAddr,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for FaultProxy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FaultProxy")
            .field("addr", &self.addr)
            .finish()
    }
}

impl FaultProxy {
    /// Starts a proxy on 127.0.0.1 in front of `robot`, faults drawn from `seed`.
    pub fn start(robot: SocketAddr, seed: u64) -> Result<Self, RuntimeError> {
        let io = |c: &str| {
            let c = c.to_string();
            move |e| RuntimeError::io(c, e)
        };
        let front = UdpSocket::bind("127.0.0.1:0").map_err(io("binding the proxy"))?;
        let back = UdpSocket::bind("127.0.0.1:0").map_err(io("binding the proxy"))?;
        for s in [&front, &back] {
            s.set_read_timeout(Some(Duration::from_millis(2)))
                .map_err(io("setting up the proxy's sockets"))?;
        }
        let addr = front
            .local_addr()
            .map_err(io("reading the proxy address"))?;
        let (front2, back2) = (
            front
                .try_clone()
                .map_err(io("sharing the proxy's sockets"))?,
            back.try_clone()
                .map_err(io("sharing the proxy's sockets"))?,
        );
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            plan: Mutex::new(FaultPlan::default()),
            stats: Mutex::new(ProxyStats::default()),
            commands: AtomicU64::new(0),
            client: Mutex::new(None),
        });
        // Commands: deployment -> robot, unchanged.
        let sh = Arc::clone(&shared);
        let commands = std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            while !sh.stop.load(Ordering::Relaxed) {
                if let Ok((n, from)) = front2.recv_from(&mut buf) {
                    *sh.client.lock().unwrap_or_else(|p| p.into_inner()) = Some(from);
                    if back2.send_to(&buf[..n], robot).is_ok() {
                        sh.commands.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        });
        // States: robot -> deployment, with the faults.
        let sh = Arc::clone(&shared);
        let states = std::thread::spawn(move || {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut buf = [0u8; 2048];
            // States waiting for their release time, and one held back for reordering.
            let mut queue: VecDeque<(Instant, Vec<u8>)> = VecDeque::new();
            let mut held: Option<Vec<u8>> = None;
            while !sh.stop.load(Ordering::Relaxed) {
                // Wait for a state, but not past the next release.
                let wait = queue.front().map_or(Duration::from_millis(2), |(due, _)| {
                    due.saturating_duration_since(Instant::now())
                        .clamp(Duration::from_micros(50), Duration::from_millis(2))
                });
                let _ = back.set_read_timeout(Some(wait));
                if let Ok((n, _)) = back.recv_from(&mut buf) {
                    let plan = *sh.plan.lock().unwrap_or_else(|p| p.into_inner());
                    let mut st = sh.stats.lock().unwrap_or_else(|p| p.into_inner());
                    st.states_in += 1;
                    if plan.blackout || rng.random_bool(plan.drop.clamp(0.0, 1.0)) {
                        st.dropped += 1;
                    } else {
                        let mut bytes = buf[..n].to_vec();
                        if rng.random_bool(plan.corrupt.clamp(0.0, 1.0)) && bytes.len() > 8 {
                            let k = rng.random_range(0..bytes.len() - 8);
                            bytes[k] ^= 1 << rng.random_range(0..8);
                            st.corrupted += 1;
                        }
                        let due = Instant::now() + Duration::from_secs_f64(plan.delay_s.max(0.0));
                        let copies = if rng.random_bool(plan.duplicate.clamp(0.0, 1.0)) {
                            st.duplicated += 1;
                            2
                        } else {
                            1
                        };
                        if held.is_none() && rng.random_bool(plan.reorder.clamp(0.0, 1.0)) {
                            st.reordered += 1;
                            held = Some(bytes);
                        } else {
                            for _ in 0..copies {
                                queue.push_back((due, bytes.clone()));
                            }
                            if let Some(h) = held.take() {
                                queue.push_back((due, h));
                            }
                        }
                    }
                }
                let client = *sh.client.lock().unwrap_or_else(|p| p.into_inner());
                let now = Instant::now();
                while queue.front().is_some_and(|(due, _)| *due <= now) {
                    let Some((_, bytes)) = queue.pop_front() else {
                        break;
                    };
                    if let Some(c) = client
                        && front.send_to(&bytes, c).is_ok()
                    {
                        sh.stats
                            .lock()
                            .unwrap_or_else(|p| p.into_inner())
                            .states_out += 1;
                    }
                }
            }
        });
        Ok(Self {
            addr,
            shared,
            threads: vec![commands, states],
        })
    }

    /// Where the deployment should send its commands.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Switches the faults from now on.
    pub fn set_plan(&self, plan: FaultPlan) {
        *self.shared.plan.lock().unwrap_or_else(|p| p.into_inner()) = plan;
    }

    /// What the proxy has done so far.
    pub fn stats(&self) -> ProxyStats {
        let mut s = *self.shared.stats.lock().unwrap_or_else(|p| p.into_inner());
        s.commands = self.shared.commands.load(Ordering::Relaxed);
        s
    }
}

impl Drop for FaultProxy {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
