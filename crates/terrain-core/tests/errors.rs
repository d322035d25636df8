//! Bad input gives a typed error with a message, never a panic.

use proptest::prelude::*;
use terrain_core::convert::{PixelFormat, resize_area, to_gray, to_gray_image};
use terrain_core::frame::{GrayImage, GrayView, LabelImage};
use terrain_core::ground::{GroundParams, GroundSignature, GroundWindow, ground_signature};
use terrain_core::horizon::{HorizonCriterion, HorizonParams, find_horizon, horizon_display};
use terrain_core::landmarks::{LandmarkParams, landmark_display, landmark_mask};
use terrain_core::motion::DetectorParams;
use terrain_core::pipeline::{Pipeline, PipelineParams};
use terrain_core::regions::{RegionParams, RegionScratch, connected_components, grow_regions};
use terrain_core::{Error, FrameError};

fn param_name(e: Error) -> &'static str {
    match e {
        Error::Param { name, .. } => name,
        other => panic!("expected a parameter error, got {other:?}"),
    }
}

#[test]
fn bad_views() {
    let data = [0u8; 12];
    assert!(matches!(
        GrayView::new(&data, 0, 3, 4),
        Err(FrameError::Empty { .. })
    ));
    assert!(matches!(
        GrayView::new(&data, 3, 0, 4),
        Err(FrameError::Empty { .. })
    ));
    assert!(matches!(
        GrayView::new(&data, 4, 2, 3),
        Err(FrameError::StrideTooSmall {
            stride: 3,
            width: 4
        })
    ));
    // (3 - 1) * 5 + 3 = 13 > 12.
    assert_eq!(
        GrayView::new(&data, 3, 3, 5),
        Err(FrameError::BufferTooShort {
            len: 12,
            needed: 13,
            width: 3,
            height: 3,
            stride: 5
        })
    );
    // Exactly enough: the last row needs no padding.
    assert!(GrayView::new(&data, 2, 3, 5).is_ok());
    assert!(matches!(
        GrayView::new(&data, 2, usize::MAX, usize::MAX / 2),
        Err(FrameError::TooLarge { .. })
    ));
    let view = GrayView::new(&data, 3, 3, 4).unwrap();
    assert!(view.sub_view(1, 1, 3, 1).is_err());
    assert!(view.sub_view(0, 0, 0, 1).is_err());
    assert!(view.sub_view(usize::MAX, 0, 1, 1).is_err());
    assert_eq!(view.get_row(3), None);
    assert_eq!(view.get(3, 0), None);
    assert!(GrayImage::new(0, 4).is_err());
    assert!(GrayImage::from_vec(2, 2, vec![0; 3]).is_err());
    assert!(LabelImage::new(4, 0).is_err());
    let msg = GrayView::new(&data, 4, 2, 3).unwrap_err().to_string();
    assert!(msg.contains("stride 3") && msg.contains("width 4"), "{msg}");
}

#[test]
fn bad_conversions() {
    let src = [0u8; 64];
    let mut dst = GrayImage::new(3, 2).unwrap();
    let e = to_gray(&src, 3, 2, 6, PixelFormat::Yuyv, &mut dst).unwrap_err();
    assert!(e.to_string().contains("even width"), "{e}");
    let e = to_gray(&src, 3, 2, 8, PixelFormat::Rgb8, &mut dst).unwrap_err();
    assert!(e.to_string().contains("stride 8"), "{e}");
    assert!(matches!(
        to_gray(&src, 3, 40, 9, PixelFormat::Rgb8, &mut dst),
        Err(Error::Frame(FrameError::BufferTooShort { .. }))
    ));
    assert!(matches!(
        to_gray(&src, 4, 2, 12, PixelFormat::Rgb8, &mut dst),
        Err(Error::Frame(FrameError::SizeMismatch { .. }))
    ));
    assert!(to_gray_image(&src, 0, 2, 0, PixelFormat::Rgba8).is_err());
    assert!(to_gray_image(&src, usize::MAX, 1, usize::MAX, PixelFormat::Rgba8).is_err());
    let mut big = GrayImage::new(3, 3).unwrap();
    let view = GrayView::packed(&src, 8, 8).unwrap();
    assert!(resize_area(view, &mut big).is_ok());
}

