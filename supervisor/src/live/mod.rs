//! # live: `sbw run --live`, the run streamed to Foxglove while it goes on
//!
//! A Foxglove WebSocket server (the `foxglove` SDK's, protocol `foxglove.websocket.v1`) with
//! four JSON channels (docs/interface.md, "Live view"):
//!
//! | channel | one message per | what |
//! |---|---|---|
//! | `/signals` | decimated cycle | every column of signals.csv, by its name |
//! | `/ecu` | decimated cycle | the ECU's state and mode, by code and name, its monitor findings |
//! | `/timing` | decimated cycle | the timing.csv measures, one object per participant |
//! | `/faults` | fault event | the events of the MCAP `/faults` channel (injected, cleared, detected, ...) |
//!
//! The engine's side is [`LiveFeed::offer`]: on the 1 kHz path it only tests the cycle number
//! against the decimation stride and copies the decimated record into a bounded lock-free
//! queue (`ArrayQueue::push`: no lock, no allocation, no wait); when the queue is full the
//! sample is dropped and counted. Everything else (rows, JSON, the sockets) happens on the
//! `sbw-live` thread, which [`LiveServer::start`] spawns before the run sets any real-time
//! scheduling, so it and the tokio runtime it drives (current-thread: no worker threads of
//! its own) stay SCHED_OTHER and unpinned.
//!
//! Messages carry simulated time as log time (the run's start on the wall clock plus t_k), and
//! decimation is by simulated time (every `stride`-th cycle), so a lockstep run, which goes
//! many times faster than real time, streams the same samples as a realtime run, only sooner.

use crate::record::CycleRecord;
use crate::rows::{FaultEvent, SignalLayout, SignalRow, TimingLayout, TimingRow};
use crossbeam::queue::ArrayQueue;
use std::io::Write as _;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Where `--live` without an address listens: loopback only.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// Decimated samples per simulated second of `--live` without `--live-rate` \[Hz\].
pub const DEFAULT_RATE_HZ: f64 = 50.0;
/// Decimated cycles the queue to the live thread holds (about 5 s of simulated time at
/// 50 Hz, 350 kB): the live thread drains it every [`DRAIN_PERIOD`], so only a stall of
/// seconds loses samples.
pub const QUEUE_CYCLES: usize = 256;
/// Fault events the queue holds (a run has a few).
pub const QUEUE_EVENTS: usize = 1024;
/// How often the live thread drains the queues: one sample period at the default rate, so a
/// realtime run's viewer is at most a sample behind, and a fast lockstep run's samples go out
/// in batches (fewer wake-ups of the thread and of the clients' tasks).
const DRAIN_PERIOD: Duration = Duration::from_millis(20);
/// How long the end of a run waits for the live thread to publish what is queued.
const DRAIN_TIMEOUT: Duration = Duration::from_secs(2);
/// After the first subscription, how long `--live-wait` still waits for the client's other
/// subscriptions (a client subscribes channel by channel) before the run starts.
const SUBSCRIBE_GRACE: Duration = Duration::from_millis(300);
/// Topics of the channels.
pub const TOPICS: [&str; 4] = ["/signals", "/ecu", "/timing", "/faults"];

/// `--live [ADDR]`: `host:port` (an IP address or `localhost`), or a bare port on loopback.
pub fn parse_addr(text: &str) -> Result<SocketAddr, String> {
    let t = text.trim();
    if let Ok(port) = t.parse::<u16>() {
        return Ok(SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), port));
    }
    if let Some(port) = t.strip_prefix("localhost:") {
        if let Ok(port) = port.parse::<u16>() {
            return Ok(SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), port));
        }
    }
    t.parse::<SocketAddr>().map_err(|_| {
        format!("--live: `{text}` is not an address (host:port with an IP address, e.g. {DEFAULT_ADDR}, or a port)")
    })
}

