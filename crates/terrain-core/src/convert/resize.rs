//! The area-averaging resize: each output pixel is the mean of the source area it covers,
//! weighted by overlap, rounded half up (exact integer arithmetic). The public items are
//! re-exported by [`crate::convert`]. AVX2 kernels are in `resize/x86.rs`, NEON ones (exact
//! halving, horizontal-first on the mild ratios, vertical-first with 16- and 32-bit sums) in
//! `resize/neon.rs`.

#[cfg(target_arch = "x86_64")]
use super::use_avx2;
use crate::error::{Error, Result};
use crate::frame::{GrayImage, GrayView};
use crate::simd::Dispatch;

#[cfg(target_arch = "aarch64")]
mod neon;
#[cfg(target_arch = "x86_64")]
mod x86;

/// Overlap, in units of `1 / (src_n * dst_n)` of the axis, between output cell `o` and source
/// cell `i`. Source cell `i` spans `[i * dst_n, (i + 1) * dst_n)`, output cell `o` spans
/// `[o * src_n, (o + 1) * src_n)`.
#[inline]
fn overlap(o: u64, i: u64, src_n: u64, dst_n: u64) -> u64 {
    let lo = (o * src_n).max(i * dst_n);
    let hi = ((o + 1) * src_n).min((i + 1) * dst_n);
    hi.saturating_sub(lo)
}

/// The source cells overlapping output cell `o`: `first..end`.
#[inline]
fn source_span(o: u64, src_n: u64, dst_n: u64) -> (u64, u64) {
    let first = o * src_n / dst_n;
    let end = ((o + 1) * src_n).div_ceil(dst_n);
    (first, end)
}

/// Resizes `src` into `dst` (whose size is the target size) by true area averaging.
///
/// Each output pixel is the mean of the source pixels under it, each weighted by the exact
/// fraction of its area that the output pixel covers (any ratio, e.g. 640x480 to 200x150 where
/// an output pixel covers 3.2 x 3.2 source pixels; enlarging works too). The arithmetic is exact
/// in integers: with source cells `dst_w` units wide and output cells `src_w` units wide, the
/// weighted sum `S` of an output pixel has the denominator `D = src_w * src_h`, and the result
/// is `(S + D / 2) / D` (integer division): the exact average rounded half up. For integer
/// ratios this is the plain box average, rounded half up.
pub fn resize_area(src: GrayView<'_>, dst: &mut GrayImage) -> Result<()> {
    resize_area_with(src, dst, &mut ResizeScratch::default())
}

/// Buffers and weight tables of [`resize_area_with`], kept from call to call: the tables are
/// computed once per pair of sizes, and nothing is allocated once the buffers have grown. The
/// scratch also holds the dispatch level the resize runs at ([`ResizeScratch::with_dispatch`];
/// [`Dispatch::Auto`] by default).
#[derive(Debug, Clone, Default)]
pub struct ResizeScratch {
    dispatch: Dispatch,
    /// `(src_w, src_h, dst_w, dst_h)` the tables were made for.
    sizes: (usize, usize, usize, usize),
    /// Output column `ox` reads source columns `x_first[ox] .. x_first[ox] + taps`.
    x_first: Vec<usize>,
    /// Their weights, `taps` per output column (0 pads columns that overlap fewer cells).
    x_weights: Vec<u32>,
    taps: usize,
    /// The same weights, `taps_pad` (`taps` rounded up to 4 or to a multiple of 8) per output
    /// column.
    x_weights_pad: Vec<u32>,
    taps_pad: usize,
    /// Per output row: the first source row and the weights of the rows it reads.
    y_span: Vec<(usize, usize, usize)>,
    y_weights: Vec<u32>,
    /// The multiply-shift that divides every numerator of these sizes by `src_w * src_h`,
    /// when one fits in 32 bits and every row weight fits `i16` (the AVX2 path with 32-bit
    /// row sums needs both).
    simd_plan: Option<(u64, u32)>,
    /// The row weights divided by `gcd(src_h, dst_h)`, when each is at most 64 and an output
    /// row's reduced weights sum to at most 257 (so two rows go through one `maddubs` and the
    /// column sums fit 16 bits), with the divisor `src_w * src_h / gcd` and its multiply-shift.
    narrow: Option<(u64, (u64, u32))>,
    y_weights_narrow: Vec<u8>,
    /// With `narrow`, when an output row's column sums fit `i16` and there are at most 16
    /// taps: the column weights as `i16`, `taps16` (8 or 16; 0: not available) per column.
    x_weights16: Vec<i16>,
    taps16: usize,
    /// With `taps16`: the same weights divided by `gcd(src_w, dst_w)`, with the divisor they
    /// go with (`(src_w / gcd) * (src_h / gcd(src_h, dst_h))`, the same rounding) as an `f32`
    /// reciprocal ([`div_f32`]) or else a multiply-shift (the AVX2 kernel `resize_narrow16`).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    x_weights16r: Vec<i16>,
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    div16r: Option<DivPlan>,
    /// The 16-bit column sums of the AVX2 and NEON vertical-first kernels.
    cols16: Vec<u16>,
    /// Weighted column sums of the current output row.
    cols32: Vec<u32>,
    cols64: Vec<u64>,
    /// The tables of the horizontal-first AVX2 path (mild ratios; see [`HFirst`]).
    hfirst: HFirst,
    /// The tables of the horizontal-first NEON path (`resize/neon.rs`), made on its first use.
    #[cfg(target_arch = "aarch64")]
    neon: neon::HPlan,
}

/// A divisor `d` of 32-bit sums with its `f32` reciprocal ([`div_f32`]) or, when that is not
/// exact, its multiply-shift ([`magic_divisor`]).
type DivPlan = (u64, Option<f32>, Option<(u64, u32)>);

