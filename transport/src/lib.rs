//! # transport: the iceoryx2 adapter of sbw-cosim
//!
//! Its own crate because it is not part of the bus contract. `bus-types` says what crosses the
//! bus (sample layouts, stamps, checksums, service names) and is all a participant of another
//! program needs; this crate is how sbw's own processes move those samples: iceoryx2 ports,
//! the run-wide futex wait board in shared memory (libc), the cleanup of a run's files.
//!
//! iceoryx2 adapter: one node per participant, typed publishers that stamp the publish time
//! and wake the receivers, subscribers that keep a short ring of the newest samples, and
//! spin-then-block waiting.
//!
//! Why this shape:
//! - Every service is pub/sub with history 0, a small subscriber buffer and safe overflow, so
//!   a slow consumer never blocks a producer and only the newest samples are kept (the way the
//!   iceoryx2 benchmarks configure control loops).
//! - A subscriber cannot be waited on, so each topic is paired with an event service of the
//!   same name; a producer notifies after sending. The wake-up itself costs tens of
//!   microseconds on a VM, so [`wait_until`] first spins (yielding, so a spinner never starves
//!   the process it waits for on a 2-core machine), then blocks on a futex of the run's
//!   [`WaitBoard`] (hrtimer timeout). Not on the iceoryx2 listener: its `timed_wait` uses a
//!   socket timeout in jiffies (4 ms at HZ=250), and polling its socket directly can miss
//!   wake-ups (see [`Waker::wait_ns`]). Producers still notify the iceoryx2 event as well, for
//!   listeners of other programs.
//! - A notify is a datagram per listener (a syscall of a few microseconds on a VM, about the
//!   plant's whole step), wasted when the receiver is spinning. A run-wide [`WaitBoard`] in
//!   shared memory counts the waiters blocked on each topic; a publisher notifies only when
//!   the count is non-zero. Waiter (count up, fence, re-check data) and notifier (send, fence,
//!   read count) are ordered by SeqCst fences, so one of the two always sees the other.
//! - Sealing (sequence, checksum) happens in the participant logic, which is pure and shared
//!   with the in-process mode; the transport only writes the CLOCK_MONOTONIC publish time,
//!   which the checksum deliberately does not cover.
//!
//! Allocation: `loan_uninit` allocates once per send inside iceoryx2 (upstream issue #101);
//! `receive`, `notify`, `try_wait` and everything in this module's hot path do not.

use bus_types::services::{RunPrefix, Topic, BOARD_SLOTS};
use bus_types::{Payload, Sample};
use core::sync::atomic::{fence, AtomicU32, Ordering};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::sync::Arc;

/// Samples a subscriber keeps (also the iceoryx2 subscriber buffer size). Large enough for a
/// babbling producer's burst to leave the newest sample in place and for a consumer to find
/// the sample of the previous cycle next to the current one, and for a lockstep supervisor
/// collecting behind the participants to find three timing records per cycle in flight.
pub const RING: usize = 16;

/// Error of setting up the transport (never returned from the hot path).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("iceoryx2 {what}: {detail}")]
pub struct TransportError {
    /// What was being done.
    pub what: String,
    /// The iceoryx2 error, as text.
    pub detail: String,
}

