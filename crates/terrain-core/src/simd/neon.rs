//! NEON (Advanced SIMD) row kernels for aarch64. NEON is part of the aarch64 base instruction
//! set, so no run-time check is needed: the entry points are safe functions, each calling its
//! kernel compiled with `#[target_feature(enable = "neon")]`. Loads read whole 16- or 64-byte
//! arrays (the rest of a row is copied into a zero-padded block, or summed in scalar code).
//! Each kernel gives the same integers as its counterpart in `scalar`.
//!
//! The interval test `p - lo <= span` (wrapping) is one `vsub` and one `vcle` per 16 pixels;
//! a 64-pixel bitmask word is four such masks folded by `vpadd` over bit weights (the NEON
//! form of a byte movemask), bit `i` for pixel `i`. The label painter ([`paint_band`]) goes the
//! other way: a bitmask word broadcast and `vtst`ed against the lane bits gives the lanes of a
//! label row, eight pixels per pair of stores.

use super::{scalar, tail_mask, words_for};
use crate::frame::GrayView;
use crate::ground::IntensitySet;
use std::arch::aarch64::*;
use std::mem::MaybeUninit;
use std::ops::Range;

/// Rows are summed in blocks short enough for 32-bit lanes of squares not to overflow: a lane
/// gains at most 4 * 255^2 per 16 pixels, under 2^30 over a block.
const SQ_BLOCK: usize = 1 << 16;

/// 16-pixel blocks between flushes of 16-bit lanes that gain at most 2 * 255 per block.
const SUM_GROUP: usize = 128;

/// 64-pixel blocks between flushes of byte counters that gain at most 4 per block.
const COUNT_GROUP: usize = 63;

// The kernels' entry points. Each `*_neon` function is compiled for NEON (`#[target_feature]`),
// which its callers must vouch for; every aarch64 CPU has NEON (it is in the base target), so
// these safe wrappers can.

/// Sum and sum of squares of `row`.
#[inline]
pub(super) fn sums(row: &[u8]) -> (u64, u64) {
    // SAFETY: every aarch64 CPU has NEON.
    unsafe { sums_neon(row) }
}

/// The sum of the bytes of `pixels`.
#[inline]
pub(super) fn sum(pixels: &[u8]) -> u64 {
    // SAFETY: every aarch64 CPU has NEON.
    unsafe { sum_neon(pixels) }
}

/// The sum of the bytes of `pixels` selected by `bits` (see [`masked_sum_neon`]).
#[inline]
pub(super) fn masked_sum(pixels: &[u8], bits: u64) -> u64 {
    // SAFETY: every aarch64 CPU has NEON.
    unsafe { masked_sum_neon(pixels, bits) }
}

/// Pixels of `row` with `p - lo <= span` (wrapping).
#[inline]
pub(super) fn count(row: &[u8], lo: u8, span: u8) -> usize {
    // SAFETY: every aarch64 CPU has NEON.
    unsafe { count_neon(row, lo, span) }
}

/// The bitmask of the pixels of `row` with `p - lo <= span` (see [`bits_neon`]).
#[inline]
pub(super) fn bits(row: &[u8], lo: u8, span: u8, words: &mut [u64]) -> usize {
    // SAFETY: every aarch64 CPU has NEON.
    unsafe { bits_neon(row, lo, span, words) }
}

/// [`count`] and [`bits`] in one read of `row` (see [`count_and_bits_neon`]).
#[inline]
pub(super) fn count_and_bits(
    row: &[u8],
    clo: u8,
    cspan: u8,
    blo: u8,
    bspan: u8,
    words: &mut [u64],
) -> (usize, usize) {
    // SAFETY: every aarch64 CPU has NEON.
    unsafe { count_and_bits_neon(row, clo, cspan, blo, bspan, words) }
}

