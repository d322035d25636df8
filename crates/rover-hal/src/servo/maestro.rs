//! The Pololu Maestro (Micro Maestro 6, Mini Maestro 12/18/24): a binary servo controller.
//!
//! # Protocol (sans-io codec)
//! Values travel 7 bits at a time (`lo = v & 0x7F`, `hi = (v >> 7) & 0x7F`), so every value
//! is 14 bits at most. Targets are in quarter-microseconds (1500 us = 6000).
//!
//! | command | compact bytes | reply |
//! |---|---|---|
//! | set target | `84 ch lo hi` | none |
//! | set multiple targets | `9F n first lo hi ...` (channels `first..first+n`) | none |
//! | set speed | `87 ch lo hi` (0.25 us per 10 ms; 0 = unlimited) | none |
//! | set acceleration | `89 ch lo hi` (0-255; 0 = unlimited) | none |
//! | get position | `90 ch` | 2 bytes, little-endian, quarter-us |
//! | get moving state | `93` | 1 byte: 1 moving, 0 done |
//! | get errors | `A1` | 2 bytes, little-endian (reading clears them) |
//! | go home | `A2` | none |
//!
//! The Pololu protocol frames the same command as `AA <device> <command & 0x7F> data...`
//! (default device 12). When the device's CRC option is enabled, every command packet ends with
//! a CRC-7 byte ([`crc7`]) over the whole packet (`AA` and the device number included); replies
//! carry no CRC (Maestro user's guide, section 5.d: "The Maestro does not append a CRC byte to
//! the data it transmits in response to serial commands").
//!
//! ```
//! use rover_hal::servo::maestro::{Framing, MaestroCommand, crc7};
//! let cmd = MaestroCommand::SetTarget { channel: 0, target: 6000 };
//! assert_eq!(cmd.to_bytes(Framing::COMPACT)?, [0x84, 0x00, 0x70, 0x2E]);
//! assert_eq!(cmd.to_bytes(Framing::pololu(12))?, [0xAA, 0x0C, 0x04, 0x00, 0x70, 0x2E]);
//! assert_eq!(crc7(&[0x83, 0x01]), 0x17);
//! # Ok::<(), rover_hal::Error>(())
//! ```

use crate::limits::ServoLimits;
use crate::servo::{ServoController, ServoTarget, check_enabled, check_targets, garbage};
use crate::transport::{Link, RequestPolicy, Retry, open_serial};
use crate::{Error, Result};
use serialport::TTYPort;
use std::io::{Read, Write};
use std::time::Duration;

/// Device name used in error messages.
pub const DEVICE: &str = "Maestro";
/// Channels of the largest Maestro (Mini Maestro 24).
pub const CHANNELS: u8 = 24;
/// Largest value a 14-bit field can carry.
pub const MAX_VALUE: u16 = 0x3FFF;
/// Largest acceleration the device accepts.
pub const MAX_ACCELERATION: u16 = 255;
/// The Pololu protocol's start byte.
pub const POLOLU_START: u8 = 0xAA;
/// The default device number of the Pololu protocol.
pub const DEFAULT_DEVICE: u8 = 12;

/// Command bytes of the compact protocol.
pub mod op {
    /// Set target.
    pub const SET_TARGET: u8 = 0x84;
    /// Set multiple targets (Mini Maestro only).
    pub const SET_MULTIPLE_TARGETS: u8 = 0x9F;
    /// Set speed.
    pub const SET_SPEED: u8 = 0x87;
    /// Set acceleration.
    pub const SET_ACCELERATION: u8 = 0x89;
    /// Get position.
    pub const GET_POSITION: u8 = 0x90;
    /// Get moving state.
    pub const GET_MOVING_STATE: u8 = 0x93;
    /// Get errors.
    pub const GET_ERRORS: u8 = 0xA1;
    /// Go home.
    pub const GO_HOME: u8 = 0xA2;
}