fn terr(what: impl Into<String>, e: impl core::fmt::Debug) -> TransportError {
    TransportError {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}

/// CLOCK_MONOTONIC \[ns\].
#[inline]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The iceoryx2 configuration of a run: the default configuration with the run prefix as the
/// file prefix, so runs and tests never share files.
pub fn run_config(prefix: &RunPrefix) -> Result<Config, TransportError> {
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(prefix.as_str().as_bytes()).map_err(|e| terr("file prefix", e))?;
    Ok(config)
}

/// Counts of waiters blocked on each topic of a run, one `AtomicU32` per [`Service`] in a
/// page of shared memory (`/dev/shm/<prefix>waiters`, removed with the run's other files).
/// A waiter that dies while counted only makes notifiers send wake-ups nobody needs.
pub struct WaitBoard {
    base: *mut AtomicU32,
}

// SAFETY: the mapping is only accessed through atomics and lives until Drop.
unsafe impl Send for WaitBoard {}
// SAFETY: as above.
unsafe impl Sync for WaitBoard {}

const BOARD_BYTES: usize = 4096;

impl WaitBoard {
    /// Opens (or creates, zeroed) the board of run `prefix`.
    pub fn open(prefix: &RunPrefix) -> Result<Self, TransportError> {
        use std::os::fd::AsRawFd;
        let path = format!("/dev/shm/{}waiters", prefix.as_str());
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| terr(format!("open {path}"), e))?;
        // Every process sets the same length, so a racing creator never loses counts.
        file.set_len(BOARD_BYTES as u64)
            .map_err(|e| terr(format!("size {path}"), e))?;
        // SAFETY: a fresh shared mapping of a file we hold open; checked for MAP_FAILED. The
        // mapping stays valid after the file is closed.
        let base = unsafe {
            libc::mmap(
                core::ptr::null_mut(),
                BOARD_BYTES,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        if base == libc::MAP_FAILED {
            return Err(terr(format!("map {path}"), std::io::Error::last_os_error()));
        }
        Ok(Self {
            base: base.cast::<AtomicU32>(),
        })
    }

    fn slot(&self, slot: usize) -> &AtomicU32 {
        let i = slot.min(BOARD_SLOTS - 1);
        // SAFETY: i < 16 slots of 4 bytes inside the 4 KiB page-aligned mapping, which lives
        // as long as `self`; AtomicU32 has the layout of u32.
        unsafe { &*self.base.add(i) }
    }

    /// The slot's wake-up sequence (futex word), a cache line away from the counters.
    fn sequence(&self, slot: usize) -> &AtomicU32 {
        let i = slot.min(BOARD_SLOTS - 1);
        // SAFETY: as in `slot`, at word 16 + i < 32 < 1024.
        unsafe { &*self.base.add(BOARD_SLOTS + i) }
    }

    /// Wakes every process blocked on board slot `slot` ([`Topic::board_slot`]): bumps its
    /// sequence, then FUTEX_WAKE.
    fn wake(&self, slot: usize) {
        let seq = self.sequence(slot);
        seq.fetch_add(1, Ordering::SeqCst);
        // SAFETY: FUTEX_WAKE on a valid, aligned u32 of a MAP_SHARED mapping (a shared futex,
        // so waiters in other processes are found); no other memory is touched.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                seq.as_ptr(),
                libc::FUTEX_WAKE,
                i32::MAX,
                core::ptr::null::<libc::timespec>(),
                core::ptr::null::<u32>(),
                0,
            );
        }
    }

    /// Waiters currently blocked on board slot `slot` ([`Topic::board_slot`]).
    pub fn blocked(&self, slot: usize) -> u32 {
        self.slot(slot).load(Ordering::Relaxed)
    }
}

impl Drop for WaitBoard {
    fn drop(&mut self) {
        // SAFETY: unmaps exactly the mapping made in `open`.
        unsafe { libc::munmap(self.base.cast(), BOARD_BYTES) };
    }
}

/// One participant's connection to the bus.
pub struct Bus {
    node: Node<ipc::Service>,
    prefix: RunPrefix,
    board: Arc<WaitBoard>,
    conditional_notify: bool,
    foreign_peers: bool,
}