/// `super::Kernels::count_and_bits_rows` at the NEON level (see [`count_and_bits_rows_neon`]).
#[inline]
pub(super) fn count_and_bits_rows(
    view: GrayView<'_>,
    rows: Range<usize>,
    count_set: &IntensitySet,
    bits_set: &IntensitySet,
    words: &mut [u64],
    out: &mut [(usize, usize)],
) {
    // SAFETY: every aarch64 CPU has NEON.
    unsafe { count_and_bits_rows_neon(view, rows, count_set, bits_set, words, out) }
}

/// `super::Kernels::paint_band` at the NEON level (see [`paint_band_neon`]).
#[inline]
pub(super) fn paint_band(
    dst: &mut Vec<u32>,
    width: usize,
    top: &[u64],
    bottom: Option<&[u64]>,
    segs: &[(u32, u32, u32)],
) {
    // SAFETY: every aarch64 CPU has NEON.
    unsafe { paint_band_neon(dst, width, top, bottom, segs) }
}

/// The 16 bytes of `c`.
#[inline]
#[target_feature(enable = "neon")]
fn load16(c: &[u8; 16]) -> uint8x16_t {
    // SAFETY: `c` is 16 readable bytes.
    unsafe { vld1q_u8(c.as_ptr()) }
}

/// The 64 bytes of `c` as four vectors, lowest addresses first.
#[inline]
#[target_feature(enable = "neon")]
fn load64(c: &[u8; 64]) -> [uint8x16_t; 4] {
    let p = c.as_ptr();
    // SAFETY: `c` is 64 readable bytes, so each 16-byte load at offsets 0, 16, 32 and 48 is
    // inside it.
    unsafe {
        [
            vld1q_u8(p),
            vld1q_u8(p.add(16)),
            vld1q_u8(p.add(32)),
            vld1q_u8(p.add(48)),
        ]
    }
}

/// `tail` (at most 64 bytes; any more are ignored) followed by zeros, as one 64-byte block.
#[inline(always)]
fn padded(tail: &[u8]) -> [u8; 64] {
    let mut block = [0u8; 64];
    for (b, &p) in block.iter_mut().zip(tail) {
        *b = p;
    }
    block
}

/// Bit `i % 8` in byte `i` of each half of a vector: the weights of a byte movemask.
#[inline]
#[target_feature(enable = "neon")]
fn bit_weights() -> uint8x16_t {
    vreinterpretq_u8_u64(vdupq_n_u64(0x8040_2010_0804_0201))
}

/// The 64 lane masks (each byte 0 or 0xFF) of `m` as a word: bit `16 k + i` set where byte `i`
/// of `m[k]` is 0xFF. The weighted bytes of 8 lanes add up to one byte without carries.
#[inline]
#[target_feature(enable = "neon")]
fn bitmask64(m: &[uint8x16_t; 4]) -> u64 {
    let w = bit_weights();
    let a = vpaddq_u8(vandq_u8(m[0], w), vandq_u8(m[1], w));
    let b = vpaddq_u8(vandq_u8(m[2], w), vandq_u8(m[3], w));
    let c = vpaddq_u8(a, b);
    let d = vpaddq_u8(c, c);
    vgetq_lane_u64::<0>(vreinterpretq_u64_u8(d))
}

/// The interval `p - lo <= span` (wrapping) of an [`IntensitySet`], broadcast.
#[derive(Clone, Copy)]
struct Interval {
    lo: uint8x16_t,
    span: uint8x16_t,
}

impl Interval {
    #[inline]
    #[target_feature(enable = "neon")]
    fn new(lo: u8, span: u8) -> Interval {
        Interval {
            lo: vdupq_n_u8(lo),
            span: vdupq_n_u8(span),
        }
    }

    /// 0xFF in the lanes of `v` inside the interval, 0 elsewhere.
    #[inline]
    #[target_feature(enable = "neon")]
    fn inside(self, v: uint8x16_t) -> uint8x16_t {
        vcleq_u8(vsubq_u8(v, self.lo), self.span)
    }