/// Cycles between two samples for `rate_hz` at `period_us`; the rate must be above 0 and at
/// most one sample per cycle.
pub fn stride_for(rate_hz: f64, period_us: u64) -> Result<u64, String> {
    let max_hz = 1e6 / period_us.max(1) as f64;
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= max_hz) {
        return Err(format!(
            "--live-rate: must be > 0 and <= {max_hz} Hz (one sample per cycle), got {rate_hz}"
        ));
    }
    Ok(((max_hz / rate_hz).round() as u64).max(1))
}

/// The engine's end of the live stream (shared with the live thread).
pub struct LiveFeed {
    records: ArrayQueue<CycleRecord>,
    events: ArrayQueue<FaultEvent>,
    stride: u64,
    period_us: u64,
    /// The address listened on (known once bound).
    addr: std::sync::OnceLock<SocketAddr>,
    /// Decimated cycles published / dropped because the queue was full.
    sent: AtomicU64,
    dropped: AtomicU64,
    events_sent: AtomicU64,
    events_dropped: AtomicU64,
    /// Wall clock of the run's start \[ns since the Unix epoch\]: log time = this + t_k.
    start_unix_ns: AtomicU64,
    /// Subscriptions made by clients so far, and clients connected now.
    subscriptions: AtomicU64,
    clients: AtomicUsize,
    /// The run is over: publish what is queued, then say so in `drained`.
    closed: AtomicBool,
    drained: AtomicBool,
    /// CPU time of the live thread up to the end of the run \[ns\] (what the live view cost).
    cpu_ns: AtomicU64,
}

