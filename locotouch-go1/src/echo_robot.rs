//! A stand-in for the robot on loopback: answers every LowCmd with a LowState whose joints
//! sit at the commanded targets. For testing the deployment stack's timing and fault handling
//! without hardware or physics (the physically simulated Go1 is `SimGo1`, feature `sim`).

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::protocol::{CrcMode, LOW_CMD_LEN, LowCmd, LowState, MotorState};

/// A running echo robot.
#[derive(Debug)]
pub struct EchoRobot {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    mute: Arc<AtomicBool>,
    commands: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl EchoRobot {
    /// Binds 127.0.0.1 on a free port and starts answering.
    pub fn start(crc: CrcMode) -> std::io::Result<Self> {
        let socket = UdpSocket::bind("127.0.0.1:0")?;
        socket.set_read_timeout(Some(Duration::from_millis(20)))?;
        let addr = socket.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let mute = Arc::new(AtomicBool::new(false));
        let commands = Arc::new(AtomicU64::new(0));
        let (s, m, c) = (Arc::clone(&stop), Arc::clone(&mute), Arc::clone(&commands));
        let thread = std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            let started = std::time::Instant::now();
            while !s.load(Ordering::Relaxed) {
                let Ok((n, from)) = socket.recv_from(&mut buf) else {
                    continue;
                };
                if n != LOW_CMD_LEN {
                    continue;
                }
                let Ok(cmd) = LowCmd::decode(&buf[..n], crc) else {
                    continue;
                };
                c.fetch_add(1, Ordering::Relaxed);
                if m.load(Ordering::Relaxed) {
                    continue;
                }
                // The controller's tick is a millisecond clock.
                let mut state = LowState {
                    tick: started.elapsed().as_millis() as u32,
                    ..LowState::default()
                };
                state.imu.quaternion = [1.0, 0.0, 0.0, 0.0];
                for (ms, mc) in state.motors.iter_mut().zip(&cmd.motors) {
                    *ms = MotorState {
                        mode: mc.mode,
                        q: if mc.q.abs() < 100.0 { mc.q } else { 0.0 },
                        ..MotorState::default()
                    };
                }
                let _ = socket.send_to(&state.encode(), from);
            }
        });
        Ok(Self {
            addr,
            stop,
            mute,
            commands,
            thread: Some(thread),
        })
    }

    /// Where to send commands.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops answering (commands are still counted): a robot whose state stream dies.
    pub fn set_mute(&self, mute: bool) {
        self.mute.store(mute, Ordering::Relaxed);
    }

    /// Commands received so far.
    pub fn commands(&self) -> u64 {
        self.commands.load(Ordering::Relaxed)
    }
}

impl Drop for EchoRobot {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
