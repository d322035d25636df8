//! The twin's devices: rover-hal's RoboClaw and SSC-32 emulators on pseudo-terminals, on one
//! simulated clock, seen by the physics through [`MotorSource`] and [`ServoSource`].
//!
//! - [`EmulatedMotors`] owns a RoboClaw emulator. The physics reads the emulator's motor state
//!   (its actual speed per motor, which follows duty and speed commands, ramps, the serial
//!   timeout and a disconnect) and the twin writes the wheels' encoder counts back to it, so a
//!   driver that reads the encoders sees stalled wheels stand still and spinning wheels turn.
//! - [`EmulatedServos`] owns an SSC-32 emulator. The physics reads the pulses the board is
//!   putting out now; group moves progress on the emulator's clock.
//! - Both emulators take their time from one shared
//!   [`ManualClock`](rover_hal::emulator::ManualClock) that the closed loop sets
//!   from the twin's [`SimClock`](crate::clock::SimClock) after every physics step: the servos
//!   move, the encoders count and the serial timeout runs in simulated time.
//!
//! The real drivers ([`rover_hal::motor::roboclaw::RoboClaw`], [`rover_hal::servo::ssc32::Ssc32`])
//! open [`EmulatedMotors::port_name`] and [`EmulatedServos::port_name`] exactly as they would
//! open a serial device.
//!
//! ```
//! use rover_hal::emulator::ManualClock;
//! use rover_hal::motor::MotorController;
//! use rover_hal::motor::roboclaw::{RoboClaw, RoboClawConfig};
//! use rover_sim::devices::EmulatedMotors;
//! use rover_sim::physics::{MotorCommand, RoverParams};
//! use rover_sim::sim::MotorSource;
//! use std::sync::Arc;
//!
//! let clock = Arc::new(ManualClock::new());
//! let mut motors = EmulatedMotors::spawn(clock, &RoverParams::default())?;
//! let mut rc = RoboClaw::open(motors.port_name(), 38400, RoboClawConfig::default())
//!     .map_err(rover_sim::Error::device)?;
//! rc.set_duty(0.5, 0.5).map_err(rover_sim::Error::device)?;
//! // Half duty (16384 of 32767): half of the wheels' top speed (0.3 m/s at 2000 counts/m).
//! let MotorCommand::Speed(v) = motors.motor_state()?.left else { unreachable!() };
//! assert!((v - 300.0).abs() < 0.02);
//! # Ok::<(), rover_sim::Error>(())
//! ```

use crate::error::{Error, Result};
use crate::physics::{GroundTruth, MotorCommand, MotorState, RoverParams};
use crate::sim::{MotorSource, ServoSource};
use rover_hal::emulator::roboclaw::RoboClawModel;
use rover_hal::emulator::ssc32::{Ssc32Emulator, Ssc32Model};
use rover_hal::emulator::{Emulator, LogLimit, SharedClock};
use rover_hal::servo::ssc32::CHANNELS;
use std::time::Duration;

/// The RoboClaw's packet-serial address in the twin.
pub const ROBOCLAW_ADDRESS: u8 = 0x80;

/// Commands of the RoboClaw emulator's log ([`RoboClawState::commands`]) the twin keeps: the
/// latest this many (the emulator's own bound, [`LogLimit::Latest`]; the log counts the
/// commands it dropped), so that a long run's memory does not grow with its commands (a drive
/// refresh every half second).
///
/// [`RoboClawState::commands`]: rover_hal::emulator::roboclaw::RoboClawState::commands
pub const MOTOR_COMMAND_LOG: usize = 1024;

/// A RoboClaw emulator as the twin's motor source: M1 drives the left wheels, M2 the right.
pub struct EmulatedMotors {
    emu: Emulator<RoboClawModel>,
    counts_per_metre: f64,
    encoder: [f64; 2],
}

impl std::fmt::Debug for EmulatedMotors {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EmulatedMotors")
            .field("emulator", &self.emu)
            .field("encoder", &self.encoder)
            .finish()
    }
}

impl EmulatedMotors {
    /// Starts a RoboClaw emulator at [`ROBOCLAW_ADDRESS`] on a new pseudo-terminal, its device
    /// time from `clock`. Its speed at full duty is set to the rover's top wheel speed in counts
    /// (`max_wheel_speed * counts_per_metre`), so that duty and speed commands mean the same to
    /// the emulator and to the physics; its command log keeps the latest [`MOTOR_COMMAND_LOG`]
    /// commands. Refused if `params` are out of range or the pseudo-terminal cannot be opened.
    pub fn spawn(clock: SharedClock, params: &RoverParams) -> Result<Self> {
        params.validate()?;
        let emu = Emulator::spawn_with_clock(Self::model(params), clock).map_err(Error::device)?;
        Ok(EmulatedMotors {
            emu,
            counts_per_metre: params.counts_per_metre,
            encoder: [0.0; 2],
        })
    }

    /// The RoboClaw as powered up for `params` (validated).
    fn model(params: &RoverParams) -> RoboClawModel {
        let mut model = RoboClawModel::new(ROBOCLAW_ADDRESS)
            .with_log_limit(LogLimit::Latest(MOTOR_COMMAND_LOG));
        model.state.max_speed = params.max_wheel_speed * params.counts_per_metre;
        model
    }

