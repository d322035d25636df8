//! The long run's missed stall, reproduced: `long_run` (100,000 frames, seed 1) once stalled at
//! x = 42.19 m, inside the dune of its 18th round just after the legs were retracted, and the
//! detector said Moving for the last 23 % of the run. Standing in the dune (ground mean about
//! 191, landmark threshold `0.8 * A_g` = 153.06), the camera sees the tile floor ahead, whose
//! grout is 153 grey levels: the sensor noise breaks the grout lines into faint pieces that
//! differ from frame to frame, which left up to 8 landmarks without a partner or paired pieces
//! 3 to 11 px apart (`DetectorParams::min_landmark_contrast` now leaves them out).
//!
//! Here the rover starts at rest at that spot on the same course and drives: its wheels stall
//! at once (the twin's ground truth says truly stuck), and the detector must say Stuck within
//! `tau` plus the metrics' margin, and the legs deploy.
//!
//! Then the way out: one push gets 4 cm up a dune, so the legs retract inside it and the wheels
//! stall again. The controller's re-stall rule (`ReconfigParams::restall_window_s`) confirms
//! such a stall in 2 s instead of 4 s; the last tests compare it with the old policy, here and
//! on the built-in 12 cm dune, and check that a Moving flicker at 50 % light no longer turns
//! the rule off (`ReconfigParams::mobility_confirm_s`).

use rover_hal::gait::BuiltinGait;
use rover_hal::reconfig::{Cause, DEFAULT_RESTALL_CONFIRM_S, ReconfigParams};
use rover_sim::closed_loop::{ClosedLoop, SimConfig, SimGait};
use rover_sim::course::{Course, ZoneKind};
use rover_sim::metrics::MetricParams;
use rover_sim::render::Lighting;
use terrain_core::motion::{DetectorParams, VerdictKind};

/// Where the long run stalled (m): inside the dune of its 18th round.
const STALL_X: f64 = 42.18854;

/// The long run's course (`examples/long_run.rs`, then of 40 rounds: the view from the stall is
/// the same), the rover starting at the stall.
fn config() -> SimConfig {
    let mut course = Course::long_run(40).unwrap();
    course.start_x = STALL_X;
    let mut c = SimConfig::new(course);
    c.seed = 1;
    c.duration_s = 15.0;
    c.stop_past_barriers_m = None;
    c
}

/// Time of the first Stuck verdict and of the first deployment, and whether the rover stayed
/// truly stuck (and in the dune) until then.
struct Outcome {
    first_stuck: Option<f64>,
    deployed_at: Option<f64>,
    stuck_throughout: bool,
    faint_seen: usize,
    /// Frames judged with a reference (`tau` after the start) and how many of them read Stuck.
    judged: usize,
    stuck: usize,
}

fn run(config: SimConfig) -> Outcome {
    let mut cl = ClosedLoop::new(config).unwrap();
    let dune = *cl.twin().course().zone_at(STALL_X);
    assert!(matches!(dune.kind, ZoneKind::Dune { .. }), "{dune:?}");
    let mut out = Outcome {
        first_stuck: None,
        deployed_at: None,
        stuck_throughout: true,
        faint_seen: 0,
        judged: 0,
        stuck: 0,
    };
    while let Some(r) = cl.step_frame().unwrap() {
        if r.deployments > 0 {
            out.deployed_at.get_or_insert(r.time);
            break;
        }
        // From the first frame after the start, the wheels are commanded and stalled.
        if r.time > 0.5 {
            out.stuck_throughout &= r.truth.stuck && dune.contains(r.truth.x);
        }
        out.faint_seen = out.faint_seen.max(r.verdict.evidence.landmarks_faint);
        if r.verdict.evidence.reference_age.is_some() {
            out.judged += 1;
        }
        if r.verdict.kind == VerdictKind::Stuck {
            out.stuck += 1;
            out.first_stuck.get_or_insert(r.time);
        }
    }
    println!(
        "first Stuck {:?} s, deployed {:?} s, {} of {} judged frames Stuck, at most {} faint",
        out.first_stuck, out.deployed_at, out.stuck, out.judged, out.faint_seen
    );
    out
}