#[test]
fn bad_ground_and_horizon_params() {
    let img = GrayImage::filled(4, 6, 100).unwrap();
    let v = img.view();
    let zero = GroundParams {
        window: GroundWindow::BottomRows(0),
    };
    assert_eq!(
        param_name(ground_signature(v, &zero).unwrap_err()),
        "ground rows"
    );
    let tall = GroundParams {
        window: GroundWindow::BottomRows(7),
    };
    assert_eq!(
        param_name(ground_signature(v, &tall).unwrap_err()),
        "ground rows"
    );
    let div = GroundParams {
        window: GroundWindow::BottomPart { divisor: 0 },
    };
    assert_eq!(
        param_name(ground_signature(v, &div).unwrap_err()),
        "ground divisor"
    );

    let sig = ground_signature(v, &GroundParams::default()).unwrap();
    for mu1 in [0.0, -0.5, 1.0001, f64::NAN, f64::INFINITY] {
        let p = HorizonParams {
            mu1,
            ..HorizonParams::default()
        };
        assert_eq!(param_name(find_horizon(v, &sig, &p).unwrap_err()), "mu1");
    }
    for mu2 in [0.0, 2.0, f64::NAN] {
        let p = HorizonParams {
            mu2,
            ..HorizonParams::default()
        };
        assert_eq!(param_name(find_horizon(v, &sig, &p).unwrap_err()), "mu2");
        let lp = LandmarkParams { mu2 };
        let mut mask = GrayImage::new(4, 6).unwrap();
        let e = landmark_mask(v, &sig, None, &lp, &mut mask).unwrap_err();
        assert_eq!(param_name(e), "mu2");
    }
    for k in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let p = HorizonParams {
            criterion: HorizonCriterion::Differs { k },
            ..HorizonParams::default()
        };
        let e = find_horizon(v, &sig, &p).unwrap_err();
        assert!(e.to_string().contains("`k`"), "{e}");
    }
    for (mean, std, name) in [
        (f64::NAN, 1.0, "A_g"),
        (-1.0, 1.0, "A_g"),
        (300.0, 1.0, "A_g"),
        (100.0, -1.0, "s_g"),
        (100.0, f64::INFINITY, "s_g"),
    ] {
        let bad = GroundSignature {
            mean,
            std,
            count: 1,
        };
        let e = find_horizon(v, &bad, &HorizonParams::default()).unwrap_err();
        assert_eq!(param_name(e), name);
    }
}

#[test]
fn bad_landmark_and_region_inputs() {
    let img = GrayImage::filled(4, 6, 100).unwrap();
    let v = img.view();
    let sig = ground_signature(v, &GroundParams::default()).unwrap();
    let lp = LandmarkParams::default();
    let mut small = GrayImage::new(4, 5).unwrap();
    assert!(matches!(
        landmark_mask(v, &sig, None, &lp, &mut small),
        Err(Error::Frame(FrameError::SizeMismatch { .. }))
    ));
    assert!(matches!(
        landmark_display(v, &sig, None, &lp, &mut small),
        Err(Error::Frame(FrameError::SizeMismatch { .. }))
    ));
    let mut mask = GrayImage::new(4, 6).unwrap();
    let e = landmark_mask(v, &sig, Some(6), &lp, &mut mask).unwrap_err();
    assert_eq!(param_name(e), "horizon");
    assert!(horizon_display(v, Some(6), &mut mask).is_err());

    let mut scratch = RegionScratch::default();
    let mut out = Vec::new();
    let rp = RegionParams::default();
    let other = GrayImage::new(5, 6).unwrap();
    assert!(matches!(
        connected_components(v, other.view(), &rp, &mut scratch, &mut out, None),
        Err(Error::Frame(FrameError::SizeMismatch { .. }))
    ));
    let mut labels = LabelImage::new(4, 5).unwrap();
    assert!(connected_components(v, v, &rp, &mut scratch, &mut out, Some(&mut labels)).is_err());
    assert!(grow_regions(v, 0, &rp, &mut scratch, &mut out, Some(&mut labels)).is_err());
    let e = grow_regions(v, 7, &rp, &mut scratch, &mut out, None).unwrap_err();
    assert_eq!(param_name(e), "first_row");
}

#[test]
fn bad_pipeline_params_and_timestamps() {
    let bad = PipelineParams {
        horizon: HorizonParams {
            mu1: 0.0,
            ..HorizonParams::default()
        },
        ..PipelineParams::default()
    };
    assert_eq!(param_name(Pipeline::new(bad).unwrap_err()), "mu1");
    let bad = PipelineParams {
        detector: DetectorParams {
            tau: 0.0,
            ..DetectorParams::default()
        },
        ..PipelineParams::default()
    };
    assert_eq!(param_name(Pipeline::new(bad).unwrap_err()), "tau");

    let img = GrayImage::filled(8, 6, 100).unwrap();
    let mut p = Pipeline::new(PipelineParams::default()).unwrap();
    p.process(img.view(), 1.0).unwrap();
    assert!(matches!(
        p.process(img.view(), f64::NAN),
        Err(Error::Timestamp { .. })
    ));
    assert!(p.report().is_none() && p.landmark_mask().is_none());
    let earlier = p.process(img.view(), 0.5).unwrap_err();
    assert!(matches!(earlier, Error::Timestamp { .. }));
    // The message says what to do about it.
    assert!(
        earlier.to_string().contains("reset the detector"),
        "{earlier}"
    );
    assert_eq!(p.process(img.view(), 1.0).unwrap().timestamp, 1.0);
    p.reset_detector();
    assert!(p.process(img.view(), 0.5).is_ok());
    assert!(p.report().is_some());
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(1.0),
        -2.0..2.0f64,
        -1e3..1e3f64,
        any::<f64>(),
    ]
}

