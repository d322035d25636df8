//! Criterion benches of the colour conversions and the area resize beside the memory-speed
//! floor they are measured against, at every size of [`wheelleg_benches::SIZES`].
//!
//! Ids:
//! - `to_gray_{format}/{w}x{h}`: [`to_gray_dispatch`] at the best level of this CPU;
//!   `to_gray_{format}/scalar/{w}x{h}`: the portable path forced (the code before SIMD).
//! - `floor_{format}/{w}x{h}` and `floor_nt_{format}/{w}x{h}`: one read of the same source
//!   bytes and one write of the grey destination, fused (per 32 destination bytes an AVX2 XOR
//!   of the source bytes under them and a store; `floor_nt_` with non-temporal stores): what a
//!   conversion at memory speed costs; take the faster of the two per size. (A fold of the
//!   whole source then a fill of the destination, the floor before, was 1.3-1.9x slower on
//!   frames in cache.) `memcpy_{format}/{w}x{h}` copies the source bytes instead (reads them
//!   and writes as many).
//! - `resize_area_to_200x150/{w}x{h}`, `resize_area_by_0.5/{w}x{h}` (exact halving) and
//!   `resize_area_by_0.37/{w}x{h}` (an arbitrary ratio: `0.37 w x 0.37 h`, rounded):
//!   [`resize_area_with`] with a warm [`ResizeScratch`], also with a `scalar/` id;
//!   `floor_resize_area_to_200x150/{w}x{h}`, `floor_resize_area_by_0.5/...` and
//!   `floor_resize_area_by_0.37/...` read the grey source once (AVX2 XOR fold) and write that
//!   target's destination once.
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

/// The memory-speed floor of a conversion: one read of `src` and one write of `dst`, fused (per
/// 32 destination bytes, an XOR of the `src.len() / dst.len()` times as many source bytes under
/// them, then a store), with non-temporal stores when `stream`. AVX2 when the CPU has it
/// (`src.len()` must be `dst.len()` times a whole number).
fn read_write(src: &[u8], dst: &mut [u8], stream: bool) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { read_write_avx2(src, dst, stream) };
    }
    let _ = stream;
    let k = src.len() / dst.len();
    let mut acc = 0u8;
    for (d, s) in dst.iter_mut().zip(src.chunks_exact(k)) {
        acc ^= s.iter().fold(0, |x, &b| x ^ b);
        *d = acc;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn read_write_avx2(src: &[u8], dst: &mut [u8], stream: bool) {
    let k = src.len() / dst.len();
    assert!(k >= 1 && src.len() == k * dst.len());
    // SAFETY: AVX2 is enabled here; `src.len() == k * dst.len()`.
    unsafe {
        match (k, stream) {
            (1, false) => read_write_k::<1, false>(src, dst),
            (2, false) => read_write_k::<2, false>(src, dst),
            (3, false) => read_write_k::<3, false>(src, dst),
            (4, false) => read_write_k::<4, false>(src, dst),
            (1, true) => read_write_k::<1, true>(src, dst),
            (2, true) => read_write_k::<2, true>(src, dst),
            (3, true) => read_write_k::<3, true>(src, dst),
            (4, true) => read_write_k::<4, true>(src, dst),
            _ => {
                let mut acc = 0u8;
                for (d, s) in dst.iter_mut().zip(src.chunks_exact(k)) {
                    acc ^= s.iter().fold(0, |x, &b| x ^ b);
                    *d = acc;
                }
            }
        }
    }
}

/// [`read_write_avx2`] for `K` source bytes per destination byte: per 32 destination bytes,
/// the XOR of the `32 K` source bytes under them, stored (non-temporal when `STREAM`).
///
/// # Safety
/// The CPU must support AVX2, and `src.len() == K * dst.len()`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn read_write_k<const K: usize, const STREAM: bool>(src: &[u8], dst: &mut [u8]) {
    use std::arch::x86_64::*;
    // Non-temporal stores need 32-byte aligned destinations: from the first aligned block on.
    let skip = if STREAM {
        dst.as_ptr().align_offset(32).min(dst.len())
    } else {
        0
    };
    let fold = |i: usize| src[K * i..K * (i + 1)].iter().fold(0, |x, &b| x ^ b);
    for (i, b) in dst[..skip].iter_mut().enumerate() {
        *b = fold(i);
    }
    let full = (dst.len() - skip) / 32;
    let (s, d) = (src.as_ptr(), dst.as_mut_ptr());
    for i in 0..full {
        let at = skip + 32 * i;
        // SAFETY: destination bytes `at .. at + 32` and the `32 K` source bytes under them are
        // inside the buffers (`at + 32 <= dst.len()`, `src.len() == K * dst.len()`).
        unsafe {
            let p = s.add(K * at);
            let mut x = _mm256_loadu_si256(p.cast());
            for j in 1..K {
                x = _mm256_xor_si256(x, _mm256_loadu_si256(p.add(32 * j).cast()));
            }
            if STREAM {
                _mm256_stream_si256(d.add(at).cast(), x);
            } else {
                _mm256_storeu_si256(d.add(at).cast(), x);
            }
        }
    }
    if STREAM {
        _mm_sfence();
    }
    let tail = skip + 32 * full;
    for (i, b) in dst.iter_mut().enumerate().skip(tail) {
        *b = fold(i);
    }
}

