//! AVX2 kernels of the area resize (x86-64). The entry points are `unsafe` because they need
//! AVX2; the inner kernels also take raw offsets that `resize_rows` and `resize_hfirst` check
//! once per call (their `# Safety` sections). Every load and store stays inside the buffers
//! (full blocks, the last block moved back to end at the row's end, scalar below a block). The
//! arithmetic is exact integer arithmetic (and an `f32` division only where `div_f32` proved it
//! exact), so the bytes are the scalar path's. The AVX-512 level runs these kernels too.

use super::{DivPlan, HFirst, Ub, horizontal_scalar, vertical_scalar};
use crate::frame::{GrayImage, GrayView};
use crate::simd::ymm::{hadd_epi16, hadd_epi32, mulhi_epu16};
use std::arch::x86_64::*;

/// The tables of one resize, borrowed from the scratch (see `ResizeScratch`).
pub(super) struct Plan<'a> {
    pub(super) y_span: &'a [(usize, usize, usize)],
    pub(super) y_weights: &'a [u32],
    pub(super) x_first: &'a [usize],
    pub(super) x_weights: &'a [u32],
    pub(super) taps: usize,
    /// `taps` rounded up to 4 (when at most 4) or to a multiple of 8; the weights zero-padded
    /// to it.
    pub(super) x_weights_pad: &'a [u32],
    pub(super) taps_pad: usize,
    pub(super) denom: u64,
    /// `floor(n / denom) == (n * m) >> k` for every numerator `n` of this resize, when such a
    /// pair exists and every row weight fits `i16` (the 32-bit row sums need both).
    pub(super) magic: Option<(u64, u32)>,
    /// The row weights divided by `gcd(src_h, dst_h)` (each <= 64, an output row's sum <= 257),
    /// with the divisor and multiply-shift they go with (see `ResizeScratch`).
    pub(super) narrow: Option<(&'a [u8], u64, (u64, u32))>,
    /// With `narrow`: the column weights as `i16`, `taps16` (8 or 16; 0: none) per column,
    /// for 16-bit column sums.
    pub(super) x_weights16: &'a [i16],
    pub(super) taps16: usize,
    /// `x_weights16` divided by `gcd(src_w, dst_w)` (empty when not made), and the divisor
    /// of those sums: `(d, f32 reciprocal, multiply-shift)`.
    pub(super) x_weights16r: &'a [i16],
    pub(super) div16r: Option<DivPlan>,
}

/// [`vertical_strip`] with the reduced 8-bit row weights `wts` (each <= 64, their sum <= 257):
/// two rows per `maddubs` into 16-bit sums (no overflow: a pair gives at most 255 * 128, a
/// column at most 255 * 257). Returns per 32 columns the sums of columns 0-7 | 16-23 and
/// 8-15 | 24-31.
///
/// # Safety
/// As for [`vertical_strip`].
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn narrow_sums<const V: usize>(
    src: GrayView<'_>,
    y0: usize,
    wts: &[u8],
    at: usize,
) -> [[__m256i; 2]; V] {
    let zero = _mm256_setzero_si256();
    let stride = src.stride();
    // SAFETY: row `y0`, column `at` is inside the buffer (the caller's guarantee).
    let mut p = unsafe { src.as_bytes().as_ptr().add(y0 * stride + at) };
    let mut acc = [[zero; 2]; V];
    for pair in wts.chunks(2) {
        let (wb, two) = match pair {
            [_, wb] => (*wb, true),
            _ => (0, false),
        };
        let w = _mm256_set1_epi16(i16::from_le_bytes([pair[0], wb]));
        for (v, acc) in acc.iter_mut().enumerate() {
            // SAFETY: `p` points at a row of the pair, 32 V columns readable from `at`; the
            // second row is read only when there is one.
            let (a, b) = unsafe {
                let q = p.add(32 * v);
                let a = _mm256_loadu_si256(q.cast());
                let b = if two {
                    _mm256_loadu_si256(q.add(stride).cast())
                } else {
                    zero
                };
                (a, b)
            };
            // Bytes a0 b0 a1 b1 ... times (wa, wb): wa * a + wb * b per column, 16 bits.
            let lo = _mm256_maddubs_epi16(_mm256_unpacklo_epi8(a, b), w);
            let hi = _mm256_maddubs_epi16(_mm256_unpackhi_epi8(a, b), w);
            acc[0] = _mm256_add_epi16(acc[0], lo);
            acc[1] = _mm256_add_epi16(acc[1], hi);
        }
        if two {
            p = p.wrapping_add(2 * stride);
        }
    }
    acc
}

/// [`narrow_sums`] widened to 32 bits into `cols` (`32 V` long).
///
/// # Safety
/// As for [`vertical_strip`].
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vertical_strip_narrow<const V: usize>(
    src: GrayView<'_>,
    y0: usize,
    wts: &[u8],
    at: usize,
    cols: &mut [u32],
) {
    // SAFETY: the caller's guarantee.
    let acc = unsafe { narrow_sums::<V>(src, y0, wts, at) };
    for (v, acc) in acc.iter().enumerate() {
        let ordered = [
            _mm256_cvtepu16_epi32(_mm256_castsi256_si128(acc[0])),
            _mm256_cvtepu16_epi32(_mm256_castsi256_si128(acc[1])),
            _mm256_cvtepu16_epi32(_mm256_extracti128_si256::<1>(acc[0])),
            _mm256_cvtepu16_epi32(_mm256_extracti128_si256::<1>(acc[1])),
        ];
        let out: &mut [u32; 32] = (&mut cols[32 * v..32 * v + 32]).try_into().unwrap();
        for (i, o) in ordered.into_iter().enumerate() {
            // SAFETY: columns `8 i .. 8 i + 8` of the 32 in `out`.
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(8 * i).cast(), o) };
        }
    }
}

/// [`narrow_sums`] as 16 bits into `cols` (`32 V` long).
///
/// # Safety
/// As for [`vertical_strip`].
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vertical_strip16<const V: usize>(
    src: GrayView<'_>,
    y0: usize,
    wts: &[u8],
    at: usize,
    cols: &mut [u16],
) {
    // SAFETY: the caller's guarantee.
    let acc = unsafe { narrow_sums::<V>(src, y0, wts, at) };
    for (v, acc) in acc.iter().enumerate() {
        let ordered = [
            _mm256_permute2x128_si256::<0x20>(acc[0], acc[1]),
            _mm256_permute2x128_si256::<0x31>(acc[0], acc[1]),
        ];
        let out: &mut [u16; 32] = (&mut cols[32 * v..32 * v + 32]).try_into().unwrap();
        for (i, o) in ordered.into_iter().enumerate() {
            // SAFETY: columns `16 i .. 16 i + 16` of the 32 in `out`.
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(16 * i).cast(), o) };
        }
    }
}

/// Output pixels `o..o + 8` from 16-bit column sums (each <= `i16::MAX`) and `i16` weights,
/// `taps16` (8 or 16) per output: `madd` of the taps, then sums, divide, store.
///
/// # Safety
/// `cols[x_first[o + j] .. + taps16]` and `x_weights16[(o + j) * taps16 .. + taps16]` must be
/// in bounds for `j < 8`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn horizontal16(
    cols: &[u16],
    plan: &Plan<'_>,
    o: usize,
    out: &mut [u8; 8],
    div: [__m256i; 3],
) {
    let w16 = plan.x_weights16.as_ptr();
    let s = if plan.taps16 == 8 {
        let mut v = [_mm256_setzero_si256(); 4];
        for (j, vj) in v.iter_mut().enumerate() {
            // SAFETY: in bounds as the caller guarantees (outputs `o + 2j`, `o + 2j + 1`).
            unsafe {
                let c0 = cols.as_ptr().add(*plan.x_first.get_unchecked(o + 2 * j));
                let c1 = cols
                    .as_ptr()
                    .add(*plan.x_first.get_unchecked(o + 2 * j + 1));
                let c = _mm256_inserti128_si256::<1>(
                    _mm256_castsi128_si256(_mm_loadu_si128(c0.cast())),
                    _mm_loadu_si128(c1.cast()),
                );
                let w = _mm256_loadu_si256(w16.add((o + 2 * j) * 8).cast());
                *vj = _mm256_madd_epi16(c, w);
            }
        }
        // [o0 o2 o4 o6 | o1 o3 o5 o7] after two rounds of pairwise sums.
        let h = _mm256_hadd_epi32(_mm256_hadd_epi32(v[0], v[1]), _mm256_hadd_epi32(v[2], v[3]));
        _mm256_permutevar8x32_epi32(h, _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7))
    } else {
        let mut v = [_mm256_setzero_si256(); 8];
        for (j, vj) in v.iter_mut().enumerate() {
            // SAFETY: in bounds as the caller guarantees.
            unsafe {
                let c = cols.as_ptr().add(*plan.x_first.get_unchecked(o + j));
                let w = w16.add((o + j) * 16);
                *vj = _mm256_madd_epi16(_mm256_loadu_si256(c.cast()), _mm256_loadu_si256(w.cast()));
            }
        }
        hsum8(v)
    };
    store8(
        divide8(s, div[0], div[1], _mm256_castsi256_si128(div[2])),
        out,
    );
}

