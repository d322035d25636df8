//! Conversion to grey (RGB8, BGR8, RGBA8, BGRA8, YUYV) and area-averaging resize
//! ([`resize_area`], [`resize_area_with`], [`ResizeScratch`]).
//!
//! # Luma
//! For the RGB formats the grey level is BT.601 luma `Y = 0.299 R + 0.587 G + 0.114 B` in
//! 14-bit fixed point, rounded half up:
//!
//! `Y = (4899 R + 9617 G + 1868 B + 8192) >> 14`
//!
//! (the weights are 0.299, 0.587 and 0.114 times 16384, rounded, and sum to 16384, so a grey
//! input `R = G = B = v` gives `v` back; OpenCV's 8-bit `cvtColor` uses the same weights). The
//! result differs from the exact real-valued luma by at most 0.53. The alpha byte is ignored.
//! For YUYV (what UVC webcams send: `Y0 U Y1 V` per two pixels) the luma is the `Y` byte itself.
//!
//! The thesis's Java took the low byte of the packed ARGB pixel (`pixel & 0xff`), which is the
//! blue channel, as its grey level; this crate computes luma instead.
//!
//! # Speed
//! The conversions and [`resize_area_with`] run the AVX2 kernels when the dispatch level
//! ([`crate::simd::Dispatch`]) is AVX2 or AVX-512 and the portable loops at
//! [`Dispatch::Scalar`]; every level gives the same bytes (integer arithmetic only). Choose the
//! level per call with [`to_gray_dispatch`] and [`ResizeScratch::with_dispatch`]; `Auto` (the
//! default) follows [`crate::simd::default_dispatch`]. At [`Dispatch::Neon`] (aarch64) the
//! conversions run NEON kernels (16 pixels per step, `convert/neon.rs`), and so does the resize
//! for equal sizes, exact halving, the horizontal-first plans of the mild ratios and the
//! vertical-first plans (`convert/resize/neon.rs`; the portable loops for the rest).

use crate::error::{FrameError, Result};
use crate::frame::{GrayImage, needed_len};
use crate::simd::Dispatch;

#[cfg(target_arch = "aarch64")]
mod neon;
mod resize;
#[cfg(target_arch = "x86_64")]
mod x86;

pub use resize::{ResizeScratch, resize_area, resize_area_to, resize_area_with};

/// Whether `level` (resolved) runs the AVX2 kernels of this module.
#[inline]
fn use_avx2(level: Dispatch) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        matches!(level, Dispatch::Avx2 | Dispatch::Avx512)
            && std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = level;
        false
    }
}

/// The pixel layout of a colour (or YUYV) frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    /// Red, green, blue: 3 bytes per pixel.
    Rgb8,
    /// Blue, green, red (OpenCV's default): 3 bytes per pixel.
    Bgr8,
    /// Red, green, blue, alpha: 4 bytes per pixel.
    Rgba8,
    /// Blue, green, red, alpha: 4 bytes per pixel.
    Bgra8,
    /// YUV 4:2:2, `Y0 U Y1 V` for each pair of pixels: 2 bytes per pixel, even width.
    Yuyv,
}

impl PixelFormat {
    /// Every format, in declaration order.
    pub const ALL: [PixelFormat; 5] = [
        PixelFormat::Rgb8,
        PixelFormat::Bgr8,
        PixelFormat::Rgba8,
        PixelFormat::Bgra8,
        PixelFormat::Yuyv,
    ];

    /// Bytes per pixel (2 for YUYV, averaged over a pixel pair).
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Rgb8 | PixelFormat::Bgr8 => 3,
            PixelFormat::Rgba8 | PixelFormat::Bgra8 => 4,
            PixelFormat::Yuyv => 2,
        }
    }
}

/// BT.601 luma of one pixel in 14-bit fixed point, rounded half up (see the module docs).
#[inline]
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    ((4899 * r as u32 + 9617 * g as u32 + 1868 * b as u32 + 8192) >> 14) as u8
}

/// Checks a colour frame's layout and returns the bytes in a row of pixels.
fn check_layout(
    src: &[u8],
    width: usize,
    height: usize,
    stride_bytes: usize,
    format: PixelFormat,
) -> Result<usize> {
    if width == 0 || height == 0 {
        return Err(FrameError::Empty { width, height }.into());
    }
    if format == PixelFormat::Yuyv && !width.is_multiple_of(2) {
        return Err(FrameError::Layout(format!(
            "YUYV needs an even width (pixels come in pairs), got {width}"
        ))
        .into());
    }
    let row_bytes = width
        .checked_mul(format.bytes_per_pixel())
        .ok_or(FrameError::TooLarge {
            width,
            height,
            stride: stride_bytes,
        })?;
    let needed = needed_len(row_bytes, height, stride_bytes).map_err(|e| match e {
        FrameError::StrideTooSmall { .. } => FrameError::Layout(format!(
            "stride {stride_bytes} bytes is smaller than a row of {width} {format:?} pixels \
             ({row_bytes} bytes)"
        )),
        other => other,
    })?;
    if src.len() < needed {
        return Err(FrameError::BufferTooShort {
            len: src.len(),
            needed,
            width,
            height,
            stride: stride_bytes,
        }
        .into());
    }
    Ok(row_bytes)
}

