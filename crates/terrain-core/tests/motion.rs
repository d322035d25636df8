//! The immobility detector: hand-built feature sequences (each criterion, its boundaries, the
//! history, errors, no panics) and synthetic frame sequences through the whole pipeline.

use nalgebra::Point2;
use proptest::prelude::*;
use terrain_core::Error;
use terrain_core::camera::CameraModel;
use terrain_core::frame::GrayImage;
use terrain_core::ground::GroundSignature;
use terrain_core::motion::{
    Check, Criterion, DetectorParams, FrameFeatures, ImmobilityDetector, UnknownReason, Verdict,
    VerdictKind,
};
use terrain_core::pipeline::{Pipeline, PipelineParams};
use terrain_core::regions::{BBox, Region};
use terrain_core::synth::{Scene, SceneParams};

const FPS: f64 = 10.0;

fn sig(mean: f64) -> GroundSignature {
    GroundSignature {
        mean,
        std: 6.0,
        count: 5000,
    }
}

/// A landmark of `area` pixels centred on `(x, y)`, its box a square of the same area.
fn rock(x: f64, y: f64, area: u64) -> Region {
    let half = ((area as f64).sqrt() / 2.0).max(0.5);
    Region {
        area,
        bbox: BBox {
            x0: (x - half).max(0.0) as u32,
            y0: (y - half).max(0.0) as u32,
            x1: (x + half) as u32,
            y1: (y + half) as u32,
        },
        centroid: (x, y),
        mean: 40.0,
    }
}

fn rocks() -> Vec<Region> {
    vec![
        rock(40.0, 90.0, 120),
        rock(120.0, 70.0, 60),
        rock(160.0, 120.0, 200),
    ]
}

fn features(t: f64, mean: f64, horizon: Option<usize>, landmarks: &[Region]) -> FrameFeatures<'_> {
    FrameFeatures {
        timestamp: t,
        signature: sig(mean),
        horizon,
        landmarks,
    }
}

fn detector() -> ImmobilityDetector {
    ImmobilityDetector::new(DetectorParams::default()).unwrap()
}

/// Feeds `n` frames at 10 fps produced by `frame(i)` and returns the verdicts.
fn run(
    d: &mut ImmobilityDetector,
    n: usize,
    mut frame: impl FnMut(usize) -> (f64, Option<usize>, Vec<Region>),
) -> Vec<Verdict> {
    (0..n)
        .map(|i| {
            let (mean, horizon, landmarks) = frame(i);
            d.update(&features(i as f64 / FPS, mean, horizon, &landmarks))
                .unwrap()
        })
        .collect()
}

fn tau_frames() -> usize {
    (DetectorParams::default().tau * FPS).round() as usize
}

#[test]
fn frozen_scene_is_stuck_after_tau_and_not_before() {
    let mut d = detector();
    let verdicts = run(&mut d, 80, |_| (120.0, Some(40), rocks()));
    for v in &verdicts[..tau_frames()] {
        assert_eq!(v.kind, VerdictKind::Unknown, "t = {}", v.timestamp);
        assert_eq!(v.unknown_reason, Some(UnknownReason::NoReference));
        assert_eq!(v.evidence.reference_age, None);
    }
    for v in &verdicts[tau_frames()..] {
        assert_eq!(v.kind, VerdictKind::Stuck, "t = {}: {v:?}", v.timestamp);
        assert_eq!(v.unknown_reason, None);
        let ev = &v.evidence;
        assert_eq!(
            (ev.ground, ev.horizon, ev.landmarks),
            (Check::Held, Check::Held, Check::Held)
        );
        assert_eq!(ev.landmarks_matched, 3);
        assert_eq!((ev.landmarks_current, ev.landmarks_reference), (3, 3));
        assert_eq!(ev.median_motion_px, Some(0.0));
        assert_eq!(ev.median_motion_m, None, "no camera model");
        let age = ev.reference_age.unwrap();
        assert!((5.0 - 1e-9..5.2).contains(&age), "age {age}");
    }
}

#[test]
fn sliding_landmarks_read_moving() {
    let mut d = detector();
    // Rocks slide down 3 px a frame (and wrap around), the ground and horizon stay put.
    let verdicts = run(&mut d, 100, |i| {
        let dy = (3 * i % 60) as f64;
        let moved = rocks()
            .iter()
            .map(|r| rock(r.centroid.0, r.centroid.1 + dy - 30.0, r.area))
            .collect();
        (120.0, Some(40), moved)
    });
    for v in &verdicts[tau_frames()..] {
        assert_eq!(v.kind, VerdictKind::Moving, "t = {}", v.timestamp);
        assert_eq!(v.evidence.first_failed(), Some(Criterion::Landmarks));
        assert_eq!(v.evidence.ground, Check::Held);
        assert_eq!(v.evidence.horizon, Check::Held);
    }
}

#[test]
fn landmark_tolerance_boundary() {
    let tol = DetectorParams::default().landmark_tolerance_px;
    for (shift, expected) in [(tol, VerdictKind::Stuck), (tol + 0.01, VerdictKind::Moving)] {
        let mut d = detector();
        let n = tau_frames() + 1;
        // Drift linearly so the last frame is `shift` px from the first.
        let verdicts = run(&mut d, n, |i| {
            let dx = shift * i as f64 / (n - 1) as f64;
            let moved = rocks()
                .iter()
                .map(|r| rock(r.centroid.0 + dx, r.centroid.1, r.area))
                .collect();
            (120.0, Some(40), moved)
        });
        let last = verdicts.last().unwrap();
        assert_eq!(last.kind, expected, "shift {shift}: {last:?}");
        let moved = last.evidence.max_motion_px.unwrap();
        assert!((moved - shift).abs() < 1e-9, "{moved}");
        assert_eq!(last.evidence.landmarks_matched, 3);
    }
}

