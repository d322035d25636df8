//! Regions: 8-connected region growing and connected components with per-region statistics.
//!
//! Two kernels, both writing their regions into a caller's `Vec` and reusing a
//! [`RegionScratch`], so that a frame allocates nothing once the buffers have grown:
//! - [`grow_regions`]: the thesis's seeded region growing (Section 2.2) on a grey frame.
//! - [`connected_components`]: the fast path for a two-level image such as the landmark mask,
//!   where region growing amounts to 8-connected components. One top-down sweep over the
//!   bitmasks of *bands* of two rows: the foreground of a band is cut into *band runs* by the
//!   runs of `row 2k | row 2k + 1` (inside one such run everything is 8-connected), each band
//!   run's statistics come from prefix sums over the band's columns (short runs) or word
//!   operations (long ones), and each band run joins a union-find forest of provisional
//!   labels once, through the band runs above whose bottom-row pixels touch its top-row
//!   pixels. Its cost follows the number of band runs, not of pixels or runs, so worst-case
//!   masks stay cheap (a one-pixel checkerboard is one band run per band). It writes a label
//!   image only when asked for, each pixel once, from the row bitmasks. When a sample of rows
//!   shows long runs (8 pixels or more on average, as on landmark masks) it labels by runs
//!   instead (`label_runs`), which is then the faster; both give the same regions.
//!
//! The pipeline labels its landmark runs with `label_runs` (the runs come from its fused
//! pass): a union-find forest of provisional labels over runs, statistics accumulated per
//! provisional label in the same sweep.
//!
//! Both output regions in raster order of their first pixel (the topmost row first, leftmost
//! pixel first within it); with a label image, region `out[i]` has label `i + 1` and every other
//! pixel is 0.

use crate::error::{Error, FrameError, Result};
use crate::frame::{GrayView, LabelImage, check_dims};
use crate::ground::IntensitySet;
use crate::simd::{Dispatch, Kernels, words_for};

/// An axis-aligned bounding box, inclusive on both ends, in pixel coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct BBox {
    /// Leftmost column.
    pub x0: u32,
    /// Topmost row.
    pub y0: u32,
    /// Rightmost column (inclusive).
    pub x1: u32,
    /// Bottom row (inclusive).
    pub y1: u32,
}

impl BBox {
    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.x1 - self.x0 + 1
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.y1 - self.y0 + 1
    }
}

/// One region and its statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Region {
    /// Number of pixels.
    pub area: u64,
    /// Bounding box.
    pub bbox: BBox,
    /// Centroid `(x, y)` in pixels (mean of the pixel coordinates).
    pub centroid: (f64, f64),
    /// Mean grey level of the region's pixels in the source frame.
    pub mean: f64,
}

/// Parameters of region growing and labelling (thesis Section 2.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RegionParams {
    /// `beta`: a pixel joins a grown region when it is within `beta` grey levels of the seed
    /// (thesis Section 2.2 step 2; 5 in the Java). Not used by [`connected_components`].
    pub beta: u8,
    /// Regions with fewer pixels are dropped (1 keeps everything).
    pub min_area: u64,
}

impl Default for RegionParams {
    fn default() -> Self {
        RegionParams {
            beta: 5,
            min_area: 1,
        }
    }
}

/// One run of foreground pixels: row `y`, columns `x0..x1`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Run {
    pub(crate) x0: u32,
    pub(crate) x1: u32,
    pub(crate) y: u32,
    /// Sum of the intensity over the run.
    pub(crate) sum: u64,
}

/// The runs of one row: `runs[start..end]` are on row `y`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RowRuns {
    pub(crate) y: u32,
    pub(crate) start: u32,
    pub(crate) end: u32,
}

/// A band run: the foreground pixels of band `y` (rows `2y` and `2y + 1`) that lie in one run
/// of `row 2y | row 2y + 1` (columns `x0..x1`), all in one component, with its provisional
/// label.
#[derive(Debug, Clone, Copy)]
struct Group {
    x0: u32,
    x1: u32,
    y: u32,
    label: u32,
}

/// Statistics of the columns of one band run: its pixels on the band's top row and on its
/// bottom row, the sum of their columns and of their grey levels.
#[derive(Debug, Clone, Copy)]
struct BandStats {
    top: u64,
    bottom: u64,
    sum_x: u64,
    sum_i: u64,
}

/// Statistics of one region under construction.
#[derive(Debug, Clone, Copy)]
struct Acc {
    area: u64,
    sum_x: u64,
    sum_y: u64,
    sum_i: u64,
    bbox: BBox,
}

impl Acc {
    fn new(x0: u32, x1: u32, y: u32) -> Self {
        Acc {
            area: 0,
            sum_x: 0,
            sum_y: 0,
            sum_i: 0,
            bbox: BBox {
                x0,
                y0: y,
                x1,
                y1: y,
            },
        }
    }

    /// Adds pixels `x0..=x1` of row `y` whose intensities sum to `sum`.
    #[inline]
    fn add_span(&mut self, x0: u32, x1: u32, y: u32, sum: u64) {
        let n = (x1 - x0 + 1) as u64;
        self.area += n;
        // x0 + ... + x1 = n * (x0 + x1) / 2, and n * (x0 + x1) is always even.
        self.sum_x += n * (x0 as u64 + x1 as u64) / 2;
        self.sum_y += n * y as u64;
        self.sum_i += sum;
        let b = &mut self.bbox;
        b.x0 = b.x0.min(x0);
        b.x1 = b.x1.max(x1);
        b.y0 = b.y0.min(y);
        b.y1 = b.y1.max(y);
    }

    /// Adds a band run of rows `y` and `y + 1` between columns `x0..=x1` (both foreground on
    /// one of the rows) with the statistics `s`.
    #[inline]
    fn add_band(&mut self, s: BandStats, x0: u32, x1: u32, y: u32) {
        let area = s.top + s.bottom;
        self.area += area;
        self.sum_x += s.sum_x;
        self.sum_y += area * y as u64 + s.bottom;
        self.sum_i += s.sum_i;
        let b = &mut self.bbox;
        b.x0 = b.x0.min(x0);
        b.x1 = b.x1.max(x1);
        b.y0 = b.y0.min(if s.top > 0 { y } else { y + 1 });
        b.y1 = b.y1.max(if s.bottom > 0 { y + 1 } else { y });
    }

    /// Adds the pixels of `other` (a disjoint set of pixels).
    #[inline]
    fn merge(&mut self, other: &Acc) {
        self.area += other.area;
        self.sum_x += other.sum_x;
        self.sum_y += other.sum_y;
        self.sum_i += other.sum_i;
        let (b, o) = (&mut self.bbox, &other.bbox);
        b.x0 = b.x0.min(o.x0);
        b.x1 = b.x1.max(o.x1);
        b.y0 = b.y0.min(o.y0);
        b.y1 = b.y1.max(o.y1);
    }

    fn region(&self) -> Region {
        let n = self.area as f64;
        Region {
            area: self.area,
            bbox: self.bbox,
            centroid: (self.sum_x as f64 / n, self.sum_y as f64 / n),
            mean: self.sum_i as f64 / n,
        }
    }
}

/// Buffers reused from frame to frame by [`grow_regions`] and [`connected_components`].
///
/// Create one with `RegionScratch::default()` and pass it to every call; after the first few
/// frames of a given size nothing is allocated. The scratch also says which row kernels
/// [`connected_components`] runs ([`RegionScratch::with_dispatch`]; [`Dispatch::Auto`] by
/// default).
#[derive(Debug, Clone, Default)]
pub struct RegionScratch {
    pub(crate) runs: Vec<Run>,
    pub(crate) rows: Vec<RowRuns>,
    /// Rows as a bottom-up scan finds them, before they are put in raster order.
    pub(crate) rows_up: Vec<RowRuns>,
    pub(crate) words: Vec<u64>,
    /// The padded bitmask (column `x` at bit `x + 64`) of the row above the band.
    above: Vec<u64>,
    /// The padded bitmasks of the band's two rows.
    top: Vec<u64>,
    bottom: Vec<u64>,
    /// The band's prefix sums over its columns.
    prefix: Prefix,
    /// The band runs of the band with no pixel on its top row.
    deferred: Vec<u32>,
    /// Every row's bitmask, kept for painting a label image.
    row_words: Vec<u64>,
    /// The band runs of every band, in raster order.
    groups: Vec<Group>,
    /// The runs of `row 2k | row 2k + 1` of the current band.
    spans: Vec<(u32, u32)>,
    /// One band's runs as `(x0, x1, final label)`, for painting the label image.
    segs: Vec<(u32, u32, u32)>,
    parent: Vec<u32>,
    slot: Vec<u32>,
    acc: Vec<Acc>,
    label_of: Vec<u32>,
    pixels: Vec<u32>,
    queue: Vec<u32>,
    dispatch: Dispatch,
}

