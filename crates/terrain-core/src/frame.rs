//! Frames: a borrowed grey [`GrayView`] with a row stride, an owned [`GrayImage`] and a
//! [`LabelImage`] of region labels.
//!
//! A row is `data[y * stride .. y * stride + width]`: the stride is what ROS calls `step`, OpenCV
//! `Mat::step` and numpy `strides[0]`, so padded rows and crops cost no copy.
//!
//! With the `image` feature, `GrayView` and `GrayImage` convert from `&image::GrayImage` by
//! `TryFrom` (not `From`: a 0x0 `image` buffer has no valid view).

use crate::error::FrameError;

/// Bytes a `width` x `height` frame with `stride` needs: `(height - 1) * stride + width`.
///
/// Checks the sizes are nonzero, `stride >= width` and that nothing overflows.
pub(crate) fn needed_len(width: usize, height: usize, stride: usize) -> Result<usize, FrameError> {
    if width == 0 || height == 0 {
        return Err(FrameError::Empty { width, height });
    }
    if stride < width {
        return Err(FrameError::StrideTooSmall { stride, width });
    }
    (height - 1)
        .checked_mul(stride)
        .and_then(|n| n.checked_add(width))
        .filter(|&n| n <= isize::MAX as usize)
        .ok_or(FrameError::TooLarge {
            width,
            height,
            stride,
        })
}

/// Pixel count `width * height` of an owned image, checked.
fn packed_len(width: usize, height: usize) -> Result<usize, FrameError> {
    needed_len(width, height, width)
}

/// `n` copies of `value`, or [`FrameError::TooLarge`] when the memory cannot be had (instead
/// of aborting the process, as `vec![value; n]` would).
fn try_filled<T: Clone>(
    n: usize,
    value: T,
    width: usize,
    height: usize,
) -> Result<Vec<T>, FrameError> {
    let mut v = Vec::new();
    try_grow(&mut v, n, value, width, height)?;
    Ok(v)
}

/// Resizes `v` to `n` elements (new ones `value`), or [`FrameError::TooLarge`] when the memory
/// cannot be had.
fn try_grow<T: Clone>(
    v: &mut Vec<T>,
    n: usize,
    value: T,
    width: usize,
    height: usize,
) -> Result<(), FrameError> {
    if n > v.len() {
        v.try_reserve_exact(n - v.len())
            .map_err(|_| FrameError::TooLarge {
                width,
                height,
                stride: width,
            })?;
    }
    v.resize(n, value);
    Ok(())
}

/// A borrowed 8-bit grey frame: `height` rows of `width` pixels, `stride` bytes apart.
///
/// ```
/// use terrain_core::frame::GrayView;
/// // 3x2 pixels, rows padded to 4 bytes.
/// let data = [1, 2, 3, 0, 4, 5, 6];
/// let view = GrayView::new(&data, 3, 2, 4)?;
/// assert_eq!(view.row(1), &[4, 5, 6]);
/// # Ok::<(), terrain_core::FrameError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GrayView<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
    stride: usize,
}

impl<'a> GrayView<'a> {
    /// A view of `data` as `width` x `height` pixels with rows `stride` bytes apart.
    ///
    /// Errors when a size is zero, `stride < width`, `data` is shorter than
    /// `(height - 1) * stride + width` bytes, or the size overflows.
    pub fn new(
        data: &'a [u8],
        width: usize,
        height: usize,
        stride: usize,
    ) -> Result<Self, FrameError> {
        let needed = needed_len(width, height, stride)?;
        if data.len() < needed {
            return Err(FrameError::BufferTooShort {
                len: data.len(),
                needed,
                width,
                height,
                stride,
            });
        }
        Ok(GrayView {
            data,
            width,
            height,
            stride,
        })
    }

    /// A view of tightly packed rows (`stride == width`).
    pub fn packed(data: &'a [u8], width: usize, height: usize) -> Result<Self, FrameError> {
        Self::new(data, width, height, width)
    }

    /// Width in pixels (at least 1).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels (at least 1).
    pub fn height(&self) -> usize {
        self.height
    }

