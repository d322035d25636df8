//! Criterion benches of the denoising filters (`terrain_core::denoise`) on synthetic terrain
//! frames, ids `denoise_{filter}/{w}x{h}` at the best dispatch level and
//! `denoise_{filter}_scalar/{w}x{h}` on the portable path, `Throughput::Elements(pixels)`.
//! The output image is allocated outside the timed loop: the filter is measured, not
//! allocation. Each size replays 8 frames, as the pipeline bench does. `frame_average/{w}x{h}`
//! times one step of the temporal average of `DenoiseParams::low_light()`
//! (`FrameAverage::smooth_dispatch`, 8 frames, at `Dispatch::Auto`; `frame_average_scalar` at
//! `Dispatch::Scalar`) on 8 frames of their own: the copy back of the frame outside it is timed
//! too, as `copy_frame/{w}x{h}` beside it on the same frames (the floor of a pass that reads and
//! writes the frame).
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use terrain_core::denoise::{Denoise, FrameAverage, denoise_dispatch};
use terrain_core::frame::GrayImage;
use terrain_core::ground::GroundSignature;
use terrain_core::simd::Dispatch;
use wheelleg_benches::{SIZES, size_id, terrain_frame};

fn bench_denoise(c: &mut Criterion) {
    let frames: Vec<Vec<GrayImage>> = SIZES
        .iter()
        .map(|&(w, h)| {
            (0..8)
                .map(|i| terrain_frame(w, h, 0.02 * i as f64, i))
                .collect()
        })
        .collect();
    for filter in [
        Denoise::Box3,
        Denoise::Gauss3,
        Denoise::Median3,
        Denoise::Gauss5,
    ] {
        for (suffix, dispatch) in [("", Dispatch::Auto), ("_scalar", Dispatch::Scalar)] {
            let mut group = c.benchmark_group(format!("denoise_{filter}{suffix}"));
            for (&(w, h), frames) in SIZES.iter().zip(&frames) {
                let mut dst = GrayImage::new(w, h).unwrap();
                let mut i = 0;
                group.throughput(Throughput::Elements((w * h) as u64));
                group.bench_function(size_id(w, h), |b| {
                    b.iter(|| {
                        i = (i + 1) % frames.len();
                        denoise_dispatch(black_box(frames[i].view()), &mut dst, filter, dispatch)
                            .unwrap();
                        black_box(dst.as_raw()[0])
                    })
                });
            }
            group.finish();
        }
    }
}

fn bench_frame_average(c: &mut Criterion) {
    let signature = GroundSignature {
        mean: 30.0,
        std: 7.0,
        count: 8000,
    };
    // One set of 8 frames per size serves every group below.
    let frames: Vec<Vec<GrayImage>> = SIZES
        .iter()
        .map(|&(w, h)| (0..8).map(|i| terrain_frame(w, h, 0.0, i)).collect())
        .collect();
    for (name, dispatch) in [
        ("frame_average", Dispatch::Auto),
        ("frame_average_scalar", Dispatch::Scalar),
    ] {
        let mut group = c.benchmark_group(name);
        for (&(w, h), frames) in SIZES.iter().zip(&frames) {
            let mut frame = GrayImage::new(w, h).unwrap();
            let mut average = FrameAverage::new();
            let mut i = 0;
            group.throughput(Throughput::Elements((w * h) as u64));
            group.bench_function(size_id(w, h), |b| {
                b.iter(|| {
                    i = (i + 1) % frames.len();
                    frame.as_raw_mut().copy_from_slice(frames[i].as_raw());
                    let s = average
                        .smooth_dispatch(&mut frame, &signature, 8, dispatch)
                        .unwrap();
                    black_box((s.mean, frame.as_raw()[0]))
                })
            });
        }
        group.finish();
    }
    let mut group = c.benchmark_group("copy_frame");
    for (&(w, h), frames) in SIZES.iter().zip(&frames) {
        let mut frame = GrayImage::new(w, h).unwrap();
        let mut i = 0;
        group.throughput(Throughput::Elements((w * h) as u64));
        group.bench_function(size_id(w, h), |b| {
            b.iter(|| {
                i = (i + 1) % frames.len();
                frame
                    .as_raw_mut()
                    .copy_from_slice(black_box(frames[i].as_raw()));
                black_box(frame.as_raw()[0])
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_denoise, bench_frame_average);
criterion_main!(benches);