impl Bus {
    /// Creates the node `name` of run `prefix`. Signal handling is left to the caller.
    pub fn new(prefix: &RunPrefix, name: &str) -> Result<Self, TransportError> {
        let config = run_config(prefix)?;
        let node_name = NodeName::new(name).map_err(|e| terr("node name", e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| terr(format!("create node {name}"), e))?;
        Ok(Self {
            node,
            prefix: prefix.clone(),
            board: Arc::new(WaitBoard::open(prefix)?),
            conditional_notify: true,
            foreign_peers: false,
        })
    }

    /// Whether publishers created from now on skip the wake-up when no waiter is counted on
    /// the [`WaitBoard`] (default true). Realtime runs turn it off: their waiters block every
    /// cycle anyway, so the saving is small, and waking always is the simpler timing to trust.
    /// (A periodic 100-250 us delay first blamed on the board came from lost wake-ups of the
    /// iceoryx2 listener, see [`Waker::wait_ns`]; with the futex both settings measured alike.)
    pub fn set_conditional_notify(&mut self, on: bool) {
        self.conditional_notify = on;
    }

    /// Whether the run has participants of other programs (default false). Such a program
    /// knows only iceoryx2's own API, not the wait board: from then on every publisher of this
    /// bus notifies its iceoryx2 event after every send, and every waker waits on an iceoryx2
    /// listener, so a foreign publisher wakes our waiters and ours wake its listeners. Set it
    /// before creating ports.
    pub fn set_foreign_peers(&mut self, on: bool) {
        self.foreign_peers = on;
    }

    /// The run prefix.
    pub fn prefix(&self) -> &RunPrefix {
        &self.prefix
    }

    /// The underlying node (for dead-node detection).
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    fn service_name(&self, topic: &Topic) -> Result<ServiceName, TransportError> {
        ServiceName::new(&self.prefix.service_name(topic.clone()))
            .map_err(|e| terr("service name", e))
    }

    fn pubsub<T: Payload>(
        &self,
        topic: &Topic,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<
            ipc::Service,
            Sample<T>,
            (),
        >,
        TransportError,
    > {
        // Every participant opens with identical settings; the first one creates.
        self.node
            .service_builder(&self.service_name(topic)?)
            .publish_subscribe::<Sample<T>>()
            .history_size(0)
            .subscriber_max_buffer_size(RING)
            .subscriber_max_borrowed_samples(2)
            .enable_safe_overflow(true)
            .max_publishers(4)
            .max_subscribers(8)
            .max_nodes(16)
            .open_or_create()
            .map_err(|e| terr(format!("open pub/sub service {topic}"), e))
    }

    fn event(
        &self,
        topic: &Topic,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, TransportError>
    {
        self.node
            .service_builder(&self.service_name(topic)?)
            .event()
            .max_notifiers(8)
            .max_listeners(8)
            .max_nodes(16)
            .open_or_create()
            .map_err(|e| terr(format!("open event service {topic}"), e))
    }

    /// A publisher on `topic`; with `notify` it wakes the topic's listeners on request.
    pub fn publisher<T: Payload>(
        &self,
        topic: impl Into<Topic>,
        notify: bool,
    ) -> Result<Publisher<T>, TransportError> {
        let topic = topic.into();
        let port = self
            .pubsub::<T>(&topic)?
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| terr(format!("create publisher {topic}"), e))?;
        let notifier = if notify {
            Some(
                self.event(&topic)?
                    .notifier_builder()
                    .create()
                    .map_err(|e| terr(format!("create notifier {topic}"), e))?,
            )
        } else {
            None
        };
        Ok(Publisher {
            port,
            notifier,
            board: self.board.clone(),
            slot: topic.board_slot(),
            conditional: self.conditional_notify && !self.foreign_peers,
            futex: !self.foreign_peers,
            sent: 0,
        })
    }

    /// A subscriber on `topic`.
    pub fn subscriber<T: Payload>(
        &self,
        topic: impl Into<Topic>,
    ) -> Result<Subscriber<T>, TransportError> {
        let topic = topic.into();
        let port = self
            .pubsub::<T>(&topic)?
            .subscriber_builder()
            .buffer_size(RING)
            .create()
            .map_err(|e| terr(format!("create subscriber {topic}"), e))?;
        Ok(Subscriber {
            port,
            ring: [None; RING],
            head: 0,
            arrivals: 0,
        })
    }

    /// A waker for `topic`: blocks until a producer of the topic notifies (on the run's
    /// [`WaitBoard`], not on an iceoryx2 listener: see [`Waker::wait_ns`]; on the topic's
    /// iceoryx2 listener in a run with foreign peers, see [`Bus::set_foreign_peers`]).
    pub fn waker(&self, topic: impl Into<Topic>) -> Result<Waker, TransportError> {
        let topic = topic.into();
        let listener = if self.foreign_peers {
            Some(
                self.event(&topic)?
                    .listener_builder()
                    .create()
                    .map_err(|e| terr(format!("create listener {topic}"), e))?,
            )
        } else {
            None
        };
        Ok(Waker {
            board: self.board.clone(),
            slot: topic.board_slot(),
            listener,
        })
    }

    /// Removes the resources of dead nodes of this run; returns how many were cleaned.
    pub fn cleanup_dead_nodes(&self) -> usize {
        self.node.try_cleanup_dead_nodes().cleanups as usize
    }
}

/// A typed publisher. It does not seal: samples come sealed from the participant logic.
pub struct Publisher<T: Payload> {
    port: IoxPublisher<ipc::Service, Sample<T>, ()>,
    notifier: Option<Notifier<ipc::Service>>,
    board: Arc<WaitBoard>,
    /// The topic's wait-board slot.
    slot: usize,
    /// Skip the wake-up when nobody is counted as blocked (see [`Bus::set_conditional_notify`]);
    /// never in a run with foreign peers, which cannot count themselves.
    conditional: bool,
    /// Wake the board's futex: only where waiters block on it (not with foreign peers, where
    /// every waiter waits on the iceoryx2 listener and the futex would be a wasted system call
    /// per send).
    futex: bool,
    sent: u64,
}

impl<T: Payload> Publisher<T> {
    /// Sends `sample` after writing the publish time (not covered by the checksum) into it;
    /// returns the publish time \[ns\]. Errors are reported as `Err` with the iceoryx2 text.
    pub fn send(&mut self, sample: &mut Sample<T>) -> Result<u64, TransportError> {
        let t = monotonic_ns();
        sample.stamp.publish_time_ns = t;
        let loan = self.port.loan_uninit().map_err(|e| terr("loan", e))?;
        loan.write_payload(*sample)
            .send()
            .map_err(|e| terr("send", e))?;
        self.sent += 1;
        Ok(t)
    }

    /// Wakes the listeners of this topic if any is blocked (no-op for a publisher without a
    /// notifier, or when every waiter is spinning and will see the sample by itself).
    pub fn notify(&self) {
        if let Some(n) = &self.notifier {
            // Pairs with the fence in `Waker::announce`: our send is visible to a waiter that
            // counted itself before this fence; one that counts itself after sees the sample.
            fence(Ordering::SeqCst);
            if self.conditional && self.board.blocked(self.slot) == 0 {
                return;
            }
            // Our own waiters block on the board's futex; the iceoryx2 event is for listeners
            // of other programs (a Python or C/C++ participant) and, in a run with such
            // peers, for ours too.
            if self.futex {
                self.board.wake(self.slot);
            }
            // A failed notify only costs the receiver its wake-up; its timeout still fires.
            let _ = n.notify();
        }
    }

    /// Connects to every subscriber and listener that exists now, so that the first real
    /// send does not pay for mapping their segments (call after all peers are up).
    pub fn warm_up(&self) {
        let _ = self.port.update_connections();
        if let Some(n) = &self.notifier {
            // A notify with no event pending is harmless: receivers re-check their data.
            let _ = n.notify();
        }
    }

    /// Samples sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }
}

/// A received sample with its receive time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arrival<T: Payload> {
    /// The sample as it arrived.
    pub sample: Sample<T>,
    /// CLOCK_MONOTONIC at receipt \[ns\].
    pub receive_time_ns: u64,
    /// Running arrival number at this subscriber (1 for the first sample).
    pub index: u64,
}

/// A typed subscriber keeping the [`RING`] newest arrivals.
pub struct Subscriber<T: Payload> {
    port: IoxSubscriber<ipc::Service, Sample<T>, ()>,
    ring: [Option<Arrival<T>>; RING],
    head: usize,
    arrivals: u64,
}

impl<T: Payload> Subscriber<T> {
    /// Moves every pending sample into the ring; returns how many arrived. Receive errors
    /// (a publisher that died mid-send) are treated as "nothing more".
    pub fn poll(&mut self) -> usize {
        let mut n = 0;
        let mut now = 0;
        while let Ok(Some(s)) = self.port.receive() {
            if now == 0 {
                now = monotonic_ns();
            }
            self.arrivals += 1;
            self.ring[self.head] = Some(Arrival {
                sample: *s.payload(),
                receive_time_ns: now,
                index: self.arrivals,
            });
            self.head = (self.head + 1) % RING;
            n += 1;
        }
        n
    }