#[test]
fn ground_mean_change_within_alpha_holds() {
    let alpha = DetectorParams::default().alpha;
    for (change, expected) in [
        (alpha, VerdictKind::Stuck),
        (-alpha, VerdictKind::Stuck),
        (alpha + 0.01, VerdictKind::Moving),
    ] {
        let mut d = detector();
        let n = tau_frames() + 1;
        let verdicts = run(&mut d, n, |i| {
            let mean = if i == n - 1 { 120.0 + change } else { 120.0 };
            (mean, Some(40), rocks())
        });
        let last = verdicts.last().unwrap();
        assert_eq!(last.kind, expected, "change {change}");
        assert!((last.evidence.ground_change.unwrap() - change.abs()).abs() < 1e-9);
        if expected == VerdictKind::Moving {
            assert_eq!(last.evidence.first_failed(), Some(Criterion::Ground));
            // The later criteria are still reported.
            assert_eq!(last.evidence.landmarks, Check::Held);
        }
    }
}

#[test]
fn horizon_criterion() {
    let cases = [
        (Some(40), Some(42), Check::Held, VerdictKind::Stuck),
        (Some(42), Some(40), Check::Held, VerdictKind::Stuck),
        (Some(40), Some(43), Check::Failed, VerdictKind::Moving),
        (Some(40), None, Check::Failed, VerdictKind::Moving),
        (None, Some(40), Check::Failed, VerdictKind::Moving),
        (None, None, Check::Skipped, VerdictKind::Stuck),
    ];
    for (before, after, check, kind) in cases {
        let mut d = detector();
        let n = tau_frames() + 1;
        let verdicts = run(&mut d, n, |i| {
            (120.0, if i == n - 1 { after } else { before }, rocks())
        });
        let last = verdicts.last().unwrap();
        assert_eq!(last.evidence.horizon, check, "{before:?} -> {after:?}");
        assert_eq!(last.kind, kind, "{before:?} -> {after:?}");
        if let (Some(a), Some(b)) = (before, after) {
            assert_eq!(last.evidence.horizon_shift_rows, Some(a.abs_diff(b) as f64));
        }
    }
}

#[test]
fn featureless_scene_is_unknown() {
    let mut d = detector();
    let verdicts = run(&mut d, 80, |_| (120.0, None, vec![]));
    for v in &verdicts[tau_frames()..] {
        assert_eq!(v.kind, VerdictKind::Unknown);
        assert_eq!(v.unknown_reason, Some(UnknownReason::Featureless));
        assert_eq!(v.evidence.ground, Check::Held);
        assert_eq!(v.evidence.horizon, Check::Skipped);
        assert_eq!(v.evidence.landmarks, Check::Skipped);
    }
    // A change of the ground mean beyond alpha is still evidence of motion.
    let mut d = detector();
    let verdicts = run(&mut d, 80, |i| (100.0 + i as f64, None, vec![]));
    assert!(
        verdicts[tau_frames()..]
            .iter()
            .all(|v| v.kind == VerdictKind::Moving)
    );
}

#[test]
fn tiny_landmarks_do_not_count() {
    let mut d = detector();
    let min = DetectorParams::default().min_landmark_area;
    // A speck below the minimum area flickers; it neither breaks Stuck nor makes a scene
    // with nothing else featureful.
    let verdicts = run(&mut d, 70, |i| {
        let mut l = rocks();
        if i % 2 == 0 {
            l.push(rock(10.0, 140.0, min - 1));
        }
        (120.0, Some(40), l)
    });
    assert!(
        verdicts[tau_frames()..]
            .iter()
            .all(|v| v.kind == VerdictKind::Stuck)
    );
    let mut d = detector();
    let verdicts = run(&mut d, 70, |i| {
        (120.0, None, vec![rock(10.0 + i as f64, 100.0, min - 1)])
    });
    assert_eq!(
        verdicts.last().unwrap().unknown_reason,
        Some(UnknownReason::Featureless)
    );
}

#[test]
fn unmatched_landmarks_are_a_change_unless_tolerated() {
    for (allowed, expected) in [(0, VerdictKind::Moving), (1, VerdictKind::Stuck)] {
        let params = DetectorParams {
            max_unmatched_landmarks: allowed,
            ..DetectorParams::default()
        };
        let mut d = ImmobilityDetector::new(params).unwrap();
        let n = tau_frames() + 1;
        let verdicts = run(&mut d, n, |i| {
            let mut l = rocks();
            if i == n - 1 {
                l.push(rock(100.0, 130.0, 80)); // a new rock came into view
            }
            (120.0, Some(40), l)
        });
        let last = verdicts.last().unwrap();
        assert_eq!(last.kind, expected, "allowed {allowed}");
        assert_eq!(last.evidence.landmarks_matched, 3);
        assert_eq!(
            (
                last.evidence.landmarks_current,
                last.evidence.landmarks_reference
            ),
            (4, 3)
        );
    }
}

/// The defaults forgive two landmarks without a partner (a stuck rover seeing a rock come into
/// view is still stuck), not three; the thesis's preset forgives none.
#[test]
fn the_defaults_forgive_two_unmatched_landmarks_and_the_thesis_none() {
    assert_eq!(DetectorParams::default().max_unmatched_landmarks, 2);
    let thesis = DetectorParams::thesis();
    assert_eq!(thesis.max_unmatched_landmarks, 0);
    assert!(!thesis.require_landmarks && !DetectorParams::default().require_landmarks);
    assert_eq!(
        DetectorParams {
            max_unmatched_landmarks: 2,
            min_landmark_contrast: 0.25,
            ..thesis
        },
        DetectorParams::default()
    );
    for (params, new_rocks, expected) in [
        (DetectorParams::default(), 2, VerdictKind::Stuck),
        (DetectorParams::default(), 3, VerdictKind::Moving),
        (thesis, 1, VerdictKind::Moving),
    ] {
        let mut d = ImmobilityDetector::new(params).unwrap();
        let n = tau_frames() + 1;
        let verdicts = run(&mut d, n, |i| {
            let mut l = rocks();
            if i == n - 1 {
                for k in 0..new_rocks {
                    l.push(rock(20.0 + 30.0 * k as f64, 140.0, 50));
                }
            }
            (120.0, Some(40), l)
        });
        let last = verdicts.last().unwrap();
        assert_eq!(last.kind, expected, "{new_rocks} new rock(s), {params:?}");
        assert_eq!(last.evidence.landmarks_matched, 3);
        assert_eq!(last.evidence.landmarks_current, 3 + new_rocks);
    }
}

