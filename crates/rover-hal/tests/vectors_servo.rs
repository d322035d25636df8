//! Byte-exact vectors of the servo protocols (PROTOCOLS.md, the SSC-32U user guide and the
//! Maestro user's guide), and parsers that never panic.

use proptest::prelude::*;
use rover_hal::Error;
use rover_hal::emulator::maestro::{MaestroModel, MaestroModelConfig};
use rover_hal::emulator::{DeviceModel, ModelContext};
use rover_hal::servo::maestro::{
    self, Decoded, Framing, MaestroCommand, crc7, quarters_to_us, us_to_quarters,
};
use rover_hal::servo::ssc32::{self, Ssc32Command, Ssc32Target};
use std::time::Duration;

// ---------------------------------------------------------------- Maestro

#[test]
fn maestro_set_target_ch0_1500us() {
    let cmd = MaestroCommand::SetTarget {
        channel: 0,
        target: us_to_quarters(1500),
    };
    assert_eq!(
        cmd.to_bytes(Framing::COMPACT).unwrap(),
        [0x84, 0x00, 0x70, 0x2E]
    );
}

#[test]
fn maestro_set_target_ch2_2500us() {
    let cmd = MaestroCommand::SetTarget {
        channel: 2,
        target: us_to_quarters(2500),
    };
    assert_eq!(
        cmd.to_bytes(Framing::COMPACT).unwrap(),
        [0x84, 0x02, 0x10, 0x4E]
    );
}

#[test]
fn maestro_pololu_protocol_device12_ch0_1500us() {
    let cmd = MaestroCommand::SetTarget {
        channel: 0,
        target: 6000,
    };
    assert_eq!(
        cmd.to_bytes(Framing::pololu(12)).unwrap(),
        [0xAA, 0x0C, 0x04, 0x00, 0x70, 0x2E]
    );
}

#[test]
fn maestro_speed_ch5_140() {
    let cmd = MaestroCommand::SetSpeed {
        channel: 5,
        speed: 140,
    };
    assert_eq!(
        cmd.to_bytes(Framing::COMPACT).unwrap(),
        [0x87, 0x05, 0x0C, 0x01]
    );
}

#[test]
fn maestro_crc7_vector() {
    assert_eq!(crc7(&[0x83, 0x01]), 0x17);
    assert_eq!(crc7(&[]), 0);
}

#[test]
fn maestro_crc_is_appended_over_the_whole_packet() {
    let cmd = MaestroCommand::SetTarget {
        channel: 0,
        target: 6000,
    };
    let b = cmd.to_bytes(Framing::COMPACT.with_crc()).unwrap();
    assert_eq!(&b[..4], &[0x84, 0x00, 0x70, 0x2E]);
    assert_eq!(b.len(), 5);
    assert_eq!(b[4], crc7(&[0x84, 0x00, 0x70, 0x2E]));
    let p = cmd.to_bytes(Framing::pololu(12).with_crc()).unwrap();
    assert_eq!(p[6], crc7(&p[..6]));
    // The CRC makes the whole packet's CRC zero, the usual check.
    assert_eq!(crc7(&b), 0);
    assert_eq!(crc7(&p), 0);
}

/// Pololu's own CRC examples: the Maestro user's guide (section 5.d) turns `0x83, 0x01` into
/// `0x83, 0x01, 0x17`; Pololu support (forum.pololu.com, "CRC-7 usage on Maestro and Python
/// 2.x") confirms that in the Pololu protocol the CRC covers the whole packet, `0xAA` and the
/// device number included: get position of channel 0 on device 1 is `AA 01 10 00 6B`.
#[test]
fn maestro_crc_matches_pololus_examples() {
    assert_eq!(crc7(&[0xAA, 0x01, 0x10, 0x00]), 0x6B);
    let get = MaestroCommand::GetPosition { channel: 0 };
    assert_eq!(
        get.to_bytes(Framing::pololu(1).with_crc()).unwrap(),
        [0xAA, 0x01, 0x10, 0x00, 0x6B]
    );
    assert_eq!(
        MaestroCommand::decode(&[0xAA, 0x01, 0x10, 0x00, 0x6B], true, 1),
        Decoded::Command {
            command: get.clone(),
            device: Some(1),
            len: 5
        }
    );
    // A CRC over the command alone (without 0xAA and the device) is refused, as the device
    // refuses it.
    let command_only = crc7(&[0x10, 0x00]);
    assert_ne!(command_only, 0x6B);
    assert_eq!(
        MaestroCommand::decode(&[0xAA, 0x01, 0x10, 0x00, command_only], true, 1),
        Decoded::BadCrc { len: 5 }
    );
}

