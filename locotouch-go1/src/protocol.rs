//! LowCmd and LowState as the Go1's motion controller sends and receives them
//! (unitree_legged_sdk 3.8, low level, little-endian, IEEE-754 f32).
//!
//! Motor order on the wire: FR, FL, RR, RL, each hip, thigh, calf: the same as the joint order
//! of `locotouch-env` ([`locotouch_env::joint_index`]), so [`to_wire_order`] and
//! [`from_wire_order`] are identities kept in one place (20 motor slots exist on the wire;
//! 12..19 are unused).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use locotouch_env::NUM_JOINTS;

/// Bytes of a LowCmd on the wire.
pub const LOW_CMD_LEN: usize = 614;
/// Bytes of a LowState on the wire.
pub const LOW_STATE_LEN: usize = 807;
/// Header bytes.
pub const HEAD: [u8; 2] = [0xFE, 0xEF];
/// Level flag of low-level packets.
pub const LOW_LEVEL: u8 = 0xFF;
/// Motor mode: closed-loop servo.
pub const MODE_SERVO: u8 = 0x0A;
/// Motor mode: damping (off).
pub const MODE_DAMPING: u8 = 0x00;
/// Position that disables the position loop.
pub const POS_STOP_F: f32 = 2.146e9;
/// Velocity that disables the velocity loop.
pub const VEL_STOP_F: f32 = 16000.0;
const MOTOR_SLOTS: usize = 20;
const CMD_MOTOR_OFFSET: usize = 22;
const CMD_MOTOR_LEN: usize = 27;
const CMD_CRC_OFFSET: usize = 610;
const CMD_CRC_WORDS: usize = 152;
const STATE_MOTOR_OFFSET: usize = 75;
const STATE_MOTOR_LEN: usize = 32;
const STATE_CRC_OFFSET: usize = 803;
const STATE_CRC_WORDS: usize = 200;
const CRC_XOR: u32 = 0xEDCA_B9DE;

/// Why a packet could not be encoded or decoded.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ProtocolError {
    /// A packet of the wrong length.
    #[error("packet has {got} bytes, expected {expected}")]
    Length {
        /// Required length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// Wrong header or level flag.
    #[error("bad header {got:02x?}")]
    Header {
        /// The first three bytes.
        got: [u8; 3],
    },
    /// The CRC does not match.
    #[error("CRC mismatch: packet says {stored:#010x}, computed {computed:#010x}")]
    Crc {
        /// CRC in the packet.
        stored: u32,
        /// CRC of the payload (in the configured form).
        computed: u32,
    },
    /// A command value that the wire format cannot carry (NaN, or out of the i16 range).
    #[error("motor {motor}: {field} = {value} cannot be sent ({reason})")]
    Unrepresentable {
        /// Motor index (wire order).
        motor: usize,
        /// Which field.
        field: &'static str,
        /// The value.
        value: f32,
        /// Why.
        reason: &'static str,
    },
}

/// The form of the **LowCmd's** CRC, as the SDK has the two directions.
///
/// Unitree's SDK writes the plain CRC on a LowCmd and sends the "encrypted" form only when the
/// program asks for it (`UDP::SetSend("[encryptCRC]")`); free-dog-sdk sends the encrypted form
/// by default. On receive, the SDK checks low-level states (level byte 0xFF) with the plain CRC
/// only. So a `CrcMode` applies to the command direction alone: [`LowCmd::encode`] and
/// [`LowCmd::decode`] take it, and a [`LowState`] always carries the plain CRC
/// ([`LowState::encode`], [`LowState::decode`]) whichever form the commands use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CrcMode {
    /// The official SDK's plain CRC on the LowCmd (its default).
    #[default]
    Plain,
    /// The SDK's `[encryptCRC]` form on the LowCmd (free-dog-sdk's default):
    /// `(crc ^ 0xEDCAB9DE)` rotated right by 8. States stay plain.
    Encrypted,
}

impl CrcMode {
    /// The name used on command lines and in configs (`plain`, `encrypted`).
    pub fn name(self) -> &'static str {
        match self {
            CrcMode::Plain => "plain",
            CrcMode::Encrypted => "encrypted",
        }
    }
}