/// A region of `area` pixels at `(x, y)` whose mean grey is `mean` (a rock is 40 on a ground
/// of 120; the landmark threshold `mu2 * A_g` is 96 there).
fn region(x: f64, y: f64, area: u64, mean: f64) -> Region {
    Region {
        mean,
        ..rock(x, y, area)
    }
}

/// Faint regions just past the landmark threshold, as sensor noise makes them of a line at the
/// threshold (the tile floor's grout seen from a dune): a different set in every frame, pieces
/// of the line at other places and of other sizes.
fn flicker(i: usize) -> Vec<Region> {
    (0..5)
        .filter(|k| !(i * 7 + k * 3).is_multiple_of(4))
        .map(|k| {
            let y = 60.0 + 15.0 * k as f64 + ((i * 5 + k) % 7) as f64;
            region(
                100.0 + ((i + k) % 3) as f64,
                y,
                10 + ((i * 3 + k) % 20) as u64,
                95.0,
            )
        })
        .collect()
}

/// The long run's missed stall in a dune (docs/reliability.md): a stuck rover whose view holds
/// a few rocks and faint regions that flicker from frame to frame. With the faint regions
/// counted, they find no partner or the wrong one and the scene reads Moving however long the
/// rover stands; left out by `min_landmark_contrast`, the rocks alone say Stuck.
#[test]
fn faint_flickering_regions_do_not_hide_a_stall() {
    let n = tau_frames() + 40;
    let scene = |i: usize| {
        let mut l = rocks();
        l.extend(flicker(i));
        (120.0, Some(40), l)
    };
    let counted = DetectorParams {
        min_landmark_contrast: 0.0,
        ..DetectorParams::default()
    };
    let mut d = ImmobilityDetector::new(counted).unwrap();
    let verdicts = run(&mut d, n, scene);
    let judged = &verdicts[tau_frames() + 1..];
    assert!(judged.iter().all(|v| v.kind == VerdictKind::Moving));
    assert!(judged.iter().all(|v| v.evidence.landmarks_faint == 0));

    let mut d = detector();
    let verdicts = run(&mut d, n, scene);
    for v in &verdicts[tau_frames() + 1..] {
        assert_eq!(v.kind, VerdictKind::Stuck, "{v:?}");
        assert_eq!(v.evidence.landmarks_current, 3);
        assert_eq!(v.evidence.landmarks_matched, 3);
        assert!(v.evidence.landmarks_faint >= 2, "{v:?}");
    }
}

/// The faint limit is `(1 - min_landmark_contrast) * A_g`: a region at it counts, one a grey
/// level brighter does not; it follows the ground mean of each frame; without a ground window
/// every region counts.
#[test]
fn the_faint_limit_follows_the_ground_mean() {
    let d = DetectorParams::default();
    assert_eq!(d.min_landmark_contrast, 0.25);
    assert_eq!(DetectorParams::thesis().min_landmark_contrast, 0.0);
    for (ground, mean, count, kept) in [
        (120.0, 90.0, 5000, 1),  // at the limit: 0.75 * 120
        (120.0, 91.0, 5000, 0),  // brighter: faint
        (200.0, 91.0, 5000, 1),  // the same region on brighter ground: a landmark
        (120.0, 119.0, 0, 1),    // no ground window: no limit
        (120.0, 119.0, 5000, 0), // with one
    ] {
        let mut det = ImmobilityDetector::new(d).unwrap();
        let landmarks = [region(50.0, 100.0, 40, mean)];
        let v = det
            .update(&FrameFeatures {
                timestamp: 0.0,
                signature: GroundSignature {
                    mean: ground,
                    std: 6.0,
                    count,
                },
                horizon: Some(40),
                landmarks: &landmarks,
            })
            .unwrap();
        let ev = v.evidence;
        assert_eq!(
            (ev.landmarks_current, ev.landmarks_faint),
            (kept, 1 - kept),
            "ground {ground}, region {mean}, count {count}"
        );
    }
}

/// Leaving faint regions out hides no motion: rocks that move read Moving whatever flickers
/// beside them, and a scene of faint regions only is judged by its horizon alone (the
/// landmark criterion is skipped, as with no landmarks at all).
#[test]
fn faint_regions_are_no_evidence_either_way() {
    let n = tau_frames() + 1;
    let mut d = detector();
    let verdicts = run(&mut d, n, |i| {
        let mut l: Vec<Region> = rocks()
            .into_iter()
            .map(|r| rock(r.centroid.0 + 0.5 * i as f64, r.centroid.1, r.area))
            .collect();
        l.extend(flicker(i));
        (120.0, Some(40), l)
    });
    let last = verdicts.last().unwrap();
    assert_eq!(last.kind, VerdictKind::Moving);
    assert_eq!(last.evidence.first_failed(), Some(Criterion::Landmarks));

    let mut d = detector();
    let verdicts = run(&mut d, n, |i| (120.0, Some(40), flicker(i)));
    let last = verdicts.last().unwrap();
    assert_eq!(last.evidence.check(Criterion::Landmarks), Check::Skipped);
    assert_eq!(last.evidence.landmarks_current, 0);
    assert_eq!(last.kind, VerdictKind::Stuck);
}

#[test]
fn landmarks_of_different_size_do_not_match() {
    let mut d = detector();
    let n = tau_frames() + 1;
    // Same place, but the region grew fourfold (the rover closed in on it).
    let verdicts = run(&mut d, n, |i| {
        let area = if i == n - 1 { 400 } else { 100 };
        (120.0, Some(40), vec![rock(100.0, 100.0, area)])
    });
    let last = verdicts.last().unwrap();
    assert_eq!(last.kind, VerdictKind::Moving);
    assert_eq!(last.evidence.landmarks_matched, 0);
    assert_eq!(last.evidence.median_motion_px, None);
}

