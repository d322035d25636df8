//! Property tests: every kernel equals the naive reference in `reference/` exactly, over random
//! sizes, strides, contents and parameters.

mod reference;

use proptest::prelude::*;
use reference::{Img, PixelSet, Style};
use std::collections::BTreeSet;
use terrain_core::convert::{
    PixelFormat, ResizeScratch, luma, resize_area, resize_area_to, resize_area_with, to_gray,
    to_gray_image,
};
use terrain_core::frame::{GrayImage, GrayView, LabelImage};
use terrain_core::ground::{GroundParams, GroundSignature, GroundWindow, ground_signature};
use terrain_core::horizon::{HorizonCriterion, HorizonParams, find_horizon, horizon_display};
use terrain_core::landmarks::{
    LandmarkParams, landmark_display, landmark_display_image, landmark_mask, landmark_mask_image,
};
use terrain_core::regions::{
    Region, RegionParams, RegionScratch, connected_components, find_components, find_grown_regions,
    grow_regions, label_components,
};

const FORMATS: [PixelFormat; 5] = PixelFormat::ALL;

fn style() -> impl Strategy<Value = Style> {
    prop_oneof![
        Just(Style::Noise),
        Just(Style::Palette),
        Just(Style::Terrain),
        (0u8..=8).prop_map(|density| Style::Binary { density }),
    ]
}

/// A strided frame: `(data, width, height, stride, style)`.
fn frame(max_w: usize, max_h: usize) -> impl Strategy<Value = (Vec<u8>, usize, usize, usize)> {
    (1..=max_w, 1..=max_h, 0usize..8, style(), any::<u64>()).prop_map(|(w, h, pad, st, seed)| {
        let stride = w + pad;
        (reference::make_frame(w, h, stride, st, seed), w, h, stride)
    })
}

/// A ground signature: either measured on the frame or arbitrary.
fn signature_for(view: GrayView<'_>, pick: Option<(f64, f64)>) -> GroundSignature {
    match pick {
        Some((mean, std)) => GroundSignature {
            mean,
            std,
            count: 1,
        },
        None => ground_signature(view, &GroundParams::default()).unwrap(),
    }
}

fn unit() -> impl Strategy<Value = f64> {
    prop_oneof![Just(1.0), Just(0.5), Just(0.8), 1e-6..=1.0f64]
}

