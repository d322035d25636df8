//! The closed loop: camera, vision, verdict, reconfiguration, drivers, emulators, physics and
//! back to the camera, on simulated time.
//!
//! [`ClosedLoop::new`] builds everything from a [`SimConfig`]:
//! - a RoboClaw and an SSC-32 emulator ([`crate::devices`]) on pseudo-terminals, both on one
//!   shared [`ManualClock`];
//! - the real rover-hal drivers opened on the emulators' paths exactly as on hardware: a
//!   [`RoboClaw`] (its serial timeout armed) behind a host-side [`Watchdog`], and an [`Ssc32`]
//!   that sends the gait's initial pose after connecting;
//! - the twin ([`Twin`]): the course, the rover's physics reading the emulators, the camera;
//! - the vision [`Pipeline`] and the [`ReconfigController`] playing the gait's leg cycle.
//!
//! Every physics step: the twin steps (reading the emulators' motor speeds and servo pulses),
//! the shared clock is set to the twin's time, the encoders are written back, and the controller
//! is ticked. At the camera's rate the frame goes through [`Pipeline::process`] with the
//! simulated timestamp, its verdict to the controller, and the resulting [`Action`]s to the
//! drivers (duty and stop to the RoboClaw, group moves to the SSC-32, resets to the detector).
//! Each group move is followed by the driver's `Q` query, whose reply proves the board has taken
//! the move before simulated time goes on. The only real time spent is the pseudo-terminal
//! round trips; a run is deterministic given its configuration.
//!
//! What the run records goes to its [`Timeline`] as far as [`SimConfig::retention`] keeps it
//! (everything by default), to a [`TimelineSink`] when one is given
//! ([`ClosedLoop::with_sink`]: every record, streamed), and into the [`Counters`] and the
//! metrics, which see everything in constant memory.
//!
//! ```
//! use rover_sim::closed_loop::{ClosedLoop, SimConfig};
//!
//! let mut config = SimConfig::demo()?; // solid ground, a dune, the four-leg gait
//! config.duration_s = 20.0;
//! let run = ClosedLoop::new(config)?.run()?;
//! assert!(run.metrics.wheels_stopped, "the rover stalled at the dune and saw it");
//! for line in run.timeline.changes() {
//!     println!("{line}");
//! }
//! println!("{}", run.metrics);
//! # Ok::<(), rover_sim::Error>(())
//! ```

use crate::course::Course;
use crate::devices::{EmulatedMotors, EmulatedServos};
use crate::error::{Error, Result, positive};
use crate::legs::{LegChannel, LegMap};
use crate::metrics::{MetricParams, Metrics, MetricsAccumulator};
use crate::physics::{GroundTruth, RoverParams};
use crate::render::{Lighting, RenderParams, twin_camera};
use crate::sim::{Twin, TwinSpec};
use crate::stream::TimelineSink;
use crate::timeline::{
    Counters, DetectionSnapshot, EndReason, Event, EventKind, FrameRecord, Retention,
    StuckInterval, Timeline, change_key,
};
use rover_hal::emulator::{Clock, ManualClock, SharedClock};
use rover_hal::gait::{BuiltinGait, Gait};
use rover_hal::limits::ServoLimits;
use rover_hal::motor::MotorController;
use rover_hal::motor::roboclaw::{RoboClaw, RoboClawConfig};
use rover_hal::reconfig::{
    Action, DEFAULT_CONFIRM_STUCK_S, Mode, ReconfigController, ReconfigParams,
};
use rover_hal::servo::ssc32::{Ssc32, Ssc32Config};
use rover_hal::servo::{ServoController, ServoTarget};
use rover_hal::transport::RequestPolicy;
use rover_hal::watchdog::Watchdog;
use serialport::TTYPort;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};
use terrain_core::frame::GrayImage;
use terrain_core::motion::VerdictKind;
use terrain_core::pipeline::{Pipeline, PipelineParams};

/// Baud rate the drivers open the emulators' ports at (a pseudo-terminal ignores it).
pub const SIM_BAUD: u32 = 38400;

/// Reply deadline of one request to an emulator: 2 s, far longer than a real device needs (the
/// RoboClaw answers within 50 ms; an emulator within a millisecond), because an emulator
/// thread on a busy machine may wait for the CPU (a fresh-clone CI run, with the machine's two
/// cores also building, once saw three 250 ms attempts in a row go unanswered). A late reply
/// costs real time only (simulated time stands still meanwhile), so the deadline changes no
/// result; it only ends a run whose emulator died (after three attempts, 6 s).
pub const SIM_REPLY_DEADLINE: Duration = Duration::from_secs(2);

/// The gait the rover walks with.
#[derive(Debug, Clone, PartialEq)]
pub enum SimGait {
    /// One of rover-hal's built-in gaits.
    Builtin(BuiltinGait),
    /// A gait of your own (e.g. [`Gait::from_toml`]).
    Custom(Gait),
}

impl Default for SimGait {
    /// The four-leg gait (faster than the six-leg one in the thesis's Table 4).
    fn default() -> Self {
        SimGait::Builtin(BuiltinGait::FourLeg)
    }
}

