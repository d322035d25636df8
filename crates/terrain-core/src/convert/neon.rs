//! NEON (Advanced SIMD) kernels of the conversions to grey, for aarch64: 16 pixels per step.
//! NEON is in every aarch64 CPU, so the entry point is a safe function.
//!
//! The structured loads deinterleave the channels: `vld3q_u8` (RGB8, BGR8), `vld2q_u8` (YUYV,
//! whose first plane is the `Y` bytes); RGBA8 and BGRA8 take two rounds of `vuzp`. The luma is
//! [`super::luma`]'s `(4899 R + 9617 G + 1868 B + 8192) >> 14` in 16-bit lanes: each weight is
//! split into its bytes (`4899 = 19 * 256 + 35`, `9617 = 37 * 256 + 145`,
//! `1868 = 7 * 256 + 76`), so the low sum `L = 35 R + 145 G + 76 B <= 255 * 256` and the high
//! sum `H = 19 R + 37 G + 7 B` both fit 16 bits (byte multiplies, `vmull_u8`/`vmlal_u8`), and
//! `(256 H + L + 8192) >> 14 == (H + (L >> 8) + 32) >> 6` (floor of a floor divided by an
//! integer): one shift-accumulate (`vsra`) and one rounding narrowing shift (`vrshrn`). The
//! last partial block of a row is copied into a zero-padded block, so every pixel goes through
//! the same arithmetic.

use super::PixelFormat;
use std::arch::aarch64::*;

/// Converts the row `src` of `format` pixels into `dst` (`dst.len()` pixels; `src` holds at
/// least that many, else only the whole pixels it holds are converted).
#[inline]
pub(super) fn gray_row(format: PixelFormat, src: &[u8], dst: &mut [u8]) {
    // SAFETY: every aarch64 CPU has NEON.
    unsafe { gray_row_neon(format, src, dst) }
}

#[target_feature(enable = "neon")]
fn gray_row_neon(format: PixelFormat, src: &[u8], dst: &mut [u8]) {
    match format {
        PixelFormat::Rgb8 => blocks::<48>(src, dst, |b| rgb_block::<0, 2>(b)),
        PixelFormat::Bgr8 => blocks::<48>(src, dst, |b| rgb_block::<2, 0>(b)),
        PixelFormat::Rgba8 => blocks::<64>(src, dst, |b| rgba_block::<0, 2>(b)),
        PixelFormat::Bgra8 => blocks::<64>(src, dst, |b| rgba_block::<2, 0>(b)),
        PixelFormat::Yuyv => blocks::<32>(src, dst, |b| yuyv_block(b)),
    }
}

/// Runs `block` (16 pixels from the `B` bytes of 16 source pixels) over the row, the last
/// partial block zero-padded.
#[inline]
#[target_feature(enable = "neon")]
fn blocks<const B: usize>(src: &[u8], dst: &mut [u8], block: impl Fn(&[u8; B]) -> uint8x16_t) {
    let bpp = B / 16;
    let n = dst.len().min(src.len() / bpp);
    let (src, dst) = (&src[..n * bpp], &mut dst[..n]);
    let (chunks, tail) = src.as_chunks::<B>();
    let (outs, out_tail) = dst.as_chunks_mut::<16>();
    for (c, o) in chunks.iter().zip(outs) {
        store16(o, block(c));
    }
    if !out_tail.is_empty() {
        let mut padded = [0u8; B];
        padded[..tail.len()].copy_from_slice(tail);
        let mut out = [0u8; 16];
        store16(&mut out, block(&padded));
        out_tail.copy_from_slice(&out[..out_tail.len()]);
    }
}

/// Stores `v` into the 16 bytes of `o`.
#[inline]
#[target_feature(enable = "neon")]
fn store16(o: &mut [u8; 16], v: uint8x16_t) {
    // SAFETY: `o` is 16 writable bytes.
    unsafe { vst1q_u8(o.as_mut_ptr(), v) }
}