/// The horizontal-first resize (AVX2) for mild ratios: each source row is first reduced
/// horizontally to `dw` 16-bit sums, 8 outputs per vector (two groups of 4 outputs, each group
/// gathered by `pshufb` from a 16-byte window of the row and weighted by `pmaddwd`), into a ring
/// of the last `rows` such rows; each output row then adds up its source rows' sums with their
/// vertical weights and divides. The weights are the overlaps divided by `gcd(sw, dw)` and
/// `gcd(sh, dh)`, so an output's sums total at most `255 * sx * sy` with `sx = sw / gcd(sw, dw)`,
/// `sy = sh / gcd(sh, dh)` and the divisor is `d = sx * sy` (the same rounding as the full
/// divisor: see [`resize_area`]). When the reduced column weights fit bytes, a `pmaddubsw`
/// kernel ([`Ub`]) does the horizontal reduction instead, 16 outputs per one or two shuffles.
/// With both (16-bit sums and [`Ub`] tables) there is no ring: per block of 16 outputs, the
/// source rows of one output row, or of two consecutive output rows of 2 to 3 (or, with
/// [`Ub::Four`], 4 to 5) source rows each sharing at most one, are reduced in registers, each
/// once, weighted and added up for each output row that reads them, then divided and stored.
///
/// Available (`ok`) when every group's taps fit 16 bytes, an output has at most 8 taps,
/// `sh <= 4 dh`, `sw >= 16`, `dw >= 32`, and a divisor plan exists: 16-bit vertical sums and a
/// `pmulhuw` divide when `255 d + d / 2 < 2^16`; else 32-bit sums, of the row sums offset by
/// `-32768` (so `pmaddwd` reads them as `i16`) when `sx <= 257` (a row sum fits `u16`), of
/// 32-bit row sums with `pmulld` beyond (`wide`), divided by an `f32` multiply ([`div_f32`])
/// or the multiply-shift of [`magic_divisor`].
#[derive(Debug, Clone, Default)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
struct HFirst {
    ok: bool,
    /// Word pairs per output (`ceil(taps / 2)`, 1 to 4).
    pairs: usize,
    /// Per block of 16 outputs (starts `0, 16, ...`, the last moved back to `dw - 16`): the
    /// window start of its four groups of 4.
    bases: Vec<[u32; 4]>,
    /// Per block and pair `p`, two masks of 32 bytes (groups 0-1, groups 2-3): dword `j` of
    /// lane `l` of mask `v` picks, as two zero-extended words, taps `2 p` and `2 p + 1` of
    /// output `4 (2 v + l) + j` of the block (`0x80`: none).
    masks: Vec<u8>,
    /// The weights matching the masks, 16 per mask (0 for missing taps).
    weights: Vec<i16>,
    /// The reduced row weights, indexed as `y_weights`.
    y_weights: Vec<i16>,
    /// Rows in the ring: the most source rows an output row reads.
    rows: usize,
    /// The ring of horizontal sums, `rows * dw`.
    ring: Vec<u16>,
    /// Per output row: the ring offsets (`slot * dw`) of its source rows in order, the last
    /// one repeated to fill the 8 (an odd last row is the second row of its own pair).
    row_offs: Vec<[usize; 8]>,
    /// Per output row: the `pmaddwd` words `w0 | w1 << 16` of its row pairs' reduced weights
    /// (an odd last row paired with itself at weight 0), for the 32-bit vertical pass.
    pair_words: Vec<[i32; 4]>,
    /// Row sums over 16 bits (`sx > 257`): the ring in 32 bits, no offset, 32-bit multiplies.
    wide: bool,
    ring32: Vec<u32>,
    /// The divisor `sx * sy` and `sy`.
    d: u64,
    sy: u64,
    /// 16-bit mode: `floor(n / d) == mulhi(n, m) >> k` for every `n <= 255 d + d / 2`.
    div16: Option<(u16, u32)>,
    /// 32-bit mode: the reciprocal of `d` as `f32` when it divides exactly (see [`div_f32`]),
    /// else the multiply-shift of `d`.
    inv: Option<f32>,
    magic: Option<(u64, u32)>,
    /// The `pmaddubsw` horizontal kernel that replaces the `pmaddwd` one above when the reduced
    /// column weights fit it (see [`Ub`]); its tables below.
    ub: Ub,
    /// [`Ub::Eight`]: word pairs per output (1 or 2), a mask and a weight vector each.
    ub_pairs: usize,
    /// Per block of 16 outputs (as `bases`): the window start of each lane ([`Ub::Eight`]:
    /// 2, then 0s) or group of 4 outputs ([`Ub::Four`]: 4), then the block's first output.
    ub_bases: Vec<[u32; 5]>,
    /// Per block, `ub_pairs` ([`Ub::Eight`]) or 2 ([`Ub::Four`]) masks of 32 bytes.
    ub_masks: Vec<u8>,
    /// The weights matching the masks, byte for byte (0 for missing taps).
    ub_weights: Vec<i8>,
    /// [`Ub::Eight`] with one pair: every mask is the identity on the bytes with a weight and
    /// each block's lane 1 window starts 16 bytes after lane 0's, so a block is one 32-byte
    /// load, no shuffle (exact halving).
    ub_direct: bool,
}

/// The horizontal kernel of [`HFirst`] on 8-bit weights: `pmaddubsw` multiplies 32 source
/// bytes by 32 reduced column weights (each at most 127) and adds them in pairs (a pair's
/// weights sum to at most 128, so `255 * 128` fits `i16`; the taps of an output are paired
/// largest with smallest to keep the pairs under that bound). Twice the taps per instruction of
/// `pmaddwd`, no widening to words first. Only with 16-bit row sums (not `wide`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
enum Ub {
    /// Not available: the `pmaddwd` kernel.
    #[default]
    None,
    /// Each 128-bit lane holds 8 consecutive outputs (their taps inside its 16-byte window),
    /// word `j` pair `p` of output `j`; the `ub_pairs` (1 or 2) products are added as words.
    /// For ratios up to about 2 (exact halving of the columns included).
    Eight,
    /// Each lane holds 4 outputs (as the `pmaddwd` kernel's groups), words `2 j` and `2 j + 1`
    /// the two pairs of output `j` (at most 4 taps), added by a `pmaddwd` with ones. For ratios
    /// up to about 3.
    Four,
}

