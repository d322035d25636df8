//! NEON (Advanced SIMD) kernels of the area resize, for aarch64 (the [`Dispatch::Neon`] level).
//! NEON is in every aarch64 CPU, so the entry point is a safe function; the inner loads are
//! `unsafe` pointer reads whose bounds [`path`] checks once per call (their `# Safety`
//! sections). They read the plans of [`ResizeScratch`] as they are (no planner of their own).
//!
//! - Equal sizes: the rows are copied (every weight is 1).
//! - Exact halving (`2 w x 2 h -> w x h`, any `w`): `vpaddlq_u8` adds the horizontal pairs of
//!   one row into 16-bit lanes, `vpadalq_u8` adds those of the other, and `vrshrn_n_u16::<2>`
//!   is `(a + b + c + d + 2) >> 2`, the rounding half up of [`super::resize_area`] (all four
//!   weights are equal); 16 outputs per step.
//! - Vertical-first with 16-bit sums (the `narrow` plan with `taps16`: reduced row weights of
//!   at most 64 that sum to at most 128 an output row): per output row the source rows are
//!   summed into 16-bit column sums, 64 columns per strip, by `vmlal_u8` with the byte weights
//!   (each sum at most `255 * 128`); then each output pixel multiplies its taps (`vmull_u16`,
//!   4, 8 or 16 of them) into 32-bit sums, four outputs are added pairwise (`vpaddq_u32`) and
//!   divided exactly by the plan's multiply-shift (`vmull_u32`, a shift by `k`, `vuzp1q_u32`):
//!   `floor((s + d / 2) / d)`, 8 outputs per step.
//! - Vertical-first with 32-bit sums, when the 16-bit plan does not apply: the `narrow`
//!   column sums as above widened to 32 bits (reduced row weights summing to 129-257, or more
//!   than 16 taps), else (`simd_plan`: row weights up to `i16::MAX`, sources of 16 columns or
//!   more) 32-bit column sums by `vmlal_n_u16`; then `vmulq_u32`/`vmlaq_u32` over the
//!   `taps_pad` zero-padded taps and the same pairwise sums and division (of `d` or
//!   `src_w * src_h`).
//!
//! Everything else (sources of 2^23 pixels and more; sources narrower than 16 columns that
//! need 32-bit column sums) runs the portable loops; the horizontal-first tables (`HFirst`)
//! have no NEON kernel yet.
//! Rows and blocks narrower than a step are copied into zero-padded blocks (the halving, the
//! 16-bit column sums) or repeat their last output (the taps), so every pixel goes through the
//! same arithmetic; a block that would pass the row's end is moved back to end at it.
//!
//! [`Dispatch::Neon`]: crate::simd::Dispatch::Neon

use super::ResizeScratch;
use crate::frame::{GrayImage, GrayView};
use std::arch::aarch64::*;

/// The NEON path a resize takes (or none: the portable loops).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Path {
    Copy,
    Halve,
    /// Vertical-first, 16-bit column sums, `taps` (4, 8 or 16) taps an output read.
    Narrow16 {
        taps: usize,
    },
    /// Vertical-first, 32-bit sums: of the reduced 8-bit row weights (16-bit column sums,
    /// widened) when `narrow`, else of the row weights (`simd_plan`); `pad` taps (`taps_pad`:
    /// 4, 8, or 0 for a multiple of 8 read in a loop) an output.
    Wide {
        narrow: bool,
        pad: usize,
    },
    None,
}

