//! What the emulator tests share, whatever the protocol: a driver opened on an emulator behind a
//! real pseudo-terminal on a manual clock, bounded waits on the emulated device, the checks of a
//! bounded command log, and the servo controllers' test configuration and fault steps.
//!
//! Each test binary uses a part of it.
#![allow(dead_code)]

use rover_hal::emulator::maestro::MaestroModel;
use rover_hal::emulator::roboclaw::RoboClawModel;
use rover_hal::emulator::sabertooth::SabertoothModel;
use rover_hal::emulator::ssc32::Ssc32Model;
use rover_hal::emulator::{CommandLog, DeviceModel, Emulator, Fault, LogLimit, ManualClock};
use rover_hal::limits::{ChannelLimits, ServoLimits};
use rover_hal::servo::{ServoController, ServoTarget};
use rover_hal::transport::{RequestPolicy, Retry};
use rover_hal::{Error, Result, motor, servo};
use std::fmt::Debug;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// An emulator of model `M` on a manual clock, the clock, and a driver `D` on its port.
pub type Rig<M, D> = (Emulator<M>, Arc<ManualClock>, D);

/// Spawns `model` behind a pseudo-terminal on a fresh manual clock and opens a driver on its
/// port with `open`.
pub fn on_manual_clock<M: DeviceModel, D>(
    model: M,
    open: impl FnOnce(&str) -> Result<D>,
) -> Rig<M, D> {
    let clock = Arc::new(ManualClock::new());
    let emu = Emulator::spawn_with_clock(model, clock.clone()).expect("spawn the emulator");
    let drv = open(emu.port_name()).expect("open the driver on the emulator's port");
    (emu, clock, drv)
}

