//! A host-side motor watchdog: stops the motors when no motion command has come for a
//! configurable time, and after a fault (disconnect, repeated timeouts) keeps commanding a stop
//! until the port takes it.
//!
//! [`Watchdog`] wraps any [`MotorController`] and is one itself: every motion command is
//! timestamped on the watchdog's [`Clock`](crate::emulator::Clock), and [`Watchdog::poll`] (called from the control loop,
//! or by [`spawn_watchdog`] in a thread of its own) stops the motors once the timeout has passed.
//! Time comes from the clock the caller supplies (a [`WallClock`] on a rover, a
//! [`ManualClock`](crate::emulator::ManualClock) in tests and the twin).
//!
//! ```
//! use rover_hal::emulator::ManualClock;
//! use rover_hal::motor::{MotorController, WheelPair};
//! use rover_hal::watchdog::{Watchdog, WatchdogStatus};
//! use std::sync::Arc;
//! use std::time::Duration;
//!
//! /// A motor controller that only remembers its duty.
//! #[derive(Default)]
//! struct Remember { duty: (f32, f32) }
//! impl MotorController for Remember {
//!     fn set_duty(&mut self, l: f32, r: f32) -> rover_hal::Result<()> { self.duty = (l, r); Ok(()) }
//!     fn set_speed(&mut self, _: i32, _: i32) -> rover_hal::Result<()> { Ok(()) }
//!     fn stop(&mut self) -> rover_hal::Result<()> { self.duty = (0.0, 0.0); Ok(()) }
//!     fn encoders(&mut self) -> rover_hal::Result<WheelPair<i64>> { Ok(WheelPair::default()) }
//!     fn speeds(&mut self) -> rover_hal::Result<WheelPair<i32>> { Ok(WheelPair::default()) }
//!     fn battery_volts(&mut self) -> rover_hal::Result<f32> { Ok(12.0) }
//! }
//!
//! let clock = Arc::new(ManualClock::new());
//! let mut wd = Watchdog::new(Remember::default(), Duration::from_millis(500), clock.clone());
//! wd.set_duty(0.5, 0.5)?;
//! clock.advance(Duration::from_millis(400));
//! assert!(matches!(wd.poll(), WatchdogStatus::Armed { .. }));
//! clock.advance(Duration::from_millis(100));
//! assert_eq!(wd.poll(), WatchdogStatus::Stopped);
//! assert_eq!(wd.inner().duty, (0.0, 0.0));
//! # Ok::<(), rover_hal::Error>(())
//! ```

use crate::emulator::{SharedClock, WallClock};
use crate::motor::{MotorController, WheelPair};
use crate::{Error, Result};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

/// What [`Watchdog::poll`] found and did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WatchdogStatus {
    /// The motors are stopped (or were never started): nothing to watch.
    Idle,
    /// The motors run; they are stopped unless a motion command comes within `remaining`.
    Armed {
        /// Time left before the stop.
        remaining: Duration,
    },
    /// This poll commanded the stop, and the controller took it.
    Stopped,
    /// A stop is needed (timeout or earlier fault) but the controller refused it; the next poll
    /// tries again. The error in words.
    StopFailed(String),
}

/// A [`MotorController`] wrapper that stops the motors when motion commands stop coming.
pub struct Watchdog<M: MotorController> {
    inner: M,
    timeout: Duration,
    clock: SharedClock,
    last_motion: Option<Duration>,
    running: bool,
    stop_pending: bool,
    trips: u32,
}

impl<M: MotorController> std::fmt::Debug for Watchdog<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Watchdog")
            .field("timeout", &self.timeout)
            .field("last_motion", &self.last_motion)
            .field("running", &self.running)
            .field("stop_pending", &self.stop_pending)
            .field("trips", &self.trips)
            .finish_non_exhaustive()
    }
}

impl<M: MotorController> Watchdog<M> {
    /// Watches `inner`: motors are stopped `timeout` after the last motion command, on `clock`.
    pub fn new(inner: M, timeout: Duration, clock: SharedClock) -> Self {
        Watchdog {
            inner,
            timeout,
            clock,
            last_motion: None,
            running: false,
            stop_pending: false,
            trips: 0,
        }
    }

    /// Like [`Watchdog::new`] on a [`WallClock`].
    pub fn with_wall_clock(inner: M, timeout: Duration) -> Self {
        Self::new(inner, timeout, Arc::new(WallClock::new()))
    }

    /// The timeout.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// Changes the timeout.
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &M {
        &self.inner
    }

    /// The wrapped controller, mutably (commands sent through it are not timestamped).
    pub fn inner_mut(&mut self) -> &mut M {
        &mut self.inner
    }

    /// Gives the controller back (without stopping it).
    pub fn into_inner(self) -> M {
        self.inner
    }

