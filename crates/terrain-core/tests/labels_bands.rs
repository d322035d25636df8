//! Connected components labelled by bands of two rows, against the naive reference at every
//! dispatch level: pieces joined only diagonally across the boundary between two bands or
//! inside one, odd heights, widths that are not a multiple of 64, one-row and one-column
//! masks, and frames too wide for the bands' prefix sums.

mod reference;

use reference::{Img, PixelSet, Prng};
use terrain_core::frame::{GrayView, LabelImage};
use terrain_core::regions::{
    Region, RegionParams, RegionScratch, connected_components, label_components_with,
};
use terrain_core::simd::Dispatch;

/// Every level this CPU runs, and `Auto`.
fn levels() -> Vec<Dispatch> {
    let mut v: Vec<Dispatch> = Dispatch::available().collect();
    v.push(Dispatch::Auto);
    v
}

/// The regions of `mask` (packed, `w` x `h`) with the grey levels `grey` equal the
/// reference's components in raster order of their first pixel, with their exact statistics,
/// at every level: with a label image painted over a stale one, without one, and into a
/// fresh one. Returns the label image.
fn check(mask: &[u8], grey: &[u8], w: usize, h: usize) -> LabelImage {
    let want = reference::components(&reference::unpack(mask, w, h, w));
    let img: Img = reference::unpack(grey, w, h, w);
    let (mv, gv) = (
        GrayView::packed(mask, w, h).unwrap(),
        GrayView::packed(grey, w, h).unwrap(),
    );
    let params = RegionParams::default();
    let mut first: Option<LabelImage> = None;
    for level in levels() {
        let mut scratch = RegionScratch::with_dispatch(level).unwrap();
        let (mut out, mut plain, mut fresh_out) = (Vec::new(), Vec::new(), Vec::new());
        let mut labels = LabelImage::new(w, h).unwrap();
        labels.as_raw_mut().fill(u32::MAX);
        connected_components(mv, gv, &params, &mut scratch, &mut out, Some(&mut labels)).unwrap();
        assert_regions(&out, &labels, &want, &img, level, w, h);
        connected_components(mv, gv, &params, &mut scratch, &mut plain, None).unwrap();
        assert_eq!(plain, out, "{level} {w}x{h}");
        let fresh = label_components_with(mv, gv, &params, &mut scratch, &mut fresh_out).unwrap();
        assert_eq!(fresh_out, out, "{level} {w}x{h}");
        assert_eq!(fresh.as_raw(), labels.as_raw(), "{level} {w}x{h}");
        if let Some(f) = &first {
            assert_eq!(f.as_raw(), labels.as_raw(), "{level} {w}x{h}");
        }
        first = Some(labels);
    }
    first.unwrap()
}

/// Region `i` is the pixels labelled `i + 1`, which are the reference's `i`-th component,
/// with its statistics.
fn assert_regions(
    got: &[Region],
    labels: &LabelImage,
    want: &[PixelSet],
    img: &Img,
    level: Dispatch,
    w: usize,
    h: usize,
) {
    assert_eq!(got.len(), want.len(), "{level} {w}x{h}");
    let mut sets = vec![PixelSet::new(); got.len()];
    for y in 0..h {
        for (x, &l) in labels.row(y).iter().enumerate() {
            if l != 0 {
                sets[l as usize - 1].insert((x, y));
            }
        }
    }
    assert_eq!(sets, want, "{level} {w}x{h}");
    for (r, set) in got.iter().zip(want) {
        let (area, (x0, y0, x1, y1), centroid, mean) = reference::stats(set, img);
        let b = r.bbox;
        assert_eq!(
            (r.area, (b.x0, b.y0, b.x1, b.y1), r.centroid, r.mean),
            (area, (x0, y0, x1, y1), centroid, mean),
            "{level} {w}x{h}"
        );
    }
}

/// A random mask: each pixel foreground (a random nonzero value) with probability
/// `density / 256`.
fn random_mask(w: usize, h: usize, density: u64, rng: &mut Prng) -> Vec<u8> {
    (0..w * h)
        .map(|_| {
            if rng.below(256) < density {
                1 + rng.below(255) as u8
            } else {
                0
            }
        })
        .collect()
}

/// Two one-pixel pieces that touch only diagonally across the boundary between two bands
/// (rows `2k - 1` and `2k`), at the ends of the row and of its 64-pixel words, and inside a
/// band (rows `2k` and `2k + 1`): one region; two columns apart: two regions. A noisy stripe
/// at the bottom keeps the frame's runs short.
#[test]
fn diagonal_pairs_join_across_and_inside_bands() {
    for w in [3usize, 64, 65, 129, 130] {
        let h = 9;
        let mut rng = Prng(w as u64);
        let grey: Vec<u8> = (0..w * h).map(|_| rng.byte()).collect();
        let columns = [0, 1, 62, 63, 64, 65, 127, 128, w - 2];
        for y in 1..h - 3 {
            for &x in columns.iter().filter(|&&x| x + 1 < w) {
                for (dx0, dx1, apart) in [(0, 1, false), (1, 0, false), (0, 2, true), (2, 0, true)]
                {
                    let (x0, x1) = (x + dx0, x + dx1);
                    if x0 >= w || x1 >= w {
                        continue;
                    }
                    let mut mask = vec![0u8; w * h];
                    mask[(y - 1) * w + x0] = 255;
                    mask[y * w + x1] = 255;
                    // Noise two rows below the pair, never touching it.
                    for p in mask[(h - 1) * w..].iter_mut() {
                        *p = (rng.below(2) * 255) as u8;
                    }
                    let labels = check(&mask, &grey, w, h);
                    let (a, b) = (labels.row(y - 1)[x0], labels.row(y)[x1]);
                    assert_eq!((a, b == a), (1, !apart), "w {w} y {y} x {x0} -> {x1}");
                }
            }
        }
    }
}