/// "The Maestro does not append a CRC byte to the data it transmits in response to serial
/// commands" (Maestro user's guide, section 5.d): with CRC on, a reply is the bare data.
#[test]
fn maestro_replies_carry_no_crc_in_crc_mode() {
    let mut model = MaestroModel::new(MaestroModelConfig {
        crc: true,
        ..MaestroModelConfig::default()
    });
    let ctx = ModelContext {
        now: Duration::ZERO,
        gap: None,
    };
    let mut replies = Vec::new();
    let set = MaestroCommand::SetTarget {
        channel: 0,
        target: 6000,
    };
    model.on_bytes(
        &set.to_bytes(Framing::COMPACT.with_crc()).unwrap(),
        &ctx,
        &mut replies,
    );
    assert!(replies.is_empty(), "a set target has no reply");
    let get = MaestroCommand::GetPosition { channel: 0 };
    model.on_bytes(
        &get.to_bytes(Framing::pololu(12).with_crc()).unwrap(),
        &ctx,
        &mut replies,
    );
    // 6000 quarter-us = 0x1770, little-endian, and nothing after it.
    assert_eq!(replies, vec![vec![0x70, 0x17]]);
    assert_eq!(get.reply_len(), 2);
    assert_eq!(maestro::decode_u16_le(&replies[0]).unwrap(), 6000);
    replies.clear();
    model.on_bytes(
        &MaestroCommand::GetErrors
            .to_bytes(Framing::COMPACT.with_crc())
            .unwrap(),
        &ctx,
        &mut replies,
    );
    assert_eq!(replies, vec![vec![0x00, 0x00]], "no error, and no CRC");
}

#[test]
fn maestro_acceleration_position_moving_errors_home() {
    let c = Framing::COMPACT;
    let acc = MaestroCommand::SetAcceleration {
        channel: 1,
        acceleration: 4,
    };
    assert_eq!(acc.to_bytes(c).unwrap(), [0x89, 0x01, 0x04, 0x00]);
    assert_eq!(
        MaestroCommand::GetPosition { channel: 3 }
            .to_bytes(c)
            .unwrap(),
        [0x90, 0x03]
    );
    assert_eq!(MaestroCommand::GetMovingState.to_bytes(c).unwrap(), [0x93]);
    assert_eq!(MaestroCommand::GetErrors.to_bytes(c).unwrap(), [0xA1]);
    assert_eq!(MaestroCommand::GoHome.to_bytes(c).unwrap(), [0xA2]);
    // Pololu protocol clears the command's top bit.
    assert_eq!(
        MaestroCommand::GetErrors
            .to_bytes(Framing::pololu(12))
            .unwrap(),
        [0xAA, 0x0C, 0x21]
    );
}

#[test]
fn maestro_set_multiple_targets_layout() {
    // Layout: 9F, count, first channel, then lo/hi per target for channels 3 and 4
    // (1500 us = 6000 = 70 2E; 1000 us = 4000 = 20 1F).
    let cmd = MaestroCommand::SetMultipleTargets {
        first_channel: 3,
        targets: vec![6000, 4000],
    };
    assert_eq!(
        cmd.to_bytes(Framing::COMPACT).unwrap(),
        [0x9F, 0x02, 0x03, 0x70, 0x2E, 0x20, 0x1F]
    );
}

#[test]
fn maestro_replies_are_little_endian() {
    // 1500 us = 6000 quarter-us = 0x1770 -> 70 17.
    assert_eq!(maestro::decode_u16_le(&[0x70, 0x17]).unwrap(), 6000);
    assert_eq!(quarters_to_us(6000), 1500);
    assert!(maestro::decode_u16_le(&[0x70]).is_err());
    assert!(!maestro::decode_moving(0).unwrap());
    assert!(maestro::decode_moving(1).unwrap());
    assert!(maestro::decode_moving(7).is_err());
}