/// The weighted sums of the `32 V` columns `at..` over the source rows `y0..` with the
/// vertical weights `wts` (each <= `i16::MAX`) into `cols` (`32 V` long), two rows per `madd`.
///
/// # Safety
/// Rows `y0 .. y0 + wts.len()` must be rows of `src`, and `at + 32 V <= src.width()`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vertical_strip<const V: usize>(
    src: GrayView<'_>,
    y0: usize,
    wts: &[u32],
    at: usize,
    cols: &mut [u32],
) {
    let zero = _mm256_setzero_si256();
    let stride = src.stride();
    // SAFETY: row `y0`, column `at` is inside the buffer (the caller's guarantee).
    let mut p = unsafe { src.as_bytes().as_ptr().add(y0 * stride + at) };
    let mut acc = [[zero; 4]; V];
    for pair in wts.chunks(2) {
        let (wb, two) = match pair {
            [_, wb] => (*wb, true),
            _ => (0, false),
        };
        let w = _mm256_set1_epi32((pair[0] | (wb << 16)) as i32);
        for (v, acc) in acc.iter_mut().enumerate() {
            // SAFETY: `p` points at a row of the pair, 32 V columns readable from `at`; the
            // second row is read only when there is one.
            let (a, b) = unsafe {
                let q = p.add(32 * v);
                let a = _mm256_loadu_si256(q.cast());
                let b = if two {
                    _mm256_loadu_si256(q.add(stride).cast())
                } else {
                    zero
                };
                (a, b)
            };
            // Bytes a0 b0 a1 b1 ...: as 16-bit words, `madd` gives wa * a + wb * b per column.
            let lo = _mm256_unpacklo_epi8(a, b);
            let hi = _mm256_unpackhi_epi8(a, b);
            let parts = [
                _mm256_unpacklo_epi8(lo, zero),
                _mm256_unpackhi_epi8(lo, zero),
                _mm256_unpacklo_epi8(hi, zero),
                _mm256_unpackhi_epi8(hi, zero),
            ];
            for (s, part) in acc.iter_mut().zip(parts) {
                *s = _mm256_add_epi32(*s, _mm256_madd_epi16(part, w));
            }
        }
        if two {
            // SAFETY: stays inside the buffer or one past the rows read (never dereferenced).
            p = p.wrapping_add(2 * stride);
        }
    }
    for (v, acc) in acc.iter().enumerate() {
        // acc[0] holds columns 0-3 | 16-19, acc[1] 4-7 | 20-23, acc[2] 8-11 | 24-27,
        // acc[3] 12-15 | 28-31 (of this 32-column block).
        let ordered = [
            _mm256_permute2x128_si256::<0x20>(acc[0], acc[1]),
            _mm256_permute2x128_si256::<0x20>(acc[2], acc[3]),
            _mm256_permute2x128_si256::<0x31>(acc[0], acc[1]),
            _mm256_permute2x128_si256::<0x31>(acc[2], acc[3]),
        ];
        let out: &mut [u32; 32] = (&mut cols[32 * v..32 * v + 32]).try_into().unwrap();
        for (i, o) in ordered.into_iter().enumerate() {
            // SAFETY: columns `8 i .. 8 i + 8` of the 32 in `out`.
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(8 * i).cast(), o) };
        }
    }
}

/// The horizontal sums of 8 vectors, in order.
#[inline]
#[target_feature(enable = "avx2")]
fn hsum8(v: [__m256i; 8]) -> __m256i {
    let h01 = _mm256_hadd_epi32(v[0], v[1]);
    let h23 = _mm256_hadd_epi32(v[2], v[3]);
    let h45 = _mm256_hadd_epi32(v[4], v[5]);
    let h67 = _mm256_hadd_epi32(v[6], v[7]);
    let a = _mm256_hadd_epi32(h01, h23);
    let b = _mm256_hadd_epi32(h45, h67);
    _mm256_add_epi32(
        _mm256_permute2x128_si256::<0x20>(a, b),
        _mm256_permute2x128_si256::<0x31>(a, b),
    )
}

/// `floor((s + half) / denom)` of 8 sums by the multiply-shift `magic` (`m < 2^32`).
#[inline]
#[target_feature(enable = "avx2")]
fn divide8(s: __m256i, half: __m256i, m: __m256i, k: __m128i) -> __m256i {
    let n = _mm256_add_epi32(s, half);
    let even = _mm256_srl_epi64(_mm256_mul_epu32(n, m), k);
    let odd = _mm256_srl_epi64(_mm256_mul_epu32(_mm256_srli_epi64::<32>(n), m), k);
    _mm256_or_si256(even, _mm256_slli_epi64::<32>(odd))
}

/// Output pixels `o..o + 8` of a row from the column sums `cols`.
///
/// # Safety
/// `cols[x_first[o + j] .. x_first[o + j] + taps_pad]` and
/// `x_weights_pad[(o + j) * taps_pad .. (o + j + 1) * taps_pad]` must be in bounds for `j < 8`
/// (`resize_rows` checks it once per call), `taps_pad` a nonzero multiple of 8.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn horizontal8(
    cols: &[u32],
    plan: &Plan<'_>,
    o: usize,
    out: &mut [u8; 8],
    div: [__m256i; 3],
) {
    let taps_pad = plan.taps_pad;
    let mut v = [_mm256_setzero_si256(); 8];
    for (j, vj) in v.iter_mut().enumerate() {
        // SAFETY: in bounds as the caller guarantees.
        unsafe {
            let c = cols.as_ptr().add(*plan.x_first.get_unchecked(o + j));
            let w = plan.x_weights_pad.as_ptr().add((o + j) * taps_pad);
            let mut a =
                _mm256_mullo_epi32(_mm256_loadu_si256(c.cast()), _mm256_loadu_si256(w.cast()));
            let mut t = 8;
            while t < taps_pad {
                let p = _mm256_mullo_epi32(
                    _mm256_loadu_si256(c.add(t).cast()),
                    _mm256_loadu_si256(w.add(t).cast()),
                );
                a = _mm256_add_epi32(a, p);
                t += 8;
            }
            *vj = a;
        }
    }
    store8(
        divide8(hsum8(v), div[0], div[1], _mm256_castsi256_si128(div[2])),
        out,
    );
}

/// [`horizontal8`] for at most 4 taps (`taps_pad == 4`): two output pixels per vector.
///
/// # Safety
/// As for [`horizontal8`], with `taps_pad == 4`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn horizontal8_4(
    cols: &[u32],
    plan: &Plan<'_>,
    o: usize,
    out: &mut [u8; 8],
    div: [__m256i; 3],
) {
    let mut v = [_mm256_setzero_si256(); 4];
    for (j, vj) in v.iter_mut().enumerate() {
        // SAFETY: in bounds as the caller guarantees (4 taps of outputs `o + 2j`, `o + 2j + 1`).
        unsafe {
            let c0 = cols.as_ptr().add(*plan.x_first.get_unchecked(o + 2 * j));
            let c1 = cols
                .as_ptr()
                .add(*plan.x_first.get_unchecked(o + 2 * j + 1));
            let c = _mm256_inserti128_si256::<1>(
                _mm256_castsi128_si256(_mm_loadu_si128(c0.cast())),
                _mm_loadu_si128(c1.cast()),
            );
            let w = _mm256_loadu_si256(plan.x_weights_pad.as_ptr().add((o + 2 * j) * 4).cast());
            *vj = _mm256_mullo_epi32(c, w);
        }
    }
    // [o0 o2 o4 o6 | o1 o3 o5 o7] after two rounds of pairwise sums.
    let h = _mm256_hadd_epi32(_mm256_hadd_epi32(v[0], v[1]), _mm256_hadd_epi32(v[2], v[3]));
    let s = _mm256_permutevar8x32_epi32(h, _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7));
    store8(
        divide8(s, div[0], div[1], _mm256_castsi256_si128(div[2])),
        out,
    );
}

/// Stores 8 values <= 255 (32-bit lanes) as 8 bytes.
#[inline]
#[target_feature(enable = "avx2")]
fn store8(q: __m256i, out: &mut [u8; 8]) {
    let w = _mm256_packus_epi32(q, q);
    let b = _mm256_packus_epi16(w, w);
    let r = _mm_unpacklo_epi32(_mm256_castsi256_si128(b), _mm256_extracti128_si256::<1>(b));
    // SAFETY: `out` is 8 writable bytes.
    unsafe { _mm_storel_epi64(out.as_mut_ptr().cast(), r) };
}

