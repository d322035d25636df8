//! A RoboClaw emulator model: decodes packets with the driver's own codec
//! ([`crate::motor::roboclaw`]) from the device's side and keeps the device's state.
//!
//! - Duty commands set the motor's speed to `duty × max_speed`; speed commands set it directly
//!   (with acceleration: ramped); encoders integrate the speed on the emulator's clock.
//! - The serial timeout (command 14) stops both motors when no valid packet has arrived within
//!   it, measured on the emulator's clock.
//! - An invalid packet gets no reply: a wrong CRC drops the packet; an unknown command or a
//!   foreign address makes the device ignore bytes until the line has been quiet for more than
//!   [`INTER_BYTE_GAP`], which also discards any partial packet.
//! - A disconnect stops the motors.
//! - Valid commands are logged in [`RoboClawState::commands`], the latest
//!   [`DEFAULT_LOG_LIMIT`](crate::emulator::DEFAULT_LOG_LIMIT) by default
//!   ([`RoboClawModel::with_log_limit`] to change it).
//!
//! ```
//! use rover_hal::emulator::{Emulator, roboclaw::RoboClawModel};
//! use rover_hal::motor::{MotorController, roboclaw::{RoboClaw, RoboClawConfig}};
//!
//! let emu = Emulator::spawn(RoboClawModel::new(0x80))?;
//! let mut rc = RoboClaw::open(emu.port_name(), 38400, RoboClawConfig::default())?;
//! rc.set_duty(0.5, -0.25)?;
//! assert_eq!(emu.with_model(|m| m.state.duty), [16384, -8192]);
//! # Ok::<(), rover_hal::Error>(())
//! ```

use crate::emulator::{CommandLog, DeviceModel, LogLimit, ModelContext};
use crate::motor::roboclaw::{
    ACK, Command, DUTY_FULL, Decoded, Motor, decode_packet, encode_battery_reply,
    encode_encoder_reply, encode_firmware_reply, encode_speed_reply,
};
use std::time::Duration;

/// A gap longer than this between bytes discards a partial packet.
pub const INTER_BYTE_GAP: Duration = Duration::from_millis(10);

/// How a motor is driven.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriveMode {
    /// Open loop at this duty (±32767).
    Duty(i16),
    /// Closed loop towards this speed (counts/s), ramping at `accel` counts/s² (0: at once).
    Speed {
        /// Target speed, counts per second.
        target: i32,
        /// Acceleration, counts per second squared (0: instant).
        accel: u32,
    },
}

/// The emulated device's state, readable (and writable, e.g. the battery) by tests and the
/// simulator.
#[derive(Debug, Clone, PartialEq)]
pub struct RoboClawState {
    /// The device's packet-serial address.
    pub address: u8,
    /// Drive mode of M1 and M2.
    pub mode: [DriveMode; 2],
    /// Last duty of M1 and M2 (0 in speed mode and after a stop).
    pub duty: [i16; 2],
    /// Actual speed of M1 and M2, counts per second.
    pub speed: [f64; 2],
    /// Encoder counts of M1 and M2 (the wire carries them as 32-bit two's complement).
    pub encoder: [f64; 2],
    /// Speed at full duty, counts per second (the motor model's only parameter).
    pub max_speed: f64,
    /// Main battery, tenths of a volt.
    pub battery_decivolts: u16,
    /// Firmware version text.
    pub firmware: String,
    /// Serial timeout armed by command 14 (`None`: disabled).
    pub serial_timeout: Option<Duration>,
    /// Emulator time of the last valid packet.
    pub last_valid_packet: Option<Duration>,
    /// How many times the serial timeout stopped the motors.
    pub timeouts_tripped: u32,
    /// The valid commands received, oldest first: the latest ones, within the log's limit
    /// ([`CommandLog::dropped`] counts those no longer kept).
    pub commands: CommandLog<Command>,
    /// Packets dropped for a wrong CRC.
    pub bad_crc_packets: u32,
    /// Times the device saw an unknown command or foreign address and waited for quiet.
    pub unknown_packets: u32,
    /// Whether the host has been disconnected (motors stopped).
    pub disconnected: bool,
    /// Emulator time the state was last advanced to.
    pub now: Duration,
}

impl RoboClawState {
    /// Whether both motors are stopped (commanded to zero and not moving).
    pub fn is_stopped(&self) -> bool {
        self.speed.iter().all(|s| *s == 0.0)
            && self
                .mode
                .iter()
                .all(|m| matches!(m, DriveMode::Duty(0) | DriveMode::Speed { target: 0, .. }))
    }

