//! The RoboClaw driver against its emulator over a real pseudo-terminal.

mod common;

use common::Rig;
use rover_hal::Error;
use rover_hal::emulator::roboclaw::{DriveMode, RoboClawModel};
use rover_hal::emulator::{DEFAULT_LOG_LIMIT, Emulator, Fault, LogLimit};
use rover_hal::motor::MotorController;
use rover_hal::motor::roboclaw::{Command, Motor, RoboClaw, RoboClawConfig};
use rover_hal::transport::RequestPolicy;
use serialport::TTYPort;
use std::time::{Duration, Instant};

const BAUD: u32 = 38400;

fn fast_policy() -> RequestPolicy {
    RequestPolicy {
        deadline: Duration::from_millis(40),
        retries: 2,
        resync_quiet: Duration::from_millis(10),
    }
}

/// The driver's default configuration with the fast request policy.
fn config() -> RoboClawConfig {
    RoboClawConfig {
        policy: fast_policy(),
        ..RoboClawConfig::default()
    }
}

/// A driver at 0x80 (the [`config`]) on an emulated RoboClaw, on a manual clock.
fn setup_with(model: RoboClawModel) -> Rig<RoboClawModel, RoboClaw<TTYPort>> {
    common::on_manual_clock(model, |port| RoboClaw::open(port, BAUD, config()))
}

fn setup() -> Rig<RoboClawModel, RoboClaw<TTYPort>> {
    setup_with(RoboClawModel::new(0x80))
}

#[test]
fn connect_arms_the_serial_timeout() {
    let (emu, _clock, rc) = setup();
    let (cmds, timeout) = emu.with_model(|m| (m.state.commands.clone(), m.state.serial_timeout));
    assert_eq!(cmds.first(), Some(&Command::SetSerialTimeout(10)));
    assert_eq!(timeout, Some(Duration::from_secs(1)));
    assert_eq!(rc.link().device(), "RoboClaw 0x80");
    assert_eq!(rc.link().port(), emu.port_name());
}

#[test]
fn duty_speed_and_reads() {
    let (emu, clock, mut rc) = setup();
    rc.set_duty(1.0, -0.5).unwrap();
    assert_eq!(emu.with_model(|m| m.state.duty), [32767, -16384]);
    // Full duty is 3000 counts/s in the model: after 0.5 s of emulator time, 1500 counts.
    clock.advance(Duration::from_millis(500));
    let enc = rc.encoders().unwrap();
    assert_eq!(enc.left, 1500);
    assert_eq!(enc.right, -750);
    let sp = rc.speeds().unwrap();
    assert_eq!(sp.left, 3000);
    assert_eq!(sp.right, -1500);
    rc.set_speed(1000, -2000).unwrap();
    let mode = emu.with_model(|m| m.state.mode);
    assert_eq!(
        mode,
        [
            DriveMode::Speed {
                target: 1000,
                accel: 0
            },
            DriveMode::Speed {
                target: -2000,
                accel: 0
            }
        ]
    );
    emu.with_model(|m| m.state.battery_decivolts = 118);
    assert!((rc.battery_volts().unwrap() - 11.8).abs() < 1e-6);
    assert_eq!(rc.firmware_version().unwrap(), "USB Roboclaw 2x15a v4.1.34");
    let e = rc.read_encoder(Motor::M2).unwrap();
    assert_eq!(e.status & 0b10, 0b10, "M2 runs backward");
    rc.stop().unwrap();
    assert!(emu.with_model(|m| m.state.is_stopped()));
}

#[test]
fn serial_timeout_on_the_emulator_clock_stops_the_motors() {
    let (emu, clock, mut rc) = setup();
    rc.set_duty(0.5, 0.5).unwrap();
    clock.advance(Duration::from_millis(900));
    assert!(!emu.with_model(|m| m.state.is_stopped()));
    clock.advance(Duration::from_millis(150));
    let (stopped, trips) = emu.with_model(|m| (m.state.is_stopped(), m.state.timeouts_tripped));
    assert!(stopped);
    assert_eq!(trips, 1);
    // 1.0 s at 1500 counts/s before the stop, none after.
    assert_eq!(rc.encoders().unwrap().left, 1500);
}

