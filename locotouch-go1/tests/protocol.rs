//! The wire format: layout, CRC, round trips, refusals, and decoders on arbitrary bytes.

#![allow(clippy::unwrap_used)]

use locotouch_go1::{
    CrcMode, LOW_CMD_LEN, LOW_STATE_LEN, LowCmd, LowState, MotorState, POS_STOP_F, ProtocolError,
    VEL_STOP_F, crc32_words, position_loop_off, velocity_loop_off,
};
use proptest::prelude::*;

/// CRC-32/MPEG-2 (poly 0x04C11DB7, init 0xFFFFFFFF, no reflection, no final XOR), bytewise.
fn crc32_mpeg2(data: &[u8]) -> u32 {
    let mut crc: u32 = 0xFFFF_FFFF;
    for &byte in data {
        crc ^= u32::from(byte) << 24;
        for _ in 0..8 {
            crc = if crc & 0x8000_0000 != 0 {
                (crc << 1) ^ 0x04C1_1DB7
            } else {
                crc << 1
            };
        }
    }
    crc
}

#[test]
fn the_sdk_crc_is_mpeg2_over_big_endian_words() {
    // Independent formulation: rewrite each little-endian word big-endian, then CRC-32/MPEG-2.
    let data: Vec<u8> = (0..608u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    let be: Vec<u8> = data
        .chunks_exact(4)
        .flat_map(|w| [w[3], w[2], w[1], w[0]])
        .collect();
    assert_eq!(crc32_words(&data, 152), crc32_mpeg2(&be));
    // The check value of CRC-32/MPEG-2 for "123456789" is 0x0376E6E7.
    assert_eq!(crc32_mpeg2(b"123456789"), 0x0376_E6E7);
}

#[test]
fn a_position_command_has_the_documented_layout() {
    let q = [
        0.1, 0.9, -1.8, -0.1, 0.9, -1.8, 0.1, 0.9, -1.8, -0.1, 0.9, -1.8,
    ];
    let b = LowCmd::position(&q, 25.0, 0.5)
        .encode(CrcMode::Plain)
        .unwrap();
    assert_eq!(b.len(), LOW_CMD_LEN);
    assert_eq!(&b[0..3], &[0xFE, 0xEF, 0xFF]);
    // Motor 0 at 22: mode, q, dq, tau, Kp x 32 = 800, Kd x 16 = 8.
    assert_eq!(b[22], 0x0A);
    assert_eq!(f32::from_le_bytes(b[23..27].try_into().unwrap()), 0.1);
    assert_eq!(f32::from_le_bytes(b[27..31].try_into().unwrap()), 0.0);
    assert_eq!(i16::from_le_bytes([b[31], b[32]]), 0);
    assert_eq!(i16::from_le_bytes([b[33], b[34]]), 800);
    assert_eq!(i16::from_le_bytes([b[35], b[36]]), 8);
    // Motor 12 (unused) keeps the SDK's initial command: loops disabled.
    let o = 22 + 12 * 27;
    assert_eq!(b[o], 0x0A);
    assert_eq!(
        f32::from_le_bytes(b[o + 1..o + 5].try_into().unwrap()),
        POS_STOP_F
    );
    assert_eq!(
        f32::from_le_bytes(b[o + 5..o + 9].try_into().unwrap()),
        VEL_STOP_F
    );
    // CRC over the first 152 words, stored at 610.
    assert_eq!(
        u32::from_le_bytes(b[610..614].try_into().unwrap()),
        crc32_words(&b, 152)
    );
}

#[test]
fn commands_and_states_round_trip_in_both_crc_forms() {
    let q = [0.3; 12];
    let cmd = LowCmd::position(&q, 20.0, 0.25);
    for mode in [CrcMode::Plain, CrcMode::Encrypted] {
        let b = cmd.encode(mode).unwrap();
        assert_eq!(LowCmd::decode(&b, mode).unwrap(), cmd);
        let other = if mode == CrcMode::Plain {
            CrcMode::Encrypted
        } else {
            CrcMode::Plain
        };
        assert!(matches!(
            LowCmd::decode(&b, other),
            Err(ProtocolError::Crc { .. })
        ));
    }
    let mut s = LowState {
        tick: 12345,
        foot_force: [10, 20, 30, 40],
        wireless_remote: vec![7; 40],
        ..LowState::default()
    };
    s.imu.quaternion = [1.0, 0.0, 0.0, 0.0];
    s.imu.gyroscope = [0.1, -0.2, 0.3];
    s.motors[5] = MotorState {
        mode: 10,
        q: 0.9,
        dq: -1.0,
        ddq: 3.0,
        tau_est: 1.5,
        temperature: 40,
    };
    let b = s.encode();
    assert_eq!(b.len(), LOW_STATE_LEN);
    assert_eq!(u32::from_le_bytes(b[755..759].try_into().unwrap()), 12345);
    assert_eq!(LowState::decode(&b).unwrap(), s);
}

/// The SDK's directions: a LowCmd carries the plain or the encrypted CRC, a LowState always the
/// plain one (the SDK's Recv checks low-level states with the plain CRC only).
#[test]
fn states_carry_the_plain_crc_whatever_form_the_commands_use() {
    let s = LowState {
        tick: 7,
        ..LowState::default()
    };
    let b = s.encode();
    // The plain CRC over the first 200 words, stored at 803.
    assert_eq!(
        u32::from_le_bytes(b[803..807].try_into().unwrap()),
        crc32_words(&b, 200)
    );
    // A state written with the encrypted form (what the old two-way mode sent) is refused.
    let mut enc = b;
    let c = (crc32_words(&b, 200) ^ 0xEDCA_B9DE).rotate_right(8);
    enc[803..807].copy_from_slice(&c.to_le_bytes());
    assert!(matches!(
        LowState::decode(&enc),
        Err(ProtocolError::Crc { .. })
    ));
    // The encrypted command form is the plain CRC XOR 0xEDCAB9DE, rotated right by 8.
    let cmd = LowCmd::default().encode(CrcMode::Encrypted).unwrap();
    let plain = crc32_words(&cmd, 152);
    assert_eq!(
        u32::from_le_bytes(cmd[610..614].try_into().unwrap()),
        (plain ^ 0xEDCA_B9DE).rotate_right(8)
    );
    assert_eq!("encrypted".parse::<CrcMode>(), Ok(CrcMode::Encrypted));
    assert_eq!(CrcMode::Plain.name().parse::<CrcMode>(), Ok(CrcMode::Plain));
    assert!("rot13".parse::<CrcMode>().is_err());
}

#[test]
fn the_sdk_stop_values_switch_a_loop_off_and_joint_values_do_not() {
    // The SDK's PosStopF / VelStopF, and the 1e9 of its Python examples.
    assert!(position_loop_off(POS_STOP_F) && position_loop_off(-POS_STOP_F));
    assert!(position_loop_off(1.0e9));
    assert!(velocity_loop_off(VEL_STOP_F) && velocity_loop_off(-VEL_STOP_F));
    // Any real joint target keeps its loop on, however far out of the joint's range.
    for q in [0.0f32, -2.8, 2.8, 1000.0, 1.0e8] {
        assert!(!position_loop_off(q), "{q}");
    }
    for dq in [0.0f32, 30.0, -52.0, 1000.0, 15_999.0] {
        assert!(!velocity_loop_off(dq), "{dq}");
    }
    // A value the wire carries as NaN never drives a loop.
    assert!(position_loop_off(f32::NAN) && velocity_loop_off(f32::NAN));
    // The SDK's InitCmdData: both loops off on every motor.
    let init = LowCmd::default();
    assert!(
        init.motors
            .iter()
            .all(|m| position_loop_off(m.q) && velocity_loop_off(m.dq))
    );
}

#[test]
fn values_the_wire_cannot_carry_are_refused() {
    let mut q = [0.0; 12];
    assert!(matches!(
        LowCmd::position(&q, 2000.0, 0.5).encode(CrcMode::Plain),
        Err(ProtocolError::Unrepresentable { field: "kp", .. })
    ));
    assert!(
        LowCmd::position(&q, 25.0, f32::NAN)
            .encode(CrcMode::Plain)
            .is_err()
    );
    q[4] = f32::NAN;
    assert!(matches!(
        LowCmd::position(&q, 25.0, 0.5).encode(CrcMode::Plain),
        Err(ProtocolError::Unrepresentable { motor: 4, .. })
    ));
}

#[test]
fn corrupt_packets_are_errors() {
    let b = LowCmd::default().encode(CrcMode::Plain).unwrap();
    assert!(matches!(
        LowCmd::decode(&b[..600], CrcMode::Plain),
        Err(ProtocolError::Length { .. })
    ));
    let mut flipped = b;
    flipped[100] ^= 1;
    assert!(matches!(
        LowCmd::decode(&flipped, CrcMode::Plain),
        Err(ProtocolError::Crc { .. })
    ));
    let mut head = b;
    head[0] = 0;
    assert!(matches!(
        LowCmd::decode(&head, CrcMode::Plain),
        Err(ProtocolError::Header { .. })
    ));
}

proptest! {
    #[test]
    fn decoders_survive_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..1000)) {
        let _ = LowCmd::decode(&bytes, CrcMode::Plain);
        let _ = LowState::decode(&bytes);
    }

    #[test]
    fn decoders_survive_arbitrary_bytes_of_the_right_length(
        cmd in prop::collection::vec(any::<u8>(), LOW_CMD_LEN..=LOW_CMD_LEN),
        state in prop::collection::vec(any::<u8>(), LOW_STATE_LEN..=LOW_STATE_LEN),
    ) {
        let mut cmd = cmd;
        cmd[0] = 0xFE; cmd[1] = 0xEF; cmd[2] = 0xFF;
        let c = crc32_words(&cmd, 152).to_le_bytes();
        cmd[610..614].copy_from_slice(&c);
        prop_assert!(LowCmd::decode(&cmd, CrcMode::Plain).is_ok());
        let _ = LowState::decode(&state);
    }
}

