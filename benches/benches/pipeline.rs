//! Criterion bench of the whole terrain pipeline (`Pipeline::process`: ground signature,
//! horizon, landmark mask, landmark regions with statistics, no label image, the detector) on
//! synthetic terrain frames, ids `pipeline/{w}x{h}`, `Throughput::Elements(pixels)`; also
//! `pipeline_labels` (with a label image) and `pipeline_scalar` (the portable path forced).
//! Each size replays 8 frames, so a frame is not hot in L1/L2 when it is processed.
//!
//! `pipeline_cold/{w}x{h}` is the same call with the caches evicted before it (untimed: 8 MiB
//! written by [`evict_caches`]), so the frame, the pipeline's scratch, its code and the page
//! translations come from L3 or memory, as in a Python loop that runs OpenCV between frames;
//! `read_cold/{w}x{h}` is its floor, one read of the frame ([`read_sum`]) after the same
//! eviction.
use criterion::{
    BatchSize, BenchmarkGroup, Criterion, SamplingMode, Throughput, criterion_group,
    criterion_main, measurement::WallTime,
};
use std::hint::black_box;
use std::time::Duration;
use terrain_core::pipeline::{Pipeline, PipelineParams};
use terrain_core::simd::Dispatch;
use wheelleg_benches::{SIZES, evict_caches, eviction_buffer, read_sum, size_id, terrain_frame};

/// `group/{w}x{h}` for every size: `Pipeline::process` with `params`, run at `dispatch`.
fn bench_pipeline_with(c: &mut Criterion, group: &str, params: PipelineParams, dispatch: Dispatch) {
    let mut group = c.benchmark_group(group);
    for (w, h) in SIZES {
        // A short drive, replayed in a loop, so the detector sees changing frames.
        let frames: Vec<_> = (0..8)
            .map(|i| terrain_frame(w, h, 0.02 * i as f64, i))
            .collect();
        let mut pipeline = Pipeline::new(params).unwrap();
        pipeline.set_dispatch(dispatch).unwrap();
        let mut t = 0.0;
        let mut i = 0;
        group.throughput(Throughput::Elements((w * h) as u64));
        group.bench_function(size_id(w, h), |b| {
            b.iter(|| {
                t += 0.1;
                i = (i + 1) % frames.len();
                let report = pipeline.process(black_box(frames[i].view()), t).unwrap();
                black_box(report.regions.len())
            })
        });
    }
    group.finish();
}

/// A group for calls that each follow an eviction: the eviction (about a millisecond) is not
/// timed but takes the wall time, so these groups measure a few thousand calls (20 flat
/// samples in 100 ms of timed calls), whatever the command line asks of the others.
fn cold_group<'a>(c: &'a mut Criterion, name: &str) -> BenchmarkGroup<'a, WallTime> {
    let mut group = c.benchmark_group(name);
    group
        .sampling_mode(SamplingMode::Flat)
        .sample_size(20)
        .warm_up_time(Duration::from_millis(5))
        .measurement_time(Duration::from_millis(100));
    group
}

/// `pipeline_cold/{w}x{h}` and `read_cold/{w}x{h}`: the pipeline and one read of the frame,
/// each call after [`evict_caches`] (untimed).
fn bench_cold(c: &mut Criterion) {
    let mut evict = eviction_buffer();
    let sized: Vec<_> = SIZES
        .iter()
        .map(|&(w, h)| {
            let frames: Vec<_> = (0..8)
                .map(|i| terrain_frame(w, h, 0.02 * i as f64, i))
                .collect();
            (w, h, frames)
        })
        .collect();
    let mut group = cold_group(c, "pipeline_cold");
    for (w, h, frames) in &sized {
        let mut pipeline = Pipeline::new(PipelineParams::default()).unwrap();
        let (mut t, mut i) = (0.0, 0);
        group.throughput(Throughput::Elements((w * h) as u64));
        group.bench_function(size_id(*w, *h), |b| {
            b.iter_batched(
                || {
                    black_box(evict_caches(&mut evict));
                    i = (i + 1) % frames.len();
                    i
                },
                |i| {
                    t += 0.1;
                    let report = pipeline.process(black_box(frames[i].view()), t).unwrap();
                    black_box(report.regions.len())
                },
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
    let mut group = cold_group(c, "read_cold");
    for (w, h, frames) in &sized {
        let mut i = 0;
        group.throughput(Throughput::Elements((w * h) as u64));
        group.bench_function(size_id(*w, *h), |b| {
            b.iter_batched(
                || {
                    black_box(evict_caches(&mut evict));
                    i = (i + 1) % frames.len();
                    i
                },
                |i| read_sum(black_box(frames[i].as_raw())),
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

fn bench_pipeline(c: &mut Criterion) {
    let params = PipelineParams::default();
    bench_pipeline_with(c, "pipeline", params, Dispatch::Auto);
    let labels = PipelineParams {
        label_image: true,
        ..params
    };
    bench_pipeline_with(c, "pipeline_labels", labels, Dispatch::Auto);
    bench_pipeline_with(c, "pipeline_scalar", params, Dispatch::Scalar);
}

criterion_group!(benches, bench_pipeline, bench_cold);
criterion_main!(benches);
