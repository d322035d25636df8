//! # rover-sim
//!
//! A digital twin of a wheel-legged rover: it closes the loop of the vision pipeline and the
//! reconfiguration controller without hardware.
//!
//! - [`course`]: terrain courses as data (TOML): tile, solid ground, loose sand, dunes and
//!   obstacles, with rocks placed by seed; the thesis's three test set-ups built in.
//! - [`physics`]: the rover's wheels (from the motor state) and legs (from the servo state)
//!   integrated over a course with a fixed time step, with ground truth per step.
//! - [`legs`]: servo pulses to [`legs::LegState`] (deployed, push progress).
//! - [`render`]: the rover's camera: what it sees from its pose, into a
//!   [`GrayImage`](terrain_core::frame::GrayImage), under the thesis's lighting levels.
//! - [`clock`]: simulated time.
//! - [`sim`]: the twin's step (devices' state in through [`sim::MotorSource`] and
//!   [`sim::ServoSource`]; physics, camera frame and ground truth out).
//! - [`devices`]: rover-hal's RoboClaw and SSC-32 emulators as those sources, on a shared
//!   simulated clock.
//! - [`closed_loop`]: camera, vision, verdict, reconfiguration, the real drivers over
//!   pseudo-terminals, emulators, physics: [`closed_loop::ClosedLoop`] and its
//!   [`timeline::Timeline`] and [`metrics::Metrics`].
//! - [`stream`]: the timeline streamed out as the run goes (JSON Lines), for runs too long to
//!   hold it ([`timeline::Retention`] bounds what is kept).
//! - [`experiment`]: the thesis's Tables 3 and 4 (terrains x lighting x trials x gaits), as
//!   CSV or a markdown table.
//!
//! ```
//! use rover_sim::course::Course;
//! use rover_sim::legs::LegState;
//! use rover_sim::physics::{MotorState, Rover, RoverParams};
//!
//! let course = Course::builtin("solid-then-dune").unwrap();
//! let mut rover = Rover::on_course(RoverParams::default(), &course).unwrap();
//! for _ in 0..100 {
//!     rover.step(&course, &MotorState::duty(0.8), &LegState::default(), 0.01).unwrap();
//! }
//! assert!(rover.state().x > 0.1);
//! ```
#![deny(missing_docs)]

pub mod clock;
pub mod closed_loop;
pub mod course;
pub mod devices;
pub mod error;
pub mod experiment;
mod hash;
pub mod legs;
pub mod metrics;
pub mod physics;
pub mod render;
pub mod sim;
pub mod stream;
pub mod timeline;

pub use error::{Error, Result};