#[test]
fn matching_is_one_to_one_and_nearest_first() {
    let mut d = detector();
    let n = tau_frames() + 1;
    // Two rocks 6 px apart both move 1 px right: each pairs with its own former self.
    let verdicts = run(&mut d, n, |i| {
        let dx = if i == n - 1 { 1.0 } else { 0.0 };
        (
            120.0,
            Some(40),
            vec![rock(100.0 + dx, 100.0, 50), rock(106.0 + dx, 100.0, 50)],
        )
    });
    let last = verdicts.last().unwrap();
    assert_eq!(last.evidence.landmarks_matched, 2);
    assert_eq!(last.evidence.max_motion_px, Some(1.0));
    assert_eq!(last.kind, VerdictKind::Stuck);
}

#[test]
fn keeps_only_the_largest_landmarks() {
    let params = DetectorParams {
        max_landmarks: 2,
        ..DetectorParams::default()
    };
    let mut d = ImmobilityDetector::new(params).unwrap();
    // The third, smallest rock jumps about: it is not among the two kept.
    let verdicts = run(&mut d, 70, |i| {
        let l = vec![
            rock(10.0 + (i % 7) as f64 * 20.0, 60.0, 30),
            rock(100.0, 100.0, 300),
            rock(50.0, 120.0, 200),
        ];
        (120.0, Some(40), l)
    });
    let last = verdicts.last().unwrap();
    assert_eq!(last.kind, VerdictKind::Stuck, "{last:?}");
    assert_eq!(last.evidence.landmarks_current, 2);
}

#[test]
fn require_landmarks_refuses_a_bare_horizon() {
    let strict = DetectorParams {
        require_landmarks: true,
        ..DetectorParams::default()
    };
    let mut d = ImmobilityDetector::new(strict).unwrap();
    let verdicts = run(&mut d, 60, |_| (120.0, Some(40), vec![]));
    let last = verdicts.last().unwrap();
    assert_eq!(last.kind, VerdictKind::Unknown);
    assert_eq!(last.unknown_reason, Some(UnknownReason::NoLandmarks));
    // The thesis's default judges by the horizon alone.
    let mut d = detector();
    let verdicts = run(&mut d, 60, |_| (120.0, Some(40), vec![]));
    assert_eq!(verdicts.last().unwrap().kind, VerdictKind::Stuck);
}

#[test]
fn reset_forgets_the_reference() {
    let mut d = detector();
    let verdicts = run(&mut d, 60, |_| (120.0, Some(40), rocks()));
    assert_eq!(verdicts.last().unwrap().kind, VerdictKind::Stuck);
    assert!(d.stored() > 0);
    d.reset();
    assert_eq!(d.stored(), 0);
    // A new time base is allowed after a reset, and tau must pass again.
    let verdicts = run(&mut d, 60, |_| (120.0, Some(40), rocks()));
    assert!(
        verdicts[..tau_frames()]
            .iter()
            .all(|v| v.unknown_reason == Some(UnknownReason::NoReference))
    );
    assert!(
        verdicts[tau_frames()..]
            .iter()
            .all(|v| v.kind == VerdictKind::Stuck)
    );
}

#[test]
fn reference_is_the_newest_frame_at_least_tau_old() {
    // A short history stores a frame only every tau / 3 s; the reference is still >= tau old.
    let params = DetectorParams {
        history_len: 4,
        ..DetectorParams::default()
    };
    let interval = params.tau / 3.0;
    let mut d = ImmobilityDetector::new(params).unwrap();
    let r = rocks();
    let mut t = 0.0;
    let mut seen = 0;
    for i in 0..400 {
        // Irregular frame times, with repeats.
        t += [0.0, 0.05, 0.13, 0.31][i % 4];
        let v = d.update(&features(t, 120.0, Some(40), &r)).unwrap();
        assert!(d.stored() <= 4);
        if let Some(age) = v.evidence.reference_age {
            seen += 1;
            assert!(age >= params.tau, "age {age}");
            assert!(age <= params.tau + interval + 0.31 + 1e-9, "age {age}");
            assert_eq!(v.kind, VerdictKind::Stuck);
        }
    }
    assert!(seen > 300);
}

#[test]
fn motion_in_metres_with_a_camera() {
    let cam = CameraModel::thesis(200, 150).unwrap();
    let params = DetectorParams {
        landmark_tolerance_px: 50.0,
        match_radius_px: 60.0,
        ..DetectorParams::default()
    };
    let mut d = ImmobilityDetector::with_camera(params, cam).unwrap();
    // A rock whose foot is 0.40 m ahead, then 0.35 m ahead: it moved 5 cm on the ground.
    let at = |x: f64| {
        let foot = cam.ground_to_pixel(Point2::new(x, 0.02)).unwrap();
        let mut r = rock(foot.x, foot.y - 3.0, 40);
        r.bbox.y1 = foot.y.round() as u32;
        // Put the foot exactly where the camera sees the ground point.
        r.centroid = (foot.x, f64::from(r.bbox.y1) - 3.0);
        (r, foot)
    };
    let (r0, _) = at(0.40);
    let (r1, _) = at(0.35);
    let n = tau_frames() + 1;
    let verdicts = run(&mut d, n, |i| {
        (120.0, Some(10), vec![if i == n - 1 { r1 } else { r0 }])
    });
    let last = verdicts.last().unwrap();
    let m = last.evidence.median_motion_m.unwrap();
    let expected = cam
        .ground_distance(
            (r0.centroid.0, f64::from(r0.bbox.y1)),
            (r1.centroid.0, f64::from(r1.bbox.y1)),
        )
        .unwrap();
    assert!((m - expected).abs() < 1e-12);
    assert!((m - 0.05).abs() < 0.01, "{m} m");
    assert!(last.evidence.median_motion_px.unwrap() > 5.0);
}

