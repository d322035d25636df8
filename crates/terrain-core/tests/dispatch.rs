//! Every dispatch level (forced scalar included) against the naive reference: the pipeline's
//! fused pass, the connected components over runs and the ground sums, on random sizes up to
//! 300x300, strides, contents and parameters.

mod reference;

use proptest::prelude::*;
use reference::{Img, PixelSet, Style};
use std::collections::BTreeSet;
use terrain_core::frame::{GrayView, LabelImage};
use terrain_core::ground::{GroundParams, GroundWindow, ground_signature_dispatch};
use terrain_core::horizon::{HorizonCriterion, HorizonParams};
use terrain_core::landmarks::LandmarkParams;
use terrain_core::pipeline::{Pipeline, PipelineParams};
use terrain_core::regions::{
    Region, RegionParams, RegionScratch, connected_components, label_components_with,
};
use terrain_core::simd::{Dispatch, default_dispatch, set_default_dispatch};

/// The levels to test: every one this CPU runs, and `Auto`.
fn levels() -> Vec<Dispatch> {
    let mut v: Vec<Dispatch> = Dispatch::available().collect();
    v.push(Dispatch::Auto);
    v
}

fn style() -> impl Strategy<Value = Style> {
    prop_oneof![
        Just(Style::Noise),
        Just(Style::Palette),
        Just(Style::Terrain),
        Just(Style::Terrain),
        (0u8..=8).prop_map(|density| Style::Binary { density }),
    ]
}

/// Sizes biased towards the SIMD boundaries (31, 32, 33, 63, 64, 65, 127, 128, ...).
fn side(max: usize) -> impl Strategy<Value = usize> {
    prop_oneof![
        1..=max.min(70),
        1..=max,
        prop::sample::select(vec![
            1usize, 15, 16, 17, 31, 32, 33, 63, 64, 65, 127, 128, 129, 300
        ])
        .prop_map(move |s| s.min(max)),
    ]
}

fn frame(max_w: usize, max_h: usize) -> impl Strategy<Value = (Vec<u8>, usize, usize, usize)> {
    (side(max_w), side(max_h), 0usize..70, style(), any::<u64>()).prop_map(
        |(w, h, pad, st, seed)| {
            let stride = w + pad;
            (reference::make_frame(w, h, stride, st, seed), w, h, stride)
        },
    )
}

fn unit() -> impl Strategy<Value = f64> {
    prop_oneof![Just(1.0), Just(0.5), Just(0.8), 1e-6..=1.0f64]
}

/// A `w` x `h` mask padded to `stride` (padding 255, which must be ignored) of pattern
/// `kind` with cell `period`, `boxes` random hollow rectangles XORed in and random dots of
/// density `dots / 8`; foreground pixels take random nonzero values.
#[allow(clippy::too_many_arguments)]
fn pattern_mask(
    w: usize,
    h: usize,
    stride: usize,
    kind: u8,
    period: usize,
    boxes: usize,
    dots: u8,
    seed: u64,
) -> Vec<u8> {
    let mut s = seed | 1;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut on = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            on[y * w + x] = match kind {
                0 => (x / period + y / period).is_multiple_of(2),
                1 => (x / period).is_multiple_of(2),
                2 => (x + y).is_multiple_of(period + 1),
                3 => {
                    (x + 2 * h - y).is_multiple_of(period + 1) || (x + y).is_multiple_of(period + 2)
                }
                4 => y.is_multiple_of(period + 1) || x.is_multiple_of(2 * period + 2),
                _ => false,
            };
        }
    }
    for _ in 0..boxes {
        let (x0, y0) = ((next() % w as u64) as usize, (next() % h as u64) as usize);
        let (x1, y1) = (
            (x0 + (next() % 40) as usize).min(w - 1),
            (y0 + (next() % 30) as usize).min(h - 1),
        );
        for y in y0..=y1 {
            for x in x0..=x1 {
                if y == y0 || y == y1 || x == x0 || x == x1 {
                    on[y * w + x] ^= true;
                }
            }
        }
    }
    for v in on.iter_mut() {
        if (next() % 8) < dots as u64 {
            *v ^= true;
        }
    }
    let mut data = vec![255u8; stride * h];
    for y in 0..h {
        for x in 0..w {
            data[y * stride + x] = if on[y * w + x] {
                (next() % 255) as u8 + 1
            } else {
                0
            };
        }
    }
    data
}

