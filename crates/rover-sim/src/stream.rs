//! Streaming a closed loop's timeline out as it is made, so that a long run need not hold it.
//!
//! A [`TimelineSink`] given to [`ClosedLoop::with_sink`](crate::closed_loop::ClosedLoop::with_sink)
//! is handed every frame record, every dropped frame, every event and every truly stuck
//! interval, in the order they happen, whatever the loop's
//! [`Retention`](crate::timeline::Retention) keeps; at the end, the [`Counters`] and the
//! [`Metrics`]. [`JsonLinesSink`] writes them as JSON Lines (one object per line, with a
//! `"type"`) to any [`Write`]:
//!
//! ```text
//! {"type":"frame","index":0,"time":0,"mode":"driving","verdict":"unknown",...,"actions":[...]}
//! {"type":"dropped","index":17,"time":1.7}
//! {"type":"event","time":16.6,"kind":"transition","from":"driving","to":"stopping_wheels",...}
//! {"type":"stuck_interval","start":7.59,"end":50.61,"detected_at":12.6}
//! {"type":"end","reason":"time limit","counters":{...},"metrics":{...}}
//! ```
//!
//! ```
//! use rover_sim::closed_loop::{ClosedLoop, SimConfig};
//! use rover_sim::stream::JsonLinesSink;
//! use rover_sim::timeline::Retention;
//!
//! let mut config = SimConfig::demo()?;
//! config.duration_s = 3.0;
//! config.retention = Retention::None; // nothing kept in memory: all of it in the stream
//! let path = std::env::temp_dir().join(format!("rover-sim-doc-{}.jsonl", std::process::id()));
//! let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
//! let run = ClosedLoop::with_sink(config, JsonLinesSink::new(file))?.run()?;
//! assert!(run.timeline.frames.is_empty());
//! let text = std::fs::read_to_string(&path).unwrap();
//! std::fs::remove_file(&path).unwrap();
//! let frames = text.lines().filter(|l| l.starts_with(r#"{"type":"frame""#)).count();
//! assert_eq!(frames as u64, run.counters.frames_judged);
//! assert!(text.lines().last().unwrap().starts_with(r#"{"type":"end""#));
//! # Ok::<(), rover_sim::Error>(())
//! ```

use crate::metrics::Metrics;
use crate::timeline::{Counters, EndReason, Event, EventKind, FrameRecord, StuckInterval};
use rover_hal::reconfig::Action;
use std::fmt::Write as _;
use std::io::{self, Write};

/// Where a closed loop streams its timeline to. Each method is called once per item, in the
/// order things happen; an error ends the run with
/// [`Error::Sink`](crate::Error::Sink).
pub trait TimelineSink: Send {
    /// A judged frame's record.
    fn frame(&mut self, record: &FrameRecord) -> io::Result<()>;
    /// A frame the camera delivered that was not judged (see [`Counters`]).
    fn dropped(&mut self, index: u64, time: f64) -> io::Result<()>;
    /// An event.
    fn event(&mut self, event: &Event) -> io::Result<()>;
    /// A truly stuck interval, once it has ended (or, still open, at the end of the run).
    fn stuck_interval(&mut self, interval: &StuckInterval) -> io::Result<()>;
    /// The end of the run: why, what was counted and the metrics. Flush here.
    fn end(&mut self, reason: EndReason, counters: &Counters, metrics: &Metrics) -> io::Result<()>;
}

impl<S: TimelineSink + ?Sized> TimelineSink for Box<S> {
    fn frame(&mut self, record: &FrameRecord) -> io::Result<()> {
        (**self).frame(record)
    }
    fn dropped(&mut self, index: u64, time: f64) -> io::Result<()> {
        (**self).dropped(index, time)
    }
    fn event(&mut self, event: &Event) -> io::Result<()> {
        (**self).event(event)
    }
    fn stuck_interval(&mut self, interval: &StuckInterval) -> io::Result<()> {
        (**self).stuck_interval(interval)
    }
    fn end(&mut self, reason: EndReason, counters: &Counters, metrics: &Metrics) -> io::Result<()> {
        (**self).end(reason, counters, metrics)
    }
}

/// Writes the timeline as JSON Lines to a [`Write`] (wrap a file in a
/// [`BufWriter`](std::io::BufWriter)). See the [module docs](self) for the lines.
#[derive(Debug)]
pub struct JsonLinesSink<W: Write + Send> {
    out: W,
    line: String,
}

