//! Stop latency of the two watchdogs when a driver's sending thread stops (is paused) while the
//! motors run: the device's own serial timeout (command 14, RoboClaw and Sabertooth, in the
//! emulators, on the wall clock) and the host watchdog ([`rover_hal::watchdog`], polled by its
//! own thread), each with the other disabled.
//!
//! The latency is the time from the last motion command the device received to the moment the
//! emulator's motors are seen stopped (polled every 1 ms), both on the emulator's clock; its median over a few runs is written as Markdown to
//! `$WHEELLEG_REPORT_DIR/watchdog-latency-<n>.md` (default: cargo's temporary directory for
//! integration tests) for `docs/reliability.md`. Only generous bounds are asserted: never
//! before the timeout, the median at most 200 ms after it, no run more than 2 s after it.

use rover_hal::emulator::roboclaw::RoboClawModel;
use rover_hal::emulator::sabertooth::SabertoothModel;
use rover_hal::emulator::{DeviceModel, Emulator};
use rover_hal::motor::MotorController;
use rover_hal::motor::roboclaw::{RoboClaw, RoboClawConfig};
use rover_hal::motor::sabertooth::{Sabertooth, SabertoothConfig};
use rover_hal::transport::RequestPolicy;
use rover_hal::watchdog::{Watchdog, spawn_watchdog};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The watchdog timeout under test (the device's is set in units of 100 ms).
const TIMEOUT: Duration = Duration::from_millis(300);
/// How far past the timeout a stop may come.
const SLACK: Duration = Duration::from_millis(200);
/// A single run later than this past the timeout counts as a hang.
const HUNG: Duration = Duration::from_secs(2);
/// Commands are sent this often while the thread runs.
const COMMAND_PERIOD: Duration = Duration::from_millis(20);
/// The host watchdog thread's polling period.
const WATCHDOG_PERIOD: Duration = Duration::from_millis(10);
const RUNS: usize = 5;

const POLICY: RequestPolicy = RequestPolicy {
    deadline: Duration::from_millis(100),
    retries: 2,
    resync_quiet: Duration::from_millis(10),
};

/// What the latency is read from, on the emulator's clock: (motors stopped, time of the last
/// valid packet while every motor still runs, now).
type Probe<'a> = Box<dyn Fn() -> (bool, Option<Duration>, Duration) + 'a>;

/// Drives `ctl` from a thread of its own, pauses that thread, and returns the time from the
/// last motion command the device received until its motors are stopped, both on the
/// emulator's clock (so that a sending thread descheduled after its command does not skew it).
fn one_run<M: MotorController + Send + 'static>(
    ctl: Arc<Mutex<M>>,
    probe: Probe<'_>,
) -> Option<Duration> {
    let pause = Arc::new(AtomicBool::new(false));
    let sender = {
        let (ctl, pause) = (Arc::clone(&ctl), Arc::clone(&pause));
        std::thread::spawn(move || {
            while !pause.load(Ordering::SeqCst) {
                let _ = ctl.lock().unwrap().set_duty(0.4, 0.4);
                std::thread::sleep(COMMAND_PERIOD);
            }
        })
    };
    // Drive for a while, then the thread pauses (it sends nothing more).
    std::thread::sleep(Duration::from_millis(250));
    let t0 = Instant::now();
    while probe().0 {
        assert!(
            t0.elapsed() < Duration::from_secs(1),
            "the motors never ran"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    pause.store(true, Ordering::SeqCst);
    sender.join().unwrap();
    let t0 = Instant::now();
    let mut last_motion = None;
    loop {
        let (stopped, last_valid, now) = probe();
        if stopped {
            // Stopped already when the thread paused: a starved sender let the timeout pass
            // while driving. The run measures nothing; the caller repeats it.
            return last_motion.map(|last| now.saturating_sub(last));
        }
        // A stop of one motor at a time (the Sabertooth takes a packet per motor) must not
        // count as the last motion command: the probes give no time once a motor is stopped.
        if last_valid.is_some() {
            last_motion = last_valid;
        }
        assert!(
            t0.elapsed() < TIMEOUT + HUNG,
            "the motors were never stopped"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn roboclaw_config(device_timeout: Duration) -> RoboClawConfig {
    RoboClawConfig {
        policy: POLICY,
        serial_timeout: device_timeout,
        ..RoboClawConfig::default()
    }
}

fn sabertooth_config(device_timeout: Duration) -> SabertoothConfig {
    SabertoothConfig {
        serial_timeout: device_timeout,
        ..SabertoothConfig::default()
    }
}

fn probe<M: DeviceModel>(emu: &Emulator<M>, f: fn(&M) -> (bool, Option<Duration>)) -> Probe<'_> {
    Box::new(move || {
        let now = emu.clock().now();
        let (stopped, last) = emu.with_model(|m| f(m));
        (stopped, last, now)
    })
}

#[derive(Debug, Clone, Copy)]
enum Guard {
    Device,
    Host,
}

impl Guard {
    fn name(self) -> &'static str {
        match self {
            Guard::Device => "the device's serial timeout (command 14)",
            Guard::Host => "the host watchdog (thread polling every 10 ms)",
        }
    }
}

/// Device timeout armed and no host watchdog, or the host watchdog and the device's timeout
/// disabled.
fn device_timeout(guard: Guard) -> Duration {
    match guard {
        Guard::Device => TIMEOUT,
        Guard::Host => Duration::ZERO,
    }
}

fn latency<M, D>(
    guard: Guard,
    model: fn() -> M,
    open: fn(&str, Duration) -> D,
    stopped: fn(&M) -> (bool, Option<Duration>),
) -> Vec<Duration>
where
    M: DeviceModel,
    D: MotorController + Send + 'static,
{
    // The four tests take turns: they measure timing on a shared 2-core machine.
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let mut runs = Vec::new();
    let mut attempts = 0;
    while runs.len() < RUNS {
        attempts += 1;
        assert!(
            attempts <= 3 * RUNS,
            "too many runs spoiled by a starved sender"
        );
        let emu = Emulator::spawn(model()).unwrap();
        let drv = open(emu.port_name(), device_timeout(guard));
        let is_stopped = probe(&emu, stopped);
        let run = match guard {
            Guard::Device => one_run(Arc::new(Mutex::new(drv)), is_stopped),
            Guard::Host => {
                let wd = Arc::new(Mutex::new(Watchdog::with_wall_clock(drv, TIMEOUT)));
                let thread = spawn_watchdog(Arc::clone(&wd), WATCHDOG_PERIOD).unwrap();
                let l = one_run(wd, is_stopped);
                thread.stop();
                l
            }
        };
        runs.extend(run);
    }
    runs
}

static TURN: Mutex<()> = Mutex::new(());

fn ms(d: Duration) -> String {
    format!("{:.0} ms", d.as_secs_f64() * 1000.0)
}

fn report(order: u32, device: &str, guard: Guard, mut runs: Vec<Duration>) {
    runs.sort();
    // Never early; the median within the slack; no single run hung (a loaded machine may
    // delay one run's threads, which the table's maximum shows).
    for l in &runs {
        assert!(*l >= TIMEOUT, "{device}: stopped before the timeout: {l:?}");
        assert!(
            *l <= TIMEOUT + HUNG,
            "{device}: stopped {l:?} after the last command"
        );
    }
    let median = runs[runs.len() / 2];
    assert!(
        median <= TIMEOUT + SLACK,
        "{device}: median stop latency {median:?} ({runs:?})"
    );
    let row = format!(
        "| {device} | {} | {} | {} | {} | {} | {} |\n",
        guard.name(),
        ms(TIMEOUT),
        ms(median),
        ms(runs[0]),
        ms(runs[runs.len() - 1]),
        runs.len()
    );
    let dir = std::env::var_os("WHEELLEG_REPORT_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_TARGET_TMPDIR")));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(format!("watchdog-latency-{order}.md")), row).unwrap();
}

