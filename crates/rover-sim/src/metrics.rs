//! A run's results: the thesis's columns (Tables 3 and 4) and what the thesis could not
//! measure because it had no ground truth.
//!
//! Definitions (all times simulated):
//! - **Detection latency**: for each truly stuck interval in which the detector said Stuck,
//!   the time from the true onset to the first Stuck verdict.
//! - **False stuck**: frames judged Stuck while the rover truly moved at
//!   [`MetricParams::moving_speed`] or faster. **False deployments**: deployments started on a
//!   frame at which the rover was not truly stuck. **Longest false stuck run**: the longest
//!   span (first to last frame's time) of consecutive false-stuck frames; a controller whose
//!   confirmation time exceeds it would not have deployed on them.
//! - **Missed stuck**: truly stuck intervals longer than `tau` +
//!   [`MetricParams::missed_margin_s`] without a Stuck verdict within that time.
//! - **Unknown verdicts**: frames judged `Unknown` (no reference after a reset, or nothing but
//!   the ground to judge by).
//! - **Continued progress** (the thesis's last column): the controller did not give up, the
//!   last deployment (if any) was over, and afterwards the rover drove at least
//!   [`MetricParams::progress_m`] on its wheels and was not truly stuck at the end.
//!
//! [`compute`] finds them in a whole [`Timeline`]; a [`MetricsAccumulator`] fed as the run goes
//! (what [`ClosedLoop`](crate::closed_loop::ClosedLoop) does) finds the same values without
//! keeping the frames.

use crate::error::{Result, non_negative, positive};
use crate::timeline::{EventKind, FrameRecord, StuckInterval, Timeline};
use rover_hal::reconfig::{Action, Cause, Mode, Transition};
use terrain_core::motion::VerdictKind;

/// Thresholds of the metrics. `Default`: 0.02 m/s, 2 s, 0.1 m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricParams {
    /// True speed (m/s) at or above which the rover counts as truly moving (for false stuck).
    pub moving_speed: f64,
    /// Seconds beyond `tau` a truly stuck interval may go undetected before it counts as missed.
    pub missed_margin_s: f64,
    /// Distance (m) the rover must drive on its wheels after its last deployment for continued
    /// progress.
    pub progress_m: f64,
}

impl Default for MetricParams {
    fn default() -> Self {
        MetricParams {
            moving_speed: 0.02,
            missed_margin_s: 2.0,
            progress_m: 0.1,
        }
    }
}

impl MetricParams {
    /// Checks every field is finite and in range.
    pub fn validate(&self) -> Result<()> {
        positive("metrics.moving_speed", self.moving_speed)?;
        non_negative("metrics.missed_margin_s", self.missed_margin_s)?;
        non_negative("metrics.progress_m", self.progress_m)?;
        Ok(())
    }
}

/// The results of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    /// Where the rover started (m).
    pub start_x: f64,
    /// Where it ended (m).
    pub end_x: f64,
    /// How long the run lasted (s, simulated).
    pub duration_s: f64,
    /// Whether a Stuck verdict stopped the wheels at least once.
    pub wheels_stopped: bool,
    /// Whether the legs were deployed at least once.
    pub legs_deployed: bool,
    /// Number of leg deployments.
    pub deployments: u32,
    /// Whether progress continued (see the module docs).
    pub continued_progress: bool,
    /// Whether the controller gave up (progress discontinued).
    pub gave_up: bool,
    /// Camera frames judged.
    pub frames: usize,
    /// Truly stuck intervals.
    pub stuck_intervals: usize,
    /// Total time truly stuck (s).
    pub truly_stuck_s: f64,
    /// Mean detection latency over the detected stuck intervals (s).
    pub detection_latency_mean_s: Option<f64>,
    /// Largest detection latency (s).
    pub detection_latency_max_s: Option<f64>,
    /// Frames judged Stuck while truly moving.
    pub false_stuck_verdicts: usize,
    /// Deployments started while not truly stuck.
    pub false_deployments: u32,
    /// Longest span (s, first to last frame) of consecutive frames judged Stuck while truly
    /// moving; `None` without false stuck verdicts (a single one gives `Some(0.0)`).
    pub longest_false_stuck_run_s: Option<f64>,
    /// Truly stuck intervals the detector missed.
    pub missed_stuck: usize,
    /// Frames judged Unknown.
    pub unknown_verdicts: usize,
    /// Mean wheel travel (m) from the encoders, read through the driver at the end: more than
    /// the true distance when the wheels slipped.
    pub wheel_odometry_m: f64,
}

