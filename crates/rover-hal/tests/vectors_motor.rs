//! Every RoboClaw and Sabertooth vector of PROTOCOLS.md, byte for byte, plus codec properties.

use proptest::prelude::*;
use rover_hal::motor::roboclaw::{
    self as rc, ACK, Command, Decoded, Motor, crc16, decode_packet, duty_to_raw,
    encode_battery_reply, encode_encoder_reply, encode_firmware_reply, encode_speed_reply,
    parse_ack, parse_battery_reply, parse_encoder_reply, parse_firmware_reply, parse_speed_reply,
};
use rover_hal::motor::sabertooth::{self as st, Baud};

#[test]
fn crc16_xmodem_check_value() {
    assert_eq!(crc16(b"123456789"), 0x31C3);
    assert_eq!(crc16(&[]), 0);
}

#[test]
fn roboclaw_duty_m1_stop() {
    assert_eq!(
        Command::DutyM1(0).encode(0x80).unwrap(),
        [0x80, 0x20, 0x00, 0x00, 0x5B, 0xFE]
    );
}

#[test]
fn roboclaw_duty_both_zero() {
    assert_eq!(
        Command::DutyBoth(0, 0).encode(0x80).unwrap(),
        [0x80, 0x22, 0x00, 0x00, 0x00, 0x00, 0x98, 0x17]
    );
}

#[test]
fn roboclaw_speed_m1_plus_1000() {
    assert_eq!(
        Command::SpeedM1(1000).encode(0x80).unwrap(),
        [0x80, 0x23, 0x00, 0x00, 0x03, 0xE8, 0x1B, 0x33]
    );
}

#[test]
fn roboclaw_serial_timeout_one_second_and_ack() {
    let units = rc::serial_timeout_units(std::time::Duration::from_secs(1)).unwrap();
    assert_eq!(units, 10);
    assert_eq!(
        Command::SetSerialTimeout(units).encode(0x80).unwrap(),
        [0x80, 0x0E, 0x0A, 0xB9, 0x1F]
    );
    assert_eq!(parse_ack(&[0xFF]), Ok(()));
    assert_eq!(parse_ack(&[0x00]), Err(rc::CodecError::NotAck(0)));
    assert!(parse_ack(&[]).is_err());
}

#[test]
fn roboclaw_read_main_battery_12v() {
    assert_eq!(Command::ReadMainBattery.encode(0x80).unwrap(), [0x80, 0x18]);
    assert_eq!(encode_battery_reply(0x80, 120), [0x00, 0x78, 0xC8, 0x65]);
    assert_eq!(
        parse_battery_reply(0x80, &[0x00, 0x78, 0xC8, 0x65]),
        Ok(120)
    );
    // One flipped bit in the value is caught by the CRC.
    assert!(matches!(
        parse_battery_reply(0x80, &[0x00, 0x79, 0xC8, 0x65]),
        Err(rc::CodecError::Crc { .. })
    ));
    // The CRC covers the address: the same reply from 0x81 is refused.
    assert!(parse_battery_reply(0x81, &[0x00, 0x78, 0xC8, 0x65]).is_err());
}

#[test]
fn roboclaw_command_layouts_match_the_manual() {
    // Lengths: address + command + data + CRC for writes, address + command for reads.
    let cases: [(Command, usize, u8); 12] = [
        (Command::DutyM2(-32767), 6, 33),
        (Command::SpeedM2(-5), 8, 36),
        (Command::SpeedBoth(1, 2), 12, 37),
        (Command::SpeedAccelM1 { accel: 1, speed: 2 }, 12, 38),
        (Command::SpeedAccelM2 { accel: 1, speed: 2 }, 12, 39),
        (
            Command::SpeedAccelBoth {
                accel: 1,
                m1: 2,
                m2: 3,
            },
            16,
            40,
        ),
        (
            Command::SpeedDistanceM1 {
                speed: 1,
                distance: 2,
                immediate: true,
            },
            13,
            41,
        ),
        (Command::ReadEncoderM1, 2, 16),
        (Command::ReadEncoderM2, 2, 17),
        (Command::ReadSpeedM1, 2, 18),
        (Command::ReadSpeedM2, 2, 19),
        (Command::ReadFirmware, 2, 21),
    ];
    for (cmd, len, code) in cases {
        let bytes = cmd.encode(0x83).unwrap();
        assert_eq!(bytes.len(), len, "{cmd:?}");
        assert_eq!(bytes[0], 0x83);
        assert_eq!(bytes[1], code);
        if !cmd.is_read() {
            let (body, crc) = bytes.split_at(len - 2);
            assert_eq!(crc16(body).to_be_bytes(), crc);
        }
    }
    // Speed with acceleration sends the acceleration first (big-endian).
    let b = Command::SpeedAccelM1 {
        accel: 0x0102_0304,
        speed: -1,
    }
    .encode(0x80)
    .unwrap();
    assert_eq!(&b[2..10], &[1, 2, 3, 4, 0xFF, 0xFF, 0xFF, 0xFF]);
}

