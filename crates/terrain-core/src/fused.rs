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
//! [`prefetch_pages`] asks for one line of every 4 KiB page of a frame before it is read: when
//! the frame comes from memory after other work (OpenCV between two calls, say), its page
//! translations are gone from the TLBs too (and their page-table lines from the caches; in a
//! virtual machine each miss is a two-level walk). The signature and the scan would meet them
//! one page at a time, every 64 lines, each walk stalling the lines behind it; asked for at
//! once, the walks overlap. Interleaved in one process, 64 MiB written before each call:
//! 1280x720 and 1920x1080 5-12 % faster; with the frame in the caches within 3 %.

use crate::frame::GrayView;
use crate::ground::IntensitySet;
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

/// Prefetches one line of every page the rows of `view` lie on, bottom row first (the order
/// [`crate::pipeline::Pipeline::process`] reads them in): every page's translation is looked
/// up at once, instead of one page at a time as the ground signature and [`scan_ground`]
/// reach it. A hint: it reads nothing and cannot fault.
pub(crate) fn prefetch_pages(view: GrayView<'_>) {
    let (w, h, stride) = (view.width(), view.height(), view.stride());
    let len = (h.saturating_sub(1) * stride + w).min(view.as_bytes().len());
    let bytes = &view.as_bytes()[..len];
    for offset in page_offsets(bytes.as_ptr() as usize, len) {
        prefetch_line(bytes.as_ptr().wrapping_add(offset));
    }
}

/// The offsets [`prefetch_pages`] asks for in `len` bytes at address `base`, the last first:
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
        LEAD_BYTES, PAGE_BYTES, PREFETCH_PIXELS, block_rows, page_offsets, prefetch_lead,
        prefetch_pages,
    };
    use crate::frame::GrayView;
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

    #[test]
    fn prefetch_pages_takes_any_view() {
        // A hint only: every size and stride, packed or not, and sub-views, run through.
        let data = vec![7u8; 5000 * 3];
        for (w, h, stride) in [(1, 1, 1), (5000, 3, 5000), (64, 200, 70), (100, 9, 1000)] {
            let view = GrayView::new(&data, w, h, stride).unwrap();
            prefetch_pages(view);
            prefetch_pages(view.sub_view(0, h - 1, w, 1).unwrap());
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