/// The luma of 16 pixels (see the module docs).
#[inline]
#[target_feature(enable = "neon")]
fn luma16(r: uint8x16_t, g: uint8x16_t, b: uint8x16_t) -> uint8x16_t {
    // Weighted sums of the low and high 8 lanes with the byte weights (wr, wg, wb).
    let sums = |wr: u8, wg: u8, wb: u8| {
        let lo = vmlal_u8(
            vmlal_u8(
                vmull_u8(vget_low_u8(r), vdup_n_u8(wr)),
                vget_low_u8(g),
                vdup_n_u8(wg),
            ),
            vget_low_u8(b),
            vdup_n_u8(wb),
        );
        let hi = vmlal_high_u8(
            vmlal_high_u8(vmull_high_u8(r, vdupq_n_u8(wr)), g, vdupq_n_u8(wg)),
            b,
            vdupq_n_u8(wb),
        );
        (lo, hi)
    };
    let (l_lo, l_hi) = sums(35, 145, 76);
    let (h_lo, h_hi) = sums(19, 37, 7);
    // H + (L >> 8), then (+ 32) >> 6 narrowed to bytes.
    let t_lo = vsraq_n_u16::<8>(h_lo, l_lo);
    let t_hi = vsraq_n_u16::<8>(h_hi, l_hi);
    vrshrn_high_n_u16::<6>(vrshrn_n_u16::<6>(t_lo), t_hi)
}

/// 16 three-byte pixels, red at byte `R` and blue at byte `B` of each.
#[inline]
#[target_feature(enable = "neon")]
fn rgb_block<const R: usize, const B: usize>(src: &[u8; 48]) -> uint8x16_t {
    // SAFETY: `src` is 48 readable bytes.
    let v = unsafe { vld3q_u8(src.as_ptr()) };
    let planes = [v.0, v.1, v.2];
    luma16(planes[R], planes[1], planes[B])
}

/// 16 four-byte pixels, red at byte `R` and blue at byte `B` of each (the alpha is ignored).
/// The planes come from two rounds of `vuzp` (even and odd bytes) rather than `vld4q_u8`:
/// with its alpha plane unused, LLVM splits that load into lane moves.
#[inline]
#[target_feature(enable = "neon")]
fn rgba_block<const R: usize, const B: usize>(src: &[u8; 64]) -> uint8x16_t {
    let p = src.as_ptr();
    // SAFETY: `src` is 64 readable bytes: the loads at 0, 16, 32 and 48 are inside it.
    let [a, b, c, d] = unsafe {
        [
            vld1q_u8(p),
            vld1q_u8(p.add(16)),
            vld1q_u8(p.add(32)),
            vld1q_u8(p.add(48)),
        ]
    };
    // Bytes 0 and 2, and bytes 1 (and 3), of each pixel; then byte 0, 1 and 2 alone.
    let (even_lo, odd_lo) = (vuzp1q_u8(a, b), vuzp2q_u8(a, b));
    let (even_hi, odd_hi) = (vuzp1q_u8(c, d), vuzp2q_u8(c, d));
    let planes = [
        vuzp1q_u8(even_lo, even_hi),
        vuzp1q_u8(odd_lo, odd_hi),
        vuzp2q_u8(even_lo, even_hi),
    ];
    luma16(planes[R], planes[1], planes[B])
}

/// 16 YUYV pixels: the even bytes of the 32 of `src`.
#[inline]
#[target_feature(enable = "neon")]
fn yuyv_block(src: &[u8; 32]) -> uint8x16_t {
    // SAFETY: `src` is 32 readable bytes.
    unsafe { vld2q_u8(src.as_ptr()) }.0
}

#[cfg(test)]
mod tests {
    //! The NEON conversions against the scalar rows, called directly and through
    //! `to_gray_dispatch` (strided frames), on widths 0 to 70 and around the 16-pixel blocks,
    //! on random, all-0 and all-255 bytes; and the luma of every RGB triple.
    use super::super::{PixelFormat, luma, scalar_row, to_gray_dispatch};
    use crate::frame::GrayImage;
    use crate::simd::Dispatch;
    use crate::simd::tests::noise;

    const FORMATS: [PixelFormat; 5] = PixelFormat::ALL;