/// A group of one row that passes over a piece of the next: row 1's two pixels are joined
/// through row 0, and row 2's pixel lies between them without touching either.
#[test]
fn a_group_passing_over_a_piece_below_does_not_join_it() {
    #[rustfmt::skip]
    let data = [
        255, 255, 255, 255, 255, 0, 0, 0,
        255, 0, 0, 0, 255, 0, 0, 0,
        0, 0, 255, 0, 0, 0, 255, 0,
        0, 255, 0, 255, 0, 255, 0, 0,
    ];
    let grey: Vec<u8> = (0..32).collect();
    let (mask, grey) = (
        GrayView::packed(&data, 8, 4).unwrap(),
        GrayView::packed(&grey, 8, 4).unwrap(),
    );
    for level in levels() {
        let mut scratch = RegionScratch::with_dispatch(level).unwrap();
        let mut out = Vec::new();
        let mut labels = LabelImage::new(8, 4).unwrap();
        connected_components(
            mask,
            grey,
            &RegionParams::default(),
            &mut scratch,
            &mut out,
            Some(&mut labels),
        )
        .unwrap();
        // The arch of rows 0-1; then (2,2) with (1,3), (3,3); then (6,2) with (5,3).
        assert_eq!(
            out.iter().map(|r| r.area).collect::<Vec<_>>(),
            [7, 3, 2],
            "{level}"
        );
        assert_eq!(labels.row(2), &[0, 0, 2, 0, 0, 0, 3, 0], "{level}");
        assert_eq!(labels.row(3), &[0, 2, 0, 2, 0, 3, 0, 0], "{level}");
        assert_eq!(out[1].mean, (18.0 + 25.0 + 27.0) / 3.0, "{level}");
    }
}

/// The pixel sets of the regions of a label image, in label order.
fn sets_from_labels(labels: &LabelImage, n: usize) -> Vec<PixelSet> {
    let mut sets = vec![PixelSet::new(); n];
    for y in 0..labels.height() {
        for (x, &l) in labels.row(y).iter().enumerate() {
            if l != 0 {
                sets[l as usize - 1].insert((x, y));
            }
        }
    }
    sets
}

/// The regions (with their label image) are the reference's pixel sets, in raster order of
/// their first pixel, with exact statistics over `intensity`.
fn check_regions(
    got: &[Region],
    labels: &LabelImage,
    want: &[PixelSet],
    intensity: &Img,
) -> Result<(), TestCaseError> {
    let got_sets = sets_from_labels(labels, got.len());
    let a: BTreeSet<&PixelSet> = got_sets.iter().collect();
    let b: BTreeSet<&PixelSet> = want.iter().collect();
    prop_assert_eq!(a, b);
    let first = |s: &PixelSet| s.iter().map(|&(x, y)| (y, x)).min();
    let order: Vec<_> = got_sets.iter().map(first).collect();
    let mut sorted = order.clone();
    sorted.sort();
    prop_assert_eq!(&order, &sorted);
    for (region, set) in got.iter().zip(&got_sets) {
        let (area, (x0, y0, x1, y1), centroid, mean) = reference::stats(set, intensity);
        prop_assert_eq!(region.area, area);
        let b = region.bbox;
        prop_assert_eq!((b.x0, b.y0, b.x1, b.y1), (x0, y0, x1, y1));
        prop_assert_eq!(region.centroid, centroid);
        prop_assert_eq!(region.mean, mean);
    }
    Ok(())
}

