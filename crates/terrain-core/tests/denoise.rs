//! The denoising filters against a naive reference (per pixel, clamped coordinates, f64
//! weights, sorting for the median) on random sizes 1x1..300x300, strides and contents, at
//! every dispatch level this CPU runs; and their errors.

mod reference;

use proptest::prelude::*;
use reference::{Img, Style};
use terrain_core::denoise::{Denoise, denoise, denoise_dispatch, denoise_image};
use terrain_core::frame::{GrayImage, GrayView};
use terrain_core::simd::Dispatch;
use terrain_core::{Error, FrameError};

/// The naive filter: each output pixel from its window, coordinates clamped into the frame
/// (replicated border), the weighted mean rounded half up, the median by sorting.
fn naive(src: &Img, filter: Denoise) -> Img {
    let (w, h) = (src.w, src.h);
    let at = |x: isize, y: isize| {
        let x = x.clamp(0, w as isize - 1) as usize;
        let y = y.clamp(0, h as isize - 1) as usize;
        src.at(x, y) as f64
    };
    let weights: Vec<f64> = match filter {
        Denoise::Box3 | Denoise::Median3 => vec![1.0, 1.0, 1.0],
        Denoise::Gauss3 => vec![1.0, 2.0, 1.0],
        Denoise::Gauss5 => vec![1.0, 4.0, 6.0, 4.0, 1.0],
        _ => vec![1.0],
    };
    let r = (weights.len() / 2) as isize;
    let mut px = Vec::with_capacity(w * h);
    for y in 0..h as isize {
        for x in 0..w as isize {
            let mut window = Vec::new();
            let (mut sum, mut total) = (0.0, 0.0);
            for dy in -r..=r {
                for dx in -r..=r {
                    let wt = weights[(dy + r) as usize] * weights[(dx + r) as usize];
                    let p = at(x + dx, y + dy);
                    window.push(p);
                    sum += wt * p;
                    total += wt;
                }
            }
            let v = if filter == Denoise::Median3 {
                window.sort_by(f64::total_cmp);
                window[window.len() / 2]
            } else {
                // Round half up: the exact mean is a multiple of 1/total.
                (sum / total + 0.5).floor()
            };
            px.push(v as u8);
        }
    }
    Img { w, h, px }
}

/// Every level this CPU runs, and `Auto`.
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
        (0u8..=8).prop_map(|density| Style::Binary { density }),
    ]
}

/// Sides biased towards the SIMD boundaries (a 32-pixel step plus the window's reach).
fn side(max: usize) -> impl Strategy<Value = usize> {
    prop_oneof![
        1..=max.min(80),
        1..=max,
        prop::sample::select(vec![
            1usize, 2, 3, 4, 5, 31, 32, 33, 34, 35, 36, 37, 63, 64, 65, 66, 67, 68, 69, 300
        ])
        .prop_map(move |s| s.min(max)),
    ]
}