impl RegionScratch {
    /// An empty scratch whose [`connected_components`] runs the kernels of `dispatch` (every
    /// level gives the same regions). Errors when the CPU cannot run `dispatch`.
    pub fn with_dispatch(dispatch: Dispatch) -> Result<Self> {
        dispatch.resolve()?;
        Ok(RegionScratch {
            dispatch,
            ..RegionScratch::default()
        })
    }

    /// The dispatch level the scratch asks for.
    pub fn dispatch(&self) -> Dispatch {
        self.dispatch
    }

    /// Makes the scratch run the kernels of `dispatch`. Errors (and keeps the old level) when
    /// the CPU cannot run it.
    pub fn set_dispatch(&mut self, dispatch: Dispatch) -> Result<()> {
        dispatch.resolve()?;
        self.dispatch = dispatch;
        Ok(())
    }
}

/// Errors when a frame is too large for 32-bit pixel indices.
fn check_indexable(width: usize, height: usize) -> Result<()> {
    if width
        .checked_mul(height)
        .is_some_and(|n| n < u32::MAX as usize)
    {
        Ok(())
    } else {
        Err(FrameError::TooLarge {
            width,
            height,
            stride: width,
        }
        .into())
    }
}

/// Path-halving find over `parent`, where `parent[i] <= i` always holds.
#[inline]
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    loop {
        let p = parent[i as usize];
        if p == i {
            return i;
        }
        let g = parent[p as usize];
        parent[i as usize] = g;
        i = g;
    }
}

/// Joins the tree of provisional label `label` to `root` (`NONE`: none yet) and returns the
/// joined root: the smaller of the two roots, which takes the other's statistics.
#[inline(always)]
fn join(parent: &mut [u32], acc: &mut [Acc], root: u32, label: u32) -> u32 {
    let rk = find(parent, label);
    if root == NONE || rk == root {
        return rk;
    }
    let (lo, hi) = (root.min(rk), root.max(rk));
    parent[hi as usize] = lo;
    let absorbed = acc[hi as usize];
    acc[lo as usize].merge(&absorbed);
    lo
}

/// Labels the 8-connected components of the nonzero pixels of `mask`, writing one [`Region`]
/// per component into `out` (cleared first) with the mean of `intensity` over it. Regions
/// smaller than `params.min_area` are dropped (`params.beta` is not used). When `labels` is
/// given it receives the label image (size of `mask`). Returns the number of regions.
///
/// ```
/// use terrain_core::frame::GrayView;
/// use terrain_core::regions::{RegionParams, RegionScratch, connected_components};
/// let mask = [255, 0, 0, 0, 0, 0, 255, 0, 255, 255];
/// let grey = [10, 0, 0, 0, 0, 0, 20, 0, 30, 40];
/// let (mask, grey) = (GrayView::packed(&mask, 5, 2)?, GrayView::packed(&grey, 5, 2)?);
/// let mut scratch = RegionScratch::default();
/// let mut out = Vec::new();
/// connected_components(mask, grey, &RegionParams::default(), &mut scratch, &mut out, None)?;
/// assert_eq!(out.len(), 2); // (0,0)-(1,1) touch diagonally; (3..=4, 1) is apart
/// assert_eq!((out[0].area, out[0].mean), (2, 15.0));
/// assert_eq!((out[1].area, out[1].centroid), (2, (3.5, 1.0)));
/// # Ok::<(), terrain_core::Error>(())
/// ```
pub fn connected_components(
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    params: &RegionParams,
    scratch: &mut RegionScratch,
    out: &mut Vec<Region>,
    labels: Option<&mut LabelImage>,
) -> Result<usize> {
    let (w, h) = (mask.width(), mask.height());
    check_dims("intensity", intensity.width(), intensity.height(), w, h)?;
    if let Some(l) = &labels {
        l.check_size("label image", w, h)?;
    }
    check_indexable(w, h)?;
    let kernels = Kernels::new(scratch.dispatch)?;
    if short_runs(kernels, mask, &mut scratch.words) {
        label_mask(
            kernels,
            mask,
            intensity,
            params.min_area,
            scratch,
            out,
            labels,
        );
    } else {
        label_by_runs(
            kernels,
            mask,
            intensity,
            params.min_area,
            scratch,
            out,
            labels,
        );
    }
    Ok(out.len())
}

/// Whether the foreground of `mask` comes in short runs (under 8 pixels on average over 16
/// sample rows), where labelling by bands ([`label_mask`]) beats labelling by runs. Both give
/// the same regions; this only picks the faster.
fn short_runs(kernels: Kernels, mask: GrayView<'_>, words: &mut Vec<u64>) -> bool {
    let (w, h) = (mask.width(), mask.height());
    words.clear();
    words.resize(words_for(w), 0);
    let (mut pixels, mut edges) = (0usize, 0usize);
    for y in (0..h).step_by((h / 16).max(1)) {
        pixels += kernels.bits(mask.row(y), &NONZERO, words);
        let mut carry = 0u64;
        for &m in words.iter() {
            edges += (m ^ ((m << 1) | carry)).count_ones() as usize;
            carry = m >> 63;
        }
    }
    // Each run has two edges (the one at the end of a row may fall past its last word).
    pixels * 2 < 8 * edges.max(1)
}

/// Connected components over runs: the runs of every row (with their intensity sums), then
/// [`label_runs`]. Best when runs are long, as on landmark masks.
fn label_by_runs(
    kernels: Kernels,
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    min_area: u64,
    scratch: &mut RegionScratch,
    out: &mut Vec<Region>,
    labels: Option<&mut LabelImage>,
) {
    let RegionScratch {
        runs, rows, words, ..
    } = scratch;
    runs.clear();
    rows.clear();
    words.clear();
    words.resize(words_for(mask.width()), 0);
    for (y, (mrow, irow)) in mask.rows().zip(intensity.rows()).enumerate() {
        if kernels.bits(mrow, &NONZERO, words) != 0 {
            let start = runs.len() as u32;
            runs_from_bits(kernels, words, irow, y as u32, runs);
            rows.push(RowRuns {
                y: y as u32,
                start,
                end: runs.len() as u32,
            });
        }
    }
    label_runs(scratch, min_area, out, labels);
}

/// The bits of word `k` that lie in columns `x0..x1` (`x0 < x1`).
#[inline]
fn range_mask(k: usize, x0: usize, x1: usize) -> u64 {
    let lo = if k == x0 / 64 {
        u64::MAX << (x0 % 64)
    } else {
        u64::MAX
    };
    let hi = if k == (x1 - 1) / 64 {
        u64::MAX >> (63 - (x1 - 1) % 64)
    } else {
        u64::MAX
    };
    lo & hi
}

/// The sum of the positions of the set bits of `m`: bit `b` of a position is set in the
/// positions selected by `POS_BITS[b]`.
#[inline]
fn bit_position_sum(m: u64) -> u64 {
    const POS_BITS: [u64; 6] = [
        0xAAAA_AAAA_AAAA_AAAA,
        0xCCCC_CCCC_CCCC_CCCC,
        0xF0F0_F0F0_F0F0_F0F0,
        0xFF00_FF00_FF00_FF00,
        0xFFFF_0000_FFFF_0000,
        0xFFFF_FFFF_0000_0000,
    ];
    let mut s = 0u64;
    for (b, sel) in POS_BITS.iter().enumerate() {
        s += ((m & sel).count_ones() as u64) << b;
    }
    s
}

