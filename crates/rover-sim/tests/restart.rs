//! A run restarted on the same emulators (`ClosedLoop::restart`): the drivers are opened again
//! on the same threads and pseudo-terminals, and the new run is the run a fresh loop makes,
//! also when it records into the old run's timeline (`ClosedLoop::recycle`).

use rover_hal::emulator::ManualClock;
use rover_hal::motor::MotorController;
use rover_hal::motor::roboclaw::{RoboClaw, RoboClawConfig};
use rover_sim::closed_loop::{ClosedLoop, SimConfig, SimRun};
use rover_sim::course::{Course, ZoneKind};
use rover_sim::devices::{EmulatedMotors, EmulatedServos, MOTOR_COMMAND_LOG};
use rover_sim::physics::RoverParams;
use rover_sim::timeline::{Counters, FrameRecord, Retention};
use std::collections::VecDeque;
use std::sync::Arc;

/// A small, fast configuration (120x90 frames at 5 fps) on solid ground, a dune, solid ground.
fn config(seed: u64, duration_s: f64) -> SimConfig {
    let course = Course::from_zones(
        "short-dune",
        &[
            (ZoneKind::Solid, 0.5),
            (ZoneKind::Dune { height: 0.08 }, 0.12),
            (ZoneKind::Solid, 1.5),
        ],
    )
    .unwrap();
    let mut c = SimConfig::new(course);
    c.width = 120;
    c.height = 90;
    c.fps = 5.0;
    c.duration_s = duration_s;
    c.seed = seed;
    c
}

/// The counters without the one that depends on the machine's load (frames over real time).
fn counted(c: &Counters) -> Counters {
    Counters {
        frames_overrun: 0,
        ..*c
    }
}

fn assert_same_run(a: &SimRun, b: &SimRun) {
    assert_eq!(a.metrics, b.metrics);
    assert_eq!(counted(&a.counters), counted(&b.counters));
    assert_eq!(a.end, b.end);
    assert_eq!(a.timeline.frames, b.timeline.frames);
    assert_eq!(a.timeline.events, b.timeline.events);
}

#[test]
fn a_restarted_run_is_the_run_of_a_fresh_loop_on_the_same_emulators() {
    let mut first = ClosedLoop::new(config(1, 30.0)).unwrap();
    for _ in 0..60 {
        first.step_frame().unwrap();
    }
    let ports = (
        first.motors().port_name().to_string(),
        first.servos().port_name().to_string(),
    );
    let bytes_before = first.motors().emulator().stats().bytes_received;
    let (run1, second) = first.restart(config(2, 30.0)).unwrap();
    assert_eq!(run1.counters.frames, 61, "the first run ended where it was");
    // Same threads and pseudo-terminals, devices powered up again.
    assert_eq!(second.motors().port_name(), ports.0);
    assert_eq!(second.servos().port_name(), ports.1);
    assert!(second.motors().emulator().is_connected());
    assert!(second.motors().emulator().stats().bytes_received > bytes_before);
    let log = second
        .motors()
        .emulator()
        .with_model(|m| m.state.commands.clone());
    assert!(
        log.received() < 20,
        "a fresh log: {} commands",
        log.received()
    );
    assert_eq!(
        log.limit(),
        rover_hal::emulator::LogLimit::Latest(MOTOR_COMMAND_LOG)
    );
    let restarted = second.run().unwrap();
    let fresh = ClosedLoop::new(config(2, 30.0)).unwrap().run().unwrap();
    assert!(fresh.metrics.deployments >= 1, "the run reaches the dune");
    assert_same_run(&restarted, &fresh);
}

#[test]
fn restarts_chain_and_each_run_matches_a_fresh_one() {
    let mut cl = ClosedLoop::new(config(3, 8.0)).unwrap();
    for seed in 4..7 {
        while cl.step_frame().unwrap().is_some() {}
        let (_, next) = cl.restart(config(seed, 8.0)).unwrap();
        cl = next;
    }
    let last = cl.run().unwrap();
    let fresh = ClosedLoop::new(config(6, 8.0)).unwrap().run().unwrap();
    assert_same_run(&last, &fresh);
}

#[test]
fn an_invalid_configuration_is_refused_before_the_run_ends() {
    let mut cl = ClosedLoop::new(config(1, 5.0)).unwrap();
    cl.step_frame().unwrap();
    let mut bad = config(2, 5.0);
    bad.fps = 0.0;
    assert!(cl.restart(bad).is_err());
}