/// The area resize with 32-bit sums: per output row, the vertical pass 64 (or 32) columns at a
/// time (`madd` of two source rows), then 8 output pixels at a time (their taps multiplied 8,
/// or for 4 taps or fewer two pixels' 4, at a time, summed, divided by a multiply-shift).
/// Rows narrower than a block take the scalar passes. `cols` must hold
/// `src.width() + plan.taps_pad` zeros or more, `cols16` `src.width() + plan.taps16`. Returns
/// `false`, having written nothing, when the tables allow neither 16-bit nor 32-bit row sums
/// (the caller then takes the scalar path).
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn resize_rows(
    src: GrayView<'_>,
    dst: &mut GrayImage,
    plan: &Plan<'_>,
    cols: &mut [u32],
    cols16: &mut [u16],
) -> bool {
    let (sw, sh) = (src.width(), src.height());
    let dw = dst.width();
    let (narrow, denom, magic) = match (plan.narrow, plan.magic) {
        (Some((w, d, m)), _) if w.len() == plan.y_weights.len() && sw >= 32 => (Some(w), d, m),
        (_, Some(m)) => (None, plan.denom, m),
        _ => return false,
    };
    let div = [
        _mm256_set1_epi32((denom / 2) as i32),
        _mm256_set1_epi64x(magic.0 as i64),
        _mm256_castsi128_si256(_mm_cvtsi32_si128(magic.1 as i32)),
    ];
    let pad = plan.taps_pad;
    // `x_first` does not decrease: the last output's taps reach the furthest.
    let in_bounds = (pad == 4 || (pad >= 8 && pad.is_multiple_of(8)))
        && plan.x_first.len() == dw
        && plan.x_weights_pad.len() == dw * pad
        && plan.x_first.windows(2).all(|p| p[0] <= p[1])
        && plan.x_first.last().is_some_and(|&f| f + pad <= cols.len());
    let t16 = plan.taps16;
    let in_bounds16 = (t16 == 8 || t16 == 16)
        && dw >= 8
        && plan.x_first.len() == dw
        && plan.x_weights16.len() == dw * t16
        && plan.x_first.windows(2).all(|p| p[0] <= p[1])
        && plan
            .x_first
            .last()
            .is_some_and(|&f| f + t16 <= cols16.len());
    if let Some(narrow) = narrow.filter(|_| in_bounds16) {
        if let Some((d, inv, magic)) = plan
            .div16r
            .filter(|_| dw >= 16 && sw >= 32 && plan.x_weights16r.len() == plan.x_weights16.len())
        {
            let div = match (inv, magic) {
                (Some(inv), _) => Some(Div32::F32(_mm256_set1_ps(inv))),
                (None, Some((m, k))) => Some(Div32::Magic(
                    _mm256_set1_epi64x(m as i64),
                    _mm_cvtsi32_si128(k as i32),
                )),
                (None, None) => None,
            };
            if let Some(div) = div {
                // SAFETY: AVX2 (this function's); `in_bounds16`: every output's taps inside
                // `cols16` and the tables.
                unsafe { resize_narrow16(src, dst, plan, narrow, cols16, (d, div)) };
                return true;
            }
        }
        for (out, &(y0, wa, wb)) in dst.rows_mut().zip(plan.y_span) {
            let wts = &narrow[wa..wb];
            assert!(
                y0 + wts.len() <= sh,
                "the row tables cover rows of the source"
            );
            let mut at = 0;
            while at < sw {
                if at + 64 <= sw {
                    // SAFETY: rows `y0 .. y0 + wts.len()` exist, columns `at .. at + 64` too.
                    unsafe { vertical_strip16::<2>(src, y0, wts, at, &mut cols16[at..at + 64]) };
                    at += 64;
                } else {
                    let at32 = at.min(sw - 32);
                    let c = &mut cols16[at32..at32 + 32];
                    // SAFETY: as above, columns `at32 .. at32 + 32`.
                    unsafe { vertical_strip16::<1>(src, y0, wts, at32, c) };
                    at = at32 + 32;
                }
            }
            let mut o = 0;
            while o < dw {
                let at = o.min(dw - 8);
                let o8: &mut [u8; 8] = (&mut out[at..at + 8]).try_into().unwrap();
                // SAFETY: `in_bounds16`: every output's taps inside `cols16` and the table.
                unsafe { horizontal16(cols16, plan, at, o8, div) };
                o += 8;
            }
        }
        return true;
    }
    for (out, &(y0, wa, wb)) in dst.rows_mut().zip(plan.y_span) {
        let wts = &plan.y_weights[wa..wb];
        if let Some(narrow) = narrow.filter(|_| y0 + wts.len() <= sh) {
            let wts = &narrow[wa..wb];
            let mut at = 0;
            while at < sw {
                if at + 64 <= sw {
                    // SAFETY: rows `y0 .. y0 + wts.len()` exist, columns `at .. at + 64` too.
                    unsafe { vertical_strip_narrow::<2>(src, y0, wts, at, &mut cols[at..at + 64]) };
                    at += 64;
                } else {
                    let at32 = at.min(sw - 32);
                    let c = &mut cols[at32..at32 + 32];
                    // SAFETY: as above, columns `at32 .. at32 + 32`.
                    unsafe { vertical_strip_narrow::<1>(src, y0, wts, at32, c) };
                    at = at32 + 32;
                }
            }
        } else if narrow.is_none() && sw >= 32 && y0 + wts.len() <= sh {
            let mut at = 0;
            while at < sw {
                if at + 64 <= sw {
                    // SAFETY: rows `y0 .. y0 + wts.len()` exist, columns `at .. at + 64` too.
                    unsafe { vertical_strip::<2>(src, y0, wts, at, &mut cols[at..at + 64]) };
                    at += 64;
                } else {
                    let at32 = at.min(sw - 32);
                    // SAFETY: as above, columns `at32 .. at32 + 32`.
                    unsafe { vertical_strip::<1>(src, y0, wts, at32, &mut cols[at32..at32 + 32]) };
                    at = at32 + 32;
                }
            }
        } else if let Some(narrow) = narrow {
            // Never taken (the tables cover only rows of `src`); kept exact all the same.
            cols[..sw].fill(0);
            for (iy, &w) in (y0..).zip(&narrow[wa..wb]) {
                for (c, &p) in cols[..sw].iter_mut().zip(src.row(iy)) {
                    *c += p as u32 * w as u32;
                }
            }
        } else {
            vertical_scalar(src, y0, wts, &mut cols[..sw]);
        }
        if dw >= 8 && in_bounds {
            let mut o = 0;
            while o < dw {
                let at = o.min(dw - 8);
                let o8: &mut [u8; 8] = (&mut out[at..at + 8]).try_into().unwrap();
                // SAFETY: `in_bounds`: every output's taps inside `cols` and the table.
                unsafe {
                    if pad == 4 {
                        horizontal8_4(cols, plan, at, o8, div)
                    } else {
                        horizontal8(cols, plan, at, o8, div)
                    }
                };
                o += 8;
            }
        } else {
            horizontal_scalar(
                &cols[..sw],
                out,
                plan.x_first,
                plan.x_weights,
                plan.taps,
                denom,
            );
        }
    }
    true
}

/// One source row reduced horizontally, `dw` sums: per block of 16 outputs (the last moved
/// back to end at `dw`), the 16-byte windows of its four groups of 4 in the lanes of two
/// vectors, `P` shuffles each into zero-extended word pairs and `pmaddwd` by the block's
/// weights; `store(o0, a, c)` gets the 32-bit sums of outputs `o0 .. o0 + 8` and `o0 + 8 ..
/// o0 + 16`.
///
/// # Safety
/// `hf` must hold the tables of a resize from a source of `row.len()` columns to `dw >= 16`
/// columns (`prepare`) with `hf.pairs == P`: every window inside `row`, `2 P` masks and weight
/// vectors per block.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn hfirst_blocks<const P: usize>(
    row: &[u8],
    dw: usize,
    hf: &HFirst,
    mut store: impl FnMut(usize, __m256i, __m256i),
) {
    let (mut masks, mut weights) = (hf.masks.as_ptr(), hf.weights.as_ptr());
    let row = row.as_ptr();
    let window = |a: u32, b: u32| {
        // SAFETY: the windows are inside the row (the caller's guarantee).
        unsafe {
            _mm256_inserti128_si256::<1>(
                _mm256_castsi128_si256(_mm_loadu_si128(row.add(a as usize).cast())),
                _mm_loadu_si128(row.add(b as usize).cast()),
            )
        }
    };
    for (b, base) in hf.bases.iter().enumerate() {
        let (va, vb) = (window(base[0], base[1]), window(base[2], base[3]));
        let (mut a, mut c) = (_mm256_setzero_si256(), _mm256_setzero_si256());
        // SAFETY: the block's `2 P` masks and weight vectors are inside the tables (the
        // caller's guarantee).
        unsafe {
            for p in 0..P {
                let (m, w) = (masks.add(64 * p), weights.add(32 * p));
                let (ma, mb) = (
                    _mm256_loadu_si256(m.cast()),
                    _mm256_loadu_si256(m.add(32).cast()),
                );
                let (wa, wb) = (
                    _mm256_loadu_si256(w.cast()),
                    _mm256_loadu_si256(w.add(16).cast()),
                );
                a = _mm256_add_epi32(a, _mm256_madd_epi16(_mm256_shuffle_epi8(va, ma), wa));
                c = _mm256_add_epi32(c, _mm256_madd_epi16(_mm256_shuffle_epi8(vb, mb), wb));
            }
            masks = masks.add(64 * P);
            weights = weights.add(32 * P);
        }
        store((16 * b).min(dw - 16), a, c);
    }
}

/// [`hfirst_blocks`] into `out` (`dw` sums) packed to 16 bits, offset by `-32768` when
/// `offset` (for the 32-bit vertical pass).
///
/// # Safety
/// As for [`hfirst_blocks`] with `dw == out.len()`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn hfirst_row<const P: usize>(row: &[u8], out: &mut [u16], hf: &HFirst, offset: bool) {
    let flip = _mm256_set1_epi16(if offset { i16::MIN } else { 0 });
    let (dw, dst) = (out.len(), out.as_mut_ptr());
    let store = |o0: usize, a: __m256i, c: __m256i| {
        // [a0-3 c0-3 | a4-7 c4-7] to outputs 0-15 in order.
        let sums = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packus_epi32(a, c));
        // SAFETY: `o0 + 16 <= dw`: outputs `o0 .. o0 + 16` of `out`.
        unsafe { _mm256_storeu_si256(dst.add(o0).cast(), _mm256_xor_si256(sums, flip)) };
    };
    // SAFETY: the caller's guarantee.
    unsafe { hfirst_blocks::<P>(row, dw, hf, store) };
}

