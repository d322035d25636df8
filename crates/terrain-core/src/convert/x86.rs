//! AVX2 kernels of the grey conversions (x86-64; the resize's are in `resize/x86.rs`). The
//! entry point is `unsafe` because it needs AVX2. Every load and store stays inside the buffers
//! (full blocks, the last block moved back to end at the row's end, scalar below a block); the
//! arithmetic is exact integer arithmetic, so the bytes are the scalar path's. The AVX-512
//! dispatch level runs these kernels too (every AVX-512 CPU has AVX2): no AVX-512 code was
//! added, as none of it could be run on the machine this was written on.

use super::PixelFormat;
use std::arch::x86_64::*;

/// The BT.601 weights of the module docs (14-bit fixed point).
const WR: i32 = 4899;
const WG: i32 = 9617;
const WB: i32 = 1868;

/// `pshufb` masks for 8 packed 3-byte pixels loaded as bytes `0..16` (lane 0, pixels 0-3 at
/// bytes 0-11) and `8..24` (lane 1, pixels 4-7 at bytes 4-15): each pixel becomes the 16-bit
/// words `(channel a, channel b)` (`b == 3`: a zero word).
const fn mask3(a: usize, b: usize) -> [u8; 32] {
    let mut m = [0x80u8; 32];
    let mut i = 0;
    while i < 8 {
        let (lane, j) = (i / 4, i % 4);
        let base = lane * 4 + 3 * j;
        let at = lane * 16 + 4 * j;
        m[at] = (base + a) as u8;
        if b < 3 {
            m[at + 2] = (base + b) as u8;
        }
        i += 1;
    }
    m
}

const MASK3_02: [u8; 32] = mask3(0, 2);
const MASK3_1: [u8; 32] = mask3(1, 3);

/// [`mask3`] for 8 pixels loaded as the 32 bytes starting 4 bytes before them: lane 0 holds
/// pixels 0-3 at bytes 4-15, lane 1 pixels 4-7 at bytes 0-11 (one load, no lane insert).
const fn mask3_wide(a: usize, b: usize) -> [u8; 32] {
    let mut m = [0x80u8; 32];
    let mut i = 0;
    while i < 8 {
        let (lane, j) = (i / 4, i % 4);
        let base = 4 * (1 - lane) + 3 * j;
        let at = lane * 16 + 4 * j;
        m[at] = (base + a) as u8;
        if b < 3 {
            m[at + 2] = (base + b) as u8;
        }
        i += 1;
    }
    m
}

const MASK3W_02: [u8; 32] = mask3_wide(0, 2);
const MASK3W_1: [u8; 32] = mask3_wide(1, 3);

/// The luma of 8 pixels (32-bit lanes, each <= 255) from the words `(c0, c2)` and `(c1, _)`
/// of each pixel, with the weights `w02` and `w1` of those words.
#[inline]
#[target_feature(enable = "avx2")]
fn luma8(c02: __m256i, c1: __m256i, w02: __m256i, w1: __m256i) -> __m256i {
    let s = _mm256_add_epi32(_mm256_madd_epi16(c02, w02), _mm256_madd_epi16(c1, w1));
    _mm256_srli_epi32::<14>(_mm256_add_epi32(s, _mm256_set1_epi32(8192)))
}

/// Packs 4 vectors of 8 luma values (pixels 0-7, 8-15, 16-23, 24-31) to 32 bytes in order.
#[inline]
#[target_feature(enable = "avx2")]
fn pack32(y: [__m256i; 4]) -> __m256i {
    let a = _mm256_packus_epi32(y[0], y[1]);
    let b = _mm256_packus_epi32(y[2], y[3]);
    let p = _mm256_packus_epi16(a, b);
    _mm256_permutevar8x32_epi32(p, _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7))
}

/// The weights of the words `(c0, c2)` and `(c1, _)`: red first (RGB) or blue first (BGR).
#[inline]
#[target_feature(enable = "avx2")]
fn weights(red_first: bool) -> (__m256i, __m256i) {
    let (w0, w2) = if red_first { (WR, WB) } else { (WB, WR) };
    (_mm256_set1_epi32(w0 | (w2 << 16)), _mm256_set1_epi32(WG))
}

/// The start of each 32-pixel block of a row of `n >= 32` pixels: `0, 32, ...`, the last one
/// moved back to `n - 32` (it overlaps the one before and writes the same bytes again).
#[inline]
fn block_starts(n: usize) -> impl Iterator<Item = usize> {
    (0..n).step_by(32).map(move |x| x.min(n - 32))
}

/// 32 pixels of a 4-byte format: `src` is 128 bytes, `dst` 32.
#[inline]
#[target_feature(enable = "avx2")]
fn gray4_block(src: &[u8; 128], dst: &mut [u8; 32], w02: __m256i, w1: __m256i) {
    let low = _mm256_set1_epi32(0x00FF_00FF);
    let mut y = [_mm256_setzero_si256(); 4];
    for (i, yi) in y.iter_mut().enumerate() {
        // SAFETY: bytes `32 i .. 32 i + 32` of the 128 in `src`.
        let v = unsafe { _mm256_loadu_si256(src.as_ptr().add(32 * i).cast()) };
        *yi = luma8(_mm256_and_si256(v, low), _mm256_srli_epi16::<8>(v), w02, w1);
    }
    // SAFETY: `dst` is 32 writable bytes.
    unsafe { _mm256_storeu_si256(dst.as_mut_ptr().cast(), pack32(y)) };
}