/// Computes the metrics of a run from its timeline. `tau` is the detector's, `start_x` where
/// the rover started, `wheel_odometry_m` the encoders' mean travel at the end.
pub fn compute(
    timeline: &Timeline,
    tau: f64,
    params: &MetricParams,
    start_x: f64,
    wheel_odometry_m: f64,
) -> Metrics {
    let frames = &timeline.frames;
    let last = frames.back();
    let end_time = last.map_or(0.0, |r| r.time);
    let end_x = last.map_or(start_x, |r| r.truth.x);
    let x_at = |t: f64| {
        frames
            .iter()
            .find(|r| r.time >= t)
            .map_or(end_x, |r| r.truth.x)
    };
    let stuck_at = |t: f64| {
        frames
            .iter()
            .find(|r| r.time >= t)
            .is_some_and(|r| r.truth.stuck)
    };

    let mut deployments = 0u32;
    let mut false_deployments = 0u32;
    let mut last_retract: Option<f64> = None;
    for t in timeline.transitions() {
        match t.cause {
            Cause::Stuck { verdict_time, .. } => {
                deployments += 1;
                if !stuck_at(verdict_time) {
                    false_deployments += 1;
                }
            }
            Cause::LegsRetracted => last_retract = Some(t.time),
            _ => {}
        }
    }
    let gave_up = timeline
        .events
        .iter()
        .any(|e| matches!(e.kind, EventKind::GaveUp { .. }));
    let legs_deployed = timeline
        .actions()
        .any(|(_, a)| matches!(a, Action::DeployLegs { .. }));
    let legs_out_at_end = last.is_some_and(|r| {
        r.mode.legs_active() || r.mode == rover_hal::reconfig::Mode::StoppingWheels
    });
    let from = if deployments > 0 {
        last_retract.map(x_at)
    } else {
        Some(start_x)
    };
    let stuck_at_end = last.is_some_and(|r| r.truth.stuck);
    let continued_progress = !gave_up
        && !legs_out_at_end
        && !stuck_at_end
        && from.is_some_and(|x0| end_x - x0 >= params.progress_m);

    let is_false_stuck = |r: &crate::timeline::FrameRecord| {
        r.verdict.kind == VerdictKind::Stuck && r.truth.speed.abs() >= params.moving_speed
    };
    let mut longest_false_stuck_run_s: Option<f64> = None;
    let mut run_start: Option<f64> = None;
    for r in frames {
        if is_false_stuck(r) {
            let start = *run_start.get_or_insert(r.time);
            let span = r.time - start;
            longest_false_stuck_run_s =
                Some(longest_false_stuck_run_s.map_or(span, |l| l.max(span)));
        } else {
            run_start = None;
        }
    }

    let latencies: Vec<f64> = timeline
        .stuck_intervals
        .iter()
        .filter_map(|i| i.latency())
        .collect();
    let limit = tau + params.missed_margin_s;
    let missed_stuck = timeline
        .stuck_intervals
        .iter()
        .filter(|i| i.duration(end_time) > limit && i.latency().is_none_or(|l| l > limit))
        .count();

    Metrics {
        start_x,
        end_x,
        duration_s: end_time,
        wheels_stopped: deployments > 0,
        legs_deployed,
        deployments,
        continued_progress,
        gave_up,
        frames: frames.len(),
        stuck_intervals: timeline.stuck_intervals.len(),
        truly_stuck_s: timeline
            .stuck_intervals
            .iter()
            .map(|i| i.duration(end_time))
            .fold(0.0, |a, b| a + b),
        detection_latency_mean_s: (!latencies.is_empty())
            .then(|| latencies.iter().sum::<f64>() / latencies.len() as f64),
        detection_latency_max_s: latencies.iter().copied().reduce(f64::max),
        false_stuck_verdicts: frames.iter().filter(|r| is_false_stuck(r)).count(),
        false_deployments,
        longest_false_stuck_run_s,
        missed_stuck,
        unknown_verdicts: frames
            .iter()
            .filter(|r| r.verdict.kind == VerdictKind::Unknown)
            .count(),
        wheel_odometry_m,
    }
}