    /// The lane masks of a 64-pixel block.
    #[inline]
    #[target_feature(enable = "neon")]
    fn inside64(self, v: &[uint8x16_t; 4]) -> [uint8x16_t; 4] {
        [
            self.inside(v[0]),
            self.inside(v[1]),
            self.inside(v[2]),
            self.inside(v[3]),
        ]
    }
}

/// Minus the number of set lanes of four lane masks, per byte (each byte 0 down to -4).
#[inline]
#[target_feature(enable = "neon")]
fn neg_count4(m: &[uint8x16_t; 4]) -> uint8x16_t {
    vaddq_u8(vaddq_u8(m[0], m[1]), vaddq_u8(m[2], m[3]))
}

/// Sum and sum of squares of `row`.
#[target_feature(enable = "neon")]
fn sums_neon(row: &[u8]) -> (u64, u64) {
    let mut sum = 0u64;
    let mut sum_sq = 0u64;
    for block in row.chunks(SQ_BLOCK) {
        let (chunks, tail) = block.as_chunks::<16>();
        let mut s = vdupq_n_u32(0);
        // Two accumulators of squares, for the low and high 8 pixels.
        let mut q0 = vdupq_n_u32(0);
        let mut q1 = vdupq_n_u32(0);
        for c in chunks {
            let v = load16(c);
            s = vpadalq_u16(s, vpaddlq_u8(v));
            let lo = vget_low_u8(v);
            q0 = vpadalq_u16(q0, vmull_u8(lo, lo));
            q1 = vpadalq_u16(q1, vmull_high_u8(v, v));
        }
        sum += vaddlvq_u32(s);
        sum_sq += vaddlvq_u32(q0) + vaddlvq_u32(q1);
        let (ts, tq) = scalar::sums(tail);
        sum += ts;
        sum_sq += tq;
    }
    (sum, sum_sq)
}

/// The sum of the bytes of `pixels`.
#[target_feature(enable = "neon")]
fn sum_neon(pixels: &[u8]) -> u64 {
    let (chunks, tail) = pixels.as_chunks::<16>();
    let mut total = 0u64;
    for group in chunks.chunks(SUM_GROUP) {
        let mut s = vdupq_n_u16(0);
        for c in group {
            s = vpadalq_u8(s, load16(c));
        }
        total += vaddlvq_u16(s) as u64;
    }
    total + tail.iter().map(|&p| p as u64).sum::<u64>()
}

/// The sum of the bytes of `pixels` selected by `bits` (bit `i` for byte `i`; the caller
/// clears the bits at and past `pixels.len()`, and only the first 64 bytes count).
#[target_feature(enable = "neon")]
fn masked_sum_neon(pixels: &[u8], bits: u64) -> u64 {
    if bits.count_ones() <= 8 {
        // A few pixels: picking them one by one is shorter than a block.
        return scalar::masked_sum(pixels, bits);
    }
    let copy;
    let block = match pixels.first_chunk::<64>() {
        Some(b) => b,
        None => {
            copy = padded(pixels);
            &copy
        }
    };
    let w = bit_weights();
    let mut s = vdupq_n_u16(0);
    for (k, v) in load64(block).into_iter().enumerate() {
        // Byte `i` of the 16 bits of this block, spread over lanes `8 i .. 8 i + 8`, tested
        // against the lane's weight.
        let b = (bits >> (16 * k)) as u16;
        let spread = vcombine_u8(vdup_n_u8(b as u8), vdup_n_u8((b >> 8) as u8));
        s = vpadalq_u8(s, vandq_u8(v, vtstq_u8(spread, w)));
    }
    vaddlvq_u16(s) as u64
}

