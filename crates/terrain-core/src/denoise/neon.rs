//! NEON (Advanced SIMD) kernels of the denoiser for aarch64: 16 output pixels per step over
//! the row's interior (the columns whose whole window lies inside the row), the last step
//! overlapping the one before it when the interior is not a multiple of 16, as the AVX2
//! kernels do with 32. They return how many interior pixels they wrote (0 when the row is too
//! narrow for one step); the scalar kernels do the rest. NEON is in every aarch64 CPU, so the
//! entry points are safe functions.
//!
//! Sums are 16-bit lanes (a 3x3 sum plus 4 is at most 2299, a 5x5 binomial sum plus 128 at
//! most 65408); the 3x3 mean divides by 9 with [`DIV9_MAGIC`] (`(s * 14564) >> 17`, exact on
//! that range), the binomial filters by rounding narrowing shifts (`vrshrn`: `(s + 8) >> 4`,
//! `(s + 128) >> 8`). The median is the column-sort identity of the scalar kernel with
//! `vmin`/`vmax`. The temporal average's step ([`average_step`]) runs in 16-bit lanes too.

use super::{DIV9_MAGIC, Denoise};
use std::arch::aarch64::*;

/// One 3x3 row of `filter` (Box3, Gauss3 or Median3; others write nothing); returns the
/// interior pixels written. The three rows and `out` have the same length.
#[inline]
pub(super) fn row3(filter: Denoise, rows: &[&[u8]; 3], out: &mut [u8]) -> usize {
    // SAFETY: every aarch64 CPU has NEON.
    unsafe { row3_neon(filter, rows, out) }
}

/// One 5x5 binomial row; returns the interior pixels written. The five rows and `out` have
/// the same length.
#[inline]
pub(super) fn gauss5(rows: &[&[u8]; 5], out: &mut [u8]) -> usize {
    // SAFETY: every aarch64 CPU has NEON.
    unsafe { gauss5_neon(rows, out) }
}

/// The starts of the 16-pixel steps covering the interior `r .. w - r`: every 16 pixels, the
/// last one moved back to end at `w - r`. Empty when the interior is under 16 pixels.
fn steps(w: usize, r: usize) -> impl Iterator<Item = usize> {
    let n = w.saturating_sub(2 * r);
    let count = if n >= 16 { n.div_ceil(16) } else { 0 };
    (0..count).map(move |k| r + (16 * k).min(n - 16))
}

/// The number of interior pixels the steps cover.
fn covered(w: usize, r: usize) -> usize {
    let n = w.saturating_sub(2 * r);
    if n >= 16 { n } else { 0 }
}

/// The 16 bytes `row[x..x + 16]` (inside the row within the steps).
#[inline]
#[target_feature(enable = "neon")]
fn load(row: &[u8], x: usize) -> uint8x16_t {
    let c: &[u8; 16] = row[x..x + 16].try_into().unwrap();
    // SAFETY: `c` is 16 readable bytes.
    unsafe { vld1q_u8(c.as_ptr()) }
}

/// Stores `v` at `out[x..x + 16]`.
#[inline]
#[target_feature(enable = "neon")]
fn store(out: &mut [u8], x: usize, v: uint8x16_t) {
    let c: &mut [u8; 16] = (&mut out[x..x + 16]).try_into().unwrap();
    // SAFETY: `c` is 16 writable bytes.
    unsafe { vst1q_u8(c.as_mut_ptr(), v) }
}

/// 16 lanes as two halves of 16-bit lanes (low 8, high 8).
type Wide = (uint16x8_t, uint16x8_t);

/// `a + b + c` of 16 columns, widened (`b` doubled with `double_mid`).
#[inline]
#[target_feature(enable = "neon")]
fn vsum3(a: uint8x16_t, b: uint8x16_t, c: uint8x16_t, double_mid: bool) -> Wide {
    let lo = vaddl_u8(vget_low_u8(a), vget_low_u8(c));
    let hi = vaddl_high_u8(a, c);
    if double_mid {
        (
            vaddq_u16(lo, vshll_n_u8::<1>(vget_low_u8(b))),
            vaddq_u16(hi, vshll_high_n_u8::<1>(b)),
        )
    } else {
        (vaddw_u8(lo, vget_low_u8(b)), vaddw_high_u8(hi, b))
    }
}

