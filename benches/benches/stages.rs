//! Criterion benches of each terrain-core stage on synthetic terrain frames, ids
//! `{stage}/{w}x{h}`, `Throughput::Elements(pixels)`. Buffers are allocated outside the timed
//! loop: the kernels are measured, not allocation.
//!
//! `detector/{w}x{h}` is [`ImmobilityDetector::update`] alone, fed the features (signature,
//! horizon, landmark regions) the pipeline finds in the same 8 rotating frames as the pipeline
//! bench, 0.1 s apart; `detector_cold/{w}x{h}` is the same call after the caches are evicted
//! (untimed, [`evict_caches`]) and the frame's region list is read again, as it is hot when the
//! pipeline calls the detector. `Throughput::Elements(1)`: one call.
use criterion::{
    BatchSize, Bencher, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
use std::hint::black_box;
use std::time::Duration;
use terrain_core::convert::{PixelFormat, ResizeScratch, resize_area_with, to_gray};
use terrain_core::frame::{GrayImage, LabelImage};
use terrain_core::ground::{GroundParams, GroundSignature, ground_signature};
use terrain_core::horizon::{HorizonParams, find_horizon};
use terrain_core::landmarks::{LandmarkParams, landmark_mask};
use terrain_core::motion::{DetectorParams, FrameFeatures, ImmobilityDetector};
use terrain_core::pipeline::{Pipeline, PipelineParams};
use terrain_core::regions::{
    Region, RegionParams, RegionScratch, connected_components, grow_regions,
};
use wheelleg_benches::{
    SIZES, checkerboard, colour_frame, evict_caches, eviction_buffer, noise_mask, read_sum,
    read_sum_u32, size_id, sparse_noise_mask, terrain_frame,
};

fn bench_convert(c: &mut Criterion) {
    for (stage, format) in [
        ("to_gray_rgb8", PixelFormat::Rgb8),
        ("to_gray_yuyv", PixelFormat::Yuyv),
    ] {
        let mut group = c.benchmark_group(stage);
        for (w, h) in SIZES {
            let bpp = format.bytes_per_pixel();
            let src = colour_frame(&terrain_frame(w, h, 0.0, 1), bpp.max(3));
            let src = if bpp == 2 {
                src[..w * h * 2].to_vec()
            } else {
                src
            };
            let mut dst = GrayImage::new(w, h).unwrap();
            group.throughput(Throughput::Elements((w * h) as u64));
            group.bench_function(size_id(w, h), |b| {
                b.iter(|| to_gray(black_box(&src), w, h, w * bpp, format, &mut dst).unwrap())
            });
        }
        group.finish();
    }
    let mut group = c.benchmark_group("resize_area_to_200x150");
    for (w, h) in SIZES {
        let frame = terrain_frame(w, h, 0.0, 1);
        let mut dst = GrayImage::new(200, 150).unwrap();
        let mut scratch = ResizeScratch::default();
        group.throughput(Throughput::Elements((w * h) as u64));
        group.bench_function(size_id(w, h), |b| {
            b.iter(|| resize_area_with(black_box(frame.view()), &mut dst, &mut scratch).unwrap())
        });
    }
    group.finish();
}

/// One frame size's inputs, every stage's result computed once ahead.
struct Input {
    w: usize,
    h: usize,
    frame: GrayImage,
    sig: GroundSignature,
    horizon: Option<usize>,
    mask: GrayImage,
}

/// A group `stage` with one bench per size, `run(bencher, input)` timing the kernel.
fn group(
    c: &mut Criterion,
    stage: &str,
    inputs: &[Input],
    mut run: impl FnMut(&mut Bencher, &Input),
) {
    let mut group = c.benchmark_group(stage);
    for input in inputs {
        group.throughput(Throughput::Elements((input.w * input.h) as u64));
        group.bench_function(size_id(input.w, input.h), |b| run(b, input));
    }
    group.finish();
}

/// `read/{w}x{h}`: one read of the frame (the sum of its bytes, [`read_sum`]: `vpsadbw` with
/// AVX2), over the same 8 rotating frames as the pipeline bench, top row first: the floor
/// under any per-pixel pipeline. `read_u32/{w}x{h}` is the plain 32-bit sum it replaced.
fn bench_read(c: &mut Criterion) {
    for (stage, read) in [
        ("read", read_sum as fn(&[u8]) -> u64),
        ("read_u32", read_sum_u32),
    ] {
        let mut group = c.benchmark_group(stage);
        for (w, h) in SIZES {
            let frames: Vec<_> = (0..8)
                .map(|i| terrain_frame(w, h, 0.02 * i as f64, i))
                .collect();
            let mut i = 0;
            group.throughput(Throughput::Elements((w * h) as u64));
            group.bench_function(size_id(w, h), |b| {
                b.iter(|| {
                    i = (i + 1) % frames.len();
                    black_box(read(black_box(&frames[i]).as_raw()))
                })
            });
        }
        group.finish();
    }
}

fn bench_stages(c: &mut Criterion) {
    let ground = GroundParams::default();
    let hp = HorizonParams::default();
    let lp = LandmarkParams::default();
    let rp = RegionParams::default();
    let inputs: Vec<Input> = SIZES
        .iter()
        .map(|&(w, h)| {
            let frame = terrain_frame(w, h, 0.0, 1);
            let sig = ground_signature(frame.view(), &ground).unwrap();
            let horizon = find_horizon(frame.view(), &sig, &hp)
                .unwrap()
                .map(|h| h.row);
            let mut mask = GrayImage::new(w, h).unwrap();
            landmark_mask(frame.view(), &sig, horizon, &lp, &mut mask).unwrap();
            Input {
                w,
                h,
                frame,
                sig,
                horizon,
                mask,
            }
        })
        .collect();
    let mut scratch = RegionScratch::default();
    let mut out = Vec::new();

    group(c, "ground_signature", &inputs, |b, i| {
        b.iter(|| ground_signature(black_box(i.frame.view()), &ground).unwrap())
    });
    group(c, "find_horizon", &inputs, |b, i| {
        b.iter(|| find_horizon(black_box(i.frame.view()), &i.sig, &hp).unwrap())
    });
    group(c, "landmark_mask", &inputs, |b, i| {
        let mut dst = GrayImage::new(i.w, i.h).unwrap();
        b.iter(|| {
            landmark_mask(black_box(i.frame.view()), &i.sig, i.horizon, &lp, &mut dst).unwrap()
        })
    });
    group(c, "connected_components", &inputs, |b, i| {
        b.iter(|| {
            connected_components(
                i.mask.view(),
                i.frame.view(),
                &rp,
                &mut scratch,
                &mut out,
                None,
            )
            .unwrap()
        })
    });
    group(c, "connected_components_labels", &inputs, |b, i| {
        let mut labels = LabelImage::new(i.w, i.h).unwrap();
        b.iter(|| {
            let (mask, view) = (i.mask.view(), i.frame.view());
            connected_components(mask, view, &rp, &mut scratch, &mut out, Some(&mut labels))
                .unwrap()
        })
    });
    for (stage, labelled, make) in [
        (
            "cc_noise50",
            false,
            noise_mask as fn(usize, usize, u64) -> GrayImage,
        ),
        ("cc_noise50_labels", true, noise_mask),
        ("cc_checkerboard", false, |w, h, _| checkerboard(w, h)),
        ("cc_checkerboard_labels", true, |w, h, _| checkerboard(w, h)),
        ("cc_noise2_labels", true, |w, h, seed| {
            sparse_noise_mask(w, h, seed, 2)
        }),
        ("cc_noise5_labels", true, |w, h, seed| {
            sparse_noise_mask(w, h, seed, 5)
        }),
    ] {
        group(c, stage, &inputs, |b, i| {
            let mask = make(i.w, i.h, 7);
            let mut labels = LabelImage::new(i.w, i.h).unwrap();
            b.iter(|| {
                let l = labelled.then_some(&mut labels);
                connected_components(mask.view(), i.frame.view(), &rp, &mut scratch, &mut out, l)
                    .unwrap()
            })
        });
    }
    group(c, "grow_regions", &inputs, |b, i| {
        let first = i.horizon.map_or(0, |r| r + 1);
        b.iter(|| grow_regions(i.frame.view(), first, &rp, &mut scratch, &mut out, None).unwrap())
    });
}

/// One frame's detector input, owned: what [`Pipeline::process`] found in it.
struct Features {
    signature: GroundSignature,
    horizon: Option<usize>,
    regions: Vec<Region>,
}

/// The features of the pipeline bench's 8 frames at `w` x `h`.
fn drive_features(w: usize, h: usize) -> Vec<Features> {
    let mut pipeline = Pipeline::new(PipelineParams::default()).unwrap();
    (0..8)
        .map(|i| {
            let frame = terrain_frame(w, h, 0.02 * i as f64, i);
            let report = pipeline.process(frame.view(), i as f64 * 0.1).unwrap();
            Features {
                signature: report.signature,
                horizon: report.horizon.map(|h| h.row),
                regions: report.regions.clone(),
            }
        })
        .collect()
}

/// The detector's input from `f` at time `t`.
fn features(f: &Features, t: f64) -> FrameFeatures<'_> {
    FrameFeatures {
        timestamp: t,
        signature: f.signature,
        horizon: f.horizon,
        landmarks: &f.regions,
    }
}

