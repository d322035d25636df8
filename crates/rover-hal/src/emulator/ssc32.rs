//! An emulated Lynxmotion SSC-32: the device side of [`crate::servo::ssc32`], run on the
//! emulator harness ([`Emulator`]).
//!
//! Behaviour, after the SSC-32U user guide:
//! - Lines end with a carriage return and are parsed with [`Ssc32Command::parse`]; a line that
//!   is not a command is ignored without a reply (and counted in
//!   [`Ssc32Model::ignored_lines`]).
//! - A move line is a *group move*: every channel of the line moves linearly from where it is
//!   and all of them finish together, after `max(T, max |travel| / S)` (`S` per channel).
//! - A channel whose output is off (after power-up or `P0`) ignores `S` and `T` and jumps to
//!   its target at once: the behaviour that makes the driver send a known pose first.
//! - Pulses outside 500-2500 us are clamped to that range, as the board does.
//! - `Q` answers `+` while any channel moves, else `.`; `QP` one byte per channel, pulse / 10;
//!   `STOP` freezes a channel where it is; `VER` answers the version text and `\r`.
//!
//! Time comes from the emulator's clock, so the servos move in simulated time in the twin.
//!
//! ```
//! use rover_hal::emulator::ssc32::Ssc32Model;
//! use rover_hal::emulator::{DeviceModel, ModelContext};
//! use std::time::Duration;
//!
//! let mut m = Ssc32Model::new();
//! let ctx = |ms| ModelContext { now: Duration::from_millis(ms), gap: None };
//! let mut replies = Vec::new();
//! m.on_bytes(b"#0P1000\r", &ctx(0), &mut replies); // first command: jumps
//! m.on_bytes(b"#0P2000T1000\r", &ctx(0), &mut replies);
//! m.advance(Duration::from_millis(500));
//! assert_eq!(m.pulse_us(0), 1500);
//! m.on_bytes(b"QP0\r", &ctx(500), &mut replies);
//! assert_eq!(replies, vec![vec![150]]);
//! ```

use crate::emulator::{CommandLog, DeviceModel, Emulator, LogLimit, ModelContext};
use crate::servo::ssc32::{
    CHANNELS, CR, DONE, MAX_PULSE_US, MIN_PULSE_US, MOVING, Ssc32Command, encode_pulse,
};
use std::time::Duration;

/// The version text the emulated board reports to `VER`.
pub const EMULATED_VERSION: &str = "SSC32-V2.50USB";
/// Longest line the emulated board buffers; a longer one is dropped.
pub const MAX_LINE: usize = 512;
/// Commands kept in the log ([`Ssc32Model::history`]) by default: the latest 256
/// ([`Ssc32Model::with_log_limit`] to change it).
pub const HISTORY: usize = 256;

/// One emulated output channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ssc32Channel {
    /// Pulse at the start of the current move, us (0: output off).
    pub from_us: u16,
    /// Target of the current move, us (0: output off).
    pub target_us: u16,
    /// When the current move started, on the emulator's clock.
    pub start: Duration,
    /// When the current move ends.
    pub end: Duration,
}

impl Ssc32Channel {
    /// The pulse at time `now`, us (0: output off).
    pub fn pulse_at(&self, now: Duration) -> u16 {
        if self.target_us == 0 || self.from_us == 0 || now >= self.end {
            return self.target_us;
        }
        if now <= self.start {
            return self.from_us;
        }
        let span = (self.end - self.start).as_secs_f64();
        let f = (now - self.start).as_secs_f64() / span;
        let p = f64::from(self.from_us) + (f64::from(self.target_us) - f64::from(self.from_us)) * f;
        p.round() as u16
    }

    /// Whether the channel is moving at `now`.
    pub fn is_moving(&self, now: Duration) -> bool {
        self.target_us != 0 && self.from_us != 0 && now < self.end && self.from_us != self.target_us
    }
}

/// The emulated board's state. Read it through the emulator handle
/// ([`Emulator::with_model`]).
#[derive(Debug, Clone)]
pub struct Ssc32Model {
    channels: [Ssc32Channel; CHANNELS as usize],
    now: Duration,
    line: Vec<u8>,
    overflow: bool,
    history: CommandLog<Ssc32Command>,
    ignored: u64,
    connected: bool,
}

impl Default for Ssc32Model {
    fn default() -> Self {
        Self::new()
    }
}

/// An SSC-32 emulator handle.
pub type Ssc32Emulator = Emulator<Ssc32Model>;

impl Ssc32Model {
    /// A board just powered up: every output off.
    pub fn new() -> Self {
        Ssc32Model {
            channels: [Ssc32Channel::default(); CHANNELS as usize],
            now: Duration::ZERO,
            line: Vec::new(),
            overflow: false,
            history: CommandLog::new(LogLimit::Latest(HISTORY)),
            ignored: 0,
            connected: true,
        }
    }