impl std::str::FromStr for CrcMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "plain" => Ok(CrcMode::Plain),
            "encrypted" => Ok(CrcMode::Encrypted),
            other => Err(format!("unknown CRC form {other:?}: plain or encrypted")),
        }
    }
}

/// Whether a command's `q` switches the position loop off: the SDK's `PosStopF` (2.146e9),
/// or any magnitude of at least 1e9 rad (the SDK's Python examples send 1e9; no joint angle is
/// near either). The motor then applies no `kp` term.
pub fn position_loop_off(q: f32) -> bool {
    !q.is_finite() || q.abs() >= POS_STOP_THRESHOLD
}

/// Whether a command's `dq` switches the velocity loop off: the SDK's `VelStopF` (16000 rad/s)
/// or more (no Go1 joint turns faster than about 30 rad/s). The motor then applies no `kd`
/// term.
pub fn velocity_loop_off(dq: f32) -> bool {
    !dq.is_finite() || dq.abs() >= VEL_STOP_F
}

const POS_STOP_THRESHOLD: f32 = 1.0e9;

/// CRC-32 of the SDK: polynomial 0x04C11DB7, init 0xFFFFFFFF, over little-endian u32 words,
/// each processed MSB first, no reflection, no final XOR (the STM32 hardware CRC).
pub fn crc32_words(bytes: &[u8], words: usize) -> u32 {
    const POLY: u32 = 0x04C1_1DB7;
    let mut crc: u32 = 0xFFFF_FFFF;
    for w in bytes.chunks_exact(4).take(words) {
        let data = u32::from_le_bytes([w[0], w[1], w[2], w[3]]);
        let mut bit = 1u32 << 31;
        for _ in 0..32 {
            if crc & 0x8000_0000 != 0 {
                crc = (crc << 1) ^ POLY;
            } else {
                crc <<= 1;
            }
            if data & bit != 0 {
                crc ^= POLY;
            }
            bit >>= 1;
        }
    }
    crc
}

fn crc_for(mode: CrcMode, crc: u32) -> u32 {
    match mode {
        CrcMode::Plain => crc,
        CrcMode::Encrypted => (crc ^ CRC_XOR).rotate_right(8),
    }
}

/// One motor command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MotorCmd {
    /// Mode ([`MODE_SERVO`], [`MODE_DAMPING`]).
    pub mode: u8,
    /// Target position, rad.
    pub q: f32,
    /// Target velocity, rad/s.
    pub dq: f32,
    /// Feed-forward torque, N m (sent as i16 x 256).
    pub tau: f32,
    /// Position gain, N m / rad (sent as i16 x 32).
    pub kp: f32,
    /// Velocity gain, N m s / rad (sent as i16 x 16).
    pub kd: f32,
}

impl MotorCmd {
    /// The SDK's initial command: servo mode, both loops disabled, zero gains and torque.
    pub const INIT: MotorCmd = MotorCmd {
        mode: MODE_SERVO,
        q: POS_STOP_F,
        dq: VEL_STOP_F,
        tau: 0.0,
        kp: 0.0,
        kd: 0.0,
    };
}

/// A low-level command: 12 used motors (wire order) and the SDK's defaults for the rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LowCmd {
    /// Motor commands in wire order (FR, FL, RR, RL x hip, thigh, calf).
    pub motors: [MotorCmd; NUM_JOINTS],
    /// `bandWidth` field (the SDK leaves 0).
    pub bandwidth: u16,
}

impl Default for LowCmd {
    fn default() -> Self {
        Self {
            motors: [MotorCmd::INIT; NUM_JOINTS],
            bandwidth: 0,
        }
    }
}

fn scaled_i16(
    motor: usize,
    field: &'static str,
    value: f32,
    scale: f32,
) -> Result<i16, ProtocolError> {
    if !value.is_finite() {
        return Err(ProtocolError::Unrepresentable {
            motor,
            field,
            value,
            reason: "not finite",
        });
    }
    let v = (value * scale).trunc();
    if v < f32::from(i16::MIN) || v > f32::from(i16::MAX) {
        return Err(ProtocolError::Unrepresentable {
            motor,
            field,
            value,
            reason: "outside the i16 range after scaling",
        });
    }
    Ok(v as i16)
}

