//! Runtime CPU-feature dispatch and the row kernels behind the fast paths.
//!
//! The per-pixel work of the pipeline is a handful of row kernels: the sum and sum of squares
//! of a row (ground signature), the number of pixels of a row in an [`IntensitySet`] (horizon)
//! and the bitmask of the pixels in a set, 64 pixels per `u64` word, bit `i` of word `k` being
//! pixel `64 k + i` (landmarks and connected components: runs are found from the bitmask with
//! trailing-zero counts). Each has a portable scalar implementation and, on x86-64, AVX2 and
//! AVX-512 (F, BW, VL) ones chosen at run time; on aarch64 a NEON one ([`Dispatch::Neon`]:
//! NEON is part of every aarch64 CPU, so that level is always supported there and never on
//! x86-64). Every level gives bit-identical results: integer arithmetic only. The label
//! painter of the connected components has a kernel at every level too; the conversions to grey
//! and the denoiser follow the same levels with kernels of their own ([`crate::convert`],
//! [`crate::denoise`]: AVX2 for both x86-64 levels, NEON on aarch64), and so does the area
//! resize (on aarch64 for exact halving, the mild ratios and the vertical-first plans).
//!
//! [`Dispatch::Auto`] (the default everywhere) picks [`default_dispatch`]: the best level the
//! CPU supports unless [`set_default_dispatch`] chose another. A pipeline or a region scratch
//! can also be pinned to a level of its own ([`crate::pipeline::Pipeline::set_dispatch`],
//! [`crate::regions::RegionScratch::with_dispatch`]), which is how the tests force the scalar
//! path.
//!
//! ```
//! use terrain_core::simd::Dispatch;
//! assert!(Dispatch::Scalar.is_supported());
//! let best = Dispatch::detect();
//! assert!(best.is_supported());
//! assert_eq!(Dispatch::Auto.resolve()?, terrain_core::simd::default_dispatch());
//! # Ok::<(), terrain_core::Error>(())
//! ```

use crate::error::{Error, Result};
use crate::frame::GrayView;
use crate::ground::IntensitySet;
use std::ops::Range;
use std::sync::atomic::{AtomicU8, Ordering};

/// Which implementation of the row kernels runs.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Dispatch {
    /// [`default_dispatch`]: the best supported level unless [`set_default_dispatch`] chose one.
    #[default]
    Auto,
    /// Portable Rust without intrinsics (every CPU).
    Scalar,
    /// x86-64 AVX2 (with POPCNT and BMI1).
    Avx2,
    /// x86-64 AVX-512 F, BW and VL (with POPCNT and BMI1).
    Avx512,
    /// aarch64 NEON (Advanced SIMD, in every aarch64 CPU).
    Neon,
}

/// Every concrete level, from the plainest to the widest (of each architecture).
const LEVELS: [Dispatch; 4] = [
    Dispatch::Scalar,
    Dispatch::Avx2,
    Dispatch::Avx512,
    Dispatch::Neon,
];

impl Dispatch {
    /// Whether this CPU can run the level (`Auto` always can).
    pub fn is_supported(self) -> bool {
        match self {
            Dispatch::Auto | Dispatch::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Dispatch::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("popcnt")
                    && std::arch::is_x86_feature_detected!("bmi1")
            }
            #[cfg(target_arch = "x86_64")]
            Dispatch::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("popcnt")
                    && std::arch::is_x86_feature_detected!("bmi1")
            }
            #[cfg(target_arch = "aarch64")]
            Dispatch::Neon => true,
            _ => false,
        }
    }

    /// The widest level this CPU supports (never `Auto`).
    pub fn detect() -> Dispatch {
        static DETECTED: AtomicU8 = AtomicU8::new(u8::MAX);
        let cached = DETECTED.load(Ordering::Relaxed);
        if let Some(d) = Dispatch::from_code(cached) {
            return d;
        }
        let best = LEVELS
            .iter()
            .rev()
            .copied()
            .find(|d| d.is_supported())
            .unwrap_or(Dispatch::Scalar);
        DETECTED.store(best.code(), Ordering::Relaxed);
        best
    }

    /// The concrete levels this CPU supports, plainest first (always starts with `Scalar`).
    pub fn available() -> impl Iterator<Item = Dispatch> {
        LEVELS.into_iter().filter(|d| d.is_supported())
    }

    /// The concrete level to run: `Auto` becomes [`default_dispatch`]; a level the CPU cannot
    /// run is an error.
    pub fn resolve(self) -> Result<Dispatch> {
        match self {
            Dispatch::Auto => Ok(default_dispatch()),
            d if d.is_supported() => Ok(d),
            d => Err(Error::param(
                "dispatch",
                d.name(),
                "this CPU does not support that instruction set",
            )),
        }
    }

    /// A short lower-case name: `auto`, `scalar`, `avx2`, `avx512`, `neon`.
    pub fn name(self) -> &'static str {
        match self {
            Dispatch::Auto => "auto",
            Dispatch::Scalar => "scalar",
            Dispatch::Avx2 => "avx2",
            Dispatch::Avx512 => "avx512",
            Dispatch::Neon => "neon",
        }
    }

    fn code(self) -> u8 {
        match self {
            Dispatch::Auto => 0,
            Dispatch::Scalar => 1,
            Dispatch::Avx2 => 2,
            Dispatch::Avx512 => 3,
            Dispatch::Neon => 4,
        }
    }

    fn from_code(code: u8) -> Option<Dispatch> {
        match code {
            0 => Some(Dispatch::Auto),
            1 => Some(Dispatch::Scalar),
            2 => Some(Dispatch::Avx2),
            3 => Some(Dispatch::Avx512),
            4 => Some(Dispatch::Neon),
            _ => None,
        }
    }
}

impl std::fmt::Display for Dispatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Dispatch {
    type Err = Error;
    fn from_str(s: &str) -> Result<Dispatch> {
        [
            Dispatch::Auto,
            Dispatch::Scalar,
            Dispatch::Avx2,
            Dispatch::Avx512,
            Dispatch::Neon,
        ]
        .into_iter()
        .find(|d| d.name().eq_ignore_ascii_case(s))
        .ok_or_else(|| Error::param("dispatch", s, "must be auto, scalar, avx2, avx512 or neon"))
    }
}

/// The process-wide level `Auto` stands for (0 = not set: detect).
static DEFAULT: AtomicU8 = AtomicU8::new(0);

/// The level [`Dispatch::Auto`] runs: the one set by [`set_default_dispatch`], else
/// [`Dispatch::detect`].
pub fn default_dispatch() -> Dispatch {
    match Dispatch::from_code(DEFAULT.load(Ordering::Relaxed)) {
        Some(Dispatch::Auto) | None => Dispatch::detect(),
        Some(d) => d,
    }
}

/// Makes [`Dispatch::Auto`] mean `dispatch` in this process (`Auto` restores detection), for
/// example `Dispatch::Scalar` to rule out the intrinsics. Errors when the CPU cannot run it.
pub fn set_default_dispatch(dispatch: Dispatch) -> Result<()> {
    if !dispatch.is_supported() {
        return Err(Error::param(
            "dispatch",
            dispatch.name(),
            "this CPU does not support that instruction set",
        ));
    }
    DEFAULT.store(dispatch.code(), Ordering::Relaxed);
    Ok(())
}

/// The number of `u64` words of a bitmask of `width` pixels.
#[inline]
pub(crate) fn words_for(width: usize) -> usize {
    width.div_ceil(64)
}

/// The bits of a last word that hold pixels of a `width`-pixel row (all ones when it is full).
#[inline]
fn tail_mask(width: usize) -> u64 {
    match width % 64 {
        0 => u64::MAX,
        r => (1u64 << r) - 1,
    }
}

/// Row kernels at a concrete level. `Auto` is treated as `Scalar` (resolve it first).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Kernels {
    level: Dispatch,
}

impl Kernels {
    /// Kernels for `dispatch` (resolved: `Auto` to the default, unsupported is an error).
    pub(crate) fn new(dispatch: Dispatch) -> Result<Kernels> {
        Ok(Kernels {
            level: dispatch.resolve()?,
        })
    }

    /// Kernels at the default level.
    pub(crate) fn auto() -> Kernels {
        Kernels {
            level: default_dispatch(),
        }
    }

    /// The concrete level.
    #[inline]
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    pub(crate) fn level(&self) -> Dispatch {
        self.level
    }

