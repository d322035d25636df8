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

use rover_sim::closed_loop::{ClosedLoop, SimConfig};
use rover_sim::course::{Course, ZoneKind};
use rover_sim::metrics::MetricParams;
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
