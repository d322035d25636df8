//! The long run: the closed loop on the twin for many frames (default 100,000: 2.8 hours of
//! simulated time at 10 fps), with a bounded timeline and every record streamed to a JSON Lines
//! file, resident memory measured after a warm-up and at intervals, then the stream checked.
//!
//! ```text
//! cargo run --release -p rover-sim --example long_run [-- --frames N --warmup N --every N
//!     --stream FILE.jsonl --seed N --frame-loss F --keep FRAMES,CHANGES --max-growth PERCENT
//!     --restart-after S --restart-every FRAMES --respawn --no-recycle]
//! ```
//!
//! The course repeats solid ground, a dune, tiled floor and an obstacle, so that the rover
//! drives, stalls, sees it, stops, deploys its legs, walks its gait and goes back to its wheels
//! again and again. When a lap ends before the frames are done (the rover reached the end of the
//! course, or the controller gave up), or, with `--restart-after S`, when the rover has neither
//! moved nor deployed its legs for S simulated seconds (a stall the detector missed or never
//! confirmed), or, with `--restart-every FRAMES`, after that many frames of the lap, the next
//! lap starts the course again with the next seed; each lap's records go to
//! the same stream, each lap ending with its `end` line. A new lap restarts the drivers on the
//! same emulators, threads and pseudo-terminals (`ClosedLoop::restart`); with `--respawn`, it
//! builds a new loop with new emulators instead (the old one is finished and gone first). Either
//! way the finished lap's timeline is handed to the next lap (`ClosedLoop::recycle`), whose
//! records go into its buffers; `--no-recycle` drops it instead (each lap grows a ring of its
//! own, as before).
//!
//! The checks, from the streamed file alone: in each lap every frame index from 0 to the lap's
//! frame count is there exactly once, as a judged frame with its verdict or as a dropped frame;
//! the judged frames, the dropped frames, the verdicts by kind, the actions (commands to the
//! devices) by kind and the events equal what the loop counted, lap by lap and in total; and the
//! resident memory at the end is within `--max-growth` percent (default 5) of what it was after
//! the warm-up. The exit code is non-zero when any check fails. The report splits the resident
//! memory into anonymous (heap, malloc arenas, stacks) and file-backed (code) pages and counts
//! the threads and open files after every lap. With `--respawn`, the first laps' new emulator
//! threads cost memory once that a restart does not: libc's thread exit code faulted in, and
//! glibc's malloc arena of each thread, which keeps up to 128 kB of freed memory, filled by
//! both threads as they take each other's arena (docs/reliability.md, "Restarts");
//! `tests/respawn.rs` checks that a respawned loop leaks no heap, thread or terminal.

use rover_sim::closed_loop::{ClosedLoop, SimConfig};
use rover_sim::course::Course;
use rover_sim::stream::JsonLinesSink;
use rover_sim::timeline::{Counters, Retention};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::Instant;

struct Options {
    frames: u64,
    warmup: u64,
    every: u64,
    stream: PathBuf,
    seed: u64,
    frame_loss: f64,
    keep: (usize, usize),
    max_growth: f64,
    restart_after: Option<f64>,
    restart_every: Option<u64>,
    respawn: bool,
    recycle: bool,
}