/// A staircase of one-pixel steps going down-right and one going down-left (each step only
/// diagonal to the next), crossing every band boundary, over odd and even heights and widths
/// around the 64-pixel words: the first steps of each are one region, labelled 1 and 2 in
/// raster order.
#[test]
fn diagonal_staircases_are_one_region() {
    for (w, h) in [(10, 9), (10, 10), (70, 65), (65, 64), (129, 7), (200, 131)] {
        let mut mask = vec![0u8; w * h];
        for y in 0..h {
            mask[y * w + (y % w)] = 200;
            let x = w - 1 - (y % w);
            if x >= y % w + 3 {
                mask[y * w + x] = 100;
            }
        }
        let grey: Vec<u8> = (0..w * h).map(|i| (i % 241) as u8).collect();
        let labels = check(&mask, &grey, w, h);
        for y in 0..h.min(w) {
            assert_eq!(labels.row(y)[y], 1, "{w}x{h} row {y}");
        }
        assert_eq!(labels.row(0)[w - 1], 2, "{w}x{h}");
        assert_eq!(labels.row(1)[w - 2], 2, "{w}x{h}");
    }
}

/// One-row and one-column masks of every density: no band has a second row, or every band
/// is one column wide.
#[test]
fn one_row_and_one_column_masks() {
    let mut rng = Prng(0x5EED);
    for case in 0..120u64 {
        let n = 1 + rng.below(300) as usize;
        let density = [0, 1, 64, 128, 200, 255, 256][case as usize % 7];
        let (w, h) = if case % 2 == 0 { (n, 1) } else { (1, n) };
        let mask = random_mask(w, h, density, &mut rng);
        let grey: Vec<u8> = (0..w * h).map(|_| rng.byte()).collect();
        check(&mask, &grey, w, h);
    }
}

/// Random masks with odd and even heights and widths that are not a multiple of 64 (nor of
/// the prefix sums' eight-column blocks), from sparse to dense.
#[test]
fn odd_heights_and_partial_words() {
    let mut rng = Prng(0xBA4D);
    for case in 0..150usize {
        let w = [2, 5, 9, 31, 63, 65, 66, 100, 127, 129, 150, 191, 199][case % 13];
        let h = 2 + rng.below(20) as usize;
        let density = [32, 96, 128, 160, 230][case % 5];
        let mask = random_mask(w, h, density, &mut rng);
        let grey: Vec<u8> = (0..w * h).map(|_| rng.byte()).collect();
        check(&mask, &grey, w, h);
    }
}

/// Noise wider than the bands' prefix sums allow (their statistics then come from word
/// operations) and just within it.
#[test]
fn noise_wider_than_the_prefix_sums() {
    let mut rng = Prng(0xF00D);
    for (w, h) in [(32_769, 3), (32_768, 2), (40_000, 4)] {
        let mask = random_mask(w, h, 128, &mut rng);
        let grey: Vec<u8> = (0..w * h).map(|_| rng.byte()).collect();
        check(&mask, &grey, w, h);
    }
}

/// The label painter's cases against the reference at every level: sparse noise (about 2 %
/// and 5 %: one-pixel segments apart by short and long gaps) and half noise, and long runs
/// apart by short and long gaps (whole blocks of 32 and 8 columns, gaps painted with the
/// next segment or zeroed), on odd widths around the 8-, 32- and 64-column blocks and odd
/// heights (a last band of one row).
#[test]
fn painter_sparse_noise_and_long_runs_at_odd_sizes() {
    let mut rng = Prng(0xB00B);
    for (i, w) in [1usize, 7, 9, 31, 33, 63, 65, 97, 255, 641]
        .into_iter()
        .enumerate()
    {
        for h in [1usize, 3, 8, 17] {
            for density in [5, 13, 128] {
                let mask = random_mask(w, h, density, &mut rng);
                let grey: Vec<u8> = (0..w * h).map(|_| rng.byte()).collect();
                check(&mask, &grey, w, h);
            }
            let mut mask = vec![0u8; w * h];
            for y in 0..h {
                let (run, gap) = (1 + (13 * y + i) % 70, 1 + (29 * y + 3 * i) % 45);
                let mut x = y % 5;
                while x < w {
                    mask[y * w + x..y * w + (x + run).min(w)].fill(255);
                    x += run + gap;
                }
            }
            let grey: Vec<u8> = (0..w * h).map(|_| rng.byte()).collect();
            check(&mask, &grey, w, h);
        }
    }
}