    /// How many times the watchdog has stopped the motors (timeouts and faults).
    pub fn trips(&self) -> u32 {
        self.trips
    }

    /// Whether a stop is owed to the motors (after a fault, or a refused stop).
    pub fn stop_pending(&self) -> bool {
        self.stop_pending
    }

    /// Checks the timeout at the clock's time: see [`Watchdog::poll_at`].
    pub fn poll(&mut self) -> WatchdogStatus {
        let now = self.clock.now();
        self.poll_at(now)
    }

    /// Checks the timeout at `now` (on the watchdog's clock's scale): stops the motors when the
    /// last motion command is `timeout` old, or when a stop is owed after a fault.
    pub fn poll_at(&mut self, now: Duration) -> WatchdogStatus {
        if !self.stop_pending && self.running {
            let since = now.saturating_sub(self.last_motion.unwrap_or(now));
            if since < self.timeout {
                return WatchdogStatus::Armed {
                    remaining: self.timeout - since,
                };
            }
            self.stop_pending = true;
            self.trips += 1;
        }
        if !self.stop_pending {
            return WatchdogStatus::Idle;
        }
        match self.inner.stop() {
            Ok(()) => {
                self.stop_pending = false;
                self.running = false;
                WatchdogStatus::Stopped
            }
            Err(e) => WatchdogStatus::StopFailed(e.to_string()),
        }
    }

    /// Records the outcome of a motion command.
    fn motion(&mut self, result: Result<()>, moving: bool) -> Result<()> {
        match &result {
            Ok(()) => {
                self.last_motion = Some(self.clock.now());
                self.running = moving;
            }
            Err(e) if is_fault(e) => {
                // The motors may still run on their last command: owe them a stop, and try it
                // at once in case the port still takes writes.
                self.running = true;
                if !self.stop_pending {
                    self.trips += 1;
                }
                self.stop_pending = self.inner.stop().is_err();
                if !self.stop_pending {
                    self.running = false;
                }
            }
            Err(_) => {}
        }
        result
    }
}

/// Errors after which the motors' state is unknown: the port or the device failed.
fn is_fault(e: &Error) -> bool {
    matches!(
        e,
        Error::Timeout { .. }
            | Error::Disconnected { .. }
            | Error::Io { .. }
            | Error::NoAck { .. }
            | Error::Checksum { .. }
            | Error::BadReply { .. }
    )
}

impl<M: MotorController> MotorController for Watchdog<M> {
    fn set_duty(&mut self, left: f32, right: f32) -> Result<()> {
        let r = self.inner.set_duty(left, right);
        self.motion(r, left != 0.0 || right != 0.0)
    }

    fn set_speed(&mut self, left: i32, right: i32) -> Result<()> {
        let r = self.inner.set_speed(left, right);
        self.motion(r, left != 0 || right != 0)
    }

    fn stop(&mut self) -> Result<()> {
        let r = self.inner.stop();
        match &r {
            Ok(()) => {
                self.stop_pending = false;
                self.running = false;
            }
            Err(_) => self.stop_pending = true,
        }
        r
    }

    fn encoders(&mut self) -> Result<WheelPair<i64>> {
        self.inner.encoders()
    }

    fn speeds(&mut self) -> Result<WheelPair<i32>> {
        self.inner.speeds()
    }

    fn battery_volts(&mut self) -> Result<f32> {
        self.inner.battery_volts()
    }
}

/// A background thread polling a shared [`Watchdog`]; dropping it (or [`WatchdogThread::stop`])
/// ends the thread.
#[derive(Debug)]
pub struct WatchdogThread {
    quit: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl WatchdogThread {
    /// Ends the thread and waits for it.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for WatchdogThread {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Polls `watchdog` every `period` in a thread of its own (for real hardware, where the control
/// loop may hang). Command the motors through the same `Arc<Mutex<_>>`.
pub fn spawn_watchdog<M>(
    watchdog: Arc<Mutex<Watchdog<M>>>,
    period: Duration,
) -> Result<WatchdogThread>
where
    M: MotorController + Send + 'static,
{
    let quit = Arc::new(AtomicBool::new(false));
    let q = Arc::clone(&quit);
    let thread = std::thread::Builder::new()
        .name("motor watchdog".into())
        .spawn(move || {
            while !q.load(Ordering::SeqCst) {
                {
                    let mut wd = watchdog.lock().unwrap_or_else(PoisonError::into_inner);
                    let _ = wd.poll();
                }
                std::thread::sleep(period);
            }
        })
        .map_err(|e| Error::Io {
            device: "motor watchdog".into(),
            port: "-".into(),
            command: "spawn watchdog thread".into(),
            source: e,
        })?;
    Ok(WatchdogThread {
        quit,
        thread: Some(thread),
    })
}