proptest! {
    #[test]
    fn every_other_decoder_survives_arbitrary_bytes(
        bytes in prop::collection::vec(any::<u8>(), 0..600),
        event in prop::array::uniform8(any::<u8>()),
    ) {
        // The Unitree remote inside a LowState, a Linux joystick event, a tactile frame.
        if let Some(r) = locotouch_go1::RemoteState::decode(&bytes) {
            prop_assert!(r.lx.is_finite() && r.ly.is_finite() && r.rx.is_finite());
            let _ = r.dpad();
        }
        let e = locotouch_go1::JsEvent::decode(&event);
        prop_assert_eq!(e.number, event[7]);
        let _ = locotouch_tactile::decode_frame(&bytes, 17, 13);
        let _ = locotouch_tactile::decode_frame(&bytes, 0, 0);
    }

    #[test]
    fn a_state_with_a_valid_crc_decodes_whatever_its_fields(
        state in prop::collection::vec(any::<u8>(), LOW_STATE_LEN..=LOW_STATE_LEN),
    ) {
        let mut state = state;
        state[0] = 0xFE; state[1] = 0xEF; state[2] = 0xFF;
        let c = crc32_words(&state, 200).to_le_bytes();
        state[803..807].copy_from_slice(&c);
        let s = LowState::decode(&state);
        prop_assert!(s.is_ok(), "{:?}", s.err());
        let s = s.unwrap();
        let g = s.imu.projected_gravity();
        // Gravity from any quaternion is a unit vector or the default, never NaN.
        prop_assert!(g.iter().all(|v| v.is_finite()));
        let _ = locotouch_go1::RemoteState::decode(&s.wireless_remote);
    }
}
