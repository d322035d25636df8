//! The reconfiguration controller (thesis Figure 6, Section 3.1.4.4): the detector's verdicts and
//! the time in, wheel and leg actions out.
//!
//! [`ReconfigController`] is a sans-io state machine: it reads no clock and touches no device.
//! The caller feeds it timestamped [`Verdict`]s ([`ReconfigController::on_verdict`]), the time
//! ([`ReconfigController::tick`]) and, optionally, the news that a pose has finished
//! ([`ReconfigController::on_gait_progress`]); every call returns the [`Action`]s to carry out,
//! in order. Replaying the same calls gives the same actions, at any speed.
//!
//! # Modes
//! ```text
//!  Idle --start--> Driving --Stuck--> StoppingWheels --settle--> Deploying --> Stepping --> Retracting
//!                    ^  |                   ^                                                   |
//!                    |  +--N failures--> GaveUp             (next leg cycle of this deployment) |
//!                    |                      +-------------------------------------------------+
//!                    +------------------- ResetDetector + Drive -------------------------------+
//! ```
//! - The wheels are used whenever they work: only [`VerdictKind::Stuck`] verdicts, judged while
//!   driving and held for the confirmation time (below), start a deployment.
//!   [`VerdictKind::Unknown`] never does.
//! - **Confirmation** (not in the thesis): a deployment starts only once Stuck verdicts have
//!   held without a break for [`ReconfigController::confirm_stuck_s`] seconds (from the first
//!   Stuck verdict's frame to the current one; default [`DEFAULT_CONFIRM_STUCK_S`]). Moving or
//!   Unknown verdicts more than [`STUCK_GAP_FRACTION`] of the confirmation time after the last
//!   Stuck one break the run and the count starts again; shorter flickers are ridden out. `0`
//!   reproduces the thesis: the first Stuck verdict deploys. See [`DEFAULT_CONFIRM_STUCK_S`] for
//!   how the default was chosen. The thesis's controller is [`ReconfigParams::thesis`].
//! - A deployment stops the wheels, waits [`ReconfigParams::stop_settle_s`], then plays the
//!   gait's leg cycle pose by pose (deploy, steps, retract: one pose action per call, each held for
//!   its duration), [`ReconfigParams::leg_cycles_per_deployment`] times (more with escalation,
//!   below), then asks for a detector reset and drives again. Verdicts for frames older than
//!   the end of the cycle plus [`ReconfigParams::settle_s`] are ignored.
//! - **Re-stalls** (not in the thesis): a run of Stuck verdicts that begins within
//!   [`ReconfigParams::restall_window_s`] of the legs retracting, with no regained mobility
//!   (below) since, means the last deployment did not get the rover out (the terrain is known
//!   to be bad): it confirms (deploys, or gives up) after [`ReconfigParams::restall_confirm_s`]
//!   (default [`DEFAULT_RESTALL_CONFIRM_S`], 2 s) instead of the whole confirmation time. On
//!   the twin that takes 2 s off each further deployment in a dune or at an obstacle (the
//!   detector's `tau`, 5 s after its reset, is the rest of a re-stall's cost); a rover that is
//!   free after the retraction says Moving first, regains mobility and keeps the whole
//!   confirmation time for its next stall. Window `0` turns it off.
//! - **Regained mobility** (not in the thesis): after a deployment, mobility counts as regained
//!   once Moving verdicts have held without a break for [`ReconfigParams::mobility_confirm_s`]
//!   seconds (from the first Moving verdict's frame to the current one; default
//!   [`DEFAULT_MOBILITY_CONFIRM_S`]). Any Stuck or Unknown verdict breaks the run and the
//!   count starts again: a Stuck verdict is evidence against motion, and an Unknown one
//!   (no reference yet, no features in view) is no evidence for it, so a run of Moving
//!   verdicts with Unknown ones between them does not add up. A single Moving frame among
//!   Stuck ones (noise while the rover rocks in a dune) therefore neither turns the re-stall
//!   rule off nor resets the count of failed deployments, so a rover trapped for good still
//!   gives up. `0` lets the first Moving verdict count, as before this rule.
//! - **Escalation** (off by default): with [`ReconfigParams::escalation_cycles`] `n > 0`, the
//!   `k`-th deployment without regained mobility plays `min(k - 1, n)` leg cycles more than
//!   [`ReconfigParams::leg_cycles_per_deployment`]. On the twin it saves a re-stall where the
//!   terrain needs more pushes (the 12 cm dune: 9 s) but plays a cycle the wheels did not need
//!   where one more push was enough (the obstacle: 32-40 s of leg time), so it stays off.
//! - Regained mobility resets the count of deployments without regained mobility; when a
//!   confirmed Stuck run comes with [`ReconfigParams::max_deployments`] such deployments
//!   behind, the controller stops the wheels and gives up (progress discontinued, as the
//!   thesis's trial tables put it).
//! - Every mode change is logged as a [`Transition`] with its [`Cause`].
//!
//! ```
//! use rover_hal::gait::BuiltinGait;
//! use rover_hal::reconfig::{Action, Mode, ReconfigController, ReconfigParams};
//! use terrain_core::motion::{Verdict, VerdictKind};
//!
//! let gait = BuiltinGait::SixLeg.load()?;
//! let mut ctl = ReconfigController::new(ReconfigParams::default(), gait.leg_cycle())?;
//! ctl.set_confirm_stuck_s(1.0)?;
//! let speed = ReconfigParams::default().drive_speed;
//! assert_eq!(ctl.start(0.0)?, vec![Action::ResetDetector, Action::Drive { speed }]);
//! // A first Stuck verdict is not enough (the wheels only get their drive refresh) ...
//! let actions = ctl.on_verdict(&Verdict::new(VerdictKind::Stuck, 10.0))?;
//! assert_eq!(actions, vec![Action::Drive { speed }]);
//! // ... one that has held for the confirmation time stops the wheels.
//! let stuck = Verdict::new(VerdictKind::Stuck, 11.0);
//! assert_eq!(ctl.on_verdict(&stuck)?, vec![Action::StopWheels]);
//! assert_eq!(ctl.mode(), Mode::StoppingWheels);
//! // 2 s later the first deploy pose goes out.
//! let actions = ctl.tick(13.0)?;
//! assert!(matches!(actions[..], [Action::DeployLegs { pose: 0, .. }]));
//! # Ok::<(), rover_hal::Error>(())
//! ```

