//! numpy arrays in and out, without copies.
//!
//! In: a `uint8` array (or `bool` for masks) whose pixels in a row are contiguous
//! (`strides[-1] == 1`, and for `(H, W, C)` arrays `strides[1] == C`) with a row stride
//! `strides[0]` of at least the row's bytes is used IN PLACE: crops (`frame[10:, 5:-5]`) and
//! padded rows (ROS `step`, OpenCV `Mat::step`) cost nothing. Anything else raises `FrameError`
//! saying what is wrong and how to fix it.
//!
//! Out: owned Rust buffers become the numpy array's memory (`PyArray::from_owned_array`): no
//! copy. Buffers the pipeline keeps for the next frame are copied, into a new array or into
//! the caller's own (`out=`, [`copy_into`]): one buffer reused from frame to frame allocates
//! nothing, where a fresh 4-bytes-a-pixel label array can page-fault on every frame.
//!
//! Safety of the borrowed slice: a [`PixelRows`] holds numpy's read-only borrow of the array,
//! so no Rust code (in this or another extension using the `numpy` crate) writes to it while
//! the kernel runs. Python code in another thread can still write to the array while the GIL
//! is released: as with every numpy extension that releases the GIL, do not write to a frame
//! while a kernel reads it (the pixels read would be unspecified).

use crate::errors::frame_err;
use numpy::ndarray::Array2;
use numpy::{
    Element, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn,
    PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use terrain_core::frame::{GrayImage, GrayView, LabelImage};

/// numpy's read-only borrow of the input array, kept alive as long as the slice is used.
enum Guard<'py> {
    /// A `uint8` array.
    U8(#[allow(dead_code)] PyReadonlyArrayDyn<'py, u8>),
    /// A `bool` array (one byte per element, 0 or 1).
    Bool(#[allow(dead_code)] PyReadonlyArrayDyn<'py, bool>),
}

/// The pixels of a numpy array, borrowed in place: `height` rows of `row_bytes` bytes,
/// `stride` bytes apart.
pub struct PixelRows<'py> {
    _guard: Guard<'py>,
    ptr: *const u8,
    len: usize,
    /// Rows.
    pub height: usize,
    /// Pixels per row.
    pub width: usize,
    /// Bytes per pixel (1 for grey, 3 or 4 for colour, 2 for YUYV as `(H, W, 2)`).
    pub channels: usize,
    /// Bytes from one row to the next (`strides[0]`, or the row's bytes for one row).
    pub stride: usize,
}

impl PixelRows<'_> {
    /// The bytes from the first pixel to the last: `(height - 1) * stride + row_bytes`.
    pub fn bytes(&self) -> &[u8] {
        // SAFETY: `ptr` is the data pointer of a live numpy array (kept alive and borrowed
        // read-only by `_guard`) whose shape and non-negative strides were checked to span
        // exactly `len` bytes from `ptr`, and `len <= isize::MAX`.
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }

    /// Bytes of one row (`width * channels`).
    pub fn row_bytes(&self) -> usize {
        self.width * self.channels
    }

    /// The pixels as a terrain-core grey view (single-channel arrays).
    pub fn gray_view(&self, py: Python<'_>) -> PyResult<GrayView<'_>> {
        GrayView::new(self.bytes(), self.row_bytes(), self.height, self.stride)
            .map_err(|e| frame_err(py, e.to_string()))
    }
}

/// The Python type name of `obj`, for messages.
fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".to_owned())
}

/// `(a, b, c)` as Python prints a shape or strides.
pub fn tuple_text<T: std::fmt::Display>(xs: &[T]) -> String {
    let parts: Vec<String> = xs.iter().map(|x| x.to_string()).collect();
    if parts.len() == 1 {
        format!("({},)", parts[0])
    } else {
        format!("({})", parts.join(", "))
    }
}

