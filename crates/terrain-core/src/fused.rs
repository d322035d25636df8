//! The pipeline's single bottom-up pass over the ground: horizon counts and landmark runs from
//! one read of each row.
//!
//! Each row is loaded once and tested twice: the number of its pixels meeting the horizon
//! criterion and the bitmask of its landmark pixels. Rows go in short blocks, the blocks
//! bottom-up and the rows of a block top-down (the hardware prefetchers follow ascending
//! addresses). The lowest row whose count reaches the threshold is the horizon and the scan
//! stops with the block holding it, so the backdrop above is never read (but for the rest of
//! that block). The landmark bitmask of every row below it becomes runs (trailing-zero counts
//! find their ends), each with the sum of its grey levels, ready for [`crate::regions`]'
//! union-find over runs. No mask image is written.
//!
//! On frames smaller than [`PREFETCH_PIXELS`] the pass also prefetches the rows it will
//! read [`LEAD_BYTES`] or more ahead, a block at a time: when the frame is not in the caches
//! (a camera's new frame, or a call between other work) the blocks' descending order leaves the
//! hardware prefetchers behind and every block would wait for memory.
//!
//! [`ground_signature_walking`] asks for one line of every 4 KiB page of a frame before the
//! pass reads it: when the frame comes from memory after other work (OpenCV between two calls,
//! say), its page translations are gone from the TLBs too (and their page-table lines from the
//! caches; in a virtual machine each miss is a two-level walk). The signature and the scan
//! would meet them one page at a time, every 64 lines, each walk stalling the lines behind it;
//! asked for ahead, the walks overlap. The ground window's pages are asked for first, all at
//! once; the pages above it are asked for a few at a time between the window's rows, so that
//! their walks overlap the signature's reads of the window (the signature waits for memory,
//! and a burst of every page's prefetch first kept the core waiting for the walks instead).
//! Interleaved in one process, 64 MiB written before each call, 1280x720 and 1920x1080: the
//! burst alone (round 5) was 5-12 % faster than no page prefetch, and the split is 2.5-5 %
//! faster than the burst (in nine runs of ten; 0.5 % in the other); with the frames in L3
//! (their translations are not all in the TLBs: eight 1080p frames are 4,000 pages) 0-5 %
//! faster.

use crate::error::Result;
use crate::frame::GrayView;
use crate::ground::{GroundParams, GroundSignature, IntensitySet, signature_from_sums};
use crate::horizon::Horizon;
use crate::regions::{RegionScratch, RowRuns, runs_from_bits};
use crate::simd::{Kernels, words_for};

/// Scans `view` bottom-up as the module docs describe, leaving the landmark runs of the ground
/// rows in `scratch` for [`crate::regions::label_runs`]: `scratch.rows` in raster order, each
/// row's runs left to right at `scratch.runs[start..end]` (the blocks of rows come bottom-up in
/// `scratch.runs`). Returns the horizon (`None` when no row reaches `min_count`) and the number
/// of landmark pixels.
pub(crate) fn scan_ground(
    view: GrayView<'_>,
    kernels: Kernels,
    horizon_test: &IntensitySet,
    min_count: usize,
    landmark_test: &IntensitySet,
    scratch: &mut RegionScratch,
) -> (Option<Horizon>, usize) {
    let RegionScratch {
        runs,
        rows,
        rows_up,
        words,
        ..
    } = scratch;
    runs.clear();
    rows_up.clear();
    let nw = words_for(view.width()).max(1);
    let block = block_rows(view.width());
    words.clear();
    words.resize(block * nw, 0);
    let mut counts = [(0usize, 0usize); MAX_BLOCK];
    let mut horizon = None;
    let mut landmark_pixels = 0;
    let lead = prefetch_lead(view.width(), view.height(), block);
    let mut top = view.height();
    while top > 0 {
        let first = top.saturating_sub(block);
        if lead > 0 {
            for y in first.saturating_sub(lead)..top.saturating_sub(lead) {
                prefetch(view.row(y));
            }
        }
        let counts = &mut counts[..top - first];
        kernels.count_and_bits_rows(view, first..top, horizon_test, landmark_test, words, counts);
        // The lowest row of the block that meets the count is the horizon: it and the rows
        // above it are backdrop.
        let found = counts.iter().rposition(|&(c, _)| c >= min_count);
        let ground = found.map_or(0, |i| i + 1);
        for (i, (&(_, n), bits)) in counts
            .iter()
            .zip(words.chunks_exact(nw))
            .enumerate()
            .skip(ground)
        {
            if n != 0 {
                let y = first + i;
                let start = runs.len() as u32;
                runs_from_bits(kernels, bits, view.row(y), y as u32, runs);
                rows_up.push(RowRuns {
                    y: y as u32,
                    start,
                    end: runs.len() as u32,
                });
                landmark_pixels += n;
            }
        }
        if let Some(i) = found {
            horizon = Some(Horizon {
                row: first + i,
                count: counts[i].0,
            });
            break;
        }
        top = first;
    }
    // Raster order (top row first) for the labelling: the blocks in reverse order (a block
    // starts where `y` drops), the rows of each in order.
    rows.clear();
    let mut end = rows_up.len();
    while end > 0 {
        let mut start = end - 1;
        while start > 0 && rows_up[start - 1].y < rows_up[start].y {
            start -= 1;
        }
        rows.extend_from_slice(&rows_up[start..end]);
        end = start;
    }
    (horizon, landmark_pixels)
}