/// Pixels of `row` with `p - lo <= span` (wrapping).
#[target_feature(enable = "neon")]
fn count_neon(row: &[u8], lo: u8, span: u8) -> usize {
    let t = Interval::new(lo, span);
    let (chunks, tail) = row.as_chunks::<64>();
    let mut n = 0usize;
    for group in chunks.chunks(COUNT_GROUP) {
        let mut acc = vdupq_n_u8(0);
        for c in group {
            acc = vsubq_u8(acc, neg_count4(&t.inside64(&load64(c))));
        }
        n += vaddlvq_u8(acc) as usize;
    }
    if !tail.is_empty() {
        let m = bitmask64(&t.inside64(&load64(&padded(tail)))) & tail_mask(tail.len());
        n += m.count_ones() as usize;
    }
    n
}

/// Writes the bitmask of the pixels of `row` with `p - lo <= span` into `words`
/// ([`words_for`] of the row's length) and returns how many there are.
#[target_feature(enable = "neon")]
fn bits_neon(row: &[u8], lo: u8, span: u8, words: &mut [u64]) -> usize {
    let t = Interval::new(lo, span);
    let (chunks, tail) = row.as_chunks::<64>();
    let mut n = 0usize;
    for (word, c) in words.iter_mut().zip(chunks) {
        let m = bitmask64(&t.inside64(&load64(c)));
        *word = m;
        n += m.count_ones() as usize;
    }
    if let Some(word) = words.get_mut(chunks.len()).filter(|_| !tail.is_empty()) {
        let m = bitmask64(&t.inside64(&load64(&padded(tail)))) & tail_mask(tail.len());
        *word = m;
        n += m.count_ones() as usize;
    }
    n
}

/// [`count`] for `(clo, cspan)` and [`bits`] for `(blo, bspan)` in one read of `row`.
#[target_feature(enable = "neon")]
fn count_and_bits_neon(
    row: &[u8],
    clo: u8,
    cspan: u8,
    blo: u8,
    bspan: u8,
    words: &mut [u64],
) -> (usize, usize) {
    count_and_bits_row(
        row,
        Interval::new(clo, cspan),
        Interval::new(blo, bspan),
        0,
        words,
    )
}

/// The fused row kernel: the number of pixels inside `c`, and the bitmask of the pixels inside
/// `b` XOR `flip` (0, or all ones for the complement; bits past the row stay 0) written into
/// `words` ([`words_for`] of the row's length), with its count.
#[inline]
#[target_feature(enable = "neon")]
fn count_and_bits_row(
    row: &[u8],
    c: Interval,
    b: Interval,
    flip: u64,
    words: &mut [u64],
) -> (usize, usize) {
    let (chunks, tail) = row.as_chunks::<64>();
    let mut inside = 0usize;
    let mut n = 0usize;
    for (group, group_words) in chunks
        .chunks(COUNT_GROUP)
        .zip(words.chunks_mut(COUNT_GROUP))
    {
        let mut acc = vdupq_n_u8(0);
        for (chunk, word) in group.iter().zip(group_words) {
            let v = load64(chunk);
            acc = vsubq_u8(acc, neg_count4(&c.inside64(&v)));
            let m = bitmask64(&b.inside64(&v)) ^ flip;
            *word = m;
            n += m.count_ones() as usize;
        }
        inside += vaddlvq_u8(acc) as usize;
    }
    if let Some(word) = words.get_mut(chunks.len()).filter(|_| !tail.is_empty()) {
        let v = load64(&padded(tail));
        let keep = tail_mask(tail.len());
        inside += (bitmask64(&c.inside64(&v)) & keep).count_ones() as usize;
        let m = (bitmask64(&b.inside64(&v)) ^ flip) & keep;
        *word = m;
        n += m.count_ones() as usize;
    }
    (inside, n)
}