#[test]
fn power_cycle_resets_the_devices_and_respawns_a_disconnected_one() {
    let clock = Arc::new(ManualClock::new());
    let params = RoverParams::default();
    let mut motors = EmulatedMotors::spawn(clock.clone(), &params).unwrap();
    let mut servos = EmulatedServos::spawn(clock).unwrap();
    {
        let mut rc = RoboClaw::open(motors.port_name(), 38400, RoboClawConfig::default()).unwrap();
        rc.set_duty(0.5, 0.5).unwrap();
    }
    let port = motors.port_name().to_string();
    motors.power_cycle(&params).unwrap();
    assert_eq!(motors.port_name(), port, "the same pseudo-terminal");
    let state = motors.emulator().with_model(|m| m.state.clone());
    assert!(state.is_stopped());
    assert_eq!(state.commands.received(), 0);
    assert_eq!(motors.encoder_counts(), [0.0; 2]);
    // A driver opens it again and drives.
    {
        let mut rc = RoboClaw::open(motors.port_name(), 38400, RoboClawConfig::default()).unwrap();
        rc.set_duty(0.25, 0.25).unwrap();
        assert_eq!(motors.emulator().with_model(|m| m.state.duty), [8192, 8192]);
    }
    // Unplugged: power cycling brings up a new emulator (on a new pseudo-terminal, which may
    // get the number the old one had).
    motors.emulator_mut().disconnect();
    assert!(!motors.emulator().is_connected());
    motors.power_cycle(&params).unwrap();
    assert!(motors.emulator().is_connected());
    assert_eq!(
        motors.emulator().stats().bytes_received,
        0,
        "a new emulator"
    );
    let mut rc = RoboClaw::open(motors.port_name(), 38400, RoboClawConfig::default()).unwrap();
    rc.set_duty(0.25, 0.25).unwrap();
    // The servo board: every output off again, same pseudo-terminal.
    let sport = servos.port_name().to_string();
    servos.power_cycle().unwrap();
    assert_eq!(servos.port_name(), sport);
    assert!(servos.pulses().iter().all(|p| *p == 0));
}

#[test]
fn a_renewed_twin_renders_and_steps_as_a_fresh_one() {
    use rover_sim::legs::{LegChannel, LegMap};
    use rover_sim::physics::MotorState;
    let legs = || {
        let ch = |channel| LegChannel {
            channel,
            from_us: 1000,
            to_us: 2000,
        };
        LegMap::new(vec![ch(0)], vec![ch(1)]).unwrap()
    };
    use rover_sim::render::{RenderParams, twin_camera};
    use rover_sim::sim::{FixedMotors, FixedServos, Twin, TwinSpec};
    let spec = |w, h, seed| TwinSpec {
        course: config(seed, 1.0).course.with_seed(seed),
        rover: RoverParams::default(),
        camera: twin_camera(w, h).unwrap(),
        render: RenderParams {
            seed,
            ..RenderParams::default()
        },
        legs: legs(),
        dt: 0.01,
        frame_period: 0.1,
    };
    let twin = |w, h, seed| Twin::from_spec(spec(w, h, seed)).unwrap();
    let mut motors = FixedMotors(MotorState::duty(0.4));
    let mut servos = FixedServos::default();
    // Another size, seed and course before: nothing of it is left in the renewed twin.
    let mut renewed = twin(160, 120, 1);
    for _ in 0..25 {
        renewed.step(&mut motors, &mut servos).unwrap();
    }
    renewed.renew(spec(120, 90, 2)).unwrap();
    let mut fresh = twin(120, 90, 2);
    assert_eq!(renewed.frame(), fresh.frame());
    assert_eq!(renewed.frames_rendered(), 1);
    assert_eq!(renewed.now(), fresh.now());
    for _ in 0..30 {
        let a = renewed.step(&mut motors, &mut servos).unwrap();
        let b = fresh.step(&mut motors, &mut servos).unwrap();
        assert_eq!(a, b);
        assert_eq!(renewed.frame(), fresh.frame());
    }
    assert!(fresh.frames_rendered() > 1);
    // `Twin::new` with the same fields builds the same twin.
    let s = spec(120, 90, 2);
    let mut positional = Twin::new(
        s.course,
        s.rover,
        s.camera,
        s.render,
        s.legs,
        s.dt,
        s.frame_period,
    )
    .unwrap();
    let mut fresh = twin(120, 90, 2);
    for _ in 0..30 {
        let a = positional.step(&mut motors, &mut servos).unwrap();
        let b = fresh.step(&mut motors, &mut servos).unwrap();
        assert_eq!(a, b);
        assert_eq!(positional.frame(), fresh.frame());
    }
    // Out of range: refused, by `renew` and `from_spec` alike.
    let bad_render = TwinSpec {
        render: RenderParams {
            contrast: f64::NAN,
            ..RenderParams::default()
        },
        ..spec(120, 90, 3)
    };
    let bad_period = TwinSpec {
        frame_period: 0.001,
        ..spec(120, 90, 3)
    };
    for bad in [bad_render, bad_period] {
        assert!(renewed.renew(bad.clone()).is_err());
        assert!(Twin::from_spec(bad).is_err());
    }
}