    /// Bytes from the start of one row to the start of the next.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Number of pixels, `width * height`.
    pub fn pixel_count(&self) -> usize {
        self.width * self.height
    }

    /// The underlying buffer, from the first pixel on (it may hold padding and trailing bytes).
    pub fn as_bytes(&self) -> &'a [u8] {
        self.data
    }

    /// Row `y`: exactly `width` bytes.
    ///
    /// # Panics
    /// When `y >= height`. Use [`GrayView::get_row`] for a checked access.
    pub fn row(&self, y: usize) -> &'a [u8] {
        assert!(
            y < self.height,
            "row {y} out of a {}-row frame",
            self.height
        );
        let start = y * self.stride;
        &self.data[start..start + self.width]
    }

    /// Row `y`, or `None` when `y >= height`.
    pub fn get_row(&self, y: usize) -> Option<&'a [u8]> {
        (y < self.height).then(|| self.row(y))
    }

    /// The pixel at column `x`, row `y`, or `None` outside the frame.
    pub fn get(&self, x: usize, y: usize) -> Option<u8> {
        if x < self.width {
            self.get_row(y).map(|r| r[x])
        } else {
            None
        }
    }

    /// The rows from top to bottom, each exactly `width` bytes (reversible: `.rev()` is
    /// bottom-up).
    pub fn rows(&self) -> impl DoubleEndedIterator<Item = &'a [u8]> + ExactSizeIterator + 'a {
        let view = *self;
        (0..self.height).map(move |y| view.row(y))
    }

    /// The `w` x `h` crop whose top-left pixel is `(x, y)`, sharing this view's buffer.
    ///
    /// Errors when the crop is empty or does not fit inside the frame.
    pub fn sub_view(&self, x: usize, y: usize, w: usize, h: usize) -> Result<Self, FrameError> {
        if w == 0 || h == 0 {
            return Err(FrameError::Empty {
                width: w,
                height: h,
            });
        }
        let fits = x.checked_add(w).is_some_and(|e| e <= self.width)
            && y.checked_add(h).is_some_and(|e| e <= self.height);
        if !fits {
            return Err(FrameError::Layout(format!(
                "crop {w}x{h} at ({x}, {y}) does not fit a {}x{} frame",
                self.width, self.height
            )));
        }
        let start = y * self.stride + x;
        GrayView::new(&self.data[start..], w, h, self.stride)
    }

    /// Whether rows are packed without padding (`stride == width`, or a single row).
    pub fn is_packed(&self) -> bool {
        self.stride == self.width || self.height == 1
    }

    /// Copies the pixels into an owned, packed [`GrayImage`].
    pub fn to_image(&self) -> GrayImage {
        let mut data = Vec::with_capacity(self.pixel_count());
        for row in self.rows() {
            data.extend_from_slice(row);
        }
        GrayImage {
            data,
            width: self.width,
            height: self.height,
        }
    }
}

/// An owned 8-bit grey image with packed rows (`stride == width`).
///
/// ```
/// use terrain_core::frame::GrayImage;
/// let mut img = GrayImage::new(4, 3)?;
/// img.row_mut(2).fill(9);
/// assert_eq!(img.view().row(2), &[9, 9, 9, 9]);
/// # Ok::<(), terrain_core::FrameError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct GrayImage {
    data: Vec<u8>,
    width: usize,
    height: usize,
}

impl GrayImage {
    /// A black `width` x `height` image. Errors when a size is zero or overflows, or the memory cannot be had.
    pub fn new(width: usize, height: usize) -> Result<Self, FrameError> {
        Self::filled(width, height, 0)
    }

    /// A `width` x `height` image with every pixel `value`.
    pub fn filled(width: usize, height: usize, value: u8) -> Result<Self, FrameError> {
        let n = packed_len(width, height)?;
        Ok(GrayImage {
            data: try_filled(n, value, width, height)?,
            width,
            height,
        })
    }