/// The most rows in a block.
const MAX_BLOCK: usize = 32;

/// Frames of at least this many pixels (128 Ki) are not prefetched by [`scan_ground`]: their
/// blocks are long enough for the hardware prefetchers, and a burst of a block's prefetches
/// costs more than it saves when the frame is in the caches (640x480: 5 % slower hot, 3-6 %
/// faster cold; 200x150 and 320x240: 2-6 % slower hot, 1.2x faster cold). The AVX2 row kernel
/// prefetches frames of 512 Ki pixels and more itself.
const PREFETCH_PIXELS: usize = 1 << 17;

/// How far ahead (in bytes of the frame, at least) [`scan_ground`] prefetches rows: more than a
/// memory latency's worth of the pass's work at its fastest (a 200-pixel row takes about 50
/// ns), and small enough that the rows prefetched above the horizon for nothing cost little.
const LEAD_BYTES: usize = 2048;

/// The rows between a block and the block [`scan_ground`] prefetches while testing it: a
/// whole number of blocks covering at least [`LEAD_BYTES`]; 0 (no prefetching) on frames of
/// [`PREFETCH_PIXELS`] or more.
fn prefetch_lead(width: usize, height: usize, block: usize) -> usize {
    if width.saturating_mul(height) >= PREFETCH_PIXELS {
        return 0;
    }
    let block_bytes = (block * width).max(1);
    block * LEAD_BYTES.div_ceil(block_bytes)
}

/// Bytes of a page: the unit of a TLB entry (x86-64's small pages).
const PAGE_BYTES: usize = 4096;

/// The ground signature of `view` over the window of `params`, as
/// [`crate::ground::ground_signature_with`] computes it (the same sums of the same rows), while
/// it asks for one line of every page the rows of `view` lie on ([`PagePlan`]): the window's
/// pages before its first row, the pages above it (bottom-up, the order
/// [`crate::pipeline::Pipeline::process`] reads them in) a few between each two rows of the
/// window. Errors as the signature does.
pub(crate) fn ground_signature_walking(
    view: GrayView<'_>,
    params: &GroundParams,
    kernels: Kernels,
) -> Result<GroundSignature> {
    let rows = params.rows_for(view.height())?;
    let bytes = view.as_bytes();
    let plan = PagePlan::new(view, rows);
    let ask = |offset: usize| prefetch_line(bytes.as_ptr().wrapping_add(offset));
    plan.window().for_each(ask);
    let mut above = plan.above();
    let (mut sum, mut sum_sq) = (0u64, 0u64);
    for y in view.height() - rows..view.height() {
        above.by_ref().take(plan.per_row).for_each(ask);
        let (s, q) = kernels.sums(view.row(y));
        sum += s;
        sum_sq += q;
    }
    // Nothing is left (`per_row` covers every page above the window): a guard only.
    above.for_each(ask);
    Ok(signature_from_sums(
        (rows * view.width()) as u64,
        sum,
        sum_sq,
    ))
}

/// Which pages [`ground_signature_walking`] asks for and when, as offsets into the view's
/// bytes: the bytes of the frame (from its first pixel to its last) split where the ground
/// window's first row starts.
#[derive(Debug, Clone, Copy)]
struct PagePlan {
    base: usize,
    /// Offset of the window's first row.
    split: usize,
    /// Bytes from the first pixel to the last.
    len: usize,
    /// Pages above the window to ask for before each row of the window.
    per_row: usize,
}