impl LowCmd {
    /// A position command: servo mode, targets `q` (wire order), `dq = 0`, `tau = 0`.
    pub fn position(q: &[f32; NUM_JOINTS], kp: f32, kd: f32) -> Self {
        let mut c = Self::default();
        for (m, &qi) in c.motors.iter_mut().zip(q) {
            *m = MotorCmd {
                mode: MODE_SERVO,
                q: qi,
                dq: 0.0,
                tau: 0.0,
                kp,
                kd,
            };
        }
        c
    }

    /// Encodes the 614 bytes. Values that the wire cannot carry are refused before anything
    /// is sent: NaN anywhere, and gains or torques outside the i16 range.
    pub fn encode(&self, crc: CrcMode) -> Result<[u8; LOW_CMD_LEN], ProtocolError> {
        let mut b = [0u8; LOW_CMD_LEN];
        b[0..2].copy_from_slice(&HEAD);
        b[2] = LOW_LEVEL;
        b[20..22].copy_from_slice(&self.bandwidth.to_le_bytes());
        for slot in 0..MOTOR_SLOTS {
            let m = if slot < NUM_JOINTS {
                self.motors[slot]
            } else {
                MotorCmd::INIT
            };
            if !(m.q.is_finite() && m.dq.is_finite()) {
                return Err(ProtocolError::Unrepresentable {
                    motor: slot,
                    field: "q/dq",
                    value: if m.q.is_finite() { m.dq } else { m.q },
                    reason: "not finite",
                });
            }
            let o = CMD_MOTOR_OFFSET + slot * CMD_MOTOR_LEN;
            b[o] = m.mode;
            b[o + 1..o + 5].copy_from_slice(&m.q.to_le_bytes());
            b[o + 5..o + 9].copy_from_slice(&m.dq.to_le_bytes());
            b[o + 9..o + 11].copy_from_slice(&scaled_i16(slot, "tau", m.tau, 256.0)?.to_le_bytes());
            b[o + 11..o + 13].copy_from_slice(&scaled_i16(slot, "kp", m.kp, 32.0)?.to_le_bytes());
            b[o + 13..o + 15].copy_from_slice(&scaled_i16(slot, "kd", m.kd, 16.0)?.to_le_bytes());
        }
        let c = crc_for(crc, crc32_words(&b, CMD_CRC_WORDS));
        b[CMD_CRC_OFFSET..CMD_CRC_OFFSET + 4].copy_from_slice(&c.to_le_bytes());
        Ok(b)
    }

    /// Decodes 614 bytes (the simulated robot's side). Never panics.
    pub fn decode(bytes: &[u8], crc: CrcMode) -> Result<Self, ProtocolError> {
        check_packet(bytes, LOW_CMD_LEN, CMD_CRC_OFFSET, CMD_CRC_WORDS, crc)?;
        let mut c = Self {
            bandwidth: u16::from_le_bytes([bytes[20], bytes[21]]),
            ..Self::default()
        };
        for (slot, m) in c.motors.iter_mut().enumerate() {
            let o = CMD_MOTOR_OFFSET + slot * CMD_MOTOR_LEN;
            *m = MotorCmd {
                mode: bytes[o],
                q: f32_at(bytes, o + 1),
                dq: f32_at(bytes, o + 5),
                tau: f32::from(i16_at(bytes, o + 9)) / 256.0,
                kp: f32::from(i16_at(bytes, o + 11)) / 32.0,
                kd: f32::from(i16_at(bytes, o + 13)) / 16.0,
            };
        }
        Ok(c)
    }
}

