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

/// The byte weights of the factorised luma: the BT.601 weights split so that one `pmaddubsw`
/// and one `pmaddwd` give the exact 14-bit sum of a pixel. The pixel's bytes are arranged as
/// `(R, G, B, R)` in a 32-bit lane; `pmaddubsw` with the bytes `(10, 59, 4, 7)` gives the
/// words `u = 10 R + 59 G` and `v = 4 B + 7 R` (at most 17595 and 2805: no saturation), and
/// `pmaddwd` with the words `(163, 467)` gives `163 u + 467 v = 4899 R + 9617 G + 1868 B`
/// (`163 * 10 + 467 * 7 = 4899`, `163 * 59 = 9617`, `467 * 4 = 1868`), the scalar path's sum:
/// one shuffle and two multiplies per 8 pixels.
const BYTE_WEIGHTS: [u8; 4] = [10, 59, 4, 7];
/// The word weights of the factorised luma (see [`BYTE_WEIGHTS`]).
const WORD_WEIGHTS: (i32, i32) = (163, 467);
const _: () = {
    let (b, w) = (BYTE_WEIGHTS, WORD_WEIGHTS);
    assert!(w.0 * b[0] as i32 + w.1 * b[3] as i32 == WR);
    assert!(w.0 * b[1] as i32 == WG && w.1 * b[2] as i32 == WB);
};

/// `pshufb` mask putting each of 8 packed 3-byte pixels in a 32-bit lane as the bytes
/// `(R, G, B, R)` (`red` is the offset of red in a pixel: 0 for RGB, 2 for BGR). `wide`: the
/// 8 pixels loaded as the 32 bytes starting 4 bytes before them (lane 0 holds pixels 0-3 at
/// bytes 4-15, lane 1 pixels 4-7 at bytes 0-11: one load); otherwise loaded as bytes `0..16`
/// (lane 0, pixels 0-3 at bytes 0-11) and `8..24` (lane 1, pixels 4-7 at bytes 4-15).
const fn mask3(red: usize, wide: bool) -> [u8; 32] {
    let mut m = [0u8; 32];
    let mut i = 0;
    while i < 8 {
        let (lane, j) = (i / 4, i % 4);
        let base = if wide { 4 * (1 - lane) } else { 4 * lane } + 3 * j;
        rgbr(&mut m, lane * 16 + 4 * j, base, red);
        i += 1;
    }
    m
}

/// [`mask3`] for 8 packed 4-byte pixels loaded as 32 bytes (pixel `j` of a lane at bytes
/// `4 j .. 4 j + 4`); the fourth byte (alpha) is not read.
const fn mask4(red: usize) -> [u8; 32] {
    let mut m = [0u8; 32];
    let mut i = 0;
    while i < 8 {
        let (lane, j) = (i / 4, i % 4);
        rgbr(&mut m, lane * 16 + 4 * j, 4 * j, red);
        i += 1;
    }
    m
}

/// Sets `m[at .. at + 4]` to the indices of the bytes `(R, G, B, R)` of the pixel at `base`.
const fn rgbr(m: &mut [u8; 32], at: usize, base: usize, red: usize) {
    m[at] = (base + red) as u8;
    m[at + 1] = (base + 1) as u8;
    m[at + 2] = (base + 2 - red) as u8;
    m[at + 3] = (base + red) as u8;
}

/// The masks of each colour format: [`mask3`] narrow and wide, or [`mask4`] twice.
const MASKS_RGB: [[u8; 32]; 2] = [mask3(0, false), mask3(0, true)];
const MASKS_BGR: [[u8; 32]; 2] = [mask3(2, false), mask3(2, true)];
const MASKS_RGBA: [[u8; 32]; 2] = [mask4(0), mask4(0)];
const MASKS_BGRA: [[u8; 32]; 2] = [mask4(2), mask4(2)];

/// The constants of a colour format's kernel: its two masks and the two weight vectors.
#[derive(Clone, Copy)]
struct Luma {
    mask: __m256i,
    mask_wide: __m256i,
    bytes: __m256i,
    words: __m256i,
}

impl Luma {
    /// The constants of a format whose masks are `m` (one of the `MASKS_` constants).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn new(m: &[[u8; 32]; 2]) -> Self {
        // SAFETY: the masks are 32-byte constants.
        let (mask, mask_wide) = unsafe {
            (
                _mm256_loadu_si256(m[0].as_ptr().cast()),
                _mm256_loadu_si256(m[1].as_ptr().cast()),
            )
        };
        Luma {
            mask,
            mask_wide,
            bytes: _mm256_set1_epi32(i32::from_le_bytes(BYTE_WEIGHTS)),
            words: _mm256_set1_epi32(WORD_WEIGHTS.0 | (WORD_WEIGHTS.1 << 16)),
        }
    }

    /// The luma of the 8 pixels of `v` (loaded in the layout of `mask`), as 32-bit lanes.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn luma(&self, v: __m256i, mask: __m256i) -> __m256i {
        let rgbr = _mm256_shuffle_epi8(v, mask);
        let s = _mm256_madd_epi16(_mm256_maddubs_epi16(rgbr, self.bytes), self.words);
        _mm256_srli_epi32::<14>(_mm256_add_epi32(s, _mm256_set1_epi32(8192)))
    }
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

/// 32 pixels of a 4-byte format: `src` is 128 bytes, `dst` 32.
#[inline]
#[target_feature(enable = "avx2")]
fn gray4_block(src: &[u8; 128], dst: &mut [u8; 32], k: &Luma) {
    let mut y = [_mm256_setzero_si256(); 4];
    for (i, yi) in y.iter_mut().enumerate() {
        // SAFETY: bytes `32 i .. 32 i + 32` of the 128 in `src`.
        let v = unsafe { _mm256_loadu_si256(src.as_ptr().add(32 * i).cast()) };
        *yi = k.luma(v, k.mask);
    }
    // SAFETY: `dst` is 32 writable bytes.
    unsafe { _mm256_storeu_si256(dst.as_mut_ptr().cast(), pack32(y)) };
}

