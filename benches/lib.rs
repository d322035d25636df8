//! Shared inputs of the wheelleg benches: the frame sizes and seeded synthetic terrain frames.
//!
//! Benches live in `benches/`: `stages` measures each terrain-core kernel (and `read`, one
//! read of the frame at the fastest this CPU can: [`read_sum`], the floor any pipeline pays;
//! `detector` and `detector_cold`, the immobility detector's update alone), `pipeline` the
//! whole [`terrain_core::pipeline::Pipeline::process`] (also with a label image, and forced
//! onto the scalar path; `pipeline_cold` with the caches evicted before every call by
//! [`evict_caches`], beside `read_cold`, one read of the frame after the same eviction;
//! `pipeline_dirty` and `read_dirty` after 64 MiB written, as a call between other work meets
//! the frame). Ids are `{stage}/{w}x{h}` with `Throughput::Elements(w * h)` (the detector's:
//! one call). Run them quickly with
//! `cargo bench -p wheelleg-benches -- --warm-up-time 0.2 --measurement-time 0.5`.
#![deny(missing_docs)]

use terrain_core::frame::GrayImage;
use terrain_core::synth::{Scene, SceneParams};

/// The benchmarked frame sizes: the thesis's 200x150, 320x240 and 640x480 (Table 2), then
/// 720p and 1080p.
pub const SIZES: [(usize, usize); 5] = [
    (200, 150),
    (320, 240),
    (640, 480),
    (1280, 720),
    (1920, 1080),
];

/// The benchmark id of a size: `"{w}x{h}"`.
pub fn size_id(w: usize, h: usize) -> String {
    format!("{w}x{h}")
}

/// A synthetic terrain frame of `w` x `h` (terrain-core's default scene at that size: backdrop
/// over textured ground strewn with rocks), rendered `offset` metres on with noise `seed`.
///
/// # Panics
/// When the size is invalid for the scene generator (only for sizes below 2x2).
pub fn terrain_frame(w: usize, h: usize, offset: f64, seed: u64) -> GrayImage {
    let scene = Scene::new(SceneParams::new(w, h)).expect("valid scene size");
    scene
        .render_image(offset, seed)
        .expect("render into a matching frame")
}

/// An interleaved 3-byte colour frame (`R, G, B` per pixel, packed rows) made from `gray`,
/// each channel a little off the grey level so the conversion has real work to do.
pub fn colour_frame(gray: &GrayImage, bytes_per_pixel: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(gray.as_raw().len() * bytes_per_pixel);
    for (i, &g) in gray.as_raw().iter().enumerate() {
        let d = (i % 7) as u8;
        let px = [g.saturating_add(d), g, g.saturating_sub(d), 255];
        out.extend_from_slice(&px[..bytes_per_pixel]);
    }
    out
}

/// A worst-case mask for connected components: each pixel 255 with probability 1/2, else 0
/// (seeded xorshift, so every run sees the same mask).
pub fn noise_mask(w: usize, h: usize, seed: u64) -> GrayImage {
    xorshift_mask(w, h, seed, |state| state >> 63 == 1)
}

/// A `w` x `h` mask of sparse noise: each pixel set (255) with probability `percent` / 100,
/// from the same seeded generator as [`noise_mask`] (many small regions, most of them a single
/// pixel).
pub fn sparse_noise_mask(w: usize, h: usize, seed: u64, percent: u64) -> GrayImage {
    xorshift_mask(w, h, seed, |state| (state >> 32) % 100 < percent)
}

/// A mask whose pixel is 255 where `set` holds for the next state of a xorshift generator
/// seeded with `seed`, else 0.
fn xorshift_mask(w: usize, h: usize, seed: u64, set: impl Fn(u64) -> bool) -> GrayImage {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let data = (0..w * h)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            if set(state) { 255 } else { 0 }
        })
        .collect();
    GrayImage::from_vec(w, h, data).expect("a nonzero size")
}

/// The other worst case: a one-pixel checkerboard (every run one pixel long, every run joined
/// diagonally to two runs above: one region).
pub fn checkerboard(w: usize, h: usize) -> GrayImage {
    let data = (0..w * h)
        .map(|i| {
            if (i % w + i / w).is_multiple_of(2) {
                255
            } else {
                0
            }
        })
        .collect();
    GrayImage::from_vec(w, h, data).expect("a nonzero size")
}

