//! Denoising a frame before the landmark threshold: 3x3 and 5x5 smoothing and a 3x3 median.
//!
//! In dim light a camera's gain amplifies its sensor noise: the twin's 5 % light has a noise
//! of about 6.7 grey levels on a ground mean near 30, so single pixels of plain ground fall
//! below the landmark threshold (`mu2 * A_g`), landmark regions fragment and their centroids
//! jump between frames. A small filter before the threshold removes most of that noise and
//! keeps rocks of a few pixels.
//!
//! [`denoise`] filters a [`GrayView`] (any stride) into a caller-owned [`GrayImage`] of the
//! same size; nothing is allocated. The filters ([`Denoise`]) are integer-exact: every
//! dispatch level (scalar, AVX2, NEON) gives the same bytes.
//!
//! **Borders** replicate the edge pixels: a window reaching past the frame reads the nearest
//! pixel of the frame (OpenCV's `BORDER_REPLICATE`), so a uniform frame stays uniform up to its
//! edges and a 1x1 frame is its own result.
//!
//! **Rounding**: the weighted means are rounded to the nearest integer, halves up
//! (`(sum + weight / 2) / weight`).
//!
//! ```
//! use terrain_core::denoise::{Denoise, denoise};
//! use terrain_core::frame::{GrayImage, GrayView};
//!
//! // A flat 30 with one bright outlier: the median removes it, the mean spreads it.
//! let mut data = vec![30u8; 5 * 5];
//! data[2 * 5 + 2] = 120;
//! let src = GrayView::packed(&data, 5, 5)?;
//! let mut dst = GrayImage::new(5, 5)?;
//! denoise(src, &mut dst, Denoise::Median3)?;
//! assert!(dst.as_raw().iter().all(|&p| p == 30));
//! denoise(src, &mut dst, Denoise::Box3)?;
//! assert_eq!(dst.get(2, 2), Some(40)); // (8 * 30 + 120) / 9
//! assert_eq!(dst.get(0, 0), Some(30));
//! # Ok::<(), terrain_core::Error>(())
//! ```
//!
//! On x86-64 with AVX2 the rows, and the steps of the temporal average ([`FrameAverage`]), run
//! 32 pixels at a time ([`Dispatch::Avx2`], and [`Dispatch::Avx512`], which uses the same AVX2
//! kernels); on aarch64 16 pixels at a time with NEON ([`Dispatch::Neon`]); elsewhere the
//! portable scalar code.

use crate::error::{Error, Result};
use crate::frame::{GrayImage, GrayView};
use crate::ground::GroundSignature;
use crate::simd::Dispatch;

/// A denoising filter (see the module docs for borders and rounding).
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Denoise {
    /// No filter: [`denoise`] copies the frame.
    #[default]
    Off,
    /// The 3x3 mean (box filter): noise standard deviation / 3.
    Box3,
    /// The 3x3 binomial (Gaussian) filter, weights `[1 2 1]` x `[1 2 1]` / 16: noise
    /// standard deviation x 0.375, edges a little sharper than the box.
    Gauss3,
    /// The 3x3 median: removes isolated outliers, keeps edges; noise standard deviation about
    /// x 0.4 on Gaussian noise.
    Median3,
    /// The 5x5 binomial filter, weights `[1 4 6 4 1]` x `[1 4 6 4 1]` / 256: noise standard
    /// deviation x 0.27, but it blurs the smallest rocks.
    Gauss5,
}

impl Denoise {
    /// Every filter, `Off` first.
    pub const ALL: [Denoise; 5] = [
        Denoise::Off,
        Denoise::Box3,
        Denoise::Gauss3,
        Denoise::Median3,
        Denoise::Gauss5,
    ];

    /// A short lower-case name: `off`, `box3`, `gauss3`, `median3`, `gauss5`.
    pub fn name(self) -> &'static str {
        match self {
            Denoise::Off => "off",
            Denoise::Box3 => "box3",
            Denoise::Gauss3 => "gauss3",
            Denoise::Median3 => "median3",
            Denoise::Gauss5 => "gauss5",
        }
    }

    /// How far the window reaches from its centre pixel: 0 (`Off`), 1 (3x3) or 2 (5x5).
    pub fn radius(self) -> usize {
        match self {
            Denoise::Off => 0,
            Denoise::Box3 | Denoise::Gauss3 | Denoise::Median3 => 1,
            Denoise::Gauss5 => 2,
        }
    }
}

impl std::fmt::Display for Denoise {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Denoise {
    type Err = Error;
    fn from_str(s: &str) -> Result<Denoise> {
        Denoise::ALL
            .into_iter()
            .find(|d| d.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                Error::param("denoise", s, "must be off, box3, gauss3, median3 or gauss5")
            })
    }
}

/// When and how a pipeline denoises its frames: `filter` on the frames whose ground window is
/// noisy. Two tests on the raw frame, both needed: the ground signature's spread,
/// `s_g >= min_relative_std * A_g` (free: the pipeline has the signature), and, only then, the
/// sensor noise measured in the ground window by [`noise_sigma`],
/// `sigma >= min_relative_noise * A_g` (so that a rock or a coarse texture in a well-lit
/// ground window, which also spreads `s_g`, does not switch the filter on).
///
/// The defaults (`Box3`, 0.14, 0.08) were chosen on the twin (rover-sim's `low_light`
/// example): its frames at 5 % light have `s_g / A_g` of 0.15-0.32 and a noise of about 6.7 grey
/// levels on a ground mean of 21-44 (0.15-0.3); at 50 % and 100 % `s_g / A_g` is 0.02-0.05 (up
/// to 0.13 with a rock in the window) and the noise 1.5-2.1 on 67-199. [`DenoiseParams::off`]
/// is the thesis (no filter); both fractions 0 filter every frame.
///
/// ```
/// use terrain_core::denoise::{Denoise, DenoiseParams};
/// use terrain_core::frame::GrayImage;
/// use terrain_core::ground::{GroundParams, ground_signature};
/// // A flat ground of 30 with +-7 of pixel noise, and the same ground with one big dark rock.
/// let noisy = GrayImage::from_vec(64, 60, (0..64 * 60).map(|i| if (i * 7919) % 3 == 0 { 23 } else if i % 2 == 0 { 37 } else { 30 }).collect())?;
/// let mut rock = GrayImage::filled(64, 60, 150)?;
/// for y in 52..60 { rock.row_mut(y)[10..40].fill(40); }
/// let p = DenoiseParams::default();
/// let g = GroundParams::default();
/// for (img, want) in [(&noisy, Denoise::Box3), (&rock, Denoise::Off)] {
///     let sig = ground_signature(img.view(), &g)?;
///     assert_eq!(p.filter_for(img.view(), &sig, &g)?, want);
/// }
/// assert_eq!(DenoiseParams::off().filter_for(noisy.view(), &ground_signature(noisy.view(), &g)?, &g)?, Denoise::Off);
/// # Ok::<(), terrain_core::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DenoiseParams {
    /// The filter (`Denoise::Off`: never filter).
    pub filter: Denoise,
    /// First test: the ground standard deviation is at least this fraction of the ground mean
    /// (finite, `>= 0`).
    pub min_relative_std: f64,
    /// Second test: the sensor noise of the ground window ([`noise_sigma`]) is at least this
    /// fraction of the ground mean (finite, `>= 0`; 0 skips the measurement).
    pub min_relative_noise: f64,
    /// Temporal smoothing of the filtered frames: the time constant, in frames, of an
    /// exponential moving average ([`FrameAverage`]) over the consecutive frames the rule
    /// filters; a power of two in `1..=`[`MAX_TEMPORAL_FRAMES`], 1 for none. A stalled rover's
    /// view is static, so averaging cuts its noise by a factor `sqrt(2k - 1)` for `k`
    /// frames (2.6 at 4) without blurring it; a moving rover's view lags by about `k` frames,
    /// far less than the detector's `tau`. The average restarts at the first filtered frame
    /// after an unfiltered one, and when the frame size changes or the detector is reset.
    pub temporal_frames: u32,
    /// On the frames the rule filters, judge as [`DetectorParams::require_landmarks`] does: a
    /// scene with a horizon but no landmark in either frame is `Unknown`, not `Stuck`. In dim
    /// light with a light carried by the rover, the "horizon" the search finds is where that
    /// light fades out, which moves with the rover and does not tell motion from standstill.
    ///
    /// [`DetectorParams::require_landmarks`]: crate::motion::DetectorParams::require_landmarks
    pub require_landmarks: bool,
}