impl PagePlan {
    /// The plan for `view` with a ground window of its bottom `rows` rows (`1..=height`).
    fn new(view: GrayView<'_>, rows: usize) -> PagePlan {
        let (w, h, stride) = (view.width(), view.height(), view.stride());
        let bytes = view.as_bytes();
        let len = (h.saturating_sub(1) * stride + w).min(bytes.len());
        let split = (h.saturating_sub(rows) * stride).min(len);
        // `split` bytes overlap at most `split / PAGE_BYTES + 2` pages.
        let pages_above = if split == 0 {
            0
        } else {
            split / PAGE_BYTES + 2
        };
        PagePlan {
            base: bytes.as_ptr() as usize,
            split,
            len,
            per_row: pages_above.div_ceil(rows.max(1)),
        }
    }

    /// The window's pages, the last first.
    fn window(&self) -> impl Iterator<Item = usize> + use<> {
        let split = self.split;
        page_offsets(self.base + split, self.len - split).map(move |o| split + o)
    }

    /// The pages above the window, the last (lowest row) first.
    fn above(&self) -> impl Iterator<Item = usize> + use<> {
        page_offsets(self.base, self.split)
    }
}

/// The offsets of one line per page of `len` bytes at address `base`, the last first:
/// the start of every [`PAGE_BYTES`] page they overlap (the first page at `base` itself), so
/// one per page, pages between rows of a padded frame included.
fn page_offsets(base: usize, len: usize) -> impl Iterator<Item = usize> {
    let first_page = base / PAGE_BYTES;
    let pages = if len == 0 {
        0
    } else {
        (base + len - 1) / PAGE_BYTES - first_page + 1
    };
    (0..pages)
        .rev()
        .map(move |i| ((first_page + i) * PAGE_BYTES).max(base) - base)
}

/// Asks for the cache line holding `p` (a hint: it reads nothing and cannot fault).
#[inline]
fn prefetch_line(p: *const u8) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        // SAFETY: SSE is part of every x86-64 CPU, and a prefetch of any address is only a
        // hint (it reads nothing and cannot fault).
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p.cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// Asks for the cache lines of `row` (a hint: it reads nothing and cannot fault).
#[inline]
fn prefetch(row: &[u8]) {
    let start = row.as_ptr() as usize;
    let mut line = start & !63;
    while line < start + row.len() {
        prefetch_line(row.as_ptr().wrapping_add(line.wrapping_sub(start)));
        line += 64;
    }
}

/// The rows of one block of the scan: blocks are taken bottom-up and the rows inside a block
/// top-down, so that memory is read forwards in stretches of `block` rows (the hardware
/// prefetchers follow ascending addresses far better than descending ones: bottom-up row by
/// row ran at about half the bandwidth at 1080p). Rows above the horizon in its block are
/// read for nothing, so blocks stay short next to the frame: `width / 64` rows, 1 to
/// [`MAX_BLOCK`].
fn block_rows(width: usize) -> usize {
    (width / 64).clamp(1, MAX_BLOCK)
}

#[cfg(test)]
mod tests {
    use super::{
        LEAD_BYTES, PAGE_BYTES, PREFETCH_PIXELS, PagePlan, block_rows, ground_signature_walking,
        page_offsets, prefetch_lead,
    };
    use crate::frame::GrayView;
    use crate::ground::{GroundParams, GroundWindow, ground_signature_with};
    use crate::simd::{Dispatch, Kernels};
    use std::collections::BTreeSet;

    #[test]
    fn page_offsets_are_one_per_page_last_first() {
        for base in [0, 1, 64, 2047, 4095, 4096, 12_345] {
            for len in [0, 1, 2, 4095, 4096, 4097, 30_000, 921_600, 2_073_600] {
                let offsets: Vec<usize> = page_offsets(base, len).collect();
                let pages: Vec<usize> = offsets.iter().map(|o| (base + o) / PAGE_BYTES).collect();
                // Every 64th byte and the last one: every page they overlap has one.
                let bytes = (base..base + len)
                    .step_by(64)
                    .chain((base + len).checked_sub(1));
                let wanted: Vec<usize> = bytes
                    .filter(|&a| a >= base)
                    .map(|a| a / PAGE_BYTES)
                    .collect::<BTreeSet<_>>()
                    .into_iter()
                    .rev()
                    .collect();
                assert_eq!(pages, wanted, "{len} bytes at {base}");
                assert!(offsets.iter().all(|&o| o < len), "{len} bytes at {base}");
                assert!(
                    offsets
                        .iter()
                        .all(|&o| o == 0 || (base + o) % PAGE_BYTES == 0),
                    "{len} bytes at {base}"
                );
            }
        }
    }

