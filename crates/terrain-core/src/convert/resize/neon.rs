//! NEON (Advanced SIMD) kernels of the area resize, for aarch64 (the [`Dispatch::Neon`] level).
//! NEON is in every aarch64 CPU, so the entry point is a safe function; the inner loads are
//! `unsafe` pointer reads whose bounds [`path`] checks once per call (their `# Safety`
//! sections). They read the plans of [`ResizeScratch`] as they are; the horizontal-first path
//! lays out the scratch's column and row weights as its own tables ([`HPlan`], made on first
//! use), reduced by the gcds of the sizes (no planner of the weights of its own).
//!
//! In order of preference:
//! - Equal sizes: the rows are copied (every weight is 1).
//! - Exact halving (`2 w x 2 h -> w x h`, any `w`): `vpaddlq_u8` adds the horizontal pairs of
//!   one row into 16-bit lanes, `vpadalq_u8` adds those of the other, and `vrshrn_n_u16::<2>`
//!   is `(a + b + c + d + 2) >> 2`, the rounding half up of [`super::resize_area`] (all four
//!   weights are equal); 16 outputs per step.
//! - Horizontal-first ([`HPlan`]: at most 5 taps an output, 16 outputs within 64 source
//!   bytes, at most 6 source rows an output row, byte column weights after the gcd; the mild
//!   ratios such as 320x240 or 640x480 to 200x150 and x0.37): each source row is reduced once,
//!   16 outputs per block, by one `vqtbl1q_u8`..`vqtbl4q_u8` gather per tap from a window of
//!   16 to 64 bytes and `vmull_u8`/`vmlal_u8` by that tap's byte weights (16-bit sums, or
//!   32-bit by `vaddw_u16` when `sw / gcd(sw, dw) > 257`), into a ring of rows; each output
//!   row then weights its source rows' sums (`vmlaq_n_u16`, or `vmlal_n_u16`/`vmlaq_n_u32`
//!   into 32 bits) and divides by `d = sw * sh / (gcd(sw, dw) gcd(sh, dh))`: a shift when `d`
//!   is a power of two, the 16-bit multiply-high and shift, an exact `f32` multiply, or the
//!   multiply-shift.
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
//! need 32-bit column sums) runs the portable loops.
//! Rows and blocks narrower than a step are copied into zero-padded blocks (the halving, the
//! 16-bit column sums) or repeat their last output (the taps), so every pixel goes through the
//! same arithmetic; a block that would pass the row's end is moved back to end at it.
//!
//! [`Dispatch::Neon`]: crate::simd::Dispatch::Neon

use super::{ResizeScratch, div_f32, div16, gcd, magic_divisor};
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
    /// Horizontal-first ([`HPlan`]).
    HFirst,
    None,
}

/// The path of `src_w x src_h -> dst_w x dst_h` with the scratch's tables (already made for
/// these sizes by `ResizeScratch::prepare`, and the horizontal-first plan by [`HPlan::update`]):
/// copies and halving, else horizontal-first where its plan applies, else [`vfirst_path`].
fn path(s: &ResizeScratch, sizes: (usize, usize, usize, usize)) -> Path {
    match vfirst_path(s, sizes) {
        p @ (Path::Copy | Path::Halve) => p,
        p if s.neon.applies(sizes) && (p == Path::None || s.neon.pays(sizes)) => Path::HFirst,
        p => p,
    }
}

/// The path of these sizes other than the horizontal-first one: copies, halving, the
/// vertical-first plans, or none.
fn vfirst_path(s: &ResizeScratch, (sw, sh, dw, dh): (usize, usize, usize, usize)) -> Path {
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
    let mut plan = std::mem::take(&mut scratch.neon);
    plan.update(scratch, sizes);
    scratch.neon = plan;
    resize_by(src, dst, scratch, path(scratch, sizes))
}