impl SimGait {
    /// The gait itself.
    pub fn load(&self) -> Result<Gait> {
        match self {
            SimGait::Builtin(b) => b.load().map_err(|e| Error::Device(format!("gait: {e}"))),
            SimGait::Custom(g) => Ok(g.clone()),
        }
    }

    /// Its name.
    pub fn name(&self) -> String {
        match self {
            SimGait::Builtin(b) => b.name().to_string(),
            SimGait::Custom(g) => g.name().to_string(),
        }
    }
}

/// Everything a closed-loop run needs. Build one with [`SimConfig::new`] (or
/// [`SimConfig::demo`]) and change the fields you care about.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// The terrain course.
    pub course: Course,
    /// The gait (default: four-leg).
    pub gait: SimGait,
    /// Servo limits the driver enforces and Qwerk gaits are mapped onto (default: the thesis's
    /// robot, channels 0-15 at 1100-1900 us).
    pub servo_limits: ServoLimits,
    /// The light (default: the thesis's 100%, fluorescent).
    pub lighting: Lighting,
    /// Featureless terrain (the thesis's Antarctica case; default `false`).
    pub featureless: bool,
    /// Seed of the rocks' placement and the sensor noise (default 1).
    pub seed: u64,
    /// Camera frame width, pixels (default 200).
    pub width: usize,
    /// Camera frame height, pixels (default 150).
    pub height: usize,
    /// Camera frames per second (default 10).
    pub fps: f64,
    /// Physics step, seconds (default 0.01).
    pub physics_dt: f64,
    /// Longest run, simulated seconds (default 120).
    pub duration_s: f64,
    /// End the run once the rover is this far (m) past the course's last dune or obstacle and
    /// back on its wheels; `None` runs to the time limit (default `Some(0.3)`). Ignored on a
    /// course without barriers.
    pub stop_past_barriers_m: Option<f64>,
    /// The rover's physics.
    pub rover: RoverParams,
    /// The reconfiguration controller (default: [`ReconfigParams::default`]).
    pub controller: ReconfigParams,
    /// Seconds Stuck verdicts must hold before the legs deploy
    /// ([`ReconfigController::set_confirm_stuck_s`]; default
    /// [`DEFAULT_CONFIRM_STUCK_S`]; 0 is the thesis).
    pub confirm_stuck_s: f64,
    /// The vision pipeline, detector included (default: the thesis's values). Its `camera` is
    /// replaced by the twin's camera when `None`.
    pub vision: PipelineParams,
    /// The host-side motor watchdog's timeout (default 1 s: twice the controller's drive
    /// refresh).
    pub watchdog_timeout: Duration,
    /// Thresholds of the metrics.
    pub metrics: MetricParams,
    /// How much of the timeline is kept in memory (default [`Retention::All`]).
    pub retention: Retention,
    /// Reply deadline of each request to an emulator (default [`SIM_REPLY_DEADLINE`]). A late
    /// reply costs real time only (simulated time waits for it).
    pub reply_deadline: Duration,
    /// Fraction of camera frames the camera loses, in `[0, 1)` (default 0): a lost frame is
    /// not judged and is counted as dropped ([`Counters::frames_dropped`]). Which frames are
    /// lost follows from the seed; the first frame never is.
    pub frame_loss: f64,
}

impl SimConfig {
    /// The defaults (see each field) on `course`.
    pub fn new(course: Course) -> Self {
        SimConfig {
            course,
            gait: SimGait::default(),
            servo_limits: ServoLimits::thesis(),
            lighting: Lighting::fluorescent(),
            featureless: false,
            seed: 1,
            width: 200,
            height: 150,
            fps: 10.0,
            physics_dt: 0.01,
            duration_s: 120.0,
            stop_past_barriers_m: Some(0.3),
            rover: RoverParams::default(),
            controller: ReconfigParams::default(),
            confirm_stuck_s: DEFAULT_CONFIRM_STUCK_S,
            vision: PipelineParams::default(),
            watchdog_timeout: Duration::from_secs(1),
            metrics: MetricParams::default(),
            retention: Retention::All,
            reply_deadline: SIM_REPLY_DEADLINE,
            frame_loss: 0.0,
        }
    }

    /// The defaults on the built-in course `name` (`tile-obstacle`, `sand`, `solid-then-dune`).
    pub fn builtin(name: &str) -> Result<Self> {
        Ok(SimConfig::new(Course::builtin(name)?))
    }

    /// The demo: solid ground then a dune, the four-leg gait, 200x150 at 10 fps, up to 240 s
    /// (the rover gets over the dune and drives on).
    pub fn demo() -> Result<Self> {
        let mut c = SimConfig::builtin("solid-then-dune")?;
        c.duration_s = 240.0;
        Ok(c)
    }