/// Statistics of the set bits of `words` in columns `x0..x1`: their number, the sum of their
/// columns, the sum of `intensity` over them and the first and last of them.
#[inline]
fn span_stats(
    kernels: Kernels,
    words: &[u64],
    intensity: &[u8],
    x0: usize,
    x1: usize,
) -> (u64, u64, u64, u32, u32) {
    let (mut area, mut sum_x, mut sum_i) = (0u64, 0u64, 0u64);
    let (mut first, mut last) = (u32::MAX, 0u32);
    for k in x0 / 64..=(x1 - 1) / 64 {
        let m = words.get(k).copied().unwrap_or(0) & range_mask(k, x0, x1);
        if m == 0 {
            continue;
        }
        let base = (k * 64) as u64;
        let n = m.count_ones() as u64;
        area += n;
        sum_x += base * n + bit_position_sum(m);
        let px = intensity.get(k * 64..).unwrap_or_default();
        sum_i += kernels.masked_sum(&px[..px.len().min(64)], m);
        first = first.min((base + m.trailing_zeros() as u64) as u32);
        last = (base + 63 - m.leading_zeros() as u64) as u32;
    }
    (area, sum_x, sum_i, first, last)
}

/// Appends the runs of set bits of `a | b` (row bitmasks of `width` pixels, bits past the row
/// 0) to `spans` as `(x0, x1)` pairs.
#[inline]
fn or_runs(a: Option<&[u64]>, b: &[u64], width: usize, spans: &mut Vec<(u32, u32)>) {
    let mut in_run = false;
    let mut start = 0usize;
    for (k, &wb) in b.iter().enumerate() {
        let m = wb | a.and_then(|a| a.get(k)).copied().unwrap_or(0);
        let mut t = m ^ ((m << 1) | in_run as u64);
        while t != 0 {
            let x = k * 64 + t.trailing_zeros() as usize;
            if in_run {
                spans.push((start as u32, x as u32));
            } else {
                start = x;
            }
            in_run = !in_run;
            t &= t - 1;
        }
    }
    if in_run {
        spans.push((start as u32, width as u32));
    }
}

/// Connected components of the nonzero pixels of `mask` by bands of two rows: one top-down
/// sweep over the bands `(2k, 2k + 1)` (the last one a single row when the height is odd).
///
/// Two pixels of adjacent columns are 8-adjacent whichever of the band's two rows each is on,
/// so the foreground of a band inside one run of `row 2k | row 2k + 1` is one connected piece
/// (a *band run*), and no piece crosses a gap of that union. Each band run gets its statistics
/// once (from prefix sums over the band's columns when its runs are short, from word
/// operations otherwise) and joins the union-find forest of provisional labels once, through
/// the band runs above whose bottom-row pixels touch its top-row pixels. A band run with no
/// pixel on the top row cannot touch the band above: it starts a new label after those of the
/// band's other new runs, so that the labels are numbered in raster order of their first
/// pixel, as the regions are. The cost is per band run, about half as many as there are runs
/// of `row | row above`: a one-pixel checkerboard is one band run per band.
fn label_mask(
    kernels: Kernels,
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    min_area: u64,
    scratch: &mut RegionScratch,
    out: &mut Vec<Region>,
    labels: Option<&mut LabelImage>,
) {
    #[cfg(target_arch = "x86_64")]
    if kernels.is_avx512() {
        // SAFETY: the level guarantees AVX-512 F, BW, VL, POPCNT and BMI1 (and so AVX2) on
        // this CPU.
        unsafe { label_mask_avx512(kernels, mask, intensity, min_area, scratch, out, labels) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if kernels.level() == Dispatch::Avx2 {
        // SAFETY: the level guarantees AVX2, POPCNT and BMI1 on this CPU.
        unsafe { label_mask_avx2(kernels, mask, intensity, min_area, scratch, out, labels) };
        return;
    }
    label_mask_impl(
        kernels,
        mask,
        intensity,
        min_area,
        scratch,
        out,
        labels,
        band_prefix,
    );
}

/// [`label_mask`] compiled for AVX2, with the AVX2 prefix sums.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt,bmi1")]
unsafe fn label_mask_avx2(
    kernels: Kernels,
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    min_area: u64,
    scratch: &mut RegionScratch,
    out: &mut Vec<Region>,
    labels: Option<&mut LabelImage>,
) {
    label_mask_impl(
        kernels,
        mask,
        intensity,
        min_area,
        scratch,
        out,
        labels,
        // SAFETY: AVX2 is enabled in this function, and so in the closure inlined into it.
        |rows, w, prefix| unsafe { band_prefix_avx2(rows, w, prefix) },
    );
}

/// [`label_mask`] compiled for AVX-512, so that its masked sums inline (AVX2 prefix sums).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx2,popcnt,bmi1")]
unsafe fn label_mask_avx512(
    kernels: Kernels,
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    min_area: u64,
    scratch: &mut RegionScratch,
    out: &mut Vec<Region>,
    labels: Option<&mut LabelImage>,
) {
    label_mask_impl(
        kernels,
        mask,
        intensity,
        min_area,
        scratch,
        out,
        labels,
        // SAFETY: AVX2 is enabled in this function, and so in the closure inlined into it.
        |rows, w, prefix| unsafe { band_prefix_avx2(rows, w, prefix) },
    );
}

/// The widest frame whose bands may use prefix sums: a band run's sums of columns (at most
/// `2 * w * w / 2`) and its two rows' counts (16 bits each) then fit the 32-bit prefixes.
const PREFIX_MAX_WIDTH: usize = 32768;

/// One band for [`band_prefix`]: the padded bitmasks of its two rows (column `x` at bit
/// `x + 64`; the bottom row all 0 when the band has one row) and their grey levels.
#[derive(Clone, Copy)]
struct BandRows<'a> {
    top: &'a [u64],
    bottom: &'a [u64],
    top_px: &'a [u8],
    bottom_px: &'a [u8],
}

/// Prefix sums over the columns of a band, each `w + 1` long (entry `x` sums columns `0..x`):
/// `count` the pixels of the top row (low 16 bits) and of the bottom row (high 16 bits),
/// `sum_x` their columns and `sum_i` their grey levels, all wrapping. Differences of two
/// entries are exact for `w <= PREFIX_MAX_WIDTH`.
#[derive(Debug, Clone, Default)]
struct Prefix {
    count: Vec<u32>,
    sum_x: Vec<u32>,
    sum_i: Vec<u32>,
}

impl Prefix {
    /// Empties the sums and reserves room for `w + 1` entries (plus one block of eight).
    fn reset(&mut self, w: usize) {
        for v in [&mut self.count, &mut self.sum_x, &mut self.sum_i] {
            v.clear();
            v.reserve(w + 9);
            v.push(0);
        }
    }

    /// Appends columns `from..w` pixel by pixel.
    fn finish_scalar(&mut self, rows: BandRows<'_>, from: usize, w: usize) {
        let last = |v: &Vec<u32>| v.last().copied().unwrap_or(0);
        let (mut c, mut sx, mut si) = (last(&self.count), last(&self.sum_x), last(&self.sum_i));
        for x in from..w {
            let bit = |m: &[u64]| m.get(x / 64 + 1).map_or(0, |&m| (m >> (x % 64)) as u32 & 1);
            let (a, b) = (bit(rows.top), bit(rows.bottom));
            let px = |row: &[u8]| row.get(x).copied().unwrap_or(0) as u32;
            c = c.wrapping_add(a | (b << 16));
            sx = sx.wrapping_add((x as u32).wrapping_mul(a + b));
            si = si.wrapping_add(a * px(rows.top_px) + b * px(rows.bottom_px));
            self.count.push(c);
            self.sum_x.push(sx);
            self.sum_i.push(si);
        }
    }

    /// The statistics of columns `x0..x1` (`x0 <= x1 <= w`).
    #[inline]
    fn band_stats(&self, x0: usize, x1: usize) -> BandStats {
        let d = |v: &Vec<u32>| {
            let (a, b) = (v.get(x0).copied(), v.get(x1).copied());
            b.unwrap_or(0).wrapping_sub(a.unwrap_or(0))
        };
        let c = d(&self.count);
        BandStats {
            top: (c & 0xFFFF) as u64,
            bottom: (c >> 16) as u64,
            sum_x: d(&self.sum_x) as u64,
            sum_i: d(&self.sum_i) as u64,
        }
    }
}

/// Fills `prefix` for the band `rows` of `w` columns, pixel by pixel (the portable path).
fn band_prefix(rows: BandRows<'_>, w: usize, prefix: &mut Prefix) {
    prefix.reset(w);
    prefix.finish_scalar(rows, 0, w);
}

/// [`band_prefix`] eight columns per step: the bits of both rows spread to 32-bit lanes, the
/// lanes' values summed in place (three shifted adds) and carried from block to block.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn band_prefix_avx2(rows: BandRows<'_>, w: usize, prefix: &mut Prefix) {
    use std::arch::x86_64::*;
    prefix.reset(w);
    let blocks = w / 8;
    let (Some(ta), Some(tb)) = (
        rows.top_px.get(..blocks * 8),
        rows.bottom_px.get(..blocks * 8),
    ) else {
        prefix.finish_scalar(rows, 0, w);
        return;
    };
    let sel = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    let step = _mm256_set1_epi32(8);
    let one = _mm256_set1_epi32(1);
    let high = _mm256_set1_epi32(1 << 16);
    let last = _mm256_set1_epi32(7);
    let mut xs = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let (mut cc, mut cx, mut ci) = (
        _mm256_setzero_si256(),
        _mm256_setzero_si256(),
        _mm256_setzero_si256(),
    );
    /// The inclusive prefix sum of the eight lanes of `v`, plus `carry` (all lanes equal).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn scan(v: __m256i, carry: __m256i) -> __m256i {
        let v = _mm256_add_epi32(v, _mm256_slli_si256::<4>(v));
        let v = _mm256_add_epi32(v, _mm256_slli_si256::<8>(v));
        // Lane 3 of the low half added to every lane of the high half.
        let t = _mm256_shuffle_epi32::<0xFF>(v);
        let t = _mm256_permute2x128_si256::<0x08>(t, t);
        _mm256_add_epi32(_mm256_add_epi32(v, t), carry)
    }
    /// All ones in lane `i` where bit `i` of `bits` is set.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn lanes(bits: u64, sel: __m256i) -> __m256i {
        let v = _mm256_and_si256(_mm256_set1_epi32(bits as i32), sel);
        _mm256_cmpeq_epi32(v, sel)
    }
    /// Eight grey levels as 32-bit lanes.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn grey(p: &[u8]) -> __m256i {
        let mut q = [0u8; 8];
        q.copy_from_slice(&p[..8]);
        _mm256_cvtepu8_epi32(_mm_set_epi64x(0, i64::from_le_bytes(q)))
    }
    let (count, sum_x, sum_i) = (&mut prefix.count, &mut prefix.sum_x, &mut prefix.sum_i);
    // Entries 1..=8 * blocks, written in place after the 0 that `reset` pushed, within the
    // room it reserved (w + 9 entries).
    let (pc, px, pi) = (
        count.spare_capacity_mut().as_mut_ptr().cast::<__m256i>(),
        sum_x.spare_capacity_mut().as_mut_ptr().cast::<__m256i>(),
        sum_i.spare_capacity_mut().as_mut_ptr().cast::<__m256i>(),
    );
    for (b, (pa, pb)) in ta.chunks_exact(8).zip(tb.chunks_exact(8)).enumerate() {
        let x = b * 8;
        let byte = |m: &[u64]| m.get(x / 64 + 1).map_or(0, |&m| (m >> (x % 64)) & 0xFF);
        let (ma, mb) = (lanes(byte(rows.top), sel), lanes(byte(rows.bottom), sel));
        let (ia, ib) = (grey(pa), grey(pb));
        let vc = _mm256_or_si256(_mm256_and_si256(ma, one), _mm256_and_si256(mb, high));
        let vx = _mm256_add_epi32(_mm256_and_si256(ma, xs), _mm256_and_si256(mb, xs));
        let vi = _mm256_add_epi32(_mm256_and_si256(ma, ia), _mm256_and_si256(mb, ib));
        let (sc, sx, si) = (scan(vc, cc), scan(vx, cx), scan(vi, ci));
        // SAFETY: block `b` is entries 1 + 8b..9 + 8b, below w + 9, inside the reserved
        // spare capacity of each vector.
        unsafe {
            _mm256_storeu_si256(pc.add(b), sc);
            _mm256_storeu_si256(px.add(b), sx);
            _mm256_storeu_si256(pi.add(b), si);
        }
        cc = _mm256_permutevar8x32_epi32(sc, last);
        cx = _mm256_permutevar8x32_epi32(sx, last);
        ci = _mm256_permutevar8x32_epi32(si, last);
        xs = _mm256_add_epi32(xs, step);
    }
    // SAFETY: entries 1..=8 * blocks were all written above, within the capacity.
    unsafe {
        count.set_len(1 + blocks * 8);
        sum_x.set_len(1 + blocks * 8);
        sum_i.set_len(1 + blocks * 8);
    }
    prefix.finish_scalar(rows, blocks * 8, w);
}