use std::fmt;
use std::time::Duration;

use terrain_core::motion::{Verdict, VerdictKind};

use crate::gait::{LegCycle, Phase};
use crate::{Error, Result};

/// Seconds Stuck verdicts must hold, unbroken, before the legs deploy: the default of
/// [`ReconfigController::confirm_stuck_s`]. Not in the thesis (its Java deploys on the first
/// stuck judgement; `0` reproduces that).
///
/// Chosen on the twin (rover-sim's README has the table and the command): over 128 drives of
/// 170 s on plain tile and solid floors with the default rocks, the longest unbroken run of
/// Stuck verdicts while the rover truly drove (horizon-only evidence: no rock in view for a
/// moment, a skyline that does not move) lasted 2.1 s at 10 fps; a truly stuck rover gives a
/// run that lasts. With 4 s (and the [`STUCK_GAP_FRACTION`] allowance) no false deployment was
/// left (the thesis's immediate deployment: 230 in those drives; 2 s: 2; 3 s with a 0.3 s
/// allowance: 1), at the cost of 4 s more before the legs deploy (after about `tau` = 5 s).
pub const DEFAULT_CONFIRM_STUCK_S: f64 = 4.0;

/// Seconds after a retraction within which a new run of Stuck verdicts counts as a re-stall:
/// the default of [`ReconfigParams::restall_window_s`]. The detector has no reference for
/// `tau` (5 s by default) after the reset that follows a leg cycle, so a re-stall's first Stuck
/// verdict comes about 5 s after the retraction; 8 s leaves 3 s for Unknown frames.
pub const DEFAULT_RESTALL_WINDOW_S: f64 = 8.0;

/// The confirmation time of a re-stall: the default of [`ReconfigParams::restall_confirm_s`].
/// Chosen on the twin (rover-sim's README has the figures): the first judged verdicts of 192
/// drives of plain floor from rest (what a rover that is free after its legs retracted sees)
/// were Stuck in 4, for at most 0.9 s before a Moving verdict; 0 would have deployed in those
/// 4, 2 s has more than twice that margin and saves 2 s of each re-stall's 4 s.
pub const DEFAULT_RESTALL_CONFIRM_S: f64 = 2.0;

/// Seconds Moving verdicts must hold, unbroken, before mobility counts as regained after a
/// deployment: the default of [`ReconfigParams::mobility_confirm_s`]. Not in the thesis (`0`
/// lets the first Moving verdict count, the behaviour before this rule).
///
/// Chosen on the twin (rover-sim's README has the figures and the command): in the 72-trial
/// matrix every mobility "regained" on the first Moving verdict (28, in 18 trials) came while
/// the rover was still stuck, 0-0.3 cm from where its legs had retracted. At 50 % and 100 %
/// light those runs of Moving verdicts lasted at most 0.9 s (sand, 50 %), but for one of 4.9 s
/// in the sand at 100 % (the rover 0.4 cm on, which no value under `tau` tells apart); 1 s and
/// 2 s remove all the others and give the same matrix, 2 s with more than twice the margin. A
/// rover that is truly free confirms it soon: over the 192 plain drives its first 2 s run of
/// Moving verdicts ended 7.0 s after the start (median; at most 10.1 s), `tau` plus 2 s.
pub const DEFAULT_MOBILITY_CONFIRM_S: f64 = 2.0;