/// `super::Kernels::count_and_bits_rows` at the NEON level: each row of `rows` in one pass,
/// the complements of the sets applied in the pass (no second pass over the words).
#[target_feature(enable = "neon")]
fn count_and_bits_rows_neon(
    view: GrayView<'_>,
    rows: Range<usize>,
    count_set: &IntensitySet,
    bits_set: &IntensitySet,
    words: &mut [u64],
    out: &mut [(usize, usize)],
) {
    let (clo, cspan, cinside) = count_set.parts();
    let (blo, bspan, binside) = bits_set.parts();
    let (c, b) = (Interval::new(clo, cspan), Interval::new(blo, bspan));
    let flip = if binside { 0 } else { u64::MAX };
    let len = view.width();
    let nw = words_for(len).max(1);
    for ((y, w), o) in rows.zip(words.chunks_exact_mut(nw)).zip(out.iter_mut()) {
        let (inside, n) = count_and_bits_row(view.row(y), c, b, flip, w);
        *o = (if cinside { inside } else { len - inside }, n);
    }
}

/// The 32 bits of the row bitmask `bits` from column `x` on (0 past its end).
#[inline(always)]
fn bits32(bits: &[u64], x: usize) -> u32 {
    let (k, s) = (x / 64, x % 64);
    let lo = bits.get(k).copied().unwrap_or(0) >> s;
    let hi = match s {
        0..=32 => 0,
        _ => bits.get(k + 1).copied().unwrap_or(0) << (64 - s),
    };
    (lo | hi) as u32
}

/// Eight lanes of `label` (broadcast) or 0, as two vectors: lane `i` is `label` where bit `i`
/// of `b` is set (`sel` holds the lane bits 1, 2, 4, 8).
#[inline]
#[target_feature(enable = "neon")]
fn lanes8(b: u32, sel: uint32x4_t, label: uint32x4_t) -> [uint32x4_t; 2] {
    [
        vandq_u32(vtstq_u32(vdupq_n_u32(b), sel), label),
        vandq_u32(vtstq_u32(vdupq_n_u32(b >> 4), sel), label),
    ]
}

/// Writes the eight lanes `v` at columns `c..c + 8` of `row` when they are all inside it
/// (else nothing).
#[inline]
#[target_feature(enable = "neon")]
fn put8(row: &mut [MaybeUninit<u32>], c: usize, v: [uint32x4_t; 2]) {
    if let Some(d) = row.get_mut(c..c + 8) {
        let p = d.as_mut_ptr().cast::<u32>();
        // SAFETY: `d` is 8 writable `u32` slots (`MaybeUninit<u32>` has `u32`'s layout), so
        // the stores at `p` and `p + 4` write 4 each inside it.
        unsafe {
            vst1q_u32(p, v[0]);
            vst1q_u32(p.add(4), v[1]);
        }
    }
}

/// Fills columns `from..to` of `row` with zeros (nothing when the range is not inside it).
#[inline]
fn zeros(row: &mut [MaybeUninit<u32>], from: usize, to: usize) {
    if let Some(d) = row.get_mut(from..to) {
        d.fill(MaybeUninit::new(0));
    }
}