/// 32 pixels of a 3-byte format: `src` is 96 bytes, `dst` 32.
#[inline]
#[target_feature(enable = "avx2")]
fn gray3_block(src: &[u8; 96], dst: &mut [u8; 32], w02: __m256i, w1: __m256i) {
    // SAFETY: the masks are 32-byte constants.
    let (m02, m1) = unsafe {
        (
            _mm256_loadu_si256(MASK3_02.as_ptr().cast()),
            _mm256_loadu_si256(MASK3_1.as_ptr().cast()),
        )
    };
    let mut y = [_mm256_setzero_si256(); 4];
    for (i, yi) in y.iter_mut().enumerate() {
        // SAFETY: bytes `24 i .. 24 i + 16` and `24 i + 8 .. 24 i + 24` of the 96 in `src`.
        let (lo, hi) = unsafe {
            let p = src.as_ptr().add(24 * i);
            (_mm_loadu_si128(p.cast()), _mm_loadu_si128(p.add(8).cast()))
        };
        let v = _mm256_inserti128_si256::<1>(_mm256_castsi128_si256(lo), hi);
        *yi = luma8(
            _mm256_shuffle_epi8(v, m02),
            _mm256_shuffle_epi8(v, m1),
            w02,
            w1,
        );
    }
    // SAFETY: `dst` is 32 writable bytes.
    unsafe { _mm256_storeu_si256(dst.as_mut_ptr().cast(), pack32(y)) };
}

/// [`gray3_block`] from the 104 bytes `src` that start 4 bytes before the block's 96 and end
/// 4 bytes after them: one 32-byte load per 8 pixels instead of two 16-byte loads and a lane
/// insert (1.15-1.2x on AVX2).
#[inline]
#[target_feature(enable = "avx2")]
fn gray3_block_wide(src: &[u8; 104], dst: &mut [u8; 32], w02: __m256i, w1: __m256i) {
    // SAFETY: the masks are 32-byte constants.
    let (m02, m1) = unsafe {
        (
            _mm256_loadu_si256(MASK3W_02.as_ptr().cast()),
            _mm256_loadu_si256(MASK3W_1.as_ptr().cast()),
        )
    };
    let mut y = [_mm256_setzero_si256(); 4];
    for (i, yi) in y.iter_mut().enumerate() {
        // SAFETY: bytes `24 i .. 24 i + 32` of the 104 in `src` (`24 * 3 + 32 == 104`).
        let v = unsafe { _mm256_loadu_si256(src.as_ptr().add(24 * i).cast()) };
        *yi = luma8(
            _mm256_shuffle_epi8(v, m02),
            _mm256_shuffle_epi8(v, m1),
            w02,
            w1,
        );
    }
    // SAFETY: `dst` is 32 writable bytes.
    unsafe { _mm256_storeu_si256(dst.as_mut_ptr().cast(), pack32(y)) };
}

/// 32 YUYV pixels: the even bytes of the 64 of `src`.
#[inline]
#[target_feature(enable = "avx2")]
fn yuyv_block(src: &[u8; 64], dst: &mut [u8; 32]) {
    let low = _mm256_set1_epi16(0x00FF);
    // SAFETY: the two halves of the 64 bytes of `src`.
    let (a, b) = unsafe {
        (
            _mm256_loadu_si256(src.as_ptr().cast()),
            _mm256_loadu_si256(src.as_ptr().add(32).cast()),
        )
    };
    let p = _mm256_packus_epi16(_mm256_and_si256(a, low), _mm256_and_si256(b, low));
    let p = _mm256_permute4x64_epi64::<0b11_01_10_00>(p);
    // SAFETY: `dst` is 32 writable bytes.
    unsafe { _mm256_storeu_si256(dst.as_mut_ptr().cast(), p) };
}

/// Converts the row `src` of `format` pixels into `dst` (`dst.len()` pixels; `src` holds at
/// least that many). Rows shorter than 32 pixels take the scalar path.
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn gray_row(format: PixelFormat, src: &[u8], dst: &mut [u8]) {
    let n = dst.len();
    if n < 32 {
        return super::scalar_row(format, src, dst);
    }
    match format {
        PixelFormat::Rgb8 | PixelFormat::Bgr8 => {
            let (w02, w1) = weights(format == PixelFormat::Rgb8);
            for x in block_starts(n) {
                let out = (&mut dst[x..x + 32]).try_into().unwrap();
                // The wide form reads 4 bytes on each side of the block: not for the first
                // block nor for one that ends within 4 bytes of the row's end.
                if x >= 2 && 3 * x + 100 <= src.len() {
                    let s = src[3 * x - 4..3 * x + 100].try_into().unwrap();
                    gray3_block_wide(s, out, w02, w1);
                } else {
                    let s = src[3 * x..3 * x + 96].try_into().unwrap();
                    gray3_block(s, out, w02, w1);
                }
            }
        }
        PixelFormat::Rgba8 | PixelFormat::Bgra8 => {
            let (w02, w1) = weights(format == PixelFormat::Rgba8);
            for x in block_starts(n) {
                let s = src[4 * x..4 * x + 128].try_into().unwrap();
                gray4_block(s, (&mut dst[x..x + 32]).try_into().unwrap(), w02, w1);
            }
        }
        PixelFormat::Yuyv => {
            for x in block_starts(n) {
                let s = src[2 * x..2 * x + 64].try_into().unwrap();
                yuyv_block(s, (&mut dst[x..x + 32]).try_into().unwrap());
            }
        }
    }
}
