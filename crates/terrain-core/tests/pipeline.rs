//! The pipeline on synthetic terrain: its report equals the kernels run one by one, its
//! buffers follow size changes, optional outputs appear only when asked for, and the verdicts
//! of a moving and a frozen rover come out right.

use proptest::prelude::*;
use terrain_core::denoise::{Denoise, DenoiseParams, denoise_image};
use terrain_core::frame::GrayImage;
use terrain_core::ground::ground_signature;
use terrain_core::horizon::find_horizon;
use terrain_core::landmarks::{landmark_display_image, landmark_mask_image};
use terrain_core::motion::VerdictKind;
use terrain_core::pipeline::{FrameReport, Pipeline, PipelineParams};
use terrain_core::regions::label_components;
use terrain_core::synth::{Scene, SceneParams};

fn frame(w: usize, h: usize, seed: u64, offset: f64) -> GrayImage {
    let scene = Scene::new(SceneParams {
        seed,
        ..SceneParams::new(w, h)
    })
    .unwrap();
    scene.render_image(offset, seed ^ 0x55).unwrap()
}

/// Runs the stages one by one and checks the pipeline's report and images against them.
fn check_against_kernels(p: &Pipeline, img: &GrayImage, report: &FrameReport) {
    let params = p.params();
    let view = img.view();
    let sig = ground_signature(view, &params.ground).unwrap();
    assert_eq!(report.signature, sig);
    let horizon = find_horizon(view, &sig, &params.horizon).unwrap();
    assert_eq!(report.horizon, horizon);
    let row = horizon.map(|h| h.row);
    let (mask, n) = landmark_mask_image(view, &sig, row, &params.landmarks).unwrap();
    assert_eq!(report.landmark_pixels, n);
    assert_eq!(p.landmark_mask(), Some(&mask));
    let (regions, labels) = label_components(mask.view(), view, &params.regions).unwrap();
    assert_eq!(report.regions, regions);
    if params.label_image {
        assert_eq!(p.label_image(), Some(&labels));
    } else {
        assert_eq!(p.label_image(), None);
    }
    let (display, _) = landmark_display_image(view, &sig, row, &params.landmarks).unwrap();
    if params.display_image {
        assert_eq!(p.display_image(), Some(&display));
    } else {
        assert_eq!(p.display_image(), None);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn pipeline_equals_the_kernels(
        sizes in proptest::collection::vec((8usize..=240, 8usize..=180), 1..4),
        seed: u64, labels: bool, display: bool,
    ) {
        let params = PipelineParams { label_image: labels, display_image: display,
                                      ..PipelineParams::default() };
        let mut p = Pipeline::new(params).unwrap();
        // Frames of changing sizes through one pipeline.
        for (i, &(w, h)) in sizes.iter().enumerate() {
            let img = frame(w, h, seed.wrapping_add(i as u64), 0.0);
            let report = p.process(img.view(), i as f64).unwrap().clone();
            prop_assert_eq!(report.timestamp, i as f64);
            check_against_kernels(&p, &img, &report);
        }
    }
}

#[test]
fn synthetic_terrain_has_a_horizon_and_rocks() {
    let img = frame(200, 150, 3, 0.0);
    let mut p = Pipeline::new(PipelineParams::default()).unwrap();
    let report = p.process(img.view(), 0.0).unwrap();
    let row = report
        .horizon
        .expect("the synthetic backdrop is darker than the ground")
        .row;
    assert!((38..=42).contains(&row), "horizon at {row}");
    assert!(!report.regions.is_empty());
    assert!(report.regions.iter().all(|r| r.bbox.y0 as usize > row));
}

/// Feeds `frames` frames at 10 fps; `offset(i)` is the distance travelled at frame `i`.
fn run(frames: usize, offset: impl Fn(usize) -> f64) -> Vec<(f64, VerdictKind)> {
    let scene = Scene::new(SceneParams::default()).unwrap();
    let mut img = GrayImage::new(200, 150).unwrap();
    let mut p = Pipeline::new(PipelineParams::default()).unwrap();
    (0..frames)
        .map(|i| {
            scene.render(offset(i), i as u64, &mut img).unwrap();
            let t = i as f64 / 10.0;
            (t, p.process(img.view(), t).unwrap().verdict.kind)
        })
        .collect()
}

#[test]
fn frozen_rover_is_stuck_after_tau_and_not_before() {
    let tau = PipelineParams::default().detector.tau;
    let verdicts = run(80, |_| 1.0);
    for &(t, kind) in &verdicts {
        if t < tau {
            assert_eq!(kind, VerdictKind::Unknown, "at {t} s");
        }
    }
    let late: Vec<_> = verdicts.iter().filter(|v| v.0 >= tau + 0.5).collect();
    assert!(late.iter().all(|v| v.1 == VerdictKind::Stuck), "{late:?}");
}

#[test]
fn moving_rover_is_moving_and_reset_forgets() {
    let verdicts = run(80, |i| 0.05 * i as f64);
    let late: Vec<_> = verdicts.iter().filter(|v| v.0 >= 5.5).collect();
    assert!(late.iter().all(|v| v.1 == VerdictKind::Moving), "{late:?}");

    let scene = Scene::new(SceneParams::default()).unwrap();
    let img = scene.render_image(0.0, 1).unwrap();
    let mut p = Pipeline::new(PipelineParams::default()).unwrap();
    for i in 0..70 {
        p.process(img.view(), i as f64 / 10.0).unwrap();
    }
    assert_eq!(p.report().unwrap().verdict.kind, VerdictKind::Stuck);
    p.reset_detector();
    assert_eq!(
        p.process(img.view(), 7.0).unwrap().verdict.kind,
        VerdictKind::Unknown
    );
}

/// `frame` with a deterministic +-`amp` pixel noise (a sensor in low light).
fn noisy(img: &GrayImage, amp: i32, seed: u64) -> GrayImage {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let raw = img
        .as_raw()
        .iter()
        .map(|&v| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let n = (state % (2 * amp as u64 + 1)) as i32 - amp;
            (v as i32 + n).clamp(0, 255) as u8
        })
        .collect();
    GrayImage::from_vec(img.width(), img.height(), raw).unwrap()
}