    /// Checks the fields that the components do not check themselves.
    pub fn validate(&self) -> Result<()> {
        positive("fps", self.fps)?;
        positive("physics_dt", self.physics_dt)?;
        if 1.0 / self.fps < self.physics_dt {
            return Err(Error::param(
                "fps",
                self.fps,
                "the frame period must be at least the physics step",
            ));
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 86_400.0) {
            return Err(Error::param(
                "duration_s",
                self.duration_s,
                "must be finite and in (0, 86400] s",
            ));
        }
        if let Some(m) = self.stop_past_barriers_m {
            crate::error::non_negative("stop_past_barriers_m", m)?;
        }
        if self.reply_deadline.is_zero() || self.reply_deadline > Duration::from_secs(60) {
            return Err(Error::param(
                "reply_deadline",
                format!("{:?}", self.reply_deadline),
                "must be in (0, 60] s",
            ));
        }
        if self.watchdog_timeout.is_zero() {
            return Err(Error::param(
                "watchdog_timeout",
                "0 s",
                "must be longer than zero",
            ));
        }
        self.lighting.validate()?;
        self.rover.validate()?;
        self.metrics.validate()?;
        self.controller
            .validate()
            .map_err(|e| Error::Device(format!("controller: {e}")))?;
        crate::error::non_negative("confirm_stuck_s", self.confirm_stuck_s)?;
        self.retention.validate()?;
        if !(self.frame_loss.is_finite() && (0.0..1.0).contains(&self.frame_loss)) {
            return Err(Error::param(
                "frame_loss",
                self.frame_loss,
                "must be finite and in [0, 1)",
            ));
        }
        Ok(())
    }
}

/// The leg map of `gait` on a rover with `limits`: which servo pulses mean "legs down" and
/// "pushing". The retracted pose is the gait's initial pose; the push is its last step pose,
/// started from the pose before it. When the gait names its joints, the lift channels deploy
/// and the swing channels push (so that a leg swinging forward in the air moves nothing);
/// otherwise every channel that changes between those poses counts.
pub fn leg_map_for(gait: &Gait, limits: &ServoLimits) -> Result<LegMap> {
    let device = |e: rover_hal::Error| Error::Device(format!("gait `{}`: {e}", gait.name()));
    let pairs = |t: Vec<ServoTarget>| -> Vec<(u8, u16)> {
        t.into_iter().map(|t| (t.channel, t.pulse_us)).collect()
    };
    let steps = gait.step_range();
    let push = steps
        .end
        .checked_sub(1)
        .ok_or_else(|| Error::Device(format!("gait `{}` has no step pose", gait.name())))?;
    let retracted = pairs(gait.initial_targets(limits).map_err(device)?);
    let before = match push.checked_sub(1) {
        Some(p) => pairs(gait.targets(p, limits).map_err(device)?),
        None => retracted.clone(),
    };
    let after = pairs(gait.targets(push, limits).map_err(device)?);
    if !gait.joints().is_empty() {
        let travel = |channels: &mut dyn Iterator<Item = u8>,
                      a: &[(u8, u16)],
                      b: &[(u8, u16)]|
         -> Vec<LegChannel> {
            channels
                .filter_map(|ch| {
                    let from = a.iter().find(|(c, _)| *c == ch)?.1;
                    let to = b.iter().find(|(c, _)| *c == ch)?.1;
                    (from != to).then_some(LegChannel {
                        channel: ch,
                        from_us: from,
                        to_us: to,
                    })
                })
                .collect()
        };
        let deploy = travel(
            &mut gait.joints().iter().map(|j| j.lift),
            &retracted,
            &before,
        );
        let push = travel(&mut gait.joints().iter().map(|j| j.swing), &before, &after);
        if let Ok(map) = LegMap::new(deploy, push) {
            return Ok(map);
        }
    }
    LegMap::from_poses(&retracted, &before, &after)
}

/// What a finished run gives back.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRun {
    /// The course's name.
    pub course: String,
    /// The gait's name.
    pub gait: String,
    /// The seed.
    pub seed: u64,
    /// Everything recorded (as far as [`SimConfig::retention`] keeps it).
    pub timeline: Timeline,
    /// The results.
    pub metrics: Metrics,
    /// What was counted (everything, whatever was kept).
    pub counters: Counters,
    /// Why the run ended.
    pub end: EndReason,
}

/// The closed loop over the emulated devices. See the [module docs](self).
pub struct ClosedLoop {
    // The drivers come first so that they are dropped (and stop the motors) before the
    // emulators they talk to.
    motor_driver: Watchdog<RoboClaw<TTYPort>>,
    servo_driver: Ssc32<TTYPort>,
    motors: EmulatedMotors,
    servos: EmulatedServos,
    clock: Arc<ManualClock>,
    /// The shared clock's time when this run started: it is set to this plus the twin's time
    /// (after [`ClosedLoop::restart`], device time goes on from the previous run's end).
    clock_base: Duration,
    twin: Twin,
    pipeline: Pipeline,
    controller: ReconfigController,
    gait: Gait,
    limits: ServoLimits,
    config: SimConfig,
    timeline: Timeline,
    // In a mutex only so that the loop stays `Sync` with a sink that is only `Send`; it is
    // reached through `&mut self` (`Mutex::get_mut`), never locked.
    sink: Option<Mutex<Box<dyn TimelineSink>>>,
    counters: Counters,
    acc: MetricsAccumulator,
    /// The latest record, when the retention keeps no frame.
    latest: Option<FrameRecord>,
    /// A recycled timeline's detection snapshot, its buffers refilled for this run's first
    /// Stuck verdict ([`ClosedLoop::recycle`]); never read as it is.
    spare_detection: Option<DetectionSnapshot>,
    prev_key: Option<(Mode, VerdictKind, u32)>,
    pending: Vec<(f64, Action)>,
    targets: Vec<ServoTarget>,
    /// The truly stuck interval in progress, and whether it is the timeline's last.
    open_interval: Option<(StuckInterval, bool)>,
    last_barrier_end: Option<f64>,
    truth: GroundTruth,
    end: Option<EndReason>,
    wall: Duration,
    frame_period: Duration,
}

