//! An emulated Pololu Maestro: the device side of [`crate::servo::maestro`], run on the
//! emulator harness ([`Emulator`]).
//!
//! Behaviour, after the Maestro user's guide:
//! - Commands in the compact and the Pololu protocol (for its device number; packets for other
//!   devices are ignored), with CRC-7 checked when enabled ([`MaestroModelConfig::crc`]).
//!   Malformed input sets the serial protocol error bit, a wrong CRC the CRC error bit; neither
//!   gets a reply. `A1` answers the error register (little-endian) and clears it.
//! - A target is clamped to its channel's range ([`MaestroModelConfig::min_us`]..`max_us`);
//!   target 0 turns the pulses off (position 0).
//! - The position moves linearly towards the target at the channel's speed (0.25 us per 10 ms;
//!   0 = at once). A channel whose pulses are off jumps to its first target. Acceleration
//!   limits are stored but not modelled (the driver turns them off for group moves).
//! - `90` answers the position (2 bytes, little-endian, quarter-us); `93` answers 1 while any
//!   channel moves, else 0; `A2` sends every channel to its home target.
//!
//! ```
//! use rover_hal::emulator::maestro::MaestroModel;
//! use rover_hal::emulator::{DeviceModel, ModelContext};
//! use std::time::Duration;
//!
//! let mut m = MaestroModel::default();
//! let ctx = |ms| ModelContext { now: Duration::from_millis(ms), gap: None };
//! let mut replies = Vec::new();
//! m.on_bytes(&[0x84, 0x00, 0x70, 0x2E], &ctx(0), &mut replies); // 1500 us (jumps: was off)
//! m.on_bytes(&[0x87, 0x00, 0x28, 0x00], &ctx(0), &mut replies); // speed 40
//! m.on_bytes(&[0x84, 0x00, 0x20, 0x3E], &ctx(0), &mut replies); // 2000 us
//! m.advance(Duration::from_millis(250));
//! assert_eq!(m.position_us(0), 1750);
//! ```

use crate::emulator::{CommandLog, DeviceModel, Emulator, LogLimit, ModelContext};
use crate::servo::maestro::{CHANNELS, DEFAULT_DEVICE, Decoded, MaestroCommand, error_bits};
use std::time::Duration;

/// Commands kept in the log ([`MaestroModel::history`]) by default: the latest 256
/// ([`MaestroModel::with_log_limit`] to change it).
pub const HISTORY: usize = 256;
/// Bytes of an unfinished packet kept before the buffer is declared overrun.
const MAX_PENDING: usize = 256;

/// Settings of the emulated device (what the Maestro Control Center would configure).
#[derive(Debug, Clone, PartialEq)]
pub struct MaestroModelConfig {
    /// Number of channels: 6, 12, 18 or 24 (at most 24).
    pub channels: u8,
    /// Device number for the Pololu protocol (default 12).
    pub device: u8,
    /// Whether command packets carry a CRC-7 byte.
    pub crc: bool,
    /// Smallest target each channel accepts, us (targets below are clamped).
    pub min_us: u16,
    /// Largest target each channel accepts, us (targets above are clamped).
    pub max_us: u16,
    /// Home target of every channel for `A2`, us (0: off).
    pub home_us: u16,
}

impl Default for MaestroModelConfig {
    /// 24 channels, device 12, no CRC, range 500-2500 us, home 1500 us.
    fn default() -> Self {
        MaestroModelConfig {
            channels: CHANNELS,
            device: DEFAULT_DEVICE,
            crc: false,
            min_us: 500,
            max_us: 2500,
            home_us: 1500,
        }
    }
}

/// One emulated channel. Values are in quarter-microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MaestroChannel {
    /// Target (0: pulses off).
    pub target: u16,
    /// Current position (0: pulses off); fractional while moving.
    pub position: f64,
    /// Speed limit, 0.25 us per 10 ms (0: unlimited).
    pub speed: u16,
    /// Acceleration limit (stored only).
    pub acceleration: u16,
}

/// The emulated device's state. Read it through the emulator handle
/// ([`Emulator::with_model`]).
#[derive(Debug, Clone)]
pub struct MaestroModel {
    config: MaestroModelConfig,
    channels: Vec<MaestroChannel>,
    errors: u16,
    now: Duration,
    pending: Vec<u8>,
    history: CommandLog<MaestroCommand>,
    connected: bool,
}