/// The longest stretch without a Stuck verdict that does not break a run being confirmed, as
/// a fraction of the confirmation time (0.4 s of the default 4 s: up to 3 frames at 10 fps).
/// Sensor noise makes a stuck rover's verdicts flicker to Moving now and then (on the twin at
/// 50 % light, single frames every few seconds); with no allowance (and 3 s) 2 of 8 trials at
/// the obstacle and 2 of 8 at the dune never confirmed a stall and stayed there; with 0.4 s
/// (and 4 s) 1 of 8 at the obstacle. Larger allowances chain the false blips of a drive (0.75 s of 3 s: 2
/// false deployments in 32 drives on solid ground at 50 % light). With a confirmation time of
/// 0 it is 0 too.
pub const STUCK_GAP_FRACTION: f64 = 0.1;

/// The controller's parameters. `Default` gives the values documented on each field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReconfigParams {
    /// Wheel duty when driving, in `[-1, 1]`, not zero (for
    /// [`MotorController::set_duty`](crate::motor::MotorController::set_duty) on both sides).
    /// Default 0.5: the Java drove at Qwerk velocity 5000 of an unstated maximum.
    pub drive_speed: f32,
    /// Seconds between stopping the wheels and the first leg pose. Default 2.0: the Java sleeps
    /// 2 s after `stopMotors`.
    pub stop_settle_s: f64,
    /// Seconds after a leg cycle (and after starting) during which verdicts are ignored, so that
    /// frames from before the reset or of the wheels spinning up do not count. Default 2.0.
    pub settle_s: f64,
    /// Consecutive deployments without regained mobility before giving up. Default 8 (the
    /// thesis's trials needed 2 to 24; "legs deployed 8 times before progress was considered
    /// discontinued" is one of them). At least 1.
    pub max_deployments: u32,
    /// Leg cycles played per deployment, each after stopping the wheels again. Default 1; the
    /// thesis's Java plays 3 (its `for (a = 0; a < 3; a++)` around stop, stand, steps, push,
    /// return). At least 1.
    pub leg_cycles_per_deployment: u32,
    /// While driving, repeat [`Action::Drive`] every this many seconds so that a host-side
    /// watchdog sees fresh motion commands; 0 sends it only when driving starts. Default 0.5.
    pub drive_refresh_s: f64,
    /// Seconds Stuck verdicts must hold (from the first Stuck verdict's frame to the current
    /// one) before the legs deploy or the controller gives up. Default
    /// [`DEFAULT_CONFIRM_STUCK_S`] (4 s, chosen on the twin); 0 deploys on the first Stuck
    /// verdict, as the thesis does. Finite and `>= 0`.
    pub confirm_stuck_s: f64,
    /// Escalation: a deployment that follows failed ones (no regained mobility since, see
    /// [`ReconfigController::failed_deployments`]) plays one leg cycle more for each of them, up
    /// to this many more than [`ReconfigParams::leg_cycles_per_deployment`]. Default 0 (no
    /// escalation: on the twin it costs more leg time than it saves, see the
    /// [module docs](self)). The sum with `leg_cycles_per_deployment` must fit a `u32`.
    pub escalation_cycles: u32,
    /// Seconds after the legs retracted within which a new run of Stuck verdicts is a re-stall
    /// (if mobility was not regained in between: the terrain is known to be bad) and confirms
    /// after [`ReconfigParams::restall_confirm_s`] instead of
    /// [`ReconfigParams::confirm_stuck_s`]; measured from the retraction to the run's first
    /// Stuck verdict's frame. Default [`DEFAULT_RESTALL_WINDOW_S`] (8 s); 0 turns the rule off
    /// (the thesis). Finite and `>= 0`.
    pub restall_window_s: f64,
    /// The confirmation time of a re-stall (see [`ReconfigParams::restall_window_s`]); the
    /// shorter of it and the confirmation time applies. Default [`DEFAULT_RESTALL_CONFIRM_S`]
    /// (2 s); 0 deploys on the re-stall's first Stuck verdict. Finite and `>= 0`.
    pub restall_confirm_s: f64,
    /// Seconds Moving verdicts must hold without a Stuck or Unknown verdict between them (from
    /// the first Moving verdict's frame to the current one) before mobility counts as regained
    /// after a deployment: only then is the count of failed deployments reset (see
    /// [`ReconfigController::failed_deployments`]) and the re-stall rule off until the next
    /// retraction. Default [`DEFAULT_MOBILITY_CONFIRM_S`]; 0 lets the first Moving verdict
    /// count (the behaviour before this parameter, and the thesis's). Finite and `>= 0`.
    pub mobility_confirm_s: f64,
}

impl Default for ReconfigParams {
    fn default() -> Self {
        ReconfigParams {
            drive_speed: 0.5,
            stop_settle_s: 2.0,
            settle_s: 2.0,
            max_deployments: 8,
            leg_cycles_per_deployment: 1,
            drive_refresh_s: 0.5,
            confirm_stuck_s: DEFAULT_CONFIRM_STUCK_S,
            escalation_cycles: 0,
            restall_window_s: DEFAULT_RESTALL_WINDOW_S,
            restall_confirm_s: DEFAULT_RESTALL_CONFIRM_S,
            mobility_confirm_s: DEFAULT_MOBILITY_CONFIRM_S,
        }
    }
}

