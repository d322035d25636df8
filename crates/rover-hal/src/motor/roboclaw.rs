//! Basicmicro RoboClaw in packet serial mode: a sans-io codec (both sides of the wire) and the
//! [`RoboClaw`] driver.
//!
//! A packet is `address (0x80-0x87), command, data..., CRC16` with big-endian values; the CRC is
//! CRC-16/XMODEM ([`crc16`]) over everything before it. A valid write is answered with [`ACK`];
//! a read is answered with its data and a CRC over address, command and data. An invalid packet
//! gets no answer; after a bad or missing reply the host stays quiet 10 ms and flushes its input.
//!
//! ```
//! use rover_hal::motor::roboclaw::{Command, crc16};
//!
//! assert_eq!(crc16(b"123456789"), 0x31C3);
//! // Duty M1 = 0 (stop) at address 0x80.
//! assert_eq!(Command::DutyM1(0).encode(0x80)?, [0x80, 0x20, 0x00, 0x00, 0x5B, 0xFE]);
//! # Ok::<(), rover_hal::motor::roboclaw::CodecError>(())
//! ```

use crate::motor::{MotorController, WheelPair};
use crate::transport::{Link, RequestPolicy, Retry, open_serial};
use crate::{Error, Result};
use serialport::TTYPort;
use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// Lowest packet-serial address.
pub const ADDRESS_MIN: u8 = 0x80;
/// Highest packet-serial address.
pub const ADDRESS_MAX: u8 = 0x87;
/// The byte acknowledging a valid write.
pub const ACK: u8 = 0xFF;
/// Longest firmware version text the device sends (terminators and CRC excluded).
pub const MAX_FIRMWARE_LEN: usize = 48;
/// Duty value of 100 % (`±32767`).
pub const DUTY_FULL: i16 = 32767;
/// Longest serial timeout the device accepts (255 × 100 ms).
pub const MAX_SERIAL_TIMEOUT: Duration = Duration::from_millis(25_500);

/// Command codes used here (Basicmicro RoboClaw user manual, packet serial).
pub mod code {
    /// Set serial timeout (u8, 100 ms units).
    pub const SET_SERIAL_TIMEOUT: u8 = 14;
    /// Read encoder count M1.
    pub const READ_ENCODER_M1: u8 = 16;
    /// Read encoder count M2.
    pub const READ_ENCODER_M2: u8 = 17;
    /// Read encoder speed M1.
    pub const READ_SPEED_M1: u8 = 18;
    /// Read encoder speed M2.
    pub const READ_SPEED_M2: u8 = 19;
    /// Read firmware version.
    pub const READ_FIRMWARE: u8 = 21;
    /// Read main battery voltage.
    pub const READ_MAIN_BATTERY: u8 = 24;
    /// Duty M1.
    pub const DUTY_M1: u8 = 32;
    /// Duty M2.
    pub const DUTY_M2: u8 = 33;
    /// Duty M1 and M2.
    pub const DUTY_BOTH: u8 = 34;
    /// Speed M1.
    pub const SPEED_M1: u8 = 35;
    /// Speed M2.
    pub const SPEED_M2: u8 = 36;
    /// Speed M1 and M2.
    pub const SPEED_BOTH: u8 = 37;
    /// Speed with acceleration M1.
    pub const SPEED_ACCEL_M1: u8 = 38;
    /// Speed with acceleration M2.
    pub const SPEED_ACCEL_M2: u8 = 39;
    /// Speed with acceleration M1 and M2.
    pub const SPEED_ACCEL_BOTH: u8 = 40;
    /// Buffered speed and distance M1 (not idempotent).
    pub const SPEED_DISTANCE_M1: u8 = 41;
    /// Buffered speed and distance M2 (not idempotent).
    pub const SPEED_DISTANCE_M2: u8 = 42;
}

/// Errors of the sans-io codec (no device or port known here; the driver adds them).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CodecError {
    /// Address outside 0x80-0x87.
    #[error("address {0:#04x} is outside 0x80-0x87")]
    BadAddress(u8),
    /// A value outside what the command can carry.
    #[error("{0}")]
    BadValue(String),
    /// The reply is shorter or longer than the command's reply.
    #[error("reply has {got} bytes, expected {expected}")]
    Length {
        /// Bytes expected.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// The reply's CRC does not match.
    #[error("bad CRC (expected {expected:#06x}, got {got:#06x})")]
    Crc {
        /// CRC computed over address, command and data.
        expected: u16,
        /// CRC received.
        got: u16,
    },
    /// A write was answered with something else than [`ACK`].
    #[error("expected ack 0xff, got {0:#04x}")]
    NotAck(u8),
    /// The reply's content is not what the protocol allows.
    #[error("malformed reply: {0}")]
    Malformed(&'static str),
}

/// One of the two motor channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Motor {
    /// Motor 1 (left).
    M1,
    /// Motor 2 (right).
    M2,
}