#[test]
fn bad_arguments_send_nothing() {
    let (emu, _clock, mut rc) = setup();
    let before = emu.stats().bytes_received;
    assert!(matches!(
        rc.set_duty(1.5, 0.0),
        Err(Error::InvalidArgument { .. })
    ));
    assert!(matches!(
        rc.set_duty(f32::NAN, 0.0),
        Err(Error::InvalidArgument { .. })
    ));
    assert!(matches!(
        rc.set_serial_timeout(Duration::from_secs(60)),
        Err(Error::InvalidArgument { .. })
    ));
    assert!(matches!(
        rc.write(Command::ReadEncoderM1),
        Err(Error::InvalidArgument { .. })
    ));
    std::thread::sleep(Duration::from_millis(20));
    assert_eq!(emu.stats().bytes_received, before);
}

#[test]
fn bad_address_is_refused_on_connect() {
    let emu = Emulator::spawn(RoboClawModel::new(0x80)).unwrap();
    let cfg = RoboClawConfig {
        address: 0x90,
        ..RoboClawConfig::default()
    };
    let err = RoboClaw::open(emu.port_name(), BAUD, cfg).unwrap_err();
    assert!(matches!(err, Error::InvalidArgument { .. }), "{err}");
    assert!(err.to_string().contains("0x90"), "{err}");
}

#[test]
fn drop_stops_the_motors() {
    let (emu, _clock, mut rc) = setup();
    rc.set_duty(0.7, 0.7).unwrap();
    assert!(!emu.with_model(|m| m.state.is_stopped()));
    drop(rc);
    let (stopped, last) =
        emu.with_model(|m| (m.state.is_stopped(), m.state.commands.last().copied()));
    assert!(stopped);
    assert_eq!(last, Some(Command::DutyBoth(0, 0)));
}

#[test]
fn wrong_address_device_stays_silent_and_times_out() {
    // The device answers only its own address: a driver for 0x81 gets no reply.
    let emu = Emulator::spawn(RoboClawModel::new(0x80)).unwrap();
    let cfg = RoboClawConfig {
        address: 0x81,
        ..config()
    };
    let t0 = Instant::now();
    let err = RoboClaw::open(emu.port_name(), BAUD, cfg).unwrap_err();
    assert!(matches!(err, Error::Timeout { attempts: 3, .. }), "{err}");
    assert!(
        t0.elapsed()
            < fast_policy().worst_case(rover_hal::transport::Retry::Allowed)
                + Duration::from_millis(300)
    );
    let msg = err.to_string();
    assert!(
        msg.contains("RoboClaw 0x81")
            && msg.contains(emu.port_name())
            && msg.contains("serial timeout"),
        "{msg}"
    );
}

#[test]
fn after_disconnect_motors_read_stopped_and_driver_sees_disconnect() {
    let (mut emu, _clock, mut rc) = setup();
    rc.set_duty(1.0, 1.0).unwrap();
    emu.disconnect();
    assert!(emu.with_model(|m| m.state.is_stopped() && m.state.disconnected));
    assert!(!emu.is_connected());
    let t0 = Instant::now();
    let err = rc.set_duty(0.5, 0.5).unwrap_err();
    assert!(matches!(err, Error::Disconnected { .. }), "{err}");
    assert!(t0.elapsed() < Duration::from_millis(500));
    assert!(err.to_string().contains("disconnected"));
    // Drop after a disconnect must not panic or hang.
    let t0 = Instant::now();
    drop(rc);
    assert!(t0.elapsed() < Duration::from_millis(500));
}

#[test]
fn fault_plan_is_consumed_in_order() {
    let (emu, _clock, mut rc) = setup();
    emu.inject(Fault::DropReplies(1));
    emu.inject(Fault::CorruptChecksum(1));
    assert_eq!(emu.pending_faults().len(), 2);
    // First attempt dropped, second corrupted, third fine.
    assert!((rc.battery_volts().unwrap() - 12.0).abs() < 1e-6);
    assert!(emu.pending_faults().is_empty());
    assert_eq!(emu.stats().faulted_replies, 2);
}