impl LiveFeed {
    /// Takes cycle `rec` when it is a decimated one. Never blocks: a full queue drops it.
    #[inline]
    pub fn offer(&self, rec: &CycleRecord) {
        if !rec.tick.payload.cycle.is_multiple_of(self.stride) {
            return;
        }
        if self.records.push(*rec).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Takes a fault event (rare); a full queue drops it.
    pub fn event(&self, e: FaultEvent) {
        if self.events.push(e).is_err() {
            self.events_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The effective rate: one sample every `stride` cycles \[Hz\].
    pub fn rate_hz(&self) -> f64 {
        1e6 / (self.stride * self.period_us) as f64
    }

    /// The run is over: waits (bounded) until the live thread has published everything
    /// queued and returns summary.json's `live` object.
    pub fn finish(&self) -> serde_json::Value {
        self.closed.store(true, Ordering::Release);
        let until = Instant::now() + DRAIN_TIMEOUT;
        while !self.drained.load(Ordering::Acquire) && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(1));
        }
        // Whatever is still queued now was not sent.
        let left = self.records.len() as u64;
        serde_json::json!({
            "address": self.addr.get().map(|a| format!("ws://{a}")),
            "rate_hz": self.rate_hz(),
            "sent": self.sent.load(Ordering::Relaxed),
            "dropped": self.dropped.load(Ordering::Relaxed) + left,
            "events_sent": self.events_sent.load(Ordering::Relaxed),
            "events_dropped": self.events_dropped.load(Ordering::Relaxed),
            "thread_cpu_s": self.cpu_ns.load(Ordering::Relaxed) as f64 * 1e-9,
        })
    }

    /// Marks the start of the run on the wall clock (log times count from it).
    pub fn mark_start(&self) {
        self.start_unix_ns.store(unix_ns(), Ordering::Relaxed);
    }
}

fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Counts clients and subscriptions for `--live-wait`.
struct Listener(Arc<LiveFeed>);

impl foxglove::websocket::ServerListener for Listener {
    fn on_subscribe(
        &self,
        _client: foxglove::websocket::Client,
        _channel: foxglove::websocket::ChannelView,
    ) {
        self.0.subscriptions.fetch_add(1, Ordering::Relaxed);
    }
    fn on_client_connect(&self) {
        self.0.clients.fetch_add(1, Ordering::Relaxed);
    }
    fn on_client_disconnect(&self) {
        self.0.clients.fetch_sub(1, Ordering::Relaxed);
    }
}

/// The server of a run; dropping it stops the server.
pub struct LiveServer {
    feed: Arc<LiveFeed>,
    /// The address it listens on (the port the OS chose for port 0).
    pub local_addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// What the live thread makes its messages from.
struct Channels {
    signals: Arc<foxglove::RawChannel>,
    ecu: Arc<foxglove::RawChannel>,
    timing: Arc<foxglove::RawChannel>,
    faults: Arc<foxglove::RawChannel>,
    signal_layout: SignalLayout,
    /// `,"column":` of every signals.csv column, made once.
    signal_keys: Vec<Vec<u8>>,
    timing_layout: TimingLayout,
}

impl LiveServer {
    /// Binds `addr` and starts the server on its own SCHED_OTHER thread; call before the run
    /// sets any real-time scheduling. An address that cannot be bound is one sentence.
    pub fn start(
        addr: SocketAddr,
        rate_hz: f64,
        sc: &crate::scenario::Scenario,
    ) -> Result<Self, String> {
        let stride = stride_for(rate_hz, sc.timing.period_us)?;
        let feed = Arc::new(LiveFeed {
            records: ArrayQueue::new(QUEUE_CYCLES),
            events: ArrayQueue::new(QUEUE_EVENTS),
            stride,
            period_us: sc.timing.period_us,
            addr: std::sync::OnceLock::new(),
            sent: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            events_sent: AtomicU64::new(0),
            events_dropped: AtomicU64::new(0),
            start_unix_ns: AtomicU64::new(unix_ns()),
            subscriptions: AtomicU64::new(0),
            clients: AtomicUsize::new(0),
            closed: AtomicBool::new(false),
            drained: AtomicBool::new(false),
            cpu_ns: AtomicU64::new(0),
        });
        let signal_layout = SignalLayout::of(&sc.topology);
        let timing_layout = TimingLayout::of(&sc.topology);
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel::<Result<SocketAddr, String>>();
        let thread = {
            let feed = Arc::clone(&feed);
            let stop = Arc::clone(&stop);
            let name = sc.name.clone();
            std::thread::Builder::new()
                .name("sbw-live".into())
                .spawn(move || serve(addr, feed, stop, signal_layout, timing_layout, name, tx))
                .map_err(|e| format!("--live: cannot start its thread ({e})"))?
        };
        match rx.recv() {
            Ok(Ok(local_addr)) => Ok(Self {
                feed: {
                    let _ = feed.addr.set(local_addr);
                    feed
                },
                local_addr,
                stop,
                thread: Some(thread),
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e)
            }
            Err(_) => {
                let _ = thread.join();
                Err(format!("--live: the server on {addr} did not start"))
            }
        }
    }

    /// The feed the engine offers cycles to.
    pub fn feed(&self) -> Arc<LiveFeed> {
        Arc::clone(&self.feed)
    }