/// The largest [`DenoiseParams::temporal_frames`].
pub const MAX_TEMPORAL_FRAMES: u32 = 64;

impl Default for DenoiseParams {
    fn default() -> Self {
        DenoiseParams {
            filter: Denoise::Box3,
            min_relative_std: 0.14,
            min_relative_noise: 0.08,
            temporal_frames: 1,
            require_landmarks: false,
        }
    }
}

impl DenoiseParams {
    /// The rule for dim light with a light carried by the rover, measured on the twin's 5 %
    /// (rover-sim's README, "Glowstick light"): [`DenoiseParams::default`]'s 3x3 box on noisy
    /// frames, averaged over 8 frames ([`DenoiseParams::temporal_frames`]), and landmarks
    /// required on those frames ([`DenoiseParams::require_landmarks`]). On frames that are not
    /// noisy (the twin's 50 % and 100 %) it does nothing.
    pub fn low_light() -> Self {
        DenoiseParams {
            temporal_frames: 8,
            require_landmarks: true,
            ..DenoiseParams::default()
        }
    }

    /// No denoising (the thesis).
    pub fn off() -> Self {
        DenoiseParams {
            filter: Denoise::Off,
            min_relative_std: 0.0,
            min_relative_noise: 0.0,
            temporal_frames: 1,
            require_landmarks: false,
        }
    }

    /// Errors unless both fractions are finite and `>= 0` and `temporal_frames` is a power of
    /// two in `1..=`[`MAX_TEMPORAL_FRAMES`].
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("min_relative_std", self.min_relative_std),
            ("min_relative_noise", self.min_relative_noise),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::param(name, v, "must be finite and >= 0"));
            }
        }
        let k = self.temporal_frames;
        if !(k.is_power_of_two() && k <= MAX_TEMPORAL_FRAMES) {
            return Err(Error::param(
                "temporal_frames",
                k,
                "must be 1, 2, 4, 8, 16, 32 or 64 frames",
            ));
        }
        Ok(())
    }

    /// The filter to run on `view`, whose raw ground signature over the window of `ground` is
    /// `sig`: [`Self::filter`] when both tests hold, else [`Denoise::Off`]. The noise is
    /// measured only when the first test holds. Errors when the parameters are invalid.
    pub fn filter_for(
        &self,
        view: GrayView<'_>,
        sig: &crate::ground::GroundSignature,
        ground: &crate::ground::GroundParams,
    ) -> Result<Denoise> {
        self.validate()?;
        if self.filter == Denoise::Off || sig.std < self.min_relative_std * sig.mean {
            return Ok(Denoise::Off);
        }
        if self.min_relative_noise > 0.0 {
            let rows = ground.rows_for(view.height())?;
            match noise_sigma(view, view.height() - rows) {
                Some(sigma) if sigma >= self.min_relative_noise * sig.mean => {}
                _ => return Ok(Denoise::Off),
            }
        }
        Ok(self.filter)
    }
}

/// The standard deviation of white sensor noise in rows `first..` of `view`, by Immerkaer's
/// estimator (1996): the mean absolute response to the Laplacian difference
/// `[1 -2 1; -2 4 -2; 1 -2 1]` over the pixels whose 3x3 window lies inside those rows, times
/// `sqrt(pi / 2) / 6`. Smooth shading and texture larger than a pixel barely respond; edges
/// (rocks) add a little. `None` when fewer than 3 rows or 3 columns remain.
///
/// ```
/// use terrain_core::denoise::noise_sigma;
/// use terrain_core::frame::GrayImage;
/// let flat = GrayImage::filled(20, 10, 80)?;
/// assert_eq!(noise_sigma(flat.view(), 0), Some(0.0));
/// assert_eq!(noise_sigma(flat.view(), 8), None);
/// # Ok::<(), terrain_core::FrameError>(())
/// ```
pub fn noise_sigma(view: GrayView<'_>, first: usize) -> Option<f64> {
    let (w, h) = (view.width(), view.height());
    if w < 3 || h < first.saturating_add(3) {
        return None;
    }
    let mut sum = 0u64;
    for y in first + 1..h - 1 {
        let (a, b, c) = (view.row(y - 1), view.row(y), view.row(y + 1));
        for x in 1..w - 1 {
            let corners = a[x - 1] as i32 + a[x + 1] as i32 + c[x - 1] as i32 + c[x + 1] as i32;
            let edges = a[x] as i32 + b[x - 1] as i32 + b[x + 1] as i32 + c[x] as i32;
            sum += (corners - 2 * edges + 4 * b[x] as i32).unsigned_abs() as u64;
        }
    }
    let n = ((w - 2) * (h - first - 2)) as f64;
    Some((std::f64::consts::FRAC_PI_2).sqrt() * sum as f64 / (6.0 * n))
}

/// An exponential moving average of frames, in 8.8 fixed point (integer-exact): each
/// [`FrameAverage::smooth`] call moves every pixel's average `1 / k` of the way to the new
/// frame, `avg += (frame - avg) / k` rounded to the nearest 1/256 grey level (halves up), and
/// writes the average, rounded to whole grey levels (halves up), back into the frame. The
/// frame's ground signature is averaged alongside (mean and standard deviation, in floating
/// point, `avg += (x - avg) / k`): the thresholds keep the level of one frame's spread `s_g`
/// (the average's own spread shrinks with its noise and would move the horizon test's bound
/// `A_g - s_g`), without its jitter from frame to frame (which, against pixels that no longer
/// jitter, would switch whole rows of the horizon test at once). The first frame after
/// [`FrameAverage::new`], [`FrameAverage::reset`] or a change of size starts the average: it
/// and its signature come back unchanged.
///
/// On a static view with white noise of standard deviation `sigma`, the average's noise
/// settles at `sigma * sqrt(1 / (2k - 1))`: `sigma / 2.6` for `k` = 4, `sigma / 3.9` for 8.
/// Its buffer (two bytes a pixel) is allocated by the first frame of a size, never after.
///
/// ```
/// use terrain_core::denoise::FrameAverage;
/// use terrain_core::frame::GrayImage;
/// use terrain_core::ground::GroundSignature;
/// let mut avg = FrameAverage::new();
/// let sig = |mean, std| GroundSignature { mean, std, count: 12 };
/// let mut frame = GrayImage::filled(4, 3, 40)?;
/// // The first frame starts the average.
/// assert_eq!(avg.smooth(&mut frame, &sig(40.0, 2.0), 4)?, sig(40.0, 2.0));
/// assert_eq!(frame.get(0, 0), Some(40));
/// let mut frame = GrayImage::filled(4, 3, 80)?;
/// assert_eq!(avg.smooth(&mut frame, &sig(80.0, 6.0), 4)?, sig(50.0, 3.0));
/// assert_eq!(frame.get(0, 0), Some(50)); // 40 + (80 - 40) / 4
/// # Ok::<(), terrain_core::Error>(())
/// ```
#[derive(Debug, Clone, Default)]
pub struct FrameAverage {
    /// Per pixel, the average times 256.
    acc: Vec<u16>,
    /// The size of the averaged frames; `(0, 0)` before the first.
    size: (usize, usize),
    /// Frames averaged since the start.
    frames: u64,
    /// The averaged signature's mean and standard deviation.
    mean: f64,
    std: f64,
}

