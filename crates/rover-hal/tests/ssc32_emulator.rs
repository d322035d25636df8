//! The SSC-32 driver against its emulator over a real pseudo-terminal.

mod common;

use common::{Rig, SERVO_BAUD as BAUD, pose};
use rover_hal::emulator::ssc32::{EMULATED_VERSION, HISTORY, Ssc32Emulator, Ssc32Model};
use rover_hal::emulator::{Emulator, Fault, LogLimit};
use rover_hal::servo::ssc32::{Ssc32, Ssc32Command, Ssc32Config, Ssc32Target};
use rover_hal::servo::{ServoController, ServoTarget};
use rover_hal::{Error, Result};
use serialport::TTYPort;
use std::time::{Duration, Instant};

fn config() -> Ssc32Config {
    Ssc32Config {
        policy: common::SERVO_POLICY,
        ..Ssc32Config::new(common::servo_limits(), common::home16())
    }
}

/// A driver opened with `cfg` on an emulated SSC-32, on a manual clock.
fn setup_with(cfg: Ssc32Config) -> Rig<Ssc32Model, Ssc32<TTYPort>> {
    common::on_manual_clock(Ssc32Model::new(), |port| Ssc32::open(port, BAUD, cfg))
}

fn setup() -> Rig<Ssc32Model, Ssc32<TTYPort>> {
    setup_with(config())
}

/// Waits (bounded) until the emulator has executed `n` commands: the SSC-32 answers no move.
fn wait_history(emu: &Ssc32Emulator, n: usize) {
    let executed = common::wait_until(emu, Duration::from_secs(5), |m| m.history().len() >= n);
    assert!(executed, "emulator got no command");
}

#[test]
fn first_timed_move_is_preceded_by_the_untimed_home_pose() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    assert!(!drv.is_known(0));
    let targets = pose(|c| 1000 + 50 * u16::from(c));
    drv.group_move(&targets, Duration::from_millis(800))?;
    wait_history(&emu, 2);
    let hist: Vec<Ssc32Command> = emu.with_model(|m| m.history().iter().cloned().collect());
    let expected_home = Ssc32Command::Move {
        targets: (0..16).map(|c| Ssc32Target::new(c, 1500)).collect(),
        time_ms: None,
    };
    assert_eq!(
        hist[0], expected_home,
        "the known pose comes first, untimed"
    );
    assert_eq!(
        hist[1],
        Ssc32Command::Move {
            targets: targets
                .iter()
                .map(|t| Ssc32Target::new(t.channel, t.pulse_us))
                .collect(),
            time_ms: Some(800),
        }
    );
    assert!((0..16).all(|c| drv.is_known(c)));
    // A second timed move goes out alone.
    drv.group_move(&pose(|_| 1500), Duration::from_millis(100))?;
    wait_history(&emu, 3);
    assert_eq!(emu.with_model(|m| m.history().len()), 3);
    Ok(())
}

#[test]
fn sixteen_servos_move_together_and_positions_read_back() -> Result<()> {
    let (emu, clock, mut drv) = setup();
    let targets = pose(|c| 1000 + 60 * u16::from(c));
    drv.group_move(&targets, Duration::from_millis(1000))?;
    wait_history(&emu, 2);
    assert!(drv.is_moving()?, "is-moving is true during the move");
    // Halfway: every servo is halfway from 1500 to its target.
    clock.advance(Duration::from_millis(500));
    common::assert_halfway_from_home(&emu.with_model(|m| m.pulses()), &targets, 1);
    assert!(drv.is_moving()?);
    clock.advance(Duration::from_millis(500));
    assert!(!drv.is_moving()?, "is-moving is false after T");
    let channels: Vec<u8> = (0..16).collect();
    let pos = drv.positions(&channels)?;
    let expected: Vec<u16> = targets.iter().map(|t| t.pulse_us).collect();
    assert_eq!(pos, expected);
    Ok(())
}

#[test]
fn a_first_command_jumps_on_the_board_which_is_why_home_goes_first() -> Result<()> {
    // Without the driver, a timed move on an unknown channel jumps (emulated behaviour).
    let (emu, _clock, mut drv) = setup();
    drv.link_mut().send("raw", b"#3P2000T5000\r")?;
    wait_history(&emu, 1);
    assert_eq!(emu.with_model(|m| m.pulse_us(3)), 2000);
    assert!(!emu.with_model(|m| m.is_moving()));
    Ok(())
}