/// The vertical sums of rows `a, b, c` at the columns `x - 1`, `x` and `x + 1` (16 each).
#[inline]
#[target_feature(enable = "neon")]
fn vsums3(rows: &[&[u8]; 3], x: usize, double_mid: bool) -> [Wide; 3] {
    let [a, b, c] = *rows;
    let at = |i: usize| vsum3(load(a, i), load(b, i), load(c, i), double_mid);
    // Three calls rather than `[..].map(..)`, which LLVM left out of line.
    [at(x - 1), at(x), at(x + 1)]
}

/// The 3x3 mean of the 16 pixels at `x` (`1 <= x`, `x + 17 <= len`).
#[inline]
#[target_feature(enable = "neon")]
fn box3(rows: &[&[u8]; 3], x: usize) -> uint8x16_t {
    let [l, m, r] = vsums3(rows, x, false);
    let four = vdupq_n_u16(4);
    // (s + 4) / 9 = ((s + 4) * 14564) >> 17: the high halves of the 32-bit products, >> 1.
    let div = |s: uint16x8_t| {
        let s = vaddq_u16(s, four);
        let p_lo = vmull_n_u16(vget_low_u16(s), DIV9_MAGIC);
        let p_hi = vmull_high_n_u16(s, DIV9_MAGIC);
        vshrq_n_u16::<1>(vuzp2q_u16(
            vreinterpretq_u16_u32(p_lo),
            vreinterpretq_u16_u32(p_hi),
        ))
    };
    let lo = div(vaddq_u16(vaddq_u16(l.0, m.0), r.0));
    let hi = div(vaddq_u16(vaddq_u16(l.1, m.1), r.1));
    vcombine_u8(vmovn_u16(lo), vmovn_u16(hi))
}

/// The 3x3 binomial filter of the 16 pixels at `x` (`1 <= x`, `x + 17 <= len`).
#[inline]
#[target_feature(enable = "neon")]
fn gauss3(rows: &[&[u8]; 3], x: usize) -> uint8x16_t {
    let [l, m, r] = vsums3(rows, x, true);
    // l + 2m + r <= 4080; (+ 8) >> 4 narrowed.
    let h =
        |l: uint16x8_t, m: uint16x8_t, r: uint16x8_t| vaddq_u16(vaddq_u16(l, r), vaddq_u16(m, m));
    vrshrn_high_n_u16::<4>(vrshrn_n_u16::<4>(h(l.0, m.0, r.0)), h(l.1, m.1, r.1))
}

/// Median of three per byte: `max(min(a, b), min(max(a, b), c))`.
#[inline]
#[target_feature(enable = "neon")]
fn med3(a: uint8x16_t, b: uint8x16_t, c: uint8x16_t) -> uint8x16_t {
    vmaxq_u8(vminq_u8(a, b), vminq_u8(vmaxq_u8(a, b), c))
}

/// The column of three at `at` sorted: (low, middle, high), 16 columns.
#[inline]
#[target_feature(enable = "neon")]
fn sort3(rows: &[&[u8]; 3], at: usize) -> (uint8x16_t, uint8x16_t, uint8x16_t) {
    let (a, b, c) = (load(rows[0], at), load(rows[1], at), load(rows[2], at));
    let lo = vminq_u8(a, b);
    let hi = vmaxq_u8(a, b);
    (vminq_u8(lo, c), med3(lo, hi, c), vmaxq_u8(hi, c))
}

/// The 3x3 median of the 16 pixels at `x` (`1 <= x`, `x + 17 <= len`).
#[inline]
#[target_feature(enable = "neon")]
fn median3(rows: &[&[u8]; 3], x: usize) -> uint8x16_t {
    let (l, m, r) = (sort3(rows, x - 1), sort3(rows, x), sort3(rows, x + 1));
    let low = vmaxq_u8(vmaxq_u8(l.0, m.0), r.0);
    let mid = med3(l.1, m.1, r.1);
    let high = vminq_u8(vminq_u8(l.2, m.2), r.2);
    med3(low, mid, high)
}

#[target_feature(enable = "neon")]
fn row3_neon(filter: Denoise, rows: &[&[u8]; 3], out: &mut [u8]) -> usize {
    let w = out.len();
    if !matches!(filter, Denoise::Box3 | Denoise::Gauss3 | Denoise::Median3)
        || rows.iter().any(|r| r.len() != w)
    {
        return 0;
    }
    for x in steps(w, 1) {
        // x >= 1 and x + 16 + 1 <= w: every load is inside its row.
        let v = match filter {
            Denoise::Box3 => box3(rows, x),
            Denoise::Gauss3 => gauss3(rows, x),
            _ => median3(rows, x),
        };
        store(out, x, v);
    }
    covered(w, 1)
}

