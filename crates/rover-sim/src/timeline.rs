//! What a closed-loop run recorded: one [`FrameRecord`] per camera frame, the [`Event`]s
//! (mode changes with their causes, the first truly stuck moment, the first Stuck verdict,
//! detector resets, giving up, the end), the intervals in which the rover was truly stuck, and
//! the camera frame of the first Stuck verdict ([`DetectionSnapshot`]) for a figure.
//!
//! Every time is simulated time (seconds) from the twin's clock.
//!
//! How much of it a [`ClosedLoop`](crate::closed_loop::ClosedLoop) keeps in memory is its
//! [`Retention`]: everything (the default, for the plots of a short run), the latest frames
//! and changes, or no frame at all. Whatever is kept, the [`Counters`] count everything, the
//! metrics are computed as the run goes, and a [`TimelineSink`](crate::stream::TimelineSink)
//! can be handed every record as it is made ([`crate::stream`]).

use crate::error::{Error, Result};
use crate::physics::GroundTruth;
use rover_hal::reconfig::{Action, Mode, Transition};
use std::collections::VecDeque;
use terrain_core::frame::GrayImage;
use terrain_core::ground::GroundSignature;
use terrain_core::horizon::Horizon;
use terrain_core::motion::{Check, Verdict, VerdictKind};
use terrain_core::regions::Region;

/// One camera frame of the closed loop.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRecord {
    /// The camera frame's index: 0 for the first frame, one more for each frame the camera
    /// delivered since (dropped frames included, see [`Counters::frames_dropped`]).
    pub index: u64,
    /// Simulated time of the frame (s).
    pub time: f64,
    /// The controller's mode after it judged the frame.
    pub mode: Mode,
    /// The detector's verdict on the frame, with its evidence.
    pub verdict: Verdict,
    /// Ground truth at the frame's time (true position, speed, truly stuck, ...).
    pub truth: GroundTruth,
    /// Leg deployments so far.
    pub deployments: u32,
    /// The actions carried out on the devices since the previous frame, in order, each with
    /// the simulated time it was carried out at.
    pub actions: Vec<(f64, Action)>,
}

impl FrameRecord {
    /// The verdict in a few words: its kind and the evidence that decided it, e.g.
    /// `Moving (ground +3.1)`, `Stuck (3/3 landmarks)`, `Unknown (no reference)`.
    pub fn verdict_summary(&self) -> String {
        verdict_summary(&self.verdict)
    }
}

/// A verdict in a few words (see [`FrameRecord::verdict_summary`]).
pub fn verdict_summary(v: &Verdict) -> String {
    let e = &v.evidence;
    match v.kind {
        VerdictKind::Unknown => match v.unknown_reason {
            Some(r) => format!("Unknown ({r:?})"),
            None => "Unknown".to_string(),
        },
        VerdictKind::Moving => {
            if e.ground == Check::Failed {
                format!("Moving (ground {:+.1})", e.ground_change.unwrap_or(0.0))
            } else if e.horizon == Check::Failed {
                format!(
                    "Moving (horizon {:+.1} rows)",
                    e.horizon_shift_rows.unwrap_or(0.0)
                )
            } else {
                format!(
                    "Moving ({}/{} landmarks matched)",
                    e.landmarks_matched,
                    e.landmarks_current.max(e.landmarks_reference)
                )
            }
        }
        VerdictKind::Stuck => format!(
            "Stuck ({}/{} landmarks)",
            e.landmarks_matched, e.landmarks_current
        ),
    }
}

impl std::fmt::Display for FrameRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "t={:7.2}s  mode={:<14} verdict={:<30} x={:6.3}m  v={:6.3}m/s  deployments={:2}{}",
            self.time,
            self.mode.to_string(),
            self.verdict_summary(),
            self.truth.x,
            self.truth.speed,
            self.deployments,
            if self.truth.stuck {
                "  (truly stuck)"
            } else {
                ""
            }
        )
    }
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EndReason {
    /// The simulated duration limit was reached.
    TimeLimit,
    /// The controller gave up (progress discontinued).
    GaveUp,
    /// The rover drove the configured distance past the course's last dune or obstacle.
    PastBarriers,
    /// The rover reached the end of the course.
    CourseEnd,
}