impl ReconfigParams {
    /// The thesis's controller: the defaults with no confirmation time (the first Stuck verdict
    /// deploys), no re-stall rule, no escalation (one leg cycle per deployment) and no
    /// confirmation of regained mobility (the first Moving verdict resets the count).
    ///
    /// ```
    /// use rover_hal::reconfig::ReconfigParams;
    /// let p = ReconfigParams::thesis();
    /// assert_eq!((p.confirm_stuck_s, p.restall_window_s, p.escalation_cycles), (0.0, 0.0, 0));
    /// assert_eq!((p.leg_cycles_per_deployment, p.mobility_confirm_s), (1, 0.0));
    /// ```
    pub fn thesis() -> Self {
        ReconfigParams {
            confirm_stuck_s: 0.0,
            escalation_cycles: 0,
            restall_window_s: 0.0,
            restall_confirm_s: 0.0,
            mobility_confirm_s: 0.0,
            ..ReconfigParams::default()
        }
    }

    /// `Ok` if every field is in range; else [`Error::Config`] naming the field.
    pub fn validate(&self) -> Result<()> {
        let s = self.drive_speed;
        if !(s.is_finite() && s != 0.0 && (-1.0..=1.0).contains(&s)) {
            return Err(Error::Config(format!(
                "drive_speed = {s}: must be a non-zero duty in [-1, 1]"
            )));
        }
        for (name, v) in [
            ("stop_settle_s", self.stop_settle_s),
            ("settle_s", self.settle_s),
            ("drive_refresh_s", self.drive_refresh_s),
            ("confirm_stuck_s", self.confirm_stuck_s),
            ("restall_window_s", self.restall_window_s),
            ("restall_confirm_s", self.restall_confirm_s),
            ("mobility_confirm_s", self.mobility_confirm_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Config(format!(
                    "{name} = {v}: must be a finite number of seconds >= 0"
                )));
            }
        }
        if self.max_deployments == 0 {
            return Err(Error::Config(
                "max_deployments = 0: must be at least 1".into(),
            ));
        }
        if self.leg_cycles_per_deployment == 0 {
            return Err(Error::Config(
                "leg_cycles_per_deployment = 0: must be at least 1".into(),
            ));
        }
        if self
            .leg_cycles_per_deployment
            .checked_add(self.escalation_cycles)
            .is_none()
        {
            return Err(Error::Config(format!(
                "escalation_cycles = {}: with leg_cycles_per_deployment = {} more cycles than a \
                 u32 counts",
                self.escalation_cycles, self.leg_cycles_per_deployment
            )));
        }
        Ok(())
    }
}

/// What the controller asks the rover to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Drive both wheels at this duty ([`ReconfigParams::drive_speed`]).
    Drive {
        /// Signed duty in `[-1, 1]`.
        speed: f32,
    },
    /// Stop both wheels.
    StopWheels,
    /// Send deploy pose `pose` (an index into [`Gait::poses`](crate::gait::Gait::poses)) as one
    /// group move over `duration`.
    DeployLegs {
        /// Pose index in the gait.
        pose: usize,
        /// Group-move duration.
        duration: Duration,
    },
    /// Send step pose `pose` as one group move over `duration`.
    GaitStep {
        /// Pose index in the gait.
        pose: usize,
        /// Group-move duration.
        duration: Duration,
    },
    /// Send retract pose `pose` as one group move over `duration`.
    RetractLegs {
        /// Pose index in the gait.
        pose: usize,
        /// Group-move duration.
        duration: Duration,
    },
    /// Reset the immobility detector's reference (the view has changed under the legs).
    ResetDetector,
    /// The controller has given up: the wheels are stopped and progress is discontinued.
    GiveUp {
        /// Consecutive deployments that did not regain mobility.
        deployments: u32,
    },
}

impl Action {
    /// The action's kind in snake case (`"drive"`, `"stop_wheels"`, `"deploy_legs"`,
    /// `"gait_step"`, `"retract_legs"`, `"reset_detector"`, `"give_up"`), as the Python binding
    /// and the twin's timeline stream spell it.
    ///
    /// ```
    /// use rover_hal::reconfig::Action;
    /// assert_eq!(Action::StopWheels.kind_name(), "stop_wheels");
    /// ```
    pub fn kind_name(&self) -> &'static str {
        match self {
            Action::Drive { .. } => "drive",
            Action::StopWheels => "stop_wheels",
            Action::DeployLegs { .. } => "deploy_legs",
            Action::GaitStep { .. } => "gait_step",
            Action::RetractLegs { .. } => "retract_legs",
            Action::ResetDetector => "reset_detector",
            Action::GiveUp { .. } => "give_up",
        }
    }

    /// The pose to send and its duration, for the three leg actions.
    pub fn pose(&self) -> Option<(usize, Duration)> {
        match *self {
            Action::DeployLegs { pose, duration }
            | Action::GaitStep { pose, duration }
            | Action::RetractLegs { pose, duration } => Some((pose, duration)),
            _ => None,
        }
    }

    /// Whether this moves the legs.
    pub fn is_leg_action(&self) -> bool {
        self.pose().is_some()
    }
}