#[test]
fn a_stall_in_the_dune_looking_at_the_tile_floor_is_seen() {
    let c = config();
    let tau = c.vision.detector.tau;
    let limit = tau + MetricParams::default().missed_margin_s;
    let confirm = c.confirm_stuck_s;
    let out = run(c);
    assert!(
        out.stuck_throughout,
        "the twin says the rover is truly stuck"
    );
    let first = out.first_stuck.expect("a Stuck verdict");
    assert!(
        first <= limit,
        "first Stuck verdict at {first} s (> {limit} s)"
    );
    let deployed = out.deployed_at.expect("the legs deploy");
    assert!(
        deployed <= limit + confirm + 1.0,
        "deployed at {deployed} s, first Stuck verdict at {first} s"
    );
    assert!(
        out.faint_seen > 0,
        "the grout's faint segments were left out"
    );
    // From the first Stuck verdict on, the verdicts hold (the controller confirmed them).
    assert!(
        out.stuck * 2 > out.judged,
        "{} of {} Stuck",
        out.stuck,
        out.judged
    );
}

/// The cause: with every faint region counted (the detector before
/// `DetectorParams::min_landmark_contrast`), the same stall reads Moving but for a stray
/// Stuck verdict now and then, never for the controller's confirmation time: the legs never
/// deploy.
#[test]
fn counting_the_faint_grout_segments_misses_it() {
    let mut c = config();
    c.duration_s = 30.0;
    c.vision.detector = DetectorParams {
        min_landmark_contrast: 0.0,
        ..DetectorParams::default()
    };
    let out = run(c);
    assert!(out.stuck_throughout);
    assert_eq!(out.deployed_at, None);
    assert_eq!(out.faint_seen, 0);
    assert!(out.judged >= 240, "{} frames judged", out.judged);
    assert!(
        out.stuck * 10 < out.judged,
        "{} of {} frames read Stuck",
        out.stuck,
        out.judged
    );
}

/// How a drive into a dune went, from the first truly stuck frame to the far side.
struct Crossing {
    /// Seconds from the first truly stuck frame to the first frame past the dune.
    seconds: f64,
    /// Deployments by then.
    deployments: u32,
    /// Seconds with the legs active by then.
    leg_s: f64,
    /// For each deployment after the first: seconds from the retraction before it to its
    /// Stuck confirmation.
    restall_s: Vec<f64>,
    false_deployments: u32,
    /// Times mobility counted as regained by then.
    regained: usize,
}

fn cross(mut config: SimConfig, controller: ReconfigParams) -> Crossing {
    config.controller = controller;
    config.confirm_stuck_s = controller.confirm_stuck_s;
    let mut cl = ClosedLoop::new(config).unwrap();
    let x0 = cl.twin().course().start_x;
    let dune = *cl
        .twin()
        .course()
        .zones()
        .iter()
        .find(|z| z.end > x0 && matches!(z.kind, ZoneKind::Dune { .. }))
        .unwrap();
    let (mut stalled, mut through, mut leg_s, mut prev) = (None, None, 0.0, 0.0);
    let mut deployments = 0;
    while let Some(r) = cl.step_frame().unwrap() {
        if r.mode.legs_active() {
            leg_s += r.time - prev;
        }
        prev = r.time;
        if r.truth.stuck {
            stalled.get_or_insert(r.time);
        }
        if r.truth.x >= dune.end {
            through = Some(r.time);
            deployments = r.deployments;
            break;
        }
    }
    let run = cl.finish().unwrap();
    let mut restall_s = Vec::new();
    let mut retracted = None;
    let mut regained = 0;
    for t in run.timeline.transitions() {
        match t.cause {
            Cause::LegsRetracted => retracted = Some(t.time),
            Cause::Stuck { .. } => restall_s.extend(retracted.map(|r| t.time - r)),
            Cause::MobilityRegained { .. } => regained += 1,
            _ => {}
        }
    }
    let (stalled, through) = (stalled.unwrap(), through.expect("through the dune"));
    let out = Crossing {
        seconds: through - stalled,
        deployments,
        leg_s,
        restall_s,
        false_deployments: run.metrics.false_deployments,
        regained,
    };
    let restalls: Vec<String> = out.restall_s.iter().map(|s| format!("{s:.1}")).collect();
    println!(
        "{}: through {:.1} s after the stall, {} deployments, legs {:.1} s, re-stalls confirmed \
         [{}] s after the retraction",
        run.course,
        out.seconds,
        out.deployments,
        out.leg_s,
        restalls.join(", ")
    );
    out
}

/// The policy before the re-stall rule: every stall confirmed over the whole 4 s.
fn old_policy() -> ReconfigParams {
    ReconfigParams {
        restall_window_s: 0.0,
        ..ReconfigParams::default()
    }
}