/// 32 pixels of a 3-byte format: `src` is 96 bytes, `dst` 32.
#[inline]
#[target_feature(enable = "avx2")]
fn gray3_block(src: &[u8; 96], dst: &mut [u8; 32], k: &Luma) {
    let mut y = [_mm256_setzero_si256(); 4];
    for (i, yi) in y.iter_mut().enumerate() {
        // SAFETY: bytes `24 i .. 24 i + 16` and `24 i + 8 .. 24 i + 24` of the 96 in `src`.
        let (lo, hi) = unsafe {
            let p = src.as_ptr().add(24 * i);
            (_mm_loadu_si128(p.cast()), _mm_loadu_si128(p.add(8).cast()))
        };
        let v = _mm256_inserti128_si256::<1>(_mm256_castsi128_si256(lo), hi);
        *yi = k.luma(v, k.mask);
    }
    // SAFETY: `dst` is 32 writable bytes.
    unsafe { _mm256_storeu_si256(dst.as_mut_ptr().cast(), pack32(y)) };
}

/// [`gray3_block`] from the 104 bytes `src` that start 4 bytes before the block's 96 and end
/// 4 bytes after them: one 32-byte load per 8 pixels instead of two 16-byte loads and a lane
/// insert (1.15-1.2x on AVX2).
#[inline]
#[target_feature(enable = "avx2")]
fn gray3_block_wide(src: &[u8; 104], dst: &mut [u8; 32], k: &Luma) {
    let mut y = [_mm256_setzero_si256(); 4];
    for (i, yi) in y.iter_mut().enumerate() {
        // SAFETY: bytes `24 i .. 24 i + 32` of the 104 in `src` (`24 * 3 + 32 == 104`).
        let v = unsafe { _mm256_loadu_si256(src.as_ptr().add(24 * i).cast()) };
        *yi = k.luma(v, k.mask_wide);
    }
    // SAFETY: `dst` is 32 writable bytes.
    unsafe { _mm256_storeu_si256(dst.as_mut_ptr().cast(), pack32(y)) };
}

/// A row of `dst.len() >= 32` pixels of a 3-byte format from `src`: the first block narrow,
/// then wide blocks while they have 4 bytes of `src` on each side (through pointers, no bounds
/// check per block), then the rest, the last block moved back to end at the row's end.
#[inline]
#[target_feature(enable = "avx2")]
fn gray3_row(src: &[u8], dst: &mut [u8], k: &Luma) {
    let n = dst.len();
    gray3_block(
        src[..96].try_into().unwrap(),
        (&mut dst[..32]).try_into().unwrap(),
        k,
    );
    // A wide block at `x >= 32` reads `src[3 x - 4 .. 3 x + 100]` and writes `dst[x .. x + 32]`.
    let last_wide = (n - 32).min(src.len().saturating_sub(100) / 3);
    let mut x = 32;
    while x <= last_wide {
        // SAFETY: `32 <= x <= last_wide`, so `3 x - 4 >= 0`, `3 x + 100 <= src.len()` and
        // `x + 32 <= n`: both arrays are inside their slices (which do not overlap).
        unsafe {
            let s = &*src.as_ptr().add(3 * x - 4).cast::<[u8; 104]>();
            let d = &mut *dst.as_mut_ptr().add(x).cast::<[u8; 32]>();
            gray3_block_wide(s, d, k);
        }
        x += 32;
    }
    // The rest (at most two blocks: the wide loop stops at the row's end or within 4 bytes
    // of the end of `src`), the last one moved back to end at the row's end; wide unless it
    // is the first block or ends within 4 bytes of the end of `src`.
    for x in (x..n).step_by(32).map(|x| x.min(n - 32)) {
        let out = (&mut dst[x..x + 32]).try_into().unwrap();
        if x >= 2 && 3 * x + 100 <= src.len() {
            gray3_block_wide(src[3 * x - 4..3 * x + 100].try_into().unwrap(), out, k);
        } else {
            gray3_block(src[3 * x..3 * x + 96].try_into().unwrap(), out, k);
        }
    }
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
            let m = if format == PixelFormat::Rgb8 {
                &MASKS_RGB
            } else {
                &MASKS_BGR
            };
            gray3_row(src, dst, &Luma::new(m));
        }
        PixelFormat::Rgba8 | PixelFormat::Bgra8 => {
            let k = Luma::new(if format == PixelFormat::Rgba8 {
                &MASKS_RGBA
            } else {
                &MASKS_BGRA
            });
            for (s, d) in src.chunks_exact(128).zip(dst.chunks_exact_mut(32)) {
                gray4_block(s.try_into().unwrap(), d.try_into().unwrap(), &k);
            }
            if !n.is_multiple_of(32) {
                // The last block moved back to end at the row's end.
                let x = n - 32;
                let s = src[4 * x..4 * x + 128].try_into().unwrap();
                gray4_block(s, (&mut dst[x..]).try_into().unwrap(), &k);
            }
        }
        PixelFormat::Yuyv => {
            for (s, d) in src.chunks_exact(64).zip(dst.chunks_exact_mut(32)) {
                yuyv_block(s.try_into().unwrap(), d.try_into().unwrap());
            }
            if !n.is_multiple_of(32) {
                // The last block moved back to end at the row's end.
                let x = n - 32;
                let s = src[2 * x..2 * x + 64].try_into().unwrap();
                yuyv_block(s, (&mut dst[x..]).try_into().unwrap());
            }
        }
    }
}