/// The vertical `1 4 6 4 1` sums of the 16 columns at `at` of the five rows (each <= 4080).
#[inline]
#[target_feature(enable = "neon")]
fn vsum5(rows: &[&[u8]; 5], at: usize) -> Wide {
    let v = rows.map(|r| load(r, at));
    let (four, six) = (vdup_n_u8(4), vdup_n_u8(6));
    let lo = vaddl_u8(vget_low_u8(v[0]), vget_low_u8(v[4]));
    let lo = vmlal_u8(lo, vget_low_u8(v[1]), four);
    let lo = vmlal_u8(lo, vget_low_u8(v[2]), six);
    let lo = vmlal_u8(lo, vget_low_u8(v[3]), four);
    let (four, six) = (vdupq_n_u8(4), vdupq_n_u8(6));
    let hi = vaddl_high_u8(v[0], v[4]);
    let hi = vmlal_high_u8(hi, v[1], four);
    let hi = vmlal_high_u8(hi, v[2], six);
    let hi = vmlal_high_u8(hi, v[3], four);
    (lo, hi)
}

#[target_feature(enable = "neon")]
fn gauss5_neon(rows: &[&[u8]; 5], out: &mut [u8]) -> usize {
    let w = out.len();
    if rows.iter().any(|r| r.len() != w) {
        return 0;
    }
    for x in steps(w, 2) {
        // x >= 2 and x + 16 + 2 <= w: the 16 bytes at x - 2 + i are inside each row.
        let v: [Wide; 5] = std::array::from_fn(|i| vsum5(rows, x - 2 + i));
        // `v0 + v4 + 4 (v1 + v3) + 6 v2` of each half: at most 65280; (+ 128) >> 8 narrowed.
        let h = |a, b, c, d, e| {
            let s = vmlaq_n_u16(vaddq_u16(a, e), vaddq_u16(b, d), 4);
            vmlaq_n_u16(s, c, 6)
        };
        let lo = h(v[0].0, v[1].0, v[2].0, v[3].0, v[4].0);
        let hi = h(v[0].1, v[1].1, v[2].1, v[3].1, v[4].1);
        store(out, x, vrshrn_high_n_u16::<8>(vrshrn_n_u16::<8>(lo), hi));
    }
    covered(w, 2)
}

/// One step of the temporal average ([`super::average_step_scalar`]) over the first
/// `16 * (n / 16)` of the `n` pixels, in 16-bit lanes by the identity documented there:
/// `next = a - ((a + k/2 - 1) >> shift) + (p << (8 - shift))` (`a - (a >> shift) + ...` for
/// `k <= 2`) and the frame's pixel `(next + 128) >> 8` (`vrshrn`, whose rounding add does not
/// overflow and whose narrow keeps the low byte, as the scalar `as u8` does). Returns the
/// pixels done (the scalar loop does the rest). `shift <= 6`.
#[inline]
pub(super) fn average_step(acc: &mut [u16], px: &mut [u8], shift: u32) -> usize {
    debug_assert!(shift <= 6);
    // SAFETY: every aarch64 CPU has NEON.
    unsafe {
        if shift >= 2 {
            average_step_neon::<true>(acc, px, shift)
        } else {
            average_step_neon::<false>(acc, px, shift)
        }
    }
}

/// [`average_step`] with `(a + k/2 - 1) >> shift` as `vrhadd(a, k/2 - 2) >> (shift - 1)`
/// (`ROUND`, `k >= 4`: the rounding halving add's 17-bit sum `a + k/2 - 1` is exact) or as
/// `a >> shift` (`k <= 2`, where `a mod k > k/2` never holds).
#[target_feature(enable = "neon")]
fn average_step_neon<const ROUND: bool>(acc: &mut [u16], px: &mut [u8], shift: u32) -> usize {
    let (carry_in, down) = if ROUND {
        (((1u16 << shift) >> 1) - 2, shift - 1)
    } else {
        (0, shift)
    };
    let carry_in = vdupq_n_u16(carry_in);
    // Negative counts shift right.
    let down = vdupq_n_s16(-(down as i16));
    let up = vdupq_n_s16(8 - shift as i16);
    let step = |a: uint16x8_t, p: uint8x8_t| {
        let target = vshlq_u16(vmovl_u8(p), up);
        // (a + k/2 - 1) >> shift, or a >> shift.
        let over_k = if ROUND {
            vshlq_u16(vrhaddq_u16(a, carry_in), down)
        } else {
            vshlq_u16(a, down)
        };
        vaddq_u16(vsubq_u16(a, over_k), target)
    };
    let mut done = 0;
    for (a, p) in acc.chunks_exact_mut(16).zip(px.chunks_exact_mut(16)) {
        let a: &mut [u16; 16] = a.try_into().unwrap();
        let p: &mut [u8; 16] = p.try_into().unwrap();
        // SAFETY: `a` is 16 and `p` 16 readable and writable elements.
        unsafe {
            let v = vld1q_u8(p.as_ptr());
            let n0 = step(vld1q_u16(a.as_ptr()), vget_low_u8(v));
            let n1 = step(vld1q_u16(a.as_ptr().add(8)), vget_high_u8(v));
            vst1q_u16(a.as_mut_ptr(), n0);
            vst1q_u16(a.as_mut_ptr().add(8), n1);
            vst1q_u8(
                p.as_mut_ptr(),
                vrshrn_high_n_u16::<8>(vrshrn_n_u16::<8>(n0), n1),
            );
        }
        done += 16;
    }
    done
}