/// Bits `pos..pos + 64` of the padded bitmask `m` (0 past its end).
#[inline(always)]
fn window(m: &[u64], pos: usize) -> u64 {
    let (i, s) = (pos / 64, pos % 64);
    let lo = m.get(i).copied().unwrap_or(0) >> s;
    let hi = (m.get(i + 1).copied().unwrap_or(0) << 1) << (63 - s);
    lo | hi
}

/// The bits of a 64-bit window starting at `pos` that lie in `r0..r1` (all in one frame).
#[inline(always)]
fn window_range(pos: usize, r0: usize, r1: usize) -> u64 {
    let below = |n: usize| match n.saturating_sub(pos) {
        0 => 0,
        n if n >= 64 => u64::MAX,
        n => u64::MAX >> (64 - n),
    };
    below(r1) & !below(r0)
}

/// Whether a set bit of the padded bitmask `top` in columns `x0..x1` is 8-adjacent to a set
/// bit of the padded bitmask `above` (the row above) in columns `q0..q1` (`q0 <= x1`,
/// `x0 <= q1`). Columns `x0 - 1`, `x1`, `q0 - 1` and `q1` hold no set bit of their row.
#[inline(always)]
fn touches(top: &[u64], above: &[u64], (x0, x1): (usize, usize), (q0, q1): (usize, usize)) -> bool {
    // Every adjacent pair lies in columns max(x0, q0) - 1 ..= min(x1, q1), padded by 64.
    let end = x1.min(q1) + 64;
    let mut pos = x0.max(q0) + 63;
    loop {
        let a = window(top, pos) & window_range(pos, x0 + 64, x1 + 64);
        let c = window(above, pos) & window_range(pos, q0 + 64, q1 + 64);
        let near = a | (a << 1) | (a >> 1);
        if pos + 63 >= end {
            return near & c != 0;
        }
        // Bit 63's right neighbour is in the next window, which starts at bit 62.
        if near & c & (u64::MAX >> 1) != 0 {
            return true;
        }
        pos += 62;
    }
}

