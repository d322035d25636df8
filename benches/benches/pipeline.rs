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
//! eviction. `pipeline_dirty/{w}x{h}` and `read_dirty/{w}x{h}` are the same after 64 MiB
//! written ([`DIRTY_BYTES`], twice the L3): the frame and the page tables come from memory too,
//! and the caches are full of dirty lines, as for the Python loop of `compare_opencv.py`.
use criterion::{
    BatchSize, BenchmarkGroup, Criterion, SamplingMode, Throughput, criterion_group,
    criterion_main, measurement::WallTime,
};
use std::hint::black_box;
use std::time::Duration;
use terrain_core::frame::GrayImage;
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

/// A group for calls that each follow an eviction: the eviction (a millisecond for
/// [`evict_caches`]' 8 MiB, several for [`DIRTY_BYTES`]) is not timed but takes the wall time,
/// so these groups measure a few hundred to a few thousand calls (`samples` flat samples in
/// `timed` of timed calls), whatever the command line asks of the others.
fn cold_group<'a>(
    c: &'a mut Criterion,
    name: &str,
    samples: usize,
    timed: Duration,
) -> BenchmarkGroup<'a, WallTime> {
    let mut group = c.benchmark_group(name);
    group
        .sampling_mode(SamplingMode::Flat)
        .sample_size(samples)
        .warm_up_time(Duration::from_millis(5))
        .measurement_time(timed);
    group
}

/// Bytes written before each call of `pipeline_dirty` and `read_dirty`: 64 MiB, twice this
/// machine's L3 (32 MiB), so that the frame, the pipeline's scratch and code and the page
/// tables come from memory, behind caches full of dirty lines (each line brought in costs a
/// write-back): a Python loop that runs OpenCV on the other frames in between, as
/// `compare_opencv.py` does (there the 8 MiB of `pipeline_cold` leaves the frame in L3).
const DIRTY_BYTES: usize = 64 << 20;

/// One eviction setting: `{pipeline}/{w}x{h}` and `{read}/{w}x{h}`, the pipeline and one read
/// of the frame ([`read_sum`]), each call after [`evict_caches`] over `evict` (untimed).
struct Evicted<'s> {
    pipeline: &'s str,
    read: &'s str,
    evict: Vec<u8>,
    samples: usize,
    timed: Duration,
}

/// The groups of `setting` over the frames of every size.
fn bench_evicted(c: &mut Criterion, sized: &[(usize, usize, Vec<GrayImage>)], setting: Evicted) {
    let Evicted {
        pipeline: pipeline_name,
        read,
        mut evict,
        samples,
        timed,
    } = setting;
    let mut group = cold_group(c, pipeline_name, samples, timed);
    for (w, h, frames) in sized {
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
    let mut group = cold_group(c, read, samples, timed);
    for (w, h, frames) in sized {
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

/// `pipeline_cold` and `read_cold` (after [`evict_caches`]' 8 MiB), then `pipeline_dirty` and
/// `read_dirty` (after [`DIRTY_BYTES`]).
fn bench_cold(c: &mut Criterion) {
    let sized: Vec<_> = SIZES
        .iter()
        .map(|&(w, h)| {
            let frames: Vec<_> = (0..8)
                .map(|i| terrain_frame(w, h, 0.02 * i as f64, i))
                .collect();
            (w, h, frames)
        })
        .collect();
    let cold = Evicted {
        pipeline: "pipeline_cold",
        read: "read_cold",
        evict: eviction_buffer(),
        samples: 20,
        timed: Duration::from_millis(100),
    };
    bench_evicted(c, &sized, cold);
    let dirty = Evicted {
        pipeline: "pipeline_dirty",
        read: "read_dirty",
        evict: vec![1; DIRTY_BYTES],
        samples: 10,
        timed: Duration::from_millis(30),
    };
    bench_evicted(c, &sized, dirty);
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
