//! Criterion benches of the colour conversions and the area resize beside the memory-speed
//! floor they are measured against, at every size of [`wheelleg_benches::SIZES`].
//!
//! Ids:
//! - `to_gray_{format}/{w}x{h}`: [`to_gray_dispatch`] at the best level of this CPU;
//!   `to_gray_{format}/scalar/{w}x{h}`: the portable path forced (the code before SIMD).
//! - `floor_{format}/{w}x{h}`: the fastest read of the same source bytes plus one write of the
//!   grey destination (a wide XOR fold of the source, then a fill of the destination): what a
//!   conversion at memory speed costs (the YUYV kernel, one `and` and one pack per 32 pixels,
//!   ties it). `memcpy_{format}/{w}x{h}` copies the source bytes instead (reads them and
//!   writes as many).
//! - `resize_area_to_200x150/{w}x{h}` and `resize_area_by_0.37/{w}x{h}` (an arbitrary ratio:
//!   `0.37 w x 0.37 h`, rounded): [`resize_area_with`] with a warm [`ResizeScratch`], also with
//!   a `scalar/` id; `floor_grey/{w}x{h}` reads the grey source once.
//!
//! Each size replays 8 source frames (as the pipeline bench does): from 640x480 up a frame comes
//! from L3 or memory, as a frame straight from a camera would; the 8 frames of 200x150 and
//! 320x240 fit in L2 or L3. Run with
//! `cargo bench -p wheelleg-benches --bench convert -- --warm-up-time 0.3 --measurement-time 1`.
use criterion::{BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use terrain_core::convert::{PixelFormat, ResizeScratch, resize_area_with, to_gray_dispatch};
use terrain_core::frame::GrayImage;
use terrain_core::simd::Dispatch;
use wheelleg_benches::{SIZES, colour_frame, size_id, terrain_frame};

/// Frames replayed per size.
const FRAMES: usize = 8;

const FORMATS: [(&str, PixelFormat); 5] = [
    ("rgb8", PixelFormat::Rgb8),
    ("bgr8", PixelFormat::Bgr8),
    ("rgba8", PixelFormat::Rgba8),
    ("bgra8", PixelFormat::Bgra8),
    ("yuyv", PixelFormat::Yuyv),
];

/// The grey terrain frames of one size.
fn grey_frames(w: usize, h: usize) -> Vec<GrayImage> {
    (0..FRAMES)
        .map(|i| terrain_frame(w, h, 0.02 * i as f64, i as u64))
        .collect()
}

/// XOR of every 32-byte block of `src` (folded to one word), written over all of `dst`: one
/// read of the source and one write of the destination. Compiled for AVX2 when the CPU has it.
fn read_write(src: &[u8], dst: &mut [u8]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { read_write_avx2(src, dst) };
    }
    read_write_plain(src, dst)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn read_write_avx2(src: &[u8], dst: &mut [u8]) {
    read_write_plain(src, dst)
}

#[inline(always)]
fn read_write_plain(src: &[u8], dst: &mut [u8]) {
    let mut acc = [0u64; 16];
    let blocks = src.chunks_exact(128);
    let tail = blocks.remainder();
    for b in blocks {
        for (a, w) in acc.iter_mut().zip(b.chunks_exact(8)) {
            *a ^= u64::from_le_bytes(w.try_into().unwrap());
        }
    }
    let folded = acc.iter().fold(0u64, |x, &a| x ^ a) ^ tail.iter().map(|&b| b as u64).sum::<u64>();
    dst.fill(folded as u8 | 1);
}

/// `name/{w}x{h}` in `group`, timing `run(frame index)` over the rotating frames.
fn bench_rotating(
    group: &mut BenchmarkGroup<'_, criterion::measurement::WallTime>,
    id: String,
    mut run: impl FnMut(usize),
) {
    let mut i = 0;
    group.bench_function(id, |b| {
        b.iter(|| {
            i = (i + 1) % FRAMES;
            run(i)
        })
    });
}

fn bench_to_gray(c: &mut Criterion) {
    for (name, format) in FORMATS {
        let bpp = format.bytes_per_pixel();
        let mut conv = c.benchmark_group(format!("to_gray_{name}"));
        let mut floor = Vec::new();
        for (w, h) in SIZES {
            let srcs: Vec<Vec<u8>> = grey_frames(w, h)
                .iter()
                .map(|g| colour_frame(g, bpp))
                .collect();
            let mut dst = GrayImage::new(w, h).unwrap();
            conv.throughput(Throughput::Elements((w * h) as u64));
            for (prefix, dispatch) in [("", Dispatch::Auto), ("scalar/", Dispatch::Scalar)] {
                bench_rotating(&mut conv, format!("{prefix}{}", size_id(w, h)), |i| {
                    to_gray_dispatch(
                        black_box(&srcs[i]),
                        w,
                        h,
                        w * bpp,
                        format,
                        &mut dst,
                        dispatch,
                    )
                    .unwrap()
                });
            }
            floor.push((w, h, srcs));
        }
        conv.finish();
        let mut group = c.benchmark_group(format!("floor_{name}"));
        for (w, h, srcs) in &floor {
            let mut dst = vec![0u8; w * h];
            group.throughput(Throughput::Elements((w * h) as u64));
            bench_rotating(&mut group, size_id(*w, *h), |i| {
                read_write(black_box(&srcs[i]), &mut dst);
                black_box(dst[0]);
            });
        }
        group.finish();
        let mut group = c.benchmark_group(format!("memcpy_{name}"));
        for (w, h, srcs) in &floor {
            let mut dst = vec![0u8; w * h * bpp];
            group.throughput(Throughput::Elements((w * h) as u64));
            bench_rotating(&mut group, size_id(*w, *h), |i| {
                dst.copy_from_slice(black_box(&srcs[i]));
                black_box(dst[0]);
            });
        }
        group.finish();
    }
}

/// The output size of a resize bench for a source size.
type TargetSize = fn(usize, usize) -> (usize, usize);

fn bench_resize(c: &mut Criterion) {
    let frames: Vec<_> = SIZES.iter().map(|&(w, h)| grey_frames(w, h)).collect();
    let targets: [(&str, TargetSize); 2] = [
        ("resize_area_to_200x150", |_, _| (200, 150)),
        ("resize_area_by_0.37", |w, h| {
            (
                (w as f64 * 0.37).round() as usize,
                (h as f64 * 0.37).round() as usize,
            )
        }),
    ];
    for (name, target) in targets {
        let mut group = c.benchmark_group(name);
        for (&(w, h), frames) in SIZES.iter().zip(&frames) {
            let (dw, dh) = target(w, h);
            let mut dst = GrayImage::new(dw, dh).unwrap();
            group.throughput(Throughput::Elements((w * h) as u64));
            for (prefix, dispatch) in [("", Dispatch::Auto), ("scalar/", Dispatch::Scalar)] {
                let mut scratch = ResizeScratch::with_dispatch(dispatch).unwrap();
                bench_rotating(&mut group, format!("{prefix}{}", size_id(w, h)), |i| {
                    resize_area_with(black_box(frames[i].view()), &mut dst, &mut scratch).unwrap()
                });
            }
        }
        group.finish();
    }
    let mut group = c.benchmark_group("floor_grey");
    for (&(w, h), frames) in SIZES.iter().zip(&frames) {
        let mut dst = vec![0u8; 200 * 150];
        group.throughput(Throughput::Elements((w * h) as u64));
        bench_rotating(&mut group, size_id(w, h), |i| {
            read_write(black_box(frames[i].as_raw()), &mut dst);
            black_box(dst[0]);
        });
    }
    group.finish();
}

criterion_group!(benches, bench_to_gray, bench_resize);
criterion_main!(benches);
