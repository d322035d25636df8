//! Regions: 8-connected region growing and connected components with per-region statistics.
//!
//! Two kernels, both writing their regions into a caller's `Vec` and reusing a
//! [`RegionScratch`], so that a frame allocates nothing once the buffers have grown:
//! - [`grow_regions`]: the thesis's seeded region growing (Section 2.2) on a grey frame.
//! - [`connected_components`]: the fast path for a two-level image such as the landmark mask,
//!   where region growing amounts to 8-connected components. One top-down sweep over row
//!   bitmasks: the foreground of a row is cut into *groups* by the runs of `row | row above`
//!   (inside one such run everything is 8-connected), each group's statistics come from word
//!   operations (population counts, masked sums), and each group joins a union-find forest of
//!   provisional labels once. Its cost follows the number of groups, not of pixels or runs, so
//!   worst-case masks stay cheap (a one-pixel checkerboard is one group per row). It writes a
//!   label image only when asked for, with masked stores from the row bitmasks. When a sample
//!   of rows shows long runs (8 pixels or more on average, as on landmark masks) it labels by
//!   runs instead (`label_runs`), which is then the faster; both give the same regions.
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

/// The foreground pixels of one row that lie in one run of `row | row above` (columns
/// `x0..x1`; the first and last are foreground), all in one component, with its provisional
/// label.
#[derive(Debug, Clone, Copy)]
struct Group {
    x0: u32,
    x1: u32,
    y: u32,
    label: u32,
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