/// A packet-serial command (host to device).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// 32: signed duty of M1, ±32767 = ±100 %.
    DutyM1(i16),
    /// 33: signed duty of M2.
    DutyM2(i16),
    /// 34: duty of M1 and M2.
    DutyBoth(i16, i16),
    /// 35: signed speed of M1 in encoder counts per second.
    SpeedM1(i32),
    /// 36: signed speed of M2.
    SpeedM2(i32),
    /// 37: speed of M1 and M2.
    SpeedBoth(i32, i32),
    /// 38: speed of M1 reached with acceleration `accel` (counts/s²).
    SpeedAccelM1 {
        /// Acceleration, counts per second squared.
        accel: u32,
        /// Target speed, counts per second.
        speed: i32,
    },
    /// 39: speed of M2 with acceleration.
    SpeedAccelM2 {
        /// Acceleration, counts per second squared.
        accel: u32,
        /// Target speed, counts per second.
        speed: i32,
    },
    /// 40: speed of both with one acceleration.
    SpeedAccelBoth {
        /// Acceleration, counts per second squared.
        accel: u32,
        /// M1 target speed.
        m1: i32,
        /// M2 target speed.
        m2: i32,
    },
    /// 41: buffered drive of M1 at `speed` for `distance` counts. Not idempotent: never retried.
    ///
    /// On the wire (RoboClaw user manual): `address, 41, speed (i32), distance (u32), buffer
    /// (0 or 1), CRC`, answered with [`ACK`].
    SpeedDistanceM1 {
        /// Signed speed, counts per second.
        speed: i32,
        /// Distance, counts (unsigned: the sign of `speed` gives the direction).
        distance: u32,
        /// `false` (buffer 0): queue after the running command; `true` (buffer 1): stop the
        /// running command, drop the queued ones and run this one at once.
        immediate: bool,
    },
    /// 42: buffered drive of M2, laid out as 41. Not idempotent: never retried.
    SpeedDistanceM2 {
        /// Signed speed, counts per second.
        speed: i32,
        /// Distance, counts (unsigned: the sign of `speed` gives the direction).
        distance: u32,
        /// `false` (buffer 0): queue after the running command; `true` (buffer 1): stop the
        /// running command, drop the queued ones and run this one at once.
        immediate: bool,
    },
    /// 14: serial timeout in 100 ms units (0 disables): motors stop when no packet arrives.
    SetSerialTimeout(u8),
    /// 16: read encoder count of M1.
    ReadEncoderM1,
    /// 17: read encoder count of M2.
    ReadEncoderM2,
    /// 18: read speed of M1.
    ReadSpeedM1,
    /// 19: read speed of M2.
    ReadSpeedM2,
    /// 24: read main battery voltage.
    ReadMainBattery,
    /// 21: read firmware version text.
    ReadFirmware,
}

impl Command {
    /// The command byte.
    pub fn code(&self) -> u8 {
        use Command::*;
        match self {
            DutyM1(_) => code::DUTY_M1,
            DutyM2(_) => code::DUTY_M2,
            DutyBoth(..) => code::DUTY_BOTH,
            SpeedM1(_) => code::SPEED_M1,
            SpeedM2(_) => code::SPEED_M2,
            SpeedBoth(..) => code::SPEED_BOTH,
            SpeedAccelM1 { .. } => code::SPEED_ACCEL_M1,
            SpeedAccelM2 { .. } => code::SPEED_ACCEL_M2,
            SpeedAccelBoth { .. } => code::SPEED_ACCEL_BOTH,
            SpeedDistanceM1 { .. } => code::SPEED_DISTANCE_M1,
            SpeedDistanceM2 { .. } => code::SPEED_DISTANCE_M2,
            SetSerialTimeout(_) => code::SET_SERIAL_TIMEOUT,
            ReadEncoderM1 => code::READ_ENCODER_M1,
            ReadEncoderM2 => code::READ_ENCODER_M2,
            ReadSpeedM1 => code::READ_SPEED_M1,
            ReadSpeedM2 => code::READ_SPEED_M2,
            ReadMainBattery => code::READ_MAIN_BATTERY,
            ReadFirmware => code::READ_FIRMWARE,
        }
    }