/// The metrics computed as a run goes, in constant memory: feed it every frame record
/// ([`on_frame`](Self::on_frame)), transition ([`on_transition`](Self::on_transition)), giving
/// up ([`on_gave_up`](Self::on_gave_up)) and ended truly stuck interval
/// ([`on_interval_closed`](Self::on_interval_closed)) in the order they happen, then
/// [`finish`](Self::finish). The result equals [`compute`] on the timeline of everything fed.
///
/// The lookups [`compute`] makes ("the first frame at or after time t") are answered by the
/// first frame fed after the transition whose time is at or after t: a transition is fed
/// before the frame it happened at (as the closed loop does).
///
/// ```
/// use rover_sim::metrics::{MetricParams, MetricsAccumulator, compute};
/// use rover_sim::timeline::Timeline;
///
/// let acc = MetricsAccumulator::new(5.0, MetricParams::default(), 0.0);
/// let empty = acc.finish(None, 0.0);
/// assert_eq!(empty, compute(&Timeline::default(), 5.0, &MetricParams::default(), 0.0, 0.0));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsAccumulator {
    tau: f64,
    params: MetricParams,
    start_x: f64,
    frames: usize,
    last: Option<LastFrame>,
    deployments: u32,
    false_deployments: u32,
    /// Verdict times of deployments waiting for the first frame at or after them.
    pending_deployments: Vec<f64>,
    /// The latest retraction: its time and, once a frame at or after it came, that frame's x.
    last_retract: Option<(f64, Option<f64>)>,
    gave_up: bool,
    legs_deployed: bool,
    false_stuck: usize,
    false_run_start: Option<f64>,
    longest_false_stuck_run_s: Option<f64>,
    unknown: usize,
    closed_intervals: usize,
    closed_stuck_s: f64,
    latency_sum: f64,
    latency_count: usize,
    latency_max: Option<f64>,
    missed_closed: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct LastFrame {
    time: f64,
    x: f64,
    mode: Mode,
    stuck: bool,
}

impl MetricsAccumulator {
    /// An accumulator for a run with the detector's `tau`, the thresholds `params`, starting at
    /// `start_x`.
    pub fn new(tau: f64, params: MetricParams, start_x: f64) -> Self {
        MetricsAccumulator {
            tau,
            params,
            start_x,
            frames: 0,
            last: None,
            deployments: 0,
            false_deployments: 0,
            pending_deployments: Vec::new(),
            last_retract: None,
            gave_up: false,
            legs_deployed: false,
            false_stuck: 0,
            false_run_start: None,
            longest_false_stuck_run_s: None,
            unknown: 0,
            closed_intervals: 0,
            closed_stuck_s: 0.0,
            latency_sum: 0.0,
            latency_count: 0,
            latency_max: None,
            missed_closed: 0,
        }
    }

    /// The next frame record, in time order.
    pub fn on_frame(&mut self, r: &FrameRecord) {
        self.frames += 1;
        let stuck = r.truth.stuck;
        let mut unresolved = 0;
        for i in 0..self.pending_deployments.len() {
            let t = self.pending_deployments[i];
            if r.time >= t {
                if !stuck {
                    self.false_deployments += 1;
                }
            } else {
                self.pending_deployments[unresolved] = t;
                unresolved += 1;
            }
        }
        self.pending_deployments.truncate(unresolved);
        if let Some((t, x @ None)) = &mut self.last_retract
            && r.time >= *t
        {
            *x = Some(r.truth.x);
        }
        if r.actions
            .iter()
            .any(|(_, a)| matches!(a, Action::DeployLegs { .. }))
        {
            self.legs_deployed = true;
        }
        if r.verdict.kind == VerdictKind::Stuck && r.truth.speed.abs() >= self.params.moving_speed {
            self.false_stuck += 1;
            let start = *self.false_run_start.get_or_insert(r.time);
            let span = r.time - start;
            self.longest_false_stuck_run_s =
                Some(self.longest_false_stuck_run_s.map_or(span, |l| l.max(span)));
        } else {
            self.false_run_start = None;
        }
        if r.verdict.kind == VerdictKind::Unknown {
            self.unknown += 1;
        }
        self.last = Some(LastFrame {
            time: r.time,
            x: r.truth.x,
            mode: r.mode,
            stuck,
        });
    }

