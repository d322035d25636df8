//! The SSC-32 driver against its emulator over a real pseudo-terminal.

use rover_hal::emulator::ssc32::{EMULATED_VERSION, HISTORY, Ssc32Emulator, Ssc32Model};
use rover_hal::emulator::{Emulator, Fault, LogLimit, ManualClock, SharedClock};
use rover_hal::limits::{ChannelLimits, ServoLimits};
use rover_hal::servo::ssc32::{Ssc32, Ssc32Command, Ssc32Config, Ssc32Target};
use rover_hal::servo::{ServoController, ServoTarget};
use rover_hal::transport::{RequestPolicy, Retry};
use rover_hal::{Error, Result};
use serialport::TTYPort;
use std::sync::Arc;
use std::time::{Duration, Instant};

const BAUD: u32 = 115_200;

fn home16() -> Vec<ServoTarget> {
    (0..16)
        .map(|channel| ServoTarget {
            channel,
            pulse_us: 1500,
        })
        .collect()
}

fn config() -> Ssc32Config {
    let limits = ServoLimits::uniform(16, ChannelLimits::new(600, 2400).unwrap()).unwrap();
    let mut c = Ssc32Config::new(limits, home16());
    c.policy = RequestPolicy {
        deadline: Duration::from_millis(250),
        retries: 2,
        resync_quiet: Duration::from_millis(5),
    };
    c
}

fn setup() -> (Ssc32Emulator, Arc<ManualClock>, Ssc32<TTYPort>) {
    let clock = Arc::new(ManualClock::new());
    let shared: SharedClock = clock.clone();
    let emu = Emulator::spawn_with_clock(Ssc32Model::new(), shared).unwrap();
    let drv = Ssc32::open(emu.port_name(), BAUD, config()).unwrap();
    (emu, clock, drv)
}

/// Waits (bounded) until the emulator has executed `n` commands.
fn wait_history(emu: &Ssc32Emulator, n: usize) {
    let t0 = Instant::now();
    while emu.with_model(|m| m.history().len()) < n {
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "emulator got no command"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn pose(pulse: impl Fn(u8) -> u16) -> Vec<ServoTarget> {
    (0..16)
        .map(|channel| ServoTarget {
            channel,
            pulse_us: pulse(channel),
        })
        .collect()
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
    let half = emu.with_model(|m| m.pulses());
    for t in &targets {
        let expected = (1500 + t.pulse_us) / 2;
        let got = half[t.channel as usize];
        assert!(
            got.abs_diff(expected) <= 1,
            "channel {}: {got} us at half time, expected {expected}",
            t.channel
        );
    }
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
    let clock: SharedClock = Arc::new(ManualClock::new());
    let emu = Emulator::spawn_with_clock(Ssc32Model::new(), clock).unwrap();
    let mut cfg = config();
    cfg.home.truncate(4);
    let mut drv = Ssc32::open(emu.port_name(), BAUD, cfg)?;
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

fn bound(policy: &RequestPolicy) -> Duration {
    policy.worst_case(Retry::Allowed) + Duration::from_millis(500)
}

#[test]
fn no_reply_gives_a_timeout_within_the_bound() {
    let (emu, _clock, mut drv) = setup();
    emu.inject(Fault::DropReplies(10));
    let t0 = Instant::now();
    let e = drv.is_moving().unwrap_err();
    assert!(
        matches!(e, Error::Timeout { attempts: 3, .. }),
        "expected a timeout after 3 attempts, got {e}"
    );
    assert!(
        t0.elapsed() <= bound(&drv.config().policy),
        "{:?}",
        t0.elapsed()
    );
    let t0 = Instant::now();
    assert!(matches!(drv.version(), Err(Error::Timeout { .. })));
    assert!(matches!(drv.positions(&[0]), Err(Error::Timeout { .. })));
    assert!(t0.elapsed() <= bound(&drv.config().policy) * 2);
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
    for _ in 0..3 {
        emu.inject(Fault::Garbage(b"x".to_vec()));
    }
    let e = drv.is_moving().unwrap_err();
    assert!(
        matches!(&e, Error::BadReply { reason, .. } if reason.contains("78")),
        "{e}"
    );
    // Garbage in a QP reply (a byte no channel can report).
    for _ in 0..3 {
        emu.inject(Fault::Garbage(vec![7]));
    }
    assert!(matches!(drv.positions(&[0]), Err(Error::BadReply { .. })));
    // Garbage in the version text.
    for _ in 0..3 {
        emu.inject(Fault::Garbage(vec![0xFF, 0xFE, b'\r']));
    }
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
    let mut moved = Ok(());
    for _ in 0..3 {
        moved = drv.group_move(&pose(|_| 1500), Duration::from_millis(100));
        if moved.is_err() {
            break;
        }
    }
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
    let t0 = Instant::now();
    drv.group_move(&pose(|_| 1800), Duration::from_millis(300))?;
    assert!(drv.is_moving()?);
    while drv.is_moving()? {
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the move never ended"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // The board cannot finish before T.
    assert!(
        t0.elapsed() >= Duration::from_millis(290),
        "{:?}",
        t0.elapsed()
    );
    assert_eq!(drv.positions(&[0, 15])?, vec![1800, 1800]);
    Ok(())
}

// ------------------------------------------------------------------ command log

#[test]
fn command_log_keeps_the_newest_commands_within_its_bound_and_counts_the_rest() -> Result<()> {
    assert_eq!(
        Ssc32Model::new().history().limit(),
        LogLimit::Latest(HISTORY)
    );
    let clock = Arc::new(ManualClock::new());
    let model = Ssc32Model::new().with_log_limit(LogLimit::Latest(10));
    let emu = Emulator::spawn_with_clock(model, clock).unwrap();
    let mut drv = Ssc32::open(emu.port_name(), BAUD, config())?;
    let before = emu.with_model(|m| m.history().received());
    // One pulse query per channel in turn: each is answered, so each has been taken in.
    let n = HISTORY as u64 + 50;
    for i in 0..n {
        drv.positions(&[(i % 16) as u8])?;
    }
    let log = emu.with_model(|m| m.history().clone());
    assert_eq!(log.len(), 10);
    assert_eq!(log.received(), before + n);
    assert_eq!(log.dropped(), before + n - 10);
    let expected: Vec<Ssc32Command> = (n - 10..n)
        .map(|i| Ssc32Command::QueryPulse(vec![(i % 16) as u8]))
        .collect();
    assert_eq!(log.to_vec(), expected, "the newest 10, oldest first");
    // Unbounded from now on: every later command is kept, none dropped.
    emu.with_model(|m| m.set_log_limit(LogLimit::Unbounded));
    for i in 0..n {
        drv.positions(&[(i % 16) as u8])?;
    }
    let log = emu.with_model(|m| m.history().clone());
    assert_eq!(log.len() as u64, 10 + n);
    assert_eq!(log.dropped(), before + n - 10);
    Ok(())
}

#[test]
fn default_history_bound_holds_after_many_commands() -> Result<()> {
    let (emu, _clock, mut drv) = setup();
    let n = HISTORY as u64 * 2 + 7;
    for _ in 0..n {
        drv.is_moving()?;
    }
    let log = emu.with_model(|m| m.history().clone());
    assert_eq!(log.len(), HISTORY);
    assert_eq!(log.dropped(), log.received() - HISTORY as u64);
    assert!(log.received() >= n);
    Ok(())
}