/// One source row reduced horizontally into `out` (`dw` sums) by the [`Ub::Eight`] tables:
/// per block of 16 outputs (the last moved back to end at `dw`), the 16-byte windows of its two
/// lanes (one 32-byte load when `DIRECT`), per pair a `pshufb` (none when `DIRECT`) and a
/// `pmaddubsw`, the `P` products added as words, stored at the block's first output
/// (`ub_bases[b][4]`), offset by `-32768` when `OFFSET`.
///
/// # Safety
/// `hf` must hold the [`Ub::Eight`] tables (`ub_pairs == P`, `ub_direct` when `DIRECT`) of a
/// resize from a source of `row.len()` columns to `out.len()` columns (`prepare`): every window
/// inside `row`, `P` masks and weight vectors per block.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn ub_row8<const P: usize, const DIRECT: bool, const OFFSET: bool>(
    row: &[u8],
    out: &mut [u16],
    hf: &HFirst,
) {
    let flip = _mm256_set1_epi16(i16::MIN);
    let dst = out.as_mut_ptr();
    let (mut masks, mut weights) = (hf.ub_masks.as_ptr(), hf.ub_weights.as_ptr());
    let row = row.as_ptr();
    for base in &hf.ub_bases {
        // SAFETY: the windows, masks and weights are inside the row and the tables, outputs
        // `base[4] .. base[4] + 16` inside `out` (the caller's guarantee).
        unsafe {
            let v = if DIRECT {
                _mm256_loadu_si256(row.add(base[0] as usize).cast())
            } else {
                _mm256_inserti128_si256::<1>(
                    _mm256_castsi128_si256(_mm_loadu_si128(row.add(base[0] as usize).cast())),
                    _mm_loadu_si128(row.add(base[1] as usize).cast()),
                )
            };
            let mut acc = _mm256_setzero_si256();
            for p in 0..P {
                let x = if DIRECT {
                    v
                } else {
                    _mm256_shuffle_epi8(v, _mm256_loadu_si256(masks.add(32 * p).cast()))
                };
                let w = _mm256_loadu_si256(weights.add(32 * p).cast());
                let s = _mm256_maddubs_epi16(x, w);
                acc = if p == 0 { s } else { _mm256_add_epi16(acc, s) };
            }
            masks = masks.add(32 * P);
            weights = weights.add(32 * P);
            if OFFSET {
                acc = _mm256_xor_si256(acc, flip);
            }
            _mm256_storeu_si256(dst.add(base[4] as usize).cast(), acc);
        }
    }
}

/// [`ub_row8`] by the [`Ub::Four`] tables: per block of 16 outputs, the windows of its four
/// groups of 4 in the lanes of two vectors, one `pshufb` and one `pmaddubsw` each (the two
/// pairs of an output in adjacent words), a `pmaddwd` by ones adding the pairs, packed, stored
/// at the block's first output (`ub_bases[b][4]`), offset by `-32768` when `OFFSET`.
///
/// # Safety
/// `hf` must hold the [`Ub::Four`] tables of a resize from a source of `row.len()` columns to
/// `out.len()` columns (`prepare`): every window inside `row`, 2 masks and weight vectors per
/// block.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn ub_row4<const OFFSET: bool>(row: &[u8], out: &mut [u16], hf: &HFirst) {
    let flip = _mm256_set1_epi16(i16::MIN);
    let dst = out.as_mut_ptr();
    let (mut masks, mut weights) = (hf.ub_masks.as_ptr(), hf.ub_weights.as_ptr());
    let row = row.as_ptr();
    let ones = _mm256_set1_epi16(1);
    for base in &hf.ub_bases {
        // SAFETY: the windows, masks and weights are inside the row and the tables, outputs
        // `base[4] .. base[4] + 16` inside `out` (the caller's guarantee).
        unsafe {
            let window = |a: u32, c: u32| {
                _mm256_inserti128_si256::<1>(
                    _mm256_castsi128_si256(_mm_loadu_si128(row.add(a as usize).cast())),
                    _mm_loadu_si128(row.add(c as usize).cast()),
                )
            };
            let sums = |v: __m256i, m: *const u8, w: *const i8| {
                let x = _mm256_shuffle_epi8(v, _mm256_loadu_si256(m.cast()));
                let s = _mm256_maddubs_epi16(x, _mm256_loadu_si256(w.cast()));
                _mm256_madd_epi16(s, ones)
            };
            let a = sums(window(base[0], base[1]), masks, weights);
            let c = sums(window(base[2], base[3]), masks.add(32), weights.add(32));
            masks = masks.add(64);
            weights = weights.add(64);
            // [a0-3 c0-3 | a4-7 c4-7] to outputs 0-15 in order.
            let mut q = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packus_epi32(a, c));
            if OFFSET {
                q = _mm256_xor_si256(q, flip);
            }
            _mm256_storeu_si256(dst.add(base[4] as usize).cast(), q);
        }
    }
}

/// [`hfirst_row`] by the [`Ub`] tables when there are some.
///
/// # Safety
/// As for [`ub_row8`] and [`ub_row4`], by `hf.ub`.
#[target_feature(enable = "avx2")]
unsafe fn ub_row<const P: usize, const DIRECT: bool>(
    row: &[u8],
    out: &mut [u16],
    hf: &HFirst,
    offset: bool,
) {
    // SAFETY: the caller's guarantee.
    unsafe {
        match (hf.ub, offset) {
            (Ub::Four, false) => ub_row4::<false>(row, out, hf),
            (Ub::Four, true) => ub_row4::<true>(row, out, hf),
            (_, false) => ub_row8::<P, DIRECT, false>(row, out, hf),
            (_, true) => ub_row8::<P, DIRECT, true>(row, out, hf),
        }
    }
}

/// [`hfirst_blocks`] into `out` (`dw` sums) in 32 bits (`hf.wide`: row sums over 16 bits).
///
/// # Safety
/// As for [`hfirst_blocks`] with `dw == out.len()`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn hfirst_row32<const P: usize>(row: &[u8], out: &mut [u32], hf: &HFirst) {
    let (dw, dst) = (out.len(), out.as_mut_ptr());
    let store = |o0: usize, a: __m256i, c: __m256i| {
        // SAFETY: `o0 + 16 <= dw`: outputs `o0 .. o0 + 16` of `out`.
        unsafe {
            _mm256_storeu_si256(dst.add(o0).cast(), a);
            _mm256_storeu_si256(dst.add(o0 + 8).cast(), c);
        }
    };
    // SAFETY: the caller's guarantee.
    unsafe { hfirst_blocks::<P>(row, dw, hf, store) };
}

/// An output row from its `N` source rows' 32-bit sums `rows` (`hf.wide`) and weights `wts`,
/// 16 outputs at a time (the last 16 moved back): `pmulld` by the weights, `half` added,
/// divided by `div`.
///
/// # Safety
/// Each pointer of `rows` must point at `out.len() >= 16` readable sums, every weighted sum
/// below `2^32` as `HFirst` guarantees.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vertical_wide<const N: usize>(
    rows: &[*const u32; N],
    wts: &[i16],
    out: &mut [u8],
    half: __m256i,
    div: Div32,
) {
    let dw = out.len();
    let w: [__m256i; N] = std::array::from_fn(|i| _mm256_set1_epi32(wts[i] as i32));
    let order = _mm256_setr_epi32(0, 4, 1, 5, 0, 0, 0, 0);
    let mut o = 0;
    while o < dw {
        let at = o.min(dw - 16);
        let (mut lo, mut hi) = (half, half);
        for (&r, &w) in rows.iter().zip(&w) {
            // SAFETY: `at + 16 <= dw` sums of the row (the caller's guarantee).
            let (a, b) = unsafe {
                (
                    _mm256_loadu_si256(r.add(at).cast()),
                    _mm256_loadu_si256(r.add(at + 8).cast()),
                )
            };
            lo = _mm256_add_epi32(lo, _mm256_mullo_epi32(a, w));
            hi = _mm256_add_epi32(hi, _mm256_mullo_epi32(b, w));
        }
        // Per lane: outputs 0-3 and 8-11 | 4-7 and 12-15; dwords 0, 4, 1, 5 in order.
        let q = _mm256_packus_epi32(div.apply(lo), div.apply(hi));
        let q = _mm256_permutevar8x32_epi32(_mm256_packus_epi16(q, q), order);
        // SAFETY: outputs `at .. at + 16` of the row.
        unsafe { _mm_storeu_si128(out.as_mut_ptr().add(at).cast(), _mm256_castsi256_si128(q)) };
        o += 16;
    }
}

/// An output row from its `N` source rows' horizontal sums `rows` (each `out.len() >= 32`
/// long) and weights `wts`, 32 outputs at a time (the last 32 moved back), in 16 bits:
/// `(sum + half)` divided by `mulhi` by `m` and a shift by `k`.
///
/// # Safety
/// Each pointer of `rows` must point at `out.len()` readable sums, every weighted sum in 16
/// bits as `HFirst` guarantees.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vertical16<const N: usize>(
    rows: &[*const u16; N],
    wts: &[i16],
    out: &mut [u8],
    half: i16,
    m: u16,
    k: u32,
) {
    let dw = out.len();
    let w: [__m256i; N] = std::array::from_fn(|i| _mm256_set1_epi16(wts[i]));
    let (half, m, k) = (
        _mm256_set1_epi16(half),
        _mm256_set1_epi16(m as i16),
        _mm_cvtsi32_si128(k as i32),
    );
    let chunk = |at: usize| {
        let mut acc = half;
        for (&r, &w) in rows.iter().zip(&w) {
            // SAFETY: `at + 16 <= dw` sums of the row (the caller's guarantee).
            let h = unsafe { _mm256_loadu_si256(r.add(at).cast()) };
            acc = _mm256_add_epi16(acc, _mm256_mullo_epi16(h, w));
        }
        _mm256_srl_epi16(mulhi_epu16(acc, m), k)
    };
    let mut o = 0;
    while o < dw {
        let at = o.min(dw - 32);
        let q = _mm256_packus_epi16(chunk(at), chunk(at + 16));
        let q = _mm256_permute4x64_epi64::<0b11_01_10_00>(q);
        // SAFETY: outputs `at .. at + 32` of the row.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(at).cast(), q) };
        o += 32;
    }
}

