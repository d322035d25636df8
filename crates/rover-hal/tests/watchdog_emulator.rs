//! The host-side watchdog, measured with the RoboClaw emulator.

mod common;

use common::Rig;
use rover_hal::emulator::roboclaw::RoboClawModel;
use rover_hal::emulator::{Emulator, Fault};
use rover_hal::motor::MotorController;
use rover_hal::motor::roboclaw::{RoboClaw, RoboClawConfig};
use rover_hal::transport::RequestPolicy;
use rover_hal::watchdog::{Watchdog, WatchdogStatus, spawn_watchdog};
use serialport::TTYPort;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const POLICY: RequestPolicy = RequestPolicy {
    deadline: Duration::from_millis(40),
    retries: 1,
    resync_quiet: Duration::from_millis(10),
};

fn config() -> RoboClawConfig {
    // Disable the device's own timeout so only the host watchdog acts.
    RoboClawConfig {
        policy: POLICY,
        serial_timeout: Duration::ZERO,
        ..RoboClawConfig::default()
    }
}

/// A driver (the [`config`]) on an emulated RoboClaw at 0x80, on a manual clock.
fn setup() -> Rig<RoboClawModel, RoboClaw<TTYPort>> {
    common::on_manual_clock(RoboClawModel::new(0x80), |port| {
        RoboClaw::open(port, 38400, config())
    })
}

#[test]
fn stops_the_motors_when_commands_stop_coming() {
    let (emu, clock, rc) = setup();
    let mut wd = Watchdog::new(rc, Duration::from_millis(300), clock.clone());
    assert_eq!(wd.poll(), WatchdogStatus::Idle);
    wd.set_duty(0.5, 0.5).unwrap();
    clock.advance(Duration::from_millis(200));
    assert_eq!(
        wd.poll(),
        WatchdogStatus::Armed {
            remaining: Duration::from_millis(100)
        }
    );
    // A fresh command re-arms it.
    wd.set_duty(0.6, 0.6).unwrap();
    clock.advance(Duration::from_millis(200));
    assert!(matches!(wd.poll(), WatchdogStatus::Armed { .. }));
    assert_eq!(emu.with_model(|m| m.state.duty), [19660, 19660]);
    clock.advance(Duration::from_millis(100));
    assert_eq!(wd.poll(), WatchdogStatus::Stopped);
    assert_eq!(emu.with_model(|m| m.state.duty), [0, 0]);
    assert_eq!(wd.trips(), 1);
    // Stopped motors are not watched.
    clock.advance(Duration::from_secs(5));
    assert_eq!(wd.poll(), WatchdogStatus::Idle);
    // A zero command does not arm it.
    wd.set_duty(0.0, 0.0).unwrap();
    clock.advance(Duration::from_secs(5));
    assert_eq!(wd.poll(), WatchdogStatus::Idle);
}

#[test]
fn background_thread_stops_the_motors_in_wall_time() {
    let emu = Emulator::spawn(RoboClawModel::new(0x80)).unwrap();
    let rc = RoboClaw::open(emu.port_name(), 38400, config()).unwrap();
    let timeout = Duration::from_millis(150);
    let wd = Arc::new(Mutex::new(Watchdog::with_wall_clock(rc, timeout)));
    let thread = spawn_watchdog(Arc::clone(&wd), Duration::from_millis(5)).unwrap();
    let t0 = Instant::now();
    wd.lock().unwrap().set_duty(0.4, -0.4).unwrap();
    assert_eq!(emu.with_model(|m| m.state.duty), [13107, -13107]);
    let stopped = common::wait_until(&emu, Duration::from_secs(2), |m| m.state.duty == [0, 0]);
    let after = t0.elapsed();
    assert!(stopped, "the watchdog never stopped the motors");
    assert!(after >= timeout, "stopped too early: {after:?}");
    assert!(
        after < timeout + Duration::from_millis(500),
        "stopped too late: {after:?}"
    );
    thread.stop();
}

#[test]
fn after_repeated_timeouts_a_stop_is_commanded_as_soon_as_the_port_allows() {
    let (emu, clock, rc) = setup();
    let mut wd = Watchdog::new(rc, Duration::from_secs(10), clock.clone());
    wd.set_duty(0.5, 0.5).unwrap();
    // The device goes deaf for a while: the command and the immediate stop both fail.
    emu.inject(Fault::DropReplies(4));
    assert!(wd.set_duty(0.7, 0.7).is_err());
    assert!(wd.stop_pending());
    // The port comes back: the next poll stops the motors, well before the 10 s timeout.
    assert_eq!(wd.poll(), WatchdogStatus::Stopped);
    assert!(!wd.stop_pending());
    assert_eq!(emu.with_model(|m| m.state.duty), [0, 0]);
}

#[test]
fn after_a_disconnect_the_stop_keeps_failing_without_hanging() {
    let (mut emu, clock, rc) = setup();
    let mut wd = Watchdog::new(rc, Duration::from_millis(100), clock.clone());
    wd.set_duty(0.5, 0.5).unwrap();
    emu.disconnect();
    assert!(emu.with_model(|m| m.state.is_stopped()));
    let t0 = Instant::now();
    assert!(wd.set_duty(0.5, 0.5).is_err());
    assert!(wd.stop_pending());
    assert!(matches!(wd.poll(), WatchdogStatus::StopFailed(msg) if msg.contains("disconnected")));
    assert!(t0.elapsed() < Duration::from_millis(500));
}