#[test]
fn maestro_refuses_out_of_range_arguments_and_writes_nothing() {
    let mut out = vec![0x55];
    let bad = [
        MaestroCommand::SetTarget {
            channel: 24,
            target: 6000,
        },
        MaestroCommand::SetTarget {
            channel: 0,
            target: 0x4000,
        },
        MaestroCommand::SetAcceleration {
            channel: 0,
            acceleration: 256,
        },
        MaestroCommand::SetMultipleTargets {
            first_channel: 20,
            targets: vec![6000; 5],
        },
        MaestroCommand::SetMultipleTargets {
            first_channel: 0,
            targets: vec![],
        },
    ];
    for cmd in bad {
        let e = cmd.encode(Framing::COMPACT, &mut out).unwrap_err();
        assert!(matches!(e, Error::InvalidArgument { .. }), "{e}");
    }
    assert!(
        MaestroCommand::GoHome
            .encode(Framing::pololu(128), &mut out)
            .is_err()
    );
    assert_eq!(out, [0x55]);
}

#[test]
fn maestro_decode_round_trips_and_flags_errors() {
    let cmd = MaestroCommand::SetSpeed {
        channel: 5,
        speed: 140,
    };
    let d = MaestroCommand::decode(&[0x87, 0x05, 0x0C, 0x01, 0x93], false, 12);
    assert_eq!(
        d,
        Decoded::Command {
            command: cmd.clone(),
            device: None,
            len: 4
        }
    );
    assert_eq!(
        MaestroCommand::decode(&[0x87, 0x05], false, 12),
        Decoded::Incomplete
    );
    // A byte with the top bit set in a data position: protocol error, restart there.
    assert_eq!(
        MaestroCommand::decode(&[0x87, 0x05, 0x93], false, 12),
        Decoded::Invalid { len: 2 }
    );
    // Other device in the Pololu protocol.
    let p = cmd.to_bytes(Framing::pololu(13)).unwrap();
    assert_eq!(
        MaestroCommand::decode(&p, false, 12),
        Decoded::ForOtherDevice { len: 6 }
    );
    // Bad CRC.
    let mut c = cmd.to_bytes(Framing::COMPACT.with_crc()).unwrap();
    assert!(matches!(
        MaestroCommand::decode(&c, true, 12),
        Decoded::Command { len: 5, .. }
    ));
    c[4] ^= 0x01;
    assert_eq!(
        MaestroCommand::decode(&c, true, 12),
        Decoded::BadCrc { len: 5 }
    );
    // Unknown command byte.
    assert_eq!(
        MaestroCommand::decode(&[0xC0], false, 12),
        Decoded::Invalid { len: 1 }
    );
}

// ---------------------------------------------------------------- SSC-32

#[test]
fn ssc32_query_pulse_ch0_is_qp0_and_0x96_is_1500us() {
    assert_eq!(
        Ssc32Command::QueryPulse(vec![0]).to_bytes().unwrap(),
        b"QP0\r"
    );
    assert_eq!(ssc32::decode_pulse(0x96), 1500);
    assert_eq!(ssc32::encode_pulse(1500), 0x96);
}

#[test]
fn ssc32_sixteen_servo_pose_is_one_line() {
    let targets: Vec<_> = (0..16).map(|c| Ssc32Target::new(c, 1500)).collect();
    let line = Ssc32Command::Move {
        targets,
        time_ms: Some(500),
    }
    .to_bytes()
    .unwrap();
    let expected: String = (0..16).map(|c| format!("#{c}P1500")).collect::<String>() + "T500\r";
    assert_eq!(line, expected.as_bytes());
    assert_eq!(line.iter().filter(|b| **b == b'\r').count(), 1);
}

#[test]
fn ssc32_manual_examples() {
    // User guide: "#5P1600S750<cr>", "#5P1500#10P750T2500<cr>", "Q<cr>", "VER<cr>".
    let m = Ssc32Command::Move {
        targets: vec![Ssc32Target {
            channel: 5,
            pulse_us: 1600,
            speed_us_per_s: Some(750),
        }],
        time_ms: None,
    };
    assert_eq!(m.to_bytes().unwrap(), b"#5P1600S750\r");
    let g = Ssc32Command::Move {
        targets: vec![Ssc32Target::new(5, 1500), Ssc32Target::new(10, 750)],
        time_ms: Some(2500),
    };
    assert_eq!(g.to_bytes().unwrap(), b"#5P1500#10P750T2500\r");
    assert_eq!(Ssc32Command::QueryMoving.to_bytes().unwrap(), b"Q\r");
    assert_eq!(Ssc32Command::Version.to_bytes().unwrap(), b"VER\r");
    assert_eq!(Ssc32Command::Stop(4).to_bytes().unwrap(), b"STOP 4\r");
    assert_eq!(
        Ssc32Command::relax(&[0, 3]).to_bytes().unwrap(),
        b"#0P0#3P0\r"
    );
    assert_eq!(
        Ssc32Command::QueryPulse(vec![0, 1, 2]).to_bytes().unwrap(),
        b"QP0 QP1 QP2\r"
    );
    assert!(ssc32::decode_moving(b'+').unwrap());
    assert!(!ssc32::decode_moving(b'.').unwrap());
    assert!(ssc32::decode_moving(b'x').is_err());
}