    /// Whether the level is [`Dispatch::Avx512`] (F, BW, VL, POPCNT, BMI1 guaranteed).
    #[inline]
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    pub(crate) fn is_avx512(&self) -> bool {
        self.level == Dispatch::Avx512
    }

    /// Sum and sum of squares of `row`.
    #[inline]
    pub(crate) fn sums(&self, row: &[u8]) -> (u64, u64) {
        match self.level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the level was checked to be supported by this CPU when it was resolved.
            Dispatch::Avx512 => unsafe { x86::sums_avx512(row) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            Dispatch::Avx2 => unsafe { x86::sums_avx2(row) },
            #[cfg(target_arch = "aarch64")]
            Dispatch::Neon => neon::sums(row),
            _ => scalar::sums(row),
        }
    }

    /// The sum of the grey levels of the pixels `x0..x1` of `row` (a run; `x0 < x1 <=
    /// row.len()`, else 0). It may read pixels of `row` outside the run
    /// (and mask them off), which spares the AVX2 level a scalar tail.
    #[inline]
    pub(crate) fn run_sum(&self, row: &[u8], x0: usize, x1: usize) -> u64 {
        let Some(px) = row.get(x0..x1) else {
            return 0;
        };
        match self.level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the level was checked to be supported by this CPU when it was resolved.
            Dispatch::Avx512 => unsafe { x86::sum_avx512(px) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above, and `x0 < x1 <= row.len()` (checked by the `get`) with
            // `row.len() >= 32`.
            Dispatch::Avx2 if row.len() >= 32 && x0 < x1 => unsafe {
                x86::run_sum_avx2(row, x0, x1)
            },
            #[cfg(target_arch = "aarch64")]
            Dispatch::Neon => neon::sum(px),
            _ => scalar::sum(px),
        }
    }

    /// The sum of the grey levels of the pixels `i` of `pixels` (at most 64) whose bit `i` of
    /// `bits` is set; bits past `pixels.len()` are ignored.
    #[inline]
    pub(crate) fn masked_sum(&self, pixels: &[u8], bits: u64) -> u64 {
        let n = pixels.len().min(64);
        let bits = if n == 64 {
            bits
        } else {
            bits & ((1u64 << n) - 1)
        };
        match self.level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the level was checked to be supported by this CPU when it was resolved,
            // and `bits` selects only bytes inside `pixels`.
            Dispatch::Avx512 => unsafe { x86::masked_sum_avx512(pixels, bits) },
            #[cfg(target_arch = "aarch64")]
            Dispatch::Neon => neon::masked_sum(pixels, bits),
            _ => scalar::masked_sum(pixels, bits),
        }
    }

    /// Appends the label rows of one band to `dst` in one pass over `segs`: the row of
    /// bitmask `top`, then (when `bottom` is given) the row of bitmask `bottom`, `width`
    /// pixels each. Pixel `x` of a row gets `label` where a segment `(x0, x1, label)` covers
    /// it (`x0 <= x < x1`) and bit `x` of the row's bitmask is set, 0 elsewhere (bits past a
    /// bitmask count as 0). The segments must be left to right without overlapping; a part
    /// of one that overlaps the one before, or lies past `width`, is ignored. Every pixel is
    /// written, zeros included, so the label buffer needs no clearing pass first; both rows
    /// share the segments, so each is read, clipped and broadcast once for both.
    #[inline]
    pub(crate) fn paint_band(
        &self,
        dst: &mut Vec<u32>,
        width: usize,
        top: &[u64],
        bottom: Option<&[u64]>,
        segs: &[(u32, u32, u32)],
    ) {
        match self.level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the level was checked to be supported by this CPU when it was resolved.
            Dispatch::Avx512 => unsafe { x86::paint_band_avx512(dst, width, top, bottom, segs) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            Dispatch::Avx2 => unsafe { x86::paint_band_avx2(dst, width, top, bottom, segs) },
            #[cfg(target_arch = "aarch64")]
            Dispatch::Neon => neon::paint_band(dst, width, top, bottom, segs),
            _ => scalar::paint_band(dst, width, top, bottom, segs),
        }
    }

    /// How many pixels of `row` are in `set`.
    #[inline]
    pub(crate) fn count(&self, row: &[u8], set: &IntensitySet) -> usize {
        let (lo, span, inside) = set.parts();
        let n = match self.level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the level was checked to be supported by this CPU when it was resolved.
            Dispatch::Avx512 => unsafe { x86::count_avx512(row, lo, span) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            Dispatch::Avx2 => unsafe { x86::count_avx2(row, lo, span) },
            #[cfg(target_arch = "aarch64")]
            Dispatch::Neon => neon::count(row, lo, span),
            _ => scalar::count(row, lo, span),
        };
        if inside { n } else { row.len() - n }
    }

    /// Writes the bitmask of the pixels of `row` in `set` into `words` (at least
    /// [`words_for`]`(row.len())` long; bits past the row are 0) and returns how many there are.
    #[inline]
    pub(crate) fn bits(&self, row: &[u8], set: &IntensitySet, words: &mut [u64]) -> usize {
        let (lo, span, inside) = set.parts();
        let words = &mut words[..words_for(row.len())];
        let n = match self.level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the level was checked to be supported by this CPU when it was resolved.
            Dispatch::Avx512 => unsafe { x86::bits_avx512(row, lo, span, words) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            Dispatch::Avx2 => unsafe { x86::bits_avx2(row, lo, span, words) },
            #[cfg(target_arch = "aarch64")]
            Dispatch::Neon => neon::bits(row, lo, span, words),
            _ => scalar::bits(row, lo, span, words),
        };
        if inside {
            n
        } else {
            invert(words, row.len());
            row.len() - n
        }
    }

    /// One read of `row` for two sets: returns the count of pixels in `count_set` and writes
    /// the bitmask of `bits_set` into `words` as [`Kernels::bits`] does, with its count.
    #[inline]
    pub(crate) fn count_and_bits(
        &self,
        row: &[u8],
        count_set: &IntensitySet,
        bits_set: &IntensitySet,
        words: &mut [u64],
    ) -> (usize, usize) {
        let (clo, cspan, cinside) = count_set.parts();
        let (blo, bspan, binside) = bits_set.parts();
        let words = &mut words[..words_for(row.len())];
        let (c, n) = match self.level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the level was checked to be supported by this CPU when it was resolved.
            Dispatch::Avx512 => unsafe {
                x86::count_and_bits_avx512(row, clo, cspan, blo, bspan, words)
            },
            #[cfg(target_arch = "x86_64")]
            Dispatch::Avx2 => {
                if let Ok(view) = GrayView::packed(row, row.len(), 1) {
                    let mut out = [(0, 0)];
                    // SAFETY: as above. This kernel applies `inside` itself.
                    unsafe {
                        x86::count_and_bits_rows_avx2(
                            view,
                            0..1,
                            count_set,
                            bits_set,
                            words,
                            &mut out,
                        )
                    };
                    return out[0];
                }
                (
                    scalar::count(row, clo, cspan),
                    scalar::bits(row, blo, bspan, words),
                )
            }
            #[cfg(target_arch = "aarch64")]
            Dispatch::Neon => neon::count_and_bits(row, clo, cspan, blo, bspan, words),
            _ => (
                scalar::count(row, clo, cspan),
                scalar::bits(row, blo, bspan, words),
            ),
        };
        let c = if cinside { c } else { row.len() - c };
        let n = if binside {
            n
        } else {
            invert(words, row.len());
            row.len() - n
        };
        (c, n)
    }
}

impl Kernels {
    /// [`Kernels::count_and_bits`] for the rows `rows` of `view`, top down: row `rows.start + i`
    /// gets words `nw * i .. nw * (i + 1)` of `words` (`nw` = [`words_for`] of the width) and
    /// `out[i]` = (count, bits). Rows past `words` or `out` are not scanned.
    pub(crate) fn count_and_bits_rows(
        &self,
        view: GrayView<'_>,
        rows: Range<usize>,
        count_set: &IntensitySet,
        bits_set: &IntensitySet,
        words: &mut [u64],
        out: &mut [(usize, usize)],
    ) {
        let nw = words_for(view.width()).max(1);
        match self.level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the level was checked to be supported by this CPU when it was resolved.
            Dispatch::Avx2 => unsafe {
                x86::count_and_bits_rows_avx2(view, rows, count_set, bits_set, words, out)
            },
            #[cfg(target_arch = "aarch64")]
            Dispatch::Neon => {
                neon::count_and_bits_rows(view, rows, count_set, bits_set, words, out)
            }
            _ => {
                for ((y, w), o) in rows.zip(words.chunks_exact_mut(nw)).zip(out.iter_mut()) {
                    *o = self.count_and_bits(view.row(y), count_set, bits_set, w);
                }
            }
        }
    }
}