/// The path of `src_w x src_h -> dst_w x dst_h` with the scratch's tables (already made for
/// these sizes by `ResizeScratch::prepare`).
fn path(s: &ResizeScratch, (sw, sh, dw, dh): (usize, usize, usize, usize)) -> Path {
    if (sw, sh) == (dw, dh) {
        return Path::Copy;
    }
    if (sw, sh) == (2 * dw, 2 * dh) {
        return Path::Halve;
    }
    // `x_first` does not decrease: the last output's taps reach the furthest column, and from
    // a first column at most `sw`, `taps16` (`taps_pad`) taps stay inside the `sw + taps16`
    // (`sw + taps_pad`) column sums.
    let common = s.y_span.len() == dh
        && s.x_first.len() == dw
        && s.x_first.windows(2).all(|p| p[0] <= p[1])
        && s.x_first.last().is_some_and(|&f| f <= sw)
        && s.y_span
            .iter()
            .all(|&(y0, a, b)| a <= b && b <= s.y_weights.len() && y0 + (b - a) <= sh);
    let narrow = s.narrow.is_some() && s.y_weights_narrow.len() == s.y_weights.len();
    let t16 = s.taps16;
    if common && narrow && (t16 == 8 || t16 == 16) && s.x_weights16.len() == dw * t16 {
        let taps = if s.taps <= 4 { 4 } else { t16 };
        return Path::Narrow16 { taps };
    }
    let tp = s.taps_pad;
    let pad_ok = (tp == 4 || (tp >= 8 && tp.is_multiple_of(8))) && s.x_weights_pad.len() == dw * tp;
    // The row weights of `simd_plan` fit `i16` (so `u16`); the 32-bit column sums take blocks
    // of 16 columns.
    if common && pad_ok && (narrow || (s.simd_plan.is_some() && sw >= 16)) {
        let pad = if tp <= 8 { tp } else { 0 };
        return Path::Wide { narrow, pad };
    }
    Path::None
}

/// Resizes `src` into `dst` when a NEON path applies to these sizes (`scratch` holds their
/// tables, `ResizeScratch::prepare`); returns `false`, having written nothing, otherwise (the
/// caller then runs the portable loops).
pub(super) fn resize(src: GrayView<'_>, dst: &mut GrayImage, scratch: &mut ResizeScratch) -> bool {
    let sizes = (src.width(), src.height(), dst.width(), dst.height());
    match path(scratch, sizes) {
        Path::Copy => {
            for (y, out) in dst.rows_mut().enumerate() {
                out.copy_from_slice(src.row(y));
            }
        }
        // SAFETY: every aarch64 CPU has NEON.
        Path::Halve => unsafe { halve(src, dst) },
        Path::Narrow16 { taps } => {
            let mut cols = std::mem::take(&mut scratch.cols16);
            cols.clear();
            cols.resize(sizes.0 + scratch.taps16, 0);
            // SAFETY: NEON as above; `path` checked the tables against these sizes and `cols`
            // holds `src_w + taps16` sums.
            unsafe {
                match taps {
                    4 => narrow16::<4, 8>(src, dst, scratch, &mut cols),
                    8 => narrow16::<8, 8>(src, dst, scratch, &mut cols),
                    _ => narrow16::<16, 16>(src, dst, scratch, &mut cols),
                }
            }
            scratch.cols16 = cols;
        }
        Path::Wide { narrow, pad } => {
            let mut cols = std::mem::take(&mut scratch.cols32);
            cols.clear();
            cols.resize(sizes.0 + scratch.taps_pad, 0);
            let mut cols16 = std::mem::take(&mut scratch.cols16);
            cols16.clear();
            if narrow {
                cols16.resize(sizes.0, 0);
            }
            let c = (cols.as_mut_slice(), cols16.as_mut_slice());
            // SAFETY: NEON as above; `path` checked the tables against these sizes and `cols`
            // holds `src_w + taps_pad` sums.
            unsafe {
                match pad {
                    4 => wide::<4>(src, dst, scratch, c),
                    8 => wide::<8>(src, dst, scratch, c),
                    _ => wide::<0>(src, dst, scratch, c),
                }
            }
            (scratch.cols32, scratch.cols16) = (cols, cols16);
        }
        Path::None => return false,
    }
    true
}