    fn widths() -> Vec<usize> {
        let mut v: Vec<usize> = (0..=70).collect();
        v.extend([95, 96, 97, 127, 128, 129, 255, 256, 257, 1001]);
        v
    }

    #[test]
    fn rows_match_scalar() {
        for f in FORMATS {
            let bpp = f.bytes_per_pixel();
            for w in widths() {
                for (k, src) in [
                    noise(w * bpp, w as u64),
                    vec![255; w * bpp],
                    vec![0; w * bpp],
                ]
                .into_iter()
                .enumerate()
                {
                    let mut want = vec![0x5Au8; w];
                    scalar_row(f, &src, &mut want);
                    let mut got = vec![0xA5u8; w];
                    super::gray_row(f, &src, &mut got);
                    assert_eq!(got, want, "{f:?} w {w} source {k}");
                }
            }
        }
    }

    #[test]
    fn a_longer_source_row_converts_only_the_destination_pixels() {
        for f in FORMATS {
            let bpp = f.bytes_per_pixel();
            let src = noise(40 * bpp + 5, 3);
            for w in [0usize, 1, 15, 16, 17, 33] {
                let mut want = vec![0u8; w];
                scalar_row(f, &src, &mut want);
                let mut got = vec![1u8; w];
                super::gray_row(f, &src, &mut got);
                assert_eq!(got, want, "{f:?} w {w}");
            }
        }
    }

    #[test]
    fn strided_frames_match_scalar() {
        for f in FORMATS {
            let bpp = f.bytes_per_pixel();
            for w in (1..=70).chain([129, 300]) {
                if f == PixelFormat::Yuyv && w % 2 == 1 {
                    continue;
                }
                for (h, pad) in [(1usize, 0usize), (3, 1), (4, 7), (5, 16), (2, 0)] {
                    let stride = w * bpp + pad;
                    let len = stride * (h - 1) + w * bpp;
                    for src in [noise(len, (w * 31 + pad) as u64), vec![255; len]] {
                        let mut want = GrayImage::new(w, h).unwrap();
                        let mut got = GrayImage::new(w, h).unwrap();
                        to_gray_dispatch(&src, w, h, stride, f, &mut want, Dispatch::Scalar)
                            .unwrap();
                        to_gray_dispatch(&src, w, h, stride, f, &mut got, Dispatch::Neon).unwrap();
                        assert_eq!(got.as_raw(), want.as_raw(), "{f:?} w {w} h {h} pad {pad}");
                    }
                }
            }
        }
    }

    /// The byte-split luma equals [`luma`] on every `(r, g, b)`, in every channel order (the
    /// alpha bytes random).
    #[test]
    fn luma_of_every_colour() {
        let alpha = noise(1 << 16, 17);
        let mut src = [
            vec![0u8; 3 << 16],
            vec![0u8; 3 << 16],
            vec![0u8; 4 << 16],
            vec![0u8; 4 << 16],
        ];
        let formats = [
            PixelFormat::Rgb8,
            PixelFormat::Bgr8,
            PixelFormat::Rgba8,
            PixelFormat::Bgra8,
        ];
        let mut got = vec![0u8; 1 << 16];
        for r in 0..=255u8 {
            for (f, buf) in formats.iter().zip(src.iter_mut()) {
                for (i, p) in buf.chunks_exact_mut(f.bytes_per_pixel()).enumerate() {
                    let (g, b) = ((i >> 8) as u8, i as u8);
                    match f {
                        PixelFormat::Rgb8 => p.copy_from_slice(&[r, g, b]),
                        PixelFormat::Bgr8 => p.copy_from_slice(&[b, g, r]),
                        PixelFormat::Rgba8 => p.copy_from_slice(&[r, g, b, alpha[i]]),
                        _ => p.copy_from_slice(&[b, g, r, alpha[i]]),
                    }
                }
                super::gray_row(*f, buf, &mut got);
                for (i, &y) in got.iter().enumerate() {
                    let (g, b) = ((i >> 8) as u8, i as u8);
                    assert_eq!(y, luma(r, g, b), "{f:?} r {r} g {g} b {b}");
                }
            }
        }
    }
}
