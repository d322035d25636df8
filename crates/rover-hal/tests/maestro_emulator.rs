//! The Maestro driver against its emulator over a real pseudo-terminal.

mod common;

use common::{Rig, SERVO_BAUD as BAUD, pose};
use rover_hal::emulator::maestro::{HISTORY, MaestroModel, MaestroModelConfig};
use rover_hal::emulator::{Emulator, Fault};
use rover_hal::servo::maestro::{
    Framing, Maestro, MaestroCommand, MaestroConfig, error_bits, us_to_quarters,
};
use rover_hal::servo::{ServoController, ServoTarget};
use rover_hal::{Error, Result};
use serialport::TTYPort;
use std::time::{Duration, Instant};

fn config() -> MaestroConfig {
    MaestroConfig {
        policy: common::SERVO_POLICY,
        ..MaestroConfig::new(common::servo_limits(), common::home16())
    }
}

/// A driver opened with `cfg` on an emulated Maestro set up by `model`, on a manual clock.
fn setup_with(
    model: MaestroModelConfig,
    cfg: MaestroConfig,
) -> Rig<MaestroModel, Maestro<TTYPort>> {
    common::on_manual_clock(MaestroModel::new(model), |port| {
        Maestro::open(port, BAUD, cfg)
    })
}

fn setup() -> Rig<MaestroModel, Maestro<TTYPort>> {
    setup_with(MaestroModelConfig::default(), config())
}

#[test]
fn sixteen_servos_arrive_together() -> Result<()> {
    let (emu, clock, mut drv) = setup();
    drv.send_home_pose()?;
    // A query orders us after the home pose on the wire.
    assert!(!drv.is_moving()?);
    let targets = pose(|c| 700 + 100 * u16::from(c));
    drv.group_move(&targets, Duration::from_millis(1000))?;
    assert!(drv.is_moving()?, "is-moving is true during the move");
    // Halfway in time, every channel is halfway (within one speed unit of rounding).
    clock.advance(Duration::from_millis(500));
    common::assert_halfway_from_home(&emu.with_model(|m| m.pulses_us()), &targets, 2);
    // Just before the end, every channel that has to travel is still moving.
    clock.advance(Duration::from_millis(480));
    for t in targets.iter().filter(|t| t.pulse_us.abs_diff(1500) >= 100) {
        assert_ne!(
            emu.with_model(|m| m.position_us(t.channel)),
            t.pulse_us,
            "channel {} arrived early",
            t.channel
        );
    }
    clock.advance(Duration::from_millis(20));
    assert!(!drv.is_moving()?, "is-moving is false at the end");
    let channels: Vec<u8> = (0..16).collect();
    let expected: Vec<u16> = targets.iter().map(|t| t.pulse_us).collect();
    assert_eq!(drv.positions(&channels)?, expected);
    // The targets went out as one set-multiple-targets command for channels 0-15.
    let last = emu.with_model(|m| {
        m.history()
            .iter()
            .rev()
            .find(|c| matches!(c, MaestroCommand::SetMultipleTargets { .. }))
            .cloned()
    });
    assert_eq!(
        last,
        Some(MaestroCommand::SetMultipleTargets {
            first_channel: 0,
            targets: targets.iter().map(|t| us_to_quarters(t.pulse_us)).collect(),
        })
    );
    Ok(())
}

#[test]
fn speeds_follow_the_documented_computation() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    drv.send_home_pose()?;
    // ch0: 1500 -> 2000 us = 2000 quarter-us in 500 ms -> 40 per 10 ms.
    // ch1: 1500 -> 1400 us = 400 quarter-us in 500 ms -> 8 per 10 ms.
    drv.group_move(
        &[
            ServoTarget {
                channel: 0,
                pulse_us: 2000,
            },
            ServoTarget {
                channel: 1,
                pulse_us: 1400,
            },
        ],
        Duration::from_millis(500),
    )?;
    assert!(drv.is_moving()?);
    let (s0, s1, a0) = emu.with_model(|m| {
        (
            m.channel(0).unwrap().speed,
            m.channel(1).unwrap().speed,
            m.channel(0).unwrap().acceleration,
        )
    });
    assert_eq!((s0, s1, a0), (40, 8, 0));
    Ok(())
}

#[test]
fn first_timed_move_from_off_sends_the_home_pose_first() -> Result<()> {
    let (emu, clock, mut drv) = setup();
    // Every channel is off after power-up: a timed move would jump, so home goes first.
    drv.group_move(
        &[ServoTarget {
            channel: 3,
            pulse_us: 2000,
        }],
        Duration::from_millis(1000),
    )?;
    assert!(drv.is_moving()?);
    let hist: Vec<MaestroCommand> = emu.with_model(|m| m.history().iter().cloned().collect());
    assert_eq!(
        &hist[..5],
        &[
            MaestroCommand::GetPosition { channel: 3 },
            MaestroCommand::SetSpeed {
                channel: 3,
                speed: 0
            },
            MaestroCommand::SetTarget {
                channel: 3,
                target: 6000
            },
            MaestroCommand::SetAcceleration {
                channel: 3,
                acceleration: 0
            },
            MaestroCommand::SetSpeed {
                channel: 3,
                speed: 20
            },
        ]
    );
    clock.advance(Duration::from_millis(500));
    assert_eq!(emu.with_model(|m| m.position_us(3)), 1750);
    Ok(())
}