/// The exact halving: output `(x, y)` is `(a + b + c + d + 2) >> 2` of source pixels
/// `2x, 2x + 1` of rows `2y, 2y + 1`.
///
/// # Safety
/// The CPU must support NEON.
#[target_feature(enable = "neon")]
unsafe fn halve(src: GrayView<'_>, dst: &mut GrayImage) {
    let dw = dst.width();
    assert!(
        src.width() == 2 * dw && src.height() == 2 * dst.height(),
        "a halving: 2 dw x 2 dh to dw x dh"
    );
    for (y, out) in dst.rows_mut().enumerate() {
        let (r0, r1) = (src.row(2 * y), src.row(2 * y + 1));
        if dw >= 16 {
            let (a, _) = r0.as_chunks::<32>();
            let (b, _) = r1.as_chunks::<32>();
            let (q, tail) = out.as_chunks_mut::<16>();
            for ((a, b), q) in a.iter().zip(b).zip(q) {
                halve16(a, b, q);
            }
            if !tail.is_empty() {
                // The last 16 outputs, overlapping the block before.
                let at = dw - 16;
                let a: &[u8; 32] = r0[2 * at..].try_into().unwrap();
                let b: &[u8; 32] = r1[2 * at..].try_into().unwrap();
                let q: &mut [u8; 16] = (&mut out[at..]).try_into().unwrap();
                halve16(a, b, q);
            }
        } else {
            let (mut a, mut b) = ([0u8; 32], [0u8; 32]);
            a[..2 * dw].copy_from_slice(r0);
            b[..2 * dw].copy_from_slice(r1);
            let mut q = [0u8; 16];
            halve16(&a, &b, &mut q);
            out.copy_from_slice(&q[..dw]);
        }
    }
}

/// 16 halved outputs from 32 bytes of each of two rows.
#[inline]
#[target_feature(enable = "neon")]
fn halve16(a: &[u8; 32], b: &[u8; 32], out: &mut [u8; 16]) {
    // SAFETY: 32 readable bytes in `a` and `b`, 16 writable in `out`.
    unsafe {
        let (a0, a1) = (vld1q_u8(a.as_ptr()), vld1q_u8(a.as_ptr().add(16)));
        let (b0, b1) = (vld1q_u8(b.as_ptr()), vld1q_u8(b.as_ptr().add(16)));
        // Pair sums of both rows, at most 4 * 255 per 16-bit lane.
        let s0 = vpadalq_u8(vpaddlq_u8(a0), b0);
        let s1 = vpadalq_u8(vpaddlq_u8(a1), b1);
        let q = vrshrn_high_n_u16::<2>(vrshrn_n_u16::<2>(s0), s1);
        vst1q_u8(out.as_mut_ptr(), q);
    }
}

/// The 16-bit column sums `cols[..src_w]` of the source rows `y0 ..` with the byte weights
/// `wts`: strips of 64 columns, the last ones of 16 moved back to end at the row's end.
#[inline]
#[target_feature(enable = "neon")]
fn column_sums16(src: GrayView<'_>, y0: usize, wts: &[u8], cols: &mut [u16]) {
    let sw = src.width();
    if sw < 16 {
        column_sums_short(src, y0, wts, &mut cols[..sw]);
        return;
    }
    let mut at = 0;
    while at < sw {
        if at + 64 <= sw {
            column_sums::<4>(src, y0, wts, at, cols);
            at += 64;
        } else {
            let a = at.min(sw - 16);
            column_sums::<1>(src, y0, wts, a, cols);
            at = a + 16;
        }
    }
}

/// The vertical-first resize with 16-bit column sums (see the module docs), `T` taps read per
/// output from the `S`-wide weight rows (`S == taps16`, a constant so that the weights are
/// read at constant offsets).
///
/// # Safety
/// The CPU must support NEON; `scratch` must pass [`path`]'s checks for these sizes with
/// `T <= S == taps16` and every tap past `T` zero, and `cols` hold `src_w + taps16` elements.
#[target_feature(enable = "neon")]
unsafe fn narrow16<const T: usize, const S: usize>(
    src: GrayView<'_>,
    dst: &mut GrayImage,
    s: &ResizeScratch,
    cols: &mut [u16],
) {
    let Some((d, magic)) = s.narrow else {
        unreachable!("`path` checked the plan")
    };
    assert_eq!(S, s.taps16, "the weight rows are `taps16` wide");
    let div = Div::new(d, magic);
    let x_first = &s.x_first;
    // `x_weights16` read as `u16`: every weight is non-negative.
    let weights = s.x_weights16.as_ptr().cast::<u16>();
    for (out, &(y0, wa, wb)) in dst.rows_mut().zip(&s.y_span) {
        column_sums16(src, y0, &s.y_weights_narrow[wa..wb], cols);
        let cols = &*cols;
        // SAFETY: output `o < dw` reads `cols[x_first[o] .. + T]` and `T` weights from
        // `o * taps16`, in bounds as the caller guarantees.
        output_row(out, &div, |o, j| unsafe {
            let c = cols.as_ptr().add(*x_first.as_ptr().add(o).add(j));
            let w = weights.add(o * S).add(j * S);
            match T {
                4 => vmull_u16(vld1_u16(c), vld1_u16(w)),
                8 => {
                    let (c, w) = (vld1q_u16(c), vld1q_u16(w));
                    vmlal_high_u16(vmull_u16(vget_low_u16(c), vget_low_u16(w)), c, w)
                }
                _ => {
                    let (c0, w0) = (vld1q_u16(c), vld1q_u16(w));
                    let (c1, w1) = (vld1q_u16(c.add(8)), vld1q_u16(w.add(8)));
                    let a = vmull_u16(vget_low_u16(c0), vget_low_u16(w0));
                    let a = vmlal_high_u16(a, c0, w0);
                    let a = vmlal_u16(a, vget_low_u16(c1), vget_low_u16(w1));
                    vmlal_high_u16(a, c1, w1)
                }
            }
        });
    }
}