/// `detector/{w}x{h}` and `detector_cold/{w}x{h}` (see the module docs). The cold group, like
/// `pipeline_cold`, measures a few thousand calls (20 flat samples in 100 ms of timed calls)
/// whatever the command line asks, as each eviction takes about a millisecond.
fn bench_detector(c: &mut Criterion) {
    let sized: Vec<_> = SIZES
        .iter()
        .map(|&(w, h)| (w, h, drive_features(w, h)))
        .collect();
    let mut group = c.benchmark_group("detector");
    for (w, h, frames) in &sized {
        let mut detector = ImmobilityDetector::new(DetectorParams::default()).unwrap();
        let (mut t, mut i) = (0.0, 0);
        group.throughput(Throughput::Elements(1));
        group.bench_function(size_id(*w, *h), |b| {
            b.iter(|| {
                t += 0.1;
                i = (i + 1) % frames.len();
                let verdict = detector
                    .update(&features(black_box(&frames[i]), t))
                    .unwrap();
                black_box(verdict.evidence.landmarks_matched)
            })
        });
    }
    group.finish();
    let mut evict = eviction_buffer();
    let mut group = c.benchmark_group("detector_cold");
    group
        .sampling_mode(SamplingMode::Flat)
        .sample_size(20)
        .warm_up_time(Duration::from_millis(5))
        .measurement_time(Duration::from_millis(100));
    for (w, h, frames) in &sized {
        let mut detector = ImmobilityDetector::new(DetectorParams::default()).unwrap();
        let (mut t, mut i) = (0.0, 0);
        group.throughput(Throughput::Elements(1));
        group.bench_function(size_id(*w, *h), |b| {
            b.iter_batched(
                || {
                    black_box(evict_caches(&mut evict));
                    i = (i + 1) % frames.len();
                    // The pipeline hands over a region list it has just written.
                    let regions = &frames[i].regions;
                    black_box(regions.iter().map(|r| r.area).sum::<u64>());
                    i
                },
                |i| {
                    t += 0.1;
                    let verdict = detector.update(&features(&frames[i], t)).unwrap();
                    black_box(verdict.evidence.landmarks_matched)
                },
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

criterion_group!(
    benches,
    bench_read,
    bench_convert,
    bench_stages,
    bench_detector
);
criterion_main!(benches);
