//! Criterion benches of the denoising filters (`terrain_core::denoise`) on synthetic terrain
//! frames, ids `denoise_{filter}/{w}x{h}` at the best dispatch level and
//! `denoise_{filter}_scalar/{w}x{h}` on the portable path, `Throughput::Elements(pixels)`.
//! The output image is allocated outside the timed loop: the filter is measured, not
//! allocation. Each size replays 8 frames, as the pipeline bench does.
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use terrain_core::denoise::{Denoise, denoise_dispatch};
use terrain_core::frame::GrayImage;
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

criterion_group!(benches, bench_denoise);
criterion_main!(benches);