/// `config` keeping the latest `frames` frames and `changes` changes.
fn bounded(mut c: SimConfig, frames: usize, changes: usize) -> SimConfig {
    c.retention = Retention::Recent { frames, changes };
    c
}

/// The whole timeline of two runs is the same (frames, changes, events, stuck intervals and
/// the detection snapshot), as are their counters and metrics.
fn assert_same_timeline(a: &SimRun, b: &SimRun) {
    assert_same_run(a, b);
    assert_eq!(a.timeline.recent_changes, b.timeline.recent_changes);
    assert_eq!(a.timeline.stuck_intervals, b.timeline.stuck_intervals);
    assert_eq!(a.timeline.detection, b.timeline.detection);
}

/// Where a deque's records lie: the lowest and highest record addresses.
fn span<T>(d: &VecDeque<T>) -> (usize, usize) {
    let addrs = d.iter().map(|r| r as *const T as usize);
    (addrs.clone().min().unwrap(), addrs.max().unwrap())
}

#[test]
fn a_recycled_timeline_keeps_its_buffers_and_nothing_of_the_old_run() {
    // The old run reaches the dune: frames, changes, events, a stuck interval and the
    // detection snapshot are all there to be left behind.
    let mut cl = ClosedLoop::new(bounded(config(1, 30.0), 16, 4)).unwrap();
    while cl.step_frame().unwrap().is_some() {}
    // The new run ends before the dune: no stall, no snapshot of its own.
    let short = bounded(config(2, 2.0), 16, 4);
    let (old, mut next) = cl.restart(short.clone()).unwrap();
    let t = &old.timeline;
    assert_eq!(t.frames.len(), 16);
    assert!(t.detection.is_some() && !t.stuck_intervals.is_empty());
    assert_eq!(t.events.len(), 4);
    assert!(!t.recent_changes.is_empty());
    let frames_room = t.frames.capacity();
    let (lo, hi) = span(&t.frames);
    let changes_room = t.recent_changes.capacity();
    let events = (t.events.as_ptr(), t.events.capacity());
    let intervals = (t.stuck_intervals.as_ptr(), t.stuck_intervals.capacity());
    let fresh_loop = ClosedLoop::new(short.clone()).unwrap();
    // What the new run has recorded so far (its first frame, its first events) is kept.
    let first = next.timeline().clone();
    assert_eq!(first.frames.len(), 1);
    assert_eq!(&first, fresh_loop.timeline());
    next.recycle(old.timeline);
    let t = next.timeline();
    assert_eq!(t, &first, "the records are the new run's only");
    assert_eq!(t.frames.capacity(), frames_room);
    let size = std::mem::size_of::<FrameRecord>();
    let at = span(&t.frames).0;
    assert!(
        at + size * frames_room > hi && at < lo + size * frames_room,
        "the new frame lies in the old ring"
    );
    assert_eq!(t.recent_changes.capacity(), changes_room);
    assert_eq!((t.events.as_ptr(), t.events.capacity()), events);
    assert_eq!(
        (t.stuck_intervals.as_ptr(), t.stuck_intervals.capacity()),
        intervals
    );
    assert!(t.detection.is_none() && t.stuck_intervals.is_empty());
    assert_eq!(counted(next.counters()), counted(fresh_loop.counters()));
    // To the end, the run is the fresh run: nothing of the old one shows up.
    let recycled = next.run().unwrap();
    let fresh = fresh_loop.run().unwrap();
    assert!(fresh.timeline.detection.is_none() && fresh.counters.stuck_intervals == 0);
    assert_same_timeline(&recycled, &fresh);
    assert_eq!(counted(&recycled.counters), counted(&fresh.counters));
}