/// [`resize`] by the path `p`, which must be [`path`]'s or [`vfirst_path`]'s for these sizes.
fn resize_by(src: GrayView<'_>, dst: &mut GrayImage, scratch: &mut ResizeScratch, p: Path) -> bool {
    let sizes = (src.width(), src.height(), dst.width(), dst.height());
    match p {
        Path::HFirst => {
            // SAFETY: `path` checked that the plan is made for these sizes.
            unsafe { hfirst(src, dst, scratch) };
        }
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

/// The NEON horizontal-first plan (the mild ratios; built from the scratch's column spans and
/// weights, `x_first` and `x_weights`, and its row spans and weights): each source row is
/// reduced to `dw` sums by blocks of 16 outputs, each block a window of 16 to 64 bytes of the
/// row (`vqtbl1q_u8` .. `vqtbl4q_u8`) gathered once per tap (tap `t` of each of the 16
/// outputs) and multiplied by that tap's byte weights (`vmull_u8`, `vmlal_u8`); the weights
/// are the overlaps divided by `gcd(sw, dw)`, so a row sum is at most `255 * sx` with
/// `sx = sw / gcd(sw, dw)`: 16-bit sums when `sx <= 257`, else (`wide`) the 16-bit products
/// added into 32-bit sums (`vaddw_u16`). Each output row then adds up its source rows' sums
/// with the row weights divided by `gcd(sh, dh)` and divides by `d = sx * sy`
/// (`sy = sh / gcd(sh, dh)`; the rounding of the full divisor, as for the AVX2 `HFirst`), in
/// 16 bits when `255 d + d / 2 < 2^16` (`div16`), else in 32 bits by an exact `f32` multiply
/// (`div_f32`) or the multiply-shift (`magic_divisor`).
#[derive(Debug, Clone, Default)]
pub(super) struct HPlan {
    /// The sizes the plan was made for (`made`), and whether it applies to them (`ok`).
    sizes: (usize, usize, usize, usize),
    made: bool,
    ok: bool,
    /// Taps per output (1 to 5) and 16-byte registers per window (1 to 4).
    taps: usize,
    regs: usize,
    /// Per block of 16 outputs (`16 b .. 16 b + 16`): the window's first source column.
    bases: Vec<u32>,
    /// Per block, per tap `t`: 16 window indices (`0xFF`: none), then 16 byte weights, one
    /// per output of the block (0 past `dw` and for missing taps).
    tables: Vec<u8>,
    /// `dw` rounded up to 16: the length of a row of sums in the ring.
    stride: usize,
    /// Row sums over 16 bits (`sx > 257`): the ring in 32 bits.
    wide: bool,
    /// Rows in the ring: the most source rows an output row reads (1 to 6).
    rows: usize,
    /// The reduced row weights, indexed as the scratch's `y_weights`.
    y_weights: Vec<u16>,
    /// The divisor `d`, `d / 2` and the division.
    d: u64,
    half: u32,
    div: HDiv,
}

/// The division of an output's vertical sum in [`HPlan`].
#[derive(Debug, Clone, Copy, Default)]
enum HDiv {
    /// 16-bit sums: `((n * m) >> 16) >> k`.
    Div16(u16, u32),
    /// 16-bit sums, `d == 2^k`: `n >> k`.
    Shift(u32),
    /// 32-bit sums: `trunc(n as f32 * inv)`.
    F32(f32),
    /// 32-bit sums: the multiply-shift `(m, k)` of [`Div`].
    Magic((u64, u32)),
    #[default]
    None,
}

impl HPlan {
    /// Whether the plan is made for `sizes` and applies to them.
    fn applies(&self, sizes: (usize, usize, usize, usize)) -> bool {
        self.made && self.ok && self.sizes == sizes
    }

    /// Whether the plan is expected to run fewer instructions than the vertical-first paths,
    /// from their costs counted under qemu: per source row about 50 instructions and
    /// `7 + 4 taps` per block of 16 outputs, per output row 50 and `8 + 4` per source row per
    /// block; against per output row 100, 4 per source row per 16 source columns and 71 per
    /// 8 outputs. Biased to the horizontal-first path (chosen unless the other is estimated
    /// 20 % cheaper): the vertical-first path wins where an output row reads many source rows
    /// into few outputs (e.g. 16x600 -> 16x100: 28.6 K instructions against 55.7 K).
    fn pays(&self, (sw, sh, dw, dh): (usize, usize, usize, usize)) -> bool {
        // In u128: no product of these sizes overflows.
        let [sw, sh, dw, dh] = [sw, sh, dw, dh].map(|n| n as u128);
        let (blocks, rows, taps) = (dw.div_ceil(16), self.rows as u128, self.taps as u128);
        let h = sh * (50 + blocks * (7 + 4 * taps)) + dh * (50 + blocks * (8 + 4 * rows));
        let v = dh * (100 + rows * sw.div_ceil(16) * 4 + dw.div_ceil(8) * 71);
        5 * v >= 4 * h
    }

    /// Makes the plan for `sizes` from the tables of `s` (`ResizeScratch::prepare` made them
    /// for these sizes) unless it is made already.
    fn update(&mut self, s: &ResizeScratch, sizes: (usize, usize, usize, usize)) {
        if self.made && self.sizes == sizes {
            return;
        }
        self.sizes = sizes;
        self.made = true;
        self.ok = self.make(s, sizes).is_some();
    }

    /// The tables, or `None` where the plan does not apply: more than 5 taps an output, a
    /// block's taps over 64 bytes, a reduced column weight over 255, an output row
    /// over 6 source rows or a reduced row weight over `u16`, no exact division, or tables of
    /// other sizes in `s`.
    fn make(
        &mut self,
        s: &ResizeScratch,
        (sw, sh, dw, dh): (usize, usize, usize, usize),
    ) -> Option<()> {
        let (swu, shu, dwu, dhu) = (sw as u64, sh as u64, dw as u64, dh as u64);
        let (gx, gy) = (gcd(swu, dwu), gcd(shu, dhu));
        let (sx, sy) = (swu / gx, shu / gy);
        let t = s.taps;
        let fits = sw > 0
            && dw > 0
            && s.x_first.len() == dw
            && s.x_weights.len() == dw * t
            && s.y_span.len() == dh;
        if !fits {
            return None;
        }
        // Per output: its taps as (source column, reduced weight).
        let mut taps: Vec<Vec<(usize, u8)>> = Vec::with_capacity(dw);
        for (o, w) in s.x_weights.chunks_exact(t).enumerate() {
            let mut v = Vec::new();
            for (j, &w) in w.iter().enumerate() {
                if w > 0 {
                    let r = w as u64 / gx;
                    if r > 255 || r * gx != w as u64 || s.x_first[o] + j >= sw {
                        return None;
                    }
                    v.push((s.x_first[o] + j, r as u8));
                }
            }
            taps.push(v);
        }
        let nt = taps.iter().map(Vec::len).max().unwrap_or(0);
        if !(1..=5).contains(&nt) {
            return None;
        }
        let blocks = dw.div_ceil(16);
        // The window of each block: its first and last column.
        let span = |b: usize| {
            let outs = &taps[16 * b..(16 * b + 16).min(dw)];
            let cols = outs.iter().flatten().map(|&(c, _)| c);
            (cols.clone().min().unwrap_or(0), cols.max().unwrap_or(0))
        };
        let regs = (0..blocks)
            .map(|b| {
                let (a, z) = span(b);
                (z - a).div_ceil(16).max(1).max((z - a + 1).div_ceil(16))
            })
            .max()
            .unwrap_or(1);
        if regs > 4 {
            return None;
        }
        self.bases.clear();
        self.tables.clear();
        self.tables.resize(blocks * nt * 32, 0);
        for b in 0..blocks {
            let (first, _) = span(b);
            // Moved back to fit the row (a row narrower than the window is read padded).
            let at = first.min(sw.saturating_sub(16 * regs));
            self.bases.push(at as u32);
            let tab = &mut self.tables[b * nt * 32..(b + 1) * nt * 32];
            for k in 0..nt {
                tab[32 * k..32 * k + 16].fill(0xFF);
            }
            for (j, out) in taps[16 * b..(16 * b + 16).min(dw)].iter().enumerate() {
                for (k, &(c, w)) in out.iter().enumerate() {
                    tab[32 * k + j] = (c - at) as u8;
                    tab[32 * k + 16 + j] = w;
                }
            }
        }
        // The rows.
        self.rows = s.y_span.iter().map(|&(_, a, b)| b - a).max().unwrap_or(0);
        let rows_ok = (1..=6).contains(&self.rows)
            && s.y_span
                .iter()
                .all(|&(y0, a, b)| a <= b && b <= s.y_weights.len() && y0 + (b - a) <= sh)
            && s.y_span.windows(2).all(|p| p[0].0 <= p[1].0);
        if !rows_ok {
            return None;
        }
        self.y_weights.clear();
        for &w in &s.y_weights {
            let r = w as u64 / gy;
            if r > u16::MAX as u64 || r * gy != w as u64 {
                return None;
            }
            self.y_weights.push(r as u16);
        }
        let d = sx * sy;
        (self.d, self.half) = (d, (d / 2) as u32);
        self.div = if let Some((m, k)) = div16(d) {
            if d.is_power_of_two() {
                HDiv::Shift(d.trailing_zeros())
            } else {
                HDiv::Div16(m, k)
            }
        } else if let Some(inv) = div_f32(d) {
            HDiv::F32(inv)
        } else {
            HDiv::Magic(magic_divisor(d)?)
        };
        self.wide = sx > 257;
        self.taps = nt;
        self.regs = regs;
        self.stride = 16 * blocks;
        Some(())
    }
}

/// A window of `R` 16-byte registers from `p` (the rest zero).
///
/// # Safety
/// `16 R` bytes from `p` must be readable.
#[inline]
#[target_feature(enable = "neon")]
unsafe fn window<const R: usize>(p: *const u8) -> uint8x16x4_t {
    let z = vdupq_n_u8(0);
    // SAFETY: `16 R` readable bytes (the caller's guarantee).
    unsafe {
        match R {
            1 => uint8x16x4_t(vld1q_u8(p), z, z, z),
            2 => {
                let a = vld1q_u8_x2(p);
                uint8x16x4_t(a.0, a.1, z, z)
            }
            3 => {
                let a = vld1q_u8_x3(p);
                uint8x16x4_t(a.0, a.1, a.2, z)
            }
            _ => vld1q_u8_x4(p),
        }
    }
}

/// The bytes of the window `w` (`R` registers) at the indices `i` (0 for an index past it).
#[inline]
#[target_feature(enable = "neon")]
fn gather<const R: usize>(w: uint8x16x4_t, i: uint8x16_t) -> uint8x16_t {
    match R {
        1 => vqtbl1q_u8(w.0, i),
        2 => vqtbl2q_u8(uint8x16x2_t(w.0, w.1), i),
        3 => vqtbl3q_u8(uint8x16x3_t(w.0, w.1, w.2), i),
        _ => vqtbl4q_u8(w, i),
    }
}

/// One source row reduced horizontally into `out` (`stride` sums) by the plan's blocks: the
/// window, then per tap one gather and one widening multiply-add of each half (16-bit sums).
///
/// # Safety
/// `plan` must be made (with `regs == R`, `taps == T`, not `wide`) for a source of
/// `row.len()` columns, `out.len() == plan.stride`.
#[inline]
#[target_feature(enable = "neon")]
unsafe fn hrow<const R: usize, const T: usize>(row: &[u8], out: &mut [u16], plan: &HPlan) {
    debug_assert!(out.len() == plan.stride && plan.tables.len() == plan.bases.len() * 32 * T);
    // A row narrower than the window is read from a zero-padded copy.
    let mut pad = [0u8; 64];
    let row = padded::<R>(row, &mut pad);
    let (mut tab, mut o) = (plan.tables.as_ptr(), out.as_mut_ptr());
    for &at in &plan.bases {
        // SAFETY: the window `at .. at + 16 R` is inside the row (`make` moved it back), the
        // block's `2 T` vectors inside the tables and its 16 sums inside `out`.
        unsafe {
            let w = window::<R>(row.add(at as usize));
            let g = gather::<R>(w, vld1q_u8(tab));
            let wt = vld1q_u8(tab.add(16));
            let mut lo = vmull_u8(vget_low_u8(g), vget_low_u8(wt));
            let mut hi = vmull_high_u8(g, wt);
            for t in 1..T {
                let g = gather::<R>(w, vld1q_u8(tab.add(32 * t)));
                let wt = vld1q_u8(tab.add(32 * t + 16));
                lo = vmlal_u8(lo, vget_low_u8(g), vget_low_u8(wt));
                hi = vmlal_high_u8(hi, g, wt);
            }
            vst1q_u16(o, lo);
            vst1q_u16(o.add(8), hi);
            tab = tab.add(32 * T);
            o = o.add(16);
        }
    }
}

/// [`hrow`] with 32-bit sums (`wide`: `sx > 257`): each tap's 16-bit products added into
/// 32-bit lanes (`vaddw_u16`).
///
/// # Safety
/// As for [`hrow`], with `wide`.
#[inline]
#[target_feature(enable = "neon")]
unsafe fn hrow32<const R: usize, const T: usize>(row: &[u8], out: &mut [u32], plan: &HPlan) {
    debug_assert!(out.len() == plan.stride && plan.tables.len() == plan.bases.len() * 32 * T);
    let mut pad = [0u8; 64];
    let row = padded::<R>(row, &mut pad);
    let (mut tab, mut o) = (plan.tables.as_ptr(), out.as_mut_ptr());
    for &at in &plan.bases {
        // SAFETY: as in `hrow`.
        unsafe {
            let w = window::<R>(row.add(at as usize));
            let mut a = [vdupq_n_u32(0); 4];
            for t in 0..T {
                let g = gather::<R>(w, vld1q_u8(tab.add(32 * t)));
                let wt = vld1q_u8(tab.add(32 * t + 16));
                let lo = vmull_u8(vget_low_u8(g), vget_low_u8(wt));
                let hi = vmull_high_u8(g, wt);
                a[0] = vaddw_u16(a[0], vget_low_u16(lo));
                a[1] = vaddw_high_u16(a[1], lo);
                a[2] = vaddw_u16(a[2], vget_low_u16(hi));
                a[3] = vaddw_high_u16(a[3], hi);
            }
            for (i, a) in a.iter().enumerate() {
                vst1q_u32(o.add(4 * i), *a);
            }
            tab = tab.add(32 * T);
            o = o.add(16);
        }
    }
}

/// The row's pointer, or (a row narrower than `16 R` bytes) `pad`'s with the row copied in.
#[inline]
fn padded<const R: usize>(row: &[u8], pad: &mut [u8; 64]) -> *const u8 {
    if row.len() >= 16 * R {
        row.as_ptr()
    } else {
        pad[..row.len()].copy_from_slice(row);
        pad.as_ptr()
    }
}

/// A row sum of the horizontal pass in the ring: `u16`, or `u32` (`wide`).
trait RingSum: Copy + Default {
    /// The 16 outputs `at ..` of an output row from its `N` source rows' sums `rows` (`16`
    /// sums from `at` each) and reduced weights `w`, plus `half`, divided as the mode `M`
    /// ([`VDiv::DIV16`] or [`VDiv::SHIFT`], only for `u16`; [`VDiv::F32`] or [`VDiv::MAGIC`]).
    ///
    /// # Safety
    /// Each pointer of `rows` must have 16 readable sums from `at`; the sums and weights as
    /// the plan guarantees for `div`.
    unsafe fn block<const N: usize, const M: u8>(
        rows: &[*const Self; N],
        w: &[u16; N],
        at: usize,
        div: &VDiv,
    ) -> uint8x16_t;
}

impl RingSum for u16 {
    #[inline]
    unsafe fn block<const N: usize, const M: u8>(
        rows: &[*const u16; N],
        w: &[u16; N],
        at: usize,
        div: &VDiv,
    ) -> uint8x16_t {
        // SAFETY: 16 sums from `at` (the caller's guarantee); NEON is in every aarch64 CPU.
        unsafe {
            if M == VDiv::DIV16 || M == VDiv::SHIFT {
                let (mut a, mut b) = (div.half16, div.half16);
                for (&r, &w) in rows.iter().zip(w) {
                    let (h0, h1) = (vld1q_u16(r.add(at)), vld1q_u16(r.add(at + 8)));
                    a = vmlaq_n_u16(a, h0, w);
                    b = vmlaq_n_u16(b, h1, w);
                }
                // The high half of each 32-bit product, then the shift (only the shift for a
                // power of two).
                let q16 = |n: uint16x8_t| {
                    if M == VDiv::SHIFT {
                        return vshlq_u16(n, div.k16);
                    }
                    let lo = vmull_u16(vget_low_u16(n), vget_low_u16(div.m16));
                    let hi = vmull_high_u16(n, div.m16);
                    let h = vuzp2q_u16(vreinterpretq_u16_u32(lo), vreinterpretq_u16_u32(hi));
                    vshlq_u16(h, div.k16)
                };
                vuzp1q_u8(vreinterpretq_u8_u16(q16(a)), vreinterpretq_u8_u16(q16(b)))
            } else {
                let mut acc = [div.init::<M>(); 4];
                for (&r, &w) in rows.iter().zip(w) {
                    let (h0, h1) = (vld1q_u16(r.add(at)), vld1q_u16(r.add(at + 8)));
                    acc[0] = vmlal_n_u16(acc[0], vget_low_u16(h0), w);
                    acc[1] = vmlal_high_n_u16(acc[1], h0, w);
                    acc[2] = vmlal_n_u16(acc[2], vget_low_u16(h1), w);
                    acc[3] = vmlal_high_n_u16(acc[3], h1, w);
                }
                div.quotients::<M>(acc)
            }
        }
    }
}

impl RingSum for u32 {
    #[inline]
    unsafe fn block<const N: usize, const M: u8>(
        rows: &[*const u32; N],
        w: &[u16; N],
        at: usize,
        div: &VDiv,
    ) -> uint8x16_t {
        // SAFETY: 16 sums from `at` (the caller's guarantee); NEON is in every aarch64 CPU.
        unsafe {
            let mut acc = [div.init::<M>(); 4];
            for (&r, &w) in rows.iter().zip(w) {
                for (i, a) in acc.iter_mut().enumerate() {
                    *a = vmlaq_n_u32(*a, vld1q_u32(r.add(at + 4 * i)), w as u32);
                }
            }
            div.quotients::<M>(acc)
        }
    }
}

/// The division of [`RingSum::block`], as vectors: `d / 2` (`half16`, and `magic.half`), the
/// 16-bit multiplier `m16` and shift `-k16` (or the shift alone, `d == 2^k16`), the `f32`
/// reciprocal `inv`, the multiply-shift `magic`.
struct VDiv {
    half16: uint16x8_t,
    m16: uint16x8_t,
    k16: int16x8_t,
    inv: float32x4_t,
    magic: Div,
}

impl VDiv {
    const DIV16: u8 = 0;
    const F32: u8 = 1;
    const MAGIC: u8 = 2;
    const SHIFT: u8 = 3;

    /// The 32-bit sums' start: `half` for the `f32` product (it truncates `n + half`), 0 for
    /// the multiply-shift (which adds `half` itself).
    #[inline]
    #[target_feature(enable = "neon")]
    fn init<const M: u8>(&self) -> uint32x4_t {
        if M == VDiv::F32 {
            self.magic.half
        } else {
            vdupq_n_u32(0)
        }
    }

    /// The 16 quotients (bytes) of 16 32-bit sums.
    #[inline]
    #[target_feature(enable = "neon")]
    fn quotients<const M: u8>(&self, acc: [uint32x4_t; 4]) -> uint8x16_t {
        let [q0, q1, q2, q3] = acc.map(|n| {
            if M == VDiv::F32 {
                vcvtq_u32_f32(vmulq_f32(vcvtq_f32_u32(n), self.inv))
            } else {
                self.magic.apply(n)
            }
        });
        let a = vuzp1q_u16(vreinterpretq_u16_u32(q0), vreinterpretq_u16_u32(q1));
        let b = vuzp1q_u16(vreinterpretq_u16_u32(q2), vreinterpretq_u16_u32(q3));
        vuzp1q_u8(vreinterpretq_u8_u16(a), vreinterpretq_u8_u16(b))
    }
}

/// An output row from its `N` source rows' sums (`stride` each): 16 outputs at a time, the
/// last 16 moved back to end at the row's end (a row narrower than 16 through a block).
///
/// # Safety
/// As for [`RingSum::block`], with `16` sums (and `out.len()` of them) from every pointer.
#[target_feature(enable = "neon")]
unsafe fn vrow<E: RingSum, const N: usize, const M: u8>(
    rows: &[*const E],
    w: &[u16],
    out: &mut [u8],
    div: &VDiv,
) {
    let rows: &[*const E; N] = rows.try_into().unwrap();
    let w: &[u16; N] = w.try_into().unwrap();
    let dw = out.len();
    let mut q = [0u8; 16];
    if dw < 16 {
        // SAFETY: the caller's guarantee; 16 writable bytes.
        unsafe { vst1q_u8(q.as_mut_ptr(), E::block::<N, M>(rows, w, 0, div)) };
        out.copy_from_slice(&q[..dw]);
        return;
    }
    let (full, dst) = (dw / 16, out.as_mut_ptr());
    for b in 0..full {
        // SAFETY: `16 b + 16 <= dw` sums from every pointer (the caller's guarantee) and
        // bytes of `out`.
        unsafe { vst1q_u8(dst.add(16 * b), E::block::<N, M>(rows, w, 16 * b, div)) };
    }
    if !dw.is_multiple_of(16) {
        // SAFETY: as above, the last 16.
        unsafe { vst1q_u8(dst.add(dw - 16), E::block::<N, M>(rows, w, dw - 16, div)) };
    }
}

/// A horizontal kernel of [`HPlan`]: a source row into a ring row of sums.
type HRow<E> = unsafe fn(&[u8], &mut [E], &HPlan);
/// A vertical kernel of [`HPlan`]: an output row from its source rows' sums and weights.
type VRow<E> = unsafe fn(&[*const E], &[u16], &mut [u8], &VDiv);

/// The horizontal-first resize by `plan` (see [`HPlan`]): source rows reduced into a ring of
/// `rows` rows of sums (`scratch.cols16`, or `cols32` when `wide`) as the output rows need
/// them, then each output row from its rows of sums.
///
/// # Safety
/// `scratch.neon` must be made for these sizes and apply ([`HPlan::applies`]).
unsafe fn hfirst(src: GrayView<'_>, dst: &mut GrayImage, scratch: &mut ResizeScratch) {
    let plan = &scratch.neon;
    let sizes = (src.width(), src.height(), dst.width(), dst.height());
    let y_span = &scratch.y_span;
    // What the kernels read without checks: every window inside the row (or its padded copy),
    // `2 taps` vectors a block, a ring row of `stride` sums.
    let window_end = sizes.0.max(16 * plan.regs);
    assert!(
        plan.applies(sizes)
            && y_span.len() == sizes.3
            && plan.stride == 16 * plan.bases.len()
            && plan.stride >= sizes.2
            && plan.tables.len() == plan.bases.len() * 32 * plan.taps
            && plan
                .bases
                .iter()
                .all(|&b| b as usize + 16 * plan.regs <= window_end),
        "the plan of these sizes"
    );
    let (mode, m16, k16, inv, magic) = match plan.div {
        HDiv::Div16(m, k) => (VDiv::DIV16, m, k, 0.0, (0, 0)),
        HDiv::Shift(k) => (VDiv::SHIFT, 0, k, 0.0, (0, 0)),
        HDiv::F32(inv) => (VDiv::F32, 0, 0, inv, (0, 0)),
        HDiv::Magic(magic) => (VDiv::MAGIC, 0, 0, 0.0, magic),
        HDiv::None => unreachable!("`applies` means a division"),
    };
    // SAFETY: NEON is in every aarch64 CPU.
    let div = unsafe {
        VDiv {
            half16: vdupq_n_u16(plan.half as u16),
            m16: vdupq_n_u16(m16),
            k16: vdupq_n_s16(-(k16 as i16)),
            inv: vdupq_n_f32(inv),
            magic: Div::new(plan.d, magic),
        }
    };
    // The kernels of the plan's sizes: `(registers, taps)` and `vrows[n - 1]` for an output
    // row of `n` source rows.
    macro_rules! kernels {
        ($h:ident, $e:ty) => {{
            let h: HRow<$e> = kernels!(@h $h, plan,
                1 1 1 2 1 3 1 4 1 5 2 1 2 2 2 3 2 4 2 5 3 1 3 2 3 3 3 4 3 5 4 1 4 2 4 3 4 4 4 5);
            let v: [VRow<$e>; 6] = kernels!(@v $e, mode, 1 2 3 4 5 6);
            (h, v)
        }};
        (@h $h:ident, $plan:ident, $($r:literal $t:literal)*) => {
            match ($plan.regs, $plan.taps) {
                $(($r, $t) => $h::<$r, $t>,)*
                _ => unreachable!("`make` bounds the registers and taps"),
            }
        };
        (@v $e:ty, $mode:ident, $($n:literal)*) => {
            match $mode {
                VDiv::DIV16 => [$(vrow::<$e, $n, { VDiv::DIV16 }>),*],
                VDiv::SHIFT => [$(vrow::<$e, $n, { VDiv::SHIFT }>),*],
                VDiv::F32 => [$(vrow::<$e, $n, { VDiv::F32 }>),*],
                _ => [$(vrow::<$e, $n, { VDiv::MAGIC }>),*],
            }
        };
    }
    if plan.wide {
        assert!(
            mode == VDiv::F32 || mode == VDiv::MAGIC,
            "32-bit row sums, 32-bit vertical sums"
        );
        let (h, v) = kernels!(hrow32, u32);
        let mut ring = std::mem::take(&mut scratch.cols32);
        // SAFETY: the kernels of this plan (the caller's guarantee).
        unsafe {
            hfirst_rows(
                src,
                dst,
                &scratch.neon,
                &scratch.y_span,
                &mut ring,
                h,
                &v,
                &div,
            )
        };
        scratch.cols32 = ring;
    } else {
        let (h, v) = kernels!(hrow, u16);
        let mut ring = std::mem::take(&mut scratch.cols16);
        // SAFETY: as above.
        unsafe {
            hfirst_rows(
                src,
                dst,
                &scratch.neon,
                &scratch.y_span,
                &mut ring,
                h,
                &v,
                &div,
            )
        };
        scratch.cols16 = ring;
    }
}

/// The rows of [`hfirst`] by the kernels `hrow` (a source row into the ring) and `vrows`.
///
/// # Safety
/// As for [`hfirst`], with the kernels of the plan's sizes.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "neon")]
unsafe fn hfirst_rows<E: RingSum>(
    src: GrayView<'_>,
    dst: &mut GrayImage,
    plan: &HPlan,
    y_span: &[(usize, usize, usize)],
    ring: &mut Vec<E>,
    hrow: HRow<E>,
    vrows: &[VRow<E>; 6],
    div: &VDiv,
) {
    let (stride, rows) = (plan.stride, plan.rows);
    ring.clear();
    ring.resize(stride * rows, E::default());
    let mut next = 0;
    for (out, &(y0, wa, wb)) in dst.rows_mut().zip(y_span) {
        let n = wb - wa;
        while next < y0 + n {
            let slot = next % rows;
            // SAFETY: the plan is made for a source of this width (the caller's guarantee).
            unsafe {
                hrow(
                    src.row(next),
                    &mut ring[slot * stride..(slot + 1) * stride],
                    plan,
                )
            };
            next += 1;
        }
        let mut ptrs = [ring.as_ptr(); 6];
        for (k, p) in ptrs.iter_mut().enumerate().take(n) {
            *p = ring[((y0 + k) % rows) * stride..].as_ptr();
        }
        let (ptrs, w) = (&ptrs[..n], &plan.y_weights[wa..wb]);
        // SAFETY: every pointer is a ring row of `stride >= max(16, dw)` sums; the plan bounds
        // the sums for its division.
        unsafe { vrows[n - 1](ptrs, w, out, div) };
    }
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

    /// A scratch at the Neon level with the tables (and the horizontal-first plan) of these
    /// sizes.
    fn prepared(sw: usize, sh: usize, dw: usize, dh: usize) -> ResizeScratch {
        let mut s = ResizeScratch::with_dispatch(Dispatch::Neon).unwrap();
        s.prepare(sw, sh, dw, dh);
        let mut plan = std::mem::take(&mut s.neon);
        plan.update(&s, (sw, sh, dw, dh));
        s.neon = plan;
        s
    }

    /// The NEON resize of every frame kind equals the scalar level, through the path `want`
    /// forced (the horizontal-first one where its plan applies, or the one [`vfirst_path`]
    /// gives), and so does `resize_area_with` at the Neon level (through [`path`]'s).
    fn agrees(sw: usize, sh: usize, dw: usize, dh: usize, want: Path) {
        for (i, fill) in [None, Some(255), Some(0), None].into_iter().enumerate() {
            let pad = [0, 5, 17, 2][i];
            let (data, stride) = frame(sw, sh, pad, fill, (sw * 31 + dw + i) as u64);
            let whole = GrayView::new(&data, stride, sh + pad % 2 + 1, stride).unwrap();
            let view = whole.sub_view(pad % 3, pad % 2, sw, sh).unwrap();
            let mut want_img = GrayImage::new(dw, dh).unwrap();
            let mut scalar = ResizeScratch::with_dispatch(Dispatch::Scalar).unwrap();
            crate::convert::resize_area_with(view, &mut want_img, &mut scalar).unwrap();
            let mut s = prepared(sw, sh, dw, dh);
            let at = format!("{sw}x{sh} -> {dw}x{dh}, fill {fill:?}, pad {pad}");
            let sizes = (sw, sh, dw, dh);
            if want == Path::HFirst {
                assert!(s.neon.applies(sizes), "{at}");
            } else {
                assert_eq!(vfirst_path(&s, sizes), want, "{at}");
            }
            let mut got = GrayImage::filled(dw, dh, 0xA5).unwrap();
            assert_eq!(
                resize_by(view, &mut got, &mut s, want),
                want != Path::None,
                "{at}"
            );
            if want != Path::None {
                assert_eq!(got, want_img, "{at}");
            }
            // Through the public entry point at the Neon level, the scratch reused.
            let mut got = GrayImage::filled(dw, dh, 0xA5).unwrap();
            crate::convert::resize_area_with(view, &mut got, &mut s).unwrap();
            assert_eq!(got, want_img, "{at} (resize_area_with)");
        }
    }

    /// The horizontal-first plan's kernel variant (window registers, taps, division, rows),
    /// when the plan applies (other than copies and halving).
    fn variant(
        sw: usize,
        sh: usize,
        dw: usize,
        dh: usize,
    ) -> Option<(usize, usize, &'static str, usize)> {
        let s = prepared(sw, sh, dw, dh);
        let p = &s.neon;
        let div = match p.div {
            HDiv::Div16(..) => "16",
            HDiv::Shift(_) => "shift",
            HDiv::F32(_) => "f32",
            HDiv::Magic(_) => "magic",
            HDiv::None => "none",
        };
        let other = matches!(vfirst_path(&s, (sw, sh, dw, dh)), Path::Copy | Path::Halve);
        (p.applies((sw, sh, dw, dh)) && !other).then_some((p.regs, p.taps, div, p.rows))
    }

    /// The horizontal-first path at every window size (1 to 4 registers), tap count (1 to 5)
    /// and division (16-bit, `f32`, multiply-shift), over output widths around the 16-output
    /// block (1-pixel outputs, widths not a multiple of 16), sources narrower than the window
    /// (read padded), 1 to 6 source rows an output row, and the bench's sizes.
    #[test]
    fn hfirst_edges() {
        let mut seen = std::collections::BTreeSet::new();
        for sw in [1, 2, 5, 16, 17, 30, 33, 47, 64, 100, 161] {
            for dw in [1, 2, 7, 15, 16, 17, 31, 33, 40, 100] {
                for (sh, dh) in [(1, 1), (3, 2), (9, 4), (20, 6), (9, 2), (7, 13), (11, 2)] {
                    if let Some(v) = variant(sw, sh, dw, dh) {
                        agrees(sw, sh, dw, dh, Path::HFirst);
                        seen.insert(v);
                    }
                }
            }
        }
        for r in 1..=4 {
            assert!(seen.iter().any(|v| v.0 == r), "{r} registers: {seen:?}");
        }
        for t in 1..=5 {
            assert!(seen.iter().any(|v| v.1 == t), "{t} taps: {seen:?}");
        }
        for n in 1..=6 {
            assert!(seen.iter().any(|v| v.3 == n), "{n} rows: {seen:?}");
        }
        for div in ["16", "shift", "f32"] {
            assert!(seen.iter().any(|v| v.2 == div), "{div}: {seen:?}");
        }
        // The bench's sizes: 16-bit sums (d = 64, 256: a shift) at 320x240 and 640x480 to
        // 200x150, f32 at x0.37.
        let cases = [
            ((320, 240, 200, 150), (2, 3, "shift")),
            ((640, 480, 200, 150), (4, 4, "shift")),
            ((320, 240, 118, 89), (3, 4, "f32")),
        ];
        for ((sw, sh, dw, dh), v) in cases {
            let got = variant(sw, sh, dw, dh).map(|v| (v.0, v.1, v.2));
            assert_eq!(got, Some(v), "{sw}x{sh} -> {dw}x{dh}");
            agrees(sw, sh, dw, dh, Path::HFirst);
        }
        // The multiply-shift (d = 257 * 257: the f32 product is inexact), 5 and 6 rows, a
        // divisor over 16 bits with 32-bit sums.
        for (sw, sh, dw, dh, div) in [
            (257, 257, 100, 100, "magic"),
            (257, 301, 100, 100, "magic"),
            (60, 50, 17, 10, "f32"),
            (97, 33, 40, 6, "f32"),
        ] {
            assert_eq!(variant(sw, sh, dw, dh).map(|v| v.2), Some(div), "{sw}x{sh}");
            agrees(sw, sh, dw, dh, Path::HFirst);
        }
        // Not taken: over 5 taps or 64 bytes a block (x 4), over 6 rows.
        assert_eq!(variant(640, 48, 150, 12), None);
        assert_eq!(variant(64, 70, 32, 10), None);
    }

    /// The path [`resize`] takes: horizontal-first on the mild ratios, the vertical-first one
    /// where an output row reads many source rows into few outputs, copies and halving first.
    #[test]
    fn paths_chosen() {
        let chosen = |sw, sh, dw, dh| path(&prepared(sw, sh, dw, dh), (sw, sh, dw, dh));
        for (sw, sh, dw, dh) in [
            (320, 240, 200, 150),
            (640, 480, 200, 150),
            (320, 240, 118, 89),
            (640, 480, 237, 178),
            (200, 150, 74, 56),
            (100, 600, 100, 100),
            (64, 48, 40, 30),
            (30, 20, 17, 19),
        ] {
            assert_eq!(
                chosen(sw, sh, dw, dh),
                Path::HFirst,
                "{sw}x{sh} -> {dw}x{dh}"
            );
        }
        assert_eq!(chosen(16, 600, 16, 100), Path::Narrow16 { taps: 4 });
        assert_eq!(chosen(64, 48, 32, 24), Path::Halve);
        assert_eq!(chosen(33, 9, 33, 9), Path::Copy);
        assert_eq!(chosen(1280, 720, 200, 150), Path::Narrow16 { taps: 8 });
    }

    /// The horizontal-first path with 32-bit row sums (`sx > 257`): both 32-bit divisions,
    /// widths not a multiple of 16, and the bench's x0.37 at 640x480.
    #[test]
    fn hfirst_wide_edges() {
        for (sw, sh, dw, dh, div) in [
            (263, 50, 100, 17, "f32"),
            (300, 7, 101, 3, "f32"),
            (800, 40, 233, 20, "f32"),
            (263, 257, 100, 100, "magic"),
            (640, 480, 237, 178, "magic"),
        ] {
            let at = format!("{sw}x{sh} -> {dw}x{dh}");
            assert_eq!(variant(sw, sh, dw, dh).map(|v| v.2), Some(div), "{at}");
            assert!(prepared(sw, sh, dw, dh).neon.wide, "{at}");
            agrees(sw, sh, dw, dh, Path::HFirst);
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