#[test]
fn ssc32_refuses_bad_arguments_and_writes_nothing() {
    let mut out = b"x".to_vec();
    let bad = [
        Ssc32Command::Move {
            targets: vec![Ssc32Target::new(32, 1500)],
            time_ms: None,
        },
        Ssc32Command::Move {
            targets: vec![Ssc32Target::new(0, 2501)],
            time_ms: None,
        },
        Ssc32Command::Move {
            targets: vec![Ssc32Target::new(0, 499)],
            time_ms: None,
        },
        Ssc32Command::Move {
            targets: vec![Ssc32Target::new(1, 1500), Ssc32Target::new(1, 1600)],
            time_ms: None,
        },
        Ssc32Command::Move {
            targets: vec![],
            time_ms: Some(10),
        },
        Ssc32Command::QueryPulse(vec![]),
        Ssc32Command::Stop(40),
    ];
    for cmd in bad {
        assert!(matches!(
            cmd.encode(&mut out),
            Err(Error::InvalidArgument { .. })
        ));
    }
    assert_eq!(out, b"x");
}

#[test]
fn ssc32_parse_accepts_spaces_and_lower_case_and_keeps_raw_pulses() {
    let c = Ssc32Command::parse(b"#0 p 3000 s100 #1P0 t 20\r").unwrap();
    assert_eq!(
        c,
        Ssc32Command::Move {
            targets: vec![
                Ssc32Target {
                    channel: 0,
                    pulse_us: 3000,
                    speed_us_per_s: Some(100)
                },
                Ssc32Target::new(1, 0)
            ],
            time_ms: Some(20)
        }
    );
    assert_eq!(
        Ssc32Command::parse(b"QP 5").unwrap(),
        Ssc32Command::QueryPulse(vec![5])
    );
    assert_eq!(
        Ssc32Command::parse(b"STOP 7").unwrap(),
        Ssc32Command::Stop(7)
    );
    for bad in [
        &b""[..],
        b"#",
        b"#0",
        b"#0P",
        b"#32P1500",
        b"#0P1500T",
        b"#0P1500T10#1P1500",
        b"#0P99999999",
        b"T100",
        b"QX",
        b"VERSION",
        b"HELLO",
    ] {
        assert!(Ssc32Command::parse(bad).is_err(), "{bad:?}");
    }
}

#[test]
fn ssc32_version_text() {
    assert_eq!(
        ssc32::decode_version(b"SSC32-V2.50USB\r").unwrap(),
        "SSC32-V2.50USB"
    );
    assert!(ssc32::decode_version(b"\x00\xff\r").is_err());
    assert!(ssc32::decode_version(b"\r").is_err());
}

// ---------------------------------------------------------------- properties

fn arb_ssc32() -> impl Strategy<Value = Ssc32Command> {
    let target = (
        0u8..32,
        prop_oneof![Just(0u16), 500u16..=2500],
        prop::option::of(1u16..),
    )
        .prop_map(|(channel, pulse_us, speed_us_per_s)| Ssc32Target {
            channel,
            pulse_us,
            speed_us_per_s,
        });
    prop_oneof![
        (
            prop::collection::vec(target, 1..20),
            prop::option::of(any::<u16>())
        )
            .prop_map(|(mut targets, time_ms)| {
                let mut seen = [false; 32];
                targets.retain(|t| !std::mem::replace(&mut seen[t.channel as usize], true));
                Ssc32Command::Move { targets, time_ms }
            }),
        Just(Ssc32Command::QueryMoving),
        prop::collection::vec(0u8..32, 1..8).prop_map(Ssc32Command::QueryPulse),
        (0u8..32).prop_map(Ssc32Command::Stop),
        Just(Ssc32Command::Version),
    ]
}