fn f32_at(b: &[u8], o: usize) -> f32 {
    f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

fn i16_at(b: &[u8], o: usize) -> i16 {
    i16::from_le_bytes([b[o], b[o + 1]])
}

fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

fn check_packet(
    bytes: &[u8],
    len: usize,
    crc_offset: usize,
    words: usize,
    mode: CrcMode,
) -> Result<(), ProtocolError> {
    if bytes.len() != len {
        return Err(ProtocolError::Length {
            expected: len,
            got: bytes.len(),
        });
    }
    if bytes[0..2] != HEAD || bytes[2] != LOW_LEVEL {
        return Err(ProtocolError::Header {
            got: [bytes[0], bytes[1], bytes[2]],
        });
    }
    let stored = u32_at(bytes, crc_offset);
    let computed = crc_for(mode, crc32_words(bytes, words));
    if stored != computed {
        return Err(ProtocolError::Crc { stored, computed });
    }
    Ok(())
}

/// One motor's state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MotorState {
    /// Mode.
    pub mode: u8,
    /// Position, rad.
    pub q: f32,
    /// Velocity, rad/s.
    pub dq: f32,
    /// Acceleration (raw i16), rad/s^2.
    pub ddq: f32,
    /// Estimated torque, N m (i16 / 256).
    pub tau_est: f32,
    /// Temperature, deg C.
    pub temperature: i8,
}

/// The IMU block.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Imu {
    /// Orientation (w, x, y, z).
    pub quaternion: [f32; 4],
    /// Angular velocity, rad/s.
    pub gyroscope: [f32; 3],
    /// Acceleration, m/s^2.
    pub accelerometer: [f32; 3],
    /// Roll, pitch, yaw, rad.
    pub rpy: [f32; 3],
    /// Temperature, deg C.
    pub temperature: i8,
}

/// `v` (world frame) in the body frame of the unit quaternion `q` (w, x, y, z): `R(q)^T v`.
pub fn rotate_into_body(q: [f32; 4], v: [f32; 3]) -> [f32; 3] {
    let [w, x, y, z] = q;
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    std::array::from_fn(|i| r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2])
}

impl Imu {
    /// Gravity's direction in the base frame (unit vector), from the IMU's orientation; straight
    /// down when the quaternion is degenerate (norm below 0.5).
    pub fn projected_gravity(&self) -> [f32; 3] {
        let q = self.quaternion;
        let norm = q.iter().map(|x| x * x).sum::<f32>().sqrt();
        if norm.is_nan() || norm <= 0.5 || norm.is_infinite() {
            return [0.0, 0.0, -1.0];
        }
        rotate_into_body(q.map(|c| c / norm), [0.0, 0.0, -1.0])
    }
}

/// A low-level state packet (the fields the deployment uses; the rest is kept raw).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LowState {
    /// IMU.
    pub imu: Imu,
    /// Motor states in wire order.
    pub motors: [MotorState; NUM_JOINTS],
    /// Foot force sensors FR, FL, RR, RL (raw).
    pub foot_force: [i16; 4],
    /// Estimated foot forces (raw, usually zero).
    pub foot_force_est: [i16; 4],
    /// Controller tick, ms.
    pub tick: u32,
    /// The 40 remote-control bytes.
    pub wireless_remote: Vec<u8>,
}

impl LowState {
    /// Decodes 807 bytes, checking the plain CRC as the SDK does for low-level states (see
    /// [`CrcMode`]). Never panics: a wrong length, header or CRC is an error.
    pub fn decode(bytes: &[u8]) -> Result<Self, ProtocolError> {
        check_packet(
            bytes,
            LOW_STATE_LEN,
            STATE_CRC_OFFSET,
            STATE_CRC_WORDS,
            CrcMode::Plain,
        )?;
        let v3 = |o: usize| [f32_at(bytes, o), f32_at(bytes, o + 4), f32_at(bytes, o + 8)];
        let imu = Imu {
            quaternion: [
                f32_at(bytes, 22),
                f32_at(bytes, 26),
                f32_at(bytes, 30),
                f32_at(bytes, 34),
            ],
            gyroscope: v3(38),
            accelerometer: v3(50),
            rpy: v3(62),
            temperature: bytes[74] as i8,
        };
        let mut motors = [MotorState::default(); NUM_JOINTS];
        for (slot, m) in motors.iter_mut().enumerate() {
            let o = STATE_MOTOR_OFFSET + slot * STATE_MOTOR_LEN;
            *m = MotorState {
                mode: bytes[o],
                q: f32_at(bytes, o + 1),
                dq: f32_at(bytes, o + 5),
                ddq: f32::from(i16_at(bytes, o + 9)),
                tau_est: f32::from(i16_at(bytes, o + 11)) / 256.0,
                temperature: bytes[o + 23] as i8,
            };
        }
        let i16s = |o: usize| {
            [
                i16_at(bytes, o),
                i16_at(bytes, o + 2),
                i16_at(bytes, o + 4),
                i16_at(bytes, o + 6),
            ]
        };
        Ok(Self {
            imu,
            motors,
            foot_force: i16s(739),
            foot_force_est: i16s(747),
            tick: u32_at(bytes, 755),
            wireless_remote: bytes[759..799].to_vec(),
        })
    }

