//! A long-ish run with a bounded timeline and a streamed one: the retained buffers never exceed
//! their bounds, the stream holds every frame (judged or dropped) once and everything the loop
//! counted, and the metrics equal those of the same run keeping everything. (Resident memory is
//! measured by the `long_run` example, not here.)

use rover_sim::closed_loop::{ClosedLoop, SimConfig, SimRun};
use rover_sim::course::{Course, ZoneKind};
use rover_sim::metrics::compute;
use rover_sim::stream::{JsonLinesSink, TimelineSink};
use rover_sim::timeline::{Counters, Retention};
use std::collections::BTreeMap;
use std::io::Write;
use std::sync::{Arc, Mutex};

/// Dunes and obstacles one after the other, 120x90 at 5 fps, 1 % of the frames lost.
fn config(retention: Retention) -> SimConfig {
    let mut zones = Vec::new();
    for _ in 0..6 {
        zones.push((ZoneKind::Solid, 0.5));
        zones.push((ZoneKind::Dune { height: 0.08 }, 0.12));
        zones.push((ZoneKind::Tile, 0.5));
        zones.push((ZoneKind::Obstacle { height: 0.05 }, 0.1));
    }
    zones.push((ZoneKind::Solid, 1.0));
    let mut c = SimConfig::new(Course::from_zones("dunes", &zones).unwrap());
    c.width = 120;
    c.height = 90;
    c.fps = 5.0;
    c.duration_s = 599.8; // 3000 frames
    c.stop_past_barriers_m = None;
    c.frame_loss = 0.01;
    c.retention = retention;
    c
}

/// A `Write` the test keeps a handle on while the loop owns the sink.
#[derive(Clone, Default)]
struct Buffer(Arc<Mutex<Vec<u8>>>);