    /// Connects to every publisher that exists now (maps their data segments).
    pub fn warm_up(&self) {
        let _ = self.port.update_connections();
    }

    /// Arrivals so far (compare two readings to see whether anything came in between).
    pub fn arrivals(&self) -> u64 {
        self.arrivals
    }

    /// The newest arrival.
    pub fn newest(&self) -> Option<&Arrival<T>> {
        self.ring[(self.head + RING - 1) % RING].as_ref()
    }

    /// The newest arrival stamped with `cycle`.
    pub fn find_cycle(&self, cycle: u64) -> Option<&Arrival<T>> {
        (1..=RING)
            .map(|i| &self.ring[(self.head + RING - i) % RING])
            .filter_map(|a| a.as_ref())
            .find(|a| a.sample.stamp.cycle == cycle)
    }

    /// The newest arrival stamped with a cycle at most `cycle` (what a consumer falls back to).
    pub fn newest_up_to(&self, cycle: u64) -> Option<&Arrival<T>> {
        (1..=RING)
            .map(|i| &self.ring[(self.head + RING - i) % RING])
            .filter_map(|a| a.as_ref())
            .find(|a| a.sample.stamp.cycle <= cycle)
    }

    /// Arrivals with an arrival number greater than `after`, oldest first.
    pub fn since(&self, after: u64) -> impl Iterator<Item = &Arrival<T>> {
        (0..RING)
            .map(move |i| &self.ring[(self.head + i) % RING])
            .filter_map(|a| a.as_ref())
            .filter(move |a| a.index > after)
    }

