//! The Sabertooth driver against its emulator over a real pseudo-terminal.

mod common;

use common::Rig;
use rover_hal::Error;
use rover_hal::emulator::sabertooth::{SabertoothModel, SabertoothState};
use rover_hal::emulator::{DEFAULT_LOG_LIMIT, DeviceModel, Emulator, LogLimit, ModelContext};
use rover_hal::motor::MotorController;
use rover_hal::motor::sabertooth::{Baud, Command, Sabertooth, SabertoothConfig, duty_command};
use serialport::TTYPort;
use std::time::{Duration, Instant};

/// The device never answers: wait (at most 2 s) until the emulator state satisfies `f`.
fn wait_for(emu: &Emulator<SabertoothModel>, f: impl Fn(&SabertoothState) -> bool) -> bool {
    common::wait_until(emu, Duration::from_secs(2), |m| f(&m.state))
}

/// A driver for address 130 on an emulated Sabertooth, on a manual clock.
fn setup_with(model: SabertoothModel) -> Rig<SabertoothModel, Sabertooth<TTYPort>> {
    let cfg = SabertoothConfig {
        address: 130,
        ..SabertoothConfig::default()
    };
    common::on_manual_clock(model, |port| Sabertooth::open(port, 9600, cfg))
}

fn setup() -> Rig<SabertoothModel, Sabertooth<TTYPort>> {
    setup_with(SabertoothModel::new(130))
}

#[test]
fn connect_autobauds_and_arms_the_serial_timeout() {
    let (emu, _clock, st) = setup();
    assert!(wait_for(&emu, |s| s.serial_timeout.is_some()));
    let s = emu.with_model(|m| m.state.clone());
    assert!(s.autobauded);
    assert_eq!(s.commands.to_vec(), [Command::SerialTimeout(10)]);
    assert_eq!(s.serial_timeout, Some(Duration::from_secs(1)));
    assert_eq!(st.link().device(), "Sabertooth 130");
}

#[test]
fn duty_reaches_the_motors() {
    let (emu, _clock, mut st) = setup();
    st.set_duty(0.5, -1.0).unwrap();
    assert!(wait_for(&emu, |s| s.motor == [64, -127]));
    st.set_duty(-0.25, 0.0).unwrap();
    assert!(wait_for(&emu, |s| s.motor == [-32, 0]));
    st.stop().unwrap();
    assert!(wait_for(&emu, |s| s.is_stopped()));
    st.set_baud_rate(Baud::B38400).unwrap();
    assert!(wait_for(&emu, |s| s.baud == Some(Baud::B38400)));
}

#[test]
fn receive_only_operations_are_unsupported() {
    let (_emu, _clock, mut st) = setup();
    assert!(matches!(st.set_speed(1, 1), Err(Error::Unsupported { .. })));
    assert!(matches!(st.encoders(), Err(Error::Unsupported { .. })));
    assert!(matches!(st.speeds(), Err(Error::Unsupported { .. })));
    let err = st.battery_volts().unwrap_err();
    assert!(err.to_string().contains("Sabertooth 130"), "{err}");
    assert!(matches!(
        st.set_duty(2.0, 0.0),
        Err(Error::InvalidArgument { .. })
    ));
}

#[test]
fn serial_timeout_stops_the_motors_on_the_emulator_clock() {
    let (emu, clock, mut st) = setup();
    st.set_duty(1.0, 1.0).unwrap();
    assert!(wait_for(&emu, |s| s.motor == [127, 127]));
    clock.advance(Duration::from_millis(999));
    assert!(!emu.with_model(|m| m.state.is_stopped()));
    clock.advance(Duration::from_millis(2));
    assert!(emu.with_model(|m| m.state.is_stopped() && m.state.timeouts_tripped == 1));
}