    /// Views of every shape the plan must handle: packed and padded, one row or one column,
    /// sub-views whose bytes start and end inside pages, frames of many pages.
    fn views(data: &[u8]) -> Vec<GrayView<'_>> {
        let mut v = Vec::new();
        for (w, h, stride) in [
            (1, 1, 1),
            (5000, 3, 5000),
            (64, 200, 70),
            (100, 9, 1000),
            (1280, 720, 1280),
            (640, 480, 4096),
            (333, 1000, 4097),
        ] {
            let view = GrayView::new(&data[..(h - 1) * stride + w], w, h, stride).unwrap();
            v.push(view);
            v.push(view.sub_view(0, h - 1, w, 1).unwrap());
            if w > 3 && h > 2 {
                v.push(view.sub_view(3, 1, w - 3, h - 2).unwrap());
            }
        }
        v
    }

    #[test]
    fn the_walking_signature_is_the_signature() {
        let data: Vec<u8> = (0..5_000_000u64)
            .map(|i| (i.wrapping_mul(0x9E37_79B9) >> 13) as u8)
            .collect();
        for view in views(&data) {
            let h = view.height();
            let windows = [
                GroundWindow::BottomPart { divisor: 1 },
                GroundWindow::BottomPart { divisor: 6 },
                GroundWindow::BottomPart { divisor: 10_000 },
                GroundWindow::BottomRows(1),
                GroundWindow::BottomRows(h),
                GroundWindow::BottomRows(h + 1),
                GroundWindow::BottomRows(0),
            ];
            for window in windows {
                let params = GroundParams { window };
                for level in Dispatch::available() {
                    let k = Kernels::new(level).unwrap();
                    let walking = ground_signature_walking(view, &params, k);
                    let plain = ground_signature_with(view, &params, k);
                    assert_eq!(walking.is_ok(), plain.is_ok(), "{window:?}");
                    if let (Ok(a), Ok(b)) = (walking, plain) {
                        assert_eq!(a, b, "{}x{h} {window:?} {level:?}", view.width());
                    }
                }
            }
        }
    }

    #[test]
    fn the_plan_asks_for_every_page_by_the_windows_last_row() {
        let data = vec![7u8; 5_000_000];
        for view in views(&data) {
            let h = view.height();
            for rows in [1, (h / 6).max(1), h.div_ceil(2), h] {
                let plan = PagePlan::new(view, rows);
                let base = view.as_bytes().as_ptr() as usize;
                let window: Vec<usize> = plan.window().collect();
                let above: Vec<usize> = plan.above().collect();
                let page = |o: &usize| (base + o) / PAGE_BYTES;
                // Each part one offset per page, the last page first, inside the frame's bytes.
                for part in [&window, &above] {
                    assert!(part.windows(2).all(|p| page(&p[0]) > page(&p[1])));
                    assert!(part.iter().all(|&o| o < plan.len));
                }
                assert!(window.iter().all(|&o| o >= plan.split));
                assert!(above.iter().all(|&o| o < plan.split));
                // Together every page of the frame, from its first pixel to its last.
                let asked: BTreeSet<usize> = window.iter().chain(&above).map(page).collect();
                let wanted: BTreeSet<usize> =
                    (base / PAGE_BYTES..=(base + plan.len - 1) / PAGE_BYTES).collect();
                assert_eq!(asked, wanted, "{}x{h}, {rows} rows", view.width());
                // All of the pages above are asked for before the window's last row.
                assert!(above.len() <= plan.per_row * rows, "{}x{h}", view.width());
                assert_eq!(plan.split, (h - rows) * view.stride());
            }
        }
    }

    #[test]
    fn the_lead_is_whole_blocks_covering_the_lead_bytes() {
        for (w, h) in [(1, 1), (7, 3), (64, 48), (200, 150), (320, 240), (400, 300)] {
            let block = block_rows(w);
            let lead = prefetch_lead(w, h, block);
            assert!(w * h < PREFETCH_PIXELS, "{w}x{h}");
            assert_eq!(lead % block, 0, "{w}x{h}");
            assert!(lead * w >= LEAD_BYTES, "{w}x{h}: {lead} rows");
            assert!((lead - block) * w < LEAD_BYTES, "{w}x{h}: {lead} rows");
        }
        assert_eq!(prefetch_lead(200, 150, 3), 12);
        for (w, h) in [(640, 480), (1280, 720), (1920, 1080), (1 << 17, 1)] {
            assert_eq!(prefetch_lead(w, h, block_rows(w)), 0, "{w}x{h}");
        }
    }
}