    /// The command in words, as used in error messages.
    pub fn name(&self) -> &'static str {
        use Command::*;
        match self {
            DutyM1(_) => "duty M1 (32)",
            DutyM2(_) => "duty M2 (33)",
            DutyBoth(..) => "duty M1 M2 (34)",
            SpeedM1(_) => "speed M1 (35)",
            SpeedM2(_) => "speed M2 (36)",
            SpeedBoth(..) => "speed M1 M2 (37)",
            SpeedAccelM1 { .. } => "speed with accel M1 (38)",
            SpeedAccelM2 { .. } => "speed with accel M2 (39)",
            SpeedAccelBoth { .. } => "speed with accel M1 M2 (40)",
            SpeedDistanceM1 { .. } => "buffered speed and distance M1 (41)",
            SpeedDistanceM2 { .. } => "buffered speed and distance M2 (42)",
            SetSerialTimeout(_) => "set serial timeout (14)",
            ReadEncoderM1 => "read encoder M1 (16)",
            ReadEncoderM2 => "read encoder M2 (17)",
            ReadSpeedM1 => "read speed M1 (18)",
            ReadSpeedM2 => "read speed M2 (19)",
            ReadMainBattery => "read main battery (24)",
            ReadFirmware => "read firmware version (21)",
        }
    }

    /// Whether the device answers with data (else with [`ACK`]).
    pub fn is_read(&self) -> bool {
        use Command::*;
        matches!(
            self,
            ReadEncoderM1
                | ReadEncoderM2
                | ReadSpeedM1
                | ReadSpeedM2
                | ReadMainBattery
                | ReadFirmware
        )
    }

    /// Whether sending the command twice has the same effect as once (so it may be retried).
    /// Buffered distance commands are not: a repeated one drives twice the distance.
    pub fn is_idempotent(&self) -> bool {
        !matches!(
            self,
            Command::SpeedDistanceM1 { .. } | Command::SpeedDistanceM2 { .. }
        )
    }

    /// The retry rule of the command.
    pub fn retry(&self) -> Retry {
        if self.is_idempotent() {
            Retry::Allowed
        } else {
            Retry::Never
        }
    }

    /// Data bytes of the reply before its CRC, for fixed-size reads (`None`: writes and the
    /// variable-length firmware text).
    pub fn reply_data_len(&self) -> Option<usize> {
        use Command::*;
        match self {
            ReadEncoderM1 | ReadEncoderM2 | ReadSpeedM1 | ReadSpeedM2 => Some(5),
            ReadMainBattery => Some(2),
            _ => None,
        }
    }

    /// Appends the command's data bytes (big-endian; nothing for reads).
    fn push_data(&self, out: &mut Vec<u8>) {
        use Command::*;
        match *self {
            DutyM1(d) | DutyM2(d) => out.extend(d.to_be_bytes()),
            DutyBoth(a, b) => {
                out.extend(a.to_be_bytes());
                out.extend(b.to_be_bytes());
            }
            SpeedM1(s) | SpeedM2(s) => out.extend(s.to_be_bytes()),
            SpeedBoth(a, b) => {
                out.extend(a.to_be_bytes());
                out.extend(b.to_be_bytes());
            }
            SpeedAccelM1 { accel, speed } | SpeedAccelM2 { accel, speed } => {
                out.extend(accel.to_be_bytes());
                out.extend(speed.to_be_bytes());
            }
            SpeedAccelBoth { accel, m1, m2 } => {
                out.extend(accel.to_be_bytes());
                out.extend(m1.to_be_bytes());
                out.extend(m2.to_be_bytes());
            }
            SpeedDistanceM1 {
                speed,
                distance,
                immediate,
            }
            | SpeedDistanceM2 {
                speed,
                distance,
                immediate,
            } => {
                out.extend(speed.to_be_bytes());
                out.extend(distance.to_be_bytes());
                out.push(u8::from(immediate));
            }
            SetSerialTimeout(t) => out.push(t),
            ReadEncoderM1 | ReadEncoderM2 | ReadSpeedM1 | ReadSpeedM2 | ReadMainBattery
            | ReadFirmware => {}
        }
    }

    /// The packet for the device at `address`: address, command, data, and for writes the CRC
    /// (a read is only address and command).
    pub fn encode(&self, address: u8) -> Result<Vec<u8>, CodecError> {
        let mut out = Vec::with_capacity(18);
        self.encode_into(address, &mut out)?;
        Ok(out)
    }

    /// Like [`Command::encode`], appending to `out` (nothing is appended on error).
    pub fn encode_into(&self, address: u8, out: &mut Vec<u8>) -> Result<(), CodecError> {
        check_address(address)?;
        let start = out.len();
        out.push(address);
        out.push(self.code());
        self.push_data(out);
        if !self.is_read() {
            let crc = crc16(out.get(start..).unwrap_or(&[]));
            out.extend(crc.to_be_bytes());
        }
        Ok(())
    }
}

/// `Ok` for addresses 0x80-0x87.
pub fn check_address(address: u8) -> Result<u8, CodecError> {
    if (ADDRESS_MIN..=ADDRESS_MAX).contains(&address) {
        Ok(address)
    } else {
        Err(CodecError::BadAddress(address))
    }
}