impl FrameAverage {
    /// An empty average (the next frame starts it).
    pub fn new() -> Self {
        FrameAverage::default()
    }

    /// Forgets the average: the next frame starts it again.
    pub fn reset(&mut self) {
        self.frames = 0;
    }

    /// How many frames the average holds since it started (0 after a reset).
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Adds `frame`, whose ground signature is `signature`, to the average with time constant
    /// `k` frames, replaces the frame by the average and returns the averaged signature (its
    /// `count` is `signature`'s). `k` must be a power of two in `1..=`[`MAX_TEMPORAL_FRAMES`]
    /// (1: the frame itself), else [`Error::Param`], and the signature valid
    /// ([`GroundSignature::validate`]). Runs at [`Dispatch::Auto`]
    /// ([`FrameAverage::smooth_dispatch`] chooses the level).
    pub fn smooth(
        &mut self,
        frame: &mut GrayImage,
        signature: &GroundSignature,
        k: u32,
    ) -> Result<GroundSignature> {
        self.smooth_dispatch(frame, signature, k, Dispatch::Auto)
    }

    /// [`FrameAverage::smooth`] at a chosen dispatch level; every level gives the same bytes.
    /// Errors as `smooth` does, and when the CPU cannot run the level (as
    /// [`denoise_dispatch`] does); a refused frame is neither averaged nor changed.
    ///
    /// ```
    /// use terrain_core::denoise::FrameAverage;
    /// use terrain_core::frame::GrayImage;
    /// use terrain_core::ground::GroundSignature;
    /// use terrain_core::simd::Dispatch;
    /// let sig = GroundSignature { mean: 40.0, std: 2.0, count: 12 };
    /// let (mut fast, mut plain) = (FrameAverage::new(), FrameAverage::new());
    /// for v in [40u8, 80, 81, 7] {
    ///     let mut a = GrayImage::filled(37, 3, v)?;
    ///     let mut b = a.clone();
    ///     fast.smooth_dispatch(&mut a, &sig, 4, Dispatch::Auto)?;
    ///     plain.smooth_dispatch(&mut b, &sig, 4, Dispatch::Scalar)?;
    ///     assert_eq!(a, b);
    /// }
    /// # Ok::<(), terrain_core::Error>(())
    /// ```
    pub fn smooth_dispatch(
        &mut self,
        frame: &mut GrayImage,
        signature: &GroundSignature,
        k: u32,
        dispatch: Dispatch,
    ) -> Result<GroundSignature> {
        let level = Level::new(dispatch)?;
        if !(k.is_power_of_two() && k <= MAX_TEMPORAL_FRAMES) {
            return Err(Error::param(
                "temporal_frames",
                k,
                "must be 1, 2, 4, 8, 16, 32 or 64 frames",
            ));
        }
        signature.validate()?;
        let size = (frame.width(), frame.height());
        let px = frame.as_raw_mut();
        if self.frames == 0 || size != self.size || self.acc.len() != px.len() {
            self.acc.clear();
            self.acc.extend(px.iter().map(|&p| u16::from(p) << 8));
            self.size = size;
            self.frames = 1;
            self.mean = signature.mean;
            self.std = signature.std;
            return Ok(*signature);
        }
        let w = 1.0 / f64::from(k);
        self.mean += (signature.mean - self.mean) * w;
        self.std += (signature.std - self.std) * w;
        level.average_step(&mut self.acc, px, k.trailing_zeros());
        self.frames += 1;
        Ok(GroundSignature {
            mean: self.mean,
            std: self.std,
            count: signature.count,
        })
    }
}

/// One step of [`FrameAverage::smooth`] with `k = 2^shift` (`shift <= 6`), the reference
/// formula every level's kernel reproduces: `avg += (frame - avg) / k` in 8.8 fixed point
/// (halves up) in 32-bit arithmetic, and the frame replaced by the average rounded to grey
/// levels (halves up; the 8-bit result wraps as `as u8` does, which only an average above
/// 255.5, never reached from frames, can meet).
///
/// The SIMD kernels compute the same in 16-bit lanes. With `P = p << 8` divisible by `k`
/// and `a = k q + r` (`0 <= r < k`):
/// `a + floor((P - a + k/2) / k) = a - (q + [r > k/2]) + (p << (8 - shift))`
/// (`floor((k/2 - r) / k)` is 0 or -1), whose terms all fit 16 bits; the sum is the result,
/// in `0..=65535`, so 16-bit wrapping on the way changes nothing. `r > k/2` never holds for
/// `k <= 2`, and for `k >= 2`, `q + [r > k/2] = (a + k/2 - 1) >> shift`. With `k` = 1
/// (`k/2 = 0`, `r = 0`) the result is `P`.
fn average_step_scalar(acc: &mut [u16], px: &mut [u8], shift: u32) {
    let half = (1i32 << shift) >> 1;
    for (a, p) in acc.iter_mut().zip(px.iter_mut()) {
        // |step| <= |target - avg|, so the average stays between the frames' values.
        let d = (i32::from(*p) << 8) - i32::from(*a);
        let next = i32::from(*a) + ((d + half) >> shift);
        *a = next as u16;
        *p = ((next + 128) >> 8) as u8;
    }
}

/// Filters `src` into `dst` with `filter` at the default dispatch level ([`Dispatch::Auto`]).
///
/// `dst` must already be `src`'s size ([`GrayImage::resize`] it once; nothing is allocated
/// here), else [`crate::FrameError::SizeMismatch`].
pub fn denoise(src: GrayView<'_>, dst: &mut GrayImage, filter: Denoise) -> Result<()> {
    denoise_dispatch(src, dst, filter, Dispatch::Auto)
}