fn parse_args() -> Result<Options, String> {
    let mut o = Options {
        frames: 100_000,
        warmup: 5_000,
        every: 10_000,
        stream: PathBuf::from("target/long_run.jsonl"),
        seed: 1,
        frame_loss: 0.001,
        keep: (1_000, 100),
        max_growth: 5.0,
        restart_after: None,
        restart_every: None,
        respawn: false,
        recycle: true,
    };
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = |name: &str| args.next().ok_or(format!("{name} needs a value"));
        let num = |name: &str, v: String| v.parse::<u64>().map_err(|e| format!("{name}: {e}"));
        match arg.as_str() {
            "--frames" => o.frames = num("--frames", value("--frames")?)?,
            "--warmup" => o.warmup = num("--warmup", value("--warmup")?)?,
            "--every" => o.every = num("--every", value("--every")?)?.max(1),
            "--seed" => o.seed = num("--seed", value("--seed")?)?,
            "--stream" => o.stream = PathBuf::from(value("--stream")?),
            "--frame-loss" => {
                o.frame_loss = value("--frame-loss")?
                    .parse()
                    .map_err(|e| format!("--frame-loss: {e}"))?
            }
            "--restart-after" => {
                o.restart_after = Some(
                    value("--restart-after")?
                        .parse()
                        .map_err(|e| format!("--restart-after: {e}"))?,
                )
            }
            "--respawn" => o.respawn = true,
            "--no-recycle" => o.recycle = false,
            "--restart-every" => {
                o.restart_every = Some(num("--restart-every", value("--restart-every")?)?.max(1))
            }
            "--max-growth" => {
                o.max_growth = value("--max-growth")?
                    .parse()
                    .map_err(|e| format!("--max-growth: {e}"))?
            }
            "--keep" => {
                let v = value("--keep")?;
                let (f, c) = v
                    .split_once(',')
                    .ok_or("--keep takes FRAMES,CHANGES (e.g. 1000,100)")?;
                o.keep = (
                    f.trim().parse().map_err(|e| format!("--keep: {e}"))?,
                    c.trim().parse().map_err(|e| format!("--keep: {e}"))?,
                );
            }
            "-h" | "--help" => {
                return Err("usage: long_run [--frames N] [--warmup N] [--every N] \
                            [--stream FILE.jsonl] [--seed N] [--frame-loss F] \
                            [--keep FRAMES,CHANGES] [--max-growth PERCENT] [--restart-after S] \
                            [--restart-every FRAMES] [--respawn] [--no-recycle]"
                    .into());
            }
            other => return Err(format!("unknown argument `{other}` (try --help)")),
        }
    }
    if o.frames < 2 || o.warmup >= o.frames {
        return Err("--frames must be at least 2 and more than --warmup".into());
    }
    Ok(o)
}

/// Solid ground, a dune, tiled floor, an obstacle, again and again, then solid ground: 60 rounds
/// (147 m), longer than the rover gets in 100,000 frames (about 107 m), so that one lap fills
/// the run (with `--restart-every`, laps of that many frames: see docs/reliability.md,
/// "Restarts").
fn course() -> Result<Course, String> {
    Course::long_run(60).map_err(|e| e.to_string())
}

/// Resident memory (kB) and its peak, from /proc/self/status.
fn rss_kb() -> Option<(u64, u64)> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// A `kB` field of /proc/self/status: `RssAnon:` (anonymous resident memory: the heap, the
/// threads' malloc arenas and stacks) or `RssFile:` (file-backed: the code and other mapped
/// files, faulted in as code paths run for the first time).
fn status_kb(name: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix(name))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}

/// Anonymous and file-backed resident memory (kB), from /proc/self/status.
fn anon_and_file_kb() -> (Option<u64>, Option<u64>) {
    (status_kb("RssAnon:"), status_kb("RssFile:"))
}

/// Entries of a /proc/self directory (`task`: threads, `fd`: open files; 0 without /proc).
fn proc_entries(dir: &str) -> usize {
    std::fs::read_dir(format!("/proc/self/{dir}")).map_or(0, |d| d.count())
}

/// A writer shared by the laps' sinks (each lap's loop owns its sink).
#[derive(Clone)]
struct Shared(Arc<Mutex<BufWriter<File>>>);

impl Write for Shared {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0
            .lock()
            .map_err(|_| std::io::Error::other("poisoned"))?
            .write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0
            .lock()
            .map_err(|_| std::io::Error::other("poisoned"))?
            .flush()
    }
}

fn add(total: &mut Counters, c: &Counters) {
    total.frames += c.frames;
    total.frames_judged += c.frames_judged;
    total.frames_dropped += c.frames_dropped;
    total.frames_overrun += c.frames_overrun;
    total.verdicts.moving += c.verdicts.moving;
    total.verdicts.stuck += c.verdicts.stuck;
    total.verdicts.unknown += c.verdicts.unknown;
    let (t, a) = (&mut total.actions, &c.actions);
    t.drive += a.drive;
    t.stop_wheels += a.stop_wheels;
    t.deploy_legs += a.deploy_legs;
    t.gait_step += a.gait_step;
    t.retract_legs += a.retract_legs;
    t.reset_detector += a.reset_detector;
    t.give_up += a.give_up;
    total.transitions += c.transitions;
    total.events += c.events;
    total.deployments += c.deployments;
    total.stuck_intervals += c.stuck_intervals;
}

/// What one lap's part of the stream holds.
#[derive(Default)]
struct LapSeen {
    indices: Vec<u64>,
    judged: u64,
    dropped: u64,
    verdicts: BTreeMap<String, u64>,
    actions: BTreeMap<String, u64>,
    events: u64,
    without_verdict: u64,
}