    /// Powers the device up again for `params`, on the same emulator thread and
    /// pseudo-terminal (its path stays; close the driver first and open it again after): the
    /// model is as [`EmulatedMotors::spawn`] makes it (stopped, encoders and command log
    /// empty), pending faults are cleared and the encoders the twin wrote are zeroed; the
    /// emulator's statistics go on counting. An emulator that has been disconnected is spawned
    /// again on a new pseudo-terminal. Refused if `params` are out of range or the
    /// pseudo-terminal cannot be opened.
    pub fn power_cycle(&mut self, params: &RoverParams) -> Result<()> {
        params.validate()?;
        if self.emu.is_connected() {
            self.emu.clear_faults();
            let model = Self::model(params);
            self.emu.with_model(|m| *m = model);
        } else {
            let clock = self.emu.clock().clone();
            self.emu =
                Emulator::spawn_with_clock(Self::model(params), clock).map_err(Error::device)?;
        }
        self.counts_per_metre = params.counts_per_metre;
        self.encoder = [0.0; 2];
        Ok(())
    }

    /// The pseudo-terminal path a driver opens.
    pub fn port_name(&self) -> &str {
        self.emu.port_name()
    }

    /// The emulator handle (device state, fault injection, statistics).
    pub fn emulator(&self) -> &Emulator<RoboClawModel> {
        &self.emu
    }

    /// The emulator handle, mutably (e.g. to [`Emulator::disconnect`] it).
    pub fn emulator_mut(&mut self) -> &mut Emulator<RoboClawModel> {
        &mut self.emu
    }

    /// The encoder counts the twin has written so far (left, right).
    pub fn encoder_counts(&self) -> [f64; 2] {
        self.encoder
    }

    /// Writes the wheels' rotation over a step of `dt` seconds (from
    /// [`GroundTruth::wheel_speed`]) into the emulator's encoders. Refused if `dt` is not
    /// finite and positive.
    pub fn write_encoders(&mut self, truth: &GroundTruth, dt: f64) -> Result<()> {
        crate::error::positive("dt", dt)?;
        for (e, v) in self.encoder.iter_mut().zip(truth.wheel_speed) {
            *e += v * dt * self.counts_per_metre;
        }
        let counts = self.encoder;
        self.emu.with_model(|m| m.state.encoder = counts);
        Ok(())
    }
}

impl MotorSource for EmulatedMotors {
    /// The emulator's actual motor speeds, in counts per second.
    fn motor_state(&mut self) -> Result<MotorState> {
        let [l, r] = self.emu.with_model(|m| m.state.speed);
        Ok(MotorState {
            left: MotorCommand::Speed(l),
            right: MotorCommand::Speed(r),
        })
    }
}

/// An SSC-32 emulator as the twin's servo source.
pub struct EmulatedServos {
    emu: Ssc32Emulator,
    clock: SharedClock,
    pulses: [u16; CHANNELS as usize],
    read_at: Option<Duration>,
}

impl std::fmt::Debug for EmulatedServos {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EmulatedServos")
            .field("emulator", &self.emu)
            .field("read_at", &self.read_at)
            .finish()
    }
}

impl EmulatedServos {
    /// Starts an SSC-32 emulator (every output off) on a new pseudo-terminal, its device time
    /// from `clock`. Refused if the pseudo-terminal cannot be opened.
    pub fn spawn(clock: SharedClock) -> Result<Self> {
        let emu =
            Emulator::spawn_with_clock(Ssc32Model::new(), clock.clone()).map_err(Error::device)?;
        Ok(EmulatedServos {
            emu,
            clock,
            pulses: [0; CHANNELS as usize],
            read_at: None,
        })
    }

    /// The pseudo-terminal path a driver opens.
    pub fn port_name(&self) -> &str {
        self.emu.port_name()
    }

    /// The emulator handle (device state, fault injection, statistics).
    pub fn emulator(&self) -> &Ssc32Emulator {
        &self.emu
    }

    /// Powers the board up again (every output off), on the same emulator thread and
    /// pseudo-terminal (its path stays; close the driver first and open it again after);
    /// pending faults are cleared, the emulator's statistics go on counting. An emulator that
    /// has been disconnected is spawned again on a new pseudo-terminal. Refused if the
    /// pseudo-terminal cannot be opened.
    pub fn power_cycle(&mut self) -> Result<()> {
        if self.emu.is_connected() {
            self.emu.clear_faults();
            self.emu.with_model(|m| *m = Ssc32Model::new());
        } else {
            self.emu = Emulator::spawn_with_clock(Ssc32Model::new(), self.clock.clone())
                .map_err(Error::device)?;
        }
        self.pulses = [0; CHANNELS as usize];
        self.read_at = None;
        Ok(())
    }

    /// Every channel's pulse now, us (0: output off). Read from the emulator once per clock
    /// time: the physics asks for several channels per step.
    pub fn pulses(&mut self) -> &[u16; CHANNELS as usize] {
        let now = self.clock.now();
        if self.read_at != Some(now) {
            self.pulses = self.emu.with_model(|m| m.pulses());
            self.read_at = Some(now);
        }
        &self.pulses
    }
}

impl ServoSource for EmulatedServos {
    fn pulse_us(&mut self, channel: u8) -> Option<u16> {
        self.pulses()
            .get(usize::from(channel))
            .copied()
            .filter(|&p| p != 0)
    }
}