    /// Takes `data` as packed rows; its length must be exactly `width * height`.
    pub fn from_vec(width: usize, height: usize, data: Vec<u8>) -> Result<Self, FrameError> {
        let n = packed_len(width, height)?;
        if data.len() != n {
            return Err(FrameError::Layout(format!(
                "a packed {width}x{height} image needs exactly {n} bytes, got {}",
                data.len()
            )));
        }
        Ok(GrayImage {
            data,
            width,
            height,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// `(width, height)`.
    pub fn dimensions(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// A borrowed view of the whole image.
    pub fn view(&self) -> GrayView<'_> {
        GrayView {
            data: &self.data,
            width: self.width,
            height: self.height,
            stride: self.width,
        }
    }

    /// Row `y`.
    ///
    /// # Panics
    /// When `y >= height`.
    pub fn row(&self, y: usize) -> &[u8] {
        assert!(
            y < self.height,
            "row {y} out of a {}-row image",
            self.height
        );
        &self.data[y * self.width..(y + 1) * self.width]
    }

    /// Row `y`, mutable.
    ///
    /// # Panics
    /// When `y >= height`.
    pub fn row_mut(&mut self, y: usize) -> &mut [u8] {
        assert!(
            y < self.height,
            "row {y} out of a {}-row image",
            self.height
        );
        &mut self.data[y * self.width..(y + 1) * self.width]
    }

    /// The rows, mutable, from top to bottom.
    pub fn rows_mut(&mut self) -> std::slice::ChunksExactMut<'_, u8> {
        self.data.chunks_exact_mut(self.width)
    }

    /// The pixel at `(x, y)`, or `None` outside the image.
    pub fn get(&self, x: usize, y: usize) -> Option<u8> {
        self.view().get(x, y)
    }

    /// The pixel at `(x, y)`, mutable, or `None` outside the image.
    pub fn get_mut(&mut self, x: usize, y: usize) -> Option<&mut u8> {
        if x < self.width && y < self.height {
            self.data.get_mut(y * self.width + x)
        } else {
            None
        }
    }

    /// The packed pixels, row after row.
    pub fn as_raw(&self) -> &[u8] {
        &self.data
    }

    /// The packed pixels, mutable.
    pub fn as_raw_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// The packed pixels, by value.
    pub fn into_raw(self) -> Vec<u8> {
        self.data
    }

    /// Makes the image `width` x `height`, keeping the allocation when it is large enough.
    /// The pixels are unspecified afterwards (kernels overwrite them). Allocates only when the
    /// image grows beyond its capacity.
    pub fn resize(&mut self, width: usize, height: usize) -> Result<(), FrameError> {
        let n = packed_len(width, height)?;
        try_grow(&mut self.data, n, 0, width, height)?;
        self.width = width;
        self.height = height;
        Ok(())
    }

    /// Errors unless the image is `width` x `height`; `what` names it in the message.
    pub(crate) fn check_size(
        &self,
        what: &'static str,
        width: usize,
        height: usize,
    ) -> Result<(), FrameError> {
        check_dims(what, self.width, self.height, width, height)
    }
}

pub(crate) fn check_dims(
    what: &'static str,
    got_w: usize,
    got_h: usize,
    want_w: usize,
    want_h: usize,
) -> Result<(), FrameError> {
    if got_w == want_w && got_h == want_h {
        Ok(())
    } else {
        Err(FrameError::SizeMismatch {
            what,
            got_w,
            got_h,
            want_w,
            want_h,
        })
    }
}

impl<'a> From<&'a GrayImage> for GrayView<'a> {
    fn from(img: &'a GrayImage) -> Self {
        img.view()
    }
}

/// An owned image of `u32` region labels: 0 is background, regions are numbered from 1.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct LabelImage {
    data: Vec<u32>,
    width: usize,
    height: usize,
}