/// Commands 41 and 42 as the Basicmicro RoboClaw Series User Manual (packet serial) lays them
/// out: `[Address, 41|42, Speed(4 bytes), Distance(4 bytes), Buffer, CRC(2 bytes)]`, answered
/// with `0xFF`. Speed is signed, distance unsigned, both big-endian; Buffer 0 queues the
/// command behind the running one, 1 stops it, clears the buffer and runs this one. The CRCs
/// were computed outside this crate (CRC-16/XMODEM).
#[test]
fn roboclaw_buffered_speed_and_distance_match_the_manual_layout() {
    let m1 = Command::SpeedDistanceM1 {
        speed: 1000,
        distance: 5000,
        immediate: true,
    };
    let m1_bytes = [
        0x80, 0x29, 0x00, 0x00, 0x03, 0xE8, 0x00, 0x00, 0x13, 0x88, 0x01, 0x53, 0x72,
    ];
    assert_eq!(m1.encode(0x80).unwrap(), m1_bytes);
    let m2 = Command::SpeedDistanceM2 {
        speed: -1000,
        distance: 5000,
        immediate: false,
    };
    let m2_bytes = [
        0x80, 0x2A, 0xFF, 0xFF, 0xFC, 0x18, 0x00, 0x00, 0x13, 0x88, 0x00, 0xDE, 0x23,
    ];
    assert_eq!(m2.encode(0x80).unwrap(), m2_bytes);
    // The device side reads the same fields back, and acknowledges a write with 0xFF.
    for (cmd, bytes) in [(m1, &m1_bytes), (m2, &m2_bytes)] {
        assert_eq!(
            decode_packet(bytes),
            Decoded::Packet {
                address: 0x80,
                command: cmd,
                len: 13
            }
        );
        assert!(!cmd.is_read());
        assert_eq!(cmd.reply_data_len(), None);
        assert_eq!(parse_ack(&[ACK]), Ok(()));
    }
}

#[test]
fn roboclaw_address_is_validated() {
    for bad in [0x00, 0x7F, 0x88, 0xFF] {
        assert_eq!(
            Command::DutyM1(0).encode(bad),
            Err(rc::CodecError::BadAddress(bad))
        );
    }
    for good in 0x80..=0x87 {
        assert!(Command::DutyM1(0).encode(good).is_ok());
    }
}

#[test]
fn roboclaw_duty_conversion() {
    assert_eq!(duty_to_raw(1.0), Ok(32767));
    assert_eq!(duty_to_raw(-1.0), Ok(-32767));
    assert_eq!(duty_to_raw(0.0), Ok(0));
    assert_eq!(duty_to_raw(0.5), Ok(16384));
    for bad in [f32::NAN, f32::INFINITY, 1.0001, -1.5] {
        assert!(duty_to_raw(bad).is_err(), "{bad}");
    }
}

#[test]
fn roboclaw_replies_round_trip() {
    let e = encode_encoder_reply(0x80, Motor::M2, (-5i32) as u32, 0b10);
    assert_eq!(e.len(), 7);
    let r = parse_encoder_reply(0x80, Motor::M2, &e).unwrap();
    assert_eq!(r.signed(), -5);
    assert_eq!(r.status, 0b10);
    // An M2 reply is not an M1 reply (the CRC covers the command).
    assert!(parse_encoder_reply(0x80, Motor::M1, &e).is_err());
    let s = encode_speed_reply(0x80, Motor::M1, -1234);
    assert_eq!(s[4], 1, "direction byte says backward");
    assert_eq!(parse_speed_reply(0x80, Motor::M1, &s), Ok(-1234));
    let f = encode_firmware_reply(0x80, "USB Roboclaw 2x15a v4.1.34");
    assert_eq!(&f[f.len() - 4..f.len() - 2], b"\n\0");
    assert_eq!(
        parse_firmware_reply(0x80, &f).unwrap(),
        "USB Roboclaw 2x15a v4.1.34"
    );
}