impl std::fmt::Display for EndReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EndReason::TimeLimit => "time limit",
            EndReason::GaveUp => "gave up",
            EndReason::PastBarriers => "past the last barrier",
            EndReason::CourseEnd => "end of the course",
        })
    }
}

/// What happened.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EventKind {
    /// The controller changed mode (or logged a cause without changing it).
    Transition(Transition),
    /// The rover became truly stuck for the first time (the physics' ground truth).
    FirstTrulyStuck {
        /// True position (m).
        x: f64,
    },
    /// The detector said Stuck for the first time (see [`Timeline::detection`]).
    FirstStuckVerdict {
        /// True position (m).
        x: f64,
    },
    /// The pipeline's detector was reset ([`Action::ResetDetector`]).
    DetectorReset,
    /// The controller gave up after this many deployments.
    GaveUp {
        /// Consecutive deployments that did not regain mobility.
        deployments: u32,
    },
    /// The run ended.
    Ended(EndReason),
}

/// One event, at a simulated time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// Simulated time (s).
    pub time: f64,
    /// What happened.
    pub kind: EventKind,
}

impl std::fmt::Display for Event {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "t={:7.2}s  ", self.time)?;
        match self.kind {
            EventKind::Transition(t) => write!(f, "{} -> {}: {}", t.from, t.to, t.cause),
            EventKind::FirstTrulyStuck { x } => {
                write!(f, "truly stuck for the first time at x={x:.3} m")
            }
            EventKind::FirstStuckVerdict { x } => {
                write!(f, "first Stuck verdict at x={x:.3} m")
            }
            EventKind::DetectorReset => write!(f, "detector reset"),
            EventKind::GaveUp { deployments } => {
                write!(f, "gave up after {deployments} deployment(s)")
            }
            EventKind::Ended(r) => write!(f, "run ended: {r}"),
        }
    }
}

/// An interval in which the rover was truly stuck (commanded to move on its wheels but not
/// moving), and when the detector first said so within it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StuckInterval {
    /// The true onset (s).
    pub start: f64,
    /// When it ended (s); `None` while it lasts (or if the run ended in it).
    pub end: Option<f64>,
    /// Time of the first frame judged Stuck within it, if any.
    pub detected_at: Option<f64>,
}

impl StuckInterval {
    /// How long it lasted, up to `run_end` if it had not ended.
    pub fn duration(&self, run_end: f64) -> f64 {
        self.end.unwrap_or(run_end) - self.start
    }

    /// Seconds from the true onset to the first Stuck verdict.
    pub fn latency(&self) -> Option<f64> {
        self.detected_at.map(|t| t - self.start)
    }
}

/// The frame of the first Stuck verdict and what the pipeline found in it: enough to draw the
/// four-panel figure (grey frame, ground signature, horizon, landmark regions).
#[derive(Debug, Clone, PartialEq)]
pub struct DetectionSnapshot {
    /// Simulated time (s).
    pub time: f64,
    /// The grey camera frame.
    pub frame: GrayImage,
    /// The landmark mask (255 landmark, 0 not).
    pub landmark_mask: GrayImage,
    /// The ground signature `A_g`, `s_g`.
    pub signature: GroundSignature,
    /// The horizon, if one was found.
    pub horizon: Option<Horizon>,
    /// The landmark regions.
    pub regions: Vec<Region>,
    /// The verdict (Stuck) and its evidence.
    pub verdict: Verdict,
    /// Ground truth at that time.
    pub truth: GroundTruth,
}