#[cfg(test)]
mod tests {
    //! The NEON rows against the scalar ones, called directly, on widths 0 to 70 and around
    //! the 16-pixel steps, on random, all-0, all-255 and alternating 0/255 rows (the largest
    //! sums and the median's ties).
    use super::super::{Denoise, scalar};
    use crate::simd::tests::noise;

    /// Five rows of width `w` of kind `k`.
    fn rows(w: usize, k: usize, seed: u64) -> [Vec<u8>; 5] {
        std::array::from_fn(|i| match k {
            0 => noise(w, seed * 5 + i as u64),
            1 => vec![255; w],
            2 => vec![0; w],
            3 => (0..w)
                .map(|x| if (x + i) % 2 == 0 { 255 } else { 0 })
                .collect(),
            _ => (0..w)
                .map(|x| if x % 3 == i % 3 { 255 } else { 254 })
                .collect(),
        })
    }

    fn widths() -> Vec<usize> {
        let mut v: Vec<usize> = (0..=70).collect();
        v.extend([95, 96, 97, 127, 128, 129, 255, 256, 257, 1001]);
        v
    }

    #[test]
    fn rows_match_scalar() {
        for w in widths() {
            for k in 0..5 {
                let r = rows(w, k, w as u64);
                let r3 = [&r[0][..], &r[1][..], &r[2][..]];
                for f in [Denoise::Box3, Denoise::Gauss3, Denoise::Median3] {
                    let mut want = vec![0x5Au8; w];
                    scalar::row3(f, &r3, &mut want, 0);
                    let mut got = vec![0xA5u8; w];
                    let done = super::row3(f, &r3, &mut got);
                    assert_eq!(done, if w >= 18 { w - 2 } else { 0 }, "{f} w {w}");
                    scalar::row3(f, &r3, &mut got, done);
                    assert_eq!(got, want, "{f} w {w} kind {k}");
                }
                let r5 = [&r[0][..], &r[1][..], &r[2][..], &r[3][..], &r[4][..]];
                let mut want = vec![0x5Au8; w];
                scalar::gauss5(&r5, &mut want, 0);
                let mut got = vec![0xA5u8; w];
                let done = super::gauss5(&r5, &mut got);
                assert_eq!(done, if w >= 20 { w - 4 } else { 0 }, "gauss5 w {w}");
                scalar::gauss5(&r5, &mut got, done);
                assert_eq!(got, want, "gauss5 w {w} kind {k}");
            }
        }
    }

    /// Only the interior span is written, and nothing for `Off` or rows of other lengths.
    #[test]
    fn only_the_interior_is_written() {
        let r = rows(40, 0, 1);
        let r3 = [&r[0][..], &r[1][..], &r[2][..]];
        let mut out = vec![7u8; 40];
        assert_eq!(super::row3(Denoise::Box3, &r3, &mut out), 38);
        assert_eq!((out[0], out[39]), (7, 7));
        let mut out = vec![7u8; 40];
        assert_eq!(super::row3(Denoise::Off, &r3, &mut out), 0);
        assert_eq!(super::row3(Denoise::Gauss5, &r3, &mut out), 0);
        let short = [&r[0][..], &r[1][..39], &r[2][..]];
        assert_eq!(super::row3(Denoise::Median3, &short, &mut out), 0);
        assert!(out.iter().all(|&p| p == 7));
        let r5 = [&r[0][..], &r[1][..], &r[2][..], &r[3][..], &r[4][..]];
        let mut out = vec![7u8; 40];
        assert_eq!(super::gauss5(&r5, &mut out), 36);
        assert_eq!(out[..2], [7, 7]);
        assert_eq!(out[38..], [7, 7]);
    }
}