#[test]
fn roboclaw_idempotency() {
    assert!(Command::DutyBoth(1, 2).is_idempotent());
    assert!(
        Command::SpeedAccelBoth {
            accel: 1,
            m1: 1,
            m2: 1
        }
        .is_idempotent()
    );
    assert!(Command::ReadEncoderM1.is_idempotent());
    assert!(
        !Command::SpeedDistanceM1 {
            speed: 1,
            distance: 1,
            immediate: false
        }
        .is_idempotent()
    );
    assert!(
        !Command::SpeedDistanceM2 {
            speed: 1,
            distance: 1,
            immediate: true
        }
        .is_idempotent()
    );
}

#[test]
fn sabertooth_vectors() {
    assert_eq!(
        st::Command::M1Forward(64).encode(130).unwrap(),
        [0x82, 0x00, 0x40, 0x42]
    );
    assert_eq!(
        st::Command::M2Backward(127).encode(128).unwrap(),
        [0x80, 0x05, 0x7F, 0x04]
    );
    // The guide's own example: address 128, motor 1 forward full: checksum (128+0+127)&127.
    assert_eq!(
        st::Command::M1Forward(127).encode(128).unwrap(),
        [0x80, 0x00, 0x7F, 0x7F]
    );
    assert_eq!(
        st::Command::SerialTimeout(10).encode(128).unwrap(),
        [0x80, 14, 10, (128u16 + 14 + 10) as u8 & 0x7F]
    );
    assert_eq!(
        st::Command::BaudRate(Baud::B38400).encode(128).unwrap(),
        [0x80, 15, 4, (128u16 + 15 + 4) as u8 & 0x7F]
    );
    assert_eq!(st::AUTOBAUD, 0xAA);
}

#[test]
fn sabertooth_validation() {
    assert!(st::Command::M1Forward(128).encode(128).is_err());
    assert!(st::Command::M1Forward(0).encode(127).is_err());
    assert!(st::Command::M1Forward(0).encode(136).is_err());
    assert_eq!(st::duty_command(1, 1.0), Ok(st::Command::M1Forward(127)));
    assert_eq!(st::duty_command(2, -1.0), Ok(st::Command::M2Backward(127)));
    assert_eq!(st::duty_command(2, -0.5), Ok(st::Command::M2Backward(64)));
    assert_eq!(st::duty_command(1, 0.0), Ok(st::Command::M1Forward(0)));
    assert!(st::duty_command(1, f32::NAN).is_err());
    assert!(st::duty_command(3, 0.0).is_err());
    assert_eq!(
        st::decode_packet([0x80, 0x00, 0x7F, 0x7E]),
        st::Decoded::BadChecksum
    );
}

fn any_command() -> impl Strategy<Value = Command> {
    prop_oneof![
        any::<i16>().prop_map(Command::DutyM1),
        any::<i16>().prop_map(Command::DutyM2),
        (any::<i16>(), any::<i16>()).prop_map(|(a, b)| Command::DutyBoth(a, b)),
        any::<i32>().prop_map(Command::SpeedM1),
        any::<i32>().prop_map(Command::SpeedM2),
        (any::<i32>(), any::<i32>()).prop_map(|(a, b)| Command::SpeedBoth(a, b)),
        (any::<u32>(), any::<i32>())
            .prop_map(|(accel, speed)| Command::SpeedAccelM1 { accel, speed }),
        (any::<u32>(), any::<i32>())
            .prop_map(|(accel, speed)| Command::SpeedAccelM2 { accel, speed }),
        (any::<u32>(), any::<i32>(), any::<i32>())
            .prop_map(|(accel, m1, m2)| Command::SpeedAccelBoth { accel, m1, m2 }),
        (any::<i32>(), any::<u32>(), any::<bool>()).prop_map(|(speed, distance, immediate)| {
            Command::SpeedDistanceM1 {
                speed,
                distance,
                immediate,
            }
        }),
        (any::<i32>(), any::<u32>(), any::<bool>()).prop_map(|(speed, distance, immediate)| {
            Command::SpeedDistanceM2 {
                speed,
                distance,
                immediate,
            }
        }),
        any::<u8>().prop_map(Command::SetSerialTimeout),
        Just(Command::ReadEncoderM1),
        Just(Command::ReadEncoderM2),
        Just(Command::ReadSpeedM1),
        Just(Command::ReadSpeedM2),
        Just(Command::ReadMainBattery),
        Just(Command::ReadFirmware),
    ]
}