impl HFirst {
    /// Builds the tables for `sw x sh -> dw x dh` from the row spans and weights of the scratch
    /// (`y_span`, `y_weights`), or leaves `ok` false when the path does not apply.
    fn prepare(
        &mut self,
        (sw, sh, dw, dh): (usize, usize, usize, usize),
        y_span: &[(usize, usize, usize)],
        y_weights: &[u32],
    ) {
        self.ok = false;
        let (swu, shu, dwu, dhu) = (sw as u64, sh as u64, dw as u64, dh as u64);
        if sw < 16 || dw < 32 || shu > 4 * dhu {
            return;
        }
        let (gx, gy) = (gcd(swu, dwu), gcd(shu, dhu));
        let (sx, sy) = (swu / gx, shu / gy);
        if sy > i16::MAX as u64 || dwu / gx > i16::MAX as u64 {
            return;
        }
        let taps = (0..dwu)
            .map(|o| {
                let (a, b) = source_span(o, swu, dwu);
                b - a
            })
            .max()
            .unwrap_or(0);
        if taps > 8 {
            return;
        }
        let pairs = taps.div_ceil(2) as usize;
        self.pairs = pairs;
        let blocks = dw.div_ceil(16);
        self.bases.clear();
        self.masks.clear();
        self.masks.resize(blocks * pairs * 64, 0x80);
        self.weights.clear();
        self.weights.resize(blocks * pairs * 32, 0);
        for b in 0..blocks {
            let o0 = (16 * b).min(dw - 16);
            let mut base = [0u32; 4];
            for (g, base) in base.iter_mut().enumerate() {
                let first = o0 + 4 * g;
                let (start, _) = source_span(first as u64, swu, dwu);
                let (_, end) = source_span(first as u64 + 3, swu, dwu);
                let at = start.min(swu - 16);
                if end - at > 16 {
                    return;
                }
                *base = at as u32;
                let (v, lane) = (g / 2, g % 2);
                for j in 0..4 {
                    let o = (first + j) as u64;
                    let (x0, x1) = source_span(o, swu, dwu);
                    for ix in x0..x1 {
                        let t = (ix - x0) as usize;
                        let (p, half) = (t / 2, t % 2);
                        let vec = (b * pairs + p) * 2 + v;
                        self.masks[vec * 32 + 16 * lane + 4 * j + 2 * half] = (ix - at) as u8;
                        self.weights[vec * 16 + 8 * lane + 2 * j + half] =
                            (overlap(o, ix, swu, dwu) / gx) as i16;
                    }
                }
            }
            self.bases.push(base);
        }
        self.y_weights.clear();
        self.y_weights
            .extend(y_weights.iter().map(|&w| (w as u64 / gy) as i16));
        self.rows = y_span.iter().map(|&(_, a, b)| b - a).max().unwrap_or(1);
        if self.rows > 8 {
            return;
        }
        // The ring slots and pair weights of every output row, made once here rather than per
        // output row per call.
        self.row_offs.clear();
        self.pair_words.clear();
        for &(y0, wa, wb) in y_span {
            let mut offs = [0; 8];
            for (k, off) in offs.iter_mut().enumerate() {
                *off = ((y0 + k.min((wb - wa).saturating_sub(1))) % self.rows) * dw;
            }
            self.row_offs.push(offs);
            let mut words = [0; 4];
            for (word, w) in words.iter_mut().zip(self.y_weights[wa..wb].chunks(2)) {
                let second = w.get(1).copied().unwrap_or(0);
                *word = (w[0] as u16 as u32 | ((second as u16 as u32) << 16)) as i32;
            }
            self.pair_words.push(words);
        }
        // Row sums over 16 bits: kept in 32 bits (`ring32`), summed with 32-bit multiplies.
        self.wide = sx > 257;
        self.ring.clear();
        self.ring32.clear();
        if self.wide {
            self.ring32.resize(self.rows * dw, 0);
        } else {
            self.ring.resize(self.rows * dw, 0);
        }
        let d = sx * sy;
        self.d = d;
        self.sy = sy;
        self.div16 = div16(d).filter(|_| !self.wide);
        let wide = self.div16.is_none();
        self.inv = div_f32(d).filter(|_| wide);
        self.magic = magic_divisor(d).filter(|_| wide && self.inv.is_none());
        self.ok = self.div16.is_some() || self.inv.is_some() || self.magic.is_some();
        self.ub = Ub::None;
        if self.ok && !self.wide {
            self.prepare_ub(swu, dwu, gx, taps);
        }
    }

    /// The taps of output `o` as `(source column, reduced weight)`, in pairs whose weights sum
    /// to at most 128, each weight at most 127 (largest with smallest; `(0, 0)` pads a pair),
    /// `pairs` of them; `None` when no such pairing exists or there are more taps.
    fn ub_pairs_of(
        o: u64,
        (swu, dwu, gx): (u64, u64, u64),
        pairs: usize,
    ) -> Option<Vec<[(u64, i8); 2]>> {
        let (x0, x1) = source_span(o, swu, dwu);
        let mut taps: Vec<(u64, u64)> = (x0..x1)
            .map(|ix| (ix, overlap(o, ix, swu, dwu) / gx))
            .collect();
        if taps.len() > 2 * pairs || taps.iter().any(|&(_, w)| w > 127) {
            return None;
        }
        taps.resize(2 * pairs, (x0, 0));
        taps.sort_by_key(|&(_, w)| std::cmp::Reverse(w));
        (0..pairs)
            .map(|p| {
                let (a, b) = (taps[p], taps[2 * pairs - 1 - p]);
                (a.1 + b.1 <= 128).then_some([(a.0, a.1 as i8), (b.0, b.1 as i8)])
            })
            .collect()
    }

    /// The [`Ub`] tables for a source of `swu` columns to `dwu >= 32` (`gx = gcd`, at most
    /// `taps` taps per output), leaving [`Ub::None`] when neither layout fits.
    fn prepare_ub(&mut self, swu: u64, dwu: u64, gx: u64, taps: u64) {
        let dw = dwu as usize;
        let blocks = dw.div_ceil(16);
        // The windows of `n` outputs from `first`: the start (moved back to fit the row) when
        // their taps fit 16 bytes.
        let window = |first: u64, n: u64| {
            let (start, _) = source_span(first, swu, dwu);
            let (_, end) = source_span(first + n - 1, swu, dwu);
            let at = start.min(swu - 16);
            (end - at <= 16).then_some(at)
        };
        let sizes = (swu, dwu, gx);
        // Eight outputs per lane (8 outputs in 16 bytes: at most 3 taps each).
        let pairs = taps.div_ceil(2) as usize;
        'eight: {
            if pairs > 2 {
                break 'eight;
            }
            let mut masks = vec![0x80u8; blocks * pairs * 32];
            let mut weights = vec![0i8; blocks * pairs * 32];
            let mut bases = Vec::with_capacity(blocks);
            for b in 0..blocks {
                let o0 = (16 * b).min(dw - 16) as u64;
                let mut base = [0, 0, 0, 0, o0 as u32];
                for (lane, start) in base[..2].iter_mut().enumerate() {
                    let first = o0 + 8 * lane as u64;
                    let Some(at) = window(first, 8) else {
                        break 'eight;
                    };
                    *start = at as u32;
                    for j in 0..8 {
                        let Some(pp) = Self::ub_pairs_of(first + j, sizes, pairs) else {
                            break 'eight;
                        };
                        for (p, pair) in pp.iter().enumerate() {
                            for (half, &(ix, w)) in pair.iter().enumerate() {
                                let at_byte =
                                    (b * pairs + p) * 32 + 16 * lane + 2 * j as usize + half;
                                if w > 0 {
                                    masks[at_byte] = (ix - at) as u8;
                                    weights[at_byte] = w;
                                }
                            }
                        }
                    }
                }
                bases.push(base);
            }
            self.ub_direct = pairs == 1
                && bases.iter().all(|b| b[1] == b[0] + 16)
                && masks
                    .iter()
                    .zip(&weights)
                    .enumerate()
                    .all(|(i, (&m, &w))| w == 0 || m as usize == i % 16);
            self.ub = Ub::Eight;
            self.ub_pairs = pairs;
            (self.ub_masks, self.ub_weights, self.ub_bases) = (masks, weights, bases);
            return;
        }
        // Four outputs per lane, two pairs each.
        if taps > 4 {
            return;
        }
        let mut masks = vec![0x80u8; blocks * 64];
        let mut weights = vec![0i8; blocks * 64];
        let mut bases = Vec::with_capacity(blocks);
        for b in 0..blocks {
            let o0 = (16 * b).min(dw - 16) as u64;
            let mut base = [0, 0, 0, 0, o0 as u32];
            for (g, base) in base[..4].iter_mut().enumerate() {
                let first = o0 + 4 * g as u64;
                let Some(at) = window(first, 4) else {
                    return;
                };
                *base = at as u32;
                let (v, lane) = (g / 2, g % 2);
                for j in 0..4 {
                    let Some(pp) = Self::ub_pairs_of(first + j, sizes, 2) else {
                        return;
                    };
                    for (q, pair) in pp.iter().enumerate() {
                        for (half, &(ix, w)) in pair.iter().enumerate() {
                            let at_byte =
                                (b * 2 + v) * 32 + 16 * lane + 4 * j as usize + 2 * q + half;
                            if w > 0 {
                                masks[at_byte] = (ix - at) as u8;
                                weights[at_byte] = w;
                            }
                        }
                    }
                }
            }
            bases.push(base);
        }
        self.ub = Ub::Four;
        self.ub_pairs = 2;
        self.ub_direct = false;
        (self.ub_masks, self.ub_weights, self.ub_bases) = (masks, weights, bases);
    }
}