/// What a restart renews in place instead of building again.
struct Reuse {
    twin: Twin,
    pipeline: Pipeline,
    /// The previous run's gait, loaded from this (kept when the next run's gait is the same).
    gait: (SimGait, Gait),
}

impl std::fmt::Debug for ClosedLoop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClosedLoop")
            .field("course", &self.config.course.name)
            .field("gait", &self.gait.name())
            .field("time", &self.twin.now())
            .field("mode", &self.controller.mode())
            .field("end", &self.end)
            .finish_non_exhaustive()
    }
}

impl ClosedLoop {
    /// Builds and starts the loop: emulators, drivers (the RoboClaw's serial timeout armed, the
    /// SSC-32's initial pose sent), twin, pipeline and controller; the controller starts
    /// driving at time 0 and the first frame is judged. Refused with the reason if the
    /// configuration is invalid or a device cannot be opened.
    pub fn new(config: SimConfig) -> Result<Self> {
        Self::build(config, None, None, None)
    }

    /// As [`ClosedLoop::new`], streaming every record to `sink` from the first frame on (see
    /// [`crate::stream`]).
    pub fn with_sink(config: SimConfig, sink: impl TimelineSink + 'static) -> Result<Self> {
        Self::build(config, Some(Box::new(sink)), None, None)
    }

    /// Ends this run as [`ClosedLoop::finish`] does and starts `config` on the same emulated
    /// devices, as a rover stack restarts its drivers: the drivers are closed (the RoboClaw's
    /// stops the motors), the emulators powered up again on their own threads and
    /// pseudo-terminals ([`EmulatedMotors::power_cycle`], [`EmulatedServos::power_cycle`]: no
    /// thread or terminal is made unless one was disconnected), the drivers opened again, and
    /// the twin, pipeline and controller built for `config`; the records go on to the same
    /// sink. The next run is the one [`ClosedLoop::new`] makes of `config`, its device time
    /// going on from this run's end. Refused before this run ends if `config` is invalid.
    /// Hand the returned run's timeline back with [`ClosedLoop::recycle`] once it is read, so
    /// that the next run records into its buffers.
    pub fn restart(mut self, config: SimConfig) -> Result<(SimRun, ClosedLoop)> {
        config.validate()?;
        let run = self.end_run()?;
        let (devices, sink, reuse) = {
            let this = self;
            let ClosedLoop {
                motor_driver,
                servo_driver,
                motors,
                servos,
                clock,
                sink,
                twin,
                pipeline,
                gait,
                config: old_config,
                ..
            } = this;
            // The drivers go first, while the emulators answer (the RoboClaw's stop on drop).
            drop(motor_driver);
            drop(servo_driver);
            let reuse = Reuse {
                twin,
                pipeline,
                gait: (old_config.gait, gait),
            };
            ((motors, servos, clock), sink, reuse)
            // The rest of this run (buffers, records) is freed here, before the next run
            // allocates its own: built beside it, the next run's buffers would land beside the
            // old ones and each restart would leave the allocator's heap larger. The twin and
            // the pipeline (the big buffers: the noise table, the frame, the pipeline's
            // scratch) are renewed in place for the same reason.
        };
        let sink = sink.map(|s| s.into_inner().unwrap_or_else(PoisonError::into_inner));
        let next = Self::build(config, sink, Some(devices), Some(reuse))?;
        Ok((run, next))
    }

    /// Hands this loop the timeline of a run that is done with (typically the [`SimRun`] that
    /// [`ClosedLoop::restart`] returned, once read). Its records are cleared; its buffers (the
    /// frame ring, the changes, events and stuck intervals) hold this run's records from now
    /// on, those recorded so far moved into them, and its detection snapshot's buffers take
    /// this run's first Stuck frame. A restarted run then grows no ring of its own, and the
    /// memory of a loop restarted again and again stays that of its first lap
    /// (docs/reliability.md, "Restarts"). Nothing of the old contents is kept: the run records
    /// what it would have recorded without it. A buffer smaller than this loop's own is
    /// dropped, and one with room for more than twice what [`SimConfig::retention`] keeps is
    /// shrunk.
    ///
    /// ```
    /// use rover_sim::closed_loop::{ClosedLoop, SimConfig};
    /// use rover_sim::timeline::Retention;
    ///
    /// let mut config = SimConfig::builtin("sand")?;
    /// config.duration_s = 2.0;
    /// config.retention = Retention::Recent { frames: 8, changes: 4 };
    /// let mut cl = ClosedLoop::new(config.clone())?;
    /// while cl.step_frame()?.is_some() {}
    /// let (first, mut next) = cl.restart(config)?;
    /// assert_eq!(first.timeline.frames.len(), 8);
    /// let room = first.timeline.frames.capacity();
    /// next.recycle(first.timeline);
    /// assert_eq!(next.timeline().frames.len(), 1, "only the new run's first frame");
    /// assert_eq!(next.timeline().frames.capacity(), room);
    /// # Ok::<(), rover_sim::Error>(())
    /// ```
    pub fn recycle(&mut self, old: Timeline) {
        let retention = self.config.retention;
        let detection =
            self.timeline
                .adopt_buffers(old, retention.frame_bound(), retention.change_bound());
        // Kept only while this run has no snapshot of its own (it takes one at most).
        if self.spare_detection.is_none() && self.timeline.detection.is_none() {
            self.spare_detection = detection;
        }
    }