#[test]
fn a_first_target_jumps_on_the_device_which_is_why_home_goes_first() -> Result<()> {
    let (_emu, _clock, mut drv) = setup();
    let raw = [
        MaestroCommand::SetSpeed {
            channel: 2,
            speed: 1,
        },
        MaestroCommand::SetTarget {
            channel: 2,
            target: 8000,
        },
    ];
    let mut bytes = Vec::new();
    for c in &raw {
        c.encode(Framing::COMPACT, &mut bytes)?;
    }
    drv.link_mut().send("raw", &bytes)?;
    assert_eq!(drv.positions(&[2])?, vec![2000]);
    Ok(())
}

#[test]
fn relax_turns_pulses_off() -> Result<()> {
    let (_emu, _clock, mut drv) = setup();
    drv.group_move(&pose(|_| 1500), Duration::ZERO)?;
    assert_eq!(drv.positions(&[4, 5])?, vec![1500, 1500]);
    drv.relax(&[4])?;
    assert_eq!(drv.positions(&[4, 5])?, vec![0, 1500]);
    assert!(matches!(
        drv.relax(&[20]),
        Err(Error::InvalidArgument { .. })
    ));
    Ok(())
}

#[test]
fn refused_moves_send_nothing() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    let mut bad = pose(|_| 1500);
    bad[9].pulse_us = 500;
    match drv.group_move(&bad, Duration::from_millis(100)) {
        Err(Error::OutOfLimits {
            channel: 9,
            pulse_us: 500,
            min_us: 600,
            max_us: 2400,
        }) => {}
        other => panic!("expected OutOfLimits on channel 9, got {other:?}"),
    }
    assert!(matches!(
        drv.group_move(
            &[ServoTarget {
                channel: 17,
                pulse_us: 1500
            }],
            Duration::ZERO
        ),
        Err(Error::OutOfLimits { channel: 17, .. })
    ));
    assert!(!drv.is_moving()?);
    // Only the moving-state query reached the device.
    assert_eq!(emu.stats().bytes_received, 1);
    Ok(())
}

#[test]
fn errors_are_readable_and_cleared() -> Result<()> {
    let (_emu, _clock, mut drv) = setup();
    assert_eq!(drv.errors()?, 0);
    // Channel 30 does not exist (a protocol error); a lone data byte too.
    drv.link_mut().send("raw", &[0x84, 30, 0x70, 0x2E, 0x05])?;
    assert_eq!(drv.errors()?, error_bits::SERIAL_PROTOCOL);
    assert_eq!(drv.errors()?, 0);
    Ok(())
}

#[test]
fn pololu_protocol_with_crc() -> Result<()> {
    let model = MaestroModelConfig {
        crc: true,
        device: 7,
        ..MaestroModelConfig::default()
    };
    let mut cfg = config();
    cfg.framing = Framing::pololu(7).with_crc();
    let (emu, clock, mut drv) = setup_with(model, cfg);
    assert_eq!(drv.link().device(), "Maestro #7");
    drv.send_home_pose()?;
    drv.group_move(&pose(|_| 2000), Duration::from_millis(200))?;
    // The reply orders the clock step after the move on the device.
    assert!(drv.is_moving()?);
    clock.advance(Duration::from_millis(200));
    assert!(!drv.is_moving()?);
    assert_eq!(drv.positions(&[0, 15])?, vec![2000, 2000]);
    assert_eq!(drv.errors()?, 0);
    // A corrupted CRC sets the CRC error bit, and the command is not executed.
    let mut bad = MaestroCommand::SetTarget {
        channel: 0,
        target: 4000,
    }
    .to_bytes(Framing::pololu(7).with_crc())?;
    if let Some(c) = bad.last_mut() {
        *c ^= 0x01;
    }
    drv.link_mut().send("raw", &bad)?;
    assert_eq!(drv.errors()?, error_bits::SERIAL_CRC);
    assert_eq!(drv.positions(&[0])?, vec![2000]);
    drop(emu);
    Ok(())
}

#[test]
fn another_device_number_is_ignored() {
    let mut cfg = config();
    cfg.framing = Framing::pololu(13);
    let (_emu, _clock, mut drv) = setup_with(MaestroModelConfig::default(), cfg);
    assert!(matches!(drv.is_moving(), Err(Error::Timeout { .. })));
}