/// Polls the emulated device every millisecond until `done` holds, for at most `within`:
/// whether it held (for commands that get no reply, or whose effect is timed in wall time).
pub fn wait_until<M: DeviceModel>(
    emu: &Emulator<M>,
    within: Duration,
    mut done: impl FnMut(&mut M) -> bool,
) -> bool {
    let t0 = Instant::now();
    loop {
        if emu.with_model(&mut done) {
            return true;
        }
        if t0.elapsed() >= within {
            return false;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

// ------------------------------------------------------------------ command logs

/// A device model that logs the commands it takes in.
pub trait Logged: DeviceModel {
    /// One logged command.
    type Command: Clone + PartialEq + Debug;
    /// The model's command log.
    fn log(&self) -> &CommandLog<Self::Command>;
    /// The same model with its log keeping at most `limit` commands.
    fn with_log_limit(self, limit: LogLimit) -> Self;
}

/// Implements [`Logged`] for `$model`, whose log of `$command`s is `$log` (`$m` is the model).
macro_rules! logged {
    ($model:ty, $command:ty, $m:ident => $log:expr) => {
        impl Logged for $model {
            type Command = $command;
            fn log(&self) -> &CommandLog<$command> {
                let $m = self;
                $log
            }
            fn with_log_limit(self, limit: LogLimit) -> Self {
                <$model>::with_log_limit(self, limit)
            }
        }
    };
}

logged!(MaestroModel, servo::maestro::MaestroCommand, m => m.history());
logged!(Ssc32Model, servo::ssc32::Ssc32Command, m => m.history());
logged!(RoboClawModel, motor::roboclaw::Command, m => &m.state.commands);
logged!(SabertoothModel, motor::sabertooth::Command, m => &m.state.commands);

/// A copy of the emulated device's command log.
pub fn log_of<M: Logged>(emu: &Emulator<M>) -> CommandLog<M::Command> {
    emu.with_model(|m| m.log().clone())
}

/// Waits (at most 2 s) until the device has taken in `received` commands since it was spawned,
/// then checks that its log, bounded to `newest.len()`, holds exactly `newest`, oldest first,
/// and counts every other command as dropped. Gives the log.
pub fn assert_log_keeps_newest<M: Logged>(
    emu: &Emulator<M>,
    received: u64,
    newest: &[M::Command],
) -> CommandLog<M::Command> {
    let taken_in = wait_until(emu, Duration::from_secs(2), |m| {
        m.log().received() >= received
    });
    assert!(taken_in, "the device never took in {received} commands");
    let log = log_of(emu);
    let kept = newest.len();
    assert_eq!(log.limit(), LogLimit::Latest(kept));
    assert_eq!(log.received(), received);
    assert_eq!(log.len(), kept);
    assert_eq!(log.dropped(), received - kept as u64);
    assert_eq!(log.to_vec(), newest, "the newest {kept}, oldest first");
    log
}

// ------------------------------------------------------------------ servo controllers

/// The servo controllers' line speed in these tests.
pub const SERVO_BAUD: u32 = 115_200;

/// The servo drivers' request policy in these tests: three attempts of 250 ms each.
pub const SERVO_POLICY: RequestPolicy = RequestPolicy {
    deadline: Duration::from_millis(250),
    retries: 2,
    resync_quiet: Duration::from_millis(5),
};

/// Channels 0-15, each at 600-2400 us.
pub fn servo_limits() -> ServoLimits {
    ServoLimits::uniform(16, ChannelLimits::new(600, 2400).unwrap()).unwrap()
}

/// A target on each of channels 0-15, at `pulse(channel)` us.
pub fn pose(pulse: impl Fn(u8) -> u16) -> Vec<ServoTarget> {
    (0..16)
        .map(|channel| ServoTarget {
            channel,
            pulse_us: pulse(channel),
        })
        .collect()
}

/// The servo tests' home pose: every channel centred at 1500 us.
pub fn home16() -> Vec<ServoTarget> {
    pose(|_| 1500)
}

/// Checks that each of `targets` stands halfway from the home pose (1500 us) to its target in
/// `pulses` (indexed by channel), within `tolerance` us.
pub fn assert_halfway_from_home(pulses: &[u16], targets: &[ServoTarget], tolerance: u16) {
    for t in targets {
        let expected = (1500 + t.pulse_us) / 2;
        let got = pulses[usize::from(t.channel)];
        assert!(
            got.abs_diff(expected) <= tolerance,
            "channel {}: {got} us at half time, expected {expected}",
            t.channel
        );
    }
}

/// The longest a request may take through all its retries under `policy`, plus 500 ms for a
/// loaded machine.
pub fn retries_bound(policy: &RequestPolicy) -> Duration {
    policy.worst_case(Retry::Allowed) + Duration::from_millis(500)
}

/// Checks that `request` fails with a timeout after every attempt `policy` allows (one and its
/// retries), within [`retries_bound`].
pub fn assert_times_out_within_the_bound<T: Debug>(
    policy: &RequestPolicy,
    request: impl FnOnce() -> Result<T>,
) {
    let t0 = Instant::now();
    let e = request().unwrap_err();
    let attempts = policy.retries + 1;
    assert!(
        matches!(e, Error::Timeout { attempts: a, .. } if a == attempts),
        "expected a timeout after {attempts} attempts, got {e}"
    );
    assert!(t0.elapsed() <= retries_bound(policy), "{:?}", t0.elapsed());
}

/// Replaces the reply to every attempt of the next request under [`SERVO_POLICY`] with `bytes`.
pub fn garbage_on_every_attempt<M: DeviceModel>(emu: &Emulator<M>, bytes: &[u8]) {
    for _ in 0..=SERVO_POLICY.retries {
        emu.inject(Fault::Garbage(bytes.to_vec()));
    }
}

/// Runs `op` up to three times and gives its first error, or `Ok` if it never failed: after the
/// line is cut, the kernel's buffer may still take the first write.
pub fn first_error_of_three(mut op: impl FnMut() -> Result<()>) -> Result<()> {
    for _ in 0..3 {
        op()?;
    }
    Ok(())
}

/// Moves to `targets` over `duration`, checks that is-moving is true at once, then polls it every
/// 10 ms until it is false (the move must end within 5 s): the wall time the move took.
pub fn timed_move_on_the_wall_clock(
    drv: &mut impl ServoController,
    targets: &[ServoTarget],
    duration: Duration,
) -> Result<Duration> {
    let t0 = Instant::now();
    drv.group_move(targets, duration)?;
    assert!(drv.is_moving()?);
    while drv.is_moving()? {
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the move never ended"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(t0.elapsed())
}

/// Checks that `model` logs the latest `default_limit` commands, then spawns it with a log of the
/// latest 10 on a manual clock, opens a driver with `open`, sends `default_limit + 50` position
/// queries, one channel of 0-15 after another (each is answered, so each has been taken in when
/// it returns), and checks that the log holds the last 10 queries, `query(channel)` each. Gives
/// the emulator, the driver and the log.
pub fn servo_log_keeps_the_last_ten_queries<M: Logged, D: ServoController>(
    model: M,
    default_limit: usize,
    open: impl FnOnce(&str) -> Result<D>,
    query: impl Fn(u8) -> M::Command,
) -> Result<(Emulator<M>, D, CommandLog<M::Command>)> {
    assert_eq!(model.log().limit(), LogLimit::Latest(default_limit));
    let (emu, _clock, mut drv) = on_manual_clock(model.with_log_limit(LogLimit::Latest(10)), open);
    let n = default_limit as u64 + 50;
    let channel = |i: u64| (i % 16) as u8;
    let before = log_of(&emu).received();
    for i in 0..n {
        drv.positions(&[channel(i)])?;
    }
    let newest: Vec<M::Command> = (n - 10..n).map(|i| query(channel(i))).collect();
    let log = assert_log_keeps_newest(&emu, before + n, &newest);
    Ok((emu, drv, log))
}

/// Sends `2 * bound + 7` is-moving queries and checks that the log, bounded to `bound`, is full
/// and counts the rest as dropped. Gives the log.
pub fn servo_log_stays_within<M: Logged>(
    emu: &Emulator<M>,
    drv: &mut impl ServoController,
    bound: usize,
) -> Result<CommandLog<M::Command>> {
    let n = bound as u64 * 2 + 7;
    for _ in 0..n {
        drv.is_moving()?;
    }
    let log = log_of(emu);
    assert_eq!(log.len(), bound);
    assert_eq!(log.dropped(), log.received() - bound as u64);
    assert!(log.received() >= n);
    Ok(log)
}
