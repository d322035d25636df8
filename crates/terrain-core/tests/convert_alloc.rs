//! A counting global allocator shows that the conversions and the area resize with a warm
//! `ResizeScratch` allocate nothing per call, at every dispatch level.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use terrain_core::convert::{PixelFormat, ResizeScratch, resize_area_with, to_gray_dispatch};
use terrain_core::frame::GrayImage;
use terrain_core::simd::Dispatch;

/// Counts allocations and reallocations made by the current thread (tests run in parallel).
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn bump() {
    // `try_with` so that allocations during thread teardown are simply not counted.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract, passed on as is.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        // SAFETY: as for `alloc`; `ptr` came from this allocator, i.e. from `System`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator, i.e. from `System`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    f();
    ALLOCATIONS.with(Cell::get) - before
}

#[test]
fn resize_allocates_nothing_with_a_warm_scratch_at_every_level() {
    let frames: Vec<GrayImage> = (0..3)
        .map(|i| GrayImage::filled(641, 479, 40 * i as u8).unwrap())
        .collect();
    let mut small = GrayImage::new(200, 150).unwrap();
    let mut odd = GrayImage::new(237, 177).unwrap();
    for level in Dispatch::available().chain([Dispatch::Auto]) {
        let mut scratch = ResizeScratch::with_dispatch(level).unwrap();
        let mut other = ResizeScratch::with_dispatch(level).unwrap();
        resize_area_with(frames[0].view(), &mut small, &mut scratch).unwrap();
        resize_area_with(frames[0].view(), &mut odd, &mut other).unwrap();
        let n = allocations(|| {
            for f in &frames {
                resize_area_with(f.view(), &mut small, &mut scratch).unwrap();
                resize_area_with(f.view(), &mut odd, &mut other).unwrap();
            }
        });
        assert_eq!(
            n, 0,
            "resize allocated {n} times with a warm scratch at {level}"
        );
    }
}

#[test]
fn conversions_allocate_nothing() {
    let (w, h) = (333, 61);
    let src = vec![77u8; (w * 4 + 3) * h];
    let mut dst = GrayImage::new(w, h).unwrap();
    for level in Dispatch::available().chain([Dispatch::Auto]) {
        for format in [
            PixelFormat::Rgb8,
            PixelFormat::Bgr8,
            PixelFormat::Rgba8,
            PixelFormat::Bgra8,
            PixelFormat::Yuyv,
        ] {
            let w = if format == PixelFormat::Yuyv {
                w - 1
            } else {
                w
            };
            let mut dst2 = GrayImage::new(w, h).unwrap();
            let dst = if w == dst.width() {
                &mut dst
            } else {
                &mut dst2
            };
            let stride = w * format.bytes_per_pixel() + 3;
            let n = allocations(|| {
                to_gray_dispatch(&src, w, h, stride, format, dst, level).unwrap();
            });
            assert_eq!(n, 0, "{format:?} at {level} allocated {n} times");
        }
    }
}