/// The controller's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Not started.
    Idle,
    /// On the wheels, judging verdicts.
    Driving,
    /// Wheels stopped, waiting before the first leg pose.
    StoppingWheels,
    /// Playing deploy poses.
    Deploying,
    /// Playing step poses.
    Stepping,
    /// Playing retract poses.
    Retracting,
    /// Gave up; only [`ReconfigController::start`] leaves this mode.
    GaveUp,
    /// Stopped by [`ReconfigController::halt`]; only `start` leaves this mode.
    Halted,
}

impl Mode {
    /// The mode's name in snake case (`"driving"`, `"stopping_wheels"`, ...), as the Python
    /// binding and the twin's timeline stream spell it.
    ///
    /// ```
    /// use rover_hal::reconfig::Mode;
    /// assert_eq!(Mode::StoppingWheels.name(), "stopping_wheels");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            Mode::Idle => "idle",
            Mode::Driving => "driving",
            Mode::StoppingWheels => "stopping_wheels",
            Mode::Deploying => "deploying",
            Mode::Stepping => "stepping",
            Mode::Retracting => "retracting",
            Mode::GaveUp => "gave_up",
            Mode::Halted => "halted",
        }
    }

    /// Whether the legs may be out of their folded pose in this mode.
    pub fn legs_active(self) -> bool {
        matches!(self, Mode::Deploying | Mode::Stepping | Mode::Retracting)
    }

    fn of_phase(phase: Phase) -> Mode {
        match phase {
            Phase::Deploy | Phase::Initial => Mode::Deploying,
            Phase::Step => Mode::Stepping,
            Phase::Retract => Mode::Retracting,
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self, f)
    }
}

/// Why a transition happened.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cause {
    /// [`ReconfigController::start`] was called.
    Started,
    /// Stuck verdicts while driving, held for the confirmation time, started a deployment.
    Stuck {
        /// Timestamp of the frame of the verdict that confirmed it.
        verdict_time: f64,
        /// Consecutive deployments without regained mobility, this one included.
        deployment: u32,
        /// Leg cycles this deployment plays.
        cycles: u32,
    },
    /// The wheels had [`ReconfigParams::stop_settle_s`] to stop; the legs start.
    WheelsStopped,
    /// The deploy poses are done.
    LegsDeployed,
    /// The step poses are done.
    StepsDone,
    /// A leg cycle is done and the deployment has another one (`cycle` is 1-based).
    NextLegCycle {
        /// The leg cycle about to start.
        cycle: u32,
    },
    /// The last leg cycle is done: back on the wheels.
    LegsRetracted,
    /// Moving verdicts after one or more deployments, held for
    /// [`ReconfigParams::mobility_confirm_s`]: the count is reset.
    MobilityRegained {
        /// Timestamp of the frame of the verdict that confirmed it.
        verdict_time: f64,
        /// Deployments it took.
        after: u32,
    },
    /// Still stuck after [`ReconfigParams::max_deployments`] deployments.
    ProgressDiscontinued {
        /// Timestamp of the verdict's frame.
        verdict_time: f64,
        /// Deployments made.
        deployments: u32,
    },
    /// [`ReconfigController::halt`] was called.
    Halted,
}

impl fmt::Display for Cause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Cause::Started => write!(f, "started"),
            Cause::Stuck {
                verdict_time,
                deployment,
                cycles,
            } => write!(
                f,
                "stuck (frame at {verdict_time:.3} s): deployment {deployment} of the legs, \
                 {cycles} leg cycle(s)"
            ),
            Cause::WheelsStopped => write!(f, "wheels stopped"),
            Cause::LegsDeployed => write!(f, "legs deployed"),
            Cause::StepsDone => write!(f, "steps done"),
            Cause::NextLegCycle { cycle } => write!(f, "leg cycle {cycle} of this deployment"),
            Cause::LegsRetracted => write!(f, "legs retracted: back on the wheels"),
            Cause::MobilityRegained {
                verdict_time,
                after,
            } => write!(
                f,
                "moving (frame at {verdict_time:.3} s): mobility regained after {after} deployment(s)"
            ),
            Cause::ProgressDiscontinued {
                verdict_time,
                deployments,
            } => write!(
                f,
                "still stuck (frame at {verdict_time:.3} s) after {deployments} deployment(s): \
                 progress was discontinued"
            ),
            Cause::Halted => write!(f, "halted"),
        }
    }
}

/// One logged mode change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// The controller's time when it happened (seconds, caller's clock).
    pub time: f64,
    /// Mode before.
    pub from: Mode,
    /// Mode after (may equal `from`, for [`Cause::MobilityRegained`]).
    pub to: Mode,
    /// Why.
    pub cause: Cause,
}

impl fmt::Display for Transition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:.3} s: {} -> {}: {}",
            self.time, self.from, self.to, self.cause
        )
    }
}