/// The body of [`label_mask`], inlined into each build of it; `prefix` fills a band's prefix
/// sums as [`band_prefix`] does.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn label_mask_impl(
    kernels: Kernels,
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    min_area: u64,
    scratch: &mut RegionScratch,
    out: &mut Vec<Region>,
    labels: Option<&mut LabelImage>,
    prefix: impl Fn(BandRows<'_>, usize, &mut Prefix),
) {
    let (w, h) = (mask.width(), mask.height());
    let nw = words_for(w);
    let RegionScratch {
        top,
        bottom,
        above,
        row_words,
        groups,
        spans,
        segs,
        parent,
        acc,
        label_of,
        deferred,
        prefix: sums,
        ..
    } = scratch;
    let keep_words = labels.is_some();
    out.clear();
    parent.clear();
    acc.clear();
    groups.clear();
    row_words.clear();
    // Padded bitmasks: column x at bit x + 64, a zero word on either side.
    for m in [&mut *top, &mut *bottom, &mut *above] {
        m.clear();
        m.resize(nw + 2, 0);
    }
    let words = 1..nw + 1;
    // Band runs of the band above (`None` when it has no foreground).
    let mut prev: Option<(usize, usize)> = None;
    for k in 0..h.div_ceil(2) {
        let (ya, yb) = (2 * k, 2 * k + 1);
        let (top_px, bottom_px) = (intensity.row(ya), intensity.row(yb.min(h - 1)));
        let mut n = kernels.bits(mask.row(ya), &NONZERO, &mut top[words.clone()]);
        if keep_words {
            row_words.extend_from_slice(&top[words.clone()]);
        }
        if yb < h {
            n += kernels.bits(mask.row(yb), &NONZERO, &mut bottom[words.clone()]);
            if keep_words {
                row_words.extend_from_slice(&bottom[words.clone()]);
            }
        } else {
            bottom.fill(0);
        }
        if n == 0 {
            prev = None;
            std::mem::swap(bottom, above);
            continue;
        }
        spans.clear();
        or_runs(Some(&top[words.clone()]), &bottom[words.clone()], w, spans);
        let fast = w <= PREFIX_MAX_WIDTH && spans.len() * 16 >= w;
        if fast {
            let rows = BandRows {
                top: &top[..],
                bottom: &bottom[..],
                top_px,
                bottom_px,
            };
            prefix(rows, w, sums);
        }
        let stats = |x0: usize, x1: usize| {
            if fast {
                sums.band_stats(x0, x1)
            } else {
                let (ta, tx, ti, _, _) = span_stats(kernels, &top[words.clone()], top_px, x0, x1);
                let (ba, bx, bi, _, _) =
                    span_stats(kernels, &bottom[words.clone()], bottom_px, x0, x1);
                BandStats {
                    top: ta,
                    bottom: ba,
                    sum_x: tx + bx,
                    sum_i: ti + bi,
                }
            }
        };
        let (y, ya32) = (k as u32, ya as u32);
        let cur_start = groups.len();
        deferred.clear();
        let (mut gi, ge) = prev.unwrap_or((0, 0));
        for (i, &(x0, x1)) in spans.iter().enumerate() {
            let (r0, r1) = (x0 as usize, x1 as usize);
            let st = stats(r0, r1);
            let mut root = NONE;
            if st.top == 0 {
                // No pixel on the top row: a new label, numbered after the band's others.
                deferred.push(i as u32);
            } else {
                // The band runs above that end before this one can touch them.
                while groups.get(gi).is_some_and(|g| gi < ge && g.x1 < x0) {
                    gi += 1;
                }
                let mut j = gi;
                while let Some(&g) = groups.get(j).filter(|g| j < ge && g.x0 <= x1) {
                    if touches(top, above, (r0, r1), (g.x0 as usize, g.x1 as usize)) {
                        root = join(parent, acc, root, g.label);
                    }
                    j += 1;
                }
                // The last band run above that reached this one may reach the next one too.
                gi = gi.max(j.saturating_sub(1));
                if root == NONE {
                    root = parent.len() as u32;
                    parent.push(root);
                    acc.push(Acc::new(x0, x1 - 1, ya32));
                }
                if let Some(a) = acc.get_mut(root as usize) {
                    a.add_band(st, x0, x1 - 1, ya32);
                }
            }
            groups.push(Group {
                x0,
                x1,
                y,
                label: root,
            });
        }
        for &i in deferred.iter() {
            let Some(g) = groups.get_mut(cur_start + i as usize) else {
                continue;
            };
            let st = stats(g.x0 as usize, g.x1 as usize);
            g.label = parent.len() as u32;
            parent.push(g.label);
            let mut a = Acc::new(g.x0, g.x1 - 1, ya32 + 1);
            a.add_band(st, g.x0, g.x1 - 1, ya32);
            acc.push(a);
        }
        prev = Some((cur_start, groups.len()));
        std::mem::swap(bottom, above);
    }
    final_labels(parent, acc, min_area, label_of, out);
    if let Some(labels) = labels {
        // Band after band, both rows in one pass: the band runs' labels where their row's
        // bits are set, 0 elsewhere (no relabelling pass after: the final label of each band
        // run is looked up once, and each segment painted once, for both rows of its band).
        let mut gi = 0;
        let nw = nw.max(1);
        labels.repaint(|data| {
            for (band, rows) in row_words.chunks(2 * nw).enumerate() {
                segs.clear();
                while let Some(g) = groups.get(gi).filter(|g| g.y as usize == band) {
                    let label = label_of.get(g.label as usize).copied().unwrap_or(0);
                    // Neighbours of one label make one segment (the bits between band runs
                    // are 0): dense noise is mostly one region, painted in long blocks.
                    match segs.last_mut() {
                        Some(last) if last.2 == label => last.1 = g.x1,
                        _ => segs.push((g.x0, g.x1, label)),
                    }
                    gi += 1;
                }
                let (top, bottom) = rows.split_at(nw.min(rows.len()));
                let bottom = (!bottom.is_empty()).then_some(bottom);
                kernels.paint_band(data, w, top, bottom, segs);
            }
        });
    }
}

/// The regions of the roots of the union-find forest `parent` (with `parent[p] <= p`) with
/// at least `min_area` pixels into `out`, in order of their root, and in `label_of[p]` the
/// label (index + 1 in `out`, or 0 when dropped) of every provisional label `p`.
fn final_labels(
    parent: &[u32],
    acc: &[Acc],
    min_area: u64,
    label_of: &mut Vec<u32>,
    out: &mut Vec<Region>,
) {
    label_of.clear();
    for (p, &q) in parent.iter().enumerate() {
        let q = q as usize;
        let label = if q == p {
            match acc.get(p) {
                Some(a) if a.area >= min_area => {
                    out.push(a.region());
                    out.len() as u32
                }
                _ => 0,
            }
        } else {
            label_of.get(q).copied().unwrap_or(0)
        };
        label_of.push(label);
    }
}

/// The nonzero grey levels.
const NONZERO: IntensitySet = IntensitySet::nonzero();

/// Appends the runs of set bits of the row bitmask `words` (bits past the row are 0) on row
/// `y`, each with the sum of `intensity` over it.
#[inline]
pub(crate) fn runs_from_bits(
    kernels: Kernels,
    words: &[u64],
    intensity: &[u8],
    y: u32,
    runs: &mut Vec<Run>,
) {
    #[cfg(target_arch = "x86_64")]
    if kernels.level() == Dispatch::Avx2 {
        // SAFETY: the level was checked to be supported by this CPU when it was resolved.
        unsafe { runs_from_bits_avx2(words, intensity, y, runs) };
        return;
    }
    runs_from_bits_with(words, intensity, y, runs, |x0, x1| {
        kernels.run_sum(intensity, x0, x1)
    });
}

/// [`runs_from_bits`] compiled for AVX2, with its run sums inline.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt,bmi1")]
unsafe fn runs_from_bits_avx2(words: &[u64], intensity: &[u8], y: u32, runs: &mut Vec<Run>) {
    runs_from_bits_with(words, intensity, y, runs, |x0, x1| {
        if intensity.len() >= 32 && x0 < x1 && x1 <= intensity.len() {
            // SAFETY: AVX2 is enabled here, `x0 < x1 <= intensity.len()` and the row is at
            // least 32 pixels long.
            unsafe { crate::simd::run_sum_avx2(intensity, x0, x1) }
        } else {
            intensity
                .get(x0..x1)
                .map_or(0, |px| px.iter().map(|&p| p as u64).sum())
        }
    });
}