    /// A transition the controller logged (before the frame it happened at).
    pub fn on_transition(&mut self, t: &Transition) {
        match t.cause {
            Cause::Stuck { verdict_time, .. } => {
                self.deployments += 1;
                self.pending_deployments.push(verdict_time);
            }
            Cause::LegsRetracted => self.last_retract = Some((t.time, None)),
            _ => {}
        }
    }

    /// The controller gave up.
    pub fn on_gave_up(&mut self) {
        self.gave_up = true;
    }

    /// A truly stuck interval that has ended (its `end` is set), in time order.
    pub fn on_interval_closed(&mut self, iv: &StuckInterval) {
        self.closed_intervals += 1;
        self.add_interval(iv, None);
    }

    fn add_interval(&mut self, iv: &StuckInterval, run_end: Option<f64>) -> bool {
        let duration = iv.duration(run_end.unwrap_or(f64::NAN));
        self.closed_stuck_s += duration;
        if let Some(l) = iv.latency() {
            self.latency_sum += l;
            self.latency_count += 1;
            self.latency_max = Some(self.latency_max.map_or(l, |m| m.max(l)));
        }
        let limit = self.tau + self.params.missed_margin_s;
        let missed = duration > limit && iv.latency().is_none_or(|l| l > limit);
        if missed && run_end.is_none() {
            self.missed_closed += 1;
        }
        missed
    }

    /// Frames fed so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The metrics: `open` is the truly stuck interval still open at the end (if any), and
    /// `wheel_odometry_m` the encoders' mean travel.
    pub fn finish(mut self, open: Option<&StuckInterval>, wheel_odometry_m: f64) -> Metrics {
        let end_time = self.last.map_or(0.0, |l| l.time);
        let end_x = self.last.map_or(self.start_x, |l| l.x);
        // Deployments whose verdict time no frame reached: as `compute`, not truly stuck.
        self.false_deployments += self.pending_deployments.len() as u32;
        self.pending_deployments.clear();
        let mut stuck_intervals = self.closed_intervals;
        let mut missed_stuck = self.missed_closed;
        if let Some(iv) = open {
            stuck_intervals += 1;
            if self.add_interval(iv, Some(end_time)) {
                missed_stuck += 1;
            }
        }
        let legs_out_at_end = self
            .last
            .is_some_and(|l| l.mode.legs_active() || l.mode == Mode::StoppingWheels);
        let from = if self.deployments > 0 {
            self.last_retract.map(|(_, x)| x.unwrap_or(end_x))
        } else {
            Some(self.start_x)
        };
        let stuck_at_end = self.last.is_some_and(|l| l.stuck);
        let continued_progress = !self.gave_up
            && !legs_out_at_end
            && !stuck_at_end
            && from.is_some_and(|x0| end_x - x0 >= self.params.progress_m);
        Metrics {
            start_x: self.start_x,
            end_x,
            duration_s: end_time,
            wheels_stopped: self.deployments > 0,
            legs_deployed: self.legs_deployed,
            deployments: self.deployments,
            continued_progress,
            gave_up: self.gave_up,
            frames: self.frames,
            stuck_intervals,
            truly_stuck_s: self.closed_stuck_s,
            detection_latency_mean_s: (self.latency_count > 0)
                .then(|| self.latency_sum / self.latency_count as f64),
            detection_latency_max_s: self.latency_max,
            false_stuck_verdicts: self.false_stuck,
            false_deployments: self.false_deployments,
            longest_false_stuck_run_s: self.longest_false_stuck_run_s,
            missed_stuck,
            unknown_verdicts: self.unknown,
            wheel_odometry_m,
        }
    }
}