/// Bytes of the buffer [`evict_caches`] sweeps: 8 MiB, eight times this machine's L2 and 2,048
/// pages (more than the second-level TLB holds), so that after a sweep a frame, the pipeline's
/// scratch and their page translations come from L3 or memory, as after OpenCV's calls.
pub const EVICT_BYTES: usize = 8 << 20;

/// A buffer for [`evict_caches`]: [`EVICT_BYTES`] bytes, every page touched once.
pub fn eviction_buffer() -> Vec<u8> {
    vec![1; EVICT_BYTES]
}

/// Pushes the caches' and the TLBs' contents out by writing one byte of every 64 of `buf`
/// (every cache line, so the lines are dirty and take the old ones' place) and returns the sum
/// of the bytes it read back (pass it to `black_box`). The `pipeline_cold` and `read_cold`
/// benches call it untimed before every timed call.
pub fn evict_caches(buf: &mut [u8]) -> u64 {
    let mut sum = 0u64;
    for line in buf.chunks_mut(64) {
        line[0] = line[0].wrapping_add(1);
        sum += line[line.len() - 1] as u64;
    }
    sum
}

/// The sum of the bytes of `data`, the fastest way this CPU can: with AVX2, one `vpsadbw` per
/// 32 bytes into two accumulators (64 bytes per iteration), else a plain loop of 32-bit partial
/// sums that LLVM vectorises for the baseline target. One read of a frame: the floor under any
/// per-pixel pipeline (`read/{w}x{h}`).
pub fn read_sum(data: &[u8]) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was just detected.
        return unsafe { read_sum_avx2(data) };
    }
    read_sum_u32(data)
}

/// The plain sum of the bytes of `data` in 32-bit partial sums (the `read_u32` bench: what
/// `read` measured before it used [`read_sum`]).
pub fn read_sum_u32(data: &[u8]) -> u64 {
    data.chunks(1 << 16)
        .map(|c| c.iter().map(|&p| p as u32).sum::<u32>() as u64)
        .sum()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn read_sum_avx2(data: &[u8]) -> u64 {
    use std::arch::x86_64::*;
    let zero = _mm256_setzero_si256();
    let (mut a, mut b) = (zero, zero);
    let chunks = data.chunks_exact(64);
    let tail = chunks.remainder();
    for c in chunks {
        // SAFETY: `c` is 64 readable bytes.
        let (v0, v1) = unsafe {
            (
                _mm256_loadu_si256(c.as_ptr().cast()),
                _mm256_loadu_si256(c.as_ptr().add(32).cast()),
            )
        };
        a = _mm256_add_epi64(a, _mm256_sad_epu8(v0, zero));
        b = _mm256_add_epi64(b, _mm256_sad_epu8(v1, zero));
    }
    let mut lanes = [0u64; 4];
    // SAFETY: `lanes` is 32 writable bytes.
    unsafe { _mm256_storeu_si256(lanes.as_mut_ptr().cast(), _mm256_add_epi64(a, b)) };
    lanes.iter().sum::<u64>() + read_sum_u32(tail)
}

#[cfg(test)]
mod tests {
    #[test]
    fn eviction_writes_every_line() {
        let mut buf = vec![0u8; 200];
        assert_eq!(super::evict_caches(&mut buf), 0);
        let touched: Vec<usize> = (0..200).filter(|&i| buf[i] == 1).collect();
        assert_eq!(touched, [0, 64, 128, 192]);
        buf[199] = 5;
        assert_eq!(super::evict_caches(&mut buf), 5);
        assert_eq!(buf[0], 2);
    }

    #[test]
    fn read_sums_agree() {
        for n in [0usize, 1, 31, 63, 64, 65, 1000, 70_000] {
            let data: Vec<u8> = (0..n).map(|i| (i * 7 + i / 3) as u8).collect();
            let want: u64 = data.iter().map(|&p| p as u64).sum();
            assert_eq!(super::read_sum(&data), want, "{n}");
            assert_eq!(super::read_sum_u32(&data), want, "{n}");
        }
    }
}