#[test]
fn bad_parameters_are_typed_errors() {
    let d = DetectorParams::default();
    let cases: Vec<(&str, DetectorParams)> = vec![
        ("tau", DetectorParams { tau: 0.0, ..d }),
        ("tau", DetectorParams { tau: -5.0, ..d }),
        ("tau", DetectorParams { tau: f64::NAN, ..d }),
        (
            "tau",
            DetectorParams {
                tau: f64::INFINITY,
                ..d
            },
        ),
        ("alpha", DetectorParams { alpha: -1.0, ..d }),
        (
            "alpha",
            DetectorParams {
                alpha: f64::NAN,
                ..d
            },
        ),
        (
            "horizon_tolerance_rows",
            DetectorParams {
                horizon_tolerance_rows: -0.5,
                ..d
            },
        ),
        (
            "landmark_tolerance_px",
            DetectorParams {
                landmark_tolerance_px: f64::INFINITY,
                ..d
            },
        ),
        (
            "match_radius_px",
            DetectorParams {
                match_radius_px: 0.0,
                ..d
            },
        ),
        (
            "min_area_ratio",
            DetectorParams {
                min_area_ratio: 1.5,
                ..d
            },
        ),
        (
            "min_area_ratio",
            DetectorParams {
                min_area_ratio: f64::NAN,
                ..d
            },
        ),
        (
            "min_landmark_contrast",
            DetectorParams {
                min_landmark_contrast: -0.1,
                ..d
            },
        ),
        (
            "min_landmark_contrast",
            DetectorParams {
                min_landmark_contrast: f64::NAN,
                ..d
            },
        ),
        (
            "min_landmark_contrast",
            DetectorParams {
                min_landmark_contrast: 1.5,
                ..d
            },
        ),
        (
            "max_landmarks",
            DetectorParams {
                max_landmarks: 0,
                ..d
            },
        ),
        (
            "max_landmarks",
            DetectorParams {
                max_landmarks: 65,
                ..d
            },
        ),
        (
            "history_len",
            DetectorParams {
                history_len: 1,
                ..d
            },
        ),
        (
            "history_len",
            DetectorParams {
                history_len: 1 << 20,
                ..d
            },
        ),
    ];
    for (field, params) in cases {
        let e = ImmobilityDetector::new(params).unwrap_err();
        assert!(
            matches!(e, Error::Param { name, .. } if name == field),
            "{field}: {e}"
        );
        assert!(e.to_string().contains(field), "{e}");
        let cam = CameraModel::thesis(200, 150).unwrap();
        assert!(ImmobilityDetector::with_camera(params, cam).is_err());
    }
}