/// The vertical-first resize with 32-bit sums: the column sums of the reduced byte weights
/// (16 bits, widened) with the `narrow` divisor, else of the row weights (`u16`, 32-bit
/// accumulators) with the full divisor `src_w * src_h` (`simd_plan`); then each output's
/// `taps_pad` taps (`P` of them; `P == 0`: a loop over `taps_pad`) by `vmulq_u32` /
/// `vmlaq_u32` (no wrap: every partial sum is at most the output's numerator, below `2^32`
/// since the multiply-shift exists).
///
/// # Safety
/// The CPU must support NEON; `scratch` must pass [`path`]'s checks for these sizes with
/// `P == taps_pad` (or `P == 0`), `cols.0` hold `src_w + taps_pad` elements and `cols.1`
/// (with `narrow`) `src_w`.
#[target_feature(enable = "neon")]
unsafe fn wide<const P: usize>(
    src: GrayView<'_>,
    dst: &mut GrayImage,
    s: &ResizeScratch,
    (cols, cols16): (&mut [u32], &mut [u16]),
) {
    let sw = src.width();
    let (narrow, div) = match (s.narrow, s.simd_plan) {
        (Some((d, magic)), _) => (true, Div::new(d, magic)),
        (None, Some(magic)) => (false, Div::new((sw * src.height()) as u64, magic)),
        _ => unreachable!("`path` checked the plan"),
    };
    let (x_first, pad) = (&s.x_first, s.taps_pad);
    assert!(P == 0 || P == pad, "the weight rows are `taps_pad` wide");
    let weights = s.x_weights_pad.as_ptr();
    for (out, &(y0, wa, wb)) in dst.rows_mut().zip(&s.y_span) {
        if narrow {
            column_sums16(src, y0, &s.y_weights_narrow[wa..wb], cols16);
            widen(&cols16[..sw], &mut cols[..sw]);
        } else {
            let wts = &s.y_weights[wa..wb];
            let mut at = 0;
            while at < sw {
                if at + 32 <= sw {
                    column_sums32::<2>(src, y0, wts, at, cols);
                    at += 32;
                } else {
                    let a = at.min(sw - 16);
                    column_sums32::<1>(src, y0, wts, a, cols);
                    at = a + 16;
                }
            }
        }
        let cols = &*cols;
        let n = if P == 0 { pad } else { P };
        // SAFETY: output `o < dw` reads `cols[x_first[o] .. + taps_pad]` and the `taps_pad`
        // weights from `o * taps_pad`, in bounds as the caller guarantees.
        output_row(out, &div, |o, j| unsafe {
            let c = cols.as_ptr().add(*x_first.as_ptr().add(o).add(j));
            let w = weights.add(o * n).add(j * n);
            let mut a = vmulq_u32(vld1q_u32(c), vld1q_u32(w));
            let mut t = 4;
            while t < n {
                a = vmlaq_u32(a, vld1q_u32(c.add(t)), vld1q_u32(w.add(t)));
                t += 4;
            }
            a
        });
    }
}