    /// The pulse of `channel` now, us (0: output off or no such channel).
    pub fn pulse_us(&self, channel: u8) -> u16 {
        self.channels
            .get(usize::from(channel))
            .map_or(0, |c| c.pulse_at(self.now))
    }

    /// Every channel's pulse now, us (0: output off).
    pub fn pulses(&self) -> [u16; CHANNELS as usize] {
        let mut out = [0u16; CHANNELS as usize];
        for (o, c) in out.iter_mut().zip(&self.channels) {
            *o = c.pulse_at(self.now);
        }
        out
    }

    /// The state of `channel`.
    pub fn channel(&self, channel: u8) -> Option<&Ssc32Channel> {
        self.channels.get(usize::from(channel))
    }

    /// Whether any channel is moving now.
    pub fn is_moving(&self) -> bool {
        self.channels.iter().any(|c| c.is_moving(self.now))
    }

    /// The latest commands received, oldest first, within the log's limit
    /// ([`CommandLog::dropped`] counts the older ones).
    pub fn history(&self) -> &CommandLog<Ssc32Command> {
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

    /// Lines that were not commands (ignored without a reply, as on the board).
    pub fn ignored_lines(&self) -> u64 {
        self.ignored
    }

    /// Whether the host is still connected.
    pub fn is_connected(&self) -> bool {
        self.connected
    }

    /// The emulator's current time as last seen by the model.
    pub fn now(&self) -> Duration {
        self.now
    }

    fn execute(&mut self, cmd: &Ssc32Command, replies: &mut Vec<Vec<u8>>) {
        let now = self.now;
        match cmd {
            Ssc32Command::Move { targets, time_ms } => {
                // The group's time: the longest of T and every channel's travel at its speed.
                let mut span = Duration::from_millis(u64::from(time_ms.unwrap_or(0)));
                let clamp = |p: u16| {
                    if p == 0 {
                        0
                    } else {
                        p.clamp(MIN_PULSE_US, MAX_PULSE_US)
                    }
                };
                for t in targets {
                    let (Some(c), Some(s)) =
                        (self.channels.get(usize::from(t.channel)), t.speed_us_per_s)
                    else {
                        continue;
                    };
                    let from = c.pulse_at(now);
                    if from != 0 && s > 0 {
                        let travel = f64::from(from.abs_diff(clamp(t.pulse_us)));
                        span = span.max(Duration::from_secs_f64(travel / f64::from(s)));
                    }
                }
                for t in targets {
                    let Some(c) = self.channels.get_mut(usize::from(t.channel)) else {
                        continue;
                    };
                    let from = c.pulse_at(now);
                    let target = clamp(t.pulse_us);
                    // An output that is off has no position: it jumps (S and T ignored).
                    let end = if from == 0 || target == 0 {
                        now
                    } else {
                        now + span
                    };
                    *c = Ssc32Channel {
                        from_us: from,
                        target_us: target,
                        start: now,
                        end,
                    };
                }
            }
            Ssc32Command::QueryMoving => {
                replies.push(vec![if self.is_moving() { MOVING } else { DONE }]);
            }
            Ssc32Command::QueryPulse(chs) => {
                replies.push(
                    chs.iter()
                        .map(|c| encode_pulse(self.pulse_us(*c)))
                        .collect(),
                );
            }
            Ssc32Command::Stop(ch) => {
                if let Some(c) = self.channels.get_mut(usize::from(*ch)) {
                    let here = c.pulse_at(now);
                    *c = Ssc32Channel {
                        from_us: here,
                        target_us: here,
                        start: now,
                        end: now,
                    };
                }
            }
            Ssc32Command::Version => {
                let mut v = EMULATED_VERSION.as_bytes().to_vec();
                v.push(CR);
                replies.push(v);
            }
        }
    }
}

impl DeviceModel for Ssc32Model {
    fn name(&self) -> String {
        "SSC-32".into()
    }

    fn on_bytes(&mut self, bytes: &[u8], ctx: &ModelContext, replies: &mut Vec<Vec<u8>>) {
        self.advance(ctx.now);
        for &b in bytes {
            match b {
                CR => {
                    let line = std::mem::take(&mut self.line);
                    if std::mem::take(&mut self.overflow) {
                        self.ignored += 1;
                        continue;
                    }
                    match Ssc32Command::parse(&line) {
                        Ok(cmd) => {
                            self.execute(&cmd, replies);
                            self.history.push(cmd);
                        }
                        Err(_) => self.ignored += 1,
                    }
                }
                b'\n' => {}
                _ if self.line.len() >= MAX_LINE => self.overflow = true,
                _ => self.line.push(b),
            }
        }
    }

    fn advance(&mut self, now: Duration) {
        self.now = self.now.max(now);
    }

    fn on_disconnect(&mut self, now: Duration) {
        // The board keeps its outputs when the host goes away; it only loses the line.
        self.advance(now);
        self.connected = false;
        self.line.clear();
    }
}