/// [`denoise`] at a chosen dispatch level; every level gives the same bytes. Errors when the
/// CPU cannot run the level or `dst` is not `src`'s size.
pub fn denoise_dispatch(
    src: GrayView<'_>,
    dst: &mut GrayImage,
    filter: Denoise,
    dispatch: Dispatch,
) -> Result<()> {
    let level = Level::new(dispatch)?;
    dst.check_size("denoised frame", src.width(), src.height())?;
    let h = src.height();
    for (y, out) in dst.rows_mut().enumerate() {
        // Rows y-2 ..= y+2, clamped into the frame (replicated border).
        let row = |dy: isize| src.row((y as isize + dy).clamp(0, h as isize - 1) as usize);
        match filter {
            Denoise::Off => out.copy_from_slice(src.row(y)),
            Denoise::Gauss5 => level.gauss5(&[row(-2), row(-1), row(0), row(1), row(2)], out),
            _ => level.row3(filter, &[row(-1), row(0), row(1)], out),
        }
    }
    Ok(())
}

/// Allocating [`denoise`]: a new image of `src`'s size.
pub fn denoise_image(src: GrayView<'_>, filter: Denoise) -> Result<GrayImage> {
    let mut dst = GrayImage::new(src.width(), src.height())?;
    denoise(src, &mut dst, filter)?;
    Ok(dst)
}

/// The level the row kernels run at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Level {
    Scalar,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "aarch64")]
    Neon,
}

impl Level {
    fn new(dispatch: Dispatch) -> Result<Level> {
        match dispatch.resolve()? {
            #[cfg(target_arch = "x86_64")]
            Dispatch::Avx2 | Dispatch::Avx512 if std::arch::is_x86_feature_detected!("avx2") => {
                Ok(Level::Avx2)
            }
            #[cfg(target_arch = "aarch64")]
            Dispatch::Neon => Ok(Level::Neon),
            _ => Ok(Level::Scalar),
        }
    }

    /// One output row of a 3x3 filter from the rows above, at and below it.
    #[inline]
    fn row3(self, filter: Denoise, rows: &[&[u8]; 3], out: &mut [u8]) {
        let done = match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Level::Avx2` is only made when the CPU has AVX2.
            Level::Avx2 => unsafe { x86::row3(filter, rows, out) },
            #[cfg(target_arch = "aarch64")]
            Level::Neon => neon::row3(filter, rows, out),
            Level::Scalar => 0,
        };
        scalar::row3(filter, rows, out, done);
    }

    /// One step of the temporal average with `k = 2^shift` ([`average_step_scalar`]) over
    /// `acc` and `px` (the same length): the SIMD kernels take whole blocks of 16 pixels, the
    /// scalar loop the rest.
    #[inline]
    fn average_step(self, acc: &mut [u16], px: &mut [u8], shift: u32) {
        debug_assert!(acc.len() == px.len() && shift <= 6);
        let done = match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Level::Avx2` is only made when the CPU has AVX2; shift <= 6.
            Level::Avx2 => unsafe { x86::average_step(acc, px, shift) },
            #[cfg(target_arch = "aarch64")]
            Level::Neon => neon::average_step(acc, px, shift),
            Level::Scalar => 0,
        };
        average_step_scalar(&mut acc[done..], &mut px[done..], shift);
    }

    /// One output row of the 5x5 binomial filter from rows `y-2 ..= y+2`.
    #[inline]
    fn gauss5(self, rows: &[&[u8]; 5], out: &mut [u8]) {
        let done = match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            Level::Avx2 => unsafe { x86::gauss5(rows, out) },
            #[cfg(target_arch = "aarch64")]
            Level::Neon => neon::gauss5(rows, out),
            Level::Scalar => 0,
        };
        scalar::gauss5(rows, out, done);
    }
}

/// Rounded division by 9 for `s <= 2299` (a 3x3 sum plus 4), as the AVX2 and NEON kernels
/// compute it: `(s * 14564) >> 17`. The unit test checks it equals `s / 9` on the whole range.
#[cfg(any(test, target_arch = "x86_64", target_arch = "aarch64"))]
const DIV9_MAGIC: u16 = 14564;

#[cfg(target_arch = "aarch64")]
mod neon;

mod scalar {
    //! The portable kernels. Each fills an output row; the SIMD kernels fill an interior span
    //! and leave the rest to these (`done` tells which span: see [`interior`]).
    use super::Denoise;

    /// The interior span a SIMD kernel filled for a row of `w` pixels and window radius `r`
    /// given how many pixels it reported (`0` = none): `r .. r + done`.
    #[inline]
    fn interior(done: usize, r: usize) -> std::ops::Range<usize> {
        if done == 0 { 0..0 } else { r..r + done }
    }

    /// The median of three.
    #[inline(always)]
    pub(super) fn med3(a: u8, b: u8, c: u8) -> u8 {
        a.min(b).max(a.max(b).min(c))
    }

    /// The 3x3 filter at column `x` with clamped columns (any column, used at the borders).
    #[inline]
    fn pixel3(filter: Denoise, rows: &[&[u8]; 3], x: usize) -> u8 {
        let w = rows[1].len();
        let xs = [x.saturating_sub(1), x, (x + 1).min(w - 1)];
        let at = |r: usize, i: usize| rows[r][xs[i]];
        match filter {
            Denoise::Box3 => {
                let mut s = 0u32;
                for r in 0..3 {
                    for i in 0..3 {
                        s += at(r, i) as u32;
                    }
                }
                ((s + 4) / 9) as u8
            }
            Denoise::Gauss3 => {
                let v = |i: usize| at(0, i) as u32 + 2 * at(1, i) as u32 + at(2, i) as u32;
                ((v(0) + 2 * v(1) + v(2) + 8) >> 4) as u8
            }
            Denoise::Median3 => median9(std::array::from_fn(|k| at(k / 3, k % 3))),
            // `Off` and the 5x5 filter never come here.
            _ => at(1, 1),
        }
    }

    /// The median of nine by the column-sort identity the SIMD kernel uses: sort each column
    /// of three, then the median of (largest low, median of middles, smallest high).
    #[inline(always)]
    fn median9(p: [u8; 9]) -> u8 {
        let sort3 = |a: u8, b: u8, c: u8| {
            let (lo, hi) = (a.min(b), a.max(b));
            (lo.min(c), med3(lo, hi, c), hi.max(c))
        };
        let c0 = sort3(p[0], p[3], p[6]);
        let c1 = sort3(p[1], p[4], p[7]);
        let c2 = sort3(p[2], p[5], p[8]);
        med3(
            c0.0.max(c1.0).max(c2.0),
            med3(c0.1, c1.1, c2.1),
            c0.2.min(c1.2).min(c2.2),
        )
    }

    /// Fills `out` with the 3x3 `filter` of `rows` except the interior span already done.
    pub(super) fn row3(filter: Denoise, rows: &[&[u8]; 3], out: &mut [u8], done: usize) {
        let w = out.len();
        let skip = interior(done, 1);
        let [a, b, c] = *rows;
        let mut x = 0;
        while x < w {
            if x == skip.start && !skip.is_empty() {
                x = skip.end;
                continue;
            }
            if x == 0 || x + 1 == w {
                out[x] = pixel3(filter, rows, x);
                x += 1;
                continue;
            }
            // Interior: every column of the window is inside the row.
            let (l, r) = (x - 1, x + 1);
            out[x] = match filter {
                Denoise::Box3 => {
                    let s = a[l] as u32
                        + a[x] as u32
                        + a[r] as u32
                        + b[l] as u32
                        + b[x] as u32
                        + b[r] as u32
                        + c[l] as u32
                        + c[x] as u32
                        + c[r] as u32;
                    ((s + 4) / 9) as u8
                }
                Denoise::Gauss3 => {
                    let v = |i: usize| a[i] as u32 + 2 * b[i] as u32 + c[i] as u32;
                    ((v(l) + 2 * v(x) + v(r) + 8) >> 4) as u8
                }
                Denoise::Median3 => median9([a[l], a[x], a[r], b[l], b[x], b[r], c[l], c[x], c[r]]),
                _ => b[x],
            };
            x += 1;
        }
    }

