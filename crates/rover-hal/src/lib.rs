//! # rover-hal
//!
//! The actuators of a wheel-legged rover, driven through their real serial protocols, and the
//! controller that turns the immobility detector's verdicts into wheel and leg actions.
//!
//! - [`servo`]: the [`servo::ServoController`] trait, the Lynxmotion SSC-32 and the Pololu Maestro.
//! - [`motor`]: the [`motor::MotorController`] trait, the Basicmicro RoboClaw and the Dimension
//!   Engineering Sabertooth.
//! - [`limits`]: per-channel servo limits; nothing outside them is ever sent.
//! - [`gait`]: gaits as data (poses loaded from TOML) and the thesis's built-in gaits.
//! - [`reconfig`]: the sans-io reconfiguration controller (thesis Figure 6).
//! - [`emulator`]: device-side emulators that answer on a pseudo-terminal, for tests and the twin.
//! - [`config`]: the rover configuration (TOML) naming the devices, their ports and limits, the
//!   gait, the camera mount and the controller's parameters; [`watchdog`]: a host-side motor
//!   watchdog; [`transport`]: the serial link the drivers share; [`error`]: the one error type.
//!
//! ## Wiring a rover
//!
//! The controller is sans-io: it reads no clock and touches no device. Your loop opens the
//! drivers, feeds the controller each verdict of terrain-core's detector with the frame's time
//! (and calls [`ReconfigController::tick`](reconfig::ReconfigController::tick) regularly), and
//! carries out each [`Action`](reconfig::Action) it returns on the devices. Below, the devices
//! are the [`emulator`]s on pseudo-terminals; on the rover the same code opens the ports of the
//! configuration (`/dev/ttyUSB0`, ...; `crates/rover-hal/examples/rover.toml` is a commented
//! configuration of the thesis's robot).
//!
//! ```
//! use rover_hal::config::RoverConfig;
//! use rover_hal::emulator::{Emulator, roboclaw::RoboClawModel, ssc32::Ssc32Model};
//! use rover_hal::motor::{MotorController, roboclaw::{RoboClaw, RoboClawConfig}};
//! use rover_hal::reconfig::{Action, Mode, ReconfigController};
//! use rover_hal::servo::ServoController;
//! use rover_hal::servo::ssc32::{Ssc32, Ssc32Command, Ssc32Config};
//! use terrain_core::motion::{Verdict, VerdictKind};
//!
//! let servo_emu = Emulator::spawn(Ssc32Model::new())?;
//! let motor_emu = Emulator::spawn(RoboClawModel::new(0x80))?;
//! let cfg = RoverConfig::from_toml(&format!(
//!     r#"
//!     gait = "four-leg"
//!     [servo]
//!     kind = "ssc32"
//!     port = "{servo_port}"
//!     baud = 115200
//!     [servo.limits]
//!     "0-15" = [1100, 1900]
//!     [motor]
//!     kind = "roboclaw"
//!     port = "{motor_port}"
//!     baud = 38400
//!     address = 128
//!     serial_timeout_ms = 500
//!     "#,
//!     servo_port = servo_emu.port_name(),
//!     motor_port = motor_emu.port_name(),
//! ))?;
//!
//! // The drivers, from the configuration. Every servo target is checked against the limits
//! // before a byte is sent; the home pose goes out before the first timed move.
//! let gait = cfg.load_gait(None)?; // a gait file: read it, pass Some(&text)
//! let home = cfg.home_targets(&gait)?;
//! let mut servos = Ssc32::open(
//!     &cfg.servo.port,
//!     cfg.servo.baud,
//!     Ssc32Config::new(cfg.servo.limits.clone(), home),
//! )?;
//! let mut motors = RoboClaw::open(
//!     &cfg.motor.port,
//!     cfg.motor.baud,
//!     RoboClawConfig {
//!         address: cfg.motor.address,
//!         serial_timeout: cfg.motor.serial_timeout,
//!         ..RoboClawConfig::default()
//!     },
//! )?; // dropping it stops the motors
//! let mut controller = ReconfigController::new(cfg.controller, gait.leg_cycle())?;
//!
//! // What each action means on the devices.
//! let mut act = |actions: Vec<Action>| -> rover_hal::Result<()> {
//!     for action in actions {
//!         match action {
//!             Action::Drive { speed } => motors.set_duty(speed, speed)?,
//!             Action::StopWheels | Action::GiveUp { .. } => motors.stop()?,
//!             Action::DeployLegs { pose, duration }
//!             | Action::GaitStep { pose, duration }
//!             | Action::RetractLegs { pose, duration } => {
//!                 servos.group_move(&gait.targets(pose, &cfg.servo.limits)?, duration)?
//!             }
//!             Action::ResetDetector => {} // terrain-core: `pipeline.reset_detector()`
//!         }
//!     }
//!     Ok(())
//! };
//!
//! // 10 frames a second, every verdict Stuck (on the rover: `pipeline.process(..)?.verdict`).
//! // Verdicts are ignored for `settle_s` (2 s) after the start; Stuck held for
//! // `confirm_stuck_s` (4 s) stops the wheels, and `stop_settle_s` (2 s) later the legs deploy.
//! act(controller.start(0.0)?)?;
//! for frame in 1..=80 {
//!     let t = f64::from(frame) / 10.0;
//!     act(controller.on_verdict(&Verdict::new(VerdictKind::Stuck, t))?)?;
//!     act(controller.tick(t)?)?;
//! }
//! assert_eq!(controller.mode(), Mode::Deploying);
//! assert_eq!(controller.total_deployments(), 1);
//! assert!(motor_emu.with_model(|m| m.state.is_stopped()));
//! // The SSC-32 acknowledges nothing: a query is answered once the moves before it were read.
//! servos.is_moving()?;
//! let timed_moves = servo_emu.with_model(|m| {
//!     let timed = |c: &&Ssc32Command| matches!(c, Ssc32Command::Move { time_ms: Some(_), .. });
//!     m.history().iter().filter(timed).count()
//! });
//! assert_eq!(timed_moves, 1); // the first deploy pose (after the untimed home pose)
//! # Ok::<(), rover_hal::Error>(())
//! ```
#![deny(missing_docs)]

pub mod config;
pub mod emulator;
pub mod error;
pub mod gait;
pub mod limits;
pub mod motor;
pub mod reconfig;
pub mod servo;
pub mod transport;
pub mod watchdog;

pub use error::{Error, Result};