    /// `--live-wait`: holds the caller until a client has subscribed (and a moment longer for
    /// its other subscriptions) or `timeout` has passed; true if a client subscribed.
    pub fn wait_for_subscriber(&self, timeout: Duration, stop: &AtomicBool) -> bool {
        let until = Instant::now() + timeout;
        while Instant::now() < until && !stop.load(Ordering::Relaxed) {
            if self.feed.subscriptions.load(Ordering::Relaxed) > 0 {
                std::thread::sleep(SUBSCRIBE_GRACE);
                return true;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        false
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// `sbw run`'s options: the server of `--live ADDR` started (the line saying where printed),
/// `--live-wait` waited for; None without `--live`. Every problem is one sentence.
pub fn start_for_run(
    addr: Option<&str>,
    rate_hz: f64,
    wait_s: Option<f64>,
    sc: &crate::scenario::Scenario,
) -> Result<Option<LiveServer>, String> {
    let Some(addr) = addr else {
        if wait_s.is_some() {
            return Err("--live-wait: only with --live".into());
        }
        return Ok(None);
    };
    let addr = parse_addr(addr)?;
    if let Some(w) = wait_s.filter(|w| !(w.is_finite() && (0.0..=MAX_WAIT_S).contains(w))) {
        return Err(format!(
            "--live-wait: must be 0..={MAX_WAIT_S} seconds, got {w}"
        ));
    }
    let server = LiveServer::start(addr, rate_hz, sc)?;
    let scope = if server.local_addr.ip().is_loopback() {
        "this machine only"
    } else {
        "reachable from the network"
    };
    eprintln!(
        "live: Foxglove WebSocket on ws://{} ({scope}), {} Hz of simulated time",
        server.local_addr,
        server.feed.rate_hz()
    );
    if let Some(w) = wait_s {
        eprintln!("live: waiting up to {w} s for a client to subscribe");
        if !server.wait_for_subscriber(Duration::from_secs_f64(w), crate::rt::termination_flag()) {
            eprintln!("live: no client subscribed within {w} s; the run starts anyway");
        }
    }
    Ok(Some(server))
}

/// Longest `--live-wait` \[s\]: an hour.
pub const MAX_WAIT_S: f64 = 3600.0;

/// The live thread: a current-thread tokio runtime that runs the server and, every
/// [`DRAIN_PERIOD`], publishes what the engine queued.
fn serve(
    addr: SocketAddr,
    feed: Arc<LiveFeed>,
    stop: Arc<AtomicBool>,
    signal_layout: SignalLayout,
    timing_layout: TimingLayout,
    scenario: String,
    started: std::sync::mpsc::Sender<Result<SocketAddr, String>>,
) {
    crate::rt::set_thread_name("sbw-live");
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            let _ = started.send(Err(format!("--live: cannot make its runtime ({e})")));
            return;
        }
    };
    let ctx = foxglove::Context::new();
    let channel = |topic: &str, schema: String| {
        foxglove::ChannelBuilder::new(topic)
            .context(&ctx)
            .message_encoding("json")
            .schema(foxglove::Schema::new(
                format!("sbw{}", topic.replace('/', ".")),
                "jsonschema",
                schema.into_bytes(),
            ))
            .build_raw()
    };
    let signal_keys: Vec<Vec<u8>> = signal_layout
        .header()
        .trim_end()
        .split(',')
        .map(|c| format!(",\"{c}\":").into_bytes())
        .collect();
    let made = (|| -> Result<Channels, foxglove::FoxgloveError> {
        Ok(Channels {
            signals: channel("/signals", signals_schema(&signal_layout))?,
            ecu: channel("/ecu", ECU_SCHEMA.to_string())?,
            timing: channel("/timing", timing_schema(&timing_layout))?,
            faults: channel("/faults", FAULTS_SCHEMA.to_string())?,
            signal_layout,
            signal_keys,
            timing_layout,
        })
    })();
    let channels = match made {
        Ok(c) => c,
        Err(e) => {
            let _ = started.send(Err(format!("--live: {e}")));
            return;
        }
    };
    let server = foxglove::WebSocketServer::new()
        .name(format!("sbw {scenario}"))
        .bind(addr.ip().to_string(), addr.port())
        .context(&ctx)
        .listener(Arc::new(Listener(Arc::clone(&feed))))
        .tokio_runtime(rt.handle());
    let handle = match rt.block_on(server.start()) {
        Ok(h) => h,
        Err(e) => {
            let why = match e {
                foxglove::FoxgloveError::Bind(io) => io.to_string(),
                other => other.to_string(),
            };
            let _ = started.send(Err(format!("--live: cannot listen on {addr} ({why})")));
            return;
        }
    };
    let _ = started.send(Ok(SocketAddr::new(addr.ip(), handle.port())));
    rt.block_on(async {
        let mut buf = Vec::with_capacity(4096);
        loop {
            let closed = feed.closed.load(Ordering::Acquire);
            while let Some(rec) = feed.records.pop() {
                publish(&channels, &feed, &rec, &mut buf);
                feed.sent.fetch_add(1, Ordering::Relaxed);
            }
            while let Some(e) = feed.events.pop() {
                if let Ok(text) = serde_json::to_vec(&e) {
                    channels
                        .faults
                        .log_with_meta(&text, log_time(&feed, e.time_s));
                }
                feed.events_sent.fetch_add(1, Ordering::Relaxed);
            }
            if closed {
                feed.cpu_ns.store(thread_cpu_ns(), Ordering::Relaxed);
                feed.drained.store(true, Ordering::Release);
            }
            if stop.load(Ordering::Acquire) {
                break;
            }
            tokio::time::sleep(DRAIN_PERIOD).await;
        }
    });
    // A moment for the clients' tasks to write out what was published last, then the
    // server closes its sockets (dropping the shutdown handle aborts a client that does not
    // read, so the end of a run never waits on a viewer).
    rt.block_on(async { tokio::time::sleep(Duration::from_millis(100)).await });
    drop(handle.stop());
    rt.shutdown_timeout(Duration::from_secs(1));
}

/// CPU time of the calling thread so far \[ns\].
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec to a valid pointer.
    let r = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if r != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn log_time(feed: &LiveFeed, t_s: f64) -> foxglove::PartialMetadata {
    let t_ns = (t_s.max(0.0) * 1e9).round() as u64;
    foxglove::PartialMetadata::with_log_time(
        feed.start_unix_ns
            .load(Ordering::Relaxed)
            .saturating_add(t_ns),
    )
}

/// A JSON number, in the shortest text that reads back to the same bits (the CSV files'
/// formatter); JSON has no NaN or infinity: those are null.
fn num(buf: &mut Vec<u8>, v: f64) {
    if v.is_finite() {
        crate::rows::write_f64(buf, v);
    } else {
        buf.extend_from_slice(b"null");
    }
}

/// `,"key":` then the number.
fn field(buf: &mut Vec<u8>, key: &[u8], v: f64) {
    buf.extend_from_slice(key);
    num(buf, v);
}

/// The three per-cycle messages of `rec`; a channel no client subscribed to costs nothing.
fn publish(ch: &Channels, feed: &LiveFeed, rec: &CycleRecord, buf: &mut Vec<u8>) {
    if !(ch.signals.has_sinks() || ch.ecu.has_sinks() || ch.timing.has_sinks()) {
        return;
    }
    let row = SignalRow::from_record(rec);
    let meta = log_time(feed, row.t);
    if ch.signals.has_sinks() {
        let (v, n) = ch.signal_layout.values(&row, rec);
        buf.clear();
        buf.push(b'{');
        for (key, value) in ch.signal_keys.iter().zip(&v[..n]) {
            field(buf, key, *value);
        }
        // The first key was written with the comma of all the others.
        buf[1] = b' ';
        buf.push(b'}');
        ch.signals.log_with_meta(buf, meta);
    }
    if ch.ecu.has_sinks() {
        let state = bus_types::EcuState::try_from(row.ecu_state as u32).map_or("?", |s| s.name());
        let mode = bus_types::EcuMode::try_from(row.ecu_mode as u32).map_or("?", |m| m.name());
        buf.clear();
        buf.extend_from_slice(b"{\"t\":");
        num(buf, row.t);
        field(buf, b",\"cycle\":", row.cycle);
        field(buf, b",\"state\":", row.ecu_state);
        let _ = write!(buf, ",\"state_name\":\"{state}\"");
        field(buf, b",\"mode\":", row.ecu_mode);
        let _ = write!(buf, ",\"mode_name\":\"{mode}\"");
        field(buf, b",\"monitor_flags\":", row.monitor_flags);
        field(buf, b",\"active_faults\":", row.active_faults);
        buf.push(b'}');
        ch.ecu.log_with_meta(buf, meta);
    }
    if ch.timing.has_sinks() {
        let tr = TimingRow::from_record(rec, &ch.timing_layout);
        buf.clear();
        buf.extend_from_slice(b"{\"t\":");
        num(buf, tr.t);
        field(buf, b",\"cycle\":", tr.cycle);
        field(buf, b",\"e2e_latency_us\":", tr.e2e_latency_us);
        field(buf, b",\"host_wake_latency_us\":", tr.host_wake_latency_us);
        let mut late = false;
        for (name, p) in ch
            .timing_layout
            .names
            .iter()
            .zip(&tr.participants[..tr.count])
        {
            late |= p.deadline_miss > 0.0;
            let _ = write!(buf, ",\"{name}\":{{\"wake_latency_us\":");
            num(buf, p.wake_latency_us);
            field(buf, b",\"exec_us\":", p.exec_us);
            field(buf, b",\"input_wait_us\":", p.input_wait_us);
            field(buf, b",\"start_latency_us\":", p.start_latency_us);
            field(buf, b",\"deadline_miss\":", p.deadline_miss);
            field(buf, b",\"input_missing\":", p.input_missing);
            field(buf, b",\"timer_wake\":", p.timer_wake);
            buf.push(b'}');
        }
        let _ = write!(buf, ",\"late\":{}}}", u8::from(late));
        ch.timing.log_with_meta(buf, meta);
    }
}

/// The JSON schema of `/signals`: one number per signals.csv column, its unit in the title.
fn signals_schema(layout: &SignalLayout) -> String {
    let mut props = serde_json::Map::new();
    let mut add = |name: &str, unit: &str, what: &str| {
        props.insert(
            name.to_string(),
            serde_json::json!({"type": "number", "description": format!("{what} [{unit}]")}),
        );
    };
    for ((c, u), d) in SignalRow::COLUMNS
        .iter()
        .zip(SignalRow::UNITS)
        .zip(SignalRow::DESCRIPTIONS)
    {
        add(c, u, d);
    }
    for (c, u, d) in layout.shadow_columns() {
        add(&c, u, &d);
    }
    serde_json::json!({"type": "object", "title": "sbw signals.csv row", "properties": props})
        .to_string()
}

/// The JSON schema of `/timing`: the run's participants by name.
fn timing_schema(layout: &TimingLayout) -> String {
    let n = |d: &str| serde_json::json!({"type": "number", "description": d});
    let participant = serde_json::json!({"type": "object", "properties": {
        "wake_latency_us": n("wake minus scheduled release [us]"),
        "exec_us": n("start of the step to output published [us]"),
        "input_wait_us": n("scheduled release to the step's input available [us]"),
        "start_latency_us": n("scheduled release to the start of the step [us]"),
        "deadline_miss": n("1 = finished after its deadline"),
        "input_missing": n("1 = used an older input"),
        "timer_wake": n("1 = woke on its own timer"),
    }});
    let mut props = serde_json::Map::new();
    props.insert("t".into(), n("simulated time [s]"));
    props.insert("cycle".into(), n("cycle number k"));
    props.insert(
        "e2e_latency_us".into(),
        n("sensor frame publish to ECU command receipt at the plant [us]"),
    );
    props.insert(
        "host_wake_latency_us".into(),
        n("host-baseline probes: the largest newest wake latency (0 = no probe) [us]"),
    );
    props.insert(
        "late".into(),
        n("1 = some participant missed its deadline in this cycle"),
    );
    for name in &layout.names {
        props.insert(name.clone(), participant.clone());
    }
    serde_json::json!({"type": "object", "title": "sbw timing", "properties": props}).to_string()
}

const ECU_SCHEMA: &str = r#"{"type":"object","title":"sbw ECU state","properties":{
"t":{"type":"number","description":"simulated time [s]"},
"cycle":{"type":"number","description":"cycle number k"},
"state":{"type":"number","description":"EcuState code (docs/faults.md)"},
"state_name":{"type":"string","description":"EcuState name"},
"mode":{"type":"number","description":"EcuMode code"},
"mode_name":{"type":"string","description":"EcuMode name"},
"monitor_flags":{"type":"number","description":"ECU input-monitoring findings [bits]"},
"active_faults":{"type":"number","description":"faults active in this cycle"}}}"#;

const FAULTS_SCHEMA: &str = r#"{"type":"object","title":"sbw fault event","properties":{
"cycle":{"type":"number","description":"cycle of the event"},
"time_s":{"type":"number","description":"simulated time of the event [s]"},
"event":{"type":"string","description":"injected, cleared, detected, reaction, lost, ..."},
"kind":{"type":"string","description":"fault kind name"},
"target":{"type":"string","description":"target name"},
"detail":{"type":"string","description":"free text"}}}"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse_or_say_why() {
        assert_eq!(parse_addr("127.0.0.1:8765").unwrap().port(), 8765);
        assert_eq!(parse_addr("9000").unwrap().to_string(), "127.0.0.1:9000");
        assert_eq!(
            parse_addr("localhost:1").unwrap().to_string(),
            "127.0.0.1:1"
        );
        assert!(parse_addr("[::1]:80").is_ok());
        let e = parse_addr("lane-change").unwrap_err();
        assert!(
            e.starts_with("--live: `lane-change` is not an address"),
            "{e}"
        );
        assert!(parse_addr("1.2.3.4:99999").is_err());
    }

    #[test]
    fn stride_is_by_simulated_time() {
        assert_eq!(stride_for(50.0, 1000).unwrap(), 20);
        assert_eq!(stride_for(1000.0, 1000).unwrap(), 1);
        assert_eq!(stride_for(30.0, 1000).unwrap(), 33);
        for bad in [0.0, -1.0, 1001.0, f64::NAN] {
            assert!(stride_for(bad, 1000).is_err());
        }
    }
}