/// What layouts an argument accepts.
#[derive(Debug, Clone, Copy)]
pub enum Layout<'a> {
    /// `(H, W)`.
    Gray,
    /// `(H, W, C)` with C one of these.
    Interleaved(&'a [usize]),
    /// `(H, W)` or `(H, W, C)` with C one of these.
    GrayOrInterleaved(&'a [usize]),
}

/// Borrows the pixels of `obj` (the argument `what`) in place, or raises `FrameError` saying
/// why it cannot. `allow_bool` also accepts `bool` arrays (masks).
pub fn pixel_rows<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    layout: Layout<'_>,
    allow_bool: bool,
) -> PyResult<PixelRows<'py>> {
    let py = obj.py();
    let dtypes = if allow_bool { "uint8 or bool" } else { "uint8" };
    let Ok(arr) = obj.cast::<PyUntypedArray>() else {
        return Err(frame_err(
            py,
            format!(
                "`{what}` must be a numpy.ndarray of dtype {dtypes}, got {}",
                type_name(obj)
            ),
        ));
    };
    let dtype = arr.dtype();
    let is_u8 = dtype.is_equiv_to(&numpy::dtype::<u8>(py));
    let is_bool = allow_bool && dtype.is_equiv_to(&numpy::dtype::<bool>(py));
    if !is_u8 && !is_bool {
        let name = dtype
            .str()
            .map(|s| s.to_string())
            .unwrap_or_else(|_| "?".into());
        let advice = dtype_advice(what, dtype.kind(), dtype.itemsize());
        return Err(frame_err(
            py,
            format!("`{what}` must have dtype {dtypes}, got {name} ({advice})"),
        ));
    }
    let shape = arr.shape().to_vec();
    let strides = arr.strides().to_vec();
    let ndim = shape.len();
    let shape_ok = match layout {
        Layout::Gray => ndim == 2,
        Layout::Interleaved(cs) => ndim == 3 && cs.contains(&shape[2]),
        Layout::GrayOrInterleaved(cs) => ndim == 2 || (ndim == 3 && cs.contains(&shape[2])),
    };
    if !shape_ok {
        let want = match layout {
            Layout::Gray => "2-D (height, width)".to_owned(),
            Layout::Interleaved(cs) => format!(
                "3-D (height, width, channels) with channels in {}",
                tuple_text(cs)
            ),
            Layout::GrayOrInterleaved(cs) => format!(
                "2-D (height, width) or 3-D (height, width, channels) with channels in {}",
                tuple_text(cs)
            ),
        };
        // A colour image where a grey frame is wanted: say how to get the grey frame.
        let hint = if ndim == 3 && matches!(layout, Layout::Gray) {
            format!(
                " (a colour image: `wheelleg.to_gray({what}, \"bgr\")`, or \"rgb\", \"bgra\", \
                 \"rgba\" as its channels are ordered, or `wheelleg.sources.gray_of({what})` \
                 for OpenCV's BGR/BGRA, gives its grey frame)"
            )
        } else {
            String::new()
        };
        return Err(frame_err(
            py,
            format!(
                "`{what}` must be {want}, got a {ndim}-D array of shape {}{hint}",
                tuple_text(&shape)
            ),
        ));
    }
    let (height, width) = (shape[0], shape[1]);
    let channels = if ndim == 3 { shape[2] } else { 1 };
    if height == 0 || width == 0 || channels == 0 {
        return Err(frame_err(
            py,
            format!(
                "`{what}` is empty (shape {}): it needs at least one pixel",
                tuple_text(&shape)
            ),
        ));
    }
    // Pixels of a row must be contiguous bytes.
    let pixel_ok = if ndim == 3 {
        (channels == 1 || strides[2] == 1) && (width == 1 || strides[1] == channels as isize)
    } else {
        width == 1 || strides[1] == 1
    };
    if !pixel_ok {
        let want = if ndim == 3 {
            format!("strides[1] == {channels} and strides[2] == 1")
        } else {
            "strides[1] == 1".to_owned()
        };
        return Err(frame_err(
            py,
            format!(
                "`{what}` has strides {} (bytes): the pixels of a row must be contiguous ({want}); \
                 transposed, Fortran-order or column-strided arrays are refused, pass \
                 numpy.ascontiguousarray({what})",
                tuple_text(&strides)
            ),
        ));
    }
    let row_bytes = width.checked_mul(channels).ok_or_else(|| {
        frame_err(
            py,
            format!("`{what}` shape {} overflows", tuple_text(&shape)),
        )
    })?;
    let stride = if height == 1 {
        row_bytes
    } else if strides[0] < 0 {
        return Err(frame_err(
            py,
            format!(
                "`{what}` has a negative row stride (strides[0] = {}): flipped views are \
                 refused, pass numpy.ascontiguousarray({what})",
                strides[0]
            ),
        ));
    } else if (strides[0] as usize) < row_bytes {
        return Err(frame_err(
            py,
            format!(
                "`{what}` has row stride strides[0] = {} bytes, smaller than a row of {row_bytes} \
                 bytes (overlapping or broadcast rows); pass numpy.ascontiguousarray({what})",
                strides[0]
            ),
        ));
    } else {
        strides[0] as usize
    };
    let len = (height - 1)
        .checked_mul(stride)
        .and_then(|n| n.checked_add(row_bytes))
        .filter(|&n| n <= isize::MAX as usize)
        .ok_or_else(|| {
            frame_err(
                py,
                format!("`{what}` shape {} overflows", tuple_text(&shape)),
            )
        })?;
    let borrow_msg = |e: numpy::BorrowError| {
        frame_err(
            py,
            format!("`{what}` cannot be read: it is being written elsewhere ({e})"),
        )
    };
    let (guard, ptr) = if is_u8 {
        let typed = obj
            .cast::<PyArrayDyn<u8>>()
            .map_err(|e| frame_err(py, e.to_string()))?;
        let ro = typed.try_readonly().map_err(borrow_msg)?;
        let ptr = typed.data() as *const u8;
        (Guard::U8(ro), ptr)
    } else {
        let typed = obj
            .cast::<PyArrayDyn<bool>>()
            .map_err(|e| frame_err(py, e.to_string()))?;
        let ro = typed.try_readonly().map_err(borrow_msg)?;
        let ptr = typed.data() as *const u8;
        (Guard::Bool(ro), ptr)
    };
    Ok(PixelRows {
        _guard: guard,
        ptr,
        len,
        height,
        width,
        channels,
        stride,
    })
}

