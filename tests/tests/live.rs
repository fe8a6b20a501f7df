//! `sbw run --live` (issue 17): a real WebSocket client speaking the Foxglove WebSocket
//! protocol connects to the server of a lockstep and of a realtime
//! run, receives the advertisement of the channels, subscribes and gets messages on each
//! per-cycle channel while the run goes on; summary.json's `live` counts them. In realtime
//! the server's thread is checked to be SCHED_OTHER. The client offers the protocol under
//! both its names, `foxglove.websocket.v1` and `foxglove.sdk.v1` (the same protocol renamed);
//! the SDK's server (0.30) accepts only the new name, which is what it answers. Each run is a `sbw run` of its own, so it
//! has its own fresh iceoryx2 prefix; the server listens on an OS-chosen loopback port.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

const SBW: &str = env!("CARGO_BIN_EXE_sbw-test");
/// The channels a cycle publishes on (`/faults` only has messages when a fault happens).
const PER_CYCLE: [&str; 3] = ["/signals", "/ecu", "/timing"];

fn scenario() -> PathBuf {
    scenario_named("lane-change")
}

fn scenario_named(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"))
}

/// What the client saw of one run.
struct Seen {
    /// Messages per topic.
    count: HashMap<String, u64>,
    /// The first `/signals` message.
    first_signals: serde_json::Value,
    /// Log times of the `/signals` messages [ns] and their `t` [s].
    signal_times: Vec<(u64, f64)>,
    /// The policy (0 = SCHED_OTHER, 1 = SCHED_FIFO) of the `sbw-live` thread, and whether
    /// any thread of the supervisor was SCHED_FIFO, read while the run went on.
    live_thread_policy: Option<u32>,
    any_fifo: bool,
    summary: serde_json::Value,
}

/// The scheduling policy of every thread of `pid`: (name, policy).
fn thread_policies(pid: u32) -> Vec<(String, u32)> {
    let mut v = Vec::new();
    let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return v;
    };
    for t in dir.flatten() {
        let p = t.path();
        let comm = std::fs::read_to_string(p.join("comm")).unwrap_or_default();
        // /proc/<pid>/task/<tid>/stat: field 41 is the policy (after the `(comm)` field).
        let stat = std::fs::read_to_string(p.join("stat")).unwrap_or_default();
        let Some(rest) = stat.rsplit_once(") ").map(|(_, r)| r) else {
            continue;
        };
        let fields: Vec<&str> = rest.split_whitespace().collect();
        // rest starts at field 3 (state): policy, field 41, is index 38.
        if let Some(policy) = fields.get(38).and_then(|f| f.parse().ok()) {
            v.push((comm.trim().to_string(), policy));
        }
    }
    v
}

fn watch(mode: &str, duration_s: f64, out: &Path) -> Seen {
    watch_scenario(&scenario(), mode, duration_s, out)
}

fn watch_scenario(scenario: &Path, mode: &str, duration_s: f64, out: &Path) -> Seen {
    let mut child = Command::new(SBW)
        .args(["run"])
        .arg(scenario)
        .args(["--mode", mode, "--no-plots", "-q", "--duration"])
        .arg(duration_s.to_string())
        .args(["--live", "127.0.0.1:0", "--live-wait", "60", "--out"])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start sbw-test");
    let pid = child.id();
    // The port from the server's line; the rest of stderr is kept for the failure message.
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let stderr = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            all.push_str(&line);
            all.push('\n');
            let _ = tx.send(line);
        }
        all
    });
    let port = loop {
        let line = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("the live server's line on stderr");
        if let Some(rest) = line.split("ws://127.0.0.1:").nth(1) {
            break rest
                .split(|c: char| !c.is_ascii_digit())
                .next()
                .unwrap()
                .parse::<u16>()
                .unwrap();
        }
    };
    let stream = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    stream
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    let mut req = format!("ws://127.0.0.1:{port}")
        .into_client_request()
        .unwrap();
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v1, foxglove.sdk.v1".parse().unwrap(),
    );
    let (mut ws, resp) = tungstenite::client(req, stream).expect("WebSocket handshake");
    assert_eq!(
        resp.headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok()),
        Some("foxglove.sdk.v1")
    );
    let mut topic_of: HashMap<u64, String> = HashMap::new();
    let mut count: HashMap<String, u64> = HashMap::new();
    let mut first_signals = serde_json::Value::Null;
    let mut signal_times = Vec::new();
    let mut live_thread_policy = None;
    let mut any_fifo = false;
    let deadline = Instant::now() + Duration::from_secs(240);
    while Instant::now() < deadline {
        let msg = match ws.read() {
            Ok(m) => m,
            // The run is over and the server closed the connection.
            Err(_) => break,
        };
        match msg {
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                if v["op"] == "advertise" {
                    let mut subs = Vec::new();
                    for c in v["channels"].as_array().unwrap() {
                        let id = c["id"].as_u64().unwrap();
                        let topic = c["topic"].as_str().unwrap().to_string();
                        assert_eq!(c["encoding"], "json", "{c}");
                        assert_eq!(c["schemaEncoding"], "jsonschema", "{c}");
                        let schema: serde_json::Value =
                            serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
                        assert_eq!(schema["type"], "object", "{c}");
                        subs.push(serde_json::json!({"id": id, "channelId": id}));
                        topic_of.insert(id, topic);
                    }
                    let sub = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                    ws.send(Message::Text(sub.to_string().into())).unwrap();
                }
            }
            Message::Binary(b) => {
                // Message data: opcode 1, subscription id u32, log time u64, payload (LE).
                if b.first() != Some(&1) || b.len() < 13 {
                    continue;
                }
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap()) as u64;
                let log_ns = u64::from_le_bytes(b[5..13].try_into().unwrap());
                let topic = topic_of.get(&sub).cloned().unwrap_or_default();
                let v: serde_json::Value = serde_json::from_slice(&b[13..]).unwrap();
                if topic == "/signals" {
                    if first_signals.is_null() {
                        first_signals = v.clone();
                    }
                    signal_times.push((log_ns, v["t"].as_f64().unwrap()));
                }
                let n = count.entry(topic).or_default();
                *n += 1;
                if live_thread_policy.is_none() && *n >= 5 {
                    let threads = thread_policies(pid);
                    any_fifo = threads.iter().any(|(_, p)| *p == 1);
                    live_thread_policy = threads.iter().find(|(n, _)| n == "sbw-live").map(|t| t.1);
                }
            }
            Message::Close(_) => break,
            _ => {}
        }
    }
    let status = child.wait().unwrap();
    let err = reader.join().unwrap();
    assert!(
        matches!(status.code(), Some(0 | 1)) && !err.contains("panicked"),
        "{mode}: {status:?}\n{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let seen = Seen {
        count,
        first_signals,
        signal_times,
        live_thread_policy,
        any_fifo,
        summary,
    };
    let topics: Vec<&String> = topic_of.values().collect();
    for t in ["/signals", "/ecu", "/timing", "/faults"] {
        assert!(
            topics.iter().any(|x| *x == t),
            "{mode}: {t} not advertised: {topics:?}"
        );
    }
    for t in PER_CYCLE {
        assert!(
            seen.count.get(t).copied().unwrap_or(0) > 0,
            "{mode}: no message on {t}: {:?}\n{err}",
            seen.count
        );
    }
    seen
}

