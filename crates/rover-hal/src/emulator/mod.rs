//! Device emulators: a device model answers on the master side of a pseudo-terminal pair
//! (`serialport::TTYPort::pair()`) in a thread of its own, and the driver opens the slave by its
//! path exactly like a real device.
//!
//! - A [`DeviceModel`] is the device's logic, sans-io: it is fed the bytes that arrived and
//!   returns its replies; it advances its state (encoders, serial-timeout watchdog) with the
//!   emulator's [`Clock`].
//! - [`Emulator::spawn`] starts the thread and returns the handle: the slave's path
//!   ([`Emulator::port_name`]), the device state ([`Emulator::with_model`]), fault injection
//!   ([`Emulator::inject`]) and statistics ([`Emulator::stats`]).
//! - A [`Fault`] plan changes the next replies on the wire (dropped, corrupted, late, garbage,
//!   partial) or unplugs the device ([`Fault::Disconnect`]: the master is closed, and the driver
//!   sees a broken pipe, as with a pulled USB adapter). Faults are applied in the order injected.
//! - Dropping the handle ends the thread (every read on the master has a 1 ms timeout, so it
//!   never stays blocked).
//! - Every model logs the commands it received in a [`CommandLog`]: bounded (by default the
//!   latest [`DEFAULT_LOG_LIMIT`] for the motor controllers, [`ssc32::HISTORY`] and
//!   [`maestro::HISTORY`] for the servo controllers), so that an emulator left running for
//!   hours keeps its memory; the log counts what it dropped ([`CommandLog::dropped`]).
//!   [`LogLimit::Unbounded`] keeps every command, for short tests.
//!
//! ```
//! use rover_hal::emulator::{DeviceModel, Emulator, ModelContext};
//! use std::io::{Read, Write};
//! use std::time::Duration;
//!
//! /// A toy device that answers every byte with its complement.
//! #[derive(Default)]
//! struct Inverter { seen: usize }
//! impl DeviceModel for Inverter {
//!     fn name(&self) -> String { "inverter".into() }
//!     fn on_bytes(&mut self, bytes: &[u8], _ctx: &ModelContext, replies: &mut Vec<Vec<u8>>) {
//!         self.seen += bytes.len();
//!         replies.extend(bytes.iter().map(|b| vec![!b]));
//!     }
//!     fn advance(&mut self, _now: Duration) {}
//!     fn on_disconnect(&mut self, _now: Duration) {}
//! }
//!
//! let emu = Emulator::spawn(Inverter::default())?;
//! let mut port = serialport::new(emu.port_name(), 9600)
//!     .timeout(Duration::from_millis(500))
//!     .open_native()
//!     .map_err(std::io::Error::from)?;
//! port.write_all(&[0x0F])?;
//! let mut reply = [0u8; 1];
//! port.read_exact(&mut reply)?;
//! assert_eq!(reply, [0xF0]);
//! assert_eq!(emu.with_model(|m| m.seen), 1);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod maestro;
pub mod roboclaw;
pub mod sabertooth;
pub mod ssc32;

use crate::{Error, Result};
use serialport::{SerialPort, TTYPort};
use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Commands a motor controller model ([`roboclaw::RoboClawModel`],
/// [`sabertooth::SabertoothModel`]) keeps in its [`CommandLog`] by default: the latest 1,024
/// (`LogLimit::default()`).
pub const DEFAULT_LOG_LIMIT: usize = 1024;

/// How many commands a [`CommandLog`] keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LogLimit {
    /// The latest this many; older ones are dropped and counted ([`CommandLog::dropped`]).
    /// `Latest(0)` keeps none and counts every command.
    Latest(usize),
    /// Every command: for short tests that check each one (the memory grows with every
    /// command, without end).
    Unbounded,
}

impl Default for LogLimit {
    /// [`LogLimit::Latest`]`(`[`DEFAULT_LOG_LIMIT`]`)`.
    fn default() -> Self {
        LogLimit::Latest(DEFAULT_LOG_LIMIT)
    }
}