    /// The newest arrival with an arrival number greater than `after` (arrived since a mark).
    pub fn newest_since(&self, after: u64) -> Option<&Arrival<T>> {
        self.newest().filter(|a| a.index > after)
    }
}

/// What a waiting participant blocks on: the topic's futex on the [`WaitBoard`]. Among sbw's
/// own processes it holds no iceoryx2 listener, so a publisher's iceoryx2 notify (kept for
/// listeners of other programs) sends no datagram to them: one system call less per waiter
/// and wake-up. In a run with foreign peers it waits on the topic's iceoryx2 listener
/// instead, the one wake-up every iceoryx2 program can send.
pub struct Waker {
    board: Arc<WaitBoard>,
    slot: usize,
    listener: Option<Listener<ipc::Service>>,
}

/// A waiter counted as blocked on the [`WaitBoard`] until dropped.
pub struct Announced<'a>(&'a AtomicU32);

impl Drop for Announced<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

impl Waker {
    /// Counts this waiter as blocked: from now on producers send wake-ups. Re-check the
    /// condition after this and before blocking.
    pub fn announce(&self) -> Announced<'_> {
        let slot = self.board.slot(self.slot);
        slot.fetch_add(1, Ordering::SeqCst);
        fence(Ordering::SeqCst);
        Announced(slot)
    }

    /// The topic's wake-up sequence: read it before [`Waker::announce`] and the final check
    /// of the condition, then block with [`Waker::wait_ns`] on the value read.
    pub fn sequence(&self) -> u32 {
        self.board.sequence(self.slot).load(Ordering::SeqCst)
    }

    /// Blocks until a producer wakes this topic after `seen` was read (returns at once if one
    /// already did) or until `timeout_ns` has passed (FUTEX_WAIT, hrtimer precision). Returns
    /// true if woken.
    ///
    /// Why not iceoryx2's listener: its notifier skips the datagram while the listener's
    /// state says "notified", and a notify racing with the listener's drain can leave that
    /// state set over an empty socket; the next wake-ups are then swallowed until a timeout
    /// (measured: the realtime supervisor woke 0.5-1.5 ms after the records it waited for).
    /// A futex on a sequence number has no such window.
    ///
    /// With an iceoryx2 listener (foreign peers) it blocks on the listener instead and drains
    /// it; its lost wake-ups (above) then cost at most `timeout_ns` before the caller re-checks
    /// its data, which it does after every return.
    pub fn wait_ns(&self, seen: u32, timeout_ns: u64) -> bool {
        if let Some(l) = &self.listener {
            // ppoll on the listener's socket: an hrtimer timeout, where the listener's own
            // timed wait is a socket timeout in jiffies (4-8 ms here), far longer than a cycle.
            // SAFETY: the descriptor belongs to the listener, which outlives this call; it is
            // only polled, never closed or read here.
            let fd = unsafe { l.file_descriptor().native_handle() };
            let mut pfd = libc::pollfd {
                fd,
                events: libc::POLLIN,
                revents: 0,
            };
            let ts = libc::timespec {
                tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
                tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
            };
            // SAFETY: one valid pollfd, a valid relative timeout, no signal mask.
            unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
            // Drain: iceoryx2 merges events, and the caller re-checks its data anyway.
            let got = l.try_wait(|_| {}).unwrap_or(0);
            return got > 0;
        }
        let seq = self.board.sequence(self.slot);
        let ts = libc::timespec {
            tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: FUTEX_WAIT on a valid, aligned u32 of a MAP_SHARED mapping with a valid
        // relative timeout; it only reads the word.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                seq.as_ptr(),
                libc::FUTEX_WAIT,
                seen,
                &ts as *const libc::timespec,
                core::ptr::null::<u32>(),
                0,
            );
        }
        seq.load(Ordering::SeqCst) != seen
    }
}