/// `cols32[x] = cols16[x]` (equal lengths).
#[inline]
#[target_feature(enable = "neon")]
fn widen(cols16: &[u16], cols32: &mut [u32]) {
    let (c16, t16) = cols16.as_chunks::<8>();
    let (c32, t32) = cols32.as_chunks_mut::<8>();
    for (a, b) in c16.iter().zip(c32) {
        // SAFETY: 8 elements each.
        unsafe {
            let v = vld1q_u16(a.as_ptr());
            vst1q_u32(b.as_mut_ptr(), vmovl_u16(vget_low_u16(v)));
            vst1q_u32(b.as_mut_ptr().add(4), vmovl_high_u16(v));
        }
    }
    for (a, b) in t16.iter().zip(t32) {
        *b = *a as u32;
    }
}

/// `floor((s + half) / d) == ((s + half) * m) >> k` (the plan's multiply-shift, `m < 2^32`,
/// `(s + half) * m < 2^64` for every numerator), as vectors.
struct Div {
    half: uint32x4_t,
    m: uint32x4_t,
    /// `-k` in both lanes: `vshlq_u64` shifts right by `k`.
    shift: int64x2_t,
}

impl Div {
    #[inline]
    #[target_feature(enable = "neon")]
    fn new(d: u64, (m, k): (u64, u32)) -> Div {
        Div {
            half: vdupq_n_u32((d / 2) as u32),
            m: vdupq_n_u32(m as u32),
            shift: vdupq_n_s64(-(k as i64)),
        }
    }

    /// The quotients of 4 sums.
    #[inline]
    #[target_feature(enable = "neon")]
    fn apply(&self, s: uint32x4_t) -> uint32x4_t {
        let n = vaddq_u32(s, self.half);
        let lo = vshlq_u64(vmull_u32(vget_low_u32(n), vget_low_u32(self.m)), self.shift);
        let hi = vshlq_u64(vmull_high_u32(n, self.m), self.shift);
        // The low 32 bits of each quotient (each at most 255).
        vuzp1q_u32(vreinterpretq_u32_u64(lo), vreinterpretq_u32_u64(hi))
    }
}

/// The quotients of the 4 outputs `o .. o + 4` (their indices clamped to `last` when
/// `clamp`) from `output(o, j)`, the weighted sum of output `o + j`'s taps in 4 partial sums:
/// two rounds of `vpaddq_u32`, then the division.
#[inline]
#[target_feature(enable = "neon")]
fn quotients4<F: Fn(usize, usize) -> uint32x4_t>(
    output: &F,
    div: &Div,
    o: usize,
    last: usize,
    clamp: bool,
) -> uint32x4_t {
    // Output `o + j` as `output(o, j)` (so that the loads are at constant offsets from the
    // block's), or clamped as `output(0, min(o + j, last))`.
    let at = |j: usize| {
        if clamp {
            output(0, (o + j).min(last))
        } else {
            output(o, j)
        }
    };
    let (p0, p1) = (at(0), at(1));
    let (p2, p3) = (at(2), at(3));
    div.apply(vpaddq_u32(vpaddq_u32(p0, p1), vpaddq_u32(p2, p3)))
}

/// The 8 output pixels `o .. o + 8` (as [`quotients4`]).
#[inline]
#[target_feature(enable = "neon")]
fn outputs8<F: Fn(usize, usize) -> uint32x4_t>(
    output: &F,
    div: &Div,
    o: usize,
    last: usize,
    clamp: bool,
) -> uint8x8_t {
    let a = quotients4(output, div, o, last, clamp);
    let b = quotients4(output, div, o + 4, last, clamp);
    vmovn_u16(vuzp1q_u16(
        vreinterpretq_u16_u32(a),
        vreinterpretq_u16_u32(b),
    ))
}

/// Writes the output row `out` from `output(o, j)`, the weighted sum of output `o + j`'s taps
/// in 4 partial sums: 8 outputs at a time ([`outputs8`]), the last 8 moved back to end at the row's
/// end; a row narrower than 8 repeats its last output.
#[inline]
#[target_feature(enable = "neon")]
fn output_row<F: Fn(usize, usize) -> uint32x4_t>(out: &mut [u8], div: &Div, output: F) {
    let dw = out.len();
    if dw >= 8 {
        let mut o = 0;
        while o < dw {
            let at = o.min(dw - 8);
            let q = outputs8(&output, div, at, dw - 1, false);
            let o8: &mut [u8; 8] = (&mut out[at..at + 8]).try_into().unwrap();
            // SAFETY: 8 writable bytes.
            unsafe { vst1_u8(o8.as_mut_ptr(), q) };
            o += 8;
        }
    } else {
        let q = outputs8(&output, div, 0, dw - 1, true);
        let mut o8 = [0u8; 8];
        // SAFETY: 8 writable bytes.
        unsafe { vst1_u8(o8.as_mut_ptr(), q) };
        out.copy_from_slice(&o8[..dw]);
    }
}

