//! The crate's one error type. Every device error names the device, the port and the command.

use std::time::Duration;

/// Everything that can go wrong in rover-hal.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No (complete) reply arrived before the deadline, after every allowed attempt.
    #[error(
        "{device} on {port}: `{command}` timed out after {attempts} attempt(s) of {deadline:?}"
    )]
    Timeout {
        /// Device name, e.g. "RoboClaw 0x80".
        device: String,
        /// Port path, or a description of the stream.
        port: String,
        /// The command, in words.
        command: String,
        /// The deadline of one attempt.
        deadline: Duration,
        /// Attempts made.
        attempts: u32,
    },
    /// A reply arrived with a wrong checksum / CRC.
    #[error(
        "{device} on {port}: `{command}` reply has bad checksum (expected {expected:#06x}, got {got:#06x})"
    )]
    Checksum {
        /// Device name.
        device: String,
        /// Port path.
        port: String,
        /// The command, in words.
        command: String,
        /// Checksum computed over the reply.
        expected: u16,
        /// Checksum received.
        got: u16,
    },
    /// A write that must be acknowledged was not (or with the wrong byte).
    #[error("{device} on {port}: `{command}` was not acknowledged (got {got:?})")]
    NoAck {
        /// Device name.
        device: String,
        /// Port path.
        port: String,
        /// The command, in words.
        command: String,
        /// The byte received instead of the ack, if any.
        got: Option<u8>,
    },
    /// The port is gone (USB unplugged, broken pipe, end of stream). Reopen to go on.
    #[error("{device} on {port}: disconnected during `{command}`: {source}")]
    Disconnected {
        /// Device name.
        device: String,
        /// Port path.
        port: String,
        /// The command, in words.
        command: String,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A reply arrived with a valid checksum but content the protocol does not allow (wrong
    /// length, missing terminator, unexpected echo).
    #[error("{device} on {port}: `{command}` reply is malformed: {reason}")]
    BadReply {
        /// Device name.
        device: String,
        /// Port path.
        port: String,
        /// The command, in words.
        command: String,
        /// What is wrong with it.
        reason: String,
    },
    /// Any other I/O error.
    #[error("{device} on {port}: I/O error during `{command}`: {source}")]
    Io {
        /// Device name.
        device: String,
        /// Port path.
        port: String,
        /// The command, in words.
        command: String,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// An argument is out of the device's or the protocol's range; nothing was sent.
    #[error("{device}: invalid argument to `{command}`: {reason}")]
    InvalidArgument {
        /// Device name.
        device: String,
        /// The command, in words.
        command: String,
        /// Why it is refused.
        reason: String,
    },
    /// A servo pulse outside the channel's configured limits; nothing was sent. A disabled
    /// channel (no limits configured) has the empty limits `[0, 0]`, and its message says so.
    #[error("{}", out_of_limits_message(*.channel, *.pulse_us, *.min_us, *.max_us))]
    OutOfLimits {
        /// The channel.
        channel: u8,
        /// The pulse asked for, in microseconds.
        pulse_us: u16,
        /// The channel's minimum pulse (0 if the channel is disabled).
        min_us: u16,
        /// The channel's maximum pulse (0 if the channel is disabled).
        max_us: u16,
    },
    /// The device cannot do this (e.g. the Sabertooth has no encoders).
    #[error("{device}: `{command}` is not supported by this device")]
    Unsupported {
        /// Device name.
        device: String,
        /// The command, in words.
        command: String,
    },
    /// A configuration (limits, gait, rover TOML) is invalid.
    #[error("invalid configuration: {0}")]
    Config(String),
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// The message of [`Error::OutOfLimits`]: a disabled channel (limits `[0, 0]`, which
/// [`ChannelLimits::new`](crate::limits::ChannelLimits::new) never makes) says so and how to
/// enable it.
fn out_of_limits_message(channel: u8, pulse_us: u16, min_us: u16, max_us: u16) -> String {
    if min_us == 0 && max_us == 0 {
        format!(
            "servo channel {channel} is disabled (no limits are configured for it), so pulse \
             {pulse_us} us was refused and nothing was sent; to use the channel, give it limits \
             (`[servo.limits]` in the rover configuration, `ServoLimits::set` in Rust, \
             `limits={{{channel}: (min_us, max_us)}}` in Python)"
        )
    } else {
        format!(
            "servo channel {channel}: pulse {pulse_us} us is outside its limits [{min_us}, \
             {max_us}] us; nothing was sent"
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::limits::{ChannelLimits, ServoLimits};

    #[test]
    fn a_disabled_channel_says_so_and_how_to_enable_it() {
        let mut limits = ServoLimits::none();
        limits.set(2, ChannelLimits::THESIS).unwrap();
        let e = limits.check(5, 1500).unwrap_err();
        assert!(matches!(
            e,
            Error::OutOfLimits {
                channel: 5,
                pulse_us: 1500,
                min_us: 0,
                max_us: 0
            }
        ));
        let text = e.to_string();
        assert!(text.starts_with("servo channel 5 is disabled"), "{text}");
        assert!(
            text.contains("pulse 1500 us was refused and nothing was sent"),
            "{text}"
        );

        assert!(text.contains("[servo.limits]"), "{text}");
        assert!(text.contains("limits={5: (min_us, max_us)}"), "{text}");
        assert!(!text.contains("[0, 0]"), "{text}");
    }

    #[test]
    fn a_pulse_outside_enabled_limits_names_them() {
        let mut limits = ServoLimits::none();
        limits.set(2, ChannelLimits::THESIS).unwrap();
        let text = limits.check(2, 2000).unwrap_err().to_string();
        assert_eq!(
            text,
            "servo channel 2: pulse 2000 us is outside its limits [1100, 1900] us; nothing was sent"
        );
        assert!(!text.contains("disabled"));
    }
}