/// Everything a run recorded (all of it under [`Retention::All`], what the retention keeps
/// otherwise).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Timeline {
    /// One record per judged camera frame, in time order (under a bounded [`Retention`], the
    /// latest ones).
    pub frames: VecDeque<FrameRecord>,
    /// Under a bounded [`Retention`]: the latest frames at which the mode, the verdict's kind or
    /// the number of deployments changed, in time order, also those that have left
    /// [`Timeline::frames`]. Empty under [`Retention::All`] (see [`Timeline::changes`]).
    pub recent_changes: VecDeque<FrameRecord>,
    /// Events in time order (under a bounded [`Retention`], the latest ones).
    pub events: Vec<Event>,
    /// The truly stuck intervals, in time order (under a bounded [`Retention`], the latest
    /// ones).
    pub stuck_intervals: Vec<StuckInterval>,
    /// The first Stuck verdict's frame, if there was one.
    pub detection: Option<DetectionSnapshot>,
}

impl Timeline {
    /// Empties the timeline (frames, changes, events, stuck intervals, detection snapshot),
    /// keeping the capacity of its buffers: a timeline handed back to a new run
    /// ([`ClosedLoop::recycle`](crate::closed_loop::ClosedLoop::recycle)) records into the
    /// memory it already has.
    ///
    /// ```
    /// use rover_sim::timeline::{Event, EventKind, Timeline};
    ///
    /// let mut t = Timeline::default();
    /// t.events.push(Event { time: 1.0, kind: EventKind::DetectorReset });
    /// let capacity = t.events.capacity();
    /// t.clear();
    /// assert!(t.events.is_empty() && t.detection.is_none());
    /// assert_eq!(t.events.capacity(), capacity);
    /// ```
    pub fn clear(&mut self) {
        self.frames.clear();
        self.recent_changes.clear();
        self.events.clear();
        self.stuck_intervals.clear();
        self.detection = None;
    }

    /// Takes the buffers of `spare` (a timeline done with) where they are at least as large as
    /// this one's, moving this timeline's records into them in order; the other buffers are
    /// dropped. Nothing of `spare`'s records is kept; its detection snapshot is returned for
    /// its buffers (to be overwritten whole). Afterwards no buffer holds more than twice
    /// `frame_bound` (frames) or `change_bound` (changes, events, stuck intervals) records'
    /// room, or 8, whichever is larger (`None`: no limit), so that a large spare does not
    /// stay with a bounded run.
    pub(crate) fn adopt_buffers(
        &mut self,
        mut spare: Timeline,
        frame_bound: Option<usize>,
        change_bound: Option<usize>,
    ) -> Option<DetectionSnapshot> {
        let detection = spare.detection.take();
        spare.clear();
        adopt_deque(&mut self.frames, spare.frames, frame_bound);
        adopt_deque(&mut self.recent_changes, spare.recent_changes, change_bound);
        adopt_vec(&mut self.events, spare.events, change_bound);
        adopt_vec(
            &mut self.stuck_intervals,
            spare.stuck_intervals,
            change_bound,
        );
        detection
    }

    /// The frames at which the mode, the verdict's kind or the number of deployments changed
    /// (the first frame included): a short timeline to print. Found in
    /// [`Timeline::frames`]; under a bounded [`Retention`], [`Timeline::recent_changes`] holds
    /// the changes the loop saw, beyond the frames kept.
    pub fn changes(&self) -> impl Iterator<Item = &FrameRecord> + '_ {
        let mut prev: Option<(Mode, VerdictKind, u32)> = None;
        self.frames.iter().filter(move |r| {
            let key = (r.mode, r.verdict.kind, r.deployments);
            let changed = prev != Some(key);
            prev = Some(key);
            changed
        })
    }

    /// The transitions the controller logged, in order.
    pub fn transitions(&self) -> impl Iterator<Item = &Transition> + '_ {
        self.events.iter().filter_map(|e| match &e.kind {
            EventKind::Transition(t) => Some(t),
            _ => None,
        })
    }

    /// Every action carried out, with the simulated time it was carried out at.
    pub fn actions(&self) -> impl Iterator<Item = &(f64, Action)> + '_ {
        self.frames.iter().flat_map(|r| r.actions.iter())
    }
}