/// The 32-bit column sums `cols[at .. at + 16 V]` of the source rows `y0 ..` with the row
/// weights `wts` (each at most `i16::MAX`: the `simd_plan` tables).
#[inline]
#[target_feature(enable = "neon")]
fn column_sums32<const V: usize>(
    src: GrayView<'_>,
    y0: usize,
    wts: &[u32],
    at: usize,
    cols: &mut [u32],
) {
    assert!(
        y0 + wts.len() <= src.height() && at + 16 * V <= src.width(),
        "the rows and columns summed are the source's"
    );
    let stride = src.stride();
    let mut acc = [[vdupq_n_u32(0); 4]; V];
    // Row `y` starts at `y * stride` of the buffer (`GrayView::as_bytes`).
    let mut p = src.as_bytes().as_ptr().wrapping_add(y0 * stride + at);
    for &w in wts {
        let w = w as u16;
        for (v, acc) in acc.iter_mut().enumerate() {
            // SAFETY: `p` is column `at` of a row of the source (asserted above), which holds
            // `16 V` bytes from there.
            let px = unsafe { vld1q_u8(p.add(16 * v)) };
            let (lo, hi) = (vmovl_u8(vget_low_u8(px)), vmovl_high_u8(px));
            acc[0] = vmlal_n_u16(acc[0], vget_low_u16(lo), w);
            acc[1] = vmlal_high_n_u16(acc[1], lo, w);
            acc[2] = vmlal_n_u16(acc[2], vget_low_u16(hi), w);
            acc[3] = vmlal_high_n_u16(acc[3], hi, w);
        }
        p = p.wrapping_add(stride);
    }
    let out = &mut cols[at..at + 16 * V];
    for (v, acc) in acc.iter().enumerate() {
        for (i, a) in acc.iter().enumerate() {
            // SAFETY: `out` holds `16 V` elements.
            unsafe { vst1q_u32(out.as_mut_ptr().add(16 * v + 4 * i), *a) };
        }
    }
}

/// The 16-bit column sums `cols[at .. at + 16 V]` of the source rows `y0 ..` with the byte
/// weights `wts` (no wrap: the plan bounds a sum by `255 * 128`).
#[inline]
#[target_feature(enable = "neon")]
fn column_sums<const V: usize>(
    src: GrayView<'_>,
    y0: usize,
    wts: &[u8],
    at: usize,
    cols: &mut [u16],
) {
    assert!(
        y0 + wts.len() <= src.height() && at + 16 * V <= src.width(),
        "the rows and columns summed are the source's"
    );
    let stride = src.stride();
    let mut acc = [[vdupq_n_u16(0); 2]; V];
    // Row `y` starts at `y * stride` of the buffer (`GrayView::as_bytes`).
    let mut p = src.as_bytes().as_ptr().wrapping_add(y0 * stride + at);
    for &w in wts {
        let w = vdupq_n_u8(w);
        for (v, acc) in acc.iter_mut().enumerate() {
            // SAFETY: `p` is column `at` of a row of the source (asserted above), which holds
            // `16 V` bytes from there.
            let px = unsafe { vld1q_u8(p.add(16 * v)) };
            acc[0] = vmlal_u8(acc[0], vget_low_u8(px), vget_low_u8(w));
            acc[1] = vmlal_high_u8(acc[1], px, w);
        }
        p = p.wrapping_add(stride);
    }
    let out = &mut cols[at..at + 16 * V];
    for (v, acc) in acc.iter().enumerate() {
        // SAFETY: `out` holds `16 V` elements.
        unsafe {
            vst1q_u16(out.as_mut_ptr().add(16 * v), acc[0]);
            vst1q_u16(out.as_mut_ptr().add(16 * v + 8), acc[1]);
        }
    }
}