/// Bits of the error register read by [`MaestroCommand::GetErrors`].
pub mod error_bits {
    /// A stop bit was not detected at the expected place (baud rate mismatch).
    pub const SERIAL_SIGNAL: u16 = 1 << 0;
    /// A new byte arrived before the previous one was read (overrun).
    pub const SERIAL_OVERRUN: u16 = 1 << 1;
    /// The receive buffer filled up.
    pub const SERIAL_BUFFER_FULL: u16 = 1 << 2;
    /// A command packet's CRC-7 was wrong.
    pub const SERIAL_CRC: u16 = 1 << 3;
    /// A command packet was malformed (e.g. a data byte with its top bit set).
    pub const SERIAL_PROTOCOL: u16 = 1 << 4;
    /// The serial timeout elapsed without a valid command.
    pub const SERIAL_TIMEOUT: u16 = 1 << 5;
    /// The script's data stack over- or underflowed.
    pub const SCRIPT_STACK: u16 = 1 << 6;
    /// The script's call stack over- or underflowed.
    pub const SCRIPT_CALL_STACK: u16 = 1 << 7;
    /// The script's program counter went out of bounds.
    pub const SCRIPT_PROGRAM_COUNTER: u16 = 1 << 8;
}

/// Converts microseconds to the protocol's quarter-microseconds.
pub fn us_to_quarters(pulse_us: u16) -> u16 {
    pulse_us.saturating_mul(4)
}

/// Converts quarter-microseconds to microseconds, rounded to the nearest.
pub fn quarters_to_us(quarters: u16) -> u16 {
    ((u32::from(quarters) + 2) / 4) as u16
}

/// CRC-7 of `bytes` as the Maestro computes it: for each byte `crc ^= b`, then 8 times
/// `if crc & 1 { crc ^= 0x91 }; crc >>= 1`.
pub fn crc7(bytes: &[u8]) -> u8 {
    let mut crc: u8 = 0;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            if crc & 1 != 0 {
                crc ^= 0x91;
            }
            crc >>= 1;
        }
    }
    crc
}

/// Which serial protocol frames the commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// The compact protocol: the command byte, then its data.
    Compact,
    /// The Pololu protocol: `AA`, the device number (0-127), the command byte with its top bit
    /// cleared, then its data. Lets several devices share one line.
    Pololu {
        /// Device number, 0-127 (default 12).
        device: u8,
    },
}

/// How commands are framed on the wire: protocol and optional CRC-7.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Framing {
    /// Compact or Pololu protocol.
    pub protocol: Protocol,
    /// Whether a CRC-7 byte ends every command packet (must match the device's setting).
    pub crc: bool,
}

impl Framing {
    /// The compact protocol without CRC (the device's default).
    pub const COMPACT: Framing = Framing {
        protocol: Protocol::Compact,
        crc: false,
    };

    /// The Pololu protocol for `device`, without CRC.
    pub const fn pololu(device: u8) -> Framing {
        Framing {
            protocol: Protocol::Pololu { device },
            crc: false,
        }
    }

    /// The same framing with CRC-7 enabled.
    pub const fn with_crc(self) -> Framing {
        Framing {
            protocol: self.protocol,
            crc: true,
        }
    }
}

impl Default for Framing {
    fn default() -> Self {
        Framing::COMPACT
    }
}

/// A command the host sends to a Maestro.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MaestroCommand {
    /// Sets `channel`'s target in quarter-microseconds (0 turns its pulses off).
    SetTarget {
        /// Channel.
        channel: u8,
        /// Target, quarter-microseconds.
        target: u16,
    },
    /// Sets the targets of the consecutive channels `first_channel..first_channel + n`.
    SetMultipleTargets {
        /// The first channel.
        first_channel: u8,
        /// Targets in quarter-microseconds, one per consecutive channel (1-24 of them).
        targets: Vec<u16>,
    },
    /// Sets `channel`'s speed limit: 0.25 us per 10 ms (0 = unlimited).
    SetSpeed {
        /// Channel.
        channel: u8,
        /// Speed, quarter-microseconds per 10 ms.
        speed: u16,
    },
    /// Sets `channel`'s acceleration limit: 0.25 us per 10 ms per 80 ms, 0-255 (0 = unlimited).
    SetAcceleration {
        /// Channel.
        channel: u8,
        /// Acceleration.
        acceleration: u16,
    },
    /// Reads `channel`'s position (2 bytes, little-endian, quarter-microseconds).
    GetPosition {
        /// Channel.
        channel: u8,
    },
    /// Whether any servo is still moving (1 byte).
    GetMovingState,
    /// Reads and clears the error register (2 bytes, little-endian; see [`error_bits`]).
    GetErrors,
    /// Sends every channel to its configured home position.
    GoHome,
}

