//! Allocation in the 1 kHz path, counted per thread (a process-wide counter would also count
//! the test harness's other threads): the participant nodes around the real step functions
//! allocate nothing per cycle, and the transport's own share is measured and bounded.

use bus_types::services::{RunPrefix, Service};
use bus_types::{ParticipantId, Sample, SensorFrame, Tick};
use std::path::Path;
use supervisor::participant::{DriverNode, EcuNode, PlantNode};
use supervisor::scenario::{Overrides, Scenario};
use transport::{monotonic_ns, remove_prefix_files, wait_until, Bus, WaitOutcome, WaitPolicy};

#[global_allocator]
static GLOBAL: support::alloc_count::CountingAllocator = support::alloc_count::CountingAllocator;

fn allocs() -> u64 {
    support::alloc_count::allocations()
}

fn lane_change() -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lane-change.toml");
    Scenario::load(&p, &Overrides::default()).expect("bundled lane-change scenario")
}

/// Plant, ECU and driver nodes (sealing, comm-fault layer, the real step functions) run a
/// lane change's cycles without a single heap allocation.
#[test]
fn participant_nodes_do_not_allocate_per_cycle() {
    let sc = lane_change();
    let mut plant = PlantNode::new(plant::Plant::new(&sc.vehicle, sc.seed).unwrap());
    let mut ecu = EcuNode::new(ecu::Ecu::new(&sc.ecu).unwrap());
    let mut driver =
        DriverNode::new(driver::Driver::new(&sc.driver, sc.speed_m_s(), sc.seed).unwrap());
    let mut prev = None;
    let mut cycle = |k: u64| {
        let tick = Tick::step(k, 1_000_000);
        let out = plant.step(&tick);
        let act = ecu.cycle(&tick, out.sensors.newest());
        plant.receive_actuator(&tick, Some(&act));
        let cmd = driver.cycle(&tick, prev.as_ref());
        plant.receive_driver(&tick, Some(&cmd));
        prev = Some(out.truth);
        out.truth.payload.yaw_rate_rad_s
    };
    for k in 0..10 {
        cycle(k); // first calls may set up lazily
    }
    let before = allocs();
    let mut yaw = 0.0f64;
    for k in 10..3000 {
        yaw = yaw.max(cycle(k).abs());
    }
    assert_eq!(allocs() - before, 0, "allocations in 2990 cycles");
    assert!(yaw > 0.01, "the lane change did not yaw the car: {yaw}");
}

/// The transport: receive, notify, wait and the ring do not allocate; a send allocates at most
/// once inside iceoryx2 (its loan bookkeeping, upstream issue #101). The figures are printed.
#[test]
fn transport_allocations_are_bounded() {
    let prefix = RunPrefix::new(&format!("alloc{}_", std::process::id())).unwrap();
    {
        let a = Bus::new(&prefix, "a").unwrap();
        let b = Bus::new(&prefix, "b").unwrap();
        let mut sub = b.subscriber::<SensorFrame>(Service::Sensors).unwrap();
        let w = b.waker(Service::Sensors).unwrap();
        let mut publ = a.publisher::<SensorFrame>(Service::Sensors, true).unwrap();
        let mut s = Sample::new(SensorFrame::default());
        for k in 0..10 {
            s.seal(ParticipantId::Plant, k, k, 0);
            publ.send(&mut s).unwrap();
            publ.notify();
            sub.poll();
        }
        let n = 1000u64;
        let (mut send, mut notify, mut recv) = (0, 0, 0);
        for k in 10..10 + n {
            s.seal(ParticipantId::Plant, k, k, 0);
            let t0 = allocs();
            publ.send(&mut s).unwrap();
            let t1 = allocs();
            publ.notify();
            let t2 = allocs();
            let out = wait_until(
                &w,
                WaitPolicy::default(),
                monotonic_ns() + 1_000_000_000,
                || {
                    sub.poll();
                    sub.find_cycle(k).is_some()
                },
                || true,
            );
            let t3 = allocs();
            assert_eq!(out, WaitOutcome::Ready);
            send += t1 - t0;
            notify += t2 - t1;
            recv += t3 - t2;
        }
        println!("transport allocations per operation over {n}: send {:.2}, notify {:.2}, wait+receive {:.2}",
            send as f64 / n as f64, notify as f64 / n as f64, recv as f64 / n as f64);
        assert_eq!(notify, 0);
        assert_eq!(recv, 0);
        assert!(send <= n, "send allocated {send} times in {n} sends");
    }
    remove_prefix_files(&prefix);
}