/// The sans-io reconfiguration controller. See the [module docs](self).
#[derive(Debug, Clone)]
pub struct ReconfigController {
    params: ReconfigParams,
    cycle: LegCycle,
    mode: Mode,
    /// Latest time seen (time never goes back: older inputs are handled at this time).
    now: f64,
    /// When the current mode (or pose) began.
    since: f64,
    /// Verdicts for frames before this are ignored.
    judge_after: f64,
    /// Position in `cycle.poses()` of the pose being played.
    pose_pos: usize,
    /// 1-based leg cycle within the current deployment.
    leg_cycle: u32,
    /// Leg cycles the current deployment plays.
    cycles: u32,
    /// When the legs last retracted, while mobility has not been regained since.
    retracted_at: Option<f64>,
    /// Consecutive deployments without regained mobility.
    failed: u32,
    /// Deployments since construction.
    total: u32,
    /// When `Drive` was last emitted.
    last_drive: f64,
    /// Seconds Stuck verdicts must hold before a deployment.
    confirm_stuck_s: f64,
    /// Frame time of the first Stuck verdict of the current unbroken run, while driving.
    stuck_since: Option<f64>,
    /// Frame time of the latest Stuck verdict of that run.
    last_stuck: f64,
    /// Frame time of the first Moving verdict of the current unbroken run, while driving.
    moving_since: Option<f64>,
    log: Vec<Transition>,
}

impl ReconfigController {
    /// A controller in [`Mode::Idle`] that will play `cycle` (usually
    /// [`Gait::leg_cycle`](crate::gait::Gait::leg_cycle)). Refused ([`Error::Config`]) when
    /// `params` is invalid.
    pub fn new(params: ReconfigParams, cycle: LegCycle) -> Result<Self> {
        params.validate()?;
        // `LegCycle`'s constructors guarantee a step pose; keep the guarantee explicit.
        if cycle.poses().is_empty() {
            return Err(Error::Config("leg cycle has no poses".into()));
        }
        Ok(ReconfigController {
            params,
            cycle,
            mode: Mode::Idle,
            now: f64::NEG_INFINITY,
            since: f64::NEG_INFINITY,
            judge_after: f64::INFINITY,
            pose_pos: 0,
            leg_cycle: 0,
            cycles: 0,
            retracted_at: None,
            failed: 0,
            total: 0,
            last_drive: f64::NEG_INFINITY,
            confirm_stuck_s: params.confirm_stuck_s,
            stuck_since: None,
            last_stuck: f64::NEG_INFINITY,
            moving_since: None,
            log: Vec::new(),
        })
    }

    /// The same controller with another confirmation time (see
    /// [`ReconfigController::set_confirm_stuck_s`]).
    pub fn with_confirm_stuck_s(mut self, seconds: f64) -> Result<Self> {
        self.set_confirm_stuck_s(seconds)?;
        Ok(self)
    }

    /// Sets how long (seconds, on the verdicts' clock) Stuck verdicts must hold before the legs
    /// deploy (or the controller gives up); a stretch of other verdicts longer than
    /// [`STUCK_GAP_FRACTION`] times this breaks the run. `0` deploys on the first Stuck verdict, as the thesis does. Refused
    /// ([`Error::Config`]) unless finite and `>= 0`. A run of Stuck verdicts already under way
    /// is judged against the new value.
    pub fn set_confirm_stuck_s(&mut self, seconds: f64) -> Result<()> {
        if !(seconds.is_finite() && seconds >= 0.0) {
            return Err(Error::Config(format!(
                "confirm_stuck_s = {seconds}: must be a finite number of seconds >= 0"
            )));
        }
        self.confirm_stuck_s = seconds;
        self.params.confirm_stuck_s = seconds;
        Ok(())
    }

    /// Seconds Stuck verdicts must hold before a deployment (default
    /// [`DEFAULT_CONFIRM_STUCK_S`]).
    pub fn confirm_stuck_s(&self) -> f64 {
        self.confirm_stuck_s
    }

    /// Frame time of the first Stuck verdict of the unbroken run being confirmed, if one is.
    pub fn stuck_since(&self) -> Option<f64> {
        self.stuck_since
    }

    /// Frame time of the first Moving verdict of the current unbroken run of Moving verdicts
    /// (judged while driving), if one is under way: mobility counts as regained once it has
    /// held for [`ReconfigParams::mobility_confirm_s`].
    pub fn moving_since(&self) -> Option<f64> {
        self.moving_since
    }

    /// The parameters.
    pub fn params(&self) -> &ReconfigParams {
        &self.params
    }