/// Checks the stream against the loop's counters; returns the failures.
fn verify(path: &PathBuf, laps: &[Counters]) -> Result<Vec<String>, String> {
    let file = File::open(path).map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    let mut failures = Vec::new();
    let mut seen = LapSeen::default();
    let mut lap = 0usize;
    let mut lines = 0u64;
    for line in BufReader::new(file).lines() {
        let line = line.map_err(|e| format!("cannot read the stream: {e}"))?;
        lines += 1;
        let v: serde_json::Value = serde_json::from_str(&line)
            .map_err(|e| format!("line {lines} is not JSON ({e}): {line}"))?;
        let kind = v["type"].as_str().unwrap_or("");
        match kind {
            "frame" => {
                seen.judged += 1;
                seen.indices.push(v["index"].as_u64().unwrap_or(u64::MAX));
                match v["verdict"].as_str() {
                    Some(k @ ("moving" | "stuck" | "unknown")) => {
                        *seen.verdicts.entry(k.to_string()).or_default() += 1
                    }
                    _ => seen.without_verdict += 1,
                }
                for a in v["actions"].as_array().into_iter().flatten() {
                    let k = a["kind"].as_str().unwrap_or("?").to_string();
                    *seen.actions.entry(k).or_default() += 1;
                }
            }
            "dropped" => {
                seen.dropped += 1;
                seen.indices.push(v["index"].as_u64().unwrap_or(u64::MAX));
            }
            "event" => seen.events += 1,
            "stuck_interval" => {}
            "end" => {
                let Some(c) = laps.get(lap) else {
                    failures.push(format!("more laps in the stream than were run ({lap})"));
                    break;
                };
                check_lap(lap, &seen, c, &v["counters"], &mut failures);
                seen = LapSeen::default();
                lap += 1;
            }
            other => failures.push(format!("line {lines}: unknown type `{other}`")),
        }
    }
    if lap != laps.len() {
        failures.push(format!(
            "{lap} lap(s) ended in the stream, {} were run",
            laps.len()
        ));
    }
    if seen.judged + seen.dropped + seen.events > 0 {
        failures.push("records after the last lap's end".into());
    }
    Ok(failures)
}

fn check_lap(
    lap: usize,
    seen: &LapSeen,
    c: &Counters,
    streamed: &serde_json::Value,
    failures: &mut Vec<String>,
) {
    let mut fail = |what: String| failures.push(format!("lap {lap}: {what}"));
    let mut indices = seen.indices.clone();
    indices.sort_unstable();
    let contiguous = indices.iter().enumerate().all(|(i, &x)| x == i as u64);
    if !contiguous || indices.len() as u64 != c.frames {
        fail(format!(
            "frame indices are not 0..{} exactly once ({} in the stream)",
            c.frames,
            indices.len()
        ));
    }
    if seen.without_verdict > 0 {
        fail(format!("{} frames without a verdict", seen.without_verdict));
    }
    let eq = |a: u64, b: u64, what: &str, fail: &mut dyn FnMut(String)| {
        if a != b {
            fail(format!("{what}: {a} in the stream, {b} counted"));
        }
    };
    eq(seen.judged, c.frames_judged, "judged frames", &mut fail);
    eq(seen.dropped, c.frames_dropped, "dropped frames", &mut fail);
    eq(seen.events, c.events, "events", &mut fail);
    let v = |k: &str| seen.verdicts.get(k).copied().unwrap_or(0);
    eq(v("moving"), c.verdicts.moving, "moving verdicts", &mut fail);
    eq(v("stuck"), c.verdicts.stuck, "stuck verdicts", &mut fail);
    eq(
        v("unknown"),
        c.verdicts.unknown,
        "unknown verdicts",
        &mut fail,
    );
    let a = |k: &str| seen.actions.get(k).copied().unwrap_or(0);
    let ac = &c.actions;
    for (k, n) in [
        ("drive", ac.drive),
        ("stop_wheels", ac.stop_wheels),
        ("deploy_legs", ac.deploy_legs),
        ("gait_step", ac.gait_step),
        ("retract_legs", ac.retract_legs),
        ("reset_detector", ac.reset_detector),
        ("give_up", ac.give_up),
    ] {
        eq(a(k), n, &format!("`{k}` actions"), &mut fail);
    }
    let total: u64 = seen.actions.values().sum();
    eq(total, ac.total(), "actions", &mut fail);
    // The end line carries the loop's own counters: they agree with what it returned.
    eq(
        streamed["frames"].as_u64().unwrap_or(u64::MAX),
        c.frames,
        "frames in the end line",
        &mut fail,
    );
}