/// Converts a `width` x `height` frame of `format` pixels, rows `stride_bytes` apart, to grey
/// into `dst`, which must already be `width` x `height`.
///
/// ```
/// use terrain_core::convert::{PixelFormat, to_gray};
/// use terrain_core::frame::GrayImage;
/// let rgb = [255, 0, 0, 0, 255, 0, 0, 0, 255, 10, 10, 10];
/// let mut grey = GrayImage::new(4, 1)?;
/// to_gray(&rgb, 4, 1, 12, PixelFormat::Rgb8, &mut grey)?;
/// assert_eq!(grey.as_raw(), &[76, 150, 29, 10]);
/// # Ok::<(), terrain_core::Error>(())
/// ```
pub fn to_gray(
    src: &[u8],
    width: usize,
    height: usize,
    stride_bytes: usize,
    format: PixelFormat,
    dst: &mut GrayImage,
) -> Result<()> {
    to_gray_dispatch(
        src,
        width,
        height,
        stride_bytes,
        format,
        dst,
        Dispatch::Auto,
    )
}

/// [`to_gray`] at the dispatch level `dispatch` (see [`crate::simd`]); every level gives the
/// same bytes. Errors as [`to_gray`] does, and when the CPU cannot run `dispatch`.
///
/// ```
/// use terrain_core::convert::{PixelFormat, to_gray_dispatch};
/// use terrain_core::frame::GrayImage;
/// use terrain_core::simd::Dispatch;
/// let bgra = [0, 0, 255, 9, 10, 10, 10, 9];
/// let mut grey = GrayImage::new(2, 1)?;
/// to_gray_dispatch(&bgra, 2, 1, 8, PixelFormat::Bgra8, &mut grey, Dispatch::Scalar)?;
/// assert_eq!(grey.as_raw(), &[76, 10]);
/// # Ok::<(), terrain_core::Error>(())
/// ```
pub fn to_gray_dispatch(
    src: &[u8],
    width: usize,
    height: usize,
    stride_bytes: usize,
    format: PixelFormat,
    dst: &mut GrayImage,
    dispatch: Dispatch,
) -> Result<()> {
    let level = dispatch.resolve()?;
    let row_bytes = check_layout(src, width, height, stride_bytes, format)?;
    dst.check_size("destination", width, height)?;
    let simd = use_avx2(level);
    let run = |row: &[u8], out: &mut [u8]| {
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: `use_avx2` checked that this CPU runs AVX2.
            return unsafe { x86::gray_row(format, row, out) };
        }
        #[cfg(target_arch = "aarch64")]
        if level == Dispatch::Neon {
            return neon::gray_row(format, row, out);
        }
        let _ = simd;
        scalar_row(format, row, out)
    };
    if stride_bytes == row_bytes {
        // Packed rows: the frame is one long row (no short tail per row).
        run(&src[..row_bytes * height], dst.as_raw_mut());
    } else {
        for (y, out) in dst.rows_mut().enumerate() {
            let start = y * stride_bytes;
            run(&src[start..start + row_bytes], out);
        }
    }
    Ok(())
}

/// The portable conversion of a row of `format` pixels into the `dst.len()` pixels of `dst`.
fn scalar_row(format: PixelFormat, row: &[u8], out: &mut [u8]) {
    match format {
        PixelFormat::Rgb8 => convert_row::<3>(row, out, 0, 2),
        PixelFormat::Bgr8 => convert_row::<3>(row, out, 2, 0),
        PixelFormat::Rgba8 => convert_row::<4>(row, out, 0, 2),
        PixelFormat::Bgra8 => convert_row::<4>(row, out, 2, 0),
        PixelFormat::Yuyv => {
            for (o, px) in out.iter_mut().zip(row.chunks_exact(2)) {
                *o = px[0];
            }
        }
    }
}

#[inline]
fn convert_row<const N: usize>(row: &[u8], out: &mut [u8], ri: usize, bi: usize) {
    for (o, px) in out.iter_mut().zip(row.chunks_exact(N)) {
        *o = luma(px[ri], px[1], px[bi]);
    }
}

/// Allocating [`to_gray`]: returns a new `width` x `height` grey image.
pub fn to_gray_image(
    src: &[u8],
    width: usize,
    height: usize,
    stride_bytes: usize,
    format: PixelFormat,
) -> Result<GrayImage> {
    check_layout(src, width, height, stride_bytes, format)?;
    let mut dst = GrayImage::new(width, height)?;
    to_gray(src, width, height, stride_bytes, format, &mut dst)?;
    Ok(dst)
}