/// [`runs_from_bits`] with `sum(x0, x1)` for the sum of `intensity[x0..x1]`.
#[inline(always)]
fn runs_from_bits_with(
    words: &[u64],
    intensity: &[u8],
    y: u32,
    runs: &mut Vec<Run>,
    sum: impl Fn(usize, usize) -> u64,
) {
    let mut push = |x0: usize, x1: usize| {
        runs.push(Run {
            x0: x0 as u32,
            x1: x1 as u32,
            y,
            sum: match intensity.get(x0..x1) {
                Some([p]) => *p as u64,
                Some(_) => sum(x0, x1),
                None => 0,
            },
        })
    };
    // All ones while inside a run (the pixel before word `k` is set), else 0.
    let mut inside = 0u64;
    let mut start = 0usize;
    let mut k = 0;
    let n = words.len();
    loop {
        // Words equal to `inside` hold no run boundary: skip them, four at a time first.
        while let Some(q) = words.get(k..k + 4) {
            if (q[0] ^ inside) | (q[1] ^ inside) | (q[2] ^ inside) | (q[3] ^ inside) != 0 {
                break;
            }
            k += 4;
        }
        while k < n && words[k] == inside {
            k += 1;
        }
        let Some(&m) = words.get(k) else {
            break;
        };
        // Bit i of `t` is set where pixel i differs from pixel i - 1: a run starts or ends.
        let mut t = m ^ ((m << 1) | (inside & 1));
        while t != 0 {
            let x = k * 64 + t.trailing_zeros() as usize;
            if inside != 0 {
                push(start, x);
            } else {
                start = x;
            }
            inside = !inside;
            t &= t - 1;
        }
        k += 1;
    }
    if inside != 0 {
        push(start, intensity.len());
    }
}

/// No provisional label yet.
const NONE: u32 = u32::MAX;

/// Labels the runs of `scratch.runs` (`scratch.rows` lists the rows that have runs, top down,
/// each with its runs left to right at `runs[start..end]`; the rows' ranges may come in any
/// order in `runs`, without overlapping) and writes the regions in raster order of their
/// first pixel into `out`, and the label image when asked for.
///
/// One sweep down the rows: each run of row `y` is merged with the runs of row `y - 1` that
/// touch it (8-connectivity) by a linear two-pointer walk. A run touching none starts a new
/// provisional label; the labels form a union-find forest (path halving, the smaller label
/// kept as the root, so a root is its component's first run in raster order). Statistics are
/// accumulated per provisional label as the runs arrive and merged when two labels join, so
/// they are never revisited per run.
/// The forest has one node per component start, not per run, and stays in cache even when
/// every run is one pixel long (noise, checkerboards).
pub(crate) fn label_runs(
    scratch: &mut RegionScratch,
    min_area: u64,
    out: &mut Vec<Region>,
    labels: Option<&mut LabelImage>,
) {
    let RegionScratch {
        runs,
        rows,
        parent,
        slot: run_label,
        acc,
        label_of,
        ..
    } = scratch;
    out.clear();
    parent.clear();
    acc.clear();
    run_label.clear();
    run_label.resize(runs.len(), NONE);
    let mut prev: Option<RowRuns> = None;
    for &row in rows.iter() {
        let (s, e) = (row.start as usize, row.end as usize);
        let above_range = prev
            .filter(|a| a.y + 1 == row.y)
            .map_or(0..0, |a| a.start as usize..a.end as usize);
        let (Some(cur), Some(above)) = (runs.get(s..e), runs.get(above_range.clone())) else {
            break;
        };
        // The two rows' runs are disjoint ranges of `runs`, in either order.
        let labels_of = if above_range.is_empty() || above_range.start < s {
            let (done, rest) = run_label.split_at_mut(s);
            rest.get_mut(..e - s).zip(done.get(above_range))
        } else {
            let (lo, hi) = run_label.split_at_mut(above_range.start);
            lo.get_mut(s..e).zip(hi.get(..above_range.len()))
        };
        let Some((cur_labels, above_labels)) = labels_of else {
            break;
        };
        let mut i = 0;
        for (run, label) in cur.iter().zip(cur_labels.iter_mut()) {
            // Skip the runs above that end before this one can touch them.
            while i < above.len() && above[i].x1 < run.x0 {
                i += 1;
            }
            let mut root = NONE;
            let mut k = i;
            while k < above.len() && above[k].x0 <= run.x1 {
                if let Some(&l) = above_labels.get(k) {
                    root = join(parent, acc, root, l);
                }
                k += 1;
            }
            // The last run above that touched this one may touch the next one too.
            i = i.max(k.saturating_sub(1));
            let (x0, x1) = (run.x0, run.x1 - 1);
            if root == NONE {
                root = parent.len() as u32;
                parent.push(root);
                acc.push(Acc::new(x0, x1, row.y));
            }
            *label = root;
            if let Some(a) = acc.get_mut(root as usize) {
                a.add_span(x0, x1, row.y, run.sum);
            }
        }
        prev = Some(row);
    }

    final_labels(parent, acc, min_area, label_of, out);
    if let Some(labels) = labels {
        // Every pixel written once, in raster order: zeros up to each run, its label over it.
        let w = labels.width();
        labels.repaint(|data| {
            for row in rows.iter() {
                let (s, e) = (row.start as usize, row.end as usize);
                let (Some(cur), Some(cur_labels)) = (runs.get(s..e), run_label.get(s..e)) else {
                    break;
                };
                let base = row.y as usize * w;
                for (run, &p) in cur.iter().zip(cur_labels) {
                    let label = label_of.get(p as usize).copied().unwrap_or(0);
                    let (x0, x1) = (base + run.x0 as usize, base + run.x1 as usize);
                    // Only ever forwards (rows top down, runs left to right).
                    if x0 >= data.len() {
                        data.resize(x0, 0);
                        data.resize(x1, label);
                    }
                }
            }
        });
    }
}

/// Moves the accumulated regions with at least `min_area` pixels into `out`, recording in
/// `label_of[k]` the label (index + 1, or 0 when dropped) of accumulator `k`.
fn finish(acc: &[Acc], label_of: &mut Vec<u32>, min_area: u64, out: &mut Vec<Region>) {
    label_of.clear();
    for a in acc {
        if a.area >= min_area {
            out.push(a.region());
            label_of.push(out.len() as u32);
        } else {
            label_of.push(0);
        }
    }
}

/// The thesis's region growing (Section 2.2) over rows `first_row..height` of `view`.
///
/// Seeds are taken in raster order (top row first, left to right) among the pixels not yet in
/// a region; a region grows from its seed through 8-connected neighbours whose grey level is
/// within `params.beta` of the *seed's* (as the thesis's text says; its Java compares with the
/// pixel being grown from instead, so its regions drift along gradients). Every pixel of the
/// rows ends up in exactly one region; regions smaller than `params.min_area` are then dropped.
/// Regions are written to `out` (cleared first) in order of their seed, which is their first
/// pixel in raster order. `first_row == height` is allowed and gives no regions. Returns the
/// number of regions.
pub fn grow_regions(
    view: GrayView<'_>,
    first_row: usize,
    params: &RegionParams,
    scratch: &mut RegionScratch,
    out: &mut Vec<Region>,
    labels: Option<&mut LabelImage>,
) -> Result<usize> {
    let (w, h) = (view.width(), view.height());
    if first_row > h {
        return Err(Error::param(
            "first_row",
            first_row,
            "must be at most the frame height",
        ));
    }
    if let Some(l) = &labels {
        l.check_size("label image", w, h)?;
    }
    check_indexable(w, h)?;
    out.clear();
    let RegionScratch {
        acc,
        label_of,
        pixels,
        queue,
        ..
    } = scratch;
    let rows = h - first_row;
    // pixels[i]: region (accumulator index + 1) of pixel i of rows first_row.., 0 = none yet.
    pixels.clear();
    pixels.resize(rows * w, 0);
    acc.clear();
    let beta = params.beta;
    for seed in 0..rows * w {
        if pixels[seed] != 0 {
            continue;
        }
        let (sx, sy) = (seed % w, seed / w);
        let seed_value = view.row(first_row + sy)[sx];
        let (lo, hi) = (
            seed_value.saturating_sub(beta),
            seed_value.saturating_add(beta),
        );
        let id = acc.len() as u32 + 1;
        let mut a = Acc::new(sx as u32, sx as u32, (first_row + sy) as u32);
        pixels[seed] = id;
        queue.clear();
        queue.push(seed as u32);
        while let Some(p) = queue.pop() {
            let (px, py) = (p as usize % w, p as usize / w);
            let y = first_row + py;
            a.add_span(px as u32, px as u32, y as u32, view.row(y)[px] as u64);
            for ny in py.saturating_sub(1)..(py + 2).min(rows) {
                let x0 = px.saturating_sub(1);
                let x1 = (px + 2).min(w);
                let row = &view.row(first_row + ny)[x0..x1];
                let marks = &mut pixels[ny * w + x0..ny * w + x1];
                for (i, (mark, &v)) in marks.iter_mut().zip(row).enumerate() {
                    if *mark == 0 && (lo..=hi).contains(&v) {
                        *mark = id;
                        queue.push((ny * w + x0 + i) as u32);
                    }
                }
            }
        }
        acc.push(a);
    }
    finish(acc, label_of, params.min_area, out);
    if let Some(labels) = labels {
        // Every pixel written once: 0 above `first_row`, then each pixel's region label.
        labels.repaint(|data| {
            data.resize(first_row * w, 0);
            data.extend(pixels.iter().map(|&id| {
                label_of
                    .get((id as usize).wrapping_sub(1))
                    .copied()
                    .unwrap_or(0)
            }));
        });
    }
    Ok(out.len())
}