#[test]
fn a_recycled_detection_snapshot_is_refilled_with_the_new_runs_stall() {
    let mut cl = ClosedLoop::new(config(1, 30.0)).unwrap();
    while cl.step_frame().unwrap().is_some() {}
    let (old, mut next) = cl.restart(config(2, 30.0)).unwrap();
    let snapshot = old.timeline.detection.as_ref().unwrap();
    let buffers = (
        snapshot.frame.as_raw().as_ptr(),
        snapshot.landmark_mask.as_raw().as_ptr(),
    );
    let before = snapshot.clone();
    next.recycle(old.timeline);
    let recycled = next.run().unwrap();
    let fresh = ClosedLoop::new(config(2, 30.0)).unwrap().run().unwrap();
    let d = recycled.timeline.detection.as_ref().unwrap();
    assert_ne!(
        d, &before,
        "the new run's stall (another seed), not the old one's"
    );
    assert_ne!(d.frame, before.frame);
    assert_eq!(
        (d.frame.as_raw().as_ptr(), d.landmark_mask.as_raw().as_ptr()),
        buffers
    );
    assert_same_timeline(&recycled, &fresh);
}

#[test]
fn a_large_recycled_timeline_is_cut_to_the_new_retention() {
    // Everything of a 30 s run (151 frames) handed to a run that keeps 8 frames and 2 changes.
    let full = ClosedLoop::new(config(1, 30.0)).unwrap().run().unwrap();
    assert!(full.timeline.frames.capacity() > 100);
    let (_, mut next) = ClosedLoop::new(config(3, 1.0))
        .unwrap()
        .restart(bounded(config(2, 30.0), 8, 2))
        .unwrap();
    next.recycle(full.timeline);
    let t = next.timeline();
    assert!(t.frames.capacity() <= 16, "{}", t.frames.capacity());
    assert!(t.events.capacity() <= 8, "{}", t.events.capacity());
    assert!(t.stuck_intervals.capacity() <= 8);
    let recycled = next.run().unwrap();
    let fresh = ClosedLoop::new(bounded(config(2, 30.0), 8, 2))
        .unwrap()
        .run()
        .unwrap();
    assert_same_timeline(&recycled, &fresh);
    // Keeping nothing: a recycled timeline changes nothing either.
    let mut none = config(4, 5.0);
    none.retention = Retention::None;
    let (old, mut next) = ClosedLoop::new(config(1, 5.0))
        .unwrap()
        .restart(none.clone())
        .unwrap();
    next.recycle(old.timeline);
    let recycled = next.run().unwrap();
    assert!(recycled.timeline.frames.is_empty() && recycled.timeline.events.is_empty());
    assert_same_timeline(&recycled, &ClosedLoop::new(none).unwrap().run().unwrap());
}

#[test]
fn chained_restarts_recycling_each_timeline_match_fresh_runs() {
    let keep = |seed, s| bounded(config(seed, s), 32, 8);
    let mut cl = ClosedLoop::new(keep(3, 12.0)).unwrap();
    let mut room = None;
    for seed in 4..8 {
        while cl.step_frame().unwrap().is_some() {}
        let (run, mut next) = cl.restart(keep(seed, 12.0)).unwrap();
        let ring = run.timeline.frames.capacity();
        // From the second restart on, the ring handed back is the one the first run grew.
        assert_eq!(*room.get_or_insert(ring), ring);
        next.recycle(run.timeline);
        cl = next;
    }
    let last = cl.run().unwrap();
    assert_eq!(Some(last.timeline.frames.capacity()), room);
    let fresh = ClosedLoop::new(keep(7, 12.0)).unwrap().run().unwrap();
    assert_same_timeline(&last, &fresh);
}

#[test]
fn a_restart_with_another_gait_walks_that_gait() {
    use rover_hal::gait::BuiltinGait;
    use rover_sim::closed_loop::SimGait;
    let six = || {
        let mut c = config(2, 30.0);
        c.gait = SimGait::Builtin(BuiltinGait::SixLeg);
        c
    };
    let mut cl = ClosedLoop::new(config(1, 5.0)).unwrap();
    while cl.step_frame().unwrap().is_some() {}
    let (old, mut next) = cl.restart(six()).unwrap();
    let name = |g: BuiltinGait| g.load().unwrap().name().to_string();
    assert_eq!(old.gait, name(BuiltinGait::FourLeg));
    assert_eq!(next.gait().name(), name(BuiltinGait::SixLeg));
    assert_ne!(old.gait, next.gait().name());
    next.recycle(old.timeline);
    let restarted = next.run().unwrap();
    let fresh = ClosedLoop::new(six()).unwrap().run().unwrap();
    assert!(fresh.metrics.deployments >= 1, "the legs walk");
    assert_eq!(restarted.gait, fresh.gait);
    assert_same_timeline(&restarted, &fresh);
}