    /// Duty of M1 and M2 as fractions of full.
    pub fn duty_fraction(&self) -> [f32; 2] {
        self.duty.map(|d| f32::from(d) / f32::from(DUTY_FULL))
    }

    /// The encoder count as sent on the wire.
    pub fn encoder_wire(&self, motor: Motor) -> u32 {
        let e = self.encoder[idx(motor)];
        (e.round() as i64) as u32
    }

    fn stop(&mut self) {
        self.mode = [DriveMode::Duty(0); 2];
        self.duty = [0; 2];
        self.speed = [0.0; 2];
    }

    fn target_speed(&self, i: usize) -> f64 {
        match self.mode.get(i) {
            Some(DriveMode::Duty(d)) => f64::from(*d) / f64::from(DUTY_FULL) * self.max_speed,
            Some(DriveMode::Speed { target, .. }) => f64::from(*target),
            None => 0.0,
        }
    }

    /// Integrates speeds and encoders from `self.now` to `to`.
    fn integrate(&mut self, to: Duration) {
        let dt = to.saturating_sub(self.now).as_secs_f64();
        self.now = to.max(self.now);
        for i in 0..2 {
            let target = self.target_speed(i);
            let accel = match self.mode.get(i) {
                Some(DriveMode::Speed { accel, .. }) if *accel > 0 => f64::from(*accel),
                _ => f64::INFINITY,
            };
            let (Some(speed), Some(enc)) = (self.speed.get(i).copied(), self.encoder.get(i)) else {
                continue;
            };
            let enc = *enc;
            let (new_speed, distance) = if accel.is_infinite() {
                (target, target * dt)
            } else {
                // Ramp towards the target, then hold it.
                let delta = target - speed;
                let t_ramp = (delta.abs() / accel).min(dt);
                let a = accel * delta.signum();
                let v_end = speed + a * t_ramp;
                let d = speed * t_ramp + 0.5 * a * t_ramp * t_ramp + v_end * (dt - t_ramp);
                (v_end, d)
            };
            if let Some(s) = self.speed.get_mut(i) {
                *s = new_speed;
            }
            if let Some(e) = self.encoder.get_mut(i) {
                *e = enc + distance;
            }
        }
    }
}

fn idx(motor: Motor) -> usize {
    match motor {
        Motor::M1 => 0,
        Motor::M2 => 1,
    }
}

/// The RoboClaw device model for [`crate::emulator::Emulator`].
#[derive(Debug, Clone)]
pub struct RoboClawModel {
    /// The device's state.
    pub state: RoboClawState,
    rx: Vec<u8>,
    waiting_for_quiet: bool,
}

impl RoboClawModel {
    /// A stopped RoboClaw at `address` (0x80-0x87), 12.0 V battery, 3000 counts/s at full
    /// duty, no serial timeout, firmware `"USB Roboclaw 2x15a v4.1.34"`, a command log of the
    /// default limit ([`LogLimit::default`]).
    pub fn new(address: u8) -> Self {
        RoboClawModel {
            state: RoboClawState {
                address,
                mode: [DriveMode::Duty(0); 2],
                duty: [0; 2],
                speed: [0.0; 2],
                encoder: [0.0; 2],
                max_speed: 3000.0,
                battery_decivolts: 120,
                firmware: "USB Roboclaw 2x15a v4.1.34".into(),
                serial_timeout: None,
                last_valid_packet: None,
                timeouts_tripped: 0,
                commands: CommandLog::default(),
                bad_crc_packets: 0,
                unknown_packets: 0,
                disconnected: false,
                now: Duration::ZERO,
            },
            rx: Vec::new(),
            waiting_for_quiet: false,
        }
    }

    /// The same model with its command log keeping at most `limit` commands.
    pub fn with_log_limit(mut self, limit: LogLimit) -> Self {
        self.state.commands.set_limit(limit);
        self
    }

    /// Bytes of a partial packet waiting for the rest.
    pub fn pending_bytes(&self) -> usize {
        self.rx.len()
    }