/// `super::Kernels::paint_band` eight pixels per pair of stores, both rows of a segment in
/// one pass, into the spare capacity of `dst` (no zeroing pass first), in the AVX2 kernel's
/// order: each segment is painted from its first column in blocks of eight of both rows, the
/// lanes from the segment's end on masked to 0 (a later segment paints over them: the
/// segments come left to right), whole blocks of 32 inside a long segment, under eight
/// columns from the row's end pixel by pixel; the columns no block reached are filled with
/// zeros. A lane is the label where `vtst` finds its bit of the broadcast bitmask word.
#[target_feature(enable = "neon")]
fn paint_band_neon(
    dst: &mut Vec<u32>,
    width: usize,
    top: &[u64],
    bottom: Option<&[u64]>,
    segs: &[(u32, u32, u32)],
) {
    let start = dst.len();
    let n = if bottom.is_some() { 2 * width } else { width };
    dst.reserve(n);
    let Some(band) = dst.spare_capacity_mut().get_mut(..n) else {
        return;
    };
    let (top_row, bottom_row) = band.split_at_mut(width);
    // A missing bottom row has no bits and no pixels: nothing is written to it.
    let bottom = bottom.unwrap_or(&[]);
    let sel = vcombine_u32(vcreate_u32(0x2_0000_0001), vcreate_u32(0x8_0000_0004));
    // Columns `..done` of both rows are written; every write below starts at or before
    // `done`, so the written columns stay one prefix of the row.
    let mut done = 0;
    let mut x = 0;
    for &(x0, x1, label) in segs {
        let (x0, x1) = ((x0 as usize).max(x), (x1 as usize).min(width));
        if x0 >= x1 {
            continue;
        }
        // A short gap before the segment is painted with it, its bits masked off; a long one
        // is zeros. (`x0 - c < 32` from here on.)
        let mut c = x0.min(done);
        if x0 >= done + 32 {
            zeros(top_row, done, x0);
            zeros(bottom_row, done, x0);
            c = x0;
        }
        let from = |bits: &[u64], c: usize| bits32(bits, c) & (u32::MAX << x0.saturating_sub(c));
        let v = vdupq_n_u32(label);
        // Whole blocks of 32 columns inside the segment.
        while c + 32 <= x1 {
            let (bt, bb) = (from(top, c), from(bottom, c));
            for i in 0..4 {
                put8(top_row, c + 8 * i, lanes8(bt >> (8 * i), sel, v));
                put8(bottom_row, c + 8 * i, lanes8(bb >> (8 * i), sel, v));
            }
            c += 32;
        }
        // Blocks of eight up to the segment's end, the lanes past it 0.
        while c < x1 && c + 8 <= width {
            let keep = if x1 - c >= 32 {
                u32::MAX
            } else {
                (1u32 << (x1 - c)) - 1
            };
            put8(top_row, c, lanes8(from(top, c) & keep, sel, v));
            put8(bottom_row, c, lanes8(from(bottom, c) & keep, sel, v));
            c += 8;
        }
        if c < x1 {
            let (tt, tb) = (from(top, c), from(bottom, c));
            for i in 0..x1 - c {
                if let Some(p) = top_row.get_mut(c + i) {
                    p.write(label & 0u32.wrapping_sub((tt >> i) & 1));
                }
                if let Some(p) = bottom_row.get_mut(c + i) {
                    p.write(label & 0u32.wrapping_sub((tb >> i) & 1));
                }
            }
        }
        done = done.max(c.max(x1));
        x = x1;
    }
    zeros(top_row, done, width);
    zeros(bottom_row, done, width);
    // SAFETY: `n <= dst.capacity() - start` (reserved above), and every column `..width` of
    // each of the band's rows (`..n` of the spare capacity) was written: the writes cover
    // `..done` with no hole (each segment's start the gap was zeroed or `done`), every block
    // and the tail end at most at `width` (so no write was dropped), and the zeros cover
    // `done..width`.
    unsafe { dst.set_len(start + n) };
}

#[cfg(test)]
mod tests {
    //! The NEON kernels against the scalar ones, called directly (the level's tests in
    //! `simd::tests` and `tests/` go through `Kernels` and the pipeline), on lengths around
    //! the 16- and 64-pixel blocks, the byte-counter flushes and the blocks of squares.
    use super::super::tests::bytes;
    use super::super::{Dispatch, scalar, words_for};
    use crate::frame::GrayView;
    use crate::ground::IntensitySet;

    fn lengths() -> Vec<usize> {
        let mut v: Vec<usize> = (0..=200).collect();
        // 63 blocks of 64 between byte-counter flushes; 128 blocks of 16 between sum flushes.
        for edge in [63 * 64, 2 * 63 * 64, 128 * 16, 255 * 16, 8192] {
            v.extend([edge - 1, edge, edge + 1, edge + 63]);
        }
        v
    }