impl LabelImage {
    /// An all-background `width` x `height` label image. Errors when a size is zero or overflows.
    pub fn new(width: usize, height: usize) -> Result<Self, FrameError> {
        let n = packed_len(width, height)?;
        n.checked_mul(4).ok_or(FrameError::TooLarge {
            width,
            height,
            stride: width,
        })?;
        Ok(LabelImage {
            data: try_filled(n, 0, width, height)?,
            width,
            height,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row `y` of labels.
    ///
    /// # Panics
    /// When `y >= height`.
    pub fn row(&self, y: usize) -> &[u32] {
        assert!(
            y < self.height,
            "row {y} out of a {}-row image",
            self.height
        );
        &self.data[y * self.width..(y + 1) * self.width]
    }

    /// Row `y` of labels, mutable.
    ///
    /// # Panics
    /// When `y >= height`.
    pub fn row_mut(&mut self, y: usize) -> &mut [u32] {
        assert!(
            y < self.height,
            "row {y} out of a {}-row image",
            self.height
        );
        &mut self.data[y * self.width..(y + 1) * self.width]
    }

    /// The label at `(x, y)`, or `None` outside the image.
    pub fn get(&self, x: usize, y: usize) -> Option<u32> {
        if x < self.width && y < self.height {
            self.data.get(y * self.width + x).copied()
        } else {
            None
        }
    }

    /// The packed labels, row after row.
    pub fn as_raw(&self) -> &[u32] {
        &self.data
    }

    /// The packed labels, mutable.
    pub fn as_raw_mut(&mut self) -> &mut [u32] {
        &mut self.data
    }

    /// The packed labels, row after row, by value (no copy).
    pub fn into_raw(self) -> Vec<u32> {
        self.data
    }

    /// Makes the image `width` x `height`, keeping the allocation when it is large enough.
    pub fn resize(&mut self, width: usize, height: usize) -> Result<(), FrameError> {
        let n = packed_len(width, height)?;
        try_grow(&mut self.data, n, 0, width, height)?;
        self.width = width;
        self.height = height;
        Ok(())
    }

    /// A `width` x `height` image whose buffer is reserved but holds no labels yet: for a
    /// labelling that [`LabelImage::repaint`]s every pixel, so that the buffer is written
    /// once and never cleared first. Only the crate makes one, and repaints it before anyone
    /// can read it.
    pub(crate) fn unpainted(width: usize, height: usize) -> Result<Self, FrameError> {
        let n = packed_len(width, height)?;
        let too_large = FrameError::TooLarge {
            width,
            height,
            stride: width,
        };
        n.checked_mul(4).ok_or(too_large.clone())?;
        let mut data = Vec::new();
        data.try_reserve_exact(n).map_err(|_| too_large)?;
        Ok(LabelImage {
            data,
            width,
            height,
        })
    }

    /// Repaints the whole image: `paint` gets the emptied buffer (its allocation kept) and
    /// appends the labels row after row; the buffer is then cut or padded with 0 to
    /// `width * height` labels (so a labelling may stop after its last foreground row), and
    /// the image stays whole whatever `paint` appends.
    pub(crate) fn repaint(&mut self, paint: impl FnOnce(&mut Vec<u32>)) {
        let n = self.width * self.height;
        let mut data = std::mem::take(&mut self.data);
        data.clear();
        data.reserve_exact(n);
        paint(&mut data);
        data.resize(n, 0);
        self.data = data;
    }

    pub(crate) fn check_size(
        &self,
        what: &'static str,
        width: usize,
        height: usize,
    ) -> Result<(), FrameError> {
        check_dims(what, self.width, self.height, width, height)
    }
}

#[cfg(feature = "image")]
mod image_interop {
    use super::{GrayImage, GrayView};
    use crate::error::FrameError;

    /// A view of an `image` crate grey image (fails only for a 0-pixel image).
    impl<'a> TryFrom<&'a image::GrayImage> for GrayView<'a> {
        type Error = FrameError;
        fn try_from(img: &'a image::GrayImage) -> Result<Self, FrameError> {
            let (w, h) = img.dimensions();
            GrayView::packed(img.as_raw(), w as usize, h as usize)
        }
    }

    /// A copy of an `image` crate grey image (fails only for a 0-pixel image).
    impl TryFrom<&image::GrayImage> for GrayImage {
        type Error = FrameError;
        fn try_from(img: &image::GrayImage) -> Result<Self, FrameError> {
            Ok(GrayView::try_from(img)?.to_image())
        }
    }
}