    fn build(
        config: SimConfig,
        sink: Option<Box<dyn TimelineSink>>,
        devices: Option<(EmulatedMotors, EmulatedServos, Arc<ManualClock>)>,
        reuse: Option<Reuse>,
    ) -> Result<Self> {
        let wall_start = Instant::now();
        config.validate()?;
        // The previous run's gait when it is the same (a gait's TOML is parsed once, not at
        // every restart).
        let (reuse, old_gait) = match reuse {
            Some(Reuse {
                twin,
                pipeline,
                gait,
            }) => (Some((twin, pipeline)), Some(gait)),
            None => (None, None),
        };
        let gait = match old_gait {
            Some((from, gait)) if from == config.gait => gait,
            _ => config.gait.load()?,
        };
        let limits = config.servo_limits.clone();
        gait.validate(&limits)
            .map_err(|e| Error::Device(format!("gait `{}`: {e}", gait.name())))?;
        let legs = leg_map_for(&gait, &limits)?;
        let camera = twin_camera(config.width, config.height)?;
        let render = RenderParams {
            lighting: config.lighting,
            featureless: config.featureless,
            seed: config.seed,
            ..RenderParams::default()
        };
        let course = config.course.clone();
        let rock_seed = crate::hash::mix64(course.rocks.seed ^ config.seed.rotate_left(29));
        let course = course.with_seed(rock_seed);
        let last_barrier_end = course
            .zones()
            .iter()
            .filter(|z| z.kind.stalls_wheels())
            .map(|z| z.end)
            .reduce(f64::max);
        let spec = TwinSpec {
            course,
            rover: config.rover,
            camera,
            render,
            legs,
            dt: config.physics_dt,
            frame_period: 1.0 / config.fps,
        };
        let (twin, old_pipeline) = match reuse {
            Some((mut twin, pipeline)) => {
                twin.renew(spec)?;
                (twin, Some(pipeline))
            }
            None => (Twin::from_spec(spec)?, None),
        };

        let (motors, servos, clock) = match devices {
            Some((mut motors, mut servos, clock)) => {
                motors.power_cycle(&config.rover)?;
                servos.power_cycle()?;
                (motors, servos, clock)
            }
            None => {
                let clock = Arc::new(ManualClock::new());
                let shared: SharedClock = clock.clone();
                let motors = EmulatedMotors::spawn(shared.clone(), &config.rover)?;
                (motors, EmulatedServos::spawn(shared)?, clock)
            }
        };
        let clock_base = clock.now();
        let shared: SharedClock = clock.clone();
        let roboclaw_config = RoboClawConfig {
            policy: RequestPolicy {
                deadline: config.reply_deadline,
                ..RequestPolicy::ROBOCLAW
            },
            ..RoboClawConfig::default()
        };
        let roboclaw =
            RoboClaw::open(motors.port_name(), SIM_BAUD, roboclaw_config).map_err(Error::device)?;
        let motor_driver = Watchdog::new(roboclaw, config.watchdog_timeout, shared);
        let home = gait.initial_targets(&limits).map_err(Error::device)?;
        let servo_config = Ssc32Config {
            policy: RequestPolicy {
                deadline: config.reply_deadline,
                ..RequestPolicy::SSC32
            },
            ..Ssc32Config::new(limits.clone(), home)
        };
        let mut servo_driver =
            Ssc32::open(servos.port_name(), SIM_BAUD, servo_config).map_err(Error::device)?;
        servo_driver.send_home_pose().map_err(Error::device)?;
        servo_driver.is_moving().map_err(Error::device)?;

        let vision = PipelineParams {
            camera: config.vision.camera.or(Some(camera)),
            ..config.vision
        };
        // The previous run's pipeline with the same parameters, its detector's history
        // forgotten, is the pipeline a fresh one is (its buffers only hold the last frame's
        // results); with other parameters, a new one.
        let pipeline = match old_pipeline {
            Some(mut p) if *p.params() == vision => {
                p.reset_detector();
                p
            }
            _ => Pipeline::new(vision).map_err(Error::vision)?,
        };
        let controller = ReconfigController::new(config.controller, gait.leg_cycle())
            .and_then(|c| c.with_confirm_stuck_s(config.confirm_stuck_s))
            .map_err(|e| Error::Device(format!("controller: {e}")))?;
        let truth = GroundTruth {
            time: 0.0,
            x: twin.rover().state().x,
            y: 0.0,
            heading: 0.0,
            speed: 0.0,
            commanded_speed: 0.0,
            wheel_speed: [0.0; 2],
            sinkage: 0.0,
            zone: twin.course().zone_index(twin.rover().state().x),
            legs_deployed: false,
            stuck: false,
        };
        let acc = MetricsAccumulator::new(
            pipeline.params().detector.tau,
            config.metrics,
            config.course.start_x,
        );
        let frame_period = Duration::from_secs_f64(1.0 / config.fps);
        let mut cl = ClosedLoop {
            motor_driver,
            servo_driver,
            motors,
            servos,
            clock,
            clock_base,
            twin,
            pipeline,
            controller,
            gait,
            limits,
            config,
            timeline: Timeline::default(),
            sink: sink.map(Mutex::new),
            counters: Counters::default(),
            acc,
            latest: None,
            spare_detection: None,
            prev_key: None,
            pending: Vec::new(),
            targets: Vec::new(),
            open_interval: None,
            last_barrier_end,
            truth,
            end: None,
            wall: Duration::ZERO,
            frame_period,
        };
        let actions = cl.controller.start(0.0).map_err(Error::device)?;
        cl.carry_out(&actions, 0.0)?;
        cl.judge_frame(0.0)?;
        cl.wall += wall_start.elapsed();
        Ok(cl)
    }