fn same_findings(a: &FrameReport, b: &FrameReport) {
    assert_eq!(a.signature, b.signature);
    assert_eq!(a.horizon, b.horizon);
    assert_eq!(a.landmark_pixels, b.landmark_pixels);
    assert_eq!(a.regions, b.regions);
    assert_eq!(a.verdict.kind, b.verdict.kind);
}

#[test]
fn a_denoised_frame_is_judged_as_the_filtered_frame_would_be() {
    let always = DenoiseParams {
        min_relative_std: 0.0,
        min_relative_noise: 0.0,
        ..DenoiseParams::default()
    };
    for filter in [
        Denoise::Box3,
        Denoise::Gauss3,
        Denoise::Median3,
        Denoise::Gauss5,
    ] {
        let mut on = Pipeline::new(PipelineParams {
            denoise: DenoiseParams { filter, ..always },
            ..PipelineParams::default()
        })
        .unwrap();
        let mut off = Pipeline::new(PipelineParams::default()).unwrap();
        for i in 0..4u64 {
            let raw = noisy(&frame(200, 150, 3, 0.03 * i as f64), 12, i);
            let filtered = denoise_image(raw.view(), filter).unwrap();
            let t = i as f64 * 0.5;
            let a = on.process(raw.view(), t).unwrap().clone();
            let b = off.process(filtered.view(), t).unwrap().clone();
            same_findings(&a, &b);
            // The landmark mask is the filtered frame's.
            assert_eq!(on.landmark_mask().unwrap(), off.landmark_mask().unwrap());
        }
    }
}

#[test]
fn the_default_rule_leaves_a_clean_frame_alone_and_filters_a_noisy_one() {
    let mut rule = Pipeline::new(PipelineParams {
        denoise: DenoiseParams::default(),
        ..PipelineParams::default()
    })
    .unwrap();
    let mut off = Pipeline::new(PipelineParams::default()).unwrap();
    // A clean synthetic frame: the rule does not filter it.
    let clean = frame(200, 150, 5, 0.0);
    let a = rule.process(clean.view(), 0.0).unwrap().clone();
    let b = off.process(clean.view(), 0.0).unwrap().clone();
    same_findings(&a, &b);
    // The same scene dimmed to a ground mean near 30 with +-12 of noise: filtered.
    let dim: Vec<u8> = clean.as_raw().iter().map(|&v| v / 6).collect();
    let dim = noisy(&GrayImage::from_vec(200, 150, dim).unwrap(), 12, 9);
    let a = rule.process(dim.view(), 1.0).unwrap().clone();
    let b = off.process(dim.view(), 1.0).unwrap().clone();
    assert_ne!(
        a.signature, b.signature,
        "a noisy dim frame must be filtered under the default rule"
    );
    let filtered = denoise_image(dim.view(), Denoise::Box3).unwrap();
    let mut fresh = Pipeline::new(PipelineParams::default()).unwrap();
    fresh.process(clean.view(), 0.0).unwrap();
    let c = fresh.process(filtered.view(), 1.0).unwrap().clone();
    same_findings(&a, &c);
}