#[test]
fn bad_timestamps_are_typed_errors_and_change_nothing() {
    let mut d = detector();
    let r = rocks();
    let verdicts = run(&mut d, 60, |_| (120.0, Some(40), r.clone()));
    assert_eq!(verdicts.last().unwrap().kind, VerdictKind::Stuck);
    let stored = d.stored();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 5.8] {
        let e = d.update(&features(bad, 120.0, Some(40), &r)).unwrap_err();
        assert!(matches!(e, Error::Timestamp { .. }), "{bad}: {e}");
    }
    // Bad features, too.
    let e = d
        .update(&features(6.0, f64::NAN, Some(40), &r))
        .unwrap_err();
    assert!(matches!(e, Error::Param { .. }), "{e}");
    let mut nan_rock = rocks();
    nan_rock[1].centroid.0 = f64::NAN;
    let e = d
        .update(&features(6.0, 120.0, Some(40), &nan_rock))
        .unwrap_err();
    assert!(
        matches!(
            e,
            Error::Param {
                name: "landmarks.centroid",
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(d.stored(), stored);
    // The same timestamp again is fine, and the verdict is unchanged.
    let v = d.update(&features(5.9, 120.0, Some(40), &r)).unwrap();
    assert_eq!(v.kind, VerdictKind::Stuck);
}

#[test]
fn verdict_new_has_no_evidence() {
    let v = Verdict::new(VerdictKind::Stuck, 3.5);
    assert_eq!(
        (v.kind, v.timestamp, v.unknown_reason),
        (VerdictKind::Stuck, 3.5, None)
    );
    assert_eq!(v.evidence.reference_age, None);
    assert_eq!(v.evidence.first_failed(), None);
}

// ---- Synthetic frames through the whole pipeline -------------------------------------------

/// Renders `n` frames at 10 fps with `offset(t)` metres travelled and `gain(t)` lighting,
/// processes them and returns the verdicts.
fn pipeline_run(
    params: SceneParams,
    n: usize,
    offset: impl Fn(f64) -> f64,
    gain: impl Fn(f64) -> f64,
) -> Vec<Verdict> {
    pipeline_run_with(DetectorParams::default(), params, n, offset, gain)
}

/// [`pipeline_run`] with other detector parameters.
fn pipeline_run_with(
    detector: DetectorParams,
    params: SceneParams,
    n: usize,
    offset: impl Fn(f64) -> f64,
    gain: impl Fn(f64) -> f64,
) -> Vec<Verdict> {
    let mut scene = Scene::new(params).unwrap();
    let mut pipeline = Pipeline::new(PipelineParams {
        camera: Some(*scene.camera()),
        detector,
        ..PipelineParams::default()
    })
    .unwrap();
    let mut frame = GrayImage::new(params.width, params.height).unwrap();
    (0..n)
        .map(|i| {
            let t = i as f64 / FPS;
            scene.set_gain(gain(t)).unwrap();
            scene.render(offset(t), i as u64, &mut frame).unwrap();
            pipeline.process(frame.view(), t).unwrap().verdict
        })
        .collect()
}

#[test]
fn synthetic_drive_reads_moving() {
    for seed in [1, 2, 3] {
        let scene = SceneParams {
            seed,
            ..SceneParams::default()
        };
        // 24 cm/s: the rocks slide a few pixels a frame.
        let verdicts = pipeline_run(scene, 120, |t| 0.24 * t, |_| 1.0);
        for v in &verdicts[tau_frames()..] {
            assert_eq!(
                v.kind,
                VerdictKind::Moving,
                "seed {seed}, t = {}: {v:?}",
                v.timestamp
            );
        }
    }
}

/// The thesis's detector (every landmark must find its partner): Stuck exactly from `tau` after
/// the stop.
#[test]
fn synthetic_stop_is_stuck_after_tau_and_not_before() {
    synthetic_stop_checks(DetectorParams::thesis(), 0.0);
}

/// The defaults tolerate two landmarks without a partner. Then the last frame before the stop
/// may already serve as the reference: in its frame interval the rover moved 2.4 cm, which
/// shifts the matched rocks by less than the 2 px tolerance, and the landmark that left the
/// view is forgiven. So Stuck may come one frame (0.1 s) before `tau` after the stop, never
/// earlier, and holds from `tau` on.
#[test]
fn synthetic_stop_with_the_defaults_is_stuck_from_tau_less_one_frame() {
    synthetic_stop_checks(DetectorParams::default(), 1.0 / FPS);
}

fn synthetic_stop_checks(detector: DetectorParams, early_s: f64) {
    for seed in [1, 4] {
        let scene = SceneParams {
            seed,
            ..SceneParams::default()
        };
        let onset = 6.0;
        let verdicts = pipeline_run_with(detector, scene, 150, |t| 0.24 * t.min(onset), |_| 1.0);
        for v in &verdicts {
            let t = v.timestamp;
            if t < onset + 5.0 - early_s - 1e-9 {
                assert_ne!(
                    v.kind,
                    VerdictKind::Stuck,
                    "seed {seed}: stuck too early at {t}: {v:?}"
                );
            } else if t >= onset + 5.0 - 1e-9 {
                assert_eq!(
                    v.kind,
                    VerdictKind::Stuck,
                    "seed {seed}: not stuck at {t}: {v:?}"
                );
            }
        }
    }
}

#[test]
fn synthetic_featureless_is_never_stuck() {
    let scene = SceneParams::featureless(200, 150);
    let frozen = pipeline_run(scene, 80, |_| 0.0, |_| 1.0);
    for v in &frozen[tau_frames()..] {
        assert_eq!(v.kind, VerdictKind::Unknown, "{v:?}");
        assert_eq!(v.unknown_reason, Some(UnknownReason::Featureless));
    }
    let driving = pipeline_run(scene, 80, |t| 0.24 * t, |_| 1.0);
    assert!(driving.iter().all(|v| v.kind != VerdictKind::Stuck));
}

#[test]
fn synthetic_lighting_change_within_alpha_stays_stuck() {
    // A frozen scene whose light rises 1% at t = 7 s: A_g moves about 1.4 grey levels.
    let verdicts = pipeline_run(
        SceneParams::default(),
        130,
        |_| 0.0,
        |t| if t < 7.0 { 1.0 } else { 1.01 },
    );
    for v in &verdicts[tau_frames()..] {
        assert_eq!(v.kind, VerdictKind::Stuck, "t = {}: {v:?}", v.timestamp);
    }
}

#[test]
fn synthetic_large_lighting_change_reads_moving_until_tau_passes() {
    // Documented behaviour: a 15% brighter scene changes A_g far beyond alpha, which criterion 1
    // reads as motion, until the reference is lit the same way again.
    let change = 7.0;
    let verdicts = pipeline_run(
        SceneParams::default(),
        150,
        |_| 0.0,
        |t| if t < change { 1.0 } else { 1.15 },
    );
    for v in &verdicts[tau_frames()..] {
        let t = v.timestamp;
        if t < change - 1e-9 || t >= change + 5.0 - 1e-9 {
            assert_eq!(v.kind, VerdictKind::Stuck, "t = {t}: {v:?}");
        } else {
            assert_eq!(v.kind, VerdictKind::Moving, "t = {t}: {v:?}");
            assert_eq!(v.evidence.first_failed(), Some(Criterion::Ground));
        }
    }
}

// ---- No panics on arbitrary input ----------------------------------------------------------

fn any_region() -> impl Strategy<Value = Region> {
    (
        0u64..500,
        (0u32..300, 0u32..300, 0u32..300, 0u32..300),
        (
            prop_oneof![-1e3f64..1e3, Just(f64::NAN), Just(f64::INFINITY)],
            -1e3f64..1e3,
        ),
    )
        .prop_map(|(area, (x0, y0, x1, y1), centroid)| Region {
            area,
            bbox: BBox { x0, y0, x1, y1 },
            centroid,
            mean: 50.0,
        })
}

fn any_frame() -> impl Strategy<Value = (f64, f64, f64, Option<usize>, Vec<Region>)> {
    (
        prop_oneof![8 => 0.0f64..2.0, 1 => -1.0f64..0.0, 1 => Just(f64::NAN)],
        prop_oneof![9 => 0.0f64..=255.0, 1 => -10.0f64..300.0],
        0.0f64..50.0,
        proptest::option::of(0usize..300),
        proptest::collection::vec(any_region(), 0..24),
    )
}

fn any_params() -> impl Strategy<Value = DetectorParams> {
    (
        0.05f64..3.0,
        0.0f64..5.0,
        0.0f64..5.0,
        0.0f64..20.0,
        0.1f64..40.0,
        0.0f64..=1.0,
    )
        .prop_flat_map(|(tau, alpha, h, l, r, a)| {
            (
                0u64..50,
                1usize..=64,
                0usize..4,
                any::<bool>(),
                2usize..16,
                0.0f64..=1.0,
            )
                .prop_map(
                    move |(min_area, max_l, unmatched, require, history, contrast)| {
                        DetectorParams {
                            tau,
                            alpha,
                            horizon_tolerance_rows: h,
                            landmark_tolerance_px: l,
                            match_radius_px: r,
                            min_area_ratio: a,
                            min_landmark_area: min_area,
                            max_landmarks: max_l,
                            min_landmark_contrast: contrast,
                            max_unmatched_landmarks: unmatched,
                            require_landmarks: require,
                            history_len: history,
                        }
                    },
                )
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn arbitrary_feature_sequences_never_panic(
        params in any_params(),
        frames in proptest::collection::vec(any_frame(), 1..60),
        with_camera in any::<bool>(),
    ) {
        let mut d = if with_camera {
            ImmobilityDetector::with_camera(params, CameraModel::thesis(200, 150).unwrap()).unwrap()
        } else {
            ImmobilityDetector::new(params).unwrap()
        };
        let mut t = 0.0;
        for (dt, mean, std, horizon, landmarks) in frames {
            let ts = t + dt;
            let result = d.update(&FrameFeatures {
                timestamp: ts,
                signature: GroundSignature { mean, std, count: 100 },
                horizon,
                landmarks: &landmarks,
            });
            match result {
                Ok(v) => {
                    t = ts;
                    prop_assert_eq!(v.timestamp, ts);
                    prop_assert_eq!(v.kind == VerdictKind::Unknown, v.unknown_reason.is_some());
                    let failed = v.evidence.first_failed().is_some();
                    prop_assert_eq!(v.kind == VerdictKind::Moving, failed);
                    if v.kind == VerdictKind::Stuck {
                        prop_assert!(v.evidence.reference_age.unwrap() >= params.tau);
                    }
                    prop_assert!(v.evidence.landmarks_matched <= v.evidence.landmarks_current);
                    prop_assert!(v.evidence.landmarks_current <= params.max_landmarks);
                    prop_assert!(d.stored() <= params.history_len);
                }
                Err(Error::Timestamp { .. }) => prop_assert!(dt.is_nan() || dt < 0.0),
                Err(Error::Param { .. }) => {}
                Err(e) => prop_assert!(false, "unexpected error {e}"),
            }
        }
    }
}

#[test]
fn synthetic_creep_is_measured_in_metres() {
    // 1 cm/s: over tau = 5 s the rover creeps 5 cm, a few pixels, so landmarks still match.
    let verdicts = pipeline_run(SceneParams::default(), 100, |t| 0.01 * t, |_| 1.0);
    let mut measured = Vec::new();
    for v in &verdicts[tau_frames()..] {
        assert_eq!(v.kind, VerdictKind::Moving, "t = {}: {v:?}", v.timestamp);
        if let Some(m) = v.evidence.median_motion_m {
            measured.push(m);
        }
    }
    assert!(measured.len() > 40, "{} frames measured", measured.len());
    measured.sort_by(f64::total_cmp);
    let median = measured[measured.len() / 2];
    assert!(
        (median - 0.05).abs() < 0.015,
        "median ground motion {median} m"
    );
}

// ---- The landmark criterion against the old all-pairs matching ------------------------------

/// A frame's kept landmarks as the detector picks them: at least `min_landmark_area` pixels,
/// not faint, the `max_landmarks` largest (ties: the earlier region first).
fn kept_landmarks(p: &DetectorParams, sig: GroundSignature, regions: &[Region]) -> Vec<Region> {
    let faint_above = if sig.count > 0 && p.min_landmark_contrast > 0.0 {
        (1.0 - p.min_landmark_contrast) * sig.mean
    } else {
        f64::INFINITY
    };
    let mut kept: Vec<Region> = regions
        .iter()
        .filter(|r| r.area >= p.min_landmark_area && r.mean <= faint_above)
        .copied()
        .collect();
    kept.sort_by_key(|r| std::cmp::Reverse(r.area));
    kept.truncate(p.max_landmarks);
    kept
}

/// What criterion 3 gives, by the matching the detector used before it swept x-ordered
/// landmarks: every pair of kept landmarks (in area order) through `hypot`, the pairs sorted by
/// `(distance, current index, reference index)`, one greedy pass; then the motion statistics.
#[derive(Debug, PartialEq)]
struct LandmarkEvidence {
    current: usize,
    reference: usize,
    matched: usize,
    max_px: Option<u64>,
    median_px: Option<u64>,
    median_m: Option<u64>,
    check: Check,
}

fn median_bits(mut values: Vec<f64>) -> Option<u64> {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(values[n / 2].to_bits()),
        _ => Some(((values[n / 2 - 1] + values[n / 2]) / 2.0).to_bits()),
    }
}

fn old_landmark_evidence(
    p: &DetectorParams,
    camera: Option<&CameraModel>,
    current: &[Region],
    reference: &[Region],
) -> LandmarkEvidence {
    let mut pairs = Vec::new();
    for (i, a) in current.iter().enumerate() {
        for (j, b) in reference.iter().enumerate() {
            let (small, large) = (a.area.min(b.area), a.area.max(b.area));
            let ratio = if large == 0 {
                1.0
            } else {
                small as f64 / large as f64
            };
            if ratio < p.min_area_ratio {
                continue;
            }
            let d = (a.centroid.0 - b.centroid.0).hypot(a.centroid.1 - b.centroid.1);
            if d <= p.match_radius_px {
                pairs.push((d, i, j));
            }
        }
    }
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    let (mut used_cur, mut used_ref) = (vec![false; current.len()], vec![false; reference.len()]);
    let (mut px, mut m) = (Vec::new(), Vec::new());
    for (d, i, j) in pairs {
        if used_cur[i] || used_ref[j] {
            continue;
        }
        used_cur[i] = true;
        used_ref[j] = true;
        px.push(d);
        let foot = |r: &Region| (r.centroid.0, f64::from(r.bbox.y1));
        if let Some(metres) =
            camera.and_then(|cam| cam.ground_distance(foot(&current[i]), foot(&reference[j])))
        {
            m.push(metres);
        }
    }
    let matched = px.len();
    let max_px = px.iter().copied().reduce(f64::max);
    let unmatched = current.len() + reference.len() - 2 * matched;
    let check = if current.is_empty() && reference.is_empty() {
        Check::Skipped
    } else if matched > 0
        && unmatched <= p.max_unmatched_landmarks
        && max_px.is_some_and(|d| d <= p.landmark_tolerance_px)
    {
        Check::Held
    } else {
        Check::Failed
    };
    LandmarkEvidence {
        current: current.len(),
        reference: reference.len(),
        matched,
        max_px: max_px.map(f64::to_bits),
        median_px: median_bits(px),
        median_m: median_bits(m),
        check,
    }
}

/// A landmark region on a grid of quarter pixels (distances tie and land on the radius) in a
/// field of `w` x `h` pixels, of 0 to 39 pixels (some too small), dark or faint against a
/// ground mean of 120.
fn grid_region((w, h): (u32, u32)) -> impl Strategy<Value = Region> {
    (0..w * 4, 0..h * 4, 0u64..40, prop::bool::weighted(0.15))
        .prop_map(|(x, y, area, faint)| grid_region_at(x, y, area, faint))
}

fn grid_region_at(x: u32, y: u32, area: u64, faint: bool) -> Region {
    Region {
        area,
        bbox: BBox {
            x0: x / 4,
            y0: y / 4,
            x1: x / 4 + 2,
            y1: y / 4 + 3,
        },
        centroid: (f64::from(x) * 0.25, f64::from(y) * 0.25),
        mean: if faint { 100.0 } else { 40.0 },
    }
}

/// The next frame of a slow scene: each region moved by up to a pixel in quarters (or not),
/// grown or shrunk by a pixel or two, some dropped, some new ones, in another order.
fn next_frame(previous: Vec<Region>, field: (u32, u32)) -> impl Strategy<Value = Vec<Region>> {
    let n = previous.len();
    (
        proptest::collection::vec((-4i32..=4, -4i32..=4, -2i64..=2, 0u8..10), n),
        proptest::collection::vec(grid_region(field), 0..4),
        any::<u64>(),
    )
        .prop_map(move |(moves, new, shuffle)| {
            let mut out: Vec<Region> = previous
                .iter()
                .zip(moves)
                .filter(|(_, (_, _, _, drop))| *drop != 0)
                .map(|(r, (dx, dy, da, _))| {
                    let x = ((r.centroid.0 * 4.0) as i32 + dx).max(0) as u32;
                    let y = ((r.centroid.1 * 4.0) as i32 + dy).max(0) as u32;
                    let area = (r.area as i64 + da).max(0) as u64;
                    grid_region_at(x, y, area, r.mean > 90.0)
                })
                .chain(new)
                .collect();
            let mut state = shuffle | 1;
            for k in (1..out.len()).rev() {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                out.swap(k, (state % (k as u64 + 1)) as usize);
            }
            out
        })
}

/// A drive of 2 to 6 frames: the first from scratch (0 to 80 regions: often more than 16,
/// sometimes more than 64), each next one from the one before; the landmarks spread over a
/// 200x150 frame or crowded into 40x30 pixels (many pairs tie on the distance).
fn slow_scene() -> impl Strategy<Value = Vec<Vec<Region>>> {
    let field = prop_oneof![Just((200u32, 150u32)), Just((40, 30))];
    field.prop_flat_map(|field| {
        (
            proptest::collection::vec(grid_region(field), 0..80),
            2usize..6,
        )
            .prop_flat_map(move |(first, n)| {
                let mut frames = Just(vec![first]).boxed();
                for _ in 1..n {
                    frames = frames
                        .prop_flat_map(move |frames: Vec<Vec<Region>>| {
                            let last = frames.last().cloned().unwrap_or_default();
                            next_frame(last, field).prop_map(move |next| {
                                let mut all = frames.clone();
                                all.push(next);
                                all
                            })
                        })
                        .boxed();
                }
                frames
            })
    })
}

fn matching_params() -> impl Strategy<Value = DetectorParams> {
    (
        prop_oneof![
            Just(12.0f64),
            Just(5.0),
            Just(1.0),
            Just(0.25),
            Just(40.0),
            0.1f64..30.0
        ],
        prop_oneof![Just(0.5f64), Just(0.0), Just(0.9), Just(1.0)],
        prop_oneof![Just(16usize), Just(64), 1usize..=64],
        (prop_oneof![Just(2.0f64), Just(0.5), Just(0.0)], 0usize..3),
        (
            prop_oneof![Just(10u64), Just(0)],
            prop_oneof![Just(0.25f64), Just(0.0)],
        ),
    )
        .prop_map(
            |(radius, ratio, max_landmarks, (tolerance, unmatched), (min_area, contrast))| {
                DetectorParams {
                    tau: 1.0,
                    history_len: 2,
                    match_radius_px: radius,
                    min_area_ratio: ratio,
                    max_landmarks,
                    landmark_tolerance_px: tolerance,
                    max_unmatched_landmarks: unmatched,
                    min_landmark_area: min_area,
                    min_landmark_contrast: contrast,
                    ..DetectorParams::default()
                }
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Every verdict's landmark evidence, bit for bit, is what the old all-pairs matching gave
    /// (each frame judged against the one before: tau 1 s, frames 1 s apart).
    #[test]
    fn landmark_evidence_equals_the_all_pairs_matching(
        params in matching_params(),
        frames in slow_scene(),
        with_camera in any::<bool>(),
    ) {
        let cam = CameraModel::thesis(200, 150).unwrap();
        let camera = with_camera.then_some(&cam);
        let mut d = match camera {
            Some(cam) => ImmobilityDetector::with_camera(params, *cam).unwrap(),
            None => ImmobilityDetector::new(params).unwrap(),
        };
        for (k, regions) in frames.iter().enumerate() {
            let v = d.update(&features(k as f64, 120.0, Some(20), regions)).unwrap();
            if k == 0 {
                prop_assert_eq!(v.unknown_reason, Some(UnknownReason::NoReference));
                continue;
            }
            let current = kept_landmarks(&params, sig(120.0), regions);
            let reference = kept_landmarks(&params, sig(120.0), &frames[k - 1]);
            let expected = old_landmark_evidence(&params, camera, &current, &reference);
            let ev = v.evidence;
            let got = LandmarkEvidence {
                current: ev.landmarks_current,
                reference: ev.landmarks_reference,
                matched: ev.landmarks_matched,
                max_px: ev.max_motion_px.map(f64::to_bits),
                median_px: ev.median_motion_px.map(f64::to_bits),
                median_m: ev.median_motion_m.map(f64::to_bits),
                check: ev.landmarks,
            };
            prop_assert_eq!(got, expected, "frame {}", k);
            // Ground and horizon hold, so the landmarks decide.
            let kind = if ev.landmarks == Check::Failed {
                VerdictKind::Moving
            } else {
                VerdictKind::Stuck
            };
            prop_assert_eq!(v.kind, kind);
        }
    }
}
