//! A counting global allocator shows that `Pipeline::process` and the region kernels allocate
//! nothing once their buffers have grown to the frame size, and that the colour conversions and
//! the area resize with a warm `ResizeScratch` allocate nothing per call, at every dispatch level.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use terrain_core::convert::{PixelFormat, ResizeScratch, resize_area_with, to_gray_dispatch};
use terrain_core::denoise::DenoiseParams;
use terrain_core::frame::{GrayImage, LabelImage};
use terrain_core::pipeline::{Pipeline, PipelineParams};
use terrain_core::regions::{RegionParams, RegionScratch, connected_components, grow_regions};
use terrain_core::simd::Dispatch;
use terrain_core::synth::{Scene, SceneParams};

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

/// Frames of a scene the rover drives through and then sits still in.
fn frames(w: usize, h: usize, n: usize) -> Vec<GrayImage> {
    let scene = Scene::new(SceneParams::new(w, h)).unwrap();
    (0..n)
        .map(|i| {
            let offset = 0.04 * (i.min(n / 2)) as f64;
            scene.render_image(offset, i as u64).unwrap()
        })
        .collect()
}

#[test]
fn counter_sees_allocations() {
    assert!(allocations(|| drop(std::hint::black_box(vec![1u8; 64]))) >= 1);
}

fn check_pipeline(params: PipelineParams) {
    let frames = frames(200, 150, 120);
    let mut p = Pipeline::new(params).unwrap();
    for (i, f) in frames.iter().take(5).enumerate() {
        p.process(f.view(), i as f64 * 0.1).unwrap();
        assert!(p.landmark_mask().is_some());
    }
    let mut regions = 0;
    let mut painted = 0;
    let n = allocations(|| {
        for (i, f) in frames.iter().enumerate().skip(5) {
            regions += p.process(f.view(), i as f64 * 0.1).unwrap().regions.len();
            // The landmark mask is painted on request, into the previous frame's buffer.
            if i % 2 == 0 {
                painted += p
                    .landmark_mask()
                    .unwrap()
                    .as_raw()
                    .iter()
                    .filter(|&&v| v != 0)
                    .count();
            }
        }
    });
    assert!(painted > 0, "the masks must have landmark pixels");
    assert!(regions > 0, "the frames must have landmark regions");
    assert_eq!(n, 0, "process allocated {n} times after warm-up");
}

#[test]
fn pipeline_allocates_nothing_after_warm_up() {
    check_pipeline(PipelineParams::default());
}

#[test]
fn pipeline_with_every_output_allocates_nothing_after_warm_up() {
    check_pipeline(PipelineParams {
        label_image: true,
        display_image: true,
        ..PipelineParams::default()
    });
}

#[test]
fn pipeline_denoising_every_frame_allocates_nothing_once_warm() {
    // Filtered frames have a varying number of regions (19 to 43 here), so the region buffers
    // reach their size over the drive: warm up on the whole drive once, then replay it.
    let params = PipelineParams {
        // Both thresholds 0: every frame is filtered.
        denoise: DenoiseParams {
            min_relative_std: 0.0,
            min_relative_noise: 0.0,
            ..DenoiseParams::default()
        },
        label_image: true,
        display_image: true,
        ..PipelineParams::default()
    };
    let frames = frames(200, 150, 60);
    let mut p = Pipeline::new(params).unwrap();
    let mut t = 0.0;
    for f in &frames {
        t += 0.1;
        p.process(f.view(), t).unwrap();
        assert!(p.landmark_mask().is_some());
    }
    let mut regions = 0;
    let n = allocations(|| {
        for f in &frames {
            t += 0.1;
            regions += p.process(f.view(), t).unwrap().regions.len();
            assert!(p.landmark_mask().is_some() && p.label_image().is_some());
        }
    });
    assert!(regions > 0, "the frames must have landmark regions");
    assert_eq!(n, 0, "process allocated {n} times on the second pass");
}