/// The checks both modes share: the signals by their signals.csv names, simulated time as
/// log time, decimated to 50 Hz of simulated time, and summary.json's `live` object.
fn check_common(mode: &str, s: &Seen, duration_s: f64) {
    for c in [
        "t",
        "yaw_rate",
        "yaw_rate_ref",
        "steer_wheel_angle",
        "x",
        "y",
        "ecu_state",
    ] {
        assert!(s.first_signals[c].is_number(), "{mode}: /signals lacks {c}");
    }
    // Every 20th cycle: t steps by 20 ms; log times step by the same 20 ms.
    for w in s.signal_times.windows(2) {
        let dt = w[1].1 - w[0].1;
        assert!((dt - 0.02).abs() < 1e-9, "{mode}: t step {dt}");
        assert_eq!(w[1].0 - w[0].0, 20_000_000, "{mode}: log time step");
    }
    let live = &s.summary["live"];
    assert_eq!(live["rate_hz"], 50.0, "{live}");
    assert!(live["address"]
        .as_str()
        .unwrap()
        .starts_with("ws://127.0.0.1:"));
    let expected = (duration_s * 50.0).round() as u64 + 1;
    let sent = live["sent"].as_u64().unwrap();
    let dropped = live["dropped"].as_u64().unwrap();
    assert_eq!(sent + dropped, expected, "{mode}: {live}");
    assert!(sent > 0, "{live}");
    eprintln!(
        "{mode}: {:?} messages received; summary live {live}",
        s.count
    );
}

#[test]
fn live_lockstep_run_streams_to_a_foxglove_client() {
    let dir = tempfile::tempdir().unwrap();
    let duration_s = 20.0;
    let s = watch("lockstep", duration_s, &dir.path().join("run"));
    check_common("lockstep", &s, duration_s);
    // The client subscribed before the run started (--live-wait): it saw every sample.
    assert_eq!(
        s.count["/signals"],
        s.summary["live"]["sent"].as_u64().unwrap(),
        "{:?}",
        s.count
    );
}

#[test]
fn live_realtime_run_streams_and_its_server_thread_is_not_realtime() {
    let dir = tempfile::tempdir().unwrap();
    let duration_s = 3.0;
    let s = watch("realtime", duration_s, &dir.path().join("run"));
    check_common("realtime", &s, duration_s);
    assert_eq!(
        s.live_thread_policy,
        Some(0),
        "the sbw-live thread must be SCHED_OTHER (0)"
    );
    eprintln!(
        "realtime: some supervisor thread SCHED_FIFO: {}; deadline misses {}",
        s.any_fifo, s.summary["deadline_misses"]
    );
}

#[test]
fn live_fault_events_reach_the_faults_channel() {
    let dir = tempfile::tempdir().unwrap();
    let s = watch_scenario(
        &scenario_named("sensor-dropout"),
        "lockstep",
        5.0,
        &dir.path().join("run"),
    );
    check_common("lockstep sensor-dropout", &s, 5.0);
    let sent = s.summary["live"]["events_sent"].as_u64().unwrap();
    assert!(sent > 0, "{}", s.summary["live"]);
    assert_eq!(s.count.get("/faults").copied(), Some(sent), "{:?}", s.count);
}

#[test]
fn live_bad_address_and_port_in_use_exit_2_before_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let run = |addr: &str| {
        Command::new(SBW)
            .args(["run"])
            .arg(scenario())
            .args([
                "--mode",
                "inprocess",
                "-q",
                "--duration",
                "0.1",
                "--live",
                addr,
                "--out",
            ])
            .arg(dir.path().join("run"))
            .output()
            .unwrap()
    };
    let o = run("no-such-address");
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("--live: `no-such-address` is not an address"),
        "{e}"
    );
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let o = run(&taken.local_addr().unwrap().to_string());
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("cannot listen on"), "{e}");
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    assert!(!dir.path().join("run").exists(), "a run started");
}