fn arb_maestro() -> impl Strategy<Value = MaestroCommand> {
    prop_oneof![
        (0u8..24, 0u16..=0x3FFF)
            .prop_map(|(channel, target)| MaestroCommand::SetTarget { channel, target }),
        (0u8..24, prop::collection::vec(0u16..=0x3FFF, 1..24)).prop_map(|(c, mut t)| {
            t.truncate(24 - c as usize);
            MaestroCommand::SetMultipleTargets {
                first_channel: c,
                targets: t,
            }
        }),
        (0u8..24, 0u16..=0x3FFF)
            .prop_map(|(channel, speed)| MaestroCommand::SetSpeed { channel, speed }),
        (0u8..24, 0u16..=255).prop_map(|(channel, acceleration)| {
            MaestroCommand::SetAcceleration {
                channel,
                acceleration,
            }
        }),
        (0u8..24).prop_map(|channel| MaestroCommand::GetPosition { channel }),
        Just(MaestroCommand::GetMovingState),
        Just(MaestroCommand::GetErrors),
        Just(MaestroCommand::GoHome),
    ]
}

fn arb_framing() -> impl Strategy<Value = Framing> {
    (prop::option::of(0u8..128), any::<bool>()).prop_map(|(dev, crc)| Framing {
        protocol: dev.map_or(maestro::Protocol::Compact, |device| {
            maestro::Protocol::Pololu { device }
        }),
        crc,
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn ssc32_parse_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..64)) {
        let _ = Ssc32Command::parse(&bytes);
        let _ = ssc32::decode_version(&bytes);
        let mut out = vec![0; bytes.len()];
        prop_assert!(ssc32::decode_pulses(&bytes, &mut out).is_ok());
    }

    #[test]
    fn ssc32_parse_of_encode_round_trips(cmd in arb_ssc32()) {
        let bytes = cmd.to_bytes().unwrap();
        prop_assert_eq!(bytes.last(), Some(&b'\r'));
        prop_assert_eq!(Ssc32Command::parse(&bytes).unwrap(), cmd);
    }

    #[test]
    fn maestro_decode_never_panics(
        bytes in prop::collection::vec(any::<u8>(), 0..64),
        crc in any::<bool>(),
    ) {
        // Walk the whole stream like the device does.
        let mut rest = &bytes[..];
        loop {
            let n = match MaestroCommand::decode(rest, crc, 12) {
                Decoded::Incomplete => break,
                Decoded::Command { len, .. }
                | Decoded::ForOtherDevice { len }
                | Decoded::BadCrc { len }
                | Decoded::Invalid { len } => len,
            };
            prop_assert!(n >= 1 && n <= rest.len());
            rest = &rest[n..];
        }
        let _ = maestro::decode_u16_le(&bytes);
    }

    #[test]
    fn maestro_decode_of_encode_round_trips(cmd in arb_maestro(), framing in arb_framing()) {
        let bytes = cmd.to_bytes(framing).unwrap();
        let device = match framing.protocol {
            maestro::Protocol::Pololu { device } => Some(device),
            maestro::Protocol::Compact => None,
        };
        prop_assert_eq!(
            MaestroCommand::decode(&bytes, framing.crc, device.unwrap_or(12)),
            Decoded::Command { command: cmd, device, len: bytes.len() }
        );
        // Every prefix is incomplete, never an error.
        for k in 0..bytes.len() {
            prop_assert_eq!(
                MaestroCommand::decode(&bytes[..k], framing.crc, 12),
                Decoded::Incomplete
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// The device models (the emulators' logic) never panic on arbitrary bytes and times.
    #[test]
    fn device_models_never_panic(
        chunks in prop::collection::vec(
            (prop::collection::vec(any::<u8>(), 0..32), 0u64..5000), 0..8),
        crc in any::<bool>(),
    ) {
        use rover_hal::emulator::maestro::{MaestroModel, MaestroModelConfig};
        use rover_hal::emulator::ssc32::Ssc32Model;
        use rover_hal::emulator::{DeviceModel, ModelContext};
        use std::time::Duration;
        let mut s = Ssc32Model::new();
        let mut m = MaestroModel::new(MaestroModelConfig { crc, ..Default::default() });
        let mut t = Duration::ZERO;
        let mut replies = Vec::new();
        for (bytes, dt) in &chunks {
            t += Duration::from_millis(*dt);
            let ctx = ModelContext { now: t, gap: None };
            s.on_bytes(bytes, &ctx, &mut replies);
            m.on_bytes(bytes, &ctx, &mut replies);
            s.advance(t);
            m.advance(t);
            // Pulses stay on the board's range (or off).
            prop_assert!(s.pulses().iter().all(|p| *p == 0 || (500..=2500).contains(p)));
            prop_assert!(m.pulses_us().iter().all(|p| *p == 0 || (500..=2500).contains(p)));
        }
    }
}