#[test]
fn pipeline_averaging_dim_frames_allocates_nothing_once_warm() {
    // `DenoiseParams::low_light()` on every frame (thresholds 0), the average restarted by
    // detector resets now and then: its buffer is kept from the first frame on.
    let params = PipelineParams {
        denoise: DenoiseParams {
            min_relative_std: 0.0,
            min_relative_noise: 0.0,
            ..DenoiseParams::low_light()
        },
        ..PipelineParams::default()
    };
    let frames = frames(200, 150, 60);
    let mut p = Pipeline::new(params).unwrap();
    let mut t = 0.0;
    for f in &frames {
        t += 0.1;
        p.process(f.view(), t).unwrap();
    }
    let mut regions = 0;
    let n = allocations(|| {
        for (i, f) in frames.iter().enumerate() {
            t += 0.1;
            if i % 25 == 24 {
                p.reset_detector();
            }
            regions += p.process(f.view(), t).unwrap().regions.len();
        }
    });
    assert!(regions > 0, "the frames must have landmark regions");
    assert_eq!(n, 0, "process allocated {n} times on the second pass");
}

#[test]
fn region_kernels_allocate_nothing_with_a_warm_scratch() {
    let frames = frames(160, 120, 12);
    let mut scratch = RegionScratch::default();
    let mut out = Vec::new();
    let params = RegionParams::default();
    // Warm up on the frame with the most regions of each kind.
    let mut labels = LabelImage::new(160, 120).unwrap();
    let run = |scratch: &mut RegionScratch, out: &mut Vec<_>, labels: &mut LabelImage| {
        for f in &frames {
            grow_regions(f.view(), 40, &params, scratch, out, None).unwrap();
            connected_components(f.view(), f.view(), &params, scratch, out, None).unwrap();
            connected_components(f.view(), f.view(), &params, scratch, out, Some(labels)).unwrap();
        }
    };
    run(&mut scratch, &mut out, &mut labels);
    let n = allocations(|| run(&mut scratch, &mut out, &mut labels));
    assert_eq!(n, 0, "kernels allocated {n} times with a warm scratch");
}

#[test]
fn resize_allocates_nothing_with_a_warm_scratch() {
    let frames = frames(640, 480, 3);
    let mut scratch = ResizeScratch::default();
    let mut small = GrayImage::new(200, 150).unwrap();
    resize_area_with(frames[0].view(), &mut small, &mut scratch).unwrap();
    let n = allocations(|| {
        for f in &frames {
            resize_area_with(f.view(), &mut small, &mut scratch).unwrap();
        }
    });
    assert_eq!(n, 0, "resize allocated {n} times with a warm scratch");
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

/// One frame of a caller that hands the label images over: the buffer of two frames ago (its
/// views gone) goes back to the pipeline, the new frame's labels are taken out.
fn hand_over(p: &mut Pipeline, t: f64, f: &GrayImage, kept: &mut [Option<LabelImage>; 2]) -> usize {
    if let Some(buf) = kept[0].take() {
        assert!(p.give_label_buffer(buf).is_none());
    }
    p.process(f.view(), t).unwrap();
    let labels = p.take_label_image().unwrap();
    assert!(p.label_image().is_none());
    let labelled = labels.as_raw().iter().filter(|&&v| v != 0).count();
    kept.swap(0, 1);
    kept[1] = Some(labels);
    labelled
}

#[test]
fn handing_the_label_images_over_allocates_nothing_with_two_buffers() {
    // As the Python binding's `labels_view` does: two buffers take turns, none is allocated.
    let params = PipelineParams {
        label_image: true,
        ..PipelineParams::default()
    };
    let frames = frames(200, 150, 40);
    let mut p = Pipeline::new(params).unwrap();
    let mut kept = [None, None];
    for (i, f) in frames.iter().take(5).enumerate() {
        hand_over(&mut p, i as f64 * 0.1, f, &mut kept);
    }
    let mut labelled = 0;
    let n = allocations(|| {
        for (i, f) in frames.iter().enumerate().skip(5) {
            labelled += hand_over(&mut p, i as f64 * 0.1, f, &mut kept);
        }
    });
    assert!(labelled > 0, "the frames must have landmark regions");
    assert_eq!(n, 0, "{n} allocations with the label images handed over");
}