    /// Encodes 807 bytes with the plain CRC (the simulated robot's side; see [`CrcMode`]).
    pub fn encode(&self) -> [u8; LOW_STATE_LEN] {
        let mut b = [0u8; LOW_STATE_LEN];
        b[0..2].copy_from_slice(&HEAD);
        b[2] = LOW_LEVEL;
        let mut put = |o: usize, v: f32| b[o..o + 4].copy_from_slice(&v.to_le_bytes());
        for (i, &v) in self.imu.quaternion.iter().enumerate() {
            put(22 + 4 * i, v);
        }
        for (base, v) in [
            (38, self.imu.gyroscope),
            (50, self.imu.accelerometer),
            (62, self.imu.rpy),
        ] {
            for (i, &x) in v.iter().enumerate() {
                put(base + 4 * i, x);
            }
        }
        b[74] = self.imu.temperature as u8;
        for (slot, m) in self.motors.iter().enumerate() {
            let o = STATE_MOTOR_OFFSET + slot * STATE_MOTOR_LEN;
            b[o] = m.mode;
            b[o + 1..o + 5].copy_from_slice(&m.q.to_le_bytes());
            b[o + 5..o + 9].copy_from_slice(&m.dq.to_le_bytes());
            b[o + 9..o + 11]
                .copy_from_slice(&(m.ddq.clamp(-32768.0, 32767.0) as i16).to_le_bytes());
            b[o + 11..o + 13].copy_from_slice(
                &((m.tau_est * 256.0).clamp(-32768.0, 32767.0) as i16).to_le_bytes(),
            );
            b[o + 23] = m.temperature as u8;
        }
        for i in 0..4 {
            b[739 + 2 * i..741 + 2 * i].copy_from_slice(&self.foot_force[i].to_le_bytes());
            b[747 + 2 * i..749 + 2 * i].copy_from_slice(&self.foot_force_est[i].to_le_bytes());
        }
        b[755..759].copy_from_slice(&self.tick.to_le_bytes());
        let n = self.wireless_remote.len().min(40);
        b[759..759 + n].copy_from_slice(&self.wireless_remote[..n]);
        let c = crc32_words(&b, STATE_CRC_WORDS);
        b[STATE_CRC_OFFSET..STATE_CRC_OFFSET + 4].copy_from_slice(&c.to_le_bytes());
        b
    }
}

impl LowState {
    /// Joint positions in the environment's order, rad.
    pub fn joint_positions(&self) -> [f32; NUM_JOINTS] {
        from_wire_order(&self.motors.map(|m| m.q))
    }

    /// Joint velocities in the environment's order, rad/s.
    pub fn joint_velocities(&self) -> [f32; NUM_JOINTS] {
        from_wire_order(&self.motors.map(|m| m.dq))
    }

    /// Estimated joint torques in the environment's order, N m.
    pub fn joint_torques(&self) -> [f32; NUM_JOINTS] {
        from_wire_order(&self.motors.map(|m| m.tau_est))
    }
}

/// Joint values from the environment's order to the wire order (identity: both are FR, FL,
/// RR, RL x hip, thigh, calf; kept as the one place to change for another robot).
pub fn to_wire_order(env: &[f32; NUM_JOINTS]) -> [f32; NUM_JOINTS] {
    *env
}

/// Joint values from the wire order to the environment's order.
pub fn from_wire_order(wire: &[f32; NUM_JOINTS]) -> [f32; NUM_JOINTS] {
    *wire
}