    /// Executes one valid command at the state's current time; returns the reply.
    fn execute(&mut self, command: Command) -> Vec<u8> {
        let s = &mut self.state;
        let a = s.address;
        s.commands.push(command);
        s.last_valid_packet = Some(s.now);
        let set_duty = |s: &mut RoboClawState, i: usize, d: i16| {
            if let (Some(m), Some(dd)) = (s.mode.get_mut(i), s.duty.get_mut(i)) {
                *m = DriveMode::Duty(d);
                *dd = d;
            }
        };
        let set_speed = |s: &mut RoboClawState, i: usize, target: i32, accel: u32| {
            if let (Some(m), Some(dd)) = (s.mode.get_mut(i), s.duty.get_mut(i)) {
                *m = DriveMode::Speed { target, accel };
                *dd = 0;
            }
        };
        match command {
            Command::DutyM1(d) => set_duty(s, 0, d),
            Command::DutyM2(d) => set_duty(s, 1, d),
            Command::DutyBoth(d1, d2) => {
                set_duty(s, 0, d1);
                set_duty(s, 1, d2);
            }
            Command::SpeedM1(v) => set_speed(s, 0, v, 0),
            Command::SpeedM2(v) => set_speed(s, 1, v, 0),
            Command::SpeedBoth(v1, v2) => {
                set_speed(s, 0, v1, 0);
                set_speed(s, 1, v2, 0);
            }
            Command::SpeedAccelM1 { accel, speed } => set_speed(s, 0, speed, accel),
            Command::SpeedAccelM2 { accel, speed } => set_speed(s, 1, speed, accel),
            Command::SpeedAccelBoth { accel, m1, m2 } => {
                set_speed(s, 0, m1, accel);
                set_speed(s, 1, m2, accel);
            }
            // The model drives at the speed; distance bookkeeping is not emulated.
            Command::SpeedDistanceM1 { speed, .. } => set_speed(s, 0, speed, 0),
            Command::SpeedDistanceM2 { speed, .. } => set_speed(s, 1, speed, 0),
            Command::SetSerialTimeout(units) => {
                s.serial_timeout =
                    (units > 0).then(|| Duration::from_millis(100 * u64::from(units)));
            }
            Command::ReadEncoderM1 | Command::ReadEncoderM2 => {
                let motor = if command == Command::ReadEncoderM1 {
                    Motor::M1
                } else {
                    Motor::M2
                };
                let backward = s.speed.get(idx(motor)).is_some_and(|v| *v < 0.0);
                return encode_encoder_reply(
                    a,
                    motor,
                    s.encoder_wire(motor),
                    u8::from(backward) << 1,
                );
            }
            Command::ReadSpeedM1 | Command::ReadSpeedM2 => {
                let motor = if command == Command::ReadSpeedM1 {
                    Motor::M1
                } else {
                    Motor::M2
                };
                let v = s.speed.get(idx(motor)).copied().unwrap_or(0.0).round() as i32;
                return encode_speed_reply(a, motor, v);
            }
            Command::ReadMainBattery => return encode_battery_reply(a, s.battery_decivolts),
            Command::ReadFirmware => return encode_firmware_reply(a, &s.firmware),
        }
        // Open-loop and unramped speeds respond at once.
        let now = s.now;
        s.integrate(now);
        vec![ACK]
    }
}

impl DeviceModel for RoboClawModel {
    fn name(&self) -> String {
        format!("RoboClaw {:#04x}", self.state.address)
    }

    fn on_bytes(&mut self, bytes: &[u8], ctx: &ModelContext, replies: &mut Vec<Vec<u8>>) {
        if ctx.gap.is_some_and(|g| g > INTER_BYTE_GAP) {
            self.rx.clear();
            self.waiting_for_quiet = false;
        }
        for &b in bytes {
            if self.waiting_for_quiet {
                continue;
            }
            self.rx.push(b);
            loop {
                match decode_packet(&self.rx) {
                    Decoded::Incomplete => break,
                    Decoded::BadCrc { len } => {
                        self.state.bad_crc_packets += 1;
                        self.rx.drain(..len.min(self.rx.len()));
                    }
                    Decoded::Unknown => {
                        self.state.unknown_packets += 1;
                        self.rx.clear();
                        self.waiting_for_quiet = true;
                        break;
                    }
                    Decoded::Packet {
                        address,
                        command,
                        len,
                    } => {
                        self.rx.drain(..len.min(self.rx.len()));
                        if address == self.state.address {
                            replies.push(self.execute(command));
                        }
                    }
                }
                if self.rx.is_empty() {
                    break;
                }
            }
        }
    }

    fn advance(&mut self, now: Duration) {
        let s = &mut self.state;
        if now <= s.now {
            return;
        }
        if let (Some(timeout), Some(last)) = (s.serial_timeout, s.last_valid_packet) {
            let trip = last + timeout;
            if trip <= now && trip >= s.now && !s.is_stopped() {
                s.integrate(trip);
                s.stop();
                s.timeouts_tripped += 1;
            }
        }
        s.integrate(now);
    }

    fn on_disconnect(&mut self, now: Duration) {
        self.advance(now);
        self.state.stop();
        self.state.disconnected = true;
        self.rx.clear();
    }
}