    /// Advances the simulation to the next camera frame and judges it; returns its record, or
    /// `None` once the run has ended (see [`ClosedLoop::end_reason`]). Frames the camera
    /// loses ([`SimConfig::frame_loss`]) are counted and stepped over; a run that ends on one
    /// returns `None`.
    pub fn step_frame(&mut self) -> Result<Option<&FrameRecord>> {
        if self.end.is_some() {
            return Ok(None);
        }
        let wall_start = Instant::now();
        loop {
            let report = self.twin.step(&mut self.motors, &mut self.servos)?;
            let now = self.twin.now();
            self.clock
                .set(self.clock_base + self.twin.clock().elapsed());
            self.motors
                .write_encoders(&report.truth, self.twin.clock().dt())?;
            self.truth = report.truth;
            self.track_truth()?;
            if report.new_frame {
                let index = self.twin.frames_rendered().saturating_sub(1);
                if !self.camera_loses(index) {
                    self.judge_frame(now)?;
                    break;
                }
                self.counters.frames += 1;
                self.counters.frames_dropped += 1;
                if let Some(sink) = sink_of(&mut self.sink) {
                    sink.dropped(index, now).map_err(sink_err)?;
                }
                if self.check_end()? {
                    self.wall += wall_start.elapsed();
                    return Ok(None);
                }
            }
            let actions = self.controller.tick(now).map_err(Error::device)?;
            self.carry_out(&actions, now)?;
        }
        self.check_end()?;
        let spent = wall_start.elapsed();
        if spent > self.frame_period {
            self.counters.frames_overrun += 1;
        }
        self.wall += spent;
        Ok(self.latest())
    }

    /// Whether the camera loses frame `index` (never the first).
    fn camera_loses(&self, index: u64) -> bool {
        if self.config.frame_loss <= 0.0 || index == 0 {
            return false;
        }
        let h = crate::hash::mix64(
            self.config.seed.rotate_left(17) ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        ((h >> 11) as f64 / (1u64 << 53) as f64) < self.config.frame_loss
    }

    /// The latest judged frame's record (whatever the retention keeps).
    pub fn latest(&self) -> Option<&FrameRecord> {
        self.timeline.frames.back().or(self.latest.as_ref())
    }

    /// What has been counted so far.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Runs to the end and returns the results.
    pub fn run(mut self) -> Result<SimRun> {
        while self.step_frame()?.is_some() {}
        self.finish()
    }

    /// Ends the run now (if it has not ended) and returns the results; the wheel odometry is
    /// read from the encoders through the driver.
    pub fn finish(mut self) -> Result<SimRun> {
        self.end_run()
    }

    fn end_run(&mut self) -> Result<SimRun> {
        if self.end.is_none() {
            self.end = Some(EndReason::TimeLimit);
            self.push_event(self.twin.now(), EventKind::Ended(EndReason::TimeLimit))?;
        }
        let enc = self
            .motor_driver
            .inner_mut()
            .encoders()
            .map_err(Error::device)?;
        let odometry = (enc.left + enc.right) as f64 / 2.0 / self.config.rover.counts_per_metre;
        let open = self.open_interval.map(|(iv, _)| iv);
        let metrics = self.acc.clone().finish(open.as_ref(), odometry);
        let end = self.end.unwrap_or(EndReason::TimeLimit);
        if let Some(sink) = sink_of(&mut self.sink) {
            if let Some(iv) = &open {
                sink.stuck_interval(iv).map_err(sink_err)?;
            }
            sink.end(end, &self.counters, &metrics).map_err(sink_err)?;
        }
        Ok(SimRun {
            course: self.config.course.name.clone(),
            gait: self.gait.name().to_string(),
            seed: self.config.seed,
            timeline: std::mem::take(&mut self.timeline),
            metrics,
            counters: self.counters,
            end,
        })
    }

    /// Why the run ended, once it has.
    pub fn end_reason(&self) -> Option<EndReason> {
        self.end
    }

    /// Simulated time (s).
    pub fn now(&self) -> f64 {
        self.twin.now()
    }

    /// Real time spent so far (pseudo-terminal round trips, rendering, vision).
    pub fn wall_time(&self) -> Duration {
        self.wall
    }

    /// The twin (course, rover, camera, the latest frame).
    pub fn twin(&self) -> &Twin {
        &self.twin
    }

    /// The vision pipeline (the latest frame's report, landmark mask).
    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }

