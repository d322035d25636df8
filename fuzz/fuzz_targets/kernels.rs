//! Every vision kernel on its own, on arbitrary sizes, strides (too small ones included),
//! contents and parameters (invalid ones included). What must hold: no panic; bad input is an
//! `Err`; results are inside the frame and within their ranges; the area resize gives the
//! scalar level's bytes at every level.
#![no_main]

use libfuzzer_sys::fuzz_target;
use terrain_core::camera::CameraModel;
use terrain_core::convert::{PixelFormat, ResizeScratch, resize_area, resize_area_with, to_gray};
use terrain_core::denoise::{Denoise, denoise, noise_sigma};
use terrain_core::frame::{GrayImage, GrayView, LabelImage};
use terrain_core::ground::{GroundParams, GroundSignature, GroundWindow, ground_signature};
use terrain_core::horizon::{HorizonCriterion, HorizonParams, find_horizon, horizon_display};
use terrain_core::landmarks::{LANDMARK, LandmarkParams, landmark_display, landmark_mask};
use terrain_core::regions::{
    Region, RegionParams, RegionScratch, connected_components, grow_regions, label_components_with,
};
use terrain_core::simd::Dispatch;
use wheelleg_fuzz::{Bytes, Layout, MAX_SIDE, fill};

thread_local! {
    /// One resize scratch kept across inputs: its plans are made again at every new size.
    static KEPT: std::cell::RefCell<ResizeScratch> = std::cell::RefCell::new(ResizeScratch::default());
}

fn check_regions(regions: &[Region], w: usize, h: usize, first_row: usize) {
    for r in regions {
        assert!(r.area >= 1);
        assert!((r.bbox.x1 as usize) < w && (r.bbox.y1 as usize) < h);
        assert!(r.bbox.x0 <= r.bbox.x1 && r.bbox.y0 <= r.bbox.y1);
        assert!(r.bbox.y0 as usize >= first_row);
        assert!(r.area <= u64::from(r.bbox.width()) * u64::from(r.bbox.height()));
        assert!((0.0..=255.0).contains(&r.mean));
    }
}

fn signature(b: &mut Bytes<'_>) -> GroundSignature {
    GroundSignature {
        mean: b.f64_in(0.0, 255.0),
        std: b.f64_in(0.0, 60.0),
        count: u64::from(b.u16()),
    }
}

