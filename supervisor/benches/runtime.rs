//! Speed of the runtime: the in-process loop (target >= 1000x real time), a whole lockstep run
//! with three participant processes (target >= 50x), and iceoryx2's raw hand-off between two
//! nodes, spinning and blocking, for the ratio lockstep cycle / raw hand-off.
//!
//! `cargo bench -p supervisor --bench runtime`. Each benchmark's time is per iteration; the
//! printed lines convert them to "x real time".

use bus_types::services::{RunPrefix, Service};
use bus_types::{ParticipantId, Sample, TimingRecord};
use criterion::{criterion_group, criterion_main, Criterion};
use std::path::Path;
use std::time::{Duration, Instant};
use supervisor::engine::{self, RunOptions};
use supervisor::participant::testing::{LagPlant, PEcu, SineDriver};
use supervisor::scenario::{Mode, Overrides, Scenario};
use transport::{monotonic_ns, wait_until, Bus, WaitOutcome, WaitPolicy};

fn lane_change(duration_s: f64) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lane-change.toml");
    Scenario::load(
        &path,
        &Overrides {
            duration_s: Some(duration_s),
            ..Default::default()
        },
    )
    .expect("scenarios/lane-change.toml")
}

fn inprocess(c: &mut Criterion) {
    let sc = lane_change(10.0);
    let opts = RunOptions {
        mode: Some(Mode::Inprocess),
        quiet: true,
        ..Default::default()
    };
    let mut g = c.benchmark_group("inprocess");
    g.sample_size(10);
    g.bench_function("lane_change_10s", |b| {
        b.iter(|| engine::run(&sc, &opts).unwrap())
    });
    // The runtime alone (sealing, comm-fault layers, records, timing) around trivial models:
    // what the loop costs besides the plant, ECU and driver step functions.
    g.bench_function("runtime_only_10s", |b| {
        b.iter(|| {
            engine::run_inprocess_with(&sc, &opts, LagPlant::default(), PEcu, SineDriver).unwrap()
        })
    });
    g.finish();
    let t = Instant::now();
    let o = engine::run(&sc, &opts).unwrap();
    let wall = t.elapsed().as_secs_f64();
    println!(
        "inprocess: 10 s simulated in {:.4} s = {:.0}x real time ({} cycles)",
        wall,
        10.0 / wall,
        o.cycles
    );
}

fn lockstep(c: &mut Criterion) {
    // Default (SCHED_OTHER, pinned by `timing.lockstep_pin`), left to the scheduler, FIFO.
    for (name, set) in [
        ("pinned", None),
        ("unpinned", Some("timing.lockstep_pin=false")),
        ("fifo10", Some("timing.lockstep_priority=10")),
    ] {
        let sc = {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lane-change.toml");
            let set = set.map(|s| vec![s.to_string()]).unwrap_or_default();
            Scenario::load(
                &path,
                &Overrides {
                    duration_s: Some(2.0),
                    set,
                    ..Default::default()
                },
            )
            .unwrap()
        };
        let opts = RunOptions {
            mode: Some(Mode::Lockstep),
            quiet: true,
            participant_exe: Some(env!("CARGO_BIN_EXE_sbw").into()),
            ..Default::default()
        };
        let mut g = c.benchmark_group("lockstep");
        g.sample_size(10);
        g.measurement_time(Duration::from_secs(15));
        g.bench_function(format!("lane_change_2s_whole_run_{name}"), |b| {
            b.iter(|| engine::run(&sc, &opts).unwrap())
        });
        g.finish();
        let o = engine::run(&sc, &opts).unwrap();
        println!(
            "lockstep ({name}): 2 s simulated, cycle loop {:.3} s = {:.0}x real time, {:.1} us per cycle",
            o.wall_s,
            2.0 / o.wall_s,
            o.wall_s * 1e6 / o.cycles as f64
        );
    }
}