fn frame() -> impl Strategy<Value = (Vec<u8>, usize, usize, usize)> {
    (side(300), side(300), 0usize..70, style(), any::<u64>()).prop_map(|(w, h, pad, st, seed)| {
        let stride = w + pad;
        (reference::make_frame(w, h, stride, st, seed), w, h, stride)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    #[test]
    fn every_filter_and_level_equals_the_reference((data, w, h, stride) in frame()) {
        let view = GrayView::new(&data, w, h, stride).unwrap();
        let src = reference::unpack(&data, w, h, stride);
        // One output image reused across filters and levels, as a pipeline would.
        let mut dst = GrayImage::filled(w, h, 7).unwrap();
        for filter in Denoise::ALL {
            let want = naive(&src, filter);
            for level in levels() {
                denoise_dispatch(view, &mut dst, filter, level).unwrap();
                prop_assert_eq!(
                    dst.as_raw(),
                    &want.px[..],
                    "{} at {} on {}x{} (stride {})",
                    filter,
                    level,
                    w,
                    h,
                    stride
                );
            }
        }
    }
}

#[test]
fn off_copies_and_the_filters_keep_a_flat_frame() {
    let data: Vec<u8> = (0..12 * 9).map(|i| (i * 37 % 251) as u8).collect();
    let view = GrayView::new(&data, 10, 9, 12).unwrap();
    assert_eq!(denoise_image(view, Denoise::Off).unwrap(), view.to_image());
    let flat = GrayImage::filled(70, 40, 211).unwrap();
    for filter in Denoise::ALL {
        assert_eq!(
            denoise_image(flat.view(), filter).unwrap(),
            flat,
            "{filter}"
        );
    }
}

#[test]
fn a_single_bright_pixel_spreads_as_the_weights_say() {
    // 255 at (40, 20) of a black 80x40 frame: the box gives round(255 / 9) = 28 on the 3x3
    // around it, the binomial 255 * 4 / 16 at the centre, the median removes it.
    let mut img = GrayImage::new(80, 40).unwrap();
    *img.get_mut(40, 20).unwrap() = 255;
    let b = denoise_image(img.view(), Denoise::Box3).unwrap();
    assert_eq!(
        (b.get(39, 19), b.get(41, 21), b.get(42, 20)),
        (Some(28), Some(28), Some(0))
    );
    let g = denoise_image(img.view(), Denoise::Gauss3).unwrap();
    // 255 * 4 / 16 = 63.75, 255 * 2 / 16 = 31.875, 255 / 16 = 15.9375.
    assert_eq!(
        (g.get(40, 20), g.get(41, 20), g.get(41, 21)),
        (Some(64), Some(32), Some(16))
    );
    let g5 = denoise_image(img.view(), Denoise::Gauss5).unwrap();
    // 255 * 36 / 256 = 35.86; two columns off: 255 * 6 / 256 = 5.98.
    assert_eq!(
        (g5.get(40, 20), g5.get(42, 20), g5.get(43, 20)),
        (Some(36), Some(6), Some(0))
    );
    let m = denoise_image(img.view(), Denoise::Median3).unwrap();
    assert!(m.as_raw().iter().all(|&p| p == 0));
}

#[test]
fn a_wrong_destination_size_is_a_typed_error() {
    let src = GrayImage::filled(40, 30, 9).unwrap();
    let mut dst = GrayImage::new(40, 29).unwrap();
    for filter in Denoise::ALL {
        let err = denoise(src.view(), &mut dst, filter).unwrap_err();
        assert!(
            matches!(
                err,
                Error::Frame(FrameError::SizeMismatch {
                    got_w: 40,
                    got_h: 29,
                    want_w: 40,
                    want_h: 30,
                    ..
                })
            ),
            "{err}"
        );
    }
    // The destination is left alone.
    assert!(dst.as_raw().iter().all(|&p| p == 0));
}

#[test]
fn an_unsupported_level_is_a_typed_error() {
    let src = GrayImage::filled(40, 30, 9).unwrap();
    let mut dst = GrayImage::new(40, 30).unwrap();
    for level in [Dispatch::Avx2, Dispatch::Avx512, Dispatch::Neon] {
        let r = denoise_dispatch(src.view(), &mut dst, Denoise::Box3, level);
        if level.is_supported() {
            assert!(r.is_ok());
        } else {
            assert!(
                matches!(
                    r,
                    Err(Error::Param {
                        name: "dispatch",
                        ..
                    })
                ),
                "{r:?}"
            );
        }
    }
}

#[test]
fn names_parse_and_print() {
    for filter in Denoise::ALL {
        assert_eq!(filter.to_string().parse::<Denoise>().unwrap(), filter);
    }
    assert_eq!("Median3".parse::<Denoise>().unwrap(), Denoise::Median3);
    assert!(matches!(
        "bilateral".parse::<Denoise>(),
        Err(Error::Param { .. })
    ));
    assert_eq!(Denoise::default(), Denoise::Off);
}

#[test]
fn wide_rows_equal_the_reference() {
    // Many 32-pixel steps and an overlapping last step, on rows wider than the random sizes.
    for (w, h, stride) in [(1031, 5, 1040), (1920, 3, 1920), (37, 300, 64)] {
        let data = reference::make_frame(w, h, stride, Style::Noise, w as u64);
        let view = GrayView::new(&data, w, h, stride).unwrap();
        let src = reference::unpack(&data, w, h, stride);
        let mut dst = GrayImage::new(w, h).unwrap();
        for filter in Denoise::ALL {
            let want = naive(&src, filter);
            for level in levels() {
                denoise_dispatch(view, &mut dst, filter, level).unwrap();
                assert_eq!(dst.as_raw(), &want.px[..], "{filter} at {level} on {w}x{h}");
            }
        }
    }
}

#[test]
fn the_rule_filters_noisy_frames_only() {
    use terrain_core::denoise::{DenoiseParams, noise_sigma};
    use terrain_core::ground::{GroundParams, ground_signature};
    let g = GroundParams::default();
    // Seeded white noise of about 6.7 grey levels on a mean of 35 (the twin's 5 % light).
    let mut rng = reference::Prng(5);
    let noisy: Vec<u8> = (0..200 * 150)
        .map(|_| {
            let s: i32 = (0..4).map(|_| (rng.below(256)) as i32).sum::<i32>() - 510;
            (35 + s * 67 / 1478).clamp(0, 255) as u8
        })
        .collect();
    let noisy = GrayImage::from_vec(200, 150, noisy).unwrap();
    let sigma = noise_sigma(noisy.view(), 125).unwrap();
    assert!((5.5..8.0).contains(&sigma), "{sigma}");
    // A well-lit ground with a big dark rock in the window: spread, but no noise.
    let mut rock = GrayImage::filled(200, 150, 150).unwrap();
    for y in 130..150 {
        rock.row_mut(y)[20..90].fill(40);
    }
    assert!(noise_sigma(rock.view(), 125).unwrap() < 2.0);
    let p = DenoiseParams::default();
    assert!(p.validate().is_ok());
    let pick = |p: &DenoiseParams, img: &GrayImage| {
        let sig = ground_signature(img.view(), &g).unwrap();
        p.filter_for(img.view(), &sig, &g).unwrap()
    };
    let rock_sig = ground_signature(rock.view(), &g).unwrap();
    assert!(rock_sig.std > 0.14 * rock_sig.mean, "the rock spreads s_g");
    assert_eq!(pick(&p, &noisy), Denoise::Box3);
    assert_eq!(pick(&p, &rock), Denoise::Off);
    let spread_only = DenoiseParams {
        min_relative_noise: 0.0,
        ..p
    };
    assert_eq!(pick(&spread_only, &rock), Denoise::Box3);
    let flat = GrayImage::filled(200, 150, 99).unwrap();
    assert_eq!(pick(&p, &flat), Denoise::Off);
    let always = DenoiseParams {
        filter: Denoise::Median3,
        min_relative_std: 0.0,
        min_relative_noise: 0.0,
        ..DenoiseParams::default()
    };
    assert_eq!(pick(&always, &flat), Denoise::Median3);
    assert_eq!(pick(&DenoiseParams::off(), &noisy), Denoise::Off);
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        for p in [
            DenoiseParams {
                min_relative_std: bad,
                ..DenoiseParams::default()
            },
            DenoiseParams {
                min_relative_noise: bad,
                ..DenoiseParams::default()
            },
        ] {
            assert!(matches!(p.validate(), Err(Error::Param { .. })), "{bad}");
            let sig = ground_signature(noisy.view(), &g).unwrap();
            assert!(p.filter_for(noisy.view(), &sig, &g).is_err());
        }
    }
    // Too few rows to measure: no estimate.
    assert_eq!(noise_sigma(noisy.view(), 148), None);
}