/// Allocating [`grow_regions`]: the regions of rows `first_row..` of `view`.
pub fn find_grown_regions(
    view: GrayView<'_>,
    first_row: usize,
    params: &RegionParams,
) -> Result<Vec<Region>> {
    let mut out = Vec::new();
    grow_regions(
        view,
        first_row,
        params,
        &mut RegionScratch::default(),
        &mut out,
        None,
    )?;
    Ok(out)
}

/// Allocating [`connected_components`]: the regions and their label image.
pub fn label_components(
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    params: &RegionParams,
) -> Result<(Vec<Region>, LabelImage)> {
    let mut out = Vec::new();
    let labels = label_components_with(
        mask,
        intensity,
        params,
        &mut RegionScratch::default(),
        &mut out,
    )?;
    Ok((out, labels))
}

/// [`connected_components`] into a new label image, which it returns: the buffer is
/// allocated and written once, with no clearing pass first (cheaper than
/// [`LabelImage::new`] and then [`connected_components`]). The scratch is reused.
///
/// ```
/// use terrain_core::frame::GrayView;
/// use terrain_core::regions::{RegionParams, RegionScratch, label_components_with};
/// let mask = [255, 0, 0, 0, 0, 0, 255, 0, 255, 255];
/// let mask = GrayView::packed(&mask, 5, 2)?;
/// let (mut scratch, mut out) = (RegionScratch::default(), Vec::new());
/// let labels = label_components_with(mask, mask, &RegionParams::default(), &mut scratch, &mut out)?;
/// assert_eq!(labels.as_raw(), &[1, 0, 0, 0, 0, 0, 1, 0, 2, 2]);
/// # Ok::<(), terrain_core::Error>(())
/// ```
pub fn label_components_with(
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    params: &RegionParams,
    scratch: &mut RegionScratch,
    out: &mut Vec<Region>,
) -> Result<LabelImage> {
    let mut labels = LabelImage::unpainted(mask.width(), mask.height())?;
    connected_components(mask, intensity, params, scratch, out, Some(&mut labels))?;
    Ok(labels)
}