/// CRC-16/XMODEM (poly 0x1021, init 0, not reflected): `crc16(b"123456789") == 0x31C3`.
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0;
    for &b in bytes {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// Duty fraction in `[-1, 1]` to the device's `±32767` (rounded); NaN or out of range refused.
pub fn duty_to_raw(duty: f32) -> Result<i16, CodecError> {
    if !duty.is_finite() || !(-1.0..=1.0).contains(&duty) {
        return Err(CodecError::BadValue(format!(
            "duty {duty} is outside [-1, 1]"
        )));
    }
    // In range by the check above, so the cast cannot saturate.
    Ok((duty * f32::from(DUTY_FULL)).round() as i16)
}

/// Serial timeout to the device's 100 ms units (rounded to the nearest; zero disables).
pub fn serial_timeout_units(timeout: Duration) -> Result<u8, CodecError> {
    if timeout > MAX_SERIAL_TIMEOUT {
        return Err(CodecError::BadValue(format!(
            "serial timeout {timeout:?} exceeds {MAX_SERIAL_TIMEOUT:?}"
        )));
    }
    let units = (timeout.as_millis() + 50) / 100;
    u8::try_from(units).map_err(|_| CodecError::BadValue("serial timeout too long".into()))
}

// ---------------------------------------------------------------------------------------------
// Replies: device side (encode) and host side (parse).

/// Device side: the read reply `data + CRC(address, command, data)`.
pub fn encode_read_reply(address: u8, command: u8, data: &[u8]) -> Vec<u8> {
    let mut covered = Vec::with_capacity(data.len() + 2);
    covered.push(address);
    covered.push(command);
    covered.extend_from_slice(data);
    let crc = crc16(&covered);
    let mut out = data.to_vec();
    out.extend(crc.to_be_bytes());
    out
}

/// Device side: reply to read encoder (16/17): `u32 count, status` + CRC.
pub fn encode_encoder_reply(address: u8, motor: Motor, count: u32, status: u8) -> Vec<u8> {
    let mut data = count.to_be_bytes().to_vec();
    data.push(status);
    encode_read_reply(address, encoder_code(motor), &data)
}

/// Device side: reply to read speed (18/19): `i32 speed, direction (1 = backward)` + CRC.
pub fn encode_speed_reply(address: u8, motor: Motor, speed: i32) -> Vec<u8> {
    let mut data = speed.to_be_bytes().to_vec();
    data.push(u8::from(speed < 0));
    encode_read_reply(address, speed_code(motor), &data)
}

/// Device side: reply to read main battery (24): `u16` tenths of a volt + CRC.
pub fn encode_battery_reply(address: u8, decivolts: u16) -> Vec<u8> {
    encode_read_reply(address, code::READ_MAIN_BATTERY, &decivolts.to_be_bytes())
}

/// Device side: reply to read firmware (21): text, `\n`, `\0` + CRC. The text is cut to
/// [`MAX_FIRMWARE_LEN`] bytes and must not contain NUL or newline (they are dropped).
pub fn encode_firmware_reply(address: u8, text: &str) -> Vec<u8> {
    let mut data: Vec<u8> = text
        .bytes()
        .filter(|&b| b != 0 && b != b'\n')
        .take(MAX_FIRMWARE_LEN)
        .collect();
    data.push(b'\n');
    data.push(0);
    encode_read_reply(address, code::READ_FIRMWARE, &data)
}

fn encoder_code(motor: Motor) -> u8 {
    match motor {
        Motor::M1 => code::READ_ENCODER_M1,
        Motor::M2 => code::READ_ENCODER_M2,
    }
}

fn speed_code(motor: Motor) -> u8 {
    match motor {
        Motor::M1 => code::READ_SPEED_M1,
        Motor::M2 => code::READ_SPEED_M2,
    }
}

/// Host side: checks a write's one-byte answer.
pub fn parse_ack(reply: &[u8]) -> Result<(), CodecError> {
    match reply {
        [ACK] => Ok(()),
        [b] => Err(CodecError::NotAck(*b)),
        _ => Err(CodecError::Length {
            expected: 1,
            got: reply.len(),
        }),
    }
}

/// Host side: checks a read reply (`data_len` data bytes + CRC) and returns its data.
pub fn parse_read_reply(
    address: u8,
    command: u8,
    reply: &[u8],
    data_len: usize,
) -> Result<&[u8], CodecError> {
    if reply.len() != data_len + 2 {
        return Err(CodecError::Length {
            expected: data_len + 2,
            got: reply.len(),
        });
    }
    let (data, crc) = reply.split_at(data_len);
    let got = match crc {
        [hi, lo] => u16::from_be_bytes([*hi, *lo]),
        _ => return Err(CodecError::Malformed("missing CRC")),
    };
    let mut covered = Vec::with_capacity(data_len + 2);
    covered.push(address);
    covered.push(command);
    covered.extend_from_slice(data);
    let expected = crc16(&covered);
    if expected != got {
        return Err(CodecError::Crc { expected, got });
    }
    Ok(data)
}

/// An encoder reading: the raw 32-bit count and the status byte (bit 0 underflow, bit 1
/// direction backward, bit 2 overflow).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EncoderReading {
    /// The count as sent (two's complement: see [`EncoderReading::signed`]).
    pub count: u32,
    /// Status bits.
    pub status: u8,
}

impl EncoderReading {
    /// The count read as signed 32-bit (counts below zero wrap to large `u32`s on the wire).
    pub fn signed(&self) -> i64 {
        i64::from(self.count as i32)
    }
}

fn be_u32(data: &[u8]) -> Result<u32, CodecError> {
    match data {
        [a, b, c, d, ..] => Ok(u32::from_be_bytes([*a, *b, *c, *d])),
        _ => Err(CodecError::Malformed("short value")),
    }
}