/// Entries a bounded [`CommandLog`] allocates room for when it is made: its limit, up to this.
pub const LOG_PREALLOCATED_MAX: usize = 4096;

/// The commands a device model received, oldest first, bounded by a [`LogLimit`]: once full, a
/// new command drops the oldest, and the log counts the commands it dropped, so that a test
/// reading it can tell it has been trimmed. A bounded log allocates room for its limit (up to
/// [`LOG_PREALLOCATED_MAX`] entries) when it is made, in the thread that makes it, so that its
/// memory does not grow as it fills.
///
/// ```
/// use rover_hal::emulator::{CommandLog, LogLimit};
///
/// let mut log = CommandLog::new(LogLimit::Latest(3));
/// for c in 1..=5 {
///     log.push(c);
/// }
/// assert_eq!(log.to_vec(), [3, 4, 5]); // the newest are kept
/// assert_eq!((log.dropped(), log.received()), (2, 5));
///
/// log.set_limit(LogLimit::Unbounded);
/// log.push(6);
/// assert_eq!(log.len(), 4);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CommandLog<T> {
    entries: VecDeque<T>,
    limit: LogLimit,
    dropped: u64,
}

impl<T> Default for CommandLog<T> {
    /// An empty log with the default limit ([`DEFAULT_LOG_LIMIT`]).
    fn default() -> Self {
        Self::new(LogLimit::default())
    }
}

impl<T> CommandLog<T> {
    /// An empty log keeping at most `limit` commands.
    pub fn new(limit: LogLimit) -> Self {
        CommandLog {
            entries: VecDeque::with_capacity(Self::room(limit)),
            limit,
            dropped: 0,
        }
    }

    /// Entries allocated up front for `limit`.
    fn room(limit: LogLimit) -> usize {
        match limit {
            LogLimit::Latest(n) => n.min(LOG_PREALLOCATED_MAX),
            LogLimit::Unbounded => 0,
        }
    }

    /// The limit.
    pub fn limit(&self) -> LogLimit {
        self.limit
    }

    /// Changes the limit; a smaller one drops the oldest commands at once (counted). The room
    /// allocated is made to fit the new limit as [`CommandLog::new`] would.
    pub fn set_limit(&mut self, limit: LogLimit) {
        self.limit = limit;
        if let LogLimit::Latest(n) = limit
            && self.entries.len() > n
        {
            let excess = self.entries.len() - n;
            self.entries.drain(..excess);
            self.dropped = self.dropped.saturating_add(excess as u64);
        }
        let room = Self::room(limit);
        if let LogLimit::Latest(n) = limit {
            self.entries.shrink_to(room.max(self.entries.len()).min(n));
        }
        self.entries
            .reserve(room.saturating_sub(self.entries.len()));
    }

    /// Appends `command`, dropping the oldest one if the log is full.
    pub fn push(&mut self, command: T) {
        if let LogLimit::Latest(n) = self.limit
            && self.entries.len() >= n
        {
            self.dropped = self.dropped.saturating_add(1);
            if n == 0 {
                return;
            }
            self.entries.pop_front();
        }
        self.entries.push_back(command);
    }

    /// Commands in the log.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the log holds no command.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Commands dropped from the log to keep it within its limit (0: the log holds every
    /// command received).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Commands received: those in the log and those dropped.
    pub fn received(&self) -> u64 {
        self.dropped.saturating_add(self.entries.len() as u64)
    }