/// The division of [`vertical32`]: `floor(n / d)` of 8 sums `n`, by an `f32` multiply (exact
/// as `div_f32` checked) or by the multiply-shift.
#[derive(Clone, Copy)]
enum Div32 {
    F32(__m256),
    Magic(__m256i, __m128i),
}

impl Div32 {
    #[inline]
    #[target_feature(enable = "avx2")]
    fn apply(self, n: __m256i) -> __m256i {
        match self {
            Div32::F32(inv) => _mm256_cvttps_epi32(_mm256_mul_ps(_mm256_cvtepi32_ps(n), inv)),
            Div32::Magic(m, k) => divide8(n, _mm256_setzero_si256(), m, k),
        }
    }
}

/// [`vertical16`] in 32 bits: the sums offset by `-32768` (`i16`), the `N` pairs of rows
/// `pairs` (an odd last row pairs with itself at weight 0) one `pmaddwd` each, `c = 32768 sy +
/// d / 2` added back, divided by `div`, 16 outputs at a time (the last 16 moved back).
///
/// # Safety
/// Each pointer of `pairs` must point at `out.len() >= 16` readable sums, the sums and weights
/// as `HFirst` guarantees.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vertical32<const N: usize>(
    pairs: &[(*const u16, *const u16, __m256i); N],
    out: &mut [u8],
    c: __m256i,
    div: Div32,
) {
    let dw = out.len();
    let mut o = 0;
    while o < dw {
        let at = o.min(dw - 16);
        let (mut lo, mut hi) = (c, c);
        for &(ra, rb, w) in pairs {
            // SAFETY: `at + 16 <= dw` sums of the rows (the caller's guarantee).
            let (a, b) = unsafe {
                (
                    _mm256_loadu_si256(ra.add(at).cast()),
                    _mm256_loadu_si256(rb.add(at).cast()),
                )
            };
            lo = _mm256_add_epi32(lo, _mm256_madd_epi16(_mm256_unpacklo_epi16(a, b), w));
            hi = _mm256_add_epi32(hi, _mm256_madd_epi16(_mm256_unpackhi_epi16(a, b), w));
        }
        // lo: outputs 0-3 | 8-11, hi: 4-7 | 12-15; the packs put them in order per lane.
        let q = _mm256_packus_epi32(div.apply(lo), div.apply(hi));
        let q = _mm256_permute4x64_epi64::<0b00_00_10_00>(_mm256_packus_epi16(q, q));
        // SAFETY: outputs `at .. at + 16` of the row.
        unsafe { _mm_storeu_si128(out.as_mut_ptr().add(at).cast(), _mm256_castsi256_si128(q)) };
        o += 16;
    }
}

/// The area resize by exactly 2 on both axes (`src` is `2 dw x 2 dh`, `dw >= 32`): each output
/// pixel is `(a + b + c + d + 2) >> 2` of its 2 x 2 source pixels, the rounding of
/// `resize_area` (the weights are all equal). Per 32 outputs: four `pmaddubsw` by ones (the
/// horizontal pair sums of both rows, 16 bits), two adds of the rows, the rounding, a shift, a
/// pack and a store; the last block moved back to end at the row's end.
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn resize_halve(src: GrayView<'_>, dst: &mut GrayImage) {
    let dw = dst.width();
    assert!(
        dw >= 32 && src.width() == 2 * dw && src.height() == 2 * dst.height(),
        "a halving: 2 dw x 2 dh to dw x dh, dw >= 32"
    );
    let (ones, two) = (_mm256_set1_epi8(1), _mm256_set1_epi16(2));
    for (y, out) in dst.rows_mut().enumerate() {
        let (r0, r1) = (src.row(2 * y).as_ptr(), src.row(2 * y + 1).as_ptr());
        let mut o = 0;
        while o < dw {
            let at = o.min(dw - 32);
            // SAFETY: source bytes `2 at .. 2 at + 64 <= 2 dw` of both rows, outputs
            // `at .. at + 32 <= dw`.
            unsafe {
                let sums = |i: usize| {
                    let a = _mm256_loadu_si256(r0.add(2 * at + 32 * i).cast());
                    let b = _mm256_loadu_si256(r1.add(2 * at + 32 * i).cast());
                    let s = _mm256_add_epi16(
                        _mm256_maddubs_epi16(a, ones),
                        _mm256_maddubs_epi16(b, ones),
                    );
                    _mm256_srli_epi16::<2>(_mm256_add_epi16(s, two))
                };
                let q = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packus_epi16(
                    sums(0),
                    sums(1),
                ));
                _mm256_storeu_si256(out.as_mut_ptr().add(at).cast(), q);
            }
            o += 32;
        }
    }
}

/// The horizontal-first area resize (see `HFirst`): source rows reduced horizontally into the
/// ring as the output rows need them, then per output row its source rows' sums weighted,
/// added (16 or 32 bits), divided, 16 outputs at a time (the last 16 moved back to end at the
/// row's end).
///
/// # Safety
/// The CPU must support AVX2, and `hf` (with `ok`) and `y_span` must be the tables of this
/// resize's sizes (`ResizeScratch::prepare`).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn resize_hfirst(
    src: GrayView<'_>,
    dst: &mut GrayImage,
    hf: &mut HFirst,
    y_span: &[(usize, usize, usize)],
) {
    let (dw, rows) = (dst.width(), hf.rows);
    if hf.wide {
        // SAFETY: the caller's guarantee.
        return unsafe { resize_hfirst_wide(src, dst, hf, y_span) };
    }
    if hf.div16.is_some() && hf.ub != Ub::None {
        // SAFETY: the caller's guarantee.
        return unsafe { resize_fused(src, dst, hf, y_span) };
    }
    let mut ring = std::mem::take(&mut hf.ring);
    assert!(
        hf.ok
            && dw >= 32
            && (1..=8).contains(&rows)
            && (1..=4).contains(&hf.pairs)
            && ring.len() == rows * dw
            && src.width() >= 16
            && hf.bases.len() == dw.div_ceil(16)
            && hf.masks.len() == hf.bases.len() * hf.pairs * 64
            && hf.weights.len() == hf.bases.len() * hf.pairs * 32,
        "the tables were made for these sizes"
    );
    let offset = hf.div16.is_none();
    let div = match (hf.inv, hf.magic) {
        (Some(inv), _) => Div32::F32(_mm256_set1_ps(inv)),
        (None, Some((m, k))) => {
            Div32::Magic(_mm256_set1_epi64x(m as i64), _mm_cvtsi32_si128(k as i32))
        }
        // Unused: `ok` with neither means the 16-bit mode.
        (None, None) => Div32::F32(_mm256_setzero_ps()),
    };
    let ub_blocks = hf.ub_bases.len() == hf.bases.len();
    let horizontal: unsafe fn(&[u8], &mut [u16], &HFirst, bool) = match (hf.ub, hf.ub_pairs) {
        (Ub::Four, _) if ub_blocks && hf.ub_masks.len() == hf.bases.len() * 64 => {
            ub_row::<2, false>
        }
        (Ub::Eight, p @ (1 | 2)) if ub_blocks && hf.ub_masks.len() == hf.bases.len() * p * 32 => {
            match (p, hf.ub_direct) {
                (1, true) => ub_row::<1, true>,
                (1, false) => ub_row::<1, false>,
                _ => ub_row::<2, false>,
            }
        }
        _ => match hf.pairs {
            1 => hfirst_row::<1>,
            2 => hfirst_row::<2>,
            3 => hfirst_row::<3>,
            _ => hfirst_row::<4>,
        },
    };
    assert_eq!(hf.ub_weights.len(), hf.ub_masks.len());
    // `prepare` made the offsets `slot * dw` with `slot < rows`, with the ring: each is a ring
    // row of `dw` sums.
    assert!(
        hf.row_offs.len() == y_span.len() && hf.pair_words.len() == y_span.len(),
        "the row tables were made for these sizes"
    );
    let (c, half) = (
        _mm256_set1_epi32((32768 * hf.sy + hf.d / 2) as i32),
        (hf.d / 2) as i16,
    );
    // The next source row to reduce and its ring offset (`next % rows * dw`, kept by adds).
    let (mut next, mut slot) = (0, 0);
    for (((out, &(y0, wa, wb)), offs), words) in dst
        .rows_mut()
        .zip(y_span)
        .zip(&hf.row_offs)
        .zip(&hf.pair_words)
    {
        let wts = &hf.y_weights[wa..wb];
        while next < y0 + wts.len() {
            // SAFETY: the tables are this resize's (the caller's guarantee, checked above).
            unsafe { horizontal(src.row(next), &mut ring[slot..slot + dw], hf, offset) };
            next += 1;
            slot += dw;
            if slot == ring.len() {
                slot = 0;
            }
        }
        let base = ring.as_ptr();
        // SAFETY: every offset is a ring row of `dw` sums (`prepare`, see above); the sums fit
        // the mode chosen by `prepare`.
        unsafe {
            if let Some((m, k)) = hf.div16 {
                let ptrs: [*const u16; 8] = std::array::from_fn(|i| base.add(offs[i]));
                macro_rules! rows {
                    ($($n:literal)*) => {
                        match wts.len() {
                            $($n => vertical16::<$n>(
                                ptrs[..$n].try_into().unwrap(), wts, out, half, m, k,
                            ),)*
                            _ => {}
                        }
                    };
                }
                rows!(1 2 3 4 5 6 7 8);
            } else {
                macro_rules! pairs {
                    ($($n:literal)*) => {
                        match wts.len().div_ceil(2) {
                            $($n => {
                                let pairs: [_; $n] = std::array::from_fn(|p| {
                                    (
                                        base.add(offs[2 * p]),
                                        base.add(offs[2 * p + 1]),
                                        _mm256_set1_epi32(words[p]),
                                    )
                                });
                                vertical32::<$n>(&pairs, out, c, div)
                            })*
                            _ => {}
                        }
                    };
                }
                pairs!(1 2 3 4);
            }
        }
    }
    hf.ring = ring;
}