#[test]
fn relax_turns_outputs_off_and_forgets_the_position() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    drv.send_home_pose()?;
    drv.relax(&[2, 5])?;
    wait_history(&emu, 2);
    assert_eq!(drv.positions(&[2, 5, 6])?, vec![0, 0, 1500]);
    assert!(!drv.is_known(2) && drv.is_known(6));
    // The next timed move re-sends the home pose of the relaxed channels only.
    drv.group_move(
        &[ServoTarget {
            channel: 2,
            pulse_us: 1800,
        }],
        Duration::from_millis(200),
    )?;
    wait_history(&emu, 5);
    let hist: Vec<Ssc32Command> = emu.with_model(|m| m.history().iter().cloned().collect());
    // home, relax, QP, then the known pose of the relaxed channels, then the move.
    assert_eq!(
        hist[3],
        Ssc32Command::Move {
            targets: vec![Ssc32Target::new(2, 1500), Ssc32Target::new(5, 1500)],
            time_ms: None
        }
    );
    Ok(())
}

#[test]
fn refused_moves_send_nothing() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    drv.send_home_pose()?;
    wait_history(&emu, 1);
    let before = emu.stats().bytes_received;
    let mut bad = pose(|_| 1500);
    bad[7].pulse_us = 2450; // limit is 2400
    match drv.group_move(&bad, Duration::from_millis(100)) {
        Err(Error::OutOfLimits { channel: 7, .. }) => {}
        other => panic!("expected OutOfLimits on channel 7, got {other:?}"),
    }
    // Channel 20 is disabled.
    assert!(matches!(
        drv.group_move(
            &[ServoTarget {
                channel: 20,
                pulse_us: 1500
            }],
            Duration::ZERO
        ),
        Err(Error::OutOfLimits { channel: 20, .. })
    ));
    // T above 65535 ms.
    assert!(matches!(
        drv.group_move(&pose(|_| 1500), Duration::from_secs(66)),
        Err(Error::InvalidArgument { .. })
    ));
    // A query proves the line is alive and in order; nothing else arrived.
    assert!(!drv.is_moving()?);
    assert_eq!(emu.stats().bytes_received, before + 2);
    Ok(())
}

#[test]
fn timed_move_on_an_unknown_channel_outside_the_home_pose_is_refused() -> Result<()> {
    let mut cfg = config();
    cfg.home.truncate(4);
    let (emu, _clock, mut drv) = setup_with(cfg);
    let e = drv
        .group_move(
            &[ServoTarget {
                channel: 9,
                pulse_us: 1500,
            }],
            Duration::from_millis(100),
        )
        .unwrap_err();
    assert!(
        matches!(&e, Error::InvalidArgument { reason, .. } if reason.contains("channel 9")),
        "{e}"
    );
    // An untimed move makes it known; then timed moves are fine.
    drv.group_move(
        &[ServoTarget {
            channel: 9,
            pulse_us: 1500,
        }],
        Duration::ZERO,
    )?;
    drv.group_move(
        &[ServoTarget {
            channel: 9,
            pulse_us: 1600,
        }],
        Duration::from_millis(100),
    )?;
    wait_history(&emu, 2);
    assert_eq!(emu.with_model(|m| m.history().len()), 2);
    Ok(())
}

#[test]
fn version_and_stop() -> Result<()> {
    let (emu, clock, mut drv) = setup();
    assert_eq!(drv.version()?, EMULATED_VERSION);
    drv.send_home_pose()?;
    drv.group_move(
        &[ServoTarget {
            channel: 1,
            pulse_us: 2000,
        }],
        Duration::from_millis(1000),
    )?;
    wait_history(&emu, 3);
    clock.advance(Duration::from_millis(250));
    drv.stop(1)?;
    wait_history(&emu, 4);
    clock.advance(Duration::from_millis(500));
    assert_eq!(drv.positions(&[1])?, vec![1620]); // 1625 us, reported in 10 us steps
    assert!(!drv.is_moving()?);
    Ok(())
}

#[test]
fn bad_lines_get_no_reply_and_are_ignored() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    drv.link_mut().send("raw", b"HELLO\r#99P1500\r")?;
    assert!(!drv.is_moving()?);
    assert_eq!(emu.with_model(|m| m.ignored_lines()), 2);
    assert_eq!(emu.stats().bytes_sent, 1);
    Ok(())
}

#[test]
fn board_clamps_out_of_range_pulses() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    drv.link_mut().send("raw", b"#0P3000#1P100\r")?;
    assert_eq!(drv.positions(&[0, 1])?, vec![2500, 500]);
    drop(emu);
    Ok(())
}