/// The pipeline's report, mask and labels on one frame equal the reference stage by stage,
/// at every dispatch level.
fn check_pipeline(
    data: &[u8],
    w: usize,
    h: usize,
    stride: usize,
    (mu1, mu2, lmu2, k): (f64, f64, f64, Option<f64>),
    divisor: usize,
    min_area: u64,
) -> Result<(), TestCaseError> {
    let view = GrayView::new(data, w, h, stride).unwrap();
    let img = reference::unpack(data, w, h, stride);
    let criterion = match k {
        None => HorizonCriterion::Darker,
        Some(k) => HorizonCriterion::Differs { k },
    };
    let params = PipelineParams {
        ground: GroundParams {
            window: GroundWindow::BottomPart { divisor },
        },
        horizon: HorizonParams {
            mu1,
            mu2,
            criterion,
        },
        landmarks: LandmarkParams { mu2: lmu2 },
        regions: RegionParams { beta: 5, min_area },
        label_image: true,
        ..PipelineParams::default()
    };
    let rows = (h / divisor).max(1);
    let (n, s, q) = reference::ground_sums(&img, rows);
    for level in levels() {
        let mut p = Pipeline::new(params).unwrap();
        p.set_dispatch(level).unwrap();
        prop_assert_eq!(p.dispatch(), level);
        let report = p.process(view, 0.0).unwrap().clone();
        let sig = report.signature;
        prop_assert_eq!(sig.count, n);
        prop_assert_eq!(sig.mean, s as f64 / n as f64);
        let var =
            (n as u128 * q as u128 - s as u128 * s as u128) as f64 / (n as u128 * n as u128) as f64;
        prop_assert_eq!(sig.std, var.sqrt());
        let horizon = reference::horizon(&img, sig.mean, sig.std, mu1, mu2, k);
        prop_assert_eq!(
            report.horizon.map(|h| (h.row, h.count)),
            horizon,
            "{}",
            level
        );
        let (mask, count) = reference::landmark_mask(&img, sig.mean, horizon.map(|h| h.0), lmu2);
        prop_assert_eq!(report.landmark_pixels, count);
        let got_mask = p.landmark_mask().unwrap();
        prop_assert_eq!(got_mask.as_raw(), &mask.px[..]);
        let want: Vec<PixelSet> = reference::components(&mask)
            .into_iter()
            .filter(|s| s.len() as u64 >= min_area)
            .collect();
        check_regions(&report.regions, p.label_image().unwrap(), &want, &img)?;
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// The pipeline's report, mask and labels equal the reference stage by stage, at every
    /// dispatch level.
    #[test]
    fn pipeline_matches_reference_on_every_level(
        (data, w, h, stride) in frame(300, 300),
        mu1 in unit(), mu2 in unit(), lmu2 in unit(),
        k in proptest::option::of(0.05..4.0f64),
        divisor in 1usize..=8, min_area in prop_oneof![Just(1u64), 1u64..12],
    ) {
        check_pipeline(&data, w, h, stride, (mu1, mu2, lmu2, k), divisor, min_area)?;
    }

    /// Worst-case and adversarial masks (checkerboards, stripes, diagonals, nested hollow
    /// boxes that make groups of one row pass over pieces of the next, dense noise, any
    /// nonzero value as foreground) give the reference's components at every level, with
    /// and without a label image.
    #[test]
    fn worst_case_masks_match_reference_on_every_level(
        w in side(200), h in side(120), pad in 0usize..40, kind in 0u8..6, period in 1usize..5,
        boxes in 0usize..12, dots in 0u8..=8, seed: u64, min_area in 1u64..4,
    ) {
        let stride = w + pad;
        let data = pattern_mask(w, h, stride, kind, period, boxes, dots, seed);
        let mask_view = GrayView::new(&data, w, h, stride).unwrap();
        let mask = reference::unpack(&data, w, h, stride);
        let intensity_data = reference::make_frame(w, h, w, Style::Noise, seed ^ 1);
        let intensity_view = GrayView::packed(&intensity_data, w, h).unwrap();
        let intensity = reference::unpack(&intensity_data, w, h, w);
        let want: Vec<PixelSet> = reference::components(&mask)
            .into_iter()
            .filter(|s| s.len() as u64 >= min_area)
            .collect();
        let params = RegionParams { beta: 5, min_area };
        for level in levels() {
            let mut scratch = RegionScratch::with_dispatch(level).unwrap();
            let mut out = Vec::new();
            let mut labels = LabelImage::new(w, h).unwrap();
            labels.as_raw_mut().fill(7);
            connected_components(
                mask_view, intensity_view, &params, &mut scratch, &mut out, Some(&mut labels),
            ).unwrap();
            check_regions(&out, &labels, &want, &intensity)?;
            let mut plain = Vec::new();
            connected_components(mask_view, intensity_view, &params, &mut scratch, &mut plain, None)
                .unwrap();
            prop_assert_eq!(&plain, &out, "{}", level);
            // A fresh label image painted without a clearing pass: the same labels.
            let mut fresh_out = Vec::new();
            let fresh =
                label_components_with(mask_view, intensity_view, &params, &mut scratch, &mut fresh_out)
                    .unwrap();
            prop_assert_eq!(&fresh_out, &out, "{}", level);
            prop_assert_eq!(fresh.as_raw(), labels.as_raw(), "{}", level);
        }
    }

    /// Connected components over runs equal the reference at every level of the scratch.
    #[test]
    fn components_match_reference_on_every_level(
        (data, w, h, stride) in frame(300, 200), seed: u64, min_area in 1u64..4,
    ) {
        let mask_view = GrayView::new(&data, w, h, stride).unwrap();
        let mask = reference::unpack(&data, w, h, stride);
        let intensity_data = reference::make_frame(w, h, w, Style::Noise, seed);
        let intensity_view = GrayView::packed(&intensity_data, w, h).unwrap();
        let intensity = reference::unpack(&intensity_data, w, h, w);
        let want: Vec<PixelSet> = reference::components(&mask)
            .into_iter()
            .filter(|s| s.len() as u64 >= min_area)
            .collect();
        let params = RegionParams { beta: 5, min_area };
        let mut first: Option<Vec<Region>> = None;
        for level in levels() {
            let mut scratch = RegionScratch::with_dispatch(level).unwrap();
            prop_assert_eq!(scratch.dispatch(), level);
            let mut out = Vec::new();
            let mut labels = LabelImage::new(w, h).unwrap();
            connected_components(
                mask_view, intensity_view, &params, &mut scratch, &mut out, Some(&mut labels),
            ).unwrap();
            check_regions(&out, &labels, &want, &intensity)?;
            // The same image and scratch reused for another mask, then this one again: every
            // pixel repainted, nothing left over from the other frame.
            let other: Vec<u8> = data.iter().map(|&p| p.wrapping_add(128)).collect();
            let other_view = GrayView::new(&other, w, h, stride).unwrap();
            let mut again = Vec::new();
            connected_components(
                other_view, intensity_view, &params, &mut scratch, &mut again, Some(&mut labels),
            ).unwrap();
            let reused = labels.clone();
            connected_components(
                mask_view, intensity_view, &params, &mut scratch, &mut again, Some(&mut labels),
            ).unwrap();
            prop_assert_eq!(&again, &out, "{}", level);
            check_regions(&out, &labels, &want, &intensity)?;
            let fresh = label_components_with(
                other_view, intensity_view, &params, &mut scratch, &mut again,
            ).unwrap();
            prop_assert_eq!(fresh.as_raw(), reused.as_raw(), "{}", level);
            match &first {
                None => first = Some(out),
                Some(f) => prop_assert_eq!(f, &out),
            }
        }
    }

    /// The ground signature is the same at every level and equals the reference sums.
    #[test]
    fn ground_sums_match_on_every_level(
        (data, w, h, stride) in frame(300, 120), rows in 1usize..=120,
    ) {
        let view = GrayView::new(&data, w, h, stride).unwrap();
        let img = reference::unpack(&data, w, h, stride);
        let rows = rows.min(h);
        let params = GroundParams { window: GroundWindow::BottomRows(rows) };
        let (n, s, q) = reference::ground_sums(&img, rows);
        let var = (n as u128 * q as u128 - s as u128 * s as u128) as f64
            / (n as u128 * n as u128) as f64;
        for level in levels() {
            let sig = ground_signature_dispatch(view, &params, level).unwrap();
            prop_assert_eq!((sig.count, sig.mean, sig.std), (n, s as f64 / n as f64, var.sqrt()));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// Wide frames, whose fused pass reads blocks of up to 32 rows (bottom-up blocks, rows
    /// top-down inside): the horizon falls anywhere in a block, at its edges or in none.
    #[test]
    fn wide_frames_match_reference_on_every_level(
        w in prop::sample::select(vec![640usize, 700, 1283, 2048, 2111]),
        h in prop_oneof![1usize..=4, 30usize..=100],
        pad in 0usize..9, seed: u64, lmu2 in unit(), darker: bool,
    ) {
        let stride = w + pad;
        let data = reference::make_frame(w, h, stride, Style::Terrain, seed);
        let k = (!darker).then_some(2.0);
        check_pipeline(&data, w, h, stride, (0.5, 0.8, lmu2, k), 6, 1)?;
    }
}

/// Frames larger than L2, whose fused pass also prefetches the block of rows above the one it
/// tests, equal the reference at every level.
#[test]
fn large_frames_match_reference_on_every_level() {
    for (w, h, pad, seed) in [
        (2100, 260, 3, 11u64),
        (1100, 480, 0, 12),
        (1100, 480, 5, 13),
    ] {
        let stride = w + pad;
        let data = reference::make_frame(w, h, stride, Style::Terrain, seed);
        check_pipeline(&data, w, h, stride, (0.5, 0.8, 0.8, None), 6, 1).unwrap();
    }
}

/// Long rows of the extreme grey levels: the 32-bit lanes of the SIMD sums of squares must
/// not overflow, and runs crossing many 64-pixel words must be found whole.
#[test]
fn wide_bright_rows_and_long_runs() {
    let w = 200_003;
    let data = vec![255u8; w * 3];
    let view = GrayView::packed(&data, w, 3).unwrap();
    let params = GroundParams {
        window: GroundWindow::BottomRows(3),
    };
    let mask = GrayView::packed(&data, w, 3).unwrap();
    for level in levels() {
        let sig = ground_signature_dispatch(view, &params, level).unwrap();
        assert_eq!(
            (sig.count, sig.mean, sig.std),
            (3 * w as u64, 255.0, 0.0),
            "{level}"
        );
        let mut scratch = RegionScratch::with_dispatch(level).unwrap();
        let mut out = Vec::new();
        connected_components(
            mask,
            view,
            &RegionParams::default(),
            &mut scratch,
            &mut out,
            None,
        )
        .unwrap();
        assert_eq!(out.len(), 1, "{level}");
        assert_eq!((out[0].area, out[0].mean), (3 * w as u64, 255.0), "{level}");
        assert_eq!(
            (out[0].bbox.x1, out[0].bbox.y1),
            (w as u32 - 1, 2),
            "{level}"
        );
    }
}

#[test]
fn dispatch_names_levels_and_refuses_what_the_cpu_lacks() {
    assert_eq!(Dispatch::Auto.resolve().unwrap(), default_dispatch());
    assert!(Dispatch::detect().is_supported());
    assert_ne!(Dispatch::detect(), Dispatch::Auto);
    assert_eq!(Dispatch::available().next(), Some(Dispatch::Scalar));
    for d in [
        Dispatch::Auto,
        Dispatch::Scalar,
        Dispatch::Avx2,
        Dispatch::Avx512,
        Dispatch::Neon,
    ] {
        assert_eq!(d.name().parse::<Dispatch>().unwrap(), d);
        assert_eq!(d.to_string(), d.name());
        let mut p = Pipeline::new(PipelineParams::default()).unwrap();
        let mut scratch = RegionScratch::default();
        if d.is_supported() {
            p.set_dispatch(d).unwrap();
            assert_eq!(p.dispatch(), d);
            scratch.set_dispatch(d).unwrap();
        } else {
            let err = p.set_dispatch(d).unwrap_err();
            assert!(err.to_string().contains("does not support"), "{err}");
            assert_eq!(p.dispatch(), Dispatch::Auto);
            assert!(scratch.set_dispatch(d).is_err());
            assert!(RegionScratch::with_dispatch(d).is_err());
        }
    }
    let err = "sse9".parse::<Dispatch>().unwrap_err();
    assert!(err.to_string().contains("scalar"), "{err}");
}

/// The process-wide default: forcing the scalar path changes what `Auto` runs, not results.
#[test]
fn default_dispatch_can_be_forced_and_restored() {
    let data = reference::make_frame(150, 100, 160, Style::Terrain, 7);
    let view = GrayView::new(&data, 150, 100, 160).unwrap();
    let mut p = Pipeline::new(PipelineParams::default()).unwrap();
    let best = p.process(view, 0.0).unwrap().clone();
    set_default_dispatch(Dispatch::Scalar).unwrap();
    assert_eq!(default_dispatch(), Dispatch::Scalar);
    assert_eq!(Dispatch::Auto.resolve().unwrap(), Dispatch::Scalar);
    let mut p = Pipeline::new(PipelineParams::default()).unwrap();
    let scalar = p.process(view, 0.0).unwrap().clone();
    set_default_dispatch(Dispatch::Auto).unwrap();
    assert_eq!(default_dispatch(), Dispatch::detect());
    assert_eq!(best, scalar);
}

/// With `WHEELLEG_REQUIRE_AVX512=1` (set by `make avx512-emu` in its emulated AVX-512 guest),
/// the AVX-512 level must be among the levels every test here runs and be the widest one
/// detected: a CPU (or emulator) without it fails instead of silently testing fewer levels.
#[test]
fn avx512_is_among_the_levels_tested_when_required() {
    let levels: Vec<Dispatch> = Dispatch::available().collect();
    eprintln!("dispatch levels available: {levels:?}");
    if std::env::var("WHEELLEG_REQUIRE_AVX512").is_ok_and(|v| v == "1") {
        assert!(
            levels.contains(&Dispatch::Avx512),
            "WHEELLEG_REQUIRE_AVX512=1 but this CPU runs only {levels:?}"
        );
        assert_eq!(Dispatch::detect(), Dispatch::Avx512);
    }
}

/// On aarch64 the NEON level is always among the levels every test here runs, and the one
/// detected; on x86-64 it is never supported and selecting it is a typed error.
#[test]
fn neon_is_tested_on_aarch64_and_refused_elsewhere() {
    let levels: Vec<Dispatch> = Dispatch::available().collect();
    if cfg!(target_arch = "aarch64") {
        assert_eq!(levels, [Dispatch::Scalar, Dispatch::Neon]);
        assert_eq!(Dispatch::detect(), Dispatch::Neon);
        assert_eq!("NEON".parse::<Dispatch>().unwrap(), Dispatch::Neon);
    } else {
        assert!(!levels.contains(&Dispatch::Neon), "{levels:?}");
        let err = Dispatch::Neon.resolve().unwrap_err();
        assert!(err.to_string().contains("does not support"), "{err}");
        assert!(set_default_dispatch(Dispatch::Neon).is_err());
        assert_ne!(default_dispatch(), Dispatch::Neon);
    }
}