#[test]
fn micro_maestro_gets_one_target_command_per_channel() -> Result<()> {
    let mut cfg = config();
    cfg.multiple_targets = false;
    let (emu, _clock, mut drv) = setup_with(MaestroModelConfig::default(), cfg);
    drv.group_move(&pose(|_| 1500)[..3], Duration::ZERO)?;
    assert!(!drv.is_moving()?);
    let targets = emu.with_model(|m| {
        m.history()
            .iter()
            .filter(|c| matches!(c, MaestroCommand::SetTarget { .. }))
            .count()
    });
    assert_eq!(targets, 3);
    Ok(())
}

// ------------------------------------------------------------------ faults

#[test]
fn no_reply_gives_a_timeout_within_the_bound() {
    let (emu, _clock, mut drv) = setup();
    emu.inject(Fault::DropReplies(10));
    let policy = drv.config().policy;
    assert_eq!(policy.retries + 1, 3);
    common::assert_times_out_within_the_bound(&policy, || drv.positions(&[0]));
    // A timed move needs positions: it fails the same way and sends no target.
    let before = emu.with_model(|m| m.history().len());
    assert!(matches!(
        drv.group_move(&pose(|_| 1500), Duration::from_millis(100)),
        Err(Error::Timeout { .. })
    ));
    let sent_targets = emu.with_model(|m| {
        m.history()
            .iter()
            .skip(before)
            .any(|c| !matches!(c, MaestroCommand::GetPosition { .. }))
    });
    assert!(!sent_targets);
}

#[test]
fn partial_and_late_replies_are_recovered_by_retries() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    drv.send_home_pose()?;
    emu.inject(Fault::Partial(1));
    assert_eq!(drv.positions(&[0])?, vec![1500]);
    emu.inject(Fault::Late {
        replies: 1,
        by: Duration::from_millis(150),
    });
    assert_eq!(drv.positions(&[0])?, vec![1500]);
    Ok(())
}

#[test]
fn garbage_gives_a_typed_error() {
    let (emu, _clock, mut drv) = setup();
    common::garbage_on_every_attempt(&emu, &[0x42]);
    let e = drv.is_moving().unwrap_err();
    assert!(
        matches!(&e, Error::BadReply { reason, .. } if reason.contains("42")),
        "{e}"
    );
    common::garbage_on_every_attempt(&emu, &[0xFF, 0xFF]);
    assert!(matches!(drv.positions(&[0]), Err(Error::BadReply { .. })));
    common::garbage_on_every_attempt(&emu, &[0x00, 0xF0]);
    assert!(matches!(drv.errors(), Err(Error::BadReply { .. })));
    assert!(!drv.is_moving().unwrap());
}

#[test]
fn disconnect_gives_disconnected_never_a_hang() {
    let (mut emu, _clock, mut drv) = setup();
    assert!(!drv.is_moving().unwrap());
    emu.disconnect();
    let t0 = Instant::now();
    let e = drv.errors().unwrap_err();
    assert!(matches!(e, Error::Disconnected { .. }), "{e}");
    let r = common::first_error_of_three(|| drv.group_move(&pose(|_| 1500), Duration::ZERO));
    assert!(matches!(r, Err(Error::Disconnected { .. })), "{r:?}");
    assert!(t0.elapsed() < Duration::from_secs(2));
}

#[test]
fn on_the_wall_clock_is_moving_goes_true_then_false_after_the_duration() -> Result<()> {
    let emu = Emulator::spawn(MaestroModel::default())?;
    let mut drv = Maestro::open(emu.port_name(), BAUD, config())?;
    drv.send_home_pose()?;
    let targets = pose(|c| 1000 + 50 * u16::from(c));
    let took =
        common::timed_move_on_the_wall_clock(&mut drv, &targets, Duration::from_millis(300))?;
    // Speeds are rounded up: at most one 10 ms unit early.
    assert!(took >= Duration::from_millis(250), "{took:?}");
    assert_eq!(drv.positions(&[0, 15])?, vec![1000, 1750]);
    Ok(())
}

// ------------------------------------------------------------------ command log

#[test]
fn command_log_keeps_the_newest_commands_within_its_bound_and_counts_the_rest() -> Result<()> {
    common::servo_log_keeps_the_last_ten_queries(
        MaestroModel::default(),
        HISTORY,
        |port| Maestro::open(port, BAUD, config()),
        |channel| MaestroCommand::GetPosition { channel },
    )?;
    Ok(())
}

#[test]
fn default_history_bound_holds_after_many_commands() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    let log = common::servo_log_stays_within(&emu, &mut drv, HISTORY)?;
    assert!(
        log.iter()
            .all(|c| matches!(c, MaestroCommand::GetMovingState))
    );
    Ok(())
}
