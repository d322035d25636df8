//! The twin's step: devices' state in, physics, camera frame and ground truth out.
//!
//! The physics reads the actuators only through two small traits, [`MotorSource`] (what the
//! motor controller is putting out, e.g. the RoboClaw emulator's duty or speed per side) and
//! [`ServoSource`] (the servo controller's current pulses, e.g. the SSC-32 emulator's), so that
//! the simulation reads the devices and never takes a shortcut around them. Adapters from
//! rover-hal's emulator handles implement these traits; [`FixedMotors`] and [`FixedServos`]
//! are plain values for tests.
//!
//! Every step: the clock ticks, the servo pulses become a [`LegState`] through the
//! [`LegMap`], the rover moves, and at the camera's rate a frame is rendered from the new pose.
//! The caller (the closed loop) then runs the vision pipeline on [`Twin::frame`], feeds the
//! verdict to the reconfiguration controller and its actions to the drivers, and records a
//! [`FrameRecord`](crate::timeline::FrameRecord): see [`crate::closed_loop`].

use crate::clock::SimClock;
use crate::course::Course;
use crate::error::{Error, Result};
use crate::legs::{LegMap, LegState};
use crate::physics::{GroundTruth, MotorState, Rover, RoverParams};
use crate::render::{Pose, RenderParams, Renderer};
use terrain_core::camera::CameraModel;
use terrain_core::frame::GrayImage;

/// Where the twin reads the motor commands from.
pub trait MotorSource {
    /// The motor controller's current output per side.
    fn motor_state(&mut self) -> Result<MotorState>;
}

/// Where the twin reads the servo pulses from.
pub trait ServoSource {
    /// The pulse (microseconds) the servo controller is putting out on `channel` now, or
    /// `None` if the channel is off.
    fn pulse_us(&mut self, channel: u8) -> Option<u16>;
}

/// A motor source that always reports the same state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FixedMotors(pub MotorState);

impl MotorSource for FixedMotors {
    fn motor_state(&mut self) -> Result<MotorState> {
        Ok(self.0)
    }
}

/// A servo source holding one pulse per channel (0 = off).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct FixedServos(pub [u16; 32]);

impl ServoSource for FixedServos {
    fn pulse_us(&mut self, channel: u8) -> Option<u16> {
        self.0.get(channel as usize).copied().filter(|&p| p != 0)
    }
}

/// What one step of the twin produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Ground truth after the step.
    pub truth: GroundTruth,
    /// The legs as the physics saw them.
    pub legs: LegState,
    /// Whether a new camera frame was rendered in this step (see [`Twin::frame`]).
    pub new_frame: bool,
}

/// The twin: a rover on a course with a camera, on a simulated clock.
#[derive(Debug)]
pub struct Twin {
    course: Course,
    rover: Rover,
    renderer: Renderer,
    legs: LegMap,
    clock: SimClock,
    frame: GrayImage,
    frame_period: f64,
    frames: u64,
}

/// What a twin is built from: [`Twin::from_spec`] builds one, [`Twin::renew`] makes an
/// existing twin the one it would build ([`Twin::new`] takes the same fields one by one).
#[derive(Debug, Clone, PartialEq)]
pub struct TwinSpec {
    /// The course (its rocks placed by its own seed).
    pub course: Course,
    /// The rover's physics.
    pub rover: RoverParams,
    /// The camera.
    pub camera: CameraModel,
    /// The renderer's light, texture and noise.
    pub render: RenderParams,
    /// Which servo pulses mean "legs down" and "pushing".
    pub legs: LegMap,
    /// The physics step, seconds (e.g. 0.01).
    pub dt: f64,
    /// The camera's frame period, seconds (e.g. 0.1 for 10 frames per second); at least `dt`.
    pub frame_period: f64,
}

impl TwinSpec {
    /// The clock and the rover of a twin of this spec, both checked: shared by
    /// [`Twin::from_spec`] and [`Twin::renew`], which must refuse the same specs.
    fn clock_and_rover(&self) -> Result<(SimClock, Rover)> {
        let clock = SimClock::new(self.dt)?;
        if !(self.frame_period.is_finite() && self.frame_period >= clock.dt()) {
            return Err(Error::param(
                "frame_period",
                self.frame_period,
                "must be finite and at least the physics step",
            ));
        }
        Ok((clock, Rover::on_course(self.rover, &self.course)?))
    }
}