#[test]
fn drop_stops_the_motors() {
    let (emu, _clock, mut st) = setup();
    st.set_duty(0.3, 0.3).unwrap();
    assert!(wait_for(&emu, |s| !s.is_stopped()));
    drop(st);
    assert!(wait_for(&emu, |s| s.is_stopped()));
}

#[test]
fn disconnect_stops_the_emulated_motors_and_writes_fail() {
    let (mut emu, _clock, mut st) = setup();
    st.set_duty(0.3, 0.3).unwrap();
    assert!(wait_for(&emu, |s| !s.is_stopped()));
    emu.disconnect();
    assert!(emu.with_model(|m| m.state.is_stopped() && m.state.disconnected));
    let t0 = Instant::now();
    let err = st.set_duty(0.3, 0.3).unwrap_err();
    assert!(matches!(err, Error::Disconnected { .. }), "{err}");
    assert!(t0.elapsed() < Duration::from_millis(500));
}

#[test]
fn bad_address_is_refused() {
    let emu = Emulator::spawn(SabertoothModel::new(128)).unwrap();
    let cfg = SabertoothConfig {
        address: 127,
        ..SabertoothConfig::default()
    };
    assert!(matches!(
        Sabertooth::open(emu.port_name(), 9600, cfg),
        Err(Error::InvalidArgument { .. })
    ));
}

// ---- the model's rules, sans-io ----

fn feed(m: &mut SabertoothModel, bytes: &[u8]) {
    let ctx = ModelContext {
        now: Duration::ZERO,
        gap: None,
    };
    let mut replies = Vec::new();
    m.on_bytes(bytes, &ctx, &mut replies);
    assert!(replies.is_empty(), "the Sabertooth never answers");
}

#[test]
fn packets_before_autobaud_are_ignored() {
    let mut m = SabertoothModel::new(128);
    let pkt = Command::M1Forward(100).encode(128).unwrap();
    feed(&mut m, &pkt);
    assert_eq!(m.state.motor, [0, 0]);
    feed(&mut m, &[0xAA]);
    feed(&mut m, &pkt);
    assert_eq!(m.state.motor, [100, 0]);
}

#[test]
fn bad_checksum_foreign_address_and_resync() {
    let mut m = SabertoothModel::new(128);
    feed(&mut m, &[0xAA]);
    feed(&mut m, &[0x80, 0x04, 0x10, 0x00]); // wrong checksum
    feed(&mut m, &Command::M2Forward(9).encode(129).unwrap()); // someone else's
    assert_eq!(m.state.motor, [0, 0]);
    assert_eq!(m.state.ignored_packets, 2);
    // A truncated packet followed by a full one: the address byte resynchronises.
    feed(&mut m, &[0x80, 0x04]);
    feed(&mut m, &Command::M2Backward(9).encode(128).unwrap());
    assert_eq!(m.state.motor, [0, -9]);
}

#[test]
fn command_log_keeps_the_newest_commands_within_its_bound_and_counts_the_rest() {
    assert_eq!(
        SabertoothModel::new(130).state.commands.limit(),
        LogLimit::Latest(DEFAULT_LOG_LIMIT)
    );
    let (emu, _clock, mut st) =
        setup_with(SabertoothModel::new(130).with_log_limit(LogLimit::Latest(8)));
    // Connecting sent the serial timeout; each duty is one packet per motor.
    let duty = |i: u16| f32::from(i) / 100.0;
    for i in 0..100 {
        st.set_duty(duty(i), -duty(i)).unwrap();
    }
    // The newest: the last four duties (motor 1 and motor 2 each), in order.
    let expected: Vec<Command> = (96..100)
        .flat_map(|i| {
            [
                duty_command(1, duty(i)).unwrap(),
                duty_command(2, -duty(i)).unwrap(),
            ]
        })
        .collect();
    // The device never answers: the check waits until every packet has been taken in.
    let log = common::assert_log_keeps_newest(&emu, 201, &expected);
    assert_eq!(log.dropped(), 201 - 8);
}