impl std::fmt::Display for Metrics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let yn = |b: bool| if b { "yes" } else { "no" };
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2} s"));
        writeln!(
            f,
            "start x {:.3} m, end x {:.3} m, {:.1} s simulated, {} frames",
            self.start_x, self.end_x, self.duration_s, self.frames
        )?;
        writeln!(
            f,
            "wheels stopped: {}, legs deployed: {}, deployments: {}, continued progress: {}{}",
            yn(self.wheels_stopped),
            yn(self.legs_deployed),
            self.deployments,
            yn(self.continued_progress),
            if self.gave_up { " (gave up)" } else { "" }
        )?;
        writeln!(
            f,
            "truly stuck: {} interval(s), {:.1} s; detection latency mean {}, max {}",
            self.stuck_intervals,
            self.truly_stuck_s,
            opt(self.detection_latency_mean_s),
            opt(self.detection_latency_max_s)
        )?;
        write!(
            f,
            "false stuck verdicts: {}, false deployments: {}, missed stuck: {}, unknown verdicts: {}, wheel odometry {:.3} m",
            self.false_stuck_verdicts,
            self.false_deployments,
            self.missed_stuck,
            self.unknown_verdicts,
            self.wheel_odometry_m
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::GroundTruth;
    use crate::timeline::{FrameRecord, StuckInterval};
    use rover_hal::reconfig::Mode;
    use terrain_core::motion::Verdict;

    fn frame(time: f64, x: f64, speed: f64, stuck: bool, kind: VerdictKind) -> FrameRecord {
        FrameRecord {
            index: 0,
            time,
            mode: Mode::Driving,
            verdict: Verdict::new(kind, time),
            truth: GroundTruth {
                time,
                x,
                y: 0.0,
                heading: 0.0,
                speed,
                commanded_speed: 0.15,
                wheel_speed: [0.15; 2],
                sinkage: 0.0,
                zone: 0,
                legs_deployed: false,
                stuck,
            },
            deployments: 0,
            actions: Vec::new(),
        }
    }

    #[test]
    fn latency_missed_false_and_unknown_follow_the_definitions() {
        let iv = |start: f64, end: Option<f64>, detected_at: Option<f64>| StuckInterval {
            start,
            end,
            detected_at,
        };
        let timeline = Timeline {
            frames: vec![
                frame(0.0, 0.0, 0.0, false, VerdictKind::Unknown),
                frame(10.0, 1.0, 0.15, false, VerdictKind::Stuck), // false stuck
                frame(12.0, 1.2, 0.01, false, VerdictKind::Stuck), // too slow to count
                frame(100.0, 2.0, 0.0, true, VerdictKind::Moving),
            ]
            .into(),
            stuck_intervals: vec![
                iv(20.0, Some(25.2), Some(25.1)), // detected after 5.1 s
                iv(30.0, Some(45.0), Some(38.0)), // detected after 8 s > tau + 2: missed
                iv(50.0, Some(60.0), None),       // never detected: missed
                iv(70.0, Some(72.0), None),       // too short to count as missed
                iv(90.0, None, None),             // still open at the end (10 s): missed
            ],
            ..Timeline::default()
        };
        let m = compute(&timeline, 5.0, &MetricParams::default(), 0.0, 3.0);
        assert_eq!(m.stuck_intervals, 5);
        assert_eq!(m.missed_stuck, 3);
        assert!((m.detection_latency_mean_s.unwrap() - (5.1 + 8.0) / 2.0).abs() < 1e-9);
        assert!((m.detection_latency_max_s.unwrap() - 8.0).abs() < 1e-9);
        assert!((m.truly_stuck_s - (5.2 + 15.0 + 10.0 + 2.0 + 10.0)).abs() < 1e-9);
        assert_eq!(m.false_stuck_verdicts, 1);
        assert_eq!(m.unknown_verdicts, 1);
        assert_eq!((m.end_x, m.duration_s, m.frames), (2.0, 100.0, 4));
        assert!(!m.continued_progress, "truly stuck at the end");
        assert_eq!(m.deployments, 0);
        assert!(!m.wheels_stopped && !m.legs_deployed && !m.gave_up);
        assert_eq!(m.wheel_odometry_m, 3.0);
    }

    #[test]
    fn bad_thresholds_are_refused() {
        for p in [
            MetricParams {
                moving_speed: 0.0,
                ..MetricParams::default()
            },
            MetricParams {
                missed_margin_s: f64::NAN,
                ..MetricParams::default()
            },
            MetricParams {
                progress_m: -1.0,
                ..MetricParams::default()
            },
        ] {
            assert!(p.validate().is_err(), "{p:?}");
        }
        assert!(MetricParams::default().validate().is_ok());
    }
}
