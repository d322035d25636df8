//! The whole per-frame pipeline on frames of arbitrary size, stride and content, with arbitrary
//! parameters (often invalid) and arbitrary timestamps. What must hold: no panic; a bad
//! parameter or timestamp is an `Err`; every report is inside its frame (horizon row < height,
//! region boxes and centroids inside the frame, areas and counts consistent).
#![no_main]

use libfuzzer_sys::fuzz_target;
use terrain_core::camera::CameraModel;
use terrain_core::denoise::{Denoise, DenoiseParams};
use terrain_core::frame::GrayView;
use terrain_core::ground::{GroundParams, GroundWindow};
use terrain_core::horizon::{HorizonCriterion, HorizonParams};
use terrain_core::landmarks::LandmarkParams;
use terrain_core::motion::{DetectorParams, VerdictKind};
use terrain_core::pipeline::{Pipeline, PipelineParams};
use terrain_core::regions::RegionParams;
use wheelleg_fuzz::{Bytes, Layout};

fn params(b: &mut Bytes<'_>) -> PipelineParams {
    let window = if b.bool() {
        GroundWindow::BottomPart {
            divisor: b.range(0, 40),
        }
    } else {
        GroundWindow::BottomRows(b.range(0, 400))
    };
    let criterion = if b.bool() {
        HorizonCriterion::Darker
    } else {
        HorizonCriterion::Differs {
            k: b.f64_in(0.0, 5.0),
        }
    };
    let detector = DetectorParams {
        tau: b.f64_in(0.0, 3.0),
        alpha: b.f64_in(0.0, 20.0),
        horizon_tolerance_rows: b.f64_in(0.0, 10.0),
        landmark_tolerance_px: b.f64_in(0.0, 10.0),
        match_radius_px: b.f64_in(0.0, 30.0),
        min_area_ratio: b.f64_in(0.0, 1.0),
        min_landmark_area: u64::from(b.u8()),
        max_landmarks: b.range(0, 70),
        min_landmark_contrast: DetectorParams::default().min_landmark_contrast,
        max_unmatched_landmarks: b.range(0, 8),
        require_landmarks: b.bool(),
        history_len: b.range(0, 70),
    };
    let camera = if b.bool() {
        CameraModel::thesis(b.range(1, 640), b.range(1, 480)).ok()
    } else {
        None
    };
    PipelineParams {
        ground: GroundParams { window },
        horizon: HorizonParams {
            mu1: b.f64_in(0.0, 1.0),
            mu2: b.f64_in(0.0, 1.0),
            criterion,
        },
        landmarks: LandmarkParams {
            mu2: b.f64_in(0.0, 1.0),
        },
        regions: RegionParams {
            beta: b.u8(),
            min_area: u64::from(b.u8() % 8),
        },
        detector,
        camera,
        // Often outside the valid range (negative or huge fractions): must be an `Err`.
        denoise: DenoiseParams {
            filter: Denoise::ALL[b.range(0, Denoise::ALL.len() - 1)],
            min_relative_std: b.f64_in(-0.1, 0.5),
            min_relative_noise: b.f64_in(-0.1, 0.5),
            // 0, 3, 65...: not a power of two up to 64, an `Err`.
            temporal_frames: b.range(0, 70) as u32,
            require_landmarks: b.bool(),
        },
        display_image: b.bool(),
        label_image: b.bool(),
    }
}

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes::new(data);
    let p = params(&mut b);
    let Ok(mut pipeline) = Pipeline::new(p) else {
        return;
    };
    let frames = b.range(1, 4);
    let mut t = 0.0f64;
    for _ in 0..frames {
        // Timestamps move forward mostly; sometimes they jump back or are not finite.
        t = match b.u8() % 8 {
            0 => f64::NAN,
            1 => t - 1.0,
            2 => f64::INFINITY,
            _ => t + f64::from(b.u8()) / 16.0,
        };
        let side = if b.bool() {
            48
        } else {
            wheelleg_fuzz::MAX_SIDE
        };
        let content = b.take(512);
        let layout = Layout::draw(&mut b, side, content);
        let view = GrayView::new(&layout.data, layout.width, layout.height, layout.stride)
            .expect("the layout fits its buffer");
        let (w, h) = (layout.width, layout.height);
        let Ok(report) = pipeline.process(view, t) else {
            assert!(
                pipeline.report().is_none(),
                "a failed frame leaves no report"
            );
            continue;
        };
        let report = report.clone();
        assert!((0.0..=255.0).contains(&report.signature.mean));
        assert!(report.signature.std >= 0.0 && report.signature.std <= 128.0);
        if let Some(hz) = report.horizon {
            assert!(hz.row < h, "horizon row {} in a {h}-row frame", hz.row);
            assert!(hz.count <= w);
        }
        assert!(report.landmark_pixels <= w * h);
        let mut area = 0u64;
        for r in &report.regions {
            assert!(r.area >= 1);
            assert!(r.area >= p.regions.min_area);
            assert!((r.bbox.x1 as usize) < w && (r.bbox.y1 as usize) < h);
            assert!(r.bbox.x0 <= r.bbox.x1 && r.bbox.y0 <= r.bbox.y1);
            assert!(r.area <= u64::from(r.bbox.width()) * u64::from(r.bbox.height()));
            let (cx, cy) = r.centroid;
            assert!(cx >= f64::from(r.bbox.x0) && cx <= f64::from(r.bbox.x1));
            assert!(cy >= f64::from(r.bbox.y0) && cy <= f64::from(r.bbox.y1));
            assert!((0.0..=255.0).contains(&r.mean));
            if let Some(hz) = report.horizon {
                assert!(r.bbox.y0 as usize > hz.row, "a landmark above the horizon");
            }
            area += r.area;
        }
        assert!(area as usize <= report.landmark_pixels);
        let mask = pipeline.landmark_mask().expect("a report has a mask");
        assert_eq!((mask.width(), mask.height()), (w, h));
        let marked = mask.as_raw().iter().filter(|&&v| v != 0).count();
        assert_eq!(marked, report.landmark_pixels);
        if let Some(labels) = pipeline.label_image() {
            assert_eq!((labels.width(), labels.height()), (w, h));
            let n = report.regions.len() as u32;
            assert!(labels.as_raw().iter().all(|&l| l <= n));
        }
        if let Some(display) = pipeline.display_image() {
            assert_eq!((display.width(), display.height()), (w, h));
        }
        if report.verdict.kind != VerdictKind::Unknown {
            assert!(report.verdict.timestamp.is_finite());
        }
    }
});