fn img_of(g: &GrayImage) -> Img {
    Img {
        w: g.width(),
        h: g.height(),
        px: g.as_raw().to_vec(),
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

/// Asserts the kernel's regions (with labels) equal the reference's pixel sets, as a set of
/// sets, in raster order of their first pixel, with exact statistics.
fn assert_regions(
    got: &[Region],
    labels: &LabelImage,
    want: &[PixelSet],
    intensity: &Img,
) -> Result<(), TestCaseError> {
    let got_sets = sets_from_labels(labels, got.len());
    let a: BTreeSet<&PixelSet> = got_sets.iter().collect();
    let b: BTreeSet<&PixelSet> = want.iter().collect();
    prop_assert_eq!(a, b);
    // Same order: by first pixel in raster order, i.e. by (y, x) of the minimum.
    let first = |s: &PixelSet| s.iter().map(|&(x, y)| (y, x)).min();
    let order: Vec<_> = got_sets.iter().map(first).collect();
    let mut sorted = order.clone();
    sorted.sort();
    prop_assert_eq!(&order, &sorted);
    for (region, set) in got.iter().zip(&got_sets) {
        let (area, (x0, y0, x1, y1), centroid, mean) = reference::stats(set, intensity);
        prop_assert_eq!(region.area, area);
        prop_assert_eq!(
            (
                region.bbox.x0,
                region.bbox.y0,
                region.bbox.x1,
                region.bbox.y1
            ),
            (x0, y0, x1, y1)
        );
        prop_assert_eq!(region.centroid, centroid);
        prop_assert_eq!(region.mean, mean);
    }
    Ok(())
}

#[test]
fn luma_is_bt601_within_rounding_and_keeps_greys() {
    for v in 0..=255u8 {
        assert_eq!(luma(v, v, v), v);
    }
    for r in (0..=255u8).step_by(3) {
        for g in (0..=255u8).step_by(5) {
            for b in (0..=255u8).step_by(7) {
                let exact = 0.299 * r as f64 + 0.587 * g as f64 + 0.114 * b as f64;
                let y = luma(r, g, b);
                assert!(
                    (y as f64 - exact).abs() <= 0.53,
                    "{r} {g} {b}: {y} vs {exact}"
                );
                assert_eq!(y, reference::luma(r, g, b));
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn to_gray_matches_reference(
        w in 1usize..=90, h in 1usize..=40, pad in 0usize..9, f in 0u8..5, seed: u64,
    ) {
        let format = FORMATS[f as usize];
        let w = if format == PixelFormat::Yuyv { (w + 1) & !1 } else { w };
        let stride = w * format.bytes_per_pixel() + pad;
        let mut rng = reference::Prng(seed);
        let src: Vec<u8> = (0..(h - 1) * stride + w * format.bytes_per_pixel())
            .map(|_| rng.byte())
            .collect();
        let mut dst = GrayImage::new(w, h).unwrap();
        to_gray(&src, w, h, stride, format, &mut dst).unwrap();
        let want = reference::to_gray(&src, w, h, stride, f);
        prop_assert_eq!(&img_of(&dst), &want);
        prop_assert_eq!(to_gray_image(&src, w, h, stride, format).unwrap(), dst);
    }

    #[test]
    fn resize_matches_reference(
        (data, w, h, stride) in frame(48, 48), dw in 1usize..=48, dh in 1usize..=48,
    ) {
        let view = GrayView::new(&data, w, h, stride).unwrap();
        let src = reference::unpack(&data, w, h, stride);
        let mut dst = GrayImage::new(dw, dh).unwrap();
        resize_area(view, &mut dst).unwrap();
        let want = reference::resize_area(&src, dw, dh);
        prop_assert_eq!(&img_of(&dst), &want);
        prop_assert_eq!(&resize_area_to(view, dw, dh).unwrap(), &dst);
        // A scratch that saw other sizes first (stale tables must be replaced) and the same
        // size again (tables reused) gives the same image.
        let mut scratch = ResizeScratch::default();
        let mut other = GrayImage::new(dh.max(2) - 1, dw).unwrap();
        resize_area_with(view, &mut other, &mut scratch).unwrap();
        for _ in 0..2 {
            let mut again = GrayImage::filled(dw, dh, 3).unwrap();
            resize_area_with(view, &mut again, &mut scratch).unwrap();
            prop_assert_eq!(&again, &dst);
        }
        // Within half a grey level of the real-valued area average.
        for oy in 0..dh {
            for ox in 0..dw {
                let exact = reference::resize_area_exact(&src, dw, dh, ox, oy);
                let got = dst.get(ox, oy).unwrap() as f64;
                prop_assert!((got - exact).abs() <= 0.5 + 1e-9, "{} vs {}", got, exact);
            }
        }
    }

    #[test]
    fn ground_signature_matches_reference(
        (data, w, h, stride) in frame(200, 200), rows in proptest::option::of(1usize..=200),
        divisor in 1usize..=12,
    ) {
        let view = GrayView::new(&data, w, h, stride).unwrap();
        let img = reference::unpack(&data, w, h, stride);
        let params = match rows {
            Some(r) => GroundParams { window: GroundWindow::BottomRows(r.min(h)) },
            None => GroundParams { window: GroundWindow::BottomPart { divisor } },
        };
        let n_rows = match rows {
            Some(r) => r.min(h),
            None => (h / divisor).max(1),
        };
        let sig = ground_signature(view, &params).unwrap();
        let (n, s, q) = reference::ground_sums(&img, n_rows);
        prop_assert_eq!(sig.count, n);
        prop_assert_eq!(sig.mean, s as f64 / n as f64);
        let var = (n as u128 * q as u128 - s as u128 * s as u128) as f64 / (n as u128 * n as u128) as f64;
        prop_assert_eq!(sig.std, var.sqrt());
        let (mean2, std2) = reference::ground_two_pass(&img, n_rows);
        prop_assert!((sig.mean - mean2).abs() < 1e-9);
        prop_assert!((sig.std - std2).abs() < 1e-6, "{} vs {}", sig.std, std2);
    }

    #[test]
    fn horizon_matches_reference(
        (data, w, h, stride) in frame(200, 200),
        pick in proptest::option::of((0.0..=255.0f64, 0.0..80.0f64)),
        mu1 in unit(), mu2 in unit(), k in proptest::option::of(0.01..5.0f64),
    ) {
        let view = GrayView::new(&data, w, h, stride).unwrap();
        let img = reference::unpack(&data, w, h, stride);
        let sig = signature_for(view, pick);
        let criterion = match k {
            None => HorizonCriterion::Darker,
            Some(k) => HorizonCriterion::Differs { k },
        };
        let params = HorizonParams { mu1, mu2, criterion };
        let test = params.pixel_test(&sig).unwrap();
        for p in 0..=255u8 {
            prop_assert_eq!(
                test.contains(p),
                reference::horizon_pixel(p, sig.mean, sig.std, mu2, k),
                "grey level {}", p
            );
        }
        let got = find_horizon(view, &sig, &params).unwrap().map(|h| (h.row, h.count));
        let want = reference::horizon(&img, sig.mean, sig.std, mu1, mu2, k);
        prop_assert_eq!(got, want);

        let mut seg = GrayImage::new(w, h).unwrap();
        horizon_display(view, got.map(|g| g.0), &mut seg).unwrap();
        for y in 0..h {
            for x in 0..w {
                let want = if got.is_some_and(|g| y <= g.0) { 100 } else { img.at(x, y) };
                prop_assert_eq!(seg.get(x, y), Some(want));
            }
        }
    }

    #[test]
    fn landmarks_match_reference(
        (data, w, h, stride) in frame(200, 200),
        pick in proptest::option::of((0.0..=255.0f64, 0.0..80.0f64)),
        mu2 in unit(), horizon_frac in proptest::option::of(0.0..1.0f64),
    ) {
        let view = GrayView::new(&data, w, h, stride).unwrap();
        let img = reference::unpack(&data, w, h, stride);
        let sig = signature_for(view, pick);
        let horizon = horizon_frac.map(|f| ((f * h as f64) as usize).min(h - 1));
        let params = LandmarkParams { mu2 };
        let mut mask = GrayImage::filled(w, h, 7).unwrap();
        let n = landmark_mask(view, &sig, horizon, &params, &mut mask).unwrap();
        let (want, want_n) = reference::landmark_mask(&img, sig.mean, horizon, mu2);
        prop_assert_eq!(n, want_n);
        prop_assert_eq!(&img_of(&mask), &want);
        prop_assert_eq!(landmark_mask_image(view, &sig, horizon, &params).unwrap(), (mask, n));

        let mut display = GrayImage::filled(w, h, 7).unwrap();
        let n2 = landmark_display(view, &sig, horizon, &params, &mut display).unwrap();
        prop_assert_eq!(n2, want_n);
        prop_assert_eq!(&img_of(&display), &reference::landmark_display(&img, sig.mean, horizon, mu2));
        prop_assert_eq!(landmark_display_image(view, &sig, horizon, &params).unwrap(), (display, n));
    }

    #[test]
    fn connected_components_match_reference(
        (data, w, h, stride) in frame(160, 160), seed: u64, min_area in 1u64..6,
    ) {
        let mask_view = GrayView::new(&data, w, h, stride).unwrap();
        let mask = reference::unpack(&data, w, h, stride);
        // An independent intensity frame, packed.
        let intensity_data = reference::make_frame(w, h, w, Style::Noise, seed);
        let intensity_view = GrayView::packed(&intensity_data, w, h).unwrap();
        let intensity = reference::unpack(&intensity_data, w, h, w);

        let want: Vec<PixelSet> = reference::components(&mask)
            .into_iter()
            .filter(|s| s.len() as u64 >= min_area)
            .collect();
        let params = RegionParams { beta: 5, min_area };
        let mut scratch = RegionScratch::default();
        let mut out = vec![Region::default(); 3];
        let mut labels = LabelImage::new(w, h).unwrap();
        labels.as_raw_mut().fill(99);
        let n = connected_components(
            mask_view, intensity_view, &params, &mut scratch, &mut out, Some(&mut labels),
        ).unwrap();
        prop_assert_eq!(n, want.len());
        prop_assert_eq!(out.len(), n);
        assert_regions(&out, &labels, &want, &intensity)?;

        // Without a label image, and through the allocating wrappers: the same regions.
        let mut out2 = Vec::new();
        connected_components(mask_view, intensity_view, &params, &mut scratch, &mut out2, None)
            .unwrap();
        prop_assert_eq!(&out2, &out);
        prop_assert_eq!(&find_components(mask_view, intensity_view, &params).unwrap(), &out);
        let (out3, labels3) = label_components(mask_view, intensity_view, &params).unwrap();
        prop_assert_eq!((&out3, &labels3), (&out, &labels));
    }

    #[test]
    fn grow_regions_match_reference(
        (data, w, h, stride) in frame(90, 90), beta in prop_oneof![Just(5u8), 0u8..=40, Just(255)],
        first_frac in 0.0..=1.0f64, min_area in prop_oneof![Just(1u64), 1u64..20],
    ) {
        let view = GrayView::new(&data, w, h, stride).unwrap();
        let img = reference::unpack(&data, w, h, stride);
        let first_row = ((first_frac * h as f64) as usize).min(h);
        let want: Vec<PixelSet> = reference::grow(&img, first_row, beta)
            .into_iter()
            .filter(|s| s.len() as u64 >= min_area)
            .collect();
        let params = RegionParams { beta, min_area };
        let mut scratch = RegionScratch::default();
        let mut out = Vec::new();
        let mut labels = LabelImage::new(w, h).unwrap();
        labels.as_raw_mut().fill(99);
        let n = grow_regions(view, first_row, &params, &mut scratch, &mut out, Some(&mut labels))
            .unwrap();
        prop_assert_eq!(n, want.len());
        assert_regions(&out, &labels, &want, &img)?;
        prop_assert_eq!(&find_grown_regions(view, first_row, &params).unwrap(), &out);
    }

    /// A scratch used on other frames (of other sizes) first gives the same answer as a new one.
    #[test]
    fn scratch_reuse_changes_nothing(
        (a, aw, ah, astride) in frame(120, 120), (b, bw, bh, bstride) in frame(120, 120),
        beta in 0u8..20,
    ) {
        let va = GrayView::new(&a, aw, ah, astride).unwrap();
        let vb = GrayView::new(&b, bw, bh, bstride).unwrap();
        let params = RegionParams { beta, min_area: 1 };
        let mut scratch = RegionScratch::default();
        let mut out = Vec::new();
        connected_components(va, va, &params, &mut scratch, &mut out, None).unwrap();
        grow_regions(va, 0, &params, &mut scratch, &mut out, None).unwrap();
        connected_components(vb, vb, &params, &mut scratch, &mut out, None).unwrap();
        prop_assert_eq!(&out, &find_components(vb, vb, &params).unwrap());
        grow_regions(vb, 0, &params, &mut scratch, &mut out, None).unwrap();
        prop_assert_eq!(&out, &find_grown_regions(vb, 0, &params).unwrap());
    }

    /// Crops share the buffer and behave as the copied pixels do.
    #[test]
    fn sub_view_is_a_crop(
        (data, w, h, stride) in frame(60, 60), fx in 0.0..1.0f64, fy in 0.0..1.0f64,
        fw in 0.0..1.0f64, fh in 0.0..1.0f64,
    ) {
        let view = GrayView::new(&data, w, h, stride).unwrap();
        let x = (fx * w as f64) as usize;
        let y = (fy * h as f64) as usize;
        let cw = 1 + ((w - x - 1) as f64 * fw) as usize;
        let ch = 1 + ((h - y - 1) as f64 * fh) as usize;
        let crop = view.sub_view(x, y, cw, ch).unwrap();
        prop_assert_eq!((crop.width(), crop.height(), crop.stride()), (cw, ch, stride));
        for yy in 0..ch {
            prop_assert_eq!(crop.row(yy), &view.row(y + yy)[x..x + cw]);
        }
        prop_assert_eq!(crop.rows().count(), ch);
        prop_assert_eq!(crop.rows().next_back(), Some(crop.row(ch - 1)));
        let owned = crop.to_image();
        prop_assert_eq!(owned.view().rows().collect::<Vec<_>>(), crop.rows().collect::<Vec<_>>());
    }
}