/// A Maestro emulator handle.
pub type MaestroEmulator = Emulator<MaestroModel>;

impl Default for MaestroModel {
    fn default() -> Self {
        Self::new(MaestroModelConfig::default())
    }
}

impl MaestroModel {
    /// A device just powered up with `config`: every channel off.
    pub fn new(config: MaestroModelConfig) -> Self {
        let n = usize::from(config.channels.min(CHANNELS));
        MaestroModel {
            config,
            channels: vec![MaestroChannel::default(); n],
            errors: 0,
            now: Duration::ZERO,
            pending: Vec::new(),
            history: CommandLog::new(LogLimit::Latest(HISTORY)),
            connected: true,
        }
    }

    /// The settings.
    pub fn config(&self) -> &MaestroModelConfig {
        &self.config
    }

    /// State of `channel`.
    pub fn channel(&self, channel: u8) -> Option<&MaestroChannel> {
        self.channels.get(usize::from(channel))
    }

    /// Position of `channel` in whole quarter-microseconds (0: off or no such channel).
    pub fn position(&self, channel: u8) -> u16 {
        self.channel(channel).map_or(0, |c| {
            c.position.round().clamp(0.0, f64::from(u16::MAX)) as u16
        })
    }

    /// Position of `channel` in microseconds (0: off or no such channel).
    pub fn position_us(&self, channel: u8) -> u16 {
        crate::servo::maestro::quarters_to_us(self.position(channel))
    }

    /// Every channel's position in microseconds (0: off).
    pub fn pulses_us(&self) -> Vec<u16> {
        (0..self.channels.len() as u8)
            .map(|c| self.position_us(c))
            .collect()
    }

    /// Whether any channel is moving.
    pub fn is_moving(&self) -> bool {
        self.channels
            .iter()
            .any(|c| c.position != f64::from(c.target))
    }

    /// The error register (not cleared by reading it here).
    pub fn errors(&self) -> u16 {
        self.errors
    }

    /// The latest commands executed, oldest first, within the log's limit
    /// ([`CommandLog::dropped`] counts the older ones).
    pub fn history(&self) -> &CommandLog<MaestroCommand> {
        &self.history
    }

    /// The same model with its command log keeping at most `limit` commands (default
    /// [`LogLimit::Latest`]`(`[`HISTORY`]`)`).
    pub fn with_log_limit(mut self, limit: LogLimit) -> Self {
        self.history.set_limit(limit);
        self
    }

    /// Changes the limit of the command log; a smaller one drops the oldest commands at once
    /// (counted in [`CommandLog::dropped`]).
    pub fn set_log_limit(&mut self, limit: LogLimit) {
        self.history.set_limit(limit);
    }

    /// Whether the host is still connected.
    pub fn is_connected(&self) -> bool {
        self.connected
    }

    fn clamp_target(&self, target: u16) -> u16 {
        if target == 0 {
            return 0;
        }
        // A configuration with `min_us > max_us` is taken as the range between the two
        // (`u16::clamp` would panic on it).
        let (a, b) = (
            self.config.min_us.saturating_mul(4),
            self.config.max_us.saturating_mul(4),
        );
        target.clamp(a.min(b), a.max(b))
    }

    fn set_target(&mut self, channel: u8, target: u16) -> bool {
        let target = self.clamp_target(target);
        let Some(c) = self.channels.get_mut(usize::from(channel)) else {
            return false;
        };
        c.target = target;
        // Pulses off (or turned off): no position to move from; jump.
        if target == 0 || c.position == 0.0 || c.speed == 0 {
            c.position = f64::from(target);
        }
        true
    }