#[cfg(test)]
mod layout_tests {
    use super::*;

    /// Every message path of docs/foxglove-layout.json names a channel and a field that the
    /// live view publishes for the bundled scenarios (plant, ecu, driver).
    #[test]
    fn the_foxglove_layout_names_published_fields() {
        let text = include_str!("../../../docs/foxglove-layout.json");
        let doc: serde_json::Value = serde_json::from_str(text).expect("layout is JSON");
        let mut paths = Vec::new();
        for (_, panel) in doc["configById"].as_object().unwrap() {
            for p in panel["paths"].as_array().into_iter().flatten() {
                paths.push(p["value"].as_str().unwrap().to_string());
            }
            if let Some(x) = panel["xAxisPath"]["value"].as_str() {
                paths.push(x.to_string());
            }
            if let Some(t) = panel["topicPath"].as_str() {
                assert!(TOPICS.contains(&t), "{t}");
            }
        }
        assert!(paths.len() >= 15, "{paths:?}");
        let ecu: serde_json::Value = serde_json::from_str(ECU_SCHEMA).unwrap();
        let timing: serde_json::Value = serde_json::from_str(&timing_schema(&TimingLayout::of(
            &crate::topology::Topology::default(),
        )))
        .unwrap();
        for p in &paths {
            let (topic, field) = p[1..].split_once('.').expect("topic.field");
            let known = match topic {
                "signals" => SignalRow::COLUMNS.contains(&field),
                "ecu" => ecu["properties"][field].is_object(),
                "timing" => match field.split_once('.') {
                    Some((who, what)) => timing["properties"][who]["properties"][what].is_object(),
                    None => timing["properties"][field].is_object(),
                },
                _ => false,
            };
            assert!(known, "{p} is not published");
        }
    }
}