/// The smallest `f32` at least `1 / d`, when `floor(n / d) == trunc(n as f32 * inv)` (`f32`
/// product, rounded to nearest) for every `n <= 255 d + d / 2`; `None` otherwise. Checked at
/// both sides of every multiple of `d` in that range: `n as f32` is exact below `2^24`, and
/// the product and the truncation do not decrease as `n` grows, so the quotient is right on
/// every `n` between those checks too.
fn div_f32(d: u64) -> Option<f32> {
    let n_max = 255 * d + d / 2;
    if d == 0 || n_max >= 1 << 24 {
        return None;
    }
    let mut inv = (1.0 / d as f64) as f32;
    if (inv as f64) < 1.0 / d as f64 {
        inv = f32::from_bits(inv.to_bits() + 1);
    }
    let q = |n: u64| ((n as f32) * inv) as u64;
    let exact = (1..=255).all(|k| q(k * d) == k && q(k * d - 1) == k - 1) && q(n_max) == 255;
    exact.then_some(inv)
}

/// `(m, k)` with `floor(n / d) == ((n * m) >> 16) >> k` for every `n <= 255 d + d / 2`, when
/// that bound is below `2^16` (checked for every such `n`); `None` otherwise.
fn div16(d: u64) -> Option<(u16, u32)> {
    let n_max = 255 * d + d / 2;
    if n_max >= 1 << 16 {
        return None;
    }
    (0..16u32).find_map(|k| {
        let m = (1u64 << (16 + k)).div_ceil(d);
        (m <= u16::MAX as u64 && (0..=n_max).all(|n| ((n * m) >> 16) >> k == n / d))
            .then_some((m as u16, k))
    })
}

impl ResizeScratch {
    /// An empty scratch whose resizes run at `dispatch`. Errors when the CPU cannot run it.
    ///
    /// ```
    /// use terrain_core::convert::{ResizeScratch, resize_area_with};
    /// use terrain_core::frame::GrayImage;
    /// use terrain_core::simd::Dispatch;
    /// let src = GrayImage::filled(64, 48, 7)?;
    /// let mut dst = GrayImage::new(20, 15)?;
    /// let mut scratch = ResizeScratch::with_dispatch(Dispatch::Scalar)?;
    /// resize_area_with(src.view(), &mut dst, &mut scratch)?;
    /// assert!(dst.as_raw().iter().all(|&p| p == 7));
    /// # Ok::<(), terrain_core::Error>(())
    /// ```
    pub fn with_dispatch(dispatch: Dispatch) -> Result<Self> {
        dispatch.resolve()?;
        Ok(ResizeScratch {
            dispatch,
            ..ResizeScratch::default()
        })
    }

    /// The dispatch level the scratch asks for.
    pub fn dispatch(&self) -> Dispatch {
        self.dispatch
    }

    /// Makes the scratch's resizes run at `dispatch`. Errors (and keeps the old level) when
    /// the CPU cannot run it.
    pub fn set_dispatch(&mut self, dispatch: Dispatch) -> Result<()> {
        dispatch.resolve()?;
        self.dispatch = dispatch;
        Ok(())
    }