    fn execute(&mut self, cmd: &MaestroCommand, replies: &mut Vec<Vec<u8>>) {
        let n = self.channels.len();
        let ok = match cmd {
            MaestroCommand::SetTarget { channel, target } => self.set_target(*channel, *target),
            MaestroCommand::SetMultipleTargets {
                first_channel,
                targets,
            } => {
                if usize::from(*first_channel) + targets.len() > n {
                    false
                } else {
                    for (k, t) in targets.iter().enumerate() {
                        self.set_target(first_channel + k as u8, *t);
                    }
                    true
                }
            }
            MaestroCommand::SetSpeed { channel, speed } => {
                match self.channels.get_mut(usize::from(*channel)) {
                    Some(c) => {
                        c.speed = *speed;
                        true
                    }
                    None => false,
                }
            }
            MaestroCommand::SetAcceleration {
                channel,
                acceleration,
            } => match self.channels.get_mut(usize::from(*channel)) {
                Some(c) if *acceleration <= 255 => {
                    c.acceleration = *acceleration;
                    true
                }
                _ => false,
            },
            MaestroCommand::GetPosition { channel } => {
                if usize::from(*channel) < n {
                    replies.push(self.position(*channel).to_le_bytes().to_vec());
                    true
                } else {
                    false
                }
            }
            MaestroCommand::GetMovingState => {
                replies.push(vec![u8::from(self.is_moving())]);
                true
            }
            MaestroCommand::GetErrors => {
                replies.push(self.errors.to_le_bytes().to_vec());
                self.errors = 0;
                true
            }
            MaestroCommand::GoHome => {
                let home = self.config.home_us.saturating_mul(4);
                for ch in 0..n as u8 {
                    self.set_target(ch, home);
                }
                true
            }
        };
        if ok {
            self.history.push(cmd.clone());
        } else {
            self.errors |= error_bits::SERIAL_PROTOCOL;
        }
    }
}

impl DeviceModel for MaestroModel {
    fn name(&self) -> String {
        "Maestro".into()
    }

    fn on_bytes(&mut self, bytes: &[u8], ctx: &ModelContext, replies: &mut Vec<Vec<u8>>) {
        self.advance(ctx.now);
        self.pending.extend_from_slice(bytes);
        let mut start = 0;
        loop {
            let rest = self.pending.get(start..).unwrap_or_default();
            let used = match MaestroCommand::decode(rest, self.config.crc, self.config.device) {
                Decoded::Incomplete => break,
                Decoded::Command { command, len, .. } => {
                    self.execute(&command, replies);
                    len
                }
                Decoded::ForOtherDevice { len } => len,
                Decoded::BadCrc { len } => {
                    self.errors |= error_bits::SERIAL_CRC;
                    len
                }
                Decoded::Invalid { len } => {
                    self.errors |= error_bits::SERIAL_PROTOCOL;
                    len
                }
            };
            start += used.max(1);
        }
        self.pending.drain(..start.min(self.pending.len()));
        if self.pending.len() > MAX_PENDING {
            self.pending.clear();
            self.errors |= error_bits::SERIAL_BUFFER_FULL;
        }
    }

    fn advance(&mut self, now: Duration) {
        if now <= self.now {
            return;
        }
        let dt_ms = (now - self.now).as_secs_f64() * 1000.0;
        self.now = now;
        for c in &mut self.channels {
            let target = f64::from(c.target);
            if c.position == target {
                continue;
            }
            if c.speed == 0 || c.target == 0 || c.position == 0.0 {
                c.position = target;
                continue;
            }
            let step = f64::from(c.speed) * dt_ms / 10.0;
            let d = target - c.position;
            c.position = if d.abs() <= step {
                target
            } else {
                c.position + step.copysign(d)
            };
        }
    }

    fn on_disconnect(&mut self, now: Duration) {
        // The servos keep their pulses; only the line is lost.
        self.advance(now);
        self.connected = false;
        self.pending.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression (found by the `emulators` fuzz target): a model configured with
    /// `min_us > max_us` panicked in `u16::clamp` on the first target.
    #[test]
    fn inverted_range_clamps_instead_of_panicking() {
        let mut m = MaestroModel::new(MaestroModelConfig {
            min_us: 2000,
            max_us: 1000,
            ..MaestroModelConfig::default()
        });
        let ctx = ModelContext {
            now: Duration::ZERO,
            gap: None,
        };
        let mut replies = Vec::new();
        // Set target 3000 us (12000 quarter-us) on channel 0, compact protocol.
        m.on_bytes(
            &[0x84, 0, (12000 & 0x7F) as u8, (12000 >> 7) as u8],
            &ctx,
            &mut replies,
        );
        assert_eq!(m.position(0), 2000 * 4);
        m.on_bytes(
            &[0x84, 0, (4000 & 0x7F) as u8, (4000 >> 7) as u8],
            &ctx,
            &mut replies,
        );
        assert_eq!(m.position(0), 1000 * 4);
        assert!(replies.is_empty());
    }
}