/// The room a buffer bounded to `bound` records may keep (see [`Timeline::adopt_buffers`]).
fn room(bound: Option<usize>) -> usize {
    bound.map_or(usize::MAX, |b| b.saturating_mul(2).max(8))
}

/// `mine` moved into the empty `spare` if `spare` has as much room or more (see
/// [`Timeline::adopt_buffers`]).
fn adopt_deque<T>(mine: &mut VecDeque<T>, mut spare: VecDeque<T>, bound: Option<usize>) {
    if spare.capacity() >= mine.capacity() {
        spare.extend(mine.drain(..));
        *mine = spare;
    }
    let room = room(bound);
    if mine.capacity() > room {
        mine.shrink_to(room.max(mine.len()));
    }
}

/// As [`adopt_deque`], for a `Vec`.
fn adopt_vec<T>(mine: &mut Vec<T>, mut spare: Vec<T>, bound: Option<usize>) {
    if spare.capacity() >= mine.capacity() {
        spare.append(mine);
        *mine = spare;
    }
    let room = room(bound);
    if mine.capacity() > room {
        mine.shrink_to(room.max(mine.len()));
    }
}

/// The key a frame "changes" on (see [`Timeline::changes`]).
pub(crate) fn change_key(r: &FrameRecord) -> (Mode, VerdictKind, u32) {
    (r.mode, r.verdict.kind, r.deployments)
}

/// How much of the timeline a closed loop keeps in memory. The [`Counters`], the metrics and a
/// [`TimelineSink`](crate::stream::TimelineSink) see everything whatever is kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Retention {
    /// Every frame record, event and truly stuck interval (the default: the plots of a short
    /// run need them all). Memory grows with the run.
    #[default]
    All,
    /// The latest `frames` frame records ([`Timeline::frames`]), the latest `changes` frames at
    /// which something changed ([`Timeline::recent_changes`]), and the latest `changes` events
    /// and truly stuck intervals. Memory stays bounded however long the run.
    Recent {
        /// Frame records kept.
        frames: usize,
        /// Changed frames kept; also the number of events and of stuck intervals kept.
        changes: usize,
    },
    /// No frame record, event or stuck interval (the detection snapshot is still kept): for a
    /// run that streams its timeline.
    None,
}

impl Retention {
    /// Largest bound [`Retention::Recent`] accepts for either field (10 million).
    pub const MAX: usize = 10_000_000;

    /// Refused if a bound of [`Retention::Recent`] is 0 or above [`Retention::MAX`] (use
    /// [`Retention::None`] to keep nothing).
    pub fn validate(&self) -> Result<()> {
        if let Retention::Recent { frames, changes } = *self {
            for (name, v) in [("retention.frames", frames), ("retention.changes", changes)] {
                if v == 0 || v > Self::MAX {
                    return Err(Error::param(
                        name,
                        v,
                        "must be in [1, 10000000] (Retention::None keeps nothing)",
                    ));
                }
            }
        }
        Ok(())
    }

    /// How many frame records are kept (`None`: all).
    pub fn frame_bound(&self) -> Option<usize> {
        match *self {
            Retention::All => None,
            Retention::Recent { frames, .. } => Some(frames),
            Retention::None => Some(0),
        }
    }

    /// How many changed frames, events and stuck intervals are kept (`None`: all).
    pub fn change_bound(&self) -> Option<usize> {
        match *self {
            Retention::All => None,
            Retention::Recent { changes, .. } => Some(changes),
            Retention::None => Some(0),
        }
    }
}

/// Verdicts by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VerdictCounts {
    /// Moving.
    pub moving: u64,
    /// Stuck.
    pub stuck: u64,
    /// Unknown.
    pub unknown: u64,
}

impl VerdictCounts {
    /// One more of `kind`.
    pub fn add(&mut self, kind: VerdictKind) {
        match kind {
            VerdictKind::Moving => self.moving += 1,
            VerdictKind::Stuck => self.stuck += 1,
            VerdictKind::Unknown => self.unknown += 1,
        }
    }