fn open_roboclaw(port: &str, t: Duration) -> RoboClaw<serialport::TTYPort> {
    RoboClaw::open(port, 38400, roboclaw_config(t)).unwrap()
}

fn open_sabertooth(port: &str, t: Duration) -> Sabertooth<serialport::TTYPort> {
    Sabertooth::open(port, 9600, sabertooth_config(t)).unwrap()
}

fn roboclaw_model() -> RoboClawModel {
    RoboClawModel::new(0x80)
}

fn sabertooth_model() -> SabertoothModel {
    SabertoothModel::new(128)
}

/// (Both motors stopped, the last valid packet's time: one command stops both.)
fn roboclaw_stopped(m: &RoboClawModel) -> (bool, Option<Duration>) {
    (m.state.is_stopped(), m.state.last_valid_packet)
}

/// (Both motors stopped, the last valid packet's time while neither is: the host watchdog's
/// stop is two packets, and the first must not pass for a motion command.)
fn sabertooth_stopped(m: &SabertoothModel) -> (bool, Option<Duration>) {
    let running = m.state.motor.iter().all(|d| *d != 0);
    let last = m.state.last_valid_packet.filter(|_| running);
    (m.state.is_stopped(), last)
}

#[test]
fn roboclaw_stops_itself_when_commands_stop() {
    let runs = latency(
        Guard::Device,
        roboclaw_model,
        open_roboclaw,
        roboclaw_stopped,
    );
    report(1, "RoboClaw", Guard::Device, runs);
}

#[test]
fn sabertooth_stops_itself_when_commands_stop() {
    let runs = latency(
        Guard::Device,
        sabertooth_model,
        open_sabertooth,
        sabertooth_stopped,
    );
    report(2, "Sabertooth", Guard::Device, runs);
}

#[test]
fn host_watchdog_stops_the_roboclaw() {
    let runs = latency(Guard::Host, roboclaw_model, open_roboclaw, roboclaw_stopped);
    report(3, "RoboClaw", Guard::Host, runs);
}

#[test]
fn host_watchdog_stops_the_sabertooth() {
    let runs = latency(
        Guard::Host,
        sabertooth_model,
        open_sabertooth,
        sabertooth_stopped,
    );
    report(4, "Sabertooth", Guard::Host, runs);
}