    const INTERVALS: [(u8, u8); 10] = [
        (0, 0),
        (0, 127),
        (0, 128),
        (0, 255),
        (1, 254),
        (37, 1),
        (100, 100),
        (128, 127),
        (255, 0),
        (200, 140),
    ];

    #[test]
    fn the_level_is_listed_and_chosen_on_aarch64() {
        assert!(Dispatch::Neon.is_supported());
        assert_eq!(
            Dispatch::available().collect::<Vec<_>>(),
            [Dispatch::Scalar, Dispatch::Neon]
        );
        assert_eq!(Dispatch::detect(), Dispatch::Neon);
        assert!(Dispatch::Avx2.resolve().is_err());
    }

    #[test]
    fn interval_kernels_match_scalar() {
        for (i, n) in lengths().into_iter().enumerate() {
            let row = bytes(n, i as u64, &[0, 1, 127, 128, 254, 255, 37, 38]);
            let nw = words_for(n);
            for &(lo, span) in &INTERVALS {
                let at = format!("len {n} lo {lo} span {span}");
                assert_eq!(
                    super::count(&row, lo, span),
                    scalar::count(&row, lo, span),
                    "{at}"
                );
                let mut want = vec![0u64; nw];
                let wn = scalar::bits(&row, lo, span, &mut want);
                let mut got = vec![!0u64; nw];
                assert_eq!(super::bits(&row, lo, span, &mut got), wn, "{at}");
                assert_eq!(got, want, "{at}");
                let (blo, bspan) = (lo.wrapping_add(91), span ^ 0x55);
                let mut want_b = vec![0u64; nw];
                let want_n = scalar::bits(&row, blo, bspan, &mut want_b);
                let mut got_b = vec![!0u64; nw];
                let got = super::count_and_bits(&row, lo, span, blo, bspan, &mut got_b);
                assert_eq!(got, (scalar::count(&row, lo, span), want_n), "{at}");
                assert_eq!(got_b, want_b, "{at}");
            }
        }
    }

    #[test]
    fn rows_kernel_applies_both_complements() {
        for &w in &[1usize, 15, 64, 65, 200, 4033] {
            let rows = 4;
            let stride = w + 3;
            let data = bytes(stride * rows, w as u64, &[0, 9, 10, 200, 255]);
            let view = GrayView::new(&data, w, rows, stride).unwrap();
            let nw = words_for(w);
            let a = IntensitySet::between(|p| p >= 10.0, |p| p <= 200.0);
            for cset in [a, a.complement()] {
                for bset in [a, a.complement(), IntensitySet::EMPTY.complement()] {
                    let mut words = vec![!0u64; nw * (rows - 1)];
                    let mut out = vec![(7, 7); rows - 1];
                    super::count_and_bits_rows(view, 1..rows, &cset, &bset, &mut words, &mut out);
                    for (i, y) in (1..rows).enumerate() {
                        let row = view.row(y);
                        let c = row.iter().filter(|&&p| cset.contains(p)).count();
                        let mut want = vec![0u64; nw];
                        for (x, &p) in row.iter().enumerate() {
                            want[x / 64] |= (bset.contains(p) as u64) << (x % 64);
                        }
                        let n = want.iter().map(|m| m.count_ones() as usize).sum();
                        assert_eq!(out[i], (c, n), "w {w} y {y} {cset:?} {bset:?}");
                        assert_eq!(words[i * nw..(i + 1) * nw], want[..], "w {w} y {y}");
                    }
                }
            }
        }
    }

    #[test]
    fn sums_match_scalar_up_to_the_overflow_bounds() {
        for (i, n) in lengths().into_iter().enumerate() {
            let row = bytes(n, 77 + i as u64, &[0, 255]);
            assert_eq!(super::sums(&row), scalar::sums(&row), "len {n}");
            assert_eq!(super::sum(&row), scalar::sum(&row), "len {n}");
        }
        // All 255: the largest lanes, over several blocks of squares and sum flushes.
        for n in [(1 << 16) - 1, 1 << 16, (1 << 16) + 17, 3 << 16] {
            let row = vec![255u8; n];
            let want = (255 * n as u64, 255 * 255 * n as u64);
            assert_eq!(super::sums(&row), want, "len {n}");
            assert_eq!(super::sum(&row), want.0, "len {n}");
            assert_eq!(super::count(&row, 255, 0), n, "len {n}");
        }
    }