/// The AVX2 sum of `row[x0..x1]`, for code compiled for AVX2 to inline.
///
/// # Safety
/// The CPU must support AVX2, and `x0 < x1 <= row.len()` with `row.len() >= 32`.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,popcnt,bmi1")]
pub(crate) unsafe fn run_sum_avx2(row: &[u8], x0: usize, x1: usize) -> u64 {
    // SAFETY: as required of the caller.
    unsafe { x86::run_sum_avx2(row, x0, x1) }
}

/// Complements a row bitmask, keeping the bits past the row at 0.
#[inline]
fn invert(words: &mut [u64], width: usize) {
    for w in words.iter_mut() {
        *w = !*w;
    }
    if let Some(last) = words.last_mut() {
        *last &= tail_mask(width);
    }
}

#[cfg(target_arch = "aarch64")]
mod neon;
#[cfg(target_arch = "x86_64")]
pub(crate) mod ymm;

/// The portable implementations: plain loops (which LLVM may vectorise for the build's
/// baseline target) and SWAR interval tests, 8 pixels per `u64`.
mod scalar {
    /// Sum and sum of squares.
    pub(super) fn sums(row: &[u8]) -> (u64, u64) {
        // u32 partial sums cannot overflow over chunks of 2^15 pixels (255^2 * 2^15 < 2^32).
        let mut sum = 0u64;
        let mut sum_sq = 0u64;
        for chunk in row.chunks(1 << 15) {
            let mut s = 0u32;
            let mut q = 0u32;
            for &p in chunk {
                let p = p as u32;
                s += p;
                q += p * p;
            }
            sum += s as u64;
            sum_sq += q as u64;
        }
        (sum, sum_sq)
    }

    /// The sum of the bytes.
    pub(super) fn sum(pixels: &[u8]) -> u64 {
        if pixels.len() <= 16 {
            return pixels.iter().map(|&p| p as u64).sum();
        }
        // u32 partial sums cannot overflow over chunks of 2^24 pixels.
        pixels
            .chunks(1 << 24)
            .map(|c| c.iter().map(|&p| p as u32).sum::<u32>() as u64)
            .sum()
    }

    /// The sum of the bytes selected by `bits` (bit `i` for byte `i`; none past the slice).
    pub(super) fn masked_sum(pixels: &[u8], bits: u64) -> u64 {
        if bits.count_ones() <= 8 {
            let mut m = bits;
            let mut s = 0u64;
            while m != 0 {
                s += pixels
                    .get(m.trailing_zeros() as usize)
                    .map_or(0, |&p| p as u64);
                m &= m - 1;
            }
            return s;
        }
        let mut s = 0u32;
        for (i, &p) in pixels.iter().take(64).enumerate() {
            s += (p as u32) & 0u32.wrapping_sub(((bits >> i) & 1) as u32);
        }
        s as u64
    }

    /// [`super::Kernels::paint_band`], pixel by pixel: the band's rows zeroed, then each
    /// segment's columns of both rows written in one pass.
    pub(super) fn paint_band(
        dst: &mut Vec<u32>,
        width: usize,
        top: &[u64],
        bottom: Option<&[u64]>,
        segs: &[(u32, u32, u32)],
    ) {
        let start = dst.len();
        let rows = if bottom.is_some() { 2 } else { 1 };
        dst.resize(start + rows * width, 0);
        let Some(band) = dst.get_mut(start..) else {
            return;
        };
        let (top_row, bottom_row) = band.split_at_mut(width);
        let bit = |bits: &[u64], x: usize| bits.get(x / 64).map_or(0, |&m| (m >> (x % 64)) & 1);
        let mut x = 0;
        for &(x0, x1, label) in segs {
            let (x0, x1) = ((x0 as usize).max(x), (x1 as usize).min(width));
            if x0 >= x1 {
                continue;
            }
            for c in x0..x1 {
                if let Some(p) = top_row.get_mut(c) {
                    *p = label & 0u32.wrapping_sub(bit(top, c) as u32);
                }
                if let (Some(p), Some(b)) = (bottom_row.get_mut(c), bottom) {
                    *p = label & 0u32.wrapping_sub(bit(b, c) as u32);
                }
            }
            x = x1;
        }
    }

    /// Eight pixels per `u64` (SWAR): the interval test `p - lo > span` (wrapping) of each
    /// byte as its top bit, without carries between bytes.
    #[derive(Clone, Copy)]
    struct Swar {
        lo: u64,
        c: u64,
        wide: bool,
    }

    const H: u64 = 0x8080_8080_8080_8080;
    const L7: u64 = 0x7F7F_7F7F_7F7F_7F7F;
    const ONES: u64 = 0x0101_0101_0101_0101;

    impl Swar {
        fn new(lo: u8, span: u8) -> Swar {
            let wide = span >= 128;
            let c = if wide { 255 - span } else { 127 - span };
            Swar {
                lo: lo as u64 * ONES,
                c: c as u64 * ONES,
                wide,
            }
        }

        /// The top bit of byte `i` set where byte `i` of `x` is outside the interval.
        #[inline(always)]
        fn outside(&self, x: u64) -> u64 {
            // d = x - lo in every byte (Hacker's Delight 2-18: no borrow crosses a byte).
            let d = ((x | H).wrapping_sub(self.lo & L7)) ^ ((x ^ !self.lo) & H);
            // span <= 127: d > span iff d >= 128 or (d & 127) + (127 - span) >= 128;
            // span >= 128: iff d >= 128 and (d & 127) + (255 - span) >= 128. No byte overflows.
            let t = (d & L7) + self.c;
            if self.wide { d & t & H } else { (d | t) & H }
        }
    }

    /// The first 8 bytes of `c` as a little-endian word (zeros past its end).
    #[inline(always)]
    fn load8(c: &[u8]) -> u64 {
        match c.first_chunk::<8>() {
            Some(b) => u64::from_le_bytes(*b),
            None => {
                let mut b = [0u8; 8];
                b[..c.len()].copy_from_slice(c);
                u64::from_le_bytes(b)
            }
        }
    }

    /// The top bits of the bytes of `o` (only top bits set) as 8 bits, byte `i` to bit `i`.
    #[inline(always)]
    fn movemask8(o: u64) -> u64 {
        ((o >> 7).wrapping_mul(0x0102_0408_1020_4080)) >> 56
    }

    /// Pixels with `p - lo <= span` (wrapping).
    pub(super) fn count(row: &[u8], lo: u8, span: u8) -> usize {
        let t = Swar::new(lo, span);
        let mut outside = 0usize;
        let tail = row.chunks_exact(8).remainder();
        // Byte counters take at most 255 words of 8 pixels between flushes.
        let body = &row[..row.len() - tail.len()];
        for block in body.chunks(8 * 255) {
            let mut acc = 0u64;
            for c in block.chunks_exact(8) {
                acc += t.outside(load8(c)) >> 7;
            }
            outside += sum_bytes(acc);
        }
        let mut acc = 0u64;
        if !tail.is_empty() {
            acc += (t.outside(load8(tail)) & ((1u64 << (8 * tail.len())) - 1)) >> 7;
        }
        row.len() - outside - sum_bytes(acc)
    }

    /// The sum of the eight bytes of `acc`.
    #[inline(always)]
    fn sum_bytes(acc: u64) -> usize {
        // 16-bit sums of byte pairs cannot overflow.
        let pairs = (acc & 0x00FF_00FF_00FF_00FF) + ((acc >> 8) & 0x00FF_00FF_00FF_00FF);
        (pairs.wrapping_mul(0x0001_0001_0001_0001) >> 48) as usize
    }

    /// Bitmask of the pixels with `p - lo <= span`; returns their count.
    pub(super) fn bits(row: &[u8], lo: u8, span: u8, words: &mut [u64]) -> usize {
        let t = Swar::new(lo, span);
        let mut n = 0usize;
        let full = row.chunks_exact(64);
        let tail = full.remainder();
        let nfull = row.len() / 64;
        for (word, chunk) in words.iter_mut().zip(full) {
            let mut m = 0u64;
            for (i, c) in chunk.chunks_exact(8).enumerate() {
                m |= movemask8(t.outside(load8(c))) << (8 * i);
            }
            let m = !m;
            *word = m;
            n += m.count_ones() as usize;
        }
        if let Some(word) = words.get_mut(nfull).filter(|_| !tail.is_empty()) {
            let mut m = 0u64;
            for (i, c) in tail.chunks(8).enumerate() {
                m |= movemask8(t.outside(load8(c))) << (8 * i);
            }
            let m = !m & super::tail_mask(tail.len());
            *word = m;
            n += m.count_ones() as usize;
        }
        n
    }
}