impl<W: Write + Send> JsonLinesSink<W> {
    /// A sink writing to `out`.
    pub fn new(out: W) -> Self {
        JsonLinesSink {
            out,
            line: String::with_capacity(512),
        }
    }

    /// The writer back.
    pub fn into_inner(self) -> W {
        self.out
    }

    fn emit(&mut self) -> io::Result<()> {
        self.line.push('\n');
        let r = self.out.write_all(self.line.as_bytes());
        self.line.clear();
        r
    }
}

/// `v` as a JSON number (`null` when not finite).
fn num(out: &mut String, v: f64) {
    if v.is_finite() {
        let _ = write!(out, "{v}");
    } else {
        out.push_str("null");
    }
}

fn opt_num(out: &mut String, v: Option<f64>) {
    match v {
        Some(v) => num(out, v),
        None => out.push_str("null"),
    }
}

/// `s` as a JSON string.
fn string(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
}

/// Appends `,"key":` (or `"key":` after `{`).
fn key(out: &mut String, k: &str) {
    if !out.ends_with('{') {
        out.push(',');
    }
    out.push('"');
    out.push_str(k);
    out.push_str("\":");
}

fn field_num(out: &mut String, k: &str, v: f64) {
    key(out, k);
    num(out, v);
}

fn field_opt(out: &mut String, k: &str, v: Option<f64>) {
    key(out, k);
    opt_num(out, v);
}

fn field_int(out: &mut String, k: &str, v: u64) {
    key(out, k);
    let _ = write!(out, "{v}");
}

fn field_bool(out: &mut String, k: &str, v: bool) {
    key(out, k);
    out.push_str(if v { "true" } else { "false" });
}

fn field_str(out: &mut String, k: &str, v: &str) {
    key(out, k);
    string(out, v);
}

fn action_json(out: &mut String, time: f64, a: &Action) {
    out.push('{');
    field_num(out, "time", time);
    field_str(out, "kind", a.kind_name());
    match a {
        Action::Drive { speed } => field_num(out, "speed", f64::from(*speed)),
        Action::GiveUp { deployments } => field_int(out, "deployments", u64::from(*deployments)),
        _ => {}
    }
    if let Some((pose, duration)) = a.pose() {
        field_int(out, "pose", pose as u64);
        field_num(out, "duration_s", duration.as_secs_f64());
    }
    out.push('}');
}

fn counters_json(out: &mut String, c: &Counters) {
    out.push('{');
    field_int(out, "frames", c.frames);
    field_int(out, "frames_judged", c.frames_judged);
    field_int(out, "frames_dropped", c.frames_dropped);
    field_int(out, "frames_overrun", c.frames_overrun);
    key(out, "verdicts");
    out.push('{');
    field_int(out, "moving", c.verdicts.moving);
    field_int(out, "stuck", c.verdicts.stuck);
    field_int(out, "unknown", c.verdicts.unknown);
    out.push('}');
    key(out, "actions");
    let a = &c.actions;
    out.push('{');
    field_int(out, "drive", a.drive);
    field_int(out, "stop_wheels", a.stop_wheels);
    field_int(out, "deploy_legs", a.deploy_legs);
    field_int(out, "gait_step", a.gait_step);
    field_int(out, "retract_legs", a.retract_legs);
    field_int(out, "reset_detector", a.reset_detector);
    field_int(out, "give_up", a.give_up);
    out.push('}');
    field_int(out, "transitions", c.transitions);
    field_int(out, "events", c.events);
    field_int(out, "deployments", c.deployments);
    field_int(out, "stuck_intervals", c.stuck_intervals);
    out.push('}');
}

fn metrics_json(out: &mut String, m: &Metrics) {
    out.push('{');
    field_num(out, "start_x_m", m.start_x);
    field_num(out, "end_x_m", m.end_x);
    field_num(out, "time_s", m.duration_s);
    field_bool(out, "wheels_stopped", m.wheels_stopped);
    field_bool(out, "legs_deployed", m.legs_deployed);
    field_int(out, "deployments", u64::from(m.deployments));
    field_bool(out, "continued_progress", m.continued_progress);
    field_bool(out, "gave_up", m.gave_up);
    field_int(out, "frames", m.frames as u64);
    field_int(out, "stuck_intervals", m.stuck_intervals as u64);
    field_num(out, "truly_stuck_s", m.truly_stuck_s);
    field_opt(out, "detection_latency_mean_s", m.detection_latency_mean_s);
    field_opt(out, "detection_latency_max_s", m.detection_latency_max_s);
    field_int(out, "false_stuck_verdicts", m.false_stuck_verdicts as u64);
    field_int(out, "false_deployments", u64::from(m.false_deployments));
    field_opt(
        out,
        "longest_false_stuck_run_s",
        m.longest_false_stuck_run_s,
    );
    field_int(out, "missed_stuck", m.missed_stuck as u64);
    field_int(out, "unknown_verdicts", m.unknown_verdicts as u64);
    field_num(out, "wheel_odometry_m", m.wheel_odometry_m);
    out.push('}');
}