    #[test]
    fn masked_sums_match_scalar() {
        let px = bytes(80, 5, &[0, 255]);
        let masks = bytes(8 * 40, 9, &[0, 255, 0x55]);
        for len in 0..=80 {
            let pixels = &px[..len];
            let keep = if len >= 64 {
                u64::MAX
            } else {
                (1u64 << len) - 1
            };
            for m in masks.chunks_exact(8) {
                let m = u64::from_le_bytes(m.try_into().unwrap());
                for bits in [m, m & (m >> 3), m & (m >> 1) & (m >> 2), u64::MAX, 1 << 63] {
                    let bits = bits & keep;
                    assert_eq!(
                        super::masked_sum(pixels, bits),
                        scalar::masked_sum(pixels, bits),
                        "len {len} bits {bits:#x}"
                    );
                }
            }
        }
    }

    /// The painter against the scalar one on widths 0 to 70 and around the blocks of 8 and 32
    /// and the words: all-ones, empty and random bitmasks (also cut short), one segment over
    /// the whole row, touching segments, gaps of every length up to past 32, segments past the
    /// row, labels 1 and `u32::MAX`; appended after a row that stays, over stale capacity.
    #[test]
    fn paint_band_matches_scalar() {
        let mut widths: Vec<usize> = (0..=70).collect();
        widths.extend([95, 96, 97, 127, 128, 129, 257, 1000]);
        for &w in &widths {
            let nw = words_for(w);
            let random: Vec<u64> = bytes(8 * nw, w as u64, &[0, 255])
                .chunks_exact(8)
                .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
                .collect();
            let masks = [
                vec![u64::MAX; nw],
                vec![0; nw],
                random.clone(),
                random[..nw / 2].to_vec(),
            ];
            let w32 = w as u32;
            let mut seg_sets: Vec<Vec<(u32, u32, u32)>> = vec![
                vec![],
                vec![(0, w32, u32::MAX)],
                vec![(0, w32 + 100, 1)],
                (0..w32).map(|x| (x, x + 1, x + 1)).collect(),
            ];
            for gap in [1u32, 7, 8, 9, 31, 32, 33, 40] {
                for len in [1u32, 5, 8, 13, 32, 33, 70] {
                    let mut segs = Vec::new();
                    let mut x = gap / 2;
                    while x < w32 + 10 {
                        segs.push((x, x + len, x.wrapping_mul(2_654_435_761) | 1));
                        x += len + gap;
                    }
                    seg_sets.push(segs);
                }
            }
            for (mi, top) in masks.iter().enumerate() {
                let bottom = &masks[(mi + 2) % masks.len()];
                for (si, segs) in seg_sets.iter().enumerate() {
                    let at = format!("w {w} mask {mi} segs {si}");
                    let mut want = vec![3u32; 2];
                    scalar::paint_band(&mut want, w, top, Some(bottom), segs);
                    let mut got = vec![5u32; 2 + 2 * w + 9];
                    got.truncate(2);
                    got.iter_mut().for_each(|p| *p = 3);
                    super::paint_band(&mut got, w, top, Some(bottom), segs);
                    assert_eq!(got, want, "{at}");
                    let mut want = Vec::new();
                    scalar::paint_band(&mut want, w, top, None, segs);
                    let mut got = vec![5u32; w + 1];
                    got.clear();
                    super::paint_band(&mut got, w, top, None, segs);
                    assert_eq!(got, want, "{at} one row");
                }
            }
        }
    }
}