    /// The leg cycle it plays.
    pub fn cycle(&self) -> &LegCycle {
        &self.cycle
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Consecutive deployments without regained mobility (Moving verdicts held for
    /// [`ReconfigParams::mobility_confirm_s`]).
    pub fn failed_deployments(&self) -> u32 {
        self.failed
    }

    /// Deployments since construction.
    pub fn total_deployments(&self) -> u32 {
        self.total
    }

    /// The gait pose being played, in the leg modes.
    pub fn current_pose(&self) -> Option<usize> {
        if self.mode.legs_active() {
            self.cycle.poses().get(self.pose_pos).map(|p| p.pose)
        } else {
            None
        }
    }

    /// Every transition so far, oldest first (see [`ReconfigController::take_transitions`]).
    pub fn transitions(&self) -> &[Transition] {
        &self.log
    }

    /// Takes the transitions logged so far, leaving the log empty (for long-running callers).
    pub fn take_transitions(&mut self) -> Vec<Transition> {
        std::mem::take(&mut self.log)
    }

    /// Starts (or restarts after [`Mode::GaveUp`] / [`Mode::Halted`]) driving at `now`:
    /// returns `[ResetDetector, Drive]` and ignores verdicts for frames before
    /// `now + settle_s`. Does nothing while already running.
    pub fn start(&mut self, now: f64) -> Result<Vec<Action>> {
        let now = self.observe(now, "start")?;
        let mut out = Vec::new();
        if matches!(self.mode, Mode::Idle | Mode::GaveUp | Mode::Halted) {
            self.failed = 0;
            self.back_to_wheels(now, Cause::Started, &mut out);
        }
        Ok(out)
    }

    /// Stops everything at `now`: returns `[StopWheels]` and enters [`Mode::Halted`]. Legs that
    /// were out stay where they are: send the gait's initial pose if that is safe on your rover.
    pub fn halt(&mut self, now: f64) -> Result<Vec<Action>> {
        let now = self.observe(now, "halt")?;
        if self.mode == Mode::Halted {
            return Ok(Vec::new());
        }
        self.transition(now, Mode::Halted, Cause::Halted);
        Ok(vec![Action::StopWheels])
    }

    /// A verdict of the immobility detector, timestamped with its frame's time. Judged only while
    /// driving and only for frames at or after the end of the settle time.
    pub fn on_verdict(&mut self, verdict: &Verdict) -> Result<Vec<Action>> {
        let now = self.observe(verdict.timestamp, "on_verdict")?;
        let mut out = Vec::new();
        if self.mode == Mode::Driving && verdict.timestamp >= self.judge_after {
            self.judge(verdict, now, &mut out);
        }
        self.advance(now, &mut out);
        Ok(out)
    }

    /// The time passes: finishes poses whose duration is over and starts the next step.
    pub fn tick(&mut self, now: f64) -> Result<Vec<Action>> {
        let now = self.observe(now, "tick")?;
        let mut out = Vec::new();
        self.advance(now, &mut out);
        Ok(out)
    }

    /// The rover reports that gait pose `pose_done` has been reached (e.g. the servo controller
    /// says it stopped moving) at `now`: if it is the pose being played, the next one starts
    /// without waiting for the rest of its duration. Reports for any other pose are ignored.
    pub fn on_gait_progress(&mut self, now: f64, pose_done: usize) -> Result<Vec<Action>> {
        let now = self.observe(now, "on_gait_progress")?;
        let mut out = Vec::new();
        self.advance(now, &mut out);
        if out.is_empty() && self.current_pose() == Some(pose_done) {
            self.finish_pose(now, &mut out);
            self.advance(now, &mut out);
        }
        Ok(out)
    }

    fn observe(&mut self, t: f64, command: &str) -> Result<f64> {
        if !t.is_finite() {
            return Err(Error::InvalidArgument {
                device: "reconfiguration controller".into(),
                command: command.into(),
                reason: format!("time {t} is not a finite number of seconds"),
            });
        }
        self.now = self.now.max(t);
        Ok(self.now)
    }

    fn transition(&mut self, now: f64, to: Mode, cause: Cause) {
        self.log.push(Transition {
            time: now,
            from: self.mode,
            to,
            cause,
        });
        self.mode = to;
        self.since = now;
    }

    fn judge(&mut self, verdict: &Verdict, now: f64, out: &mut Vec<Action>) {
        let verdict_time = verdict.timestamp;
        // Moving verdicts count towards regained mobility only in an unbroken run: Stuck and
        // Unknown break it.
        if verdict.kind == VerdictKind::Moving {
            self.moving_since.get_or_insert(verdict_time);
        } else {
            self.moving_since = None;
        }
        if verdict.kind == VerdictKind::Stuck {
            let since = *self.stuck_since.get_or_insert(verdict_time);
            self.last_stuck = verdict_time;
            if verdict_time - since < self.confirmation_for(since) {
                return;
            }
        } else if let Some(since) = self.stuck_since
            && verdict_time - self.last_stuck > self.confirmation_for(since) * STUCK_GAP_FRACTION
        {
            self.stuck_since = None;
        }
        match verdict.kind {
            VerdictKind::Unknown => {}
            VerdictKind::Moving => {
                let held = self.moving_since.map_or(0.0, |since| verdict_time - since);
                if self.failed > 0 && held >= self.params.mobility_confirm_s {
                    let after = self.failed;
                    self.failed = 0;
                    self.retracted_at = None;
                    self.transition(
                        now,
                        Mode::Driving,
                        Cause::MobilityRegained {
                            verdict_time,
                            after,
                        },
                    );
                }
            }
            VerdictKind::Stuck if self.failed >= self.params.max_deployments => {
                self.stuck_since = None;
                let deployments = self.failed;
                self.transition(
                    now,
                    Mode::GaveUp,
                    Cause::ProgressDiscontinued {
                        verdict_time,
                        deployments,
                    },
                );
                out.push(Action::StopWheels);
                out.push(Action::GiveUp { deployments });
            }
            VerdictKind::Stuck => {
                self.stuck_since = None;
                self.failed += 1;
                self.total = self.total.saturating_add(1);
                self.leg_cycle = 1;
                let p = &self.params;
                self.cycles =
                    p.leg_cycles_per_deployment + (self.failed - 1).min(p.escalation_cycles);
                self.transition(
                    now,
                    Mode::StoppingWheels,
                    Cause::Stuck {
                        verdict_time,
                        deployment: self.failed,
                        cycles: self.cycles,
                    },
                );
                out.push(Action::StopWheels);
            }
        }
    }

    /// Applies every transition that is due at `now`; emits at most one pose.
    fn advance(&mut self, now: f64, out: &mut Vec<Action>) {
        loop {
            match self.mode {
                Mode::Driving => {
                    let r = self.params.drive_refresh_s;
                    if r > 0.0 && now - self.last_drive >= r {
                        self.last_drive = now;
                        out.push(Action::Drive {
                            speed: self.params.drive_speed,
                        });
                    }
                    return;
                }
                Mode::StoppingWheels => {
                    if now - self.since < self.params.stop_settle_s {
                        return;
                    }
                    self.pose_pos = 0;
                    self.play_pose(now, Cause::WheelsStopped, out);
                    return;
                }
                Mode::Deploying | Mode::Stepping | Mode::Retracting => {
                    let Some(p) = self.cycle.poses().get(self.pose_pos) else {
                        // Unreachable with a valid cycle; recover by going back to the wheels.
                        self.back_to_wheels(now, Cause::LegsRetracted, out);
                        return;
                    };
                    if now - self.since < p.duration.as_secs_f64() {
                        return;
                    }
                    if self.finish_pose(now, out) {
                        return;
                    }
                }
                Mode::Idle | Mode::GaveUp | Mode::Halted => return,
            }
        }
    }

    /// Ends the current pose: starts the next, the next leg cycle, or drives. Returns whether a
    /// pose (or the return to the wheels) was emitted, i.e. whether `advance` must stop.
    fn finish_pose(&mut self, now: f64, out: &mut Vec<Action>) -> bool {
        let next = self.pose_pos + 1;
        if let Some(p) = self.cycle.poses().get(next) {
            let cause = match Mode::of_phase(p.phase) {
                Mode::Stepping => Cause::LegsDeployed,
                _ => Cause::StepsDone,
            };
            self.pose_pos = next;
            self.play_pose(now, cause, out);
            return true;
        }
        if self.leg_cycle < self.cycles {
            self.leg_cycle += 1;
            self.transition(
                now,
                Mode::StoppingWheels,
                Cause::NextLegCycle {
                    cycle: self.leg_cycle,
                },
            );
            out.push(Action::StopWheels);
            return false;
        }
        self.back_to_wheels(now, Cause::LegsRetracted, out);
        true
    }

    /// Emits the pose at `pose_pos`, logging a transition if its phase changes the mode.
    fn play_pose(&mut self, now: f64, cause: Cause, out: &mut Vec<Action>) {
        let Some(&p) = self.cycle.poses().get(self.pose_pos) else {
            return;
        };
        let mode = Mode::of_phase(p.phase);
        if mode != self.mode {
            self.transition(now, mode, cause);
        }
        self.since = now;
        let (pose, duration) = (p.pose, p.duration);
        out.push(match mode {
            Mode::Deploying => Action::DeployLegs { pose, duration },
            Mode::Retracting => Action::RetractLegs { pose, duration },
            _ => Action::GaitStep { pose, duration },
        });
    }

    /// The confirmation time of a run of Stuck verdicts that began at frame time `since`: the
    /// re-stall's if the run began within the window after a retraction with no regained
    /// mobility since, else the ordinary one.
    fn confirmation_for(&self, since: f64) -> f64 {
        let p = &self.params;
        match self.retracted_at {
            Some(r)
                if self.failed > 0
                    && p.restall_window_s > 0.0
                    && since - r <= p.restall_window_s =>
            {
                p.restall_confirm_s.min(self.confirm_stuck_s)
            }
            _ => self.confirm_stuck_s,
        }
    }

    fn back_to_wheels(&mut self, now: f64, cause: Cause, out: &mut Vec<Action>) {
        self.retracted_at = (cause == Cause::LegsRetracted).then_some(now);
        self.stuck_since = None;
        self.moving_since = None;
        self.transition(now, Mode::Driving, cause);
        self.judge_after = now + self.params.settle_s;
        self.last_drive = now;
        out.push(Action::ResetDetector);
        out.push(Action::Drive {
            speed: self.params.drive_speed,
        });
    }
}