fn horizon_of(b: &mut Bytes<'_>, h: usize) -> Option<usize> {
    match b.u8() % 4 {
        0 => None,
        1 => Some(h + b.range(0, 3)), // out of the frame: must be refused
        _ => Some(b.range(0, h - 1)),
    }
}

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes::new(data);
    let kernel = b.u8() % 10;
    let content = b.take(256);
    let l = Layout::draw(&mut b, MAX_SIDE, content);
    let (w, h) = (l.width, l.height);
    let view = GrayView::new(&l.data, w, h, l.stride).expect("the layout fits its buffer");
    match kernel {
        0 => {
            // A view of arbitrary (possibly huge or inconsistent) claimed geometry.
            let (cw, ch, cs) = (b.u64() as usize, b.u64() as usize, b.u64() as usize);
            if let Ok(v) = GrayView::new(&l.data, cw, ch, cs) {
                assert!(v.width() >= 1 && v.height() >= 1 && v.stride() >= v.width());
                assert!((v.height() - 1) * v.stride() + v.width() <= l.data.len());
                let last = v.row(v.height() - 1);
                assert_eq!(last.len(), v.width());
            }
            let (x, y, sw, sh) = (
                b.range(0, w + 2),
                b.range(0, h + 2),
                b.range(0, w + 2),
                b.range(0, h + 2),
            );
            if let Ok(s) = view.sub_view(x, y, sw, sh) {
                assert!(x + s.width() <= w && y + s.height() <= h);
                assert_eq!(s.get(0, 0), view.get(x, y));
                assert_eq!(s.to_image().as_raw().len(), sw * sh);
            }
        }
        1 => {
            let format = match b.u8() % 5 {
                0 => PixelFormat::Rgb8,
                1 => PixelFormat::Bgr8,
                2 => PixelFormat::Rgba8,
                3 => PixelFormat::Bgra8,
                _ => PixelFormat::Yuyv,
            };
            let gw = b.range(0, 120);
            let gh = b.range(0, 120);
            let stride = (gw * format.bytes_per_pixel()).saturating_sub(2) + b.range(0, 8);
            let src = fill(content, b.range(0, 120 * 120 * 4));
            let dw = if b.bool() { gw } else { b.range(1, 120) };
            let Ok(mut dst) = GrayImage::new(dw.max(1), gh.max(1)) else {
                return;
            };
            if to_gray(&src, gw, gh, stride, format, &mut dst).is_ok() {
                assert_eq!((dst.width(), dst.height()), (gw, gh));
            }
        }
        2 => {
            let Ok(mut dst) = GrayImage::new(b.range(1, MAX_SIDE), b.range(1, MAX_SIDE)) else {
                return;
            };
            resize_area(view, &mut dst).expect("resizing between small sizes works");
            let (lo, hi) = view
                .rows()
                .flatten()
                .fold((255u8, 0u8), |(lo, hi), &p| (lo.min(p), hi.max(p)));
            // An area average never leaves the source's range.
            assert!(dst.as_raw().iter().all(|&p| lo <= p && p <= hi));
            // Every level gives the scalar level's bytes, through a fresh scratch and through
            // one kept from the inputs before.
            let mut want = dst.clone();
            let mut scalar = ResizeScratch::with_dispatch(Dispatch::Scalar).expect("scalar runs");
            resize_area_with(view, &mut want, &mut scalar).expect("as above");
            assert_eq!(dst, want, "the default level against the scalar one");
            for level in Dispatch::available() {
                let mut got = dst.clone();
                let mut fresh = ResizeScratch::with_dispatch(level).expect("available");
                resize_area_with(view, &mut got, &mut fresh).expect("as above");
                assert_eq!(got, want, "{level:?} against the scalar level");
            }
            KEPT.with(|kept| {
                let mut got = dst.clone();
                resize_area_with(view, &mut got, &mut kept.borrow_mut()).expect("as above");
                assert_eq!(got, want, "a kept scratch against the scalar level");
            });
        }
        3 => {
            let window = if b.bool() {
                GroundWindow::BottomPart {
                    divisor: b.range(0, 20),
                }
            } else {
                GroundWindow::BottomRows(b.range(0, MAX_SIDE + 2))
            };
            if let Ok(sig) = ground_signature(view, &GroundParams { window }) {
                assert!((0.0..=255.0).contains(&sig.mean));
                assert!(sig.std >= 0.0 && sig.std <= 128.0);
                assert!(sig.count as usize <= w * h && sig.count >= 1);
            }
        }
        4 => {
            let sig = signature(&mut b);
            let criterion = if b.bool() {
                HorizonCriterion::Darker
            } else {
                HorizonCriterion::Differs {
                    k: b.f64_in(0.0, 5.0),
                }
            };
            let p = HorizonParams {
                mu1: b.f64_in(0.0, 1.0),
                mu2: b.f64_in(0.0, 1.0),
                criterion,
            };
            if let Ok(found) = find_horizon(view, &sig, &p) {
                if let Some(hz) = found {
                    assert!(hz.row < h && hz.count <= w && hz.count >= 1);
                }
                let mut dst = GrayImage::new(w, h).expect("small");
                horizon_display(view, found.map(|h| h.row), &mut dst)
                    .expect("a found horizon is inside the frame");
            }
            let mut dst = GrayImage::new(w, h).expect("small");
            let hz = horizon_of(&mut b, h);
            assert_eq!(
                horizon_display(view, hz, &mut dst).is_ok(),
                hz.is_none_or(|r| r < h)
            );
        }
        5 | 6 => {
            let sig = signature(&mut b);
            let p = LandmarkParams {
                mu2: b.f64_in(0.0, 1.0),
            };
            let hz = horizon_of(&mut b, h);
            let mut dst = GrayImage::new(w, h).expect("small");
            let r = if kernel == 5 {
                landmark_mask(view, &sig, hz, &p, &mut dst)
            } else {
                landmark_display(view, &sig, hz, &p, &mut dst)
            };
            if let Ok(n) = r {
                assert!(hz.is_none_or(|r| r < h));
                let first = hz.map_or(0, |r| r + 1);
                assert!(n <= w * (h - first));
                if kernel == 5 {
                    let marked = dst.as_raw().iter().filter(|&&v| v == LANDMARK).count();
                    assert_eq!(marked, n);
                }
            }
        }
        7 => {
            let first_row = b.range(0, h + 2);
            let p = RegionParams {
                beta: b.u8(),
                min_area: u64::from(b.u8() % 4),
            };
            let mut labels = LabelImage::new(w, h).expect("small");
            let mut out = Vec::new();
            let mut scratch = RegionScratch::default();
            match grow_regions(
                view,
                first_row,
                &p,
                &mut scratch,
                &mut out,
                Some(&mut labels),
            ) {
                Ok(n) => {
                    assert!(first_row <= h);
                    assert_eq!(n, out.len());
                    check_regions(&out, w, h, first_row);
                    let total: u64 = out.iter().map(|r| r.area).sum();
                    assert!(total as usize <= w * (h - first_row));
                    if p.min_area <= 1 {
                        // Every pixel of the rows is in exactly one region.
                        assert_eq!(total as usize, w * (h - first_row));
                    }
                    assert!(labels.as_raw().iter().all(|&l| l as usize <= n));
                }
                Err(_) => assert!(first_row > h),
            }
        }
        9 => {
            // A filter into an output of a possibly wrong size: must be an Err, not a panic.
            let filter = Denoise::ALL[b.range(0, Denoise::ALL.len() - 1)];
            let (ow, oh) = if b.bool() {
                (w, h)
            } else {
                (b.range(1, w + 2), b.range(1, h + 2))
            };
            let mut dst = GrayImage::new(ow, oh).expect("small");
            match denoise(view, &mut dst, filter) {
                Ok(()) => {
                    assert_eq!((ow, oh), (w, h));
                    if filter == Denoise::Off {
                        assert!(view.rows().zip(dst.view().rows()).all(|(a, b)| a == b));
                    }
                    // A smoothing filter never leaves the range of the frame's grey levels.
                    let lo = view.rows().flatten().min().copied().unwrap_or(0);
                    let hi = view.rows().flatten().max().copied().unwrap_or(255);
                    assert!(dst.as_raw().iter().all(|&p| (lo..=hi).contains(&p)));
                }
                Err(_) => assert_ne!((ow, oh), (w, h)),
            }
            if let Some(sigma) = noise_sigma(view, b.range(0, h + 2)) {
                assert!(sigma.is_finite() && sigma >= 0.0);
            }
        }
        _ => {
            // The mask and the intensity frame may disagree in size: must be an Err.
            let other = if b.bool() {
                Layout::draw(&mut b, 40, content)
            } else {
                l.clone()
            };
            let grey =
                GrayView::new(&other.data, other.width, other.height, other.stride).expect("fits");
            let p = RegionParams {
                beta: b.u8(),
                min_area: u64::from(b.u8() % 4),
            };
            let mut labels = LabelImage::new(w, h).expect("small");
            let mut out = Vec::new();
            let mut scratch = RegionScratch::default();
            match connected_components(view, grey, &p, &mut scratch, &mut out, Some(&mut labels)) {
                Ok(n) => {
                    assert_eq!((other.width, other.height), (w, h));
                    assert_eq!(n, out.len());
                    check_regions(&out, w, h, 0);
                    let fg = view.rows().flatten().filter(|&&v| v != 0).count();
                    let total: u64 = out.iter().map(|r| r.area).sum();
                    assert!(total as usize <= fg);
                    if p.min_area <= 1 {
                        assert_eq!(total as usize, fg);
                    }
                    assert!(labels.as_raw().iter().all(|&l| l as usize <= n));
                    // A fresh, never-cleared label image is painted whole, to the same labels.
                    let mut again = Vec::new();
                    let fresh = label_components_with(view, grey, &p, &mut scratch, &mut again)
                        .expect("the same inputs succeeded");
                    assert_eq!(fresh.as_raw(), labels.as_raw());
                    assert_eq!(again, out);
                }
                Err(_) => assert_ne!((other.width, other.height), (w, h)),
            }
            // Camera geometry on arbitrary pixels.
            if let Ok(cam) = CameraModel::thesis(w, h) {
                let (u, v) = (
                    b.f64_in(-10.0, w as f64 + 10.0),
                    b.f64_in(-10.0, h as f64 + 10.0),
                );
                if let Some(g) = cam.pixel_to_ground(u, v) {
                    assert!(g.x.is_finite() && g.y.is_finite());
                }
            }
        }
    }
});