/// How [`wait_until`] waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WaitPolicy {
    /// Spin (with `sched_yield`) this long before blocking \[ns\].
    pub spin_ns: u64,
    /// Longest single block \[ns\]; the caller's `alive` check runs between blocks.
    pub slice_ns: u64,
}

impl Default for WaitPolicy {
    fn default() -> Self {
        Self {
            spin_ns: 50_000,
            slice_ns: 20_000_000,
        }
    }
}

/// Why [`wait_until`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitOutcome {
    /// The condition became true.
    Ready,
    /// The absolute deadline passed first.
    Deadline,
    /// `alive` returned false (peer dead, stop requested).
    Aborted,
}

/// Waits until `ready()` is true: spins for `policy.spin_ns`, then blocks on `waker` in slices,
/// until the absolute CLOCK_MONOTONIC `deadline_ns` (u64::MAX = none). `alive()` is called
/// between blocking slices; returning false ends the wait with [`WaitOutcome::Aborted`].
pub fn wait_until(
    waker: &Waker,
    policy: WaitPolicy,
    deadline_ns: u64,
    mut ready: impl FnMut() -> bool,
    mut alive: impl FnMut() -> bool,
) -> WaitOutcome {
    if ready() {
        return WaitOutcome::Ready;
    }
    let start = monotonic_ns();
    let spin_end = start.saturating_add(policy.spin_ns).min(deadline_ns);
    loop {
        let now = monotonic_ns();
        if now >= spin_end {
            break;
        }
        // Yield after every poll: with more processes than cores (four on two here) a spinner
        // that keeps its CPU for even a few polls takes it from the very process it waits
        // for. Measured on the 2-vCPU VM, lockstep lane change: yielding every 16th poll
        // 8-11x real time, every poll 29-37x (SCHED_OTHER, machine busy).
        // SAFETY: sched_yield has no preconditions.
        unsafe { libc::sched_yield() };
        if ready() {
            return WaitOutcome::Ready;
        }
    }
    loop {
        if ready() {
            return WaitOutcome::Ready;
        }
        let now = monotonic_ns();
        if now >= deadline_ns {
            return WaitOutcome::Deadline;
        }
        if !alive() {
            return WaitOutcome::Aborted;
        }
        let seen = waker.sequence();
        let _counted = waker.announce();
        if ready() {
            return WaitOutcome::Ready;
        }
        waker.wait_ns(seen, (deadline_ns - now).min(policy.slice_ns));
    }
}