/// Found by the `motor_codecs` fuzz target: a speed-and-distance packet whose buffer flag is
/// neither 0 (queue) nor 1 (execute now), with a valid CRC, decoded as "immediate" and so did
/// not re-encode to its own bytes. Such a packet is invalid: the device ignores it.
#[test]
fn roboclaw_distance_command_with_a_bad_buffer_flag_is_not_a_packet() {
    let packet = [
        0x87, 0x2A, 0x6A, 0xFF, 0xFF, 0xFF, 0x15, 0x2A, 0x2A, 0x2A, 0x2A, 0x2A, 0x0D,
    ];
    assert_eq!(
        crc16(&packet[..11]),
        0x2A0D,
        "the CRC is valid: only the flag is wrong"
    );
    assert_eq!(decode_packet(&packet), Decoded::Unknown);
    for flag in [0u8, 1] {
        let mut ok = packet;
        ok[10] = flag;
        let crc = crc16(&ok[..11]).to_be_bytes();
        ok[11..].copy_from_slice(&crc);
        let Decoded::Packet { command, len, .. } = decode_packet(&ok) else {
            panic!("flag {flag} must decode");
        };
        assert_eq!(len, ok.len());
        assert_eq!(command.encode(0x87).unwrap(), ok.to_vec());
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn roboclaw_host_to_device_round_trip(cmd in any_command(), address in 0x80u8..=0x87) {
        let bytes = cmd.encode(address).unwrap();
        prop_assert_eq!(
            decode_packet(&bytes),
            Decoded::Packet { address, command: cmd, len: bytes.len() }
        );
        // Every proper prefix is incomplete.
        for n in 0..bytes.len() {
            prop_assert_eq!(decode_packet(&bytes[..n]), Decoded::Incomplete);
        }
    }

    #[test]
    fn roboclaw_corrupted_write_is_never_accepted(cmd in any_command(), flip in any::<usize>(), bit in 0u8..8) {
        prop_assume!(!cmd.is_read());
        let mut bytes = cmd.encode(0x80).unwrap();
        let i = 2 + flip % (bytes.len() - 2);
        bytes[i] ^= 1 << bit;
        let accepted = matches!(decode_packet(&bytes), Decoded::Packet { .. });
        prop_assert!(!accepted, "a single-bit error must be caught: {:?}", bytes);
    }

    #[test]
    fn roboclaw_decoder_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..40)) {
        let _ = decode_packet(&bytes);
    }

    #[test]
    fn roboclaw_parsers_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..60), address in any::<u8>()) {
        let _ = parse_ack(&bytes);
        let _ = parse_encoder_reply(address, Motor::M1, &bytes);
        let _ = parse_speed_reply(address, Motor::M2, &bytes);
        let _ = parse_battery_reply(address, &bytes);
        let _ = parse_firmware_reply(address, &bytes);
        let _ = rc::parse_read_reply(address, 16, &bytes, 5);
    }

    #[test]
    fn roboclaw_device_to_host_round_trip(count in any::<u32>(), status in any::<u8>(), speed in any::<i32>(), dv in any::<u16>(), text in "[ -~]{0,48}") {
        let e = encode_encoder_reply(0x85, Motor::M1, count, status);
        prop_assert_eq!(parse_encoder_reply(0x85, Motor::M1, &e), Ok(rc::EncoderReading { count, status }));
        let s = encode_speed_reply(0x85, Motor::M2, speed);
        prop_assert_eq!(parse_speed_reply(0x85, Motor::M2, &s), Ok(speed));
        prop_assert_eq!(parse_battery_reply(0x85, &encode_battery_reply(0x85, dv)), Ok(dv));
        prop_assert_eq!(parse_firmware_reply(0x85, &encode_firmware_reply(0x85, &text)), Ok(text.clone()));
    }

    #[test]
    fn duty_conversion_stays_in_range(d in -1.0f32..=1.0) {
        let raw = duty_to_raw(d).unwrap();
        prop_assert!((-32767..=32767).contains(&raw));
        prop_assert!(((raw as f32 / 32767.0) - d).abs() <= 0.5 / 32767.0 + 1e-6);
        let c = st::duty_command(1, d).unwrap();
        prop_assert!(c.value() <= 127);
    }

    #[test]
    fn sabertooth_round_trip(address in 128u8..=135, code_sel in 0usize..6, value in 0u8..=127) {
        let cmd = match code_sel {
            0 => st::Command::M1Forward(value),
            1 => st::Command::M1Backward(value),
            2 => st::Command::M2Forward(value),
            3 => st::Command::M2Backward(value),
            4 => st::Command::SerialTimeout(value),
            _ => st::Command::BaudRate(Baud::from_value(1 + value % 4).unwrap()),
        };
        let bytes = cmd.encode(address).unwrap();
        prop_assert_eq!(st::decode_packet(bytes), st::Decoded::Packet { address, command: cmd });
    }

    #[test]
    fn sabertooth_decoder_never_panics(p in any::<[u8; 4]>()) {
        let _ = st::decode_packet(p);
    }
}

#[test]
fn ack_constant() {
    assert_eq!(ACK, 0xFF);
}