    /// The commands in the log, oldest first.
    pub fn iter(&self) -> std::collections::vec_deque::Iter<'_, T> {
        self.entries.iter()
    }

    /// The `i`-th command in the log (0: the oldest kept).
    pub fn get(&self, i: usize) -> Option<&T> {
        self.entries.get(i)
    }

    /// The oldest command kept.
    pub fn first(&self) -> Option<&T> {
        self.entries.front()
    }

    /// The newest command.
    pub fn last(&self) -> Option<&T> {
        self.entries.back()
    }

    /// Whether `command` is in the log.
    pub fn contains(&self, command: &T) -> bool
    where
        T: PartialEq,
    {
        self.entries.contains(command)
    }

    /// The commands in the log, oldest first, copied.
    pub fn to_vec(&self) -> Vec<T>
    where
        T: Clone,
    {
        self.entries.iter().cloned().collect()
    }

    /// Empties the log and resets its dropped count (the limit stays).
    pub fn clear(&mut self) {
        self.entries.clear();
        self.dropped = 0;
    }
}

impl<'a, T> IntoIterator for &'a CommandLog<T> {
    type Item = &'a T;
    type IntoIter = std::collections::vec_deque::Iter<'a, T>;

    fn into_iter(self) -> Self::IntoIter {
        self.entries.iter()
    }
}

/// Read timeout of the emulator thread on the master side: its reaction time to shutdown,
/// faults and due replies.
pub const EMULATOR_POLL: Duration = Duration::from_millis(1);

/// A source of time for device state. `now()` is the time since the clock's own epoch and never
/// goes backwards.
pub trait Clock: Send + Sync {
    /// The current time since this clock's epoch.
    fn now(&self) -> Duration;
}

/// The wall clock: time since the clock was created (monotonic).
#[derive(Debug, Clone, Copy)]
pub struct WallClock {
    start: Instant,
}

impl WallClock {
    /// A wall clock whose epoch is now.
    pub fn new() -> Self {
        WallClock {
            start: Instant::now(),
        }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now(&self) -> Duration {
        self.start.elapsed()
    }
}

/// A simulated clock that only moves when told to (the digital twin, deterministic tests).
/// Shared between threads; resolution 1 ns.
#[derive(Debug, Default)]
pub struct ManualClock {
    nanos: AtomicU64,
}

impl ManualClock {
    /// A manual clock at time zero.
    pub fn new() -> Self {
        Self::default()
    }

    /// Moves the clock forward by `by`.
    pub fn advance(&self, by: Duration) {
        let by = u64::try_from(by.as_nanos()).unwrap_or(u64::MAX);
        let _ = self
            .nanos
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| {
                Some(n.saturating_add(by))
            });
    }

    /// Sets the clock to `t`, if `t` is not earlier than the current time (time never goes back).
    pub fn set(&self, t: Duration) {
        let t = u64::try_from(t.as_nanos()).unwrap_or(u64::MAX);
        self.nanos.fetch_max(t, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.nanos.load(Ordering::SeqCst))
    }
}

/// A clock shared by an emulator, its handle and the code under test.
pub type SharedClock = Arc<dyn Clock>;

/// What a model is told with each chunk of received bytes.
#[derive(Debug, Clone, Copy)]
pub struct ModelContext {
    /// Time on the emulator's [`Clock`] (device state: watchdogs, encoders).
    pub now: Duration,
    /// Wall time since the previous chunk arrived (`None` for the first): the line's inter-byte
    /// gap, which is real-time even when the clock is simulated.
    pub gap: Option<Duration>,
}

/// The logic of one emulated device, from the device's side of the wire.
pub trait DeviceModel: Send + 'static {
    /// The device's name, e.g. `"RoboClaw 0x80"`.
    fn name(&self) -> String;
    /// Bytes arrived; push one entry to `replies` per reply to send (faults apply per entry).
    fn on_bytes(&mut self, bytes: &[u8], ctx: &ModelContext, replies: &mut Vec<Vec<u8>>);
    /// Advances time-dependent state to `now` (called often; must be cheap and idempotent for an
    /// unchanged `now`).
    fn advance(&mut self, now: Duration);
    /// The line was cut ([`Fault::Disconnect`]): a real device loses its host, so motors stop.
    fn on_disconnect(&mut self, now: Duration);
}