/// [`resize_hfirst`] with 32-bit row sums (`hf.wide`).
///
/// # Safety
/// As for [`resize_hfirst`].
#[target_feature(enable = "avx2")]
unsafe fn resize_hfirst_wide(
    src: GrayView<'_>,
    dst: &mut GrayImage,
    hf: &mut HFirst,
    y_span: &[(usize, usize, usize)],
) {
    let (dw, rows) = (dst.width(), hf.rows);
    let mut ring = std::mem::take(&mut hf.ring32);
    assert!(
        hf.ok
            && hf.wide
            && dw >= 32
            && (1..=8).contains(&rows)
            && (1..=4).contains(&hf.pairs)
            && ring.len() == rows * dw
            && src.width() >= 16
            && hf.bases.len() == dw.div_ceil(16)
            && hf.masks.len() == hf.bases.len() * hf.pairs * 64
            && hf.weights.len() == hf.bases.len() * hf.pairs * 32,
        "the tables were made for these sizes"
    );
    let div = match (hf.inv, hf.magic) {
        (Some(inv), _) => Div32::F32(_mm256_set1_ps(inv)),
        (None, Some((m, k))) => {
            Div32::Magic(_mm256_set1_epi64x(m as i64), _mm_cvtsi32_si128(k as i32))
        }
        // Not `ok`: never reached (checked above).
        (None, None) => Div32::F32(_mm256_setzero_ps()),
    };
    let half = _mm256_set1_epi32((hf.d / 2) as i32);
    let horizontal = match hf.pairs {
        1 => hfirst_row32::<1>,
        2 => hfirst_row32::<2>,
        3 => hfirst_row32::<3>,
        _ => hfirst_row32::<4>,
    };
    // `prepare` made the offsets `slot * dw` with `slot < rows`, with the ring: each is a ring
    // row of `dw` sums.
    assert_eq!(
        hf.row_offs.len(),
        y_span.len(),
        "the row tables were made for these sizes"
    );
    // The next source row to reduce and its ring offset (`next % rows * dw`, kept by adds).
    let (mut next, mut slot) = (0, 0);
    for ((out, &(y0, wa, wb)), offs) in dst.rows_mut().zip(y_span).zip(&hf.row_offs) {
        let wts = &hf.y_weights[wa..wb];
        while next < y0 + wts.len() {
            // SAFETY: the tables are this resize's (the caller's guarantee, checked above).
            unsafe { horizontal(src.row(next), &mut ring[slot..slot + dw], hf) };
            next += 1;
            slot += dw;
            if slot == ring.len() {
                slot = 0;
            }
        }
        let base = ring.as_ptr();
        // SAFETY: every offset is a ring row of `dw` sums (`prepare`, see above).
        let ptrs: [*const u32; 8] = std::array::from_fn(|i| unsafe { base.add(offs[i]) });
        macro_rules! rows {
            ($($n:literal)*) => {
                match wts.len() {
                    // SAFETY: every pointer is a ring row of `dw` sums.
                    $($n => unsafe {
                        vertical_wide::<$n>(ptrs[..$n].try_into().unwrap(), wts, out, half, div)
                    },)*
                    _ => {}
                }
            };
        }
        rows!(1 2 3 4 5 6 7 8);
    }
    hf.ring32 = ring;
}

/// The division of [`fused_rows`]: `half`, the `mulhi` multiplier and the shift.
type Div16 = (__m256i, __m256i, __m128i);

/// The most source rows a pair of output rows reads in [`fused_rows`].
const FUSED_ROWS: usize = 10;

/// The [`Ub`] tables with 16-bit sums (`hf.div16`) without the ring: one output row (`NB ==
/// 0`) or two consecutive ones, `A` of `NA` source rows and `B` of `NB`, the first `S` rows of
/// `B` the last of `A`. Per block of 16 outputs, each of the `NA + NB - S` source rows is
/// reduced horizontally in registers (the shuffles and `pmaddubsw` of [`ub_row8`] or
/// [`ub_row4`]), multiplied by its row weight in each output row that reads it (`pmullw`) and
/// added up in 16 bits; then `half` is added, the sums divided by `mulhi` and a shift, packed and
/// stored at the block's first output (`ub_bases[b][4]`). The window offsets, masks and weights
/// of a block are read once for all its rows, and no sum goes through memory. The 16-bit sums
/// wrap only where their exact values do not fit (`FOUR`: a word is one of an output's two pair
/// sums, both non-negative, their total below `2^16`), so the final sums are exact.
///
/// # Safety
/// `rows` must point at the `NA + NB - S` source rows (at most [`FUSED_ROWS`]) of the resize whose
/// tables `hf` holds (`Ub::Four` when `FOUR`, else `Ub::Eight` with `ub_pairs == P`, and
/// `ub_direct` when `DIRECT`), each of the source's width; `outs` at output rows (`B` only when
/// `NB > 0`) of the width `hf.ub_bases` was made for; `wa` and `wb` must hold `NA` and `NB` row
/// weights, the weighted sums fitting 16 bits as `HFirst` guarantees with `div16`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn fused_rows<
    const NA: usize,
    const NB: usize,
    const S: usize,
    const P: usize,
    const DIRECT: bool,
    const FOUR: bool,
>(
    rows: &[*const u8; FUSED_ROWS],
    (wa, wb): (&[i16], &[i16]),
    (out_a, out_b): (*mut u8, *mut u8),
    hf: &HFirst,
    (half, m, k): Div16,
) {
    let wa: [__m256i; NA] = std::array::from_fn(|i| _mm256_set1_epi16(wa[i]));
    let wb: [__m256i; NB] = std::array::from_fn(|i| _mm256_set1_epi16(wb[i]));
    let (mut masks, mut weights) = (hf.ub_masks.as_ptr(), hf.ub_weights.as_ptr());
    let order = _mm256_setr_epi32(0, 4, 1, 5, 0, 0, 0, 0);
    let zero = _mm256_setzero_si256();
    let vecs = if FOUR { 2 } else { P };
    for base in &hf.ub_bases {
        // SAFETY: the windows, masks and weights are inside the rows and the tables, outputs
        // `base[4] .. base[4] + 16` inside the output rows (the caller's guarantee).
        unsafe {
            let window = |row: *const u8, a: u32, c: u32| {
                _mm256_inserti128_si256::<1>(
                    _mm256_castsi128_si256(_mm_loadu_si128(row.add(a as usize).cast())),
                    _mm_loadu_si128(row.add(c as usize).cast()),
                )
            };
            let mv: [__m256i; 2] =
                std::array::from_fn(|v| _mm256_loadu_si256(masks.add(32 * v.min(vecs - 1)).cast()));
            let wv: [__m256i; 2] = std::array::from_fn(|v| {
                _mm256_loadu_si256(weights.add(32 * v.min(vecs - 1)).cast())
            });
            // The 16-bit pair sums of one source row: [outputs 0-7 | 8-15, unused], or
            // (`FOUR`) the two pairs of each output of groups 0 | 1 and 2 | 3.
            let reduce = |row: *const u8| -> [__m256i; 2] {
                if FOUR {
                    let a = window(row, base[0], base[1]);
                    let c = window(row, base[2], base[3]);
                    [
                        _mm256_maddubs_epi16(_mm256_shuffle_epi8(a, mv[0]), wv[0]),
                        _mm256_maddubs_epi16(_mm256_shuffle_epi8(c, mv[1]), wv[1]),
                    ]
                } else {
                    let v = if DIRECT {
                        _mm256_loadu_si256(row.add(base[0] as usize).cast())
                    } else {
                        window(row, base[0], base[1])
                    };
                    let mut s = zero;
                    for p in 0..P {
                        let x = if DIRECT {
                            v
                        } else {
                            _mm256_shuffle_epi8(v, mv[p])
                        };
                        let t = _mm256_maddubs_epi16(x, wv[p]);
                        s = if p == 0 { t } else { _mm256_add_epi16(s, t) };
                    }
                    [s, zero]
                }
            };
            let init = if FOUR { zero } else { half };
            let (mut acc_a, mut acc_b) = ([init, zero], [init, zero]);
            for u in 0..NA + NB - S {
                let x = reduce(rows[u]);
                let halves = if FOUR { 2 } else { 1 };
                if u < NA {
                    for h in 0..halves {
                        acc_a[h] = _mm256_add_epi16(acc_a[h], _mm256_mullo_epi16(x[h], wa[u]));
                    }
                }
                if NB > 0 && u + S >= NA {
                    for h in 0..halves {
                        let w = wb[u + S - NA];
                        acc_b[h] = _mm256_add_epi16(acc_b[h], _mm256_mullo_epi16(x[h], w));
                    }
                }
            }
            let finish = |acc: [__m256i; 2]| {
                if FOUR {
                    // Adjacent words are an output's two pairs: outputs 0-3 8-11 | 4-7 12-15.
                    let s = _mm256_add_epi16(hadd_epi16(acc[0], acc[1]), half);
                    let q = _mm256_srl_epi16(mulhi_epu16(s, m), k);
                    _mm256_permutevar8x32_epi32(_mm256_packus_epi16(q, q), order)
                } else {
                    let q = _mm256_srl_epi16(mulhi_epu16(acc[0], m), k);
                    _mm256_permute4x64_epi64::<0b00_00_10_00>(_mm256_packus_epi16(q, q))
                }
            };
            let at = base[4] as usize;
            _mm_storeu_si128(out_a.add(at).cast(), _mm256_castsi256_si128(finish(acc_a)));
            if NB > 0 {
                _mm_storeu_si128(out_b.add(at).cast(), _mm256_castsi256_si128(finish(acc_b)));
            }
            masks = masks.add(32 * vecs);
            weights = weights.add(32 * vecs);
        }
    }
}