    /// Makes the weight tables for `sw x sh -> dw x dh` unless they are already made.
    fn prepare(&mut self, sw: usize, sh: usize, dw: usize, dh: usize) {
        if self.sizes == (sw, sh, dw, dh) && !self.x_first.is_empty() {
            return;
        }
        let (swu, shu, dwu, dhu) = (sw as u64, sh as u64, dw as u64, dh as u64);
        let taps = sw.div_ceil(dw) + 1;
        let taps_in_row = taps.min(sw);
        self.x_first.clear();
        self.x_weights.clear();
        self.x_weights.resize(dw * taps_in_row, 0);
        for ox in 0..dwu {
            let (x0, x1) = source_span(ox, swu, dwu);
            let first = x0.min(swu - taps_in_row as u64);
            self.x_first.push(first as usize);
            for ix in x0..x1 {
                let k = ox as usize * taps_in_row + (ix - first) as usize;
                // An overlap is at most dst_w units: it fits u32 as the size check ensures.
                self.x_weights[k] = overlap(ox, ix, swu, dwu) as u32;
            }
        }
        self.taps = taps_in_row;
        self.taps_pad = if taps_in_row <= 4 {
            4
        } else {
            taps_in_row.next_multiple_of(8)
        };
        self.x_weights_pad.clear();
        self.x_weights_pad.resize(dw * self.taps_pad, 0);
        for (w8, w) in self
            .x_weights_pad
            .chunks_exact_mut(self.taps_pad)
            .zip(self.x_weights.chunks_exact(taps_in_row))
        {
            w8[..taps_in_row].copy_from_slice(w);
        }
        self.y_span.clear();
        self.y_weights.clear();
        for oy in 0..dhu {
            let (y0, y1) = source_span(oy, shu, dhu);
            let at = self.y_weights.len();
            for iy in y0..y1 {
                self.y_weights.push(overlap(oy, iy, shu, dhu) as u32);
            }
            self.y_span.push((y0 as usize, at, self.y_weights.len()));
        }
        let rows_fit = self.y_weights.iter().all(|&w| w <= i16::MAX as u32);
        self.simd_plan = magic_divisor(swu * shu).filter(|_| rows_fit);
        let g = gcd(shu, dhu);
        self.y_weights_narrow.clear();
        self.narrow = None;
        if self.y_weights.iter().all(|&w| w as u64 / g <= 64) && shu / g <= 257 {
            let d = swu * shu / g;
            if let Some(magic) = magic_divisor(d) {
                self.y_weights_narrow
                    .extend(self.y_weights.iter().map(|&w| (w as u64 / g) as u8));
                self.narrow = Some((d, magic));
            }
        }
        self.taps16 = 0;
        self.x_weights16.clear();
        if self.narrow.is_some()
            && 255 * (shu / g) <= i16::MAX as u64
            && taps_in_row <= 16
            && self.x_weights.iter().all(|&w| w <= i16::MAX as u32)
        {
            self.taps16 = if taps_in_row <= 8 { 8 } else { 16 };
            self.x_weights16.resize(dw * self.taps16, 0);
            for (w16, w) in self
                .x_weights16
                .chunks_exact_mut(self.taps16)
                .zip(self.x_weights.chunks_exact(taps_in_row))
            {
                for (a, &b) in w16.iter_mut().zip(w) {
                    *a = b as i16;
                }
            }
        }
        self.x_weights16r.clear();
        self.div16r = None;
        if self.taps16 > 0 {
            let gx = gcd(swu, dwu);
            let d = (swu / gx) * (shu / g);
            let inv = div_f32(d);
            let magic = magic_divisor(d).filter(|_| inv.is_none());
            if inv.is_some() || magic.is_some() {
                self.x_weights16r
                    .extend(self.x_weights16.iter().map(|&w| (w as u64 / gx) as i16));
                self.div16r = Some((d, inv, magic));
            }
        }
        self.hfirst
            .prepare((sw, sh, dw, dh), &self.y_span, &self.y_weights);
        self.sizes = (sw, sh, dw, dh);
    }
}

/// The greatest common divisor (`gcd(0, b) == b`).
fn gcd(mut a: u64, mut b: u64) -> u64 {
    while a != 0 {
        (a, b) = (b % a, a);
    }
    b
}

/// `(m, k)` with `floor(n / d) == (n * m) >> k` for every numerator `n <= 255 d + d / 2` of a
/// resize (a sum of pixels times weights plus half the divisor), `m < 2^32` and `n * m < 2^64`;
/// `None` when no such pair exists (sources of 2^23 pixels and more).
///
/// With `m = ceil(2^k / d) = (2^k + e) / d`, `0 <= e < d`, and `n = q d + r`:
/// `n m / 2^k = q + (r + n e / 2^k) / d`, and `n e < 2^k` (so `r + n e / 2^k < d`) because
/// `2^k > n_max (d - 1)`.
fn magic_divisor(d: u64) -> Option<(u64, u32)> {
    let n_max = d.checked_mul(255)?.checked_add(d / 2)?;
    if n_max > u32::MAX as u64 {
        return None;
    }
    let bound = n_max as u128 * (d as u128 - 1);
    let k = 128 - bound.leading_zeros();
    let m = (1u128 << k).div_ceil(d as u128);
    (m <= u32::MAX as u128 && n_max as u128 * m <= u64::MAX as u128).then_some((m as u64, k))
}