/// A fault injected into the emulator's next replies, or the loss of the device.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Fault {
    /// The next `n` replies are not sent at all.
    DropReplies(u32),
    /// The next `n` replies have their last byte (the checksum, or the ack) inverted.
    CorruptChecksum(u32),
    /// The next `replies` replies are sent `by` later than normal (wall time).
    Late {
        /// How many replies are late.
        replies: u32,
        /// How late each one is.
        by: Duration,
    },
    /// The next reply is replaced by these bytes.
    Garbage(Vec<u8>),
    /// The next `n` replies are cut after half their length (rounded down).
    Partial(u32),
    /// The device is unplugged: the master side is closed as soon as this fault is reached in
    /// the plan. The driver's reads and writes then fail with a broken pipe; the model's
    /// [`DeviceModel::on_disconnect`] stops its motors; the thread ends.
    Disconnect,
}

impl Fault {
    /// A counted fault with a count of zero does nothing and is skipped.
    fn is_used_up(&self) -> bool {
        matches!(
            self,
            Fault::DropReplies(0)
                | Fault::CorruptChecksum(0)
                | Fault::Partial(0)
                | Fault::Late { replies: 0, .. }
        )
    }
}

/// Counters kept by the emulator thread.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EmulatorStats {
    /// Bytes received from the driver.
    pub bytes_received: u64,
    /// Replies the model produced.
    pub replies_produced: u64,
    /// Reply bytes actually written to the wire.
    pub bytes_sent: u64,
    /// Replies changed by a fault (dropped, corrupted, late, replaced, cut).
    pub faulted_replies: u64,
    /// Whether the device has been disconnected (by a fault, or because the thread ended).
    pub disconnected: bool,
}

struct Control {
    shutdown: AtomicBool,
    faults: Mutex<VecDeque<Fault>>,
    stats: Mutex<EmulatorStats>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Serialises pseudo-terminal creation (`serialport` documents `pair()` as not thread-safe on
/// some platforms).
static PAIR_LOCK: Mutex<()> = Mutex::new(());

/// The handle of a running device emulator. Dropping it stops the thread and closes the master.
pub struct Emulator<M: DeviceModel> {
    name: String,
    port_name: String,
    model: Arc<Mutex<M>>,
    control: Arc<Control>,
    clock: SharedClock,
    thread: Option<JoinHandle<()>>,
}

impl<M: DeviceModel> std::fmt::Debug for Emulator<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Emulator")
            .field("device", &self.name)
            .field("port_name", &self.port_name)
            .finish_non_exhaustive()
    }
}

impl<M: DeviceModel> Emulator<M> {
    /// Starts `model` on a new pseudo-terminal with a [`WallClock`].
    pub fn spawn(model: M) -> Result<Self> {
        Self::spawn_with_clock(model, Arc::new(WallClock::new()))
    }

    /// Starts `model` on a new pseudo-terminal; device time comes from `clock` (e.g. a shared
    /// [`ManualClock`] driven by a simulator).
    pub fn spawn_with_clock(model: M, clock: SharedClock) -> Result<Self> {
        let name = model.name();
        let io_err = |command: &str, e: std::io::Error| Error::Io {
            device: name.clone(),
            port: "pseudo-terminal".into(),
            command: command.into(),
            source: e,
        };
        let (mut master, slave) = {
            let _guard = lock(&PAIR_LOCK);
            TTYPort::pair().map_err(|e| io_err("open pseudo-terminal pair", e.into()))?
        };
        let port_name = slave.name().ok_or_else(|| {
            io_err(
                "name pseudo-terminal",
                std::io::Error::other("the slave side has no path"),
            )
        })?;
        master
            .set_timeout(EMULATOR_POLL)
            .map_err(|e| io_err("set master read timeout", e.into()))?;
        let model = Arc::new(Mutex::new(model));
        let control = Arc::new(Control {
            shutdown: AtomicBool::new(false),
            faults: Mutex::new(VecDeque::new()),
            stats: Mutex::new(EmulatorStats::default()),
        });
        let worker = Worker {
            master: Some(master),
            // Keep a slave handle open for the emulator's life: the pty is then never "hung up"
            // when a driver closes, so bytes written just before a close (a stop on drop) are
            // still read, and a driver can reconnect.
            slave: Some(slave),
            model: Arc::clone(&model),
            control: Arc::clone(&control),
            clock: Arc::clone(&clock),
            outbox: VecDeque::new(),
            last_chunk: None,
        };
        let thread = std::thread::Builder::new()
            .name(format!("emulator {name}"))
            .spawn(move || worker.run())
            .map_err(|e| io_err("spawn emulator thread", e))?;
        Ok(Emulator {
            name,
            port_name,
            model,
            control,
            clock,
            thread: Some(thread),
        })
    }