fn invalid(command: &str, reason: impl Into<String>) -> Error {
    Error::InvalidArgument {
        device: DEVICE.to_string(),
        command: command.to_string(),
        reason: reason.into(),
    }
}

fn check_channel(command: &str, channel: u8) -> Result<()> {
    if channel >= CHANNELS {
        return Err(invalid(
            command,
            format!("channel {channel} does not exist (0..{CHANNELS})"),
        ));
    }
    Ok(())
}

fn check_value(command: &str, what: &str, value: u16, max: u16) -> Result<()> {
    if value > max {
        return Err(invalid(
            command,
            format!("{what} {value} is above the largest value {max}"),
        ));
    }
    Ok(())
}

fn push14(out: &mut Vec<u8>, v: u16) {
    out.push((v & 0x7F) as u8);
    out.push(((v >> 7) & 0x7F) as u8);
}

impl MaestroCommand {
    /// The compact-protocol command byte.
    pub fn opcode(&self) -> u8 {
        match self {
            MaestroCommand::SetTarget { .. } => op::SET_TARGET,
            MaestroCommand::SetMultipleTargets { .. } => op::SET_MULTIPLE_TARGETS,
            MaestroCommand::SetSpeed { .. } => op::SET_SPEED,
            MaestroCommand::SetAcceleration { .. } => op::SET_ACCELERATION,
            MaestroCommand::GetPosition { .. } => op::GET_POSITION,
            MaestroCommand::GetMovingState => op::GET_MOVING_STATE,
            MaestroCommand::GetErrors => op::GET_ERRORS,
            MaestroCommand::GoHome => op::GO_HOME,
        }
    }

