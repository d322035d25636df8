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
    let mut top = view.height();
    while top > 0 {
        let first = top.saturating_sub(block);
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

/// The rows of one block of the scan: blocks are taken bottom-up and the rows inside a block
/// top-down, so that memory is read forwards in stretches of `block` rows (the hardware
/// prefetchers follow ascending addresses far better than descending ones: bottom-up row by
/// row ran at about half the bandwidth at 1080p). Rows above the horizon in its block are
/// read for nothing, so blocks stay short next to the frame: `width / 64` rows, 1 to
/// [`MAX_BLOCK`].
fn block_rows(width: usize) -> usize {
    (width / 64).clamp(1, MAX_BLOCK)
}