/// [`column_sums`] of a source narrower than 16 columns (`cols.len()` of them): each row
/// copied into a zero-padded block.
#[inline]
#[target_feature(enable = "neon")]
fn column_sums_short(src: GrayView<'_>, y0: usize, wts: &[u8], cols: &mut [u16]) {
    let n = cols.len();
    let mut acc = [vdupq_n_u16(0); 2];
    for (iy, &w) in (y0..).zip(wts) {
        let mut block = [0u8; 16];
        block[..n].copy_from_slice(src.row(iy));
        // SAFETY: `block` is 16 bytes.
        let p = unsafe { vld1q_u8(block.as_ptr()) };
        let w = vdupq_n_u8(w);
        acc[0] = vmlal_u8(acc[0], vget_low_u8(p), vget_low_u8(w));
        acc[1] = vmlal_high_u8(acc[1], p, w);
    }
    let mut sums = [0u16; 16];
    // SAFETY: `sums` holds 16 elements.
    unsafe {
        vst1q_u16(sums.as_mut_ptr(), acc[0]);
        vst1q_u16(sums.as_mut_ptr().add(8), acc[1]);
    }
    cols.copy_from_slice(&sums[..n]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simd::Dispatch;

    /// A frame of `w x h` inside a buffer of stride `w + pad` with `top` rows and `left`
    /// columns before it (a sub-view), filled with `fill` or pseudo-random bytes; the bytes
    /// around the view are 0x5A.
    fn frame(w: usize, h: usize, pad: usize, fill: Option<u8>, seed: u64) -> (Vec<u8>, usize) {
        let (left, top) = (pad % 3, pad % 2);
        let stride = w + pad + left;
        let mut data = vec![0x5Au8; stride * (h + top + 1)];
        let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        for y in 0..h {
            for c in 0..w {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                data[(y + top) * stride + left + c] = fill.unwrap_or((x >> 24) as u8);
            }
        }
        (data, stride)
    }

    /// The NEON resize of every frame kind equals the scalar level, through the path `want`.
    fn agrees(sw: usize, sh: usize, dw: usize, dh: usize, want: Path) {
        for (i, fill) in [None, Some(255), Some(0), None].into_iter().enumerate() {
            let pad = [0, 5, 17, 2][i];
            let (data, stride) = frame(sw, sh, pad, fill, (sw * 31 + dw + i) as u64);
            let whole = GrayView::new(&data, stride, sh + pad % 2 + 1, stride).unwrap();
            let view = whole.sub_view(pad % 3, pad % 2, sw, sh).unwrap();
            let mut want_img = GrayImage::new(dw, dh).unwrap();
            let mut scalar = ResizeScratch::with_dispatch(Dispatch::Scalar).unwrap();
            crate::convert::resize_area_with(view, &mut want_img, &mut scalar).unwrap();
            let mut s = ResizeScratch::with_dispatch(Dispatch::Neon).unwrap();
            s.prepare(sw, sh, dw, dh);
            let at = format!("{sw}x{sh} -> {dw}x{dh}, fill {fill:?}, pad {pad}");
            assert_eq!(path(&s, (sw, sh, dw, dh)), want, "{at}");
            let mut got = GrayImage::filled(dw, dh, 0xA5).unwrap();
            assert_eq!(resize(view, &mut got, &mut s), want != Path::None, "{at}");
            if want != Path::None {
                assert_eq!(got, want_img, "{at}");
            }
            // Through the public entry point at the Neon level, the scratch reused.
            let mut got = GrayImage::filled(dw, dh, 0xA5).unwrap();
            crate::convert::resize_area_with(view, &mut got, &mut s).unwrap();
            assert_eq!(got, want_img, "{at} (resize_area_with)");
        }
    }

    /// Halving over output widths around the 16-pixel step (1-pixel outputs, widths below a
    /// step, not a multiple of 16, the last step moved back).
    #[test]
    fn halving_edges() {
        for dw in [1, 2, 3, 7, 8, 9, 15, 16, 17, 31, 32, 33, 47, 100] {
            for dh in [1, 2, 5] {
                agrees(2 * dw, 2 * dh, dw, dh, Path::Halve);
            }
        }
    }

    /// Equal sizes copy.
    #[test]
    fn equal_sizes_copy() {
        for (w, h) in [(1, 1), (7, 3), (33, 9)] {
            agrees(w, h, w, h, Path::Copy);
        }
    }

    /// The 16-bit vertical-first path at 4, 8 and 16 taps: sources narrower than a 16-column
    /// block, around 16 and 64 columns (the tail strip moved back), outputs of 1 to 9 pixels
    /// (the clamped last block) and wider.
    #[test]
    fn narrow16_edges() {
        // The taps of `sw -> dw` (`ResizeScratch::prepare`): up to 4, 8 or 16 read.
        let taps = |sw: usize, dw: usize| match (sw.div_ceil(dw) + 1).min(sw) {
            t if t <= 4 => Path::Narrow16 { taps: 4 },
            t if t <= 8 => Path::Narrow16 { taps: 8 },
            t if t <= 16 => Path::Narrow16 { taps: 16 },
            _ => Path::None,
        };
        let mut seen = Vec::new();
        for sw in [1, 3, 5, 15, 16, 17, 30, 63, 64, 65, 80, 127, 129] {
            for dw in [1, 2, 7, 8, 9, 13, 40] {
                let want = taps(sw, dw);
                if want != Path::None {
                    agrees(sw, 12, dw, 5, want);
                    seen.push(want);
                }
            }
        }
        for t in [4, 8, 16] {
            assert!(seen.contains(&Path::Narrow16 { taps: t }), "{t} taps");
        }
        // The bench's 320x240 -> 200x150 (3 taps) and 640x480 -> 200x150 (5 taps).
        agrees(320, 240, 200, 150, Path::Narrow16 { taps: 4 });
        agrees(640, 480, 200, 150, Path::Narrow16 { taps: 8 });
        // 16 taps, with reduced row weights (`gcd(20, 6) == 2`).
        for (sw, dw) in [(200, 17), (131, 9), (60, 4), (25, 2)] {
            agrees(sw, 20, dw, 6, Path::Narrow16 { taps: 16 });
        }
        // Enlarging (one or two taps).
        agrees(10, 7, 33, 20, Path::Narrow16 { taps: 4 });
        agrees(1, 1, 9, 4, Path::Narrow16 { taps: 4 });
    }

    /// The `taps_pad` path of `sw -> dw` (`ResizeScratch::prepare`): 4, 8, or a loop (0).
    fn pad(sw: usize, dw: usize) -> usize {
        match (sw.div_ceil(dw) + 1).min(sw) {
            t if t <= 4 => 4,
            t if t <= 8 => 8,
            _ => 0,
        }
    }

    /// The 32-bit path: reduced row weights that sum to more than 128 (16-bit column sums
    /// widened), or row weights over 64 after the gcd (32-bit column sums), at every tap
    /// count; sources around the 16- and 32-column blocks, outputs of 1 to 9 pixels and wider.
    #[test]
    fn wide_edges() {
        let mut seen = Vec::new();
        for sw in [1, 3, 9, 16, 17, 31, 32, 33, 47, 64, 65, 200] {
            for dw in [1, 2, 7, 8, 9, 23] {
                if dw > sw {
                    continue;
                }
                // `gcd(131, 2) == 1`: the reduced row weights sum to 131 per output row.
                let want = Path::Wide {
                    narrow: true,
                    pad: pad(sw, dw),
                };
                agrees(sw, 131, dw, 2, want);
                seen.push(want);
                // 300 source rows to 1: the row weights sum to 300, over 257.
                if sw >= 16 {
                    let want = Path::Wide {
                        narrow: false,
                        pad: pad(sw, dw),
                    };
                    agrees(sw, 300, dw, 1, want);
                    seen.push(want);
                }
            }
        }
        for narrow in [true, false] {
            for pad in [4, 8, 0] {
                assert!(seen.contains(&Path::Wide { narrow, pad }), "{narrow} {pad}");
            }
        }
        // The bench's x0.37 at 640x480 (row weights up to 89 after the gcd of 2).
        agrees(
            640,
            480,
            237,
            178,
            Path::Wide {
                narrow: false,
                pad: 4,
            },
        );
        agrees(
            320,
            240,
            118,
            89,
            Path::Wide {
                narrow: false,
                pad: 4,
            },
        );
    }

    /// Sources narrower than 16 columns whose row weights need 32-bit column sums fall back
    /// (nothing written) and still agree through `resize_area_with`.
    #[test]
    fn other_sizes_fall_back() {
        agrees(15, 300, 4, 1, Path::None);
        agrees(9, 300, 1, 1, Path::None);
    }
}