    /// A short name of the command for error messages.
    pub fn name(&self) -> &'static str {
        match self {
            MaestroCommand::SetTarget { .. } => "set target",
            MaestroCommand::SetMultipleTargets { .. } => "set multiple targets",
            MaestroCommand::SetSpeed { .. } => "set speed",
            MaestroCommand::SetAcceleration { .. } => "set acceleration",
            MaestroCommand::GetPosition { .. } => "get position",
            MaestroCommand::GetMovingState => "get moving state",
            MaestroCommand::GetErrors => "get errors",
            MaestroCommand::GoHome => "go home",
        }
    }

    /// Number of reply bytes the device sends.
    pub fn reply_len(&self) -> usize {
        match self {
            MaestroCommand::GetPosition { .. } | MaestroCommand::GetErrors => 2,
            MaestroCommand::GetMovingState => 1,
            _ => 0,
        }
    }

    /// Checks channels and value ranges.
    pub fn validate(&self) -> Result<()> {
        let name = self.name();
        match self {
            MaestroCommand::SetTarget { channel, target } => {
                check_channel(name, *channel)?;
                check_value(name, "target", *target, MAX_VALUE)
            }
            MaestroCommand::SetMultipleTargets {
                first_channel,
                targets,
            } => {
                if targets.is_empty() {
                    return Err(invalid(name, "at least one target is needed"));
                }
                let last = usize::from(*first_channel) + targets.len() - 1;
                if last >= usize::from(CHANNELS) {
                    return Err(invalid(
                        name,
                        format!(
                            "channels {first_channel}..={last} go past the last channel {}",
                            CHANNELS - 1
                        ),
                    ));
                }
                targets
                    .iter()
                    .try_for_each(|t| check_value(name, "target", *t, MAX_VALUE))
            }
            MaestroCommand::SetSpeed { channel, speed } => {
                check_channel(name, *channel)?;
                check_value(name, "speed", *speed, MAX_VALUE)
            }
            MaestroCommand::SetAcceleration {
                channel,
                acceleration,
            } => {
                check_channel(name, *channel)?;
                check_value(name, "acceleration", *acceleration, MAX_ACCELERATION)
            }
            MaestroCommand::GetPosition { channel } => check_channel(name, *channel),
            MaestroCommand::GetMovingState | MaestroCommand::GetErrors | MaestroCommand::GoHome => {
                Ok(())
            }
        }
    }

    /// Appends the command's packet in `framing` to `out`. Nothing is appended when the
    /// command is invalid.
    pub fn encode(&self, framing: Framing, out: &mut Vec<u8>) -> Result<()> {
        self.validate()?;
        if let Protocol::Pololu { device } = framing.protocol
            && device > 0x7F
        {
            return Err(invalid(
                self.name(),
                format!("device number {device} is above 127"),
            ));
        }
        let start = out.len();
        match framing.protocol {
            Protocol::Compact => out.push(self.opcode()),
            Protocol::Pololu { device } => {
                out.extend_from_slice(&[POLOLU_START, device, self.opcode() & 0x7F]);
            }
        }
        match self {
            MaestroCommand::SetTarget { channel, target } => {
                out.push(*channel);
                push14(out, *target);
            }
            MaestroCommand::SetMultipleTargets {
                first_channel,
                targets,
            } => {
                out.push(targets.len() as u8);
                out.push(*first_channel);
                for t in targets {
                    push14(out, *t);
                }
            }
            MaestroCommand::SetSpeed { channel, speed } => {
                out.push(*channel);
                push14(out, *speed);
            }
            MaestroCommand::SetAcceleration {
                channel,
                acceleration,
            } => {
                out.push(*channel);
                push14(out, *acceleration);
            }
            MaestroCommand::GetPosition { channel } => out.push(*channel),
            MaestroCommand::GetMovingState | MaestroCommand::GetErrors | MaestroCommand::GoHome => {
            }
        }
        if framing.crc {
            let crc = crc7(out.get(start..).unwrap_or_default());
            out.push(crc);
        }
        Ok(())
    }

    /// The command's packet in `framing`.
    pub fn to_bytes(&self, framing: Framing) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        self.encode(framing, &mut out)?;
        Ok(out)
    }

    /// Decodes the first packet in `buf` as the device reads it. `crc` is the device's CRC
    /// setting, `device` its Pololu-protocol device number. See [`Decoded`].
    pub fn decode(buf: &[u8], crc: bool, device: u8) -> Decoded {
        let Some(&first) = buf.first() else {
            return Decoded::Incomplete;
        };
        let (opcode, body_start, addressed) = if first == POLOLU_START {
            let Some(&dev) = buf.get(1) else {
                return Decoded::Incomplete;
            };
            if dev & 0x80 != 0 {
                return Decoded::Invalid { len: 1 };
            }
            let Some(&cmd) = buf.get(2) else {
                return Decoded::Incomplete;
            };
            if cmd & 0x80 != 0 {
                return Decoded::Invalid { len: 2 };
            }
            (cmd | 0x80, 3, Some(dev))
        } else if first & 0x80 != 0 {
            (first, 1, None)
        } else {
            // A data byte where a command byte belongs.
            return Decoded::Invalid { len: 1 };
        };
        // Number of data bytes after the command byte.
        let data_len = match opcode {
            op::SET_TARGET | op::SET_SPEED | op::SET_ACCELERATION => 3,
            op::GET_POSITION => 1,
            op::GET_MOVING_STATE | op::GET_ERRORS | op::GO_HOME => 0,
            op::SET_MULTIPLE_TARGETS => match buf.get(body_start) {
                None => return Decoded::Incomplete,
                Some(&n) if n & 0x80 != 0 => return Decoded::Invalid { len: body_start },
                Some(&n) => 2 + 2 * usize::from(n),
            },
            _ => return Decoded::Invalid { len: body_start },
        };
        let end = body_start + data_len;
        // Data bytes must have their top bit clear; a byte with it set starts a new command.
        for i in body_start..end {
            match buf.get(i) {
                None => return Decoded::Incomplete,
                Some(b) if b & 0x80 != 0 => return Decoded::Invalid { len: i },
                Some(_) => {}
            }
        }
        let len = end + usize::from(crc);
        if crc {
            let (Some(packet), Some(&got)) = (buf.get(..end), buf.get(end)) else {
                return Decoded::Incomplete;
            };
            if crc7(packet) != got {
                return Decoded::BadCrc { len };
            }
        }
        if addressed.is_some_and(|d| d != device) {
            return Decoded::ForOtherDevice { len };
        }
        let data = buf.get(body_start..end).unwrap_or_default();
        let v14 = |i: usize| -> u16 {
            let lo = data.get(i).copied().unwrap_or(0);
            let hi = data.get(i + 1).copied().unwrap_or(0);
            u16::from(lo) | (u16::from(hi) << 7)
        };
        let ch = data.first().copied().unwrap_or(0);
        let command = match opcode {
            op::SET_TARGET => MaestroCommand::SetTarget {
                channel: ch,
                target: v14(1),
            },
            op::SET_SPEED => MaestroCommand::SetSpeed {
                channel: ch,
                speed: v14(1),
            },
            op::SET_ACCELERATION => MaestroCommand::SetAcceleration {
                channel: ch,
                acceleration: v14(1),
            },
            op::GET_POSITION => MaestroCommand::GetPosition { channel: ch },
            op::GET_MOVING_STATE => MaestroCommand::GetMovingState,
            op::GET_ERRORS => MaestroCommand::GetErrors,
            op::GO_HOME => MaestroCommand::GoHome,
            _ => {
                let n = usize::from(ch);
                let first_channel = data.get(1).copied().unwrap_or(0);
                MaestroCommand::SetMultipleTargets {
                    first_channel,
                    targets: (0..n).map(|k| v14(2 + 2 * k)).collect(),
                }
            }
        };
        Decoded::Command {
            command,
            device: addressed,
            len,
        }
    }
}