/// Host side: parses a read-encoder reply (7 bytes).
pub fn parse_encoder_reply(
    address: u8,
    motor: Motor,
    reply: &[u8],
) -> Result<EncoderReading, CodecError> {
    let data = parse_read_reply(address, encoder_code(motor), reply, 5)?;
    let count = be_u32(data)?;
    let status = *data.get(4).ok_or(CodecError::Malformed("missing status"))?;
    Ok(EncoderReading { count, status })
}

/// Host side: parses a read-speed reply (7 bytes) into signed counts per second.
pub fn parse_speed_reply(address: u8, motor: Motor, reply: &[u8]) -> Result<i32, CodecError> {
    let data = parse_read_reply(address, speed_code(motor), reply, 5)?;
    let raw = be_u32(data)? as i32;
    let backward = *data
        .get(4)
        .ok_or(CodecError::Malformed("missing direction"))?
        != 0;
    // Firmware sends the signed value; a few versions send the magnitude with the direction
    // byte. Both read the same here.
    Ok(if backward && raw > 0 { -raw } else { raw })
}

/// Host side: parses a read-main-battery reply (4 bytes) into tenths of a volt.
pub fn parse_battery_reply(address: u8, reply: &[u8]) -> Result<u16, CodecError> {
    let data = parse_read_reply(address, code::READ_MAIN_BATTERY, reply, 2)?;
    match data {
        [hi, lo] => Ok(u16::from_be_bytes([*hi, *lo])),
        _ => Err(CodecError::Malformed("short battery value")),
    }
}

/// Host side: parses a firmware reply (text, `\n`, `\0`, CRC) into the text.
pub fn parse_firmware_reply(address: u8, reply: &[u8]) -> Result<String, CodecError> {
    let data_len = reply
        .len()
        .checked_sub(2)
        .ok_or(CodecError::Malformed("firmware reply too short"))?;
    let data = parse_read_reply(address, code::READ_FIRMWARE, reply, data_len)?;
    let text = match data {
        [text @ .., b'\n', 0] => text,
        [text @ .., 0] => text,
        _ => return Err(CodecError::Malformed("firmware text is not NUL-terminated")),
    };
    if text.contains(&0) {
        return Err(CodecError::Malformed("NUL inside firmware text"));
    }
    Ok(String::from_utf8_lossy(text).into_owned())
}

// ---------------------------------------------------------------------------------------------
// Device side: packet decoding.

/// What [`decode_packet`] found at the start of a receive buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decoded {
    /// More bytes are needed.
    Incomplete,
    /// A complete packet of `len` bytes with a wrong CRC: the device drops it silently.
    BadCrc {
        /// Length of the dropped packet.
        len: usize,
    },
    /// Not a packet this device understands (address out of range, unknown command): the
    /// device ignores bytes until the line has been quiet for 10 ms.
    Unknown,
    /// A valid packet of `len` bytes.
    Packet {
        /// The address it was sent to.
        address: u8,
        /// The command.
        command: Command,
        /// Bytes used.
        len: usize,
    },
}

/// Data bytes after address and command for each known command code (`None`: unknown).
fn data_len(code: u8) -> Option<usize> {
    Some(match code {
        code::DUTY_M1 | code::DUTY_M2 => 2,
        code::DUTY_BOTH | code::SPEED_M1 | code::SPEED_M2 => 4,
        code::SPEED_BOTH | code::SPEED_ACCEL_M1 | code::SPEED_ACCEL_M2 => 8,
        code::SPEED_ACCEL_BOTH => 12,
        code::SPEED_DISTANCE_M1 | code::SPEED_DISTANCE_M2 => 9,
        code::SET_SERIAL_TIMEOUT => 1,
        code::READ_ENCODER_M1
        | code::READ_ENCODER_M2
        | code::READ_SPEED_M1
        | code::READ_SPEED_M2
        | code::READ_MAIN_BATTERY
        | code::READ_FIRMWARE => 0,
        _ => return None,
    })
}

fn is_read_code(code: u8) -> bool {
    matches!(
        code,
        code::READ_ENCODER_M1
            | code::READ_ENCODER_M2
            | code::READ_SPEED_M1
            | code::READ_SPEED_M2
            | code::READ_MAIN_BATTERY
            | code::READ_FIRMWARE
    )
}

/// Device side: decodes the packet at the start of `buf` (never panics, whatever the bytes).
pub fn decode_packet(buf: &[u8]) -> Decoded {
    let (address, cmd) = match buf {
        [] => return Decoded::Incomplete,
        [a] if check_address(*a).is_ok() => return Decoded::Incomplete,
        [a, c, ..] if check_address(*a).is_ok() => (*a, *c),
        _ => return Decoded::Unknown,
    };
    let Some(n) = data_len(cmd) else {
        return Decoded::Unknown;
    };
    let read = is_read_code(cmd);
    let len = if read { 2 } else { 2 + n + 2 };
    let Some(packet) = buf.get(..len) else {
        return Decoded::Incomplete;
    };
    if !read {
        let (body, crc) = packet.split_at(len - 2);
        let got = match crc {
            [hi, lo] => u16::from_be_bytes([*hi, *lo]),
            _ => return Decoded::Incomplete,
        };
        if crc16(body) != got {
            return Decoded::BadCrc { len };
        }
    }
    let data = packet.get(2..2 + n).unwrap_or(&[]);
    match command_from_parts(cmd, data) {
        Some(command) => Decoded::Packet {
            address,
            command,
            len,
        },
        None => Decoded::Unknown,
    }
}