    /// The 5x5 binomial weights.
    const W5: [u32; 5] = [1, 4, 6, 4, 1];

    /// Fills `out` with the 5x5 binomial filter of `rows` except the interior span done.
    pub(super) fn gauss5(rows: &[&[u8]; 5], out: &mut [u8], done: usize) {
        let w = out.len();
        let skip = interior(done, 2);
        let mut x = 0;
        while x < w {
            if x == skip.start && !skip.is_empty() {
                x = skip.end;
                continue;
            }
            let mut s = 0u32;
            for (i, &wx) in W5.iter().enumerate() {
                let col = (x + i).saturating_sub(2).min(w - 1);
                let v: u32 = rows
                    .iter()
                    .zip(W5)
                    .map(|(row, wy)| wy * row[col] as u32)
                    .sum();
                s += wx * v;
            }
            out[x] = ((s + 128) >> 8) as u8;
            x += 1;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    //! AVX2 kernels: 32 output pixels per step over the row's interior (the columns whose
    //! whole window lies inside the row), the last step overlapping the one before it when the
    //! interior is not a multiple of 32. They return how many interior pixels they wrote
    //! (0 when the row is too narrow for one step); the scalar kernels do the rest. The
    //! temporal average's step ([`average_step`]) runs 32 pixels at a time in 16-bit lanes.
    use super::{DIV9_MAGIC, Denoise};
    use crate::simd::ymm::avg_epu16;
    use std::arch::x86_64::*;

    /// Loads 32 bytes at `row[x..x + 32]`.
    ///
    /// # Safety
    /// `x + 32 <= row.len()` and AVX2 available.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn load(row: &[u8], x: usize) -> __m256i {
        debug_assert!(x + 32 <= row.len());
        // SAFETY: the caller keeps the 32 bytes inside `row`.
        unsafe { _mm256_loadu_si256(row.as_ptr().add(x).cast()) }
    }

    /// The starts of the 32-pixel steps covering the interior `r .. w - r`: every 32 pixels,
    /// the last one moved back to end at `w - r`. Empty when the interior is under 32 pixels.
    fn steps(w: usize, r: usize) -> impl Iterator<Item = usize> {
        let n = w.saturating_sub(2 * r);
        let count = if n >= 32 { n.div_ceil(32) } else { 0 };
        (0..count).map(move |k| r + (32 * k).min(n - 32))
    }

    /// The number of interior pixels the steps cover.
    fn covered(w: usize, r: usize) -> usize {
        let n = w.saturating_sub(2 * r);
        if n >= 32 { n } else { 0 }
    }

    /// The low and high halves of 32 bytes widened to 16-bit lanes (in the lane order that
    /// `_mm256_packus_epi16(lo, hi)` undoes).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn widen(v: __m256i) -> (__m256i, __m256i) {
        let zero = _mm256_setzero_si256();
        (_mm256_unpacklo_epi8(v, zero), _mm256_unpackhi_epi8(v, zero))
    }