/// Removes every file and directory whose name starts with the run prefix from /dev/shm and
/// /tmp/iceoryx2 (what a killed process leaves behind, and iceoryx2's per-prefix management
/// segment). Only call it when no process of the run is alive. Returns how many were removed.
pub fn remove_prefix_files(prefix: &RunPrefix) -> usize {
    remove_files_matching(|name| name.starts_with(prefix.as_str()))
}

/// Removes every file and directory in /dev/shm and under /tmp/iceoryx2 whose name `matches`
/// (see [`remove_prefix_files`]). Returns how many were removed.
pub fn remove_files_matching(matches: impl Fn(&str) -> bool) -> usize {
    fn sweep(dir: &std::path::Path, matches: &dyn Fn(&str) -> bool, depth: u32, n: &mut usize) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            let name = e.file_name();
            let name = name.to_string_lossy();
            let is_dir = e.file_type().map(|t| t.is_dir()).unwrap_or(false);
            if matches(&name) {
                let r = if is_dir {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
                if r.is_ok() {
                    *n += 1;
                }
            } else if is_dir && depth > 0 {
                sweep(&p, matches, depth - 1, n);
            }
        }
    }
    let mut n = 0;
    sweep(std::path::Path::new("/dev/shm"), &matches, 0, &mut n);
    sweep(std::path::Path::new("/tmp/iceoryx2"), &matches, 3, &mut n);
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::services::Service;
    use bus_types::{ParticipantId, SensorFrame};

    fn prefix(tag: &str) -> RunPrefix {
        RunPrefix::new(&format!("bt{}_{}_", std::process::id(), tag)).unwrap()
    }

    /// Samples cross the bus intact, with their stamps, and the ring finds them by cycle.
    #[test]
    fn sample_round_trip_and_ring_lookup() {
        let p = prefix("rt");
        let a = Bus::new(&p, "a").unwrap();
        let b = Bus::new(&p, "b").unwrap();
        let mut sub = b.subscriber::<SensorFrame>(Service::Sensors).unwrap();
        let waker = b.waker(Service::Sensors).unwrap();
        let mut publ = a.publisher::<SensorFrame>(Service::Sensors, true).unwrap();
        for k in 0..5u64 {
            let mut s = Sample::new(SensorFrame {
                speed_m_s: k as f64,
                ..Default::default()
            });
            s.seal(ParticipantId::Plant, k, k, 0);
            let t = publ.send(&mut s).unwrap();
            assert!(t > 0);
        }
        publ.notify();
        let out = wait_until(
            &waker,
            WaitPolicy::default(),
            monotonic_ns() + 1_000_000_000,
            || sub.poll() > 0 || sub.newest().is_some(),
            || true,
        );
        assert_eq!(out, WaitOutcome::Ready);
        sub.poll();
        assert_eq!(sub.arrivals(), 5);
        let n = sub.newest().unwrap();
        assert_eq!(n.sample.stamp.cycle, 4);
        assert!(n.sample.checksum_ok());
        assert_eq!(sub.find_cycle(2).unwrap().sample.payload.speed_m_s, 2.0);
        assert_eq!(sub.newest_up_to(3).unwrap().sample.stamp.cycle, 3);
        assert!(sub.newest_since(5).is_none());
        assert_eq!(
            sub.since(3)
                .map(|a| a.sample.stamp.cycle)
                .collect::<Vec<_>>(),
            [3, 4]
        );
        drop((sub, waker, publ, a, b));
        remove_prefix_files(&p);
    }

    /// A wait without a notification ends at the deadline, not earlier and not much later.
    #[test]
    fn wait_ends_at_deadline_without_notification() {
        let p = prefix("dl");
        let a = Bus::new(&p, "a").unwrap();
        let w = a.waker(Service::Tick).unwrap();
        let d = monotonic_ns() + 3_000_000;
        let out = wait_until(&w, WaitPolicy::default(), d, || false, || true);
        assert_eq!(out, WaitOutcome::Deadline);
        assert!(monotonic_ns() >= d);
        let out = wait_until(&w, WaitPolicy::default(), u64::MAX, || false, || false);
        assert_eq!(out, WaitOutcome::Aborted);
        drop((w, a));
        remove_prefix_files(&p);
    }

    /// The wait board: a notify reaches a listener only while some waiter is counted as
    /// blocked on that topic; the count lives in the run's shared memory, so it is seen
    /// across nodes (here two nodes of one process, as two processes would see it).
    #[test]
    fn notify_wakes_only_counted_waiters() {
        let p = prefix("wb");
        let a = Bus::new(&p, "a").unwrap();
        let b = Bus::new(&p, "b").unwrap();
        let publ = a.publisher::<SensorFrame>(Service::Sensors, true).unwrap();
        let waker = b.waker(Service::Sensors).unwrap();
        let other = b.waker(Service::Actuators).unwrap();
        // Nobody blocked: no wake-up, the wait times out.
        let seen = waker.sequence();
        publ.notify();
        assert!(
            !waker.wait_ns(seen, 2_000_000),
            "a spinning receiver got a wake-up"
        );
        {
            let seen = waker.sequence();
            let _counted = waker.announce();
            assert_eq!(a.board.blocked(Service::Sensors.index()), 1);
            // A waiter on another topic does not make this one's publisher notify.
            assert_eq!(a.board.blocked(Service::Actuators.index()), 0);
            publ.notify();
            // Woken although the wake-up came before the wait began: no lost wake-up.
            assert!(
                waker.wait_ns(seen, 1_000_000_000),
                "a blocked receiver was not woken"
            );
        }
        // A wake-up through another mapping while the waiter sleeps in the futex.
        {
            let seen = waker.sequence();
            let _counted = waker.announce();
            let t0 = monotonic_ns();
            std::thread::scope(|sc| {
                sc.spawn(|| {
                    // Its own mapping of the board, as another process would have.
                    let board = WaitBoard::open(&p).unwrap();
                    std::thread::sleep(std::time::Duration::from_millis(20));
                    board.wake(Service::Sensors.index());
                });
                assert!(
                    waker.wait_ns(seen, 5_000_000_000),
                    "sleeping receiver not woken"
                );
            });
            // Not the 5 s timeout (a generous bound, not a timing assertion on speed).
            assert!(monotonic_ns() - t0 < 4_000_000_000);
        }
        assert_eq!(a.board.blocked(Service::Sensors.index()), 0);
        let _ = other;
        drop((publ, waker, a, b));
        remove_prefix_files(&p);
        assert!(!std::path::Path::new(&format!("/dev/shm/{}waiters", p.as_str())).exists());
    }
}
