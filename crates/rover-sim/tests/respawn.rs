//! Loops built again and again with new emulators (what `long_run --respawn` does every lap):
//! each one gives everything back when it is finished and dropped. The heap's live bytes (a
//! counting allocator: this file is its own test binary and holds one test, so that nothing
//! else allocates meanwhile), the process's threads and its open files are those after the
//! first loop, loop after loop. A leak, an emulator thread not joined or a pseudo-terminal not
//! closed fails it; the allocator keeping freed memory (glibc's per-thread arenas) does not
//! count here: see docs/reliability.md, "Restarts".

use rover_sim::closed_loop::{ClosedLoop, SimConfig};
use rover_sim::course::Course;
use rover_sim::stream::JsonLinesSink;
use rover_sim::timeline::Retention;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicIsize, Ordering};

/// The system allocator, counting the bytes allocated and not yet freed.
struct Counting;

static LIVE: AtomicIsize = AtomicIsize::new(0);

// SAFETY: every call is passed to `System` as it came; only the counter is added.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            LIVE.fetch_add(layout.size() as isize, Ordering::Relaxed);
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            LIVE.fetch_add(layout.size() as isize, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract, passed on.
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size() as isize, Ordering::Relaxed);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            LIVE.fetch_add(
                new_size as isize - layout.size() as isize,
                Ordering::Relaxed,
            );
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// One round of the long run's course (solid ground, a dune, tiled floor, an obstacle), 120x90
/// at 5 fps, 2 % of the frames lost, keeping the latest 32 frames and 8 changes: the rover
/// stalls at the dune, the legs deploy, walk and retract within the lap.
fn config(seed: u64) -> SimConfig {
    let mut c = SimConfig::new(Course::long_run(1).unwrap());
    c.width = 120;
    c.height = 90;
    c.fps = 5.0;
    c.duration_s = 40.0;
    c.seed = seed;
    c.frame_loss = 0.02;
    c.retention = Retention::Recent {
        frames: 32,
        changes: 8,
    };
    c
}

/// The entries of a /proc/self directory (threads, open files); `None` without /proc.
fn entries(dir: &str) -> Option<usize> {
    Some(std::fs::read_dir(dir).ok()?.count())
}

/// What is held between laps: live heap bytes, threads, open files.
fn held() -> (isize, Option<usize>, Option<usize>) {
    (
        LIVE.load(Ordering::Relaxed),
        entries("/proc/self/task"),
        entries("/proc/self/fd"),
    )
}

/// One lap as `long_run --respawn` runs it: a new loop (new emulators on their own threads and
/// pseudo-terminals, the drivers opened on them) streaming to a sink, run to its end, finished
/// and dropped with everything it returned. Returns the frames it ran and its deployments.
fn lap(seed: u64) -> (u64, u64) {
    let cl = ClosedLoop::with_sink(config(seed), JsonLinesSink::new(std::io::sink())).unwrap();
    let run = cl.run().unwrap();
    (run.counters.frames, run.counters.deployments)
}

#[test]
fn respawned_loops_give_back_their_memory_threads_and_terminals() {
    let before = held();
    // The first lap sets up what a process keeps once (std's and the drivers' lazy state).
    let (frames, deployments) = lap(1);
    assert!(frames >= 150, "{frames} frames");
    assert!(deployments >= 1, "the lap exercises the legs");
    let after_first = held();
    // Its threads and terminals are gone already.
    assert_eq!((after_first.1, after_first.2), (before.1, before.2));
    for seed in 2..=6 {
        let (frames, _) = lap(seed);
        assert!(frames >= 150);
        let now = held();
        assert_eq!(
            (now.1, now.2),
            (after_first.1, after_first.2),
            "threads and open files after lap {seed}"
        );
        // The same heap as after the first lap, to the byte: the emulator threads are joined
        // when the loop is dropped, so all they freed is counted by now.
        assert_eq!(
            now.0 - after_first.0,
            0,
            "lap {seed}: bytes more live than after the first lap ({} then, {} now)",
            after_first.0,
            now.0
        );
    }
}