fn view_parts() -> impl Strategy<Value = (Vec<u8>, usize, usize, usize)> {
    (
        proptest::collection::vec(any::<u8>(), 0..600),
        0usize..40,
        0usize..40,
        0usize..50,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Arbitrary buffers and sizes: conversions and resizes return, `Ok` or `Err`.
    #[test]
    fn arbitrary_conversions_never_panic(
        (data, w, h, stride) in view_parts(), dw in 0usize..30, dh in 0usize..30,
        format in 0usize..5,
    ) {
        let formats = [PixelFormat::Rgb8, PixelFormat::Bgr8, PixelFormat::Rgba8,
                       PixelFormat::Bgra8, PixelFormat::Yuyv];
        let _ = to_gray_image(&data, w, h, stride, formats[format]);
        if let Ok(mut dst) = GrayImage::new(dw, dh) {
            let _ = to_gray(&data, w, h, stride, formats[format], &mut dst);
            if let Ok(view) = GrayView::new(&data, w, h, stride) {
                let _ = resize_area(view, &mut dst);
                let _ = view.sub_view(dw / 2, dh / 2, dw, dh);
            }
        }
    }

    /// Arbitrary frames and stage parameters: every stage returns, `Ok` or `Err`.
    #[test]
    fn arbitrary_stage_params_never_panic(
        (data, w, h, stride) in view_parts(),
        (mu1, mu2, k) in (any_f64(), any_f64(), any_f64()),
        (mean, std) in (any_f64(), any_f64()),
        (rows, divisor, horizon, criterion) in
            (0usize..50, 0usize..8, proptest::option::of(0usize..50), any::<bool>()),
        (dw, dh) in (1usize..30, 1usize..30),
    ) {
        let Ok(view) = GrayView::new(&data, w, h, stride) else { return Ok(()) };
        let mut dst = GrayImage::new(dw, dh).unwrap();
        let window = if rows % 2 == 0 {
            GroundWindow::BottomRows(rows / 2)
        } else {
            GroundWindow::BottomPart { divisor }
        };
        let _ = ground_signature(view, &GroundParams { window });
        let sig = GroundSignature { mean, std, count: 1 };
        let hp = HorizonParams {
            mu1,
            mu2,
            criterion: if criterion { HorizonCriterion::Differs { k } } else { HorizonCriterion::Darker },
        };
        let _ = find_horizon(view, &sig, &hp);
        let _ = landmark_mask(view, &sig, horizon, &LandmarkParams { mu2 }, &mut dst);
        let _ = landmark_display(view, &sig, horizon, &LandmarkParams { mu2 }, &mut dst);
        let _ = horizon_display(view, horizon, &mut dst);
        let params = PipelineParams { horizon: hp, landmarks: LandmarkParams { mu2 },
                                      label_image: true, display_image: true,
                                      ..PipelineParams::default() };
        if let Ok(mut p) = Pipeline::new(params) {
            let _ = p.process(view, 0.0);
            let _ = p.process(view, 0.1);
        }
    }

    /// Arbitrary frames, region parameters and timestamps: regions and the pipeline return.
    #[test]
    fn arbitrary_regions_and_timestamps_never_panic(
        (data, w, h, stride) in view_parts(),
        (beta, min_area, first_row) in (any::<u8>(), 0u64..5, 0usize..50),
        (dw, dh) in (1usize..30, 1usize..30),
        (t0, t1) in (any_f64(), any_f64()),
    ) {
        let Ok(view) = GrayView::new(&data, w, h, stride) else { return Ok(()) };
        let dst = GrayImage::new(dw, dh).unwrap();
        let rp = RegionParams { beta, min_area };
        let mut scratch = RegionScratch::default();
        let mut out = Vec::new();
        let mut labels = LabelImage::new(dw, dh).unwrap();
        let _ = connected_components(view, dst.view(), &rp, &mut scratch, &mut out, Some(&mut labels));
        let _ = connected_components(view, view, &rp, &mut scratch, &mut out, None);
        let _ = grow_regions(view, first_row, &rp, &mut scratch, &mut out, Some(&mut labels));
        let _ = grow_regions(view, first_row, &rp, &mut scratch, &mut out, None);
        let mut p = Pipeline::new(PipelineParams { regions: rp, ..PipelineParams::default() })
            .unwrap();
        let _ = p.process(view, t0);
        let _ = p.process(view, t1);
        let _ = p.process(view, t0);
    }
}

#[test]
fn an_image_too_large_for_memory_is_an_error_not_an_abort() {
    use terrain_core::frame::{GrayImage, LabelImage};
    // 2^60 bytes: the size does not overflow, but no machine has the memory
    let (w, h) = (1usize << 30, 1usize << 30);
    assert!(matches!(
        GrayImage::new(w, h),
        Err(terrain_core::FrameError::TooLarge { .. })
    ));
    assert!(matches!(
        LabelImage::new(w, h),
        Err(terrain_core::FrameError::TooLarge { .. })
    ));
    let mut img = GrayImage::new(4, 4).unwrap();
    assert!(matches!(
        img.resize(w, h),
        Err(terrain_core::FrameError::TooLarge { .. })
    ));
    assert_eq!(
        img.dimensions(),
        (4, 4),
        "a failed resize leaves the image as it was"
    );
}