fn command_from_parts(cmd: u8, d: &[u8]) -> Option<Command> {
    let i16_at =
        |i: usize| -> Option<i16> { Some(i16::from_be_bytes([*d.get(i)?, *d.get(i + 1)?])) };
    let u32_at = |i: usize| -> Option<u32> {
        Some(u32::from_be_bytes([
            *d.get(i)?,
            *d.get(i + 1)?,
            *d.get(i + 2)?,
            *d.get(i + 3)?,
        ]))
    };
    let i32_at = |i: usize| u32_at(i).map(|v| v as i32);
    // The buffer flag of the distance commands: 0 = queue, 1 = execute now; any other value
    // makes the packet invalid (and a packet that decodes re-encodes to its own bytes).
    let flag_at = |i: usize| -> Option<bool> {
        match *d.get(i)? {
            0 => Some(false),
            1 => Some(true),
            _ => None,
        }
    };
    Some(match cmd {
        code::DUTY_M1 => Command::DutyM1(i16_at(0)?),
        code::DUTY_M2 => Command::DutyM2(i16_at(0)?),
        code::DUTY_BOTH => Command::DutyBoth(i16_at(0)?, i16_at(2)?),
        code::SPEED_M1 => Command::SpeedM1(i32_at(0)?),
        code::SPEED_M2 => Command::SpeedM2(i32_at(0)?),
        code::SPEED_BOTH => Command::SpeedBoth(i32_at(0)?, i32_at(4)?),
        code::SPEED_ACCEL_M1 => Command::SpeedAccelM1 {
            accel: u32_at(0)?,
            speed: i32_at(4)?,
        },
        code::SPEED_ACCEL_M2 => Command::SpeedAccelM2 {
            accel: u32_at(0)?,
            speed: i32_at(4)?,
        },
        code::SPEED_ACCEL_BOTH => Command::SpeedAccelBoth {
            accel: u32_at(0)?,
            m1: i32_at(4)?,
            m2: i32_at(8)?,
        },
        code::SPEED_DISTANCE_M1 => Command::SpeedDistanceM1 {
            speed: i32_at(0)?,
            distance: u32_at(4)?,
            immediate: flag_at(8)?,
        },
        code::SPEED_DISTANCE_M2 => Command::SpeedDistanceM2 {
            speed: i32_at(0)?,
            distance: u32_at(4)?,
            immediate: flag_at(8)?,
        },
        code::SET_SERIAL_TIMEOUT => Command::SetSerialTimeout(*d.first()?),
        code::READ_ENCODER_M1 => Command::ReadEncoderM1,
        code::READ_ENCODER_M2 => Command::ReadEncoderM2,
        code::READ_SPEED_M1 => Command::ReadSpeedM1,
        code::READ_SPEED_M2 => Command::ReadSpeedM2,
        code::READ_MAIN_BATTERY => Command::ReadMainBattery,
        code::READ_FIRMWARE => Command::ReadFirmware,
        _ => return None,
    })
}

// ---------------------------------------------------------------------------------------------
// Driver.

/// Settings of a [`RoboClaw`] connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RoboClawConfig {
    /// Packet-serial address, 0x80-0x87 (set on the board with its MODE button).
    pub address: u8,
    /// Deadline, retries and resync of each request.
    pub policy: RequestPolicy,
    /// The device's own serial timeout, armed on connect (motors stop when no packet arrives
    /// within it). Rounded to 100 ms; zero disables it (not recommended).
    pub serial_timeout: Duration,
}

impl Default for RoboClawConfig {
    /// Address 0x80, [`RequestPolicy::ROBOCLAW`], 1 s serial timeout.
    fn default() -> Self {
        RoboClawConfig {
            address: ADDRESS_MIN,
            policy: RequestPolicy::ROBOCLAW,
            serial_timeout: Duration::from_secs(1),
        }
    }
}

/// A RoboClaw driven over a [`Link`]: writes are acknowledged, reads are CRC-checked, idempotent
/// commands are retried after the 10 ms resync, and dropping it stops both motors (best effort).
pub struct RoboClaw<S: Read + Write> {
    link: Link<S>,
    address: u8,
    policy: RequestPolicy,
}

impl<S: Read + Write> std::fmt::Debug for RoboClaw<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RoboClaw")
            .field("link", &self.link)
            .field("address", &self.address)
            .field("policy", &self.policy)
            .finish()
    }
}

impl RoboClaw<TTYPort> {
    /// Opens the serial port at `path` and connects (see [`RoboClaw::connect`]).
    pub fn open(path: &str, baud: u32, config: RoboClawConfig) -> Result<Self> {
        let link = open_serial(path, baud)?;
        Self::connect(link, config)
    }
}