/// How to turn an array of numpy dtype kind `kind` (`b'u'`, `b'i'`, `b'f'`, `b'b'`, ...) and
/// `itemsize` bytes into the `uint8` grey levels the argument `what` needs. A bare
/// `.astype(numpy.uint8)` would wrap values above 255, so wider integers are scaled first.
fn dtype_advice(what: &str, kind: u8, itemsize: usize) -> String {
    match (kind, itemsize) {
        (b'b', _) => format!("a boolean mask: `{what}.astype(numpy.uint8) * 255` gives 0/255"),
        (b'u', 2) => format!(
            "16-bit values: scale them to 0-255 before converting, e.g. \
             `({what} >> 8).astype(numpy.uint8)` for the full 16-bit range; \
             `.astype(numpy.uint8)` alone would wrap them"
        ),
        (b'u' | b'i', _) => format!(
            "scale the values to 0-255 before converting, e.g. \
             `numpy.clip({what}, 0, 255).astype(numpy.uint8)` if they already are grey levels; \
             `.astype(numpy.uint8)` alone would wrap them"
        ),
        (b'f', _) => format!(
            "floats: `numpy.clip({what}, 0, 255).round().astype(numpy.uint8)` for grey levels, \
             `(numpy.clip({what}, 0, 1) * 255).round().astype(numpy.uint8)` for values in [0, 1]"
        ),
        _ => "give grey levels 0-255 as numpy.uint8".to_owned(),
    }
}

/// Borrows a 2-D `uint8` frame (the argument `what`) in place.
pub fn gray_rows<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<PixelRows<'py>> {
    pixel_rows(obj, what, Layout::Gray, false)
}

/// Borrows a 2-D `uint8` or `bool` mask (the argument `what`) in place.
pub fn mask_rows<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<PixelRows<'py>> {
    pixel_rows(obj, what, Layout::Gray, true)
}

/// A packed `height x width` buffer as a 2-D numpy array that takes ownership of `data`
/// (no copy).
pub fn vec_to_array<'py, T: Element>(
    py: Python<'py>,
    data: Vec<T>,
    height: usize,
    width: usize,
) -> PyResult<Bound<'py, PyArray2<T>>> {
    let arr = Array2::from_shape_vec((height, width), data).map_err(|e| {
        crate::errors::new_err(
            py,
            crate::errors::Kind::Wheelleg,
            format!("internal error: buffer does not match {width}x{height}: {e}"),
        )
    })?;
    Ok(PyArray2::from_owned_array(py, arr))
}

/// An owned grey image as a `(H, W)` `uint8` numpy array, without copying its pixels.
pub fn gray_to_array<'py>(py: Python<'py>, img: GrayImage) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let (w, h) = (img.width(), img.height());
    vec_to_array(py, img.into_raw(), h, w)
}

/// An owned label image as a `(H, W)` `uint32` numpy array, without copying its labels.
pub fn labels_into_array<'py>(
    py: Python<'py>,
    labels: LabelImage,
) -> PyResult<Bound<'py, PyArray2<u32>>> {
    let (w, h) = (labels.width(), labels.height());
    vec_to_array(py, labels.into_raw(), h, w)
}

/// A borrowed label image (the pipeline's, reused from frame to frame) as a `(H, W)` `uint32`
/// numpy array: a copy, since the pipeline keeps its buffer.
pub fn labels_to_array<'py>(
    py: Python<'py>,
    labels: &LabelImage,
) -> PyResult<Bound<'py, PyArray2<u32>>> {
    vec_to_array(
        py,
        labels.as_raw().to_vec(),
        labels.height(),
        labels.width(),
    )
}