    /// Adds `area` pixels of row `y` between columns `x0..=x1` (both foreground) whose
    /// columns sum to `sum_x` and intensities to `sum_i`.
    #[inline]
    fn add_row_stats(&mut self, area: u64, sum_x: u64, sum_i: u64, x0: u32, x1: u32, y: u32) {
        self.area += area;
        self.sum_x += sum_x;
        self.sum_y += area * y as u64;
        self.sum_i += sum_i;
        let b = &mut self.bbox;
        b.x0 = b.x0.min(x0);
        b.x1 = b.x1.max(x1);
        b.y0 = b.y0.min(y);
        b.y1 = b.y1.max(y);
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
    /// The bitmask of the row above (connected components).
    above: Vec<u64>,
    /// Every row's bitmask, kept for painting a label image.
    row_words: Vec<u64>,
    /// The groups of every row, in raster order.
    groups: Vec<Group>,
    /// The runs of `row | row above` of the current row.
    spans: Vec<(u32, u32)>,
    /// One row's groups as `(x0, x1, final label)`, for painting the label image.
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
/// sample rows), where labelling by groups ([`label_mask`]) beats labelling by runs. Both give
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

/// Whether any bit of `words` in columns `x0..x1` is set.
#[inline]
fn any_bits(words: &[u64], x0: usize, x1: usize) -> bool {
    x0 < x1
        && (x0 / 64..=(x1 - 1) / 64).any(|k| {
            words
                .get(k)
                .is_some_and(|&m| m & range_mask(k, x0, x1) != 0)
        })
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

/// Connected components of the nonzero pixels of `mask` by groups: one top-down sweep where
/// each row is joined with the row above through the runs of their union `row | above`.
///
/// Two pixels of adjacent columns are 8-adjacent whichever of the two rows each is on, so
/// the foreground of both rows inside one run of `row | above` is one connected piece, and no
/// piece crosses a gap of that union. Each such run makes one *group* of the row's
/// foreground: its statistics come from word operations on the bitmask (population counts for
/// the area and the column sum, a masked sum for the intensity), and it joins the union-find
/// forest of provisional labels once, through the groups of the row above inside the run.
/// The cost is per group, not per pixel run: a one-pixel checkerboard is one group per row.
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
        // SAFETY: the level guarantees AVX-512 F, BW, VL, POPCNT and BMI1 on this CPU.
        unsafe { label_mask_avx512(kernels, mask, intensity, min_area, scratch, out, labels) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if kernels.has_popcnt() {
        // SAFETY: the level guarantees POPCNT and BMI1 on this CPU.
        unsafe { label_mask_popcnt(kernels, mask, intensity, min_area, scratch, out, labels) };
        return;
    }
    label_mask_impl(kernels, mask, intensity, min_area, scratch, out, labels);
}

/// [`label_mask`] compiled with the POPCNT instruction (the counts of every group).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "popcnt,bmi1")]
unsafe fn label_mask_popcnt(
    kernels: Kernels,
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    min_area: u64,
    scratch: &mut RegionScratch,
    out: &mut Vec<Region>,
    labels: Option<&mut LabelImage>,
) {
    label_mask_impl(kernels, mask, intensity, min_area, scratch, out, labels);
}

/// [`label_mask`] compiled for AVX-512, so that its masked sums and label fills inline.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,popcnt,bmi1")]
unsafe fn label_mask_avx512(
    kernels: Kernels,
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    min_area: u64,
    scratch: &mut RegionScratch,
    out: &mut Vec<Region>,
    labels: Option<&mut LabelImage>,
) {
    label_mask_impl(kernels, mask, intensity, min_area, scratch, out, labels);
}

/// The body of [`label_mask`], inlined into each build of it.
#[inline(always)]
fn label_mask_impl(
    kernels: Kernels,
    mask: GrayView<'_>,
    intensity: GrayView<'_>,
    min_area: u64,
    scratch: &mut RegionScratch,
    out: &mut Vec<Region>,
    labels: Option<&mut LabelImage>,
) {
    let w = mask.width();
    let nw = words_for(w);
    let RegionScratch {
        words,
        above,
        row_words,
        groups,
        spans,
        segs,
        parent,
        acc,
        label_of,
        ..
    } = scratch;
    let keep_words = labels.is_some();
    out.clear();
    parent.clear();
    acc.clear();
    groups.clear();
    row_words.clear();
    words.clear();
    words.resize(nw, 0);
    above.clear();
    above.resize(nw, 0);
    // Groups of the row above (`None` when it has no foreground).
    let mut prev: Option<(usize, usize)> = None;
    for (y, (mrow, irow)) in mask.rows().zip(intensity.rows()).enumerate() {
        let y32 = y as u32;
        let n = kernels.bits(mrow, &NONZERO, words);
        if keep_words {
            row_words.extend_from_slice(words);
        }
        if n == 0 {
            prev = None;
            continue;
        }
        spans.clear();
        or_runs(prev.map(|_| &above[..]), words, w, spans);
        let cur_start = groups.len();
        let (mut gi, ge) = prev.unwrap_or((0, 0));
        for &(c0, c1) in spans.iter() {
            let (c0, c1) = (c0 as usize, c1 as usize);
            let (area, sum_x, sum_i, fx, lx) = span_stats(kernels, words, irow, c0, c1);
            if area == 0 {
                continue;
            }
            // The groups above that end before this span cannot reach it.
            while gi < ge && groups.get(gi).is_some_and(|g| (g.x1 as usize) <= c0) {
                gi += 1;
            }
            let mut root = NONE;
            let mut k = gi;
            while let Some(&g) = groups.get(k).filter(|g| k < ge && (g.x0 as usize) < c1) {
                let (g0, g1) = (g.x0 as usize, g.x1 as usize);
                // A group inside the span has its first pixel in it; one straddling the span
                // may only pass over it.
                if (g0 >= c0 && g1 <= c1) || any_bits(above, g0.max(c0), g1.min(c1)) {
                    let rk = find(parent, g.label);
                    if root == NONE {
                        root = rk;
                    } else if rk != root {
                        let (lo, hi) = (root.min(rk), root.max(rk));
                        parent[hi as usize] = lo;
                        let absorbed = acc[hi as usize];
                        acc[lo as usize].merge(&absorbed);
                        root = lo;
                    }
                }
                k += 1;
            }
            // A group above that runs past this span may reach the next one too.
            if k > gi && groups.get(k - 1).is_some_and(|g| g.x1 as usize > c1) {
                gi = k - 1;
            } else {
                gi = k;
            }
            if root == NONE {
                root = parent.len() as u32;
                parent.push(root);
                acc.push(Acc::new(fx, lx, y32));
            }
            if let Some(a) = acc.get_mut(root as usize) {
                a.add_row_stats(area, sum_x, sum_i, fx, lx, y32);
            }
            groups.push(Group {
                x0: fx,
                x1: lx + 1,
                y: y32,
                label: root,
            });
        }
        prev = Some((cur_start, groups.len()));
        std::mem::swap(words, above);
    }
    final_labels(parent, acc, min_area, label_of, out);
    if let Some(labels) = labels {
        // Every pixel written once, row after row: the groups' labels where their row's bits
        // are set, 0 elsewhere (no clearing pass first, no relabelling pass after: the final
        // label of each group is looked up once).
        let mut gi = 0;
        labels.repaint(|data| {
            for (y, bits) in row_words.chunks_exact(nw.max(1)).enumerate() {
                segs.clear();
                while let Some(g) = groups.get(gi).filter(|g| g.y as usize == y) {
                    let label = label_of.get(g.label as usize).copied().unwrap_or(0);
                    // Neighbours of one label make one segment (the bits between groups are
                    // 0): dense noise is mostly one region, painted in long blocks.
                    match segs.last_mut() {
                        Some(last) if last.2 == label => last.1 = g.x1,
                        _ => segs.push((g.x0, g.x1, label)),
                    }
                    gi += 1;
                }
                kernels.paint_row(data, w, bits, segs);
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
                    let rk = find(parent, l);
                    if root == NONE {
                        root = rk;
                    } else if rk != root {
                        let (lo, hi) = (root.min(rk), root.max(rk));
                        parent[hi as usize] = lo;
                        let absorbed = acc[hi as usize];
                        acc[lo as usize].merge(&absorbed);
                        root = lo;
                    }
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
    use super::{Run, runs_from_bits};
    use crate::simd::{Dispatch, Kernels, words_for};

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