impl<S: Read + Write> RoboClaw<S> {
    /// Takes over `link`, checks the address and arms the serial timeout (command 14). If arming
    /// fails the error is returned (and the motors are commanded to stop).
    pub fn connect(mut link: Link<S>, config: RoboClawConfig) -> Result<Self> {
        let address = check_address(config.address).map_err(|e| Error::InvalidArgument {
            device: "RoboClaw".into(),
            command: "connect".into(),
            reason: e.to_string(),
        })?;
        link.set_device(format!("RoboClaw {address:#04x}"));
        let mut rc = RoboClaw {
            link,
            address,
            policy: config.policy,
        };
        rc.set_serial_timeout(config.serial_timeout)?;
        Ok(rc)
    }

    /// The packet-serial address.
    pub fn address(&self) -> u8 {
        self.address
    }

    /// The request policy in use.
    pub fn policy(&self) -> RequestPolicy {
        self.policy
    }

    /// Changes the request policy.
    pub fn set_policy(&mut self, policy: RequestPolicy) {
        self.policy = policy;
    }

    /// The link (device and port names, the stream).
    pub fn link(&self) -> &Link<S> {
        &self.link
    }

    /// The link, mutably.
    pub fn link_mut(&mut self) -> &mut Link<S> {
        &mut self.link
    }

    fn codec_error(&self, command: &Command, e: CodecError) -> Error {
        match e {
            CodecError::Crc { expected, got } => {
                self.link.checksum_error(command.name(), expected, got)
            }
            CodecError::NotAck(b) => self.link.no_ack_error(command.name(), Some(b)),
            CodecError::BadAddress(_) | CodecError::BadValue(_) => {
                self.link.invalid_argument(command.name(), e.to_string())
            }
            CodecError::Length { .. } | CodecError::Malformed(_) => Error::BadReply {
                device: self.link.device().into(),
                port: self.link.port().into(),
                command: command.name().into(),
                reason: e.to_string(),
            },
        }
    }

    fn encode(&self, command: &Command) -> Result<Vec<u8>> {
        command
            .encode(self.address)
            .map_err(|e| self.codec_error(command, e))
    }

    /// Sends a write command and checks its ack; idempotent commands are retried after a resync.
    /// No ack in time gives [`Error::Timeout`] (counting the attempts), a wrong byte
    /// [`Error::NoAck`].
    pub fn write(&mut self, command: Command) -> Result<()> {
        if command.is_read() {
            return Err(self.link.invalid_argument(
                command.name(),
                "a read command has no ack; use the read methods",
            ));
        }
        let bytes = self.encode(&command)?;
        let mut reply = [0u8; 1];
        let policy = self.policy;
        let address = self.address;
        let device = self.link.device().to_owned();
        let port = self.link.port().to_owned();
        self.link.request(
            command.name(),
            &bytes,
            &mut reply,
            &policy,
            command.retry(),
            |r| {
                parse_ack(r).map_err(|e| match e {
                    CodecError::NotAck(b) => Error::NoAck {
                        device: device.clone(),
                        port: port.clone(),
                        command: command.name().into(),
                        got: Some(b),
                    },
                    other => Error::BadReply {
                        device: device.clone(),
                        port: port.clone(),
                        command: command.name().into(),
                        reason: format!("{other} (address {address:#04x})"),
                    },
                })
            },
        )
    }

    /// Sends a fixed-size read and returns its CRC-checked data.
    fn read_fixed(&mut self, command: Command) -> Result<Vec<u8>> {
        let data_len = command.reply_data_len().ok_or_else(|| {
            self.link
                .invalid_argument(command.name(), "not a fixed-size read")
        })?;
        let bytes = self.encode(&command)?;
        let mut reply = vec![0u8; data_len + 2];
        let policy = self.policy;
        let address = self.address;
        let device = self.link.device().to_owned();
        let port = self.link.port().to_owned();
        self.link.request(
            command.name(),
            &bytes,
            &mut reply,
            &policy,
            command.retry(),
            |r| match parse_read_reply(address, command.code(), r, data_len) {
                Ok(_) => Ok(()),
                Err(CodecError::Crc { expected, got }) => Err(Error::Checksum {
                    device: device.clone(),
                    port: port.clone(),
                    command: command.name().into(),
                    expected,
                    got,
                }),
                Err(e) => Err(Error::BadReply {
                    device: device.clone(),
                    port: port.clone(),
                    command: command.name().into(),
                    reason: e.to_string(),
                }),
            },
        )?;
        Ok(reply)
    }

    /// Reads the encoder count of `motor` (16/17).
    pub fn read_encoder(&mut self, motor: Motor) -> Result<EncoderReading> {
        let command = match motor {
            Motor::M1 => Command::ReadEncoderM1,
            Motor::M2 => Command::ReadEncoderM2,
        };
        let reply = self.read_fixed(command)?;
        parse_encoder_reply(self.address, motor, &reply).map_err(|e| self.codec_error(&command, e))
    }

    /// Reads the speed of `motor` in counts per second (18/19).
    pub fn read_speed(&mut self, motor: Motor) -> Result<i32> {
        let command = match motor {
            Motor::M1 => Command::ReadSpeedM1,
            Motor::M2 => Command::ReadSpeedM2,
        };
        let reply = self.read_fixed(command)?;
        parse_speed_reply(self.address, motor, &reply).map_err(|e| self.codec_error(&command, e))
    }