/// Copies the packed `height x width` buffer `src` into the caller's array `out` (the
/// argument `what`) and returns `out`: no allocation, so no page faults on a large buffer.
///
/// `out` must be a writeable, C-contiguous `(height, width)` numpy array of dtype `dtype`
/// (the `T` of `src`) that nothing else is borrowing; else `FrameError` says what is wrong.
/// The copy runs with the GIL released.
pub fn copy_into<'py, T: Element + Copy + Send + Sync>(
    out: &Bound<'py, PyAny>,
    what: &str,
    dtype: &str,
    src: &[T],
    height: usize,
    width: usize,
) -> PyResult<Bound<'py, PyArray2<T>>> {
    let py = out.py();
    let want = format!(
        "`{what}` must be a writeable C-contiguous numpy.ndarray of dtype {dtype} and shape \
         ({height}, {width})"
    );
    let Ok(untyped) = out.cast::<PyUntypedArray>() else {
        return Err(frame_err(
            py,
            format!("{want}, got {} (make one with numpy.empty)", type_name(out)),
        ));
    };
    let shape = untyped.shape().to_vec();
    let Ok(arr) = out.cast::<PyArray2<T>>() else {
        let name = untyped
            .dtype()
            .str()
            .map(|s| s.to_string())
            .unwrap_or_else(|_| "?".into());
        return Err(frame_err(
            py,
            format!(
                "{want}, got an array of dtype {name} and shape {}",
                tuple_text(&shape)
            ),
        ));
    };
    if shape != [height, width] {
        return Err(frame_err(
            py,
            format!("{want}, got shape {}", tuple_text(&shape)),
        ));
    }
    if !untyped.is_c_contiguous() {
        return Err(frame_err(
            py,
            format!(
                "{want}, got strides {} (a view or a transposed array)",
                tuple_text(untyped.strides())
            ),
        ));
    }
    let mut rw = arr.try_readwrite().map_err(|e| {
        frame_err(
            py,
            format!("{want}: it cannot be written ({e}; read-only arrays are refused)"),
        )
    })?;
    let dst = rw
        .as_slice_mut()
        .map_err(|e| frame_err(py, format!("{want}: {e}")))?;
    if dst.len() != src.len() {
        return Err(crate::errors::new_err(
            py,
            crate::errors::Kind::Wheelleg,
            format!(
                "internal error: buffer of {} does not match {width}x{height}",
                src.len()
            ),
        ));
    }
    py.detach(|| dst.copy_from_slice(src));
    drop(rw);
    Ok(arr.clone())
}

/// Checks that `out` (the argument `what`) could receive an image of dtype `dtype` (the `T`)
/// before there is one to copy: a 2-D numpy array of that dtype, else `FrameError`. Used when
/// a getter returns None, so that a wrong `out` is an error whether or not there is an image.
pub fn check_out<T: Element>(out: &Bound<'_, PyAny>, what: &str, dtype: &str) -> PyResult<()> {
    if out.cast::<PyArray2<T>>().is_ok() {
        return Ok(());
    }
    Err(frame_err(
        out.py(),
        format!(
            "`{what}` must be a writeable C-contiguous 2-D numpy.ndarray of dtype {dtype}, got {}",
            type_name(out)
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tuple_text_prints_like_python() {
        assert_eq!(tuple_text(&[3usize]), "(3,)");
        assert_eq!(tuple_text(&[480usize, 640]), "(480, 640)");
        assert_eq!(tuple_text(&[-1isize, 1]), "(-1, 1)");
    }

    #[test]
    fn dtype_advice_never_suggests_a_wrapping_cast_alone() {
        let u16 = dtype_advice("frame", b'u', 2);
        assert!(u16.contains("(frame >> 8).astype(numpy.uint8)"), "{u16}");
        assert!(u16.contains("would wrap"), "{u16}");
        for (kind, size) in [(b'i', 2), (b'u', 4), (b'i', 8)] {
            let text = dtype_advice("frame", kind, size);
            assert!(text.contains("numpy.clip(frame, 0, 255)"), "{text}");
        }
        assert!(dtype_advice("frame", b'f', 8).contains("numpy.clip(frame, 0, 1) * 255"));
        assert!(dtype_advice("mask", b'b', 1).contains("mask.astype(numpy.uint8) * 255"));
        assert!(dtype_advice("frame", b'O', 8).contains("0-255"));
    }
}