impl Write for Buffer {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn without_overruns(mut c: Counters) -> Counters {
    // Overruns depend on the machine's real time, the rest on simulated time only.
    c.frames_overrun = 0;
    c
}

const FRAMES: usize = 64;
const CHANGES: usize = 8;

/// Runs the bounded configuration frame by frame, checking the bounds at every frame.
fn bounded_run(sink: impl TimelineSink + 'static) -> SimRun {
    let mut cl = ClosedLoop::with_sink(
        config(Retention::Recent {
            frames: FRAMES,
            changes: CHANGES,
        }),
        sink,
    )
    .unwrap();
    let mut previous_index = None;
    loop {
        let t = cl.timeline();
        assert!(t.frames.len() <= FRAMES, "{} frames kept", t.frames.len());
        assert!(t.recent_changes.len() <= CHANGES);
        assert!(t.events.len() <= CHANGES && t.stuck_intervals.len() <= CHANGES);
        let c = cl.counters();
        assert_eq!(c.frames, c.frames_judged + c.frames_dropped);
        // The kept frames are the latest ones, in order.
        let kept: Vec<u64> = t.frames.iter().map(|r| r.index).collect();
        assert!(kept.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(kept.last(), cl.latest().map(|r| r.index).as_ref());
        match cl.step_frame().unwrap() {
            Some(r) => {
                let i = r.index;
                if let Some(p) = previous_index {
                    assert!(i > p, "frame {i} after {p}");
                }
                previous_index = Some(i);
            }
            None => break,
        }
    }
    cl.finish().unwrap()
}

#[test]
fn a_bounded_streamed_run_loses_nothing_and_measures_the_same() {
    let full = ClosedLoop::new(config(Retention::All))
        .unwrap()
        .run()
        .unwrap();
    let buffer = Buffer::default();
    let bounded = bounded_run(JsonLinesSink::new(buffer.clone()));

    // The course exercised everything, and frames were lost and counted.
    let c = &bounded.counters;
    assert_eq!(c.frames, 3000);
    assert!(c.frames_dropped >= 10, "{c}");
    assert!(c.deployments >= 3 && c.actions.gait_step > 0 && c.actions.retract_legs > 0);
    assert!(c.verdicts.moving > 0 && c.verdicts.stuck > 0 && c.verdicts.unknown > 0);

    // The same run keeping everything: the same counts and the same metrics, which are also
    // those computed afterwards from the whole timeline.
    assert_eq!(without_overruns(full.counters), without_overruns(*c));
    assert_eq!(full.metrics, bounded.metrics);
    let tau = SimConfig::new(Course::builtin("sand").unwrap())
        .vision
        .detector
        .tau;
    let from_timeline = compute(
        &full.timeline,
        tau,
        &config(Retention::All).metrics,
        0.0,
        full.metrics.wheel_odometry_m,
    );
    assert_eq!(from_timeline, full.metrics);
    assert_eq!(full.timeline.frames.len() as u64, c.frames_judged);
    assert_eq!(full.metrics.frames as u64, c.frames_judged);

    // What the bounded run kept is the tail of the full one.
    let tail: Vec<_> = full
        .timeline
        .frames
        .iter()
        .skip(full.timeline.frames.len() - FRAMES)
        .collect();
    assert!(bounded.timeline.frames.iter().eq(tail));
    let n = full.timeline.events.len();
    assert_eq!(bounded.timeline.events, full.timeline.events[n - CHANGES..]);
    let changes: Vec<_> = full.timeline.changes().collect();
    assert!(
        bounded
            .timeline
            .recent_changes
            .iter()
            .eq(changes[changes.len() - CHANGES..].iter().copied())
    );

    // The stream: every frame index once, each judged frame with its verdict, and everything
    // counted.
    let text = String::from_utf8(buffer.0.lock().unwrap().clone()).unwrap();
    let mut indices = Vec::new();
    let mut verdicts: BTreeMap<String, u64> = BTreeMap::new();
    let mut actions: BTreeMap<String, u64> = BTreeMap::new();
    let (mut judged, mut dropped, mut events, mut intervals, mut ends) = (0, 0, 0, 0, 0);
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        match v["type"].as_str().unwrap() {
            "frame" => {
                judged += 1;
                indices.push(v["index"].as_u64().unwrap());
                *verdicts
                    .entry(v["verdict"].as_str().unwrap().to_string())
                    .or_default() += 1;
                for a in v["actions"].as_array().unwrap() {
                    *actions
                        .entry(a["kind"].as_str().unwrap().to_string())
                        .or_default() += 1;
                }
            }
            "dropped" => {
                dropped += 1;
                indices.push(v["index"].as_u64().unwrap());
            }
            "event" => events += 1,
            "stuck_interval" => intervals += 1,
            "end" => {
                ends += 1;
                assert_eq!(v["counters"]["frames"].as_u64(), Some(c.frames));
                assert_eq!(
                    v["metrics"]["deployments"].as_u64(),
                    Some(u64::from(bounded.metrics.deployments))
                );
            }
            other => panic!("unknown line type {other}"),
        }
    }
    assert_eq!(ends, 1);
    assert!(text.lines().last().unwrap().contains(r#""type":"end""#));
    indices.sort_unstable();
    assert!(indices.iter().enumerate().all(|(i, &x)| x == i as u64));
    assert_eq!(indices.len() as u64, c.frames);
    assert_eq!((judged, dropped), (c.frames_judged, c.frames_dropped));
    assert_eq!(events, c.events);
    assert_eq!(intervals, c.stuck_intervals);
    let n = |m: &BTreeMap<String, u64>, k: &str| m.get(k).copied().unwrap_or(0);
    assert_eq!(n(&verdicts, "moving"), c.verdicts.moving);
    assert_eq!(n(&verdicts, "stuck"), c.verdicts.stuck);
    assert_eq!(n(&verdicts, "unknown"), c.verdicts.unknown);
    let a = &c.actions;
    for (k, count) in [
        ("drive", a.drive),
        ("stop_wheels", a.stop_wheels),
        ("deploy_legs", a.deploy_legs),
        ("gait_step", a.gait_step),
        ("retract_legs", a.retract_legs),
        ("reset_detector", a.reset_detector),
        ("give_up", a.give_up),
    ] {
        assert_eq!(n(&actions, k), count, "{k}");
    }
    assert_eq!(actions.values().sum::<u64>(), a.total());
    // ... and the actions the full run recorded are the same ones.
    assert_eq!(full.timeline.actions().count() as u64, a.total());
}

#[test]
fn keeping_nothing_still_counts_and_measures_everything() {
    let mut c = config(Retention::None);
    c.duration_s = 199.8; // 1000 frames
    let none = ClosedLoop::new(c.clone()).unwrap();
    assert!(none.timeline().frames.is_empty());
    assert_eq!(none.latest().map(|r| r.index), Some(0));
    let none = none.run().unwrap();
    assert!(none.timeline.frames.is_empty() && none.timeline.events.is_empty());
    assert!(none.timeline.stuck_intervals.is_empty() && none.timeline.recent_changes.is_empty());
    c.retention = Retention::All;
    let full = ClosedLoop::new(c).unwrap().run().unwrap();
    assert_eq!(none.metrics, full.metrics);
    assert_eq!(
        without_overruns(none.counters),
        without_overruns(full.counters)
    );
    assert_eq!(none.counters.frames, 1000);
    assert!(none.timeline.detection.is_some() == full.timeline.detection.is_some());
}

#[test]
fn bad_retention_and_frame_loss_are_refused() {
    for r in [
        Retention::Recent {
            frames: 0,
            changes: 1,
        },
        Retention::Recent {
            frames: 1,
            changes: Retention::MAX + 1,
        },
    ] {
        assert!(ClosedLoop::new(config(r)).is_err(), "{r:?}");
    }
    for loss in [-0.1, 1.0, f64::NAN] {
        let mut c = config(Retention::All);
        c.frame_loss = loss;
        assert!(ClosedLoop::new(c).is_err(), "{loss}");
    }
}

/// A sink whose disk is full after a few lines.
struct Full(usize);

impl Write for Full {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.0 == 0 {
            return Err(std::io::Error::other("no space left on device"));
        }
        self.0 -= 1;
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn a_failing_sink_ends_the_run_with_a_sink_error() {
    let mut c = config(Retention::None);
    c.duration_s = 20.0;
    let mut cl = ClosedLoop::with_sink(c, JsonLinesSink::new(Full(20))).unwrap();
    let e = loop {
        match cl.step_frame() {
            Ok(Some(_)) => {}
            Ok(None) => panic!("the run ended without the sink's error"),
            Err(e) => break e,
        }
    };
    assert!(
        matches!(&e, rover_sim::Error::Sink(m) if m.contains("no space")),
        "{e}"
    );
}