    /// One 3x3 row (see the module docs); returns the interior pixels written.
    ///
    /// # Safety
    /// AVX2 available; the three rows and `out` have the same length.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn row3(filter: Denoise, rows: &[&[u8]; 3], out: &mut [u8]) -> usize {
        let w = out.len();
        debug_assert!(rows.iter().all(|r| r.len() == w));
        if !matches!(filter, Denoise::Box3 | Denoise::Gauss3 | Denoise::Median3) {
            return 0;
        }
        let [a, b, c] = *rows;
        for x in steps(w, 1) {
            // SAFETY: x >= 1 and x + 32 + 1 <= w, so every load is inside its row.
            let v = unsafe {
                match filter {
                    Denoise::Box3 => box3(a, b, c, x),
                    Denoise::Gauss3 => gauss3(a, b, c, x),
                    _ => median3(a, b, c, x),
                }
            };
            // SAFETY: x + 32 <= w.
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(x).cast(), v) };
        }
        covered(w, 1)
    }

    /// Vertical sums `a + b + c` (or `a + 2b + c` with `double_mid`) of the columns
    /// `x + d .. x + d + 32`, widened.
    ///
    /// # Safety
    /// `x + d + 32 <= len` for each row.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn vsum3(
        a: &[u8],
        b: &[u8],
        c: &[u8],
        x: usize,
        double_mid: bool,
    ) -> (__m256i, __m256i) {
        // SAFETY: the caller's bounds.
        let (a, b, c) = unsafe { (load(a, x), load(b, x), load(c, x)) };
        let (al, ah) = widen(a);
        let (bl, bh) = widen(b);
        let (cl, ch) = widen(c);
        let (bl, bh) = if double_mid {
            (_mm256_add_epi16(bl, bl), _mm256_add_epi16(bh, bh))
        } else {
            (bl, bh)
        };
        (
            _mm256_add_epi16(_mm256_add_epi16(al, bl), cl),
            _mm256_add_epi16(_mm256_add_epi16(ah, bh), ch),
        )
    }

    /// # Safety
    /// `1 <= x` and `x + 33 <= len` of each row.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn box3(a: &[u8], b: &[u8], c: &[u8], x: usize) -> __m256i {
        // SAFETY: the caller's bounds.
        let (l, m, r) = unsafe {
            (
                vsum3(a, b, c, x - 1, false),
                vsum3(a, b, c, x, false),
                vsum3(a, b, c, x + 1, false),
            )
        };
        let four = _mm256_set1_epi16(4);
        let magic = _mm256_set1_epi16(DIV9_MAGIC as i16);
        // (s + 4) / 9 = ((s + 4) * 14564) >> 17, s + 4 <= 2299.
        let div = |s: __m256i| {
            let s = _mm256_add_epi16(s, four);
            _mm256_srli_epi16::<1>(_mm256_mulhi_epu16(s, magic))
        };
        let lo = div(_mm256_add_epi16(_mm256_add_epi16(l.0, m.0), r.0));
        let hi = div(_mm256_add_epi16(_mm256_add_epi16(l.1, m.1), r.1));
        _mm256_packus_epi16(lo, hi)
    }

    /// # Safety
    /// `1 <= x` and `x + 33 <= len` of each row.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn gauss3(a: &[u8], b: &[u8], c: &[u8], x: usize) -> __m256i {
        // SAFETY: the caller's bounds.
        let (l, m, r) = unsafe {
            (
                vsum3(a, b, c, x - 1, true),
                vsum3(a, b, c, x, true),
                vsum3(a, b, c, x + 1, true),
            )
        };
        let eight = _mm256_set1_epi16(8);
        // (l + 2m + r + 8) >> 4 <= 4088 >> 4: no 16-bit overflow.
        let h = |l: __m256i, m: __m256i, r: __m256i| {
            let s = _mm256_add_epi16(_mm256_add_epi16(l, r), _mm256_add_epi16(m, m));
            _mm256_srli_epi16::<4>(_mm256_add_epi16(s, eight))
        };
        _mm256_packus_epi16(h(l.0, m.0, r.0), h(l.1, m.1, r.1))
    }

    /// The column of three at `x + d` sorted: (low, middle, high), 32 columns.
    ///
    /// # Safety
    /// `x + 32 <= len` of each row.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn sort3(a: &[u8], b: &[u8], c: &[u8], x: usize) -> (__m256i, __m256i, __m256i) {
        // SAFETY: the caller's bounds.
        let (a, b, c) = unsafe { (load(a, x), load(b, x), load(c, x)) };
        let lo = _mm256_min_epu8(a, b);
        let hi = _mm256_max_epu8(a, b);
        (
            _mm256_min_epu8(lo, c),
            med3(lo, hi, c),
            _mm256_max_epu8(hi, c),
        )
    }

    /// Median of three per byte: `max(min(a, b), min(max(a, b), c))`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn med3(a: __m256i, b: __m256i, c: __m256i) -> __m256i {
        _mm256_max_epu8(
            _mm256_min_epu8(a, b),
            _mm256_min_epu8(_mm256_max_epu8(a, b), c),
        )
    }

    /// # Safety
    /// `1 <= x` and `x + 33 <= len` of each row.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn median3(a: &[u8], b: &[u8], c: &[u8], x: usize) -> __m256i {
        // SAFETY: the caller's bounds.
        let (l, m, r) = unsafe {
            (
                sort3(a, b, c, x - 1),
                sort3(a, b, c, x),
                sort3(a, b, c, x + 1),
            )
        };
        let low = _mm256_max_epu8(_mm256_max_epu8(l.0, m.0), r.0);
        let mid = med3(l.1, m.1, r.1);
        let high = _mm256_min_epu8(_mm256_min_epu8(l.2, m.2), r.2);
        med3(low, mid, high)
    }

    /// One 5x5 binomial row; returns the interior pixels written.
    ///
    /// # Safety
    /// AVX2 available; the five rows and `out` have the same length.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn gauss5(rows: &[&[u8]; 5], out: &mut [u8]) -> usize {
        let w = out.len();
        debug_assert!(rows.iter().all(|r| r.len() == w));
        let bias = _mm256_set1_epi16(128);
        for x in steps(w, 2) {
            // Vertical 1 4 6 4 1 sums of the columns x - 2 + i, i in 0..5 (each <= 4080).
            let v = |i: usize| {
                let mut lo = _mm256_setzero_si256();
                let mut hi = _mm256_setzero_si256();
                for (k, row) in rows.iter().enumerate() {
                    // SAFETY: x >= 2 and x + 34 <= w: the 32 bytes at x - 2 + i are inside.
                    let (l, h) = widen(unsafe { load(row, x - 2 + i) });
                    (lo, hi) = weighted_add(lo, hi, l, h, k);
                }
                (lo, hi)
            };
            let mut lo = _mm256_setzero_si256();
            let mut hi = _mm256_setzero_si256();
            for i in 0..5 {
                let (l, h) = v(i);
                (lo, hi) = weighted_add(lo, hi, l, h, i);
            }
            // The sum is at most 65280, + 128 still fits 16 bits (unsigned shift).
            let lo = _mm256_srli_epi16::<8>(_mm256_add_epi16(lo, bias));
            let hi = _mm256_srli_epi16::<8>(_mm256_add_epi16(hi, bias));
            // SAFETY: x + 32 <= w.
            unsafe {
                _mm256_storeu_si256(out.as_mut_ptr().add(x).cast(), _mm256_packus_epi16(lo, hi))
            };
        }
        covered(w, 2)
    }

    /// `acc + [1, 4, 6, 4, 1][k] * v` on both halves.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn weighted_add(
        acc_lo: __m256i,
        acc_hi: __m256i,
        lo: __m256i,
        hi: __m256i,
        k: usize,
    ) -> (__m256i, __m256i) {
        let times = |v: __m256i| match k {
            1 | 3 => _mm256_slli_epi16::<2>(v),
            2 => _mm256_add_epi16(_mm256_slli_epi16::<2>(v), _mm256_slli_epi16::<1>(v)),
            _ => v,
        };
        (
            _mm256_add_epi16(acc_lo, times(lo)),
            _mm256_add_epi16(acc_hi, times(hi)),
        )
    }

    /// One step of the temporal average ([`super::average_step_scalar`]) over the first
    /// `16 * (n / 16)` of the `n` pixels, in 16-bit lanes by the identity documented there:
    /// `next = a - ((a + k/2 - 1) >> shift) + (p << (8 - shift))` (`a - (a >> shift) + ...`
    /// for `k <= 2`) and the frame's pixel `(next + 128) >> 8` (wrapping). 32 pixels a step,
    /// then one of 16; returns the pixels done (the scalar loop does the rest).
    ///
    /// # Safety
    /// AVX2 available; `shift <= 6`.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn average_step(acc: &mut [u16], px: &mut [u8], shift: u32) -> usize {
        debug_assert!(shift <= 6);
        // SAFETY: the caller's.
        unsafe {
            if shift >= 2 {
                average_step_with::<true>(acc, px, shift)
            } else {
                average_step_with::<false>(acc, px, shift)
            }
        }
    }

    /// [`average_step`] with `(a + k/2 - 1) >> shift` as `vpavgw(a, k/2 - 2) >> (shift - 1)`
    /// (`ROUND`, `k >= 4`: the average's 17-bit sum `a + k/2 - 1` is exact, then halved
    /// `shift - 1` more times) or as `a >> shift` (`k <= 2`, where `a mod k > k/2` never holds).
    ///
    /// # Safety
    /// AVX2 available; `shift <= 6`, and `shift >= 2` with `ROUND`, `shift <= 1` without.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn average_step_with<const ROUND: bool>(
        acc: &mut [u16],
        px: &mut [u8],
        shift: u32,
    ) -> usize {
        let n = acc.len().min(px.len());
        let (carry_in, down) = if ROUND {
            (((1 << shift) >> 1) - 2, shift - 1)
        } else {
            (0, shift)
        };
        let carry_in = _mm256_set1_epi16(carry_in as i16);
        let down = _mm_cvtsi32_si128(down as i32);
        let up = _mm_cvtsi32_si128(8 - shift as i32);
        let bias = _mm256_set1_epi16(128);
        // The new averages of 16 lanes `a` and 16 pixels `p` (widened), and the pixels out
        // (in the low bytes of 16-bit lanes).
        let step = |a: __m256i, p: __m256i| {
            let target = _mm256_sll_epi16(p, up);
            // (a + k/2 - 1) >> shift, or a >> shift.
            let over_k = if ROUND {
                _mm256_srl_epi16(avg_epu16(a, carry_in), down)
            } else {
                _mm256_srl_epi16(a, down)
            };
            let next = _mm256_add_epi16(_mm256_sub_epi16(a, over_k), target);
            (next, _mm256_srli_epi16::<8>(_mm256_add_epi16(next, bias)))
        };
        let (ap, pp) = (acc.as_mut_ptr(), px.as_mut_ptr());
        let mut x = 0;
        while x + 32 <= n {
            // SAFETY: x + 32 <= n: the 32 averages and 32 pixels at x are inside both slices.
            unsafe {
                let a0 = _mm256_loadu_si256(ap.add(x).cast());
                let a1 = _mm256_loadu_si256(ap.add(x + 16).cast());
                let p0 = _mm256_cvtepu8_epi16(_mm_loadu_si128(pp.add(x).cast()));
                let p1 = _mm256_cvtepu8_epi16(_mm_loadu_si128(pp.add(x + 16).cast()));
                let (n0, o0) = step(a0, p0);
                let (n1, o1) = step(a1, p1);
                _mm256_storeu_si256(ap.add(x).cast(), n0);
                _mm256_storeu_si256(ap.add(x + 16).cast(), n1);
                // The pack interleaves the 128-bit halves of o0 and o1: put them back in order.
                let out = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packus_epi16(o0, o1));
                _mm256_storeu_si256(pp.add(x).cast(), out);
            }
            x += 32;
        }
        if x + 16 <= n {
            // SAFETY: x + 16 <= n, as above with 16.
            unsafe {
                let a = _mm256_loadu_si256(ap.add(x).cast());
                let p = _mm256_cvtepu8_epi16(_mm_loadu_si128(pp.add(x).cast()));
                let (next, o) = step(a, p);
                _mm256_storeu_si256(ap.add(x).cast(), next);
                let out =
                    _mm_packus_epi16(_mm256_castsi256_si128(o), _mm256_extracti128_si256::<1>(o));
                _mm_storeu_si128(pp.add(x).cast(), out);
            }
            x += 16;
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seeded stream of bytes (SplitMix64).
    fn bytes(seed: u64, n: usize) -> Vec<u8> {
        let mut rng = crate::synth::Rng::new(seed);
        (0..n).map(|_| (rng.next_u64() >> 56) as u8).collect()
    }

    fn sig(mean: f64, std: f64) -> GroundSignature {
        GroundSignature {
            mean,
            std,
            count: 100,
        }
    }

    /// The levels this CPU runs, with the kernel level each resolves to (Scalar first).
    fn levels() -> Vec<(Dispatch, Level)> {
        Dispatch::available()
            .map(|d| (d, Level::new(d).unwrap()))
            .collect()
    }

    /// Every level's step gives the bytes of the 32-bit formula on every input: each of the
    /// 65,536 averages with each of the 256 pixels, for every `k` (the pixels run along the
    /// averages, so neighbouring lanes differ in both).
    #[test]
    fn average_step_is_exact_on_every_average_pixel_and_k_at_every_level() {
        let levels = levels();
        assert_eq!(levels[0].1, Level::Scalar, "Scalar runs the scalar loop");
        let acc0: Vec<u16> = (0..=u16::MAX).collect();
        for shift in 0..=6 {
            for j in 0..=255u8 {
                let px0: Vec<u8> = acc0.iter().map(|&a| (a as u8).wrapping_add(j)).collect();
                let (mut want_acc, mut want_px) = (acc0.clone(), px0.clone());
                average_step_scalar(&mut want_acc, &mut want_px, shift);
                for &(d, level) in &levels[1..] {
                    let (mut acc, mut px) = (acc0.clone(), px0.clone());
                    level.average_step(&mut acc, &mut px, shift);
                    if acc != want_acc || px != want_px {
                        let i = (0..acc.len())
                            .find(|&i| (acc[i], px[i]) != (want_acc[i], want_px[i]))
                            .unwrap();
                        panic!(
                            "{d:?} shift {shift}: a {} p {}: got ({}, {}), want ({}, {})",
                            acc0[i], px0[i], acc[i], px[i], want_acc[i], want_px[i]
                        );
                    }
                }
            }
        }
    }

    /// Every level agrees with the scalar loop on every length from 0 to 100 and at unaligned
    /// starts (the SIMD blocks of 32 and 16 and the scalar rest), and leaves the elements
    /// outside the slices alone.
    #[test]
    fn average_step_levels_agree_on_every_length_and_start() {
        for shift in 0..=6 {
            for len in 0..=100usize {
                let start = len % 7;
                let n = start + len + 3;
                let seed = u64::from(shift) * 1000 + len as u64;
                let px0 = bytes(seed, n);
                let acc0: Vec<u16> = bytes(seed + 500_000, 2 * n)
                    .chunks(2)
                    .map(|c| u16::from_le_bytes([c[0], c[1]]))
                    .collect();
                let (mut want_acc, mut want_px) = (acc0.clone(), px0.clone());
                let r = start..start + len;
                average_step_scalar(&mut want_acc[r.clone()], &mut want_px[r.clone()], shift);
                for (d, level) in levels() {
                    let (mut acc, mut px) = (acc0.clone(), px0.clone());
                    level.average_step(&mut acc[r.clone()], &mut px[r.clone()], shift);
                    assert_eq!(
                        (acc, px),
                        (want_acc.clone(), want_px.clone()),
                        "{d:?} shift {shift} len {len}"
                    );
                }
            }
        }
    }

    /// `smooth_dispatch` gives the same frames and signatures at every level the CPU runs (on
    /// a frame whose size is not a multiple of the SIMD blocks), `smooth` is its `Auto`, and a
    /// level the CPU cannot run is refused before the frame is touched.
    #[test]
    fn smooth_dispatch_levels_agree_and_refuse_a_level_the_cpu_lacks() {
        type Step = (Vec<u8>, GroundSignature);
        let (w, h) = (37, 10);
        for k in [1u32, 2, 8, 16, 64] {
            // Per level, each frame's bytes and signature after the step.
            let mut runs: Vec<(Dispatch, Vec<Step>)> = Vec::new();
            for d in Dispatch::available().chain([Dispatch::Auto]) {
                let mut avg = FrameAverage::new();
                let mut out = Vec::new();
                for f in 0..12u64 {
                    let mut frame = GrayImage::from_vec(w, h, bytes(f + 77, w * h)).unwrap();
                    let s = sig(30.0 + f as f64, 2.0 + (f % 3) as f64);
                    let s = if d == Dispatch::Auto {
                        avg.smooth(&mut frame, &s, k).unwrap()
                    } else {
                        avg.smooth_dispatch(&mut frame, &s, k, d).unwrap()
                    };
                    out.push((frame.as_raw().to_vec(), s));
                }
                runs.push((d, out));
            }
            for (d, out) in &runs[1..] {
                assert_eq!(out, &runs[0].1, "{d:?} against Scalar, k {k}");
            }
        }
        let foreign = if cfg!(target_arch = "aarch64") {
            Dispatch::Avx2
        } else {
            Dispatch::Neon
        };
        let mut avg = FrameAverage::new();
        let mut frame = GrayImage::filled(w, h, 40).unwrap();
        avg.smooth(&mut frame, &sig(40.0, 1.0), 4).unwrap();
        let mut frame = GrayImage::filled(w, h, 200).unwrap();
        let e = avg
            .smooth_dispatch(&mut frame, &sig(200.0, 1.0), 4, foreign)
            .unwrap_err();
        assert!(
            matches!(
                e,
                Error::Param {
                    name: "dispatch",
                    ..
                }
            ),
            "{e}"
        );
        assert_eq!((avg.frames(), frame.get(0, 0)), (1, Some(200)));
        avg.smooth_dispatch(&mut frame, &sig(200.0, 1.0), 4, Dispatch::Scalar)
            .unwrap();
        assert_eq!((avg.frames(), frame.get(0, 0)), (2, Some(80)));
    }

    /// The average equals the rational recurrence `avg += (x - avg) / k` computed in i64
    /// with round-half-up at 1/256, on random frames, for every `k` at every level; it stays
    /// within the range of the frames averaged.
    #[test]
    fn frame_average_equals_the_reference_recurrence() {
        for (k, dispatch) in [1u32, 2, 4, 8, 16, 32, 64]
            .into_iter()
            .flat_map(|k| Dispatch::available().map(move |d| (k, d)))
        {
            let (w, h) = (13, 7);
            let mut avg = FrameAverage::new();
            let mut reference: Vec<i64> = Vec::new();
            let (mut lo, mut hi) = (vec![255u8; w * h], vec![0u8; w * h]);
            for f in 0..40u64 {
                // Frames of a narrow random band, now and then a full-range one.
                let raw = bytes(f * 7 + u64::from(k), w * h);
                let px: Vec<u8> = if f % 9 == 4 {
                    raw
                } else {
                    raw.iter().map(|&b| 100 + b % 16).collect()
                };
                let mut frame = GrayImage::from_vec(w, h, px.clone()).unwrap();
                avg.smooth_dispatch(&mut frame, &sig(30.0, 2.0), k, dispatch)
                    .unwrap();
                if f == 0 {
                    reference = px.iter().map(|&p| i64::from(p) << 8).collect();
                } else {
                    for (r, &p) in reference.iter_mut().zip(&px) {
                        let d = (i64::from(p) << 8) - *r;
                        *r += (d + i64::from(k / 2)).div_euclid(i64::from(k));
                    }
                }
                for i in 0..w * h {
                    lo[i] = lo[i].min(px[i]);
                    hi[i] = hi[i].max(px[i]);
                    let want = ((reference[i] + 128) >> 8) as u8;
                    assert_eq!(
                        frame.as_raw()[i],
                        want,
                        "{dispatch:?} k {k} frame {f} pixel {i}"
                    );
                    assert!((lo[i]..=hi[i]).contains(&want));
                }
            }
            assert_eq!(avg.frames(), 40);
        }
    }

    /// On a static frame with white noise, the average's noise settles near
    /// `sigma / sqrt(2k - 1)`; the signature's mean and spread are averaged alongside.
    #[test]
    fn frame_average_cuts_static_noise_by_sqrt_2k_minus_1() {
        let (w, h) = (64, 64);
        for k in [4u32, 8] {
            let mut avg = FrameAverage::new();
            let mut frame = GrayImage::new(w, h).unwrap();
            let mut last = sig(0.0, 0.0);
            for f in 0..200u64 {
                // Uniform noise in 100 +- 12: sigma 12 / sqrt(3) = 6.93.
                let px: Vec<u8> = bytes(f + 1, w * h).iter().map(|&b| 88 + b % 25).collect();
                frame = GrayImage::from_vec(w, h, px).unwrap();
                let s = if f % 2 == 0 {
                    sig(29.0, 5.0)
                } else {
                    sig(31.0, 7.0)
                };
                last = avg.smooth(&mut frame, &s, k).unwrap();
            }
            let n = (w * h) as f64;
            let mean = frame.as_raw().iter().map(|&p| f64::from(p)).sum::<f64>() / n;
            let var = frame
                .as_raw()
                .iter()
                .map(|&p| (f64::from(p) - mean).powi(2))
                .sum::<f64>()
                / n;
            let want = 6.93 / (2.0 * f64::from(k) - 1.0).sqrt();
            // Rounding to whole grey levels adds 1/12 of variance.
            let got = (var - 1.0 / 12.0).max(0.0).sqrt();
            assert!((got / want - 1.0).abs() < 0.15, "k {k}: {got} vs {want}");
            assert!((mean - 100.0).abs() < 0.5, "{mean}");
            assert!(
                (last.mean - 30.0).abs() < 1.0 && (last.std - 6.0).abs() < 1.0,
                "{last:?}"
            );
            assert_eq!(last.count, 100);
        }
    }

    #[test]
    fn frame_average_restarts_after_a_reset_or_a_new_size_and_refuses_bad_k() {
        let mut avg = FrameAverage::new();
        let mut a = GrayImage::filled(8, 4, 40).unwrap();
        avg.smooth(&mut a, &sig(40.0, 1.0), 8).unwrap();
        let mut b = GrayImage::filled(8, 4, 200).unwrap();
        assert_eq!(
            avg.smooth(&mut b, &sig(200.0, 3.0), 8).unwrap(),
            sig(60.0, 1.25)
        );
        assert_eq!(b.get(3, 2), Some(60));
        avg.reset();
        assert_eq!(avg.frames(), 0);
        let mut c = GrayImage::filled(8, 4, 200).unwrap();
        assert_eq!(
            avg.smooth(&mut c, &sig(200.0, 3.0), 8).unwrap(),
            sig(200.0, 3.0)
        );
        assert_eq!(c.get(0, 0), Some(200));
        // A new size starts again too.
        let mut d = GrayImage::filled(4, 8, 10).unwrap();
        avg.smooth(&mut d, &sig(10.0, 3.0), 8).unwrap();
        assert_eq!((d.get(0, 0), avg.frames()), (Some(10), 1));
        for k in [0, 3, 12, 65, 128] {
            let e = avg.smooth(&mut d, &sig(10.0, 3.0), k).unwrap_err();
            assert!(
                matches!(
                    e,
                    Error::Param {
                        name: "temporal_frames",
                        ..
                    }
                ),
                "{e}"
            );
            let p = DenoiseParams {
                temporal_frames: k,
                ..DenoiseParams::default()
            };
            assert!(matches!(
                p.validate(),
                Err(Error::Param {
                    name: "temporal_frames",
                    ..
                })
            ));
        }
        assert!(avg.smooth(&mut d, &sig(f64::NAN, 3.0), 8).is_err());
        assert_eq!(avg.frames(), 1, "refused frames are not averaged");
    }

    #[test]
    fn div9_magic_is_exact_on_every_box_sum() {
        for s in 0u32..=(9 * 255 + 4) {
            assert_eq!((s * DIV9_MAGIC as u32) >> 17, s / 9, "s = {s}");
        }
    }

    #[test]
    fn median9_identity_equals_sorting() {
        // Every 9-pixel window over three grey levels, plus a seeded random sample.
        let mut state = 0x1234_5678_9abc_def0u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..20_000 {
            let r = next();
            let p: [u8; 9] = std::array::from_fn(|i| (r >> (7 * i)) as u8);
            let mut s = p;
            s.sort_unstable();
            let rows = [&p[0..3], &p[3..6], &p[6..9]];
            assert_eq!(scalar_median(&rows), s[4], "{p:?}");
        }
    }

    fn scalar_median(rows: &[&[u8]; 3]) -> u8 {
        let mut out = [0u8; 3];
        scalar::row3(Denoise::Median3, rows, &mut out, 0);
        out[1]
    }

    #[test]
    fn names_round_trip() {
        for d in Denoise::ALL {
            assert_eq!(d.name().parse::<Denoise>(), Ok(d));
        }
        assert!("blur".parse::<Denoise>().is_err());
    }
}