    /// Path of the slave side: open it like a real serial device.
    pub fn port_name(&self) -> &str {
        &self.port_name
    }

    /// The device's name.
    pub fn device_name(&self) -> &str {
        &self.name
    }

    /// The emulator's clock.
    pub fn clock(&self) -> &SharedClock {
        &self.clock
    }

    /// Runs `f` on the device model after advancing it to the clock's current time (the state
    /// is never stale). The emulator thread waits meanwhile: keep `f` short.
    pub fn with_model<R>(&self, f: impl FnOnce(&mut M) -> R) -> R {
        let mut m = lock(&self.model);
        m.advance(self.clock.now());
        f(&mut m)
    }

    /// Appends `fault` to the fault plan.
    pub fn inject(&self, fault: Fault) {
        lock(&self.control.faults).push_back(fault);
    }

    /// Removes every pending fault.
    pub fn clear_faults(&self) {
        lock(&self.control.faults).clear();
    }

    /// Faults still pending (partly used counts included).
    pub fn pending_faults(&self) -> Vec<Fault> {
        lock(&self.control.faults).iter().cloned().collect()
    }

    /// Unplugs the device now (clears the plan, injects [`Fault::Disconnect`]) and waits for the
    /// thread to close the master and end.
    pub fn disconnect(&mut self) {
        {
            let mut faults = lock(&self.control.faults);
            faults.clear();
            faults.push_back(Fault::Disconnect);
        }
        self.join();
    }

    /// Counters of the emulator thread.
    pub fn stats(&self) -> EmulatorStats {
        *lock(&self.control.stats)
    }

    /// Whether the device is still connected (the thread runs and the master is open).
    pub fn is_connected(&self) -> bool {
        !self.stats().disconnected && self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    fn join(&mut self) {
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        lock(&self.control.stats).disconnected = true;
    }
}

impl<M: DeviceModel> Drop for Emulator<M> {
    fn drop(&mut self) {
        self.control.shutdown.store(true, Ordering::SeqCst);
        self.join();
    }
}

/// What the fault plan does with one reply.
enum Disposition {
    Send(Vec<u8>, Duration),
    Drop,
}

struct Worker<M> {
    master: Option<TTYPort>,
    slave: Option<TTYPort>,
    model: Arc<Mutex<M>>,
    control: Arc<Control>,
    clock: SharedClock,
    outbox: VecDeque<(Instant, Vec<u8>)>,
    last_chunk: Option<Instant>,
}

impl<M: DeviceModel> Worker<M> {
    fn run(mut self) {
        let mut buf = [0u8; 256];
        let mut replies = Vec::new();
        while !self.control.shutdown.load(Ordering::SeqCst) {
            if self.disconnect_due() {
                self.unplug();
                return;
            }
            self.flush_outbox();
            let Some(master) = self.master.as_mut() else {
                return;
            };
            match master.read(&mut buf) {
                Ok(n) if n > 0 => {
                    let now_wall = Instant::now();
                    let gap = self.last_chunk.map(|t| now_wall.duration_since(t));
                    self.last_chunk = Some(now_wall);
                    let ctx = ModelContext {
                        now: self.clock.now(),
                        gap,
                    };
                    let chunk = buf.get(..n).unwrap_or(&[]);
                    replies.clear();
                    {
                        let mut m = lock(&self.model);
                        m.advance(ctx.now);
                        m.on_bytes(chunk, &ctx, &mut replies);
                    }
                    {
                        let mut s = lock(&self.control.stats);
                        s.bytes_received += n as u64;
                        s.replies_produced += replies.len() as u64;
                    }
                    for r in replies.drain(..) {
                        self.dispatch(r);
                    }
                }
                Ok(_) => {}
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {}
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                // No peer has the slave open (before the driver connects, after it closes):
                // wait without spinning.
                Err(_) => std::thread::sleep(EMULATOR_POLL),
            }
            lock(&self.model).advance(self.clock.now());
        }
    }