impl<W: Write + Send> TimelineSink for JsonLinesSink<W> {
    fn frame(&mut self, r: &FrameRecord) -> io::Result<()> {
        let o = &mut self.line;
        o.push('{');
        field_str(o, "type", "frame");
        field_int(o, "index", r.index);
        field_num(o, "time", r.time);
        field_str(o, "mode", r.mode.name());
        field_str(o, "verdict", r.verdict.kind.name());
        field_str(o, "summary", &r.verdict_summary());
        field_num(o, "x", r.truth.x);
        field_num(o, "y", r.truth.y);
        field_num(o, "speed", r.truth.speed);
        field_bool(o, "truly_stuck", r.truth.stuck);
        field_bool(o, "legs_deployed", r.truth.legs_deployed);
        field_int(o, "deployments", u64::from(r.deployments));
        key(o, "actions");
        o.push('[');
        for (i, (t, a)) in r.actions.iter().enumerate() {
            if i > 0 {
                o.push(',');
            }
            action_json(o, *t, a);
        }
        o.push_str("]}");
        self.emit()
    }

    fn dropped(&mut self, index: u64, time: f64) -> io::Result<()> {
        let o = &mut self.line;
        o.push('{');
        field_str(o, "type", "dropped");
        field_int(o, "index", index);
        field_num(o, "time", time);
        o.push('}');
        self.emit()
    }

    fn event(&mut self, e: &Event) -> io::Result<()> {
        let o = &mut self.line;
        o.push('{');
        field_str(o, "type", "event");
        field_num(o, "time", e.time);
        let kind = match e.kind {
            EventKind::Transition(_) => "transition",
            EventKind::FirstTrulyStuck { .. } => "first_truly_stuck",
            EventKind::FirstStuckVerdict { .. } => "first_stuck_verdict",
            EventKind::DetectorReset => "detector_reset",
            EventKind::GaveUp { .. } => "gave_up",
            EventKind::Ended(_) => "ended",
        };
        field_str(o, "kind", kind);
        match e.kind {
            EventKind::Transition(t) => {
                field_str(o, "from", t.from.name());
                field_str(o, "to", t.to.name());
                field_str(o, "cause", &t.cause.to_string());
            }
            EventKind::FirstTrulyStuck { x } | EventKind::FirstStuckVerdict { x } => {
                field_num(o, "x", x);
            }
            EventKind::GaveUp { deployments } => {
                field_int(o, "deployments", u64::from(deployments));
            }
            EventKind::Ended(r) => field_str(o, "reason", &r.to_string()),
            EventKind::DetectorReset => {}
        }
        field_str(o, "text", &e.to_string());
        o.push('}');
        self.emit()
    }

    fn stuck_interval(&mut self, iv: &StuckInterval) -> io::Result<()> {
        let o = &mut self.line;
        o.push('{');
        field_str(o, "type", "stuck_interval");
        field_num(o, "start", iv.start);
        field_opt(o, "end", iv.end);
        field_opt(o, "detected_at", iv.detected_at);
        o.push('}');
        self.emit()
    }

    fn end(&mut self, reason: EndReason, c: &Counters, m: &Metrics) -> io::Result<()> {
        let o = &mut self.line;
        o.push('{');
        field_str(o, "type", "end");
        field_str(o, "reason", &reason.to_string());
        key(o, "counters");
        counters_json(o, c);
        key(o, "metrics");
        metrics_json(o, m);
        o.push('}');
        self.emit()?;
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strings_are_escaped_and_non_finite_numbers_are_null() {
        let mut s = String::new();
        string(&mut s, "a\"b\\c\nd\u{1}é");
        assert_eq!(s, r#""a\"b\\c\nd\u0001é""#);
        let mut s = String::new();
        num(&mut s, f64::NAN);
        s.push(' ');
        num(&mut s, 0.1);
        s.push(' ');
        num(&mut s, -2.0);
        assert_eq!(s, "null 0.1 -2");
    }
}
