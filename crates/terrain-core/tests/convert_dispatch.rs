//! The colour conversions and the area resize at every dispatch level (forced scalar
//! included) against the naive reference and against each other, over widths around the SIMD
//! block sizes (tails), strides, odd sizes and random contents.

mod reference;

use proptest::prelude::*;
use reference::{Img, Style};
use terrain_core::convert::{
    PixelFormat, ResizeScratch, resize_area_with, to_gray, to_gray_dispatch,
};
use terrain_core::frame::{GrayImage, GrayView};
use terrain_core::simd::Dispatch;

const FORMATS: [PixelFormat; 5] = PixelFormat::ALL;

/// Every level this CPU runs, and `Auto`.
fn levels() -> Vec<Dispatch> {
    let mut v: Vec<Dispatch> = Dispatch::available().collect();
    v.push(Dispatch::Auto);
    v
}

fn img_of(g: &GrayImage) -> Img {
    Img {
        w: g.width(),
        h: g.height(),
        px: g.as_raw().to_vec(),
    }
}

/// Widths biased towards the block sizes of the kernels (8 and 32 pixels).
fn width(max: usize) -> impl Strategy<Value = usize> {
    prop_oneof![
        1..=max,
        prop::sample::select(vec![
            1usize, 2, 7, 8, 9, 30, 31, 32, 33, 34, 63, 64, 65, 95, 96, 97, 127, 128, 129, 200,
        ])
        .prop_map(move |s| s.min(max)),
    ]
}

fn style() -> impl Strategy<Value = Style> {
    prop_oneof![
        Just(Style::Noise),
        Just(Style::Palette),
        Just(Style::Terrain),
        (0u8..=8).prop_map(|density| Style::Binary { density }),
    ]
}

/// A colour source: random bytes, or bytes all 0 or all 255 (the extremes of the sums).
fn colour_source(len: usize, kind: u8, seed: u64) -> Vec<u8> {
    let mut rng = reference::Prng(seed);
    (0..len)
        .map(|_| match kind {
            0 => 0,
            1 => 255,
            2 => [0, 255][(rng.next() & 1) as usize],
            _ => rng.byte(),
        })
        .collect()
}