/// Ping-pong between two nodes (threads): one-way hand-off = round trip / 2.
fn handoff(c: &mut Criterion) {
    raw_handoff(c);
    for (name, spin_ns) in [("spin", 10_000_000u64), ("block", 0u64)] {
        let prefix = RunPrefix::new(&format!("bench{}_{name}_", std::process::id())).unwrap();
        let p2 = prefix.clone();
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let s2 = stop.clone();
        let policy = WaitPolicy {
            spin_ns,
            slice_ns: 20_000_000,
        };
        let echo = std::thread::spawn(move || {
            let bus = Bus::new(&p2, "echo").unwrap();
            let mut sub = bus.subscriber::<TimingRecord>(Service::Tick).unwrap();
            let w = bus.waker(Service::Tick).unwrap();
            let mut publ = bus
                .publisher::<TimingRecord>(Service::Timing, true)
                .unwrap();
            let mut last = 0;
            while !s2.load(std::sync::atomic::Ordering::Relaxed) {
                let out = wait_until(
                    &w,
                    policy,
                    monotonic_ns() + 50_000_000,
                    || {
                        sub.poll();
                        sub.arrivals() > last
                    },
                    || true,
                );
                if out == WaitOutcome::Ready {
                    last = sub.arrivals();
                    let mut s = *sub.newest().map(|a| &a.sample).unwrap();
                    publ.send(&mut s).unwrap();
                    publ.notify();
                }
            }
        });
        let bus = Bus::new(&prefix, "ping").unwrap();
        let mut publ = bus.publisher::<TimingRecord>(Service::Tick, true).unwrap();
        let mut sub = bus.subscriber::<TimingRecord>(Service::Timing).unwrap();
        let w = bus.waker(Service::Timing).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        let mut k = 0u64;
        let mut rtt = |k: &mut u64| {
            *k += 1;
            let mut s = Sample::new(TimingRecord {
                cycle: *k,
                ..Default::default()
            });
            s.seal(ParticipantId::Supervisor, *k, *k, 0);
            publ.send(&mut s).unwrap();
            publ.notify();
            let want = *k;
            let out = wait_until(
                &w,
                policy,
                monotonic_ns() + 1_000_000_000,
                || {
                    sub.poll();
                    sub.newest().is_some_and(|a| a.sample.stamp.cycle == want)
                },
                || true,
            );
            assert_eq!(out, WaitOutcome::Ready);
        };
        for _ in 0..100 {
            rtt(&mut k);
        }
        c.bench_function(&format!("iceoryx2_round_trip_{name}"), |b| {
            b.iter(|| rtt(&mut k))
        });
        let n = 2000;
        let t = Instant::now();
        for _ in 0..n {
            rtt(&mut k);
        }
        println!(
            "iceoryx2 hand-off ({name}): {:.2} us one way (round trip / 2, mean of {n})",
            t.elapsed().as_secs_f64() * 1e6 / n as f64 / 2.0
        );
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let _ = echo.join();
        drop((publ, sub, w, bus));
        transport::remove_prefix_files(&prefix);
    }
}

/// iceoryx2 alone: both sides busy-poll `receive`, no events, no yielding (the floor).
fn raw_handoff(c: &mut Criterion) {
    let prefix = RunPrefix::new(&format!("bench{}_raw_", std::process::id())).unwrap();
    let p2 = prefix.clone();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let s2 = stop.clone();
    let echo = std::thread::spawn(move || {
        let bus = Bus::new(&p2, "echo").unwrap();
        let mut sub = bus.subscriber::<TimingRecord>(Service::Tick).unwrap();
        let mut publ = bus
            .publisher::<TimingRecord>(Service::Timing, false)
            .unwrap();
        let mut last = 0;
        while !s2.load(std::sync::atomic::Ordering::Relaxed) {
            sub.poll();
            if sub.arrivals() > last {
                last = sub.arrivals();
                let mut s = sub.newest().unwrap().sample;
                publ.send(&mut s).unwrap();
            }
        }
    });
    let bus = Bus::new(&prefix, "ping").unwrap();
    let mut publ = bus.publisher::<TimingRecord>(Service::Tick, false).unwrap();
    let mut sub = bus.subscriber::<TimingRecord>(Service::Timing).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    let mut k = 0u64;
    let mut rtt = |k: &mut u64| {
        *k += 1;
        let mut s = Sample::new(TimingRecord {
            cycle: *k,
            ..Default::default()
        });
        s.seal(ParticipantId::Supervisor, *k, *k, 0);
        publ.send(&mut s).unwrap();
        let want = *k;
        loop {
            sub.poll();
            if sub.newest().is_some_and(|a| a.sample.stamp.cycle == want) {
                break;
            }
        }
    };
    for _ in 0..100 {
        rtt(&mut k);
    }
    c.bench_function("iceoryx2_round_trip_raw", |b| b.iter(|| rtt(&mut k)));
    let n = 20_000;
    let t = Instant::now();
    for _ in 0..n {
        rtt(&mut k);
    }
    println!(
        "iceoryx2 hand-off (raw busy-poll): {:.2} us one way (round trip / 2, mean of {n})",
        t.elapsed().as_secs_f64() * 1e6 / n as f64 / 2.0
    );
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = echo.join();
    drop((publ, sub, bus));
    transport::remove_prefix_files(&prefix);
}

criterion_group!(benches, inprocess, lockstep, handoff);
criterion_main!(benches);