/// [`resize_area`] with its weight tables and buffers in `scratch` (same result, no
/// allocation once the scratch has seen the sizes), at the scratch's dispatch level. Two passes
/// per output row: the source rows under it are summed column by column with their vertical
/// weights, then each output pixel takes its horizontal taps of those sums. 32-bit sums while
/// `255 * src_w * src_h` fits, 64-bit beyond. The AVX2 path (AVX2 and AVX-512 levels) copies
/// the rows when the sizes are equal, and halves exactly (`2 w x 2 h` to `w x h`, `w >= 32`)
/// by `pmaddubsw` pair sums of two rows; on mild ratios (at most about 3.5 source columns and
/// 4 source rows per output pixel) it reduces each source row horizontally first, 16 outputs
/// per one or two shuffles and `pmaddubsw` when the reduced column weights fit bytes (else 8
/// outputs per shuffle and `pmaddwd`), then adds up the reduced rows (in registers, two output
/// rows at a time where it can, when the sums fit 16 bits and the weights bytes);
/// otherwise it sums two source rows per instruction over 32 or 64 columns (16-bit sums when
/// the row weights, divided by `gcd(src_h, dst_h)`, are small), then 8 output pixels at a time
/// (16 with the 16-bit sums, by the column weights divided by `gcd(src_w, dst_w)`), dividing by
/// a multiply and a shift or an exact `f32` multiply. The NEON level (aarch64) copies equal
/// sizes, halves exactly at any width (`vpaddlq_u8` pair sums), reduces each source row first
/// on the mild ratios (at most 5 taps an output and 6 source rows an output row: `vqtbl`
/// gathers and byte-weight multiplies), and runs the vertical-first plans with 16- or 32-bit
/// sums for the rest; sources under 16 columns that need 32-bit sums and sources of 2^23
/// pixels or more take the portable loops there. Every path gives the same bytes as the
/// portable one.
pub fn resize_area_with(
    src: GrayView<'_>,
    dst: &mut GrayImage,
    scratch: &mut ResizeScratch,
) -> Result<()> {
    let level = scratch.dispatch.resolve()?;
    let (sw, sh) = (src.width() as u64, src.height() as u64);
    let (dw, dh) = (dst.width() as u64, dst.height() as u64);
    // Coordinates stay below `sw * dw` and `sh * dh`, sums below `255 * sw * sh`: refuse
    // sizes where those could overflow u64 (far beyond any camera), or where an overlap
    // (at most the other side's size) would not fit the u32 weight tables.
    let fits = sw.checked_mul(dw).is_some()
        && sh.checked_mul(dh).is_some()
        && dw <= u32::MAX as u64
        && dh <= u32::MAX as u64
        && sw
            .checked_mul(sh)
            .and_then(|v| v.checked_mul(256))
            .is_some();
    if !fits {
        return Err(Error::param(
            "resize size",
            format!("{sw}x{sh} -> {dw}x{dh}"),
            "source and target sizes are too large to resize exactly",
        ));
    }
    let denom = sw * sh;
    scratch.prepare(sw as usize, sh as usize, dw as usize, dh as usize);
    #[cfg(target_arch = "aarch64")]
    if level == Dispatch::Neon && neon::resize(src, dst, scratch) {
        return Ok(());
    }
    #[cfg(target_arch = "x86_64")]
    if use_avx2(level) && (sw, sh) == (dw, dh) {
        // Every output pixel is one source pixel with weight 1: the average is the pixel.
        for (y, out) in dst.rows_mut().enumerate() {
            out.copy_from_slice(src.row(y));
        }
        return Ok(());
    }
    #[cfg(target_arch = "x86_64")]
    if use_avx2(level) && (sw, sh) == (2 * dw, 2 * dh) && dw >= 32 {
        // SAFETY: `use_avx2` checked that this CPU runs AVX2.
        unsafe { x86::resize_halve(src, dst) };
        return Ok(());
    }
    #[cfg(target_arch = "x86_64")]
    if use_avx2(level) && scratch.hfirst.ok {
        let hf = &mut scratch.hfirst;
        // SAFETY: `use_avx2` checked that this CPU runs AVX2; the tables were made for these
        // sizes (`prepare`).
        unsafe { x86::resize_hfirst(src, dst, hf, &scratch.y_span) };
        return Ok(());
    }
    #[cfg(target_arch = "x86_64")]
    if use_avx2(level) && (scratch.simd_plan.is_some() || scratch.narrow.is_some()) {
        let mut cols = std::mem::take(&mut scratch.cols32);
        cols.clear();
        cols.resize(sw as usize + scratch.taps_pad, 0);
        let mut cols16 = std::mem::take(&mut scratch.cols16);
        cols16.clear();
        cols16.resize(sw as usize + scratch.taps16, 0);
        let plan = x86::Plan {
            y_span: &scratch.y_span,
            y_weights: &scratch.y_weights,
            x_first: &scratch.x_first,
            x_weights: &scratch.x_weights,
            taps: scratch.taps,
            x_weights_pad: &scratch.x_weights_pad,
            taps_pad: scratch.taps_pad,
            denom,
            magic: scratch.simd_plan,
            narrow: scratch
                .narrow
                .map(|(d, m)| (scratch.y_weights_narrow.as_slice(), d, m)),
            x_weights16: &scratch.x_weights16,
            taps16: scratch.taps16,
            x_weights16r: &scratch.x_weights16r,
            div16r: scratch.div16r,
        };
        // SAFETY: `use_avx2` checked that this CPU runs AVX2; `cols` and `cols16` are padded
        // as required.
        let done = unsafe { x86::resize_rows(src, dst, &plan, &mut cols, &mut cols16) };
        scratch.cols32 = cols;
        scratch.cols16 = cols16;
        if done {
            return Ok(());
        }
    }
    let _ = level;
    if denom * 255 <= u32::MAX as u64 {
        resize_rows::<u32>(src, dst, scratch, denom);
    } else {
        resize_rows::<u64>(src, dst, scratch, denom);
    }
    Ok(())
}

/// An accumulator type of [`resize_area_with`]: `u32` or `u64`.
trait Sum: Copy + Default + std::ops::Add<Output = Self> + std::ops::Mul<Output = Self> {
    fn of(v: u32) -> Self;
    fn wide(self) -> u64;
    fn cols(scratch: &mut ResizeScratch) -> &mut Vec<Self>;
}

impl Sum for u32 {
    fn of(v: u32) -> Self {
        v
    }
    fn wide(self) -> u64 {
        self as u64
    }
    fn cols(scratch: &mut ResizeScratch) -> &mut Vec<Self> {
        &mut scratch.cols32
    }
}

impl Sum for u64 {
    fn of(v: u32) -> Self {
        v as u64
    }
    fn wide(self) -> u64 {
        self
    }
    fn cols(scratch: &mut ResizeScratch) -> &mut Vec<Self> {
        &mut scratch.cols64
    }
}

/// The portable vertical pass: `cols[x]` is the sum over the source rows `y0..` of their
/// pixel `x` times the row's weight in `wts`.
fn vertical_scalar<T: Sum>(src: GrayView<'_>, y0: usize, wts: &[u32], cols: &mut [T]) {
    cols.fill(T::default());
    for (iy, &wy) in (y0..).zip(wts) {
        let wy = T::of(wy);
        for (c, &p) in cols.iter_mut().zip(src.row(iy)) {
            *c = *c + T::of(p as u32) * wy;
        }
    }
}

/// The portable horizontal pass: each output pixel is its `taps` weighted column sums,
/// divided by `denom` rounding half up.
fn horizontal_scalar<T: Sum>(
    cols: &[T],
    out: &mut [u8],
    x_first: &[usize],
    x_weights: &[u32],
    taps: usize,
    denom: u64,
) {
    let half = denom / 2;
    for ((o, &first), weights) in out
        .iter_mut()
        .zip(x_first)
        .zip(x_weights.chunks_exact(taps))
    {
        let mut a = T::default();
        for (&c, &w) in cols[first..first + taps].iter().zip(weights) {
            a = a + c * T::of(w);
        }
        *o = ((a.wide() + half) / denom) as u8;
    }
}

fn resize_rows<T: Sum>(
    src: GrayView<'_>,
    dst: &mut GrayImage,
    scratch: &mut ResizeScratch,
    denom: u64,
) {
    let sw = src.width();
    let mut cols = std::mem::take(T::cols(scratch));
    cols.clear();
    cols.resize(sw, T::default());
    for (out, &(y0, wa, wb)) in dst.rows_mut().zip(&scratch.y_span) {
        vertical_scalar(src, y0, &scratch.y_weights[wa..wb], &mut cols);
        horizontal_scalar(
            &cols,
            out,
            &scratch.x_first,
            &scratch.x_weights,
            scratch.taps,
            denom,
        );
    }
    *T::cols(scratch) = cols;
}