    fn disconnect_due(&self) -> bool {
        matches!(lock(&self.control.faults).front(), Some(Fault::Disconnect))
    }

    fn unplug(&mut self) {
        lock(&self.control.faults).pop_front();
        self.master = None;
        self.slave = None;
        self.outbox.clear();
        lock(&self.model).on_disconnect(self.clock.now());
        lock(&self.control.stats).disconnected = true;
    }

    /// Applies the front of the fault plan to one reply and queues the result.
    fn dispatch(&mut self, reply: Vec<u8>) {
        let disposition = {
            let mut faults = lock(&self.control.faults);
            while faults.front().is_some_and(Fault::is_used_up) {
                faults.pop_front();
            }
            let (disposition, used_up) = match faults.front_mut() {
                None | Some(Fault::Disconnect) => (Disposition::Send(reply, Duration::ZERO), false),
                Some(Fault::DropReplies(n)) => (Disposition::Drop, consume(n)),
                Some(Fault::CorruptChecksum(n)) => {
                    let mut r = reply;
                    if let Some(last) = r.last_mut() {
                        *last = !*last;
                    }
                    (Disposition::Send(r, Duration::ZERO), consume(n))
                }
                Some(Fault::Late { replies, by }) => {
                    let by = *by;
                    (Disposition::Send(reply, by), consume(replies))
                }
                Some(Fault::Garbage(bytes)) => {
                    (Disposition::Send(bytes.clone(), Duration::ZERO), true)
                }
                Some(Fault::Partial(n)) => {
                    let mut r = reply;
                    r.truncate(r.len() / 2);
                    (Disposition::Send(r, Duration::ZERO), consume(n))
                }
            };
            let faulted = !matches!(faults.front(), None | Some(Fault::Disconnect));
            if used_up {
                faults.pop_front();
            }
            if faulted {
                lock(&self.control.stats).faulted_replies += 1;
            }
            disposition
        };
        if let Disposition::Send(bytes, delay) = disposition {
            self.outbox.push_back((Instant::now() + delay, bytes));
            self.flush_outbox();
        }
    }

    /// Writes every reply whose time has come, in order.
    fn flush_outbox(&mut self) {
        let now = Instant::now();
        while self.outbox.front().is_some_and(|(at, _)| *at <= now) {
            let Some((_, bytes)) = self.outbox.pop_front() else {
                break;
            };
            let Some(master) = self.master.as_mut() else {
                return;
            };
            // Counted before the write, so that a driver that has read the reply always sees
            // it in the stats; a reply the driver is not there to read is lost, as on a real
            // wire, and uncounted again.
            let n = bytes.len() as u64;
            lock(&self.control.stats).bytes_sent += n;
            if master.write_all(&bytes).is_ok() {
                let _ = master.flush();
            } else {
                lock(&self.control.stats).bytes_sent -= n;
            }
        }
    }
}

/// Uses one count of a counted fault; true when the fault is used up.
fn consume(n: &mut u32) -> bool {
    *n = n.saturating_sub(1);
    *n == 0
}