// The AVX-512 intrinsics are stable from Rust 1.89: the crate needs 1.89 or newer (the
// workspace's `rust-version` says 1.85; the toolchain in use is 1.95).
#[cfg(target_arch = "x86_64")]
mod x86 {
    //! AVX2 and AVX-512 kernels. Each is `unsafe` only because it needs its target features
    //! (and [`paint_band_avx2`] sets the length of the label rows it wrote in full); loads
    //! stay inside the slices (full chunks, then a masked or scalar tail).
    use super::{scalar, words_for};
    use crate::frame::GrayView;
    use crate::ground::IntensitySet;
    use std::arch::x86_64::*;
    use std::mem::MaybeUninit;
    use std::ops::Range;

    /// Rows are summed in blocks short enough for 32-bit lanes of squares not to overflow.
    const SQ_BLOCK: usize = 1 << 16;

    /// Adds the sum (64-bit lanes) and the squares (32-bit lanes) of 64 pixels.
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw")]
    fn acc512(v: __m512i, s: &mut __m512i, q: &mut __m512i) {
        let zero = _mm512_setzero_si512();
        *s = _mm512_add_epi64(*s, _mm512_sad_epu8(v, zero));
        let lo = _mm512_unpacklo_epi8(v, zero);
        let hi = _mm512_unpackhi_epi8(v, zero);
        *q = _mm512_add_epi32(*q, _mm512_madd_epi16(lo, lo));
        *q = _mm512_add_epi32(*q, _mm512_madd_epi16(hi, hi));
    }

    #[target_feature(enable = "avx512f,avx512bw,popcnt,bmi1")]
    pub(super) unsafe fn sums_avx512(row: &[u8]) -> (u64, u64) {
        let mut sum = 0u64;
        let mut sum_sq = 0u64;
        for block in row.chunks(SQ_BLOCK) {
            let mut s = _mm512_setzero_si512();
            // Each 32-bit lane gains at most 4 * 255^2 per 64 pixels: < 2^31 over a block.
            let mut q = _mm512_setzero_si512();
            let chunks = block.chunks_exact(64);
            let tail = chunks.remainder();
            for c in chunks {
                // SAFETY: `c` is 64 readable bytes.
                acc512(
                    unsafe { _mm512_loadu_si512(c.as_ptr().cast()) },
                    &mut s,
                    &mut q,
                );
            }
            if !tail.is_empty() {
                let k = (1u64 << tail.len()) - 1;
                // SAFETY: the masked load reads only the `tail.len()` bytes of `tail`.
                acc512(
                    unsafe { _mm512_maskz_loadu_epi8(k, tail.as_ptr().cast()) },
                    &mut s,
                    &mut q,
                );
            }
            sum += _mm512_reduce_add_epi64(s) as u64;
            let q_lo = _mm512_cvtepu32_epi64(_mm512_castsi512_si256(q));
            let q_hi = _mm512_cvtepu32_epi64(_mm512_extracti64x4_epi64::<1>(q));
            sum_sq += _mm512_reduce_add_epi64(_mm512_add_epi64(q_lo, q_hi)) as u64;
        }
        (sum, sum_sq)
    }

    #[target_feature(enable = "avx2,popcnt,bmi1")]
    pub(super) unsafe fn sums_avx2(row: &[u8]) -> (u64, u64) {
        let zero = _mm256_setzero_si256();
        let mut sum = 0u64;
        let mut sum_sq = 0u64;
        for block in row.chunks(SQ_BLOCK) {
            let mut s = _mm256_setzero_si256();
            let mut q = _mm256_setzero_si256();
            let chunks = block.chunks_exact(32);
            let tail = chunks.remainder();
            for c in chunks {
                // SAFETY: `c` is 32 readable bytes.
                let v = unsafe { _mm256_loadu_si256(c.as_ptr().cast()) };
                s = _mm256_add_epi64(s, _mm256_sad_epu8(v, zero));
                let lo = _mm256_unpacklo_epi8(v, zero);
                let hi = _mm256_unpackhi_epi8(v, zero);
                q = _mm256_add_epi32(q, _mm256_madd_epi16(lo, lo));
                q = _mm256_add_epi32(q, _mm256_madd_epi16(hi, hi));
            }
            let mut lanes = [0u64; 4];
            // SAFETY: `lanes` is 32 writable bytes.
            unsafe { _mm256_storeu_si256(lanes.as_mut_ptr().cast(), s) };
            sum += lanes.iter().sum::<u64>();
            let mut qs = [0u32; 8];
            // SAFETY: `qs` is 32 writable bytes.
            unsafe { _mm256_storeu_si256(qs.as_mut_ptr().cast(), q) };
            sum_sq += qs.iter().map(|&v| v as u64).sum::<u64>();
            let (ts, tq) = scalar::sums(tail);
            sum += ts;
            sum_sq += tq;
        }
        (sum, sum_sq)
    }

    #[target_feature(enable = "avx512f,avx512bw,avx512vl,popcnt,bmi1")]
    pub(super) unsafe fn sum_avx512(pixels: &[u8]) -> u64 {
        if pixels.len() <= 16 {
            // Short runs (the common case): one masked 128-bit load and one SAD.
            let k = (1u32 << pixels.len()).wrapping_sub(1) as u16;
            let k = if pixels.len() == 16 { u16::MAX } else { k };
            // SAFETY: the masked load reads only the `pixels.len()` bytes of `pixels`.
            let v = unsafe { _mm_maskz_loadu_epi8(k, pixels.as_ptr().cast()) };
            let s = _mm_sad_epu8(v, _mm_setzero_si128());
            return (_mm_cvtsi128_si64(s) as u64) + (_mm_extract_epi64::<1>(s) as u64);
        }
        let zero = _mm512_setzero_si512();
        let mut s = zero;
        let chunks = pixels.chunks_exact(64);
        let tail = chunks.remainder();
        for c in chunks {
            // SAFETY: `c` is 64 readable bytes.
            let v = unsafe { _mm512_loadu_si512(c.as_ptr().cast()) };
            s = _mm512_add_epi64(s, _mm512_sad_epu8(v, zero));
        }
        if !tail.is_empty() {
            let (v, _) = load_tail512(tail);
            s = _mm512_add_epi64(s, _mm512_sad_epu8(v, zero));
        }
        // The eight 64-bit lanes, folded 512 -> 256 -> 128 -> 64 bits.
        let s4 = _mm256_add_epi64(_mm512_castsi512_si256(s), _mm512_extracti64x4_epi64::<1>(s));
        let s2 = _mm_add_epi64(
            _mm256_castsi256_si128(s4),
            _mm256_extracti128_si256::<1>(s4),
        );
        (_mm_cvtsi128_si64(s2) as u64).wrapping_add(_mm_extract_epi64::<1>(s2) as u64)
    }