/// Allocating [`resize_area`]: a new `width` x `height` image.
pub fn resize_area_to(src: GrayView<'_>, width: usize, height: usize) -> Result<GrayImage> {
    let mut dst = GrayImage::new(width, height)?;
    resize_area(src, &mut dst)?;
    Ok(dst)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 16-bit and `f32` divisions give `floor(n / d)` on every numerator of their range,
    /// for divisors around powers of two and the bench's sizes; `None` only where the range
    /// does not fit (16 bits, 2^24) or the `f32` product is inexact.
    #[test]
    fn fast_divisions_are_exact_on_their_whole_range() {
        let mut f32_some = 0;
        for d in [
            1u64, 2, 3, 5, 7, 63, 64, 65, 100, 255, 256, 257, 1000, 1728, 4095, 5184, 7500, 38400,
            65535, 65793, 65794, 100_000,
        ] {
            let n_max = 255 * d + d / 2;
            match div16(d) {
                Some((m, k)) => {
                    assert!(n_max < 1 << 16, "d {d}");
                    for n in 0..=n_max {
                        assert_eq!(((n * m as u64) >> 16) >> k, n / d, "div16 d {d} n {n}");
                    }
                }
                None => assert!(n_max >= 1 << 16 || d == 1, "div16 has a plan for d {d}"),
            }
            if let Some(inv) = div_f32(d) {
                f32_some += 1;
                assert!(n_max < 1 << 24);
                for n in 0..=n_max {
                    assert_eq!(((n as f32) * inv) as u64, n / d, "f32 d {d} n {n}");
                }
            } else {
                assert!(n_max >= 1 << 24 || d > 4000, "f32 has a plan for d {d}");
            }
        }
        assert!(f32_some >= 12, "the f32 division applies to most divisors");
    }

    /// The plan each size pair gets: the sizes of `tests/convert_dispatch.rs`
    /// (`horizontal_first_modes_agree`) reach every mode of the horizontal-first path.
    #[test]
    fn horizontal_first_plans() {
        let plan = |sw, sh, dw, dh| {
            let mut s = ResizeScratch::default();
            s.prepare(sw, sh, dw, dh);
            let h = &s.hfirst;
            let mode = match (h.wide, h.div16, h.inv, h.magic) {
                _ if !h.ok => "none",
                (false, Some(_), _, _) => "16",
                (false, None, Some(_), _) => "f32",
                (false, None, None, Some(_)) => "magic",
                (true, None, Some(_), _) => "wide f32",
                (true, None, None, Some(_)) => "wide magic",
                _ => "none",
            };
            (mode, h.pairs, h.rows)
        };
        assert_eq!(plan(320, 240, 200, 150), ("16", 2, 3));
        assert_eq!(plan(640, 480, 200, 150), ("16", 2, 4));
        assert_eq!(plan(340, 100, 100, 50), ("16", 3, 2));
        assert_eq!(plan(64, 48, 32, 24), ("16", 1, 2));
        assert_eq!(plan(16, 1, 32, 1).0, "f32");
        assert_eq!(plan(200, 150, 74, 56).0, "f32");
        assert_eq!(plan(97, 50, 300, 170).0, "f32");
        assert_eq!(plan(257, 257, 100, 100).0, "magic");
        assert_eq!(plan(257, 301, 100, 100).0, "magic");
        // 16-bit sums through the ring: over 4 taps, no byte-weight kernel, so not fused.
        assert_eq!(plan(180, 80, 50, 20), ("16", 3, 4));
        let mut s = ResizeScratch::default();
        s.prepare(180, 80, 50, 20);
        assert_eq!(s.hfirst.ub, Ub::None);
        // Not taken: windows over 16 bytes, more than 4 source rows per output row, a source
        // narrower than 16 or an output narrower than 32.
        assert_eq!(plan(1280, 720, 200, 150).0, "none");
        assert_eq!(plan(640, 480, 200, 100).0, "none");
        assert_eq!(plan(15, 40, 32, 20).0, "none");
        assert_eq!(plan(64, 40, 31, 20).0, "none");
        assert_eq!(plan(640, 480, 237, 178).0, "wide magic");
        assert_eq!(plan(600, 40, 259, 20).0, "wide f32");
    }

    /// The `pmaddubsw` kernel each size pair gets (the sizes of `tests/convert_dispatch.rs`'s
    /// `byte_weight_kernels_agree`), and its tables: every weight at most 127, every pair's
    /// weights at most 128 in total, every tap of every output once with its reduced weight.
    #[test]
    fn byte_weight_plans() {
        let plan = |sw: usize, sh, dw: usize, dh| {
            let mut s = ResizeScratch::default();
            s.prepare(sw, sh, dw, dh);
            let h = s.hfirst;
            if h.ub != Ub::None {
                let (swu, dwu) = (sw as u64, dw as u64);
                let gx = gcd(swu, dwu);
                // Per output: (column, weight) of every tap found in the tables.
                let mut seen = vec![Vec::new(); dw];
                let vecs = if h.ub == Ub::Eight { h.ub_pairs } else { 2 };
                for (b, base) in h.ub_bases.iter().enumerate() {
                    for v in 0..vecs {
                        let at = (b * vecs + v) * 32;
                        let (m, w) = (&h.ub_masks[at..at + 32], &h.ub_weights[at..at + 32]);
                        for pair in 0..16 {
                            let (w0, w1) = (w[2 * pair], w[2 * pair + 1]);
                            assert!(w0 >= 0 && w1 >= 0 && w0 as u32 + w1 as u32 <= 128);
                            let lane = pair / 8;
                            let o = base[4] as usize
                                + if h.ub == Ub::Eight {
                                    8 * lane + pair % 8
                                } else {
                                    4 * (2 * v + lane) + (pair % 8) / 2
                                };
                            let window = if h.ub == Ub::Eight {
                                base[lane]
                            } else {
                                base[2 * v + lane]
                            };
                            for (k, wk) in [(2 * pair, w0), (2 * pair + 1, w1)] {
                                if wk > 0 {
                                    let col = window as u64 + m[k] as u64;
                                    assert!(m[k] < 16 && col < swu);
                                    // The last block overlaps the one before: count once.
                                    if b + 1 < h.ub_bases.len() || o >= 16 * b {
                                        seen[o].push((col, wk as u64));
                                    }
                                }
                            }
                        }
                    }
                }
                for (o, got) in seen.iter_mut().enumerate() {
                    got.sort();
                    let (x0, x1) = source_span(o as u64, swu, dwu);
                    let want: Vec<_> = (x0..x1)
                        .map(|ix| (ix, overlap(o as u64, ix, swu, dwu) / gx))
                        .filter(|&(_, w)| w > 0)
                        .collect();
                    assert_eq!(*got, want, "{sw} -> {dw}: output {o}");
                }
            }
            (h.ub, h.ub_pairs, h.ub_direct)
        };
        assert_eq!(plan(640, 48, 320, 30), (Ub::Eight, 1, true));
        assert_eq!(plan(64, 48, 32, 30), (Ub::Eight, 1, true));
        assert_eq!(plan(48, 20, 32, 20), (Ub::Eight, 1, false));
        assert_eq!(plan(16, 9, 33, 40), (Ub::Eight, 1, false));
        assert_eq!(plan(320, 240, 200, 150), (Ub::Eight, 2, false));
        assert_eq!(plan(160, 40, 100, 30), (Ub::Eight, 2, false));
        assert_eq!(plan(150, 40, 100, 30), (Ub::Eight, 1, false));
        assert_eq!(plan(640, 480, 200, 150), (Ub::Four, 2, false));
        assert_eq!(plan(200, 150, 74, 56), (Ub::Four, 2, false));
        assert_eq!(plan(384, 60, 142, 30), (Ub::Four, 2, false));
        assert_eq!(plan(1920, 1080, 710, 400), (Ub::Four, 2, false));
        assert_eq!(plan(97, 50, 300, 170), (Ub::Eight, 1, false));
        // Not taken: weights over 127 (257 -> 130), pairs over 128 (257 -> 100), more than 4
        // taps (340 -> 100), row sums over 16 bits (640 -> 237), no horizontal-first plan.
        assert_eq!(plan(257, 40, 130, 20).0, Ub::None);
        assert_eq!(plan(640, 480, 237, 178).0, Ub::None);
        assert_eq!(plan(257, 257, 100, 100).0, Ub::None);
        assert_eq!(plan(340, 100, 100, 50).0, Ub::None);
        assert_eq!(plan(1280, 720, 200, 150).0, Ub::None);
    }

    /// The plans of the fused AVX2 kernel (`Ub` columns and 16-bit sums: `fused_rows` in
    /// `resize/x86.rs`) for the column sizes of `tests/convert_dispatch.rs`'s
    /// `fused_kernels_agree` (`(kernel, pairs, direct)` at each row ratio it uses), and the
    /// neighbours that take the ring: 32-bit sums.
    #[test]
    fn fused_plans() {
        let plan = |sw, sh, dw, dh| {
            let mut s = ResizeScratch::default();
            s.prepare(sw, sh, dw, dh);
            let h = s.hfirst;
            let fused = h.ok && !h.wide && h.div16.is_some() && h.ub != Ub::None;
            fused.then_some((h.ub, h.ub_pairs, h.ub_direct))
        };
        for (sw, dw, want) in [
            (640, 320, (Ub::Eight, 1, true)),
            (66, 33, (Ub::Eight, 1, true)),
            (48, 32, (Ub::Eight, 1, false)),
            (16, 33, (Ub::Eight, 1, false)),
            (320, 200, (Ub::Eight, 2, false)),
            (160, 100, (Ub::Eight, 2, false)),
            (268, 201, (Ub::Eight, 1, false)),
            (640, 200, (Ub::Four, 2, false)),
            (130, 40, (Ub::Four, 2, false)),
        ] {
            for (sh, dh) in [
                (1, 1),
                (3, 1),
                (4, 2),
                (3, 2),
                (5, 3),
                (14, 8),
                (6, 2),
                (10, 4),
                (14, 5),
                (8, 2),
                (14, 4),
                (11, 3),
                (15, 4),
                (19, 5),
            ] {
                // 16 columns per output (16 : 33, 16 : 5) times 14 or 19 rows to 5: a divisor of
                // 224 or 304, sums over 16 bits (the ring, 32-bit sums).
                let ring = matches!((sw, dw), (16, 33) | (640, 200))
                    && matches!((sh, dh), (14, 5) | (19, 5));
                let want = (!ring).then_some(want);
                assert_eq!(plan(sw, sh, dw, dh), want, "{sw}x{sh} -> {dw}x{dh}");
            }
        }
        assert_eq!(plan(320, 240, 200, 150), Some((Ub::Eight, 2, false)));
        assert_eq!(plan(640, 480, 200, 150), Some((Ub::Four, 2, false)));
        // 32-bit sums (the ring): x0.37, row sums over 16 bits.
        assert_eq!(plan(200, 150, 74, 56), None);
        assert_eq!(plan(320, 240, 118, 89), None);
        assert_eq!(plan(640, 480, 237, 178), None);
    }
}