// ------------------------------------------------------------------ faults

#[test]
fn no_reply_gives_a_timeout_within_the_bound() {
    let (emu, _clock, mut drv) = setup();
    emu.inject(Fault::DropReplies(10));
    let policy = drv.config().policy;
    assert_eq!(policy.retries + 1, 3);
    common::assert_times_out_within_the_bound(&policy, || drv.is_moving());
    let t0 = Instant::now();
    assert!(matches!(drv.version(), Err(Error::Timeout { .. })));
    assert!(matches!(drv.positions(&[0]), Err(Error::Timeout { .. })));
    assert!(t0.elapsed() <= common::retries_bound(&policy) * 2);
}

#[test]
fn one_dropped_reply_is_recovered_by_a_retry() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    emu.inject(Fault::DropReplies(1));
    assert!(!drv.is_moving()?);
    emu.inject(Fault::Late {
        replies: 1,
        by: Duration::from_millis(150),
    });
    assert!(!drv.is_moving()?);
    Ok(())
}

#[test]
fn garbage_gives_a_typed_error_after_the_retries() {
    let (emu, _clock, mut drv) = setup();
    common::garbage_on_every_attempt(&emu, b"x");
    let e = drv.is_moving().unwrap_err();
    assert!(
        matches!(&e, Error::BadReply { reason, .. } if reason.contains("78")),
        "{e}"
    );
    // Garbage in a QP reply (a byte no channel can report).
    common::garbage_on_every_attempt(&emu, &[7]);
    assert!(matches!(drv.positions(&[0]), Err(Error::BadReply { .. })));
    // Garbage in the version text.
    common::garbage_on_every_attempt(&emu, &[0xFF, 0xFE, b'\r']);
    assert!(matches!(drv.version(), Err(Error::BadReply { .. })));
    // And the line recovers.
    assert!(!drv.is_moving().unwrap());
}

#[test]
fn disconnect_gives_disconnected_never_a_hang() {
    let (mut emu, _clock, mut drv) = setup();
    drv.send_home_pose().unwrap();
    wait_history(&emu, 1);
    emu.disconnect();
    let t0 = Instant::now();
    let q = drv.is_moving().unwrap_err();
    assert!(matches!(q, Error::Disconnected { .. }), "{q}");
    // Writes fail too (possibly after the kernel buffer takes the first one).
    let moved = common::first_error_of_three(|| {
        drv.group_move(&pose(|_| 1500), Duration::from_millis(100))
    });
    assert!(
        matches!(moved, Err(Error::Disconnected { .. })),
        "{moved:?}"
    );
    assert!(t0.elapsed() < Duration::from_secs(2));
    assert!(!emu.is_connected());
}

#[test]
fn on_the_wall_clock_is_moving_goes_true_then_false_after_t() -> Result<()> {
    let emu = Emulator::spawn(Ssc32Model::new())?;
    let mut drv = Ssc32::open(emu.port_name(), BAUD, config())?;
    drv.send_home_pose()?;
    let took = common::timed_move_on_the_wall_clock(
        &mut drv,
        &pose(|_| 1800),
        Duration::from_millis(300),
    )?;
    // The board cannot finish before T.
    assert!(took >= Duration::from_millis(290), "{took:?}");
    assert_eq!(drv.positions(&[0, 15])?, vec![1800, 1800]);
    Ok(())
}

// ------------------------------------------------------------------ command log

#[test]
fn command_log_keeps_the_newest_commands_within_its_bound_and_counts_the_rest() -> Result<()> {
    let (emu, mut drv, first) = common::servo_log_keeps_the_last_ten_queries(
        Ssc32Model::new(),
        HISTORY,
        |port| Ssc32::open(port, BAUD, config()),
        |channel| Ssc32Command::QueryPulse(vec![channel]),
    )?;
    let n = HISTORY as u64 + 50;
    // Unbounded from now on: every later command is kept, none dropped.
    emu.with_model(|m| m.set_log_limit(LogLimit::Unbounded));
    for i in 0..n {
        drv.positions(&[(i % 16) as u8])?;
    }
    let log = common::log_of(&emu);
    assert_eq!(log.len() as u64, 10 + n);
    assert_eq!(log.dropped(), first.dropped());
    Ok(())
}

#[test]
fn default_history_bound_holds_after_many_commands() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    common::servo_log_stays_within(&emu, &mut drv, HISTORY)?;
    Ok(())
}