/// [`resize_hfirst`] by [`fused_rows`] (the [`Ub`] tables and 16-bit sums): two output rows at
/// a time when each reads 2 or 3 source rows and they share at most one, else one.
///
/// # Safety
/// As for [`resize_hfirst`], with `hf.div16` and `hf.ub` not [`Ub::None`].
#[target_feature(enable = "avx2")]
unsafe fn resize_fused(
    src: GrayView<'_>,
    dst: &mut GrayImage,
    hf: &HFirst,
    y_span: &[(usize, usize, usize)],
) {
    let (sw, sh, dw, dh) = (src.width(), src.height(), dst.width(), dst.height());
    let (m, k) = hf.div16.expect("16-bit sums");
    let blocks = hf.ub_bases.len();
    let four = hf.ub == Ub::Four;
    let vecs = if four { 2 } else { hf.ub_pairs };
    assert!(
        hf.ok
            && !hf.wide
            && dw >= 32
            && sw >= 16
            && blocks == dw.div_ceil(16)
            && (1..=2).contains(&vecs)
            && hf.ub_masks.len() == blocks * vecs * 32
            && hf.ub_weights.len() == hf.ub_masks.len()
            && y_span.len() == dh
            && hf.ub_bases.iter().all(|b| {
                let windows = if four { 4 } else { 2 };
                b[..windows].iter().all(|&a| a as usize + 16 <= sw)
                    && (!hf.ub_direct || (b[1] == b[0] + 16 && !four))
                    && b[4] as usize + 16 <= dw
            }),
        "the tables were made for these sizes"
    );
    type Rows =
        unsafe fn(&[*const u8; FUSED_ROWS], (&[i16], &[i16]), (*mut u8, *mut u8), &HFirst, Div16);
    macro_rules! pairs {
        ($p:literal, $direct:literal, $four:literal, $lo:literal, $hi:literal) => {
            [
                fused_rows::<$lo, $lo, 0, $p, $direct, $four> as Rows,
                fused_rows::<$lo, $lo, 1, $p, $direct, $four>,
                fused_rows::<$lo, $hi, 0, $p, $direct, $four>,
                fused_rows::<$lo, $hi, 1, $p, $direct, $four>,
                fused_rows::<$hi, $lo, 0, $p, $direct, $four>,
                fused_rows::<$hi, $lo, 1, $p, $direct, $four>,
                fused_rows::<$hi, $hi, 0, $p, $direct, $four>,
                fused_rows::<$hi, $hi, 1, $p, $direct, $four>,
            ]
        };
    }
    macro_rules! kernels {
        ($p:literal, $direct:literal, $four:literal) => {
            (
                [
                    fused_rows::<1, 0, 0, $p, $direct, $four> as Rows,
                    fused_rows::<2, 0, 0, $p, $direct, $four>,
                    fused_rows::<3, 0, 0, $p, $direct, $four>,
                    fused_rows::<4, 0, 0, $p, $direct, $four>,
                    fused_rows::<5, 0, 0, $p, $direct, $four>,
                ],
                pairs!($p, $direct, $four, 2, 3),
            )
        };
    }
    // Pairs of output rows of 2 or 3 source rows each (ratios up to about 2) for every kernel,
    // of 4 or 5 (ratios of 3 to 4, where the columns take `Ub::Four`) for `Ub::Four` only; a
    // pair's kernel is at `(NA - lo) * 4 + (NB - lo) * 2 + S`.
    let (singles, pairs, pairs45): ([Rows; 5], [Rows; 8], Option<[Rows; 8]>) =
        match (hf.ub, hf.ub_pairs, hf.ub_direct) {
            (Ub::Four, _, _) => {
                let (s, p) = kernels!(2, false, true);
                (s, p, Some(pairs!(2, false, true, 4, 5)))
            }
            (_, 1, true) => {
                let (s, p) = kernels!(1, true, false);
                (s, p, None)
            }
            (_, 1, false) => {
                let (s, p) = kernels!(1, false, false);
                (s, p, None)
            }
            _ => {
                let (s, p) = kernels!(2, false, false);
                (s, p, None)
            }
        };
    let div = (
        _mm256_set1_epi16((hf.d / 2) as i16),
        _mm256_set1_epi16(m as i16),
        _mm_cvtsi32_si128(k as i32),
    );
    let out = dst.as_raw_mut();
    assert_eq!(out.len(), dw * dh);
    let out = out.as_mut_ptr();
    let mut rows = [std::ptr::null::<u8>(); FUSED_ROWS];
    let (bytes, stride) = (src.as_bytes(), src.stride());
    // Row `y`'s first pixel, for `y < sh` (asserted before each use): inside `bytes`.
    let row = |y: usize| bytes[y * stride..].as_ptr();
    let mut r = 0;
    while r < dh {
        let (ya, wa0, wa1) = y_span[r];
        let wa = &hf.y_weights[wa0..wa1];
        let na = wa.len();
        assert!(
            (1..=5).contains(&na) && ya + na <= sh,
            "the row tables cover rows of the source"
        );
        let pair = y_span.get(r + 1).and_then(|&(yb, wb0, wb1)| {
            let wb = &hf.y_weights[wb0..wb1];
            let (nb, shared) = (wb.len(), (ya + na).checked_sub(yb)?);
            let (lo, table) = match (na, nb) {
                (2..=3, 2..=3) => (2, &pairs),
                (4..=5, 4..=5) => (4, pairs45.as_ref()?),
                _ => return None,
            };
            (shared <= 1 && yb >= ya)
                .then(|| (wb, shared, table[(na - lo) * 4 + (nb - lo) * 2 + shared]))
        });
        // SAFETY (both calls): the rows are rows of the source, the output rows rows of `dst`,
        // the tables checked above, the sums as `prepare` made sure (`div16`).
        if let Some((wb, shared, kernel)) = pair {
            let nb = wb.len();
            assert!(
                ya + na + nb - shared <= sh,
                "the row tables cover rows of the source"
            );
            for (i, p) in rows[..na + nb - shared].iter_mut().enumerate() {
                *p = row(ya + i);
            }
            // SAFETY: rows `r` and `r + 1` of the output (`r + 1 < dh`).
            let outs = unsafe { (out.add(r * dw), out.add((r + 1) * dw)) };
            unsafe { kernel(&rows, (wa, wb), outs, hf, div) };
            r += 2;
        } else {
            for (i, p) in rows[..na].iter_mut().enumerate() {
                *p = row(ya + i);
            }
            // SAFETY: row `r` of the output.
            let outs = unsafe { (out.add(r * dw), std::ptr::null_mut()) };
            unsafe { singles[na - 1](&rows, (wa, &[]), outs, hf, div) };
            r += 1;
        }
    }
}

/// The most row pairs of an output row [`narrow_cols`] takes (more: [`vertical_strip16`]).
const NARROW_PAIRS: usize = 8;

