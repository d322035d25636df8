//! A Sabertooth emulator model: decodes packets with the driver's own codec
//! ([`crate::motor::sabertooth`]) from the device's side and keeps the device's state.
//!
//! - Nothing is accepted before the autobaud byte 0xAA; the device never answers.
//! - A packet starts at a byte with the high bit set; a wrong checksum, an unknown command or a
//!   foreign address is ignored.
//! - The serial timeout (command 14) stops both motors when no valid packet has arrived within
//!   it, measured on the emulator's clock. A disconnect stops the motors.
//! - Valid commands are logged in [`SabertoothState::commands`], the latest
//!   [`DEFAULT_LOG_LIMIT`](crate::emulator::DEFAULT_LOG_LIMIT) by default
//!   ([`SabertoothModel::with_log_limit`] to change it).
//!
//! ```
//! use rover_hal::emulator::{Emulator, sabertooth::SabertoothModel};
//! use rover_hal::motor::{MotorController, sabertooth::{Sabertooth, SabertoothConfig}};
//!
//! let emu = Emulator::spawn(SabertoothModel::new(128))?;
//! let mut st = Sabertooth::open(emu.port_name(), 9600, SabertoothConfig::default())?;
//! st.set_duty(1.0, -0.5)?;
//! // The device never answers, so wait until both packets have been taken in.
//! let t0 = std::time::Instant::now();
//! while emu.with_model(|m| m.state.motor) != [127, -64] && t0.elapsed().as_secs() < 2 {
//!     std::thread::sleep(std::time::Duration::from_millis(2));
//! }
//! assert_eq!(emu.with_model(|m| m.state.motor), [127, -64]);
//! # Ok::<(), rover_hal::Error>(())
//! ```

use crate::emulator::{CommandLog, DeviceModel, LogLimit, ModelContext};
use crate::motor::sabertooth::{AUTOBAUD, Baud, Command, Decoded, decode_packet};
use std::time::Duration;

/// The emulated device's state.
#[derive(Debug, Clone, PartialEq)]
pub struct SabertoothState {
    /// The device's address (128-135).
    pub address: u8,
    /// Whether the autobaud byte has been received.
    pub autobauded: bool,
    /// Signed drive of motor 1 and 2, -127 (full backward) to 127 (full forward).
    pub motor: [i16; 2],
    /// Serial timeout armed by command 14 (`None`: disabled).
    pub serial_timeout: Option<Duration>,
    /// Baud rate set by command 15, if any.
    pub baud: Option<Baud>,
    /// Emulator time of the last valid packet.
    pub last_valid_packet: Option<Duration>,
    /// How many times the serial timeout stopped the motors.
    pub timeouts_tripped: u32,
    /// The valid commands received, oldest first: the latest ones, within the log's limit
    /// ([`CommandLog::dropped`] counts those no longer kept).
    pub commands: CommandLog<Command>,
    /// Packets ignored (wrong checksum, unknown command, foreign address, before autobaud).
    pub ignored_packets: u32,
    /// Whether the host has been disconnected (motors stopped).
    pub disconnected: bool,
    /// Emulator time the state was last advanced to.
    pub now: Duration,
}

impl SabertoothState {
    /// Whether both motors are stopped.
    pub fn is_stopped(&self) -> bool {
        self.motor == [0, 0]
    }

    /// Drive of motor 1 and 2 as fractions of full.
    pub fn duty_fraction(&self) -> [f32; 2] {
        self.motor.map(|m| f32::from(m) / 127.0)
    }
}

/// The Sabertooth device model for [`crate::emulator::Emulator`].
#[derive(Debug, Clone)]
pub struct SabertoothModel {
    /// The device's state.
    pub state: SabertoothState,
    rx: Vec<u8>,
}

impl SabertoothModel {
    /// A stopped, not yet autobauded Sabertooth at `address`, with a command log of the default
    /// limit ([`LogLimit::default`]).
    pub fn new(address: u8) -> Self {
        SabertoothModel {
            state: SabertoothState {
                address,
                autobauded: false,
                motor: [0, 0],
                serial_timeout: None,
                baud: None,
                last_valid_packet: None,
                timeouts_tripped: 0,
                commands: CommandLog::default(),
                ignored_packets: 0,
                disconnected: false,
                now: Duration::ZERO,
            },
            rx: Vec::with_capacity(4),
        }
    }

    /// The same model with its command log keeping at most `limit` commands.
    pub fn with_log_limit(mut self, limit: LogLimit) -> Self {
        self.state.commands.set_limit(limit);
        self
    }

    fn execute(&mut self, command: Command) {
        let s = &mut self.state;
        s.commands.push(command);
        s.last_valid_packet = Some(s.now);
        if let Some((motor, value)) = command.motor_value() {
            if let Some(m) = s.motor.get_mut(usize::from(motor.saturating_sub(1))) {
                *m = value;
            }
            return;
        }
        match command {
            Command::SerialTimeout(units) => {
                s.serial_timeout =
                    (units > 0).then(|| Duration::from_millis(100 * u64::from(units)));
            }
            Command::BaudRate(b) => s.baud = Some(b),
            _ => {}
        }
    }
}

impl DeviceModel for SabertoothModel {
    fn name(&self) -> String {
        format!("Sabertooth {}", self.state.address)
    }

    fn on_bytes(&mut self, bytes: &[u8], _ctx: &ModelContext, _replies: &mut Vec<Vec<u8>>) {
        for &b in bytes {
            if !self.state.autobauded {
                if b == AUTOBAUD {
                    self.state.autobauded = true;
                }
                continue;
            }
            if b & 0x80 != 0 {
                // A high byte always starts a new packet (only addresses have the high bit).
                if !self.rx.is_empty() {
                    self.state.ignored_packets += 1;
                }
                self.rx.clear();
                if b == AUTOBAUD {
                    continue;
                }
            } else if self.rx.is_empty() {
                continue;
            }
            self.rx.push(b);
            if let [a, c, v, sum] = self.rx[..] {
                self.rx.clear();
                match decode_packet([a, c, v, sum]) {
                    Decoded::Packet { address, command } if address == self.state.address => {
                        self.execute(command);
                    }
                    _ => self.state.ignored_packets += 1,
                }
            }
        }
    }

    fn advance(&mut self, now: Duration) {
        let s = &mut self.state;
        if now <= s.now {
            return;
        }
        if let (Some(timeout), Some(last)) = (s.serial_timeout, s.last_valid_packet)
            && last + timeout <= now
            && !s.is_stopped()
        {
            s.motor = [0, 0];
            s.timeouts_tripped += 1;
        }
        s.now = now;
    }

    fn on_disconnect(&mut self, now: Duration) {
        self.advance(now);
        self.state.motor = [0, 0];
        self.state.disconnected = true;
        self.rx.clear();
    }
}