/// The floor of a resize: one read of the grey source (four 32-byte XOR accumulators, AVX2
/// when the CPU has it), then one write of the destination.
fn read_then_write(src: &[u8], dst: &mut [u8]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        let folded = unsafe { fold_avx2(src) };
        dst.fill(folded | 1);
        return;
    }
    dst.fill(src.iter().fold(0, |x, &b| x ^ b) | 1);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn fold_avx2(src: &[u8]) -> u8 {
    use std::arch::x86_64::*;
    let mut acc = [_mm256_setzero_si256(); 4];
    let blocks = src.chunks_exact(128);
    let tail = blocks.remainder();
    for b in blocks {
        for (j, a) in acc.iter_mut().enumerate() {
            // SAFETY: bytes `32 j .. 32 j + 32` of the 128 in `b`.
            *a = _mm256_xor_si256(*a, unsafe {
                _mm256_loadu_si256(b.as_ptr().add(32 * j).cast())
            });
        }
    }
    let x = _mm256_xor_si256(
        _mm256_xor_si256(acc[0], acc[1]),
        _mm256_xor_si256(acc[2], acc[3]),
    );
    let mut lanes = [0u8; 32];
    // SAFETY: `lanes` is 32 writable bytes.
    unsafe { _mm256_storeu_si256(lanes.as_mut_ptr().cast(), x) };
    lanes.iter().chain(tail).fold(0, |x, &b| x ^ b)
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
        for (id, stream) in [("floor", false), ("floor_nt", true)] {
            let mut group = c.benchmark_group(format!("{id}_{name}"));
            for (w, h, srcs) in &floor {
                let mut dst = vec![0u8; w * h];
                group.throughput(Throughput::Elements((w * h) as u64));
                bench_rotating(&mut group, size_id(*w, *h), |i| {
                    read_write(black_box(&srcs[i]), &mut dst, stream);
                    black_box(dst[0]);
                });
            }
            group.finish();
        }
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
    let targets: [(&str, TargetSize); 3] = [
        ("resize_area_to_200x150", |_, _| (200, 150)),
        ("resize_area_by_0.5", |w, h| (w / 2, h / 2)),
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
    for (name, target) in targets {
        let mut group = c.benchmark_group(format!("floor_{name}"));
        for (&(w, h), frames) in SIZES.iter().zip(&frames) {
            let (dw, dh) = target(w, h);
            let mut dst = vec![0u8; dw * dh];
            group.throughput(Throughput::Elements((w * h) as u64));
            bench_rotating(&mut group, size_id(w, h), |i| {
                read_then_write(black_box(frames[i].as_raw()), &mut dst);
                black_box(dst[0]);
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench_to_gray, bench_resize);
criterion_main!(benches);