/// Every level resizes `view` to `dw x dh` as the forced scalar path does.
fn every_level_resizes_as_scalar(
    view: GrayView<'_>,
    dw: usize,
    dh: usize,
) -> Result<(), TestCaseError> {
    let mut want = GrayImage::new(dw, dh).unwrap();
    let mut scalar = ResizeScratch::with_dispatch(Dispatch::Scalar).unwrap();
    resize_area_with(view, &mut want, &mut scalar).unwrap();
    for level in levels() {
        let mut scratch = ResizeScratch::with_dispatch(level).unwrap();
        let mut dst = GrayImage::filled(dw, dh, 0x5A).unwrap();
        resize_area_with(view, &mut dst, &mut scratch).unwrap();
        let (w, h) = (view.width(), view.height());
        prop_assert_eq!(&dst, &want, "{}x{} -> {}x{} at {}", w, h, dw, dh, level);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn to_gray_every_level_matches_reference(
        w in width(200), h in 1usize..=6, pad in prop_oneof![Just(0usize), 0usize..70],
        f in 0usize..5, kind in 0u8..6, extra in 0usize..3, seed: u64,
    ) {
        let format = FORMATS[f];
        let w = if format == PixelFormat::Yuyv { (w + 1) & !1 } else { w };
        let row = w * format.bytes_per_pixel();
        let stride = row + pad;
        // `extra` bytes past the last row: nothing may read them into the result.
        let src = colour_source((h - 1) * stride + row + extra, kind, seed);
        let want = reference::to_gray(&src, w, h, stride, f as u8);
        for level in levels() {
            let mut dst = GrayImage::filled(w, h, 0x5A).unwrap();
            to_gray_dispatch(&src, w, h, stride, format, &mut dst, level).unwrap();
            prop_assert_eq!(&img_of(&dst), &want, "{:?} at {}", format, level);
        }
        let mut dst = GrayImage::new(w, h).unwrap();
        to_gray(&src, w, h, stride, format, &mut dst).unwrap();
        prop_assert_eq!(&img_of(&dst), &want);
    }

    #[test]
    fn resize_every_level_matches_reference(
        w in width(64), h in 1usize..=40, pad in 0usize..40, style in style(),
        dw in width(72), dh in 1usize..=44, seed: u64,
    ) {
        let stride = w + pad;
        let data = reference::make_frame(w, h, stride, style, seed);
        let view = GrayView::new(&data, w, h, stride).unwrap();
        let want = reference::resize_area(&reference::unpack(&data, w, h, stride), dw, dh);
        for level in levels() {
            let mut scratch = ResizeScratch::with_dispatch(level).unwrap();
            let mut dst = GrayImage::filled(dw, dh, 0x5A).unwrap();
            resize_area_with(view, &mut dst, &mut scratch).unwrap();
            prop_assert_eq!(&img_of(&dst), &want, "{}x{} -> {}x{} at {}", w, h, dw, dh, level);
        }
    }

    /// Mild ratios (the horizontal-first and halving kernels): outputs of 32 to 300 columns,
    /// sources of 1 to 3.6 times as many columns and 0.5 to 4.2 times as many rows, random or
    /// all-255 frames; every level equals the forced scalar path.
    #[test]
    fn resize_mild_ratios_every_level_matches_scalar(
        dw in 32usize..=300, dh in 1usize..=40, rx in 10usize..=36, ry in 5usize..=42,
        halve in any::<bool>(), pad in 0usize..20, flat in any::<bool>(), seed: u64,
    ) {
        let (w, h) = if halve { (2 * dw, 2 * dh) } else { (dw * rx / 10, (dh * ry / 10).max(1)) };
        let stride = w + pad;
        let data = if flat {
            vec![255u8; stride * h]
        } else {
            reference::make_frame(w, h, stride, Style::Noise, seed)
        };
        let view = GrayView::new(&data, w, h, stride).unwrap();
        every_level_resizes_as_scalar(view, dw, dh)?;
    }

    /// Larger frames (the naive reference is too slow there): every level equals the forced
    /// scalar path, which the test above holds to the reference.
    #[test]
    fn resize_large_every_level_matches_scalar(
        w in 32usize..=700, h in 1usize..=300, pad in 0usize..40, style in style(),
        dw in 1usize..=240, dh in 1usize..=220, seed: u64,
    ) {
        let stride = w + pad;
        let data = reference::make_frame(w, h, stride, style, seed);
        let view = GrayView::new(&data, w, h, stride).unwrap();
        every_level_resizes_as_scalar(view, dw, dh)?;
    }
}

/// Flat frames of every level from 0 to 255 (the largest sums: 255 everywhere) resize to
/// themselves at every level, for downscales, upscales and identities.
#[test]
fn flat_frames_resize_to_themselves() {
    for &(w, h, dw, dh) in &[
        (640, 480, 200, 150),
        (1920, 1080, 200, 150),
        (333, 77, 123, 45),
        (64, 40, 64, 40),
        (40, 33, 97, 70),
    ] {
        for v in [0u8, 1, 127, 128, 254, 255] {
            let src = GrayImage::filled(w, h, v).unwrap();
            for level in levels() {
                let mut scratch = ResizeScratch::with_dispatch(level).unwrap();
                let mut dst = GrayImage::new(dw, dh).unwrap();
                resize_area_with(src.view(), &mut dst, &mut scratch).unwrap();
                assert!(
                    dst.as_raw().iter().all(|&p| p == v),
                    "{w}x{h} of {v} -> {dw}x{dh} at {level}"
                );
            }
        }
    }
}

/// A 1080p frame to 200x150 and to an arbitrary size, on stripes that put many sums exactly
/// half-way between two grey levels: every level equals the scalar path.
#[test]
fn full_hd_resizes_agree() {
    let (w, h) = (1920, 1080);
    let mut rng = reference::Prng(11);
    let frames = [
        GrayImage::from_vec(
            w,
            h,
            (0..w * h).map(|i| [0, 255][(i / w + i % w) % 2]).collect(),
        )
        .unwrap(),
        GrayImage::from_vec(w, h, (0..w * h).map(|_| rng.byte()).collect()).unwrap(),
    ];
    for frame in &frames {
        for (dw, dh) in [(200, 150), (710, 400), (1920, 1080), (64, 9)] {
            let mut want = GrayImage::new(dw, dh).unwrap();
            let mut scalar = ResizeScratch::with_dispatch(Dispatch::Scalar).unwrap();
            resize_area_with(frame.view(), &mut want, &mut scalar).unwrap();
            for level in levels() {
                let mut scratch = ResizeScratch::with_dispatch(level).unwrap();
                let mut dst = GrayImage::new(dw, dh).unwrap();
                resize_area_with(frame.view(), &mut dst, &mut scratch).unwrap();
                assert_eq!(dst, want, "{w}x{h} -> {dw}x{dh} at {level}");
            }
        }
    }
}

/// Sizes that take each of the AVX2 resize paths: 16-bit column sums (small reduced row
/// weights, at most 16 taps), 16-bit row sums widened to 32 bits (more taps, or reduced output
/// rows over 128 units), and 32-bit row sums (reduced row weights over 64, or output rows over
/// 257 units); every level equals the scalar path.
#[test]
fn every_resize_path_agrees() {
    let mut rng = reference::Prng(23);
    for &(w, h, dw, dh) in &[
        (640, 480, 200, 150), // 16-bit sums
        (700, 40, 20, 10),    // 36 taps: 16-bit rows, 32-bit columns
        (300, 131, 77, 50),   // 131 units per output row: widened
        (100, 263, 40, 100),  // 263 units per output row: 32-bit rows
        (333, 200, 120, 199), // row weights up to 199: 32-bit rows
        (97, 50, 300, 170),   // enlarging
        (33, 300, 8, 7),      // narrow frames: one 32-column block
        (31, 20, 9, 7),       // narrower than a block: scalar passes
    ] {
        let pad = rng.below(5) as usize;
        let data: Vec<u8> = (0..(w + pad) * h).map(|_| rng.byte()).collect();
        let view = GrayView::new(&data, w, h, w + pad).unwrap();
        let mut want = GrayImage::new(dw, dh).unwrap();
        let mut scalar = ResizeScratch::with_dispatch(Dispatch::Scalar).unwrap();
        resize_area_with(view, &mut want, &mut scalar).unwrap();
        if w * h * dw * dh <= 5_000_000 {
            let reference =
                reference::resize_area(&reference::unpack(&data, w, h, w + pad), dw, dh);
            assert_eq!(img_of(&want), reference, "{w}x{h} -> {dw}x{dh}");
        }
        for level in levels() {
            let mut scratch = ResizeScratch::with_dispatch(level).unwrap();
            let mut dst = GrayImage::new(dw, dh).unwrap();
            resize_area_with(view, &mut dst, &mut scratch).unwrap();
            assert_eq!(dst, want, "{w}x{h} -> {dw}x{dh} at {level}");
        }
    }
}

/// Sizes that take each mode of the AVX2 horizontal-first path (the plans are asserted in
/// `convert/resize.rs`'s unit tests): 16-bit sums with 1, 2 and 3 word pairs per output, `f32` and
/// multiply-shift divisions of 32-bit sums, of 16-bit and of 32-bit row sums; with the edges of its blocks (sources of 16
/// columns, outputs of 32 and 33 columns, one row, up to 5 source rows per output row) and of
/// the neighbouring sizes that fall back to the other paths. Random, all-255 and all-0 frames,
/// padded rows; every level equals the scalar path, which equals the reference.
#[test]
fn horizontal_first_modes_agree() {
    agree_on(
        &[
            (320, 240, 200, 150), // 16-bit sums, 2 pairs, 3 rows per output row
            (640, 480, 200, 150), // 16-bit, 2 pairs, 4 rows
            (340, 100, 100, 50),  // 16-bit, 3 pairs
            (64, 48, 32, 24),     // exact halving: the halving kernel
            (16, 1, 32, 1),       // narrowest source, one row, enlarging
            (16, 9, 33, 40),      // 33 outputs: the last block moved back
            (200, 150, 74, 56),   // 32-bit sums, f32 division
            (97, 50, 300, 170),   // enlarging, f32 division
            (257, 257, 100, 100), // 32-bit sums, multiply-shift division
            (257, 301, 100, 100), // multiply-shift, up to 5 rows per output row
            (640, 480, 237, 178), // 32-bit row sums (over 16 bits), multiply-shift division
            (600, 40, 259, 20),   // 32-bit row sums, f32 division
            (120, 400, 110, 100), // 4 source rows per output row and a mild width ratio
            (120, 401, 110, 100), // just over 4: the other paths
            (15, 40, 32, 20),     // a source narrower than 16: the other paths
            (64, 40, 31, 20),     // an output narrower than 32: the other paths
        ],
        31,
    );
}

/// Every level against the scalar path (and the scalar path against the reference when the
/// reference is quick enough) on random, all-255 and all-0 frames with padded rows, each size
/// resized twice with one scratch.
fn agree_on(cases: &[(usize, usize, usize, usize)], seed: u64) {
    let mut rng = reference::Prng(seed);
    for &(w, h, dw, dh) in cases {
        let pad = rng.below(9) as usize;
        let stride = w + pad;
        let frames = [
            (0..stride * h).map(|_| rng.byte()).collect::<Vec<u8>>(),
            vec![255u8; stride * h],
            vec![0u8; stride * h],
        ];
        for data in &frames {
            let view = GrayView::new(data, w, h, stride).unwrap();
            let mut want = GrayImage::new(dw, dh).unwrap();
            let mut scalar = ResizeScratch::with_dispatch(Dispatch::Scalar).unwrap();
            resize_area_with(view, &mut want, &mut scalar).unwrap();
            if w * h * dw * dh <= 3_000_000 {
                let reference =
                    reference::resize_area(&reference::unpack(data, w, h, stride), dw, dh);
                assert_eq!(img_of(&want), reference, "{w}x{h} -> {dw}x{dh}");
            }
            for level in levels() {
                let mut scratch = ResizeScratch::with_dispatch(level).unwrap();
                let mut dst = GrayImage::filled(dw, dh, 0x5A).unwrap();
                for _ in 0..2 {
                    resize_area_with(view, &mut dst, &mut scratch).unwrap();
                    assert_eq!(dst, want, "{w}x{h} -> {dw}x{dh} at {level}");
                }
            }
        }
    }
}

/// Sizes that take each `pmaddubsw` kernel of the horizontal-first path (the plans and their
/// tables are checked in `convert/resize.rs`'s unit tests, `byte_weight_plans`): 8 outputs a lane with
/// one pair (a 32-byte load and no shuffle on halved columns, shuffled at 3 : 2 and when
/// enlarging) and two pairs (8 : 5), 4 outputs a lane (16 : 5, 100 : 37, taps paired largest
/// with smallest at 192 : 71); periods that do not divide the width (100 or 201 outputs, the
/// last block moved back), 32 and 33 outputs, one output row, and the neighbours that fall back
/// to the `pmaddwd` kernel (weights over 127, pairs over 128).
#[test]
fn byte_weight_kernels_agree() {
    agree_on(
        &[
            (640, 48, 320, 30),   // one pair, halved columns: no shuffle
            (64, 48, 32, 30),     // the same, 32 outputs: one block
            (66, 7, 33, 5),       // halved columns, 33 outputs: the last block moved back
            (48, 20, 32, 20),     // 3 : 2, one pair
            (150, 40, 100, 30),   // 3 : 2, 100 outputs
            (16, 9, 33, 40),      // enlarging, one pair
            (97, 50, 300, 170),   // enlarging 97 : 300
            (320, 240, 200, 150), // 8 : 5, two pairs
            (160, 40, 100, 30),   // 8 : 5, 100 outputs
            (320, 3, 200, 1),     // 8 : 5, one output row
            (268, 20, 201, 15),   // 4 : 3, 201 outputs
            (640, 480, 200, 150), // 16 : 5, four outputs a lane
            (200, 150, 74, 56),   // 100 : 37, 32-bit row sums (f32 division)
            (320, 240, 118, 89),  // 160 : 59
            (384, 60, 142, 30),   // 192 : 71: in order a pair would saturate
            (1920, 1080, 710, 400),
            (257, 40, 130, 20),   // weights over 127: the pmaddwd kernel
            (257, 257, 100, 100), // pairs over 128: the pmaddwd kernel
        ],
        41,
    );
}

/// Sizes that take the fused kernel of the horizontal-first path (`pmaddubsw` columns and
/// 16-bit sums without the ring, `fused_rows` in `convert/resize/x86.rs`; the plans are checked
/// in `convert/resize.rs`'s `fused_plans`): every column kernel (halved columns with no shuffle,
/// one pair shuffled, enlarging, two pairs, four outputs a lane) times row ratios that give
/// every pair of output rows it takes two at a time (2 + 2 rows with and without a shared row,
/// 2 + 3, 3 + 2, 3 + 3 both ways, and for four outputs a lane 4 + 4 both ways, 4 + 5, 5 + 4,
/// 5 + 5) and the counts it takes one row at a time (1 to 5 source rows, 1 to 4 with four
/// outputs a lane; one output row);
/// outputs of 32, 33, 40, 100, 200, 201 and 320 columns (periods and blocks that do not divide
/// them). Random, all-0 and all-255 frames with padded rows, then sub-views of a larger frame.
#[test]
fn fused_kernels_agree() {
    let columns = [
        (640, 320), // halved columns: one 32-byte load, no shuffle
        (66, 33),   // halved columns, 33 outputs
        (48, 32),   // 3 : 2, one pair
        (16, 33),   // enlarging, one pair
        (320, 200), // 8 : 5, two pairs
        (160, 100), // 8 : 5, 100 outputs
        (268, 201), // 4 : 3, one pair, 201 outputs
        (640, 200), // 16 : 5, four outputs a lane (14 or 19 rows to 5: the ring)
        (130, 40),  // 13 : 4, four outputs a lane, 40 outputs
    ];
    // The pairs of output rows each takes two at a time (`A + B` rows, `A` sharing one with
    // `B` or not); the 4 and 5 row pairs with four outputs a lane only, one at a time otherwise.
    let rows = [
        (1, 1),  // one row of 1 row
        (3, 1),  // one row of 3 rows
        (4, 2),  // 2 + 2
        (3, 2),  // 2 + 2 sharing one
        (5, 3),  // 2 + 3 sharing one, then one of 2
        (14, 8), // 2 + 3 and 3 + 2 sharing one
        (6, 2),  // 3 + 3
        (10, 4), // 3 + 3 sharing one
        (14, 5), // 3 and 4 rows: one at a time; 4 + 4 sharing one
        (8, 2),  // 4 + 4
        (14, 4), // 4 + 4 sharing one
        (11, 3), // 4 + 5 sharing one, then one of 4
        (15, 4), // 4 + 5 and 5 + 4 sharing one
        (19, 5), // 4 + 5 and 5 + 5 sharing one, then one of 4
    ];
    let cases: Vec<_> = columns
        .iter()
        .flat_map(|&(w, dw)| rows.iter().map(move |&(h, dh)| (w, h, dw, dh)))
        .collect();
    agree_on(&cases, 47);
    let mut rng = reference::Prng(53);
    for &(w, h, dw, dh) in &cases {
        let (x, y, stride, total_h) = (5, 2, w + 13, h + 3);
        for data in [
            (0..stride * total_h)
                .map(|_| rng.byte())
                .collect::<Vec<u8>>(),
            vec![255u8; stride * total_h],
        ] {
            let whole = GrayView::new(&data, w + 13, total_h, stride).unwrap();
            let view = whole.sub_view(x, y, w, h).unwrap();
            every_level_resizes_as_scalar(view, dw, dh)
                .unwrap_or_else(|e| panic!("sub-view at ({x}, {y}): {e}"));
        }
    }
}

/// Sizes that take the vertical-first kernel with 16-bit column sums for large ratios
/// (`resize_narrow16` in `convert/resize/x86.rs`; the plans are checked in `convert/resize.rs`'s
/// `narrow16_plans`): ratios from 2.5 to 12.8, 8 and 16 taps per output, `f32` and
/// multiply-shift divisions, 1 to 8 pairs of rows per output row (an odd row paired with itself)
/// and beyond (the general vertical pass), the largest column sums (`255 * 127`), sources and
/// outputs that are not a multiple of 16 or 32 columns or of the period (the last step moved
/// back), 16 and 17 outputs, one output row, and the neighbours on other paths (15 outputs,
/// 1-pixel outputs). Random, all-0 and all-255 frames with padded rows, then sub-views of a
/// larger frame.
#[test]
fn large_ratio_kernels_agree() {
    let cases = [
        (1280, 720, 200, 150),  // 6.4 x 4.8: 8 taps, 3 pairs
        (1920, 1080, 200, 150), // 9.6 x 7.2: 16 taps, 4 pairs
        (500, 500, 200, 100),   // 2.5 x 5: 5 rows, the last paired with itself
        (1200, 600, 100, 50),   // 12 x 12: 6 pairs
        (1220, 610, 100, 50),   // 12.2 x 12.2: 7 pairs
        (1283, 720, 201, 150),  // multiply-shift; 201 outputs, 1283 columns
        (1921, 1080, 200, 150), // multiply-shift, 16 taps
        (300, 254, 47, 16),     // 9 pairs: the general vertical pass; sums up to 255 * 127
        (300, 254, 33, 18),     // 8 pairs, sums up to 255 * 127
        (1280, 1000, 100, 50),  // 10 pairs
        (200, 480, 17, 40),     // 17 outputs: the last step moved back
        (200, 480, 16, 40),     // one step of 16 outputs
        (200, 480, 15, 40),     // 15 outputs: the other loop
        (640, 96, 64, 1),       // one output row
        (1920, 1080, 1, 1),     // one pixel: the other paths
        (700, 300, 1, 30),
    ];
    agree_on(&cases, 59);
    let mut rng = reference::Prng(61);
    for &(w, h, dw, dh) in &cases[..12] {
        let (x, y, stride, total_h) = (7, 3, w + 21, h + 5);
        for data in [
            (0..stride * total_h)
                .map(|_| rng.byte())
                .collect::<Vec<u8>>(),
            vec![255u8; stride * total_h],
        ] {
            let whole = GrayView::new(&data, w + 21, total_h, stride).unwrap();
            let view = whole.sub_view(x, y, w, h).unwrap();
            every_level_resizes_as_scalar(view, dw, dh)
                .unwrap_or_else(|e| panic!("sub-view at ({x}, {y}): {e}"));
        }
    }
}

/// The ring of the horizontal-first path (`resize_hfirst` and `resize_hfirst_wide` in
/// `convert/resize/x86.rs`), whose ring slots and row-pair weights per output row are tables
/// made once per size (`row_offs`, `pair_words`): each vertical mode (16-bit sums, 32-bit sums
/// with the `f32` or multiply-shift division, 32-bit row sums with either) times 1 to 5 source
/// rows per output row (1 to 3 pairs, an odd last row paired with itself, rings of 1 to 5 rows
/// that wrap at every count), one output row, then every size in turn through one scratch per
/// level, so each size's tables replace the last one's.
#[test]
fn ring_row_tables_agree() {
    let columns = [
        (180, 50),  // 18 : 5, 5 taps: the pmaddwd kernel, 16-bit sums when d is small
        (200, 74),  // 100 : 37, four outputs a lane, 32-bit sums (f32 at 150 : 56)
        (257, 100), // weights over 127: the pmaddwd kernel, multiply-shift division
        (640, 237), // 32-bit row sums, multiply-shift
        (600, 259), // 32-bit row sums, f32
    ];
    let rows = [
        (20, 20), // 1 row
        (30, 20), // 2 rows (1.5)
        (50, 20), // 3 rows (2.5)
        (59, 20), // 3 and 4 rows
        (79, 20), // 4 and 5 rows
        (80, 20), // 4 rows
        (5, 2),   // 3 rows, 2 output rows
        (4, 1),   // one output row of 4 rows
        (150, 56),
        (240, 89),
    ];
    let cases: Vec<_> = columns
        .iter()
        .flat_map(|&(w, dw)| rows.iter().map(move |&(h, dh)| (w, h, dw, dh)))
        .collect();
    agree_on(&cases, 67);
    let mut rng = reference::Prng(71);
    let frames: Vec<Vec<u8>> = cases
        .iter()
        .map(|&(w, h, _, _)| (0..w * h).map(|_| rng.byte()).collect())
        .collect();
    let mut scalar = ResizeScratch::with_dispatch(Dispatch::Scalar).unwrap();
    for level in levels() {
        let mut scratch = ResizeScratch::with_dispatch(level).unwrap();
        for (&(w, h, dw, dh), data) in cases
            .iter()
            .zip(&frames)
            .chain(cases.iter().zip(&frames).rev())
        {
            let view = GrayView::new(data, w, h, w).unwrap();
            let mut want = GrayImage::new(dw, dh).unwrap();
            resize_area_with(view, &mut want, &mut scalar).unwrap();
            let mut dst = GrayImage::filled(dw, dh, 0x5A).unwrap();
            resize_area_with(view, &mut dst, &mut scratch).unwrap();
            assert_eq!(dst, want, "{w}x{h} -> {dw}x{dh} at {level}, scratch reused");
        }
    }
}

/// Exact halving (its own AVX2 kernel from 32 outputs on): widths around its 32-output blocks,
/// one row, odd and even sizes, and 31 outputs (the other paths).
#[test]
fn halving_agrees() {
    agree_on(
        &[
            (64, 2, 32, 1),
            (66, 40, 33, 20),
            (126, 10, 63, 5),
            (128, 6, 64, 3),
            (130, 30, 65, 15),
            (640, 480, 320, 240),
            (1920, 1080, 960, 540),
            (62, 40, 31, 20),
            (64, 41, 32, 20),
        ],
        43,
    );
}

/// A source too large for 32-bit sums of the plain weights (6000x3000: the scalar path sums in
/// 64 bits) still resizes exactly at every level, random and all-255 (the largest sums).
#[test]
fn huge_source_resizes_agree() {
    let (w, h) = (6000, 3000);
    let mut rng = reference::Prng(3);
    let noise: Vec<u8> = (0..w * h).map(|_| rng.byte()).collect();
    for data in [noise, vec![255u8; w * h]] {
        let view = GrayView::packed(&data, w, h).unwrap();
        for (dw, dh) in [(300, 270), (256, 135)] {
            let mut want = GrayImage::new(dw, dh).unwrap();
            let mut scalar = ResizeScratch::with_dispatch(Dispatch::Scalar).unwrap();
            resize_area_with(view, &mut want, &mut scalar).unwrap();
            for level in levels() {
                let mut scratch = ResizeScratch::with_dispatch(level).unwrap();
                let mut dst = GrayImage::new(dw, dh).unwrap();
                resize_area_with(view, &mut dst, &mut scratch).unwrap();
                assert_eq!(dst, want, "{w}x{h} -> {dw}x{dh} at {level}");
            }
        }
    }
}

/// One scratch switched between levels and sizes gives each level's bytes (the tables of one
/// size are not reused for another, the column buffer's padding stays zero).
#[test]
fn one_scratch_across_levels_and_sizes() {
    let mut rng = reference::Prng(5);
    let src = GrayImage::from_vec(301, 97, (0..301 * 97).map(|_| rng.byte()).collect()).unwrap();
    let mut scratch = ResizeScratch::default();
    assert_eq!(scratch.dispatch(), Dispatch::Auto);
    for (dw, dh) in [
        (200, 50),
        (33, 20),
        (301, 97),
        (7, 3),
        (200, 50),
        (450, 120),
    ] {
        let mut want = GrayImage::new(dw, dh).unwrap();
        let mut fresh = ResizeScratch::with_dispatch(Dispatch::Scalar).unwrap();
        resize_area_with(src.view(), &mut want, &mut fresh).unwrap();
        for level in levels() {
            scratch.set_dispatch(level).unwrap();
            let mut dst = GrayImage::new(dw, dh).unwrap();
            resize_area_with(src.view(), &mut dst, &mut scratch).unwrap();
            assert_eq!(dst, want, "301x97 -> {dw}x{dh} at {level}");
        }
    }
}

/// Every `(R, G, B)` at every SIMD level in each colour format, against the reference luma:
/// the AVX2 kernels reach the 14-bit sum through factorised weights (`convert/x86.rs`), so
/// their arithmetic is checked on all 2^24 inputs, not on samples (the scalar level is the
/// reference's formula; `kernels.rs` and the tests above check it). One 256 x 256 frame per red
/// value and format (green down, blue across, alpha varying), packed, then with a padded stride
/// every 17th red value (rows of 256 pixels: a first, middle and last block in each). Plain
/// index loops: this runs unoptimised in `cargo test`.
#[test]
fn every_colour_matches_reference() {
    let levels: Vec<Dispatch> = Dispatch::available()
        .filter(|&l| l != Dispatch::Scalar)
        .collect();
    // (format, source, offset of red in a pixel); green, blue and alpha are set once.
    let mut frames = PixelFormat::ALL[..4]
        .iter()
        .map(|&format| {
            let bpp = format.bytes_per_pixel();
            let red = if matches!(format, PixelFormat::Rgb8 | PixelFormat::Rgba8) {
                0
            } else {
                2
            };
            let mut src = vec![0u8; bpp * 256 * 256];
            for i in 0..256 * 256 {
                src[bpp * i + 1] = (i >> 8) as u8;
                src[bpp * i + 2 - red] = i as u8;
                if bpp == 4 {
                    src[bpp * i + 3] = (i as u8).wrapping_mul(37) ^ 0xA5;
                }
            }
            (format, src, red)
        })
        .collect::<Vec<_>>();
    let mut want = vec![0u8; 256 * 256];
    for r in 0..=255u8 {
        for (i, w) in want.iter_mut().enumerate() {
            *w = reference::luma(r, (i >> 8) as u8, i as u8);
        }
        for (format, src, red) in &mut frames {
            let (format, bpp) = (*format, format.bytes_per_pixel());
            let mut at = *red;
            while at < src.len() {
                src[at] = r;
                at += bpp;
            }
            let row = 256 * bpp;
            let padded: Option<Vec<u8>> = (r % 17 == 0).then(|| {
                let mut p = vec![r; 256 * (row + 5)];
                for y in 0..256 {
                    p[y * (row + 5)..][..row].copy_from_slice(&src[y * row..][..row]);
                }
                p
            });
            for &level in &levels {
                let mut dst = GrayImage::filled(256, 256, 0x5A).unwrap();
                to_gray_dispatch(src, 256, 256, row, format, &mut dst, level).unwrap();
                assert!(dst.as_raw() == want, "{format:?} at {level}, R = {r}");
                if let Some(p) = &padded {
                    let mut dst = GrayImage::filled(256, 256, 0x5A).unwrap();
                    to_gray_dispatch(p, 256, 256, row + 5, format, &mut dst, level).unwrap();
                    assert!(
                        dst.as_raw() == want,
                        "{format:?} padded at {level}, R = {r}"
                    );
                }
            }
        }
    }
}

/// A level this CPU cannot run is a typed error, for the conversion and for the scratch.
#[test]
fn unsupported_levels_are_errors() {
    let src = [1u8, 2, 3];
    for level in [Dispatch::Avx2, Dispatch::Avx512, Dispatch::Neon] {
        let mut dst = GrayImage::new(1, 1).unwrap();
        let r = to_gray_dispatch(&src, 1, 1, 3, PixelFormat::Rgb8, &mut dst, level);
        assert_eq!(r.is_ok(), level.is_supported());
        assert_eq!(
            ResizeScratch::with_dispatch(level).is_ok(),
            level.is_supported()
        );
        let mut scratch = ResizeScratch::default();
        assert_eq!(scratch.set_dispatch(level).is_ok(), level.is_supported());
        if !level.is_supported() {
            assert_eq!(
                scratch.dispatch(),
                Dispatch::Auto,
                "a failed set keeps the level"
            );
        }
    }
}