/// The result of decoding the start of a byte stream on the device's side.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decoded {
    /// More bytes are needed.
    Incomplete,
    /// A complete, well-formed command of `len` bytes. Its values are as sent; the device
    /// still checks channel numbers and ranges ([`MaestroCommand::validate`]).
    Command {
        /// The command.
        command: MaestroCommand,
        /// The device number if it came in the Pololu protocol.
        device: Option<u8>,
        /// Bytes consumed.
        len: usize,
    },
    /// A well-formed Pololu-protocol packet of `len` bytes for another device: ignore it.
    ForOtherDevice {
        /// Bytes consumed.
        len: usize,
    },
    /// A complete packet of `len` bytes whose CRC-7 is wrong (serial CRC error).
    BadCrc {
        /// Bytes consumed.
        len: usize,
    },
    /// Malformed input: skip `len` (>= 1) bytes and decode again (serial protocol error).
    Invalid {
        /// Bytes to skip.
        len: usize,
    },
}

/// Decodes a 2-byte little-endian reply (get position, get errors).
pub fn decode_u16_le(reply: &[u8]) -> Result<u16> {
    match reply {
        [lo, hi] => Ok(u16::from(*lo) | (u16::from(*hi) << 8)),
        _ => Err(invalid(
            "reply",
            format!("expected 2 reply bytes, got {}", reply.len()),
        )),
    }
}

/// Decodes the get-moving-state reply: 0 done, 1 moving; anything else is an error.
pub fn decode_moving(byte: u8) -> Result<bool> {
    match byte {
        0 => Ok(false),
        1 => Ok(true),
        other => Err(invalid(
            "get moving state",
            format!("reply {other:#04x} is neither 0 nor 1"),
        )),
    }
}

// ---------------------------------------------------------------------------------- driver

/// The speed (0.25 us per 10 ms) that carries a servo `delta_quarters` quarter-microseconds in
/// `duration`, so that every channel of a group move arrives together.
///
/// `speed = ceil(10 * delta / duration_ms)`: rounded up, so no channel arrives late (at most
/// one speed unit early). A channel that has to travel less than `duration / 10 ms`
/// quarter-microseconds cannot go slower than 1 unit and arrives early. A speed above the
/// 14-bit maximum, or a zero `duration`, gives 0: unlimited, the fastest the servo can go.
/// A zero `delta` gives 1 (the servo is already there).
///
/// ```
/// use rover_hal::servo::maestro::speed_for;
/// use std::time::Duration;
/// // 1000 us -> 2000 us (4000 quarter-us) in 1 s: 40 quarter-us per 10 ms.
/// assert_eq!(speed_for(4000, Duration::from_secs(1)), 40);
/// assert_eq!(speed_for(4000, Duration::ZERO), 0);
/// ```
pub fn speed_for(delta_quarters: u16, duration: Duration) -> u16 {
    let ms = duration.as_micros().div_ceil(1000);
    if ms == 0 {
        return 0;
    }
    if delta_quarters == 0 {
        return 1;
    }
    let speed = (10 * u128::from(delta_quarters)).div_ceil(ms);
    u16::try_from(speed)
        .ok()
        .filter(|s| *s <= MAX_VALUE)
        .unwrap_or(0)
}