/// The 16-bit column sums of one output row (`NP` pairs of source rows `rows`, the byte weights
/// of each pair in `w` as the two bytes of every word, an odd last row paired with itself at
/// weight 0) into `cols` in column order, `32 V` columns a step (the last step moved back to end
/// at `sw`): per pair and 32 columns two loads, two `punpck` and two `pmaddubsw`, added.
///
/// # Safety
/// Each pointer of `rows` must point at `sw >= 32 V` readable bytes, `cols` at `sw` writable
/// sums; the sums fit 16 bits (the `narrow` plan).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn narrow_cols<const NP: usize, const V: usize>(
    rows: &[(*const u8, *const u8); NARROW_PAIRS],
    w: &[__m256i; NARROW_PAIRS],
    sw: usize,
    cols: *mut u16,
) {
    let mut at = 0;
    while at < sw {
        let x = at.min(sw - 32 * V);
        let mut acc = [[_mm256_setzero_si256(); 2]; V];
        for p in 0..NP {
            for (v, acc) in acc.iter_mut().enumerate() {
                // SAFETY: bytes `x .. x + 32 V <= sw` of the pair's rows (the caller's
                // guarantee).
                let (a, b) = unsafe {
                    (
                        _mm256_loadu_si256(rows[p].0.add(x + 32 * v).cast()),
                        _mm256_loadu_si256(rows[p].1.add(x + 32 * v).cast()),
                    )
                };
                let lo = _mm256_maddubs_epi16(_mm256_unpacklo_epi8(a, b), w[p]);
                let hi = _mm256_maddubs_epi16(_mm256_unpackhi_epi8(a, b), w[p]);
                acc[0] = _mm256_add_epi16(acc[0], lo);
                acc[1] = _mm256_add_epi16(acc[1], hi);
            }
        }
        for (v, [lo, hi]) in acc.into_iter().enumerate() {
            // lo: columns 0-7 | 16-23, hi: 8-15 | 24-31 of the 32 from `x + 32 v`.
            // SAFETY: sums `x .. x + 32 V <= sw` of `cols`.
            unsafe {
                let c = cols.add(x + 32 * v);
                _mm256_storeu_si256(c.cast(), _mm256_permute2x128_si256::<0x20>(lo, hi));
                _mm256_storeu_si256(c.add(16).cast(), _mm256_permute2x128_si256::<0x31>(lo, hi));
            }
        }
        at = x + 32 * V;
    }
}

/// One output row from the 16-bit column sums `cols` by the reduced weights
/// (`plan.x_weights16r`, `T` = `taps16` per output), 16 outputs a step (the last moved back to
/// end at `dw`): per output one `pmaddwd` of its taps (two outputs per vector when `T == 8`),
/// the products added by `vphaddd` (and a lane add when `T == 16`), `half` added, divided, packed.
///
/// # Safety
/// `cols[x_first[o] .. x_first[o] + T]` must be readable and `x_weights16r` hold `T` weights for
/// every output `o < dw` (`dw >= 16`, `out` `dw` writable bytes), the sums as the plan guarantees.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn narrow_row<const T: usize>(
    cols: *const u16,
    plan: &Plan<'_>,
    out: *mut u8,
    dw: usize,
    half: __m256i,
    div: Div32,
) {
    let (xf, w) = (plan.x_first.as_ptr(), plan.x_weights16r.as_ptr());
    // SAFETY (both closures): outputs below `dw`, their taps and weights in bounds (the caller's
    // guarantee).
    let col = |o: usize| unsafe { cols.add(*xf.add(o)) };
    // The sums of outputs `o .. o + 8`: `T == 8` as [0 2 4 6 | 1 3 5 7], else in order.
    let eight = |o: usize| -> __m256i {
        unsafe {
            let wp = w.add(o * T);
            if T == 8 {
                // Vector `j`: outputs `o + 2 j` and `o + 2 j + 1`, their weights contiguous.
                let v: [__m256i; 4] = std::array::from_fn(|j| {
                    let c = _mm256_inserti128_si256::<1>(
                        _mm256_castsi128_si256(_mm_loadu_si128(col(o + 2 * j).cast())),
                        _mm_loadu_si128(col(o + 2 * j + 1).cast()),
                    );
                    _mm256_madd_epi16(c, _mm256_loadu_si256(wp.add(16 * j).cast()))
                });
                hadd_epi32(hadd_epi32(v[0], v[1]), hadd_epi32(v[2], v[3]))
            } else {
                let v: [__m256i; 8] = std::array::from_fn(|j| {
                    _mm256_madd_epi16(
                        _mm256_loadu_si256(col(o + j).cast()),
                        _mm256_loadu_si256(wp.add(16 * j).cast()),
                    )
                });
                let a = hadd_epi32(hadd_epi32(v[0], v[1]), hadd_epi32(v[2], v[3]));
                let b = hadd_epi32(hadd_epi32(v[4], v[5]), hadd_epi32(v[6], v[7]));
                _mm256_add_epi32(
                    _mm256_permute2x128_si256::<0x20>(a, b),
                    _mm256_permute2x128_si256::<0x31>(a, b),
                )
            }
        }
    };
    // `T == 8`: bytes [0 2 .. 14 1 3 .. 15] to order.
    let unzip = _mm_setr_epi8(0, 8, 1, 9, 2, 10, 3, 11, 4, 12, 5, 13, 6, 14, 7, 15);
    let mut o = 0;
    while o < dw {
        let at = o.min(dw - 16);
        let q0 = div.apply(_mm256_add_epi32(eight(at), half));
        let q1 = div.apply(_mm256_add_epi32(eight(at + 8), half));
        let b = if T == 8 {
            // Words [0 2 4 6 8 10 12 14 | 1 3 .. 15].
            let q = _mm256_packus_epi32(q0, q1);
            let b = _mm_packus_epi16(_mm256_castsi256_si128(q), _mm256_extracti128_si256::<1>(q));
            _mm_shuffle_epi8(b, unzip)
        } else {
            // [0-3 8-11 | 4-7 12-15] as words, then in order.
            let q = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packus_epi32(q0, q1));
            _mm_packus_epi16(_mm256_castsi256_si128(q), _mm256_extracti128_si256::<1>(q))
        };
        // SAFETY: outputs `at .. at + 16 <= dw`.
        unsafe { _mm_storeu_si128(out.add(at).cast(), b) };
        o += 16;
    }
}

/// The vertical-first resize with 16-bit column sums (the `narrow` plan with `taps16`) for
/// large ratios: per output row its source rows in pairs by [`narrow_cols`] (or
/// [`vertical_strip16`] beyond [`NARROW_PAIRS`] pairs) into `cols16`, then [`narrow_row`] by the
/// weights reduced by `gcd(src_w, dst_w)` and their divisor `d`.
///
/// # Safety
/// The CPU must support AVX2; `plan` must hold the `narrow` tables of this resize with `taps16`
/// and `x_weights16r` (`dw >= 16`, `sw >= 32`) and every output's taps inside `cols16` (as
/// `resize_rows` checks: `in_bounds16`).
#[target_feature(enable = "avx2")]
unsafe fn resize_narrow16(
    src: GrayView<'_>,
    dst: &mut GrayImage,
    plan: &Plan<'_>,
    narrow: &[u8],
    cols16: &mut [u16],
    (d, div): (u64, Div32),
) {
    let (sw, sh, dw) = (src.width(), src.height(), dst.width());
    assert!(
        dw >= 16
            && sw >= 32
            && cols16.len() >= sw
            && plan.x_weights16r.len() == dw * plan.taps16
            && matches!(plan.taps16, 8 | 16),
        "the tables were made for these sizes"
    );
    type Cols = unsafe fn(
        &[(*const u8, *const u8); NARROW_PAIRS],
        &[__m256i; NARROW_PAIRS],
        usize,
        *mut u16,
    );
    macro_rules! kernels {
        ($v:literal) => {
            [
                narrow_cols::<1, $v> as Cols,
                narrow_cols::<2, $v>,
                narrow_cols::<3, $v>,
                narrow_cols::<4, $v>,
                narrow_cols::<5, $v>,
                narrow_cols::<6, $v>,
                narrow_cols::<7, $v>,
                narrow_cols::<8, $v>,
            ]
        };
    }
    // 64 columns a step from 64 columns on.
    let kernels: [Cols; NARROW_PAIRS] = if sw >= 64 { kernels!(2) } else { kernels!(1) };
    let half = _mm256_set1_epi32((d / 2) as i32);
    let (bytes, stride) = (src.as_bytes(), src.stride());
    let mut pairs = [(std::ptr::null::<u8>(), std::ptr::null::<u8>()); NARROW_PAIRS];
    let mut w = [_mm256_setzero_si256(); NARROW_PAIRS];
    for (out, &(y0, wa, wb)) in dst.rows_mut().zip(plan.y_span) {
        let wts = &narrow[wa..wb];
        let n = wts.len();
        assert!(
            n >= 1 && y0 + n <= sh,
            "the row tables cover rows of the source"
        );
        let np = n.div_ceil(2);
        if np <= NARROW_PAIRS {
            for (i, (pair, ww)) in pairs.iter_mut().zip(w.iter_mut()).take(np).enumerate() {
                let (ya, yb) = (y0 + 2 * i, (y0 + 2 * i + 1).min(y0 + n - 1));
                *pair = (bytes[ya * stride..].as_ptr(), bytes[yb * stride..].as_ptr());
                let wb = if 2 * i + 1 < n { wts[2 * i + 1] } else { 0 };
                *ww = _mm256_set1_epi16(i16::from_le_bytes([wts[2 * i], wb]));
            }
            // SAFETY: every pointer is a row of the source (`sw` bytes readable, rows end at
            // `y0 + n <= sh`), `cols16` holds `sw` sums.
            unsafe { kernels[np - 1](&pairs, &w, sw, cols16.as_mut_ptr()) };
        } else {
            let mut at = 0;
            while at < sw {
                let x = at.min(sw - 32);
                // SAFETY: rows `y0 .. y0 + n` exist, columns `x .. x + 32` too.
                unsafe { vertical_strip16::<1>(src, y0, wts, x, &mut cols16[x..x + 32]) };
                at = x + 32;
            }
        }
        // SAFETY: `in_bounds16` (the caller's guarantee), `out` is `dw` bytes.
        unsafe {
            if plan.taps16 == 8 {
                narrow_row::<8>(cols16.as_ptr(), plan, out.as_mut_ptr(), dw, half, div)
            } else {
                narrow_row::<16>(cols16.as_ptr(), plan, out.as_mut_ptr(), dw, half, div)
            }
        };
    }
}