/// Solid ground, then the built-in 12 cm dune (`solid-then-dune`) with the four-leg gait: a
/// push gets 4 cm up the dune, so it takes three deployments. The old policy confirmed each
/// re-stall over the whole 4 s after the detector's `tau` (5 s of new history after its reset):
/// through 119 s after the stall. With the re-stall rule the two re-stalls confirm in 2 s:
/// through in 115 s, with the same deployments and the same leg time.
#[test]
fn restalls_in_the_dune_confirm_sooner_with_the_same_leg_time() {
    let mut c = SimConfig::new(Course::builtin("solid-then-dune").unwrap());
    c.duration_s = 180.0;
    let old = cross(c.clone(), old_policy());
    let new = cross(c.clone(), ReconfigParams::default());
    // The bound the old policy misses.
    const BOUND_S: f64 = 116.5;
    assert!(
        old.seconds > BOUND_S,
        "old policy through in {} s",
        old.seconds
    );
    assert!(new.seconds <= BOUND_S, "through in {} s", new.seconds);
    // Not by playing more legs: the same deployments, the same leg time.
    assert_eq!((old.deployments, new.deployments), (3, 3));
    assert!(
        (old.leg_s - new.leg_s).abs() < 0.15,
        "{} {}",
        old.leg_s,
        new.leg_s
    );
    assert_eq!((old.false_deployments, new.false_deployments), (0, 0));
    // Each re-stall: the detector's tau, then 2 s instead of 4 s (within two frames).
    let tau = c.vision.detector.tau;
    for (o, n) in old.restall_s.iter().zip(&new.restall_s) {
        assert!((o - n - 2.0).abs() <= 0.21, "{o} s against {n} s");
        assert!(*n <= tau + DEFAULT_RESTALL_CONFIRM_S + 0.3, "{n} s");
    }
    assert_eq!(new.restall_s.len(), 2);
    // The thesis's preset deploys on the first Stuck verdict, re-stall or not.
    let thesis = cross(c, ReconfigParams::thesis());
    assert_eq!(thesis.deployments, 3);
    assert!(thesis.seconds < new.seconds);
}

/// The long run's stall spot: 5 cm into the dune, two pushes from its end. One re-stall, 2 s
/// sooner.
#[test]
fn the_long_runs_stall_spot_is_left_one_restall_sooner() {
    let mut c = config();
    c.duration_s = 120.0;
    let old = cross(c.clone(), old_policy());
    let new = cross(c, ReconfigParams::default());
    assert_eq!((old.deployments, new.deployments), (2, 2));
    assert!(
        (old.seconds - new.seconds - 2.0).abs() <= 0.21,
        "{} s against {} s",
        old.seconds,
        new.seconds
    );
    assert!((old.leg_s - new.leg_s).abs() < 0.15);
    assert_eq!(new.false_deployments, 0);
}

/// At 50 % light the stuck rover's verdicts flicker. With the six-leg gait in the built-in dune
/// (seed 2), the first judged verdict of a re-stall was Moving, a single frame: counted as
/// regained mobility (`mobility_confirm_s = 0`, the behaviour before), it reset the failure
/// count and that re-stall was confirmed over the whole 4 s. Held Moving verdicts are needed
/// now (2 s by default): the same deployments and leg time, through 2 s sooner, and the rover
/// is never taken for free while it is stuck in the dune.
#[test]
fn a_moving_flicker_in_the_dune_does_not_turn_the_restall_rule_off() {
    let mut c = SimConfig::new(Course::builtin("solid-then-dune").unwrap());
    c.duration_s = 180.0;
    c.gait = SimGait::Builtin(BuiltinGait::SixLeg);
    c.lighting = Lighting::thesis_percent(50).unwrap();
    c.seed = 2;
    let tau = c.vision.detector.tau;
    let flicker_counts = ReconfigParams {
        mobility_confirm_s: 0.0,
        ..ReconfigParams::default()
    };
    let old = cross(c.clone(), flicker_counts);
    let new = cross(c, ReconfigParams::default());
    assert_eq!((old.regained, new.regained), (1, 0));
    assert_eq!((old.deployments, new.deployments), (3, 3));
    assert!(
        (old.seconds - new.seconds - 2.0).abs() <= 0.21,
        "{} s against {} s",
        old.seconds,
        new.seconds
    );
    assert!((old.leg_s - new.leg_s).abs() < 0.15);
    assert_eq!((old.false_deployments, new.false_deployments), (0, 0));
    // Both re-stalls now confirm in the re-stall's 2 s after the detector's tau (within a few
    // frames: at 50 % a flicker may start the run a frame or two late); before, one took 4 s.
    assert_eq!(new.restall_s.len(), 2);
    let limit = tau + DEFAULT_RESTALL_CONFIRM_S + 0.5;
    assert!(
        new.restall_s.iter().all(|&s| s <= limit),
        "{:?}",
        new.restall_s
    );
    assert!(
        old.restall_s.iter().any(|&s| s > limit),
        "{:?}",
        old.restall_s
    );
}