/// Configuration of a [`Maestro`] driver.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MaestroConfig {
    /// The per-channel limits every target is checked against before anything is sent.
    pub limits: ServoLimits,
    /// The known ("initial", home) pose: a channel whose pulses are off (position 0, as after
    /// power-up with the "off" start-up setting) jumps on its first target whatever its speed,
    /// so before a timed move such channels are first sent here, untimed.
    pub home: Vec<ServoTarget>,
    /// Compact or Pololu protocol, CRC on or off (must match the device's serial settings).
    pub framing: Framing,
    /// Deadline and retries of the queries; moves are never retried.
    pub policy: RequestPolicy,
    /// Whether the device has "set multiple targets" (`9F`, Mini Maestro 12/18/24). The Micro
    /// Maestro 6 does not: targets are then sent one `84` command each.
    pub multiple_targets: bool,
}

impl MaestroConfig {
    /// `limits` and `home`, compact protocol without CRC, [`RequestPolicy::MAESTRO`], set
    /// multiple targets enabled.
    pub fn new(limits: ServoLimits, home: Vec<ServoTarget>) -> Self {
        MaestroConfig {
            limits,
            home,
            framing: Framing::COMPACT,
            policy: RequestPolicy::MAESTRO,
            multiple_targets: true,
        }
    }
}

/// A Pololu Maestro over any `Read + Write` (its command port from [`Maestro::open`], or a
/// test stream).
///
/// A group move over a duration reads every channel's position, gives each channel the speed
/// that covers its travel in that duration ([`speed_for`]) with the acceleration limit off,
/// then sets all targets at once (`9F` runs of consecutive channels where available), so that
/// all servos start together and arrive together. A zero duration lifts the speed limits and
/// the servos go as fast as they can. Every target is checked against the [`ServoLimits`]
/// before anything is sent.
#[derive(Debug)]
pub struct Maestro<S> {
    link: Link<S>,
    config: MaestroConfig,
    acceleration_off: [bool; CHANNELS as usize],
    buf: Vec<u8>,
}

impl Maestro<TTYPort> {
    /// Opens the serial port at `path` (the Maestro's USB command port, or its TTL serial at the
    /// configured baud) and builds the driver. Nothing is sent yet.
    pub fn open(path: &str, baud: u32, config: MaestroConfig) -> Result<Self> {
        Maestro::new(open_serial(path, baud)?, config)
    }
}