    /// Requires `x0 < x1 <= dst.len()` and `x1 <= 64 * bits.len()`.
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,popcnt,bmi1")]
    pub(super) unsafe fn paint_avx512(
        dst: &mut [u32],
        bits: &[u64],
        x0: usize,
        x1: usize,
        label: u32,
    ) {
        let v = _mm512_set1_epi32(label as i32);
        // Aligned blocks of 16 columns; lanes outside x0..x1 or unset are masked off.
        for b in x0 / 16..=(x1 - 1) / 16 {
            let base = b * 16;
            let lo = if base < x0 {
                u16::MAX << (x0 - base)
            } else {
                u16::MAX
            };
            let hi = if x1 - base < 16 {
                (1u16 << (x1 - base)) - 1
            } else {
                u16::MAX
            };
            let word = bits.get(b / 4).copied().unwrap_or(0);
            let set = (word >> ((b % 4) * 16)) as u16;
            let lanes = _mm512_maskz_mov_epi32(set, v);
            // SAFETY: `base <= x1 - 1 < dst.len()`, so the pointer is inside `dst`, and only
            // the lanes of `lo & hi` (columns in x0..x1, all < dst.len()) are written.
            unsafe { _mm512_mask_storeu_epi32(dst.as_mut_ptr().add(base).cast(), lo & hi, lanes) };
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

    /// Eight lanes of `label` or 0: lane `i` is `label` where bit `i` of `b` ANDed with
    /// `sel` (one bit per lane) is set.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn lanes8(b: __m256i, sel: __m256i, label: __m256i) -> [u32; 8] {
        let on = _mm256_cmpeq_epi32(_mm256_and_si256(b, sel), sel);
        // SAFETY: `__m256i` and `[u32; 8]` are both 32 plain bytes; every pattern is valid.
        unsafe { std::mem::transmute::<__m256i, [u32; 8]>(_mm256_and_si256(on, label)) }
    }

    /// [`super::Kernels::paint_band`] with the masked label fills of [`paint_avx512`], both
    /// rows of each segment in turn, over the band's rows first zeroed in cache.
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,popcnt,bmi1")]
    pub(super) unsafe fn paint_band_avx512(
        dst: &mut Vec<u32>,
        width: usize,
        top: &[u64],
        bottom: Option<&[u64]>,
        segs: &[(u32, u32, u32)],
    ) {
        let start = dst.len();
        let rows = if bottom.is_some() { 2 } else { 1 };
        dst.resize(start + rows * width, 0);
        let Some(band) = dst.get_mut(start..) else {
            return;
        };
        let (top_row, bottom_row) = band.split_at_mut(width);
        let bottom = bottom.unwrap_or(&[]);
        let (top_max, bottom_max) = (width.min(top.len() * 64), width.min(bottom.len() * 64));
        let mut x = 0;
        for &(x0, x1, label) in segs {
            let (x0, x1) = ((x0 as usize).max(x), (x1 as usize).min(width));
            if x0 >= x1 {
                continue;
            }
            if x0 < x1.min(top_max) {
                // SAFETY: AVX-512 F, BW, VL are enabled here; `x0 < x1 <= width =
                // top_row.len()` and `x1 <= 64 * top.len()`.
                unsafe { paint_avx512(top_row, top, x0, x1.min(top_max), label) };
            }
            if x0 < x1.min(bottom_max) {
                // SAFETY: as above, with `bottom_row.len() = width` (the bottom row exists
                // when `bottom` is not empty) and `x1 <= 64 * bottom.len()`.
                unsafe { paint_avx512(bottom_row, bottom, x0, x1.min(bottom_max), label) };
            }
            x = x1;
        }
    }

    /// Eight lanes of `label` or 0 from the bits `b` of eight columns (bit `i` for lane `i`).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn lanes8_of(b: u32, sel: __m256i, label: __m256i) -> [u32; 8] {
        lanes8(_mm256_set1_epi32(b as i32), sel, label)
    }

    /// [`super::Kernels::paint_band`] eight pixels per store, both rows of a segment in one
    /// pass, into the spare capacity of `dst` (no zeroing pass first): each segment is
    /// painted from its first column in blocks of eight of both rows, the lanes from the
    /// segment's end on masked to 0 (a later segment paints over them: the segments come left
    /// to right), whole blocks of 32 inside a long segment, under eight columns from the row's
    /// end pixel by pixel; the columns no block reached are filled with zeros.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn paint_band_avx2(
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
        let sel0 = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        let sel = [
            sel0,
            _mm256_slli_epi32::<8>(sel0),
            _mm256_slli_epi32::<16>(sel0),
            _mm256_slli_epi32::<24>(sel0),
        ];
        let put = |row: &mut [MaybeUninit<u32>], c: usize, lanes: [u32; 8]| {
            if let Some(d) = row.get_mut(c..c + 8) {
                d.copy_from_slice(&lanes.map(MaybeUninit::new));
            }
        };
        let zeros = |row: &mut [MaybeUninit<u32>], from: usize, to: usize| {
            if let Some(d) = row.get_mut(from..to) {
                d.fill(MaybeUninit::new(0));
            }
        };
        // Columns `..done` of both rows are written; every write below starts at or before
        // `done`, so the written columns stay one prefix of the row.
        let mut done = 0;
        let mut x = 0;
        for &(x0, x1, label) in segs {
            let (x0, x1) = ((x0 as usize).max(x), (x1 as usize).min(width));
            if x0 >= x1 {
                continue;
            }
            // A short gap before the segment is painted with it, its bits masked off; a long
            // one is zeros. (`x0 - c < 32` from here on.)
            let mut c = x0.min(done);
            if x0 >= done + 32 {
                zeros(top_row, done, x0);
                zeros(bottom_row, done, x0);
                c = x0;
            }
            let from =
                |bits: &[u64], c: usize| bits32(bits, c) & (u32::MAX << (x0.saturating_sub(c)));
            let v = _mm256_set1_epi32(label as i32);
            // Whole blocks of 32 columns inside the segment.
            while c + 32 <= x1 {
                let (bt, bb) = (
                    _mm256_set1_epi32(from(top, c) as i32),
                    _mm256_set1_epi32(from(bottom, c) as i32),
                );
                for (i, &s) in sel.iter().enumerate() {
                    put(top_row, c + 8 * i, lanes8(bt, s, v));
                    put(bottom_row, c + 8 * i, lanes8(bb, s, v));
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
                put(top_row, c, lanes8_of(from(top, c) & keep, sel0, v));
                put(bottom_row, c, lanes8_of(from(bottom, c) & keep, sel0, v));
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
        // SAFETY: `n <= dst.capacity() - start` (reserved above), and every column `..width`
        // of each of the band's rows (`..n` of the spare capacity) was written: the writes
        // cover `..done` with no hole (each segment's start the gap was zeroed or `done`),
        // every block and the tail end at most at `width` (so no write was dropped), and the
        // zeros cover `done..width`.
        unsafe { dst.set_len(start + n) };
    }

    /// `bits` must select only bytes inside `pixels` (the masked load reads no others).
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,popcnt,bmi1")]
    pub(super) unsafe fn masked_sum_avx512(pixels: &[u8], bits: u64) -> u64 {
        // SAFETY: the masked load reads only the bytes selected by `bits`, all in `pixels`.
        let v = unsafe { _mm512_maskz_loadu_epi8(bits, pixels.as_ptr().cast()) };
        let s = _mm512_sad_epu8(v, _mm512_setzero_si512());
        _mm512_reduce_add_epi64(s) as u64
    }

    /// The AVX-512 interval test of 64 pixels: bit `i` set when `v[i] - lo <= span`.
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw")]
    fn test512(v: __m512i, lo: __m512i, span: __m512i) -> u64 {
        _mm512_cmple_epu8_mask(_mm512_sub_epi8(v, lo), span)
    }

    /// The AVX2 interval test of 32 pixels.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn test256(v: __m256i, lo: __m256i, span: __m256i) -> u32 {
        let d = _mm256_sub_epi8(v, lo);
        _mm256_movemask_epi8(_mm256_cmpeq_epi8(_mm256_min_epu8(d, span), d)) as u32
    }

    /// Loads the (up to 64) bytes of `tail` with the rest zeroed, and the mask of its bytes.
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw")]
    fn load_tail512(tail: &[u8]) -> (__m512i, u64) {
        let k = if tail.len() >= 64 {
            u64::MAX
        } else {
            (1u64 << tail.len()) - 1
        };
        // SAFETY: the masked load reads only the bytes of `tail` (at most 64).
        (
            unsafe { _mm512_maskz_loadu_epi8(k, tail.as_ptr().cast()) },
            k,
        )
    }

    #[target_feature(enable = "avx512f,avx512bw,popcnt,bmi1")]
    pub(super) unsafe fn count_avx512(row: &[u8], lo: u8, span: u8) -> usize {
        let (vlo, vspan) = (_mm512_set1_epi8(lo as i8), _mm512_set1_epi8(span as i8));
        let chunks = row.chunks_exact(64);
        let tail = chunks.remainder();
        let mut n = 0usize;
        for c in chunks {
            // SAFETY: `c` is 64 readable bytes.
            let v = unsafe { _mm512_loadu_si512(c.as_ptr().cast()) };
            n += test512(v, vlo, vspan).count_ones() as usize;
        }
        if !tail.is_empty() {
            let (v, k) = load_tail512(tail);
            n += (test512(v, vlo, vspan) & k).count_ones() as usize;
        }
        n
    }

    #[target_feature(enable = "avx512f,avx512bw,popcnt,bmi1")]
    pub(super) unsafe fn bits_avx512(row: &[u8], lo: u8, span: u8, words: &mut [u64]) -> usize {
        let (vlo, vspan) = (_mm512_set1_epi8(lo as i8), _mm512_set1_epi8(span as i8));
        let mut n = 0usize;
        for (word, c) in words.iter_mut().zip(row.chunks(64)) {
            let m = if c.len() == 64 {
                // SAFETY: `c` is 64 readable bytes.
                test512(unsafe { _mm512_loadu_si512(c.as_ptr().cast()) }, vlo, vspan)
            } else {
                let (v, k) = load_tail512(c);
                test512(v, vlo, vspan) & k
            };
            *word = m;
            n += m.count_ones() as usize;
        }
        n
    }

    #[target_feature(enable = "avx512f,avx512bw,popcnt,bmi1")]
    pub(super) unsafe fn count_and_bits_avx512(
        row: &[u8],
        clo: u8,
        cspan: u8,
        blo: u8,
        bspan: u8,
        words: &mut [u64],
    ) -> (usize, usize) {
        let (vclo, vcspan) = (_mm512_set1_epi8(clo as i8), _mm512_set1_epi8(cspan as i8));
        let (vblo, vbspan) = (_mm512_set1_epi8(blo as i8), _mm512_set1_epi8(bspan as i8));
        let (mut c, mut n) = (0u64, 0u64);
        let chunks = row.chunks_exact(64);
        let tail = chunks.remainder();
        let full = row.len() / 64;
        for (word, chunk) in words.iter_mut().zip(chunks) {
            // SAFETY: `chunk` is 64 readable bytes.
            let v = unsafe { _mm512_loadu_si512(chunk.as_ptr().cast()) };
            c += test512(v, vclo, vcspan).count_ones() as u64;
            let m = test512(v, vblo, vbspan);
            *word = m;
            n += m.count_ones() as u64;
        }
        if let Some(word) = words.get_mut(full).filter(|_| !tail.is_empty()) {
            let (v, k) = load_tail512(tail);
            c += (test512(v, vclo, vcspan) & k).count_ones() as u64;
            let m = test512(v, vblo, vbspan) & k;
            *word = m;
            n += m.count_ones() as u64;
        }
        (c as usize, n as usize)
    }

    #[target_feature(enable = "avx2,popcnt,bmi1")]
    pub(super) unsafe fn count_avx2(row: &[u8], lo: u8, span: u8) -> usize {
        let (vlo, vspan) = (_mm256_set1_epi8(lo as i8), _mm256_set1_epi8(span as i8));
        let chunks = row.chunks_exact(32);
        let tail = chunks.remainder();
        let mut n = 0usize;
        for c in chunks {
            // SAFETY: `c` is 32 readable bytes.
            let v = unsafe { _mm256_loadu_si256(c.as_ptr().cast()) };
            n += test256(v, vlo, vspan).count_ones() as usize;
        }
        n + scalar::count(tail, lo, span)
    }

    /// The bitmask word of up to 64 pixels `c`, 32 at a time, with a scalar tail.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn word256(c: &[u8], vlo: __m256i, vspan: __m256i, lo: u8, span: u8) -> u64 {
        let mut m = 0u64;
        let halves = c.chunks_exact(32);
        let tail = halves.remainder();
        let mut shift = 0;
        for h in halves {
            // SAFETY: `h` is 32 readable bytes.
            let v = unsafe { _mm256_loadu_si256(h.as_ptr().cast()) };
            m |= (test256(v, vlo, vspan) as u64) << shift;
            shift += 32;
        }
        for (i, &p) in tail.iter().enumerate() {
            m |= ((p.wrapping_sub(lo) <= span) as u64) << (shift + i);
        }
        m
    }