impl Twin {
    /// A twin at the course's start. `dt` is the physics step, `frame_period` the camera's
    /// (seconds; e.g. 0.01 and 0.1 for 10 frames per second). The first frame is rendered at
    /// once. Refused if any parameter is out of range. The same as [`Twin::from_spec`] with
    /// these fields.
    pub fn new(
        course: Course,
        rover: RoverParams,
        camera: CameraModel,
        render: RenderParams,
        legs: LegMap,
        dt: f64,
        frame_period: f64,
    ) -> Result<Self> {
        Self::from_spec(TwinSpec {
            course,
            rover,
            camera,
            render,
            legs,
            dt,
            frame_period,
        })
    }

    /// A twin at the course's start, built from `spec`; the first frame is rendered at once.
    /// Refused if any field is out of range.
    ///
    /// ```
    /// use rover_sim::course::Course;
    /// use rover_sim::legs::{LegChannel, LegMap};
    /// use rover_sim::physics::RoverParams;
    /// use rover_sim::render::{RenderParams, twin_camera};
    /// use rover_sim::sim::{Twin, TwinSpec};
    ///
    /// let ch = |channel| LegChannel { channel, from_us: 1000, to_us: 2000 };
    /// let spec = TwinSpec {
    ///     course: Course::builtin("sand")?,
    ///     rover: RoverParams::default(),
    ///     camera: twin_camera(80, 60)?,
    ///     render: RenderParams::default(),
    ///     legs: LegMap::new(vec![ch(0)], vec![ch(1)])?,
    ///     dt: 0.01,
    ///     frame_period: 0.1,
    /// };
    /// let mut twin = Twin::from_spec(spec.clone())?;
    /// assert_eq!(twin.frames_rendered(), 1);
    /// twin.renew(spec)?; // the same twin again, in the buffers it has
    /// assert_eq!(twin.now(), 0.0);
    /// # Ok::<(), rover_sim::Error>(())
    /// ```
    pub fn from_spec(spec: TwinSpec) -> Result<Self> {
        let (clock, rover) = spec.clock_and_rover()?;
        let mut renderer = Renderer::new(spec.camera, &spec.course, spec.render)?;
        let frame = renderer.render_new(&Pose::from(rover.state()), 0)?;
        Ok(Twin {
            course: spec.course,
            rover,
            renderer,
            legs: spec.legs,
            clock,
            frame,
            frame_period: spec.frame_period,
            frames: 1,
        })
    }

    /// Makes this twin the one [`Twin::from_spec`] would build of `spec`, in the buffers it
    /// already has (the renderer's tables, the frame): a restarted run
    /// ([`ClosedLoop::restart`](crate::closed_loop::ClosedLoop::restart)) reallocates none of
    /// them. Refused if any field is out of range (checked before the twin changes).
    pub fn renew(&mut self, spec: TwinSpec) -> Result<()> {
        let (clock, rover) = spec.clock_and_rover()?;
        self.renderer
            .renew(spec.camera, &spec.course, spec.render)?;
        self.renderer
            .render(&Pose::from(rover.state()), 0, &mut self.frame)?;
        self.course = spec.course;
        self.rover = rover;
        self.legs = spec.legs;
        self.clock = clock;
        self.frame_period = spec.frame_period;
        self.frames = 1;
        Ok(())
    }

    /// Advances one physics step reading the devices through `motors` and `servos`.
    pub fn step(
        &mut self,
        motors: &mut dyn MotorSource,
        servos: &mut dyn ServoSource,
    ) -> Result<StepReport> {
        let m = motors.motor_state()?;
        let legs = self.legs.leg_state(|c| servos.pulse_us(c));
        let truth = self.rover.step(&self.course, &m, &legs, self.clock.dt())?;
        self.clock.tick();
        let new_frame = self.clock.every(self.frame_period);
        if new_frame {
            let pose = Pose::from(self.rover.state());
            self.renderer.render(&pose, self.frames, &mut self.frame)?;
            self.frames += 1;
        }
        Ok(StepReport {
            truth,
            legs,
            new_frame,
        })
    }

    /// The latest camera frame.
    pub fn frame(&self) -> &GrayImage {
        &self.frame
    }

    /// Frames rendered so far.
    pub fn frames_rendered(&self) -> u64 {
        self.frames
    }

    /// Simulated time (s): the timestamp every component takes.
    pub fn now(&self) -> f64 {
        self.clock.now()
    }

    /// The clock.
    pub fn clock(&self) -> &SimClock {
        &self.clock
    }

    /// The rover.
    pub fn rover(&self) -> &Rover {
        &self.rover
    }

    /// The course.
    pub fn course(&self) -> &Course {
        &self.course
    }

    /// The renderer (its camera is the one to give the vision pipeline).
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }
}