impl<S: Read + Write> Maestro<S> {
    /// A driver on `link`. The home pose is checked against the limits. Nothing is sent.
    pub fn new(mut link: Link<S>, config: MaestroConfig) -> Result<Self> {
        link.set_device(match config.framing.protocol {
            Protocol::Compact => DEVICE.to_string(),
            Protocol::Pololu { device } => format!("{DEVICE} #{device}"),
        });
        if !config.home.is_empty() {
            check_targets(DEVICE, &config.limits, &config.home)?;
        }
        if let Some(t) = config.home.iter().find(|t| t.channel >= CHANNELS) {
            return Err(invalid(
                "home pose",
                format!("channel {} does not exist (0..{CHANNELS})", t.channel),
            ));
        }
        // Refuse a framing that cannot encode (device number > 127) now, not on first use.
        MaestroCommand::GoHome.encode(config.framing, &mut Vec::new())?;
        Ok(Maestro {
            link,
            config,
            acceleration_off: [false; CHANNELS as usize],
            buf: Vec::with_capacity(256),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MaestroConfig {
        &self.config
    }

    /// The link (device and port names, the stream).
    pub fn link(&self) -> &Link<S> {
        &self.link
    }

    /// The link, mutably.
    pub fn link_mut(&mut self) -> &mut Link<S> {
        &mut self.link
    }

    /// Gives the link back.
    pub fn into_link(self) -> Link<S> {
        self.link
    }

    /// Reads and clears the error register (see [`error_bits`]).
    pub fn errors(&mut self) -> Result<u16> {
        let reply = self.query(&MaestroCommand::GetErrors, |r| {
            // Only bits 0-8 exist.
            decode_u16_le(r).ok().filter(|v| *v <= 0x01FF).is_some()
        })?;
        decode_u16_le(&reply)
    }

    /// Sends the whole configured home pose, untimed (speed limits lifted).
    pub fn send_home_pose(&mut self) -> Result<()> {
        if self.config.home.is_empty() {
            return Err(invalid("home pose", "no home pose is configured"));
        }
        let home = self.config.home.clone();
        self.buf.clear();
        for t in &home {
            self.push(&MaestroCommand::SetSpeed {
                channel: t.channel,
                speed: 0,
            })?;
        }
        self.push_targets(&home)?;
        self.flush_buf("home pose")
    }

    /// `A2`: every channel goes to the home position configured *in the device*.
    pub fn device_go_home(&mut self) -> Result<()> {
        self.buf.clear();
        self.push(&MaestroCommand::GoHome)?;
        self.flush_buf("go home")
    }

    /// Sets `channel`'s speed limit (0.25 us per 10 ms, 0 = unlimited) directly.
    pub fn set_speed(&mut self, channel: u8, speed: u16) -> Result<()> {
        check_enabled(DEVICE, &self.config.limits, &[channel])?;
        self.buf.clear();
        self.push(&MaestroCommand::SetSpeed { channel, speed })?;
        self.flush_buf("set speed")
    }

    /// Sets `channel`'s acceleration limit (0-255, 0 = unlimited) directly. Group moves turn
    /// it off again on their channels.
    pub fn set_acceleration(&mut self, channel: u8, acceleration: u16) -> Result<()> {
        check_enabled(DEVICE, &self.config.limits, &[channel])?;
        self.buf.clear();
        self.push(&MaestroCommand::SetAcceleration {
            channel,
            acceleration,
        })?;
        self.flush_buf("set acceleration")?;
        if let Some(a) = self.acceleration_off.get_mut(usize::from(channel)) {
            *a = acceleration == 0;
        }
        Ok(())
    }

    /// Positions of `channels` in quarter-microseconds (0: pulses off).
    pub fn positions_quarters(&mut self, channels: &[u8]) -> Result<Vec<u16>> {
        channels
            .iter()
            .map(|&channel| {
                let reply = self.query(&MaestroCommand::GetPosition { channel }, |r| {
                    decode_u16_le(r).ok().filter(|v| *v <= MAX_VALUE).is_some()
                })?;
                decode_u16_le(&reply)
            })
            .collect()
    }

    fn push(&mut self, cmd: &MaestroCommand) -> Result<()> {
        cmd.encode(self.config.framing, &mut self.buf)
    }

    /// Appends the targets: runs of consecutive channels as one `9F` when available.
    fn push_targets(&mut self, targets: &[ServoTarget]) -> Result<()> {
        let mut sorted: Vec<ServoTarget> = targets.to_vec();
        sorted.sort_by_key(|t| t.channel);
        let mut i = 0;
        while let Some(first) = sorted.get(i) {
            let mut run = 1;
            while self.config.multiple_targets
                && sorted
                    .get(i + run)
                    .is_some_and(|t| usize::from(t.channel) == usize::from(first.channel) + run)
            {
                run += 1;
            }
            let quarters: Vec<u16> = sorted
                .get(i..i + run)
                .unwrap_or_default()
                .iter()
                .map(|t| us_to_quarters(t.pulse_us))
                .collect();
            let cmd = match quarters.as_slice() {
                [target] => MaestroCommand::SetTarget {
                    channel: first.channel,
                    target: *target,
                },
                _ => MaestroCommand::SetMultipleTargets {
                    first_channel: first.channel,
                    targets: quarters,
                },
            };
            self.push(&cmd)?;
            i += run;
        }
        Ok(())
    }

    fn flush_buf(&mut self, command: &str) -> Result<()> {
        let bytes = std::mem::take(&mut self.buf);
        let r = self.link.send(command, &bytes);
        self.buf = bytes;
        r
    }

    /// One query with deadline and retries; `plausible` rejects replies no Maestro sends.
    fn query(
        &mut self,
        cmd: &MaestroCommand,
        plausible: impl Fn(&[u8]) -> bool,
    ) -> Result<Vec<u8>> {
        let request = cmd.to_bytes(self.config.framing)?;
        let command = cmd.name();
        let (device, port) = (self.link.device().to_string(), self.link.port().to_string());
        let mut reply = vec![0u8; cmd.reply_len()];
        let policy = self.config.policy;
        self.link.request(
            command,
            &request,
            &mut reply,
            &policy,
            Retry::Allowed,
            |r| {
                if plausible(r) {
                    Ok(())
                } else {
                    Err(garbage(&device, &port, command, r))
                }
            },
        )?;
        Ok(reply)
    }
}

impl<S: Read + Write> ServoController for Maestro<S> {
    fn group_move(&mut self, targets: &[ServoTarget], duration: Duration) -> Result<()> {
        // Every target is checked before the first byte is written.
        check_targets(DEVICE, &self.config.limits, targets)?;
        if let Some(t) = targets.iter().find(|t| t.channel >= CHANNELS) {
            return Err(invalid(
                "group move",
                format!("channel {} does not exist (0..{CHANNELS})", t.channel),
            ));
        }
        let timed = !duration.is_zero();
        // Current positions (queries carry no pulse); off channels start from the home pose.
        let mut start = Vec::new();
        let mut pre = Vec::new();
        if timed {
            let channels: Vec<u8> = targets.iter().map(|t| t.channel).collect();
            for (t, pos) in targets.iter().zip(self.positions_quarters(&channels)?) {
                if pos != 0 {
                    start.push(pos);
                    continue;
                }
                let Some(h) = self.config.home.iter().find(|h| h.channel == t.channel) else {
                    return Err(invalid(
                        "group move",
                        format!(
                            "channel {} has its pulses off and is not in the home pose: it would jump; send an untimed move or add it to the home pose",
                            t.channel
                        ),
                    ));
                };
                pre.push(*h);
                start.push(us_to_quarters(h.pulse_us));
            }
        }
        self.buf.clear();
        if !pre.is_empty() {
            for h in &pre {
                self.push(&MaestroCommand::SetSpeed {
                    channel: h.channel,
                    speed: 0,
                })?;
            }
            self.push_targets(&pre)?;
        }
        for (k, t) in targets.iter().enumerate() {
            let ch = usize::from(t.channel);
            if timed && !self.acceleration_off.get(ch).copied().unwrap_or(true) {
                self.push(&MaestroCommand::SetAcceleration {
                    channel: t.channel,
                    acceleration: 0,
                })?;
            }
            let speed = match start.get(k) {
                Some(&from) => speed_for(from.abs_diff(us_to_quarters(t.pulse_us)), duration),
                None => 0,
            };
            self.push(&MaestroCommand::SetSpeed {
                channel: t.channel,
                speed,
            })?;
        }
        self.push_targets(targets)?;
        self.flush_buf("group move")?;
        if timed {
            for t in targets {
                if let Some(a) = self.acceleration_off.get_mut(usize::from(t.channel)) {
                    *a = true;
                }
            }
        }
        Ok(())
    }

    fn is_moving(&mut self) -> Result<bool> {
        let reply = self.query(&MaestroCommand::GetMovingState, |r| {
            matches!(r.first(), Some(0 | 1))
        })?;
        decode_moving(reply.first().copied().unwrap_or(0xFF))
    }

    fn positions(&mut self, channels: &[u8]) -> Result<Vec<u16>> {
        if let Some(c) = channels.iter().find(|c| **c >= CHANNELS) {
            return Err(invalid(
                "get position",
                format!("channel {c} does not exist (0..{CHANNELS})"),
            ));
        }
        Ok(self
            .positions_quarters(channels)?
            .into_iter()
            .map(quarters_to_us)
            .collect())
    }

    fn relax(&mut self, channels: &[u8]) -> Result<()> {
        if channels.is_empty() {
            return Ok(());
        }
        check_enabled(DEVICE, &self.config.limits, channels)?;
        self.buf.clear();
        for &channel in channels {
            self.push(&MaestroCommand::SetTarget { channel, target: 0 })?;
        }
        self.flush_buf("relax")
    }

    fn limits(&self) -> &ServoLimits {
        &self.config.limits
    }
}