    /// All of them.
    pub fn total(&self) -> u64 {
        self.moving + self.stuck + self.unknown
    }
}

/// The controller's actions carried out, by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ActionCounts {
    /// [`Action::Drive`].
    pub drive: u64,
    /// [`Action::StopWheels`].
    pub stop_wheels: u64,
    /// [`Action::DeployLegs`].
    pub deploy_legs: u64,
    /// [`Action::GaitStep`].
    pub gait_step: u64,
    /// [`Action::RetractLegs`].
    pub retract_legs: u64,
    /// [`Action::ResetDetector`].
    pub reset_detector: u64,
    /// [`Action::GiveUp`].
    pub give_up: u64,
}

impl ActionCounts {
    /// One more of `action`'s kind.
    pub fn add(&mut self, action: &Action) {
        let n = match action {
            Action::Drive { .. } => &mut self.drive,
            Action::StopWheels => &mut self.stop_wheels,
            Action::DeployLegs { .. } => &mut self.deploy_legs,
            Action::GaitStep { .. } => &mut self.gait_step,
            Action::RetractLegs { .. } => &mut self.retract_legs,
            Action::ResetDetector => &mut self.reset_detector,
            Action::GiveUp { .. } => &mut self.give_up,
        };
        *n += 1;
    }

    /// All of them.
    pub fn total(&self) -> u64 {
        self.drive
            + self.stop_wheels
            + self.deploy_legs
            + self.gait_step
            + self.retract_legs
            + self.reset_detector
            + self.give_up
    }
}

/// What a closed loop counted: everything, whatever its [`Retention`] keeps.
///
/// A camera frame is **dropped** when the camera delivered it but the loop did not judge it:
/// the twin's camera loses it ([`SimConfig::frame_loss`](crate::closed_loop::SimConfig)), so
/// the pipeline, the controller and the timeline never see it. Every delivered frame is either
/// judged (one [`FrameRecord`]) or dropped, so `frames == frames_judged + frames_dropped`; an
/// error in a frame ends the run with that error rather than dropping the frame silently.
/// A frame **overran** when the loop spent more real time on it than the camera's frame
/// period: a loop as slow as that on the rover would fall behind its camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Camera frames delivered (indices `0..frames`).
    pub frames: u64,
    /// Frames judged and recorded.
    pub frames_judged: u64,
    /// Frames dropped (see above).
    pub frames_dropped: u64,
    /// Frames whose real time exceeded the frame period (see above).
    pub frames_overrun: u64,
    /// Verdicts of the judged frames, by kind.
    pub verdicts: VerdictCounts,
    /// Actions carried out on the devices, by kind.
    pub actions: ActionCounts,
    /// Controller transitions logged.
    pub transitions: u64,
    /// Events recorded (transitions included).
    pub events: u64,
    /// Leg deployments (the controller's count).
    pub deployments: u64,
    /// Truly stuck intervals begun.
    pub stuck_intervals: u64,
}

impl std::fmt::Display for Counters {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = &self.verdicts;
        let a = &self.actions;
        write!(
            f,
            "{} frames ({} judged, {} dropped, {} overran); verdicts: {} moving, {} stuck, {} \
             unknown; actions: {} (drive {}, stop {}, deploy {}, step {}, retract {}, reset {}, \
             give up {}); {} transitions, {} events, {} deployments, {} truly stuck intervals",
            self.frames,
            self.frames_judged,
            self.frames_dropped,
            self.frames_overrun,
            v.moving,
            v.stuck,
            v.unknown,
            a.total(),
            a.drive,
            a.stop_wheels,
            a.deploy_legs,
            a.gait_step,
            a.retract_legs,
            a.reset_detector,
            a.give_up,
            self.transitions,
            self.events,
            self.deployments,
            self.stuck_intervals
        )
    }
}