    /// The reconfiguration controller.
    pub fn controller(&self) -> &ReconfigController {
        &self.controller
    }

    /// The timeline so far (as far as [`SimConfig::retention`] keeps it).
    pub fn timeline(&self) -> &Timeline {
        &self.timeline
    }

    /// The gait.
    pub fn gait(&self) -> &Gait {
        &self.gait
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The RoboClaw emulator and its adapter.
    pub fn motors(&self) -> &EmulatedMotors {
        &self.motors
    }

    /// The SSC-32 emulator and its adapter.
    pub fn servos(&self) -> &EmulatedServos {
        &self.servos
    }

    /// Ground truth after the latest physics step.
    pub fn truth(&self) -> &GroundTruth {
        &self.truth
    }

    fn push_event(&mut self, time: f64, kind: EventKind) -> Result<()> {
        let event = Event { time, kind };
        self.counters.events += 1;
        match kind {
            EventKind::Transition(t) => {
                self.counters.transitions += 1;
                self.acc.on_transition(&t);
            }
            EventKind::GaveUp { .. } => self.acc.on_gave_up(),
            _ => {}
        }
        if let Some(sink) = sink_of(&mut self.sink) {
            sink.event(&event).map_err(sink_err)?;
        }
        let events = &mut self.timeline.events;
        match self.config.retention.change_bound() {
            None => events.push(event),
            Some(0) => {}
            Some(bound) => {
                if events.len() >= bound {
                    events.remove(0);
                }
                events.push(event);
            }
        }
        Ok(())
    }

    /// Opens and closes the truly stuck intervals from the latest step's truth.
    fn track_truth(&mut self) -> Result<()> {
        let t = self.truth.time;
        match (self.truth.stuck, self.open_interval) {
            (true, None) => {
                if self.counters.stuck_intervals == 0 {
                    let x = self.truth.x;
                    self.push_event(t, EventKind::FirstTrulyStuck { x })?;
                }
                self.counters.stuck_intervals += 1;
                let iv = StuckInterval {
                    start: t,
                    end: None,
                    detected_at: None,
                };
                let intervals = &mut self.timeline.stuck_intervals;
                let kept = match self.config.retention.change_bound() {
                    None => true,
                    Some(0) => false,
                    Some(bound) => {
                        if intervals.len() >= bound {
                            intervals.remove(0);
                        }
                        true
                    }
                };
                if kept {
                    intervals.push(iv);
                }
                self.open_interval = Some((iv, kept));
            }
            (false, Some((mut iv, kept))) => {
                iv.end = Some(t);
                if kept && let Some(last) = self.timeline.stuck_intervals.last_mut() {
                    *last = iv;
                }
                self.acc.on_interval_closed(&iv);
                if let Some(sink) = sink_of(&mut self.sink) {
                    sink.stuck_interval(&iv).map_err(sink_err)?;
                }
                self.open_interval = None;
            }
            _ => {}
        }
        Ok(())
    }

    /// Records a judged frame: counters, metrics, sink, and the timeline as far as kept.
    fn record(&mut self, record: FrameRecord) -> Result<()> {
        self.counters.frames += 1;
        self.counters.frames_judged += 1;
        self.counters.verdicts.add(record.verdict.kind);
        self.counters.deployments = u64::from(record.deployments);
        self.acc.on_frame(&record);
        if let Some(sink) = sink_of(&mut self.sink) {
            sink.frame(&record).map_err(sink_err)?;
        }
        let key = change_key(&record);
        let changed = self.prev_key != Some(key);
        self.prev_key = Some(key);
        let retention = self.config.retention;
        if retention != Retention::All
            && changed
            && let Some(bound) = retention.change_bound().filter(|&b| b > 0)
        {
            let kept = &mut self.timeline.recent_changes;
            if kept.len() >= bound {
                kept.pop_front();
            }
            kept.push_back(record.clone());
        }
        match retention.frame_bound() {
            None => self.timeline.frames.push_back(record),
            Some(0) => self.latest = Some(record),
            Some(bound) => {
                let frames = &mut self.timeline.frames;
                if frames.len() >= bound {
                    frames.pop_front();
                }
                frames.push_back(record);
            }
        }
        Ok(())
    }

    /// Judges the twin's current frame at `now`, acts on the verdict and records the frame.
    fn judge_frame(&mut self, now: f64) -> Result<()> {
        let verdict = self
            .pipeline
            .process(self.twin.frame().view(), now)
            .map_err(Error::vision)?
            .verdict;
        if verdict.kind == VerdictKind::Stuck {
            if let Some((iv, kept)) = &mut self.open_interval
                && iv.detected_at.is_none()
            {
                iv.detected_at = Some(now);
                if *kept && let Some(last) = self.timeline.stuck_intervals.last_mut() {
                    *last = *iv;
                }
            }
            if self.timeline.detection.is_none()
                && let (Some(report), Some(mask)) =
                    (self.pipeline.report(), self.pipeline.landmark_mask())
            {
                let snapshot = match self.spare_detection.take() {
                    // A recycled snapshot's buffers, every field overwritten.
                    Some(mut s) => {
                        s.time = now;
                        copy_image(&mut s.frame, self.twin.frame());
                        copy_image(&mut s.landmark_mask, mask);
                        s.signature = report.signature;
                        s.horizon = report.horizon;
                        s.regions.clear();
                        s.regions.extend_from_slice(&report.regions);
                        s.verdict = verdict;
                        s.truth = self.truth;
                        s
                    }
                    None => DetectionSnapshot {
                        time: now,
                        frame: self.twin.frame().clone(),
                        landmark_mask: mask.clone(),
                        signature: report.signature,
                        horizon: report.horizon,
                        regions: report.regions.clone(),
                        verdict,
                        truth: self.truth,
                    },
                };
                self.timeline.detection = Some(snapshot);
                let x = self.truth.x;
                self.push_event(now, EventKind::FirstStuckVerdict { x })?;
            }
        }
        let actions = self
            .controller
            .on_verdict(&verdict)
            .map_err(Error::device)?;
        self.carry_out(&actions, now)?;
        // The host-side watchdog, on the simulated clock: a stop if motion commands stopped
        // coming while the wheels run.
        let _ = self.motor_driver.poll_at(self.clock.now());
        let record = FrameRecord {
            index: self.twin.frames_rendered().saturating_sub(1),
            time: now,
            mode: self.controller.mode(),
            verdict,
            truth: self.truth,
            deployments: self.controller.total_deployments(),
            actions: std::mem::take(&mut self.pending),
        };
        self.record(record)
    }

    /// Carries out the controller's actions on the drivers at `now`.
    fn carry_out(&mut self, actions: &[Action], now: f64) -> Result<()> {
        for &action in actions {
            match action {
                Action::Drive { speed } => self
                    .motor_driver
                    .set_duty(speed, speed)
                    .map_err(Error::device)?,
                Action::StopWheels => self.motor_driver.stop().map_err(Error::device)?,
                Action::DeployLegs { pose, duration }
                | Action::GaitStep { pose, duration }
                | Action::RetractLegs { pose, duration } => {
                    self.gait
                        .targets_into(pose, &self.limits, &mut self.targets)
                        .map_err(Error::device)?;
                    self.servo_driver
                        .group_move(&self.targets, duration)
                        .map_err(Error::device)?;
                    // The board sends no acknowledgement: its reply to `Q` proves it has taken
                    // the move at this simulated time.
                    self.servo_driver.is_moving().map_err(Error::device)?;
                }
                Action::ResetDetector => {
                    self.pipeline.reset_detector();
                    self.push_event(now, EventKind::DetectorReset)?;
                }
                Action::GiveUp { deployments } => {
                    self.push_event(now, EventKind::GaveUp { deployments })?;
                    self.end = Some(EndReason::GaveUp);
                }
            }
            self.counters.actions.add(&action);
            self.pending.push((now, action));
        }
        for t in self.controller.take_transitions() {
            self.push_event(t.time, EventKind::Transition(t))?;
        }
        Ok(())
    }

    /// Ends the run when a stop condition holds; whether it has ended.
    fn check_end(&mut self) -> Result<bool> {
        let now = self.twin.now();
        let x = self.truth.x;
        let driving = self.controller.mode() == Mode::Driving;
        let reason = if let Some(r) = self.end {
            Some(r)
        } else if x >= self.twin.course().end_x() {
            Some(EndReason::CourseEnd)
        } else if let (Some(m), Some(b)) = (self.config.stop_past_barriers_m, self.last_barrier_end)
            && driving
            && x >= b + m
        {
            Some(EndReason::PastBarriers)
        } else if now >= self.config.duration_s - 1e-9 {
            Some(EndReason::TimeLimit)
        } else {
            None
        };
        if let Some(r) = reason {
            self.end = Some(r);
            self.push_event(now, EventKind::Ended(r))?;
        }
        Ok(reason.is_some())
    }
}

/// `src` copied into `dst`, in `dst`'s buffer when the sizes are equal.
fn copy_image(dst: &mut GrayImage, src: &GrayImage) {
    if dst.dimensions() == src.dimensions() {
        dst.as_raw_mut().copy_from_slice(src.as_raw());
    } else {
        *dst = src.clone();
    }
}

/// The loop's sink, if it has one (see [`ClosedLoop`]'s field).
fn sink_of(sink: &mut Option<Mutex<Box<dyn TimelineSink>>>) -> Option<&mut Box<dyn TimelineSink>> {
    sink.as_mut()
        .map(|m| m.get_mut().unwrap_or_else(|p| p.into_inner()))
}

/// A sink's I/O error as [`Error::Sink`].
fn sink_err(e: std::io::Error) -> Error {
    Error::Sink(e.to_string())
}