fn main() -> ExitCode {
    let o = match parse_args() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    };
    match run(&o) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("long run failed: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(o: &Options) -> Result<bool, String> {
    let course = course()?;
    if let Some(dir) = o.stream.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    let file = File::create(&o.stream)
        .map_err(|e| format!("cannot create {}: {e}", o.stream.display()))?;
    let out = Shared(Arc::new(Mutex::new(BufWriter::with_capacity(
        1 << 16,
        file,
    ))));
    let mut base = SimConfig::new(course);
    base.stop_past_barriers_m = None;
    base.retention = Retention::Recent {
        frames: o.keep.0,
        changes: o.keep.1,
    };
    base.frame_loss = o.frame_loss;
    println!(
        "long run: {} frames of {}x{} at {} fps on `{}` ({:.0} m), gait {}, frame loss {}, \
         keeping {} frames and {} changes; stream {}",
        o.frames,
        base.width,
        base.height,
        base.fps,
        base.course.name,
        base.course.end_x(),
        base.gait.name(),
        o.frame_loss,
        o.keep.0,
        o.keep.1,
        o.stream.display()
    );

    let start = Instant::now();
    let mut done = 0u64;
    let mut laps: Vec<Counters> = Vec::new();
    let mut ends = Vec::new();
    let mut deployments = 0u32;
    let mut warm: Option<(u64, u64)> = None;
    let mut samples: Vec<(u64, u64)> = Vec::new();
    let mut next_sample = o.warmup;
    let mut max_retained = (0usize, 0usize, 0usize, 0usize);
    let mut end_rss = None;
    let mut anon = (None, None);
    // Lap `lap` of the course: the next seed, as long as the frames left to run.
    let lap_config = |lap: usize, done: u64| {
        let mut c = base.clone();
        c.seed = o.seed + lap as u64;
        let remaining = o.frames - done;
        // Frames come at 0, 1/fps, ...: `remaining` frames fill (remaining - 1) / fps seconds.
        c.duration_s = ((remaining.max(2) - 1) as f64 / c.fps).max(1.0 / c.fps);
        c
    };
    let new_loop = |c: SimConfig| {
        ClosedLoop::with_sink(c, JsonLinesSink::new(out.clone())).map_err(|e| e.to_string())
    };
    let mut next = Some(new_loop(lap_config(0, 0))?);
    while let Some(mut cl) = next.take() {
        // Progress: the rover moved, or the controller deployed the legs again.
        let mut progress = (cl.truth().x, cl.counters().deployments, cl.now());
        let mut restarted = None;
        loop {
            let total = done + cl.counters().frames;
            if total >= next_sample {
                if let Some((rss, _)) = rss_kb() {
                    if warm.is_none() {
                        warm = Some((total, rss));
                        anon.0 = Some(anon_and_file_kb());
                    }
                    samples.push((total, rss));
                }
                next_sample += o.every;
            }
            let t = cl.timeline();
            max_retained = (
                max_retained.0.max(t.frames.len()),
                max_retained.1.max(t.recent_changes.len()),
                max_retained.2.max(t.events.len()),
                max_retained.3.max(t.stuck_intervals.len()),
            );
            if total >= o.frames {
                // The end: measured with the loop, its emulators and threads still alive.
                end_rss = rss_kb();
                anon.1 = Some(anon_and_file_kb());
                break;
            }
            if cl.step_frame().map_err(|e| e.to_string())?.is_none() {
                break;
            }
            let (x, deployments) = (cl.truth().x, cl.counters().deployments);
            if x > progress.0 + 0.01 || deployments > progress.1 {
                progress = (x, deployments, cl.now());
            } else if let Some(s) = o.restart_after.filter(|s| cl.now() - progress.2 > *s) {
                restarted = Some(format!("restarted: no progress for {s} s"));
                break;
            }
            if let Some(n) = o
                .restart_every
                .filter(|n| cl.counters().frames >= *n && done + cl.counters().frames < o.frames)
            {
                restarted = Some(format!("restarted after {n} frames"));
                break;
            }
        }
        let lap_done = done + cl.counters().frames;
        let run = if lap_done >= o.frames {
            cl.finish()
        } else if o.respawn {
            let run = cl.finish();
            next = Some(new_loop(lap_config(laps.len() + 1, lap_done))?);
            run
        } else {
            cl.restart(lap_config(laps.len() + 1, lap_done))
                .map(|(run, cl)| {
                    next = Some(cl);
                    run
                })
        }
        .map_err(|e| e.to_string())?;
        // The next lap records into this lap's buffers (nothing else of the timeline is read).
        if o.recycle
            && let Some(cl) = next.as_mut()
        {
            cl.recycle(run.timeline);
        }
        done += run.counters.frames;
        deployments += run.metrics.deployments;
        ends.push(format!(
            "lap {}: {} frames, {:.1} s, x {:.2} m, {} deployments, {} missed stalls, {}; \
             {} threads and {} open files, RSS {} kB after it",
            laps.len(),
            run.counters.frames,
            run.metrics.duration_s,
            run.metrics.end_x,
            run.metrics.deployments,
            run.metrics.missed_stuck,
            restarted.unwrap_or_else(|| run.end.to_string()),
            proc_entries("task"),
            proc_entries("fd"),
            rss_kb().map_or(0, |r| r.0)
        ));
        laps.push(run.counters);
    }
    out.clone().flush().map_err(|e| e.to_string())?;
    let wall = start.elapsed();
    let after_finish = rss_kb();

    let mut total = Counters::default();
    for c in &laps {
        add(&mut total, c);
    }
    println!("\n{}", ends.join("\n"));
    println!("\ncounted: {total}");
    println!(
        "retained at most: {} frames, {} changes, {} events, {} stuck intervals",
        max_retained.0, max_retained.1, max_retained.2, max_retained.3
    );
    println!("resident memory (kB) by frame:");
    for (f, rss) in &samples {
        println!("  {f:>8} {rss:>8}");
    }
    let mut ok = true;
    let growth = match (warm, end_rss) {
        (Some((wf, w)), Some((e, peak))) => {
            let g = (e as f64 - w as f64) / w as f64 * 100.0;
            println!(
                "  {:>8} {e:>8}  (the end, before the loop is finished; peak {peak} kB)\n\
                 RSS after warm-up (frame {wf}) {w} kB, at the end {e} kB: {g:+.2} %{}",
                total.frames,
                after_finish
                    .map(|(a, _)| format!(" ({a} kB once the loop and its emulators are gone)"))
                    .unwrap_or_default()
            );
            if let (Some((Some(w), wf)), Some((Some(e), ef))) = anon {
                println!(
                    "anonymous resident memory after warm-up {w} kB, at the end {e} kB: {:+.2} %",
                    (e as f64 - w as f64) / w.max(1) as f64 * 100.0
                );
                if let (Some(wf), Some(ef)) = (wf, ef) {
                    println!(
                        "file-backed resident memory (code, mapped files) after warm-up {wf} kB, \
                         at the end {ef} kB: {:+} kB",
                        ef as i64 - wf as i64
                    );
                }
            }
            Some(g)
        }
        _ => {
            println!("resident memory: not measured (no /proc/self/status)");
            None
        }
    };
    if let Some(g) = growth
        && g > o.max_growth
    {
        println!(
            "FAIL: resident memory grew by {g:.2} % (> {} %)",
            o.max_growth
        );
        ok = false;
    }
    println!(
        "wall time {:.1} s for {} frames ({:.0} frames/s, {:.0}x real time), {} laps, {} deployments",
        wall.as_secs_f64(),
        total.frames,
        total.frames as f64 / wall.as_secs_f64().max(1e-9),
        total.frames as f64 / base.fps / wall.as_secs_f64().max(1e-9),
        laps.len(),
        deployments
    );

    let verify_start = Instant::now();
    let failures = verify(&o.stream, &laps)?;
    if total.frames != o.frames {
        println!("FAIL: {} frames run, {} asked for", total.frames, o.frames);
        ok = false;
    }
    if failures.is_empty() {
        println!(
            "stream verified in {:.1} s: every frame index once per lap, each judged frame with \
             its verdict, dropped frames, verdicts, actions and events as counted",
            verify_start.elapsed().as_secs_f64()
        );
    } else {
        ok = false;
        for f in failures.iter().take(20) {
            println!("FAIL: {f}");
        }
    }
    println!(
        "{}",
        if ok {
            "long run: OK"
        } else {
            "long run: FAILED"
        }
    );
    Ok(ok)
}