/// Allocating [`connected_components`] without a label image.
pub fn find_components(
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    params: &RegionParams,
) -> Result<Vec<Region>> {
    let mut out = Vec::new();
    connected_components(
        mask,
        intensity,
        params,
        &mut RegionScratch::default(),
        &mut out,
        None,
    )?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::{
        BandRows, Prefix, RegionScratch, Run, band_prefix, label_by_runs, label_mask,
        runs_from_bits, span_stats, touches,
    };
    use crate::frame::{GrayView, LabelImage};
    use crate::simd::{Dispatch, Kernels, words_for};

    /// A xorshift generator.
    fn rng(seed: u64) -> impl FnMut() -> u64 {
        let mut s = seed | 1;
        move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        }
    }

    /// The padded bitmask (column `x` at bit `x + 64`, a zero word on either side) of `on`.
    fn padded(on: &[bool]) -> Vec<u64> {
        let mut m = vec![0u64; words_for(on.len()) + 2];
        for (x, _) in on.iter().enumerate().filter(|(_, o)| **o) {
            m[x / 64 + 1] |= 1 << (x % 64);
        }
        m
    }

    /// Labels `mask` by bands and by runs at every level: the same regions in the same order
    /// and the same label image (painted over a stale one), for each of `min_areas`.
    fn bands_agree_with_runs(mask: &[u8], grey: &[u8], w: usize, h: usize, min_areas: &[u64]) {
        let (mv, gv) = (
            GrayView::packed(mask, w, h).unwrap(),
            GrayView::packed(grey, w, h).unwrap(),
        );
        let mut want = Vec::new();
        let mut want_labels = LabelImage::new(w, h).unwrap();
        let k0 = Kernels::new(Dispatch::Scalar).unwrap();
        for &min_area in min_areas {
            let mut s = RegionScratch::default();
            label_by_runs(
                k0,
                mv,
                gv,
                min_area,
                &mut s,
                &mut want,
                Some(&mut want_labels),
            );
            for d in Dispatch::available() {
                let k = Kernels::new(d).unwrap();
                let (mut got, mut plain) = (Vec::new(), Vec::new());
                let mut labels = LabelImage::new(w, h).unwrap();
                labels.as_raw_mut().fill(9);
                label_mask(k, mv, gv, min_area, &mut s, &mut got, Some(&mut labels));
                assert_eq!(got, want, "{d} {w}x{h} min_area {min_area}");
                assert_eq!(labels.as_raw(), want_labels.as_raw(), "{d} {w}x{h}");
                label_mask(k, mv, gv, min_area, &mut s, &mut plain, None);
                assert_eq!(plain, want, "{d} {w}x{h} min_area {min_area}");
            }
        }
    }

    /// Every mask of up to 10 pixels (every width and height with `w * h <= 10`, odd heights
    /// and one-row and one-column masks among them) and a third of those of 3x4, 4x3, 2x6 and
    /// 6x2 pixels, labelled by bands, equal labelling by runs: every diagonal across and
    /// inside a band, every band run without a top-row pixel.
    #[test]
    fn bands_equal_runs_on_every_small_mask() {
        let small = (1..=10usize).flat_map(|w| (1..=10 / w).map(move |h| (w, h, 1)));
        for (w, h, step) in small.chain([(3, 4, 3), (4, 3, 3), (2, 6, 3), (6, 2, 3)]) {
            let n = w * h;
            let grey: Vec<u8> = (0..n).map(|i| (i * 37 % 251) as u8 + 1).collect();
            for bits in (0u32..1 << n).step_by(step) {
                let mask: Vec<u8> = (0..n).map(|i| ((bits >> i) & 1) as u8 * 200).collect();
                let min_areas: &[u64] = if bits % 5 == 0 { &[1, 2, 3] } else { &[1] };
                bands_agree_with_runs(&mask, &grey, w, h, min_areas);
            }
        }
    }

    /// Random masks of every density, widths around the 64-pixel words and the 8-pixel
    /// blocks, odd and even heights: bands equal runs.
    #[test]
    fn bands_equal_runs_on_random_masks() {
        let mut next = rng(0x9E37_79B9_7F4A_7C15);
        for case in 0..300 {
            let w = match case % 3 {
                0 => 1 + (next() % 200) as usize,
                1 => [1, 7, 8, 9, 63, 64, 65, 127, 128, 129, 191, 193][case / 3 % 12],
                _ => 60 + (next() % 10) as usize,
            };
            let h = 1 + (next() % 13) as usize;
            let density = next() % 257;
            let mask: Vec<u8> = (0..w * h)
                .map(|_| {
                    if next() % 256 < density {
                        1 + (next() % 255) as u8
                    } else {
                        0
                    }
                })
                .collect();
            let grey: Vec<u8> = (0..w * h).map(|_| next() as u8).collect();
            bands_agree_with_runs(&mask, &grey, w, h, &[1, 2, 3]);
        }
    }

    /// Long band runs that touch the band above only at one pair of pixels far from their
    /// ends (so that the adjacency test scans several 64-bit windows), beside a checkerboard
    /// (one region) that keeps the runs short on average: bands equal runs, and the two long
    /// pieces join exactly when the pair is diagonal or vertical.
    #[test]
    fn long_band_runs_touch_only_where_their_pixels_do() {
        let (w, h) = (420, 4);
        for a in [
            0usize, 1, 61, 62, 63, 64, 65, 124, 125, 126, 127, 186, 187, 188, 250, 299,
        ] {
            for d in [-2i64, -1, 0, 1, 2] {
                let c = a as i64 + d;
                if !(0..300).contains(&c) {
                    continue;
                }
                let mut mask = vec![0u8; w * h];
                // Rows 0 and 3 full over columns 0..300; row 1 has one pixel at `c`, row 2
                // one at `a`: the bands are (0, 1) and (2, 3).
                for x in 0..300 {
                    mask[x] = 1;
                    mask[3 * w + x] = 1;
                }
                mask[w + c as usize] = 1;
                mask[2 * w + a] = 1;
                for y in 0..h {
                    for x in (310..w).filter(|x| (x + y) % 2 == 0) {
                        mask[y * w + x] = 1;
                    }
                }
                let grey: Vec<u8> = (0..w * h).map(|i| (i % 253) as u8).collect();
                bands_agree_with_runs(&mask, &grey, w, h, &[1, 100]);
                let (mv, gv) = (
                    GrayView::packed(&mask, w, h).unwrap(),
                    GrayView::packed(&grey, w, h).unwrap(),
                );
                for level in Dispatch::available() {
                    let mut out = Vec::new();
                    let k = Kernels::new(level).unwrap();
                    label_mask(
                        k,
                        mv,
                        gv,
                        100,
                        &mut RegionScratch::default(),
                        &mut out,
                        None,
                    );
                    let joined = d.abs() <= 1;
                    assert_eq!(out.len(), if joined { 2 } else { 3 }, "{level} a {a} d {d}");
                }
            }
        }
    }

    /// The prefix sums of a band (scalar and AVX2) give the statistics of word operations
    /// over any range of columns, on random rows of widths around the blocks and words.
    #[test]
    fn band_prefix_sums_match_word_statistics() {
        let mut next = rng(0xD1B5_4A32_D192_ED03);
        for case in 0..200 {
            let w = if case % 2 == 0 {
                1 + (next() % 300) as usize
            } else {
                [1, 7, 8, 9, 15, 16, 17, 63, 64, 65, 200][case / 2 % 11]
            };
            let (pa, pb): (Vec<bool>, Vec<bool>) = (0..w)
                .map(|_| (next().is_multiple_of(2), next().is_multiple_of(3)))
                .unzip();
            let (ga, gb): (Vec<u8>, Vec<u8>) = (0..w).map(|_| (next() as u8, next() as u8)).unzip();
            let (top, bottom) = (padded(&pa), padded(&pb));
            let rows = BandRows {
                top: &top,
                bottom: &bottom,
                top_px: &ga,
                bottom_px: &gb,
            };
            let mut sums = vec![Prefix::default()];
            band_prefix(rows, w, &mut sums[0]);
            #[cfg(target_arch = "x86_64")]
            if Dispatch::Avx2.is_supported() {
                let mut p = Prefix::default();
                // SAFETY: AVX2 is supported on this CPU.
                unsafe { super::band_prefix_avx2(rows, w, &mut p) };
                sums.push(p);
            }
            let k = Kernels::new(Dispatch::Scalar).unwrap();
            for _ in 0..20 {
                let x0 = (next() % w as u64) as usize;
                let x1 = x0 + 1 + (next() % (w - x0) as u64) as usize;
                let (ta, tx, ti, _, _) = span_stats(k, &top[1..], &ga, x0, x1);
                let (ba, bx, bi, _, _) = span_stats(k, &bottom[1..], &gb, x0, x1);
                for p in &sums {
                    assert_eq!(p.count.len(), w + 1, "width {w}");
                    let s = p.band_stats(x0, x1);
                    assert_eq!(
                        (s.top, s.bottom, s.sum_x, s.sum_i),
                        (ta, ba, tx + bx, ti + bi)
                    );
                }
            }
        }
    }

    /// The adjacency test of two band runs equals a pixel-by-pixel search, on random rows
    /// and every pair of runs that may touch (short ones and ones longer than a window).
    #[test]
    fn touches_equals_a_pixel_search() {
        let mut next = rng(0x2545_F491_4F6C_DD1D);
        for case in 0..300 {
            let w = 1 + (next() % 400) as usize;
            let fill = [2u64, 4, 16, 64][case % 4];
            let (mut a, mut c) = (vec![false; w], vec![false; w]);
            for v in a.iter_mut().chain(c.iter_mut()) {
                *v = !next().is_multiple_of(fill);
            }
            // Runs of a row: the stretches between its gaps (where its bits are 0), so that
            // the columns just outside a run are clear, as the test requires.
            let runs = |cut: u64, next: &mut dyn FnMut() -> u64| {
                let mut v = Vec::new();
                let mut x = 0;
                while x < w {
                    let x0 = x;
                    while x < w && (x == x0 || !next().is_multiple_of(cut)) {
                        x += 1;
                    }
                    v.push((x0, x));
                    x += 1;
                }
                v
            };
            let ra = runs(40, &mut next);
            let rc = runs(40, &mut next);
            // Clear the column after each run (the gap) in its row.
            for &(_, x1) in &ra {
                if x1 < w {
                    a[x1] = false;
                }
            }
            for &(_, x1) in &rc {
                if x1 < w {
                    c[x1] = false;
                }
            }
            let (pa, pc) = (padded(&a), padded(&c));
            for &(x0, x1) in &ra {
                for &(q0, q1) in rc.iter().filter(|&&(q0, q1)| q0 <= x1 && x0 <= q1) {
                    let want = (x0..x1).any(|x| {
                        a[x] && (x.saturating_sub(1)..(x + 2).min(w))
                            .any(|y| (q0..q1).contains(&y) && c[y])
                    });
                    assert_eq!(
                        touches(&pa, &pc, (x0, x1), (q0, q1)),
                        want,
                        "{x0}..{x1} {q0}..{q1}"
                    );
                }
            }
        }
    }

    /// Runs found from bitmasks (long runs across words, runs ending at the row's end, words
    /// skipped four at a time, one-pixel runs) equal a pixel-by-pixel scan, with their sums.
    #[test]
    fn runs_from_bits_match_a_pixel_scan() {
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for case in 0..400 {
            let w = 1 + (next() % 700) as usize;
            let nw = words_for(w);
            let pixels: Vec<u8> = (0..w).map(|_| next() as u8).collect();
            // Stretches of set and clear pixels of random lengths, some very long.
            let mut on = vec![false; w];
            let mut x = 0;
            let mut state = case % 2 == 0;
            while x < w {
                let len = match next() % 4 {
                    0 => 1,
                    1 => 1 + (next() % 8) as usize,
                    2 => 1 + (next() % 100) as usize,
                    _ => 1 + (next() % 400) as usize,
                };
                for p in on.iter_mut().skip(x).take(len) {
                    *p = state;
                }
                x += len;
                state = !state;
            }
            let mut words = vec![0u64; nw];
            for (x, _) in on.iter().enumerate().filter(|(_, o)| **o) {
                words[x / 64] |= 1 << (x % 64);
            }
            let mut want = Vec::new();
            let mut x = 0;
            while x < w {
                if on[x] {
                    let x0 = x;
                    while x < w && on[x] {
                        x += 1;
                    }
                    let sum = pixels[x0..x].iter().map(|&p| p as u64).sum::<u64>();
                    want.push((x0 as u32, x as u32, sum));
                } else {
                    x += 1;
                }
            }
            for d in Dispatch::available() {
                let mut runs: Vec<Run> = Vec::new();
                runs_from_bits(Kernels::new(d).unwrap(), &words, &pixels, 9, &mut runs);
                let got: Vec<_> = runs.iter().map(|r| (r.x0, r.x1, r.sum)).collect();
                assert_eq!(got, want, "{d} case {case} width {w}");
                assert!(runs.iter().all(|r| r.y == 9));
            }
        }
    }
}