// ------------------------------------------------------------------ command log

/// `n` speed commands, each one distinct, through the driver and the pty.
fn send_speeds(rc: &mut RoboClaw<TTYPort>, n: i32) {
    for i in 0..n {
        rc.set_speed(i, -i).unwrap();
    }
}

#[test]
fn command_log_keeps_the_newest_commands_within_its_bound_and_counts_the_rest() {
    let (emu, _clock, mut rc) =
        setup_with(RoboClawModel::new(0x80).with_log_limit(LogLimit::Latest(16)));
    // Connecting sent one command (the serial timeout); then 300 speeds.
    send_speeds(&mut rc, 300);
    let expected: Vec<Command> = (284..300).map(|i| Command::SpeedBoth(i, -i)).collect();
    let log = common::assert_log_keeps_newest(&emu, 301, &expected);
    assert_eq!(log.dropped(), 301 - 16);
    assert_eq!(log.last(), Some(&Command::SpeedBoth(299, -299)));
    // A smaller bound set while running drops the oldest at once, counted.
    emu.with_model(|m| m.state.commands.set_limit(LogLimit::Latest(4)));
    rc.stop().unwrap();
    let log = common::assert_log_keeps_newest(
        &emu,
        302,
        &[
            Command::SpeedBoth(297, -297),
            Command::SpeedBoth(298, -298),
            Command::SpeedBoth(299, -299),
            Command::DutyBoth(0, 0),
        ],
    );
    assert_eq!((log.dropped(), log.received()), (302 - 4, 302));
}

#[test]
fn command_log_default_bound_holds_after_many_commands() {
    let (emu, _clock, mut rc) = setup();
    assert_eq!(
        emu.with_model(|m| m.state.commands.limit()),
        LogLimit::Latest(DEFAULT_LOG_LIMIT)
    );
    let n = DEFAULT_LOG_LIMIT as i32 + 200;
    send_speeds(&mut rc, n);
    let newest: Vec<Command> = (200..n).map(|i| Command::SpeedBoth(i, -i)).collect();
    let log = common::assert_log_keeps_newest(&emu, n as u64 + 1, &newest);
    assert_eq!(log.len(), DEFAULT_LOG_LIMIT);
    assert_eq!(
        log.dropped(),
        201,
        "1 + {n} commands, {DEFAULT_LOG_LIMIT} kept"
    );
    assert_eq!(log.last(), Some(&Command::SpeedBoth(n - 1, 1 - n)));
    assert_eq!(log.first(), Some(&Command::SpeedBoth(200, -200)));
}

#[test]
fn unbounded_command_log_keeps_every_command() {
    let (emu, _clock, mut rc) =
        setup_with(RoboClawModel::new(0x80).with_log_limit(LogLimit::Unbounded));
    let n = DEFAULT_LOG_LIMIT as i32 + 100;
    send_speeds(&mut rc, n);
    let log = common::log_of(&emu);
    assert_eq!(log.len(), n as usize + 1);
    assert_eq!(log.dropped(), 0);
    assert_eq!(log.first(), Some(&Command::SetSerialTimeout(10)));
    assert!(
        log.iter()
            .skip(1)
            .zip(0..)
            .all(|(c, i)| *c == Command::SpeedBoth(i, -i))
    );
}

#[test]
fn a_log_keeping_nothing_still_counts_every_command() {
    let (emu, _clock, mut rc) =
        setup_with(RoboClawModel::new(0x80).with_log_limit(LogLimit::Latest(0)));
    send_speeds(&mut rc, 10);
    let log = common::assert_log_keeps_newest(&emu, 11, &[]);
    assert!(log.is_empty());
    assert_eq!((log.dropped(), log.received()), (11, 11));
    // The device still obeys what it no longer logs.
    assert_eq!(
        emu.with_model(|m| m.state.mode[0]),
        DriveMode::Speed {
            target: 9,
            accel: 0
        }
    );
}