    /// Reads the main battery voltage in tenths of a volt (24).
    pub fn read_main_battery_decivolts(&mut self) -> Result<u16> {
        let command = Command::ReadMainBattery;
        let reply = self.read_fixed(command)?;
        parse_battery_reply(self.address, &reply).map_err(|e| self.codec_error(&command, e))
    }

    /// Reads the firmware version text (21), e.g. `"USB Roboclaw 2x15a v4.1.34"`.
    pub fn firmware_version(&mut self) -> Result<String> {
        let command = Command::ReadFirmware;
        let name = command.name();
        let bytes = self.encode(&command)?;
        let attempts = self.policy.attempts(command.retry());
        let mut last = None;
        for attempt in 1..=attempts {
            self.link.drain_input(name)?;
            self.link.send(name, &bytes)?;
            match self.read_firmware_reply(attempt) {
                Ok(text) => return Ok(text),
                Err(e @ (Error::Disconnected { .. } | Error::Io { .. })) => return Err(e),
                Err(e) => last = Some(e),
            }
            self.link.quiet_then_flush(name, self.policy.resync_quiet)?;
        }
        Err(last.unwrap_or_else(|| {
            self.link
                .timeout_error(name, self.policy.deadline, attempts)
        }))
    }

    /// Reads text up to its NUL, then the CRC, all within one deadline.
    fn read_firmware_reply(&mut self, attempt: u32) -> Result<String> {
        let command = Command::ReadFirmware;
        let name = command.name();
        let start = Instant::now();
        let deadline = self.policy.deadline;
        let mut reply = Vec::with_capacity(MAX_FIRMWARE_LEN + 4);
        let remaining = |start: Instant| deadline.saturating_sub(start.elapsed());
        loop {
            let mut b = [0u8; 1];
            self.link
                .read_exact_deadline(name, &mut b, remaining(start))
                .map_err(|e| retime(e, &self.link, name, deadline, attempt))?;
            reply.push(b[0]);
            if b[0] == 0 {
                break;
            }
            if reply.len() > MAX_FIRMWARE_LEN + 2 {
                return Err(self.codec_error(
                    &command,
                    CodecError::Malformed("firmware text longer than 48 bytes"),
                ));
            }
        }
        let mut crc = [0u8; 2];
        self.link
            .read_exact_deadline(name, &mut crc, remaining(start))
            .map_err(|e| retime(e, &self.link, name, deadline, attempt))?;
        reply.extend(crc);
        parse_firmware_reply(self.address, &reply).map_err(|e| self.codec_error(&command, e))
    }

    /// Sets the device's serial timeout (14); zero disables it.
    pub fn set_serial_timeout(&mut self, timeout: Duration) -> Result<()> {
        let units = serial_timeout_units(timeout).map_err(|e| {
            self.link
                .invalid_argument(Command::SetSerialTimeout(0).name(), e.to_string())
        })?;
        self.write(Command::SetSerialTimeout(units))
    }
}

/// Reports a timeout with the full per-attempt deadline and the attempt number.
fn retime<S: Read + Write>(
    e: Error,
    link: &Link<S>,
    name: &str,
    deadline: Duration,
    attempt: u32,
) -> Error {
    match e {
        Error::Timeout { .. } => link.timeout_error(name, deadline, attempt),
        other => other,
    }
}

impl<S: Read + Write> MotorController for RoboClaw<S> {
    fn set_duty(&mut self, left: f32, right: f32) -> Result<()> {
        let probe = Command::DutyBoth(0, 0);
        let l = duty_to_raw(left).map_err(|e| self.codec_error(&probe, e))?;
        let r = duty_to_raw(right).map_err(|e| self.codec_error(&probe, e))?;
        self.write(Command::DutyBoth(l, r))
    }

    fn set_speed(&mut self, left: i32, right: i32) -> Result<()> {
        self.write(Command::SpeedBoth(left, right))
    }

    /// Duty 0 on both (command 34): firmware 4.3.6 may drop the ack of one-byte commands.
    fn stop(&mut self) -> Result<()> {
        self.write(Command::DutyBoth(0, 0))
    }

    fn encoders(&mut self) -> Result<WheelPair<i64>> {
        Ok(WheelPair {
            left: self.read_encoder(Motor::M1)?.signed(),
            right: self.read_encoder(Motor::M2)?.signed(),
        })
    }

    fn speeds(&mut self) -> Result<WheelPair<i32>> {
        Ok(WheelPair {
            left: self.read_speed(Motor::M1)?,
            right: self.read_speed(Motor::M2)?,
        })
    }

    fn battery_volts(&mut self) -> Result<f32> {
        Ok(f32::from(self.read_main_battery_decivolts()?) / 10.0)
    }
}

impl<S: Read + Write> Drop for RoboClaw<S> {
    /// Stops both motors, best effort: errors are ignored, never a panic.
    fn drop(&mut self) {
        let _ = self.stop();
    }
}