    #[target_feature(enable = "avx2,popcnt,bmi1")]
    pub(super) unsafe fn bits_avx2(row: &[u8], lo: u8, span: u8, words: &mut [u64]) -> usize {
        let (vlo, vspan) = (_mm256_set1_epi8(lo as i8), _mm256_set1_epi8(span as i8));
        let mut n = 0usize;
        for (word, c) in words.iter_mut().zip(row.chunks(64)) {
            let m = word256(c, vlo, vspan, lo, span);
            *word = m;
            n += m.count_ones() as usize;
        }
        n
    }

    /// The constants of the signed-compare form of an interval test: with `bias = lo ^ 0x80`
    /// and `thr = span ^ 0x80`, `(v - bias) > thr` (signed bytes) holds exactly where
    /// `v - lo > span` (wrapping, unsigned): the pixel is outside the interval.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn outside_consts(set: &IntensitySet) -> (__m256i, __m256i) {
        let (lo, span, _) = set.parts();
        (
            _mm256_set1_epi8((lo ^ 0x80) as i8),
            _mm256_set1_epi8((span ^ 0x80) as i8),
        )
    }

    /// 0xFF in the bytes of `v` outside the interval of [`outside_consts`]: two instructions.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn outside256(v: __m256i, bias: __m256i, thr: __m256i) -> __m256i {
        _mm256_cmpgt_epi8(_mm256_sub_epi8(v, bias), thr)
    }

    /// The sum of the four 64-bit lanes of `v`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn hsum64(v: __m256i) -> u64 {
        let s2 = _mm_add_epi64(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v));
        (_mm_cvtsi128_si64(s2) as u64).wrapping_add(_mm_extract_epi64::<1>(s2) as u64)
    }

    /// Frames of at least this many pixels (512 KiB: more than half of an L2) prefetch the
    /// block of rows above while they test a block.
    const PREFETCH_PIXELS: usize = 1 << 19;

    /// Full 64-pixel words between two flushes of the byte counters (2 per word and lane:
    /// at most 254 < 256).
    const COUNT_FLUSH: usize = 127;

    /// The one-sided form of an interval test, for bitmasks: the top bit of
    /// [`high256`]`::<SUB, ADDS>(v, lo, k)` is set exactly where `v - lo > span` (wrapping).
    /// `d = v - lo` (skipped when `lo == 0`: `SUB` false), then `d > span` is the top bit of
    /// `d + (127 - span)` saturated when `span <= 127` (`ADDS`), else of `d - (span - 127)`
    /// saturated. One instruction (two with the subtraction) and no compare.
    fn high_consts(set: &IntensitySet) -> (bool, bool, i8, i8) {
        let (lo, span, _) = set.parts();
        let adds = span <= 127;
        let k = if adds { 127 - span } else { span - 127 };
        (lo != 0, adds, lo as i8, k as i8)
    }

    /// See [`high_consts`].
    #[inline]
    #[target_feature(enable = "avx2")]
    fn high256<const SUB: bool, const ADDS: bool>(v: __m256i, lo: __m256i, k: __m256i) -> __m256i {
        let d = if SUB { _mm256_sub_epi8(v, lo) } else { v };
        if ADDS {
            _mm256_adds_epu8(d, k)
        } else {
            _mm256_subs_epu8(d, k)
        }
    }

    /// One read of `row` for two sets (see [`super::Kernels::count_and_bits`]), `inside`
    /// applied: per 32 pixels one load, the count test in two instructions with the count
    /// kept in byte lanes (flushed by a SAD), the bitmask test in one or two and a
    /// `movemask`. The tail of a row of at least 32 pixels is read by loads that end at the
    /// row's end (the pixels already counted are shifted out of the masks).
    /// [`super::Kernels::count_and_bits_rows`]: the row loop compiled with the kernel inlined
    /// and the form of the bitmask test chosen once.
    #[target_feature(enable = "avx2,popcnt,bmi1")]
    pub(super) unsafe fn count_and_bits_rows_avx2(
        view: GrayView<'_>,
        rows: Range<usize>,
        count_set: &IntensitySet,
        bits_set: &IntensitySet,
        words: &mut [u64],
        out: &mut [(usize, usize)],
    ) {
        rows_with(view, rows, count_set, bits_set, words, out);
    }

    /// The tests of [`count_and_bits_rows_avx2`] as vectors: the count set's outside test
    /// ([`outside_consts`]), the bitmask set's top-bit test ([`high_consts`]) and what turns
    /// its bits and count into the set's.
    struct RowTests {
        cb: __m256i,
        ct: __m256i,
        lo: __m256i,
        k: __m256i,
        /// All ones when the bitmask set is its interval (the bits are complemented).
        flip: u64,
        /// Whether the count set is its interval.
        cinside: bool,
        count_set: IntensitySet,
        bits_set: IntensitySet,
    }

    /// Rows `rows` of `view` into consecutive runs of [`words_for`] words of `words`, and
    /// `out`.
    #[inline]
    #[target_feature(enable = "avx2,popcnt,bmi1")]
    fn rows_with(
        view: GrayView<'_>,
        rows: Range<usize>,
        count_set: &IntensitySet,
        bits_set: &IntensitySet,
        words: &mut [u64],
        out: &mut [(usize, usize)],
    ) {
        let (cb, ct) = outside_consts(count_set);
        let (sub, adds, lo, k) = high_consts(bits_set);
        let t = RowTests {
            cb,
            ct,
            lo: _mm256_set1_epi8(lo),
            k: _mm256_set1_epi8(k),
            flip: if bits_set.parts().2 { u64::MAX } else { 0 },
            cinside: count_set.parts().2,
            count_set: *count_set,
            bits_set: *bits_set,
        };
        // Prefetching the block above pays when the frame is larger than L2.
        if view.width() * view.height() >= PREFETCH_PIXELS {
            match (sub, adds) {
                (false, true) => rows_as::<false, true, true>(view, rows, &t, words, out),
                (false, false) => rows_as::<false, false, true>(view, rows, &t, words, out),
                (true, true) => rows_as::<true, true, true>(view, rows, &t, words, out),
                (true, false) => rows_as::<true, false, true>(view, rows, &t, words, out),
            }
        } else {
            match (sub, adds) {
                (false, true) => rows_as::<false, true, false>(view, rows, &t, words, out),
                (false, false) => rows_as::<false, false, false>(view, rows, &t, words, out),
                (true, true) => rows_as::<true, true, false>(view, rows, &t, words, out),
                (true, false) => rows_as::<true, false, false>(view, rows, &t, words, out),
            }
        }
    }

    /// [`rows_with`] for one form of the bitmask test, each row's kernel inline.
    #[target_feature(enable = "avx2,popcnt,bmi1")]
    fn rows_as<const SUB: bool, const ADDS: bool, const PREFETCH: bool>(
        view: GrayView<'_>,
        rows: Range<usize>,
        t: &RowTests,
        words: &mut [u64],
        out: &mut [(usize, usize)],
    ) {
        let zero = _mm256_setzero_si256();
        let len = view.width();
        let nw = words_for(len).max(1);
        let full = len / 64;
        let r = len - full * 64;
        let ahead = rows.len();
        for ((y, words), o) in rows.zip(words.chunks_exact_mut(nw)).zip(out.iter_mut()) {
            let row = view.row(y);
            // The same row of the block above, prefetched while this one is tested.
            let delta = match y.checked_sub(ahead).filter(|_| PREFETCH) {
                Some(a) => view.row(a).as_ptr() as isize - row.as_ptr() as isize,
                None => 0,
            };
            let (mut outside, mut n) = (0u64, 0u64);
            let mut j = 0;
            while j < full {
                let end = if full - j > COUNT_FLUSH {
                    j + COUNT_FLUSH
                } else {
                    full
                };
                let mut acc = zero;
                for (word, c) in words[j..end]
                    .iter_mut()
                    .zip(row[j * 64..end * 64].chunks_exact(64))
                {
                    // SAFETY: `c` is 64 readable bytes.
                    let (v0, v1) = unsafe {
                        (
                            _mm256_loadu_si256(c.as_ptr().cast()),
                            _mm256_loadu_si256(c.as_ptr().add(32).cast()),
                        )
                    };
                    if PREFETCH {
                        // A prefetch is only a hint: it reads nothing and cannot fault.
                        _mm_prefetch::<_MM_HINT_T0>(c.as_ptr().wrapping_offset(delta).cast());
                    }
                    acc = _mm256_sub_epi8(acc, outside256(v0, t.cb, t.ct));
                    acc = _mm256_sub_epi8(acc, outside256(v1, t.cb, t.ct));
                    let b0 = _mm256_movemask_epi8(high256::<SUB, ADDS>(v0, t.lo, t.k)) as u32;
                    let b1 = _mm256_movemask_epi8(high256::<SUB, ADDS>(v1, t.lo, t.k)) as u32;
                    let m = (b0 as u64 | ((b1 as u64) << 32)) ^ t.flip;
                    *word = m;
                    n += m.count_ones() as u64;
                }
                outside += hsum64(_mm256_sad_epu8(acc, zero));
                j = end;
            }
            if let Some(word) = words.get_mut(full).filter(|_| r > 0) {
                let (mut out_bits, mut oc) = (0u64, 0u64);
                if len >= 32 {
                    // Pieces of at most 32 pixels, each loaded as the 32 bytes that end with it.
                    let mut off = 0;
                    while off < r {
                        let take = (r - off).min(32);
                        let end = full * 64 + off + take;
                        // SAFETY: `32 <= end <= len`, so bytes `end - 32..end` are in `row`.
                        let v = unsafe { _mm256_loadu_si256(row.as_ptr().add(end - 32).cast()) };
                        let o = _mm256_movemask_epi8(outside256(v, t.cb, t.ct)) as u32;
                        oc += (o >> (32 - take)).count_ones() as u64;
                        let b = _mm256_movemask_epi8(high256::<SUB, ADDS>(v, t.lo, t.k)) as u32;
                        out_bits |= ((b >> (32 - take)) as u64) << off;
                        off += take;
                    }
                } else {
                    let (clo, cspan, _) = t.count_set.parts();
                    let (blo, bspan, _) = t.bits_set.parts();
                    for (i, &p) in row[full * 64..].iter().enumerate() {
                        oc += (p.wrapping_sub(clo) > cspan) as u64;
                        out_bits |= ((p.wrapping_sub(blo) > bspan) as u64) << i;
                    }
                }
                let m = (out_bits ^ t.flip) & super::tail_mask(len);
                *word = m;
                n += m.count_ones() as u64;
                outside += oc;
            }
            let outside = outside as usize;
            *o = (if t.cinside { len - outside } else { outside }, n as usize);
        }
    }

    /// 32 bytes of 0xFF, 32 of 0, 32 of 0xFF: 32-byte windows of it are lane masks.
    static EDGES: [u8; 96] = {
        let mut t = [0xFFu8; 96];
        let mut i = 32;
        while i < 64 {
            t[i] = 0;
            i += 1;
        }
        t
    };

    /// The sum of `row[x0..x1]`; requires `x0 < x1 <= row.len()` and `row.len() >= 32`. Full
    /// blocks of 32, then one load of the 32 bytes of `row` that cover the rest, masked.
    #[inline]
    #[target_feature(enable = "avx2,popcnt,bmi1")]
    pub(super) unsafe fn run_sum_avx2(row: &[u8], x0: usize, x1: usize) -> u64 {
        let zero = _mm256_setzero_si256();
        let mut s = zero;
        let mut p = x0;
        while p + 32 <= x1 {
            // SAFETY: `p + 32 <= x1 <= row.len()`.
            let v = unsafe { _mm256_loadu_si256(row.as_ptr().add(p).cast()) };
            s = _mm256_add_epi64(s, _mm256_sad_epu8(v, zero));
            p += 32;
        }
        if p < x1 {
            // `base + 32 <= row.len()`, `0 <= p - base < 32` and `0 < x1 - base <= 32`.
            let base = p.min(row.len() - 32);
            // SAFETY: bytes `base..base + 32` are in `row`; the windows of `EDGES` start at
            // `64 - (p - base)` (in 33..=64) and `32 - (x1 - base)` (in 0..32), both with
            // 32 bytes after them.
            let (v, from, below) = unsafe {
                (
                    _mm256_loadu_si256(row.as_ptr().add(base).cast()),
                    _mm256_loadu_si256(EDGES.as_ptr().add(64 - (p - base)).cast()),
                    _mm256_loadu_si256(EDGES.as_ptr().add(32 - (x1 - base)).cast()),
                )
            };
            let v = _mm256_and_si256(v, _mm256_and_si256(from, below));
            s = _mm256_add_epi64(s, _mm256_sad_epu8(v, zero));
        }
        hsum64(s)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    //! Every level's row kernels against per-pixel definitions, on the widths around the SIMD
    //! boundaries and the flush of the byte counters, and on the interval forms of each test.
    use super::{Dispatch, Kernels, words_for};
    use crate::frame::GrayView;
    use crate::ground::IntensitySet;

    /// A xorshift byte stream biased to the extremes (0, 127, 128, 255) and the set bounds: a
    /// quarter of it from `special` (also the NEON kernels' tests' input); plain xorshift bytes
    /// when `special` is empty.
    pub(super) fn bytes(n: usize, seed: u64, special: &[u8]) -> Vec<u8> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                match s % 4 {
                    0 if !special.is_empty() => special[(s >> 8) as usize % special.len()],
                    _ => (s >> 24) as u8,
                }
            })
            .collect()
    }

    /// `n` plain xorshift bytes from `seed`: the NEON conversion and denoiser tests' input.
    #[cfg(target_arch = "aarch64")]
    pub(crate) fn noise(n: usize, seed: u64) -> Vec<u8> {
        bytes(n, seed, &[])
    }

    /// Sets of every form: both senses, `lo` 0 or not, spans on both sides of 127.
    fn sets() -> Vec<IntensitySet> {
        let mut v = Vec::new();
        for &(lo, hi) in &[
            (0u8, 0u8),
            (0, 99),
            (0, 127),
            (0, 128),
            (0, 254),
            (0, 255),
            (1, 255),
            (37, 38),
            (100, 200),
            (128, 255),
            (255, 255),
            (5, 140),
        ] {
            let set = IntensitySet::between(|p| p >= lo as f64, |p| p <= hi as f64);
            v.push(set);
            v.push(set.complement());
        }
        v.push(IntensitySet::EMPTY);
        v.push(IntensitySet::EMPTY.complement());
        v
    }

    fn levels() -> Vec<Kernels> {
        Dispatch::available()
            .map(|d| Kernels::new(d).unwrap())
            .collect()
    }

    #[test]
    fn count_and_bits_rows_match_the_definition() {
        let sets = sets();
        let mut widths: Vec<usize> = (1..=130).collect();
        widths.extend([255, 256, 257, 8127, 8128, 8129, 8191, 8192, 8193, 16_300]);
        for (wi, &w) in widths.iter().enumerate() {
            let rows = 3;
            let stride = w + (wi % 5);
            let data = bytes(
                stride * rows,
                wi as u64,
                &[0, 1, 127, 128, 254, 255, 37, 99],
            );
            let view = GrayView::new(&data, w, rows, stride).unwrap();
            let nw = words_for(w);
            for (si, cset) in sets.iter().enumerate() {
                // Every bits set for a few count sets, every count set for a few bits sets.
                let bsets: Vec<&IntensitySet> = if w > 300 {
                    sets.iter().skip(si % 4).step_by(6).collect()
                } else if si % 7 == 0 {
                    sets.iter().collect()
                } else {
                    sets.iter().skip(si % 3).step_by(5).collect()
                };
                for bset in bsets {
                    let mut want_words = vec![0u64; nw * rows];
                    let mut want = Vec::new();
                    for y in 0..rows {
                        let row = view.row(y);
                        let c = row.iter().filter(|&&p| cset.contains(p)).count();
                        let mut n = 0;
                        for (x, &p) in row.iter().enumerate() {
                            if bset.contains(p) {
                                want_words[y * nw + x / 64] |= 1 << (x % 64);
                                n += 1;
                            }
                        }
                        want.push((c, n));
                    }
                    for k in levels() {
                        let mut words = vec![!0u64; nw * rows];
                        let mut out = vec![(7, 7); rows];
                        k.count_and_bits_rows(view, 0..rows, cset, bset, &mut words, &mut out);
                        assert_eq!(out, want, "{:?} w {w} {cset:?} {bset:?}", k.level());
                        assert_eq!(words, want_words, "{:?} w {w} {cset:?} {bset:?}", k.level());
                        let mut one = vec![!0u64; nw];
                        let got = k.count_and_bits(view.row(1), cset, bset, &mut one);
                        assert_eq!(got, want[1], "{:?} w {w}", k.level());
                        assert_eq!(one[..], want_words[nw..2 * nw], "{:?} w {w}", k.level());
                    }
                }
            }
        }
    }

    /// The label row of bitmask `bits` painted from `segs`, pixel by pixel from the
    /// definition of [`Kernels::paint_band`].
    fn painted(w: usize, bits: &[u64], segs: &[(u32, u32, u32)]) -> Vec<u32> {
        let mut want = vec![0u32; w];
        let mut done = 0usize;
        for &(x0, x1, label) in segs {
            let (x0, x1) = ((x0 as usize).max(done), (x1 as usize).min(w));
            if x0 >= x1 {
                continue;
            }
            for (x, v) in want.iter_mut().enumerate().take(x1).skip(x0) {
                let bit = bits.get(x / 64).map_or(0, |&m| (m >> (x % 64)) & 1);
                if bit == 1 {
                    *v = label;
                }
            }
            done = x1;
        }
        want
    }

    /// Bands of label rows painted from two bitmasks and segments, at every level, equal the
    /// definition row by row: widths around the 8- and 32-pixel blocks and the words (odd
    /// ones included), segments of every length (touching, apart by short and long gaps,
    /// overlapping, past the row, empty), labels with every bit pattern, bitmasks cut short,
    /// a band of one row (the last of an odd height), appended after an existing row that
    /// must stay untouched, over spare capacity holding stale values.
    #[test]
    fn paint_band_matches_the_definition() {
        let mut widths: Vec<usize> = (1..=80).collect();
        widths.extend([95, 96, 97, 127, 128, 129, 200, 641]);
        let word_rows = |n: usize, seed: u64| -> Vec<u64> {
            bytes(n * 8, seed, &[0, 255, 0x55, 0xAA])
                .chunks_exact(8)
                .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
                .collect()
        };
        for &w in &widths {
            let nw = words_for(w);
            for seed in 0..12u64 {
                let mut top = word_rows(nw, seed * 1000 + w as u64);
                let mut bottom = word_rows(nw, seed * 1000 + w as u64 + 555);
                match seed % 4 {
                    // A short bitmask: the missing columns count as 0.
                    0 => top.truncate(nw / 2),
                    1 => bottom.truncate(nw / 2),
                    _ => {}
                }
                // Segments cut at random points (some of them empty, overlapping or past the
                // row), with labels of every size.
                let cuts = bytes(24, seed + 7 * w as u64, &[0, 1, 255]);
                let mut segs = Vec::new();
                let mut x = 0usize;
                for (i, c) in cuts.chunks_exact(3).enumerate() {
                    let gap = (c[0] as usize) % (if seed % 2 == 0 { 4 } else { 70 });
                    let len = (c[1] as usize) % (if i % 2 == 0 { 9 } else { w + 40 });
                    let x0 = if c[2] % 7 == 0 {
                        x.saturating_sub(3)
                    } else {
                        x + gap
                    };
                    let label = match c[2] % 4 {
                        0 => u32::MAX,
                        1 => 1,
                        _ => (c[2] as u32) << (c[0] % 24) | 3,
                    };
                    segs.push((x0 as u32, (x0 + len) as u32, label));
                    x = x0 + len;
                }
                let (want_top, want_bottom) = (painted(w, &top, &segs), painted(w, &bottom, &segs));
                for k in levels() {
                    let at = format!("{:?} w {w} seed {seed}", k.level());
                    // Stale values in the spare capacity must all be overwritten.
                    let mut got = vec![7u32; 5 + 2 * w + 3];
                    got.truncate(5);
                    got.iter_mut().for_each(|p| *p = 9);
                    k.paint_band(&mut got, w, &top, Some(&bottom), &segs);
                    assert_eq!(got.len(), 5 + 2 * w, "{at}");
                    assert_eq!(got[..5], [9; 5], "{at}");
                    assert_eq!(got[5..5 + w], want_top[..], "{at} top");
                    assert_eq!(got[5 + w..], want_bottom[..], "{at} bottom");
                    // The last band of an odd height: one row only.
                    let mut one = vec![7u32; 2 * w];
                    one.clear();
                    k.paint_band(&mut one, w, &top, None, &segs);
                    assert_eq!(one, want_top, "{at} one row");
                    let mut none = Vec::new();
                    k.paint_band(&mut none, w, &top, Some(&bottom), &[]);
                    assert_eq!(none, vec![0; 2 * w], "{at} no segments");
                }
            }
        }
    }

    #[test]
    fn run_sums_match_the_definition() {
        for w in [1usize, 2, 31, 32, 33, 63, 64, 65, 100, 129] {
            let row = bytes(w, w as u64, &[0, 255]);
            for x0 in 0..w {
                for x1 in x0 + 1..=w {
                    let want: u64 = row[x0..x1].iter().map(|&p| p as u64).sum();
                    for k in levels() {
                        assert_eq!(
                            k.run_sum(&row, x0, x1),
                            want,
                            "{:?} {w} {x0}..{x1}",
                            k.level()
                        );
                    }
                }
            }
            for k in levels() {
                assert_eq!(k.run_sum(&row, 3, 2), 0);
                assert_eq!(k.run_sum(&row, 0, w + 1), 0);
            }
        }
    }
}