#[cfg(test)]
mod narrow16_tests {
    use super::*;

    /// The plans of the AVX2 kernel `resize_narrow16` (vertical-first, 16-bit column sums, the
    /// column weights reduced by `gcd(src_w, dst_w)`) for the sizes of
    /// `tests/convert_dispatch.rs`'s `large_ratio_kernels_agree`: `(taps16, f32 division, most row pairs of an output row)`,
    /// and the neighbours that take other paths.
    #[test]
    fn narrow16_plans() {
        let plan = |sw, sh, dw, dh| {
            let mut s = ResizeScratch::default();
            s.prepare(sw, sh, dw, dh);
            let taken = !s.hfirst.ok
                && s.narrow.is_some()
                && s.taps16 > 0
                && s.div16r.is_some()
                && s.x_weights16r.len() == s.x_weights16.len()
                && sw >= 32
                && dw >= 16;
            let (d, inv, magic) = s.div16r?;
            // The reduced weights give the same sums divided by `gcd(sw, dw)`.
            let gx = gcd(sw as u64, dw as u64);
            assert!(
                s.x_weights16
                    .iter()
                    .zip(&s.x_weights16r)
                    .all(|(&a, &b)| a as u64 == b as u64 * gx)
            );
            assert_eq!(d * gx * gcd(sh as u64, dh as u64), (sw * sh) as u64);
            assert!(inv.is_some() != magic.is_some());
            let pairs = s.y_span.iter().map(|&(_, a, b)| (b - a).div_ceil(2)).max();
            taken.then_some((s.taps16, inv.is_some(), pairs.unwrap_or(0)))
        };
        assert_eq!(plan(1280, 720, 200, 150), Some((8, true, 3)));
        assert_eq!(plan(1920, 1080, 200, 150), Some((16, true, 4)));
        assert_eq!(plan(500, 500, 200, 100), Some((8, true, 3)));
        assert_eq!(plan(1200, 600, 100, 50), Some((16, true, 6)));
        assert_eq!(plan(1220, 610, 100, 50), Some((16, true, 7)));
        assert_eq!(plan(1283, 720, 201, 150), Some((8, false, 3)));
        assert_eq!(plan(1921, 1080, 200, 150), Some((16, false, 4)));
        assert_eq!(plan(300, 254, 47, 16), Some((8, true, 9)));
        assert_eq!(plan(300, 254, 33, 18), Some((16, true, 8)));
        assert_eq!(plan(1280, 1000, 100, 50), Some((16, true, 10)));
        assert_eq!(plan(200, 480, 17, 40), Some((16, true, 6)));
        assert_eq!(plan(200, 480, 16, 40), Some((16, true, 6)));
        // Not taken: an output under 16 columns, the horizontal-first plans.
        assert_eq!(plan(200, 480, 15, 40), None);
        assert_eq!(plan(640, 480, 200, 150), None);
    }
}
